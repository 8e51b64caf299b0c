"""The robot disc against the truth grid: does a disc of radius r at (x, y) touch an occupied cell?

Exact, not a distance-transform approximation: the disc touches a cell when the distance from its centre to
the cell's square is below the radius (touching at exactly r is not a contact). Cells outside the grid count
as occupied: the world ends at the grid's edge, so a robot can never leave it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..grid import GridSpec
from ._jit import kernel


@kernel
def _disc_hits(occ: NDArray[np.uint8], ox: float, oy: float, res: float, x: float, y: float,
               r: float) -> bool:
    h, w = occ.shape
    ix0 = math.floor((x - r - ox) / res)
    ix1 = math.floor((x + r - ox) / res)
    iy0 = math.floor((y - r - oy) / res)
    iy1 = math.floor((y + r - oy) / res)
    r2 = r * r
    for iy in range(iy0, iy1 + 1):
        cy0 = oy + iy * res
        dy = max(cy0 - y, 0.0, y - (cy0 + res))
        if dy * dy >= r2:
            continue
        for ix in range(ix0, ix1 + 1):
            if 0 <= ix < w and 0 <= iy < h and occ[iy, ix] == 0:
                continue
            cx0 = ox + ix * res
            dx = max(cx0 - x, 0.0, x - (cx0 + res))
            if dx * dx + dy * dy < r2:
                return True
    return False


@kernel
def _nearest_wall_point(occ: NDArray[np.uint8], ox: float, oy: float, res: float, x: float, y: float,
                        search_r: float) -> tuple[float, float, float]:
    """The nearest point of any occupied or off-grid cell within ``search_r`` of (x, y), and its distance
    (``inf`` and the centre itself when none is that close)."""
    h, w = occ.shape
    ix0 = math.floor((x - search_r - ox) / res)
    ix1 = math.floor((x + search_r - ox) / res)
    iy0 = math.floor((y - search_r - oy) / res)
    iy1 = math.floor((y + search_r - oy) / res)
    best = math.inf
    bx = x
    by = y
    for iy in range(iy0, iy1 + 1):
        cy0 = oy + iy * res
        qy = min(max(y, cy0), cy0 + res)
        for ix in range(ix0, ix1 + 1):
            if 0 <= ix < w and 0 <= iy < h and occ[iy, ix] == 0:
                continue
            cx0 = ox + ix * res
            qx = min(max(x, cx0), cx0 + res)
            d = math.hypot(x - qx, y - qy)
            if d < best:
                best = d
                bx = qx
                by = qy
    return bx, by, best


def disc_collides(occupied: NDArray[np.bool_] | NDArray[np.uint8], spec: GridSpec, x: float, y: float,
                  radius_m: float) -> bool:
    """Whether a disc (centre ``x, y`` and ``radius_m`` in metres) touches an occupied or off-grid cell.

    Args:
        occupied: shape ``(height, width)``, nonzero where a cell is a wall (``cells[iy, ix]`` layout).
        spec: where the grid lies.
        x: disc centre, metres.
        y: disc centre, metres.
        radius_m: disc radius, metres (> 0).
    """
    occ = as_occupancy(occupied, spec)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"disc centre must be finite, got ({x}, {y})")
    if not radius_m > 0:
        raise ValueError(f"disc radius must be positive, got {radius_m}")
    return bool(_disc_hits(occ, spec.origin_x, spec.origin_y, spec.meters_per_cell, float(x), float(y),
                           float(radius_m)))


def as_occupancy(occupied: NDArray[np.bool_] | NDArray[np.uint8], spec: GridSpec) -> NDArray[np.uint8]:
    """A C-contiguous uint8 copy-free view (when possible) of an occupancy mask, checked against ``spec``."""
    occ = np.ascontiguousarray(occupied)
    if occ.shape != spec.shape:
        raise ValueError(f"occupancy mask shape {occ.shape} does not match the grid {spec.shape}")
    if occ.dtype != np.uint8:
        return np.ascontiguousarray(occ != 0, dtype=np.uint8)
    return np.asarray(occ, dtype=np.uint8)


def clearance_m(occupied: NDArray[np.bool_], spec: GridSpec) -> NDArray[np.float64]:
    """Distance (metres) from each cell centre to the nearest occupied or off-grid cell centre.

    An approximation (cell centres, not squares) used to choose start poses; collisions use
    :func:`disc_collides`, which is exact.
    """
    from scipy.ndimage import distance_transform_edt

    padded = np.zeros((spec.height + 2, spec.width + 2), dtype=bool)
    padded[1:-1, 1:-1] = ~np.asarray(occupied, dtype=bool)
    d = distance_transform_edt(padded)[1:-1, 1:-1]
    return np.asarray(d, dtype=np.float64) * spec.meters_per_cell
