"""The real DFKI Pendubot (shared real logs): identification and the pulse study.

Skipped where ``../shared/realdata`` is absent; the suite does not depend on it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.cli import main
from fdi_replay.robots.loader import load_robot

FOLDER = Path(__file__).resolve().parents[2].parent / "shared" / "realdata" / "dfki_pendubot"
HEALTHY = FOLDER / "unperturbed_ilqr_experiment02.csv"

pytestmark = pytest.mark.skipif(not HEALTHY.is_file(), reason="shared real logs not present")


def test_identification_agrees_with_the_labs_own(tmp_path: Path) -> None:
    out = tmp_path / "dfki_identified.toml"
    rc = main(["identify", str(HEALTHY), "--method", "window", "--robot", "dfki_pendubot",
               "--window", "0.2", "-o", str(out)])  # fmt: skip
    assert rc == 0
    model = load_robot(out)
    lab = load_robot("dfki_pendubot").coefficients()
    meta = tomllib.loads(out.read_text(encoding="utf-8"))["meta"]
    assert "a1" in meta["identified"]
    # two independent identifications (theirs and this one) agree to 10 %
    for name in meta["identified"]:
        assert model.coefficients()[name] == pytest.approx(lab[name], rel=0.10), name
    for name in meta["not_identified"]:
        assert model.coefficients()[name] == lab[name]
    assert all(np.isfinite(v) for v in meta["fit"]["rms_Nm"].values())


def test_study_picks_the_command_and_measures_the_limits() -> None:
    from fdi_replay.identify.dfki import study

    s = study(FOLDER)
    # the logged command already contains the friction compensation (joint 2 has only that)
    assert s["tau_con2_equals_tau_fric2"]
    # adding tau_fric again counts it twice and must fit worse on both joints
    for j in range(2):
        assert s["fit"]["tau_con"]["rms_Nm"][j] < s["fit"]["tau_con+tau_fric"]["rms_Nm"][j]
    # the motor's torque reading follows the command late, by at least one sample
    assert s["motor_lag"]["joint1"]["lag_samples"] >= 1
    lag = s["motor_lag"]["joint1"]
    assert lag["rms_gap_at_lag_Nm"] < lag["rms_gap_at_0_Nm"]
    # every injected pulse is found and measured
    assert len(s["pulses"]) == 6
    for p in s["pulses"]:
        assert 0.2 < p["peak"] < 0.5
        assert np.isfinite(p["residual_mean"]) and p["healthy_envelope"] > 0
