"""The typed result model (fdi_replay.results) and the errors library users catch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdi_replay.config import load_config
from fdi_replay.errors import (
    ConfigError,
    FdiReplayError,
    LogReadError,
    SignalError,
    TopicError,
    UsageError,
)
from fdi_replay.results import DetectionView, Event, JointMismatch, ResidualResult
from fdi_replay.robots.loader import load_robot
from fdi_replay.sim.scenario import load_scenario


def _result(**settings: object) -> ResidualResult:
    t = np.linspace(0.0, 1.0, 11)
    return ResidualResult("nominal", t, np.zeros((11, 2)), ("joint1", "joint2"), settings=settings)


def test_gains_are_typed_per_joint() -> None:
    assert _result(K=20.0).K == (20.0, 20.0)
    assert _result(K=[5.0, 10.0]).K == (5.0, 10.0)
    assert _result(K={"joint2": 7.0}).K == (50.0, 7.0)  # unnamed joints: the default gain
    assert _result().K == (50.0, 50.0)
    assert _result(K=-1.0).K == (50.0, 50.0)  # not a gain
    given = ResidualResult("nominal", np.zeros(1), np.zeros((1, 1)), ("a",), K=(3.0,))
    assert given.K == (3.0,)


def test_detection_view_copies_a_detection_and_names_the_scheme() -> None:
    class Found:  # any object with the typed fields of a detection
        def __init__(self) -> None:
            e = Event("joint1", 0.1, 0.2, 1, 2, 0.5, 0.4, 1, "fault")
            self.events = [e]
            self.r_filtered = np.zeros((4, 2))
            self.threshold_warning = np.full((4, 2), 0.5)
            self.threshold_fault = np.ones((4, 2))
            self.mismatch = [JointMismatch("joint2", 0.3, 0.9, "identify it")]

    view = DetectionView.from_detection(Found(), (4, 2), "nominal")
    assert [e.scheme for e in view.events] == ["nominal"]
    assert view.threshold_fault is not None and view.threshold_fault.shape == (4, 2)
    assert [m.joint for m in view.mismatch] == ["joint2"]


def test_a_view_may_hold_the_warning_level_as_its_fraction_of_the_fault_level() -> None:
    class Found:
        def __init__(self) -> None:
            self.events: list[Event] = []
            self.r_filtered = np.zeros((4, 2))
            self.threshold_fault = np.array([[1.0, 2.0], [3.0, 4.0], [0.1, 0.2], [5.0, 6.0]])
            self.warning_fraction = 0.3
            self.threshold_warning = self.warning_fraction * self.threshold_fault
            self.mismatch: list[JointMismatch] = []

    found = Found()
    held = DetectionView.from_detection(found, (4, 2))
    lean = DetectionView.from_detection(found, (4, 2), warning=False)
    assert lean.threshold_warning is None and lean.warning_fraction == 0.3
    assert held.threshold_warning is not None and held.warning_fraction is None
    for j in range(2):  # the same numbers: 0.3·h_f, made for one joint
        np.testing.assert_array_equal(lean.warning_of(j), found.threshold_warning[:, j])
        np.testing.assert_array_equal(held.warning_of(j), found.threshold_warning[:, j])
    assert DetectionView(events=[]).warning_of(0) is None


@pytest.mark.parametrize(
    ("error", "builtin"),
    [
        (UsageError, ValueError),
        (ConfigError, ValueError),
        (SignalError, ValueError),
        (TopicError, LookupError),
        (LogReadError, OSError),
    ],
)
def test_errors_are_also_the_builtin_a_caller_expects(
    error: type[FdiReplayError], builtin: type[Exception]
) -> None:
    with pytest.raises(builtin):
        raise error("x")
    assert error("x").exit_code == 2
    assert str(error("one line")) == "one line"


def test_a_missing_log_is_an_os_error_for_a_library_user(tmp_path: Path) -> None:
    from fdi_replay.io import load_signals

    with pytest.raises(OSError, match="no such file"):
        load_signals(tmp_path / "absent.mcap")


def test_a_bad_config_is_a_value_error_for_a_library_user(tmp_path: Path) -> None:
    p = tmp_path / "run.toml"
    p.write_text("K = -3\n", encoding="utf-8")
    with pytest.raises(ValueError, match="K"):
        load_config(p)


@pytest.mark.parametrize("kind", ["config", "robot", "scenario"])
def test_every_toml_file_reports_a_syntax_error_alike(tmp_path: Path, kind: str) -> None:
    """One rule for config, robot and scenario files: file:line, the key, the problem."""
    p = tmp_path / "bad.toml"
    p.write_text('name = "x"\nduration_s = [1,\n', encoding="utf-8")
    load = {"config": load_config, "robot": load_robot, "scenario": load_scenario}[kind]
    with pytest.raises(ConfigError) as err:
        load(str(p))
    msg = str(err.value)
    assert msg.startswith(f"{p}:2: not valid TOML (line 2, key 'duration_s'): ")
    assert "\n" not in msg


def test_a_packed_fit_reads_as_the_dict_it_was_made_from() -> None:
    import copy
    import pickle

    from fdi_replay.report.events_json import _event_dict, _line
    from fdi_replay.results import PackedFit

    fit = {"b": 0.05, "c": 1.0 / 3.0, "r2": 0.98, "confirm_s": 61.234}
    keys = tuple(fit)
    column = np.array([7.0, *fit.values(), -1.0])  # other events' values on both sides
    packed = PackedFit(keys, column, 1)
    assert packed == fit and fit == packed and dict(packed) == fit
    assert list(packed) == list(fit) and len(packed) == 4 and "r2" in packed
    assert "rms" not in packed and packed.get("rms") is None
    assert all(type(v) is float for v in packed.values())
    assert list(packed.items()) == list(fit.items())
    with pytest.raises(KeyError):
        packed["rms"]
    assert type(pickle.loads(pickle.dumps(packed))) is dict  # not the whole column
    assert copy.deepcopy(packed) == fit
    assert packed != {**fit, "b": 0.06}
    with pytest.raises(TypeError):
        hash(packed)
    event = Event("joint1", 60.0, 62.0, 60_000_000_000, 62_000_000_000, 0.1, 0.05, 1,
                  "fault", "bias", fit, "nominal")  # fmt: skip
    as_packed = Event("joint1", 60.0, 62.0, 60_000_000_000, 62_000_000_000, 0.1, 0.05, 1,
                      "fault", "bias", packed, "nominal")  # fmt: skip
    assert as_packed == event and as_packed.to_dict() == event.to_dict()
    # the same line of events.json
    assert _line(_event_dict(as_packed, "")) == _line(_event_dict(event, ""))


def test_a_logs_duration_is_the_last_of_its_sample_times() -> None:
    import dataclasses

    from fdi_replay.report.synthetic import synthetic_input
    from fdi_replay.signals import Signals

    rng = np.random.default_rng(11)
    for n in (1, 2, 1000):
        # stamps of today's clock (1.7e18 ns), irregular steps
        t_ns = 1_765_000_000_123_456_789 + np.cumsum(rng.integers(1, 10**7, n)).astype(np.int64)
        s = Signals(t_ns, np.zeros((n, 2)), np.zeros((n, 2)), ("a", "b"))
        assert s.duration_s == float(s.t_s[-1])  # to the bit
    empty = Signals(np.zeros(0, np.int64), np.zeros((0, 1)), np.zeros((0, 1)), ("a",))
    assert empty.duration_s == 0.0
    # the report's times: made once, made again for other signals
    data = synthetic_input()
    assert data.t_s is data.t_s
    np.testing.assert_array_equal(data.t_s, data.signals.t_s)
    later = data.signals.t_ns + np.arange(data.signals.n_samples)  # other times
    other = dataclasses.replace(data.signals, t_ns=later)
    data.signals = other
    np.testing.assert_array_equal(data.t_s, other.t_s)
