"""``fdi-replay simulate``: run a scenario and write a log with its ground truth.

    fdi-replay simulate --list
    fdi-replay simulate SCENARIO -o PATH [--format mcap|bag|ros2|ros2-mcap]
                        [--seed N] [--duration S] [--ideal] [--force]

SCENARIO is a bundled name (see ``--list``) or a path to a TOML file. The
format follows the suffix of PATH (``.mcap``, ``.bag``; no suffix: a ROS 2 bag
folder with sqlite3 storage) unless ``--format`` says otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fdi_replay.errors import UsageError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay simulate``."""
    from fdi_replay.cli.options import add_out_argument, add_quiet_argument

    parser.add_argument(
        "scenario", metavar="SCENARIO", nargs="?", help="bundled scenario name or a TOML file"
    )
    add_out_argument(
        parser,
        metavar="PATH",
        help="log to write: .mcap, .bag, or a folder (a ROS 2 bag); its ground truth goes to "
        "<stem>.truth.json beside it",
    )
    parser.add_argument(
        "--format",
        choices=["mcap", "bag", "ros2", "ros2-mcap"],
        default=None,
        help="log format (default: from the output suffix; no suffix means ros2)",
    )
    parser.add_argument(
        "--seed", type=int, metavar="N", default=None, help="override the scenario's seed"
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", default=None, help="override the duration [s]"
    )
    parser.add_argument(
        "--ideal", action="store_true", help="ideal sensors: no quantization, noise or ripple"
    )
    parser.add_argument(
        "--compress-file",
        action="store_true",
        help="ros2 sqlite3 bags: store the database zstd-compressed (compression_mode: file)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output log (and its .truth.json); without it an existing "
        "output is refused",
    )
    parser.add_argument("--list", action="store_true", help="list the bundled scenarios")
    add_quiet_argument(parser, "no 'wrote ...' line on stdout")


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    from fdi_replay.sim.scenario import list_scenarios

    if args.list:
        scenarios = list_scenarios()
        width = max(len(n) for n in scenarios)
        for name, text in scenarios.items():
            print(f"{name:<{width}}  {text}")
        return 0
    output = getattr(args, "out", None)
    if not args.scenario or not output:
        raise UsageError("simulate needs SCENARIO and -o PATH (or --list); see --help")
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed must be >= 0, not {args.seed}")

    from fdi_replay.io.writers import format_for_path
    from fdi_replay.sim.output import write_sim_log
    from fdi_replay.sim.scenario import load_scenario
    from fdi_replay.sim.simulate import simulate
    from fdi_replay.sim.truth import truth_path

    fmt = format_for_path(output, args.format)  # fail fast, before simulating
    out = Path(output)
    existing = [p for p in (out, truth_path(out)) if p.exists() or p.is_symlink()]
    if existing and not args.force:
        raise UsageError(
            f"-o {output}: {existing[0]} exists; pass --force to replace it, or choose another name"
        )
    scenario = load_scenario(args.scenario)
    result = simulate(scenario, seed=args.seed, duration_s=args.duration, ideal=args.ideal)
    log_path, truth = write_sim_log(result, output, fmt, compress_file=args.compress_file)
    n = result.t_ns.shape[0]
    if getattr(args, "quiet", False):
        return 0
    print(
        f"wrote {log_path} ({fmt}, {n} samples at {result.rate_hz:g} Hz, "
        f"{len(result.faults)} fault window(s)) and {truth}"
    )
    return 0
