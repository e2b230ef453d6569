"""One command line: the same options, spelled and described the same way, everywhere."""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

import pytest

from fdi_replay.cli import main
from fdi_replay.cli.info import topic_table
from fdi_replay.cli.main import ANALYZE, SUBCOMMANDS, load_command
from fdi_replay.cli.options import READING_OPTIONS, HelpFormatter
from fdi_replay.io.describe import MAX_RATE_HZ
from fdi_replay.robots.loader import builtin_names

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
REALDATA = Path(__file__).resolve().parents[3] / "shared" / "realdata"

#: command -> reading options it must take (info takes no window: it reads no samples)
READS = {
    "analyze": READING_OPTIONS,
    "batch": READING_OPTIONS,
    "identify": READING_OPTIONS,
    "info": ("position_topic", "command_topic", "msg_dir", "strict"),
}
QUIET = ("analyze", "batch", "identify", "regress", "simulate")
OUT = ("analyze", "batch", "identify", "simulate")
#: options whose value differs by command: -o is a folder, a robot file or a log; --format
#: report formats or a table/json choice; --report a flag or a folder; identify's --velocity
DIFFERENT = {"--out", "--format", "--report", "--velocity"}


def _parser(name: str) -> argparse.ArgumentParser:
    module = ANALYZE[0] if name == "analyze" else SUBCOMMANDS[name][0]
    parser = argparse.ArgumentParser(prog=f"fdi-replay {name}", formatter_class=HelpFormatter)
    load_command(module).add_arguments(parser)
    return parser


def _actions(name: str) -> dict[str, argparse.Action]:
    return {a.dest: a for a in _parser(name)._actions}


def test_every_command_takes_the_shared_options_spelled_the_same() -> None:
    reference = _actions("analyze")
    for name, dests in READS.items():
        acts = _actions(name)
        for dest in dests:
            assert dest in acts, (name, dest)
            a, ref = acts[dest], reference[dest]
            assert a.option_strings == ref.option_strings, (name, dest)
            assert a.metavar == ref.metavar and a.help == ref.help, (name, dest)
    for name in QUIET:
        assert _actions(name)["quiet"].option_strings == ["-q", "--quiet"], name
    for name in OUT:
        assert _actions(name)["out"].option_strings == ["-o", "--out"], name


def test_reading_options_parse_alike_and_reach_the_settings() -> None:
    from fdi_replay.cli.analyze import settings_from_args

    argv = ["x.mcap", "--position-topic", "/js", "--command-topic", "/cmd.data",
            "--joints", "a,b", "--joint-map", "joint1=a", "--time", "log", "--start", "1",
            "--end", "2", "--msg-dir", "msgs", "--strict"]  # fmt: skip
    s = settings_from_args(_parser("analyze").parse_args(argv))
    assert (s.position_topic, s.command_topic, s.joints) == ("/js", "/cmd.data", ("a", "b"))
    assert s.joint_map == {"joint1": "a"} and s.time == "log" and (s.start, s.end) == (1, 2)
    assert s.msg_dir == "msgs" and s.strict
    ident = _parser("identify").parse_args([*argv, "-o", "m.toml"])
    assert ident.msg_dir == "msgs" and ident.out == "m.toml"


def test_help_states_each_default_once_and_metavars_are_uniform(
    capsys: pytest.CaptureFixture[str],
) -> None:
    seen: dict[str, str | tuple[str, ...] | None] = {}
    for name in ("analyze", "batch", "identify", "info", "regress", "simulate"):
        parser = _parser(name)
        text = parser.format_help()
        flat = " ".join(text.split())
        assert "(default: )" not in flat, name
        for a in parser._actions:
            if not a.option_strings or a.help == argparse.SUPPRESS:
                continue
            shown = HelpFormatter("x")._expand_help(a)
            assert shown.count("default") <= 1, (name, a.dest, shown)
            if a.nargs == 0:
                continue
            # an explicit metavar (TOPIC, S, DIR), never argparse's POSITION_TOPIC / START
            assert a.metavar is not None or a.choices is not None, (name, a.dest)
            if a.option_strings[-1] not in DIFFERENT:
                assert seen.setdefault(a.option_strings[-1], a.metavar) == a.metavar, (name, a)


