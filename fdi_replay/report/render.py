"""Every figure of the report drawn to PNG bytes: :func:`render_figures`.

The figures do not depend on one another, and each costs matplotlib's fixed drawing
overhead (axes, ticks, text: about half a second), whatever the log's length, since
the series are decimated first. So they are drawn side by side in forked worker
processes, one figure at a time each, when the machine has more than one core and
the process has a single thread (a fork is only safe then; a batch's workers, which
already run logs side by side, draw in their own process). The PNG bytes are
identical either way.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

from fdi_replay.report.figures import (
    fig_positions,
    fig_timeline,
    fig_torques,
    fig_velocities,
    figure_png,
)
from fdi_replay.report.scheme_figures import fig_event_zooms, fig_parameters, fig_residuals

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fdi_replay.report.model import ReportInput

__all__ = ["figure_plan", "render_figures"]

#: (name, caption, builder): a builder returns None when its figure has nothing to show
Plan = list[tuple[str, str, Callable[[], "Figure | None"]]]

#: relative drawing cost by figure kind (matplotlib's per-panel overhead dominates)
_WEIGHT = {"closeups": 4.0, "parameters": 1.5, "residuals": 1.3}

#: the plan the forked workers draw from (inherited by fork, never pickled)
_PLAN: Plan = []


def figure_plan(data: ReportInput) -> Plan:
    """The report's figures in report order (the timeline first), not yet drawn."""
    plan: Plan = [
        (
            "timeline",
            "Timeline: events per joint and scheme over the log (fault: full bar, warning: "
            "half bar; true faults grey)",
            lambda: fig_timeline(data),
        )
    ]
    for o in data.outcomes:
        plan.append(
            (
                f"residuals-{o.scheme}",
                f"Residuals, {o.scheme} scheme: filtered r (line), raw r (faint band), "
                "thresholds (dashed: fault, dotted: warning), true faults (grey), "
                "detected intervals (bars at the bottom)",
                lambda o=o: fig_residuals(data, o),  # type: ignore[misc]
            )
        )
        plan.append(
            (
                f"closeups-{o.scheme}",
                f"Close-ups of the first fault events, {o.scheme} scheme "
                "(bar at the bottom: detected interval; grey: true fault)",
                lambda o=o: fig_event_zooms(data, o),  # type: ignore[misc]
            )
        )
    plan.append(("positions", "Joint positions q", lambda: fig_positions(data)))
    plan.append(("torques", "Commanded torques u", lambda: fig_torques(data)))
    plan.append(("velocities", "Velocities estimated from positions", lambda: fig_velocities(data)))
    for o in data.outcomes:
        plan.append(
            (
                f"parameters-{o.scheme}",
                f"Parameter estimates relative to θ̂(0), {o.scheme} scheme",
                lambda o=o: fig_parameters(data, o),  # type: ignore[misc]
            )
        )
    return plan


def _kind(name: str) -> str:
    return name.split("-", 1)[0]


def _draw(k: int) -> bytes | None:
    fig = _PLAN[k][2]()
    return None if fig is None else figure_png(fig)


def _worker_start() -> None:
    """A drawing worker leaves Ctrl-C to the parent and dies at once on SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def default_workers(n_figures: int) -> int:
    """Worker processes for ``n_figures``: one per core up to 4, 1 where a fork is unsafe."""
    if n_figures < 2 or threading.active_count() > 1:
        return 1
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if multiprocessing.current_process().daemon:  # may not have children
        return 1
    return max(1, min(len(os.sched_getaffinity(0)), 4, n_figures))


def render_figures(
    data: ReportInput, *, workers: int | None = None
) -> dict[str, tuple[str, bytes]]:
    """All figures as PNG: ``{name: (caption, png_bytes)}`` in report order.

    ``workers``: processes drawing side by side (default :func:`default_workers`;
    1 draws here, one figure after another)."""
    plan = figure_plan(data)
    n = default_workers(len(plan)) if workers is None else max(1, workers)
    _PLAN[:] = plan
    try:
        pngs: list[bytes | None]
        if n == 1:
            pngs = [_draw(k) for k in range(len(plan))]
        else:
            ctx = multiprocessing.get_context("fork")
            # the costliest first (close-ups: several panels), so no worker is left with
            # a long figure at the end; one figure at a time, the next to whoever is free
            order = sorted(
                range(len(plan)), key=lambda k: -_WEIGHT.get(plan[k][0].split("-")[0], 1)
            )
            with ctx.Pool(n, initializer=_worker_start) as pool:  # exit: workers terminated
                drawn = pool.map(_draw, order, chunksize=1)
            pngs = [None] * len(plan)
            for k, png in zip(order, drawn, strict=True):
                pngs[k] = png
    finally:
        _PLAN.clear()
    return {
        name: (caption, png)
        for (name, caption, _), png in zip(plan, pngs, strict=True)
        if png is not None
    }
