"""Fixtures shared by the test folders (which mirror the package).

Paths: the repository, its ``sample_logs/`` and the real logs in ``../shared/realdata``
(recorded by others; tests that need them skip where that folder is absent, as on a
machine without ``../shared``).
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

# One BLAS thread per process: the suite runs one pytest worker per core (``-n auto``), and
# OpenBLAS's own threads would compete for those cores, spinning while they wait (about a
# tenth of the suite's CPU time here). Set before NumPy loads in each worker (pytest imports
# this file first) and inherited by every process a test starts; a caller's own value stays.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_logs"
REALDATA = ROOT.parent / "shared" / "realdata"


@pytest.fixture(scope="session")
def samples_dir() -> Path:
    """The bundled sample logs (the regression suite's inputs)."""
    return SAMPLES


@pytest.fixture(scope="session")
def realdata_dir() -> Path:
    """``../shared/realdata``; the test skips where it is not beside the checkout."""
    if not REALDATA.is_dir():
        pytest.skip(f"{REALDATA} is not here (real logs recorded by others)")
    return REALDATA


@pytest.fixture(scope="session")
def dask_cluster() -> Iterator[str]:
    """The scheduler address of a LocalCluster of 2 processes, started by the batch
    command's own code, shared by the tests of batches that are not about starting one.
    Mark each user ``xdist_group("fleet-cluster")``: one pytest worker then runs them all
    and the session starts one cluster (``--dist loadgroup``). Skips without Dask."""
    if importlib.util.find_spec("distributed") is None:
        pytest.skip("Dask (the fleet extra) is not installed")
    from fdi_replay.fleet.engine import open_client

    with open_client(workers=2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        yield str(client.scheduler.address)
