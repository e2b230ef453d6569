"""Identify the robot from healthy logs (``fdi-replay identify``, :mod:`fdi_replay.cli.identify`).

Least squares on the momentum form of the dynamics, no accelerations (the method
is documented in :mod:`fdi_replay.identify.core`). The output is a robot file the
other commands take (``fdi-replay LOG --robot my_robot.toml``); ``--report DIR``
adds an HTML page with the fit and the coefficients against the prior.
"""

from __future__ import annotations

from fdi_replay.errors import ModelError
from fdi_replay.identify.core import (
    Identification,
    IdentifySettings,
    build_equations,
    identify_arrays,
    parameter_names,
    smooth_velocity,
)
from fdi_replay.identify.robotfile import identified_model, robot_toml, write_robot_file
from fdi_replay.robots.base import RobotModel
from fdi_replay.signals import Signals

__all__ = [
    "Identification",
    "IdentifySettings",
    "build_equations",
    "identified_model",
    "identify_arrays",
    "identify_signals",
    "load_prior",
    "parameter_names",
    "robot_toml",
    "smooth_velocity",
    "write_robot_file",
]


def load_prior(spec: str) -> RobotModel:
    """The prior model: a built-in robot name (``pendubot``) or a robot TOML file."""
    from fdi_replay.robots.loader import load_robot

    model: RobotModel = load_robot(spec)
    return model


def _joint_index(model: RobotModel, signals: Signals) -> list[int]:
    idx = []
    for name in model.joint_names:
        if name not in signals.joint_names:
            msg = (
                f"identify: joint {name!r} of robot {model.name} is not in the log"
                f" (log joints: {', '.join(signals.joint_names)}); map the joints or pick"
                " another --robot"
            )
            raise ModelError(msg)
        idx.append(signals.joint_names.index(name))
    return idx


def identify_signals(
    model: RobotModel, signals: Signals, settings: IdentifySettings | None = None
) -> Identification:
    """Identify from aligned :class:`Signals`, joints matched to the model by name."""
    idx = _joint_index(model, signals)
    s = settings or IdentifySettings()
    qd = signals.qd[:, idx] if signals.qd is not None else None
    result = identify_arrays(
        model,
        signals.t_s,
        signals.q[:, idx],
        signals.u[:, idx],
        qd=qd,
        segments=signals.segments,
        settings=s,
    )
    t = signals.t_s
    result.provenance.update(
        {
            "samples": int(signals.n_samples),
            "log_duration_s": float(t[-1] - t[0]) if t.size else 0.0,
            "rate_hz": float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 else 0.0,
            "segments": len(signals.segments),
            "joints": list(model.joint_names),
            "prior_model": model.name,
            "format": str(signals.meta.get("format", "")),
            "position_topic": str(signals.meta.get("position_topic", "")),
            "command_topic": str(signals.meta.get("command_topic", "")),
            "quality_findings": len(signals.quality),
        }
    )
    return result
