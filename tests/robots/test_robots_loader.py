"""Robot files: built-ins, physical vs. coefficient form, rotors, and error messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdi_replay.errors import ConfigError
from fdi_replay.robots import PlanarTwoR, builtin_robots, load_robot, parse_robot, pendubot

DFKI_YML = (
    Path(__file__).resolve().parents[3] / "shared/realdata/dfki_pendubot/model_parameters.yml"
)

PHYSICAL = """
[robot]
name = "arm"
joints = ["shoulder", "elbow"]
actuated = [true, true]

[physical]
m1 = 0.6
m2 = 0.5
l1 = 0.3
d1 = 0.15
d2 = 0.2
I1 = 0.02
I2 = 0.03
inertia_about = "joint"
rotor_inertia = [1e-4, 2e-4]
gear_ratio = [10, 5]

[friction]
viscous = [0.01, 0.02]
coulomb = [0.05, 0.03]
"""


def test_builtin_pendubot_is_the_papers_model() -> None:
    assert "pendubot" in builtin_robots()
    assert load_robot("pendubot") == pendubot()


def test_physical_file_equals_its_coefficients_file(tmp_path: Path) -> None:
    phys = parse_robot(PHYSICAL, source="arm.toml")
    assert phys.joint_names == ("shoulder", "elbow") and phys.actuated == (True, True)
    assert phys.name == "arm" and phys.a6 != 0.0
    c = phys.coefficients()
    text = (
        "[robot]\njoints = ['shoulder', 'elbow']\nactuated = [true, true]\n[coefficients]\n"
        + "".join(f"{k} = {c[k]!r}\n" for k in ("a1", "a2", "a3", "a4", "a5", "a6"))
        + "[friction]\nviscous = [0.01, 0.02]\ncoulomb = [0.05, 0.03]\n"
    )
    path = tmp_path / "arm_coeffs.toml"
    path.write_text(text)
    coef = load_robot(path)
    assert coef.name == "arm_coeffs"  # default name: the file stem
    q = np.random.default_rng(1).uniform(-3, 3, (50, 2))
    np.testing.assert_allclose(coef.mass_matrix(q), phys.mass_matrix(q), rtol=1e-15)
    np.testing.assert_array_equal(coef.theta_alpha(), phys.theta_alpha())


def _rotor_mass_matrix(q: np.ndarray, v: dict[str, float], ir: tuple[float, float],
                       gr: tuple[float, float]) -> np.ndarray:  # fmt: skip
    """M(q) from kinetic energy: links about the joint, rotor 1 turning at gr1·q̇1 on the
    base, rotor 2 on link 1 turning at q̇1 + gr2·q̇2: T_r2 = ½ Ir2 (q̇1 + gr2 q̇2)²."""
    c2 = np.cos(q[:, 1])
    m2, l1, d2 = v["m2"], v["l1"], v["d2"]
    J1, J2 = v["I1"], v["I2"]  # about the joint axes
    M = np.empty((q.shape[0], 2, 2))
    M[:, 0, 0] = J1 + J2 + m2 * l1**2 + 2 * m2 * l1 * d2 * c2
    M[:, 0, 1] = M[:, 1, 0] = J2 + m2 * l1 * d2 * c2
    M[:, 1, 1] = J2
    rotor1 = np.array([[gr[0] ** 2, 0.0], [0.0, 0.0]]) * ir[0]
    rotor2 = np.array([[1.0, gr[1]], [gr[1], gr[1] ** 2]]) * ir[1]
    return M + rotor1 + rotor2


@pytest.mark.parametrize("gear", [(10.0, 5.0), (6.0, -6.0)])
def test_rotor_inertia_and_gear_ratio_follow_the_kinetic_energy(gear: tuple[float, float]) -> None:
    v = {"m1": 0.6, "m2": 0.5, "l1": 0.3, "d1": 0.15, "d2": 0.2, "I1": 0.02, "I2": 0.03}
    ir = (1e-4, 2e-4)
    model = PlanarTwoR.from_physical(**v, inertia_about="joint", rotor_inertia=ir,
                                     gear_ratio=gear)  # fmt: skip
    q = np.random.default_rng(2).uniform(-3, 3, (100, 2))
    np.testing.assert_allclose(model.mass_matrix(q), _rotor_mass_matrix(q, v, ir, gear),
                               rtol=1e-13)  # fmt: skip


def test_dfki_builtin_matches_that_labs_parameter_file() -> None:
    if not DFKI_YML.is_file():
        pytest.skip("shared/realdata not available")
    raw = dict(line.split(":", 1) for line in DFKI_YML.read_text().splitlines() if ":" in line)
    p = {k.strip(): float(x) for k, x in raw.items()}
    m = load_robot("dfki_pendubot")
    v = {"m2": p["m2"], "l1": p["l1"], "d2": p["r2"], "I1": p["I1"], "I2": p["I2"]}
    q = np.random.default_rng(3).uniform(-3, 3, (50, 2))
    # their model: M12 = I2 + m2 l1 r2 c2 − gr Ir, i.e. rotor 2 turns against joint 2
    expected = _rotor_mass_matrix(q, v, (p["Ir"], p["Ir"]), (p["gr"], -p["gr"]))
    np.testing.assert_allclose(m.mass_matrix(q), expected, rtol=1e-13)
    assert m.a4 == pytest.approx(p["g"] * (p["m1"] * p["r1"] + p["m2"] * p["l1"]))
    assert m.a5 == pytest.approx(p["g"] * p["m2"] * p["r2"])
    assert m.fv == (p["b1"], p["b2"]) and m.fc == (p["cf1"], p["cf2"])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "[robot]\nname = \njoints = []\n",
            r"bad\.toml:2: not valid TOML \(line 2, key 'name'\): Invalid value",
        ),
        (
            "[robot]\njoints = ['a', 'b'\n",
            r"bad\.toml:2: not valid TOML \(line 2, key 'joints'\): Unclosed array",
        ),
        ("[robot]\n[physical]\nm1 = 1\nmass2 = 2\n", r"bad\.toml:4: physical\.mass2: unknown key"),
        ("[robot]\nwheels = 3\n", r"bad\.toml:2: robot\.wheels: unknown key"),
        (
            "[robot]\n[coefficients]\na1 = 1\n",
            r"bad\.toml: \[coefficients\] is missing the key 'a2'",
        ),
        ("[robot]\n", "exactly one of the tables"),
        ("[robot]\njoints = ['a', 'a']\n", r"bad\.toml:2: robot\.joints: must be two different"),
        ("[robot]\nactuated = [1, 0]\n", r"bad\.toml:2: robot\.actuated: must be two booleans"),
        ("[coefficients]\na1 = 1\n", r"missing table \[robot\]"),
        (
            "[robot]\n[physical]\nm1 = 0.2\nm2 = 0.1\nl1 = 0.1\nd1 = 'x'\n",
            r"bad\.toml:6: physical\.d1: must be a finite number",
        ),
        (
            "[robot]\n[friction]\nviscous = [0.1]\n",
            r"bad\.toml:3: friction\.viscous: must be two numbers",
        ),
        (
            "[robot]\n[friction]\ncoulomb = [0.1, -1]\n",
            r"bad\.toml:3: friction\.coulomb: values must be >= 0",
        ),
        (
            "[robot]\n[coefficients]\na1 = 1e-3\na2 = 1e-2\na3 = 1e-3\na4 = 0.3\na5 = 0.1\n",
            "not positive definite",
        ),
        (
            "[robot]\n[physical]\nm1 = 0.2\nm2 = 0.1\nl1 = 0.1\nd1 = 0.1\nd2 = 0.1\n"
            "I1 = 1e-4\nI2 = 1e-2\ninertia_about = 'joint'\n",
            r"bad\.toml:8: physical\.I1: inertia about the joint is below m1·d1²",
        ),
        ("[robot]\nkind = 'scara'\n", r"robot\.kind: unknown kind"),
    ],
)
def test_malformed_robot_files_name_file_line_and_key(
    tmp_path: Path, text: str, match: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_robot(path)


def test_unknown_robot_name_lists_the_builtins() -> None:
    with pytest.raises(ConfigError, match=r"unknown robot 'pendubod'.*pendubot"):
        load_robot("pendubod")
