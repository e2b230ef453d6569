"""Start-up imports only what the command needs (issue 16): ``--help`` stays light.

Checked in a fresh interpreter through ``sys.modules`` (not by timing): the heavy
packages (numba's compiler, matplotlib, pandas, Dask) are not imported at all.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
HEAVY = ("numba", "matplotlib", "pandas", "dask")

_PROBE = """
import contextlib, io, json, sys
from fdi_replay.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main({argv!r})
heavy = sorted({{k.split(".")[0] for k in sys.modules}} & set({heavy!r}))
print(json.dumps({{"code": code, "heavy": heavy}}))
"""


def _imports(argv: list[str]) -> dict[str, object]:
    """Run the CLI on ``argv`` in a fresh interpreter; its exit code and heavy imports."""
    probe = _PROBE.format(argv=argv, heavy=HEAVY)
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    result: dict[str, object] = json.loads(done.stdout.splitlines()[-1])
    return result


def test_the_probe_sees_a_heavy_import() -> None:
    """The check can fail: analysing a log does import numba (the compiled observers)."""
    got = _imports([str(SAMPLES / "experiment1.mcap"), "-q", "--scheme", "nominal"])
    assert got["code"] == 0
    assert "numba" in got["heavy"]  # type: ignore[operator]


@pytest.mark.parametrize("argv", [["--help"], ["--version"], []])
def test_top_level_help_imports_none_of_the_heavy_packages(argv: list[str]) -> None:
    got = _imports(argv)
    assert got["code"] == (2 if not argv else 0)
    assert got["heavy"] == []


def test_an_analysis_without_a_table_export_does_not_import_pandas(tmp_path: Path) -> None:
    """pandas (about 0.9 s to import) serves the CSV/Parquet tables only; matplotlib
    (about 1.5 s, and 0.2–0.6 s a figure) the PNG figures only: the HTML report's
    static figures are SVG."""
    log = str(SAMPLES / "experiment1.mcap")
    got = _imports([log, "-q", "--scheme", "nominal", "--format", "html,json", "--out",
                    str(tmp_path / "html")])  # fmt: skip
    assert got["code"] == 0
    assert "pandas" not in got["heavy"]  # type: ignore[operator]
    assert "matplotlib" not in got["heavy"]  # type: ignore[operator]
    assert (tmp_path / "html" / "experiment1.html").is_file()  # the report was written


@pytest.mark.parametrize(
    "log", ["experiment1.mcap", "experiment2_ros1.bag", "experiment1_ros2mcap", "experiment1_ros2"]
)
def test_info_imports_none_of_the_heavy_packages(log: str) -> None:
    """MCAP, ROS 1 and ROS 2 (MCAP and sqlite3 storage): joint names without the scan."""
    got = _imports(["info", str(SAMPLES / log)])
    assert got["code"] == 0
    assert got["heavy"] == []


def _uses(path: Path) -> set[str]:
    """Which of ``argparse`` (imported) and ``print`` (called) a module's code uses."""
    import ast

    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            if "argparse" in names:
                found.add("argparse")
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
            found.add("print")
    return found


def test_argparse_and_print_live_only_in_the_cli_package() -> None:
    package = Path(__file__).resolve().parents[2] / "fdi_replay"
    offenders = {
        str(p.relative_to(package)): _uses(p)
        for p in package.rglob("*.py")
        if p.relative_to(package).parts[0] != "cli"
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert offenders == {}
    assert _uses(package / "cli" / "main.py") == {"argparse", "print"}  # the check can fail


_BLAS_PROBE = """
import os, sys
from fdi_replay.cli import console_main
numpy_before = "numpy" in sys.modules  # OpenBLAS reads its variable when NumPy loads
sys.argv = ["fdi-replay", "--version"]
try:
    console_main()
except SystemExit:
    pass
print(numpy_before, os.environ.get("OPENBLAS_NUM_THREADS"))
"""


@pytest.mark.parametrize(("given", "expected"), [(None, "1"), ("3", "3")])
def test_the_console_entry_keeps_openblas_to_one_thread_unless_told(
    given: str | None, expected: str
) -> None:
    """The tool's own threads use the cores; OpenBLAS's idle workers would spin beside
    them. The entry point asks for one BLAS thread before NumPy is loaded, and leaves a
    value the user gave alone."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    done = subprocess.run(
        [sys.executable, "-c", _BLAS_PROBE], capture_output=True, text=True, check=True,
        timeout=60, env=env,
    )  # fmt: skip
    assert done.stdout.split()[-2:] == ["False", expected]


_GC_PROBE = """
import gc, json, sys
from fdi_replay.cli import console_main
import fdi_replay.cli.analyze as analyze
seen = {{}}
run = analyze.run
def spy(args):
    seen["enabled"] = gc.isenabled()
    seen["frozen"] = gc.get_freeze_count()
    seen["numba"] = "numba" in sys.modules
    from fdi_replay.compiled import _nothing
    seen["prepared"] = len(_nothing.signatures)
    return run(args)
analyze.run = spy
sys.argv = ["fdi-replay", {log!r}, "-q", "--scheme", "nominal", "--format", "json",
            "--out", {out!r}]
try:
    console_main()
except SystemExit as exit:
    seen["code"] = exit.code
print(json.dumps(seen))
"""


def test_the_console_entry_freezes_the_start_up_objects_and_then_collects(
    tmp_path: Path,
) -> None:
    """The modules and numba's registries made at start-up live as long as the process:
    the console entry makes them with the garbage collector paused (numba's set-up on
    purpose, by one empty kernel), then freezes them (out of every later collection's
    walk) and turns it back on before the command runs."""
    probe = _GC_PROBE.format(log=str(SAMPLES / "experiment1.mcap"), out=str(tmp_path))
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    seen = json.loads(done.stdout.splitlines()[-1])
    assert seen["code"] == 0
    assert seen["enabled"] is True  # the analysis runs with the collector on
    assert seen["numba"] is True  # the heavy imports were made before the freeze
    assert seen["prepared"] == 1  # numba's set-up too, by its one empty kernel
    assert seen["frozen"] > 10_000  # ... and they are in the permanent generation
