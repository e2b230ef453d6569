"""``fdi-replay ARGV`` (or a script) in a child process forked from a warm server, not a
fresh interpreter.

A fresh ``python -m fdi_replay`` spends about two seconds importing numba, loading its
cached kernels and matplotlib's fonts before it reads a byte; tests that only need a
separate process (its own exit code, its stdout and stderr, a memory limit, no state
shared with the test) get one in milliseconds from :mod:`multiprocessing`'s fork
server, whose preloaded module (:mod:`clirun_warm`) imported the CLI and ran it once.
The child runs the console entry point (:func:`fdi_replay.cli.main` and ``sys.exit``)
with its own working folder, environment and file descriptors 1 and 2 sent to files.

Tests of what happens *before* the CLI is warm (start-up imports, signals at
start-up, a terminal) keep a real ``subprocess`` of a new interpreter.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import resource
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from multiprocessing import forkserver
from pathlib import Path

__all__ = ["children_get_sigint", "run_cli", "run_script"]


@functools.cache
def _context() -> multiprocessing.context.ForkServerContext:
    """The fork server, started once per test process with :mod:`clirun_warm` preloaded.

    The server is a new interpreter that does not see the ``sys.path`` pytest set up,
    so it is started with this folder on ``PYTHONPATH`` (the children get the test's
    own environment back in :func:`_child`)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["clirun_warm"])  # imported once by the server
    here = str(Path(__file__).resolve().parent)
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = here if not before else f"{here}{os.pathsep}{before}"
    try:
        forkserver.ensure_running()
    finally:
        if before is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = before
    return ctx


def _child(
    argv: list[str],
    *,
    cwd: str,
    env: dict[str, str],
    out: str,
    err: str,
    limit: int | None,
    script: str | None = None,
) -> None:  # pragma: no cover - runs in the child
    for fd, path in ((1, out), (2, err)):
        target = os.open(path, os.O_WRONLY | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    if limit is not None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    if script is not None:  # as ``python SCRIPT ARGV`` would run it
        import runpy

        sys.argv = [script, *argv]
        sys.path.insert(0, os.path.dirname(script))
        runpy.run_path(script, run_name="__main__")
        sys.stdout.flush()
        sys.stderr.flush()
        sys.exit(0)
    sys.argv = ["fdi-replay", *argv]
    from fdi_replay.cli import main

    code = main(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(code)


def run_cli(
    argv: Sequence[str],
    *,
    cwd: str | Path | None = None,
    env: Mapping[str, str] | None = None,
    timeout: float = 300.0,
    memory_limit: int | None = None,
) -> subprocess.CompletedProcess[str]:
    """``fdi-replay ARGV`` in a forked child; what :func:`subprocess.run` would return.

    ``memory_limit``: bytes of address space (``RLIMIT_AS``) the child may use. On
    ``timeout`` the child is killed and :class:`subprocess.TimeoutExpired` raised.
    """
    return _run(["fdi-replay"], argv, cwd=cwd, env=env, timeout=timeout, limit=memory_limit)


def run_script(
    script: str | Path, argv: Sequence[str], *, timeout: float = 300.0
) -> subprocess.CompletedProcess[str]:
    """``python SCRIPT ARGV`` in a forked child (the script run as ``__main__``)."""
    path = str(Path(script).resolve())
    return _run([sys.executable, path], argv, timeout=timeout, script=path)


def _run(
    shown: list[str],
    argv: Sequence[str],
    *,
    cwd: str | Path | None = None,
    env: Mapping[str, str] | None = None,
    timeout: float,
    limit: int | None = None,
    script: str | None = None,
) -> subprocess.CompletedProcess[str]:
    args = [str(a) for a in argv]
    with tempfile.TemporaryDirectory(prefix="clirun-") as tmp:
        out, err = os.path.join(tmp, "stdout"), os.path.join(tmp, "stderr")
        for path in (out, err):
            Path(path).touch()
        proc = _context().Process(
            target=_child,
            args=(args,),
            kwargs={
                "cwd": str(cwd if cwd is not None else os.getcwd()),
                "env": dict(os.environ if env is None else env),
                "out": out,
                "err": err,
                "limit": limit,
                "script": script,
            },
        )
        proc.start()
        proc.join(timeout)
        if proc.exitcode is None:
            proc.kill()
            proc.join()
            raise subprocess.TimeoutExpired([*shown, *args], timeout)
        stdout = Path(out).read_text(encoding="utf-8", errors="replace")
        stderr = Path(err).read_text(encoding="utf-8", errors="replace")
    return subprocess.CompletedProcess([*shown, *args], proc.exitcode, stdout, stderr)


@contextlib.contextmanager
def children_get_sigint() -> Iterator[None]:
    """Children started inside get SIGINT at its default, as a terminal's foreground job
    does. A suite started in the background (``cmd &`` in a script) has SIGINT ignored,
    an ignored signal stays ignored across ``exec``, and Python then installs no
    KeyboardInterrupt handler, so the Ctrl-C a test sends would be lost; a handled
    signal is reset to its default in the child."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
