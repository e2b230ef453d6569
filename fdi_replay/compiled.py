"""numba's one-time set-up, made when the caller chooses rather than at the first kernel.

The first compiled call of a process (a kernel loaded from numba's cache) first loads
numba's type registries and runtime: about 0.2 s and some 65k Python objects that live
as long as the process. :func:`prepare` makes that set-up now, so a caller can put
those objects out of the garbage collector's walk (``gc.freeze``) with the rest of its
start-up; it loads one empty kernel of its own and none of the analysis's.
"""

from __future__ import annotations

from numba import njit

__all__ = ["prepare"]


@njit(cache=True, nogil=True)
def _nothing() -> int:  # pragma: no cover - compiled
    return 0


def prepare() -> None:
    """Load numba's registries and runtime (what the first compiled call would load)."""
    _nothing()
