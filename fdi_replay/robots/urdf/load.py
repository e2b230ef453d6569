"""Loading a URDF with Pinocchio, its TOML beside it, and the bundled Panda."""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from fdi_replay.errors import ConfigError, ModelError
from fdi_replay.robots.urdf.chain import chain_from_pinocchio
from fdi_replay.robots.urdf.robot import UrdfRobot
from fdi_replay.tomlschema import check_keys, loads, read_text

INSTALL_HINT = "pip install 'fdi-replay[urdf]'"


_TOML_KEYS = {"name", "joints", "passive", "lock", "log_names", "viscous", "coulomb", "gravity"}


def require_pinocchio() -> ModuleType:
    """Import Pinocchio or raise :class:`ModelError` saying what to install."""
    try:
        return importlib.import_module("pinocchio")
    except ImportError as err:
        msg = f"URDF robots need Pinocchio, which is not installed: {INSTALL_HINT}"
        raise ModelError(msg) from err


def panda_urdf() -> Path:
    """Path of the Franka Panda URDF shipped by ``example-robot-data``."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as err:
        raise ModelError(f"the Panda URDF comes with example-robot-data: {INSTALL_HINT}") from err
    for f in files:
        if str(f).endswith("panda_description/urdf/panda.urdf"):
            return Path(str(f.locate()))
    raise ModelError("example-robot-data is installed but has no panda_description/urdf/panda.urdf")


PANDA_ARM: dict[str, Any] = {
    "name": "panda",
    "joints": [f"panda_joint{i}" for i in range(1, 8)],
}


def panda_arm() -> UrdfRobot:
    """The Panda of ``example-robot-data``: its 7 arm joints, fingers locked closed."""
    return load_urdf(panda_urdf(), config=PANDA_ARM)


def load_urdf(
    path: str | Path, *, config: str | Path | Mapping[str, Any] | None = None
) -> UrdfRobot:
    """Build a :class:`UrdfRobot` from ``path`` and an optional TOML.

    ``config`` is a TOML path or the same content as a dict; by default the URDF
    path with suffix ``.toml``, when that exists::

        name = "panda"
        joints = ["panda_joint1", ...]  # modelled joints; the others are locked
        passive = []                    # joints without an actuator
        gravity = [0.0, 0.0, -9.81]     # m/s², base frame
        [lock]                          # positions of locked joints (default 0)
        panda_finger_joint1 = 0.0
        [log_names]                     # URDF joint name -> joint name in the log
        panda_joint1 = "joint1"
        [viscous]                       # F_v [N·m·s/rad]; default: URDF <dynamics damping>
        [coulomb]                       # F_c [N·m]; default: URDF <dynamics friction>
    """
    path = Path(path)
    pin = require_pinocchio()
    if not path.is_file():
        raise ModelError(f"{path}: no such URDF file")
    cfg: dict[str, Any] = {}
    if isinstance(config, Mapping):
        cfg_path = Path(f"<config for {path.name}>")
        cfg = dict(config)
        check_keys("robot config", cfg, _TOML_KEYS)
    else:
        cfg_path = Path(config) if config is not None else path.with_suffix(".toml")
        if config is not None or cfg_path.is_file():
            cfg = _read_toml(cfg_path)
    try:
        with _stderr_captured() as said:
            full = pin.buildModelFromUrdf(str(path))
    except Exception as err:  # Pinocchio raises plain RuntimeError/ValueError
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ModelError(f"{path}: Pinocchio cannot read this URDF: {first}") from err
    complaint = next((ln.strip() for ln in said if "Error:" in ln), "")
    if complaint:  # urdfdom drops what it cannot parse (a NaN mass, say) and carries on
        text = "".join(c if c.isprintable() else " " for c in complaint)[:160]
        raise ModelError(f"{path}: the URDF parser rejected part of it ({text})")
    names = [str(full.names[j]) for j in range(1, full.njoints)]
    where = str(cfg_path)
    wanted = _str_list(where, cfg, "joints", names)
    from fdi_replay import budgets

    try:  # the regressors grow with the cube of the joints: refuse a huge chain up front
        budgets.check("robot-joints", len(wanted), 0, f"{path}: the robot model")
    except budgets.BudgetError as err:
        raise ModelError(str(err)) from None
    _check_inertias(pin, full, path)
    unknown = [j for j in wanted if j not in names]
    if unknown:
        raise ConfigError(f"{where}: joints {unknown} are not in {path.name}; it has {names}")
    lock = _float_map(where, cfg, "lock", names)
    if set(wanted) != set(names):
        q_ref = np.array(pin.neutral(full), dtype=np.float64)
        for locked, val in lock.items():
            jid = full.getJointId(locked)
            if full.nqs[jid] != 1:
                msg = f"{where}: lock.{locked}: only 1-DoF joints can be locked at a value"
                raise ConfigError(msg)
            q_ref[full.idx_qs[jid]] = val
        ids = [full.getJointId(j) for j in names if j not in wanted]
        model = pin.buildReducedModel(full, ids, q_ref)
    else:
        model = full
    if "gravity" in cfg:
        g = cfg["gravity"]
        if not (isinstance(g, list) and len(g) == 3 and all(isinstance(x, int | float) for x in g)):
            raise ConfigError(f"{where}: gravity must be three numbers [m/s²]")
        model.gravity.linear = np.array(g, dtype=np.float64)
    chain = chain_from_pinocchio(model)
    jn = chain.names
    if not jn:
        raise ModelError(f"{path}: the URDF has no movable joints")
    passive = _str_list(where, cfg, "passive", [])
    bad = [j for j in passive if j not in jn]
    if bad:
        raise ConfigError(f"{where}: passive joints {bad} are not modelled joints {list(jn)}")
    log_map = cfg.get("log_names", {})
    if not isinstance(log_map, Mapping) or not all(isinstance(v, str) for v in log_map.values()):
        raise ConfigError(f"{where}: [log_names] maps URDF joint names to log joint names")
    bad = [j for j in log_map if j not in jn]
    if bad:
        raise ConfigError(f"{where}: [log_names] has unknown joints {bad}; joints are {list(jn)}")
    log_names = tuple(str(log_map.get(j, j)) for j in jn)
    if len(set(log_names)) != len(log_names):
        raise ConfigError(f"{where}: [log_names] maps two joints to the same log name")
    fv = np.array([float(v) for v in model.damping], dtype=np.float64)
    fc = np.array([float(v) for v in model.friction], dtype=np.float64)
    for key, arr in (("viscous", fv), ("coulomb", fc)):
        for j, val in _float_map(where, cfg, key, list(jn)).items():
            arr[jn.index(j)] = val
    name = cfg.get("name", path.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{where}: name must be a string")
    robot = UrdfRobot(
        chain=chain,
        label=name,
        log_names=log_names,
        actuation=tuple(j not in passive for j in jn),
        fv=fv,
        fc=fc,
        source=str(path),
        pin_model=model,
    )
    _check_mass_matrix(robot, path)
    return robot


@contextlib.contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Collect what C++ code writes to file descriptor 2 (urdfdom prints its errors there)."""
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        sys.stderr.flush()
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read(1 << 16).decode("utf-8", errors="replace").splitlines())


