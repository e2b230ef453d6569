"""The identified robot file loads with the robots loader and keeps its provenance."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from fdi_replay.errors import ModelError
from fdi_replay.identify import identified_model, identify_arrays, write_robot_file
from fdi_replay.identify.core import Identification
from fdi_replay.identify.report import figures, render_html, write_report
from fdi_replay.identify.robotfile import robot_toml
from fdi_replay.robots import pendubot
from fdi_replay.robots.loader import load_robot
from fdi_replay.sim.scenario import parse_scenario
from fdi_replay.sim.simulate import simulate
from fdi_replay.tomlw import toml_string


@pytest.fixture(scope="module")
def result() -> Identification:
    sim = simulate(
        parse_scenario(
            {
                "name": "excitation",
                "description": "chirp",
                "duration_s": 3.0,
                "seed": 2,
                "command": [
                    {
                        "joint": "joint1",
                        "kind": "chirp",
                        "amplitude": 0.08,
                        "f0_hz": 0.5,
                        "f1_hz": 3.0,
                    }
                ],
            }
        )
    )
    res = identify_arrays(pendubot(), sim.t_s, sim.q_meas, sim.u_cmd)
    res.provenance["log"] = 'evil "log"\n<script>alert(1)</script>\\x\x07.mcap'
    return res


def test_robot_file_round_trips_through_the_loader(result: Identification, tmp_path: Path) -> None:
    prior = pendubot()
    model = identified_model(prior, result, label="my_robot")
    path = tmp_path / "my_robot.toml"
    write_robot_file(path, model, result)
    loaded = load_robot(path)
    assert loaded.joint_names == prior.joint_names
    assert loaded.actuated == prior.actuated
    for name, value in model.coefficients().items():
        assert loaded.coefficients()[name] == value, name
    # identified values went in, the others kept the prior
    for k, name in enumerate(result.names):
        expect = result.theta[k] if result.identified[k] else result.prior[k]
        assert loaded.coefficients()[name] == expect
    meta = tomllib.loads(path.read_text(encoding="utf-8"))["meta"]
    assert meta["provenance"]["log"] == result.provenance["log"]  # escaped, then read back
    assert set(meta["standard_error"]) == set(meta["identified"])
    assert set(meta["identified"]) | set(meta["not_identified"]) == set(result.names)
    assert meta["fit"]["rms_Nm"]["joint1"] == pytest.approx(float(result.rms[0]))
    assert meta["settings"]["window_s"] == result.settings.window_s


def test_toml_strings_escape_everything() -> None:
    for s in ['a"b', "back\\slash", "line\nfeed\ttab\x00nul\x7f", "ünïcödé ✓", "]\n[robot]"]:
        assert tomllib.loads(f"k = {toml_string(s)}")["k"] == s


def test_an_unphysical_identification_is_refused(result: Identification, tmp_path: Path) -> None:
    bad = dataclasses.replace(result, theta=result.theta.copy())
    bad.theta[bad.names.index("a3")] = -1e-3  # M(q) not positive definite
    model = identified_model(pendubot(), bad)
    target = tmp_path / "bad.toml"
    with pytest.raises(ModelError, match="not a valid robot"):
        write_robot_file(target, model, bad)
    assert not target.exists()
    assert "a3 = -0.001" in robot_toml(model, bad)


def test_report_is_self_contained_and_escapes_log_strings(
    result: Identification, tmp_path: Path
) -> None:
    page = write_report(result, tmp_path / "rep")
    text = page.read_text(encoding="utf-8")
    assert text.count("data:image/png;base64,") == 3
    assert "<script>" not in text
    assert "&lt;script&gt;" in text
    for name in ("torque.png", "error.png", "parameters.png"):
        assert (tmp_path / "rep" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # every coefficient has a row with its status
    for name in result.names:
        assert f"<td>{name}</td>" in text
    assert render_html(result, {}).count("<img") == 0


def test_identified_model_needs_a_planar_2r(result: Identification) -> None:
    class Other:
        name = "other"

    with pytest.raises(ModelError, match="planar 2R"):
        identified_model(Other(), result)  # type: ignore[arg-type]


def test_report_survives_hostile_joint_names(result: Identification) -> None:
    odd = dataclasses.replace(result, joint_names=("sh$oul$der\\frac", "<b>elbow</b>"))
    pngs = figures(odd)
    assert all(v[:4] == b"\x89PNG" for v in pngs.values())
    text = render_html(odd, pngs)
    assert "<b>elbow</b>" not in text and "&lt;b&gt;elbow&lt;/b&gt;" in text
