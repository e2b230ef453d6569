"""`fdi-replay regress`: expectations derived from truth, and replays against them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from fdi_replay.cli import main
from fdi_replay.errors import ConfigError
from fdi_replay.expectations import TOLERANCES, ExpectedEvent, ExpectedRun, load_expectation
from fdi_replay.regress import check_run, derive, dump, truth_cases
from fdi_replay.results import Event, load_truth

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
EXPECTATIONS = sorted(SAMPLES.glob("*.expected.json"))


def test_every_sample_log_has_an_expectation() -> None:
    truths = sorted(SAMPLES.glob("*.truth.json"))
    assert truths
    for t in truths:
        stem = t.name[: -len(".truth.json")]
        assert (SAMPLES / f"{stem}.expected.json").is_file(), stem


@pytest.mark.parametrize("path", EXPECTATIONS, ids=lambda p: p.name)
def test_expectation_agrees_with_its_truth(path: Path) -> None:
    """Each stored expectation is exactly what its truth and the tolerances give."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["source"] == "truth"
    truth = load_truth(SAMPLES / doc["truth"])
    assert dump(derive(path, SAMPLES / doc["truth"], doc["log"])) == path.read_text("utf-8")
    for run in doc["runs"]:
        assert len(run["events"]) == len(truth.faults)
        for exp, fault in zip(run["events"], truth.faults, strict=True):
            assert (exp["joint"], exp["type"]) == (fault.joint, fault.kind)
            assert exp["start_s"] == fault.start_s and exp["end_s"] == fault.end_s
            lo, hi = exp["start_window"]
            assert lo <= fault.start_s <= hi
            assert hi - fault.start_s <= 0.1 + 1e-9


def test_small_bias_below_the_threshold_is_not_required() -> None:
    """r settles at b (5): a bias under 1.5 × the threshold cannot be promised."""
    doc = json.loads((SAMPLES / "small_bias.expected.json").read_text("utf-8"))
    (event,) = doc["runs"][0]["events"]
    assert event["required"] is False
    b = load_truth(SAMPLES / "small_bias.truth.json").faults[0].params["b"]
    assert abs(b) < TOLERANCES["detectable_factor"] * TOLERANCES["fault_threshold"]
    big = json.loads((SAMPLES / "bias_joint1.expected.json").read_text("utf-8"))
    assert big["runs"][0]["events"][0]["required"] is True


def _event(joint: str, start: float, end: float, kind: str = "bias", level: str = "fault") -> Event:
    return Event(
        joint=joint, start_s=start, end_s=end, start_ns=0, end_ns=0, peak=0.05, mean=0.05,
        sign=1, level=level, kind=kind,  # type: ignore[arg-type]
        fit={"confirm_s": start + 0.005},
    )  # fmt: skip


RUN = ExpectedRun(
    scheme="adapt-detect",
    events=(ExpectedEvent("joint1", "bias", 3.0, 4.0, (2.995, 3.1), (3.7, 4.3)),),
    false_alarm_after_s=2.0,
)


def test_check_run_passes_a_matching_event_and_reports_its_delay() -> None:
    out = check_run("x", RUN, [_event("joint1", 3.03, 4.05)])
    assert out.passed and out.delays_s == [pytest.approx(0.035)]


@pytest.mark.parametrize(
    ("events", "problem"),
    [
        ([], "missed"),
        ([_event("joint2", 3.03, 4.05)], "missed"),  # isolated to the wrong joint
        ([_event("joint1", 3.2, 4.05)], "missed"),  # too late
        ([_event("joint1", 3.03, 4.05, kind="partial")], "classified as partial"),
        ([_event("joint1", 3.03, 3.3)], "ended at"),
        ([_event("joint1", 3.03, 4.05), _event("joint2", 5.0, 5.2)], "false alarm"),
    ],
)
def test_check_run_fails_on_each_kind_of_mismatch(events: list[Event], problem: str) -> None:
    out = check_run("x", RUN, events)
    assert not out.passed
    assert any(problem in p for p in out.problems), out.problems


def test_warnings_and_early_events_are_not_false_alarms() -> None:
    events = [
        _event("joint1", 3.03, 4.05),
        _event("joint2", 5.0, 5.2, level="warning"),
        _event("joint2", 0.5, 0.8),  # before false_alarm_after_s
    ]
    assert check_run("x", RUN, events).passed


