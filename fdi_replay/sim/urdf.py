"""Simulate a URDF arm (forward dynamics with Pinocchio) under joint PD control.

Robot (1): ``M(q) q̈ + c(q, q̇) + g(q) + F_v q̇ + F_c tanh(q̇ / v_s) = τ`` with
``τ = u − u_f + d`` (command minus fault plus drive disturbance), integrated
with fixed-step RK4 (Pinocchio's ABA for q̈) between log samples.

Controller, at the log rate from the *measured* positions (zero-order hold):
``u = ĝ(q_m) + K_P (q_ref − q_m) − K_D q̇_m``, q̇_m the backward difference of
q_m, ``q_ref(t) = q_0 + A (1 − cos ω t)`` per joint (starting at rest), ĝ the
model's own gravity.

Reused from the Pendubot simulator: the fault windows and their ground truth
(:class:`~fdi_replay.sim.scenario.FaultSpec`,
:func:`~fdi_replay.sim.faults.fault_arrays` with its checks and sample-window
rule, :func:`~fdi_replay.sim.faults.true_faults`), the sensor draws
(:func:`~fdi_replay.sim.sensors.draw_sensors`: encoder step, position noise,
drive noise and ripple), the log writers and the fault arithmetic
(:func:`~fdi_replay.sim.dynamics.applied_torque`: bias ``v − b``, partial
``(1 − c) v``, total ``0``, saturation ``clip(v, ±L)``, in scenario order).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay.errors import ConfigError
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.urdf import UrdfRobot, require_pinocchio
from fdi_replay.sim.dynamics import FAULT_CODES, applied_torque
from fdi_replay.sim.faults import FaultArrays, fault_arrays, true_faults
from fdi_replay.sim.runs import SimArrays
from fdi_replay.sim.scenario import FaultSpec, SensorSpec
from fdi_replay.sim.sensors import draw_sensors

__all__ = [
    "UrdfRun",
    "UrdfScenario",
    "apply_faults",
    "panda_faults_scenario",
    "simulate_urdf",
    "write_urdf_run",
]


@dataclass(frozen=True)
class UrdfScenario:
    """A PD-tracking run of a URDF arm with faults; per-joint tuples in model order."""

    name: str
    duration_s: float
    q0: tuple[float, ...]
    amplitude: tuple[float, ...]
    omega: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    faults: tuple[FaultSpec, ...] = ()
    sensors: SensorSpec = field(default_factory=SensorSpec.ideal_sensors)
    rate_hz: float = 1000.0
    substeps: int = 4
    coulomb_vs: float = 0.01
    seed: int = 0
    t0_ns: int = 1_700_000_000_000_000_000
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (for the truth file)."""
        return {
            "name": self.name,
            "description": self.description,
            "duration_s": self.duration_s,
            "q0": list(self.q0),
            "amplitude": list(self.amplitude),
            "omega": list(self.omega),
            "kp": list(self.kp),
            "kd": list(self.kd),
            "rate_hz": self.rate_hz,
            "substeps": self.substeps,
            "seed": self.seed,
            "controller": "u = g(q_m) + KP (q_ref - q_m) - KD dq_m, q_ref = q0 + A (1 - cos(w t))",
        }


@dataclass
class UrdfRun(SimArrays):
    """Result of :func:`simulate_urdf`; arrays (N, n) like the Pendubot's SimResult."""

    model: UrdfRobot
    scenario: UrdfScenario

    def truth(self, log_name: str) -> dict[str, Any]:
        """Ground truth in the simulator's ``<stem>.truth.json`` layout."""
        m = self.model
        sc = self.scenario
        return {
            "format_version": 1,
            "log": log_name,
            "scenario": sc.to_dict(),
            "robot": {
                "name": m.name,
                "urdf": Path(m.source).name,
                "joints": list(m.joint_names),
                "actuated": list(m.actuated),
                "viscous": [float(x) for x in m.viscous],
                "coulomb": [float(x) for x in m.coulomb],
                "coulomb_vs": sc.coulomb_vs,
            },
            "sensors": sc.sensors.to_dict(),
            "rate_hz": sc.rate_hz,
            "integrator_hz": sc.rate_hz * sc.substeps,
            "seed": sc.seed,
            "t0_ns": int(self.t_ns[0]),
            "n_samples": int(self.t_ns.shape[0]),
            "topics": {"positions": "/joint_states", "commands": "/joint_commands"},
            "faults": [f.to_dict() for f in self.faults],
        }


def apply_faults(k: int, u: FloatArray, fa: FaultArrays) -> FloatArray:
    """Torque the actuators deliver at sample ``k`` for commands ``u`` (n,)."""
    return np.array(
        [
            applied_torque(k, j, float(u[j]), fa.kind, fa.joint, fa.k0, fa.k1, fa.param)
            for j in range(u.shape[0])
        ],
        dtype=np.float64,
    )


