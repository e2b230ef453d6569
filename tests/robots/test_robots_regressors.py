"""The regressors reproduce p = M(q)q̇ and α of (3) exactly (paper Sec. IV, VI)."""

from __future__ import annotations

import numpy as np
import pytest

from fdi_replay.robots import PlanarTwoR, RobotModel, load_robot, nonzero_columns, pendubot


def _random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-8.0, 8.0, (n, 2))


GEARED = PlanarTwoR.from_physical(
    m1=0.6, m2=0.6, l1=0.3, d1=0.3, d2=0.2, I1=0.054, I2=0.025, inertia_about="joint",
    fv=(0.001, 0.001), fc=(0.09, 0.08), rotor_inertia=(6.3e-5, 6.3e-5), gear_ratio=(6.0, 6.0),
)  # fmt: skip
#: rotor turning against its joint (negative gear ratio): a6 < 0
DFKI = load_robot("dfki_pendubot")
MODELS = [pendubot(), GEARED, DFKI]
IDS = ["pendubot", "geared", "dfki"]


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_regressors_reproduce_momentum_and_alpha(model: PlanarTwoR) -> None:
    q, qd = _random_states(500, 3)
    p = np.einsum("nij,j->ni", model.Y_p(q, qd), model.theta_p())
    a = np.einsum("nij,j->ni", model.Y_alpha(q, qd), model.theta_alpha())
    np.testing.assert_allclose(p, model.momentum(q, qd), rtol=0, atol=1e-15)
    np.testing.assert_allclose(a, model.alpha(q, qd), rtol=0, atol=1e-14)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_alpha_matches_its_definition_from_the_inertia_matrix(model: PlanarTwoR) -> None:
    """α_i = −½ q̇ᵀ ∂M/∂q_i q̇ + g_i + F_vi q̇_i + F_ci sign q̇_i, ∂M/∂q_i numerically."""
    q, qd = _random_states(200, 5)
    eps = 1e-6
    expected = model.gravity(q) + model.viscous * qd + model.coulomb * np.sign(qd)
    for i in range(2):
        dq = np.zeros(2)
        dq[i] = eps
        dM = (model.mass_matrix(q + dq) - model.mass_matrix(q - dq)) / (2 * eps)
        expected[:, i] -= 0.5 * np.einsum("ni,nij,nj->n", qd, dM, qd)
    np.testing.assert_allclose(model.alpha(q, qd), expected, atol=1e-9)


def test_momentum_derivative_is_consistent_with_coriolis() -> None:
    """ṗ = M q̈ + Ṁ q̇ and (1)−(2) give Ṁq̇ − c = −½ q̇ᵀ∂M/∂q q̇ (α = c − Ṁq̇ + g + friction)."""
    model = GEARED
    q, qd = _random_states(100, 9)
    eps = 1e-6
    Mdot_qd = (model.momentum(q + eps * qd, qd) - model.momentum(q - eps * qd, qd)) / (2 * eps)
    lhs = Mdot_qd - model.coriolis(q, qd)
    rhs = model.alpha(q, qd) - model.gravity(q) - model.viscous * qd - model.coulomb * np.sign(qd)
    np.testing.assert_allclose(lhs, -rhs, atol=1e-8)


def test_pendubot_coefficients_match_the_paper() -> None:
    m = pendubot()
    assert m.a1 == pytest.approx(5.89e-3, rel=2e-3)
    assert m.a2 == pytest.approx(9.15e-4, rel=2e-3)
    assert m.a3 == pytest.approx(7.10e-4, rel=2e-3)
    assert m.a4 == pytest.approx(0.302, rel=2e-3)
    assert m.a5 == pytest.approx(0.0602, rel=2e-3)
    assert m.actuated == (True, False)
    assert isinstance(m, RobotModel)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_row_columns_are_the_nonzero_columns(model: PlanarTwoR) -> None:
    for i in range(2):
        assert model.row_columns(i) == nonzero_columns(model, i)
