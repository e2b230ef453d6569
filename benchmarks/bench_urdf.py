"""Speed of a 7-joint URDF arm (Panda) against the Pendubot, same number of samples.

    python benchmarks/bench_urdf.py              # one hour at 1 kHz (3.6 M samples)
    python benchmarks/bench_urdf.py --seconds 60 # a quick check

Times (wall clock, this machine): the regressors Y_p, Y_α over the whole log in
blocks (as the observers evaluate them), the nominal residual (4) over the whole
log, and adapt-and-detect (14)–(15) over the whole log too (its θ̂ history for
~300 per-joint parameters is kept at a stride that fits the observers' memory
budget, ``fdi_replay.observers.core.THETA_BUDGET``; the residuals at every sample).
``--adapt-seconds`` limits adapt-and-detect to a slice and extrapolates, marked so.
Peak memory of the process is printed at the end.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fdi_replay.observers import ObserverSettings, auto_block, build_layout, run_observer
from fdi_replay.robots import pendubot
from fdi_replay.robots.base import RobotModel
from fdi_replay.robots.urdf import panda_arm


def _log(n: int, N: int, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(N) / rate
    w = 0.3 + 0.2 * np.arange(n)
    q = 0.5 * np.sin(np.outer(t, w))
    qd = 0.5 * w * np.cos(np.outer(t, w))
    u = np.sin(np.outer(t, 1.3 * w))
    return t, q, qd, u


def _regressors(model: RobotModel, q: np.ndarray, qd: np.ndarray) -> float:
    t0 = time.perf_counter()
    both = getattr(model, "regressors", None)
    # the blocks run_observer makes them in
    block = auto_block(build_layout(model, "adapt-detect", ObserverSettings()))
    for a in range(0, q.shape[0], block):
        b = min(a + block, q.shape[0])
        if both is not None:
            both(q[a:b], qd[a:b])
        else:
            model.Y_p(q[a:b], qd[a:b])
            model.Y_alpha(q[a:b], qd[a:b])
    return time.perf_counter() - t0


def _observer(model: RobotModel, log: tuple[np.ndarray, ...], scheme: str, N: int) -> float:
    t, q, qd, u = (x[:N] for x in log)
    settings = ObserverSettings(gamma_alpha=1e-5, gamma_p=1e-5)
    t0 = time.perf_counter()
    run_observer(model, t, q, qd, u, scheme=scheme, settings=settings)  # type: ignore[arg-type]
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--adapt-seconds", type=float, default=None)
    args = ap.parse_args()
    N = round(args.seconds * args.rate)
    Na = N if args.adapt_seconds is None else min(N, round(args.adapt_seconds * args.rate))
    arm, pb = panda_arm(), pendubot()
    rows = []
    for name, model in (("pendubot (2 joints)", pb), ("panda (7 joints, URDF)", arm)):
        n = len(model.joint_names)
        log = _log(n, N, args.rate)
        # warm up the compiled kernels (numba caches them on disk)
        _observer(model, log, "adapt-detect", 2000)
        _regressors(model, log[1][:2000], log[2][:2000])
        t_reg = _regressors(model, log[1], log[2])
        t_nom = _observer(model, log, "nominal", N)
        t_ad = _observer(model, log, "adapt-detect", Na) * N / Na
        rows.append((name, t_reg, t_nom, t_ad))
        del log
    print(
        f"{N} samples ({args.seconds:g} s at {args.rate:g} Hz); adapt-and-detect measured on "
        f"{Na} samples{' and extrapolated' if Na < N else ''}"
    )
    print(
        f"{'model':24s} {'regressors':>11s} {'µs/sample':>10s} "
        f"{'nominal':>9s} {'adapt-detect':>13s}"
    )
    for name, t_reg, t_nom, t_ad in rows:
        print(f"{name:24s} {t_reg:10.1f}s {t_reg / N * 1e6:10.2f} {t_nom:8.1f}s {t_ad:12.1f}s")
    base = rows[0]
    r = rows[1]
    print(
        f"panda / pendubot: regressors ×{r[1] / base[1]:.1f}, nominal ×{r[2] / base[2]:.1f}, "
        f"adapt-detect ×{r[3] / base[3]:.1f}"
    )
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory: {peak:.0f} MB")


if __name__ == "__main__":
    main()
