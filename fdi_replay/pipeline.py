"""``analyze_log(path, settings)``: one log from file to events, without any printing.

The CLI (``fdi-replay LOG``), the regression command and the fleet runner all
call this. Stages, each in its own module::

    fdi_replay.io.load_signals          log → Signals (q, u, t_ns, segments, quality)
    fdi_replay.differentiate            q → q̇ (when the reader did not already)
    fdi_replay.observers.run_observer   residuals r(t), estimates θ̂(t) per scheme
    fdi_replay.detect.detect            thresholds → events per joint, fault type
    fdi_replay.detect.score             events vs. truth (when a truth file exists)

Settings for each stage come from :class:`fdi_replay.config.Settings`: the
common options by name, plus the ``[signals]``, ``[observer]`` and ``[detect]``
tables passed through to that stage's settings object.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay import naming
from fdi_replay.config import Settings, to_toml
from fdi_replay.errors import ConfigError, SignalError, UsageError
from fdi_replay.progress import Progress
from fdi_replay.report.model import DetectionView, ReportInput, SchemeOutcome
from fdi_replay.results import Event, Scheme, Truth, load_truth
from fdi_replay.signals import Signals

__all__ = ["AnalysisResult", "analyze_log", "find_truth", "robot_fit_warnings"]

#: a commanded torque this many times off the model's own torque scale (either way)
#: says the robot model is not this log's robot
TORQUE_SCALE_FACTOR = 10.0


@dataclass
class AnalysisResult:
    """Everything one analysis produced; :meth:`report_input` feeds the report."""

    log_path: Path
    signals: Signals
    outcomes: list[SchemeOutcome]
    settings: Settings
    effective: dict[str, Any]
    truth: Truth | None = None
    truth_path: Path | None = None
    robot: str = ""
    detections: dict[str, Any] = field(default_factory=dict)
    #: the analysis as a whole may be meaningless (e.g. the robot does not fit the log)
    warnings: list[str] = field(default_factory=list)

    @property
    def events(self) -> list[Event]:
        """All events of all schemes, in time order."""
        out = [e for o in self.outcomes for e in o.detection.events]
        return sorted(out, key=lambda e: (e.start_s, e.joint))

    @property
    def fault_detected(self) -> bool:
        """Whether any scheme reported a fault-level event."""
        return any(o.fault_events for o in self.outcomes)

    def report_input(self) -> ReportInput:
        """The plain data the report module draws."""
        return ReportInput(
            log_path=self.log_path,
            signals=self.signals,
            outcomes=self.outcomes,
            settings=self.effective,
            truth=self.truth,
            truth_path=self.truth_path,
            robot=self.robot,
            warnings=list(self.warnings),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the ``events.json`` document (events, metrics, settings, quality)."""
        from fdi_replay.report.events_json import events_document

        return events_document(self.report_input())

    def settings_toml(self) -> str:
        """The effective settings as a TOML config that repeats this run."""
        return to_toml(
            self.effective,
            header=f"fdi-replay settings for {self.log_path.name}\n"
            "repeat with: fdi-replay LOG --config THIS_FILE",
        )


def _say(note: str) -> None:
    """A reading note on stderr (until the command line prints them itself)."""
    import sys

    print(f"fdi-replay: {note}", file=sys.stderr)


def find_truth(log_path: Path, explicit: str | None) -> Path | None:
    """``--truth FILE`` if given, else ``<log stem>.truth.json`` beside the log if present."""
    if explicit:
        p = Path(explicit)
        if not p.is_file():
            raise ConfigError(f"--truth {p}: no such file")
        return p
    candidate = naming.truth_path(log_path)
    return candidate if candidate.is_file() else None


def _build(
    cls: Any,
    overrides: Mapping[str, Any],
    extra: Mapping[str, Any],
    table: str,
    defaults: Mapping[str, Any] | None = None,
) -> Any:
    """A stage's settings object: ``defaults`` < the ``[table]`` entries < ``overrides``.

    ``overrides`` are the common options (command line or top-level config keys);
    ``None`` there means "not given". Unknown keys of ``[table]`` are named.
    """
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(extra) - names)
    if unknown:
        raise ConfigError(
            f"[{table}]: unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
        )
    kwargs = {k: v for k, v in (defaults or {}).items() if k in names}
    kwargs.update(extra)
    kwargs.update({k: v for k, v in overrides.items() if k in names and v is not None})
    for k, v in list(kwargs.items()):
        if isinstance(v, list) and k in ("bounds", "calibrate", "joints", "command_joint_order"):
            kwargs[k] = tuple(v)
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ConfigError(f"[{table}]: {err}") from None


def _per_joint(values: tuple[float, ...] | None, joints: tuple[str, ...], option: str) -> Any:
    """One value for all joints → float; one per joint → {joint: value}."""
    if values is None:
        return None
    if len(values) == 1:
        return float(values[0])
    if len(values) != len(joints):
        raise UsageError(
            f"{option}: {len(values)} values given but the robot has {len(joints)} joints "
            f"({', '.join(joints)}); give one value or one per joint"
        )
    return {j: float(v) for j, v in zip(joints, values, strict=True)}


