"""URDF robots: regressors against Pinocchio's own dynamics (paper (2), (3), (13))."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdi_replay.errors import ConfigError, ModelError

pin = pytest.importorskip("pinocchio")

from fdi_replay.robots.base import DynamicsModel, RobotModel  # noqa: E402
from fdi_replay.robots.urdf import (  # noqa: E402
    load_urdf,
    panda_arm,
    panda_urdf,
    standard_regressors,
)


@pytest.fixture(scope="module")
def panda9():  # type: ignore[no-untyped-def]
    """The whole Panda URDF: 7 arm joints and 2 prismatic fingers (a tree)."""
    return load_urdf(panda_urdf())


@pytest.fixture(scope="module")
def arm():  # type: ignore[no-untyped-def]
    return panda_arm()


def _states(n: int, N: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, (N, n)),
        rng.uniform(-3.0, 3.0, (N, n)),
        rng.uniform(-3.0, 3.0, (N, n)),
    )


def _pin_dense(model, q):  # type: ignore[no-untyped-def]
    d = model.createData()
    M = pin.crba(model, d, q)
    return np.triu(M) + np.triu(M, 1).T, d


def test_is_a_dynamics_model(arm) -> None:  # type: ignore[no-untyped-def]
    assert isinstance(arm, RobotModel)
    assert isinstance(arm, DynamicsModel)
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))


@pytest.mark.parametrize("which", ["panda9", "arm"])
def test_regressors_match_pinocchio(which: str, request: pytest.FixtureRequest) -> None:
    """Y_p θ_p = M q̇ and Y_α θ_α = g − Cᵀ q̇ + F_v q̇ + F_c sign q̇, Pinocchio's M, C, g."""
    rob = request.getfixturevalue(which)
    pm = rob.pin_model
    q, qd, _ = _states(rob.chain.n, 40, 1)
    Yp, Ya = rob.regressors(q, qd)
    p = Yp @ rob.theta_p()
    a = Ya @ rob.theta_alpha()
    for s in range(q.shape[0]):
        M, d = _pin_dense(pm, q[s])
        C = pin.computeCoriolisMatrix(pm, d, q[s], qd[s])
        g = pin.computeGeneralizedGravity(pm, d, q[s])
        alpha = g - C.T @ qd[s] + rob.viscous * qd[s] + rob.coulomb * np.sign(qd[s])
        np.testing.assert_allclose(p[s], M @ qd[s], rtol=0, atol=1e-9)
        np.testing.assert_allclose(a[s], alpha, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rob.momentum(q, qd), p, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rob.alpha(q, qd), a, rtol=0, atol=1e-9)


def test_standard_regressor_is_pinocchios_joint_torque_regressor(panda9) -> None:  # type: ignore[no-untyped-def]
    """The inverse-dynamics form of the reference regressor equals Pinocchio's, column by column."""
    pm = panda9.pin_model
    d = pm.createData()
    q, qd, qdd = _states(9, 20, 2)
    _, Y = standard_regressors(panda9.chain, q, qd, qdd)
    for s in range(q.shape[0]):
        Ypin = pin.computeJointTorqueRegressor(pm, d, q[s], qd[s], qdd[s])
        np.testing.assert_allclose(Y[s], Ypin, rtol=0, atol=1e-9)


def test_y_p_is_the_regressor_at_zero_gravity_velocity_and_acceleration_qd(arm) -> None:  # type: ignore[no-untyped-def]
    """The brief's construction: Y_p(q, q̇) = Y(q, 0, q̇) with g = 0."""
    pm = pin.Model(arm.pin_model)
    pm.gravity.linear = np.zeros(3)
    d = pm.createData()
    q, qd, _ = _states(7, 10, 3)
    Yp = arm.Y_p_standard(q, qd)[:, :, :70]
    for s in range(q.shape[0]):
        Y = pin.computeJointTorqueRegressor(pm, d, q[s], np.zeros(7), qd[s])
        np.testing.assert_allclose(Yp[s], Y, rtol=0, atol=1e-12)


