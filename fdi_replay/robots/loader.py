"""Load a robot model: a built-in name (``pendubot``) or a TOML robot file.

A robot file describes a planar 2R arm in a vertical plane (q = 0 hanging
down), either by physical parameters or by its dynamic coefficients::

    [robot]
    name = "my_arm"                 # optional, default: the file stem
    kind = "planar2r"               # optional, the only kind so far
    joints = ["shoulder", "elbow"]  # names as in the log (default joint1, joint2)
    actuated = [true, false]        # default [true, true]

    [physical]                      # either this table ...
    m1 = 0.193                      # link masses [kg]
    m2 = 0.073
    l1 = 0.1492                     # length of link 1 [m]
    d1 = 0.1032                     # centre of mass of link i from joint i [m]
    d2 = 0.084
    I1 = 0.0015                     # link inertias [kg m²]
    I2 = 1.949e-4
    inertia_about = "com"           # "com" (default) or "joint" (about joint i's axis)
    g = 9.81                        # optional
    rotor_inertia = [0.0, 0.0]      # optional, rotor inertia about its axis [kg m²]
    gear_ratio = [1.0, 1.0]         # optional; negative: rotor turns the other way

    [coefficients]                  # ... or this one
    a1 = 5.89e-3                    # a1..a5 as in the paper, a6 optional (default 0)
    a2 = 9.15e-4                    # (see fdi_replay.robots.planar2r)
    a3 = 7.10e-4
    a4 = 0.302
    a5 = 0.0602

    [friction]                      # optional, default zero
    viscous = [5.753e-4, 0.28e-4]   # F_v [N m s/rad]
    coulomb = [0.0052, 0.0001]      # F_c [N m]
    coulomb_velocity = 0.05         # optional: F_c·tanh(q̇/v_s) with v_s [rad/s]

    [actuator]                      # optional (identify writes it), per joint:
    delay_s = [0.005, 0.0]          # dead time from logged command to joint torque
    lag_s = [0.0, 0.0]              # first-order lag after it
    offset_Nm = [0.01, 0.0]         # static torque offset: applied = k·lag(delay(u)) − o
    gain = [1.0, 1.0]               # k: torque per unit of command

    [threshold_model.shoulder]      # optional, per joint (fdi_replay.detect.thresholds):
    c0 = 0.05                       # h = c0 + c_qd|q̇| + c_qdd|q̈| + c_u|u| + c_du|Δu|

    [analysis]                      # optional: what the threshold model was fitted with
    K = 10.0                        # observer gain, velocity method, detection window
    velocity = "savgol"
    window_s = 0.04

    [meta]                          # optional, free-form (provenance); only
    suggested_theta0_scale = 1.0    # is read: θ̂(0) of the adaptive schemes, as a
                                    # fraction of these values (when no --theta0-scale)

Errors name the file, the line and the key (:class:`~fdi_replay.errors.ConfigError`).
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay.errors import ConfigError
from fdi_replay.robots.base import RobotModel
from fdi_replay.robots.planar2r import G, PlanarTwoR
from fdi_replay.robots.profile import ActuatorModel, RobotProfile
from fdi_replay.tomlschema import TomlDoc, loads, read_text

__all__ = ["builtin_names", "builtin_robots", "load_robot", "parse_robot"]

_TOP = {
    "robot", "physical", "coefficients", "friction", "meta",
    "actuator", "threshold_model", "analysis",
}  # fmt: skip
_ROBOT = {"name", "kind", "joints", "actuated"}
_PHYSICAL = {
    "m1", "m2", "l1", "d1", "d2", "I1", "I2", "inertia_about", "g",
    "rotor_inertia", "gear_ratio",
}  # fmt: skip
_PHYSICAL_REQUIRED = ("m1", "m2", "l1", "d1", "d2", "I1", "I2")
_COEFFS = {"a1", "a2", "a3", "a4", "a5", "a6"}
_FRICTION = {"viscous", "coulomb", "coulomb_velocity"}
_ACTUATOR = {"delay_s", "lag_s", "offset_Nm", "gain"}
_ANALYSIS = {"K", "velocity", "window_s"}
_VELOCITY = ("backward", "central", "savgol", "lowpass")


def builtin_robots() -> dict[str, Path]:
    """Built-in robot files by name (``fdi_replay/robots/data/*.toml``)."""
    root = resources.files("fdi_replay.robots") / "data"
    out = {
        e.name[: -len(".toml")]: Path(str(e)) for e in root.iterdir() if e.name.endswith(".toml")
    }
    return dict(sorted(out.items()))


def builtin_names() -> list[str]:
    """Every name ``--robot`` accepts besides a file: the TOML built-ins and ``panda``."""
    return sorted([*builtin_robots(), "panda"])


def load_robot(spec: str | Path) -> RobotModel:
    """A built-in robot by name (e.g. ``"pendubot"``, ``"panda"``), a TOML robot file,
    or a URDF (``*.urdf``, needs the ``urdf`` extra)."""
    key = str(spec)
    if key.lower().endswith(".urdf") and not Path(key).is_file():
        raise ConfigError(f"--robot {key}: no such file (a URDF file was expected there)")
    if key.lower().endswith(".urdf") or key == "panda":
        from fdi_replay.robots.urdf import load_urdf, panda_arm

        return panda_arm() if key == "panda" else load_urdf(key)
    builtins = builtin_robots()
    if key in builtins:
        path = builtins[key]
    else:
        path = Path(key)
        if not path.is_file():
            names = ", ".join(builtin_names())
            raise ConfigError(
                f"unknown robot {key!r}: not a built-in ({names}) and no such file "
                "(give a robot .toml or .urdf file)"
            )
    text = read_text(path)
    return parse_robot(text, source=str(path), default_name=path.stem)


def parse_robot(text: str, *, source: str = "<robot>", default_name: str = "robot") -> PlanarTwoR:
    """Parse robot-file text (see the module docstring for the keys)."""
    data = loads(text, source)
    ctx = TomlDoc(source, text)
    ctx.check_keys("", data, _TOP)
    robot = ctx.table(data, "robot")
    ctx.check_keys("robot", robot, _ROBOT)
    kind = robot.get("kind", "planar2r")
    if kind != "planar2r":
        raise ctx.error("robot", "kind", f"unknown kind {kind!r}; only 'planar2r' is supported")
    name = robot.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ctx.error("robot", "name", "must be a non-empty string")
    joints = robot.get("joints", ["joint1", "joint2"])
    if (
        not isinstance(joints, list)
        or len(joints) != 2
        or not all(isinstance(j, str) and j for j in joints)
        or joints[0] == joints[1]
    ):
        raise ctx.error("robot", "joints", "must be two different non-empty joint names")
    actuated = robot.get("actuated", [True, True])
    if (
        not isinstance(actuated, list)
        or len(actuated) != 2
        or not all(isinstance(a, bool) for a in actuated)
    ):
        raise ctx.error("robot", "actuated", "must be two booleans, e.g. [true, false]")

    friction = ctx.table(data, "friction", required=False)
    ctx.check_keys("friction", friction, _FRICTION)
    fv = ctx.pair("friction", friction, "viscous", (0.0, 0.0), minimum=0.0)
    fc = ctx.pair("friction", friction, "coulomb", (0.0, 0.0), minimum=0.0)

    has_phys, has_coef = "physical" in data, "coefficients" in data
    if has_phys == has_coef:
        raise ConfigError(f"{source}: give exactly one of the tables [physical] or [coefficients]")
    common: dict[str, Any] = {
        "fv": fv,
        "fc": fc,
        "joints": (joints[0], joints[1]),
        "actuation": (actuated[0], actuated[1]),
        "label": name,
    }
    if has_phys:
        model = _physical(ctx, ctx.table(data, "physical"), common)
    else:
        coef = ctx.table(data, "coefficients")
        ctx.check_keys("coefficients", coef, _COEFFS)
        a1, a2, a3, a4, a5, a6 = (
            ctx.number("coefficients", coef, k, 0.0 if k == "a6" else None)
            for k in ("a1", "a2", "a3", "a4", "a5", "a6")
        )
        model = PlanarTwoR(a1=a1, a2=a2, a3=a3, a4=a4, a5=a5, a6=a6, **common)
    _check_inertia(ctx, model, "physical" if has_phys else "coefficients")
    scale = _theta0_scale(ctx, data.get("meta"))
    if scale is not None:
        model.extras["theta0_scale"] = scale
    vs = ctx.number("friction", friction, "coulomb_velocity", 0.0, minimum=0.0)
    profile = _profile(ctx, data, model.joint_names)
    if vs > 0 or profile is not None:
        model = dataclasses.replace(model, coulomb_velocity=vs, profile=profile)
        if scale is not None:
            model.extras["theta0_scale"] = scale
    return model


def _profile(ctx: TomlDoc, data: dict[str, Any], joints: tuple[str, ...]) -> RobotProfile | None:
    """``[actuator]``, ``[threshold_model.<joint>]`` and ``[analysis]``, if any."""
    if not any(k in data for k in ("actuator", "threshold_model", "analysis")):
        return None
    actuator = None
    if "actuator" in data:
        act = ctx.table(data, "actuator")
        ctx.check_keys("actuator", act, _ACTUATOR)
        delay = ctx.pair("actuator", act, "delay_s", (0.0, 0.0))
        lag = ctx.pair("actuator", act, "lag_s", (0.0, 0.0), minimum=0.0)
        offset = ctx.pair("actuator", act, "offset_Nm", (0.0, 0.0))
        gain = ctx.pair("actuator", act, "gain", (1.0, 1.0), minimum=0.0)
        if not all(0.1 <= g <= 10.0 for g in gain):
            raise ctx.error("actuator", "gain", "must be within [0.1, 10] (torque per command)")
        for k, v in (("delay_s", delay), ("lag_s", lag)):
            if any(abs(x) > 1.0 for x in v):
                raise ctx.error("actuator", k, "must be within ±1 s")
        actuator = ActuatorModel(delay_s=delay, lag_s=lag, offset=offset, gain=gain)
    thresholds: dict[str, dict[str, float]] | None = None
    if "threshold_model" in data:
        # imported here: importing the detect package (numba) is not needed otherwise
        from fdi_replay.detect.settings import PROFILE_TERMS

        tm = ctx.table(data, "threshold_model")
        ctx.check_keys("threshold_model", tm, set(joints))
        thresholds = {}
        for joint, coeffs in tm.items():
            table = f"threshold_model.{joint}"
            if not isinstance(coeffs, dict):
                raise ctx.error("threshold_model", joint, "must be a table of coefficients")
            ctx.check_keys(table, coeffs, set(PROFILE_TERMS))
            thresholds[joint] = {k: ctx.number(table, coeffs, k, minimum=0.0) for k in coeffs}
            if thresholds[joint].get("c0", 0.0) <= 0:
                raise ctx.error(table, "c0", "must be > 0 N·m (the threshold at rest)")
    analysis: dict[str, Any] = {}
    if "analysis" in data:
        an = ctx.table(data, "analysis")
        ctx.check_keys("analysis", an, _ANALYSIS)
        if "K" in an:
            analysis["K"] = ctx.number("analysis", an, "K", minimum=1e-6)
        if "window_s" in an:
            analysis["window_s"] = ctx.number("analysis", an, "window_s", minimum=0.0)
        if "velocity" in an:
            if an["velocity"] not in _VELOCITY:
                raise ctx.error("analysis", "velocity", f"must be one of {', '.join(_VELOCITY)}")
            analysis["velocity"] = str(an["velocity"])
    return RobotProfile(actuator=actuator, threshold_model=thresholds, analysis=analysis)


def _theta0_scale(ctx: TomlDoc, meta: object) -> float | None:
    """``[meta] suggested_theta0_scale``: where the adaptive schemes should start θ̂(0)
    (an identified model says 1.0: start at the identified values)."""
    if not isinstance(meta, dict) or "suggested_theta0_scale" not in meta:
        return None
    v = meta["suggested_theta0_scale"]
    if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < float(v) < 10):
        raise ctx.error("meta", "suggested_theta0_scale", "must be a number in (0, 10)")
    return float(v)


def _physical(ctx: TomlDoc, phys: dict[str, Any], common: dict[str, Any]) -> PlanarTwoR:
    ctx.check_keys("physical", phys, _PHYSICAL)
    m1, m2, l1, d1, d2, I1, I2 = (
        ctx.number("physical", phys, k, minimum=0.0) for k in _PHYSICAL_REQUIRED
    )
    v = {"m1": m1, "m2": m2, "d1": d1, "d2": d2, "I1": I1, "I2": I2}
    about = phys.get("inertia_about", "com")
    if about not in ("com", "joint"):
        raise ctx.error("physical", "inertia_about", f"must be 'com' or 'joint', not {about!r}")
    if about == "joint":
        for i in ("1", "2"):
            if v[f"I{i}"] < v[f"m{i}"] * v[f"d{i}"] ** 2:
                raise ctx.error(
                    "physical", f"I{i}", f"inertia about the joint is below m{i}·d{i}² "
                    "(the part of the centre of mass alone); is it about the centre of mass?"
                )  # fmt: skip
    g = ctx.number("physical", phys, "g", G, minimum=0.0)
    rotor = ctx.pair("physical", phys, "rotor_inertia", (0.0, 0.0), minimum=0.0)
    gear = ctx.pair("physical", phys, "gear_ratio", (1.0, 1.0))
    return PlanarTwoR.from_physical(
        m1=m1, m2=m2, l1=l1, d1=d1, d2=d2, I1=I1, I2=I2, g=g, inertia_about=about,
        rotor_inertia=rotor, gear_ratio=gear, **common,
    )  # fmt: skip


def _check_inertia(ctx: TomlDoc, model: PlanarTwoR, table: str) -> None:
    """M(q) must be positive definite for every q (c2 ∈ [−1, 1])."""
    c2 = np.linspace(-1.0, 1.0, 201)
    m11 = model.a1 + 2 * model.a2 * c2
    m12 = model.a3 + model.a6 + model.a2 * c2
    det = m11 * model.a3 - m12**2
    if not (model.a3 > 0 and (m11 > 0).all() and (det > 0).all()):
        raise ConfigError(
            f"{ctx.source}: [{table}] gives an inertia matrix M(q) that is not positive "
            f"definite (a1={model.a1:.4g}, a2={model.a2:.4g}, a3={model.a3:.4g}, "
            f"a6={model.a6:.4g}); check masses, lengths and inertias"
        )
