"""The command line: ``fdi-replay LOG [options]`` and its subcommands.

Thin adapters only — argparse lives in this package and nowhere else. Each
command module (:mod:`~fdi_replay.cli.analyze`, :mod:`~fdi_replay.cli.info`,
:mod:`~fdi_replay.cli.simulate`, :mod:`~fdi_replay.cli.regress`,
:mod:`~fdi_replay.cli.identify`, :mod:`~fdi_replay.cli.batch`) exposes
``add_arguments(parser)`` and ``run(args) -> int``, turns options into the library's
typed settings, calls the library and prints. :mod:`~fdi_replay.cli.main`
dispatches; :mod:`~fdi_replay.cli.options` defines the shared options once.

``fdi_replay.cli.main`` (the attribute) is the function :func:`main`; the
dispatcher module is ``sys.modules["fdi_replay.cli.main"]``, reached with
``from fdi_replay.cli.main import ...``.
"""

from __future__ import annotations

from fdi_replay.cli.main import console_main, main

__all__ = ["console_main", "main"]
