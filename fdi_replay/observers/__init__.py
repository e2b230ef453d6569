"""Residual generators: nominal (4), adaptive (7), (9), (12), adapt-and-detect (14)–(15).

``run_observer(model, t_s, q, qd, u, scheme=...)`` returns a
:class:`~fdi_replay.results.ResidualResult`. The regressors ``Y_p``, ``Y_α``
are evaluated with NumPy for a block of samples at a time; the recursion runs in
a numba-compiled loop (``backend="numba"``, cached on disk) or in a plain
Python reference (``backend="reference"``) that tests hold it to.

Discrete time, on the sample times as given (uniform or not), h = t_k − t_{k−1}:

* The residual of (4)/(7)/(14) obeys (5) ``ṙ = −K r + K (u − α̂ − dp̂/dt)``
  (with p̂ = Y_p θ̂_p, α̂ = Y_α θ̂_α; for the nominal scheme the model's p and α).
  Over one sample interval the commanded torque is held (zero-order hold, as a
  digital controller applies it), α̂ — a continuous function of the state — is
  taken at its trapezoid mean, and p̂ varies linearly, so the forcing is constant:
  ``w̄ = u_{k−1} − (α̂_{k−1} + α̂_k)/2``, ``d_k = w̄ − (p̂_k − p̂_{k−1})/h``, and
  (5) is solved exactly over the period:
  ``r_k = e^{−Kh} r_{k−1} + (1 − e^{−Kh}) d_k``. The integral of (4) is carried
  as ``I_k = p̂_k + r_k/K``, so r = K (I − p̂) holds exactly at every sample
  (α̂_k and p̂_k from θ̂_{k−1}, α̂_{k−1} from θ̂_{k−1} too). A step fault u_f
  gives r_k = u_f (1 − e^{−K (t_k − t_f)}) at any rate: no overshoot, no sign
  alternation, 63.2 % at t_f + 1/K, where the trapezoid rule used before gave
  the factor (1 − Kh/2)/(1 + Kh/2) per sample (negative for K·h > 2). h = 0
  (a repeated time stamp) is the limit: the integral is unchanged, p̂ jumps.
* Exact discretisation makes any rate stable, not any rate useful: with
  K·h > :data:`~fdi_replay.observers.core.KH_MAX` the time constant 1/K is shorter
  than two samples and r follows the per-sample noise of the differenced
  velocities in dp̂/dt. :func:`~fdi_replay.observers.core.rate_check` names the
  largest K the rate supports; the pipeline reports it as a data-quality finding.
* ``r(0) = 0``: at a segment's first sample the integral is set to p̂ = Y_p θ̂_p.
* The updates (9)/(12)/(15), ``θ̂_k = θ̂_{k−1} + h Γ Φ_kᵀ K r_k`` with
  Φ_k = (D_k, Y_α,k) (D_k the difference quotient of (12)), are solved jointly
  with r_k, implicitly in θ̂_α. Over the sample, α̂ is taken with the new estimate:
  its trapezoid mean with θ̂_{k−1} plus ``Y_α,k (θ̂_k − θ̂_{k−1})``, so
  ``r_k = r⁰_k − C Y_α,k Δθ̂_α`` with r⁰_k the residual from θ̂_{k−1} and
  C = diag(1 − e^{−K_i h}). With Δθ̂_α = h Γ_α Y_α,kᵀ K r_k this is the linear system
  ``(I + C Y_α,k hΓ_α Y_α,kᵀ K) r_k = r⁰_k``, n×n for the shared vector of (9)/(12)
  and diagonal for (15), ``r_{k,i} = r⁰_{k,i} / (1 + (1 − e^{−K_i h}) h K_i Γ |Y_α,i|²)``.
  Its matrix is I plus C G K with G ⪰ 0, so eigenvalues ≥ 1: always solvable. Then θ̂_k
  follows from r_k, is projected onto the interval between lo·θ̂(0) and hi·θ̂(0) (a
  parameter with θ̂(0) = 0 stays at 0), and r_k is re-evaluated with the projected
  θ̂_k (unchanged when no bound is hit). As h → 0, C → K h and the step tends to the
  paper's (9)/(12)/(15), differing from the explicit Euler step by O(h). The explicit
  step multiplied the error by about ``e^{−Kh} − (1 − e^{−Kh}) h K Γ |Y_α,i|²`` per
  sample — below −1 (growing, alternating in sign) for h K Γ |Y_α|² large, e.g. a 30 Hz
  log; the coupled step's loop (held regressor) has eigenvalues λ with
  ``λ² − β (1 + e^{−Kh}) λ + β e^{−Kh} = 0``, β = 1/(1 + (1 − e^{−Kh}) h K Γ |Y_α|²):
  |λ|² = β e^{−Kh} < 1 and Re λ > 0, stable and non-alternating at any rate.
  θ̂_p enters r_k through p̂ with the coupling (1 − e^{−Kh}) K Γ_p Y_p Dᵀ, which is
  not sign-definite (Y_p·D ≈ ½ d|Y_p|²/dt), so (12) stays explicit in θ̂_p: with
  large K Γ_p Y_p·D on a slow log it can still alternate (then lower Γ_p).
* (12) uses ``(Y_p(t_k) − Y_p(t_j)) / (t_k − t_j)`` with t_j the sample nearest
  to ``t_k − T`` before t_k in the same segment — on a uniform grid with T a
  multiple of the period, exactly the paper's (Y_p(t) − Y_p(t − T))/T.
* Segments restart the observer (r = 0, integral at p̂(start)); the parameter
  estimates carry over from the end of the previous segment.

Blocked processing carries the whole state across blocks, so any ``block_size``
gives bit-identical results.
"""

from __future__ import annotations

from fdi_replay.observers.core import (
    DEFAULT_BLOCK,
    KH_MAX,
    Backend,
    auto_block,
    rate_check,
    run_observer,
)
from fdi_replay.observers.layout import Layout, build_layout
from fdi_replay.observers.settings import ObserverSettings

__all__ = [
    "DEFAULT_BLOCK",
    "KH_MAX",
    "Backend",
    "Layout",
    "ObserverSettings",
    "auto_block",
    "build_layout",
    "rate_check",
    "run_observer",
]
