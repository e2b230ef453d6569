"""Coverage-guided fuzzing of the log readers with atheris (optional; ``pip install atheris``).

Each input picks one stored sample log (MCAP, ROS 1 bag, ROS 2 sqlite3 file) and
a list of byte edits and a cut, applies them, and reads the result through
``load_signals``. Reading it or raising :class:`FdiReplayError` is fine; any
other exception is a crash that atheris reports (with the input saved).

    python benchmarks/fuzz_atheris.py -max_total_time=60 -timeout=20 -rss_limit_mb=2048
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

import atheris  # type: ignore[import-untyped]

# numba-compiled kernels (_scan) cannot take atheris' bytecode hooks
with atheris.instrument_imports(include=["fdi_replay"], exclude=["fdi_replay.io._scan"]):
    from fdi_replay.errors import FdiReplayError
    from fdi_replay.io import load_signals

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
_TMP = Path(tempfile.mkdtemp(prefix="fdi-fuzz-"))


def _bases() -> list[tuple[str, bytes]]:
    import zstandard

    db = (SAMPLES / "experiment1_ros2" / "experiment1_ros2.db3.zstd").read_bytes()
    return [
        (".mcap", (SAMPLES / "experiment1.mcap").read_bytes()),
        (".bag", (SAMPLES / "experiment1_ros1.bag").read_bytes()),
        (".db3", zstandard.ZstdDecompressor().stream_reader(io.BytesIO(db)).read()),
    ]


BASES = _bases()


def one_input(raw: bytes) -> None:
    """Mutate a sample log as ``raw`` says, then read it."""
    fdp = atheris.FuzzedDataProvider(raw)
    suffix, base = BASES[fdp.ConsumeIntInRange(0, len(BASES) - 1)]
    data = bytearray(base)
    for _ in range(fdp.ConsumeIntInRange(0, 16)):
        at = fdp.ConsumeIntInRange(0, len(data) - 1)
        width = fdp.ConsumeIntInRange(1, 8)
        data[at : at + width] = fdp.ConsumeBytes(width).ljust(width, b"\xff")
    if fdp.ConsumeBool():
        data = data[: fdp.ConsumeIntInRange(0, len(data))]
    path = _TMP / f"input{suffix}"
    path.write_bytes(bytes(data))
    with contextlib.suppress(FdiReplayError):
        load_signals(path, quiet=True)


def main() -> None:
    """Run atheris with the command-line options (libFuzzer flags)."""
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
