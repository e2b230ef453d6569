"""Fixtures shared by the test folders (which mirror the package).

Paths: the repository, its ``sample_logs/`` and the real logs in ``../shared/realdata``
(recorded by others; tests that need them skip where that folder is absent, as on a
machine without ``../shared``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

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
