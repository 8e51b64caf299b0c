"""Frontier exploration (seed §II-E): frontiers, target choice, escape and the state machine.

Pure core (numpy, scipy and the planner core; no LCM). The bus adapter is
:mod:`mazebot.nodes.exploration_node`.
"""

from __future__ import annotations

from .escape import CellBox, ExitGoal, exit_mask, find_exit, is_outside, maze_box
from .explorer import (
    Action,
    CommandKind,
    ExplorationState,
    ExplorationStatus,
    Explorer,
    ExplorerConfig,
    StatusReport,
    TargetRecord,
)
from .frontiers import Frontier, find_frontiers, frontier_mask, label_frontiers, unknown_space
from .targets import Blacklist, BlacklistEntry, Target, TargetField, choose_target, heading_towards

__all__ = [
    "Action",
    "Blacklist",
    "BlacklistEntry",
    "CellBox",
    "CommandKind",
    "ExitGoal",
    "ExplorationState",
    "ExplorationStatus",
    "Explorer",
    "ExplorerConfig",
    "Frontier",
    "StatusReport",
    "Target",
    "TargetField",
    "TargetRecord",
    "choose_target",
    "exit_mask",
    "find_exit",
    "find_frontiers",
    "frontier_mask",
    "heading_towards",
    "is_outside",
    "label_frontiers",
    "maze_box",
    "unknown_space",
]
