"""Benchmark: the whole analysis of a log against merely decoding it (mcap + rosbags).

    python benchmarks/bench_end_to_end.py                  # all logs (long: ~30 min)
    python benchmarks/bench_end_to_end.py --only 10min     # the quick one
    python benchmarks/bench_end_to_end.py --only 1h,panda-1h --cache /tmp/fdi-bench

Logs (made once with the simulator into ``--cache``, reused on later runs):

* ``10min``: the bundled ``long`` scenario, 10 minutes of a 2-joint Pendubot at
  1 kHz with periodic bias, partial and joint-2 faults (600 k samples, 1.2 M messages);
* ``1h``: the same robot and faults repeated every 10 minutes for one hour;
* ``panda-1h``: one hour of the 7-joint Panda (``urdf`` extra, Pinocchio), a bias on
  joint 2 and a 50 % loss on joint 4 every 10 minutes. Its commands are the torques
  that produce a smooth trajectory, by inverse dynamics (Pinocchio's RNEA plus the
  model's friction), the faults added to the command as u_f = u_cmd − u_applied:
  the forward simulator (``fdi_replay.sim.urdf``, RK4 in Python) would take over
  an hour for 3.6 M samples.

For each log, in one run and side by side: the decode-only baseline (``mcap``'s
reader and rosbags' ``deserialize_cdr`` over every message), the tool's stages
(read, differentiate, observers, detect, report: the functions ``analyze_log`` calls,
each timed around its call, after a warm-up on a short log so compiled kernels are
loaded), and the whole command as the user runs it (a subprocess, start-up included),
each with its ratio to the baseline. The whole command runs ``--repeat`` times (3):
its median, the range, and the largest peak RSS (MiB, from ``/usr/bin/time -v`` when
present, else ``getrusage`` of the children). A baseline under a minute is taken again
after the case's commands, and the ratios are to the mean of the two: this machine's
speed moves by 10-30 % within minutes, and a ratio of a baseline taken before to
commands run after would follow it.

A second table (``--only`` any, skipped with ``--no-short``) times what a short log
costs: ``fdi-replay --help`` as a whole command (the median and the slowest of seven
runs) and the HTML report of each sample log in process (what ``batch`` writes per log,
after a warm-up), against the issue's 0.3 s for each. The package is byte-compiled
first (:func:`byte_compile`), as an installed one is.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_logs" / "experiment1.mcap"
FDI = [sys.executable, "-m", "fdi_replay"]


@dataclass
class Case:
    """One log and the commands run on it."""

    name: str
    make: Callable[[Path, float], None]
    minutes: float
    #: (label, extra command-line arguments, schemes, report formats)
    runs: list[tuple[str, list[str], tuple[str, ...], tuple[str, ...]]]
    robot: str = "pendubot"
    needs: str | None = None


# -- the logs ------------------------------------------------------------------------


def _simulate(scenario: str | Path, out: Path, duration: float | None = None) -> None:
    cmd = [*FDI, "simulate", str(scenario), "-o", str(out), "--force", "-q"]
    if duration is not None:
        cmd += ["--duration", f"{duration:g}"]
    subprocess.run(cmd, check=True)


def make_long(out: Path, minutes: float) -> None:
    """The bundled ``long`` scenario (10 minutes), cut to ``minutes`` when shorter."""
    _simulate("long", out, None if minutes >= 10 else minutes * 60)


def make_periodic(out: Path, minutes: float) -> None:
    """The ``long`` scenario's command and faults repeated every 10 minutes."""
    _simulate(periodic_scenario(out, minutes), out)


