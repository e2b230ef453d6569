"""The ground-truth record written beside each simulated log (``<stem>.truth.json``).

It loads with :func:`fdi_replay.results.load_truth`. Layout::

    {"format_version": 1, "log": name, "scenario": {"name": ..., ...TOML data...},
     "robot": {"name": "pendubot", "coefficients": {...}, "coulomb_vs": v_s},
     "sensors": {...}, "rate_hz": 1000, "t0_ns": ..., "n_samples": N,
     "faults": [{"joint", "kind", "start_s", "end_s", "params"}, ...]}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi_replay import naming
from fdi_replay.atomic import atomic_write_text

if TYPE_CHECKING:
    from fdi_replay.sim.simulate import SimResult

__all__ = ["TRUTH_FORMAT_VERSION", "truth_json", "truth_path", "truth_record", "write_truth"]

TRUTH_FORMAT_VERSION = 1


def truth_record(result: SimResult, log_name: str) -> dict[str, Any]:
    """JSON-ready ground truth of a run."""
    sc = result.scenario
    scenario = {"name": sc.name, **{k: v for k, v in sc.data.items() if k != "name"}}
    return {
        "format_version": TRUTH_FORMAT_VERSION,
        "log": log_name,
        "scenario": scenario,
        "robot": {
            "name": sc.robot,
            "coefficients": result.model.coefficients(),
            "joints": list(result.model.joint_names),
            "actuated": list(result.model.actuated),
            "coulomb_vs": sc.coulomb_vs,
        },
        "sensors": sc.sensors.to_dict(),
        "rate_hz": sc.rate_hz,
        "integrator_hz": sc.integrator_hz,
        "seed": sc.seed,
        "t0_ns": int(result.t_ns[0]),
        "n_samples": int(result.t_ns.shape[0]),
        "topics": {"positions": "/joint_states", "commands": "/joint_commands"},
        "faults": [f.to_dict() for f in result.faults],
    }


def truth_json(result: SimResult, log_name: str) -> str:
    """The truth record as stable, sorted-key JSON text."""
    return json.dumps(truth_record(result, log_name), indent=2, sort_keys=True) + "\n"


def truth_path(log_path: str | Path) -> Path:
    """``<stem>.truth.json`` beside a log file, or ``X.truth.json`` beside a folder ``X/``."""
    return naming.truth_path(log_path)


def write_truth(result: SimResult, log_path: str | Path) -> Path:
    """Write the truth file beside ``log_path`` atomically; returns its path."""
    out = truth_path(log_path)
    atomic_write_text(out, truth_json(result, Path(log_path).name))
    return out
