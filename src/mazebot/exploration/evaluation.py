"""Map evaluation for the explorer: what the map offers from where the robot is, and when to look again.

:class:`MapEvaluator` turns one map and pose into an :class:`Evaluation`:

1. path lengths from the robot over safe cells (:meth:`Planner.path_lengths_from`; the robot's pose is
   moved to the nearest safe cell within the planner's ``start_snap_radius_m`` first, as the planner node
   does with the same config);
2. frontiers (those of :func:`~.frontiers.find_frontiers`, kept across maps by a
   :class:`~.frontier_tracker.FrontierTracker`; sizes converted from metres to cells; only the
   enterable ones, :func:`~.frontiers.enterable`, with ``enterable_only``) and one target each
   (:class:`~.targets.TargetField`), excluding the cells given (blacklisted and reached targets);
3. in escape mode, the maze's wall box (:func:`~.escape.maze_box`) and its exit (:func:`~.escape.find_exit`).

:class:`ReplanSchedule` says when an evaluation is due (every ``replan_period_s``, early when the map has
changed by ``replan_changed_cells`` cells, or at once when forced) and when the same goal should be sent
again (``replan_period_s`` since the last request and the map changed since).

Pure numpy and the planner core; no LCM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose2D
from ..grid import OccupancyGrid
from ..planning import Planner
from .config import ExplorerConfig
from .escape import CellBox, ExitGoal, find_exit, is_outside, maze_box
from .frontier_tracker import FrontierTracker
from .frontiers import Frontier, enterable
from .targets import TargetField, near_owner


@dataclass(frozen=True, slots=True)
class Evaluation:
    """What one evaluation of the map found.

    Attributes:
        grid: The map evaluated.
        planner: The planner on that map (its ``safe`` cells).
        lengths: Shape (height, width), metres of shortest safe path from the robot; exact where finite,
            ``np.inf`` where unreachable or farther than the search went
            (:meth:`Planner.path_lengths_from` ``until``: every cell near a frontier, the home cell,
            ``min_travel_m``; everything in escape mode).
        frontiers: The frontiers kept.
        field: Their targets.
        box: The maze's wall box (escape mode), or None.
        exit: The exit goal (escape mode), or None.
    """

    grid: OccupancyGrid
    planner: Planner
    lengths: NDArray[np.float64]
    frontiers: list[Frontier]
    field: TargetField
    box: CellBox | None
    exit: ExitGoal | None

    def length_at(self, cell: tuple[int, int]) -> float:
        """Path length to ``cell = (ix, iy)`` (metres, inf when unreachable)."""
        return float(self.lengths[cell[1], cell[0]])

    def room_to_move_m(self) -> float:
        """The longest safe path from the robot (metres) the search found: 0 when it cannot move at all; at
        least ``min_travel_m`` when the robot can get that far (the search goes on past it)."""
        finite = self.lengths[np.isfinite(self.lengths)]
        return float(finite.max()) if finite.size else 0.0


class MapEvaluator:
    """Evaluates maps for one explorer's settings; keeps the planner and the frontiers of the last map and
    brings them up to each new map object where it changed (:meth:`Planner.updated`,
    :class:`~.frontier_tracker.FrontierTracker`).

    Args:
        config: The explorer's settings.
    """

    def __init__(self, config: ExplorerConfig) -> None:
        self.config = config
        self.last: Evaluation | None = None  # the latest evaluation, for display and the escape's start
        self._planner: Planner | None = None
        self._planner_grid: OccupancyGrid | None = None
        self._frontiers = FrontierTracker()

    def planner(self, grid: OccupancyGrid) -> Planner:
        """The planner on ``grid`` (once per map object; the last one updated where the map changed)."""
        if self._planner is None:
            self._planner = Planner(grid, self.config.planner)
            self._planner_grid = grid
        elif self._planner_grid is not grid:
            self._planner = self._planner.updated(grid)
            self._planner_grid = grid
        return self._planner

    def evaluate(self, grid: OccupancyGrid, pose: Pose2D, home: Pose2D, excluded: NDArray[np.bool_] | None,
                 *, exits: bool = True) -> Evaluation:
        """Path lengths, frontiers, targets and (in escape mode) the maze box and exit, for this instant.

        Args:
            grid: The map.
            pose: The robot's pose.
            home: The home pose (inside the maze: it picks the maze's box).
            excluded: Cells no target or exit may take, or None.
            exits: Whether to look for an exit (the box is found in escape mode regardless).
        """
        cfg = self.config
        planner = self.planner(grid)
        mpc = grid.spec.meters_per_cell
        min_cells = max(1, math.ceil(cfg.min_frontier_size_m / mpc - 1e-9))
        min_unknown = max(1, math.ceil(cfg.min_unknown_area_m2 / (mpc * mpc) - 1e-9))
        self._frontiers.update(grid, min_unknown)
        frontiers = self._frontiers.frontiers(min_cells)
        if cfg.enterable_only:
            frontiers = enterable(frontiers, grid, cfg.planner.robot_radius_m)
        owner = near_owner(frontiers, grid.free, grid.spec, cfg.target_search_radius_m)
        start = planner.nearest_safe_cell((pose.x, pose.y), cfg.planner.start_snap_radius_m)
        if start is None:
            lengths = np.full(grid.spec.shape, np.inf)
        elif cfg.escape:  # the exit search reads lengths anywhere outside the maze
            lengths = planner.path_lengths_from(grid.spec.cell_to_world_scalar(*start))
        else:
            # What this evaluation and the explorer read: lengths near frontiers (targets), at home (progress
            # home), and whether the robot can move min_travel_m (walled in). On a building floor the map's
            # unknown space (passable) reaches far past the frontiers; the full search spent most of its time
            # there (0.25 s of a 0.6 s evaluation).
            wanted = (owner >= 0) & planner.safe
            home_cell = planner.nearest_safe_cell((home.x, home.y), cfg.planner.goal_snap_radius_m)
            if home_cell is not None:
                wanted[home_cell[1], home_cell[0]] = True
            lengths = planner.path_lengths_from(grid.spec.cell_to_world_scalar(*start), until=wanted,
                                                at_least_m=cfg.min_travel_m)
        field = self.target_field(grid, planner, lengths, frontiers, excluded, owner)
        box = self.maze_box(grid, home) if cfg.escape else None
        exit_goal = None
        if box is not None and exits:
            exit_goal = find_exit(grid, box, planner.safe, lengths, cfg.escape_margin_m, excluded=excluded)
        self.last = Evaluation(grid, planner, lengths, frontiers, field, box, exit_goal)
        return self.last

    def target_field(self, grid: OccupancyGrid, planner: Planner, lengths: NDArray[np.float64],
                     frontiers: list[Frontier], excluded: NDArray[np.bool_] | None,
                     owner: NDArray[np.int32] | None = None) -> TargetField:
        """The targets of ``frontiers`` on ``grid``, none in ``excluded`` (``owner``: their
        :func:`~.targets.near_owner`, if known)."""
        cfg = self.config
        return TargetField(frontiers, grid.free, planner.safe, lengths, grid.spec,
                           search_radius_m=cfg.target_search_radius_m, gain_per_m=cfg.gain_per_m,
                           excluded=excluded, owner=owner)

    def retarget(self, ev: Evaluation, excluded: NDArray[np.bool_] | None) -> Evaluation:
        """``ev`` with its targets found again without the cells in ``excluded`` (after a failure)."""
        field = self.target_field(ev.grid, ev.planner, ev.lengths, ev.frontiers, excluded, ev.field.owner)
        return Evaluation(ev.grid, ev.planner, ev.lengths, ev.frontiers, field, ev.box, ev.exit)

    def maze_box(self, grid: OccupancyGrid, home: Pose2D) -> CellBox | None:
        """The maze's wall box round ``home`` (:func:`~.escape.maze_box` with this config)."""
        cfg = self.config
        # The frame of maze_box: escape margin plus robot radius, in cells.
        mpc = grid.spec.meters_per_cell
        frame = max(1, math.floor((cfg.escape_margin_m + cfg.planner.robot_radius_m) / mpc + 1e-9))
        home_cell = grid.spec.world_to_cell_scalar(home.x, home.y)
        return maze_box(grid, home_cell, merge_cells=cfg.escape_merge_cells,
                        min_wall_fraction=cfg.escape_min_wall_fraction,
                        min_ring_coverage=cfg.escape_min_ring_coverage,
                        min_side_coverage=cfg.escape_min_side_coverage, frame_cells=frame)

    def find_exit(self, ev: Evaluation, excluded: NDArray[np.bool_] | None) -> ExitGoal | None:
        """The exit of ``ev``'s map, recomputed without the cells in ``excluded``."""
        if ev.box is None:
            return None
        return find_exit(ev.grid, ev.box, ev.planner.safe, ev.lengths, self.config.escape_margin_m,
                         excluded=excluded)

    def outside(self, ev: Evaluation, cell: tuple[int, int]) -> bool:
        """Whether ``cell`` lies outside ``ev``'s maze box by the escape margin (False without a box)."""
        return ev.box is not None and is_outside(ev.box, cell, self.config.escape_margin_m,
                                                 ev.grid.spec.meters_per_cell)

    def exit_valid(self, ev: Evaluation, g: ExitGoal) -> bool:
        """Whether ``g`` still lies outside the maze (on ``ev``'s grown map) and is reachable."""
        return self.outside(ev, g.cell) and math.isfinite(ev.length_at(g.cell))


def map_classes(grid: OccupancyGrid) -> NDArray[np.int8]:
    """Each cell's class: 1 occupied, -1 free, 0 unknown."""
    return np.sign(grid.cells).astype(np.int8)


def changed_cells(grid: OccupancyGrid | None, since: NDArray[np.int8] | None) -> int:
    """Cells whose class changed since ``since`` (every cell when ``since`` is None or of another shape)."""
    if grid is None:
        return 0
    if since is None or since.shape != grid.cells.shape:
        return int(grid.cells.size)
    return int(np.count_nonzero(map_classes(grid) != since))


class ReplanSchedule:
    """When to evaluate the map again, and when to send the same goal again on a grown map.

    Args:
        period_s: Evaluate (and refresh the path on a changed map) this often (seconds).
        changed_cells: Evaluate early when this many cells changed class since the last evaluation.
    """

    def __init__(self, period_s: float, changed_cells: int) -> None:
        self.period_s = period_s
        self.changed_cells = changed_cells
        self.force = True  # evaluate on the next step whatever the time
        self._eval_s = -math.inf
        self._eval_classes: NDArray[np.int8] | None = None
        self._request_s = -math.inf
        self._request_classes: NDArray[np.int8] | None = None

    def evaluation_due(self, now_s: float, grid: OccupancyGrid | None) -> bool:
        """Forced, ``period_s`` since the last evaluation, or the map changed by ``changed_cells`` since."""
        if self.force or now_s - self._eval_s >= self.period_s:
            return True
        return changed_cells(grid, self._eval_classes) >= self.changed_cells

    def evaluated(self, now_s: float, grid: OccupancyGrid) -> None:
        """An evaluation of ``grid`` was made at ``now_s``."""
        self.force = False
        self._eval_s = now_s
        self._eval_classes = map_classes(grid)

    def refresh_due(self, now_s: float, grid: OccupancyGrid | None) -> bool:
        """Re-send the same goal: ``period_s`` passed and the map changed since the last request."""
        if now_s - self._request_s < self.period_s:
            return False
        return changed_cells(grid, self._request_classes) > 0

    def requested(self, now_s: float, grid: OccupancyGrid | None) -> None:
        """A path was asked for at ``now_s`` on ``grid``."""
        self._request_s = now_s
        self._request_classes = None if grid is None else map_classes(grid)
