"""Structure-aware, coverage-guided fuzzing of the log readers with atheris (``.[fuzz]``).

Each input picks one sample log and a mutation that knows its structure:

* MCAP: a record's length field, or a chunk decompressed (zstd), its inner
  records or their lengths edited, and recompressed with the sizes and CRC made
  consistent again — so the edits reach the message parsers, not the checksum;
* ROS 1 bag: a record's header or data length, or bytes of a header;
* ROS 2 bag folder: its ``metadata.yaml`` (keys, values, aliases, file lists) or
  the sqlite3 file decompressed, edited and recompressed;
* sqlite3 ``.db3``, CSV and Parquet: bytes and cells of the decompressed content;

then a cut, maybe. The result is read through ``load_signals`` and must keep the
properties of ``tests/fuzzing.py`` (finite, time-ordered signals, a loss finding
for a cut log, or one FdiReplayError; nothing written beside it); anything else
is a crash that libFuzzer saves as ``crash-*`` (ignored by git: keep a real
finding as a ``tests/corpus/*.json`` recipe, replayed by the test suite).

    python benchmarks/fuzz_atheris.py -max_total_time=60 -timeout=20 -rss_limit_mb=2048

``-print_final_stats=1`` prints the executions; every 20 inputs a line on stderr
counts the outcomes per kind. The input is rewritten in one private folder.
"""

from __future__ import annotations

import atexit
import gc
import shutil
import struct
import sys
import tempfile
import zlib
from collections import Counter
from pathlib import Path

import atheris  # type: ignore[import-untyped]

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

# numba-compiled kernels (_scan) cannot take atheris' bytecode hooks
with atheris.instrument_imports(include=["fdi_replay"], exclude=["fdi_replay.io._scan"]):
    import fuzzing  # tests/fuzzing.py: the properties

    from fdi_replay.io import load_signals

SAMPLES = ROOT / "sample_logs"
_TMP = Path(tempfile.mkdtemp(prefix="fdi-fuzz-"))
OUTCOMES: Counter[str] = Counter()
#: inputs between two outcome lines on stderr
REPORT_EVERY = 20


def _zstd(data: bytes) -> bytes:
    import zstandard

    return zstandard.ZstdCompressor().compress(data)


def _csv_text() -> bytes:
    sig = load_signals(SAMPLES / "experiment1.mcap")
    lines = ["time,pos_meas1,pos_meas2,tau_con1,tau_con2"]
    t = sig.t_s
    for k in range(0, min(sig.n_samples, 2000)):
        q, u = sig.q[k], sig.u[k]
        lines.append(f"{t[k]:.6f},{q[0]:.6f},{q[1]:.6f},{u[0]:.6f},{u[1]:.6f}")
    return ("\n".join(lines) + "\n").encode()


MCAP = (SAMPLES / "experiment1.mcap").read_bytes()
BAG = (SAMPLES / "experiment1_ros1.bag").read_bytes()
DB3 = fuzzing.unzstd((SAMPLES / "experiment1_ros2" / "experiment1_ros2.db3.zstd").read_bytes())
META = (SAMPLES / "experiment1_ros2" / "metadata.yaml").read_text(encoding="utf-8")
CSV = _csv_text()
KINDS = ("mcap-record", "mcap-chunk", "bag", "db3", "ros2-yaml", "ros2-db3", "csv")


def _records(data: bytes, start: int, *, ros1: bool) -> list[tuple[int, int]]:
    """(offset, length of the whole record) of each top-level record."""
    out, p = [], start
    while p + 9 <= len(data):
        if ros1:
            (hlen,) = struct.unpack_from("<I", data, p)
            if p + 4 + hlen + 4 > len(data):
                break
            (dlen,) = struct.unpack_from("<I", data, p + 4 + hlen)
            size = 8 + hlen + dlen
        else:
            size = 9 + struct.unpack_from("<Q", data, p + 1)[0]
        if size <= 0 or p + size > len(data):
            break
        out.append((p, size))
        p += size
    return out


