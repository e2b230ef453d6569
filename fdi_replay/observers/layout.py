"""Parameter layout of each scheme: names, θ̂(0), Γ, bounds and the row→θ maps.

The nominal and adaptive schemes use one parameter vector ``[θ_p, θ_α]`` shared
by all joints (7), (9), (12); adapt-and-detect gives joint ``i`` its own copies
``[θ_p^i, θ_α^i]`` of only the non-zero columns of its rows (13)–(15).

Names: ``"<param>"`` for the shared vector, ``"<joint>.<param>"`` for per-joint
copies. θ_p and θ_α are separate parametrizations (paper Sec. IV); where a
coefficient appears in both (the planar 2R's ``a2``), the θ_p entry is called
``"a2_p"`` and the θ_α entry ``"a2"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import UsageError
from fdi_replay.observers.settings import Gain, ObserverSettings
from fdi_replay.results import Scheme
from fdi_replay.robots.base import Entries, FloatArray, RobotModel

__all__ = ["Layout", "build_layout"]

IntArray = NDArray[np.int64]
DEFAULT_GAMMA = 0.01


@dataclass(frozen=True)
class Layout:
    """Flat parameter vector of one scheme and how each joint's rows use it.

    Entry ``j`` is model parameter ``model_names[j]`` of group ``groups[j]``
    (``"p"`` or ``"alpha"``; ``columns[j]`` is its column in Y_p or Y_α) owned by
    joint ``owners[j]`` (``-1``: shared). For joint ``i``, the pairs
    ``(a_col[m], a_par[m])``, ``m ∈ [a_ptr[i], a_ptr[i+1])``, say that column
    ``a_col[m]`` of row ``i`` of Y_α multiplies θ[a_par[m]]; likewise for Y_p.
    """

    scheme: Scheme
    names: tuple[str, ...]
    model_names: tuple[str, ...]
    groups: tuple[str, ...]
    columns: tuple[int, ...]
    owners: tuple[int, ...]
    theta0: FloatArray
    gamma: FloatArray
    lo: FloatArray
    hi: FloatArray
    a_ptr: IntArray
    a_col: IntArray
    a_par: IntArray
    p_ptr: IntArray
    p_col: IntArray
    p_par: IntArray

    @property
    def adapt(self) -> bool:
        """Whether the estimates are updated (not for the nominal scheme)."""
        return self.scheme != "nominal"

    @property
    def kernel_index(self) -> tuple[NDArray[np.uint64], ...]:
        """``a_ptr``, ``a_par``, ``p_ptr``, ``p_par`` as the observer kernel takes them:
        unsigned, so an index read from them needs no wrap-around check (a compare and
        an add per read; a 7-joint arm's sample is 40 % quicker). A negative entry, which
        would wrap to an index far past the arrays, is refused."""
        arrays = (self.a_ptr, self.a_par, self.p_ptr, self.p_par)
        if any(x.size and int(x.min()) < 0 for x in arrays):
            raise ValueError(f"{self.scheme} layout: negative parameter index")
        return tuple(x.astype(np.uint64) for x in arrays)

    @property
    def p_entries(self) -> Entries:
        """(row, column) of each Y_p entry the rows read, in the kernel's order (m)."""
        return np.repeat(np.arange(self.p_ptr.size - 1), np.diff(self.p_ptr)), self.p_col

    @property
    def a_entries(self) -> Entries:
        """(row, column) of each Y_α entry the rows read, in the kernel's order (m)."""
        return np.repeat(np.arange(self.a_ptr.size - 1), np.diff(self.a_ptr)), self.a_col

    @property
    def coupled(self) -> bool:
        """Whether some θ̂_α entry multiplies a column in two joints' rows (the shared
        vector of (9)); adapt-and-detect's per-joint copies (15) never are, so its
        parameter step decouples joint by joint."""
        owner: dict[int, int] = {}
        for i in range(self.a_ptr.shape[0] - 1):
            for j in self.a_par[self.a_ptr[i] : self.a_ptr[i + 1]].tolist():
                if owner.setdefault(j, i) != i:
                    return True
        return False

    @property
    def separate(self) -> bool:
        """Whether every θ̂ entry is read by exactly one packed entry of one joint's rows
        (adapt-and-detect's copies (13)–(15)), so that a joint's update and projection
        touch no other joint's entries."""
        used = np.concatenate([self.a_par, self.p_par])
        P = self.theta0.shape[0]
        return bool(used.size == P and np.unique(used).size == P)

    def describe(self) -> dict[str, dict[str, object]]:
        """Per result name: group, model parameter, owning joint (for reports)."""
        return {
            n: {"group": g, "param": m, "owner": o}
            for n, g, m, o in zip(
                self.names, self.groups, self.model_names, self.owners, strict=True
            )
        }


def build_layout(model: RobotModel, scheme: Scheme, settings: ObserverSettings) -> Layout:
    """Resolve names, initial values, gains and bounds of ``scheme`` for ``model``."""
    p_names = tuple(model.theta_p_names)
    a_names = tuple(model.theta_alpha_names)
    p_val = np.asarray(model.theta_p(), dtype=np.float64)
    a_val = np.asarray(model.theta_alpha(), dtype=np.float64)
    joints = tuple(model.joint_names)
    n = len(joints)

    def p_label(c: int) -> str:
        return f"{p_names[c]}_p" if p_names[c] in a_names else p_names[c]

    names: list[str] = []
    model_names: list[str] = []
    groups: list[str] = []
    columns: list[int] = []
    owners: list[int] = []
    values: list[float] = []
    a_pairs: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    p_pairs: list[list[tuple[int, int]]] = [[] for _ in range(n)]

    def add(name: str, group: str, col: int, owner: int) -> int:
        names.append(name)
        model_names.append(p_names[col] if group == "p" else a_names[col])
        groups.append(group)
        columns.append(col)
        owners.append(owner)
        values.append(float(p_val[col] if group == "p" else a_val[col]))
        return len(names) - 1

    if scheme in ("nominal", "adaptive"):
        p_index = [add(p_label(c), "p", c, -1) for c in range(len(p_names))]
        a_index = [add(a_names[c], "alpha", c, -1) for c in range(len(a_names))]
        for i in range(n):
            rc = model.row_columns(i)
            p_pairs[i] = [(c, p_index[c]) for c in rc.p]
            a_pairs[i] = [(c, a_index[c]) for c in rc.alpha]
    elif scheme == "adapt-detect":
        for i, jn in enumerate(joints):
            rc = model.row_columns(i)
            p_pairs[i] = [(c, add(f"{jn}.{p_label(c)}", "p", c, i)) for c in rc.p]
            a_pairs[i] = [(c, add(f"{jn}.{a_names[c]}", "alpha", c, i)) for c in rc.alpha]
    else:
        raise UsageError(f"unknown scheme {scheme!r}; use nominal, adaptive or adapt-detect")

    nominal = np.array(values, dtype=np.float64)
    if scheme == "nominal":
        theta0 = nominal.copy()
        gamma = np.zeros_like(theta0)
    else:
        theta0 = settings.init_fraction * nominal
        _apply_theta0(theta0, settings.theta0, names, model_names)
        gamma = np.empty_like(theta0)
        for group, gain, label, model_group in (
            ("p", settings.gamma_p, "gamma_p", p_names),
            ("alpha", settings.gamma_alpha, "gamma_alpha", a_names),
        ):
            idx = [j for j, g in enumerate(groups) if g == group]
            gamma[idx] = _resolve_gain(
                label,
                gain,
                [names[j] for j in idx],
                [model_names[j] for j in idx],
                model_group,
            )
    lo_f, hi_f = settings.bounds
    # bounds on the interval between lo·θ̂(0) and hi·θ̂(0): correct for negative
    # values; θ̂(0) = 0 gives [0, 0], i.e. the parameter stays fixed.
    lo = np.minimum(lo_f * theta0, hi_f * theta0)
    hi = np.maximum(lo_f * theta0, hi_f * theta0)

    def pack(pairs: list[list[tuple[int, int]]]) -> tuple[IntArray, IntArray, IntArray]:
        ptr = np.zeros(n + 1, dtype=np.int64)
        ptr[1:] = np.cumsum([len(x) for x in pairs])
        flat = [pc for row in pairs for pc in row]
        col = np.array([c for c, _ in flat], dtype=np.int64)
        par = np.array([j for _, j in flat], dtype=np.int64)
        return ptr, col, par

    a_ptr, a_col, a_par = pack(a_pairs)
    p_ptr, p_col, p_par = pack(p_pairs)
    return Layout(
        scheme=scheme,
        names=tuple(names),
        model_names=tuple(model_names),
        groups=tuple(groups),
        columns=tuple(columns),
        owners=tuple(owners),
        theta0=theta0,
        gamma=gamma,
        lo=lo,
        hi=hi,
        a_ptr=a_ptr,
        a_col=a_col,
        a_par=a_par,
        p_ptr=p_ptr,
        p_col=p_col,
        p_par=p_par,
    )


def _apply_theta0(
    theta0: FloatArray,
    overrides: Mapping[str, float],
    names: Sequence[str],
    model_names: Sequence[str],
) -> None:
    known = set(names) | set(model_names)
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise UsageError(f"theta0: unknown parameter(s) {unknown}; known: {sorted(known)}")
    for j, (name, mname) in enumerate(zip(names, model_names, strict=True)):
        if name in overrides:
            theta0[j] = float(overrides[name])
        elif mname in overrides:
            theta0[j] = float(overrides[mname])


def _resolve_gain(
    label: str,
    gain: Gain,
    names: Sequence[str],
    model_names: Sequence[str],
    model_group: Sequence[str],
) -> FloatArray:
    """Γ per flat entry: scalar; sequence in the model's order; mapping by name."""
    if isinstance(gain, Mapping):
        known = set(names) | set(model_group)
        unknown = sorted(set(gain) - known)
        if unknown:
            raise UsageError(f"{label}: unknown parameter(s) {unknown}; known: {sorted(known)}")
        return np.array(
            [
                float(gain.get(nm, gain.get(mn, DEFAULT_GAMMA)))
                for nm, mn in zip(names, model_names, strict=True)
            ],
            dtype=np.float64,
        )
    if isinstance(gain, Sequence) and not isinstance(gain, str):
        if len(gain) != len(model_group):
            raise UsageError(
                f"{label} has {len(gain)} values but the model has {len(model_group)} "
                f"parameters ({list(model_group)})"
            )
        by_name = dict(zip(model_group, (float(v) for v in gain), strict=True))
        return np.array([by_name[mn] for mn in model_names], dtype=np.float64)
    return np.full(len(names), float(gain), dtype=np.float64)
