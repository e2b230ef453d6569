"""Pendubot simulator: scenarios as data, fault models, sensor realism, log writing.

>>> from fdi_replay.sim import simulate, load_scenario
>>> res = simulate(load_scenario("experiment1"), ideal=True)   # doctest: +SKIP
"""

from __future__ import annotations

from fdi_replay.sim.scenario import (
    CommandTerm,
    FaultSpec,
    PidSpec,
    Scenario,
    SensorSpec,
    list_scenarios,
    load_scenario,
    parse_scenario,
)
from fdi_replay.sim.simulate import SimResult, build_model, simulate
from fdi_replay.sim.truth import truth_json, truth_path, truth_record, write_truth

__all__ = [
    "CommandTerm",
    "FaultSpec",
    "PidSpec",
    "Scenario",
    "SensorSpec",
    "SimResult",
    "build_model",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "simulate",
    "truth_json",
    "truth_path",
    "truth_record",
    "write_truth",
]
