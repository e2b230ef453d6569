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
import math
from datetime import UTC, datetime
from pathlib import Path

from fdi_replay import __version__
from fdi_replay.atomic import atomic_write_text
from fdi_replay.errors import ConfigError, ModelError
from fdi_replay.identify.core import Identification
from fdi_replay.robots.base import RobotModel
from fdi_replay.robots.planar2r import PlanarTwoR

__all__ = ["identified_model", "robot_toml", "toml_string", "write_robot_file"]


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


def toml_string(s: str) -> str:
    """A TOML basic string with everything escaped (log paths are untrusted)."""
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif o < 0x20 or o == 0x7F or 0xD800 <= o <= 0xDFFF:
            out.append(f"\\u{o:04X}" if o < 0x10000 else "\\uFFFD")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _key(k: str) -> str:
    if k and all(c.isalnum() or c in "-_" for c in k):
        return k
    return toml_string(k)


def _val(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if v is None:
        return toml_string("")
    return toml_string(str(v))


def robot_toml(model: PlanarTwoR, result: Identification) -> str:
    """The robot file text: the model's coefficients plus ``[identification]``."""
    lines = [
        f"# Robot model identified by fdi-replay {__version__} (`fdi-replay identify`).",
        "# Use it with: fdi-replay LOG --robot THIS_FILE",
        "",
        "[robot]",
        'kind = "planar2r"',
        f"name = {toml_string(model.name)}",
        f"joints = {_val(list(model.joint_names))}",
        f"actuated = {_val(list(model.actuated))}",
        "",
        "[coefficients]",
    ]
    coeffs = model.coefficients()
    lines += [f"{k} = {_val(float(coeffs[k]))}" for k in ("a1", "a2", "a3", "a4", "a5", "a6")]
    lines += [
        "",
        "[friction]",
        f"viscous = {_val([float(coeffs['Fv1']), float(coeffs['Fv2'])])}",
        f"coulomb = {_val([float(coeffs['Fc1']), float(coeffs['Fc2'])])}",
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
        f"identified = {_val(kept)}",
        f"not_identified = {_val(fixed)}",
        f"n_windows = {result.n_windows}",
        "# the adaptive schemes may start at these values: fdi-replay LOG --theta0-scale 1",
        "suggested_theta0_scale = 1.0",
        f"condition_number = {_val(float(result.condition))}",
        "",
        "[meta.prior]",
    ]  # fmt: skip
    lines += [
        f"{_key(n)} = {_val(float(v))}" for n, v in zip(result.names, result.prior, strict=True)
    ]
    lines += ["", "[meta.standard_error]"]
    lines += [
        f"{_key(n)} = {_val(float(v))}"
        for n, v, ok in zip(result.names, result.se, result.identified, strict=True)
        if ok
    ]
    lines += ["", "[meta.status]"]
    lines += [f"{_key(n)} = {toml_string(result.status[n])}" for n in result.names]
    lines += ["", "[meta.fit]"]
    lines += ["# torque-equivalent RMS error of the window-mean torques [N·m]"]
    for j, name in enumerate(result.joint_names):
        lines.append(f"rms_Nm.{_key(name)} = {_val(float(result.rms[j]))}")
    for j, name in enumerate(result.joint_names):
        lines.append(f"rms_prior_Nm.{_key(name)} = {_val(float(result.rms_prior[j]))}")
    lines += [
        "",
        "[meta.settings]",
        f"window_s = {_val(float(s.window_s))}",
        f"smooth_s = {_val(float(s.smooth_s))}",
        f"velocity = {toml_string(s.velocity)}",
        f"max_rel_se = {_val(float(s.max_rel_se))}",
        f"bounds = {_val(bool(s.bounds))}",
    ]
    if s.t_start_s is not None:
        lines.append(f"t_start_s = {_val(float(s.t_start_s))}")
    if s.t_stop_s is not None:
        lines.append(f"t_stop_s = {_val(float(s.t_stop_s))}")
    lines += ["", "[meta.provenance]"]
    for k, v in prov.items():
        lines.append(f"{_key(k)} = {_val(v)}")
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
