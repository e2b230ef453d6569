"""``fdi-replay LOG ...``: options, exit codes, outputs, one-line errors."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from pathlib import Path

import pytest

from fdi_replay.cli import analyze, main


@pytest.fixture(scope="module")
def exp1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fdi_replay.sim import simulate
    from fdi_replay.sim.output import write_sim_log

    folder = tmp_path_factory.mktemp("logs")
    log, _ = write_sim_log(simulate("experiment1", duration_s=5.0, seed=1), folder / "exp1.mcap")
    return log


@pytest.fixture(scope="module")
def quiet_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fdi_replay.sim import simulate
    from fdi_replay.sim.output import write_sim_log

    folder = tmp_path_factory.mktemp("quiet")
    result = simulate("experiment1_nofault", duration_s=3.0, ideal=True)
    log, _ = write_sim_log(result, folder / "calm.mcap")
    return log


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("fdi-replay: error: ")
    return lines[0]


def test_help_states_every_default(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="fdi-replay")
    analyze.add_arguments(parser)
    for action in parser._actions:
        if action.dest in ("help", "log"):
            continue
        assert action.help and "default" in action.help, action.option_strings
    with pytest.raises(SystemExit) as stop:
        main(["some.mcap", "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for option in ("--report", "--format", "--out", "--scheme", "--robot", "--K", "--gamma",
                   "--threshold", "--calibrate", "--truth", "--position-topic",
                   "--command-topic", "--joints", "--joint-map", "--time", "--start", "--end",
                   "--rate", "--velocity", "--export", "--config", "--fail-on-fault",
                   "--strict", "--quiet"):  # fmt: skip
        assert option in out
    assert "default: adapt-detect" in out and "default: reports/" in out


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--K", "-5"], "--K must be > 0"),
        (["--gamma", "-1"], "--gamma must be >= 0"),
        (["--threshold", "-0.1"], "--threshold must be > 0"),
        (["--start", "4", "--end", "2"], "--start 4 s is not before --end 2 s"),
        (["--scheme", "magic"], "unknown scheme 'magic'"),
        (["--format", "pdf"], "unknown format 'pdf'"),
        (["--K", "abc"], "expected a number"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    exp1: Path, args: list[str], match: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(exp1), *args]) == 2
    assert match in _one_error_line(capsys.readouterr().err)


def test_malformed_config_names_file_line_and_key(
    exp1: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text('scheme = "nominal"\nthreshold = [0.02,\n', encoding="utf-8")
    assert main([str(exp1), "--config", str(cfg)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "bad.toml" in line and "line 2" in line and "threshold" in line


def test_missing_log_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "nothing.mcap")]) == 2
    assert "nothing.mcap" in _one_error_line(capsys.readouterr().err)


def test_summary_only_without_report(
    exp1: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main([str(exp1), "--out", str(out), "--scheme", "nominal"]) == 0
    text = capsys.readouterr().out
    assert "exp1.mcap" in text and "nominal:" in text and "FAULT DETECTED" in text
    assert "joint1:" in text and "type bias" in text
    assert not out.exists()


def test_full_outputs_and_fail_on_fault(
    exp1: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rep"
    export = tmp_path / "series.parquet"
    before = (hashlib.sha256(exp1.read_bytes()).hexdigest(), os.stat(exp1).st_mtime_ns)
    code = main(
        [
            str(exp1),
            "--format",
            "html,png,json",
            "--out",
            str(out),
            "--export",
            str(export),
            "--scheme",
            "nominal",
            "--fail-on-fault",
        ]
    )
    assert code == analyze.EXIT_FAULT == 3
    assert (out / "exp1.html").is_file() and export.is_file()
    assert len(list(out.glob("exp1.*.png"))) >= 4
    doc = json.loads((out / "exp1.events.json").read_text(encoding="utf-8"))
    assert doc["scheme"] == "nominal" and doc["joints"] == ["joint1", "joint2"]
    faults = [e for e in doc["events"] if e["level"] == "fault"]
    assert {e["joint"] for e in faults} == {"joint1", "joint2"}
    assert doc["metrics"]["summary"]["detected"] == 2  # truth found beside the log
    assert doc["settings"]["observer"]["K"] == 50.0
    page = (out / "exp1.html").read_text(encoding="utf-8")
    assert "scheme = [&quot;nominal&quot;]" in page  # the settings snippet
    # the input log is read only
    after = (hashlib.sha256(exp1.read_bytes()).hexdigest(), os.stat(exp1).st_mtime_ns)
    assert after == before
    assert "wrote " in capsys.readouterr().out


def test_report_flag_writes_html(exp1: Path, tmp_path: Path) -> None:
    assert main([str(exp1), "--report", "--out", str(tmp_path), "--scheme", "nominal", "-q"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["exp1.html"]


def test_no_fault_exits_0_with_fail_on_fault(
    quiet_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(quiet_log), "--fail-on-fault", "--scheme", "nominal"]) == 0
    assert "no fault detected" in capsys.readouterr().out


def test_config_file_and_command_line_precedence(
    exp1: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "run.toml"
    cfg.write_text('scheme = "adaptive"\nK = 30\nformat = "json"\n', encoding="utf-8")
    out = tmp_path / "o"
    assert main([str(exp1), "--config", str(cfg), "--K", "60", "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "exp1.events.json").read_text(encoding="utf-8"))
    assert doc["scheme"] == "adaptive"  # from the file
    assert doc["settings"]["observer"]["K"] == 60.0  # the command line wins


def test_hostile_log_name_stays_escaped_and_inside_out(exp1: Path, tmp_path: Path) -> None:
    evil = tmp_path / "<img src=x onerror=alert(1)>.mcap"
    evil.write_bytes(exp1.read_bytes())
    (tmp_path / "<img src=x onerror=alert(1)>.truth.json").write_bytes(
        exp1.with_name("exp1.truth.json").read_bytes()
    )
    out = tmp_path / "out"
    assert main([str(evil), "--report", "--out", str(out), "--scheme", "nominal", "-q"]) == 0
    (page,) = list(out.iterdir())
    text = page.read_text(encoding="utf-8")
    assert "<img src=x" not in text and "&lt;img src=x onerror=alert(1)&gt;" in text


def test_ctrl_c_exits_130_with_one_line(
    exp1: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from fdi_replay import observers

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(observers, "run_observer", interrupted)
    assert main([str(exp1), "--report"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "fdi-replay: interrupted"


@pytest.fixture(scope="module")
def renamed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A log whose joints are called shoulder and elbow, and one hostile name."""
    from fdi_replay.io.writers import JointLog, write_log
    from fdi_replay.sim import simulate

    res = simulate("experiment1", duration_s=4.0, ideal=True)
    folder = tmp_path_factory.mktemp("renamed")
    names = ("shoulder", "<script>elbow</script>")
    log = JointLog(t_ns=res.t_ns, joint_names=names, positions=res.q_meas, efforts=res.u_cmd)
    return write_log(folder / "renamed.mcap", log)


