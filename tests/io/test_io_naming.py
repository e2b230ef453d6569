"""One naming rule: log stems, truth and expectation files, bag folders (fdi_replay/naming.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from fdi_replay import naming
from fdi_replay.pipeline import find_truth
from fdi_replay.regress import derive, find_cases, truth_cases
from fdi_replay.sim.truth import truth_path as sim_truth_path

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _bag_folder(tmp_path: Path, name: str) -> Path:
    bag = tmp_path / name
    bag.mkdir()
    (bag / naming.BAG_METADATA).write_text("rosbag2_bagfile_information: {}\n")
    return bag


def test_file_loses_its_last_suffix_folder_keeps_its_name(tmp_path: Path) -> None:
    assert naming.log_stem(tmp_path / "run.v2.mcap") == "run.v2"
    assert naming.log_stem(tmp_path / "run") == "run"
    bag = _bag_folder(tmp_path, "run.v2")
    assert naming.log_stem(bag) == "run.v2"
    # a folder named with its trailing slash, before it exists
    assert naming.log_stem(str(tmp_path / "new.v3") + "/") == "new.v3"
    assert naming.truth_path(bag) == tmp_path / "run.v2.truth.json"
    assert naming.expected_path(tmp_path / "a.b.bag") == tmp_path / "a.b.expected.json"


def test_bag_folder_needs_metadata_or_storage(tmp_path: Path) -> None:
    assert naming.is_bag_folder(_bag_folder(tmp_path, "bag"))
    loose = tmp_path / "loose"
    loose.mkdir()
    (loose / "x_0.db3").write_bytes(b"")
    assert not naming.is_bag_folder(loose)
    assert naming.is_bag_folder(loose, storage=True)
    assert not naming.is_bag_folder(tmp_path / "missing", storage=True)
    (tmp_path / "file.mcap").write_bytes(b"")
    assert not naming.is_bag_folder(tmp_path / "file.mcap", storage=True)


def test_simulator_analyze_and_regress_agree_on_a_dotted_bag_folder(tmp_path: Path) -> None:
    """For ``run.v2/`` the simulator writes ``run.v2.truth.json``; the others look there."""
    bag = _bag_folder(tmp_path, "run.v2")
    truth = sim_truth_path(bag)
    assert truth.name == "run.v2.truth.json"
    doc = json.loads((SAMPLES / "experiment1_ros2.truth.json").read_text(encoding="utf-8"))
    doc["log"] = "run.v2"
    truth.write_text(json.dumps(doc), encoding="utf-8")
    # a decoy with the naive stem must not be picked
    shutil.copy(truth, tmp_path / "run.truth.json")
    assert find_truth(bag, None) == truth
    ((exp, t, log_name),) = [c for c in truth_cases([bag])]
    assert (exp.name, t, log_name) == ("run.v2.expected.json", truth, "run.v2")
    derived = derive(exp, t, log_name)
    assert derived["truth"] == "run.v2.truth.json"
    exp.write_text(json.dumps(derived), encoding="utf-8")
    assert find_cases([bag]) == [exp]
