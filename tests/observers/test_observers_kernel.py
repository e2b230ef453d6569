"""The compiled core against the reference, blocked against unblocked, settings and inputs."""

from __future__ import annotations

import numpy as np
import pytest

from fdi_replay.errors import ModelError, SignalError, UsageError
from fdi_replay.observers import Layout, ObserverSettings, build_layout, run_observer
from fdi_replay.observers.core import lag_index
from fdi_replay.results import SCHEMES, Scheme
from fdi_replay.robots import PlanarTwoR, RobotModel, load_robot, pendubot

GEARED = load_robot("dfki_pendubot")  # rotor coupling: a6 ≠ 0 (negative)


def _synthetic(
    N: int, *, seed: int = 0, jitter: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Smooth trajectory with consistent q̇, arbitrary torques, optional time jitter."""
    rng = np.random.default_rng(seed)
    dt = 1e-3 * (1.0 + jitter * rng.uniform(-1, 1, N - 1))
    t = np.concatenate([[0.0], np.cumsum(dt)])
    w = np.array([1.3, 2.1])
    ph = rng.uniform(0, np.pi, 2)
    q = np.sin(w * t[:, None] + ph) * np.array([0.8, 1.5])
    qd = np.cos(w * t[:, None] + ph) * w * np.array([0.8, 1.5])
    u = np.stack([0.1 * np.sin(t) + 0.02 * rng.standard_normal(N), 0.01 * np.cos(3 * t)], axis=1)
    return t, q, qd, u


def _consistent(model: PlanarTwoR, N: int) -> tuple[np.ndarray, ...]:
    """A smooth trajectory and the torques (1) that produce it (inverse dynamics)."""
    t = np.arange(N) * 1e-3
    w, amp = np.array([1.3, 2.1]), np.array([0.8, 1.5])
    q = amp * np.sin(w * t[:, None])
    qd = amp * w * np.cos(w * t[:, None])
    qdd = -amp * w**2 * np.sin(w * t[:, None])
    u = (
        np.einsum("nij,nj->ni", model.mass_matrix(q), qdd) + model.coriolis(q, qd)
        + model.gravity(q) + model.viscous * qd + model.coulomb * np.sign(qd)
    )  # fmt: skip
    return t, q, qd, u


def _sim_realistic() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, PlanarTwoR]:
    """Experiment 1 with realistic sensors, velocities by backward difference (as logs)."""
    from fdi_replay.sim import simulate

    res = simulate("experiment1", duration_s=1.5)
    q = res.q_meas
    qd = np.vstack([np.zeros((1, 2)), np.diff(q, axis=0) / np.diff(res.t_s)[:, None]])
    return res.t_s, q, qd, res.u_cmd, res.model


def _assert_same(a: object, b: object, tol: float) -> None:
    from fdi_replay.results import ResidualResult

    assert isinstance(a, ResidualResult) and isinstance(b, ResidualResult)
    assert list(a.theta) == list(b.theta)
    np.testing.assert_allclose(a.r, b.r, rtol=0, atol=tol)
    for name in a.theta:
        np.testing.assert_allclose(a.theta[name], b.theta[name], rtol=0, atol=tol, err_msg=name)


CASES = {
    "uniform": ({}, 0.0, None),
    "jitter+Tfd3+segments": ({"T_fd": 3e-3}, 0.3, [(0, 600), (633, 1333), (1400, 2000)]),
    "perjoint-gains": (
        {"K": [40.0, 80.0], "gamma_alpha": {"a4": 0.5, "joint2.a5": 0.2}, "gamma_p": 0.3},
        0.1,
        None,
    ),
    "strong-adaptation": ({"gamma_alpha": 5.0, "gamma_p": 2.0, "bounds": (0.7, 1.2)}, 0.0, None),
    # Γ_p = 0: the kernel skips θ̂_p's update (12)/(15) altogether
    "theta_p-held": (
        {"gamma_alpha": 5.0, "gamma_p": 0.0, "init_fraction": 0.5, "bounds": (0.7, 1.2)},
        0.0,
        [(0, 900), (950, 2000)],
    ),
}


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("model", [pendubot(), GEARED], ids=["pendubot", "geared"])
def test_compiled_matches_reference_on_synthetic(scheme: Scheme, case: str, model: object) -> None:
    kw, jitter, segments = CASES[case]
    if scheme == "adaptive" and case == "perjoint-gains":  # no per-joint copies there
        kw = {**kw, "gamma_alpha": {"a4": 0.5, "a5": 0.2}}
    # the first 2 s at 1 kHz: the adaptation has moved every estimate well beyond 1e-9 by
    # then (the sample logs below run the whole of a log through both). Not a new 2-s
    # draw: a projection bound met within 1e-15 of a sample may clip in one and not the
    # other, a discrete step past 1e-9 that says nothing about the discretisation
    t, q, qd, u = (x[:2000] for x in _synthetic(3000, seed=len(case), jitter=jitter))
    s = ObserverSettings(**kw)
    assert isinstance(model, PlanarTwoR)
    fast = run_observer(model, t, q, qd, u, scheme=scheme, settings=s, segments=segments)
    ref = run_observer(
        model, t, q, qd, u, scheme=scheme, settings=s, segments=segments, backend="reference"
    )
    _assert_same(fast, ref, 1e-9)
    assert np.nanmax(np.abs(fast.r)) > 1e-4  # something actually happened


@pytest.mark.parametrize("scheme", ["adaptive", "adapt-detect"])
def test_theta_p_stays_at_its_start_when_gamma_p_is_zero(scheme: Scheme) -> None:
    """Γ_p = 0 in (12)/(15): θ̂_p is θ̂_p(0) at every sample while θ̂_α moves."""
    t, q, qd, u = _synthetic(3000, seed=5, jitter=0.2)
    s = ObserverSettings(gamma_alpha=5.0, gamma_p=0.0, init_fraction=0.8)
    res = run_observer(GEARED, t, q, qd, u, scheme=scheme, settings=s, theta_stride=1)
    layout = build_layout(GEARED, scheme, s)
    p_names = {layout.names[j] for j in layout.p_par.tolist()}
    a_names = {layout.names[j] for j in layout.a_par.tolist()} - p_names
    assert p_names and a_names
    for name in p_names:
        np.testing.assert_array_equal(res.theta[name], res.theta0[name], err_msg=name)
    assert all(np.ptp(res.theta[name]) > 0 for name in a_names)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_compiled_matches_reference_on_a_simulated_log(scheme: Scheme) -> None:
    t, q, qd, u, model = _sim_realistic()
    fast = run_observer(model, t, q, qd, u, scheme=scheme)
    ref = run_observer(model, t, q, qd, u, scheme=scheme, backend="reference")
    _assert_same(fast, ref, 1e-9)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_blocked_equals_unblocked_exactly(scheme: Scheme) -> None:
    t, q, qd, u = _synthetic(2500, seed=3, jitter=0.2)  # block size 1: 2500 calls
    segs = [(0, 1234), (1300, 2500)]
    s = ObserverSettings(T_fd=5e-3, gamma_alpha=1.0, gamma_p=1.0)
    whole = run_observer(GEARED, t, q, qd, u, scheme=scheme, settings=s, segments=segs,
                         block_size=10**6)  # fmt: skip
    for block in (1, 7, 256, 1299):
        part = run_observer(GEARED, t, q, qd, u, scheme=scheme, settings=s, segments=segs,
                            block_size=block)  # fmt: skip
        np.testing.assert_array_equal(part.r, whole.r)
        for name in whole.theta:
            np.testing.assert_array_equal(part.theta[name], whole.theta[name])


def _regressor_bytes(model: RobotModel, block: int) -> int:
    """Bytes of one block's regressors as the kernel reads them: the entries of Y_p,
    Y_α and D (12) (D has Y_p's) that the rows of adapt-and-detect use, 8 a value."""
    n_p = n_a = 0
    for i in range(len(model.joint_names)):
        cols = model.row_columns(i)
        n_p, n_a = n_p + len(cols.p), n_a + len(cols.alpha)
    return 8 * block * (2 * n_p + n_a)


def _layout(model: RobotModel) -> Layout:
    return build_layout(model, "adapt-detect", ObserverSettings())


def test_the_automatic_block_keeps_a_blocks_regressors_within_the_budget() -> None:
    """The Pendubot's regressors are small: the largest block. A 7-joint arm's
    (3.8 kB a sample of entries its rows read) would be 31 MB a block at that size: the
    block is halved until they fit BLOCK_BYTES, and no further."""
    from fdi_replay.observers import auto_block
    from fdi_replay.observers.core import BLOCK_BYTES, DEFAULT_BLOCK, MIN_BLOCK
    from fdi_replay.robots.urdf import panda_arm

    assert auto_block(_layout(pendubot())) == DEFAULT_BLOCK
    assert _regressor_bytes(pendubot(), DEFAULT_BLOCK) <= BLOCK_BYTES
    arm = panda_arm()
    block = auto_block(_layout(arm))
    assert MIN_BLOCK <= block < DEFAULT_BLOCK and block & (block - 1) == 0  # a power of two
    assert _regressor_bytes(arm, block) <= BLOCK_BYTES < _regressor_bytes(arm, 2 * block)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_the_automatic_block_gives_the_same_results_and_is_recorded(scheme: Scheme) -> None:
    from fdi_replay.observers import auto_block
    from fdi_replay.robots.urdf import panda_arm

    arm = panda_arm()
    block = auto_block(build_layout(arm, scheme, ObserverSettings()))
    N = 2 * block + 37  # three blocks, the last one short
    t = np.arange(N) * 1e-3
    w = np.linspace(0.5, 2.0, 7)
    q, qd = 0.5 * np.sin(w * t[:, None]), 0.5 * w * np.cos(w * t[:, None])
    u = np.random.default_rng(4).normal(size=(N, 7))
    auto = run_observer(arm, t, q, qd, u, scheme=scheme)
    whole = run_observer(arm, t, q, qd, u, scheme=scheme, block_size=10**6)
    np.testing.assert_array_equal(auto.r, whole.r)
    assert auto.settings["block_size"] == block


def test_packed_regressors_are_the_entries_of_the_whole_ones() -> None:
    """A URDF arm's kernel writes only the entries an observer reads; a model without
    its own packing gets them taken from its whole regressors. Both are the same numbers
    as the whole regressors' entries, bit for bit."""
    from fdi_replay.robots.base import packed_regressors, regressors
    from fdi_replay.robots.urdf import panda_arm

    rng = np.random.default_rng(2)
    for model in (panda_arm(), GEARED):
        n = len(model.joint_names)
        q, qd = rng.uniform(-2, 2, (50, n)), rng.uniform(-2, 2, (50, n))
        lay = build_layout(model, "adapt-detect", ObserverSettings())
        p, a = lay.p_entries, lay.a_entries
        Yp, Ya = regressors(model, q, qd)
        Pp, Pa = packed_regressors(model, q, qd, p, a)
        assert Pp.shape == (50, p[0].size) and Pa.shape == (50, a[0].size)
        np.testing.assert_array_equal(Pp, Yp[:, p[0], p[1]])
        np.testing.assert_array_equal(Pa, Ya[:, a[0], a[1]])


@pytest.mark.parametrize("scheme", SCHEMES)
def test_a_nanosecond_clock_repeats_periods_and_gives_the_per_sample_values(scheme: Scheme) -> None:
    """Stamps in integer ns give a few distinct periods h in seconds, so the kernel reuses
    its e^{−K h} terms (a table of the last few h); block size 1 computes them afresh at
    every sample. The two are equal to the bit, table misses and evictions included."""
    rng = np.random.default_rng(8)
    N = 3000
    t_ns = np.concatenate([[0], np.cumsum(rng.choice(np.arange(999_994, 1_000_006), N - 1))])
    t = (t_ns + 1_700_000_000_000_000_000 - 1_700_000_000_000_000_000) / 1e9
    periods, counts = np.unique(np.diff(t), return_counts=True)
    assert 8 < periods.size < N // 20 and counts.max() > 50  # repeats, and more than the table
    _, q, qd, u = _synthetic(N, seed=5)
    s = ObserverSettings(gamma_alpha=1.0, gamma_p=1.0)
    whole = run_observer(GEARED, t, q, qd, u, scheme=scheme, settings=s, block_size=10**6)
    fresh = run_observer(GEARED, t, q, qd, u, scheme=scheme, settings=s, block_size=1)
    np.testing.assert_array_equal(fresh.r, whole.r)
    for name in whole.theta:
        np.testing.assert_array_equal(fresh.theta[name], whole.theta[name])


@pytest.mark.parametrize("model", [pendubot(), GEARED], ids=["pendubot", "geared"])
def test_the_per_joint_step_of_adapt_detect_equals_the_coupled_solve(
    model: PlanarTwoR, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Adapt-and-detect's per-joint copies make the step's matrix diagonal: the kernel
    divides per joint instead of eliminating, with the same result to the bit."""
    from fdi_replay.observers import core
    from fdi_replay.observers.layout import Layout

    s = ObserverSettings(gamma_alpha=5.0, gamma_p=2.0, bounds=(0.7, 1.2))  # bounds are met
    assert not build_layout(model, "adapt-detect", s).coupled
    assert build_layout(model, "adaptive", s).coupled  # one θ̂ shared by both rows
    t, q, qd, u = _synthetic(2500, seed=6, jitter=0.1)
    monkeypatch.setattr(core, "_separate", lambda layout: False)  # the joint loop below
    own = run_observer(model, t, q, qd, u, scheme="adapt-detect", settings=s)
    monkeypatch.setattr(Layout, "coupled", property(lambda self: True))
    solved = run_observer(model, t, q, qd, u, scheme="adapt-detect", settings=s)
    np.testing.assert_array_equal(own.r, solved.r)
    for name in own.theta:
        np.testing.assert_array_equal(own.theta[name], solved.theta[name])
    assert np.nanmax(np.abs(own.r)) > 1e-4


def _panda() -> RobotModel:
    from fdi_replay.robots.urdf import panda_arm

    return panda_arm()


@pytest.mark.parametrize(
    "model", [pendubot, lambda: GEARED, _panda], ids=["pendubot", "geared", "panda"]
)
@pytest.mark.parametrize(
    ("scheme", "gamma_p"), [("adapt-detect", 2.0), ("adapt-detect", 0.0), ("nominal", 0.0)]
)
def test_each_joint_on_its_own_gives_the_joint_loops_numbers_to_the_bit(
    model: object, scheme: Scheme, gamma_p: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where no θ̂ entry is shared (adapt-and-detect) or none adapts (nominal), the
    kernel takes each joint's sample in two passes over its own entries, projecting
    each entry as it is updated; the general loop (every joint's update, then one
    projection of all) gives the same residuals and estimates bit for bit, with Γ_p on
    and off and with the bounds hit."""
    from fdi_replay.observers import core

    robot = model()  # type: ignore[operator]
    n = len(robot.joint_names)
    s = ObserverSettings(gamma_alpha=5.0, gamma_p=gamma_p, bounds=(0.7, 1.2))
    layout = build_layout(robot, scheme, s)
    assert core._separate(layout)
    N = 2000
    rng = np.random.default_rng(11)
    t = np.concatenate([[0.0], np.cumsum(1e-3 * (1.0 + 0.1 * rng.uniform(-1, 1, N - 1)))])
    w = rng.uniform(0.5, 2.5, n)
    q = 0.6 * np.sin(w * t[:, None] + rng.uniform(0, np.pi, n))
    qd = 0.6 * w * np.cos(w * t[:, None] + rng.uniform(0, np.pi, n))
    u = 2.0 * np.sin(3.0 * t[:, None] + np.arange(n)) + 0.05 * rng.standard_normal((N, n))
    run = lambda: run_observer(robot, t, q, qd, u, scheme=scheme, settings=s)  # noqa: E731
    own = run()
    monkeypatch.setattr(core, "_separate", lambda layout: False)
    joint_loop = run()
    np.testing.assert_array_equal(own.r, joint_loop.r)
    for name in own.theta:
        np.testing.assert_array_equal(own.theta[name], joint_loop.theta[name])
    assert np.nanmax(np.abs(own.r)) > 1e-3
    if scheme == "adapt-detect":  # the projection was at work
        th = np.stack([own.theta[name] for name in own.theta])
        at_bound = np.isclose(th, layout.lo[:, None]) | np.isclose(th, layout.hi[:, None])
        assert at_bound[:, -1].any()
        moved = np.abs(th[:, -1] - layout.theta0) > 0
        p_moved = moved[[g == "p" for g in layout.groups]].any()
        assert p_moved == (gamma_p > 0)


def test_theta_names_and_result_shape() -> None:
    t, q, qd, u = _synthetic(200)
    m = pendubot()
    nom = run_observer(m, t, q, qd, u, scheme="nominal")
    assert nom.theta == {} and nom.r.shape == (200, 2)
    ada = run_observer(m, t, q, qd, u, scheme="adaptive")
    assert list(ada.theta) == ["a1", "a2_p", "a3", "a2", "a4", "a5", "Fv1", "Fc1", "Fv2", "Fc2"]
    aad = run_observer(m, t, q, qd, u, scheme="adapt-detect")
    # paper Sec. VI: θ_p^1 = (a1, a2, a3), θ_α^1 = (a4, a5, Fv1, Fc1),
    # θ_p^2 = (a2, a3), θ_α^2 = (a2, a5, Fv2, Fc2)
    assert list(aad.theta) == [
        "joint1.a1", "joint1.a2_p", "joint1.a3", "joint1.a4", "joint1.a5", "joint1.Fv1",
        "joint1.Fc1", "joint2.a2_p", "joint2.a3", "joint2.a2", "joint2.a5", "joint2.Fv2",
        "joint2.Fc2",
    ]  # fmt: skip
    assert aad.theta0["joint1.a4"] == pytest.approx(0.9 * m.a4)
    assert aad.theta["joint1.a4"][0] == aad.theta0["joint1.a4"]
    assert aad.r[0].tolist() == [0.0, 0.0]  # r(0) = 0
    df = aad.to_pandas()
    assert "theta_joint2_a2_p" in df.columns and "r_joint1" in df.columns
    assert aad.settings["T_fd_s"] == pytest.approx(1e-3)


def test_projection_keeps_estimates_in_bounds_and_zero_parameters_fixed() -> None:
    t, q, qd, u = _synthetic(3000, seed=5)
    u = u + 0.3  # a large unmodelled torque drives the estimates hard
    m = GEARED  # a6 < 0: bounds must be taken between 1.5·θ̂(0) and 0.5·θ̂(0)
    zero_fc = PlanarTwoR(**{**_coeffs(m), "fc": (0.0, 0.01)})
    s = ObserverSettings(gamma_alpha=50.0, gamma_p=50.0, bounds=(0.5, 1.5))
    for model in (m, zero_fc):
        res = run_observer(model, t, q, qd, u, scheme="adapt-detect", settings=s)
        hit = 0
        for name, values in res.theta.items():
            th0 = res.theta0[name]
            lo, hi = sorted((0.5 * th0, 1.5 * th0))
            assert values.min() >= lo and values.max() <= hi, name
            hit += int(np.isclose(values, lo).any() or np.isclose(values, hi).any())
        assert hit > 0  # the projection was active
    fixed = run_observer(zero_fc, t, q, qd, u, scheme="adapt-detect", settings=s)
    assert np.all(fixed.theta["joint1.Fc1"] == 0.0)
    assert fixed.theta["joint2.Fc2"].std() > 0


def _coeffs(m: PlanarTwoR) -> dict[str, object]:
    return {
        "a1": m.a1, "a2": m.a2, "a3": m.a3, "a4": m.a4, "a5": m.a5, "a6": m.a6, "fv": m.fv,
        "fc": m.fc, "joints": m.joints, "actuation": m.actuation,
    }  # fmt: skip


def test_segments_restart_residual_and_carry_estimates() -> None:
    t, q, qd, u = _consistent(pendubot(), 2000)
    wide = (0.0, 100.0)  # projection inactive, so the two runs below can be compared
    # adapt the gravity terms a4, a5 and, slowly, θ_p (θ_α order: a2 a4 a5 Fv1 Fc1 Fv2 Fc2)
    gains: dict[str, object] = {"gamma_alpha": [0, 0.01, 0.01, 0, 0, 0, 0], "gamma_p": 1e-5}
    s = ObserverSettings(**gains, bounds=wide)  # type: ignore[arg-type]
    res = run_observer(pendubot(), t, q, qd, u, scheme="adapt-detect", settings=s,
                       segments=[(0, 800), (1000, 2000)])  # fmt: skip
    assert np.isnan(res.r[800:1000]).all()
    assert res.r[1000].tolist() == [0.0, 0.0]
    for name, v in res.theta.items():  # the projection never acted
        assert v.min() / res.theta0[name] > 0 and v.max() / res.theta0[name] < 10, name
    a4 = res.theta["joint1.a4"]
    assert np.all(a4[800:1001] == a4[799])  # held in the gap, carried into segment 2
    # segment 2 alone, started from the estimates where segment 1 ended
    theta0 = {name: float(v[799]) for name, v in res.theta.items()}
    s2 = ObserverSettings(**gains, bounds=wide, theta0=theta0)  # type: ignore[arg-type]
    alone = run_observer(pendubot(), t[1000:], q[1000:], qd[1000:], u[1000:],
                         scheme="adapt-detect", settings=s2)  # fmt: skip
    assert a4[1500] != a4[1000]  # the estimates do move in segment 2
    np.testing.assert_array_equal(alone.r, res.r[1000:])
    np.testing.assert_array_equal(alone.theta["joint1.a4"], a4[1000:])


def test_lag_index_picks_the_sample_nearest_t_minus_T() -> None:
    t = np.array([0.0, 1.0, 2.0, 2.9, 4.2, 5.0])
    j = lag_index(t, 1.0, 0, 0, 6)
    # t−T: −1, 0, 1, 1.9, 3.2, 4.0 → nearest earlier sample (segment start at 0)
    assert j.tolist() == [0, 0, 1, 2, 3, 4]
    assert lag_index(t, 2.5, 2, 2, 6).tolist() == [2, 2, 2, 3]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"K": -1.0}, "K must be positive"),
        ({"K": 0.0}, "K must be positive"),
        ({"K": [50.0, -2.0]}, r"K\[1\] must be positive"),
        ({"gamma_alpha": -0.01}, "gamma_alpha must be non-negative"),
        ({"gamma_p": {"a1": -1.0}}, r"gamma_p\[a1\] must be non-negative"),
        ({"gamma_p": float("nan")}, "gamma_p must be a finite number"),
        ({"T_fd": 0.0}, "T_fd must be a positive"),
        ({"init_fraction": -0.9}, "init_fraction must be positive"),
        ({"bounds": (1.2, 1.5)}, "bounds must satisfy"),
    ],
)
def test_settings_validation(kw: dict[str, object], match: str) -> None:
    with pytest.raises(UsageError, match=match):
        ObserverSettings(**kw)  # type: ignore[arg-type]


