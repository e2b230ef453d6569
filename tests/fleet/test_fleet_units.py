"""fdi-replay batch without a cluster: discovery, names, hashes, summary, worker, CLI."""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from fdi_replay import __version__
from fdi_replay.cli import batch as cli_batch
from fdi_replay.cli import main
from fdi_replay.config import Settings
from fdi_replay.errors import UsageError
from fdi_replay.fleet import command as fleet_command
from fdi_replay.fleet.cache import cache_key, content_hash
from fdi_replay.fleet.discover import find_logs, log_names
from fdi_replay.fleet.summary import (
    MIN_RATE_HOURS,
    SEVERITY,
    joints_table,
    log_status,
    logs_table,
    render_html,
    totals,
    write_summary,
)
from fdi_replay.fleet.worker import RECORD, LogTask, log_folder, process_log

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _touch(path: Path, data: bytes = b"x") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# ----------------------------------------------------------------------------- discovery


def test_find_logs_scans_folders_bag_folder_is_one_log(tmp_path: Path) -> None:
    root = tmp_path / "in"
    _touch(root / "x.mcap")
    _touch(root / "x.truth.json", b"{}")
    _touch(root / "notes.txt")
    _touch(root / ".hidden.mcap")
    _touch(root / "bag" / "metadata.yaml", b"rosbag2_bagfile_information: {}")
    _touch(root / "bag" / "bag_0.mcap")
    _touch(root / "sub" / "y.BAG")
    _touch(root / "sub" / "z.db3")
    out = root / "out"
    _touch(out / "logs" / "old.mcap")  # the batch's own output is never scanned
    _touch(root / "earlier" / "r" / "x.mcap")  # nor an earlier batch's result folder
    _touch(root / "earlier" / "r" / RECORD, b"{}")
    found = find_logs([root], exclude=[out / "logs"])
    assert [p.relative_to(root).as_posix() for p in found] == [
        "bag",
        "sub/y.BAG",
        "sub/z.db3",
        "x.mcap",
    ]


def test_find_logs_dedupes_keeps_missing_and_rejects_empty(tmp_path: Path) -> None:
    log = _touch(tmp_path / "a" / "x.mcap")
    missing = tmp_path / "nope.mcap"
    found = find_logs([log, tmp_path / "a", missing])
    assert found == [log, missing]
    (tmp_path / "empty").mkdir()
    with pytest.raises(UsageError, match="no logs found"):
        find_logs([tmp_path / "empty"])


def test_log_names_unique_safe_and_stable(tmp_path: Path) -> None:
    a = tmp_path / "a" / "exp.mcap"
    b = tmp_path / "b" / "exp.bag"
    c = tmp_path / "c" / "EXP.mcap"
    d = tmp_path / "d" / "other.mcap"
    names = log_names([a, b, d])
    assert len(set(names)) == 3
    assert names[0].startswith("exp-") and names[1].startswith("exp-")
    assert names[2] == "other"
    # adding a log that does not clash leaves the others' names as they were
    assert log_names([a, b, d, tmp_path / "e" / "new.mcap"])[:3] == names
    # case-insensitive file systems: exp and EXP would share a folder
    assert len({n.lower() for n in log_names([a, c])}) == 2
    for name in log_names([Path("../../etc/passwd"), Path("a/..hidden.mcap")]):
        assert "/" not in name and not name.startswith(".")


# ----------------------------------------------------------------------------- cache keys


def test_content_hash_reads_every_byte_and_folder_names(tmp_path: Path) -> None:
    big = bytearray(3 * (1 << 20) + 5)  # more than one read chunk
    f1 = _touch(tmp_path / "f1.bin", bytes(big))
    big[-1] = 1
    f2 = _touch(tmp_path / "f2.bin", bytes(big))
    f3 = _touch(tmp_path / "f3.bin", f1.read_bytes())
    assert content_hash(f1) == content_hash(f3) != content_hash(f2)

    bag = tmp_path / "bag"
    _touch(bag / "metadata.yaml", b"m")
    _touch(bag / "bag_0.db3", b"data")
    h0 = content_hash(bag)
    (bag / "bag_0.db3").write_bytes(b"datb")
    h1 = content_hash(bag)
    (bag / "bag_0.db3").rename(bag / "bag_1.db3")
    h2 = content_hash(bag)
    assert len({h0, h1, h2}) == 3


