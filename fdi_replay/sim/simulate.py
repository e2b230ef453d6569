"""Run a scenario: :func:`simulate` and its :class:`SimResult`.

Shapes, for ``N`` log samples (``t_s = k / rate_hz``, ``k = 0 … N−1``, covering
``[0, duration_s]``) and the two joints:

* ``q_true``, ``qd_true`` (N, 2): the state at each log sample;
* ``q_meas`` (N, 2): what the encoder reports (noise, then quantization);
* ``u_cmd`` (N, 2): commanded torque, what the log records;
* ``u_applied`` (N, 2): torque the actuator delivers, ``u_f = u_cmd − u_applied``;
* ``u_dist`` (N, 2): drive ripple/noise added on top of ``u_applied``.

Each value at sample k is held over ``[t_k, t_k+1)``; the links feel
``τ = u_applied + u_dist`` and (1) ``M q̈ + c + g + F_v q̇ + F_c tanh(q̇/v_s) = τ``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi_replay.errors import ConfigError
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR, pendubot
from fdi_replay.sim.controllers import feedforward, pid_table, window_mask
from fdi_replay.sim.dynamics import coefficient_vector, run_kernel
from fdi_replay.sim.faults import fault_arrays, true_faults
from fdi_replay.sim.runs import SimArrays
from fdi_replay.sim.scenario import Scenario, load_scenario
from fdi_replay.sim.sensors import draw_sensors

__all__ = ["SimResult", "build_model", "simulate"]


@dataclass
class SimResult(SimArrays):
    """Everything one simulated run produced (see the module docstring for shapes)."""

    model: PlanarTwoR
    scenario: Scenario
    encoder_step: FloatArray

    @property
    def tau(self) -> FloatArray:
        """Torque acting on the links, u_applied + u_dist, (N, 2)."""
        out: FloatArray = self.u_applied + self.u_dist
        return out

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in model order."""
        return self.model.joint_names

    @property
    def rate_hz(self) -> float:
        """Log rate."""
        return self.scenario.rate_hz

    def truth(self, log_name: str) -> dict[str, Any]:
        """The ground-truth record written as ``<stem>.truth.json``."""
        from fdi_replay.sim.truth import truth_record

        return truth_record(self, log_name)


def build_model(scenario: Scenario) -> PlanarTwoR:
    """The true robot of a scenario: the Pendubot with any coefficient overrides."""
    model = pendubot()
    c = scenario.coefficients
    if not c:
        return model
    fv = (c.get("Fv1", model.fv[0]), c.get("Fv2", model.fv[1]))
    fc = (c.get("Fc1", model.fc[0]), c.get("Fc2", model.fc[1]))
    a = {k: c.get(k, getattr(model, k)) for k in ("a1", "a2", "a3", "a4", "a5", "a6")}
    return dataclasses.replace(
        model, a1=a["a1"], a2=a["a2"], a3=a["a3"], a4=a["a4"], a5=a["a5"], a6=a["a6"], fv=fv, fc=fc
    )


def simulate(
    scenario: Scenario | str,
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    ideal: bool = False,
) -> SimResult:
    """Simulate a scenario (a :class:`Scenario` or a bundled name / TOML path).

    ``seed`` and ``duration_s`` override the scenario's; ``ideal=True`` turns all
    sensor and drive realism off (exact positions, no torque disturbance).
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    changes: dict[str, Any] = {}
    if seed is not None:
        changes["seed"] = int(seed)
    if duration_s is not None:
        if not duration_s > 0:
            raise ConfigError(f"duration must be positive, not {duration_s}")
        changes["duration_s"] = float(duration_s)
    if changes:
        sc = sc.with_(**changes)
    if ideal:
        sc = sc.ideal()

    model = build_model(sc)
    joints = model.joint_names
    actuated = model.actuated
    rate = sc.rate_hz
    N = round(sc.duration_s * rate) + 1
    k = np.arange(N, dtype=np.int64)
    t_s = k / rate
    period_ns = round(1e9 / rate)
    t_ns = (sc.t0_ns + k * period_ns).astype(np.int64)

    for p in sc.pids:
        if not actuated[joints.index(p.joint)]:
            raise ConfigError(f"scenario {sc.name}: {p.joint} is passive and cannot run a PID")
    ff = feedforward(t_s, sc.commands, joints)
    pid = pid_table(sc.pids, joints)
    fa = fault_arrays(sc.faults, joints, actuated, rate)
    draws = draw_sensors(sc.sensors, t_s, actuated, sc.seed)

    q_true = np.zeros((N, 2))
    qd_true = np.zeros((N, 2))
    q_meas = np.zeros((N, 2))
    u_cmd = np.zeros((N, 2))
    u_app = np.zeros((N, 2))
    x0 = np.array([*sc.q0, *sc.qd0], dtype=np.float64)
    n_sub = round(sc.integrator_hz / rate)
    run_kernel(
        coefficient_vector(model), sc.coulomb_vs, x0, n_sub, 1.0 / rate, ff, pid,
        draws.step, draws.q_noise, draws.dist, np.array(actuated, dtype=np.bool_),
        fa.kind, fa.joint, fa.k0, fa.k1, fa.param, q_true, qd_true, q_meas, u_cmd, u_app,
    )  # fmt: skip
    if not np.all(np.isfinite(q_true)):
        raise ConfigError(f"scenario {sc.name}: the simulation diverged (non-finite state)")

    faults = true_faults(sc.faults)
    for j, name in enumerate(joints):
        if actuated[j]:
            continue
        covered = np.zeros(N, dtype=bool)
        for f in faults:
            if f.joint == name and f.kind == "total":
                covered |= window_mask(t_s, f.start_s, f.end_s)
        stray = (u_cmd[:, j] != 0.0) & ~covered
        if stray.any():
            t_bad = float(t_s[np.argmax(stray)])
            raise ConfigError(
                f"scenario {sc.name}: {name} is passive but is commanded torque at t = "
                f"{t_bad:.3f} s outside any 'total' fault window; declare that fault"
            )
    # the truth holds what happened in the log: windows past its end are dropped,
    # windows running over it are clipped at duration_s
    faults = [
        dataclasses.replace(f, end_s=min(f.end_s, sc.duration_s))
        for f in faults
        if f.start_s < sc.duration_s
    ]
    return SimResult(
        t_s=t_s, t_ns=t_ns, q_true=q_true, qd_true=qd_true, q_meas=q_meas, u_cmd=u_cmd,
        u_applied=u_app, u_dist=draws.dist, faults=faults, model=model, scenario=sc,
        encoder_step=draws.step,
    )  # fmt: skip
