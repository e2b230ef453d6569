"""The identified profile as a robot file (TOML) that `--robot` loads back."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the profile module imports this one
    from fdi_replay.identify.profile import Profile


def profile_toml(p: Profile, *, name: str, provenance: dict[str, str] | None = None) -> str:
    """The robot file of an identified profile (loaded by ``--robot FILE``)."""
    from fdi_replay import __version__
    from fdi_replay.identify.profile import NAMES  # (that module imports this one)
    from fdi_replay.tomlw import toml_key, toml_string, toml_value

    m = p.model
    c = m.coefficients()
    lines = [
        f"# Robot profile identified by fdi-replay {__version__} from healthy logs",
        "# (`fdi-replay identify`). Use it with: fdi-replay LOG --robot THIS_FILE",
        "",
        "[robot]",
        'kind = "planar2r"',
        f"name = {toml_string(name)}",
        f"joints = {toml_value(list(m.joint_names))}",
        f"actuated = {toml_value(list(m.actuated))}",
        "",
        "[coefficients]",
        *(f"{k} = {toml_value(float(c[k]))}" for k in ("a1", "a2", "a3", "a4", "a5", "a6")),
        "",
        "[friction]",
        f"viscous = {toml_value([float(c['Fv1']), float(c['Fv2'])])}",
        f"coulomb = {toml_value([float(c['Fc1']), float(c['Fc2'])])}",
        f"coulomb_velocity = {toml_value(float(m.coulomb_velocity))}",
        "",
        "# the torque each joint receives: gain·lag(command(t − delay)) − offset",
        "[actuator]",
        f"delay_s = {toml_value([float(x) for x in p.actuator.delay_s])}",
        f"lag_s = {toml_value([float(x) for x in p.actuator.lag_s])}",
        f"offset_Nm = {toml_value([float(x) for x in p.actuator.offset])}",
        f"gain = {toml_value([p.actuator.gain_of(i) for i in range(2)])}",
        "",
        "# what the threshold model was fitted with; the analysis uses it by default",
        "[analysis]",
        f"K = {toml_value(float(p.settings.K or 0.0))}",
        f"velocity = {toml_string(p.settings.velocity)}",
        f"window_s = {toml_value(float(p.settings.window_s))}",
    ]
    for joint, coeffs in p.threshold_model.items():
        lines += ["", f"[threshold_model.{toml_key(joint)}]"]
        lines += [f"{k} = {toml_value(float(v))}" for k, v in coeffs.items()]
    lines += [
        "",
        "[meta]",
        f"written_by = {toml_string(f'fdi-replay {__version__} identify')}",
        f"method = {toml_string('least squares on the filtered residual (4)-(5)')}",
        "suggested_theta0_scale = 1.0",
        f"margin = {toml_value(float(p.settings.margin))}",
        f"warnings = {toml_value(list(p.warnings))}",
        "",
        "[meta.standard_error]",
        *(f"{toml_key(n)} = {toml_value(float(v))}" for n, v in zip(NAMES, p.se, strict=True)),
        "",
        "[meta.prior]",
        *(f"{toml_key(n)} = {toml_value(float(v))}" for n, v in zip(NAMES, p.prior, strict=True)),
        "",
        "[meta.fit]",
        "# share of each joint's filtered torque the model explains (uncentred R²)",
        *(f"r2.{toml_key(j)} = {toml_value(float(v))}" for j, v in p.r2.items()),
        *(f"rms_Nm.{toml_key(j)} = {toml_value(float(v))}" for j, v in p.rms.items()),
    ]
    for k, v in (provenance or {}).items():
        if k == "logs":
            continue
        lines.append(f"provenance.{toml_key(k)} = {toml_string(str(v))}")
    lines.append(f"logs = {toml_value([str(r['log']) for r in p.per_log])}")
    return "\n".join(lines) + "\n"
