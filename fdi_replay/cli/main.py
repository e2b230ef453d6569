"""Command-line entry point: ``fdi-replay LOG [options]`` and its subcommands.

``fdi-replay analyze LOG`` is the same as ``fdi-replay LOG``. ``main(argv) -> int``
holds no analysis logic: each subcommand lives in its own module of this package
exposing ``add_arguments(parser)`` and ``run(args) -> int``, imported only when
that command runs (``--help`` imports none of them). The tool's own errors become
one line on stderr and a non-zero exit; Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Protocol, cast

from fdi_replay import __version__
from fdi_replay.cli.options import HelpFormatter
from fdi_replay.errors import FdiReplayError

__all__ = ["ANALYZE", "SUBCOMMANDS", "console_main", "load_command", "main"]

#: subcommand -> (module, one-line help). The module provides add_arguments/run. Every
#: module is part of this package, so each is always there (an optional extra such as
#: Dask for ``batch`` is checked when the command runs, with a one-line error).
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("fdi_replay.cli.simulate", "simulate a robot and write a log with known faults"),
    "info": ("fdi_replay.cli.info", "describe a log: format, topics, rates, joints"),
    "regress": ("fdi_replay.cli.regress", "replay logs against their expectation files"),
    "identify": ("fdi_replay.cli.identify", "identify a robot model from a healthy log"),
    "batch": ("fdi_replay.cli.batch", "analyse many logs in parallel (Dask)"),
}
#: the default command (``fdi-replay LOG ...``)
ANALYZE = ("fdi_replay.cli.analyze", "detect actuator faults in a log (the default command)")


class _Command(Protocol):
    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


def load_command(module: str) -> _Command:
    """Import a command module (only the one that runs)."""
    return cast(_Command, importlib.import_module(module))


def _top_help() -> str:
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
    lines += [f"  {name:<10} {text}" for name, (_, text) in SUBCOMMANDS.items()]
    lines += ["", "Run 'fdi-replay COMMAND --help' for a command's options."]
    return "\n".join(lines)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is so it unwinds (and cleans up) like Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None, *, on_ready: Callable[[], None] | None = None) -> int:
    """Run the CLI and return the exit code (SIGTERM is handled like SIGINT, exit 143).

    ``on_ready`` is called once the command's modules are imported and its arguments
    parsed, before it runs (:func:`console_main` ends its start-up there)."""
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave signals alone
        return _main(argv, on_ready)
    try:
        return _main(argv, on_ready)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv: Sequence[str] | None, on_ready: Callable[[], None] | None = None) -> int:
    from fdi_replay import budgets

    budgets.configure(None)  # no overrides left from an earlier call in this process
    args_in = list(sys.argv[1:] if argv is None else argv)
    try:
        if not args_in or args_in[0] in ("-h", "--help"):
            print(_top_help())
            return 0 if args_in else 2
        if args_in[0] == "--version":
            print(f"fdi-replay {__version__}")
            return 0
        if args_in[0] == "analyze":
            module, text = ANALYZE
            rest = args_in[1:]
            prog = "fdi-replay analyze"
        elif args_in[0] in SUBCOMMANDS:
            name = args_in[0]
            module, text = SUBCOMMANDS[name]
            rest = args_in[1:]
            prog = f"fdi-replay {name}"
        else:
            module, text = ANALYZE
            rest = args_in
            prog = "fdi-replay"
        command = load_command(module)  # Ctrl-C may land in the import
        parser = argparse.ArgumentParser(
            prog=prog,
            description=text,
            formatter_class=HelpFormatter,
        )
        command.add_arguments(parser)
        ns = parser.parse_args(rest)
        if on_ready is not None:
            on_ready()
        return command.run(ns)
    except FdiReplayError as err:
        print(f"fdi-replay: error: {_one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt as err:  # every temporary file was removed on the way up
        if isinstance(err, _Terminated):
            print("fdi-replay: terminated", file=sys.stderr)
            return 143
        print("fdi-replay: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
    except OSError as err:  # e.g. --out on a read-only or full disk, a file vanishing
        where = f"{_clean(str(err.filename))}: " if err.filename is not None else ""
        print(f"fdi-replay: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except RecursionError:
        print("fdi-replay: error: an input is nested too deeply to be read", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            "fdi-replay: error: out of memory; the read budgets (fdi_replay/budgets.py) "
            "bound a log's size: lower them with --budget NAME=N or free memory",
            file=sys.stderr,
        )
        return 2


def _one_line(text: str) -> str:
    return " ".join(_clean(text).split())


def _clean(text: str) -> str:
    """Control characters (terminal escapes from a log's names) shown escaped, not sent."""
    return "".join(c if c.isprintable() or c in " \t\n" else repr(c)[1:-1] for c in text)


def _started() -> None:
    if "numba" in sys.modules:  # the command runs compiled code: numba's set-up too
        from fdi_replay.compiled import prepare

        prepare()
    gc.freeze()
    gc.enable()


def console_main() -> None:
    """Console-script entry point."""
    # the analysis runs threads of its own (reader, observers, classification) on every
    # core; OpenBLAS's workers would spin beside them after each matrix product. One BLAS
    # thread, unless the user set it (read when NumPy loads, which is after this line)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # start-up makes about 155k objects that live as long as the process (modules,
    # numba's registries): no collection runs while they are made, and once the command
    # is ready they are frozen, out of every later collection's walk (0.07-0.1 s a run)
    gc.disable()
    code = main(on_ready=_started)
    # the process ends here, every output written: leave its objects to the OS instead of
    # a last collection and the finalizers of numba's compiled code (about 0.3 s at exit)
    gc.freeze()
    sys.exit(code)
