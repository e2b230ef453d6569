"""A robot file's ``[meta] suggested_theta0_scale`` sets where adaptation starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi_replay.config import Settings
from fdi_replay.errors import ConfigError
from fdi_replay.pipeline import analyze_log
from fdi_replay.robots import pendubot
from fdi_replay.robots.loader import load_robot

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "experiment1.mcap"


def _robot_file(tmp_path: Path, meta: str) -> Path:
    m = pendubot()
    text = f"""[robot]
name = "identified"
[coefficients]
a1 = {m.a1!r}
a2 = {m.a2!r}
a3 = {m.a3!r}
a4 = {m.a4!r}
a5 = {m.a5!r}
[friction]
viscous = [{m.fv[0]!r}, {m.fv[1]!r}]
coulomb = [{m.fc[0]!r}, {m.fc[1]!r}]
[meta]
{meta}
"""
    path = tmp_path / "robot.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("given", "expected"), [(None, 1.0), (0.8, 0.8)])
def test_identified_model_starts_adaptation_at_its_values(
    tmp_path: Path, given: float | None, expected: float
) -> None:
    robot = _robot_file(tmp_path, "suggested_theta0_scale = 1.0")
    res = analyze_log(SAMPLE, Settings(robot=str(robot), theta0_scale=given, quiet=True, end=1.0))
    (outcome,) = res.outcomes
    a4 = outcome.result.theta0["joint1.a4"]
    assert a4 == pytest.approx(expected * pendubot().a4, rel=1e-12)
    assert res.effective["observer"]["init_fraction"] == expected


def test_without_meta_the_paper_fraction_applies(tmp_path: Path) -> None:
    robot = _robot_file(tmp_path, 'note = "hand-made"')
    assert "theta0_scale" not in load_robot(robot).extras  # type: ignore[attr-defined]
    res = analyze_log(SAMPLE, Settings(robot=str(robot), quiet=True, end=1.0))
    assert res.outcomes[0].result.theta0["joint1.a4"] == pytest.approx(0.9 * pendubot().a4)


def test_bad_suggested_scale_names_file_and_key(tmp_path: Path) -> None:
    robot = _robot_file(tmp_path, "suggested_theta0_scale = -1")
    with pytest.raises(ConfigError, match=r"robot\.toml:\d+: meta\.suggested_theta0_scale"):
        load_robot(robot)
