"""A small synthetic report input, for tests, benchmarks and trying the report out.

It mimics the paper's Experiment 1 without a simulator: the residuals follow
(5) ``ṙ_i = −K_i r_i + K_i u_f,i`` exactly for a bias of +0.05 N·m on joint 1
over [3, 4] s and a total failure of joint 2 (u = −0.05 N·m) over [3.5, 4.5] s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdi_replay.detect.score import score
from fdi_replay.report.model import ReportInput
from fdi_replay.results import DetectionView, Event, ResidualResult, SchemeOutcome, TrueFault, Truth
from fdi_replay.signals import QualityFinding, Signals

__all__ = ["many_joint_input", "synthetic_input"]


def synthetic_input(
    *,
    duration_s: float = 6.0,
    rate_hz: float = 1000.0,
    joints: tuple[str, str] = ("joint1", "joint2"),
    K: float = 50.0,
    h_fault: float = 0.02,
    log_name: str = "synthetic.mcap",
    meta_extra: dict[str, object] | None = None,
    quality: list[QualityFinding] | None = None,
) -> ReportInput:
    """A :class:`ReportInput` with one adapt-detect outcome and its truth."""
    n = round(duration_s * rate_hz) + 1
    dt = 1.0 / rate_hz
    t_s = np.arange(n, dtype=np.float64) * dt
    t_ns = (1_700_000_000_000_000_000 + np.round(t_s * 1e9)).astype(np.int64)
    u = np.zeros((n, 2))
    u[:, 0] = 0.1 * np.sin(t_s)
    win2 = (t_s >= 3.5) & (t_s < 4.5)
    u[win2, 1] = -0.05
    u_f = np.zeros((n, 2))
    u_f[(t_s >= 3.0) & (t_s < 4.0), 0] = 0.05  # bias: u_f = +b
    u_f[win2, 1] = u[win2, 1]  # total failure: u_f = u
    r = np.zeros((n, 2))
    for k in range(n - 1):  # (5) ṙ = −K r + K u_f, forward Euler
        r[k + 1] = r[k] + dt * K * (u_f[k] - r[k])
    q = np.column_stack([0.3 * np.sin(t_s), 0.1 * np.sin(2 * t_s)])
    qd = np.column_stack([0.3 * np.cos(t_s), 0.2 * np.cos(2 * t_s)])
    meta: dict[str, object] = {
        "path": f"/logs/{log_name}",
        "format": "mcap",
        "position_topic": "/joint_states",
        "command_topic": "/joint_commands",
        "duration_s": float(t_s[-1]),
        "rate_hz": rate_hz,
        "start_ns": int(t_ns[0]),
        "end_ns": int(t_ns[-1]),
        "topics": ["/joint_states", "/joint_commands"],
    }
    meta.update(meta_extra or {})
    signals = Signals(
        t_ns=t_ns, q=q, u=u, joint_names=joints, qd=qd, quality=list(quality or []), meta=meta
    )
    theta = {
        f"{joints[0]}.a4": 0.9 * 0.302 + 0.03 * (1 - np.exp(-t_s)),
        f"{joints[0]}.a5": 0.9 * 0.0602 + 0.005 * (1 - np.exp(-t_s)),
        f"{joints[1]}.a5": 0.9 * 0.0602 + 0.004 * (1 - np.exp(-t_s / 2)),
    }
    theta0 = {k: float(v[0]) for k, v in theta.items()}
    result = ResidualResult(
        scheme="adapt-detect",
        t_s=t_s,
        r=r,
        joint_names=joints,
        theta=theta,
        theta0=theta0,
        settings={"K": K},
    )
    events = []
    for j, (name, kind) in enumerate(zip(joints, ("bias", "total"), strict=True)):
        above = np.abs(r[:, j]) > h_fault
        idx = np.flatnonzero(above)
        if idx.size == 0:
            continue
        a, b = int(idx[0]), int(idx[-1])
        seg = r[a : b + 1, j]
        events.append(
            Event(
                joint=name,
                start_s=float(t_s[a]),
                end_s=float(t_s[b]),
                start_ns=int(t_ns[a]),
                end_ns=int(t_ns[b]),
                peak=float(seg[np.argmax(np.abs(seg))]),
                mean=float(seg.mean()),
                sign=1 if seg.mean() > 0 else -1,
                level="fault",
                kind=kind,  # type: ignore[arg-type]
                fit={"r2": 0.99},
                scheme="adapt-detect",
            )
        )
    h = np.full((n, 2), h_fault)
    detection = DetectionView(
        events=events, threshold_fault=h, threshold_warning=0.5 * h, r_filtered=None
    )
    truth = Truth(
        faults=(
            TrueFault(joints[0], "bias", 3.0, 4.0, {"b": 0.05}),
            TrueFault(joints[1], "total", 3.5, 4.5, {}),
        ),
        raw={"scenario": {"name": "synthetic"}},
    )
    metrics = score(events, truth, joint_names=joints, duration_s=float(t_s[-1]))
    return ReportInput(
        log_path=Path(f"/logs/{log_name}"),
        signals=signals,
        outcomes=[SchemeOutcome(result=result, detection=detection, metrics=metrics)],
        settings={"scheme": ["adapt-detect"], "K": K, "threshold": h_fault},
        truth=truth,
        truth_path=None,
        robot="pendubot",
    )


def many_joint_input(
    n_joints: int = 7,
    *,
    duration_s: float = 4.0,
    rate_hz: float = 500.0,
    name: str = "panda_joint",
    n_params: int = 9,
) -> ReportInput:
    """A :class:`ReportInput` for a robot with many joints (small multiples, legends):
    a bias of +0.5 N·m on the second joint over [1, 2] s, seen by one fault event."""
    n = round(duration_s * rate_hz) + 1
    t_s = np.arange(n, dtype=np.float64) / rate_hz
    t_ns = (1_700_000_000_000_000_000 + np.round(t_s * 1e9)).astype(np.int64)
    joints = tuple(f"{name}{k + 1}" for k in range(n_joints))
    rng = np.random.default_rng(7)
    q = np.sin(t_s[:, None] * (1.0 + np.arange(n_joints)[None, :] * 0.3))
    u = np.cos(t_s[:, None] * (1.0 + np.arange(n_joints)[None, :] * 0.2))
    qd = np.gradient(q, t_s, axis=0)
    r = 0.01 * rng.standard_normal((n, n_joints))
    fault = (t_s >= 1.0) & (t_s < 2.0)
    r[fault, 1] += 0.5
    signals = Signals(
        t_ns=t_ns,
        q=q,
        u=u,
        joint_names=joints,
        qd=qd,
        meta={"path": "/logs/many.mcap", "format": "mcap", "duration_s": float(t_s[-1])},
    )
    theta = {
        f"{j}.p{k}": 1.0 + 0.05 * k * (1 - np.exp(-t_s)) for j in joints for k in range(n_params)
    }
    result = ResidualResult(
        scheme="adapt-detect",
        t_s=t_s,
        r=r,
        joint_names=joints,
        theta=theta,
        theta0={k: 1.0 for k in theta},
    )
    a, b = int(np.flatnonzero(fault)[0]), int(np.flatnonzero(fault)[-1])
    event = Event(
        joint=joints[1],
        start_s=float(t_s[a]),
        end_s=float(t_s[b]),
        start_ns=int(t_ns[a]),
        end_ns=int(t_ns[b]),
        peak=0.52,
        mean=0.5,
        sign=1,
        level="fault",
        kind="bias",
        fit={"b": 0.5, "r2": 0.97},
        scheme="adapt-detect",
    )
    h = np.full((n, n_joints), 0.1)
    detection = DetectionView(events=[event], threshold_fault=h, threshold_warning=0.5 * h)
    truth = Truth(faults=(TrueFault(joints[1], "bias", 1.0, 2.0, {"b": 0.5}),), raw={})
    return ReportInput(
        log_path=Path("/logs/many.mcap"),
        signals=signals,
        outcomes=[SchemeOutcome(result=result, detection=detection)],
        truth=truth,
        robot="many",
    )
