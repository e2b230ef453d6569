"""Events of one joint from its threshold intervals: typing, fragments, model mismatch."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.classify import MIN_R2
from fdi_replay.detect.classify_many import classify_many
from fdi_replay.detect.settings import DetectSettings
from fdi_replay.results import FaultKind, JointMismatch

__all__ = ["Found", "JointFit", "candidate", "merge_fragments", "mismatch_of"]

FloatArray = NDArray[np.float64]


@dataclass
class Found:
    """One threshold interval of one joint before it becomes an :class:`Event`."""

    start: int
    stop: int
    fault: bool
    confirm: int
    m: int  # moving-average window [samples] of its segment
    seg_start: int
    seg_stop: int
    tail: int = -1  # end of the samples after it that belong to no other event


@dataclass(frozen=True)
class JointFit:
    """What classifying an interval of one joint needs."""

    t_s: FloatArray
    r: FloatArray
    u: FloatArray
    actuated: bool
    K: float
    settings: DetectSettings

    def classify(self, f: Found) -> tuple[FaultKind, dict[str, float]]:
        """Type and fit of ``f`` on the raw residual from its start, with the detection
        filter repeated inside the fit."""
        return self.classify_all([f])[0]

    def classify_all(self, found: Sequence[Found]) -> list[tuple[FaultKind, dict[str, float]]]:
        """:meth:`classify` of each of ``found``, all in one compiled call."""
        return classify_many(
            self.t_s,
            self.r,
            self.u,
            [(f.start, f.stop, f.m, f.tail if f.tail > f.stop else -1) for f in found],
            actuated=self.actuated,
            K=self.K,
            lowpass_tau_s=self.settings.lowpass_tau_s,
        )


def merge_fragments(
    found: list[Found],
    fits: list[tuple[FaultKind, dict[str, float]]],
    ctx: JointFit,
) -> tuple[list[Found], list[tuple[FaultKind, dict[str, float]]]]:
    """One fault, one event: join an event and the next one on the same joint when they
    are at most ``fragment_gap_s`` apart (same segment), both reached the fault level
    and one fault explains both — the union's fit keeps the first one's type with
    R² ≥ 0.5. A fault that scales
    with u (partial, total, saturation) leaves its threshold wherever u crosses zero."""
    t_s, settings = ctx.t_s, ctx.settings
    if len(found) < 2 or settings.fragment_gap_s <= 0:
        return found, fits
    out_f, out_k = [found[0]], [fits[0]]
    for f, fit in zip(found[1:], fits[1:], strict=True):
        p, pfit = out_f[-1], out_k[-1]
        gap = float(t_s[f.start] - t_s[p.stop - 1])
        typed = pfit[0] != "unknown"
        same = f.seg_start == p.seg_start and gap <= settings.fragment_gap_s
        if p.fault and f.fault and typed and same:
            union = Found(p.start, f.stop, True, p.confirm, p.m, p.seg_start, f.seg_stop, f.tail)
            kind, ufit = ctx.classify(union)
            if kind == pfit[0] and ufit.get("r2", 0.0) >= MIN_R2:
                out_f[-1], out_k[-1] = union, (kind, ufit)
                continue
        out_f.append(f)
        out_k.append(fit)
    return out_f, out_k


_RMS_KEYS = (
    ("bias", "rms_bias"),
    ("partial", "rms_partial"),
    ("total", "rms_total"),
    ("saturation", "rms_saturation"),
)


def candidate(fit: Mapping[str, float]) -> str:
    """The best-fitting type of an event whose fit did not reach the evidence bar."""
    best, low = "", math.inf
    for kind, key in _RMS_KEYS:  # the first of equal ones, in this order
        v = fit.get(key)
        if v is not None and math.isfinite(x := float(v)) and x < low:
            best, low = kind, x
    return best


def mismatch_of(
    joint: str, rf: FloatArray, fraction: float, n_events: int, scheme: str, *, whole: bool
) -> JointMismatch:
    size = float(np.median(rf)) if rf.size else 0.0
    what = "off from the first analysed sample (no fault onset)" + (
        f" and beyond its warning threshold {fraction:.0%} of the time" if whole else ""
    )
    advice = (
        f"the residual of {joint} is {what}, typically {size:+.3g} N·m: the robot model does"
        " not fit this joint, so this is not reported as a fault"
        f" ({n_events} event(s) set aside). Identify the robot from a healthy log"
        " (fdi-replay identify HEALTHY_LOG -o robot.toml) and analyse with --robot robot.toml"
    )
    return JointMismatch(joint=joint, size=size, fraction=fraction, advice=advice, scheme=scheme)
