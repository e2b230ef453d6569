"""Checks of a log against the analysis before the residuals run, and warnings after.

* :func:`check_joints`, :func:`check_span`, :func:`check_rate` — refuse what cannot be
  analysed (one clear error) or record a quality finding;
* :func:`robot_fit_warnings` — why the robot model may not be this log's robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fdi_replay.errors import SignalError, UsageError
from fdi_replay.signals import Signals

if TYPE_CHECKING:
    from fdi_replay.detect import DetectSettings
    from fdi_replay.observers import ObserverSettings
    from fdi_replay.observers.settings import Gain
    from fdi_replay.robots.base import RobotModel

__all__ = ["TORQUE_SCALE_FACTOR", "check_joints", "check_rate", "check_span", "robot_fit_warnings"]

#: a commanded torque this many times off the model's own torque scale (either way)
#: says the robot model is not this log's robot
TORQUE_SCALE_FACTOR = 10.0
#: samples the torque-scale check compares at most (evenly spaced over the log): an RMS
#: to within a few per cent, for a factor of 10, without a 7-joint arm's g(q) costing
#: half a second (about 30 µs a sample)
_SCALE_SAMPLES = 1 << 12


def _min_gain(K: Gain) -> float:
    values = list(K.values()) if isinstance(K, Mapping) else np.ravel(K).tolist()
    return min(float(v) for v in values)


def check_span(
    signals: Signals, obs: ObserverSettings, det: DetectSettings, log_path: Path
) -> None:
    """Refuse a log too short to detect anything; report segments that are.

    No event starts within ``blank_s`` of a segment start, the residual needs 3/K
    to reach 95 % of a step fault (ṙ = K (u_f − r), from (4)-(5)), and an event
    needs ``min_duration_s`` above threshold: a segment shorter than
    max(blank_s, 3/K) + min_duration_s can only ever say "no fault".
    """
    need = max(float(det.blank_s), 3.0 / _min_gain(obs.K)) + float(det.min_duration_s)
    t = signals.t_s
    spans = [float(t[b - 1] - t[a]) for a, b in signals.segments if b > a]
    longest = max(spans, default=0.0)
    why = (
        f"the residual generators and detection need more than {need:.3f} s of one "
        f"segment (start-up blanking {float(det.blank_s):g} s or 3/K, plus the minimum "
        f"event duration {float(det.min_duration_s):g} s)"
    )
    if longest <= need:
        where = " (longest segment between gaps)" if len(spans) > 1 else ""
        dropped = [f.message for f in signals.quality if f.drops_samples]
        also = f" ({dropped[0]})" if dropped else ""
        raise SignalError(
            f"{log_path}: only {signals.n_samples} usable samples spanning {longest:.3f} s"
            f"{where}{also}; {why}; analyse a longer log"
        )
    short = [k for k, span in enumerate(spans) if span <= need]
    if short:
        from fdi_replay.signals import QualityFinding

        a, b = signals.segments[short[0]]
        signals.quality.append(
            QualityFinding(
                "short_segment",
                f"{len(short)} of {len(spans)} segments are too short to show a fault; "
                f"{why}; no events can be found there",
                float(t[a]),
                float(t[b - 1]),
                len(short),
            )
        )


def check_rate(signals: Signals, obs: ObserverSettings, joints: tuple[str, ...]) -> None:
    """A rate too slow for the gains K is a data-quality finding (``rate_check``)."""
    from fdi_replay.observers import rate_check
    from fdi_replay.signals import QualityFinding

    check = rate_check(obs.K_vector(joints), joints, signals.t_s)
    if check["message"]:
        n_over = len(check["joints_over"])
        signals.quality.append(QualityFinding("observer_rate", check["message"], count=n_over))


def check_joints(signals: Signals, joints: tuple[str, ...], log_path: Path) -> None:
    got = tuple(signals.joint_names)
    if got != joints:
        raise UsageError(
            f"{log_path}: the signals' joints ({', '.join(got)}) do not match the robot "
            f"model's ({', '.join(joints)}); use --joint-map LOG=MODEL"
        )
    if signals.q.shape != signals.u.shape or signals.q.shape[1] != len(joints):
        raise UsageError(f"{log_path}: positions and commands have different shapes")
    if not np.all(np.isfinite(signals.t_ns)):
        raise UsageError(f"{log_path}: non-finite time stamps")


def robot_fit_warnings(
    model: RobotModel, signals: Signals, robot: str, joint_map: Mapping[str, str]
) -> list[str]:
    """Why the robot model may not be this log's robot — names, torques, scale.

    * a built-in robot (``pendubot``, …) run on log joints of other names (mapped with
      ``--joints``/``--joint-map``): its parameters describe that robot only;
    * every actuated joint's command is zero throughout: nothing could ever show;
    * the commands' scale is more than :data:`TORQUE_SCALE_FACTOR` times off the
      model's gravity torque scale over the log's own positions (either way).
    """
    from fdi_replay.robots.loader import builtin_robots

    out: list[str] = []
    name = model.name
    joints = tuple(model.joint_names)
    actuated = tuple(model.actuated)
    if robot in builtin_robots():
        foreign = {m: j for m, j in joint_map.items() if j != m}
        if foreign:
            pairs = ", ".join(f"{m}={j}" for m, j in foreign.items())
            out.append(
                f"the built-in robot model {name!r} is analysing log joints that are not its"
                f" own ({pairs}); its parameters describe that robot only, so the residuals"
                " and events here say nothing about this one: give --robot FILE (a robot"
                " TOML, a URDF, or a profile from fdi-replay identify)"
            )
    u = np.asarray(signals.u, dtype=np.float64)
    act_idx = [i for i, a in enumerate(actuated) if a and i < u.shape[1]]
    # column by column: u[:, act_idx] would copy the whole log's commands
    if act_idx and u.size and not any(np.any(u[:, i]) for i in act_idx):
        which = ", ".join(joints[i] for i in act_idx)
        out.append(
            f"the commanded torques of {which} are zero throughout the log: a residual can"
            " only show a fault of a torque that was commanded; check --command-topic"
        )
    from fdi_replay.robots.base import DynamicsModel

    if isinstance(model, DynamicsModel) and act_idx and u.size:
        # a scale: evenly spaced samples, at most _SCALE_SAMPLES of them, tell it as well
        # as every sample
        step = max(1, -(-u.shape[0] // _SCALE_SAMPLES))
        us = u[::step]
        try:
            g = np.asarray(model.gravity(signals.q[::step]), dtype=np.float64)
        except (ValueError, TypeError, IndexError):  # pragma: no cover - shape mismatch
            g = np.zeros_like(us)
        # over all driven joints together: a joint whose axis is vertical holds no gravity
        g_scale = float(np.sqrt(np.mean(g[:, act_idx] ** 2)))
        u_scale = float(np.sqrt(np.mean(us[:, act_idx] ** 2)))
        if g_scale > 0 and u_scale > 0:
            ratio = u_scale / g_scale
            if ratio > TORQUE_SCALE_FACTOR or ratio < 1.0 / TORQUE_SCALE_FACTOR:
                out.append(
                    f"the log's commanded torques (RMS {u_scale:.3g} N·m over the driven"
                    f" joints) are {ratio:.3g} times the robot model's gravity torques over the"
                    f" same positions (RMS {g_scale:.3g} N·m): the model {name!r} does not look"
                    " like this robot; identify it from a healthy log (fdi-replay identify)"
                )
    return out
