"""Many logs at once on Dask (the optional ``fleet`` extra; ``fdi-replay batch``).

Modules: :mod:`~fdi_replay.fleet.command` (tasks, cache keys, the run, exit codes),
:mod:`~fdi_replay.fleet.discover` (which logs, their result folder names),
:mod:`~fdi_replay.fleet.cache` (content hashes, cache keys),
:mod:`~fdi_replay.fleet.worker` (one log on a worker → a small record),
:mod:`~fdi_replay.fleet.engine` (the Dask client and task loop),
:mod:`~fdi_replay.fleet.summary` (the fleet summary files). The command line is
:mod:`fdi_replay.cli.batch`. Importing this package does not import Dask; running
a batch without it raises a one-line :class:`~fdi_replay.errors.UsageError`
naming the extra to install.
"""

from __future__ import annotations

from fdi_replay.fleet.command import (
    EXIT_FAILED,
    EXIT_FAULT,
    BatchOptions,
    make_tasks,
    run_batch,
)

__all__ = ["EXIT_FAILED", "EXIT_FAULT", "BatchOptions", "make_tasks", "run_batch"]
