"""``fdi-replay batch``: many logs at once on Dask (the optional ``fleet`` extra).

Modules: :mod:`~fdi_replay.fleet.command` (options, exit codes),
:mod:`~fdi_replay.fleet.discover` (which logs, their result folder names),
:mod:`~fdi_replay.fleet.cache` (content hashes, cache keys),
:mod:`~fdi_replay.fleet.worker` (one log on a worker → a small record),
:mod:`~fdi_replay.fleet.engine` (the Dask client and task loop),
:mod:`~fdi_replay.fleet.summary` (the fleet summary files).
Importing this package does not import Dask; running a batch without it raises
a one-line :class:`~fdi_replay.errors.UsageError` naming the extra to install.
"""

from __future__ import annotations

from fdi_replay.fleet.command import EXIT_FAILED, EXIT_FAULT, add_arguments, make_tasks, run

__all__ = ["EXIT_FAILED", "EXIT_FAULT", "add_arguments", "make_tasks", "run"]
