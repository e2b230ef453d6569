"""Detection settings: thresholds, hysteresis, minimum duration, filtering, blanking.

All torques are N·m, all times seconds. Per-joint values are given as a scalar
(same for every joint) or a mapping from joint name to value (joints are mapped
by name, never by order).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal, get_args

from fdi_replay.errors import UsageError

__all__ = [
    "DEFAULTS",
    "NOMINAL_DEFAULTS",
    "DetectSettings",
    "ThresholdMode",
    "defaults_for",
    "per_joint",
]

ThresholdMode = Literal["fixed", "calibrated", "adaptive"]
_MODES: tuple[str, ...] = get_args(ThresholdMode)

PerJoint = float | Mapping[str, float]


@dataclass(frozen=True)
class DetectSettings:
    """How residuals become events.

    Thresholds (per joint, ``h_f`` is the fault level, ``h_w = warning_fraction·h_f``):

    * ``threshold = None`` (default) — thresholds that fit the robot and the log, in
      this order of precedence: a calibration source (below); a threshold model from
      identification (``profile``, per joint ``h = c0 + c_qd·|q̇| + c_qdd·|q̈| +
      c_u·|u| + c_du·|Δu| + c_qddh·|q̈|·h``, fitted on healthy logs to a false-alarm target by
      ``fdi-replay identify``); otherwise the log's own residual:
      ``h_∞ = max(floor, noise_k·σ̂_fast, slow_k·σ̂)`` with robust scales (1.4826 ·
      MAD) of the filtered residual r̄ over the unblanked samples — σ̂_fast of its
      sample-to-sample noise (differences one filter window apart, /√2), σ̂ of r̄
      itself, which holds the slow model error; a fault covering less than half of
      the log inflates neither (:func:`fdi_replay.detect.thresholds.noise_scales`).
      ``noise_k = 4.5``: a Gaussian noise exceeds it once in 3·10⁵ independent
      samples (one filter window each), under one false alarm per hour for a 40 ms
      window; ``slow_k = 2.5`` over the slow error's robust scale, whose
      distribution is bounded rather than Gaussian (on the simulated fault-free
      Pendubot logs the 99.9 % quantile of |r̄| is 2–3 σ̂). ``floor`` ``None`` (default) is
      1 % of the joint's torque scale (RMS of its commanded torque; of the largest
      joint's for a passive one), so a noiseless log does not get a zero threshold.
    * ``"fixed"``: ``h_f = threshold``.
    * ``"calibrated"``: ``h_f = max(floor, margin · E)``, with ``E`` the envelope
      (max |r̄|, r̄ the filtered residual) over the ``calibrate`` window of this log,
      or ``envelope[joint]`` computed from a separate fault-free log
      (:func:`fdi_replay.detect.envelope`).
    * ``"adaptive"`` (default): thresholds that follow adaptation,
      ``h_f(t) = h_∞ · (1 + (adapt_gain − 1) · w(t)) + uncertainty · w_ε(t) · |ū − r̄|``.
      ``h_∞`` is the calibrated level when a calibration source is given and
      ``threshold`` otherwise. ``w(t) = exp(−(t − t_b)/adapt_tau_s)`` after the
      blanking time ``t_b`` (1 before): the start-up transient of r(0) = 0 and of the
      first adaptation is allowed ``adapt_gain`` times the threshold, tightening to
      ``h_∞``. The second term is the model-uncertainty margin: with estimates off by
      a relative ε, the fault-free residual at quasi-steady state is
      r ≈ −(Y_α θ̃_α + Ẏ_p θ̃_p) ≈ ε × the applied torque (from (8)); the applied torque
      is estimated as ū − r̄ (r estimates u_f by (5)) and is 0 on a passive joint.
      ``uncertainty`` ``None`` (default) is resolved from where the estimates start:
      ε = 1.5·|1 − init_fraction| for the adaptive schemes (0.15 at the paper's
      θ̂(0) = 0.9·θ; 0 when they start at an identified model), 0 for the nominal
      scheme, which assumes its model exact (a real model's error is in σ̂ or the
      profile instead). It tightens with ``w_ε(t) = exp(−(t − t_b)/uncertainty_tau_s)``; the default
      ``inf`` keeps it, since with Γ = 0.01 the estimates converge over minutes, not
      within a log of seconds. Set ``uncertainty=0`` for a pure schedule.

    Events: a joint enters an event when |r̄| > h_w and leaves it when
    |r̄| < ``release_fraction``·h_w (hysteresis); the event reaches level ``"fault"``
    when |r̄| stays above h_f (with the same hysteresis) for ``min_duration_s``.
    Excursions shorter than ``min_duration_s`` are not events. Events on one joint
    separated by at most ``merge_gap_s`` are merged (a noisy onset is one event).

    Filtering of the residual before thresholding (each stage off when 0):
    a causal moving average over ``window_s`` (rounded to whole samples — backward
    differences of quantized positions telescope under it, so the velocity
    quantization noise in K·p̂ shrinks as 1/window; lag: group delay ``window_s/2``,
    a step is fully through after ``window_s``), then a first-order low-pass with
    time constant ``lowpass_tau_s`` (lag ≈ ``lowpass_tau_s``). Both restart at each
    segment. Default ``None``: 40 ms (20 ms group delay) for the adaptive schemes and
    20 ms (10 ms) for the nominal one, resolved by :meth:`for_scheme`.

    Baseline (``baseline_tau_s`` > 0): the events are found on r̄ − b, with b(t) the
    residual's slow level — a first-order follower of r̄ (time constant
    ``baseline_tau_s``) started at 0 after the blanking and held while the joint is
    beyond its warning level (:func:`fdi_replay.detect.thresholds.track_baseline`).
    Under adaptation the fault-free residual sits at the slowly moving
    −(Y_α θ̃_α + Ẏ_p θ̃_p) of (8); following it measures that level instead of bounding
    it with the uncertainty margin, which then decays with ``baseline_tau_s``/2 (it
    covers the estimates' start error until the follower has it). Default: 2 s for the
    adaptive schemes, off for the nominal one. A fault is measured from the level
    before it, and held, so it is never absorbed; a residual off from the start is
    still seen (b starts at 0).

    Blanking: no event starts within ``blank_s`` of the start of each segment, while
    the observer (r(0) = 0, integral started at p̂(0)) and the filters start up.
    """

    mode: ThresholdMode | Mapping[str, ThresholdMode] = "adaptive"
    threshold: PerJoint | None = None
    warning_fraction: float = 0.5
    release_fraction: float = 0.5
    min_duration_s: float = 0.005
    merge_gap_s: float = 0.02
    window_s: float | None = None
    lowpass_tau_s: float = 0.0
    blank_s: float = 0.1
    calibrate: tuple[float, float] | None = None
    envelope: Mapping[str, float] | None = None
    margin: float = 2.0
    floor: PerJoint | None = None
    adapt_gain: float = 2.0
    adapt_tau_s: float = 1.0
    uncertainty: float | None = None
    uncertainty_tau_s: float = math.inf
    noise_k: float = 4.5
    slow_k: float = 2.5
    profile: Mapping[str, Mapping[str, float]] | None = None
    fragment_gap_s: float = 0.5
    baseline_tau_s: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Raise :class:`UsageError` with one line naming the bad setting."""
        modes = self.mode.values() if isinstance(self.mode, Mapping) else [self.mode]
        for m in modes:
            if m not in _MODES:
                raise UsageError(
                    f"detection: threshold mode {m!r} is not one of {', '.join(_MODES)}"
                )
        if self.threshold is not None:
            _check_per_joint("threshold", self.threshold, positive=True)
        if self.floor is not None:
            _check_per_joint("floor", self.floor, positive=False)
        _check_range("warning_fraction", self.warning_fraction, 0.0, 1.0, lo_open=True)
        _check_range("release_fraction", self.release_fraction, 0.0, 1.0)
        for name in ("min_duration_s", "merge_gap_s", "window_s", "lowpass_tau_s", "blank_s"):
            if getattr(self, name) is not None:
                _check_nonneg(name, getattr(self, name))
        if self.uncertainty is not None:
            _check_nonneg("uncertainty", self.uncertainty)
        for name in ("noise_k", "slow_k"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise UsageError(f"detection: {name} must be > 0, got {v}")
        _check_nonneg("fragment_gap_s", self.fragment_gap_s)
        if self.baseline_tau_s is not None:
            _check_nonneg("baseline_tau_s", self.baseline_tau_s)
        if self.profile is not None:
            for joint, coeffs in self.profile.items():
                for key, v in dict(coeffs).items():
                    if key not in PROFILE_TERMS or not (math.isfinite(float(v)) and float(v) >= 0):
                        raise UsageError(
                            f"detection: threshold model of joint {joint}: {key} = {v} must be"
                            f" one of {', '.join(PROFILE_TERMS)} and >= 0"
                        )
        if not (self.uncertainty_tau_s > 0):
            raise UsageError(
                f"detection: uncertainty_tau_s must be > 0 s, got {self.uncertainty_tau_s}"
            )
        if not (math.isfinite(self.margin) and self.margin > 0):
            raise UsageError(f"detection: margin must be > 0, got {self.margin}")
        if not (math.isfinite(self.adapt_gain) and self.adapt_gain >= 1.0):
            raise UsageError(f"detection: adapt_gain must be >= 1, got {self.adapt_gain}")
        if not (math.isfinite(self.adapt_tau_s) and self.adapt_tau_s > 0):
            raise UsageError(f"detection: adapt_tau_s must be > 0 s, got {self.adapt_tau_s}")
        if self.calibrate is not None:
            if len(self.calibrate) != 2:
                raise UsageError("detection: calibrate must be a (start_s, end_s) window")
            a, b = (float(x) for x in self.calibrate)
            if not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b <= a:
                raise UsageError(
                    f"detection: calibration window {a}:{b} s must satisfy 0 <= start < end"
                )
        if self.envelope is not None:
            for joint, v in self.envelope.items():
                if not (math.isfinite(float(v)) and float(v) >= 0):
                    raise UsageError(
                        f"detection: envelope of joint {joint} must be >= 0 N·m, got {v}"
                    )

    # --------------------------------------------------------------- accessors
    def mode_of(self, joint: str) -> ThresholdMode:
        """Threshold mode of ``joint`` (default ``"fixed"`` when a mapping omits it)."""
        if isinstance(self.mode, Mapping):
            return self.mode.get(joint, "fixed")
        return self.mode

    def needs_calibration(self, joint: str) -> bool:
        """Whether ``joint`` has a calibration source (window or external envelope)."""
        return self.calibrate is not None or (self.envelope is not None and joint in self.envelope)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every setting (what the report records)."""
        d = asdict(self)
        if d["profile"] is not None:
            d["profile"] = {j: dict(v) for j, v in dict(d["profile"]).items()}
        for key in ("mode", "threshold", "floor", "envelope", "extra"):
            if isinstance(d[key], Mapping):
                d[key] = dict(d[key])
        if d["calibrate"] is not None:
            d["calibrate"] = [float(x) for x in d["calibrate"]]
        return d

    def for_scheme(self, scheme: str) -> DetectSettings:
        """These settings with ``window_s=None`` resolved for ``scheme``: 20 ms for the
        nominal scheme (exact model, the residual is only quantization noise), 40 ms for
        the adaptive ones (the adaptation adds its own ripple); ``baseline_tau_s=None``:
        0 (off) for the nominal scheme, :data:`ADAPTIVE_BASELINE_S` for the adaptive ones."""
        out = self
        if self.window_s is None:
            out = replace(
                out, window_s=NOMINAL_WINDOW_S if scheme == "nominal" else ADAPTIVE_WINDOW_S
            )
        if self.baseline_tau_s is None:
            out = replace(out, baseline_tau_s=0.0 if scheme == "nominal" else ADAPTIVE_BASELINE_S)
        return out

    def with_changes(self, **changes: Any) -> DetectSettings:
        """A copy with some settings changed (validated)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        unknown = set(changes) - set(d)
        if unknown:
            raise UsageError(f"detection: unknown setting(s) {', '.join(sorted(unknown))}")
        d.update(changes)
        return DetectSettings(**d)


def per_joint(value: PerJoint, joints: Sequence[str], what: str) -> list[float]:
    """Resolve a scalar-or-mapping setting to one float per joint (by name)."""
    if isinstance(value, Mapping):
        missing = [j for j in joints if j not in value]
        if missing:
            raise UsageError(
                f"detection: {what} not given for joint(s) {', '.join(missing)}; "
                "give a value for every joint or a single number"
            )
        return [float(value[j]) for j in joints]
    return [float(value)] * len(joints)


def _check_per_joint(name: str, value: PerJoint, *, positive: bool) -> None:
    items = value.items() if isinstance(value, Mapping) else [("", value)]
    for joint, v in items:
        try:
            x = float(v)
        except (TypeError, ValueError) as err:
            raise UsageError(f"detection: {name} {v!r} is not a number") from err
        where = f" of joint {joint}" if joint else ""
        if not math.isfinite(x) or x < 0 or (positive and x == 0):
            bound = "> 0" if positive else ">= 0"
            raise UsageError(f"detection: {name}{where} must be {bound} N·m, got {v}")


def _check_nonneg(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise UsageError(f"detection: {name} must be >= 0, got {value}")


def _check_range(name: str, value: float, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise UsageError(f"detection: {name} must be in {left}{lo}, {hi}], got {value}")


#: The tool's defaults (see :class:`DetectSettings` for the rules and their lags),
#: tuned on the simulated Pendubot experiments (2^13-count encoder, backward
#: differences at 1 kHz) with the adaptive schemes run at T_fd = 0.2 s.
#: moving-average windows of ``window_s=None`` (the default), by scheme
NOMINAL_WINDOW_S = 0.02
ADAPTIVE_WINDOW_S = 0.04
#: the adaptive schemes' baseline follower (``baseline_tau_s``) [s]
ADAPTIVE_BASELINE_S = 2.0

DEFAULTS = DetectSettings()

#: For the nominal scheme (exact model, no adaptation): the residual holds only the
#: differenced quantization noise, so a shorter window (lag 10 ms) and a lower
#: threshold keep delays within 50 ms.
NOMINAL_DEFAULTS = DetectSettings(window_s=NOMINAL_WINDOW_S, baseline_tau_s=0.0)

#: the terms of a threshold model (``profile``): a constant and what makes the model
#: error grow — speed, acceleration, commanded torque and its change over the filter
PROFILE_TERMS = ("c0", "c_qd", "c_qdd", "c_u", "c_du", "c_qddh")


def defaults_for(scheme: str) -> DetectSettings:
    """Default settings for a scheme: :data:`NOMINAL_DEFAULTS` or :data:`DEFAULTS`."""
    return NOMINAL_DEFAULTS if scheme == "nominal" else DEFAULTS.for_scheme(scheme)
