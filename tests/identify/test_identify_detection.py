"""With the identified model the nominal scheme finds the paper's faults as the true model does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdi_replay.detect import DEFAULTS, detect
from fdi_replay.differentiate import differentiate
from fdi_replay.identify import identified_model, identify_arrays
from fdi_replay.observers import run_observer
from fdi_replay.robots import PlanarTwoR
from fdi_replay.sim import simulate
from fdi_replay.sim.scenario import parse_scenario

REALISTIC = {
    "encoder_counts": 8192,
    "position_noise_std": 1e-4,
    "torque_noise_std": 0.003,
    "ripple_amplitude": 0.002,
    "ripple_hz": 40.0,
}


def _scaled(model: PlanarTwoR, f: float) -> PlanarTwoR:
    return dataclasses.replace(
        model, a1=f * model.a1, a2=f * model.a2, a3=f * model.a3, a4=f * model.a4,
        a5=f * model.a5, fv=(f * model.fv[0], f * model.fv[1]),
        fc=(f * model.fc[0], f * model.fc[1]),
    )  # fmt: skip


@pytest.fixture(scope="module")
def models() -> tuple[PlanarTwoR, PlanarTwoR, PlanarTwoR]:
    healthy = simulate(
        parse_scenario(
            {
                "name": "excitation",
                "description": "chirp on joint 1",
                "duration_s": 6.0,
                "seed": 5,
                "sensors": REALISTIC,
                "command": [
                    {
                        "joint": "joint1",
                        "kind": "chirp",
                        "amplitude": 0.08,
                        "f0_hz": 0.3,
                        "f1_hz": 3.0,
                    }
                ],
            }
        )
    )
    truth = healthy.model
    prior = _scaled(truth, 1.3)  # what the user believed: 30 % off
    res = identify_arrays(prior, healthy.t_s, healthy.q_meas, healthy.u_cmd)
    return truth, identified_model(prior, res), prior


def _run(model: PlanarTwoR, scenario: str) -> tuple[list[tuple[str, float, float]], np.ndarray]:
    """Fault-level events of the nominal scheme and its residual."""
    run = simulate(scenario)
    qd = differentiate(run.t_s, run.q_meas, "backward")
    res = run_observer(model, run.t_s, run.q_meas, qd, run.u_cmd, scheme="nominal")
    det = detect(res, run.u_cmd, run.t_ns, DEFAULTS, actuated=model.actuated)
    events = sorted((e.joint, e.start_s, e.end_s) for e in det.events if e.level == "fault")
    return events, np.asarray(res.r)


def _same(ref: list[tuple[str, float, float]], got: list[tuple[str, float, float]]) -> bool:
    """Same joints, starts and ends within 20 ms."""
    return len(ref) == len(got) and all(
        j_r == j_g and abs(s_g - s_r) <= 0.020 and abs(e_g - e_r) <= 0.020
        for (j_r, s_r, e_r), (j_g, s_g, e_g) in zip(ref, got, strict=True)
    )


@pytest.mark.parametrize("scenario", ["experiment1", "experiment2"])
def test_identified_model_detects_the_same_fault_events_within_20_ms(
    models: tuple[PlanarTwoR, PlanarTwoR, PlanarTwoR], scenario: str
) -> None:
    truth, ident, prior = models
    ref, r_true = _run(truth, scenario)
    got, r_ident = _run(ident, scenario)
    # the reference finds the paper's two faults (one per joint)
    assert sorted(j for j, _, _ in ref) == ["joint1", "joint2"]
    assert _same(ref, got), (ref, got)
    # the residuals themselves agree to a tenth of the 0.05 N·m fault size
    assert np.max(np.abs(r_ident - r_true)) < 0.005
    # and the comparison can tell a bad model: the 30 %-off prior does not pass it
    bad, r_prior = _run(prior, scenario)
    assert not _same(ref, bad) or np.max(np.abs(r_prior - r_true)) > 0.05