def _check_inertias(pin: ModuleType, model: Any, path: Path) -> None:
    """Every link's mass must be finite and >= 0, its inertia finite and not negative."""
    for j in range(1, model.njoints):
        body = model.inertias[j]
        mass = float(body.mass)
        inertia = np.asarray(body.inertia, dtype=np.float64)
        lever = np.asarray(body.lever, dtype=np.float64)
        joint = str(model.names[j])
        if not (math.isfinite(mass) and mass >= 0):
            raise ModelError(f"{path}: the link moved by joint {joint!r} has mass {mass:g} kg")
        if not (np.isfinite(inertia).all() and np.isfinite(lever).all()):
            raise ModelError(
                f"{path}: the link moved by joint {joint!r} has a non-finite inertia or origin"
            )
        if float(np.linalg.eigvalsh(0.5 * (inertia + inertia.T)).min()) < -1e-9 * max(
            1.0, float(np.abs(inertia).max())
        ):
            raise ModelError(
                f"{path}: the link moved by joint {joint!r} has an inertia tensor that is "
                "not positive semi-definite"
            )


def _check_mass_matrix(robot: UrdfRobot, path: Path) -> None:
    """M(q) must be finite and positive definite (as for a TOML robot), at random q."""
    rng = np.random.default_rng(0)
    n = len(robot.joint_names)
    q = np.vstack([np.zeros(n), rng.uniform(-np.pi, np.pi, (7, n))])
    M = robot.mass_matrix(q)
    if not np.isfinite(M).all():
        raise ModelError(f"{path}: the mass matrix M(q) is not finite; check the link masses")
    low = float(np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2))).min())
    if low <= 0:
        raise ModelError(
            f"{path}: the mass matrix M(q) is not positive definite (smallest eigenvalue "
            f"{low:.3g}); check the link masses and inertias"
        )


def _read_toml(path: Path) -> dict[str, Any]:
    """The TOML beside a URDF, read and checked as every other robot file is."""
    data = loads(read_text(path, "robot config"), str(path))
    check_keys(str(path), data, _TOML_KEYS)
    return data


def _str_list(where: str, cfg: Mapping[str, Any], key: str, default: list[str]) -> list[str]:
    v = cfg.get(key, default)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ConfigError(f"{where}: {key} must be a list of joint names")
    return list(v)


def _float_map(where: str, cfg: Mapping[str, Any], key: str, joints: list[str]) -> dict[str, float]:
    v = cfg.get(key, {})
    if not isinstance(v, Mapping):
        raise ConfigError(f"{where}: [{key}] must be a table of joint = number")
    out: dict[str, float] = {}
    for j, x in v.items():
        if j not in joints:
            raise ConfigError(f"{where}: {key}.{j}: unknown joint; joints are {joints}")
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ConfigError(f"{where}: {key}.{j} must be a finite number")
        out[j] = float(x)
    return out
