"""Residual generators: nominal (4), adaptive (7), (9), (12), adapt-and-detect (14)–(15).

``run_observer(model, t_s, q, qd, u, scheme=...)`` returns a
:class:`~fdi_replay.results.ResidualResult`. The regressors ``Y_p``, ``Y_α``
are evaluated with NumPy for a block of samples at a time; the recursion runs in
a numba-compiled loop (``backend="numba"``, cached on disk) or in a plain
Python reference (``backend="reference"``) that tests hold it to.

Discrete time, on the sample times as given (uniform or not), h = t_k − t_{k−1}:

* The integral of (4)/(7)/(14): the commanded torque is held over each sample
  interval (zero-order hold, as a digital controller applies it, so
  ∫u dt = h u_{k−1}); α̂(q, q̇), a continuous function of the state, and r use the
  trapezoid rule, r implicit and solved in closed form:
  ``S = I_{k−1} + h (u_{k−1} − (α̂_{k−1} + α̂_k)/2 − r_{k−1}/2)``,
  ``r_k = K (S − p̂_k) / (1 + K h/2)``, ``I_k = S − h/2 r_k``, with α̂_k and p̂_k
  from θ̂_{k−1} and α̂_{k−1} from θ̂_{k−1} too. Stable for any h; a fault step
  gives r_k → u_f with factor (1 − Kh/2)/(1 + Kh/2) per sample, i.e. time
  constant 1/K to O((Kh)²).
* ``r(0) = 0``: at a segment's first sample the integral is set to p̂ = Y_p θ̂_p.
* The updates (9)/(12)/(15) are explicit Euler steps with r_k, followed by the
  projection of each estimate onto the interval between lo·θ̂(0) and hi·θ̂(0)
  (a parameter with θ̂(0) = 0 stays at 0).
* (12) uses ``(Y_p(t_k) − Y_p(t_j)) / (t_k − t_j)`` with t_j the sample nearest
  to ``t_k − T`` before t_k in the same segment — on a uniform grid with T a
  multiple of the period, exactly the paper's (Y_p(t) − Y_p(t − T))/T.
* Segments restart the observer (r = 0, integral at p̂(start)); the parameter
  estimates carry over from the end of the previous segment.

Blocked processing carries the whole state across blocks, so any ``block_size``
gives bit-identical results.
"""

from __future__ import annotations

from fdi_replay.observers.core import DEFAULT_BLOCK, Backend, run_observer
from fdi_replay.observers.layout import Layout, build_layout
from fdi_replay.observers.settings import ObserverSettings

__all__ = [
    "DEFAULT_BLOCK",
    "Backend",
    "Layout",
    "ObserverSettings",
    "build_layout",
    "run_observer",
]
