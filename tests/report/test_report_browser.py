"""The HTML report in a real browser: headless Chromium driven over the DevTools protocol.

In CI (``CI=true``) Chromium is installed by ``.ci/run`` and these tests must run: a
missing browser fails them there. Elsewhere they skip when no Chromium is installed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from fdi_replay.report import write_reports
from fdi_replay.report.browser import Browser, find_chromium
from fdi_replay.report.synthetic import many_joint_input, synthetic_input

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
EXAMPLES = Path(__file__).parents[2] / "reports" / "examples"

if find_chromium() is None:
    if IN_CI:
        msg = "CI: no Chromium installed; .ci/run installs it (apt-get install chromium)"
        raise RuntimeError(msg)
    pytest.skip("no headless Chromium (apt-get install chromium)", allow_module_level=True)


#: one pytest worker runs them all: one browser, each page written once (``--dist loadgroup``)
pytestmark = pytest.mark.xdist_group("browser")


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with Browser() as b:
        yield b


@pytest.fixture(scope="module")
def page_of(tmp_path_factory: pytest.TempPathFactory) -> Callable[[Callable[[], Any]], Path]:
    """The HTML report of ``make()``, written once per module (the pages are only read)."""
    pages: dict[str, Path] = {}

    def page(make: Callable[[], Any]) -> Path:
        name = make.__name__
        if name not in pages:
            (pages[name],) = write_reports(make(), tmp_path_factory.mktemp(name), ["html"])
        return pages[name]

    return page


def _open(b: Browser, page: Path, width: int = 1280, height: int = 900) -> None:
    b.open(page, width=width, height=height)
    assert b.evaluate("window.fdiReady === true"), "the charts did not initialise"


def _ranges(b: Browser) -> list[list[float]]:
    return b.evaluate("window.fdiCharts.map(u => [u.scales.x.min, u.scales.x.max])")  # type: ignore[no-any-return]


def _n_charts(page: Path) -> int:
    text = page.read_text(encoding="utf-8")
    start = text.index("id='fdi-data'>") + len("id='fdi-data'>")
    doc = json.loads(text[start : text.index("</script>", start)])
    return sum(len(g["charts"]) for g in doc["groups"])


@pytest.mark.parametrize("make", [synthetic_input, many_joint_input], ids=["2 joints", "7 joints"])
def test_page_loads_clean_and_every_figure_is_visible(
    browser: Browser, page_of: Callable[[Callable[[], Any]], Path], make: Callable[[], Any]
) -> None:
    page = page_of(make)
    _open(browser, page)
    assert browser.errors() == []
    n = _n_charts(page)
    assert n > 0 and browser.evaluate("window.fdiCharts.length") == n
    # every chart canvas and every SVG figure has been laid out, none wider than the page
    hidden = browser.evaluate(
        """(() => {
          const bad = [];
          document.querySelectorAll('#fdi-charts canvas').forEach((c, k) => {
            const r = c.getBoundingClientRect();
            if (r.width < 200 || r.height < 100) bad.push('canvas ' + k);
          });
          document.querySelectorAll('figure svg').forEach((s, k) => {
            const r = s.getBoundingClientRect();
            if (r.width < 400 || r.height < 60 || r.right > window.innerWidth) bad.push('svg ' + k);
          });
          return bad;
        })()"""
    )
    assert hidden == []
    assert browser.evaluate("document.querySelectorAll('#fdi-charts canvas').length") >= n
    # the timeline and each scheme's close-ups; no PNG left in an HTML report
    assert browser.evaluate("document.querySelectorAll('figure svg').length") == 2
    assert browser.evaluate("document.images.length") == 0


def test_zoom_pan_and_hover_are_linked(
    browser: Browser, page_of: Callable[[Callable[[], Any]], Path]
) -> None:
    page = page_of(synthetic_input)  # 0 … 6 s
    _open(browser, page)
    full = _ranges(browser)
    assert all(r == pytest.approx([0.0, 6.0]) for r in full)
    browser.evaluate("document.querySelector('#fdi-charts .u-over').scrollIntoView()")
    box = browser.evaluate(
        "(() => { const r = document.querySelector('#fdi-charts .u-over')"
        ".getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; })()"
    )
    left, top, width, height = box
    x_mid, y_mid = left + width / 2, top + height / 2
    # the wheel zooms in around the pointer, on every chart at once
    browser.mouse("mouseMoved", x_mid, y_mid)
    browser.mouse("mouseWheel", x_mid, y_mid, deltaX=0, deltaY=-120)
    zoomed = _ranges(browser)
    lo, hi = zoomed[0]
    assert hi - lo == pytest.approx(0.8 * 6.0, rel=1e-6)
    assert lo < 3.0 < hi
    assert all(r == pytest.approx(zoomed[0]) for r in zoomed)
    # dragging across a chart zooms to the dragged time span
    x0, x1 = left + 0.25 * width, left + 0.5 * width
    t0 = browser.evaluate(f"window.fdiCharts[0].posToVal({x0 - left}, 'x')")
    t1 = browser.evaluate(f"window.fdiCharts[0].posToVal({x1 - left}, 'x')")
    browser.mouse("mousePressed", x0, y_mid, button="left", clickCount=1)
    browser.mouse("mouseMoved", (x0 + x1) / 2, y_mid, button="left")
    browser.mouse("mouseMoved", x1, y_mid, button="left")
    browser.mouse("mouseReleased", x1, y_mid, button="left", clickCount=1)
    dragged = _ranges(browser)
    assert dragged[0] == pytest.approx([t0, t1], abs=0.02 * (hi - lo))
    assert all(r == pytest.approx(dragged[0]) for r in dragged)
    # shift + wheel pans: same span, later window
    browser.mouse("mouseWheel", x_mid, y_mid, deltaX=0, deltaY=120, modifiers=8)
    panned = _ranges(browser)
    span = dragged[0][1] - dragged[0][0]
    assert panned[0][1] - panned[0][0] == pytest.approx(span, rel=1e-6)
    assert panned[0][0] == pytest.approx(dragged[0][0] + 0.1 * span, rel=1e-6)
    # hovering one chart shows values in the legend of another (linked cursor)
    browser.mouse("mouseMoved", x_mid, y_mid)
    values = browser.evaluate(
        "[...document.querySelectorAll('.uplot')[1].querySelectorAll('.u-value')]"
        ".map(v => v.textContent)"
    )
    assert values and all(v not in ("", "—", "--") for v in values[:2]), values
    # double-click resets every chart to the whole log
    browser.mouse("mousePressed", x_mid, y_mid, button="left", clickCount=2)
    browser.mouse("mouseReleased", x_mid, y_mid, button="left", clickCount=2)
    assert all(r == pytest.approx([0.0, 6.0]) for r in _ranges(browser))
    assert browser.errors() == []


@pytest.mark.parametrize("make", [synthetic_input, many_joint_input], ids=["2 joints", "7 joints"])
def test_nothing_overflows_at_1280_px(
    browser: Browser, page_of: Callable[[Callable[[], Any]], Path], make: Callable[[], Any]
) -> None:
    page = page_of(make)
    _open(browser, page, width=1280)
    browser.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
    assert browser.evaluate("document.documentElement.scrollWidth") <= 1280
    wide = browser.evaluate(
        """(() => [...document.querySelectorAll('body *')].filter(e => {
             if (e.closest('pre')) return false;  // scrolls inside its own box
             const r = e.getBoundingClientRect();
             return r.width > 0 && (r.right > 1280 || r.left < 0);
           }).map(e => e.tagName + '.' + e.className).slice(0, 10))()"""
    )
    assert wide == []


def test_injected_script_in_topic_joint_and_file_name_stays_inert(
    browser: Browser, tmp_path: Path
) -> None:
    evil = '<script>window.__pwned=1</script><img src=x onerror="window.__pwned=2">'
    data = synthetic_input(
        joints=(f"j1{evil}", "j2</script><script>window.__pwned=3</script>"),
        log_name=f"run{evil}.mcap".replace("/", "_"),
        meta_extra={"topics": [f"/joint_states{evil}"], "position_topic": evil},
    )
    (page,) = write_reports(data, tmp_path, ["html"])
    _open(browser, page)
    assert browser.evaluate("typeof window.__pwned") == "undefined"
    # no element came from the log: only the page's JSON data and its two scripts
    assert browser.evaluate("document.scripts.length") == 3
    assert browser.evaluate("document.querySelectorAll('img[src=x]').length") == 0
    # the names are shown as text, in the tables and the charts' titles
    titles = browser.evaluate(
        "[...document.querySelectorAll('.chart-title')].map(e => e.textContent)"
    )
    assert any("<script>window.__pwned=1</script>" in t for t in titles)
    assert any("</script><script>window.__pwned=3</script>" in t for t in titles)
    assert "<script>window.__pwned=1</script>" in browser.evaluate("document.body.innerText")
    assert browser.errors() == []


@pytest.mark.parametrize("name", ["experiment1", "experiment2", "panda_faults"])
def test_examples_show_verdict_and_timeline_without_scrolling(browser: Browser, name: str) -> None:
    page = EXAMPLES / f"{name}.html"
    assert page.is_file(), "run sh reports/regenerate.sh"
    _open(browser, page, width=1280, height=900)
    assert browser.errors() == []
    bottoms = browser.evaluate(
        "['#verdict table', '#fig-timeline svg'].map(s => "
        "document.querySelector(s).getBoundingClientRect().bottom)"
    )
    assert 0 < bottoms[0] <= 900 and 0 < bottoms[1] <= 900, bottoms
