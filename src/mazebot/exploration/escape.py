"""Escape: finding the maze's exit on the SLAM map and a goal just outside it.

A maze here is a region enclosed by walls, with an opening of its outer wall to a free margin outside
(mazebot's generated worlds leave free space around the maze; through the opening the LIDAR sees it).

**Maze extent.** The walls are the occupied cells. They are grouped into connected components
(8-connectivity) after a dilation by ``merge_cells`` cells, which bridges the gaps SLAM leaves in walls
(unseen corner posts, grazing angles): gaps up to ``2 * merge_cells`` cells, which at the explorer's 2
cells (0.2 m at 5 cm) hold no safe cell for the robot anyway, so no passable exit is ever closed. The
maze is found among the components whose bounding box contains the home cell (the robot starts inside
the maze) and that look like an enclosure:

* *ring coverage* at least ``min_ring_coverage``: the fraction of the box's border positions (each column
  of the top and bottom edges, each row of the left and right edges) where the component has a cell within
  ``1 + merge_cells`` cells of that edge. A maze's outer wall covers its box's border but for the exit
  (~0.95); a free-standing L covers about half of its box's border;
* every one of the four sides covered at least ``min_side_coverage``: a dead end seen from inside (three
  walls and the posts of the fourth side) covers ~0.85 of its border, but its open side only ~0.3, while
  the side of a maze's outer wall with the exit lacks one maze cell of several;
* at least ``min_wall_fraction`` as many cells as its box's border is long, so that sparse pieces
  never count. (Once this was a fraction of the *largest* enclosing component: in a large hall, the
  hall's own wall is that, and the maze inside it fell below the fraction and was never found.)

Of those, the one with the *smallest* box is the maze — mazebot's simulator ends the world a free margin
past the maze and shows the world's edge to the LIDAR as a wall, so the SLAM map can hold a second, larger
ring around the maze — provided no *other* wall piece (of at least 4 cells) lies in a frame of
``frame_cells`` cells round its box's border (inside and outside it, and past its corners). A maze's
outer wall is alone there: inner walls join it, and the world's edge lies a margin away. A box that is
cut short while the map is partial — an inner wall taken for the outer one, because the stretch of outer
wall joining the rest is not mapped yet — has that rest of the outer wall in its frame, and is rejected.

**Out of the maze** means the robot's centre lies ``margin_m`` (0.3 m: ``mazebot.sim.world.ESCAPE_MARGIN_M``,
the one definition the simulator's truth and the summary use) or more beyond the outer boundary, by the
Chebyshev distance to the box's outer faces (:func:`depth_m`). On the SLAM map the explorer asks
:data:`MAP_SLACK_M` more (:func:`pose_outside`): the box's face may be mapped a cell inside the true one,
and the headline "escaped" must never be said of a robot the truth finds short of the margin.

**Exit cells** are free, safe cells reachable from the robot whose centres lie that deep and half a cell
more (the path follower stops within 2 cm of its goal, and the cell's centre is where it stops). They can
exist only if there is an opening wide enough for the robot: reachability comes from the planner's safe
cells, which keep the robot's radius from walls (and from unknown cells when the planner treats unknown as
an obstacle). Nothing needs to be *seen* beyond the opening: rays without return clear the free space they
cross (``ScanInputConfig.no_return_clear_m``), so an opening onto open space, or onto the edge of the
world, shows free cells past the wall like any other. The **exit goal** is the exit cell with the shortest
path among those :data:`GOAL_EXTRA_M` deeper still (so the stop decision is met before the goal and
SLAM's jitter cannot undo it), else the deepest exit cells' nearest (a narrow margin, a map edge); its
heading points away from the maze's centre.

**Exploring in escape mode** goes at most :func:`explore_depth_m` past the box: beyond an exit onto open
space (or the edge of the world's map) there is always another frontier. Before the box is found, targets
within that depth of every wall seen (:func:`walls_box`) come first and the others only when none is left:
a priority, not a limit, so a partial map whose walls' box is too small never ends the exploration early.

Caveat: while the maze is only partly mapped, a box that passes all the tests can still be smaller than
the maze (an unmapped stretch of outer wall longer than the frame), and a cell "outside" it be a corridor
inside. The explorer therefore re-checks the goal against the grown map on arrival and only then counts
the escape (see :mod:`mazebot.exploration.explorer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..grid import GridSpec, OccupancyGrid

_EIGHT = np.ones((3, 3), dtype=bool)
# On the SLAM map an escape needs this much beyond the margin: the box's outer face can be mapped a cell
# (5 cm) inside the truth's when the outermost wall cells are not hit yet.
MAP_SLACK_M = 0.05
# An exit goal lies this much deeper than the stop decision needs, where the map allows (mazebot choice:
# two cells, about what the robot drives between two SLAM poses at 0.2 m/s and 5 Hz, plus a cell).
GOAL_EXTRA_M = 0.1
# Wall pieces smaller than this (cells) are SLAM speckle, not walls, for the frame test of maze_box.
_SPECKLE_CELLS = 4


@dataclass(frozen=True, slots=True)
class CellBox:
    """An inclusive box of cells: ``ix0 <= ix <= ix1``, ``iy0 <= iy <= iy1``."""

    ix0: int
    iy0: int
    ix1: int
    iy1: int

    def contains(self, ix: int, iy: int) -> bool:
        return self.ix0 <= ix <= self.ix1 and self.iy0 <= iy <= self.iy1

    @property
    def area(self) -> int:
        return (self.ix1 - self.ix0 + 1) * (self.iy1 - self.iy0 + 1)

    def outside_distance(self, ix: NDArray[np.int64], iy: NDArray[np.int64]) -> NDArray[np.int64]:
        """Chebyshev distance (cells) from cells to the box; 0 inside it."""
        dx = np.maximum(np.maximum(self.ix0 - ix, ix - self.ix1), 0)
        dy = np.maximum(np.maximum(self.iy0 - iy, iy - self.iy1), 0)
        return np.asarray(np.maximum(dx, dy))


@dataclass(frozen=True, slots=True)
class ExitGoal:
    """A goal outside the maze: position (metres, a cell centre), heading (radians), path length (metres)."""

    x: float
    y: float
    theta: float
    cell: tuple[int, int]
    path_length_m: float


def maze_box(
    grid: OccupancyGrid,
    home_cell: tuple[int, int],
    *,
    merge_cells: int = 1,
    min_wall_fraction: float = 0.25,
    min_ring_coverage: float = 0.75,
    min_side_coverage: float = 0.5,
    frame_cells: int = 7,
) -> CellBox | None:
    """Bounding box (cells) of the maze's walls, or None when no wall component encloses ``home_cell``.

    Args:
        grid: The SLAM map.
        home_cell: ``(ix, iy)`` of the robot's start, inside the maze.
        merge_cells: Dilation (cells) that joins wall pieces separated by small gaps.
        min_wall_fraction: Components with fewer cells than this fraction of their box's border length
            are ignored.
        min_ring_coverage: Smallest fraction of its box's border a component must cover.
        min_side_coverage: Smallest fraction of each side of its box a component must cover.
        frame_cells: Half-width (cells) of the frame round the box's border that must hold no other
            wall piece. It must stay below the distance of any wall beyond the outer wall where an exit is
            to be found: an exit cell lies ``margin`` past the box and keeps the robot radius from walls,
            so ``margin + radius`` in cells (7 at 0.25 m, 0.1 m and 5 cm) is as wide as it can safely be.
    """
    occ = grid.cells > 0
    if not occ.any():
        return None
    joined = occ
    if merge_cells > 0:
        joined = ndimage.binary_dilation(occ, structure=_EIGHT, iterations=merge_cells)
    labels, count = ndimage.label(joined, structure=_EIGHT)
    labels = np.where(occ, labels, 0)  # boxes and sizes of the real wall cells only
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    hx, hy = home_cell
    band = 1 + merge_cells
    enclosing: list[tuple[int, int, CellBox]] = []
    for k, sl in enumerate(ndimage.find_objects(labels, max_label=count), start=1):
        if sl is None:
            continue
        iy, ix = np.nonzero(labels[sl] == k)
        ix, iy = ix + int(sl[1].start), iy + int(sl[0].start)
        box = _trimmed_box(ix, iy, band, min_side_coverage, frame_cells)
        if not box.contains(hx, hy):
            continue
        inside = (ix >= box.ix0) & (ix <= box.ix1) & (iy >= box.iy0) & (iy <= box.iy1)
        ix, iy = ix[inside] - box.ix0, iy[inside] - box.iy0
        w, h = box.ix1 - box.ix0 + 1, box.iy1 - box.iy0 + 1
        sides = _side_coverage(ix, iy, w, h, band)
        ring = (w * (sides[0] + sides[1]) + h * (sides[2] + sides[3])) / (2 * (w + h))
        if (
            ring >= min_ring_coverage - 1e-9
            and min(sides) >= min_side_coverage - 1e-9
            and sizes[k] >= min_wall_fraction * 2 * (w + h)
        ):
            enclosing.append((int(sizes[k]), k, box))
    big = [(box.area, -n, box.ix0, box.iy0, k, box) for n, k, box in enclosing]
    for *_, k, box in sorted(big, key=lambda t: t[:4]):
        if not _frame_has_other_walls(labels, sizes, k, box, frame_cells):
            return box
    return None


def _side_coverage(ix: NDArray[np.int64], iy: NDArray[np.int64], w: int, h: int,
                   band: int) -> tuple[float, float, float, float]:
    """Fractions of the top, bottom, left and right sides of a ``w`` x ``h`` box (cells relative to its
    corner) that the cells cover within ``band`` cells of that side."""
    return (
        np.unique(ix[iy >= h - band]).size / w,
        np.unique(ix[iy < band]).size / w,
        np.unique(iy[ix < band]).size / h,
        np.unique(iy[ix >= w - band]).size / h,
    )


def _trimmed_box(ix: NDArray[np.int64], iy: NDArray[np.int64], band: int, min_side: float,
                 max_trim: int) -> CellBox:
    """The bounding box of a wall component's cells, each side moved inwards (at most ``max_trim``
    cells) to the wall that covers ``min_side`` of that side.

    A wall mapped from outside the maze at a grazing angle grows a stub of a few cells past the maze's
    corner (seen on an open-space maze: 3 cells past the right wall, along the bottom one). The bounding
    box then takes the stub's end for the right side, which the stub alone covers (2 %): the maze was
    not found, so the robot standing outside was not judged out. A side whose outermost band of
    ``band`` lines does not cover ``min_side`` of it goes inwards to the first band that does, and there
    to its outermost line holding half of what the band covers; a wall that goes on for more than
    ``max_trim`` cells is a wall, not a stub, and stays.
    """
    box = CellBox(int(ix.min()), int(iy.min()), int(ix.max()), int(iy.max()))
    for _ in range(2):  # the sides depend on each other's extent: a second pass settles them
        x0 = _trim_side(ix, iy, box.iy0, box.iy1, box.ix0, 1, band, min_side, max_trim)
        x1 = _trim_side(ix, iy, box.iy0, box.iy1, box.ix1, -1, band, min_side, max_trim)
        y0 = _trim_side(iy, ix, box.ix0, box.ix1, box.iy0, 1, band, min_side, max_trim)
        y1 = _trim_side(iy, ix, box.ix0, box.ix1, box.iy1, -1, band, min_side, max_trim)
        if x1 - x0 < 2 * band or y1 - y0 < 2 * band:
            return box
        box = CellBox(x0, y0, x1, y1)
    return box


def _trim_side(a: NDArray[np.int64], b: NDArray[np.int64], b0: int, b1: int, outer: int, step: int,
               band: int, min_side: float, max_trim: int) -> int:
    """One side of :func:`_trimmed_box`: cells at line ``a`` and position ``b`` along the side (``b0..b1``);
    the side starts at line ``outer`` and moves by ``step`` (+1 or -1) inwards."""
    along = (b >= b0) & (b <= b1)
    a, b = a[along], b[along]
    n = b1 - b0 + 1
    for t in range(max_trim + 1):
        lines = [outer + step * (t + d) for d in range(band)]
        sel = np.isin(a, lines)
        cover = np.unique(b[sel]).size / n
        if cover >= min_side - 1e-9:
            if t == 0:
                return outer  # nothing to trim: the side stays where the cells end (never too small)
            # Trimmed: the outermost line of the band holding half of what the band covers, the wall's
            # outer face where it is mapped, not the stub's last cells beside it.
            for line in lines:
                if np.unique(b[a == line]).size / n >= cover / 2:
                    return line
    return outer


def _frame_has_other_walls(
    labels: NDArray[np.int32], sizes: NDArray[np.int64], k: int, box: CellBox, frame_cells: int
) -> bool:
    """Whether wall pieces other than component ``k`` (and bigger than speckle) lie near the box's border.

    The frame is the box grown by ``frame_cells`` minus the box shrunk by as much: the outer wall's own
    cells, the corridor just inside it and the first cells outside it. Another wall piece there means the
    box is cut short: the outer wall goes on, but the piece joining it is not mapped yet.
    """
    h, w = labels.shape
    f = frame_cells
    x0, y0 = max(box.ix0 - f, 0), max(box.iy0 - f, 0)
    x1, y1 = min(box.ix1 + f, w - 1), min(box.iy1 + f, h - 1)
    zone = np.zeros(labels.shape, dtype=bool)
    zone[y0 : y1 + 1, x0 : x1 + 1] = True
    if box.ix1 - box.ix0 > 2 * f and box.iy1 - box.iy0 > 2 * f:
        zone[box.iy0 + f + 1 : box.iy1 - f, box.ix0 + f + 1 : box.ix1 - f] = False
    other = labels[zone]
    other = other[(other > 0) & (other != k)]
    return bool(np.any(sizes[other] >= _SPECKLE_CELLS)) if other.size else False


def cell_depth_m(
    box: CellBox, ix: NDArray[np.int64], iy: NDArray[np.int64], meters_per_cell: float
) -> NDArray[np.float64]:
    """How far cell centres lie beyond the box's outer faces (metres, Chebyshev; 0 inside the box)."""
    k = box.outside_distance(ix, iy)
    return np.asarray(np.where(k > 0, (k - 0.5) * meters_per_cell, 0.0))


