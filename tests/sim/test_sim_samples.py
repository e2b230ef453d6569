"""Bundled sample logs: present, small, truthful, and regenerated deterministically."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.results import load_truth
from fdi_replay.sim import simulate
from fdi_replay.sim.samples import MANIFEST, SAMPLES, library_versions, write_sample

SAMPLE_DIR = Path(__file__).resolve().parents[2] / "sample_logs"


def _files(path: Path) -> dict[str, bytes]:
    if path.is_dir():
        return {p.name: p.read_bytes() for p in sorted(path.iterdir())}
    return {path.name: path.read_bytes()}


@pytest.mark.parametrize(("name", "scenario", "fmt"), SAMPLES)
def test_sample_exists_is_small_and_has_truth(name: str, scenario: str, fmt: str) -> None:
    path = SAMPLE_DIR / name
    assert path.exists()
    size = sum(len(b) for b in _files(path).values())
    assert size < 700_000
    stem = name if path.is_dir() else name.rsplit(".", 1)[0]
    truth = load_truth(SAMPLE_DIR / f"{stem}.truth.json")
    assert truth.scenario == scenario and truth.raw["log"] == name
    assert truth.raw["sensors"]["encoder_counts"] == 8192  # realistic sensors
    assert truth.raw["format_version"] == 1 and truth.raw["rate_hz"] == 1000


def test_truth_matches_the_simulated_faults() -> None:
    truth = load_truth(SAMPLE_DIR / "experiment1.truth.json")
    assert [(f.joint, f.kind, f.start_s, f.end_s, f.params) for f in truth.faults] == [
        (f.joint, f.kind, f.start_s, f.end_s, f.params) for f in simulate("experiment1").faults
    ]
    assert truth.raw["robot"]["coefficients"]["a4"] == pytest.approx(0.302, abs=1e-3)


@pytest.mark.parametrize(
    "name", ["experiment2.mcap", "experiment2_ros1.bag", "experiment2_ros2", "experiment2_ros2mcap"]
)
def test_regeneration_is_byte_identical(tmp_path: Path, name: str) -> None:
    manifest = json.loads((SAMPLE_DIR / MANIFEST).read_text("utf-8"))
    log, truth = write_sample(tmp_path, name)
    assert truth.read_bytes() == (SAMPLE_DIR / truth.name).read_bytes()
    if manifest["versions"] != library_versions():
        pytest.skip(f"sample logs were made with {manifest['versions']}; bytes may differ")
    assert _files(log) == _files(SAMPLE_DIR / name)


def test_regenerated_samples_decode_to_the_same_values(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    def values(path: Path) -> tuple[list[int], np.ndarray]:
        with path.open("rb") as fh:
            rows = [
                (m.log_time, list(d.position) + list(d.effort))
                for _, _, m, d in make_reader(
                    fh, decoder_factories=[DecoderFactory()]
                ).iter_decoded_messages()
            ]
        return [t for t, _ in rows], np.array([v for _, v in rows])

    log, _ = write_sample(tmp_path, "small_bias.mcap")
    t_new, v_new = values(log)
    t_old, v_old = values(SAMPLE_DIR / "small_bias.mcap")
    assert t_new == t_old
    np.testing.assert_array_equal(v_new, v_old)