def _edit(fdp: atheris.FuzzedDataProvider, data: bytearray, n: int) -> None:
    for _ in range(fdp.ConsumeIntInRange(1, n)):
        if not data:
            return
        at = fdp.ConsumeIntInRange(0, len(data) - 1)
        width = fdp.ConsumeIntInRange(1, 8)
        data[at : at + width] = fdp.ConsumeBytes(width).ljust(width, b"\xff")


def _length(fdp: atheris.FuzzedDataProvider) -> int:
    return fdp.PickValueInList([0, 1, 7, 8, 9, 255, 2**31 - 1, 2**32 - 1, 2**63 - 1, 2**64 - 1])


def _mcap_record(fdp: atheris.FuzzedDataProvider) -> bytes:
    data = bytearray(MCAP)
    recs = _records(MCAP, 8, ros1=False)
    at, _ = recs[fdp.ConsumeIntInRange(0, len(recs) - 1)]
    value = _length(fdp) if fdp.ConsumeBool() else fdp.ConsumeInt(8) % 2**64
    struct.pack_into("<Q", data, at + 1, value)
    return bytes(data)


def _mcap_chunk(fdp: atheris.FuzzedDataProvider) -> bytes:
    import zstandard

    chunks = [(p, s) for p, s in _records(MCAP, 8, ros1=False) if MCAP[p] == 6]
    at, size = chunks[fdp.ConsumeIntInRange(0, len(chunks) - 1)]
    body = MCAP[at + 9 : at + size]
    start, end, _usize, _crc = struct.unpack_from("<QQQI", body, 0)
    (clen,) = struct.unpack_from("<I", body, 28)
    comp = body[32 : 32 + clen]
    (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
    raw = body[40 + clen : 40 + clen + rlen]
    inner = bytearray(zstandard.ZstdDecompressor().decompress(raw, max_output_size=1 << 26))
    recs = _records(bytes(inner), 0, ros1=False)
    if recs and fdp.ConsumeBool():  # an inner record's length
        p, _ = recs[fdp.ConsumeIntInRange(0, len(recs) - 1)]
        struct.pack_into("<Q", inner, p + 1, _length(fdp))
    else:
        _edit(fdp, inner, 16)
    new_raw = zstandard.ZstdCompressor().compress(bytes(inner)) if comp else bytes(inner)
    crc = zlib.crc32(inner) if fdp.ConsumeBool() else 0
    new_body = (
        struct.pack("<QQQI", start, end, len(inner), crc)
        + struct.pack("<I", clen)
        + comp
        + struct.pack("<Q", len(new_raw))
        + new_raw
    )
    return MCAP[:at] + b"\x06" + struct.pack("<Q", len(new_body)) + new_body + MCAP[at + size :]


def _bag(fdp: atheris.FuzzedDataProvider) -> bytes:
    data = bytearray(BAG)
    start = BAG.index(b"\n") + 1
    recs = _records(BAG, start, ros1=True)
    at, _ = recs[fdp.ConsumeIntInRange(0, len(recs) - 1)]
    (hlen,) = struct.unpack_from("<I", data, at)
    choice = fdp.ConsumeIntInRange(0, 2)
    if choice == 0:
        struct.pack_into("<I", data, at, _length(fdp) % 2**32)
    elif choice == 1:
        struct.pack_into("<I", data, at + 4 + hlen, _length(fdp) % 2**32)
    else:
        header = data[at + 4 : at + 4 + hlen]
        _edit(fdp, header, 8)
        data[at + 4 : at + 4 + hlen] = header[:hlen]
    return bytes(data)


def _yaml(fdp: atheris.FuzzedDataProvider) -> str:
    lines = META.splitlines()
    for _ in range(fdp.ConsumeIntInRange(1, 4)):
        k = fdp.ConsumeIntInRange(0, len(lines) - 1)
        key, sep, _ = lines[k].partition(":")
        value = fdp.PickValueInList(
            ["", " ~", " -1", " 1e309", " [a, b]", " {x: 1}", " &a [*a]", " *nope",
             " ../outside.db3", " zstd", " message", " mcap", " 'x.db3'",
             " " + fdp.ConsumeUnicodeNoSurrogates(12)]
        )  # fmt: skip
        lines[k] = key + (sep or ":") + value if fdp.ConsumeBool() else lines[k] + value
    return "\n".join(lines) + "\n"


def _csv(fdp: atheris.FuzzedDataProvider) -> bytes:
    rows = CSV.decode().splitlines()
    for _ in range(fdp.ConsumeIntInRange(1, 6)):
        k = fdp.ConsumeIntInRange(0, len(rows) - 1)
        cells = rows[k].split(",")
        c = fdp.ConsumeIntInRange(0, len(cells) - 1)
        cells[c] = fdp.PickValueInList(
            ["", "nan", "inf", "-1e308", "1e400", "0x10", '"', "time", "1,2", "\x00",
             fdp.ConsumeUnicodeNoSurrogates(6)]
        )  # fmt: skip
        rows[k] = ",".join(cells) if fdp.ConsumeBool() else ",".join(cells[:-1])
    return ("\n".join(rows) + "\n").encode("utf-8", "surrogatepass")


def _cut(fdp: atheris.FuzzedDataProvider, data: bytes) -> tuple[bytes, bool]:
    if len(data) > 128 and fdp.ConsumeIntInRange(0, 3) == 0:
        return data[: fdp.ConsumeIntInRange(len(data) // 20, len(data) - 64)], True
    return data, False


def one_input(raw: bytes) -> None:
    """Build one structure-aware mutation as ``raw`` says, read it, check the properties."""
    fdp = atheris.FuzzedDataProvider(raw)
    kind = KINDS[fdp.ConsumeIntInRange(0, len(KINDS) - 1)]
    case = _TMP / "case"
    if case.exists():
        shutil.rmtree(case)
    case.mkdir()
    cut = False
    if kind.startswith("ros2"):
        bag = case / "bag"
        bag.mkdir()
        db = bytearray(DB3)
        if kind == "ros2-db3":
            _edit(fdp, db, 16)
        (bag / "experiment1_ros2.db3.zstd").write_bytes(_zstd(bytes(db)))
        (bag / "metadata.yaml").write_text(_yaml(fdp) if kind == "ros2-yaml" else META, "utf-8")
        path = bag
    else:
        if kind == "mcap-record":
            data, suffix = _mcap_record(fdp), ".mcap"
        elif kind == "mcap-chunk":
            data, suffix = _mcap_chunk(fdp), ".mcap"
        elif kind == "bag":
            data, suffix = _bag(fdp), ".bag"
        elif kind == "db3":
            db = bytearray(DB3)
            _edit(fdp, db, 16)
            data, suffix = bytes(db), ".db3"
        else:
            data, suffix = _csv(fdp), ".csv"
        if suffix != ".db3":  # sqlite has no end marker: a cut db may still be whole
            data, cut = _cut(fdp, data)
        path = case / f"input{suffix}"
        path.write_bytes(data)
    before = fuzzing.snapshot(case)
    # a cut CSV has fewer rows and no marker to tell: only the binary formats are checked
    got = fuzzing.read_checked(path, cut=cut and path.suffix in (".mcap", ".bag"), intact=6001)
    assert fuzzing.snapshot(case) == before, "files changed beside the log"
    OUTCOMES[f"{kind}:{got.kind}"] += 1
    total = sum(OUTCOMES.values())
    if total % REPORT_EVERY == 0:  # libFuzzer exits without running atexit handlers
        counts = dict(sorted(OUTCOMES.items()))
        print(f"fuzz_atheris: {total} inputs checked: {counts}", file=sys.stderr, flush=True)
        gc.collect()


def main() -> None:
    """Run atheris with the command-line options (libFuzzer flags)."""
    atexit.register(shutil.rmtree, _TMP, True)
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
