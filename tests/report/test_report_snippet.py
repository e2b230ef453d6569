"""The report's settings snippet: reusable from any folder, on any log, each key once."""

from __future__ import annotations

import html
import re
import tomllib
from pathlib import Path

import pytest
from clirun import run_cli

from fdi_replay.report.snippet import settings_snippet

ROOT = Path(__file__).parents[2]
SAMPLES = ROOT / "sample_logs"


def _keys(text: str) -> list[str]:
    """Every key written, with its table (``signals.strict``)."""
    table = ""
    out = []
    for line in text.splitlines():
        if line.startswith("["):
            table = line.strip("[]") + "."
        elif "=" in line and not line.startswith("#"):
            out.append(table + line.split("=", 1)[0].strip())
    return out


def test_reader_options_and_gains_are_written_once() -> None:
    effective = {
        "scheme": ["adapt-detect"],
        "robot": "pendubot",
        "K": [40.0],
        "command_topic": "/cmd",
        "joint_map": {"joint1": "j1"},
        "strict": True,
        "out": "reports",
        "truth": "sample_logs/experiment1.truth.json",
        "signals": {
            "command_topic": "/cmd",
            "joints": ["joint1", "joint2"],
            "joint_map": {"joint1": "j1"},
            "strict": True,
            "time_base": "header",
            "max_gap_s": 0.05,
        },
        "observer": {"K": 40.0, "gamma_alpha": 0.01},
        "detect": {"threshold": 0.025},
    }
    text = settings_snippet(effective, "experiment1.mcap")
    keys = _keys(text)
    assert len(keys) == len(set(keys))
    names = [k.rsplit(".", 1)[-1] for k in keys]
    for key in ("command_topic", "joint_map", "strict", "K"):
        assert names.count(key) == 1, key
    parsed = tomllib.loads(text)
    assert parsed["command_topic"] == "/cmd" and parsed["strict"] is True
    assert parsed["joint_map"] == {"joint1": "j1"} and parsed["time"] == "header"
    assert parsed["observer"]["K"] == 40.0 and "K" not in parsed
    # no relative path of the first run: the truth file and the outputs are left out
    assert "truth" not in parsed and "out" not in parsed
    assert str(Path("sample_logs/experiment1.truth.json").resolve()) in text  # said, in a comment


def _snippet_of(page: Path) -> str:
    text = page.read_text(encoding="utf-8")
    m = re.search(r"<pre class='toml'>(.*?)</pre>", text, re.S)
    assert m is not None
    return html.unescape(m.group(1))


@pytest.mark.slow
def test_snippet_reruns_from_another_folder_on_another_log(tmp_path: Path) -> None:
    first = tmp_path / "first"
    done = run_cli(
        ["sample_logs/experiment1.mcap", "--scheme", "nominal", "--K", "40",
         "--report", "--out", str(first), "--quiet"],
        cwd=ROOT, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    snippet = _snippet_of(first / "experiment1.html")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "SETTINGS.toml").write_text(snippet, encoding="utf-8")
    proc = run_cli(
        [str(SAMPLES / "experiment2.mcap"), "--config", "SETTINGS.toml",
         "--format", "json", "--out", "again", "--quiet"],
        cwd=elsewhere, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    import json

    doc = json.loads((elsewhere / "again" / "experiment2.events.json").read_text())
    # the settings came along (K = 40, the nominal scheme) ...
    assert doc["schemes"] == ["nominal"]
    assert doc["settings"]["observer"]["K"] == 40.0
    # ... and experiment2 is scored against its own truth (faults from 1.7 s), not experiment1's
    assert doc["truth"]["faults"][0]["start_s"] == pytest.approx(1.7)
    assert Path(doc["settings"]["truth"]).name == "experiment2.truth.json"