@pytest.mark.slow
def test_regress_passes_on_the_sample_logs(capsys: pytest.CaptureFixture[str]) -> None:
    """The whole regression, as `fdi-replay regress sample_logs/` runs it."""
    rc = main(["regress", str(SAMPLES), "--format", "json", "--quiet"])
    doc = json.loads(capsys.readouterr().out)
    failed = [r for r in doc["runs"] if r["status"] == "FAIL"]
    assert rc == 0 and doc["passed"], failed
    logs = {r["log"] for r in doc["runs"]}
    for fmt in ("experiment1.mcap", "experiment1_ros1.bag", "experiment1_ros2"):
        assert fmt in logs
    ran = [r for r in doc["runs"] if r["status"] == "PASS"]
    assert len(ran) >= 30


def _copy_case(tmp_path: Path, stem: str, log: str) -> Path:
    for name in (log, f"{stem}.truth.json", f"{stem}.expected.json"):
        src = SAMPLES / name
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, tmp_path / name)
    return tmp_path / f"{stem}.expected.json"


def test_regress_fails_when_the_expectation_is_wrong(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = _copy_case(tmp_path, "bias_joint1", "bias_joint1.mcap")
    doc = json.loads(exp.read_text("utf-8"))
    for run in doc["runs"]:
        run["events"][0]["joint"] = "joint2"  # claim the fault is on the other joint
    exp.write_text(json.dumps(doc), "utf-8")
    rc = main(["regress", str(tmp_path), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "FAIL" in out and "missed joint2" in out and "false alarm" in out


def test_update_derives_from_truth_and_shows_the_diff(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = _copy_case(tmp_path, "bias_joint1", "bias_joint1.mcap")
    truth_path = tmp_path / "bias_joint1.truth.json"
    truth = json.loads(truth_path.read_text("utf-8"))
    truth["faults"][0]["start_s"] = 2.25  # a deliberate change of the truth
    truth_path.write_text(json.dumps(truth), "utf-8")
    assert main(["regress", str(tmp_path), "--update"]) == 0
    out = capsys.readouterr().out
    removed = [ln for ln in out.splitlines() if ln.startswith("-") and '"start_s"' in ln]
    added = [ln for ln in out.splitlines() if ln.startswith("+") and '"start_s"' in ln]
    assert removed and all("2.0," in ln for ln in removed)
    assert added and all("2.25," in ln for ln in added)
    doc = json.loads(exp.read_text("utf-8"))
    assert all(r["events"][0]["start_s"] == 2.25 for r in doc["runs"])
    assert main(["regress", str(tmp_path), "--update"]) == 0
    assert "0 expectation file(s) written" in capsys.readouterr().out


def test_hand_written_expectation_for_a_log_without_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A user's own log: no truth file, events the user confirmed, never rewritten."""
    shutil.copy2(SAMPLES / "experiment1.mcap", tmp_path / "robot_run.mcap")
    hand = {
        "log": "robot_run.mcap",
        "source": "hand",
        "settings": {"robot": "pendubot"},
        "runs": [{
            "scheme": "adapt-detect",
            "events": [
                {"joint": "joint1", "type": "bias", "start_s": 3.0, "end_s": 4.0,
                 "start_window": [2.9, 3.2], "end_window": [3.5, 4.5]},
                {"joint": "joint2", "type": None, "start_s": 3.5, "end_s": 4.5,
                 "start_window": [3.4, 3.7], "end_window": [4.0, 5.0]},
            ],
            "false_alarms": {"after_s": 2.0, "max_count": 0},
        }],
    }  # fmt: skip
    path = tmp_path / "robot_run.expected.json"
    path.write_text(json.dumps(hand), "utf-8")
    assert main(["regress", str(path), "--quiet"]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    assert truth_cases([tmp_path]) == []
    main(["regress", str(tmp_path), "--update"])
    assert json.loads(path.read_text("utf-8")) == hand


def test_malformed_expectation_is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "x.expected.json"
    bad.write_text('{"log": "x.mcap", "runs": [{"events": []}]}', "utf-8")
    with pytest.raises(ConfigError, match=r"x\.expected\.json: malformed expectation"):
        load_expectation(bad)
    escape = tmp_path / "y.expected.json"
    escape.write_text('{"log": "../../etc/passwd", "runs": []}', "utf-8")
    assert main(["regress", str(escape)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must name a file beside it" in err
