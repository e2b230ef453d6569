"""Events measured against a log's ground truth: detection, delay, isolation, type."""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

from fdi_replay.errors import UsageError
from fdi_replay.results import (
    Event,
    FalseAlarms,
    FaultScore,
    Metrics,
    ScoreSummary,
    TrueFault,
    Truth,
)

__all__ = ["score"]

_LEVELS = {"warning": 0, "fault": 1}


def _counts(e: Event, level: str) -> bool:
    return _LEVELS.get(e.level, 0) >= _LEVELS[level]


def _attributed(e: Event, f: TrueFault, tail_s: float) -> bool:
    """Event on the fault's joint overlapping [start, end + tail] of the fault."""
    return e.joint == f.joint and e.start_s <= f.end_s + tail_s and e.end_s >= f.start_s


def score(
    events: Sequence[Event],
    truth: Truth,
    *,
    joint_names: Sequence[str],
    duration_s: float,
    after_s: float = 0.0,
    level: str = "fault",
    tail_s: float = 0.1,
) -> Metrics:
    """Per true fault and overall: detected, delay, isolated, type; false alarms.

    Only events at ``level`` or above count (``"fault"``: fault-level events;
    ``"warning"``: all). An event is attributed to a true fault when it is on the
    fault's joint and overlaps ``[start_s, end_s + tail_s]`` (the residual needs a
    few 1/K after the fault ends to decay, plus the filter lag).

    Per fault: ``detected``; ``delay_s`` = start of the first attributed event minus
    the fault start (negative when that event began before the fault);
    ``confirm_delay_s`` = when it was confirmed at its level (held for the minimum
    duration) minus the fault start — what an online detector would see;
    ``isolated`` = detected and no unattributed event on another joint overlaps the
    fault (strict); ``isolated_at_detection`` = detected and no such event had begun
    by the time the detection was confirmed; ``type_correct`` = the attributed
    event's type equals the true kind.
    False alarms: counted events attributed to no true fault and ending after
    ``after_s``; ``total_s`` sums their duration after ``after_s``.
    """
    if level not in _LEVELS:
        raise UsageError(f"score: level must be 'warning' or 'fault', got {level!r}")
    if not duration_s > 0:
        raise UsageError(f"score: duration_s must be > 0, got {duration_s}")
    joints = list(joint_names)
    counted = sorted((e for e in events if _counts(e, level)), key=lambda e: e.start_s)
    faults = list(truth.faults)

    def attributed_any(e: Event) -> bool:
        return any(_attributed(e, f, tail_s) for f in faults)

    per_fault: list[FaultScore] = []
    for f in faults:
        mine = [e for e in counted if _attributed(e, f, tail_s)]
        others = [
            e
            for e in counted
            if e.joint != f.joint
            and e.start_s <= f.end_s
            and e.end_s >= f.start_s
            and not attributed_any(e)
        ]
        scored = partial(
            FaultScore,
            joint=f.joint,
            kind=f.kind,
            start_s=f.start_s,
            end_s=f.end_s,
            joint_known=f.joint in joints,
            wrong_joint_events=len(others),
            events=len(mine),
        )
        if not mine:
            per_fault.append(
                scored(
                    detected=False,
                    isolated=False,
                    isolated_at_detection=False,
                    type_detected=None,
                    type_correct=False,
                )
            )
            continue
        e = mine[0]
        confirm = e.fit.get("confirm_s")
        confirm_delay = (float(confirm) if confirm is not None else e.start_s) - f.start_s
        t_det = f.start_s + confirm_delay
        per_fault.append(
            scored(
                detected=True,
                isolated=not others,
                isolated_at_detection=not any(o.start_s <= t_det for o in others),
                type_detected=e.kind,
                type_correct=e.kind == f.kind,
                delay_s=e.start_s - f.start_s,
                confirm_delay_s=confirm_delay,
                peak=e.peak,
            )
        )

    false = [e for e in counted if not attributed_any(e) and e.end_s >= after_s]
    total_s = sum(max(0.0, e.end_s - max(e.start_s, after_s)) for e in false)
    span = max(duration_s - after_s, 1e-12)
    delays = [p.confirm_delay_s for p in per_fault if p.confirm_delay_s is not None]
    return Metrics(
        level=level,
        after_s=after_s,
        tail_s=tail_s,
        duration_s=duration_s,
        faults=tuple(per_fault),
        false_alarms=FalseAlarms(
            count=len(false),
            total_s=total_s,
            fraction=total_s / span,
            per_minute=60.0 * len(false) / span,
            events=tuple(false),
        ),
        summary=ScoreSummary(
            faults=len(per_fault),
            detected=sum(1 for p in per_fault if p.detected),
            isolated=sum(1 for p in per_fault if p.isolated),
            type_correct=sum(1 for p in per_fault if p.type_correct),
            max_confirm_delay_s=max(delays) if delays else None,
            mean_confirm_delay_s=sum(delays) / len(delays) if delays else None,
            false_alarms=len(false),
        ),
    )