def depth_m(box: CellBox, spec: GridSpec, x: float, y: float) -> float:
    """How far a point (metres, map frame) lies beyond the box's outer faces (Chebyshev; 0 inside)."""
    res = spec.meters_per_cell
    x0, y0 = spec.origin_x + box.ix0 * res, spec.origin_y + box.iy0 * res
    x1, y1 = spec.origin_x + (box.ix1 + 1) * res, spec.origin_y + (box.iy1 + 1) * res
    return max(x0 - x, x - x1, y0 - y, y - y1, 0.0)


def pose_outside(box: CellBox, spec: GridSpec, x: float, y: float, margin_m: float) -> bool:
    """The stop decision: the robot's centre lies ``margin_m + MAP_SLACK_M`` or more beyond the box."""
    return depth_m(box, spec, x, y) >= margin_m + MAP_SLACK_M - 1e-9


def _exit_depth_m(margin_m: float, meters_per_cell: float) -> float:
    """Least centre depth of an exit cell: the stop decision's depth and half a cell."""
    return margin_m + MAP_SLACK_M + 0.5 * meters_per_cell


def exit_mask(
    grid: OccupancyGrid,
    box: CellBox,
    safe: NDArray[np.bool_],
    path_lengths_m: NDArray[np.float64],
    margin_m: float,
) -> NDArray[np.bool_]:
    """Cells that count as outside the maze: free, safe, reachable, deep enough past ``box`` for the robot
    stopped there to be ``margin_m`` out (see the module docstring)."""
    h, w = grid.spec.shape
    iy, ix = np.mgrid[0:h, 0:w]
    res = grid.spec.meters_per_cell
    outside = cell_depth_m(box, ix, iy, res) >= _exit_depth_m(margin_m, res) - 1e-9
    return np.asarray(outside & safe & np.isfinite(path_lengths_m) & (grid.cells < 0))


