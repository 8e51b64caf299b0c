"""The branch-and-bound scan-to-submap matcher against its twins and an exhaustive search."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import twins
from mazebot.grid import GridSpec, OccupancyGrid
from mazebot.slam.matcher import (
    MatchGrid,
    _branch_and_bound,
    _discretize,
    _mean_at,
    _pool_level,
    _rotated_cells,
    _window_scores,
    angle_step,
    best_elsewhere,
    match_scan,
)


def _random_grid(seed: int, h: int = 50, w: int = 60, density: float = 0.03) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    g = OccupancyGrid.empty(GridSpec(-1.5, -1.25, 0.05, w, h))
    g.cells[rng.random((h, w)) < density] = 10
    return g


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000), s=st.sampled_from([1, 2, 4, 8]), h=st.integers(1, 20), w=st.integers(1, 20)
)
def test_pool_level_matches_its_twin(seed: int, s: int, h: int, w: int) -> None:
    prev = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    out = np.empty_like(prev)
    _pool_level(prev, s, out)
    np.testing.assert_array_equal(out, twins.pool_level(prev, s))


def test_levels_are_block_maxima() -> None:
    g = _random_grid(3)
    mg = MatchGrid(g, 0.05, 5, 0)
    for h in range(mg.depth):
        np.testing.assert_array_equal(mg.levels[h], twins.block_max(mg.levels[0], 1 << h))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(0, 30), dx=st.integers(-5, 40), dy=st.integers(-5, 40))
def test_mean_at_matches_its_twin(seed: int, m: int, dx: int, dy: int) -> None:
    rng = np.random.default_rng(seed)
    level = rng.random((30, 35)).astype(np.float32)
    cx = rng.integers(-10, 45, size=m).astype(np.int64)
    cy = rng.integers(-10, 40, size=m).astype(np.int64)
    assert _mean_at(level, cx, cy, dx, dy) == pytest.approx(twins.mean_at(level, cx, cy, dx, dy), abs=1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), a=st.integers(1, 40), m=st.integers(0, 60))
def test_rotated_cells_match_their_twin(seed: int, a: int, m: int) -> None:
    """The same cells as numpy's broadcast, to the cell (points on cell borders included)."""
    rng = np.random.default_rng(seed)
    ths = rng.uniform(-math.pi, math.pi, a)
    pts = rng.uniform(-15.0, 15.0, size=(m, 2))
    pts[: m // 3] = np.round(pts[: m // 3] / 0.05) * 0.05
    x0, y0, ox, oy = (float(v) for v in rng.uniform(-20.0, 20.0, 4))
    ix = np.empty((a, m), dtype=np.int64)
    iy = np.empty_like(ix)
    _rotated_cells(np.cos(ths), np.sin(ths), x0, y0, pts, ox, oy, 0.05, ix, iy)
    wx, wy = twins.rotated_cells(np.cos(ths), np.sin(ths), x0, y0, pts, ox, oy, 0.05)
    np.testing.assert_array_equal(ix, wx)
    np.testing.assert_array_equal(iy, wy)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.integers(1, 40), n_off=st.integers(1, 7))
def test_window_scores_match_their_twin(seed: int, m: int, n_off: int) -> None:
    rng = np.random.default_rng(seed)
    level = rng.random((40, 50)).astype(np.float32)
    pts = rng.uniform(-1.5, 1.5, size=(m, 2))
    ths = rng.uniform(-math.pi, math.pi, 3)
    off = (np.arange(n_off) - n_off // 2) * 0.05
    out = np.empty((3, n_off, n_off))
    _window_scores(level, pts, 0.2, -0.1, np.cos(ths), np.sin(ths), off, -1.25, -1.0, 0.05, out)
    want = twins.window_scores(level, pts, 0.2, -0.1, np.cos(ths), np.sin(ths), off, -1.25, -1.0, 0.05)
    np.testing.assert_allclose(out, want, atol=1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), excl=st.booleans(), min_score=st.sampled_from([0.0, 0.1, 0.3, 0.9]))
