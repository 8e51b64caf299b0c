"""The explorer's settings (:class:`ExplorerConfig`), each default with its source or reason, each field
checked on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .. import checks
from ..planning import PlannerConfig
from ..robot import ROBOT_RADIUS_M

# Fields by the check they get (:mod:`mazebot.checks`; every field is in one of these or is ``planner``).
_POSITIVE = ("min_frontier_size_m", "target_search_radius_m", "blacklist_radius_m", "target_reached_m",
             "home_tolerance_m", "replan_period_s", "progress_timeout_s", "escape_margin_m")
_NONNEGATIVE = ("gain_per_m", "switch_margin_m", "progress_epsilon_m", "home_settle_s", "done_confirm_s",
                "min_unknown_area_m2", "min_travel_m")
_FRACTIONS = ("escape_min_wall_fraction", "escape_min_ring_coverage", "escape_min_side_coverage")
_COUNTS_MIN = {"max_consecutive_failures": 1, "max_home_attempts": 1, "replan_changed_cells": 1,
               "escape_merge_cells": 0}
_FLAGS = ("escape", "escape_early", "enterable_only")


def _default_planner() -> PlannerConfig:
    # Unknown cells are not obstacles (the planner's default, the course checker's rule): with them as
    # obstacles, every LIDAR hole in a corridor is inflated into a block, and a frontier behind one looks
    # unreachable, ending exploration early. unknown_is_obstacle=True (paths only through known free
    # space) works too when the planner node gets the same config. A start moved up to 3 robot radii:
    # SLAM's pose error (seed §III: RMSE ~0.114 m) can put the robot inside a wall's inflation, and it
    # must still be able to leave. The planner node must use this same config for the reachability judged
    # here to hold (see the node's docs).
    return PlannerConfig(start_snap_radius_m=3.0 * ROBOT_RADIUS_M)


@dataclass(frozen=True, slots=True)
class ExplorerConfig:
    """Exploration settings (metres, seconds). Each default's source or reason is given beside it.

    Attributes:
        planner: Planner settings used to judge reachability; give the planner node the same.
        min_frontier_size_m: Smallest frontier kept (metres of frontier cells).
        min_unknown_area_m2: Smallest unknown region that counts as unexplored space (square metres).
        enterable_only: Keep only frontiers the robot could drive into (:func:`.frontiers.enterable`).
        target_search_radius_m: How far from its frontier a target may lie (metres).
        gain_per_m: λ of the cost ``path_length - λ size`` (see :mod:`.targets`).
        switch_margin_m: Hysteresis: a new target must be cheaper by this much (metres of cost).
        blacklist_radius_m: Radius around failed or reached targets where no target is chosen (metres).
        target_reached_m: A frontier target counts as reached within this distance (metres).
        home_tolerance_m: Home is reached within this distance (metres).
        home_settle_s: ... and after staying within it this long (seconds), so the path is finished.
        replan_period_s: Evaluate frontiers (and refresh the path on a changed map) this often (seconds).
        replan_changed_cells: Evaluate early when this many cells changed class since the last evaluation.
        progress_timeout_s: No progress towards the target for this long blacklists it (seconds).
        progress_epsilon_m: Decrease of the remaining distance that counts as progress (metres).
        done_confirm_s: Exploration ends only after no target was found for this long (seconds).
        max_consecutive_failures: Give up exploring after this many failed targets in a row.
        max_home_attempts: Fail after this many failed attempts to get home in a row.
        min_travel_m: Moving less than this from home, having reached nothing, means "walled in".
        escape: Drive out of the maze through its exit instead of returning home.
        escape_early: Escape as soon as an exit is seen, not only once exploration is over.
        escape_margin_m: How far past the maze's outer boundary the robot's centre must get to be out
        (metres). escape_merge_cells: Dilation (cells) joining wall pieces when finding the maze's extent.
        escape_min_wall_fraction: Wall components smaller than this fraction are ignored (see :mod:`.escape`).
        escape_min_ring_coverage: Fraction of its box's border a wall component must cover to be the maze.
        escape_min_side_coverage: Fraction of each side of its box it must cover.
    """

    planner: PlannerConfig = field(default_factory=_default_planner)
    # Three cells at 5 cm: drops one- and two-cell speckle (a ray grazing a wall); explore_lite's 0.75 m
    # suits corridors of metres, not a maze of 0.4 m corridors, where a side opening seen at an angle
    # shows only a few frontier cells (mazebot choice).
    min_frontier_size_m: float = 0.15
    # The robot's footprint (pi r^2 = 0.031 m², 13 cells at 5 cm): a smaller unknown pocket (between far
    # LIDAR rays, in a corner) hides nothing the robot could drive into (mazebot choice).
    min_unknown_area_m2: float = math.pi * ROBOT_RADIUS_M**2
    # A frontier whose unknown cells all lie within the robot radius of a wall cell is a gap in a wall
    # seen at a grazing angle, not a way in: on the Intel floor, 32 of the 62 frontiers left at the end;
    # with it the floor is explored 490 s sooner (3249 sim-s to home, 21x real time). Its two lost escapes
    # (loopy 2, open 4) were the planner's after the map grew (Planner.updated), not this rule's.
    enterable_only: bool = True
    # Safe cells keep the robot radius (0.1 m, 3 cells with the boundary) from walls (and, with unknown as
    # obstacles, from unknown cells); 0.4 m leaves room for a target in front of a frontier in a 0.4 m
    # corridor either way, and the LIDAR sees the frontier from there (mazebot choice).
    target_search_radius_m: float = 0.4
    gain_per_m: float = 1.0 / 3.0  # explore_lite params.yaml: gain_scale 1.0 / potential_scale 3.0
    # Above the jitter of a path length between map updates (a few cells, ~0.15 m) and of the gain term
    # when a frontier grows by a metre (λ · 1 m = 0.33 m) (mazebot choice).
    switch_margin_m: float = 0.5
    blacklist_radius_m: float = 0.25  # explore_lite goalOnBlacklist: 5 cells at 0.05 m
    # Wider than a path follower's stopping tolerance so a robot that stops at the end of its path has
    # reached it; botlab's exploration forks use 0.025-0.1 m (kReachedPositionThreshold) (mazebot choice).
    target_reached_m: float = 0.15
    home_tolerance_m: float = 0.05  # botlab kReachedPositionThreshold 0.05 m; the job's home error target
    # Two SLAM pose updates at 2-5 Hz; the last 5 cm at the controller's approach speed take less (mazebot
    # choice).
    home_settle_s: float = 1.0
    # explore_lite re-plans at planner_frequency: 1 Hz by default, 0.25 Hz in m-explore-ros2's params.yaml;
    # 3 s lies between (mazebot choice): the MBot drives 0.6 m at 0.2 m/s (seed §II-B-4) in that time.
    replan_period_s: float = 3.0
    replan_changed_cells: int = 200  # 0.5 m² at 5 cm: a new stretch of corridor (mazebot choice)
    progress_timeout_s: float = 30.0  # explore_lite progress_timeout default
    progress_epsilon_m: float = 0.05  # one cell at 5 cm: path lengths move in cell steps
    done_confirm_s: float = 1.0  # about two SLAM map updates (mazebot choice)
    max_consecutive_failures: int = 5  # mazebot choice: 5 x 30 s timeouts is long enough to give up
    max_home_attempts: int = 3  # mazebot choice
    min_travel_m: float = 2.0 * ROBOT_RADIUS_M  # one robot diameter
    escape: bool = False
    escape_early: bool = False
    # Out of the maze: the robot's centre this far past the outer boundary (issue 17; the simulator's truth
    # uses the same, mazebot.sim.world.ESCAPE_MARGIN_M, and the mission passes that in).
    escape_margin_m: float = 0.3
    escape_merge_cells: int = 2  # bridges gaps < 0.2 m (4 cells): narrower than the robot, never an exit
    escape_min_wall_fraction: float = 0.25  # mazebot choice, see escape.py
    escape_min_ring_coverage: float = 0.75  # a maze's outer wall: ~0.95; an L-shaped piece: ~0.5
    escape_min_side_coverage: float = 0.5  # a dead end's open side: ~0.3 (see escape.py)

    def __post_init__(self) -> None:
        checks.instance(self, "planner", PlannerConfig)
        checks.positive(self, *_POSITIVE)
        checks.non_negative(self, *_NONNEGATIVE)
        checks.fraction(self, *_FRACTIONS)
        for name, least in _COUNTS_MIN.items():
            checks.at_least(self, least, name)
        for name in _FLAGS:
            checks.instance(self, name, bool)
