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

import contextlib
import dataclasses
import itertools
import threading
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from fdi_replay import naming
from fdi_replay.checks import check_joints, check_rate, check_span, robot_fit_warnings
from fdi_replay.config import Settings, to_toml
from fdi_replay.errors import ConfigError, SignalError, UsageError
from fdi_replay.heap import release_free_memory
from fdi_replay.progress import Progress
from fdi_replay.report.model import ReportInput, SchemeDrawing
from fdi_replay.results import DetectionView, Event, Scheme, SchemeOutcome, Truth, load_truth
from fdi_replay.signals import Signals

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

    from fdi_replay.detect import Detection, DetectSettings
    from fdi_replay.io import SignalOptions
    from fdi_replay.observers import ObserverSettings
    from fdi_replay.observers.core import ProgressLike
    from fdi_replay.results import ResidualResult
    from fdi_replay.robots.base import RobotModel
    from fdi_replay.robots.profile import RobotProfile

    _Stage = TypeVar("_Stage", bound=DataclassInstance)

__all__ = ["AnalysisResult", "analyze_log", "find_truth", "joint_map_for"]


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
    detections: dict[str, Detection] = field(default_factory=dict)
    #: per scheme, the HTML's drawing of the series let go (``draw_html=True``)
    drawn: dict[str, SchemeDrawing] = field(default_factory=dict)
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
            drawn=dict(self.drawn),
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
    cls: type[_Stage],
    overrides: Mapping[str, object],
    extra: Mapping[str, object],
    table: str,
    defaults: Mapping[str, object] | None = None,
) -> _Stage:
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


def _per_joint(
    values: tuple[float, ...] | None, joints: tuple[str, ...], option: str
) -> float | dict[str, float] | None:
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


def _settings_dict(obj: SignalOptions | ObserverSettings | DetectSettings) -> dict[str, Any]:
    """A stage's settings as recorded (``to_dict`` where the stage defines one)."""
    from fdi_replay.io import SignalOptions

    if isinstance(obj, SignalOptions):
        return dataclasses.asdict(obj)
    return dict(obj.to_dict())


def _silent(total: float, label: str) -> Progress:
    return Progress(total, label, quiet=True)


def analyze_log(
    path: str | Path,
    settings: Settings | None = None,
    *,
    progress_label: str = "replay",
    on_note: Callable[[str], None] | None = None,
    progress: Callable[[float, str], Progress] | None = None,
    keep_series: bool = True,
    draw_html: bool = False,
    window_ns: tuple[int, int] | None = None,
) -> AnalysisResult:
    """Analyse one log with ``settings`` (defaults: adapt-and-detect, Pendubot).

    ``on_note`` receives the reader's notes on how topics were chosen (the command
    line prints them on stderr); they are also ``topic_choice`` quality findings.
    ``progress(total, label)`` makes the meter each stage advances (the command line
    passes a terminal bar); without it nothing is drawn. ``keep_series=False`` lets each
    scheme's per-sample arrays (r, θ̂, r̄ and the thresholds) go as soon as its events
    are found, so a run of several schemes holds one scheme's arrays at a time: the
    result has the events, metrics, mismatch and settings (``events.json``, the
    summary), not what the HTML or PNG report or an export draws. With ``draw_html`` as
    well, each scheme's part of the HTML page (:func:`fdi_replay.report.html.draw_scheme`)
    is drawn from its arrays before they go, so the HTML report can still be written
    (the PNG figures and the exports cannot).

    A log longer than a piece (``settings.piece``, :mod:`fdi_replay.pieces`) is
    analysed piece by piece, each read as the messages logged in its ``window_ns``,
    and the result holds the pieces' events and a thinned copy of their series."""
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
    joint_map = joint_map_for(settings, joints)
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
    profile = _profile(model)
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
            else _extras(model).get("theta0_scale"),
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

    if window_ns is None:
        from fdi_replay.pieces import analyze_pieces, pieces_for

        pieces = pieces_for(log_path, settings, len(joints))
        if pieces:
            return analyze_pieces(
                log_path, settings, pieces, analyze_log, on_note=on_note, progress=progress,
                progress_label=progress_label, keep_series=keep_series or draw_html,
            )  # fmt: skip
    else:  # one piece: its own window, in log time (the pieces cut the log there)
        sig_opts = dataclasses.replace(sig_opts, start_s=None, end_s=None)
    meter = progress if progress is not None else _silent
    with meter(1.0, "read") as bar:
        signals = load_signals(
            log_path,
            sig_opts,
            on_note=None if settings.quiet else on_note,
            on_progress=lambda frac: bar.update(frac - bar.done),
            window_ns=window_ns,
        )
    # the decoded batches' heap pages, before the long arrays come (as large as q)
    release_free_memory(before=signals.q.nbytes)
    check_joints(signals, joints, log_path)
    check_span(signals, obs, det_settings, log_path)
    check_rate(signals, obs, joints)
    vel_kw = dict(stages.get("velocity", {}))
    _check_keys(vel_kw, ("method", "window", "order", "cutoff_hz"), "velocity")
    velocity = settings.velocity or str(vel_kw.pop("method", analysis.get("velocity", "backward")))
    if signals.qd is None:
        differentiate_signals(signals, velocity, **vel_kw)
    t_s = signals.t_s
    # the differentiation's temporaries (on an hour, about 120 MB)
    release_free_memory(before=signals.q.nbytes)

    outcomes: list[SchemeOutcome] = []
    detections: dict[str, Detection] = {}
    drawn: dict[str, SchemeDrawing] = {}
    drawing = draw_html and not keep_series  # with the series kept, the report draws them
    if drawing:
        from fdi_replay.report.html import draw_parameters, draw_scheme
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
    # what detection computes once per log, kept for the next scheme (with one scheme
    # there is none: its arrays are let go as soon as that scheme is done with them)
    shared: dict[tuple[Any, ...], Any] | None = {} if len(settings.scheme) > 1 else None

    def residuals(scheme: str, bar: ProgressLike) -> ResidualResult:
        scheme_name: Scheme = scheme  # type: ignore[assignment]
        return run_observer(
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

    with (
        meter(total, progress_label) as bar,
        # closed on the way out, so an error or Ctrl-C here stops the observers' thread
        contextlib.closing(residuals_in_turn(residuals, settings.scheme, bar)) as turns,
    ):
        for scheme in settings.scheme:
            # next(), not zip(): zip's tuple would hold the scheme's whole result (θ̂
            # too) until the next scheme's arrives
            computed = next(turns)
            result, parameters = computed, None
            if drawing:
                # θ̂'s charts first, then θ̂ goes: detection does not read it, and beside
                # the next scheme's observers it would be a third scheme's estimates held
                frame = ReportInput(log_path, signals, [], truth=truth, truth_path=truth_path)
                parameters = draw_parameters(frame, computed)
                result = dataclasses.replace(computed, theta={}, theta_t_s=None)
            del computed
            det = detect(
                result,
                u_used,
                signals.t_ns,
                det_settings,
                segments=signals.segments,
                actuated=tuple(model.actuated),
                qd=qd,
                shared=shared,
            )
            # drawn: h_w as its fraction of h_f, made per joint by the drawing
            view = DetectionView.from_detection(
                det,
                (n, len(joints)),
                scheme,
                series=keep_series or drawing,
                # a piece's h_w is made from h_f where the report draws it
                warning=keep_series and window_ns is None,
            )
            if keep_series and window_ns is None:
                detections[scheme] = det
            del det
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
            outcome = SchemeOutcome(result=result, detection=view, metrics=metrics)
            if drawing:
                drawn[scheme] = draw_scheme(
                    ReportInput(log_path, signals, [outcome], truth=truth, truth_path=truth_path),
                    outcome,
                    parameters,
                )
            if not keep_series:  # the events and the mismatch only: the arrays go
                outcome = SchemeOutcome(
                    result=dataclasses.replace(
                        result, r=result.r[:0].copy(), theta={}, theta_t_s=None
                    ),
                    detection=DetectionView(events=view.events, mismatch=view.mismatch),
                    metrics=metrics,
                )
            del result, view
            release_free_memory(before=signals.q.nbytes)  # detection's, before the next
            outcomes.append(outcome)
            del outcome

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
        robot=model.name,
        detections=detections,
        drawn=drawn,
        warnings=robot_fit_warnings(model, signals, settings.robot, joint_map),
    )


