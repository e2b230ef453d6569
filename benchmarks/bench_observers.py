"""Speed of the residual generators: adapt-and-detect, 2 joints, one hour at 1 kHz.

    python benchmarks/bench_observers.py            # 3.6 M samples (about a minute)
    python benchmarks/bench_observers.py --seconds 60 --reference-samples 5000

Prints, on one core (CPU time of the running thread, as the machine is shared):
samples/s of the compiled core alone (target ≥ 5 M/s), of
the plain reference on a shorter slice, their ratio (target ≥ 50×), the
regressor evaluation time (vectorised NumPy, reported separately), the whole
``run_observer`` call, and peak memory (target < 1 GB). The trajectory is
synthetic and smooth (sums of sines), with torques from the model's inverse
dynamics, so the estimates adapt as on a real log.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import tracemalloc

import numpy as np

from fdi_replay.observers import ObserverSettings, build_layout, run_observer
from fdi_replay.observers._kernel import observer_kernel
from fdi_replay.observers.core import DEFAULT_BLOCK, finite_difference, lag_index
from fdi_replay.robots import PlanarTwoR, pendubot
from fdi_replay.robots.base import packed_regressors


def trajectory(model: PlanarTwoR, N: int, rate: float = 1000.0) -> tuple[np.ndarray, ...]:
    """t, q, q̇, u for N samples; built in chunks to keep temporaries small."""
    t = np.arange(N, dtype=np.float64) / rate
    q = np.empty((N, 2))
    qd = np.empty((N, 2))
    u = np.empty((N, 2))
    w = np.array([[0.7, 1.9], [1.3, 2.9]])  # rad/s, two tones per joint
    amp = np.array([[0.5, 0.2], [0.8, 0.3]])
    for a in range(0, N, 1 << 18):
        b = min(a + (1 << 18), N)
        tt = t[a:b, None, None]
        q[a:b] = (amp * np.sin(w * tt)).sum(axis=2)
        qd[a:b] = (amp * w * np.cos(w * tt)).sum(axis=2)
        qdd = (-amp * w**2 * np.sin(w * tt)).sum(axis=2)
        u[a:b] = (
            np.einsum("nij,nj->ni", model.mass_matrix(q[a:b]), qdd)
            + model.coriolis(q[a:b], qd[a:b]) + model.gravity(q[a:b])
            + model.viscous * qd[a:b] + model.coulomb * np.sign(qd[a:b])
        )  # fmt: skip
    return t, q, qd, u


def split_timing(
    model: PlanarTwoR, data: tuple[np.ndarray, ...], settings: ObserverSettings, block: int
) -> tuple[float, float, np.ndarray]:
    """The blocked loop of run_observer, timing regressors and the kernel apart."""
    t, q, qd, u = data
    N, n = q.shape
    lay = build_layout(model, "adapt-detect", settings)
    K = settings.K_vector(model.joint_names)
    T = 1.0 / 1000.0
    r_out = np.empty((N, n))
    th_out = np.empty((lay.theta0.shape[0], N))
    theta, integ, r, g, tprev = (
        lay.theta0.copy(),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.zeros(1),
    )
    t_reg = t_core = 0.0
    p_entries, a_entries = lay.p_entries, lay.a_entries  # packed as run_observer reads them
    index = lay.kernel_index
    for a in range(0, N, block):
        b = min(a + block, N)
        c0 = time.thread_time()
        j = lag_index(t, T, 0, a, b)
        j0 = int(j.min())
        Yp_ext, Ya_ext = packed_regressors(model, q[j0:b], qd[j0:b], p_entries, a_entries)
        Yp, Ya = Yp_ext[a - j0 :], Ya_ext[a - j0 :]
        D = finite_difference(t, Yp, Yp_ext[j - j0], a, j)
        c1 = time.thread_time()
        observer_kernel(
            t[a:b], u[a:b], Ya, Yp, D, K, lay.gamma, lay.lo, lay.hi,
            *index,
            True, True, lay.coupled, a == 0, integ, r, g, theta, tprev, r_out[a:b], th_out,
            True, a, 1,
        )  # fmt: skip
        c2 = time.thread_time()
        t_reg += c1 - c0
        t_core += c2 - c1
    return t_reg, t_core, r_out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0, help="log length at 1 kHz")
    ap.add_argument("--reference-samples", type=int, default=20_000)
    ap.add_argument("--block", type=int, default=DEFAULT_BLOCK)
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    model = pendubot()
    settings = ObserverSettings()  # the paper's: K = 50, Γ = 0.01, T = 1 ms, 90 %
    N = round(args.seconds * 1000.0) + 1
    t, q, qd, u = trajectory(model, N)

    # compile (or load from the numba cache) outside the timed region
    run_observer(model, t[:100], q[:100], qd[:100], u[:100], scheme="adapt-detect")

    # pass 1 touches fresh memory (in a VM the host backs each new page on first use);
    # pass 2 is the steady state. Times are CPU seconds of this thread: the machine is
    # shared, and wall-clock time would count other processes.
    t_core_first = split_timing(model, (t, q, qd, u), settings, args.block)[1]
    t_reg, t_core, _ = split_timing(model, (t, q, qd, u), settings, args.block)
    core_rate = N / t_core

    tracemalloc.start()
    c0 = time.thread_time()
    res = run_observer(model, t, q, qd, u, scheme="adapt-detect", settings=settings,
                       block_size=args.block)  # fmt: skip
    t_full = time.thread_time() - c0
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    M = min(args.reference_samples, N)
    c0 = time.thread_time()
    ref = run_observer(model, t[:M], q[:M], qd[:M], u[:M], scheme="adapt-detect",
                       settings=settings, backend="reference")  # fmt: skip
    t_ref = time.thread_time() - c0
    ref_rate = M / t_ref
    err = float(np.abs(ref.r - res.r[:M]).max())
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB

    inputs = sum(x.nbytes for x in (t, q, qd, u))
    outputs = res.r.nbytes + sum(v.nbytes for v in res.theta.values())
    print(f"adapt-and-detect, 2 joints, {N:,} samples ({args.seconds:g} s at 1 kHz), "
          f"block {args.block:,}, 1 core")  # fmt: skip
    print(f"  compiled core      {core_rate / 1e6:8.2f} M samples/s  ({t_core:6.2f} s)"
          f"   target >= 5 M/s: {'ok' if core_rate >= 5e6 else 'MISSED'}")  # fmt: skip
    print(f"    (first pass, fresh memory: {N / t_core_first / 1e6:.2f} M samples/s)")
    print(f"  regressors (NumPy) {N / t_reg / 1e6:8.2f} M samples/s  ({t_reg:6.2f} s)")
    print(f"  run_observer total {N / t_full / 1e6:8.2f} M samples/s  ({t_full:6.2f} s)")
    print(f"  reference          {ref_rate / 1e3:8.1f} k samples/s  ({t_ref:6.2f} s on {M:,})")
    ratio = core_rate / ref_rate
    print(f"  ratio core/reference {ratio:8.0f}x   target >= 50x: "
          f"{'ok' if ratio >= 50 else 'MISSED'}   (max |r| difference {err:.1e} N·m)")  # fmt: skip
    print(f"  memory: inputs {inputs / 2**20:6.0f} MiB, outputs {outputs / 2**20:6.0f} MiB, "
          f"run_observer peak allocations {traced_peak / 2**20:6.0f} MiB")  # fmt: skip
    print(f"  peak RSS of the whole process {rss / 2**20:6.0f} MiB   target < 1 GiB: "
          f"{'ok' if rss < 2**30 else 'MISSED'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
