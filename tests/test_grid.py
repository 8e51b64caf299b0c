"""GridSpec world<->cell conversion and the log-odds grid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mazebot.errors import ConfigError
from mazebot.grid import GridSpec, OccupancyGrid

specs = st.builds(
    GridSpec,
    st.floats(-100, 100, allow_nan=False),
    st.floats(-100, 100, allow_nan=False),
    st.sampled_from([0.01, 0.05, 0.1, 0.25, 1.0]),
    st.integers(1, 500),
    st.integers(1, 500),
)


@given(specs, st.integers(-10, 600), st.integers(-10, 600))
def test_world_to_cell_of_cell_centre_is_identity(spec: GridSpec, ix: int, iy: int) -> None:
    x, y = spec.cell_to_world(ix, iy)
    jx, jy = spec.world_to_cell(x, y)
    assert (int(jx), int(jy)) == (ix, iy)


# Keep clear of the far edge by more than float rounding of origin + extent.
@given(specs, st.floats(0, 0.999), st.floats(0, 0.999))
def test_point_lies_in_its_cell(spec: GridSpec, fx: float, fy: float) -> None:
    x = spec.origin_x + fx * spec.width * spec.meters_per_cell
    y = spec.origin_y + fy * spec.height * spec.meters_per_cell
    ix, iy = spec.world_to_cell_scalar(x, y)
    cx, cy = spec.cell_to_world_scalar(ix, iy)
    assert abs(cx - x) <= spec.meters_per_cell / 2 + 1e-9
    assert abs(cy - y) <= spec.meters_per_cell / 2 + 1e-9
    assert bool(spec.contains(ix, iy))


def test_cell_borders_and_outside() -> None:
    s = GridSpec(-1.0, -1.0, 0.5, 4, 4)
    assert s.world_to_cell_scalar(-1.0, -1.0) == (0, 0)
    assert s.world_to_cell_scalar(-0.5, -0.5) == (1, 1)  # a border belongs to the upper cell
    assert s.world_to_cell_scalar(-1.01, 0.0) == (-1, 2)
    assert not bool(s.contains(-1, 2))
    assert not bool(s.contains(4, 0))
    assert s.extent == (-1.0, 1.0, -1.0, 1.0)


def test_vectorised_conversion() -> None:
    s = GridSpec(0.0, 0.0, 0.1, 10, 5)
    ix, iy = s.world_to_cell(np.array([0.05, 0.95, 1.5]), np.array([0.0, 0.49, 0.1]))
    assert ix.tolist() == [0, 9, 15]
    assert iy.tolist() == [0, 4, 1]
    assert s.contains(ix, iy).tolist() == [True, True, False]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((0, 0, 0.0, 1, 1), "meters_per_cell"),
        ((0, 0, 0.1, 0, 1), "size"),
        ((float("nan"), 0, 0.1, 1, 1), "origin"),
    ],
)
def test_bad_spec(args: tuple, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GridSpec(*args)


def test_occupancy_counts_and_value_at() -> None:
    g = OccupancyGrid.empty(GridSpec(0.0, 0.0, 1.0, 3, 2))
    g.cells[0, 0] = 100
    g.cells[1, 2] = -50
    assert g.counts() == {"occupied": 1, "free": 1, "unknown": 4}
    assert g.value_at(0.5, 0.5) == 100
    assert g.value_at(2.5, 1.5) == -50
    assert g.value_at(9.0, 9.0, default=7) == 7
    with pytest.raises(ConfigError, match="shape"):
        OccupancyGrid(g.spec, np.zeros((3, 3)))


def test_window_is_whole_cells_of_the_grid_round_a_point() -> None:
    spec = GridSpec(-30.0, -30.0, 0.05, 1000, 1000)
    w = spec.window(-5.93, -1.01, 10.0, 10.0)
    assert w.meters_per_cell == 0.05 and 200 <= w.width <= 201 and 200 <= w.height <= 201
    # Same lattice: the window's cells are cells of the grid.
    kx = (w.origin_x - spec.origin_x) / 0.05
    ky = (w.origin_y - spec.origin_y) / 0.05
    assert abs(kx - round(kx)) < 1e-9 and abs(ky - round(ky)) < 1e-9
    x0, x1, y0, y1 = w.extent
    assert x0 <= -10.93 and x1 >= -0.93 and y0 <= -6.01 and y1 >= 3.99
    # A box that holds the grid gives the grid; a box past its corner gives the corner's cells.
    small = GridSpec(0.0, 0.0, 0.05, 60, 40)
    assert small.window(1.5, 1.0, 10.0, 10.0) == small
    corner = small.window(-1.0, -1.0, 2.2, 2.2)
    assert (corner.origin_x, corner.origin_y, corner.width, corner.height) == (0.0, 0.0, 3, 3)  # x, y <= 0.1