def periodic_scenario(out: Path, minutes: float) -> Path:
    """:func:`make_periodic`'s scenario, written beside ``out`` (its path returned)."""
    src = resources.files("fdi_replay.sim.scenarios") / "long.toml"
    sc = tomllib.loads(src.read_text(encoding="utf-8"))
    period = float(sc["duration_s"])
    duration = minutes * 60.0
    reps = max(1, math.ceil(duration / period))
    lines = [
        'name = "long_periodic"',
        f'description = "the long scenario repeated every {period:g} s for {duration:g} s"',
        f"duration_s = {duration!r}",
        f"seed = {int(sc['seed'])}",
        "",
        "[sensors]",
        *(f"{k} = {v!r}" for k, v in sc["sensors"].items()),
    ]
    for cmd in sc["command"]:
        if cmd["kind"] == "chirp":  # one chirp over the whole log
            lines += ["", "[[command]]", *_items({**cmd, "end_s": duration})]
            continue
        for k in range(reps):  # windows: once per period
            shifted = {**cmd, "start_s": cmd["start_s"] + k * period}
            shifted["end_s"] = cmd["end_s"] + k * period
            if shifted["end_s"] <= duration:
                lines += ["", "[[command]]", *_items(shifted)]
    for fault in sc["fault"]:
        wins = fault.get("windows") or [[fault["start_s"], fault["end_s"]]]
        rep = [
            [a + k * period, b + k * period]
            for k in range(reps)
            for a, b in wins
            if b + k * period <= duration
        ]
        if not rep:
            continue
        body = {k: v for k, v in fault.items() if k not in ("windows", "start_s", "end_s")}
        lines += ["", "[[fault]]", *_items({**body, "windows": rep})]
    toml = out.with_suffix(".scenario.toml")
    toml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return toml


def _items(d: dict[str, Any]) -> list[str]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            inner = ", ".join(f"{a} = {b!r}" for a, b in v.items())
            out.append(f"{k} = {{ {inner} }}")
        elif isinstance(v, str):
            out.append(f'{k} = "{v}"')
        else:
            out.append(f"{k} = {v!r}")
    return out


def make_panda(out: Path, minutes: float) -> None:
    """7-joint Panda log by inverse dynamics: bias on joint 2, 50 % loss on joint 4."""
    import json

    import pinocchio as pin

    from fdi_replay.io.writers import JointLog, write_log
    from fdi_replay.robots.urdf import panda_arm

    model = panda_arm()
    pm = model.pin_model
    data = pm.createData()
    rate = 1000.0
    N = round(minutes * 60 * rate) + 1
    t = np.arange(N) / rate
    # the bundled Panda scenario's reference: q = q0 + A (1 − cos ωt), from rest
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    A = np.array([0.3, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5])
    w = np.array([0.9, 1.1, 0.7, 1.3, 1.7, 1.5, 2.1])
    wt = np.outer(t, w)
    q = q0 + A * (1.0 - np.cos(wt))
    qd = A * w * np.sin(wt)
    qdd = A * w * w * np.cos(wt)
    tau = np.empty_like(q)
    for k in range(N):  # (1): τ = M q̈ + c + g, then friction F_v q̇ + F_c tanh(q̇/v_s)
        tau[k] = pin.rnea(pm, data, q[k], qd[k], qdd[k])
    tau += np.asarray(model.viscous) * qd + np.asarray(model.coulomb) * np.tanh(qd / 0.01)
    u_cmd = tau.copy()  # applied = τ; the command differs by the fault torque u_f
    faults = []
    for k0 in np.arange(0.0, minutes * 60.0, 600.0):
        for joint, kind, start, params in (
            (1, "bias", 300.0, {"b": 10.0}),
            (3, "partial", 450.0, {"c": 0.5}),
        ):
            a, b = k0 + start, k0 + start + 1.0
            if b > t[-1]:
                continue
            sl = slice(round(a * rate), round(b * rate))
            if kind == "bias":  # applied = cmd − b
                u_cmd[sl, joint] = tau[sl, joint] + params["b"]
            else:  # applied = (1 − c) cmd
                u_cmd[sl, joint] = tau[sl, joint] / (1.0 - params["c"])
            name = model.joint_names[joint]
            faults.append({"joint": name, "kind": kind, "start_s": a, "end_s": b, "params": params})
    step = 2 * np.pi / (1 << 20)  # 20-bit encoders
    q_meas = np.round(q / step) * step
    t_ns = (1_700_000_000_000_000_000 + np.arange(N, dtype=np.int64) * 1_000_000).astype(np.int64)
    write_log(out, JointLog(t_ns=t_ns, joint_names=tuple(model.joint_names),
                            positions=q_meas, efforts=u_cmd))  # fmt: skip
    truth = {"format_version": 1, "log": out.name, "rate_hz": rate, "faults": faults}
    out.with_name(out.stem + ".truth.json").write_text(json.dumps(truth, indent=1))


