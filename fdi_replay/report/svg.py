"""Static charts as inline SVG: what the HTML report draws without matplotlib.

An SVG chart is text: a few hundred path points per series after decimation, so a
chart costs milliseconds whatever the log's length, needs no script (it shows with
scripts off, in print and in a PDF of the page), and scales sharply. The report's
timeline and event close-ups are drawn here (:mod:`fdi_replay.report.svg_figures`);
``--format png`` still draws every figure with matplotlib.

Every string that reaches the SVG passes the report's escaping
(:func:`fdi_replay.report.html_blocks.esc`); ids are made of the caller's prefix
reduced to ``[a-z0-9-]``, so text from a log can never close an element or reference
another one.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fdi_replay.report.html_blocks import esc
from fdi_replay.runs import true_runs

__all__ = ["Chart", "Panel", "merge_spans", "nice_ticks", "tick_label"]

FloatArray = NDArray[np.float64]

FONT = "system-ui, -apple-system, 'Segoe UI', sans-serif"


def _n(v: float) -> str:
    """A coordinate in pixels: one decimal, no trailing zeros (small pages)."""
    s = f"{v:.1f}"
    return s[:-2] if s.endswith(".0") else s


def _points(cmd: list[str], xs: list[float], ys: list[float]) -> str:
    """``"".join(c + _n(x) + " " + _n(y))`` over the points, made by one ``str.format``
    of them all (a page has tens of thousands of points; a call of :func:`_n` per
    coordinate was most of the figures' time): each coordinate has one decimal, so its
    ``.0`` is the one before a space (x), a command letter or the end (y)."""
    flat = itertools.chain.from_iterable(zip(cmd, xs, ys, strict=True))
    text = ("{}{:.1f} {:.1f}" * len(cmd)).format(*flat)
    text = text.replace(".0 ", " ").replace(".0L", "L").replace(".0M", "M")
    return text[:-2] if text.endswith(".0") else text


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values within ``[lo, hi]``: steps of 1, 2, 2.5 or 5 × 10^k, about
    ``target`` of them."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw * 0.75)
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [round(k * step, 12) for k in range(first, last + 1)]


def tick_label(v: float, ticks: Sequence[float]) -> str:
    """``v`` with as many decimals as the tick step needs (0.25 → 2, 0.5 → 1, 2 → 0)."""
    step = abs(ticks[1] - ticks[0]) if len(ticks) > 1 else abs(v) or 1.0
    decimals = 0
    while decimals < 9 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1
    text = f"{v:.{decimals}f}"
    return "0" if text.lstrip("-").strip("0.") == "" else text.replace("-", "−")


def merge_spans(
    spans: Sequence[tuple[float, float]], per_px: float, min_px: float = 1.0
) -> list[tuple[float, float]]:
    """``spans`` sorted and joined where they overlap or lie within half a pixel
    (``per_px`` data units a pixel), each at least ``min_px`` wide: at most one
    rectangle per pixel column, however many events a log has."""
    if not spans:
        return []
    order = sorted((a, max(b, a + min_px * per_px)) for a, b in spans)
    out = [order[0]]
    for a, b in order[1:]:
        la, lb = out[-1]
        if a <= lb + 0.5 * per_px:
            out[-1] = (la, max(lb, b))
        else:
            out.append((a, b))
    return out


class Panel:
    """One plotting area at ``(x, y, w, h)`` pixels of its chart, data limits
    ``xlim`` × ``ylim``; drawing calls append SVG elements clipped to the area."""

    def __init__(
        self,
        chart: Chart,
        box: tuple[float, float, float, float],
        xlim: tuple[float, float],
        ylim: tuple[float, float],
    ) -> None:
        self.chart = chart
        self.x, self.y, self.w, self.h = box
        self.xlim = xlim
        self.ylim = ylim
        self.clip = chart.new_id("clip")
        self.body: list[str] = []

    def px(self, x: FloatArray | float) -> FloatArray:
        a, b = self.xlim
        return self.x + (np.asarray(x, dtype=float) - a) * (self.w / ((b - a) or 1.0))

    def py(self, y: FloatArray | float) -> FloatArray:
        a, b = self.ylim
        return self.y + self.h - (np.asarray(y, dtype=float) - a) * (self.h / ((b - a) or 1.0))

    def _path(self, xs: FloatArray, ys: FloatArray) -> str:
        """Path data through the finite points; a NaN starts a new sub-path (a gap)."""
        ok = np.isfinite(xs) & np.isfinite(ys)
        if not ok.any():
            return ""
        # bound far-off points (keeps the numbers short; the clip hides them anyway)
        ys = np.clip(ys, self.y - 4 * self.h, self.y + 5 * self.h)
        start = ok & ~np.concatenate(([False], ok[:-1]))
        cmd = np.where(start[ok], "M", "L").tolist()
        return _points(cmd, xs[ok].tolist(), ys[ok].tolist())

    def line(
        self, x: FloatArray, y: FloatArray, *, color: str, width: float = 1.2, dash: str = ""
    ) -> None:
        d = self._path(self.px(x), self.py(y))
        if d:
            extra = f" stroke-dasharray='{dash}'" if dash else ""
            self.body.append(
                f"<path d='{d}' fill='none' stroke='{color}' stroke-width='{width}'"
                f" stroke-linejoin='round'{extra}/>"
            )

    def band(
        self, x: FloatArray, lo: FloatArray, hi: FloatArray, *, color: str, opacity: float
    ) -> None:
        """The area between ``lo`` and ``hi``; NaN columns split it."""
        ok = np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi)
        xs, ylo, yhi = self.px(x), self.py(lo), self.py(hi)
        parts = []
        for a, b in zip(*true_runs(ok), strict=True):
            top = self._path(xs[a:b], yhi[a:b])
            back = self._path(xs[a:b][::-1], ylo[a:b][::-1]).replace("M", "L", 1)
            parts.append(top + back + "Z")
        if parts:
            d = "".join(parts)
            self.body.append(f"<path d='{d}' fill='{color}' fill-opacity='{opacity}'/>")

    def spans(
        self,
        spans: Sequence[tuple[float, float]],
        *,
        color: str,
        opacity: float,
        bottom: float = 0.0,
        top: float = 1.0,
        outline: bool = False,
    ) -> None:
        """Rectangles over data x ``[a, b]`` from ``bottom`` to ``top`` (fractions of
        the panel's height), merged to at most one a pixel."""
        per_px = (self.xlim[1] - self.xlim[0]) / max(self.w, 1.0)
        y0 = self.y + self.h * (1.0 - top)
        hh = self.h * (top - bottom)
        style = (
            f"fill='{color}' fill-opacity='{opacity}' stroke='{color}' stroke-dasharray='4 2'"
            if outline
            else f"fill='{color}' fill-opacity='{opacity}'"
        )
        for a, b in merge_spans(spans, per_px):
            if b < self.xlim[0] or a > self.xlim[1]:
                continue
            xa = float(self.px(max(a, self.xlim[0])))
            xb = float(self.px(min(b, self.xlim[1])))
            self.body.append(
                f"<rect x='{_n(xa)}' y='{_n(y0)}' width='{_n(max(xb - xa, 1.0))}' "
                f"height='{_n(hh)}' {style}/>"
            )

    def frame(
        self,
        *,
        xlabel: str = "",
        ylabel: str = "",
        title: str = "",
        xticks: bool = True,
        yticks: bool = True,
    ) -> None:
        """Grid, ticks with labels, the panel's border and its title and axis labels."""
        c = self.chart
        grid: list[str] = []
        if xticks:
            xt = nice_ticks(*self.xlim, target=max(int(self.w / 90), 2))
            for v in xt:
                X = float(self.px(v))
                grid.append(f"M{_n(X)} {_n(self.y)}V{_n(self.y + self.h)}")
                c.text(X, self.y + self.h + 13, tick_label(v, xt), anchor="middle", size=10)
        if yticks:
            yt = nice_ticks(*self.ylim, target=max(int(self.h / 40), 2))
            for v in yt:
                Y = float(self.py(v))
                grid.append(f"M{_n(self.x)} {_n(Y)}H{_n(self.x + self.w)}")
                c.text(self.x - 4, Y + 3.5, tick_label(v, yt), anchor="end", size=10)
        if grid:
            c.parts.append(f"<path d='{''.join(grid)}' stroke='#000' stroke-opacity='0.1'/>")
        c.parts.append(
            f"<clipPath id='{self.clip}'><rect x='{_n(self.x)}' y='{_n(self.y)}' "
            f"width='{_n(self.w)}' height='{_n(self.h)}'/></clipPath>"
            f"<g clip-path='url(#{self.clip})'>{''.join(self.body)}</g>"
            f"<rect x='{_n(self.x)}' y='{_n(self.y)}' width='{_n(self.w)}' "
            f"height='{_n(self.h)}' fill='none' stroke='#444' stroke-width='0.8'/>"
        )
        self.body = []
        if title:
            c.text(self.x, self.y - 6, title, size=11, weight="600")
        if xlabel:
            c.text(self.x + self.w / 2, self.y + self.h + 27, xlabel, anchor="middle", size=10)
        if ylabel:
            cy = self.y + self.h / 2
            c.parts.append(
                f"<text transform='translate({_n(self.x - 38)} {_n(cy)}) rotate(-90)' "
                f"text-anchor='middle' font-size='10' fill='#333'>{esc(ylabel)}</text>"
            )


class Chart:
    """An SVG document ``width`` × ``height`` pixels; ``prefix`` makes its ids unique
    in the page."""

    def __init__(self, width: float, height: float, *, prefix: str, label: str) -> None:
        self.width = width
        self.height = height
        self.prefix = re.sub(r"[^a-z0-9-]", "-", prefix.lower()) or "svg"
        self.label = label
        self.parts: list[str] = []
        self._ids = 0

    def new_id(self, kind: str) -> str:
        self._ids += 1
        return f"{self.prefix}-{kind}{self._ids}"

    def panel(
        self,
        box: tuple[float, float, float, float],
        xlim: tuple[float, float],
        ylim: tuple[float, float],
    ) -> Panel:
        return Panel(self, box, xlim, ylim)

    def text(self, x: float, y: float, text: str, *, anchor: str = "start", size: int = 11,
             color: str = "#333", weight: str = "normal") -> None:  # fmt: skip
        w = "" if weight == "normal" else f" font-weight='{weight}'"
        self.parts.append(
            f"<text x='{_n(x)}' y='{_n(y)}' text-anchor='{anchor}' font-size='{size}' "
            f"fill='{color}'{w}>{esc(text)}</text>"
        )

    def legend(self, items: Sequence[tuple[str, str, str]], x: float, y: float) -> float:
        """A row of keys from ``x`` at baseline ``y``: ``(label, kind, color)`` with kind
        ``line``, ``dash``, ``dot``, ``band`` or ``bar``; returns the x it ended at."""
        for label, kind, color in items:
            if kind in ("band", "bar"):
                op = "0.25" if kind == "band" else "0.9"
                self.parts.append(
                    f"<rect x='{_n(x)}' y='{_n(y - 8)}' width='16' height='9' fill='{color}' "
                    f"fill-opacity='{op}'/>"
                )
            else:
                dash = {"dash": " stroke-dasharray='5 3'", "dot": " stroke-dasharray='1.5 2'"}
                self.parts.append(
                    f"<path d='M{_n(x)} {_n(y - 3.5)}h16' stroke='{color}' stroke-width='1.6'"
                    f"{dash.get(kind, '')}/>"
                )
            self.text(x + 20, y, label, size=10)
            x += 28 + 5.6 * len(label)
        return x

    def svg(self) -> str:
        return (
            f"<svg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 {_n(self.width)} "
            f"{_n(self.height)}' width='{_n(self.width)}' height='{_n(self.height)}' "
            f"role='img' aria-label='{esc(self.label)}' font-family=\"{FONT}\">"
            f"<title>{esc(self.label)}</title><rect width='100%' height='100%' fill='#fff'/>"
            + "".join(self.parts)
            + "</svg>"
        )
