"""Robot models: the :class:`RobotModel` interface and the planar 2R (Pendubot)."""

from __future__ import annotations

from fdi_replay.robots.base import DynamicsModel, RobotModel, RowColumns, nonzero_columns
from fdi_replay.robots.loader import builtin_robots, load_robot, parse_robot
from fdi_replay.robots.planar2r import PlanarTwoR, pendubot

__all__ = [
    "DynamicsModel",
    "PlanarTwoR",
    "RobotModel",
    "RowColumns",
    "builtin_robots",
    "load_robot",
    "nonzero_columns",
    "parse_robot",
    "pendubot",
]
