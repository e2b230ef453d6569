"""fdi-replay batch on a real Dask LocalCluster (2 worker processes) over sample logs.

One cluster for the module (starting worker processes costs seconds); the CLI
reaches it with ``--scheduler``, the same code path as a remote cluster.
"""

from __future__ import annotations

import html
import importlib.util
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import pandas as pd
import pytest

from fdi_replay.cli import main
from fdi_replay.fleet.summary import MIN_RATE_HOURS, SEVERITY
from fdi_replay.fleet.worker import RECORD

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"

#: worker processes and Dask clusters: tens of seconds; one pytest worker runs them all, so
#: the module's cluster and first batch are made once (``--dist loadgroup``)
pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("fleet-cluster"),  # with every user of conftest's dask_cluster
    # imported by the tests that run, not by every pytest worker collecting this module
    pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="no Dask"),
]


@pytest.fixture(scope="module")
def cluster(dask_cluster: str) -> str:
    """The session's LocalCluster of 2 processes (``conftest.dask_cluster``)."""
    return dask_cluster


def _copy(name: str, dest: Path, as_name: str | None = None) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    src = SAMPLES / name
    target = dest / (as_name or name)
    if src.is_dir():
        shutil.copytree(src, target)
    else:
        shutil.copy(src, target)
    stem = name.split(".", maxsplit=1)[0]
    truth = SAMPLES / f"{stem}.truth.json"
    if truth.is_file() and as_name is None:
        shutil.copy(truth, dest / truth.name)
    return target


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fleet")
    _copy("experiment1.mcap", root / "a")
    _copy("experiment1_nofault.mcap", root / "b", as_name="experiment1.mcap")  # same stem
    _copy("experiment1_ros2mcap", root)  # a bag folder: one log
    _copy("experiment2_ros1.bag", root)
    (root / "bad<b>.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x07garbage" * 50)  # corrupt
    (root / "empty.bag").write_bytes(b"")
    return root


def _batch(cluster: str, *argv: str) -> int:
    return main(["batch", *argv, "--scheduler", cluster, "--quiet"])


