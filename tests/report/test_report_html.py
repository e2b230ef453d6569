"""The HTML report: self-contained, escaped, complete."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from html.parser import HTMLParser
from pathlib import Path

from fdi_replay.report import write_reports
from fdi_replay.report.synthetic import synthetic_input
from fdi_replay.signals import QualityFinding

EVIL = '<script>alert("x")</script><img src=x onerror=alert(1)>'

#: every tag the report template may emit
ALLOWED_TAGS = {
    "html", "head", "meta", "title", "style", "body", "h1", "h2", "h3", "h4", "h5", "p",
    "nav", "a", "section", "table", "thead", "tbody", "tr", "th", "td", "ul", "li", "code",
    "pre", "figure", "img", "figcaption", "footer", "details", "summary", "div", "strong",
    "span", "dl", "dt", "dd", "button", "noscript", "script",
    # the inline SVG figures (timeline, close-ups)
    "svg", "rect", "path", "text", "g", "clippath",
}  # fmt: skip


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str]] = []
        self.imgs: list[str] = []
        self.svgs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        for k, v in attrs:
            self.attrs.append((k, v or ""))
            if tag == "img" and k == "src":
                self.imgs.append(v or "")
            if tag == "svg" and k == "aria-label":
                self.svgs.append(v or "")


def _parse(text: str) -> _Collect:
    p = _Collect()
    p.feed(text)
    return p


def test_report_has_sections_events_and_inlined_figures(tmp_path: Path) -> None:
    data = synthetic_input()
    (page,) = write_reports(data, tmp_path, ["html"], settings_toml="K = 50.0\n")
    assert page == tmp_path / "synthetic.html"
    text = page.read_text(encoding="utf-8")
    for heading in ("Verdict", "Events", "Figures", "Glossary", "Log details", "Settings"):
        assert f"<h2>{heading}</h2>" in text
    # the answer comes first: verdict, then events, figures, glossary, log details, settings
    order = [text.index(f"<h2>{h}</h2>") for h in ("Verdict", "Events", "Figures", "Glossary")]
    order += [text.index("<h2>Log details</h2>"), text.index("<h2>Settings</h2>")]
    assert order == sorted(order)
    # one row per event, with its joint and type
    assert text.count("<tr><td>joint1</td><td>fault</td>") == 1
    assert text.count("<tr><td>joint2</td><td>fault</td>") == 1
    assert ">bias<" in text and ">total<" in text
    parsed = _parse(text)
    # no PNG (an HTML report draws nothing with matplotlib): the timeline and the
    # close-ups inline as SVG, the other figures as charts in the page's data
    assert parsed.imgs == []
    assert parsed.svgs == [
        "Timeline: events per joint and scheme",
        "Close-ups of the first fault events, adapt-detect scheme",
    ]
    # the snippet comes from the run's settings (K given at the top level)
    assert "K = 50.0" in text
    # log internals and settings are collapsed at the end
    tail = text[text.index("<section id='log'>") :]
    assert tail.startswith("<section id='log'><details>")
    assert "<section id='settings'><details>" in tail
    assert text.index("Start [ns]") > text.index("<section id='log'>")


def test_report_is_self_contained(tmp_path: Path) -> None:
    (page,) = write_reports(synthetic_input(), tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    parsed = _parse(text)
    for key, value in parsed.attrs:
        if key in ("src", "href"):
            assert value.startswith(("data:", "#")), (key, value)
    assert "link" not in parsed.tags
    # scripts only inline (no src), and each one allowed by its hash in the CSP
    csp = re.search(r'http-equiv="Content-Security-Policy" content="([^"]+)"', text)
    assert csp is not None
    policy = csp.group(1)
    assert "default-src 'none'" in policy and "unsafe-inline" not in policy.split("script-src")[1]
    bodies = re.findall(r"<script>(.*?)</script>", text, flags=re.S)
    assert len(bodies) == 2  # uPlot and the charts' glue
    for body in bodies:
        digest = base64.b64encode(hashlib.sha256(body.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in policy
    assert policy.count("'sha256-") == 2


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
    # only the page's own scripts: the JSON data and the two hashed ones
    assert text.lower().count("<script") == 3
    pattern = r"<script type='application/json' id='fdi-data'>(.*?)</script>"
    data_json = re.search(pattern, text, re.S)
    assert data_json is not None
    assert "<" not in data_json.group(1) and ">" not in data_json.group(1)
    doc = json.loads(data_json.group(1))  # and it still reads back to the same names
    assert any(EVIL in c["title"] for g in doc["groups"] for c in g["charts"])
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


def test_csv_topics_table_marks_the_columns_it_uses(tmp_path: Path) -> None:
    cols = ["time", "pos_meas1", "pos_meas2", "vel_meas1", "tau_con1", "tau_con2"]
    data = synthetic_input(
        meta_extra={
            "format": "csv",
            "topics": [{"name": c, "type": "column", "count": 10} for c in cols],
            "position_topic": "pos_meas1,pos_meas2",
            "command_topic": "tau_con1,tau_con2",
        }
    )
    (page,) = write_reports(data, tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    used = dict(
        re.findall(
            r"<tr><td>(\w+)</td><td>column</td><td>10</td><td>[^<]*</td><td>([^<]*)</td>", text
        )
    )
    assert used == {
        "time": "time stamps",
        "pos_meas1": "positions",
        "pos_meas2": "positions",
        "vel_meas1": "",
        "tau_con1": "commands",
        "tau_con2": "commands",
    }