def find_exit(
    grid: OccupancyGrid,
    box: CellBox,
    safe: NDArray[np.bool_],
    path_lengths_m: NDArray[np.float64],
    margin_m: float,
    excluded: NDArray[np.bool_] | None = None,
) -> ExitGoal | None:
    """The exit goal (see the module docstring; ties: row-major order), or None.

    Args:
        grid: The SLAM map.
        box: The maze's wall box (:func:`maze_box`).
        safe: The planner's safe cells, shape (height, width).
        path_lengths_m: Metres of shortest safe path from the robot, ``np.inf`` unreachable.
        margin_m: How far past the maze's outer boundary the robot must get (metres).
        excluded: Optional mask of cells not to choose (e.g. blacklisted).
    """
    mask = exit_mask(grid, box, safe, path_lengths_m, margin_m)
    if excluded is not None:
        mask &= ~excluded
    iy, ix = np.nonzero(mask)
    if iy.size == 0:
        return None
    res = grid.spec.meters_per_cell
    depth = cell_depth_m(box, ix, iy, res)
    deep = depth >= _exit_depth_m(margin_m, res) + GOAL_EXTRA_M - 1e-9
    if not deep.any():  # a narrow outside: the deepest cells there are
        deep = depth >= depth.max() - 1e-9
    iy, ix = iy[deep], ix[deep]
    lengths = path_lengths_m[iy, ix]
    best = int(np.lexsort((np.arange(iy.size), lengths))[0])
    bx, by = int(ix[best]), int(iy[best])
    x, y = grid.spec.cell_to_world_scalar(bx, by)
    cx, cy = grid.spec.cell_to_world_scalar(box.ix0, box.iy0)
    cx2, cy2 = grid.spec.cell_to_world_scalar(box.ix1, box.iy1)
    theta = math.atan2(y - 0.5 * (cy + cy2), x - 0.5 * (cx + cx2))
    return ExitGoal(x, y, theta, (bx, by), float(lengths[best]))


