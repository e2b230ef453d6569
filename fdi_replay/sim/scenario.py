"""Scenarios as data: TOML files describing a simulated run.

A scenario names the robot, its initial state, the open-loop command terms and
controllers per joint, the faults (joint, kind, window(s), parameters) and the
sensor realism. The bundled ones live in ``fdi_replay/sim/scenarios/*.toml``;
any user TOML file with the same keys works too. Keys (all SI units)::

    name, description, duration_s, rate_hz (log, 1000), integrator_hz (10000),
    seed, t0_ns
    [robot]    name = "pendubot", coulomb_vs (tanh smoothing velocity [rad/s]),
               coefficients = {a1 = ..., Fc1 = ...}  (optional overrides)
    [initial]  q = [q1, q2], qd = [qd1, qd2]
    [sensors]  ideal, encoder_counts, position_noise_std, torque_noise_std,
               ripple_amplitude, ripple_hz
    [[command]] joint, kind = sine | constant | window | steps | chirp, ...
    [[pid]]     joint, kp, ki, kd, reference (rad) or reference_deg, limit
    [[fault]]   joint, kind = bias | partial | total | saturation,
               start_s/end_s or windows = [[s, e], ...], params = {b | c | limit}

A window is active at log samples ``start_s <= t < end_s`` (the torque is held
over each log period, so the fault acts exactly over ``[start_s, end_s)``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from fdi_replay.errors import ConfigError
from fdi_replay.tomlschema import check_keys, loads, number, number_pair, read_text, table, tables

__all__ = [
    "CommandTerm",
    "FaultSpec",
    "PidSpec",
    "Scenario",
    "SensorSpec",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
]

DEFAULT_T0_NS = 1_700_000_000_000_000_000
#: default encoder resolution [counts per revolution]
DEFAULT_ENCODER_COUNTS = 8192
#: default smoothing velocity of Coulomb friction, F_c·tanh(q̇/v_s) [rad/s]
DEFAULT_COULOMB_VS = 1e-3

_COMMAND_KINDS = {
    "sine": ({"amplitude"}, {"omega", "frequency_hz", "phase", "offset", "start_s", "end_s"}),
    "constant": ({"value"}, {"start_s", "end_s"}),
    "window": ({"value", "start_s", "end_s"}, set()),
    "steps": ({"steps"}, set()),
    "chirp": ({"amplitude", "f0_hz", "f1_hz"}, {"start_s", "end_s"}),
}
_FAULT_PARAMS = {"bias": {"b"}, "partial": {"c"}, "total": set(), "saturation": {"limit"}}


@dataclass(frozen=True)
class CommandTerm:
    """One open-loop command term added to a joint's commanded torque [N·m]."""

    joint: str
    kind: str
    params: dict[str, Any]


@dataclass(frozen=True)
class PidSpec:
    """PID on one joint from its *measured* position; backward-difference derivative."""

    joint: str
    kp: float
    ki: float
    kd: float
    reference: float
    limit: float = math.inf


@dataclass(frozen=True)
class FaultSpec:
    """One fault window: ``kind`` on ``joint`` over ``[start_s, end_s)``."""

    joint: str
    kind: str
    start_s: float
    end_s: float
    params: dict[str, float]