def _settings_dict(obj: Any) -> dict[str, Any]:
    to_dict = getattr(obj, "to_dict", None)
    d: dict[str, Any] = dict(to_dict()) if callable(to_dict) else dataclasses.asdict(obj)
    return d


def analyze_log(
    path: str | Path,
    settings: Settings | None = None,
    *,
    progress_label: str = "replay",
) -> AnalysisResult:
    """Analyse one log with ``settings`` (defaults: adapt-and-detect, Pendubot)."""
    from fdi_replay.detect import (
        DetectSettings,
        detect,
        recommended_observer_settings,
        score,
    )
    from fdi_replay.differentiate import differentiate_signals
    from fdi_replay.io import SignalOptions, load_signals
    from fdi_replay.observers import ObserverSettings, run_observer
    from fdi_replay.robots.loader import load_robot

    settings = (settings or Settings()).validate()
    log_path = Path(path)
    stages = settings.stages

    model = load_robot(settings.robot)
    joints = tuple(model.joint_names)

    # cheap checks first: a bad truth file or option fails before the log is read
    truth_path = find_truth(log_path, settings.truth)
    truth = load_truth(truth_path) if truth_path is not None else None
    joint_map = _joint_map(settings, joints)
    sig_opts = _build(
        SignalOptions,
        {
            "position_topic": settings.position_topic,
            "command_topic": settings.command_topic,
            "joints": joints,
            "joint_map": joint_map or None,
            "time_base": settings.time,
            "start_s": settings.start,
            "end_s": settings.end,
            "rate_hz": settings.rate,
            "strict": settings.strict,
            "msg_dir": settings.msg_dir,
        },
        stages.get("signals", {}),
        "signals",
    )
    if settings.gamma is not None and len(settings.gamma) != 1:
        raise UsageError(
            "--gamma takes one value (Γ_α = Γ_p); give per-parameter gains as "
            "gamma_alpha / gamma_p in the [observer] table of a --config file"
        )
    gamma = None if settings.gamma is None else float(settings.gamma[0])
    profile = getattr(model, "profile", None)
    analysis = dict(profile.analysis) if profile is not None else {}
    K_given = _per_joint(settings.K, joints, "--K")
    if K_given is None and "K" not in stages.get("observer", {}) and "K" in analysis:
        K_given = float(analysis["K"])  # the K the robot's threshold model was fitted with
    obs = _build(
        ObserverSettings,
        {
            "K": K_given,
            "gamma_alpha": gamma,
            "gamma_p": settings.gamma_p if settings.gamma_p is not None else gamma,
            "init_fraction": settings.theta0_scale
            if settings.theta0_scale is not None
            # a robot file may say where its estimates start (an identified model: 1.0)
            else getattr(model, "extras", {}).get("theta0_scale"),
        },
        stages.get("observer", {}),
        "observer",
        # the detection defaults assume these (e.g. a finite-difference interval T)
        defaults=recommended_observer_settings(),
    )
    det_defaults: dict[str, Any] = {}
    if profile is not None and profile.threshold_model:
        det_defaults["profile"] = {j: dict(c) for j, c in profile.threshold_model.items()}
    if "window_s" in analysis:
        det_defaults["window_s"] = float(analysis["window_s"])
    det_settings = _build(
        DetectSettings,
        {
            "threshold": _per_joint(settings.threshold, joints, "--threshold"),
            "calibrate": settings.calibrate,
        },
        stages.get("detect", {}),
        "detect",
        defaults=det_defaults,
    )

    with Progress(1.0, "read", quiet=settings.quiet) as bar:
        signals = load_signals(
            log_path,
            sig_opts,
            on_note=None if settings.quiet else _say,
            on_progress=lambda frac: bar.update(frac - bar.done),
        )
    _check_joints(signals, joints, log_path)
    _check_span(signals, obs, det_settings, log_path)
    _check_rate(signals, obs, joints)
    vel_kw = dict(stages.get("velocity", {}))
    _check_keys(vel_kw, ("method", "window", "order", "cutoff_hz"), "velocity")
    velocity = settings.velocity or str(vel_kw.pop("method", analysis.get("velocity", "backward")))
    if signals.qd is None:
        differentiate_signals(signals, velocity, **vel_kw)
    t_s = signals.t_s

    outcomes: list[SchemeOutcome] = []
    detections: dict[str, Any] = {}
    n = signals.n_samples
    total = float(n * len(settings.scheme))
    qd = signals.qd
    if qd is None:  # pragma: no cover - differentiate_signals always fills it
        raise SignalError(f"{log_path}: no velocities could be estimated")
    # the torque the joints receive in a healthy run: the robot file's actuator model
    # (dead time, lag, offset) applied to the logged command; u_f stays u − applied
    u_used = signals.u
    if profile is not None and profile.actuator is not None:
        from fdi_replay.robots.profile import apply_actuator

        u_used = apply_actuator(t_s, signals.u, profile.actuator, signals.segments)
    with Progress(total, progress_label, quiet=settings.quiet) as bar:
        for scheme in settings.scheme:
            scheme_name: Scheme = scheme  # type: ignore[assignment]
            result = run_observer(
                model,
                t_s,
                signals.q,
                qd,
                u_used,
                scheme=scheme_name,
                settings=obs,
                segments=signals.segments,
                progress=bar,
            )
            det = detect(
                result,
                u_used,
                signals.t_ns,
                det_settings,
                segments=signals.segments,
                actuated=tuple(model.actuated),
                qd=qd,
            )
            detections[scheme] = det
            view = DetectionView.from_detection(det, (n, len(joints)))
            view.events = [
                e if e.scheme else dataclasses.replace(e, scheme=scheme) for e in view.events
            ]
            metrics = (
                score(
                    view.events,
                    truth,
                    joint_names=joints,
                    duration_s=float(t_s[-1]) if n else 0.0,
                )
                if truth is not None
                else None
            )
            outcomes.append(SchemeOutcome(result=result, detection=view, metrics=metrics))

    effective = settings.to_dict()
    effective.pop("stages", None)
    for key in ("signals", "observer", "detect", "velocity"):
        effective.pop(key, None)
    effective["signals"] = _settings_dict(sig_opts)
    effective["observer"] = _settings_dict(obs)
    effective["detect"] = _settings_dict(det_settings)
    effective["velocity"] = {"method": velocity, **vel_kw}
    if profile is not None and profile.actuator is not None:
        effective["actuator"] = profile.actuator.to_dict()
    if truth_path is not None:
        effective["truth"] = str(truth_path)
    return AnalysisResult(
        log_path=log_path,
        signals=signals,
        outcomes=outcomes,
        settings=settings,
        effective=effective,
        truth=truth,
        truth_path=truth_path,
        robot=str(getattr(model, "name", settings.robot)),
        detections=detections,
        warnings=robot_fit_warnings(model, signals, settings.robot, joint_map),
    )


