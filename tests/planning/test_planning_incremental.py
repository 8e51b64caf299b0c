"""Planner.updated: the planner of a changed (or grown) map, recomputed around the changes, equals a planner
built from scratch; dirty_boxes covers every cell near a change."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mazebot.grid import GridSpec, OccupancyGrid
from mazebot.planning import Planner, PlannerConfig
from mazebot.planning.distance import dirty_boxes

NO_SNAP = {"start_snap_radius_m": 0.0, "goal_snap_radius_m": 0.0}


def assert_same_planner(got: Planner, want: Planner) -> None:
    assert got.spec == want.spec
    np.testing.assert_array_equal(got.obstacles, want.obstacles)
    np.testing.assert_array_equal(got.distances, want.distances)  # inf beyond the cap in both
    np.testing.assert_array_equal(got.safe, want.safe)
    np.testing.assert_array_equal(got.penalty, want.penalty)  # bit-equal: same distances, same formula
    np.testing.assert_array_equal(got.labels, want.labels)


def random_cells(rng: np.random.Generator, h: int, w: int, density: float) -> np.ndarray:
    u = rng.random((h, w))
    return np.where(u < density, 100, np.where(u < density + 0.1, 0, -100)).astype(np.int8)


def change(rng: np.random.Generator, cells: np.ndarray, kind: str) -> np.ndarray:
    """A copy of ``cells`` with some cells changed: scattered flips, a wall drawn or erased, or nothing."""
    out = cells.copy()
    h, w = out.shape
    if kind == "flips":
        k = int(rng.integers(1, 12))
        ys, xs = rng.integers(0, h, k), rng.integers(0, w, k)
        out[ys, xs] = rng.choice(np.array([100, 0, -100], dtype=np.int8), k)
    elif kind in ("wall", "erase"):
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        y1, x1 = min(h, y0 + int(rng.integers(1, 12))), min(w, x0 + int(rng.integers(1, 12)))
        out[y0:y1, x0:x1] = 100 if kind == "wall" else -100
    return out


configs = st.builds(
    lambda r, d, e, u: PlannerConfig(robot_radius_m=r, max_distance_with_cost_m=d, distance_cost_exponent=e,
                                     unknown_is_obstacle=u, **NO_SNAP),
    st.sampled_from([0.0, 0.05, 0.1]), st.sampled_from([0.0, 0.15, 0.4]), st.sampled_from([1.0, 2.0]),
    st.booleans(),
)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(1, 90), st.integers(1, 90), st.sampled_from([0.0, 0.02, 0.2]),
       configs, st.lists(st.sampled_from(["flips", "wall", "erase", "none"]), min_size=1, max_size=4))
def test_updated_equals_a_planner_from_scratch(seed: int, w: int, h: int, density: float, cfg: PlannerConfig,
                                               kinds: list[str]) -> None:
    rng = np.random.default_rng(seed)
    spec = GridSpec(-1.0, 0.5, 0.05, w, h)
    cells = random_cells(rng, h, w, density)
    planner = Planner(OccupancyGrid(spec, cells), cfg)
    for kind in kinds:  # a chain of updates, each from the previous updated planner
        cells = change(rng, cells, kind)
        grid = OccupancyGrid(spec, cells)
        fresh = Planner(grid, cfg)
        planner = planner.updated(grid)
        assert planner.grid is grid
        assert_same_planner(planner, fresh)
        free = np.argwhere(fresh.safe)
        if len(free) >= 2:
            (sy, sx), (gy, gx) = free[0], free[-1]
            a = planner.plan(spec.cell_to_world_scalar(sx, sy), spec.cell_to_world_scalar(gx, gy))
            b = fresh.plan(spec.cell_to_world_scalar(sx, sy), spec.cell_to_world_scalar(gx, gy))
            assert a.found == b.found and (a.cost == b.cost or math.isclose(a.cost, b.cost, rel_tol=1e-12))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 40),
    st.integers(1, 40),
    st.integers(0, 30),
    st.integers(0, 30),
    st.integers(0, 30),
    st.integers(0, 30),
    configs,
)
def test_updated_on_a_grown_map_equals_a_planner_from_scratch(
    seed: int, w: int, h: int, left: int, right: int, below: int, above: int, cfg: PlannerConfig
) -> None:
    """The map grew: the old grid is a window of the new one (new cells anywhere, old ones changed too)."""
    rng = np.random.default_rng(seed)
    mpc = 0.05
    old_cells = random_cells(rng, h, w, 0.1)
    old = Planner(OccupancyGrid(GridSpec(0.3, -0.2, mpc, w, h), old_cells), cfg)
    big = random_cells(rng, h + below + above, w + left + right, 0.1)
    big[below:below + h, left:left + w] = change(rng, old_cells, "flips")
    grid = OccupancyGrid(
        GridSpec(0.3 - left * mpc, -0.2 - below * mpc, mpc, w + left + right, h + below + above), big
    )
    assert_same_planner(old.updated(grid), Planner(grid, cfg))


def test_updated_rebuilds_on_another_frame_and_keeps_the_old_planner_usable() -> None:
    cells = np.full((30, 40), -100, dtype=np.int8)
    cells[15, 5:35] = 100
    spec = GridSpec(0.0, 0.0, 0.05, 40, 30)
    old = Planner(OccupancyGrid(spec, cells))
    # Half a cell off: not a whole-cell window, so built from scratch.
    shifted = OccupancyGrid(GridSpec(0.025, 0.0, 0.05, 40, 30), cells)
    assert_same_planner(old.updated(shifted), Planner(shifted))
    same = old.updated(OccupancyGrid(spec, cells.copy()))  # nothing changed: the penalty grid is shared
    assert same is not old and np.shares_memory(same.penalty, old.penalty)
    assert_same_planner(same, old)
    opened = cells.copy()
    opened[15, 5:35] = -100
    new = old.updated(OccupancyGrid(spec, opened))
    a, b = (0.5, 0.3), (0.5, 1.2)  # across the wall: a detour around its end before, straight after
    before, after = old.plan(a, b), new.plan(a, b)
    again = old.plan(a, b)  # the two share buffers: each search still sees only its own marks
    assert after.cost < before.cost == again.cost
    assert math.isclose(after.cost, 0.9 / 0.05, rel_tol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1), st.integers(1, 70), st.integers(1, 70), st.integers(0, 9), st.integers(1, 8)
)
def test_dirty_boxes_cover_every_cell_near_a_dirty_cell(
    seed: int, w: int, h: int, pad: int, tile: int
) -> None:
    rng = np.random.default_rng(seed)
    dirty = rng.random((h, w)) < rng.choice([0.0, 0.002, 0.02])
    covered = np.zeros((h, w), dtype=bool)
    for rows, cols in dirty_boxes(dirty, pad, tile):
        assert 0 <= rows.start < rows.stop <= h and 0 <= cols.start < cols.stop <= w
        covered[rows, cols] = True
    ys, xs = np.nonzero(dirty)
    near = np.zeros((h, w), dtype=bool)
    for y, x in zip(ys, xs, strict=True):
        near[max(0, y - pad):y + pad + 1, max(0, x - pad):x + pad + 1] = True
    assert not (near & ~covered).any()
    assert covered.any() == dirty.any()


def test_a_grown_map_keeps_the_safe_cells_of_its_old_window() -> None:
    # A large old map, grown on one side with nothing changed inside: the unpadded safe mask (read by the
    # start snap and the explorer) must hold the old window's safe cells, not only the recomputed border.
    # (It came out all unsafe there, so after the SLAM map grew the explorer found no start cell and no
    # path anywhere: a hall maze's exit was dropped as unreachable.)
    cells = np.full((120, 100), -100, dtype=np.int8)
    cells[:, 0] = cells[:, -1] = cells[0, :] = 100
    old = Planner(OccupancyGrid(GridSpec(0.0, 0.0, 0.05, 100, 120), cells))
    big = np.full((220, 100), -100, dtype=np.int8)
    big[:120] = cells
    grid = OccupancyGrid(GridSpec(0.0, 0.0, 0.05, 100, 220), big)
    new = old.updated(grid)
    assert new.safe[60, 50]  # the middle of the old window
    assert_same_planner(new, Planner(grid))
