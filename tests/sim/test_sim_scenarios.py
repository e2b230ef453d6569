"""Scenarios as data, their validation, and the ``simulate`` command."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fdi_replay.cli import main
from fdi_replay.errors import ConfigError
from fdi_replay.results import load_truth
from fdi_replay.sim import list_scenarios, load_scenario, parse_scenario

REQUIRED = {
    "experiment1", "experiment2", "experiment1_nofault", "experiment2_nofault", "intermittent",
    "bias_joint1", "partial_joint1", "total_joint1", "saturation_joint1", "small_bias", "long",
}  # fmt: skip


def test_bundled_scenarios_are_listed_with_descriptions() -> None:
    found = list_scenarios()
    assert set(found) >= REQUIRED
    assert all(text.strip() for text in found.values())
    for name in found:
        sc = load_scenario(name)
        assert sc.name == name
        assert sc.sensors.encoder_counts == 8192  # stated in each scenario
    assert load_scenario("long").duration_s >= 300


def test_experiments_are_as_the_paper_states() -> None:
    e2 = load_scenario("experiment2")
    (pid,) = e2.pids
    assert (pid.kp, pid.ki, pid.kd) == (0.2, 1.0, 0.02)
    assert pid.reference == pytest.approx(math.radians(30))
    assert [(f.joint, f.kind, f.start_s, f.end_s, f.params) for f in e2.faults] == [
        ("joint1", "partial", 1.7, 2.0, {"c": 0.5}),
        ("joint2", "total", 1.9, 2.4, {}),
    ]
    e1 = load_scenario("experiment1")
    sine = [c for c in e1.commands if c.kind == "sine"]
    assert sine[0].params == {"amplitude": 0.1, "omega": 1.0}


def test_user_toml_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(
        'description = "step"\nduration_s = 0.5\n[sensors]\nideal = true\n'
        '[[command]]\njoint = "joint1"\nkind = "steps"\nsteps = [[0.1, 0.02], [0.3, 0.0]]\n',
        encoding="utf-8",
    )
    sc = load_scenario(path)
    assert sc.name == "mine" and sc.sensors.is_ideal


def _partial(c: float) -> dict[str, object]:
    return {"joint": "joint1", "kind": "partial", "start_s": 1, "end_s": 2, "params": {"c": c}}


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"bogus": 1}, "unknown key.*bogus"),
        ({"duration_s": -1.0}, "positive"),
        ({"integrator_hz": 1500.0}, "whole multiple"),
        ({"fault": [_partial(1.5)]}, "0 < c < 1"),
        ({"fault": [{"joint": "joint3", "kind": "total", "start_s": 1, "end_s": 2}]}, "joint3"),
        (
            {"fault": [{"joint": "joint1", "kind": "total", "start_s": 2, "end_s": 1}]},
            "start < end",
        ),
        ({"command": [{"joint": "joint1", "kind": "sine"}]}, "amplitude"),
        ({"sensors": {"encoder_counts": -5}}, "encoder_counts"),
    ],
)
def test_bad_scenarios_raise_config_errors(change: dict[str, object], match: str) -> None:
    data = dict(load_scenario("experiment1").data)
    data.update(change)
    with pytest.raises(ConfigError, match=match):
        parse_scenario(data)


def test_unknown_scenario_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown scenario"):
        load_scenario("no_such_scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = [", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_cli_lists_scenarios(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    assert "experiment1 " in out and "Paper Exp. 2" in out


@pytest.mark.parametrize("out_name", ["x.mcap", "x.bag", "x_ros2"])
def test_cli_writes_log_and_truth(tmp_path: Path, out_name: str) -> None:
    out = tmp_path / out_name
    assert (
        main(["simulate", "experiment2", "-o", str(out), "--duration", "2.1", "--seed", "4"]) == 0
    )
    assert out.exists()
    truth = load_truth(
        tmp_path / "x.truth.json" if "." in out_name else tmp_path / "x_ros2.truth.json"
    )
    assert truth.scenario == "experiment2"
    assert truth.raw["log"] == out_name and truth.raw["seed"] == 4
    assert truth.raw["scenario"]["duration_s"] == 2.1
    assert [(f.kind, f.end_s) for f in truth.faults] == [("partial", 2.0), ("total", 2.1)]


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "experiment1", "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fdi-replay: error:") and err.count("\n") == 1
    assert main(["simulate", "nope", "-o", str(tmp_path / "x.mcap")]) == 2
    assert main(["simulate", "experiment1", "-o", str(tmp_path / "y.mcap"), "--format", "bag"]) == 2
    assert not list(tmp_path.iterdir())