def test_bad_names_and_shapes_raise_tool_errors() -> None:
    t, q, qd, u = _synthetic(50)
    m = pendubot()
    with pytest.raises(UsageError, match="unknown parameter"):
        build_layout(m, "adapt-detect", ObserverSettings(gamma_alpha={"a9": 1.0}))
    with pytest.raises(UsageError, match="theta0: unknown"):
        build_layout(m, "adaptive", ObserverSettings(theta0={"joint7.a1": 1.0}))
    with pytest.raises(UsageError, match="K has 3 values"):
        run_observer(m, t, q, qd, u, scheme="nominal", settings=ObserverSettings(K=[1.0] * 3))
    with pytest.raises(UsageError, match="unknown scheme"):
        run_observer(m, t, q, qd, u, scheme="kalman")  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="3 joints but robot 'pendubot' has 2"):
        run_observer(m, t, np.zeros((50, 3)), qd, u, scheme="nominal")
    bad = u.copy()
    bad[7, 1] = np.nan
    with pytest.raises(SignalError, match="u of joint joint2 is not finite"):
        run_observer(m, t, q, qd, bad, scheme="nominal")
    back = t.copy()
    back[10] = back[8]
    with pytest.raises(SignalError, match="goes backwards at sample 10"):
        run_observer(m, back, q, qd, u, scheme="nominal")
    with pytest.raises(UsageError, match="segment"):
        run_observer(m, t, q, qd, u, scheme="nominal", segments=[(10, 5)])