def test_branch_and_bound_finds_the_exhaustive_best(seed: int, excl: bool, min_score: float) -> None:
    """Bounds are admissible: the depth-first search returns the best leaf of the whole window (or none above
    the threshold), with and without an exclusion disc, pose on cell borders and points off the grid
    included."""
    rng = np.random.default_rng(seed)
    mg = MatchGrid(_random_grid(seed), 0.05, 4, 0)
    pts = rng.uniform(-2.0, 2.0, size=(25, 2))
    pts[:3] = np.round(pts[:3] / 0.05) * 0.05  # endpoints on cell borders
    center = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)])
    half = 6
    step = angle_step(pts, 0.05, 30.0)
    cx, cy, _ = _discretize(mg, center, pts, half, 3, step)
    n = 2 * half + 1
    ex = (int(rng.integers(0, n)), int(rng.integers(0, n)), 9) if excl else (0, 0, -1)
    out = np.empty(4)
    _branch_and_bound(mg.levels, cx, cy, n, n, min_score, *ex, out)
    want = twins.branch_and_bound(mg.levels, cx, cy, n, n, min_score, *ex)
    if want is None:
        assert out[0] < 0
    else:
        assert out[3] == pytest.approx(want[3], abs=1e-6)
        # The leaf found scores what it claims (ties may pick another leaf of the same score).
        a, dx, dy = int(out[0]), int(out[1]), int(out[2])
        assert twins.mean_at(mg.levels[0], cx[a], cy[a], dx, dy) == pytest.approx(out[3], abs=1e-6)


def _room() -> OccupancyGrid:
    """A 6 m x 4 m room with an L-shaped inner wall and a pillar: no symmetry."""
    g = OccupancyGrid.empty(GridSpec(-3.5, -2.5, 0.05, 140, 100))
    c = g.cells
    c[10, 10:130] = 20
    c[90, 10:130] = 20
    c[10:91, 10] = 20
    c[10:91, 129] = 20
    c[40:70, 60] = 20
    c[69, 60:90] = 20
    c[25:28, 100:103] = 20
    return g


def _scan_points(g: OccupancyGrid, pose: np.ndarray, n: int = 180) -> np.ndarray:
    """Endpoints (robot frame) of rays cast from ``pose`` to the occupied cells (a crude lidar)."""
    occ = g.cells > 0
    out = []
    for a in np.linspace(-math.pi, math.pi, n, endpoint=False):
        th = pose[2] + a
        for r in np.arange(0.05, 8.0, 0.01):
            x, y = pose[0] + r * math.cos(th), pose[1] + r * math.sin(th)
            ix, iy = g.spec.world_to_cell_scalar(x, y)
            if 0 <= ix < g.spec.width and 0 <= iy < g.spec.height and occ[iy, ix]:
                out.append((r * math.cos(a), r * math.sin(a)))
                break
    return np.array(out)


def test_match_scan_recovers_the_pose_from_a_wrong_guess() -> None:
    g = _room()
    truth = np.array([0.4, -0.3, 0.3])
    pts = _scan_points(g, truth)
    mg = MatchGrid(g, 0.05, 6, 0)
    guess = truth + np.array([0.7, -0.5, -0.25])
    m = match_scan(
        mg, pts, guess, half_xy_m=1.0, half_rad=0.4, min_score=0.5, runner_up_margin=0.05, exclude_m=0.3
    )
    assert m is not None
    assert math.hypot(*(m.pose[:2] - truth[:2])) < 0.08
    assert abs(math.remainder(m.pose[2] - truth[2], 2 * math.pi)) < 0.02
    assert m.score > m.runner_up + 0.05  # unambiguous in a room without symmetry
    assert m.score == pytest.approx(mg.score(m.pose, pts), abs=1e-6)


def test_match_scan_says_none_when_nothing_fits() -> None:
    g = _room()
    pts = _scan_points(g, np.array([0.4, -0.3, 0.3]))
    empty = MatchGrid(OccupancyGrid.empty(g.spec), 0.05, 4, 0)
    assert (
        match_scan(
            empty,
            pts,
            np.zeros(3),
            half_xy_m=0.5,
            half_rad=0.2,
            min_score=0.1,
            runner_up_margin=0.05,
            exclude_m=0.3,
        )
        is None
    )


