"""A* path planning on the obstacle distance grid (seed §II-D), with line-of-sight pruning.

:class:`Planner` is built once per map: it computes the distance grid, the safe mask, the obstacle
penalty grid and the safe regions' labels, and keeps the search buffers; each :meth:`Planner.plan` then
costs one A* search. The rules:

- **Safe cells** (:mod:`.distance`): the nearest obstacle centre strictly farther than the robot radius
  (the course checker's disc test). Only safe cells are entered (the seed's ``minDistanceToObstacle``).
- **Moves**: 8 neighbours, cost 1 straight, sqrt(2) diagonal (the seed's 1 / 1.414), no corner cutting
  (a diagonal needs both cells beside it safe), plus, on entering a cell at distance ``d <
  max_distance_with_cost_m`` from an obstacle, the seed's ``distanceCost = (maxDistanceWithCost -
  d)^CostExponent`` (d in metres, added as is to the cost, which counts cell steps — as the seed does).
- **Heuristic**: octile distance in cells (admissible and consistent, the penalty being >= 0).
- **Early out**: start and goal in different 4-connected safe regions means no path (4-connectivity and
  the no-corner-cutting 8-move set connect the same cells), answered without a search.
- **Waypoints**: the exact start, the centres of the path's cells, the exact goal; pruned by line of sight
  over safe cells (supercover); headings by atan2 of successive waypoints (seed eq. 3).
- **Unsafe start or goal**: moved to the nearest safe cell within ``start_snap_radius_m`` /
  ``goal_snap_radius_m`` (the waypoint is then that cell's centre, and the result says how far it moved);
  otherwise ``found=False`` with the reason.

A :class:`Planner` reuses its buffers, so one instance must not plan from two threads at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..errors import ConfigError
from ..grid import GridSpec, OccupancyGrid
from . import _kernels
from .config import PlannerConfig
from .distance import obstacle_mask, safe_from_squared, squared_cell_distances

_EMPTY_WAYPOINTS = np.zeros((0, 3), dtype=np.float64)
_EMPTY_CELLS = np.zeros((0, 2), dtype=np.int64)


@dataclass(frozen=True)
class PlanResult:
    """One plan's outcome.

    Attributes:
        found: Whether a path was found.
        waypoints: Shape (K, 3): x, y (metres), theta (radians); start first, goal last; K >= 2 when
            found (start == goal gives two equal points), 0 otherwise.
        cells: Shape (M, 2): ``ix, iy`` of the raw A* path, start cell first.
        length_m: Length of the waypoint chain (metres); 0 when not found.
        reason: "" when found, else why not ("start outside the map", "goal in an obstacle",
            "start within the robot radius of an obstacle", "no path", ...).
        expanded: Cells the A* search expanded (0 when answered without a search).
        cost: The A* path cost (cost units: cell steps plus penalties); inf when not found.
        start_moved_m: How far the start was moved to a safe cell centre (0 if not moved).
        goal_moved_m: How far the goal was moved to a safe cell centre (0 if not moved).
        note: Free text, e.g. "start moved 0.071 m to the nearest safe cell".
    """

    found: bool
    waypoints: NDArray[np.float64] = field(default_factory=lambda: _EMPTY_WAYPOINTS.copy())
    cells: NDArray[np.int64] = field(default_factory=lambda: _EMPTY_CELLS.copy())
    length_m: float = 0.0
    reason: str = ""
    expanded: int = 0
    cost: float = math.inf
    start_moved_m: float = 0.0
    goal_moved_m: float = 0.0
    note: str = ""


def _xy(p: Sequence[float], what: str) -> tuple[float, float]:
    try:
        x, y = float(p[0]), float(p[1])
    except (TypeError, ValueError, IndexError):
        raise ConfigError(f"{what} must be an (x, y) pair of numbers, got {p!r}") from None
    return x, y


class Planner:
    """A* planner over one occupancy grid (see the module docstring for the rules).

    Attributes:
        grid: The grid planned on.
        spec: Its :class:`~mazebot.grid.GridSpec`.
        config: The :class:`PlannerConfig`.
        distances: Shape (height, width), metres from each cell centre to the nearest obstacle centre.
        safe: Shape (height, width), bool: cells the robot's centre may occupy.
        penalty: Shape (height, width), the obstacle cost paid on entering each safe cell.
        labels: Shape (height, width), int32: 4-connected safe region of each cell (0 = unsafe).
    """

    def __init__(self, grid: OccupancyGrid, config: PlannerConfig = PlannerConfig()) -> None:
        """Compute the distance grid, safe mask, penalty and regions once, and allocate buffers.

        Args:
            grid: Log-odds occupancy grid (log-odds > 0 occupied).
            config: Planner settings.
        """
        if not isinstance(grid, OccupancyGrid):
            raise ConfigError(f"Planner needs an OccupancyGrid, got {type(grid).__name__}")
        self.grid = grid
        self.spec: GridSpec = grid.spec
        self.config = config
        mpc = self.spec.meters_per_cell
        obstacles = obstacle_mask(grid, config.unknown_is_obstacle)
        d2 = squared_cell_distances(obstacles)
        if obstacles.any():
            self.distances: NDArray[np.float64] = np.sqrt(d2.astype(np.float64)) * mpc
        else:
            self.distances = np.full(obstacles.shape, np.inf, dtype=np.float64)
        self.obstacles: NDArray[np.bool_] = obstacles
        self.safe: NDArray[np.bool_] = safe_from_squared(d2, config.robot_radius_m, mpc)
        max_d = config.max_distance_with_cost_m
        near = self.safe & (self.distances < max_d)
        penalty = np.zeros(self.spec.shape, dtype=np.float64)
        penalty[near] = (max_d - self.distances[near]) ** config.distance_cost_exponent
        self.penalty: NDArray[np.float64] = penalty
        labels, _ = ndimage.label(self.safe)
        self.labels: NDArray[np.int32] = np.asarray(labels, dtype=np.int32)
        # Search buffers on the padded grid (a border of impassable cells; see _kernels.astar).
        h, w = self.spec.shape
        self._pw = w + 2
        padded = np.zeros((h + 2, w + 2), dtype=np.uint8)
        padded[1:-1, 1:-1] = self.safe
        self._passable_pad = padded.ravel()
        pen_pad = np.zeros((h + 2, w + 2), dtype=np.float64)
        pen_pad[1:-1, 1:-1] = penalty
        self._penalty_pad = pen_pad.ravel()
        self._passable = np.ascontiguousarray(self.safe, dtype=np.uint8).ravel()  # unpadded, line of sight
        self._labels = self.labels.ravel()
        n = padded.size
        self._g = np.zeros(n, dtype=np.float64)
        self._stamp = np.zeros(n, dtype=np.int32)
        self._parent = np.zeros(n, dtype=np.int32)
        self._pos = np.zeros(n, dtype=np.int32)
        self._hk = np.zeros(n, dtype=np.float64)
        self._hn = np.zeros(n, dtype=np.int32)
        self._keep = np.zeros(n + 2, dtype=np.int64)
        for buf in (self._g, self._stamp, self._parent, self._pos, self._hk, self._hn):
            buf.fill(0)  # touch every page now, not during the first timed search (np.zeros maps lazily)
        self._gen = 0

    # ------------------------------------------------------------------ endpoints

    def _to_cells(self, x: float, y: float) -> tuple[float, float]:
        """World metres -> continuous cell coordinates (cell (ix, iy) covers [ix, ix+1) x [iy, iy+1))."""
        s = self.spec
        return (x - s.origin_x) / s.meters_per_cell, (y - s.origin_y) / s.meters_per_cell

    def nearest_safe_cell(self, xy: Sequence[float], max_radius_m: float) -> tuple[int, int] | None:
        """The safe cell whose centre is nearest to ``xy``, within ``max_radius_m`` of it.

        The point's own cell is returned when it is safe. Ties go to the lowest ``(iy, ix)``.

        Args:
            xy: A world point (metres).
            max_radius_m: Search radius (metres), measured from the point to cell centres.

        Returns:
            ``(ix, iy)``, or None when there is no safe cell that near.
        """
        x, y = _xy(xy, "point")
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        s = self.spec
        cx, cy = self._to_cells(x, y)
        ix, iy = math.floor(cx), math.floor(cy)
        if 0 <= ix < s.width and 0 <= iy < s.height and self.safe[iy, ix]:
            return ix, iy
        if not (max_radius_m > 0 and math.isfinite(max_radius_m)):
            return None
        r = max_radius_m / s.meters_per_cell
        x0, x1 = max(0, math.floor(cx - r) - 1), min(s.width, math.floor(cx + r) + 2)
        y0, y1 = max(0, math.floor(cy - r) - 1), min(s.height, math.floor(cy + r) + 2)
        if x0 >= x1 or y0 >= y1:
            return None
        jy, jx = np.mgrid[y0:y1, x0:x1]
        d2 = (jx + 0.5 - cx) ** 2 + (jy + 0.5 - cy) ** 2
        ok = self.safe[y0:y1, x0:x1] & (d2 <= r * r)
        if not ok.any():
            return None
        d2 = np.where(ok, d2, np.inf)
        k = int(np.argmin(d2))  # row-major: first minimum has the lowest (iy, ix)
        return int(jx.flat[k]), int(jy.flat[k])

    def _endpoint(self, x: float, y: float, what: str, snap_m: float) -> tuple[int, int, float, str]:
        """Resolve a start or goal to a safe cell: ``(ix, iy, moved_m, reason)``; reason "" when usable."""
        s = self.spec
        if not (math.isfinite(x) and math.isfinite(y)):
            return -1, -1, 0.0, f"{what} is not a finite point"
        cx, cy = self._to_cells(x, y)
        ix, iy = math.floor(cx), math.floor(cy)
        if not (0 <= ix < s.width and 0 <= iy < s.height):
            return ix, iy, 0.0, f"{what} outside the map"
        if self.safe[iy, ix]:
            return ix, iy, 0.0, ""
        if snap_m > 0:
            c = self.nearest_safe_cell((x, y), snap_m)
            if c is not None:
                wx, wy = s.cell_to_world_scalar(*c)
                return c[0], c[1], math.hypot(wx - x, wy - y), ""
        why = f"{what} in an obstacle" if self.obstacles[iy, ix] else f"{what} within the robot radius of an obstacle"
        if snap_m > 0:
            why += f" (no safe cell within {snap_m:g} m)"
        return ix, iy, 0.0, why

    # ------------------------------------------------------------------ planning

    def plan(
        self, start_xy: Sequence[float], goal_xy: Sequence[float], goal_theta: float | None = None
    ) -> PlanResult:
        """Plan a path from ``start_xy`` to ``goal_xy`` (world metres).

        Args:
            start_xy: Start position (x, y), metres.
            goal_xy: Goal position (x, y), metres.
            goal_theta: Heading wanted at the goal (radians); the last waypoint gets it. None: the
                heading of the last segment.

        Returns:
            A :class:`PlanResult`; ``found=False`` with a ``reason`` for an unusable start or goal or when
            no path exists. Never raises for points off the map or in obstacles.
        """
        sx, sy = _xy(start_xy, "start")
        gx, gy = _xy(goal_xy, "goal")
        cfg = self.config
        s_ix, s_iy, s_moved, why = self._endpoint(sx, sy, "start", cfg.start_snap_radius_m)
        if why:
            return PlanResult(False, reason=why)
        g_ix, g_iy, g_moved, why = self._endpoint(gx, gy, "goal", cfg.goal_snap_radius_m)
        if why:
            return PlanResult(False, reason=why, start_moved_m=s_moved)
        notes = []
        if s_moved > 0:
            notes.append(f"start moved {s_moved:.3f} m to the nearest safe cell")
        if g_moved > 0:
            notes.append(f"goal moved {g_moved:.3f} m to the nearest safe cell")
        note = "; ".join(notes)
        w = self.spec.width
        start = s_iy * w + s_ix
        goal = g_iy * w + g_ix
        if self._labels[start] != self._labels[goal]:
            return PlanResult(False, reason="no path", start_moved_m=s_moved, goal_moved_m=g_moved, note=note)
        self._gen += 1
        if self._gen >= 2**31 - 1:
            self._stamp[:] = 0
            self._gen = 1
        pw = self._pw
        found, cost, expanded = _kernels.astar(
            self._passable_pad, self._penalty_pad, pw, (s_iy + 1) * pw + s_ix + 1, (g_iy + 1) * pw + g_ix + 1,
            self._g, self._stamp, self._parent, self._pos, self._hk, self._hn, self._gen,
        )
        if not found:  # unreachable after the region test; kept for safety
            return PlanResult(False, reason="no path", expanded=int(expanded),
                              start_moved_m=s_moved, goal_moved_m=g_moved, note=note)
        # First and last waypoints: the exact start and goal, or the centres of the cells they moved to.
        spec = self.spec
        wx0, wy0 = (sx, sy) if s_moved == 0 else spec.cell_to_world_scalar(s_ix, s_iy)
        wx1, wy1 = (gx, gy) if g_moved == 0 else spec.cell_to_world_scalar(g_ix, g_iy)
        cells, waypoints, length = _kernels.build_path(
            self._parent, (g_iy + 1) * pw + g_ix + 1, pw, wx0, wy0, wx1, wy1,
            self._passable, w, spec.height, spec.origin_x, spec.origin_y, spec.meters_per_cell,
            cfg.prune, cfg.smooth, 0.0 if goal_theta is None else float(goal_theta), goal_theta is not None,
            self._keep,
        )
        return PlanResult(
            True, waypoints=waypoints, cells=cells, length_m=float(length), reason="", expanded=int(expanded),
            cost=float(cost), start_moved_m=s_moved, goal_moved_m=g_moved, note=note,
        )

    def path_lengths_from(self, start_xy: Sequence[float]) -> NDArray[np.float64]:
        """Shortest 8-connected path lengths (metres) over safe cells from the start's cell centre.

        Same move set as :meth:`plan` (no corner cutting), geometric lengths only (1 or sqrt(2) cells,
        *without* the obstacle penalty). An unsafe start is moved as in :meth:`plan`
        (``start_snap_radius_m``). Dijkstra in numba.

        Args:
            start_xy: Start position (x, y), metres.

        Returns:
            Shape (height, width), metres; ``inf`` where unreachable (everywhere if the start is unusable).
        """
        sx, sy = _xy(start_xy, "start")
        s = self.spec
        pw = self._pw
        dist = np.full(self._passable_pad.size, np.inf, dtype=np.float64)
        ix, iy, _, why = self._endpoint(sx, sy, "start", self.config.start_snap_radius_m)
        if not why:
            _kernels.dijkstra_lengths(self._passable_pad, pw, (iy + 1) * pw + ix + 1, s.meters_per_cell, dist)
        return np.ascontiguousarray(dist.reshape(s.height + 2, pw)[1:-1, 1:-1])