def simulate_urdf(model: UrdfRobot, scenario: UrdfScenario) -> UrdfRun:
    """Run ``scenario`` on ``model`` (needs Pinocchio and the model's URDF)."""
    pin = require_pinocchio()
    sc = scenario
    n = model.chain.n
    joints = model.joint_names
    for name in ("q0", "amplitude", "omega", "kp", "kd"):
        if len(getattr(sc, name)) != n:
            raise ConfigError(f"scenario {sc.name}: {name} needs {n} values, one per joint")
    for f in sc.faults:
        if f.joint not in joints:
            raise ConfigError(f"scenario {sc.name}: fault on unknown joint {f.joint}")
        if f.kind not in FAULT_CODES:
            raise ConfigError(f"scenario {sc.name}: unknown fault kind {f.kind!r}")
    if model.pin_model is None:
        raise ConfigError(f"{model.name}: simulation needs the Pinocchio model (use load_urdf)")
    pm = model.pin_model
    data = pm.createData()
    rate = sc.rate_hz
    N = round(sc.duration_s * rate) + 1
    k = np.arange(N, dtype=np.int64)
    t_s = k / rate
    t_ns = (sc.t0_ns + k * round(1e9 / rate)).astype(np.int64)
    fa = fault_arrays(sc.faults, joints, model.actuated, rate)  # passive joints: 'total' only
    draws = draw_sensors(sc.sensors, t_s, model.actuated, sc.seed)
    act = np.array(model.actuated, dtype=np.float64)
    fv, fc, vs = model.viscous, model.coulomb, sc.coulomb_vs
    q0, A, w = (np.array(x, dtype=np.float64) for x in (sc.q0, sc.amplitude, sc.omega))
    kp, kd = np.array(sc.kp), np.array(sc.kd)

    def accel(q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        # (1) q̈ = M⁻¹ (τ − F_v q̇ − F_c tanh(q̇/v_s) − c − g), Pinocchio's ABA
        f = tau - fv * qd - fc * np.tanh(qd / vs)
        return np.asarray(pin.aba(pm, data, q, qd, f), dtype=np.float64)

    def quantize(x: FloatArray) -> FloatArray:
        step = draws.step
        return np.where(step > 0, np.round(x / np.where(step > 0, step, 1.0)) * step, x)

    q_true = np.zeros((N, n))
    qd_true = np.zeros((N, n))
    q_meas = np.zeros((N, n))
    u_cmd = np.zeros((N, n))
    u_app = np.zeros((N, n))
    q = q0.copy()
    qd = np.zeros(n)  # at rest on the reference q_ref(0) = q_0
    h = 1.0 / (rate * sc.substeps)
    for s in range(N):
        q_true[s], qd_true[s] = q, qd
        q_meas[s] = quantize(q + draws.q_noise[s])
        qd_m = (q_meas[s] - q_meas[s - 1]) * rate if s > 0 else np.zeros(n)
        q_ref = q0 + A * (1.0 - np.cos(w * t_s[s]))
        g_hat = np.asarray(pin.computeGeneralizedGravity(pm, data, q_meas[s]), dtype=np.float64)
        u = (g_hat + kp * (q_ref - q_meas[s]) - kd * qd_m) * act
        u_cmd[s] = u
        u_app[s] = apply_faults(s, u, fa) * act
        if s == N - 1:
            break
        tau = u_app[s] + draws.dist[s]
        for _ in range(sc.substeps):  # RK4
            k1q, k1v = qd, accel(q, qd, tau)
            k2q, k2v = qd + 0.5 * h * k1v, accel(q + 0.5 * h * k1q, qd + 0.5 * h * k1v, tau)
            k3q, k3v = qd + 0.5 * h * k2v, accel(q + 0.5 * h * k2q, qd + 0.5 * h * k2v, tau)
            k4q, k4v = qd + h * k3v, accel(q + h * k3q, qd + h * k3v, tau)
            q = q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ConfigError(f"scenario {sc.name}: the simulation diverged at t = {t_s[s]:.3f} s")
    return UrdfRun(
        t_s=t_s, t_ns=t_ns, q_true=q_true, qd_true=qd_true, q_meas=q_meas, u_cmd=u_cmd,
        u_applied=u_app, u_dist=draws.dist, faults=true_faults(sc.faults), model=model,
        scenario=sc,
    )  # fmt: skip


def write_urdf_run(run: UrdfRun, path: str | Path) -> tuple[Path, Path]:
    """Write the log (format from the suffix) and ``<stem>.truth.json`` beside it."""
    import json

    from fdi_replay.atomic import atomic_write_text
    from fdi_replay.io.writers import JointLog, write_log
    from fdi_replay.sim.truth import truth_path

    log = JointLog(
        t_ns=run.t_ns, joint_names=run.model.joint_names, positions=run.q_meas, efforts=run.u_cmd
    )
    out = write_log(path, log)
    tp = truth_path(out)
    atomic_write_text(tp, json.dumps(run.truth(Path(out).name), indent=2, sort_keys=True) + "\n")
    return Path(out), tp


def panda_faults_scenario(duration_s: float = 8.0) -> UrdfScenario:
    """The bundled 7-joint example: Panda arm tracking slow sines, two faults.

    * ``panda_joint2``: bias ``b = +10 N·m`` over [3, 4] s (the command is 10 N·m
      more than what the motor delivers, u_f = b);
    * ``panda_joint4``: 50 % loss of power over [5, 6] s (u_f = 0.5 u; joint 4
      holds ≈ 20 N·m against gravity there).
    """
    return UrdfScenario(
        name="panda_faults",
        description="Panda arm, PD tracking of slow sines; bias +10 N·m on joint 2 in [3, 4] s, "
        "50 % loss on joint 4 in [5, 6] s",
        duration_s=duration_s,
        q0=(0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8),
        amplitude=(0.3, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5),
        omega=(0.9, 1.1, 0.7, 1.3, 1.7, 1.5, 2.1),
        kp=(400.0, 400.0, 300.0, 300.0, 60.0, 60.0, 30.0),
        kd=(40.0, 40.0, 30.0, 30.0, 6.0, 6.0, 3.0),
        faults=(
            FaultSpec("panda_joint2", "bias", 3.0, 4.0, {"b": 10.0}),
            FaultSpec("panda_joint4", "partial", 5.0, 6.0, {"c": 0.5}),
        ),
        sensors=SensorSpec(encoder_counts=1 << 20, position_noise_std=0.0),
        seed=9,
    )
