"""The identified robot as a model and as a robot TOML file the other commands load.

The file is in the robots loader's coefficient form (:mod:`fdi_replay.robots.loader`):
``[robot]`` (name, kind, joints, actuation), ``[coefficients]`` (a1…a6) and
``[friction]`` (viscous, coulomb). Everything the identification adds — prior,
standard errors, status, fit quality, settings and provenance — lives in the
free-form ``[meta]`` table and its sub-tables, which the loader does not interpret.
The text is checked by parsing it back with the loader before it is written.
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from pathlib import Path

from fdi_replay import __version__
from fdi_replay.atomic import atomic_write_text
from fdi_replay.errors import ConfigError, ModelError
from fdi_replay.identify.core import Identification
from fdi_replay.robots.base import RobotModel
from fdi_replay.robots.planar2r import PlanarTwoR
from fdi_replay.tomlw import toml_key, toml_string, toml_value

__all__ = ["identified_model", "robot_toml", "write_robot_file"]


def identified_model(prior: RobotModel, result: Identification, *, label: str = "") -> PlanarTwoR:
    """The prior model with the identified coefficients put in (others keep the prior)."""
    if not isinstance(prior, PlanarTwoR):
        msg = f"identify: writing a model needs a planar 2R robot, not {type(prior).__name__}"
        raise ModelError(msg)
    v = dict(prior.coefficients())
    for name, value in zip(result.names, result.theta, strict=True):
        v[name] = float(value)
    return dataclasses.replace(
        prior,
        a1=v["a1"], a2=v["a2"], a3=v["a3"], a4=v["a4"], a5=v["a5"], a6=v["a6"],
        fv=(v["Fv1"], v["Fv2"]), fc=(v["Fc1"], v["Fc2"]),
        label=label or f"{prior.name}-identified",
    )  # fmt: skip


def robot_toml(model: PlanarTwoR, result: Identification) -> str:
    """The robot file text: the model's coefficients plus ``[identification]``."""
    lines = [
        f"# Robot model identified by fdi-replay {__version__} (`fdi-replay identify`).",
        "# Use it with: fdi-replay LOG --robot THIS_FILE",
        "",
        "[robot]",
        'kind = "planar2r"',
        f"name = {toml_string(model.name)}",
        f"joints = {toml_value(list(model.joint_names))}",
        f"actuated = {toml_value(list(model.actuated))}",
        "",
        "[coefficients]",
    ]
    coeffs = model.coefficients()
    lines += [f"{k} = {toml_value(float(coeffs[k]))}" for k in ("a1", "a2", "a3", "a4", "a5", "a6")]
    lines += [
        "",
        "[friction]",
        f"viscous = {toml_value([float(coeffs['Fv1']), float(coeffs['Fv2'])])}",
        f"coulomb = {toml_value([float(coeffs['Fc1']), float(coeffs['Fc2'])])}",
    ]
    s = result.settings
    prov = dict(result.provenance)
    pairs = list(zip(result.names, result.identified, strict=True))
    kept = [n for n, ok in pairs if ok]
    fixed = [n for n, ok in pairs if not ok]
    lines += [
        "",
        "[meta]",
        f"written_by = {toml_string(f'fdi-replay {__version__} identify')}",
        f"method = {toml_string('window least squares on the momentum form (2)-(3), (6)')}",
        f"created = {toml_string(datetime.now(UTC).strftime('%Y-%m-%dT%H:%M:%SZ'))}",
        f"identified = {toml_value(kept)}",
        f"not_identified = {toml_value(fixed)}",
        f"n_windows = {result.n_windows}",
        "# the adaptive schemes may start at these values: fdi-replay LOG --theta0-scale 1",
        "suggested_theta0_scale = 1.0",
        f"condition_number = {toml_value(float(result.condition))}",
        "",
        "[meta.prior]",
    ]  # fmt: skip
    lines += [
        f"{toml_key(n)} = {toml_value(float(v))}"
        for n, v in zip(result.names, result.prior, strict=True)
    ]
    lines += ["", "[meta.standard_error]"]
    lines += [
        f"{toml_key(n)} = {toml_value(float(v))}"
        for n, v, ok in zip(result.names, result.se, result.identified, strict=True)
        if ok
    ]
    lines += ["", "[meta.status]"]
    lines += [f"{toml_key(n)} = {toml_string(result.status[n])}" for n in result.names]
    lines += ["", "[meta.fit]"]
    lines += ["# torque-equivalent RMS error of the window-mean torques [N·m]"]
    for j, name in enumerate(result.joint_names):
        lines.append(f"rms_Nm.{toml_key(name)} = {toml_value(float(result.rms[j]))}")
    for j, name in enumerate(result.joint_names):
        lines.append(f"rms_prior_Nm.{toml_key(name)} = {toml_value(float(result.rms_prior[j]))}")
    lines += [
        "",
        "[meta.settings]",
        f"window_s = {toml_value(float(s.window_s))}",
        f"smooth_s = {toml_value(float(s.smooth_s))}",
        f"velocity = {toml_string(s.velocity)}",
        f"max_rel_se = {toml_value(float(s.max_rel_se))}",
        f"bounds = {toml_value(bool(s.bounds))}",
    ]
    if s.t_start_s is not None:
        lines.append(f"t_start_s = {toml_value(float(s.t_start_s))}")
    if s.t_stop_s is not None:
        lines.append(f"t_stop_s = {toml_value(float(s.t_stop_s))}")
    lines += ["", "[meta.provenance]"]
    for k, v in prov.items():
        lines.append(f"{toml_key(k)} = {toml_value(v)}")
    return "\n".join(lines) + "\n"


def write_robot_file(path: str | Path, model: PlanarTwoR, result: Identification) -> str:
    """Write the robot file atomically after checking that the loader reads it back."""
    from fdi_replay.robots.loader import parse_robot

    text = robot_toml(model, result)
    try:
        parse_robot(text, source=str(path))
    except ConfigError as err:
        msg = (
            f"identify: the identified model is not a valid robot ({err});"
            " check the fit in the report, or keep --bounds on"
        )
        raise ModelError(msg) from err
    atomic_write_text(path, text)
    return text