def test_joint_names_map_by_name(
    renamed: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    hostile = "<script>elbow</script>"
    assert main([str(renamed), "--scheme", "nominal"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "joint1" in line and "shoulder" in line  # both sides named
    out1, out2 = tmp_path / "a", tmp_path / "b"
    args = ["--scheme", "nominal", "--format", "json,html", "-q"]
    assert main([str(renamed), "--joints", f"shoulder,{hostile}", "--out", str(out1), *args]) == 0
    assert (
        main(
            [
                str(renamed),
                "--joint-map",
                f"joint2={hostile},joint1=shoulder",
                "--out",
                str(out2),
                *args,
            ]
        )
        == 0
    )
    first = json.loads((out1 / "renamed.events.json").read_text(encoding="utf-8"))
    second = json.loads((out2 / "renamed.events.json").read_text(encoding="utf-8"))
    assert first["events"] == second["events"]
    assert {e["joint"] for e in first["events"] if e["level"] == "fault"} == {"joint1", "joint2"}
    page = (out1 / "renamed.html").read_text(encoding="utf-8")
    assert "<script>elbow" not in page  # the page's own scripts are hashed in its CSP
    assert "joint2 ← &lt;script&gt;elbow&lt;/script&gt;" in page


@pytest.mark.slow
def test_sigint_stops_a_run_with_130_and_keeps_the_old_report(exp1: Path, tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import textwrap

    from clirun import children_get_sigint

    out = tmp_path / "out"
    assert main([str(exp1), "--report", "--out", str(out), "--scheme", "nominal", "-q"]) == 0
    before = (out / "exp1.html").read_bytes()
    script = textwrap.dedent(
        f"""
        import sys, time
        import fdi_replay.observers as observers
        from fdi_replay.cli import main

        def slow(*args, **kwargs):
            print("started", file=sys.stderr, flush=True)
            time.sleep(60)

        observers.run_observer = slow
        sys.exit(main([{str(exp1)!r}, "--report", "--out", {str(out)!r}]))
        """
    )
    with children_get_sigint():  # the Ctrl-C reaches it even when the suite runs in the background
        proc = subprocess.Popen(
            [sys.executable, "-c", script],
            stderr=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
    assert proc.stderr is not None
    assert proc.stderr.readline().strip() == "started"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.strip() == "fdi-replay: interrupted"
    assert (out / "exp1.html").read_bytes() == before