def make_day(out: Path, hours: float = 24.0, hour_s: float = 3600.0) -> None:
    """A rosbag2 folder of hour-long MCAP files, as ``ros2 bag record
    --max-bag-duration 3600`` splits a day: the periodic hour (:func:`make_periodic`'s
    scenario) simulated once and written ``hours`` times, each starting a second after
    the one before ends (a gap: the simulated state starts over, so the observers do
    too); the truth file holds every hour's faults. ``hour_s``: each file's length
    (shorter for a test)."""
    import dataclasses
    import json
    import shutil

    import yaml

    from fdi_replay.io.open import open_log
    from fdi_replay.sim import simulate
    from fdi_replay.sim.output import write_sim_log
    from fdi_replay.sim.scenario import load_scenario

    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    sim = simulate(load_scenario(periodic_scenario(out / "hour", hour_s / 60.0)))
    step = int(sim.t_ns[-1] - sim.t_ns[0]) + 1_000_000_000  # the hour, then 1 s
    files: list[dict[str, Any]] = []
    topics: dict[str, dict[str, Any]] = {}
    faults: list[dict[str, Any]] = []
    truth: dict[str, Any] = {}
    for k in range(math.ceil(hours)):
        part = dataclasses.replace(sim, t_ns=sim.t_ns + k * step)
        log, tpath = write_sim_log(part, out / f"{out.name}_{k}.mcap")
        with open_log(log) as reader:
            t0, t1 = reader.start_ns or 0, reader.end_ns or 0
            for t in reader.topics.values():
                entry = topics.setdefault(t.name, {"message_count": 0, "topic_metadata": {
                    "name": t.name, "type": t.msgtype, "serialization_format": t.encoding,
                    "offered_qos_profiles": []}})  # fmt: skip
                entry["message_count"] += t.count
            count = sum(t.count for t in reader.topics.values())
        files.append({"path": log.name, "starting_time": {"nanoseconds_since_epoch": t0},
                      "duration": {"nanoseconds": t1 - t0}, "message_count": count})  # fmt: skip
        truth = json.loads(tpath.read_text())
        tpath.unlink()
        offset = k * step * 1e-9
        faults += [{**f, "start_s": f["start_s"] + offset, "end_s": f["end_s"] + offset}
                   for f in truth["faults"]]  # fmt: skip
    first = files[0]["starting_time"]["nanoseconds_since_epoch"]
    last = (
        files[-1]["starting_time"]["nanoseconds_since_epoch"] + files[-1]["duration"]["nanoseconds"]
    )
    info = {
        "version": 9, "storage_identifier": "mcap", "ros_distro": "rosbags",
        "compression_format": "", "compression_mode": "", "custom_data": None,
        "duration": {"nanoseconds": last - first},
        "starting_time": {"nanoseconds_since_epoch": first},
        "message_count": sum(f["message_count"] for f in files),
        "files": files, "relative_file_paths": [f["path"] for f in files],
        "topics_with_message_count": list(topics.values()),
    }  # fmt: skip
    (out / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    for extra in out.glob("hour*"):
        extra.unlink()
    truth.update({"log": out.name, "faults": faults})
    out.with_name(out.name + ".truth.json").write_text(json.dumps(truth, indent=1))


def day_rows(cache: Path, out: Path, hours: float) -> list[str]:
    """The whole command on a day-long split bag (made once into ``cache``): wall time
    and peak RSS; the decode-only baseline is left out (on a day, 24 times the hour's)."""
    log = cache / f"day-{hours:g}h"
    if not (log / "metadata.yaml").exists():
        t0 = time.perf_counter()
        make_day(log, hours)
        print(f"# made {log} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    size = sum(f.stat().st_size for f in log.iterdir()) / 1e6
    rows = [f"| **day** ({hours:g} h, rosbag2 folder of hour-long MCAP files, {size:,.0f} MB)"
            " | | | |"]  # fmt: skip
    for extra in (["--report"], ["--scheme", "all", "--format", "html,json"]):
        wall, rss = run_command([str(log), *extra, "-o", str(out / "day"), "-q"])
        mem = f"{rss:,.0f}" if rss is not None else ""
        rows.append(f"|  `fdi-replay LOG {' '.join(extra)}` (whole command) | {wall:.2f} | "
                    f"| {mem} |")  # fmt: skip
    return rows


CASES = {
    "10min": Case(
        "10min", make_long, 10.0,
        [
            ("default scheme, HTML report", ["--report"], ("adapt-detect",), ("html",)),
            ("--scheme all, HTML report", ["--scheme", "all", "--report"],
             ("nominal", "adaptive", "adapt-detect"), ("html",)),
        ],
    ),
    "1h": Case(
        "1h", make_periodic, 60.0,
        [
            ("--scheme all, HTML + JSON", ["--scheme", "all", "--format", "html,json"],
             ("nominal", "adaptive", "adapt-detect"), ("html", "json")),
        ],
    ),
    "panda-1h": Case(
        "panda-1h", make_panda, 60.0,
        [("adapt-detect, HTML report", ["--robot", "panda", "--report"],
          ("adapt-detect",), ("html",))],
        robot="panda", needs="pinocchio",
    ),
}  # fmt: skip


# -- measurements --------------------------------------------------------------------


def byte_compile() -> None:
    """The package's modules byte-compiled before anything is timed, as an installed
    package's are (pip compiles them on install; an editable install leaves that to
    the first run, and with ``PYTHONDONTWRITEBYTECODE`` set no run does it, so every
    command would compile its changed modules from source again: 0.2–0.5 s each)."""
    import compileall

    import fdi_replay

    compileall.compile_dir(str(Path(fdi_replay.__file__).parent), quiet=1)


def decode_baseline(path: Path) -> tuple[float, int]:
    """Seconds to iterate every message with mcap's reader and decode it with rosbags."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    n = 0
    t0 = time.perf_counter()
    with open(path, "rb") as fh:
        for schema, _channel, message in make_reader(fh).iter_messages(log_time_order=False):
            if schema is None:
                continue
            ts.deserialize_cdr(message.data, schema.name)
            n += 1
    return time.perf_counter() - t0, n


#: the stages the pipeline's own thread runs one after the other (they add up; "report"
#: is, within the pipeline, the HTML's drawing of each scheme as its events are found)
MAIN_THREAD = ("read", "differentiate", "wait", "detect", "report")
STAGE_LABEL = {
    "observers": "observers (a worker thread, beside detect)",
    "wait": "waiting for the observers",
}


@dataclass
class Stages:
    """Seconds per pipeline stage (summed over calls).

    With several schemes the observers run in a worker thread beside detection
    (``residuals_in_turn``): ``observers`` is then the worker's time and ``wait`` the
    time the pipeline waited for it, so the stages other than ``observers`` add up."""

    seconds: dict[str, float] = field(default_factory=dict)
    total: float = 0.0

    @contextlib.contextmanager
    def timing(self) -> Iterator[None]:
        """Wrap the functions ``analyze_log`` calls so each call adds to its stage."""
        import fdi_replay.detect as det
        import fdi_replay.differentiate as dif
        import fdi_replay.io as fio
        import fdi_replay.observers as obs
        import fdi_replay.pipeline as pipe
        from fdi_replay.report import html

        targets = [
            (fio, "load_signals", "read"),
            (dif, "differentiate_signals", "differentiate"),
            (obs, "run_observer", "observers"),
            (det, "detect", "detect"),
            (det, "score", "detect"),
            # the HTML's drawing of each scheme, made in the pipeline as the CLI asks
            (html, "draw_parameters", "report"),
            (html, "draw_scheme", "report"),
        ]
        saved: list[tuple[Any, str, Any]] = []
        for mod, attr, stage in targets:
            for where in (mod, pipe):  # also where the pipeline may hold its own name
                orig = getattr(where, attr, None)
                if orig is None:
                    continue
                saved.append((where, attr, orig))
                setattr(where, attr, self._timed(orig, stage))
        saved.append((pipe, "residuals_in_turn", pipe.residuals_in_turn))
        pipe.residuals_in_turn = self._waited(pipe.residuals_in_turn)
        try:
            yield
        finally:
            for where, attr, orig in reversed(saved):
                setattr(where, attr, orig)

    def _waited(self, turns: Callable[..., Iterator[Any]]) -> Callable[..., Iterator[Any]]:
        def wrapper(*args: Any, **kwargs: Any) -> Iterator[Any]:
            it = turns(*args, **kwargs)
            try:
                while True:
                    t0 = time.perf_counter()
                    try:
                        item = next(it)
                    except StopIteration:
                        return
                    finally:
                        self.seconds["wait"] = (
                            self.seconds.get("wait", 0.0) + time.perf_counter() - t0
                        )
                    yield item
            finally:
                close = getattr(it, "close", None)
                if close is not None:
                    close()

        return wrapper

    def _timed(self, fn: Callable[..., Any], stage: str) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - t0

        return wrapper


def run_stages(
    path: Path, robot: str, schemes: tuple[str, ...], formats: tuple[str, ...], out: Path
) -> Stages:
    """The pipeline in this process, each stage timed, then the report."""
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.report import series_options, write_reports

    st = Stages()
    settings = Settings(robot=robot, scheme=schemes, quiet=True)
    keep, draw = series_options(formats)  # what the command keeps and draws in the pipeline
    t0 = time.perf_counter()
    with st.timing():
        result = analyze_log(path, settings, keep_series=keep, draw_html=draw)
    total = time.perf_counter() - t0
    # settings, checks, warnings: what the pipeline's own thread did besides the stages
    st.seconds["setup"] = total - sum(st.seconds.get(k, 0.0) for k in MAIN_THREAD)
    t0 = time.perf_counter()
    write_reports(result.report_input(), out, formats, settings_toml=result.settings_toml())
    written = time.perf_counter() - t0
    st.seconds["report"] = st.seconds.get("report", 0.0) + written
    st.total = total + written
    return st


def run_command(args: list[str]) -> tuple[float, float | None]:
    """Wall seconds and peak RSS [MiB] of ``fdi-replay ARGS`` in a subprocess."""
    if Path("/usr/bin/time").exists():
        with tempfile.NamedTemporaryFile("r", suffix=".time") as rep:
            t0 = time.perf_counter()
            proc = subprocess.run(
                ["/usr/bin/time", "-v", "-o", rep.name, *FDI, *args],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False,
            )  # fmt: skip
            wall = time.perf_counter() - t0
            report = Path(rep.name).read_text()
        rss = None
        for line in report.splitlines():
            if "Maximum resident set size" in line:
                rss = int(line.rsplit(":", 1)[1]) / 1024
    else:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [*FDI, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            check=False,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    if proc.returncode not in (0, 3):
        raise SystemExit(f"fdi-replay {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return wall, rss


# -- the table -----------------------------------------------------------------------


def _row(what: str, seconds: float, base: float, rss: float | None = None) -> str:
    ratio = base / seconds if seconds > 0 else float("inf")
    mem = f"{rss:,.0f}" if rss is not None else ""
    return f"| {what} | {seconds:.2f} | {ratio:.1f}× | {mem} |"


#: a decode baseline shorter than this [s] is taken again after the case's commands: the
#: ratios are to the mean of the two, so a change in the machine's speed while the case
#: runs (10-30 % within minutes on a shared machine) moves both sides alike
BASELINE_AGAIN_S = 60.0


def bench(
    case: Case,
    cache: Path,
    minutes: float | None,
    out: Path,
    *,
    first_run_only: bool = False,
    repeat: int = 3,
) -> list[str]:
    """Make (or reuse) the case's log, measure everything, return its table rows (the
    whole command run ``repeat`` times: its median time, its largest peak RSS)."""
    mins = case.minutes if minutes is None else minutes
    log = cache / f"{case.name}-{mins:g}min.mcap"
    if not log.exists():
        t0 = time.perf_counter()
        case.make(log, mins)
        print(f"# made {log} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    first, n_msgs = decode_baseline(log)
    bases = [first]
    size = log.stat().st_size / 1e6
    # (label, seconds, peak RSS): the rows, their ratios made once the baseline is known
    measured: list[tuple[str, float, float | None]] = []
    for label, extra, schemes, formats in case.runs[:1] if first_run_only else case.runs:
        st = run_stages(log, case.robot, schemes, formats, out / "stages")
        beside = len(schemes) > 1
        for stage in ("read", "differentiate", "observers", "wait", "detect", "report", "setup"):
            if stage == "wait" and not beside:
                continue  # one scheme: its observer runs in the pipeline's thread
            name = STAGE_LABEL.get(stage, stage) if beside else stage
            measured.append((f"  {label}: {name}", st.seconds.get(stage, 0.0), None))
        measured.append((f"  {label}: all stages (in process)", st.total, None))
        walls, peaks = [], []
        for _ in range(repeat):
            wall, rss = run_command([str(log), *extra, "-o", str(out / "cmd"), "-q"])
            walls.append(wall)
            if rss is not None:
                peaks.append(rss)
        # the median run, and the largest peak RSS of them all
        what = f"  `fdi-replay LOG {' '.join(extra)}` (whole command"
        if repeat > 1:
            what += f", median of {repeat}: {min(walls):.2f}–{max(walls):.2f} s"
        measured.append((what + ")", float(np.median(walls)), max(peaks) if peaks else None))
    if first < BASELINE_AGAIN_S:
        bases.append(decode_baseline(log)[0])
    base = float(np.mean(bases))
    decode = "decode only: mcap reader + rosbags deserialize_cdr"
    if len(bases) > 1:
        decode += f" (mean of before and after: {first:.2f}, {bases[1]:.2f} s)"
    rows = [
        f"| **{case.name}** ({mins:g} min, {n_msgs:,} messages, {size:.0f} MB) | | | |",
        _row(decode, base, base),
    ]
    rows += [_row(what, seconds, base, rss) for what, seconds, rss in measured]
    return rows


def short_rows(out: Path) -> list[str]:
    """``--help`` as a whole command, and the HTML report of each Pendubot sample log."""
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.report import write_reports

    helps = []
    for _ in range(7):
        t0 = time.perf_counter()
        subprocess.run([*FDI, "--help"], stdout=subprocess.DEVNULL, check=True)
        helps.append(time.perf_counter() - t0)
    logs = sorted(p for p in SAMPLE.parent.glob("*.mcap") if not p.name.startswith("panda"))
    reports = []
    for log in logs:
        result = analyze_log(log, Settings(quiet=True))
        best = math.inf
        for k in range(3):  # the fastest of three: one log's report is a fraction of a second
            t0 = time.perf_counter()
            write_reports(result.report_input(), out / "short" / str(k), ("html",))
            best = min(best, time.perf_counter() - t0)
        reports.append(best)
    return [
        "| what | median [s] | slowest [s] | target [s] |",
        "|---|---|---|---|",
        f"| `fdi-replay --help` (whole command, 7 runs) | {np.median(helps):.3f} | "
        f"{max(helps):.3f} | 0.3 |",
        f"| HTML report of one sample log, in process ({len(logs)} logs, the batch default) "
        f"| {np.median(reports):.3f} | {max(reports):.3f} | 0.3 |",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--only", default=",".join(CASES), help=f"comma-separated logs: {', '.join(CASES)}"
    )
    ap.add_argument(
        "--cache", type=Path, default=Path(tempfile.gettempdir()) / "fdi-replay-bench",
        help="folder for the generated logs (kept for later runs)",
    )  # fmt: skip
    ap.add_argument("--minutes", type=float, help="log length instead of each case's own")
    ap.add_argument(
        "--first-run-only", action="store_true",
        help="time only the first command of each case (a quick check of the script)",
    )  # fmt: skip
    ap.add_argument(
        "--repeat", type=int, default=3, metavar="N",
        help="runs of each whole command: the table gives the median time and the range "
        "(one run's time varies by 10-15 %% on a shared machine) and the largest peak RSS",
    )  # fmt: skip
    ap.add_argument("--no-short", action="store_true", help="skip the short-log table")
    ap.add_argument(
        "--day", type=float, metavar="HOURS", default=0.0,
        help="also the whole command on a split bag this many hours long (24: a day; "
        "about 15 min to make once, 10 min to time)",
    )  # fmt: skip
    args = ap.parse_args()
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"--only: unknown {', '.join(unknown)}; choose from {', '.join(CASES)}")
    args.cache.mkdir(parents=True, exist_ok=True)
    byte_compile()
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.report import write_reports

    rows = ["| what | time [s] | × faster than decode only | peak RSS [MiB] |", "|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name in names:
            case = CASES[name]
            if case.needs and importlib.util.find_spec(case.needs) is None:
                rows.append(f"| **{name}**: skipped, needs {case.needs} | | | |")
                continue
            # warm-up: compiled kernels loaded (numba caches them on disk) before timing
            warm = SAMPLE
            if case.robot != "pendubot":
                warm = args.cache / f"{name}-warm.mcap"
                if not warm.exists():
                    case.make(warm, 0.25)
            warm_result = analyze_log(warm, Settings(robot=case.robot, quiet=True,
                                      scheme=("nominal", "adaptive", "adapt-detect")))  # fmt: skip
            write_reports(warm_result.report_input(), out / "warm", ("html", "json"))
            rows += bench(
                case, args.cache, args.minutes, out,
                first_run_only=args.first_run_only, repeat=max(1, args.repeat),
            )  # fmt: skip
        if args.day > 0:
            rows += day_rows(args.cache, out, args.day)
        short = [] if args.no_short else ["", *short_rows(out)]
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs")
    print("\n".join(rows + short))
    return 0


if __name__ == "__main__":
    sys.exit(main())