def test_a_corridor_is_ambiguous_along_its_axis() -> None:
    """Two long parallel walls: a scan from inside fits every position along the corridor, so the best pose
    elsewhere scores as well as the best."""
    g = OccupancyGrid.empty(GridSpec(-10.0, -2.0, 0.05, 400, 80))
    g.cells[30, :] = 20
    g.cells[50, :] = 20
    pts = _scan_points(g, np.array([0.0, 0.0, 0.0]), n=90)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < 4.0]
    m = match_scan(MatchGrid(g, 0.05, 6, 0), pts, np.array([0.3, 0.05, 0.02]), half_xy_m=1.0, half_rad=0.2,
                   min_score=0.5, runner_up_margin=0.05, exclude_m=0.3)
    assert m is not None
    assert m.runner_up > m.score - 0.05


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), min_score=st.sampled_from([0.0, 0.2, 0.4]))
def test_best_elsewhere_is_the_exhaustive_best_outside_the_disc(seed: int, min_score: float) -> None:
    """One search of the window round ``pose`` with a disc of ``exclude_m`` round its position left out:
    the exhaustive search's best there (every heading of the window), or -inf when none is above
    ``min_score``."""
    rng = np.random.default_rng(seed)
    mg = MatchGrid(_random_grid(seed), 0.05, 4, 0)
    pts = rng.uniform(-2.0, 2.0, size=(25, 2))
    pose = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)])
    half, half_rad, exclude = 6, 0.02, 0.15
    got = best_elsewhere(mg, pts, pose, half_xy_m=half * 0.05, half_rad=half_rad, exclude_m=exclude,
                         min_score=min_score, max_range_m=30.0)
    step = angle_step(pts, 0.05, 30.0)
    cx, cy, _ = _discretize(mg, pose, pts, half, math.ceil(half_rad / step), step)
    want = twins.branch_and_bound(mg.levels, cx, cy, 2 * half + 1, 2 * half + 1, min_score, half, half, 9)
    if want is None:
        assert got == -math.inf
    else:
        assert got == pytest.approx(want[3], abs=1e-6)


def test_a_match_is_unique_in_a_room_and_not_in_a_corridor() -> None:
    """The verify window's question (backend.LoopClosure._runner_up): nothing else scores within 0.05 of a
    match in a room without symmetry; along a corridor the same scan fits a metre further on."""
    room = _room()
    truth = np.array([0.4, -0.3, 0.3])
    pts = _scan_points(room, truth)
    mg = MatchGrid(room, 0.05, 7, 0)
    m = match_scan(mg, pts, truth + np.array([0.3, -0.2, 0.1]), half_xy_m=1.0, half_rad=0.4, min_score=0.5,
                   runner_up_margin=None, exclude_m=0.3)
    assert m is not None and m.runner_up == -math.inf  # not searched: the caller asks best_elsewhere
    kw = {"half_xy_m": 2.0, "half_rad": 0.4, "exclude_m": 0.3, "max_range_m": 30.0}
    assert best_elsewhere(mg, pts, m.pose, min_score=m.score - 0.05, **kw) == -math.inf
    corridor = OccupancyGrid.empty(GridSpec(-10.0, -2.0, 0.05, 400, 80))
    corridor.cells[30, :] = 20
    corridor.cells[50, :] = 20
    cp = _scan_points(corridor, np.array([0.0, 0.0, 0.0]), n=90)
    cp = cp[np.hypot(cp[:, 0], cp[:, 1]) < 4.0]
    cg = MatchGrid(corridor, 0.05, 7, 0)
    cm = match_scan(cg, cp, np.array([0.3, 0.05, 0.02]), half_xy_m=1.0, half_rad=0.2, min_score=0.5,
                    runner_up_margin=None, exclude_m=0.3)
    assert cm is not None
    assert best_elsewhere(cg, cp, cm.pose, min_score=cm.score - 0.05, **kw) > cm.score - 0.05
