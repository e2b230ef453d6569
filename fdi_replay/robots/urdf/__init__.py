"""Any serial (or tree-shaped) arm from its URDF, with Pinocchio as the parser.

Pinocchio (``pip install 'fdi-replay[urdf]'``) reads the URDF: joint placements,
axes, merged link inertias and gravity. The regressors are then evaluated here
with NumPy, vectorised over all samples, from the same spatial-vector algebra
Pinocchio uses (its own functions check them in the tests).

Parameters. Link ``k`` has the 10 standard inertial parameters in Pinocchio's
order, about the origin of its joint frame,
``φ_k = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)``, and joint
``i`` a viscous ``F_v,i`` and a Coulomb ``F_c,i`` coefficient. With ``K(u, w)``
the coefficients of the bilinear form ``uᵀ 𝕀(φ) w`` (spatial inertia 𝕀), joint
axes ``S_i``, body twists ``v_k`` and the gravity acceleration ``a_g`` (all moved
into link ``k``'s frame), row ``i`` of the regressors has, for each link ``k`` in
the subtree of joint ``i``::

    Y_p[i, φ_k] = K(S_i, v_k)                             p = M q̇     (2)
    Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)         α of (3)

The second term is ∂T/∂q_i = ½ q̇ᵀ ∂M/∂q_i q̇ = (Cᵀq̇)_i, T the kinetic energy,
i.e. Pinocchio's regressor at (q, q̇, 0) minus the Ṁq̇ term; Y_α also carries
``q̇_i`` and ``sign q̇_i`` in the friction columns of joint ``i`` (zero in Y_p).

Identifiability. Many standard parameters do not show in the dynamics at all or
only in fixed combinations. θ_p and θ_α are therefore the *base* parameters of
Y_p and of Y_α (each reduced on its own): scanning the standard columns in order
over random states, a column is kept when it is not a linear combination of
those kept before it, and a dropped column's value is added to the kept ones
with its exact combination coefficients, so ``Y_p θ_p = M q̇`` and ``Y_α θ_α = α``
still hold exactly. A base entry keeps the name of its standard column with a
``+`` when something was folded into it (e.g. ``"panda_joint2.Izz+"``).
Standard parameters that are not identifiable are thus dropped from every row
(folded into identifiable ones). For adapt-and-detect (13)–(15), row ``i`` then
takes the base columns that are non-zero over random states. Should a row still
have base columns it cannot tell apart (linearly dependent within that row
alone; none on the Panda), they stay in the row, because dropping one would
change the row's nominal torque with no copy left to carry it; they are listed
in :attr:`UrdfRobot.row_unidentifiable`. See :func:`load_urdf` for the TOML beside a URDF.
"""

from __future__ import annotations

from fdi_replay.robots.urdf.chain import PHI_NAMES, Chain, chain_from_pinocchio, standard_regressors
from fdi_replay.robots.urdf.load import (
    INSTALL_HINT,
    PANDA_ARM,
    load_urdf,
    panda_arm,
    panda_urdf,
    require_pinocchio,
)
from fdi_replay.robots.urdf.robot import UrdfRobot

__all__ = [
    "INSTALL_HINT",
    "PANDA_ARM",
    "PHI_NAMES",
    "Chain",
    "UrdfRobot",
    "chain_from_pinocchio",
    "load_urdf",
    "panda_arm",
    "panda_urdf",
    "require_pinocchio",
    "standard_regressors",
]