def test_cache_key_depends_on_every_part_not_on_key_order() -> None:
    base = {"log": "abc", "settings": {"K": [50.0], "scheme": ["adapt-detect"]}, "version": "1"}
    settings = {"scheme": ["adapt-detect"], "K": [50.0]}
    reordered = {"version": "1", "settings": settings, "log": "abc"}
    assert cache_key(base) == cache_key(reordered)
    assert cache_key(base) != cache_key({**base, "log": "abd"})
    assert cache_key(base) != cache_key({**base, "version": "2"})
    assert cache_key(base) != cache_key({**base, "settings": {"K": [40.0]}})


# ----------------------------------------------------------------------------- summary


def _event(joint: str, level: str, kind: str, peak: float = 0.05) -> dict[str, Any]:
    return {
        "joint": joint,
        "level": level,
        "type": kind,
        "peak": peak,
        "scheme": "adapt-detect",
        "start_s": 1.0,
        "end_s": 2.0,
        "start_ns": 1,
        "end_ns": 2,
        "mean": peak,
    }


def _rec(name: str, duration: float, events: list[dict[str, Any]], **kw: Any) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "log": f"/logs/{name}.mcap",
        "name": name,
        "status": "ok",
        "error": None,
        "joints": ["j1", "j2"],
        "duration_s": duration,
        "n_samples": int(duration * 1000) + 1,
        "schemes": ["adapt-detect"],
        "primary": "adapt-detect",
        "events": events,
        "fault_detected": any(e["level"] == "fault" for e in events),
        "quality": [],
        "quality_problems": 0,
        "report": f"logs/{name}/{name}.html",
        "metrics": {},
    }
    rec.update(kw)
    return rec


def _fleet() -> list[dict[str, Any]]:
    return [
        _rec("clean", 1800.0, []),
        _rec("warned", 600.0, [_event("j1", "warning", "bias")]),
        _rec(
            "one_fault",
            1800.0,
            [_event("j1", "fault", "bias", 0.2), _event("j2", "warning", "total")],
        ),
        _rec("two_faults", 1200.0, [_event("j1", "fault", "bias"), _event("j2", "fault", "total")]),
        {"log": "/logs/bad.mcap", "name": "bad", "status": "error", "error": "bad: corrupt"},
        _rec(
            "gappy",
            600.0,
            [],
            quality=[{"kind": "gap", "message": "gap of 2 s", "problem": True}],
            quality_problems=1,
        ),
    ]


def test_logs_sorted_by_severity() -> None:
    rows = logs_table(_fleet())
    assert [r["name"] for r in rows] == [
        "bad",  # a log that could not be analysed comes first: nothing is known about it
        "two_faults",  # then the most fault events
        "one_fault",
        "warned",
        "gappy",
        "clean",
    ]
    assert [r["rank"] for r in rows] == list(range(1, 7))
    ranks = [SEVERITY[r["status"]] for r in rows]
    assert ranks == sorted(ranks, reverse=True)
    assert rows[2]["faults_by_joint"] == "j1: bias ×1"
    assert rows[2]["warnings_by_joint"] == "j2: total ×1"
    assert rows[4]["quality_first"] == "gap of 2 s"
    assert log_status(_fleet()[4]) == "error"


def test_joint_rates_are_events_per_hour_of_logs_with_that_joint() -> None:
    fleet = _fleet()
    fleet.append(
        _rec("arm", 3600.0, [_event("k1", "fault", "partial")], joints=["k1"], fault_detected=True)
    )
    rows = {(r["scheme"], r["joint"]): r for r in joints_table(fleet)}
    j1 = rows[("adapt-detect", "j1")]
    # j1: 1800+600+1800+1200+600 s = 6000 s of log; 2 faults, 1 warning; the arm's hour not counted
    assert j1["hours"] == pytest.approx(6000 / 3600)
    assert j1["fault_events"] == 2 and j1["fault_bias"] == 2 and j1["warning_events"] == 1
    assert j1["faults_per_hour"] == pytest.approx(2 / (6000 / 3600))
    assert j1["logs"] == 5 and j1["logs_with_faults"] == 2
    k1 = rows[("adapt-detect", "k1")]
    assert k1["faults_per_hour"] == pytest.approx(1.0) and k1["fault_partial"] == 1
    t = totals(fleet)
    assert (t["logs"], t["analysed"], t["failed"], t["with_faults"]) == (7, 6, 1, 3)
    assert t["hours"] == pytest.approx((6000 + 3600) / 3600)