def _joint_map(settings: Settings, joints: tuple[str, ...]) -> dict[str, str]:
    """Model joint → log joint name, from ``--joints`` (in model order) and ``--joint-map``."""
    out: dict[str, str] = {}
    if settings.joints is not None:
        if len(settings.joints) != len(joints):
            raise UsageError(
                f"--joints: {len(settings.joints)} names given but the robot model has "
                f"{len(joints)} joints ({', '.join(joints)}); give one log joint name per "
                "model joint, in model order"
            )
        out.update(zip(joints, settings.joints, strict=True))
    unknown = sorted(set(settings.joint_map) - set(joints))
    if unknown:
        raise UsageError(
            f"--joint-map: {', '.join(unknown)} not a joint of the robot model "
            f"({', '.join(joints)}); write MODEL=LOG pairs"
        )
    out.update(settings.joint_map)
    return out


def _check_keys(given: Mapping[str, Any], known: tuple[str, ...], table: str) -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ConfigError(
            f"[{table}]: unknown setting(s) {', '.join(unknown)}; known: {', '.join(known)}"
        )


def _min_gain(K: Any) -> float:
    values = list(K.values()) if isinstance(K, Mapping) else np.ravel(K).tolist()
    return min(float(v) for v in values)


def _check_span(signals: Signals, obs: Any, det: Any, log_path: Path) -> None:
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


def _check_rate(signals: Signals, obs: Any, joints: tuple[str, ...]) -> None:
    """A rate too slow for the gains K is a data-quality finding (``rate_check``)."""
    from fdi_replay.observers import rate_check
    from fdi_replay.signals import QualityFinding

    check = rate_check(obs.K_vector(joints), joints, signals.t_s)
    if check["message"]:
        n_over = len(check["joints_over"])
        signals.quality.append(QualityFinding("observer_rate", check["message"], count=n_over))


def _check_joints(signals: Signals, joints: tuple[str, ...], log_path: Path) -> None:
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
    model: Any, signals: Signals, robot: str, joint_map: Mapping[str, str]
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
    name = str(getattr(model, "name", robot))
    joints = tuple(getattr(model, "joint_names", ()))
    actuated = tuple(getattr(model, "actuated", (True,) * len(joints)))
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
    if act_idx and u.size and np.all(u[:, act_idx] == 0):
        which = ", ".join(joints[i] for i in act_idx)
        out.append(
            f"the commanded torques of {which} are zero throughout the log: a residual can"
            " only show a fault of a torque that was commanded; check --command-topic"
        )
    gravity = getattr(model, "gravity", None)
    if callable(gravity) and act_idx and u.size:
        try:
            g = np.asarray(gravity(signals.q), dtype=np.float64)
        except (ValueError, TypeError, IndexError):  # pragma: no cover - shape mismatch
            g = np.zeros_like(u)
        # over all driven joints together: a joint whose axis is vertical holds no gravity
        g_scale = float(np.sqrt(np.mean(g[:, act_idx] ** 2)))
        u_scale = float(np.sqrt(np.mean(u[:, act_idx] ** 2)))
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
