"""Seeded mutations of logs and the properties every read of a mutated log must keep.

Shared by the fuzz tests and ``benchmarks/fuzz_atheris.py``. A read of any
mutated log either

* returns signals whose positions and commands are finite and whose time stamps
  strictly increase, and — when the log was cut short — carries a ``truncated``
  (or ``undecodable``) finding, unless the cut took only the index or summary and
  every sample is there; or
* raises one :class:`~fdi_replay.errors.FdiReplayError` with a one-line message;

and never creates or changes a file outside the folder it was asked to read from
(nor inside it).
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay.errors import FdiReplayError
from fdi_replay.io import load_signals

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_logs"
#: findings that say data was lost at the end of a cut log
LOSS_KINDS = ("truncated", "undecodable")


def unzstd(data: bytes) -> bytes:
    """A zstd frame decompressed (streamed: the sample files carry no content size)."""
    import zstandard

    return zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data)).read()


@dataclass
class Outcome:
    """What one read gave: ``read`` (with findings) or ``refused`` (with the error line)."""

    kind: str
    detail: str
    findings: tuple[str, ...] = ()


def snapshot(folder: Path) -> dict[str, str]:
    """Relative path → SHA-256 of every file under ``folder`` (folders as ``dir``)."""
    return {
        p.relative_to(folder).as_posix(): "dir"
        if p.is_dir()
        else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
    }


def read_checked(path: Path, *, cut: bool, intact: int | None = None) -> Outcome:
    """Read ``path`` and check the properties above; AssertionError names the broken one.

    ``intact`` is the sample count of the log before mutation: a cut that removed
    only the index or summary loses nothing, and then must give all of them.
    """
    try:
        sig = load_signals(path)
    except FdiReplayError as err:
        text = str(err)
        assert text.strip(), f"{path}: an empty error message"
        assert len(" ".join(text.split())) < 2000, f"{path}: an error of {len(text)} characters"
        return Outcome("refused", " ".join(text.split()))
    q, u, t = np.asarray(sig.q), np.asarray(sig.u), np.asarray(sig.t_ns)
    assert q.shape[0] == u.shape[0] == t.shape[0] > 0, f"{path}: arrays of unequal length"
    assert np.isfinite(q).all() and np.isfinite(u).all(), f"{path}: non-finite samples"
    assert (np.diff(t) > 0).all(), f"{path}: time stamps not strictly increasing"
    for a, b in sig.segments:
        assert 0 <= a < b <= t.shape[0], f"{path}: segment {a}..{b} outside the samples"
    kinds = tuple(sorted({f.kind for f in sig.quality}))
    if cut and not set(kinds) & set(LOSS_KINDS):
        assert t.shape[0] == intact, (
            f"{path}: a cut log read without a loss finding, {t.shape[0]} of {intact} samples"
        )
    return Outcome("read", f"{t.shape[0]} samples", kinds)


def mutate(data: bytes, rng: np.random.Generator, *, allow_cut: bool = True) -> tuple[bytes, bool]:
    """Byte edits, a huge little-endian size or count, and maybe a cut; returns (bytes, cut)."""
    out = bytearray(data)
    for _ in range(int(rng.integers(1, 7))):
        at = int(rng.integers(0, len(out)))
        width = int(rng.integers(1, 9))
        out[at : at + width] = rng.integers(0, 256, width, dtype=np.uint8).tobytes()
    if rng.random() < 0.4:  # a declared length of ~2^31 or ~2^63
        width = 4 if rng.random() < 0.5 else 8
        at = int(rng.integers(0, len(out) - width))
        out[at : at + width] = b"\xf0\xff\xff\x7f" if width == 4 else b"\xf0" + b"\xff" * 7
    cut = False
    if allow_cut and rng.random() < 0.4:
        n = int(rng.integers(len(out) // 20, len(out) - 64))
        out = out[:n]
        cut = True
    return bytes(out), cut


@dataclass(frozen=True)
class Recipe:
    """A stored fuzz finding (``tests/corpus/*.json``): a sample log and the edits made to it."""

    base: str
    suffix: str
    edits: tuple[tuple[int, bytes], ...]
    cut: int | None
    decompress: str | None = None

    @classmethod
    def load(cls, path: Path) -> Recipe:
        """Read a corpus entry (JSON; byte strings as hex)."""
        doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return cls(
            base=str(doc["base"]),
            suffix=str(doc["suffix"]),
            edits=tuple((int(at), bytes.fromhex(b)) for at, b in doc["edits"]),
            cut=None if doc.get("cut") is None else int(doc["cut"]),
            decompress=doc.get("decompress"),
        )

    def build(self) -> bytes:
        """The mutated log's bytes."""
        data = (SAMPLES / self.base).read_bytes()
        if self.decompress == "zstd":
            data = unzstd(data)
        out = bytearray(data)
        for at, blob in self.edits:
            out[at : at + len(blob)] = blob
        return bytes(out if self.cut is None else out[: self.cut])
