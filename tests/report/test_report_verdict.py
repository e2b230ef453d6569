"""The answer first: verdict per joint, report-wide warnings, model mismatch, candidates."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np

from fdi_replay.report import write_reports
from fdi_replay.report.glossary import GLOSSARY
from fdi_replay.report.synthetic import synthetic_input
from fdi_replay.report.verdict import evidence, finite_residual, joint_verdicts
from fdi_replay.results import Event, JointMismatch


def _event(**kw: object) -> Event:
    base: dict[str, object] = {
        "joint": "joint1", "start_s": 3.0, "end_s": 4.0, "start_ns": 0, "end_ns": 1,
        "peak": 0.05, "mean": 0.048, "sign": 1, "level": "fault", "kind": "bias",
        "fit": {"b": 0.049, "r2": 0.98}, "scheme": "adapt-detect",
    }  # fmt: skip
    base.update(kw)
    return Event(**base)  # type: ignore[arg-type]


def test_verdicts_of_the_synthetic_experiment() -> None:
    # the synthetic log has a bias on joint1 from 3 s and a total failure of joint2 from 3.5 s
    v = {x.joint: x for x in joint_verdicts(synthetic_input())}
    assert v["joint1"].verdict == "fault" and v["joint2"].verdict == "fault"
    assert v["joint1"].first is not None and 3.0 <= v["joint1"].first.start_s < 3.1
    assert v["joint2"].first is not None and 3.5 <= v["joint2"].first.start_s < 3.6


def test_mismatch_beats_fault_and_warnings_are_not_faults() -> None:
    data = synthetic_input()
    det = data.outcomes[0].detection
    det.mismatch = [JointMismatch("joint2", -0.2, 0.9, "identify the robot", "adapt-detect")]
    det.events = [e for e in det.events if e.joint == "joint2"] + [
        _event(level="warning", kind="unknown", fit={})
    ]
    v = {x.joint: x for x in joint_verdicts(data)}
    assert v["joint2"].verdict == "model mismatch"
    assert v["joint2"].mismatch is not None and v["joint2"].mismatch.advice == "identify the robot"
    assert v["joint1"].verdict == "healthy" and v["joint1"].n_warnings == 1


def test_joint_without_residual_is_not_analysed() -> None:
    data = synthetic_input()
    data.outcomes[0].result.r[:, 1] = np.nan
    data.outcomes[0].detection.events = [
        e for e in data.outcomes[0].detection.events if e.joint != "joint2"
    ]
    v = {x.joint: x.verdict for x in joint_verdicts(data)}
    assert v == {"joint1": "fault", "joint2": "not analysed"}


def test_a_residual_finite_anywhere_is_one_to_analyse() -> None:
    o = synthetic_input().outcomes[0]
    # longer than the synthetic log: several of the blocks the search goes by
    r = np.tile(o.result.r, (9, 1))
    o = dataclasses.replace(o, result=dataclasses.replace(o.result, r=r))
    r[:, 1] = np.nan
    assert finite_residual(o, "joint1") and not finite_residual(o, "joint2")
    for k in (r.shape[0] - 1, r.shape[0] // 2, 0):  # late, in the middle, first
        r[:, 1] = np.nan
        r[k, 1] = 0.0
        assert finite_residual(o, "joint2")
    r[:, 1] = np.inf  # infinite is not finite
    assert not finite_residual(o, "joint2")
    assert not finite_residual(o, "joint9")  # not a joint of the scheme


def test_evidence_names_the_fit_and_r2() -> None:
    assert evidence(_event()) == "fit u_f = b with b = +0.049 N·m, R² = 0.98"
    partial = evidence(_event(kind="partial", fit={"c": 0.5, "r2": 0.9}))
    assert "c = 0.5" in partial and "50 %" in partial and "R² = 0.90" in partial
    unknown = evidence(_event(kind="unknown", candidate="partial", fit={"r2": 0.4}))
    assert "best candidate partial" in unknown and "R² = 0.40" in unknown


def test_report_puts_warnings_verdict_and_timeline_first(tmp_path: Path) -> None:
    data = synthetic_input()
    data.warnings = ["the robot model <b>does not fit</b> the log's torques"]
    det = data.outcomes[0].detection
    det.mismatch = [JointMismatch("joint2", 0.21, 0.95, "run fdi-replay identify", "")]
    det.events = [
        dataclasses.replace(e, kind="unknown", candidate="partial", fit={"r2": 0.41})
        if e.joint == "joint1"
        else e
        for e in det.events
    ]
    (page,) = write_reports(data, tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    top = text[: text.index("<h2>Events</h2>")]
    # report-wide warning, escaped, above the verdict
    assert "the robot model &lt;b&gt;does not fit&lt;/b&gt;" in top
    assert top.index("Warnings") < top.index("<h2>Verdict</h2>")
    row1 = re.search(r"<tr><th class='joint'>joint1</th>(.*?)</tr>", top)
    row2 = re.search(r"<tr><th class='joint'>joint2</th>(.*?)</tr>", top)
    assert row1 is not None and row2 is not None
    assert ">fault<" in row1.group(1) and "3.010 s" in row1.group(1)
    assert "best candidate partial" in row1.group(1) and "R² = 0.41" in row1.group(1)
    assert ">model mismatch<" in row2.group(1)
    assert "0.21 N·m" in row2.group(1) and "run fdi-replay identify" in row2.group(1)
    assert "id='fig-timeline'" in top


def test_a_single_healthy_joint_is_named_in_its_row(tmp_path: Path) -> None:
    data = synthetic_input()
    det = data.outcomes[0].detection
    det.events = [e for e in det.events if e.joint != "joint2"]
    (page,) = write_reports(data, tmp_path, ["html"])
    top = page.read_text(encoding="utf-8").split("<h2>Events</h2>")[0]
    row = re.search(r"<tr><th class='joint'>joint2</th>(.*?)</tr>", top)
    assert row is not None and ">healthy<" in row.group(1)
    assert "no event in any scheme" in row.group(1)


def test_glossary_covers_the_words_of_the_issue(tmp_path: Path) -> None:
    terms = " ".join(t for t, _ in GLOSSARY)
    for word in ("residual", "threshold", "warning vs fault", "peak", "mean", "b and c"):
        assert word in terms
    for word in ("delay", "isolation", "model mismatch"):
        assert word in terms
    (page,) = write_reports(synthetic_input(), tmp_path, ["html"])
    text = page.read_text(encoding="utf-8")
    assert text.count("<dt>") == len(GLOSSARY)
    readme = (Path(__file__).parents[2] / "README.md").read_text(encoding="utf-8")
    for term, _ in GLOSSARY:
        assert f"**{term}**" in readme, term
