"""Regenerate the bundled sample logs: ``python -m fdi_replay.sim.samples sample_logs/``.

Deterministic: the same code and library versions give byte-identical files.
Each log gets its ``<stem>.truth.json``. The sqlite3 bag folders are stored
zstd-compressed (rosbag2 ``compression_mode: file``) to stay well under 1 MB.
A full run also writes ``MANIFEST.json``: the library versions used and the
SHA-256 of every file, so a byte comparison knows when it applies.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from fdi_replay.naming import truth_path

__all__ = ["MANIFEST", "SAMPLES", "library_versions", "main", "write_manifest", "write_sample"]

MANIFEST = "MANIFEST.json"
_LIBRARIES = ("numpy", "numba", "mcap", "mcap-ros2-support", "rosbags", "zstandard", "lz4")

#: (output name, scenario, format)
SAMPLES: tuple[tuple[str, str, str], ...] = (
    ("experiment1.mcap", "experiment1", "mcap"),
    ("experiment1_ros1.bag", "experiment1", "bag"),
    ("experiment1_ros2", "experiment1", "ros2"),
    ("experiment1_ros2mcap", "experiment1", "ros2-mcap"),
    ("experiment2.mcap", "experiment2", "mcap"),
    ("experiment2_ros1.bag", "experiment2", "bag"),
    ("experiment2_ros2", "experiment2", "ros2"),
    ("experiment2_ros2mcap", "experiment2", "ros2-mcap"),
    ("experiment1_nofault.mcap", "experiment1_nofault", "mcap"),
    ("experiment2_nofault.mcap", "experiment2_nofault", "mcap"),
    ("intermittent.mcap", "intermittent", "mcap"),
    ("bias_joint1.mcap", "bias_joint1", "mcap"),
    ("partial_joint1.mcap", "partial_joint1", "mcap"),
    ("total_joint1.mcap", "total_joint1", "mcap"),
    ("saturation_joint1.mcap", "saturation_joint1", "mcap"),
    ("small_bias.mcap", "small_bias", "mcap"),
)


def write_sample(folder: str | Path, name: str) -> tuple[Path, Path]:
    """Regenerate one sample log (by its output name) into ``folder``."""
    from fdi_replay.sim.output import write_sim_log
    from fdi_replay.sim.simulate import simulate

    table = {n: (sc, fmt) for n, sc, fmt in SAMPLES}
    scenario, fmt = table[name]
    result = simulate(scenario)
    return write_sim_log(result, Path(folder) / name, fmt, compress_file=(fmt == "ros2"))


def library_versions() -> dict[str, str]:
    """Versions of the libraries that shape the sample bytes (and Python's)."""
    from importlib.metadata import version

    out = {"python": ".".join(map(str, sys.version_info[:2]))}
    out.update({name: version(name) for name in _LIBRARIES})
    return out


def _digests(folder: Path) -> dict[str, str]:
    """SHA-256 of the files of :data:`SAMPLES` (logs, bag folder contents, truth files)."""
    files: list[Path] = []
    for name, _, _ in SAMPLES:
        log = folder / name
        files += sorted(log.rglob("*")) if log.is_dir() else [log]
        files.append(truth_path(log))
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(files)
        if p.is_file()
    }


def write_manifest(folder: str | Path) -> Path:
    """Write ``MANIFEST.json`` (library versions and file digests) into ``folder``."""
    from fdi_replay.atomic import atomic_write_text

    folder = Path(folder)
    record = {
        "regenerate": "python -m fdi_replay.sim.samples sample_logs/",
        "versions": library_versions(),
        "files": _digests(folder),
    }
    path = folder / MANIFEST
    atomic_write_text(path, json.dumps(record, indent=2, sort_keys=True) + "\n")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Regenerate all sample logs (or the named ones) into FOLDER."""
    parser = argparse.ArgumentParser(prog="python -m fdi_replay.sim.samples", description=__doc__)
    parser.add_argument("folder", nargs="?", default="sample_logs")
    parser.add_argument("names", nargs="*", help="only these outputs (default: all)")
    args = parser.parse_args(argv)
    names = args.names or [n for n, _, _ in SAMPLES]
    known = {n for n, _, _ in SAMPLES}
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown sample(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    for name in names:
        log, truth = write_sample(args.folder, name)
        print(f"{log}  {truth.name}")
    if not args.names:
        print(write_manifest(args.folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
