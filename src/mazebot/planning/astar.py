"""A* path planning on the obstacle distance grid (seed §II-D), with line-of-sight pruning.

:class:`Planner` is built once per map: it computes the distance grid, the safe mask and the obstacle
penalty grid, and keeps the search buffers; each :meth:`Planner.plan` then costs one A* search (the safe
regions' labels are computed at the first plan). :meth:`Planner.updated` gives the planner of a later map
by recomputing only around the cells that changed. The rules:

- **Safe cells** (:mod:`.distance`): the nearest obstacle centre strictly farther than the robot radius
  (the course checker's disc test). Only safe cells are entered (the seed's ``minDistanceToObstacle``).
- **Moves**: 8 neighbours, cost 1 straight, sqrt(2) diagonal (the seed's 1 / 1.414), no corner cutting
  (a diagonal needs both cells beside it safe), plus, on entering a cell at distance ``d <
  max_distance_with_cost_m`` from an obstacle, the seed's ``distanceCost = (maxDistanceWithCost -
  d)^CostExponent`` (d in metres, added as is to the cost, which counts cell steps — as the seed does).
- **Heuristic**: octile distance in cells plus (``penalty_bound``, exponent 1) a lower bound of the
  penalties still to pay near the cell and near the goal (obstacle distance changes by at most sqrt(2)
  cells per move); admissible and consistent (see ``_kernels.astar``), so the cost is optimal.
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
from .distance import (
    cap_cells,
    capped_squared_distances,
    dirty_boxes,
    obstacle_mask,
    safe_from_squared,
    update_capped_squared_distances,
)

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


def _cap(config: PlannerConfig, meters_per_cell: float) -> int:
    """The distance cap (cells) beyond which the planner needs no exact distance (see :func:`.cap_cells`)."""
    return cap_cells(max(config.robot_radius_m, config.max_distance_with_cost_m), meters_per_cell)


def _offset_in(old: GridSpec, new: GridSpec) -> tuple[int, int] | None:
    """``(rows, cols)`` at which grid ``old`` lies inside grid ``new`` (same resolution, whole cells), or
    None."""
    if new.meters_per_cell != old.meters_per_cell:
        return None
    fx = (old.origin_x - new.origin_x) / new.meters_per_cell
    fy = (old.origin_y - new.origin_y) / new.meters_per_cell
    ox, oy = round(fx), round(fy)
    if abs(fx - ox) > 1e-6 or abs(fy - oy) > 1e-6:
        return None
    if ox < 0 or oy < 0 or ox + old.width > new.width or oy + old.height > new.height:
        return None
    return oy, ox


class _SearchBuffers:
    """The A* buffers on the padded grid, one entry per cell, reused by every search (see _kernels.astar).

    A planner and the planners :meth:`Planner.updated` made from it share one instance, and so one
    generation counter: a mark left by one search never looks current to another.
    """

    def __init__(self, n: int) -> None:
        self.g = np.zeros(n, dtype=np.float64)
        self.stamp = np.zeros(n, dtype=np.int32)
        self.parent = np.zeros(n, dtype=np.int32)
        self.pos = np.zeros(n, dtype=np.int32)
        self.hk = np.zeros(n, dtype=np.float64)
        self.hn = np.zeros(n, dtype=np.int32)
        self.keep = np.zeros(n + 2, dtype=np.int64)
        for buf in (self.g, self.stamp, self.parent, self.pos, self.hk, self.hn):
            buf.fill(0)  # touch every page now, not during the first timed search (np.zeros maps lazily)
        self.gen = 0

    def next_gen(self) -> int:
        """The generation of a new search (stamps are reset when the counter would overflow)."""
        self.gen += 1
        if self.gen >= 2**31 - 1:
            self.stamp[:] = 0
            self.gen = 1
        return self.gen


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
        distances: Shape (height, width), metres from each cell centre to the nearest obstacle centre,
            exact below the cap (see the property), ``inf`` beyond.
        safe: Shape (height, width), bool: cells the robot's centre may occupy.
        penalty: Shape (height, width), the obstacle cost paid on entering each safe cell.
        labels: Shape (height, width), int32: 4-connected safe region of each cell (0 = unsafe).
        obstacles: Shape (height, width), bool: the obstacle cells.

    These arrays are shared with planners made by :meth:`updated` where nothing changed: read them, never
    write them.
    """

    def __init__(self, grid: OccupancyGrid, config: PlannerConfig = PlannerConfig()) -> None:
        """Compute the distance grid, safe mask and penalty once, and allocate buffers.

        Args:
            grid: Log-odds occupancy grid (log-odds > 0 occupied).
            config: Planner settings.
        """
        if not isinstance(grid, OccupancyGrid):
            raise ConfigError(f"Planner needs an OccupancyGrid, got {type(grid).__name__}")
        obstacles = obstacle_mask(grid, config.unknown_is_obstacle)
        cap = _cap(config, grid.spec.meters_per_cell)
        h, w = grid.spec.shape
        self._setup(grid, config, obstacles, capped_squared_distances(obstacles, cap).astype(np.int32))
        self._alloc((h, w))
        self._fill([(slice(0, h), slice(0, w))])
        self._bufs = _SearchBuffers(self._passable_pad.size)

    def updated(self, grid: OccupancyGrid) -> Planner:
        """The planner on ``grid``, a later version of this planner's map, computed where the map changed.

        Only the cells within the distance cap (``max(robot_radius_m, max_distance_with_cost_m)``, plus a
        cell) of a cell whose obstacle state changed are recomputed, by distance transforms of windows
        around them (:func:`.distance.dirty_boxes`); the result equals ``Planner(grid, self.config)``.
        ``grid`` may also be a larger grid holding this one's at a whole-cell offset (a map that grew);
        any other change of frame builds from scratch. This planner stays valid: the two share the
        search buffers (and their generation counter), so neither may plan while the other does.

        Args:
            grid: The new map, same resolution.

        Returns:
            A new :class:`Planner` (sharing this one's arrays when no obstacle changed).
        """
        if not isinstance(grid, OccupancyGrid):
            raise ConfigError(f"Planner needs an OccupancyGrid, got {type(grid).__name__}")
        offset = _offset_in(self.spec, grid.spec)
        if offset is None:
            return Planner(grid, self.config)
        cfg = self.config
        obstacles = obstacle_mask(grid, cfg.unknown_is_obstacle)
        cap = _cap(cfg, grid.spec.meters_per_cell)
        new = Planner.__new__(Planner)
        if grid.spec == self.spec:
            changed = obstacles != self.obstacles
            if not changed.any():  # the same fields on the new grid object (arrays shared, never written)
                new._setup(grid, cfg, self.obstacles, self._d2)
                new._passable_pad2, new._penalty_pad2, new._bufs = (
                    self._passable_pad2,
                    self._penalty_pad2,
                    self._bufs,
                )
                new._link_views()
                new._labels2 = self._labels2
                return new
            new._setup(grid, cfg, obstacles, self._d2.copy())
            new._passable_pad2 = self._passable_pad2.copy()
            new._penalty_pad2 = self._penalty_pad2.copy()
            new._bufs = self._bufs
            new._link_views()
        else:  # the old grid is a window of the new one: copy it in, recompute its border and the new cells
            oy, ox = offset
            h, w = self.spec.shape
            inner = (slice(oy, oy + h), slice(ox, ox + w))
            changed = np.ones(grid.spec.shape, dtype=bool)
            changed[inner] = obstacles[inner] != self.obstacles
            d2 = np.full(grid.spec.shape, cap * cap, dtype=np.int32)
            d2[inner] = self._d2
            new._setup(grid, cfg, obstacles, d2)
            new._alloc(grid.spec.shape)
            new._passable_pad2[oy + 1:oy + h + 1, ox + 1:ox + w + 1] = self._passable_pad2[1:-1, 1:-1]
            new._penalty_pad2[oy + 1:oy + h + 1, ox + 1:ox + w + 1] = self._penalty_pad2[1:-1, 1:-1]
            # The unpadded mask (``safe``) is a copy of the padded one's interior, taken by _alloc before
            # the old window was copied in: take it again, or the old window stays unsafe but where
            # _fill recomputes (after the SLAM map grew, the explorer found no start cell, no path).
            new._link_views()
            new._bufs = _SearchBuffers(new._passable_pad.size)
        boxes = dirty_boxes(changed, cap)
        update_capped_squared_distances(new._d2, obstacles, boxes, cap)
        new._fill(boxes)
        return new

    # ------------------------------------------------------------------ fields

    def _setup(self, grid: OccupancyGrid, config: PlannerConfig, obstacles: NDArray[np.bool_],
               d2: NDArray[np.int32]) -> None:
        self.grid = grid
        self.spec: GridSpec = grid.spec
        self.config = config
        self.obstacles: NDArray[np.bool_] = obstacles
        self._cap = _cap(config, grid.spec.meters_per_cell)
        self._d2 = d2  # squared cells to the nearest obstacle, capped at _cap²
        self._labels2: NDArray[np.int32] | None = None
        # The heuristic's penalty bound (_kernels.astar): penalties of exponent 1 only; 0 turns it off.
        on = (
            config.penalty_bound
            and config.distance_cost_exponent == 1.0
            and config.max_distance_with_cost_m > 0.0
        )
        self._lip = math.sqrt(2.0) * grid.spec.meters_per_cell if on else 0.0
        self._distances: NDArray[np.float64] | None = None

    def _alloc(self, shape: tuple[int, int]) -> None:
        h, w = shape
        # The search works on the grid padded by a border of impassable cells (see _kernels.astar).
        self._passable_pad2 = np.zeros((h + 2, w + 2), dtype=np.uint8)
        self._penalty_pad2 = np.zeros((h + 2, w + 2), dtype=np.float64)
        self._link_views()

    def _link_views(self) -> None:
        self._pw = self._passable_pad2.shape[1]
        self._passable_pad = self._passable_pad2.ravel()  # views: the padded arrays are contiguous
        self._penalty_pad = self._penalty_pad2.ravel()
        self.penalty: NDArray[np.float64] = self._penalty_pad2[1:-1, 1:-1]
        # unpadded, line of sight
        self._passable = np.ascontiguousarray(self._passable_pad2[1:-1, 1:-1]).ravel()
        self.safe: NDArray[np.bool_] = self._passable.reshape(self.spec.shape).view(np.bool_)

    def _fill(self, boxes: list[tuple[slice, slice]]) -> None:
        """Safe mask and penalty from the capped squared distances, inside ``boxes``."""
        cfg = self.config
        mpc = self.spec.meters_per_cell
        max_d = cfg.max_distance_with_cost_m
        unpadded = self._passable.reshape(self.spec.shape)
        for rows, cols in boxes:
            d2 = self._d2[rows, cols]
            safe = safe_from_squared(d2, cfg.robot_radius_m, mpc)
            dist = np.sqrt(d2.astype(np.float64)) * mpc
            near = safe & (dist < max_d)
            pen = np.zeros(d2.shape, dtype=np.float64)
            pen[near] = (max_d - dist[near]) ** cfg.distance_cost_exponent
            prow, pcol = slice(rows.start + 1, rows.stop + 1), slice(cols.start + 1, cols.stop + 1)
            self._passable_pad2[prow, pcol] = safe
            self._penalty_pad2[prow, pcol] = pen
            unpadded[rows, cols] = safe

    @property
    def distances(self) -> NDArray[np.float64]:
        """Shape (height, width), metres from each cell centre to the nearest obstacle centre: exact below
        the cap (``max(robot_radius_m, max_distance_with_cost_m)`` plus a cell), ``inf`` beyond it."""
        if self._distances is None:
            d2 = self._d2
            self._distances = np.where(d2 >= self._cap * self._cap, np.inf,
                                       np.sqrt(d2.astype(np.float64)) * self.spec.meters_per_cell)
        return self._distances

    @property
    def labels(self) -> NDArray[np.int32]:
        """Shape (height, width), int32: the 4-connected safe region of each cell (0 = unsafe); computed at
        the first plan (a planner that only gives path lengths never needs it)."""
        if self._labels2 is None:
            labels, _ = ndimage.label(self.safe)
            self._labels2 = np.asarray(labels, dtype=np.int32)
        return self._labels2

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
        why = (
            f"{what} in an obstacle"
            if self.obstacles[iy, ix]
            else f"{what} within the robot radius of an obstacle"
        )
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
        labels = self.labels
        if labels[s_iy, s_ix] != labels[g_iy, g_ix]:
            return PlanResult(False, reason="no path", start_moved_m=s_moved, goal_moved_m=g_moved, note=note)
        b = self._bufs
        pw = self._pw
        found, cost, expanded = _kernels.astar(
            self._passable_pad, self._penalty_pad, pw, (s_iy + 1) * pw + s_ix + 1, (g_iy + 1) * pw + g_ix + 1,
            b.g, b.stamp, b.parent, b.pos, b.hk, b.hn, b.next_gen(), self._lip,
        )
        if not found:  # unreachable after the region test; kept for safety
            return PlanResult(False, reason="no path", expanded=int(expanded),
                              start_moved_m=s_moved, goal_moved_m=g_moved, note=note)
        # First and last waypoints: the exact start and goal, or the centres of the cells they moved to.
        spec = self.spec
        wx0, wy0 = (sx, sy) if s_moved == 0 else spec.cell_to_world_scalar(s_ix, s_iy)
        wx1, wy1 = (gx, gy) if g_moved == 0 else spec.cell_to_world_scalar(g_ix, g_iy)
        cells, waypoints, length = _kernels.build_path(
            b.parent, (g_iy + 1) * pw + g_ix + 1, pw, wx0, wy0, wx1, wy1,
            self._passable, w, spec.height, spec.origin_x, spec.origin_y, spec.meters_per_cell,
            cfg.prune, cfg.smooth, 0.0 if goal_theta is None else float(goal_theta), goal_theta is not None,
            b.keep,
        )
        return PlanResult(
            True, waypoints=waypoints, cells=cells, length_m=float(length), reason="", expanded=int(expanded),
            cost=float(cost), start_moved_m=s_moved, goal_moved_m=g_moved, note=note,
        )

    def path_lengths_from(self, start_xy: Sequence[float], *, until: NDArray[np.bool_] | None = None,
                          at_least_m: float = 0.0) -> NDArray[np.float64]:
        """Shortest 8-connected path lengths (metres) over safe cells from the start's cell centre.

        Same move set as :meth:`plan` (no corner cutting), geometric lengths only (1 or sqrt(2) cells,
        *without* the obstacle penalty). An unsafe start is moved as in :meth:`plan`
        (``start_snap_radius_m``). Dijkstra in numba.

        With ``until``, the search stops once every ``until`` cell reachable from the start is settled and
        it has settled a cell ``at_least_m`` away (or run out of cells): Dijkstra settles cells by length,
        so the lengths it gives are exact, and the cells farther than where it stopped are ``inf``.

        Args:
            start_xy: Start position (x, y), metres.
            until: Shape (height, width) bool, the cells whose lengths are needed; None: every cell.
            at_least_m: With ``until``: search at least this far (metres) when there is room.

        Returns:
            Shape (height, width), metres; ``inf`` where unreachable (everywhere if the start is unusable)
            or not searched.
        """
        sx, sy = _xy(start_xy, "start")
        s = self.spec
        if until is not None and np.shape(until) != s.shape:
            raise ConfigError(f"until must have the grid's shape {s.shape}, got {np.shape(until)}")
        pw = self._pw
        dist = np.full(self._passable_pad.size, np.inf, dtype=np.float64)
        ix, iy, _, why = self._endpoint(sx, sy, "start", self.config.start_snap_radius_m)
        if not why:
            want, n_wanted, far = self._passable_pad, 0, math.inf  # the full search: want is not read
            if until is not None:
                # The wanted cells in the start's region (4-connected regions are those of this move set).
                reachable = until & (self.labels == self.labels[iy, ix])
                want = np.zeros((s.height + 2, pw), dtype=np.uint8)
                want[1:-1, 1:-1] = reachable
                want = want.ravel()
                n_wanted, far = int(np.count_nonzero(reachable)), float(at_least_m)
            start = (iy + 1) * pw + ix + 1
            n = self._passable_pad.size
            # Rings as large as the grid: the wavefront never fills them on a map; 4n can never fill.
            for cap in (_pow2_at_least(n), _pow2_at_least(4 * n + 1)):
                if _kernels.dijkstra_lengths(self._passable_pad, pw, start, s.meters_per_cell, dist, want,
                                             n_wanted, far, cap):
                    break
                dist.fill(np.inf)
        return np.ascontiguousarray(dist.reshape(s.height + 2, pw)[1:-1, 1:-1])


def _pow2_at_least(n: int) -> int:
    """The smallest power of two >= ``n`` (>= 1)."""
    return 1 << max(0, (int(n) - 1).bit_length())