def test_theta0_overrides_and_per_joint_K_by_name() -> None:
    t, q, qd, u = _synthetic(100)
    m = pendubot()
    s = ObserverSettings(K={"joint1": 30.0, "joint2": 70.0}, theta0={"a2": 1e-3, "joint1.a4": 0.3})
    res = run_observer(m, t, q, qd, u, scheme="adapt-detect", settings=s)
    assert res.settings["K_per_joint"] == [30.0, 70.0]
    assert res.theta0["joint1.a2_p"] == 1e-3 and res.theta0["joint2.a2"] == 1e-3
    assert res.theta0["joint1.a4"] == 0.3
    assert res.theta0["joint1.a5"] == pytest.approx(0.9 * m.a5)


@pytest.mark.parametrize("log", ["experiment1.mcap", "experiment2_ros1.bag"])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_compiled_matches_reference_on_the_sample_logs(log: str, scheme: Scheme) -> None:
    """The stored sample logs as read from disk: quantized positions, backward differences."""
    from pathlib import Path

    from fdi_replay.differentiate import differentiate_signals
    from fdi_replay.io import SignalOptions, load_signals

    path = Path(__file__).resolve().parents[2] / "sample_logs" / log
    sig = load_signals(path, SignalOptions(joints=("joint1", "joint2")))
    differentiate_signals(sig, "backward")
    assert sig.qd is not None
    kw = dict(scheme=scheme, segments=sig.segments)
    fast = run_observer(pendubot(), sig.t_s, sig.q, sig.qd, sig.u, **kw)  # type: ignore[arg-type]
    ref = run_observer(pendubot(), sig.t_s, sig.q, sig.qd, sig.u, backend="reference", **kw)  # type: ignore[arg-type]
    _assert_same(fast, ref, 1e-9)


