"""Base parameters: the identifiable combinations of the standard parameters.

See :mod:`fdi_replay.robots.urdf` (Identifiability).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.urdf.chain import Chain


def _base_reduction(Y: FloatArray, tol: float = 1e-9) -> tuple[tuple[int, ...], FloatArray]:
    """Kept columns of Y (stacked rows × columns) and the map θ_base = G θ_std.

    Columns are scanned in order; one is kept when it is not zero (up to 1e-10 of
    the largest) and its residual after projection on the kept ones is above
    ``tol`` times its norm. ``G`` (kept, all) holds
    ``θ_b[j] = θ[kept_j] + Σ_d β_jd θ[d]`` with ``Y[:, d] = Σ_j β_jd Y[:, kept_j]``.
    """
    A = Y.reshape(-1, Y.shape[-1])
    scale = np.abs(A).max(axis=0)
    kept: list[int] = []
    Q = np.zeros((A.shape[0], 0))
    floor = 1e-10 * float(scale.max()) if scale.size else 0.0
    for c in range(A.shape[1]):
        if scale[c] <= floor:  # zero up to rounding (e.g. cos(π/2) = 6e-17 in a placement)
            continue
        col = A[:, c] / scale[c]
        res = col - Q @ (Q.T @ col)
        res = res - Q @ (Q.T @ res)
        nr = float(np.linalg.norm(res))
        if nr > tol * float(np.linalg.norm(col)):
            kept.append(c)
            Q = np.concatenate([Q, (res / nr)[:, None]], axis=1)
    G = np.zeros((len(kept), A.shape[1]))
    if kept:
        beta, *_ = np.linalg.lstsq(A[:, kept], A, rcond=None)
        beta[np.abs(beta) < 1e-10] = 0.0  # independent columns: exactly zero
        G[:, :] = beta
        G[:, kept] = np.eye(len(kept))
    return tuple(kept), G


@dataclass(frozen=True)
class Reduced:
    cols: tuple[int, ...]
    G: FloatArray
    names: tuple[str, ...]
    theta: FloatArray


def reduce_columns(Y: FloatArray, std_names: Sequence[str], theta_std: FloatArray) -> Reduced:
    kept, G = _base_reduction(Y)
    names = []
    for j, c in enumerate(kept):
        folded = np.count_nonzero(G[j]) > 1
        names.append(std_names[c] + ("+" if folded else ""))
    return Reduced(kept, G, tuple(names), G @ theta_std)


def random_states(chain: Chain, samples: int, seed: int) -> tuple[FloatArray, FloatArray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, (samples, chain.n))
    qd = rng.uniform(-2.0, 2.0, (samples, chain.n))
    return q, qd


def row_basis(Y: FloatArray, tol: float = 1e-12) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Non-zero columns of one row's regressor (N, P), and those among them that
    depend linearly on earlier ones within this row (unidentifiable from it)."""
    nz = [c for c in range(Y.shape[1]) if np.abs(Y[:, c]).max() > tol]
    kept_local, _ = _base_reduction(Y[:, nz][:, None, :])
    kept = {nz[c] for c in kept_local}
    return tuple(nz), tuple(c for c in nz if c not in kept)
