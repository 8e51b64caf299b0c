"""The obstacle distance grid (exact Euclidean distance transform) and the safe-cell rule.

Distances are measured between cell centres, in metres: an obstacle cell has distance 0, its
4-neighbours ``meters_per_cell``, and so on (``scipy.ndimage.distance_transform_edt``, exact). Cells
outside the grid are not obstacles, as in the course's checker (``OccupancyGrid::logOdds`` reads 0 off the
map). A grid with no obstacle cell has distance ``inf`` everywhere.

*Safe* (the checker's rule, data README mbot-astar / ``astar_test.cpp`` ``is_safe_cell``): a cell is safe
when the disc of radius ``robot_radius_m`` about its centre holds no obstacle cell centre, the boundary
included — i.e. the nearest obstacle is *strictly* farther than the radius. The test is done on squared
distances in cells (integers from the transform) against ``(r / meters_per_cell)²`` with a relative slack
of 1e-6 (:data:`BOUNDARY_SLACK`), so 0.1 m at 0.05 m/cell is "2 cells: unsafe" even when the resolution
came through a float32 message field.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..grid import OccupancyGrid

# Relative slack on the squared radius, so a radius that is a whole number of cells up to rounding
# counts the cells on the disc's boundary as inside the disc, as the checker does. 1e-6 covers float32
# resolutions too: occupancy_grid_t carries meters_per_cell as float32 (0.05 -> 0.0500000007), which
# would otherwise put the 2-cell boundary just outside a 0.1 m disc.
BOUNDARY_SLACK = 1e-6


def obstacle_mask(grid: OccupancyGrid, unknown_is_obstacle: bool = False) -> NDArray[np.bool_]:
    """Obstacle cells: log-odds > 0, and also == 0 (unknown) when ``unknown_is_obstacle``.

    Args:
        grid: The log-odds occupancy grid.
        unknown_is_obstacle: Count unknown cells as obstacles.

    Returns:
        Bool array, shape (height, width), indexed ``[iy, ix]``.
    """
    cells = grid.cells
    return np.asarray(cells >= 0) if unknown_is_obstacle else np.asarray(cells > 0)


def squared_cell_distances(obstacles: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Squared Euclidean distance (in cells², exact integers) from each cell centre to the nearest obstacle.

    Args:
        obstacles: Bool array (height, width), True at obstacle cells.

    Returns:
        Int64 array (height, width); 0 at obstacles; a huge value (``2**62``) when there is no obstacle.
    """
    if not obstacles.any():
        return np.full(obstacles.shape, np.int64(2**62), dtype=np.int64)
    d = ndimage.distance_transform_edt(~obstacles)
    return np.rint(np.asarray(d, dtype=np.float64) ** 2).astype(np.int64)


def obstacle_distances(grid: OccupancyGrid, unknown_is_obstacle: bool = False) -> NDArray[np.float64]:
    """Metres from each cell centre to the nearest obstacle cell centre (exact Euclidean).

    Args:
        grid: The log-odds occupancy grid; obstacles are cells with log-odds > 0.
        unknown_is_obstacle: Also count unknown (log-odds 0) cells as obstacles.

    Returns:
        Float64 array (height, width), metres; 0 at obstacle cells, ``inf`` everywhere if there is none.
    """
    obstacles = obstacle_mask(grid, unknown_is_obstacle)
    if not obstacles.any():
        return np.full(obstacles.shape, np.inf, dtype=np.float64)
    d2 = squared_cell_distances(obstacles)
    return np.sqrt(d2.astype(np.float64)) * grid.spec.meters_per_cell


def safe_from_squared(d2_cells: NDArray[np.int64], robot_radius_m: float, meters_per_cell: float) -> NDArray[np.bool_]:
    """Safe cells: nearest obstacle strictly farther than the robot radius (boundary counts as inside).

    Args:
        d2_cells: Squared distances in cells² (:func:`squared_cell_distances`).
        robot_radius_m: Robot radius, metres.
        meters_per_cell: Grid resolution, metres per cell.

    Returns:
        Bool array of the same shape.
    """
    r2 = (robot_radius_m / meters_per_cell) ** 2
    return np.asarray(d2_cells > r2 * (1.0 + BOUNDARY_SLACK) + BOUNDARY_SLACK)


def safe_mask(grid: OccupancyGrid, robot_radius_m: float, unknown_is_obstacle: bool = False) -> NDArray[np.bool_]:
    """The planner's safe cells for a grid (see the module docstring for the rule).

    Args:
        grid: The log-odds occupancy grid.
        robot_radius_m: Robot radius, metres.
        unknown_is_obstacle: Also count unknown cells as obstacles.

    Returns:
        Bool array (height, width).
    """
    d2 = squared_cell_distances(obstacle_mask(grid, unknown_is_obstacle))
    return safe_from_squared(d2, robot_radius_m, grid.spec.meters_per_cell)
