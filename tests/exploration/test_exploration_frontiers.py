"""Frontier extraction on hand-drawn grids: exact cells, regions, order, size filter, centroids."""

from __future__ import annotations

import numpy as np
import pytest

from mazebot.exploration import find_frontiers, frontier_mask, unknown_space
from mazebot.exploration.frontiers import enterable
from mazebot.grid import GridSpec, OccupancyGrid

_CHARS = {"#": 100, ".": -100, "?": 0}


def ascii_grid(rows: list[str], mpc: float = 0.1) -> OccupancyGrid:
    """Rows of '#' occupied, '.' free, '?' unknown; ``rows[0]`` is iy = 0, characters are ix = 0, 1, ..."""
    cells = np.array([[_CHARS[c] for c in r.replace(" ", "")] for r in rows], dtype=np.int8)
    h, w = cells.shape
    return OccupancyGrid(GridSpec(0.0, 0.0, mpc, w, h), cells)


def cells_of(f) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in c) for c in f.cells]


def test_every_free_cell_touching_unknown_is_a_frontier_cell() -> None:
    g = ascii_grid([
        "? ? ? ? ?",
        "? . . . ?",
        "? . . . ?",
        "? ? ? ? ?",
    ])
    fs = find_frontiers(g)
    assert len(fs) == 1
    assert cells_of(fs[0]) == [(1, 1), (2, 1), (3, 1), (1, 2), (2, 2), (3, 2)]  # row-major
    assert fs[0].size == 6
    assert fs[0].size_m == pytest.approx(0.6)
    assert fs[0].centroid_xy == pytest.approx((0.25, 0.2))


def test_inner_free_cells_are_not_frontier_cells() -> None:
    g = ascii_grid([
        "# # # # #",
        "# . . . #",
        "# . . . #",
        "# . . . #",
        "# ? ? ? #",
    ])
    mask = frontier_mask(g)
    # Only the row next to the unknown row; the rows behind it see no unknown 4-neighbour.
    assert sorted(zip(*np.nonzero(mask), strict=True)) == [(3, 1), (3, 2), (3, 3)]


def test_diagonal_contact_with_unknown_through_a_wall_corner_is_not_a_frontier() -> None:
    # (1, 1) touches the unknown (2, 2) only diagonally, past the walls' corner: 4-adjacency says no.
    g = ascii_grid([
        ". . #",
        ". . #",
        "# # ?",
    ])
    assert not frontier_mask(g).any()
    assert find_frontiers(g) == []


def test_diagonal_frontier_line_is_one_region_by_8_connectivity() -> None:
    g = ascii_grid([
        ". . . ?",
        ". . ? ?",
        ". ? ? ?",
        "? ? ? ?",
    ])
    fs = find_frontiers(g)
    assert len(fs) == 1
    assert cells_of(fs[0]) == [(2, 0), (1, 1), (0, 2)]


def test_separate_openings_give_separate_regions_in_row_major_order_and_small_ones_are_dropped() -> None:
    g = ascii_grid([
        "# # # # # # # # #",
        "# . . . . . . . #",
        "# . . . . . . . #",
        "# ? ? ? # # ? # #",
    ])
    fs = find_frontiers(g, min_size_cells=1)
    assert [cells_of(f) for f in fs] == [[(1, 2), (2, 2), (3, 2)], [(6, 2)]]
    assert fs[0].centroid_xy == pytest.approx((0.25, 0.25))
    assert fs[1].centroid_xy == pytest.approx((0.65, 0.25))
    big = find_frontiers(g, min_size_cells=2)
    assert [cells_of(f) for f in big] == [[(1, 2), (2, 2), (3, 2)]]
    assert find_frontiers(g, min_size_cells=4) == []


def test_grid_border_is_not_unknown_and_known_maps_have_no_frontier() -> None:
    g = ascii_grid([
        ". . .",
        ". # .",
        ". . .",
    ])
    assert find_frontiers(g) == []
    assert find_frontiers(OccupancyGrid.empty(GridSpec(0, 0, 0.05, 4, 3))) == []


def test_occupied_cells_next_to_unknown_are_not_frontiers() -> None:
    g = ascii_grid([
        "? ? ?",
        "# # #",
        ". . .",
    ])
    assert find_frontiers(g) == []


def test_min_size_must_be_positive() -> None:
    g = ascii_grid([". ?"])
    with pytest.raises(ValueError, match="min_size_cells must be at least 1"):
        find_frontiers(g, min_size_cells=0)


def test_small_unknown_pockets_are_not_unknown_space() -> None:
    g = ascii_grid([
        ". . . . . . ? ?",
        ". . . . . . ? ?",
        ". . ? . . . ? ?",
        ". . . . . . ? ?",
    ])
    # A one-cell hole at (2, 2) rings itself with four frontier cells ...
    assert [cells_of(f) for f in find_frontiers(g)] == [[(5, 0), (5, 1), (5, 2), (5, 3)],
                                                        [(2, 1), (1, 2), (3, 2), (2, 3)]]
    # ... unless pockets that small do not count as unknown space: then only the real frontier is left.
    assert not unknown_space(g, 2)[2, 2] and unknown_space(g, 2)[0, 6]
    assert [cells_of(f) for f in find_frontiers(g, min_unknown_cells=2)] == [[(5, 0), (5, 1), (5, 2), (5, 3)]]


def test_a_gap_in_a_wall_narrower_than_the_robot_is_not_enterable() -> None:
    # 5 cm cells, robot radius 0.1 m (2 cells). Row 3 is a wall hit every 3rd cell (a wall seen at a
    # grazing angle): its unknown cells lie within 2 cells of a wall cell, so the robot cannot be there.
    # The same wall with a 7-cell opening (x = 10..16): the opening's middle cell is 4 cells from the
    # nearest wall cell, so the frontier in front of it is enterable.
    rows = [
        "......................",
        "......................",
        "......................",
        "#??#??#??#???????#??#?",
        "??????????????????????",
        "??????????????????????",
        "??????????????????????",
    ]
    g = ascii_grid(rows, mpc=0.05)
    fs = find_frontiers(g)
    kept = enterable(fs, g, 0.1)
    assert len(fs) == 6 and len(kept) == 1  # five gap frontiers dropped, the opening's kept
    assert (13, 2) in cells_of(kept[0])
    closed = ascii_grid([r.replace("#???????#", "#??#??#?#") for r in rows], mpc=0.05)
    fs_closed = find_frontiers(closed)
    assert fs_closed and enterable(fs_closed, closed, 0.1) == []
    # A robot smaller than a cell fits in any unknown cell that is not a wall cell.
    assert enterable(fs_closed, closed, 0.04) == fs_closed


def test_an_open_frontier_is_enterable_and_occupied_cells_off_the_grid_do_not_exist() -> None:
    g = ascii_grid(["? ? ? ?", ". . . .", ". . . ."], mpc=0.05)  # unknown along the grid's edge
    fs = find_frontiers(g)
    assert enterable(fs, g, 0.1) == fs