def test_joints_with_less_than_an_hour_of_log_get_counts_not_rates() -> None:
    short = [_rec("short", 86.0, [_event("j1", "fault", "bias")] * 5)]  # 0.024 h
    (row,) = [r for r in joints_table(short) if r["joint"] == "j1"]
    assert row["fault_events"] == 5 and row["hours"] == pytest.approx(86 / 3600)
    assert math.isnan(row["faults_per_hour"]) and math.isnan(row["warnings_per_hour"])
    page = render_html(logs_table(short), joints_table(short), totals(short), {})
    assert "209.3" not in page  # 5 / 0.0239 h would be shown as 209.3 faults/h
    longer = [_rec("long", MIN_RATE_HOURS * 3600, [_event("j1", "fault", "bias")] * 5)]
    (row,) = [r for r in joints_table(longer) if r["joint"] == "j1"]
    assert row["faults_per_hour"] == pytest.approx(5 / MIN_RATE_HOURS)


def test_html_escapes_log_strings_and_links_relatively() -> None:
    evil = "<script>alert(1)</script>"
    fleet = [
        _rec("x", 10.0, [_event("<j>", "fault", "bias")], log=f"/logs/{evil}.mcap", joints=["<j>"]),
        {"log": "/logs/<img src=y>.mcap", "name": "y", "status": "error", "error": "<b>broken</b>"},
        _rec(
            "a b",
            5.0,
            [],
            quality=[{"kind": "gap", "message": "<i>gap</i>", "problem": True}],
            quality_problems=1,
        ),
    ]
    page = render_html(logs_table(fleet), joints_table(fleet), totals(fleet), {"command": evil})
    for raw in (evil, "<j>", "<img src=y>", "<b>broken</b>", "<i>gap</i>"):
        assert raw not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;b&gt;broken&lt;/b&gt;" in page
    assert 'href="logs/a%20b/a%20b.html"' in page


def test_write_summary_files_agree(tmp_path: Path) -> None:
    fleet = _fleet()
    written = write_summary(fleet, tmp_path, {"version": __version__, "schemes": ["adapt-detect"]})
    names = {p.name for p in written}
    assert names == {
        "summary.html",
        "summary.json",
        *(f"{t}.{ext}" for t in ("logs", "joints", "events") for ext in ("csv", "parquet")),
    }

    def no_nan(text: str) -> None:
        raise AssertionError(f"non-standard JSON constant {text}")

    doc = json.loads((tmp_path / "summary.json").read_text(), parse_constant=no_nan)
    assert [r["name"] for r in doc["logs"]] == [r["name"] for r in logs_table(fleet)]
    assert doc["logs"][0]["status"] == "error"  # failed logs first
    assert doc["logs"][1]["faults"] == {"j1": {"bias": 1}, "j2": {"total": 1}}
    csv = pd.read_csv(tmp_path / "logs.csv")
    pq = pd.read_parquet(tmp_path / "logs.parquet")
    assert list(csv["name"]) == list(pq["name"]) == [r["name"] for r in doc["logs"]]
    assert pq["n_samples"].isna().sum() == 1  # the failed log has no samples, not NaN floats
    events = pd.read_parquet(tmp_path / "events.parquet")
    assert len(events) == sum(len(r.get("events", [])) for r in fleet)


# ----------------------------------------------------------------------------- CLI


def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli_batch.add_arguments(parser)
    return parser.parse_args(argv)


