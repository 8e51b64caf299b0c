"""Path planning: obstacle distance grid, A* (numba) with the seed's costs, line-of-sight pruning.

Pure core: numpy, scipy and numba only (no LCM). The bus adapter is :mod:`mazebot.nodes.planner_node`;
the course's A* test harness is :mod:`mazebot.planning.course`.
"""

from __future__ import annotations

from .astar import Planner, PlanResult
from .config import PlannerConfig
from .distance import obstacle_distances, obstacle_mask, safe_mask
from .path import headings, path_length

__all__ = [
    "PlanResult",
    "Planner",
    "PlannerConfig",
    "headings",
    "obstacle_distances",
    "obstacle_mask",
    "path_length",
    "safe_mask",
]