def _summary(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return doc


@pytest.fixture(scope="module")
def first_run(cluster: str, fleet: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out")
    assert _batch(cluster, str(fleet), "--out", str(out)) == 1  # two bad logs
    return out


def test_every_log_in_summary_bad_ones_with_their_error(first_run: Path, fleet: Path) -> None:
    doc = _summary(first_run)
    logs = {Path(r["log"]).relative_to(fleet).as_posix(): r for r in doc["logs"]}
    assert set(logs) == {
        "a/experiment1.mcap",
        "b/experiment1.mcap",
        "experiment1_ros2mcap",
        "experiment2_ros1.bag",
        "bad<b>.mcap",
        "empty.bag",
    }
    for bad in ("bad<b>.mcap", "empty.bag"):
        assert logs[bad]["status"] == "error"
        assert bad in logs[bad]["error"] and "\n" not in logs[bad]["error"]
    assert doc["totals"]["failed"] == 2 and doc["totals"]["analysed"] == 4
    # the bag folder is one log, under its own name (its inner .mcap was not taken separately)
    assert logs["experiment1_ros2mcap"]["name"] == "experiment1_ros2mcap"
    # same stem in two folders: two names, two reports
    a, b = logs["a/experiment1.mcap"], logs["b/experiment1.mcap"]
    assert a["name"] != b["name"] and a["report"] != b["report"]
    assert doc["workers"] == 2


def test_faults_found_where_the_truth_has_them(first_run: Path, fleet: Path) -> None:
    doc = _summary(first_run)
    with_truth = [r for r in doc["logs"] if r["status"] != "error" and r["truth_faults"]]
    assert len(with_truth) == 3
    for r in with_truth:
        path = Path(r["log"])
        truth_file = path.parent / f"{path.name.split('.')[0]}.truth.json"
        truth = {f["joint"] for f in json.loads(truth_file.read_text())["faults"]}
        assert truth <= set(r["faults"]), r["log"]
        assert r["status"] == "fault"


def test_logs_sorted_by_severity_and_linked(first_run: Path) -> None:
    doc = _summary(first_run)
    ranks = [SEVERITY[r["status"]] for r in doc["logs"]]
    assert ranks == sorted(ranks, reverse=True)
    page = (first_run / "summary.html").read_text()
    hrefs = re.findall(r'href="([^"]+)"', page)
    reports = [h for h in hrefs if h.startswith("logs/")]
    assert len(reports) == 4
    for h in reports:
        target = first_run / unquote(html.unescape(h))
        assert target.is_file() and target.suffix == ".html"
    assert "bad<b>" not in page and "bad&lt;b&gt;.mcap" in page


def test_tables_agree_and_rates_are_per_hour(first_run: Path) -> None:
    doc = _summary(first_run)
    logs_csv = pd.read_csv(first_run / "logs.csv")
    assert list(logs_csv["name"]) == [r["name"] for r in doc["logs"]]
    events = pd.read_parquet(first_run / "events.parquet")
    joints = pd.read_csv(first_run / "joints.csv")
    hours = sum(r["duration_s"] for r in doc["logs"] if r["status"] != "error") / 3600
    assert hours < MIN_RATE_HOURS  # seconds of log: counts, no rates
    for _, j in joints.iterrows():
        ev = events[(events.joint == j["joint"]) & (events.scheme == j["scheme"])]
        assert j["fault_events"] == int((ev.level == "fault").sum())
        assert j["hours"] == pytest.approx(hours)
        assert pd.isna(j["faults_per_hour"]) and pd.isna(j["warnings_per_hour"])


def test_results_are_small_records(first_run: Path) -> None:
    for rec in (first_run / "logs").glob(f"*/{RECORD}"):
        data = json.loads(rec.read_text())
        if data["status"] == "error":  # a cached failure: its error line, nothing else
            assert data["error"] and "n_samples" not in data
            continue
        assert data["n_samples"] > 4000
        assert rec.stat().st_size < 20_000  # events and findings, not thousands of samples


def test_rerun_skips_up_to_date_logs_and_redoes_changed_ones(
    cluster: str, fleet: Path, first_run: Path
) -> None:
    reports = {p: p.stat().st_mtime_ns for p in (first_run / "logs").glob("*/*.html")}
    assert _batch(cluster, str(fleet), "--out", str(first_run)) == 1
    doc = _summary(first_run)
    ok = [r for r in doc["logs"] if r["status"] != "error"]
    assert len(ok) == 4 and all(r["cached"] for r in ok)
    assert {p: p.stat().st_mtime_ns for p in reports} == reports
    assert doc["totals"]["failed"] == 2  # bad logs: their cached failure, not tried again
    failed = [r for r in doc["logs"] if r["status"] == "error"]
    assert [r["status"] for r in doc["logs"][:2]] == ["error", "error"]  # failed logs first
    assert all(r["cached"] for r in failed)
    assert _batch(cluster, str(fleet), "--out", str(first_run), "--retry-failed") == 1
    failed = [r for r in _summary(first_run)["logs"] if r["status"] == "error"]
    assert len(failed) == 2 and not any(r["cached"] for r in failed)

    # new content under the same name: only that log is analysed again
    changed = fleet / "b" / "experiment1.mcap"
    shutil.copy(SAMPLES / "experiment2_nofault.mcap", changed)
    assert _batch(cluster, str(fleet), "--out", str(first_run)) == 1
    doc = _summary(first_run)
    by_log = {r["log"]: r for r in doc["logs"]}
    assert not by_log[str(changed)]["cached"]
    assert by_log[str(changed)]["duration_s"] == pytest.approx(4.0)  # experiment2 is 4 s
    assert sum(1 for r in doc["logs"] if r["cached"] and r["status"] != "error") == 3

    # a log whose record never got written (batch interrupted): analysed again, alone
    lost = next(r for r in doc["logs"] if r["log"].endswith("experiment2_ros1.bag"))
    (first_run / "logs" / lost["name"] / RECORD).unlink()
    assert _batch(cluster, str(fleet), "--out", str(first_run)) == 1
    redone = [
        r["log"] for r in _summary(first_run)["logs"] if r["status"] != "error" and not r["cached"]
    ]
    assert redone == [lost["log"]]

    # other settings: analysed again
    one = fleet / "a" / "experiment1.mcap"
    assert _batch(cluster, str(one), "--out", str(first_run), "--K", "40") == 0
    assert not _summary(first_run)["logs"][0]["cached"]


def test_fail_on_fault_exit_code(cluster: str, fleet: Path, first_run: Path) -> None:
    one = str(fleet / "experiment1_ros2mcap")
    assert _batch(cluster, one, "--out", str(first_run)) == 0
    assert _batch(cluster, one, "--out", str(first_run), "--fail-on-fault") == 3


def test_local_cluster_path_and_stdout(
    fleet: Path, first_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one = str(fleet / "experiment1_ros2mcap")
    assert (
        main(["batch", one, str(fleet / "empty.bag"), "--out", str(first_run), "--workers", "1"])
        == 1
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("batch: 2 log(s), 1 analysed (1 up to date), 1 failed")
    assert any(line.startswith("  FAILED") and "empty.bag" in line for line in lines)
    assert lines[-1] == f"summary: {first_run / 'summary.html'}"
    assert _summary(first_run)["workers"] == 1
    assert os.path.isfile(first_run / "summary.html")


def test_a_mixed_robot_folder_is_one_batch_with_exit_0(
    cluster: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """panda_faults.mcap needs --robot panda: its <stem>.fdi.toml says so, beside a Pendubot log."""
    pytest.importorskip("pinocchio")
    folder = tmp_path_factory.mktemp("mixed")
    for name in ("panda_faults.mcap", "panda_faults.truth.json", "panda_faults.fdi.toml"):
        shutil.copy(SAMPLES / name, folder / name)
    _copy("experiment1.mcap", folder)
    out = tmp_path_factory.mktemp("mixed_out")
    assert _batch(cluster, str(folder), "--out", str(out)) == 0
    logs = {r["name"]: r for r in _summary(out)["logs"]}
    assert logs["panda_faults"]["robot"] != logs["experiment1"]["robot"]
    assert len(logs["panda_faults"]["joints"].split(",")) == 7
    truth = json.loads((folder / "panda_faults.truth.json").read_text())
    assert {f["joint"] for f in truth["faults"]} <= set(logs["panda_faults"]["faults"])
