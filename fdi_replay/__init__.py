"""fdi-replay: offline actuator fault detection and isolation on robot logs.

Implements the generalized-momentum residual generators of the adapt-and-detect
FDI paper (nominal (4), adaptive (7)/(9)/(12), overparametrized (14)–(15)).
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
