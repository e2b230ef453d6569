"""Command-line entry point: ``fdi-replay LOG [options]`` and its subcommands.

``fdi-replay analyze LOG`` is the same as ``fdi-replay LOG``. ``main(argv) -> int``
holds no analysis logic: each subcommand lives in its own
module exposing ``add_arguments(parser)`` and ``run(args) -> int``. The tool's
own errors become one line on stderr and a non-zero exit; Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence
from typing import Protocol, cast

from fdi_replay import __version__
from fdi_replay.cliopts import HelpFormatter
from fdi_replay.errors import FdiReplayError

__all__ = ["console_main", "main"]

#: subcommand -> (module, one-line help). The module provides add_arguments/run.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("fdi_replay.sim.command", "simulate a robot and write a log with known faults"),
    "info": ("fdi_replay.io.command", "describe a log: format, topics, rates, joints"),
    "regress": ("fdi_replay.regress", "replay logs against their expectation files"),
    "identify": ("fdi_replay.identify", "identify a robot model from a healthy log"),
    "batch": ("fdi_replay.fleet", "analyse many logs in parallel (Dask)"),
}
#: the default command (``fdi-replay LOG ...``)
ANALYZE = ("fdi_replay.analyze", "detect actuator faults in a log (the default command)")


class _Command(Protocol):
    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


def _load(module: str) -> _Command:
    return cast(_Command, importlib.import_module(module))


def _available() -> dict[str, tuple[str, str]]:
    """Subcommands whose module is installed (optional extras may be absent)."""
    out = {}
    for name, (mod, text) in SUBCOMMANDS.items():
        try:
            found = importlib.util.find_spec(mod) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out[name] = (mod, text)
    return out


def _top_help(available: dict[str, tuple[str, str]]) -> str:
    lines = [
        f"fdi-replay {__version__} — replay robot logs and find actuator faults",
        "",
        "usage: fdi-replay LOG [--report] [options]     analyse a log (same as 'analyze LOG')",
        "       fdi-replay COMMAND [options]",
        "",
        "Logs: MCAP, ROS 1 .bag, ROS 2 bag folders or .db3, CSV/Parquet.",
        "",
        "commands:",
        f"  {'analyze':<10} {ANALYZE[1]}",
    ]
    lines += [f"  {name:<10} {text}" for name, (_, text) in available.items()]
    lines += ["", "Run 'fdi-replay COMMAND --help' for a command's options."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return the exit code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    try:
        available = _available()  # imports the subcommands' packages: Ctrl-C may land here
        if not args_in or args_in[0] in ("-h", "--help"):
            print(_top_help(available))
            return 0 if args_in else 2
        if args_in[0] == "--version":
            print(f"fdi-replay {__version__}")
            return 0
        if args_in[0] == "analyze":
            module, text = ANALYZE
            rest = args_in[1:]
            prog = "fdi-replay analyze"
        elif args_in[0] in available:
            name = args_in[0]
            module, text = available[name]
            rest = args_in[1:]
            prog = f"fdi-replay {name}"
        else:
            module, text = ANALYZE
            rest = args_in
            prog = "fdi-replay"
        command = _load(module)
        parser = argparse.ArgumentParser(
            prog=prog,
            description=text,
            formatter_class=HelpFormatter,
        )
        command.add_arguments(parser)
        ns = parser.parse_args(rest)
        return command.run(ns)
    except FdiReplayError as err:
        print(f"fdi-replay: error: {_one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("fdi-replay: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


def _one_line(text: str) -> str:
    return " ".join(text.split())


def console_main() -> None:
    """Console-script entry point."""
    sys.exit(main())
