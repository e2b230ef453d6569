"""``fdi-replay identify`` end to end: simulate a healthy log, identify, load, analyse."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi_replay.cli import main
from fdi_replay.robots import pendubot
from fdi_replay.robots.loader import load_robot

SCENARIO = """
name = "chirp"
description = "identification excitation"
duration_s = 4.0
seed = 9
[sensors]
encoder_counts = 8192
position_noise_std = 1.0e-4
torque_noise_std = 0.003
[[command]]
joint = "joint1"
kind = "chirp"
amplitude = 0.08
f0_hz = 0.4
f1_hz = 3.0
"""

# a prior 25 % off, in the robots loader's coefficient form
PRIOR = """
[robot]
name = "guess"
joints = ["joint1", "joint2"]
actuated = [true, false]
[coefficients]
a1 = 7.4e-3
a2 = 1.15e-3
a3 = 8.9e-4
a4 = 0.378
a5 = 0.075
[friction]
viscous = [7.2e-4, 3.5e-5]
coulomb = [0.0065, 0.000125]
"""


@pytest.fixture(scope="module")
def healthy_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("identify")
    (folder / "chirp.toml").write_text(SCENARIO, encoding="utf-8")
    log = folder / "chirp.mcap"
    assert main(["simulate", str(folder / "chirp.toml"), "-o", str(log)]) == 0
    return log


def test_identify_writes_a_robot_file_and_report(
    healthy_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    prior = tmp_path / "guess.toml"
    prior.write_text(PRIOR, encoding="utf-8")
    out = tmp_path / "my_robot.toml"
    rc = main(["identify", str(healthy_log), "--method", "window", "--robot", str(prior),
               "-o", str(out), "--report", str(tmp_path / "rep")])  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "fit joint1" in text
    model = load_robot(out)
    truth = pendubot()
    for name in ("a1", "a2", "a3", "a4", "a5"):
        assert model.coefficients()[name] == pytest.approx(truth.coefficients()[name], rel=0.05)
    assert model.name == "my_robot"
    assert (tmp_path / "rep" / "identification.html").is_file()
    # the default command takes the identified file
    rc = main([str(healthy_log), "--robot", str(out), "--out", str(tmp_path / "analysis"), "-q"])
    assert rc == 0


def test_identify_errors_are_one_line(
    healthy_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["identify", str(healthy_log), "-o", str(tmp_path / "x.toml"), "--window", "0"])
    assert rc != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("fdi-replay: error:") and "--window" in err and "\n" not in err
    rc = main(["identify", str(healthy_log), "-o", str(tmp_path / "x.toml"),
               "--joint-map", "elbow=joint2"])  # fmt: skip
    assert rc != 0
    assert "elbow" in capsys.readouterr().err
    rc = main(["identify", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "x.toml")])
    assert rc != 0
    assert "missing.mcap" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()