def walls_box(grid: OccupancyGrid) -> CellBox | None:
    """Bounding box of every occupied cell of the map (None with none). Before the maze's own box is found
    (a stretch of its outer wall unseen), frontiers within :func:`explore_depth_m` of it come first in
    escape mode: past every wall seen by more lies open space, where rays without return clear frontiers
    without end, while inside it the unseen stretch of outer wall that :func:`maze_box` needs may lie
    (open and thin seed 5: the robot left through the exit, chased open-space frontiers into the map's
    unseen edge, gave up after five failed targets and never saw the corridor behind the bottom wall)."""
    iy, ix = np.nonzero(grid.cells > 0)
    if iy.size == 0:
        return None
    return CellBox(int(ix.min()), int(iy.min()), int(ix.max()), int(iy.max()))


def explore_depth_m(margin_m: float, meters_per_cell: float) -> float:
    """How far past the maze's box (metres, cell centres) a frontier target may lie in escape mode: the
    exit goal's depth (:func:`find_exit`). Establishing an exit needs nothing deeper -- its cells are
    free and safe to that depth, and the frame test of :func:`maze_box` looks less far out -- while open
    space past an exit shows frontiers without end (rays without return clear 2 m past the last seen).
    A box cut short on a partial map still lets the exploration grow it: targets that deep past it see
    the walls that extend it."""
    return _exit_depth_m(margin_m, meters_per_cell) + GOAL_EXTRA_M


def is_outside(box: CellBox, cell: tuple[int, int], margin_m: float, meters_per_cell: float) -> bool:
    """Whether ``cell`` is deep enough past ``box`` to be an exit cell (the depth :func:`exit_mask` asks)."""
    d = cell_depth_m(box, np.array([cell[0]]), np.array([cell[1]]), meters_per_cell)
    return bool(d[0] >= _exit_depth_m(margin_m, meters_per_cell) - 1e-9)
