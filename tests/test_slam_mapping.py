"""Mapping: the ray-tracing kernel against a plain-Python twin, hand-drawn rays, grid growth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mazebot.grid import LOG_ODDS_MAX, LOG_ODDS_MIN, GridSpec, OccupancyGrid
from mazebot.slam.config import MappingConfig
from mazebot.slam.mapping import centered_spec, grown_spec, regrid, trace_rays


def twin_trace(cells, spec, pose, origins, ends, hit, hit_odds, miss_odds, max_range):
    """Plain-Python reference: Bresenham from each ray's origin cell, pass -miss, endpoint +hit, clamped."""
    cells = cells.astype(np.int64).copy()
    h, w = cells.shape
    px, py, pth = pose
    c, s = math.cos(pth), math.sin(pth)
    became, freed = [], []
    for (ox, oy), (ex, ey), is_hit in zip(origins, ends, hit, strict=True):
        rng = math.hypot(ex - ox, ey - oy)
        if rng > max_range:
            f = max_range / rng
            ex, ey = ox + (ex - ox) * f, oy + (ey - oy) * f
            is_hit = False
        wo = (px + c * ox - s * oy, py + s * ox + c * oy)
        we = (px + c * ex - s * ey, py + s * ex + c * ey)
        x0 = math.floor((wo[0] - spec.origin_x) / spec.meters_per_cell)
        y0 = math.floor((wo[1] - spec.origin_y) / spec.meters_per_cell)
        x1 = math.floor((we[0] - spec.origin_x) / spec.meters_per_cell)
        y1 = math.floor((we[1] - spec.origin_y) / spec.meters_per_cell)
        line = []
        dx, dy = abs(x1 - x0), -abs(y1 - y0)
        sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
        err, x, y = dx + dy, x0, y0
        while True:
            line.append((x, y))
            if (x, y) == (x1, y1):
                break
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x += sx
            if e2 <= dx:
                err += dx
                y += sy
        for k, (x, y) in enumerate(line):
            if 0 <= x < w and 0 <= y < h:
                old = cells[y, x]
                new = old + hit_odds if (k == len(line) - 1 and is_hit) else old - miss_odds
                new = min(LOG_ODDS_MAX, max(LOG_ODDS_MIN, new))
                cells[y, x] = new
                if new > 0 >= old:
                    became.append((x, y))
                elif old > 0 >= new:
                    freed.append((x, y))
    return cells.astype(np.int8), became, freed


SPEC = GridSpec(-1.0, -0.5, 0.1, 20, 12)
coord = st.floats(-1.6, 1.6, allow_nan=False)
# Poses exactly on cell borders are common (multiples of the 0.1 m cell); include them.
border = st.integers(-12, 12).map(lambda k: k * 0.1)


@settings(max_examples=150, deadline=None)
@given(
    pose=st.tuples(st.one_of(coord, border), st.one_of(coord, border), st.floats(-math.pi, math.pi)),
    rays=st.lists(st.tuples(coord, coord, coord, coord, st.booleans()), min_size=0, max_size=25),
    start=st.integers(-128, 127),
    max_range=st.sampled_from([0.3, 1.0, 5.0]),
)
def test_kernel_matches_twin(pose, rays, start, max_range):
    cells = np.full(SPEC.shape, start, dtype=np.int8)
    o = np.array([[r[0], r[1]] for r in rays], dtype=np.float64).reshape(-1, 2)
    e = np.array([[r[2], r[3]] for r in rays], dtype=np.float64).reshape(-1, 2)
    h = np.array([r[4] for r in rays], dtype=bool)
    want, became, freed = twin_trace(cells, SPEC, pose, o, e, h, 3, 1, max_range)
    up = trace_rays(cells, SPEC, pose, o, e, h, 3, 1, max_range)
    np.testing.assert_array_equal(cells, want)
    assert {tuple(c) for c in up.became_occupied.tolist()} == set(became)
    if freed:
        fx, fy = zip(*freed, strict=True)
        assert up.freed_box == (min(fx), min(fy), max(fx), max(fy))
    else:
        assert up.freed_box is None


