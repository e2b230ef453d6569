"""Identify the robot from healthy logs (``fdi-replay identify``, :mod:`fdi_replay.cli.identify`).

Least squares on the momentum form of the dynamics, no accelerations (the method
is documented in :mod:`fdi_replay.identify.core`). The output is a robot file the
other commands take (``fdi-replay LOG --robot my_robot.toml``); ``--report DIR``
adds an HTML page with the fit and the coefficients against the prior.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from fdi_replay.identify.profile import LogData, Profile, ProfileSettings
    from fdi_replay.io import SignalOptions

__all__ = [
    "Identification",
    "IdentifySettings",
    "build_equations",
    "identified_model",
    "identify_arrays",
    "identify_signals",
    "load_prior",
    "parameter_names",
    "profile_logs",
    "robot_toml",
    "smooth_velocity",
    "write_profile",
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


def profile_logs(
    paths: Sequence[str],
    prior: RobotModel,
    settings: ProfileSettings,
    options: SignalOptions,
    *,
    on_note: Callable[[str], None] | None = None,
) -> tuple[Profile, list[LogData]]:
    """One profile (:mod:`fdi_replay.identify.profile`) from healthy logs; also the logs'
    data. ``on_note`` receives the readers' notes on how topics were chosen."""
    from fdi_replay.differentiate import differentiate_signals
    from fdi_replay.identify.profile import LogData, identify_profile
    from fdi_replay.io import load_signals
    from fdi_replay.robots.planar2r import PlanarTwoR

    if not isinstance(prior, PlanarTwoR):
        raise ModelError(f"identify: a profile needs a planar 2R prior, not {prior.name}")
    logs = []
    for path in paths:
        sig = load_signals(path, options, on_note=on_note)
        differentiate_signals(sig, settings.velocity)
        if sig.qd is None:  # pragma: no cover - differentiate_signals fills it
            raise ModelError(f"{path}: no velocities could be estimated")
        logs.append(LogData(Path(path).name, sig.t_s, sig.q, sig.qd, sig.u, sig.segments))
    return identify_profile(logs, prior, settings), logs


def write_profile(out: Path, profile: Profile, provenance: dict[str, str]) -> None:
    """Write ``profile`` as a robot file (checked to load back first; temp file, then rename)."""
    from fdi_replay.atomic import atomic_write_text
    from fdi_replay.identify.profile import profile_toml
    from fdi_replay.robots.loader import parse_robot

    text = profile_toml(profile, name=out.stem or "robot", provenance=provenance)
    parse_robot(text, source=str(out))  # what is written loads back
    atomic_write_text(out, text)
