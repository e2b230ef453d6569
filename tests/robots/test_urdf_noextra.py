"""Without the ``urdf`` extra, a URDF robot fails with one line saying what to install."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from fdi_replay.errors import ModelError
from fdi_replay.robots.urdf import INSTALL_HINT, load_urdf, panda_urdf, require_pinocchio


def test_missing_pinocchio_names_the_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # `import pinocchio` now fails
    with pytest.raises(ModelError, match=r"pip install 'fdi-replay\[urdf\]'") as err:
        load_urdf(tmp_path / "x.urdf")
    assert "\n" not in str(err.value)
    with pytest.raises(ModelError, match="Pinocchio"):
        require_pinocchio()


def test_missing_example_robot_data_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.metadata

    def missing(name: str) -> None:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "files", missing)
    with pytest.raises(ModelError, match="example-robot-data") as err:
        panda_urdf()
    assert INSTALL_HINT in str(err.value)