def test_one_ray_hand_drawn():
    spec = GridSpec(0.0, 0.0, 1.0, 6, 1)
    cells = np.zeros(spec.shape, dtype=np.int8)
    up = trace_rays(cells, spec, (0.5, 0.5, 0.0), [[0.0, 0.0]], [[4.0, 0.0]], [True], 3, 1, 10.0)
    assert cells.tolist() == [[-1, -1, -1, -1, 3, 0]]
    assert up.became_occupied.tolist() == [[4, 0]]
    # A ray longer than max range is cut there and only clears.
    cells[:] = 0
    trace_rays(cells, spec, (0.5, 0.5, 0.0), [[0.0, 0.0]], [[4.0, 0.0]], [True], 3, 1, 2.0)
    assert cells.tolist() == [[-1, -1, -1, 0, 0, 0]]


def test_saturates_at_int8_limits():
    spec = GridSpec(0.0, 0.0, 1.0, 3, 1)
    cells = np.zeros(spec.shape, dtype=np.int8)
    for _ in range(100):
        trace_rays(cells, spec, (0.5, 0.5, 0.0), [[0.0, 0.0]], [[2.0, 0.0]], [True], 3, 2, 10.0)
    assert cells.tolist() == [[LOG_ODDS_MIN, LOG_ODDS_MIN, LOG_ODDS_MAX]]


def test_rays_leaving_the_grid_and_empty_scans():
    cells = np.zeros(SPEC.shape, dtype=np.int8)
    up = trace_rays(cells, SPEC, (0.0, 0.0, 0.0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool), 3, 1, 5.0)
    assert up.rays == 0 and not cells.any()
    trace_rays(cells, SPEC, (0.0, 0.0, 0.0), [[0.0, 0.0]], [[50.0, 0.0]], [True], 3, 1, 100.0)
    assert (cells[5, 10:] == -1).all() and cells.max() == 0  # the hit lies off the grid
    # Non-finite rays are dropped; a non-finite pose is refused.
    trace_rays(cells, SPEC, (0.0, 0.0, 0.0), [[0.0, 0.0]], [[np.nan, 0.0]], [True], 3, 1, 5.0)
    with pytest.raises(ValueError, match="finite"):
        trace_rays(cells, SPEC, (np.nan, 0.0, 0.0), [[0.0, 0.0]], [[1.0, 0.0]], [True], 3, 1, 5.0)


def test_grow_keeps_cells_aligned():
    g = OccupancyGrid.empty(centered_spec(MappingConfig(width_m=2.0, height_m=2.0)))
    g.cells[3, 7] = 42
    assert grown_spec(g.spec, -0.5, 0.5, -0.5, 0.5, 1.0) is None
    spec = grown_spec(g.spec, -3.2, 0.5, -0.5, 2.7, 1.0)
    assert spec is not None and spec.extent[0] <= -3.2 and spec.extent[3] > 2.7
    big = regrid(g, spec)
    x, y = g.spec.cell_to_world_scalar(7, 3)
    assert big.value_at(x, y) == 42
    assert int(np.count_nonzero(big.cells)) == 1


def _wall_scan(angles_deg, wall_x=1.0):
    """Rays from the origin to the vertical wall x = wall_x, one per angle (degrees, |a| < 90)."""
    from mazebot.slam.scan import LocalScan

    a = np.radians(np.asarray(angles_deg, dtype=float))
    ends = np.stack([np.full(a.size, wall_x), wall_x * np.tan(a)], axis=1)
    return LocalScan(0.0, np.zeros_like(ends), ends, np.ones(a.size, dtype=bool))


def test_surface_normals_of_a_flat_wall_ignore_incidence():
    scan = _wall_scan(np.arange(-60, 61, 1.0))
    assert np.allclose(scan.normals, [1.0, 0.0], atol=1e-9)  # away from the sensor, whatever the incidence


def test_surface_normals_fall_back_to_the_ray_at_depth_edges_and_lone_hits():
    from mazebot.slam.scan import LocalScan

    # Two walls at 1 m and 3 m: the rays at the jump keep their one-sided normals; a lone return (its
    # neighbours did not return) gets its ray's direction.
    a = np.radians(np.arange(-10, 11, 1.0))
    r = np.where(a < 0, 1.0 / np.cos(a), 3.0 / np.cos(a))
    ends = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    hit = np.ones(a.size, dtype=bool)
    scan = LocalScan(0.0, np.zeros_like(ends), ends, hit)
    assert np.allclose(scan.normals, [1.0, 0.0], atol=1e-9)
    lone = hit.copy()
    lone[[4, 6]] = False
    scan = LocalScan(0.0, np.zeros_like(ends), ends, lone)
    ray = ends[5] / np.linalg.norm(ends[5])
    assert np.allclose(scan.normals[5], ray)


