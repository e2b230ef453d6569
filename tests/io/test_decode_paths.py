"""The bulk decoder's shortcuts give what the general paths give."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logfixtures import JS, write_mcap

from fdi_replay.budgets import Tally
from fdi_replay.io import open_log
from fdi_replay.io._scan import byte_runs, gather_matching
from fdi_replay.io.decode import _assemble, _Part, _Rows
from fdi_replay.io.jointstate import FIELDS
from fdi_replay.io.mcap_records import by_channel

T0 = 1_600_000_000_000_000_000
DT = 1_000_000
NAMES = ("joint1", "joint2")


def _log(path: Path, n: int = 300, bad_velocity_every: int = 0) -> Path:
    msgs = []
    for k in range(n):
        vel: tuple[float, ...] = (0.5 * k, -0.5 * k)
        if bad_velocity_every and k % bad_velocity_every == 0:
            vel = (1.0,)  # one velocity for two names: a malformed message
        msgs.append(
            JS(T0 + k * DT, NAMES, position=(0.1 * k, -0.2 * k), velocity=vel, effort=(k, 2.0 * k))
        )
    return write_mcap(path, {"/joint_states": msgs}, chunk_size=4000)


@pytest.mark.parametrize("fast", [True, False])
def test_only_the_fields_asked_for_are_kept_with_the_same_values(
    tmp_path: Path, fast: bool
) -> None:
    p = _log(tmp_path / "a.mcap", bad_velocity_every=7)
    with open_log(p) as r:
        every = r.load_joint_states(["/joint_states"], fast=fast)["/joint_states"]
        some = r.load_joint_states(
            ["/joint_states"], fast=fast, fields={"/joint_states": ("position", "effort")}
        )["/joint_states"]
    assert set(every.values) == {"position", "velocity", "effort"}
    assert set(some.values) == set(some.has) == {"position", "effort"}
    for f in ("position", "effort"):
        np.testing.assert_array_equal(some.values[f], every.values[f])
        np.testing.assert_array_equal(some.has[f], every.has[f])
    np.testing.assert_array_equal(some.log_ns, every.log_ns)
    # a malformed field is found whether or not it is kept
    assert some.n_malformed == every.n_malformed == len(range(0, 300, 7))
    assert not every.has["velocity"][::7].any() and every.has["velocity"][1::7].all()


def test_an_unknown_field_is_refused(tmp_path: Path) -> None:
    p = _log(tmp_path / "a.mcap", n=20)
    with open_log(p) as r, pytest.raises(ValueError, match="unknown JointState fields"):
        r.load_joint_states(["/joint_states"], fields={"/joint_states": ("pos",)})


@pytest.mark.parametrize(
    "ids", [[3], [0, 1], [5, 6, 7, 5], [0, 7], [0, 8], [2, 40, 9], list(range(30))]
)
def test_grouping_by_channel_equals_a_sort(ids: list[int]) -> None:
    rng = np.random.default_rng(len(ids))
    channel = rng.choice(np.array(ids, np.int64), size=500)
    got = {cid: idx.tolist() for cid, idx in by_channel(channel)}
    want = {int(c): np.flatnonzero(channel == c).tolist() for c in np.unique(channel)}
    assert got == want
    assert list(got) == sorted(got)  # channels in id order, as a sort gives them


def test_byte_runs() -> None:
    mask = np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)
    assert byte_runs(mask).tolist() == [[0, 2], [3, 1], [6, 3]]
    assert byte_runs(np.zeros(4, bool)).shape == (0, 2)
    assert byte_runs(np.ones(3, bool)).tolist() == [[0, 3]]


def test_gather_takes_exactly_the_messages_whose_fixed_bytes_match() -> None:
    rng = np.random.default_rng(5)
    size, m = 40, 3000
    fixed = np.ones(size, bool)
    fixed[4:12] = fixed[20:36] = False  # a stamp and two arrays vary
    template = rng.integers(0, 256, size, dtype=np.uint8)
    msgs = np.tile(template, (m, 1))
    msgs[:, ~fixed] = rng.integers(0, 256, (m, int((~fixed).sum())), dtype=np.uint8)
    spoil = rng.random(m) < 0.3  # a fixed byte changed in 30 % of the messages
    where = rng.choice(np.flatnonzero(fixed), size=m)
    msgs[spoil, where[spoil]] ^= rng.integers(1, 256, int(spoil.sum()), dtype=np.uint8)
    gap = 7  # the messages sit apart in the buffer, as records do in a chunk
    buf = np.zeros(m * (size + gap), np.uint8)
    offsets = np.arange(m, dtype=np.int64) * (size + gap)
    for k in range(m):
        buf[offsets[k] : offsets[k] + size] = msgs[k]
    spans = np.array([[4, 8], [20, 16]], np.int64)
    ok, blocks = gather_matching(buf, offsets, byte_runs(fixed), template[fixed], spans)
    np.testing.assert_array_equal(ok, ~spoil)
    assert len(blocks) == 2
    np.testing.assert_array_equal(blocks[0], msgs[~spoil, 4:12])
    np.testing.assert_array_equal(blocks[1], msgs[~spoil, 20:36])
    # each span's rows are one block: its values view without a stride between rows
    assert all(b.flags.c_contiguous for b in blocks)


@pytest.mark.parametrize("fast", [True, False])
def test_a_joint_or_field_a_message_lacks_is_nan_and_not_had(tmp_path: Path, fast: bool) -> None:
    """Messages in the union's order are copied whole; a message naming its joints in
    another order, naming fewer of them, or carrying no positions leaves NaN (and
    has = False) exactly where it has nothing, and its values where it has them."""
    t0, dt = 1_700_000_000_000_000_000, 1_000_000
    msgs = []
    want_p = np.full((200, 2), np.nan)
    want_e = np.full((200, 2), np.nan)
    for k in range(200):
        p, e = (0.01 * k, -0.02 * k), (0.5 + k, 1.5 + k)
        if k < 80:  # the union's order
            msgs.append(JS(t0 + k * dt, ("j1", "j2"), position=p, effort=e))
            want_p[k], want_e[k] = p, e
        elif k < 120:  # reversed
            msgs.append(JS(t0 + k * dt, ("j2", "j1"), position=p, effort=e))
            want_p[k], want_e[k] = p[::-1], e[::-1]
        elif k < 160:  # one joint
            msgs.append(JS(t0 + k * dt, ("j2",), position=p[:1], effort=e[:1]))
            want_p[k, 1], want_e[k, 1] = p[0], e[0]
        else:  # no positions
            msgs.append(JS(t0 + k * dt, ("j1", "j2"), effort=e))
            want_e[k] = e
    path = write_mcap(tmp_path / "v.mcap", {"/js": msgs}, compression="zstd", chunk_size=2000)
    with open_log(path) as r:
        js = r.load_joint_states(["/js"], fast=fast)["/js"]
    assert sorted(js.names) == ["j1", "j2"]
    col = [js.names.index(j) for j in ("j1", "j2")]  # the union's order, as first met
    np.testing.assert_array_equal(js.values["position"][:, col], want_p)
    np.testing.assert_array_equal(js.values["effort"][:, col], want_e)
    np.testing.assert_array_equal(js.has["position"][:, col], ~np.isnan(want_p))
    np.testing.assert_array_equal(js.has["effort"][:, col], ~np.isnan(want_e))
    assert np.isnan(js.values["velocity"]).all() and not js.has["velocity"].any()


def _parts(rng: np.random.Generator, n_parts: int, switch: int) -> list[_Part]:
    """Parts as the decoders make them, some lacking a field (no values, not had); from
    part ``switch`` on they name the joints in another order (and one more)."""
    out, seq, t = [], 0, T0
    for k in range(n_parts):
        names = NAMES if k < switch else ("joint3", "joint2", "joint1")
        m = int(rng.integers(1, 40))
        vals = tuple(
            np.empty((m, 0)) if rng.random() < 0.2 else rng.normal(size=(m, len(names)))
            for _ in FIELDS
        )
        # log times may repeat and step back, so the rows may need sorting
        log_ns = t + np.sort(rng.integers(-3, 50, m)) * DT
        t = int(log_ns[-1])
        header = rng.integers(0, 10**9, m)
        out.append(_Part(np.arange(seq, seq + m), log_ns, header, names, vals, bool(k % 2)))
        seq += m
    return out


@pytest.mark.parametrize("switch", [10**6, 0, 9])
@pytest.mark.parametrize("cap", ["exact", "short", "long", "none"])
def test_rows_written_in_place_equal_the_joined_parts(switch: int, cap: str) -> None:
    rng = np.random.default_rng(switch % 97 + len(cap))
    parts = _parts(rng, 30, switch)
    total = sum(p.seq.shape[0] for p in parts)
    keep = (True, False, True)
    tally = Tally(10**6, "log.mcap")
    want = _assemble("/js", list(parts), tally, keep)
    size = {"exact": total, "short": total - 5, "long": 3 * total, "none": 0}[cap]
    rows = _Rows(size, keep, tally)
    for p in parts:
        rows.append(p)
    # in place only while every part fits the arrays and names the joints alike
    alike = switch == 0 or switch >= len(parts)
    assert (not rows.parts) == (cap in ("exact", "long") and alike)
    got = rows.result("/js")
    assert got.names == want.names
    np.testing.assert_array_equal(got.log_ns, want.log_ns)
    np.testing.assert_array_equal(got.header_ns, want.header_ns)
    assert got.values.keys() == want.values.keys() == {"position", "effort"}
    for f in want.values:
        np.testing.assert_array_equal(got.values[f], want.values[f])  # NaN where not had
        np.testing.assert_array_equal(got.has[f], want.has[f])
    assert (got.n_fast, got.n_generic) == (want.n_fast, want.n_generic)
    assert got.n_fast == sum(p.seq.shape[0] for p in parts if p.fast)
