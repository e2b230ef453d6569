"""The HTML report: self-contained, escaped, complete."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from fdi_replay.report import write_reports
from fdi_replay.report.synthetic import synthetic_input
from fdi_replay.signals import QualityFinding

EVIL = '<script>alert("x")</script><img src=x onerror=alert(1)>'

#: every tag the report template may emit
ALLOWED_TAGS = {
    "html", "head", "meta", "title", "style", "body", "h1", "h2", "h3", "h4", "h5", "p",
    "nav", "a", "section", "table", "thead", "tbody", "tr", "th", "td", "ul", "li", "code",
    "pre", "figure", "img", "figcaption", "footer", "details", "summary",
}  # fmt: skip


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str]] = []
        self.imgs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        for k, v in attrs:
            self.attrs.append((k, v or ""))
            if tag == "img" and k == "src":
                self.imgs.append(v or "")


def _parse(text: str) -> _Collect:
    p = _Collect()
    p.feed(text)
    return p


def test_report_has_sections_events_and_inlined_figures(tmp_path: Path) -> None:
    data = synthetic_input()
    (page,) = write_reports(data, tmp_path, ["html"], settings_toml="K = 50.0\n")
    assert page == tmp_path / "synthetic.html"
    text = page.read_text(encoding="utf-8")
    for heading in ("Log", "Data quality", "Events", "Metrics against the truth", "Figures"):
        assert f"<h2>{heading}</h2>" in text
    # one row per event, with its joint and type
    assert text.count("<tr><td>joint1</td><td>fault</td>") == 1
    assert text.count("<tr><td>joint2</td><td>fault</td>") == 1
    assert ">bias<" in text and ">total<" in text
    parsed = _parse(text)
    # positions, torques, velocities, residuals, close-ups of the events, parameters
    assert len(parsed.imgs) == 6
    for src in parsed.imgs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert "K = 50.0" in text


def test_report_is_self_contained(tmp_path: Path) -> None:
    (page,) = write_reports(synthetic_input(), tmp_path, ["html"])
    parsed = _parse(page.read_text(encoding="utf-8"))
    for key, value in parsed.attrs:
        if key in ("src", "href"):
            assert value.startswith(("data:", "#")), (key, value)
    assert "link" not in parsed.tags and "script" not in parsed.tags


def test_strings_from_the_log_are_escaped(tmp_path: Path) -> None:
    data = synthetic_input(
        joints=(f"j1{EVIL}", "j2$\\frac{a}{b}$"),
        log_name=f"x{EVIL}.mcap".replace("/", "_"),
        meta_extra={
            "topics": [f"/joint_states{EVIL}"],
            "position_topic": EVIL,
            "format": EVIL,
            "frame_id": EVIL,
        },
        quality=[QualityFinding("gap", f"gap in {EVIL}", 1.0, 1.2)],
    )
    written = write_reports(data, tmp_path, ["html", "json"])
    page = next(p for p in written if p.suffix == ".html")
    assert page.parent == tmp_path
    text = page.read_text(encoding="utf-8")
    parsed = _parse(text)
    assert set(parsed.tags) <= ALLOWED_TAGS, set(parsed.tags) - ALLOWED_TAGS
    assert not [k for k, _ in parsed.attrs if k.startswith("on")]
    assert "<script" not in text.lower()
    assert "&lt;script&gt;" in text  # shown, as text
    assert "frame_id" in text  # extra metadata is listed (escaped)


def test_metrics_only_with_truth(tmp_path: Path) -> None:
    data = synthetic_input()
    data.truth = None
    for o in data.outcomes:
        o.metrics = None
    (page,) = write_reports(data, tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    assert "No truth file" in text
    assert "True faults" not in text


def test_data_quality_findings_are_listed(tmp_path: Path) -> None:
    data = synthetic_input(
        quality=[QualityFinding("gap", "gap of 0.2 s in /joint_states", 1.0, 1.2)]
    )
    (page,) = write_reports(data, tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    assert "gap of 0.2 s in /joint_states" in text
    assert "No data-quality findings" not in text


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.mark.skipif(_chromium() is None, reason="no headless Chromium installed")
def test_report_opens_in_headless_chromium(tmp_path: Path) -> None:
    (page,) = write_reports(synthetic_input(), tmp_path / "out", ["html"])
    browser = _chromium()
    assert browser is not None
    proc = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--enable-logging=stderr",
            "--v=0",
            "--dump-dom",
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # the DOM as rendered holds the report's title and all figures
    assert "fdi-replay report — synthetic" in proc.stdout
    assert len(re.findall(r"<img ", proc.stdout)) == 6
    assert "Uncaught" not in proc.stderr and "Refused to" not in proc.stderr
