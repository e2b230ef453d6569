"""The default command: ``fdi-replay LOG [--report] [options]``.

Thin: options → :class:`fdi_replay.config.Settings` (a ``--config`` file first,
the command line winning) → :func:`fdi_replay.pipeline.analyze_log` → a short
summary on stdout, and the report files when asked. Exit codes: 0 done, 2 bad
input or options, 3 a fault was detected and ``--fail-on-fault`` was given,
130 interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi_replay.cli.options import (
    READING_OPTIONS,
    add_out_argument,
    add_quiet_argument,
    add_reading_arguments,
    reading_values,
    robot_help,
    say_note,
)
from fdi_replay.config import (
    Settings,
    load_config,
    parse_floats,
    parse_schemes,
    parse_window,
    settings_from,
)
from fdi_replay.errors import UsageError

if TYPE_CHECKING:
    from fdi_replay.pipeline import AnalysisResult
    from fdi_replay.results import Metrics

__all__ = [
    "EXIT_FAULT",
    "add_arguments",
    "given_values",
    "run",
    "settings_from_args",
    "summary_lines",
]

#: exit code for ``--fail-on-fault`` when a fault was detected
EXIT_FAULT = 3

_S = argparse.SUPPRESS

#: fault events listed per scheme in the stdout summary
MAX_LISTED = 10


def add_arguments(parser: argparse.ArgumentParser, *, batch: bool = False) -> None:
    """Options of ``fdi-replay LOG``; every default is stated in its help.

    ``batch=True`` leaves out what only one log can take (``--report``: a batch
    always writes each log's report; ``--truth``: each log has its own).
    """
    parser.description = textwrap.fill(
        "Replay a robot log (MCAP, ROS 1 .bag, ROS 2 bag folder or .db3, CSV/Parquet), "
        "estimate joint velocities "
        "from positions, run the generalized-momentum residual generators and report "
        "actuator fault events per joint.",
        width=79,
    )
    d = _stage_defaults()
    parser.epilog = (
        "exit codes: 0 done, 2 bad input or options, 3 fault detected with --fail-on-fault, "
        "130 interrupted.\nA file <log stem>.truth.json beside the log is used as ground "
        "truth automatically (metrics in the report)."
    )
    parser.add_argument("log", metavar="LOG", help="the log file or ROS 2 bag folder (read only)")

    out = parser.add_argument_group("output")
    if not batch:
        out.add_argument(
            "--report",
            action="store_true",
            default=_S,
            help="write the HTML report <out>/<log stem>.html, same as --format html "
            "(default: off)",
        )
    out.add_argument(
        "--format",
        dest="formats",
        metavar="LIST",
        default=_S,
        help="report formats, comma separated: html, png (one file per figure), json "
        "(<log stem>.events.json); e.g. --format html,png,json (default: none, summary only)",
    )
    add_out_argument(out, metavar="DIR", help="folder for the report files (default: reports/)")
    out.add_argument(
        "--export",
        metavar="FILE",
        default=_S,
        help="write the time series (q, q̇, u, r, thresholds, θ̂) to FILE: .csv, .parquet "
        "or .mcap (default: no export)",
    )
    add_quiet_argument(out, "no progress bar on stderr and no summary on stdout")
    out.add_argument(
        "--fail-on-fault",
        action="store_true",
        default=_S,
        help=f"exit with code {EXIT_FAULT} when a fault is detected, for CI (default: off)",
    )

    ana = parser.add_argument_group("analysis")
    ana.add_argument(
        "--scheme",
        metavar="NAME",
        default=_S,
        help="residual generator: nominal (4), adaptive (7)(9)(12), adapt-detect (14)-(15), "
        "or all; comma lists allowed (default: adapt-detect)",
    )
    ana.add_argument("--robot", metavar="NAME|FILE", default=_S, help=robot_help())
    ana.add_argument(
        "--K",
        metavar="K",
        default=_S,
        help="residual gain K_i [1/s], one value or one per joint, comma separated; "
        f"time constant 1/K (default: {d['K']})",
    )
    ana.add_argument(
        "--gamma",
        metavar="Γ",
        default=_S,
        help="adaptation gain of the adaptive schemes: Γ_α, and Γ_p too unless --gamma-p "
        f"is given (default: Γ_α = {d['gamma']}, the paper's)",
    )
    ana.add_argument(
        "--gamma-p",
        dest="gamma_p",
        metavar="Γ_p",
        default=_S,
        help="adaptation gain Γ_p of the momentum parameters, update (12)/(15) (default: "
        f"{d['gamma_p']}: θ̂_p held, since its finite-difference update on differenced "
        "encoder positions adds noise and post-fault drift to r; the paper uses 0.01)",
    )
    ana.add_argument(
        "--theta0-scale",
        dest="theta0_scale",
        metavar="F",
        default=_S,
        help="initial estimates θ̂(0) as a fraction of the model's values (adaptive schemes; "
        f"default: {d['init_fraction']}; the paper uses 0.9)",
    )
    ana.add_argument(
        "--threshold",
        metavar="H",
        default=_S,
        help="fault threshold [N·m], one value or one per joint; the warning level is "
        f"{d['warning_fraction']} of it (default: {d['threshold']}, threshold mode "
        f"{d['mode']}: see [detect] in the config)",
    )
    ana.add_argument(
        "--calibrate",
        metavar="A:B",
        default=_S,
        help="calibrate thresholds on the fault-free window A..B seconds, e.g. 0:2 "
        "(default: no calibration)",
    )
    if not batch:
        ana.add_argument(
            "--truth",
            metavar="FILE",
            default=_S,
            help="ground-truth JSON (default: <log stem>.truth.json beside the log, if present)",
        )
    ana.add_argument(
        "--config",
        metavar="FILE",
        help="TOML file with any of these settings; command-line options win (default: none)",
    )

    sig = add_reading_arguments(parser)
    sig.add_argument(
        "--rate",
        metavar="HZ",
        default=_S,
        help="resample onto a uniform grid at HZ (default: the log's position rate)",
    )
    sig.add_argument(
        "--piece",
        metavar="S",
        default=_S,
        help="analyse the log in pieces of S seconds, each in memory of its own (default: "
        "a log whose analysis would take over 2 GB, e.g. over 3.8 h of 2 joints at 1 kHz "
        "with one scheme, in pieces of up to 30 min of 2 joints; 0: the whole log at once)",
    )
    sig.add_argument(
        "--velocity",
        choices=("backward", "central", "savgol", "lowpass"),
        default=_S,
        help="numerical differentiation of positions (default: backward, as in the paper)",
    )
    sig.add_argument(
        "--budget",
        action="append",
        metavar="NAME=N",
        default=_S,
        help="raise a read budget, e.g. samples=1e8 (names in fdi_replay/budgets.py; "
        "default: derived from the log's size)",
    )


def _float(option: str, value: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise UsageError(f"{option}: expected a number, got {value!r}") from None


def _formats(value: str) -> tuple[str, ...]:
    from fdi_replay.report import parse_formats

    return parse_formats(value)


def _stage_defaults() -> dict[str, Any]:
    """The stages' own defaults, for the help text (stays right when they change)."""
    d: dict[str, Any] = {
        "K": 50.0,
        "gamma": 0.01,
        "gamma_p": 0.0,
        "init_fraction": 0.9,
        "threshold": "from the log",
        "warning_fraction": 0.5,
        "mode": "adaptive",
    }
    try:
        from fdi_replay.detect import DEFAULTS, recommended_observer_settings
        from fdi_replay.observers import ObserverSettings
    except ImportError:  # pragma: no cover - a stage being rebuilt
        return d
    obs = ObserverSettings(**recommended_observer_settings())
    d.update(
        K=obs.K,
        gamma=obs.gamma_alpha,
        gamma_p=obs.gamma_p,
        init_fraction=obs.init_fraction,
        threshold=DEFAULTS.threshold
        if DEFAULTS.threshold is not None
        else "the robot file's threshold model, else 6 σ̂ of the log's own residual",
        warning_fraction=DEFAULTS.warning_fraction,
        mode=DEFAULTS.mode,
    )
    return d


#: options whose text value needs converting (the rest are taken as given)
_CONVERTERS: dict[str, Any] = {
    "K": lambda v: parse_floats("--K", v),
    "gamma": lambda v: parse_floats("--gamma", v),
    "gamma_p": lambda v: _float("--gamma-p", v),
    "threshold": lambda v: parse_floats("--threshold", v),
    "theta0_scale": lambda v: _float("--theta0-scale", v),
    "calibrate": lambda v: parse_window("--calibrate", v),
    "scheme": parse_schemes,
    "rate": lambda v: _float("--rate", v),
    "piece": lambda v: _float("--piece", v),
    "formats": _formats,
    "budget": tuple,
}


def given_values(args: argparse.Namespace) -> dict[str, Any]:
    """The options given explicitly on the command line, converted (``Settings`` fields)."""
    given: dict[str, Any] = reading_values(args)
    for key, value in vars(args).items():
        if key in ("log", "config") or key in READING_OPTIONS:
            continue
        conv = _CONVERTERS.get(key)
        given[key] = conv(value) if conv is not None else value
    return given


def settings_from_args(args: argparse.Namespace) -> Settings:
    """Settings from ``--config`` (if any) and the options given explicitly."""
    config = load_config(args.config) if args.config else {}
    return settings_from(config, given_values(args))


def summary_lines(result: AnalysisResult) -> list[str]:
    """The short stdout summary: one header line, one line per event, a verdict."""
    s = result.signals
    dur = s.duration_s
    n = s.meta.get("n_samples", s.n_samples)  # a pieced log holds a thinned copy
    pieces = f" in {s.meta['pieces']} pieces" if s.meta.get("pieces") else ""
    lines = [
        f"{result.log_path.name}: {n} samples{pieces}, {dur:.3f} s, "
        f"joints {', '.join(s.joint_names)}; schemes {', '.join(o.scheme for o in result.outcomes)}"
    ]
    from fdi_replay.signals import INFO_KINDS

    problems = [f for f in s.quality if f.kind not in INFO_KINDS]
    if problems:
        lines.append(f"  data quality: {len(problems)} finding(s), first: {problems[0].message}")
    for o in result.outcomes:
        faults = o.fault_events
        warnings = len(o.detection.events) - len(faults)
        lines.append(f"  {o.scheme}: {len(faults)} fault event(s), {warnings} warning(s)")
        for e in faults[:MAX_LISTED]:
            kind = (
                f"unknown (best fit {e.candidate})"
                if e.kind == "unknown" and e.candidate
                else e.kind
            )
            r2 = e.fit.get("r2")
            evidence = f", R² {r2:.2f}" if r2 is not None else ""
            lines.append(
                f"    {e.joint}: {e.start_s:.3f}–{e.end_s:.3f} s, peak {e.peak:+.4f} N·m, "
                f"type {kind}{evidence}"
            )
        if len(faults) > MAX_LISTED:
            lines.append(f"    ... and {len(faults) - MAX_LISTED} more (see the report)")
        mism = o.detection.mismatch
        if mism:
            sizes = ", ".join(f"{m.joint} {m.size:+.3g} N·m" for m in mism)
            lines.append(f"    model mismatch (not faults; identify the robot): {sizes}")
        brief = _metrics_brief(o.metrics) if o.metrics else ""
        if brief:
            lines.append(f"    vs truth: {brief}")
    n_fault = sum(len(o.fault_events) for o in result.outcomes)
    verdict = "FAULT DETECTED" if n_fault else "no fault detected"
    if result.warnings:
        verdict += " (but see the warnings: the robot model may not fit this log)"
    elif any(o.detection.mismatch for o in result.outcomes):
        verdict += " (model mismatch on some joints: see above)"
    lines.append(verdict)
    return lines


def _metrics_brief(m: Metrics) -> str:
    s = m.summary
    parts = [f"detected {s.detected}", f"of {s.faults}", f"isolated {s.isolated}"]
    parts.append(f"type right {s.type_correct}")
    if s.max_confirm_delay_s is not None:
        parts.append(f"max delay [s] {s.max_confirm_delay_s:.3f}")
    parts.append(f"false alarms {s.false_alarms}")
    return ", ".join(parts)


def _check_export_whole(log: Path, settings: Settings) -> None:
    """UsageError when ``log`` would be analysed in pieces: an export writes every
    sample, and the pieces keep a thinned copy of their series."""
    from fdi_replay.pieces import EXPORT_REFUSED, pieces_for
    from fdi_replay.robots.loader import load_robot

    pieces = pieces_for(log, settings, len(load_robot(settings.robot).joint_names))
    if pieces:
        minutes = (pieces[0].core_hi_ns - pieces[0].core_lo_ns) * 1e-9 / 60
        raise UsageError(
            f"--export {settings.export}: {log} is long enough to be analysed in "
            f"{len(pieces)} pieces of {minutes:.1f} min, {EXPORT_REFUSED}"
        )


def run(args: argparse.Namespace) -> int:
    """Run the analysis of one log; return the exit code."""
    from fdi_replay import budgets

    settings = settings_from_args(args)
    budgets.configure(list(settings.budget))
    log = Path(args.log)
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.progress import Progress

    def bar(total: float, label: str) -> Progress:
        return Progress(total, label, quiet=settings.quiet)

    formats = list(settings.formats)
    if settings.report and "html" not in formats:
        formats.insert(0, "html")
    from fdi_replay.report import series_options

    # the per-sample arrays are kept only for what draws or exports them
    keep, draw = series_options(formats, export=bool(settings.export))
    if settings.export:  # before a long analysis, not after it
        _check_export_whole(log, settings)
    result = analyze_log(
        log, settings, on_note=say_note, progress=bar, keep_series=keep, draw_html=draw
    )
    for warning in result.warnings:
        print(f"fdi-replay: warning: {warning}", file=sys.stderr)
    written: list[Path] = []
    if formats:
        from fdi_replay.report import write_reports

        command = f"fdi-replay {shlex.quote(str(log))} --config SETTINGS.toml"
        written = write_reports(
            result.report_input(),
            Path(settings.out),
            formats,
            settings_toml=result.settings_toml(),
            command=command,
        )
    if settings.export:
        from fdi_replay.report import export_timeseries

        written.append(export_timeseries(result.report_input(), settings.export))
    if not settings.quiet:
        for line in summary_lines(result):
            print(line)
        for p in written:
            print(f"wrote {p}")
    if settings.fail_on_fault and result.fault_detected:
        return EXIT_FAULT
    return 0