def test_descriptions_name_every_format_and_robot() -> None:
    flat = " ".join(_parser("analyze").format_help().split())
    assert "CSV/Parquet" in flat and "MCAP" in flat and "ROS 2" in flat
    robot = _actions("analyze")["robot"].help or ""
    assert "URDF" in robot and all(n in robot for n in builtin_names())
    assert "panda" in builtin_names()
    assert "CSV/Parquet" in " ".join(_parser("info").format_help().split())


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("fdi-replay: error: "), err
    return lines[0]


def test_robot_errors_list_builtins_and_missing_files_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = str(SAMPLES / "experiment1.mcap")
    assert main([log, "-q", "--robot", "fetch"]) == 2
    line = _error(capsys)
    assert all(n in line for n in builtin_names())
    missing = tmp_path / "x.urdf"
    assert main([log, "-q", "--robot", str(missing)]) == 2
    line = _error(capsys)
    assert "no such file" in line and "Pinocchio" not in line and str(missing) in line


def test_analyze_alias(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = str(SAMPLES / "experiment1.mcap")
    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    assert "usage: fdi-replay analyze" in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert "analyze" in capsys.readouterr().out
    a = tmp_path / "a"
    b = tmp_path / "b"
    assert main(["analyze", log, "--out", str(a), "--format", "json"]) == 0
    first = capsys.readouterr().out
    assert main([log, "-o", str(b), "--format", "json"]) == 0
    second = capsys.readouterr().out
    assert first.replace(str(a), "") == second.replace(str(b), "")
    assert "FAULT DETECTED" in first and (a / "experiment1.events.json").is_file()


def test_info_names_the_bag_folders_one_level_down(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outer = tmp_path / "recordings"
    shutil.copytree(SAMPLES / "experiment1_ros2mcap", outer / "run_a")
    shutil.copytree(SAMPLES / "experiment1_ros2mcap", outer / "run_b")
    assert main(["info", str(outer)]) == 2
    line = _error(capsys)
    assert str(outer / "run_a") in line and str(outer / "run_b") in line
    assert main(["info", str(outer / "run_a")]) == 0


def test_info_table_is_aligned_and_rates_are_sane() -> None:
    topics: list[dict[str, object]] = [
        {"name": "/a", "msgtype": "x/msg/T", "encoding": "cdr", "count": 1, "rate_hz": None},
        {"name": "/long/topic/name", "msgtype": "rosbag2_interfaces/msg/WriteSplitEventLonger",
         "encoding": "ros1", "count": 123456, "rate_hz": 1000.0},
    ]  # fmt: skip
    lines = topic_table(topics)
    # the type and encoding columns start at the same place on every line
    starts = [[m.start() for m in re.finditer(r"(?<=  )\S", ln)] for ln in lines]
    assert starts[0][:2] == starts[1][:2]
    assert len(lines[0]) == len(lines[1])  # right-aligned counts and rates end together
    assert lines[0].endswith(" -") and lines[1].endswith("1000.00 Hz")


@pytest.mark.skipif(not REALDATA.is_dir(), reason="the shared realdata folder is absent")
def test_info_on_split_bags_shows_no_impossible_rate(capsys: pytest.CaptureFixture[str]) -> None:
    for bag in ("wbag_split_db3/wbag", "wbag_split_mcap/wbag", "services_db3"):
        path = REALDATA / "ros2" / bag
        if bag == "services_db3":
            path = path / "bag_with_topics_and_service_events"
        assert main(["info", str(path), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        for t in info["topics"]:
            rate = t["rate_hz"]
            assert rate is None or rate <= MAX_RATE_HZ, (bag, t)
            if t["count"] < 2:
                assert rate is None
        if bag.startswith("wbag"):  # 2 µs of synthetic stamps: said, not shown as a rate
            assert any("no rate shown" in n for n in info["notes"])