class _FailingRegressors:
    """A model whose regressors raise for the ``fail_at``-th block of 100 samples; the
    blocks met are recorded (from either thread: under a lock) by their index, from
    their last sample (the first may be a few samples early: the lag of (12))."""

    def __init__(self, model: PlanarTwoR, fail_at: int, q_all: np.ndarray) -> None:
        import threading

        self._model, self.fail_at, self.q_all = model, fail_at, q_all
        self.blocks: list[int] = []
        self.threads: list[str] = []
        self.lock = threading.Lock()

    def __getattr__(self, name: str) -> object:
        return getattr(self._model, name)

    def regressors(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import threading

        last = int(np.flatnonzero((self.q_all == q[-1]).all(axis=1))[0])
        with self.lock:
            self.blocks.append(last // 100)
            self.threads.append(threading.current_thread().name)
        if last // 100 == self.fail_at:
            raise ModelError(f"block {self.fail_at} cannot be evaluated")
        return self._model.Y_p(q, qd), self._model.Y_alpha(q, qd)


def _helper_threads() -> list[str]:
    import threading

    return [t.name for t in threading.enumerate() if t.name.startswith("regressors")]


@pytest.mark.parametrize("fail_at", [0, 1, 5])
def test_an_error_in_a_blocks_regressors_surfaces_and_leaves_no_thread(fail_at: int) -> None:
    """The next block's regressors are made in a helper thread beside this block's loop:
    what they raise reaches the caller unchanged, later blocks are not evaluated, and the
    helper thread is gone when run_observer returns."""
    t, q, qd, u = _synthetic(1000, seed=4)
    model = _FailingRegressors(GEARED, fail_at, q)
    with pytest.raises(ModelError, match=f"block {fail_at} cannot"):
        run_observer(model, t, q, qd, u, scheme="adaptive", block_size=100)  # type: ignore[arg-type]
    # blocks are made in order, at most _AHEAD − 1 past the one the loop is on (the
    # failed one, where it stopped)
    from fdi_replay.observers import core

    assert sorted(model.blocks) == list(range(len(model.blocks)))
    assert max(model.blocks) <= fail_at + core._AHEAD - 1
    assert _helper_threads() == []


def test_a_caller_stopping_the_observer_leaves_no_thread() -> None:
    class StopError(Exception):
        pass

    class Meter:
        def __init__(self) -> None:
            self.n = 0.0

        def update(self, advance: float = 1.0) -> None:
            self.n += advance
            if self.n >= 300:
                raise StopError

    t, q, qd, u = _synthetic(1000, seed=4)
    with pytest.raises(StopError):
        run_observer(GEARED, t, q, qd, u, scheme="adaptive", block_size=100, progress=Meter())
    assert _helper_threads() == []


@pytest.mark.parametrize("workers", ["1", "2"])
def test_the_look_ahead_thread_follows_the_worker_cap(
    workers: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With two cores allowed, a helper thread makes regressors ahead of the loop (the
    caller makes one itself only when its next one is still being made); with
    ``FDI_REPLAY_WORKERS=1`` the caller's thread makes them all. Each block once."""
    import os

    if workers == "2" and len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: no helper thread to see")
    monkeypatch.setenv("FDI_REPLAY_WORKERS", workers)
    t, q, qd, u = _synthetic(1000, seed=4)
    model = _FailingRegressors(GEARED, -1, q)
    run_observer(model, t, q, qd, u, scheme="adaptive", block_size=100)  # type: ignore[arg-type]
    assert sorted(model.blocks) == list(range(10))
    helper = [name.startswith("regressors") for name in model.threads]
    if workers == "1":
        assert not any(helper)
    else:
        assert any(helper)


def test_slow_regressors_are_made_by_both_threads_with_the_same_result(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Regressors slower than the loop (a 7-joint arm's): the caller, its next block still
    being made, makes a later one itself, so both threads work; the residuals and
    estimates are those of a run in one thread, to the bit."""
    import os
    import time

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: no helper thread")

    class Slow(_FailingRegressors):
        def regressors(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            time.sleep(0.02)
            return super().regressors(q, qd)

    t, q, qd, u = _synthetic(2000, seed=4)
    monkeypatch.setenv("FDI_REPLAY_WORKERS", "2")
    slow = Slow(GEARED, -1, q)
    both = run_observer(slow, t, q, qd, u, scheme="adapt-detect", block_size=100)  # type: ignore[arg-type]
    assert sorted(slow.blocks) == list(range(20))
    assert {name.startswith("regressors") for name in slow.threads} == {True, False}
    monkeypatch.setenv("FDI_REPLAY_WORKERS", "1")
    one = run_observer(GEARED, t, q, qd, u, scheme="adapt-detect", block_size=100)
    np.testing.assert_array_equal(both.r, one.r)
    for name in one.theta:
        np.testing.assert_array_equal(both.theta[name], one.theta[name])


def test_ctrl_c_in_a_block_the_caller_makes_stops_at_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Ctrl-C while the caller's thread makes a block itself is not kept for that block's
    turn: it stops the run there, and the helper thread is gone."""
    import os
    import threading
    import time

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: no helper thread")

    pressed: list[bool] = []
    after: list[float] = []  # blocks the loop went on with after Ctrl-C

    class Interrupted(_FailingRegressors):
        def regressors(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if threading.current_thread() is threading.main_thread():
                pressed.append(True)
                raise KeyboardInterrupt
            time.sleep(0.02)  # the helper is slow: the caller takes blocks too
            return super().regressors(q, qd)

    class Meter:
        def update(self, advance: float = 1.0) -> None:
            if pressed:
                after.append(advance)

    monkeypatch.setenv("FDI_REPLAY_WORKERS", "2")
    t, q, qd, u = _synthetic(2000, seed=4)
    model = Interrupted(GEARED, -1, q)
    with pytest.raises(KeyboardInterrupt):
        run_observer(model, t, q, qd, u, scheme="adapt-detect", block_size=100, progress=Meter())  # type: ignore[arg-type]
    assert pressed and after == []
    assert _helper_threads() == []


@pytest.mark.parametrize("scheme", SCHEMES)
def test_the_kernels_index_arrays_are_the_layouts_unsigned(scheme: Scheme) -> None:
    """The kernel reads its index arrays unsigned (no wrap-around code per read): the
    same values as the layout's; a negative entry, which would wrap to an index far past
    the arrays, is refused instead."""
    import dataclasses

    lay = build_layout(GEARED, scheme, ObserverSettings())
    index = lay.kernel_index
    for got, want in zip(index, (lay.a_ptr, lay.a_par, lay.p_ptr, lay.p_par), strict=True):
        assert got.dtype == np.uint64
        np.testing.assert_array_equal(got.astype(np.int64), want)
    bad = dataclasses.replace(lay, a_par=np.concatenate([lay.a_par[:-1], [-1]]))
    with pytest.raises(ValueError, match="negative"):
        _ = bad.kernel_index