def test_batch_takes_every_single_log_option(tmp_path: Path) -> None:
    from fdi_replay.cli import analyze

    single = argparse.ArgumentParser()
    analyze.add_arguments(single)
    batch = argparse.ArgumentParser()
    cli_batch.add_arguments(batch)
    single_opts = {s for a in single._actions for s in a.option_strings}
    batch_opts = {s for a in batch._actions for s in a.option_strings}
    # --report (a batch always writes each log's report) and --truth (each log has its own)
    # belong to one log only
    assert single_opts - {"--report", "--truth"} <= batch_opts
    assert not {"--report", "--truth"} & batch_opts
    assert {"--workers", "--scheduler", "--rerun", "--retry-failed", "--log-timeout"} <= batch_opts

    a = _touch(tmp_path / "a" / "x.mcap")
    b = _touch(tmp_path / "b" / "x.mcap")
    args = _args([str(a), str(b), "--K", "40", "--out", str(tmp_path / "out")])
    assert args.log == [str(a), str(b)]
    from fdi_replay.cli.analyze import settings_from_args

    fleet_only = ("workers", "scheduler", "rerun", "retry_failed", "log_timeout")
    given = {k: v for k, v in vars(args).items() if k not in fleet_only}
    settings = settings_from_args(argparse.Namespace(**given))
    tasks = fleet_command.make_tasks(args.log, settings)
    assert settings.K == (40.0,)
    assert len({t.name for t in tasks}) == 2
    assert all(t.settings.quiet and t.formats == ("html",) for t in tasks)
    assert tasks[0].settings_key["K"] == [40.0]
    other = fleet_command.make_tasks(args.log, Settings(out=str(tmp_path / "out")))
    assert other[0].settings_key != tasks[0].settings_key
    exported = fleet_command.make_tasks(args.log, Settings(export="x.parquet", formats=("json",)))
    assert exported[0].export_suffix == ".parquet" and exported[0].formats == ("json",)
    with pytest.raises(UsageError, match="--export"):
        fleet_command.make_tasks(args.log, Settings(export="x.txt"))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--log-timeout", "0"], "--log-timeout must be a positive number"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
        (["--workers", "0"], "--workers"),
        (["--scheduler", "nonsense://x"], "--scheduler nonsense://x: cannot connect"),
    ],
)
def test_batch_rejects_options_that_make_no_sense(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    pytest.importorskip("distributed")
    log = _touch(tmp_path / "x.mcap")
    assert main(["batch", str(log), "--out", str(tmp_path / "o"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_missing_dask_is_one_clear_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed → ImportError
    log = _touch(tmp_path / "x.mcap")
    assert main(["batch", str(log), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "pip install 'fdi-replay[fleet]'" in err[0]
    assert not (tmp_path / "o").exists()


def test_exit_codes() -> None:
    ok = {"status": "ok", "fault_detected": False}
    fault = {"status": "ok", "fault_detected": True}
    bad = {"status": "error"}
    assert fleet_command.exit_code([ok, fault], fail_on_fault=False) == 0
    assert fleet_command.exit_code([ok, fault], fail_on_fault=True) == 3
    assert fleet_command.exit_code([ok, bad], fail_on_fault=False) == 1
    assert fleet_command.exit_code([fault, bad], fail_on_fault=True) == 1


# ----------------------------------------------------------------------------- the worker


def _task(log: Path, out: Path, **kw: Any) -> LogTask:
    settings = kw.pop("settings", Settings(quiet=True))
    return LogTask(
        log=str(log),
        path=str(log.resolve()),
        name=log.name.split(".")[0],
        out=str(out),
        settings=settings,
        formats=("json",),
        settings_key=settings.to_dict(),
        **kw,
    )


def test_process_log_records_caches_and_reports_errors(tmp_path: Path) -> None:
    src = tmp_path / "in"
    src.mkdir()
    for name in ("experiment1.mcap", "experiment1.truth.json"):
        shutil.copy(SAMPLES / name, src / name)
    out = tmp_path / "out"
    task = _task(src / "experiment1.mcap", out)
    rec = process_log(task)
    assert rec["status"] == "ok" and not rec["cached"], rec.get("error")
    truth = json.loads((src / "experiment1.truth.json").read_text())
    # every joint with a true fault has a fault event on it
    fault_joints = {e["joint"] for e in rec["events"] if e["level"] == "fault"}
    assert {f["joint"] for f in truth["faults"]} <= fault_joints
    assert rec["duration_s"] == pytest.approx((truth["n_samples"] - 1) / truth["rate_hz"])
    record = log_folder(out, task.name) / RECORD
    assert json.loads(record.read_text())["key"] == rec["key"]
    # small: a record carries events, not the 6001-sample time series
    assert record.stat().st_size < 20_000
    assert (out / rec["files"][0]).is_file()

    again = process_log(task)
    assert again["cached"] and again["key"] == rec["key"]
    assert not process_log(_task(src / "experiment1.mcap", out, rerun=True))["cached"]
    changed = Settings(quiet=True, K=(40.0,))
    assert not process_log(_task(src / "experiment1.mcap", out, settings=changed))["cached"]

    bad = _touch(src / "bad.mcap", b"\x89MCAP0\r\n" + b"\x00garbage" * 10)
    err = process_log(_task(bad, out))
    assert err["status"] == "error" and "bad.mcap" in err["error"]
    assert "\n" not in err["error"] and not err["cached"]
    # the failure is cached with the log's content hash: reported again, not retried ...
    assert json.loads((log_folder(out, "bad") / RECORD).read_text())["key"] == err["key"]
    again = process_log(_task(bad, out))
    assert again["cached"] and again["status"] == "error" and again["error"] == err["error"]
    # ... unless asked, or the content changed
    assert not process_log(_task(bad, out, retry_failed=True))["cached"]
    _touch(bad, b"\x89MCAP0\r\n" + b"\x00other" * 10)
    changed_bad = process_log(_task(bad, out))
    assert not changed_bad["cached"] and changed_bad["key"] != err["key"]
    missing = process_log(_task(src / "gone.mcap", out))
    assert missing["status"] == "error" and "gone.mcap" in missing["error"]


# ----------------------------------------------------------------------------- per-log settings


def test_sample_logs_carry_their_own_settings() -> None:
    """The project's sample folder as one batch: the Panda log gets its expectation's settings."""
    tasks = {t.name: t for t in fleet_command.make_tasks([str(SAMPLES)], Settings())}
    expected = json.loads((SAMPLES / "panda_faults.expected.json").read_text())["settings"]
    panda = tasks["panda_faults"].settings
    assert panda.robot == expected["robot"] == "panda"
    assert list(panda.gamma or ()) == expected["gamma"]
    assert list(panda.threshold or ()) == expected["threshold"]
    assert tasks["panda_faults"].settings_from == (str(SAMPLES / "panda_faults.fdi.toml"),)
    others = [t for n, t in tasks.items() if n != "panda_faults"]
    assert len(others) == 16 and all(t.settings.robot == "pendubot" for t in others)
    assert tasks["panda_faults"].settings_key != others[0].settings_key


def test_logs_tables_and_beside_files_layer_under_the_command_line(tmp_path: Path) -> None:
    from fdi_replay.fleet.perlog import load_batch_config

    arm = _touch(tmp_path / "arm" / "run1.mcap")
    other = _touch(tmp_path / "misc" / "run2.mcap")
    bag = tmp_path / "arm" / "bagrun"
    _touch(bag / "metadata.yaml", b"")
    (tmp_path / "arm" / "run1.fdi.toml").write_text("K = 30.0\n[detect]\nmin_duration_s = 0.01\n")
    (tmp_path / "arm" / "bagrun.fdi.toml").write_text("threshold = 0.5\n")
    cfg = tmp_path / "batch.toml"
    cfg.write_text(
        'scheme = "nominal"\nK = 60.0\n'
        '[[logs]]\nmatch = "arm/*"\nK = 45.0\ngamma = 0.02\n'
        '[[logs]]\nmatch = ["nothing*", "run2.mcap"]\nstart = 1.0\n'
    )
    top, rules = load_batch_config(cfg)
    from fdi_replay.config import settings_from

    base = settings_from(top, {"gamma": (0.05,)})  # --gamma on the command line
    tasks = fleet_command.make_tasks(
        [str(arm), str(other), str(bag)], base, rules=rules, locked=frozenset({"gamma"})
    )
    t1, t2, t3 = tasks
    assert t1.settings.K == (30.0,)  # beside file > [[logs]] > top of --config
    assert t1.settings.gamma == (0.05,)  # the command line wins over every file
    assert t1.settings.stages["detect"] == {"min_duration_s": 0.01}
    assert t1.settings.scheme == ("nominal",)
    assert t2.settings.K == (60.0,) and t2.settings.start == 1.0
    assert t3.settings.K == (45.0,) and t3.settings.threshold == (0.5,)
    assert t1.settings_from == (f"{cfg} [[logs]] table 1", str(tmp_path / "arm" / "run1.fdi.toml"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[[logs]]\nK = 1.0\n", "needs match"),
        ('[[logs]]\nmatch = "*"\nout = "x"\n', "apply to the whole batch"),
        ('[[logs]]\nmatch = "*"\nKK = 1.0\n', "unknown setting"),
        ("logs = 3\n", "[[logs]] tables"),
    ],
)
def test_bad_logs_tables_are_one_clear_error(tmp_path: Path, text: str, message: str) -> None:
    from fdi_replay.errors import ConfigError
    from fdi_replay.fleet.perlog import load_batch_config

    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        load_batch_config(cfg)
    assert str(cfg) in str(err.value)