class _CallerStoppedError(Exception):
    """Raised in the observer thread once the caller has stopped."""


class _StopAware:
    """A progress meter that stops an observer at its next block once ``stop`` is set."""

    def __init__(self, bar: ProgressLike, stop: threading.Event) -> None:
        self.bar = bar
        self.stop = stop

    def update(self, advance: float = 1.0) -> None:
        if self.stop.is_set():
            raise _CallerStoppedError
        self.bar.update(advance)


def residuals_in_turn(
    run: Callable[[str, ProgressLike], ResidualResult],
    schemes: Sequence[str],
    bar: ProgressLike,
) -> Generator[ResidualResult, None, None]:
    """``run(scheme, bar)`` for each scheme, in order. With several schemes the
    observers run one after the other in a worker thread (the compiled kernel releases
    the GIL), so the caller detects on one scheme while the next one's residuals are
    computed, and no further: at most two schemes' residuals are held at once (the one
    the caller has and the next). Only the worker advances ``bar``. When the caller
    stops (an error, an interrupt, or it leaves the loop), the worker stops at its next
    block."""
    if len(schemes) == 1:
        yield run(schemes[0], bar)
        return
    from concurrent.futures import ThreadPoolExecutor

    stop = threading.Event()
    meter = _StopAware(bar, stop)
    with ThreadPoolExecutor(1, thread_name_prefix="observers") as pool:
        later = iter(schemes)
        pending = [pool.submit(run, next(later), meter)]
        try:
            while pending:
                # taken off the list first, and handed on from a list, not a name: a
                # result the caller lets go (or part of it) is not kept by this frame
                ready = [pending.pop(0).result()]
                # the next scheme is computed while the caller detects on this one
                pending.extend(
                    pool.submit(run, scheme, meter) for scheme in itertools.islice(later, 1)
                )
                yield ready.pop()
        finally:
            stop.set()
            for future in pending:
                future.cancel()


def _profile(model: RobotModel) -> RobotProfile | None:
    """The identified profile (actuator, threshold model) of a robot file, if any."""
    from fdi_replay.robots.planar2r import PlanarTwoR

    return model.profile if isinstance(model, PlanarTwoR) else None


def _extras(model: RobotModel) -> dict[str, float]:
    """A robot file's extra analysis values (e.g. ``theta0_scale``), if any."""
    from fdi_replay.robots.planar2r import PlanarTwoR

    return model.extras if isinstance(model, PlanarTwoR) else {}


def joint_map_for(settings: Settings, joints: tuple[str, ...]) -> dict[str, str]:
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