@dataclass(frozen=True)
class SensorSpec:
    """Sensor and actuator realism; :meth:`ideal_sensors` turns it all off.

    ``encoder_counts`` per revolution (0: no quantization); ``position_noise_std``
    [rad] added before quantization; ``torque_noise_std`` [N·m] white, held per
    log period, and ``ripple_amplitude`` [N·m] at ``ripple_hz``, both on the
    driven joints only (the PWM drive of the paper's DC motor).
    """

    encoder_counts: int = DEFAULT_ENCODER_COUNTS
    position_noise_std: float = 0.0
    torque_noise_std: float = 0.0
    ripple_amplitude: float = 0.0
    ripple_hz: float = 0.0

    @staticmethod
    def ideal_sensors() -> SensorSpec:
        """Exact positions, no torque disturbance."""
        return SensorSpec(encoder_counts=0)

    @property
    def is_ideal(self) -> bool:
        """True when every effect is off."""
        return self == SensorSpec.ideal_sensors()

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-ready dict."""
        return {
            "encoder_counts": self.encoder_counts,
            "encoder_step_rad": (2 * math.pi / self.encoder_counts) if self.encoder_counts else 0.0,
            "position_noise_std": self.position_noise_std,
            "torque_noise_std": self.torque_noise_std,
            "ripple_amplitude": self.ripple_amplitude,
            "ripple_hz": self.ripple_hz,
        }


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario; ``data`` keeps the TOML content for the truth file."""

    name: str
    description: str
    duration_s: float
    rate_hz: float = 1000.0
    integrator_hz: float = 10000.0
    seed: int = 0
    t0_ns: int = DEFAULT_T0_NS
    robot: str = "pendubot"
    coefficients: dict[str, float] = field(default_factory=dict)
    coulomb_vs: float = DEFAULT_COULOMB_VS
    q0: tuple[float, float] = (0.0, 0.0)
    qd0: tuple[float, float] = (0.0, 0.0)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    commands: tuple[CommandTerm, ...] = ()
    pids: tuple[PidSpec, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    data: dict[str, Any] = field(default_factory=dict, compare=False)

    def with_(self, **changes: Any) -> Scenario:
        """A copy with fields replaced (``data`` is kept in step for known keys)."""
        import dataclasses

        data = copy.deepcopy(self.data)
        for key in ("duration_s", "seed", "rate_hz", "integrator_hz", "t0_ns", "name"):
            if key in changes:
                data[key] = changes[key]
        if "sensors" in changes:
            s: SensorSpec = changes["sensors"]
            data["sensors"] = {k: v for k, v in s.to_dict().items() if k != "encoder_step_rad"}
        return dataclasses.replace(self, data=data, **changes)

    def ideal(self) -> Scenario:
        """The same scenario with ideal sensors (exact physics for tests)."""
        return self.with_(sensors=SensorSpec.ideal_sensors())


# --- loading -------------------------------------------------------------------------


def _bundled() -> dict[str, Path]:
    root = resources.files("fdi_replay.sim") / "scenarios"
    out: dict[str, Path] = {}
    for entry in root.iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[: -len(".toml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def list_scenarios() -> dict[str, str]:
    """Bundled scenario names and their one-line descriptions."""
    return {name: load_scenario(name).description for name in _bundled()}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A bundled scenario by name, or a TOML file by path."""
    bundled = _bundled()
    key = str(name_or_path)
    if key in bundled:
        path = bundled[key]
    else:
        path = Path(key)
        if not path.is_file():
            raise ConfigError(
                f"unknown scenario {key!r}: not a bundled name (see 'fdi-replay simulate "
                "--list') nor a TOML file"
            )
    data = loads(read_text(path), str(path))
    data.setdefault("name", path.stem)
    return parse_scenario(data, source=str(path))


def parse_scenario(data: dict[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as loaded from TOML) into a :class:`Scenario`."""
    data = copy.deepcopy(data)
    where = source
    top = {
        "name", "description", "duration_s", "rate_hz", "integrator_hz", "seed", "t0_ns",
        "robot", "initial", "sensors", "command", "pid", "fault",
    }  # fmt: skip
    check_keys(where, data, top)
    name = str(data.get("name", "scenario"))
    joints = ("joint1", "joint2")

    rate = number(where, data, "rate_hz", 1000.0)
    integ = number(where, data, "integrator_hz", 10000.0)
    duration = number(where, data, "duration_s")
    if rate <= 0 or duration <= 0:
        raise ConfigError(f"{where}: rate_hz and duration_s must be positive")
    n_sub = integ / rate
    if integ < rate or abs(n_sub - round(n_sub)) > 1e-9:
        raise ConfigError(f"{where}: integrator_hz must be a whole multiple of rate_hz")
    if abs(1e9 / rate - round(1e9 / rate)) > 1e-6:
        raise ConfigError(f"{where}: rate_hz must divide 1 s into whole nanoseconds")
    seed = data.get("seed", 0)
    t0 = data.get("t0_ns", DEFAULT_T0_NS)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"{where}: seed must be a non-negative integer")
    if not isinstance(t0, int) or isinstance(t0, bool) or t0 < 0:
        raise ConfigError(f"{where}: t0_ns must be a non-negative integer")

    robot = table(where, data, "robot")
    check_keys(f"{where} [robot]", robot, {"name", "coulomb_vs", "coefficients"})
    robot_name = str(robot.get("name", "pendubot"))
    if robot_name != "pendubot":
        raise ConfigError(f"{where}: robot {robot_name!r} unknown; only 'pendubot' is built in")
    vs = number(f"{where} [robot]", robot, "coulomb_vs", DEFAULT_COULOMB_VS)
    if vs <= 0:
        raise ConfigError(f"{where} [robot]: coulomb_vs must be positive")
    coefs_raw = robot.get("coefficients", {})
    if not isinstance(coefs_raw, dict):
        raise ConfigError(f"{where} [robot]: coefficients must be a table")
    known = {"a1", "a2", "a3", "a4", "a5", "a6", "Fv1", "Fv2", "Fc1", "Fc2"}
    check_keys(f"{where} [robot.coefficients]", coefs_raw, known)
    coefs = {k: number(f"{where} [robot.coefficients]", coefs_raw, k) for k in coefs_raw}

    init = table(where, data, "initial")
    check_keys(f"{where} [initial]", init, {"q", "qd"})
    q0 = _pair(f"{where} [initial]", init, "q")
    qd0 = _pair(f"{where} [initial]", init, "qd")

    sens = table(where, data, "sensors")
    sens_keys = {
        "ideal", "encoder_counts", "position_noise_std", "torque_noise_std",
        "ripple_amplitude", "ripple_hz",
    }  # fmt: skip
    check_keys(f"{where} [sensors]", sens, sens_keys)
    if sens.get("ideal", False) is True:
        sensors = SensorSpec.ideal_sensors()
    else:
        counts = sens.get("encoder_counts", DEFAULT_ENCODER_COUNTS)
        if not isinstance(counts, int) or isinstance(counts, bool) or counts < 0:
            raise ConfigError(f"{where} [sensors]: encoder_counts must be an integer >= 0")
        sw = f"{where} [sensors]"
        sensors = SensorSpec(
            encoder_counts=counts,
            position_noise_std=number(sw, sens, "position_noise_std", 0.0),
            torque_noise_std=number(sw, sens, "torque_noise_std", 0.0),
            ripple_amplitude=number(sw, sens, "ripple_amplitude", 0.0),
            ripple_hz=number(sw, sens, "ripple_hz", 0.0),
        )
        if min(sensors.position_noise_std, sensors.torque_noise_std) < 0:
            raise ConfigError(f"{sw}: noise standard deviations must be >= 0")

    commands: list[CommandTerm] = []
    for i, c in enumerate(tables(where, data, "command")):
        cw = f"{where} [[command]] #{i + 1}"
        joint = _joint(cw, c, joints)
        kind = str(c.get("kind", ""))
        if kind not in _COMMAND_KINDS:
            raise ConfigError(f"{cw}: kind must be one of {', '.join(_COMMAND_KINDS)}")
        req, opt = _COMMAND_KINDS[kind]
        check_keys(cw, c, req | opt | {"joint", "kind"})
        params: dict[str, Any] = {}
        for k in sorted(req | opt):
            if k in c:
                params[k] = _steps(cw, c[k]) if k == "steps" else number(cw, c, k)
            elif k in req:
                raise ConfigError(f"{cw}: missing key {k!r}")
        commands.append(CommandTerm(joint=joint, kind=kind, params=params))

    pids: list[PidSpec] = []
    for i, p in enumerate(tables(where, data, "pid")):
        pw = f"{where} [[pid]] #{i + 1}"
        check_keys(pw, p, {"joint", "kp", "ki", "kd", "reference", "reference_deg", "limit"})
        joint = _joint(pw, p, joints)
        if "reference_deg" in p:
            ref = math.radians(number(pw, p, "reference_deg"))
        else:
            ref = number(pw, p, "reference")
        pids.append(
            PidSpec(
                joint=joint, kp=number(pw, p, "kp", 0.0), ki=number(pw, p, "ki", 0.0),
                kd=number(pw, p, "kd", 0.0), reference=ref,
                limit=number(pw, p, "limit", math.inf),
            )
        )  # fmt: skip
    if len({p.joint for p in pids}) != len(pids):
        raise ConfigError(f"{where}: at most one [[pid]] per joint")

    faults: list[FaultSpec] = []
    for i, f in enumerate(tables(where, data, "fault")):
        fw = f"{where} [[fault]] #{i + 1}"
        check_keys(fw, f, {"joint", "kind", "start_s", "end_s", "windows", "params"})
        joint = _joint(fw, f, joints)
        kind = str(f.get("kind", ""))
        if kind not in _FAULT_PARAMS:
            raise ConfigError(f"{fw}: kind must be one of {', '.join(_FAULT_PARAMS)}")
        raw_params = f.get("params", {})
        if not isinstance(raw_params, dict):
            raise ConfigError(f"{fw}: params must be a table")
        check_keys(f"{fw} params", raw_params, _FAULT_PARAMS[kind])
        fparams = {k: number(f"{fw} params", raw_params, k) for k in sorted(_FAULT_PARAMS[kind])}
        if kind == "partial" and not 0.0 < fparams["c"] < 1.0:
            raise ConfigError(f"{fw}: partial loss needs 0 < c < 1, not {fparams['c']}")
        if kind == "saturation" and fparams["limit"] < 0:
            raise ConfigError(f"{fw}: saturation limit must be >= 0")
        if "windows" in f:
            if "start_s" in f or "end_s" in f:
                raise ConfigError(f"{fw}: give either windows or start_s/end_s, not both")
            wins = _windows(fw, f["windows"])
        else:
            wins = [(number(fw, f, "start_s"), number(fw, f, "end_s"))]
        for s, e in wins:
            if not 0 <= s < e:
                raise ConfigError(f"{fw}: window [{s}, {e}] must satisfy 0 <= start < end")
            faults.append(FaultSpec(joint=joint, kind=kind, start_s=s, end_s=e, params=fparams))

    return Scenario(
        name=name,
        description=str(data.get("description", "")),
        duration_s=duration,
        rate_hz=rate,
        integrator_hz=integ,
        seed=seed,
        t0_ns=t0,
        robot=robot_name,
        coefficients=coefs,
        coulomb_vs=vs,
        q0=q0,
        qd0=qd0,
        sensors=sensors,
        commands=tuple(commands),
        pids=tuple(pids),
        faults=tuple(faults),
        data=data,
    )


def _pair(where: str, d: dict[str, Any], key: str) -> tuple[float, float]:
    return number_pair(where, d, key, (0.0, 0.0))


def _joint(where: str, d: dict[str, Any], joints: tuple[str, ...]) -> str:
    j = d.get("joint")
    if j not in joints:
        raise ConfigError(f"{where}: joint must be one of {', '.join(joints)}, not {j!r}")
    return str(j)


def _steps(where: str, v: Any) -> list[list[float]]:
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{where}: steps must be a list of [time_s, value] pairs")
    out = []
    for item in v:
        if not isinstance(item, list) or len(item) != 2:
            raise ConfigError(f"{where}: steps must be a list of [time_s, value] pairs")
        pair = {"t": item[0], "v": item[1]}
        out.append([number(where, pair, "t"), number(where, pair, "v")])
    return out


def _windows(where: str, v: Any) -> list[tuple[float, float]]:
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{where}: windows must be a list of [start_s, end_s] pairs")
    out = []
    for item in v:
        if not isinstance(item, list) or len(item) != 2:
            raise ConfigError(f"{where}: windows must be a list of [start_s, end_s] pairs")
        pair = {"s": item[0], "e": item[1]}
        out.append((number(where, pair, "s"), number(where, pair, "e")))
    return out
