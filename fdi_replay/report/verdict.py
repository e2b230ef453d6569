"""The report's answer: one verdict per joint, read from a :class:`ReportInput`.

A joint is

* ``model mismatch`` when detection listed it in ``DetectionView.mismatch`` (its
  residual is off from the start: the model does not fit, so its events say
  nothing about faults);
* ``fault`` when the primary scheme has a fault-level event on it;
* ``not analysed`` when no scheme has a finite residual for it;
* ``healthy`` otherwise (warning-level events are counted, not a fault).

The primary scheme is adapt-and-detect when it was run (:attr:`ReportInput.primary`);
the other schemes' first faults are listed beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fdi_replay.report.model import ReportInput
from fdi_replay.results import Event, JointMismatch, SchemeOutcome

__all__ = ["VERDICTS", "JointVerdict", "evidence", "finite_residual", "joint_verdicts"]

#: verdict names, in the order of severity the report sorts by
VERDICTS = ("fault", "model mismatch", "not analysed", "healthy")


@dataclass(frozen=True)
class JointVerdict:
    """The verdict on one joint and what it rests on."""

    joint: str
    verdict: str
    scheme: str
    first: Event | None = None
    n_faults: int = 0
    n_warnings: int = 0
    mismatch: JointMismatch | None = None
    #: other schemes' first fault event on this joint, by scheme
    others: dict[str, Event | None] = field(default_factory=dict)


def finite_residual(outcome: SchemeOutcome, joint: str) -> bool:
    """Whether ``joint``'s residual in ``outcome`` has a finite sample."""
    names = list(outcome.result.joint_names)
    if joint not in names:
        return False
    r = np.asarray(outcome.result.r)
    if r.ndim != 2 or r.shape[0] == 0:
        return False
    col = r[:, names.index(joint)]
    # block by block, from the start: a residual is finite from its first samples on, so
    # an hour's column (29 MB, strided) is rarely read beyond the first block
    step = 1 << 14
    return any(bool(np.isfinite(col[k : k + step]).any()) for k in range(0, col.shape[0], step))


def _mismatch(outcome: SchemeOutcome, joint: str) -> JointMismatch | None:
    for m in outcome.detection.mismatch:
        if m.joint == joint:
            return m
    return None


def joint_verdicts(data: ReportInput) -> list[JointVerdict]:
    """One verdict per joint of ``data``, in model order."""
    if not data.outcomes:
        return [JointVerdict(j, "not analysed", "") for j in data.joint_names]
    primary = data.primary
    out: list[JointVerdict] = []
    for joint in data.joint_names:
        evs = sorted(
            (e for e in primary.detection.events if e.joint == joint), key=lambda e: e.start_s
        )
        faults = [e for e in evs if e.level == "fault"]
        warnings = [e for e in evs if e.level != "fault"]
        others: dict[str, Event | None] = {}
        for o in data.outcomes:
            if o is primary:
                continue
            of = sorted((e for e in o.fault_events if e.joint == joint), key=lambda e: e.start_s)
            others[o.scheme] = of[0] if of else None
        mismatch = _mismatch(primary, joint) or next(
            (m for o in data.outcomes if (m := _mismatch(o, joint)) is not None), None
        )
        if mismatch is not None:
            verdict = "model mismatch"
        elif faults:
            verdict = "fault"
        elif not any(
            joint in data.drawn[o.scheme].finite
            if o.scheme in data.drawn
            else finite_residual(o, joint)
            for o in data.outcomes
        ):
            verdict = "not analysed"
        else:
            verdict = "healthy"
        out.append(
            JointVerdict(
                joint=joint,
                verdict=verdict,
                scheme=primary.scheme,
                first=faults[0] if faults else None,
                n_faults=len(faults),
                n_warnings=len(warnings),
                mismatch=mismatch,
                others=others,
            )
        )
    return out


def evidence(event: Event) -> str:
    """The evidence for an event's type in words: the fit's estimate and its R²."""
    fit = event.fit
    r2 = fit.get("r2")
    r2_text = f"R² = {r2:.2f}" if isinstance(r2, float | int) and np.isfinite(r2) else ""
    parts: list[str] = []
    if event.kind == "bias" and "b" in fit:
        parts.append(f"fit u_f = b with b = {fit['b']:+.4g} N·m")
    elif event.kind == "partial" and "c" in fit:
        parts.append(f"fit u_f = c·u with c = {fit['c']:.3g} (loss of {100 * fit['c']:.0f} %)")
    elif event.kind == "total":
        c = fit.get("c")
        parts.append("fit u_f = u (nothing delivered)" + (f", c = {c:.3g}" if c else ""))
    elif event.kind == "saturation":
        level = fit.get("saturation")
        parts.append(
            "applied torque clipped"
            + (f" at ±{float(level):.3g} N·m" if isinstance(level, float | int) else "")
        )
        if "tail_s" in fit:  # a saturation typed by how its event ended
            parts.append("the residual returned to zero where |u| fell below the limit")
    elif event.kind == "unknown":
        best = event.candidate or "none"
        parts.append(f"no type fits well enough; best candidate {best}")
    if r2_text:
        parts.append(r2_text)
    return ", ".join(parts) if parts else "—"
