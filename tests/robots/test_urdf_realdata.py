"""A real Franka Panda standing still: its logged efforts hold gravity (nominal residual (4))."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

BAG = (
    Path(__file__).resolve().parents[3] / "shared" / "realdata" / "ros1" / "panda_joint_states.bag"
)


def _read_bag(joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and efforts by joint name, straight from the bag with rosbags."""
    from rosbags.highlevel import AnyReader

    t, q, e = [], [], []
    with AnyReader([BAG]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            idx = [list(msg.name).index(j) for j in joints]
            t.append(stamp * 1e-9)
            q.append(np.asarray(msg.position)[idx])
            e.append(np.asarray(msg.effort)[idx])
    ts = np.asarray(t)
    return ts - ts[0], np.asarray(q), np.asarray(e)


@pytest.mark.skipif(not BAG.is_file(), reason="../shared/realdata is not present")
def test_nominal_residual_is_small_against_the_efforts() -> None:
    observers = pytest.importorskip("fdi_replay.observers")
    from fdi_replay.robots.urdf import panda_arm

    arm = panda_arm()
    t, q, u = _read_bag(arm.joint_names)
    assert q.shape[0] > 900
    qd = np.zeros_like(q)
    qd[1:] = np.diff(q, axis=0) / np.diff(t)[:, None]
    r = observers.run_observer(arm, t, q, qd, u, scheme="nominal").r
    rms_r = np.sqrt(np.mean(r**2, axis=0))
    rms_u = np.sqrt(np.mean(u**2, axis=0))
    # standing still, (5) says r = u − g(q) − friction: the model's gravity must carry
    # most of the load; joints 2 and 4 hold ~15–18 N·m
    assert np.linalg.norm(rms_r) < 0.3 * np.linalg.norm(rms_u)
    for j in (1, 3):
        assert rms_r[j] < 0.3 * rms_u[j]
    # and on average the residual is the steady offset u − g(q) (5), not a drift
    late = t > 1.0
    np.testing.assert_allclose(
        r[late].mean(axis=0), (u - arm.gravity(q))[late].mean(axis=0), rtol=0, atol=0.05
    )
