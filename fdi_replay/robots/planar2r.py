"""Planar 2R arm in a vertical plane (Pendubot, acrobot, double pendulum).

Dynamic coefficients follow Sciavicco–Siciliano as in the paper (Sec. VI), with
``q = 0`` hanging down, ``d_i`` the centre-of-mass distance of link ``i`` from
joint ``i`` and ``I_i`` the inertia about that centre of mass::

    a1 = I1 + m1 d1² + I2 + m2 (l1² + d2²)    a2 = m2 l1 d2    a3 = I2 + m2 d2²
    a4 = g (m1 d1 + m2 l1)                    a5 = g m2 d2

    M = [[a1 + 2 a2 c2,      a3 + a6 + a2 c2],
         [a3 + a6 + a2 c2,   a3            ]]

``a6`` is zero in the paper's form. Rotor inertia of a motor carried on link 1
(joint 2's motor, rotor inertia ``Ir`` about its axis, gear ratio ``gr``) adds
``Ir`` to ``M11``, ``gr·Ir`` to ``M12`` and ``gr²·Ir`` to ``M22`` (its kinetic energy
is ½ Ir (q̇1 + gr q̇2)²; a negative ``gr`` means the rotor turns against its joint,
as in models that write ``M12 = … − gr·Ir``). Folding those
into ``a1``/``a3`` leaves a constant off-diagonal remainder ``a6 = gr Ir (1 − gr)``,
which the model and its regressors carry as an extra θ_p column whenever it is
non-zero, so ``p = Y_p θ_p`` still holds exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fdi_replay.robots.base import FloatArray, RowColumns
from fdi_replay.robots.profile import RobotProfile

__all__ = ["G", "PlanarTwoR", "pendubot"]

G = 9.81

_ALPHA_NAMES = ("a2", "a4", "a5", "Fv1", "Fc1", "Fv2", "Fc2")


@dataclass(frozen=True)
class PlanarTwoR:
    """A planar 2R robot in dynamic-coefficient form (see module docstring).

    θ_p = (a1, a2, a3[, a6]) and θ_α = (a2, a4, a5, Fv1, Fc1, Fv2, Fc2),
    the paper's parametrization (Sec. VI).
    """

    a1: float
    a2: float
    a3: float
    a4: float
    a5: float
    fv: tuple[float, float] = (0.0, 0.0)
    fc: tuple[float, float] = (0.0, 0.0)
    a6: float = 0.0
    joints: tuple[str, str] = ("joint1", "joint2")
    actuation: tuple[bool, bool] = (True, False)
    label: str = "planar2r"
    extras: dict[str, float] = field(default_factory=dict, compare=False)
    #: v_s [rad/s] of a smooth Coulomb friction F_c·tanh(q̇/v_s); 0: F_c·sign(q̇) (paper)
    coulomb_velocity: float = 0.0
    #: actuator model, threshold model and analysis settings from the robot file
    profile: RobotProfile | None = field(default=None, compare=False)

    # --- identity -----------------------------------------------------------------
    @property
    def name(self) -> str:
        """Model name."""
        return self.label

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in model order."""
        return self.joints

    @property
    def actuated(self) -> tuple[bool, ...]:
        """Which joints are driven."""
        return self.actuation

    @property
    def _has_a6(self) -> bool:
        return self.a6 != 0.0

    @property
    def theta_p_names(self) -> tuple[str, ...]:
        """θ_p names: (a1, a2, a3) plus a6 when the rotor coupling is non-zero."""
        return ("a1", "a2", "a3", "a6") if self._has_a6 else ("a1", "a2", "a3")

    @property
    def theta_alpha_names(self) -> tuple[str, ...]:
        """θ_α names: (a2, a4, a5, Fv1, Fc1, Fv2, Fc2)."""
        return _ALPHA_NAMES

    def theta_p(self) -> FloatArray:
        """Nominal θ_p."""
        vals = [self.a1, self.a2, self.a3] + ([self.a6] if self._has_a6 else [])
        return np.array(vals, dtype=np.float64)

    def theta_alpha(self) -> FloatArray:
        """Nominal θ_α."""
        return np.array(
            [self.a2, self.a4, self.a5, self.fv[0], self.fc[0], self.fv[1], self.fc[1]],
            dtype=np.float64,
        )

    @property
    def viscous(self) -> FloatArray:
        """F_v = diag(Fv1, Fv2)."""
        return np.array(self.fv, dtype=np.float64)

    @property
    def coulomb(self) -> FloatArray:
        """F_c = diag(Fc1, Fc2)."""
        return np.array(self.fc, dtype=np.float64)

    def coefficients(self) -> dict[str, float]:
        """All dynamic coefficients by name."""
        return {
            "a1": self.a1, "a2": self.a2, "a3": self.a3, "a4": self.a4, "a5": self.a5,
            "a6": self.a6, "Fv1": self.fv[0], "Fv2": self.fv[1],
            "Fc1": self.fc[0], "Fc2": self.fc[1],
        }  # fmt: skip

    # --- regressors (paper Sec. VI) -------------------------------------------------
    def Y_p(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Y_p = [[q̇1, c2(2q̇1 + q̇2), q̇2, (q̇2)], [0, c2 q̇1, q̇1 + q̇2, (q̇1)]]."""
        q, qd = _as2(q), _as2(qd)
        c2 = np.cos(q[:, 1])
        qd1, qd2 = qd[:, 0], qd[:, 1]
        P = 4 if self._has_a6 else 3
        Y = np.zeros((q.shape[0], 2, P))
        Y[:, 0, 0] = qd1
        Y[:, 0, 1] = c2 * (2.0 * qd1 + qd2)
        Y[:, 0, 2] = qd2
        Y[:, 1, 1] = c2 * qd1
        Y[:, 1, 2] = qd1 + qd2
        if self._has_a6:
            Y[:, 0, 3] = qd2
            Y[:, 1, 3] = qd1
        return Y

    def Y_alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Y_α = [[0, s1, s12, q̇1, sgn q̇1, 0, 0], [s2 q̇1(q̇1+q̇2), 0, s12, 0, 0, q̇2, sgn q̇2]]."""
        q, qd = _as2(q), _as2(qd)
        s1 = np.sin(q[:, 0])
        s2 = np.sin(q[:, 1])
        s12 = np.sin(q[:, 0] + q[:, 1])
        qd1, qd2 = qd[:, 0], qd[:, 1]
        Y = np.zeros((q.shape[0], 2, 7))
        Y[:, 0, 1] = s1
        Y[:, 0, 2] = s12
        Y[:, 0, 3] = qd1
        Y[:, 0, 4] = self.coulomb_shape(qd1)
        Y[:, 1, 0] = s2 * qd1 * (qd1 + qd2)
        Y[:, 1, 2] = s12
        Y[:, 1, 5] = qd2
        Y[:, 1, 6] = self.coulomb_shape(qd2)
        return Y

    def coulomb_shape(self, qd: FloatArray) -> FloatArray:
        """sign(q̇), or tanh(q̇/v_s) when ``coulomb_velocity`` v_s > 0."""
        if self.coulomb_velocity > 0:
            out: FloatArray = np.tanh(np.asarray(qd) / self.coulomb_velocity)
            return out
        return np.sign(qd)

    def row_columns(self, i: int) -> RowColumns:
        """Paper Sec. VI: θ_α^1 = (a4, a5, Fv1, Fc1), θ_α^2 = (a2, a5, Fv2, Fc2),
        θ_p^1 = (a1, a2, a3[, a6]), θ_p^2 = (a2, a3[, a6])."""
        extra = (3,) if self._has_a6 else ()
        if i == 0:
            return RowColumns(p=(0, 1, 2, *extra), alpha=(1, 2, 3, 4))
        if i == 1:
            return RowColumns(p=(1, 2, *extra), alpha=(0, 2, 5, 6))
        raise IndexError(f"planar 2R has joints 0 and 1, not {i}")

    # --- dynamics ---------------------------------------------------------------------
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q), (N, 2, 2)."""
        q = _as2(q)
        c2 = np.cos(q[:, 1])
        M = np.empty((q.shape[0], 2, 2))
        M[:, 0, 0] = self.a1 + 2.0 * self.a2 * c2
        M[:, 0, 1] = M[:, 1, 0] = self.a3 + self.a6 + self.a2 * c2
        M[:, 1, 1] = self.a3
        return M

    def coriolis(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """c(q, q̇) = [−a2 q̇2 (q̇2 + 2 q̇1) s2, a2 q̇1² s2]."""
        q, qd = _as2(q), _as2(qd)
        s2 = np.sin(q[:, 1])
        qd1, qd2 = qd[:, 0], qd[:, 1]
        return np.stack([-self.a2 * qd2 * (qd2 + 2.0 * qd1) * s2, self.a2 * qd1**2 * s2], axis=1)

    def gravity(self, q: FloatArray) -> FloatArray:
        """g(q) = [a4 s1 + a5 s12, a5 s12]."""
        q = _as2(q)
        s12 = np.sin(q[:, 0] + q[:, 1])
        return np.stack([self.a4 * np.sin(q[:, 0]) + self.a5 * s12, self.a5 * s12], axis=1)

    def momentum(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """p = M(q) q̇ (2)."""
        out: FloatArray = np.einsum("nij,nj->ni", self.mass_matrix(q), _as2(qd))
        return out

    def alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """α of (3): −½ q̇ᵀ ∂M/∂q_i q̇ + g_i + F_vi q̇_i + F_ci sign(q̇_i)."""
        q, qd = _as2(q), _as2(qd)
        s2 = np.sin(q[:, 1])
        qd1, qd2 = qd[:, 0], qd[:, 1]
        out = self.gravity(q) + self.viscous * qd + self.coulomb * self.coulomb_shape(qd)
        out[:, 1] += self.a2 * s2 * qd1 * (qd1 + qd2)
        return out

    # --- construction ---------------------------------------------------------------
    @classmethod
    def from_physical(
        cls,
        *,
        m1: float,
        m2: float,
        l1: float,
        d1: float,
        d2: float,
        I1: float,
        I2: float,
        fv: tuple[float, float] = (0.0, 0.0),
        fc: tuple[float, float] = (0.0, 0.0),
        g: float = G,
        inertia_about: str = "com",
        rotor_inertia: tuple[float, float] = (0.0, 0.0),
        gear_ratio: tuple[float, float] = (1.0, 1.0),
        **kwargs: object,
    ) -> PlanarTwoR:
        """Build from masses, lengths, centres of mass and inertias.

        ``inertia_about`` is ``"com"`` (I_i about link i's centre of mass, the
        paper's convention) or ``"joint"`` (about joint i's axis). Rotor ``k``
        (inertia about its own axis, before the gear) adds ``gr_k² Ir_k`` on its
        joint; rotor 2 rides on link 1 and also couples as in the module docstring
        (gear ratios are signed: negative when the rotor turns against its joint).
        """
        if inertia_about == "joint":
            I1, I2 = I1 - m1 * d1**2, I2 - m2 * d2**2
        elif inertia_about != "com":
            raise ValueError(f"inertia_about must be 'com' or 'joint', not {inertia_about!r}")
        ir1, ir2 = rotor_inertia
        gr1, gr2 = gear_ratio
        a1 = I1 + m1 * d1**2 + I2 + m2 * (l1**2 + d2**2) + gr1**2 * ir1 + gr2**2 * ir2
        a3 = I2 + m2 * d2**2 + gr2**2 * ir2
        # M11 gets ir2 (rotor 2 turning with link 1) and M12 gets gr2·ir2; the model
        # writes M11 = a1 + 2a2c2, M12 = a3 + a6 + a2c2, so fold ir2 into a1 and the
        # rest of the coupling into a6.
        a1 += ir2 - gr2**2 * ir2
        a6 = gr2 * ir2 - gr2**2 * ir2
        return cls(
            a1=a1, a2=m2 * l1 * d2, a3=a3, a4=g * (m1 * d1 + m2 * l1), a5=g * m2 * d2,
            fv=fv, fc=fc, a6=a6, **kwargs,  # type: ignore[arg-type]
        )  # fmt: skip


def pendubot() -> PlanarTwoR:
    """The paper's Pendubot (footnote 2): joint 1 driven, joint 2 passive."""
    return PlanarTwoR.from_physical(
        m1=0.193, m2=0.073, l1=0.1492, d1=0.1032, d2=0.084, I1=0.0015, I2=1.949e-4,
        fv=(5.753e-4, 0.28e-4), fc=(0.0052, 0.0001), label="pendubot",
    )  # fmt: skip


def _as2(x: FloatArray) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    return a.reshape(1, -1) if a.ndim == 1 else a
