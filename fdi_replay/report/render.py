"""Every figure of the report drawn to PNG bytes: :func:`render_figures`.

The figures do not depend on one another, and each costs matplotlib's fixed drawing
overhead (axes, ticks, text: about half a second), whatever the log's length, since
the series are decimated first. So they are drawn side by side by
:func:`fdi_replay.parallel.fork_map`, one figure at a time each worker, where that is
safe (a batch's workers, which already run logs side by side, draw in their own
process). The PNG bytes are identical either way.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

from fdi_replay.parallel import fork_map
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


def figure_plan(data: ReportInput) -> Plan:
    """The report's figures in report order (the timeline first), not yet drawn."""
    plan: Plan = [
        (
            "timeline",
            "Timeline: events per joint and scheme over the log (fault: full bar, warning: "
            "half bar; true faults grey)",
            partial(fig_timeline, data),
        )
    ]
    for o in data.outcomes:
        plan.append(
            (
                f"residuals-{o.scheme}",
                f"Residuals, {o.scheme} scheme: filtered r (line), raw r (faint band), "
                "thresholds (dashed: fault, dotted: warning), true faults (grey), "
                "detected intervals (bars at the bottom)",
                partial(fig_residuals, data, o),
            )
        )
        plan.append(
            (
                f"closeups-{o.scheme}",
                f"Close-ups of the first fault events, {o.scheme} scheme "
                "(bar at the bottom: detected interval; grey: true fault)",
                partial(fig_event_zooms, data, o),
            )
        )
    plan.append(("positions", "Joint positions q", partial(fig_positions, data)))
    plan.append(("torques", "Commanded torques u", partial(fig_torques, data)))
    plan.append(
        ("velocities", "Velocities estimated from positions", partial(fig_velocities, data))
    )
    for o in data.outcomes:
        plan.append(
            (
                f"parameters-{o.scheme}",
                f"Parameter estimates relative to θ̂(0), {o.scheme} scheme",
                partial(fig_parameters, data, o),
            )
        )
    return plan


def _kind(name: str) -> str:
    return name.split("-", 1)[0]


def render_figures(
    data: ReportInput, *, workers: int | None = None
) -> dict[str, tuple[str, bytes]]:
    """All figures as PNG: ``{name: (caption, png_bytes)}`` in report order.

    ``workers``: processes drawing side by side (default
    :func:`fdi_replay.parallel.default_workers`; 1 draws here, one after another)."""
    plan = figure_plan(data)

    def draw(k: int) -> bytes | None:
        fig = plan[k][2]()
        return None if fig is None else figure_png(fig)

    # the costliest first (close-ups: several panels), so no worker is left with a long
    # figure at the end; one figure at a time, the next to whoever is free
    order = sorted(range(len(plan)), key=lambda k: -_WEIGHT.get(_kind(plan[k][0]), 1.0))
    pngs = fork_map(draw, len(plan), workers=workers, order=order)
    return {
        name: (caption, png)
        for (name, caption, _), png in zip(plan, pngs, strict=True)
        if png is not None
    }