def test_hits_move_into_the_wall_by_the_offset_along_the_normal():
    from mazebot.slam.mapping import extend_hits

    deg = np.arange(0.0, 61.0, 1.0)
    scan = _wall_scan(deg)
    along_normal = extend_hits(scan.ends, scan.hit, 0.025, scan.normals)
    assert np.allclose(along_normal[:, 0], 1.025)  # every hit half a 5 cm cell deep
    assert np.allclose(along_normal[:, 1], scan.ends[:, 1])
    # Lone hits (30 degrees apart: no usable neighbour) fall back to their rays, and land cos(incidence) deep.
    lone = _wall_scan([0.0, 30.0, 60.0])
    along_ray = extend_hits(lone.ends, lone.hit, 0.025, lone.normals)
    assert np.allclose(along_ray[:, 0], 1.0 + 0.025 * np.cos(np.radians([0.0, 30.0, 60.0])))


def test_map_of_a_border_aligned_wall_from_oblique_rays_marks_only_the_wall_cells():
    from mazebot.slam.mapping import update_map

    # The wall's face x = 1.0 lies on a cell border; every hit, however oblique, lands in the column
    # behind it (ix 30), and none in the free column in front (ix 29).
    scan = _wall_scan(np.arange(-70, 71, 0.5))
    grid = OccupancyGrid.empty(GridSpec(-0.5, -3.0, 0.05, 40, 120))
    update_map(grid, [0.0, 0.0, 0.0], scan, MappingConfig())
    occ = grid.cells > 0
    assert occ[:, 30].any() and not occ[:, 29].any()


def twin_surface_normals(origins, ends, hit, min_gap_m: float = 0.1,
                    spacing_factor: float = 4.0, max_dphi_rad: float = 0.1):
    """Plain-numpy twin of ``mazebot.slam.scan.surface_normals`` (vectorised over the rays)."""
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    e = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(hit, dtype=np.bool_).reshape(-1)
    d = e - o
    r = np.hypot(d[:, 0], d[:, 1])
    ray = d / np.where(r > 0, r, 1.0)[:, None]
    n = e.shape[0]
    if n < 3:
        return ray
    phi = np.arctan2(d[:, 1], d[:, 0])

    def usable(j):
        gap = np.hypot(*(e[j] - e).T)
        dphi = np.abs(np.remainder(phi[j] - phi + np.pi, 2 * np.pi) - np.pi)
        return (h & h[j] & (gap <= np.maximum(min_gap_m, spacing_factor * r * dphi)) & (gap > 0)
                & (dphi <= max_dphi_rad))

    idx = np.arange(n)
    nxt, prv = (idx + 1) % n, (idx - 1) % n
    ok_n, ok_p = usable(nxt), usable(prv)
    a = np.where(ok_p[:, None], e[prv], e)
    b = np.where(ok_n[:, None], e[nxt], e)
    t = b - a
    tl = np.hypot(t[:, 0], t[:, 1])
    good = (ok_n | ok_p) & (tl > 0)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1) / np.where(tl > 0, tl, 1.0)[:, None]
    nrm *= np.sign(np.sum(nrm * ray, axis=1))[:, None] + (np.sum(nrm * ray, axis=1) == 0)[:, None]
    return np.where(good[:, None], nrm, ray)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 80), holes=st.floats(0.0, 0.5))
def test_surface_normals_kernel_matches_twin(seed, n, holes):
    from mazebot.slam.scan import surface_normals

    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(-np.pi, np.pi, n))
    r = rng.choice([0.5, 1.0, 3.0], n) + rng.normal(0, 0.02, n)  # three surfaces: depth edges
    ends = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    origins = rng.normal(0, 0.01, (n, 2))
    hit = rng.uniform(size=n) >= holes
    got = surface_normals(origins, ends, hit)
    want = twin_surface_normals(origins, ends, hit)
    assert np.allclose(got, want, atol=1e-9)
    assert np.allclose(np.hypot(got[:, 0], got[:, 1]), 1.0) if n else got.shape == (0, 2)
