"""Frontiers: the free cells of an occupancy grid that border unknown space, grouped into regions.

Definitions (seed §II-E-4, "boundaries between known and unknown regions"; Yamauchi, *A frontier-based
approach for autonomous exploration*, CIRA 1997):

* A **frontier cell** is a free cell (log-odds < 0) with at least one **4-adjacent** unknown cell
  (log-odds == 0). 4-adjacency, not 8: a free cell in the inside corner of two walls touches the unknown
  space *behind* the corner only diagonally, through the wall's corner cell, and must not count; a
  frontier seen through a real opening always has a 4-neighbour in the unknown. Cells outside the grid
  are not unknown (nothing can be learnt there), so the grid's border alone makes no frontier.
* A **frontier** is a connected region of frontier cells under **8-connectivity**, so that a diagonal
  line of frontier cells (a frontier seen at 45°) stays one region (``scipy.ndimage.label``).
* Regions smaller than ``min_size_cells`` are dropped: single free cells next to unknown ones are mostly
  LIDAR speckle on walls at grazing angles, not openings.
* A frontier is **enterable** (:func:`enterable`) when one of its cells has a 4-adjacent unknown cell
  where the robot's disc fits: no occupied cell within the robot radius of that cell's centre (the
  planner's safe rule, unknown counted as free). Free cells in front of a gap narrower than the robot
  between two wall cells (a wall seen at a grazing angle is hit every few cells) border unknown cells
  that are all unsafe: the robot cannot drive in there, and the space behind the gap is not reachable
  through it; the explorer keeps only enterable frontiers.
* Unknown space is the unknown cells in 4-connected unknown regions of at least ``min_unknown_cells``
  cells. Smaller pockets — cells between diverging rays far from the robot, corners the rays never reach
  — hide nothing the robot could drive to and would only be chased; they are left out.

Frontiers are returned in the order ``scipy.ndimage.label`` numbers them: by their first cell in
row-major order (``iy``, then ``ix``). Pure numpy/scipy; no LCM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..grid import GridSpec, OccupancyGrid
from ..planning.distance import safe_from_squared

# 8-connectivity for grouping frontier cells into regions.
_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True, slots=True)
class Frontier:
    """One connected frontier region.

    Attributes:
        cells: Shape (K, 2) int64, the region's cells as ``(ix, iy)`` rows in row-major order.
        centroid_xy: World position (metres) of the mean of the cells' centres; may lie off the region
            (e.g. an L-shaped frontier) and off free space.
        size: Number of cells K.
        size_m: Size as a length in metres, ``K * meters_per_cell`` (explore_lite's measure).
    """

    cells: NDArray[np.int64] = field(repr=False)
    centroid_xy: tuple[float, float]
    size: int
    size_m: float


def unknown_space(grid: OccupancyGrid, min_unknown_cells: int = 1) -> NDArray[np.bool_]:
    """Unknown cells in 4-connected unknown regions of at least ``min_unknown_cells`` cells."""
    unknown = np.asarray(grid.cells == 0)
    if min_unknown_cells <= 1 or not unknown.any():
        return unknown
    labels, count = ndimage.label(unknown)  # 4-connectivity
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    big = sizes >= min_unknown_cells
    big[0] = False
    return np.asarray(big[labels])


def frontier_mask(grid: OccupancyGrid, min_unknown_cells: int = 1) -> NDArray[np.bool_]:
    """Boolean mask ``(height, width)`` of the frontier cells: free, with a 4-adjacent cell of unknown
    space (:func:`unknown_space`)."""
    unknown = unknown_space(grid, min_unknown_cells)
    padded = np.pad(unknown, 1, constant_values=False)  # outside the grid is not unknown
    near_unknown = padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:]
    return np.asarray((grid.cells < 0) & near_unknown)


def label_frontiers(grid: OccupancyGrid, min_unknown_cells: int = 1) -> tuple[NDArray[np.int32], int]:
    """Label the frontier regions: ``(labels (height, width) int32, count)``; 0 is "not a frontier"."""
    labels, count = ndimage.label(frontier_mask(grid, min_unknown_cells), structure=_EIGHT)
    return np.asarray(labels, dtype=np.int32), int(count)


def find_frontiers(grid: OccupancyGrid, min_size_cells: int = 1,
                   min_unknown_cells: int = 1) -> list[Frontier]:
    """Frontier regions of ``grid`` with at least ``min_size_cells`` cells.

    Args:
        grid: The occupancy grid (log-odds: > 0 occupied, < 0 free, 0 unknown).
        min_size_cells: Smallest region kept, in cells (>= 1).
        min_unknown_cells: Smallest unknown region that counts as unknown space, in cells.

    Returns:
        The regions, ordered by their first cell in row-major order (``iy``, then ``ix``).
    """
    if min_size_cells < 1:
        raise ValueError(f"min_size_cells must be at least 1, got {min_size_cells}")
    labels, count = label_frontiers(grid, min_unknown_cells)
    if count == 0:
        return []
    iy, ix = np.nonzero(labels)  # row-major order
    lab = labels[iy, ix]
    order = np.argsort(lab, kind="stable")  # group by label, keeping row-major order inside each
    iy, ix, lab = iy[order], ix[order], lab[order]
    starts = np.searchsorted(lab, np.arange(1, count + 1), side="left")
    ends = np.searchsorted(lab, np.arange(1, count + 1), side="right")
    return [
        make_frontier(grid.spec, ix[s:e], iy[s:e]) for s, e in zip(starts, ends) if e - s >= min_size_cells
    ]


def make_frontier(spec: GridSpec, ix: NDArray[np.integer], iy: NDArray[np.integer]) -> Frontier:
    """The :class:`Frontier` of the region with cells ``(ix[k], iy[k])``, given in row-major order."""
    cx, cy = spec.cell_to_world(ix, iy)
    cells = np.stack([ix, iy], axis=1).astype(np.int64)
    k = int(cells.shape[0])
    return Frontier(cells, (float(np.mean(cx)), float(np.mean(cy))), k, k * spec.meters_per_cell)


def enterable(frontiers: list[Frontier], grid: OccupancyGrid, robot_radius_m: float) -> list[Frontier]:
    """The frontiers with a 4-adjacent unknown cell that has no occupied cell within ``robot_radius_m`` of
    its centre (see the module docstring), in their order.

    The disc test is the planner's (:func:`~mazebot.planning.distance.safe_from_squared`); cells outside
    the grid are not occupied.
    """
    if not frontiers:
        return []
    h, w = grid.spec.shape
    cells = np.concatenate([f.cells for f in frontiers])
    owner = np.repeat(np.arange(len(frontiers)), [f.size for f in frontiers])
    steps = np.array([(1, 0), (-1, 0), (0, 1), (0, -1)])
    nx = (cells[:, 0][:, None] + steps[:, 0]).ravel()
    ny = (cells[:, 1][:, None] + steps[:, 1]).ravel()
    no = np.repeat(owner, 4)
    inside = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
    nx, ny, no = nx[inside], ny[inside], no[inside]
    unknown = grid.cells[ny, nx] == 0
    nx, ny, no = nx[unknown], ny[unknown], no[unknown]
    # The offsets an occupied cell at which would make a cell unsafe: the planner's own rule.
    k = math.ceil(robot_radius_m / grid.spec.meters_per_cell) + 1
    dy, dx = np.mgrid[-k : k + 1, -k : k + 1]
    disc = ~safe_from_squared(dx * dx + dy * dy, robot_radius_m, grid.spec.meters_per_cell)
    fits = np.ones(nx.size, dtype=bool)
    for ox, oy in zip(dx[disc], dy[disc], strict=True):
        x, y = nx + ox, ny + oy
        ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        occ = np.zeros(nx.size, dtype=bool)
        occ[ok] = grid.cells[y[ok], x[ok]] > 0
        fits &= ~occ
    keep = np.zeros(len(frontiers), dtype=bool)
    keep[no[fits]] = True
    return [f for f, k_ in zip(frontiers, keep) if k_]
