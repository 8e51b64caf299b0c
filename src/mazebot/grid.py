"""Grid geometry (:class:`GridSpec`) and the int8 log-odds occupancy grid (:class:`OccupancyGrid`).

Cells are indexed ``(ix, iy)``: column ``ix`` along x from ``origin_x``, row ``iy`` along y from
``origin_y`` (MBot ``.map`` convention: row 0 at ``origin_y``). Arrays are stored ``cells[iy, ix]``, shape
``(height, width)``. A cell with log-odds > 0 is occupied, < 0 is free, == 0 is unknown.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError

LOG_ODDS_MIN = -128
LOG_ODDS_MAX = 127


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Where a grid lies: origin (metres, the corner of cell (0, 0)), metres per cell, and size in cells."""

    origin_x: float
    origin_y: float
    meters_per_cell: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if not (self.meters_per_cell > 0 and np.isfinite(self.meters_per_cell)):
            raise ConfigError(f"meters_per_cell must be positive, got {self.meters_per_cell}")
        if self.width <= 0 or self.height <= 0:
            raise ConfigError(f"grid size must be positive, got {self.width}x{self.height}")
        if not (np.isfinite(self.origin_x) and np.isfinite(self.origin_y)):
            raise ConfigError(f"grid origin must be finite, got ({self.origin_x}, {self.origin_y})")

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(height, width)``."""
        return (self.height, self.width)

    @property
    def num_cells(self) -> int:
        return self.width * self.height

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` in metres, for plotting."""
        return (
            self.origin_x,
            self.origin_x + self.width * self.meters_per_cell,
            self.origin_y,
            self.origin_y + self.height * self.meters_per_cell,
        )

    def world_to_cell(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Cell indices ``(ix, iy)`` holding world points (metres); may lie outside the grid."""
        ix = np.floor((np.asarray(x, dtype=np.float64) - self.origin_x) / self.meters_per_cell)
        iy = np.floor((np.asarray(y, dtype=np.float64) - self.origin_y) / self.meters_per_cell)
        return ix.astype(np.int64), iy.astype(np.int64)

    def world_to_cell_scalar(self, x: float, y: float) -> tuple[int, int]:
        ix, iy = self.world_to_cell(x, y)
        return int(ix), int(iy)

    def cell_to_world(self, ix: ArrayLike, iy: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World coordinates (metres) of cell centres."""
        x = self.origin_x + (np.asarray(ix, dtype=np.float64) + 0.5) * self.meters_per_cell
        y = self.origin_y + (np.asarray(iy, dtype=np.float64) + 0.5) * self.meters_per_cell
        return x, y

    def cell_to_world_scalar(self, ix: int, iy: int) -> tuple[float, float]:
        return (
            self.origin_x + (ix + 0.5) * self.meters_per_cell,
            self.origin_y + (iy + 0.5) * self.meters_per_cell,
        )

    def contains(self, ix: ArrayLike, iy: ArrayLike) -> NDArray[np.bool_]:
        """Whether cell indices lie inside the grid."""
        ix = np.asarray(ix)
        iy = np.asarray(iy)
        return np.asarray((ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height))

    def contains_world(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.bool_]:
        return self.contains(*self.world_to_cell(x, y))

    def window(self, x: float, y: float, width_m: float, height_m: float) -> GridSpec:
        """The part of this grid within a ``width_m`` x ``height_m`` box centred on ``(x, y)``: whole cells
        of this grid (same lattice, so cells copy across unchanged), at least one; the whole grid when the
        box holds it."""
        mpc = self.meters_per_cell
        ix0, iy0 = self.world_to_cell_scalar(x - width_m / 2, y - height_m / 2)
        ix1, iy1 = self.world_to_cell_scalar(x + width_m / 2, y + height_m / 2)
        ix0, iy0 = min(max(ix0, 0), self.width - 1), min(max(iy0, 0), self.height - 1)
        ix1, iy1 = min(max(ix1, ix0), self.width - 1), min(max(iy1, iy0), self.height - 1)
        ox, oy = self.origin_x + ix0 * mpc, self.origin_y + iy0 * mpc
        return GridSpec(ox, oy, mpc, ix1 - ix0 + 1, iy1 - iy0 + 1)


@dataclass(slots=True)
class OccupancyGrid:
    """An int8 log-odds occupancy grid: a :class:`GridSpec` and ``cells`` of shape ``(height, width)``."""

    spec: GridSpec
    cells: NDArray[np.int8] = field(repr=False)

    def __post_init__(self) -> None:
        self.cells = np.asarray(self.cells, dtype=np.int8)
        if self.cells.shape != self.spec.shape:
            raise ConfigError(f"cells shape {self.cells.shape} does not match grid {self.spec.shape}")

    @classmethod
    def empty(cls, spec: GridSpec) -> OccupancyGrid:
        """An all-unknown grid."""
        return cls(spec, np.zeros(spec.shape, dtype=np.int8))

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(self.spec, self.cells.copy())

    @property
    def occupied(self) -> NDArray[np.bool_]:
        return np.asarray(self.cells > 0)

    @property
    def free(self) -> NDArray[np.bool_]:
        return np.asarray(self.cells < 0)

    @property
    def unknown(self) -> NDArray[np.bool_]:
        return np.asarray(self.cells == 0)

    def counts(self) -> dict[str, int]:
        """Numbers of occupied, free and unknown cells."""
        return {
            "occupied": int(np.count_nonzero(self.cells > 0)),
            "free": int(np.count_nonzero(self.cells < 0)),
            "unknown": int(np.count_nonzero(self.cells == 0)),
        }

    def value_at(self, x: float, y: float, default: int = 0) -> int:
        """Log-odds of the cell holding world point (x, y); ``default`` outside the grid."""
        ix, iy = self.spec.world_to_cell_scalar(x, y)
        if 0 <= ix < self.spec.width and 0 <= iy < self.spec.height:
            return int(self.cells[iy, ix])
        return default

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return self.spec == other.spec and bool(np.array_equal(self.cells, other.cells))