def test_alpha_matches_definition_3_with_finite_differences_of_m(arm) -> None:  # type: ignore[no-untyped-def]
    """(3) α_i = −½ q̇ᵀ ∂M/∂q_i q̇ + g_i + friction, ∂M/∂q_i by central differences."""
    q, qd, _ = _states(7, 30, 4)
    eps = 1e-6
    expected = arm.gravity(q) + arm.viscous * qd + arm.coulomb * np.sign(qd)
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        dM = (arm.mass_matrix(q + dq) - arm.mass_matrix(q - dq)) / (2 * eps)
        expected[:, i] -= 0.5 * np.einsum("ni,nij,nj->n", qd, dM, qd)
    np.testing.assert_allclose(arm.alpha(q, qd), expected, rtol=0, atol=1e-6)


def test_dynamics_methods_match_pinocchio(arm) -> None:  # type: ignore[no-untyped-def]
    pm = arm.pin_model
    q, qd, qdd = _states(7, 10, 5)
    M, C, G, tau = (
        arm.mass_matrix(q),
        arm.coriolis(q, qd),
        arm.gravity(q),
        arm.inverse_dynamics(q, qd, qdd),
    )
    for s in range(q.shape[0]):
        Mp, d = _pin_dense(pm, q[s])
        np.testing.assert_allclose(M[s], Mp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(G[s], pin.computeGeneralizedGravity(pm, d, q[s]), atol=1e-10)
        nle = pin.nonLinearEffects(pm, d, q[s], qd[s])
        np.testing.assert_allclose(C[s] + G[s], nle, rtol=0, atol=1e-10)
        rnea = (
            pin.rnea(pm, d, q[s], qd[s], qdd[s])
            + arm.viscous * qd[s]
            + arm.coulomb * np.sign(qd[s])
        )
        np.testing.assert_allclose(tau[s], rnea, rtol=0, atol=1e-10)


def test_dynamics_over_more_samples_than_a_block_match_pinocchio(  # type: ignore[no-untyped-def]
    arm, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Over a whole log the dynamics run in blocks of samples (bounded memory); samples on
    both sides of every block boundary still match Pinocchio (blocks made small here: the
    boundaries, not the block length, are what is tested)."""
    from fdi_replay.robots.urdf import robot

    monkeypatch.setattr(robot, "_BLOCK", 256)
    _BLOCK = robot._BLOCK
    pm = arm.pin_model
    N = 2 * _BLOCK + 3
    q, qd, qdd = _states(7, N, 7)
    M, C, G, tau = (
        arm.mass_matrix(q),
        arm.coriolis(q, qd),
        arm.gravity(q),
        arm.inverse_dynamics(q, qd, qdd),
    )
    assert M.shape == (N, 7, 7) and G.shape == tau.shape == (N, 7)
    for s in (0, _BLOCK - 1, _BLOCK, 2 * _BLOCK - 1, 2 * _BLOCK, N - 1):
        Mp, d = _pin_dense(pm, q[s])
        np.testing.assert_allclose(M[s], Mp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(G[s], pin.computeGeneralizedGravity(pm, d, q[s]), atol=1e-10)
        nle = pin.nonLinearEffects(pm, d, q[s], qd[s])
        np.testing.assert_allclose(C[s] + G[s], nle, rtol=0, atol=1e-10)
        rnea = pin.rnea(pm, d, q[s], qd[s], qdd[s]) + arm.viscous * qd[s]
        np.testing.assert_allclose(tau[s] - arm.coulomb * np.sign(qd[s]), rnea, atol=1e-10)


def test_compiled_kernel_matches_numpy_reference(panda9) -> None:  # type: ignore[no-untyped-def]
    q, qd, _ = _states(9, 200, 6)
    Yp, Ya = panda9.regressors(q, qd)
    cp, ca = panda9._p.cols, panda9._a.cols
    np.testing.assert_allclose(Yp, panda9.Y_p_standard(q, qd)[:, :, cp], rtol=0, atol=1e-13)
    np.testing.assert_allclose(Ya, panda9.Y_alpha_standard(q, qd)[:, :, ca], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(panda9.Y_p(q, qd), Yp)
    np.testing.assert_array_equal(panda9.Y_alpha(q, qd), Ya)


def test_each_sample_is_computed_as_alone(panda9) -> None:  # type: ignore[no-untyped-def]
    """The kernel runs samples side by side (``_LANES`` at a time, the last group short):
    every sample's regressors, packed entries, momentum and α are those of that sample
    computed alone, to the bit (the same operations, only interleaved)."""
    from fdi_replay.robots.urdf.kernel import _LANES

    N = 2 * _LANES + 5
    q, qd, _ = _states(9, N, 11)
    qd[::3, 2] = 0.0  # sign q̇ = 0 (F_c) and -0.0 beside nonzero samples
    qd[1::4, 7] = -0.0
    rng = np.random.default_rng(12)
    entries = tuple(
        tuple(np.nonzero(rng.random((9, w)) < 0.5))
        for w in (len(panda9._p.cols), len(panda9._a.cols))
    )
    together = (*panda9.regressors(q, qd), *panda9.packed_regressors(q, qd, *entries),
                panda9.momentum(q, qd), panda9.alpha(q, qd))  # fmt: skip
    for s in (0, 1, _LANES - 1, _LANES, N - 1):
        one = (q[s : s + 1], qd[s : s + 1])
        alone = (*panda9.regressors(*one), *panda9.packed_regressors(*one, *entries),
                 panda9.momentum(*one), panda9.alpha(*one))  # fmt: skip
        for a, b in zip(together, alone, strict=True):
            assert a[s].tobytes() == b[0].tobytes()


def test_any_entries_asked_are_the_whole_regressors_entries(panda9) -> None:  # type: ignore[no-untyped-def]
    """The kernel computes only the (joint, link) blocks whose entries are asked for and
    writes each entry where it goes: any subset of entries, in any order, is the whole
    regressors' entries bit for bit; an entry no term reaches (a link the joint does not
    carry, another joint's friction) is 0; an entry asked for twice is refused."""
    q, qd, _ = _states(9, 300, 8)
    qd[:5] = 0.0  # sign(q̇) = 0
    qd[5, 2] = -0.0
    Yp, Ya = panda9.regressors(q, qd)
    rng = np.random.default_rng(3)
    for frac in (0.03, 0.3, 1.0):
        (rp, cp), (ra, ca) = (np.nonzero(rng.random(Y.shape[1:]) < frac) for Y in (Yp, Ya))
        kp, ka = rng.permutation(rp.size), rng.permutation(ra.size)
        Pp, Pa = panda9.packed_regressors(q, qd, (rp[kp], cp[kp]), (ra[ka], ca[ka]))
        np.testing.assert_array_equal(Pp, Yp[:, rp[kp], cp[kp]])
        np.testing.assert_array_equal(Pa, Ya[:, ra[ka], ca[ka]])
    # the reference's entries that are 0 at every state are exactly 0 here
    for Y, ref in ((Yp, panda9.Y_p_standard(q, qd)[:, :, panda9._p.cols]),
                   (Ya, panda9.Y_alpha_standard(q, qd)[:, :, panda9._a.cols])):  # fmt: skip
        never = np.all(ref == 0, axis=0)
        assert never.sum() > 10
        assert np.all(Y[:, never] == 0)
    with pytest.raises(ValueError, match="distinct"):
        panda9.packed_regressors(q, qd, (np.array([0, 0]), np.array([1, 1])), (ra, ca))


def test_base_parameters_reproduce_the_standard_ones(arm) -> None:  # type: ignore[no-untyped-def]
    """Y_std θ_std = Y_base θ_base on fresh states, and the base columns are independent."""
    q, qd, _ = _states(7, 300, 7)
    Yp, Ya = arm.regressors(q, qd)
    np.testing.assert_allclose(
        Yp @ arm.theta_p(), arm.Y_p_standard(q, qd) @ arm.theta_standard(), atol=1e-10
    )
    np.testing.assert_allclose(
        Ya @ arm.theta_alpha(), arm.Y_alpha_standard(q, qd) @ arm.theta_standard(), atol=1e-9
    )
    assert np.linalg.matrix_rank(Yp.reshape(-1, Yp.shape[2])) == Yp.shape[2]
    assert np.linalg.matrix_rank(Ya.reshape(-1, Ya.shape[2])) == Ya.shape[2]
    # fewer than 10 per link: e.g. link 1 turns about a vertical axis, only its Izz shows in p
    assert len(arm.theta_p_names) < 70


def test_row_columns_are_nonzero_independent_and_complete(arm) -> None:  # type: ignore[no-untyped-def]
    """(13): row i keeps exactly the base columns it depends on; it loses no torque."""
    q, qd, _ = _states(7, 400, 8)
    Yp, Ya = arm.regressors(q, qd)
    thp, tha = arm.theta_p(), arm.theta_alpha()
    for i in range(7):
        rc = arm.row_columns(i)
        for Y, cols, th in ((Yp, rc.p, thp), (Ya, rc.alpha, tha)):
            used = np.flatnonzero(np.abs(Y[:, i, :]).max(axis=0) > 1e-12)
            assert tuple(used) == cols
            np.testing.assert_allclose(
                Y[:, i, list(cols)] @ th[list(cols)], Y[:, i] @ th, atol=1e-12
            )
            assert np.linalg.matrix_rank(Y[:, i, list(cols)]) == len(cols)
        assert arm.row_unidentifiable[i] == ((), ())
    # serial chain: row i depends on links i..n only, so rows get shorter down the arm
    lengths = [len(arm.row_columns(i).p) for i in range(7)]
    assert lengths == sorted(lengths, reverse=True)
    # joint 1 turns about the vertical: no gravity, no ∂T/∂q1, only its friction
    assert [arm.theta_alpha_names[c] for c in arm.row_columns(0).alpha] == [
        "panda_joint1.Fv",
        "panda_joint1.Fc",
    ]


def test_toml_beside_the_urdf(tmp_path: Path) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(panda_urdf().read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "arm.toml").write_text(
        'name = "myarm"\n'
        'joints = ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4"]\n'
        'passive = ["panda_joint4"]\n'
        "[lock]\npanda_joint4 = 0.0\npanda_joint6 = 1.5\n"
        '[log_names]\npanda_joint1 = "j1"\n'
        "[viscous]\npanda_joint2 = 0.5\n[coulomb]\npanda_joint3 = 0.25\n",
        encoding="utf-8",
    )
    rob = load_urdf(urdf)
    assert rob.name == "myarm"
    assert rob.joint_names == ("j1", "panda_joint2", "panda_joint3", "panda_joint4")
    assert rob.actuated == (True, True, True, False)
    np.testing.assert_allclose(rob.viscous, [0.003, 0.5, 0.003, 0.003])
    np.testing.assert_allclose(rob.coulomb, [0.0, 0.0, 0.25, 0.0])
    # locking joint 6 at 1.5 rad moves the links below it: gravity differs from locking at 0
    other = load_urdf(urdf, config={"joints": list(rob.urdf_joint_names)})
    q = np.array([[0.1, -0.4, 0.2, -1.5]])
    assert np.abs(rob.gravity(q) - other.gravity(q)).max() > 1e-3


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("colour = 1\n", "unknown key"),
        ('joints = ["nope"]\n', "not in arm.urdf"),
        ("[viscous]\npanda_joint1 = 'x'\n", "viscous.panda_joint1 must be a finite number"),
        ("joints = [\n", "not valid TOML"),
        ('[log_names]\npanda_joint1 = "a"\npanda_joint2 = "a"\n', "same log name"),
    ],
)
def test_bad_config_is_one_clear_line(tmp_path: Path, text: str, match: str) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(panda_urdf().read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "arm.toml").write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=match):
        load_urdf(urdf)


def test_bad_urdf(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint", encoding="utf-8")
    with pytest.raises(ModelError, match=r"bad\.urdf"):
        load_urdf(bad)
    with pytest.raises(ModelError, match="no such URDF"):
        load_urdf(tmp_path / "missing.urdf")
