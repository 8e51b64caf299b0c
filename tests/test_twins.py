"""Numba kernels against their plain-numpy twins (tests/twins.py), and every kernel accounted for."""

from __future__ import annotations

import ast
import importlib
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage

import mazebot
import twins
from mazebot import jit
from mazebot.planning._kernels import (
    _cell_ok,
    _dda_axis,
    _octile,
    _pop,
    _sift_up,
    astar,
    build_path,
    dijkstra_lengths,
    prune_line_of_sight,
    segment_clear,
    shortcut_waypoints,
)
from mazebot.sim.robot import _arc
from mazebot.slam.refine import (
    _add_prior,
    _inlier_count,
    _judge_endpoints,
    _levenberg_marquardt,
    _normal_equations,
    _refine_many,
    _solve3,
    _system,
)
from mazebot.slam.scan import _surface_normals
from mazebot.slam.sensor_model import _field_loglik, _stamp_obstacles

SRC = Path(mazebot.__file__).parent
RES = 0.05
ORIGIN = (-1.0, -0.5)


def _dist(seed: int, h: int = 30, w: int = 40) -> np.ndarray:
    """A distance-field-like float32 grid in [0, 0.3], a few cells exactly at the 0.25 truncation."""
    d = np.random.default_rng(seed).uniform(0.0, 0.3, size=(h, w)).astype(np.float32)
    d[d > 0.25] = 0.25
    return d


finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
# Points on cell borders (whole multiples of the resolution off the origin) as well as anywhere.
border = st.integers(-10, 50).map(lambda k: k * RES)
coord = st.one_of(finite, border)
points = st.lists(st.tuples(coord, coord), min_size=0, max_size=40).map(
    lambda p: np.array(p, dtype=np.float64).reshape(-1, 2))


def _kernel_modules() -> list[str]:
    """Modules whose source decorates a function with the JIT policy (``@kernel`` or planning's aliases)."""
    out = []
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        if "@kernel" in text or "@_jit" in text:
            out.append("mazebot." + ".".join(path.relative_to(SRC).with_suffix("").parts))
    return out


def test_every_kernel_is_accounted_for_in_twins() -> None:
    for name in _kernel_modules():
        importlib.import_module(name)
    assert set(jit.KERNELS) == twins.all_kernels()
    assert not set(twins.TWINS) & set(twins.UNTWINNED)


def test_no_kernel_bypasses_the_jit_policy() -> None:
    """numba.njit/jit is called only by mazebot.jit, so every kernel is registered."""
    for path in SRC.rglob("*.py"):
        if path.name == "jit.py" and path.parent == SRC:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("njit", "jit") and \
                    isinstance(node.value, ast.Name) and node.value.id == "numba":
                raise AssertionError(f"{path}: numba.{node.attr} outside mazebot.jit")
            if isinstance(node, ast.ImportFrom) and node.module == "numba" and \
                    any(a.name in ("njit", "jit") for a in node.names):
                raise AssertionError(f"{path}: imports numba.njit outside mazebot.jit")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=12, max_size=12))
def test_solve3_matches_twin(v: list[float]) -> None:
    a = np.array(v[:9]).reshape(3, 3)
    b = np.array(v[9:])
    out = np.zeros(3)
    ok = _solve3(a, b, out)
    want = twins.solve3(a, b)
    # (nearly) singular: the 1e-18 determinant test may fall either way in rounding
    if np.linalg.cond(a) > 1e12:
        return
    assert ok == (want is not None)
    if ok and want is not None and np.linalg.cond(a) < 1e8:
        np.testing.assert_allclose(a @ out, b, atol=1e-6 * (1 + np.abs(b).max()))


def test_solve3_singular() -> None:
    out = np.zeros(3)
    assert not _solve3(np.zeros((3, 3)), np.ones(3), out)
    assert twins.solve3(np.zeros((3, 3)), np.ones(3)) is None


@settings(max_examples=60, deadline=None)
@given(finite, finite, st.floats(-10, 10), st.lists(st.floats(0.1, 5), min_size=3, max_size=3))
def test_add_prior_matches_twin(x: float, y: float, th: float, diag: list[float]) -> None:
    mean = np.array([0.1, -0.2, 3.0])
    w = np.diag(diag) + 0.05
    hm, gv = np.zeros((3, 3)), np.zeros(3)
    cost = _add_prior(x, y, th, mean, w, hm, gv)
    c_t, h_t, g_t = twins.add_prior(x, y, th, mean, w)
    assert math.isclose(cost, c_t, rel_tol=1e-9, abs_tol=1e-12)
    np.testing.assert_allclose(hm, h_t, rtol=1e-12)
    np.testing.assert_allclose(gv, g_t, rtol=1e-9, atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 5), finite, finite, st.floats(-4, 4), points, st.floats(0.0, 0.3))
def test_inlier_count_matches_twin(
    seed: int, x: float, y: float, th: float, pts: np.ndarray, thr: float
) -> None:
    d = _dist(seed)
    got = _inlier_count(x, y, th, pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, thr)
    want = twins.inlier_count(x, y, th, pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, thr)
    # fastmath may move an endpoint that lies on a cell border into the neighbour cell: allow one per border
    # point.
    on_border = int(np.count_nonzero(np.isclose(np.mod(pts, RES), 0.0) | np.isclose(np.mod(pts, RES), RES)))
    assert abs(got - want) <= on_border


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 5), finite, finite, st.floats(-4, 4), points)
def test_normal_equations_match_twin(seed: int, x: float, y: float, th: float, pts: np.ndarray) -> None:
    d = _dist(seed)
    hm, gv = np.zeros((3, 3)), np.zeros(3)
    pts = np.ascontiguousarray(pts)
    cost, n, sq = _normal_equations(x, y, th, pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, 0.25, 0.05, hm, gv)
    c_t, n_t, sq_t, h_t, g_t = twins.normal_equations(
        x, y, th, pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, 0.25, 0.05
    )
    if n != n_t:  # an endpoint on the edge of the bilinear stencil, decided differently under fastmath
        return
    assert math.isclose(cost, c_t, rel_tol=1e-6, abs_tol=1e-9)
    assert math.isclose(sq, sq_t, rel_tol=1e-6, abs_tol=1e-9)
    np.testing.assert_allclose(hm, h_t, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(gv, g_t, rtol=1e-5, atol=1e-6)


def test_kernels_on_empty_scans() -> None:
    d = _dist(0)
    none = np.zeros((0, 2))
    assert _inlier_count(0.0, 0.0, 0.0, none, d, 0.0, 0.0, 20.0, 0.1) == twins.inlier_count(
        0.0, 0.0, 0.0, none, d, 0.0, 0.0, 20.0, 0.1) == 0
    hm, gv = np.zeros((3, 3)), np.zeros(3)
    assert _normal_equations(0.0, 0.0, 0.0, none, d, 0.0, 0.0, 20.0, 0.25, 0.05, hm, gv) == (0.0, 0, 0.0)
    out = np.zeros(2)
    _field_loglik(np.zeros((2, 3)), none, d, 0.0, 0.0, 20.0, -7.0, out)
    np.testing.assert_array_equal(out, twins.field_loglik(np.zeros((2, 3)), none, d, 0.0, 0.0, 20.0, -7.0))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 5), st.lists(st.tuples(finite, finite, st.floats(-4, 4)), min_size=1, max_size=5), points
)
def test_field_loglik_matches_twin(
    seed: int, parts: list[tuple[float, float, float]], pts: np.ndarray
) -> None:
    table = -_dist(seed)
    p = np.array(parts)
    out = np.zeros(len(p))
    _field_loglik(p, np.ascontiguousarray(pts), table, ORIGIN[0], ORIGIN[1], 1.0 / RES, -9.0, out)
    want = twins.field_loglik(p, pts, table.astype(np.float64), ORIGIN[0], ORIGIN[1], 1.0 / RES, -9.0)
    # fastmath: an endpoint on a cell border may be looked up in the neighbour cell (at most 9.0 apart).
    n_border = int(np.count_nonzero(np.isclose(np.mod(pts, RES), 0.0) | np.isclose(np.mod(pts, RES), RES)))
    assert np.all(np.abs(out - want) <= 1e-4 + 9.0 * n_border)


@given(st.integers(-50, 50), st.integers(-50, 50), st.integers(-50, 50), st.integers(-50, 50))
def test_octile_matches_twin(ix: int, iy: int, gx: int, gy: int) -> None:
    assert math.isclose(_octile(ix, iy, gx, gy), twins.octile(ix, iy, gx, gy), rel_tol=1e-12, abs_tol=1e-12)


# ----------------------------------------------------------------------------- refine: the solver and the
# judge


def _room(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 2 m x 1.5 m walled room with a random box in it at 0.05 m (origin ORIGIN): the truncated distance
    field (float32), the int8 cells (walls +, free -, a band of unknown 0 outside) and wall points (k, 2) in
    metres."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((30, 40), dtype=bool)
    occ[2, 2:38] = occ[27, 2:38] = occ[2:28, 2] = occ[2:28, 37] = True
    bx, by = rng.integers(8, 28), rng.integers(8, 20)
    occ[by:by + 4, bx:bx + 5] = True
    d = np.minimum(ndimage.distance_transform_edt(~occ) * RES, 0.25).astype(np.float32)
    cells = np.zeros(occ.shape, dtype=np.int8)
    cells[3:27, 3:37] = -50
    cells[occ] = 80
    iy, ix = np.nonzero(occ)
    walls = np.stack([ORIGIN[0] + (ix + 0.5) * RES, ORIGIN[1] + (iy + 0.5) * RES], axis=1)
    return d, cells, walls


def _scan_of(walls: np.ndarray, pose: np.ndarray, m: int, seed: int) -> np.ndarray:
    """``m`` wall points (robot frame at ``pose``), a little noise."""
    rng = np.random.default_rng(seed)
    w = walls[rng.choice(len(walls), size=min(m, len(walls)), replace=False)] + rng.normal(
        0, 0.005, (min(m, len(walls)), 2)
    )
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rel = w - pose[:2]
    return np.ascontiguousarray(
        np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
    )


lm_case = st.tuples(st.integers(0, 20), st.floats(-0.08, 0.08), st.floats(-0.08, 0.08), st.floats(-0.1, 0.1),
                    st.sampled_from([0, 3, 40, 120]), st.booleans())


@settings(max_examples=40, deadline=None)
@given(lm_case)
def test_levenberg_marquardt_matches_twin(case: tuple[int, float, float, float, int, bool]) -> None:
    seed, dx, dy, dth, m, prior = case
    d, _, walls = _room(seed)
    truth = np.array([0.0, 0.2, 0.3])
    pts = _scan_of(walls, truth, m, seed)
    start = truth + np.array([dx, dy, dth])
    w = np.diag([40.0, 40.0, 10.0]) * 0.05**2 if prior else np.zeros((3, 3))
    args = (pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, 0.25, 0.05)
    out = np.zeros(3)
    cost0, cost, n0, it = _levenberg_marquardt(*start, *args, 20, 10, start.copy(), w, out)
    pose_t, cost0_t, cost_t, n0_t, it_t, margin = twins.levenberg_marquardt(
        *start, *args, 20, 10, start.copy(), w
    )
    if n0 != n0_t:  # an endpoint on the edge of the bilinear stencil, decided differently under fastmath
        return
    assert math.isclose(cost0, cost0_t, rel_tol=1e-9, abs_tol=1e-12)
    if margin < 1e-7:  # a near-tie at a decision: the two runs may part there
        return
    assert it == it_t
    assert math.isclose(cost, cost_t, rel_tol=1e-6, abs_tol=1e-12)
    np.testing.assert_allclose(out, pose_t, atol=1e-6)
    # The system at the end, both ways (the prior's half: _system = _normal_equations + _add_prior).
    hm, gv = np.zeros((3, 3)), np.zeros(3)
    c_s, n_s = _system(*out, *args, start.copy(), w, hm, gv)
    c_t, n_t, h_t, g_t = twins.system(*out, *args, start.copy(), w)
    assert n_s == n_t and math.isclose(c_s, c_t, rel_tol=1e-9, abs_tol=1e-12)
    np.testing.assert_allclose(hm, h_t, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(gv, g_t, rtol=1e-6, atol=1e-6)


@settings(max_examples=15, deadline=None)
@given(
    st.integers(0, 20),
    st.lists(
        st.tuples(st.floats(-0.08, 0.08), st.floats(-0.08, 0.08), st.floats(-3.3, 3.3)),
        min_size=0,
        max_size=4,
    ),
)
def test_refine_many_matches_twin(seed: int, offsets: list[tuple[float, float, float]]) -> None:
    d, _, walls = _room(seed)
    truth = np.array([0.0, 0.2, 0.3])
    pts = _scan_of(walls, truth, 60, seed)
    parts = np.ascontiguousarray(truth + np.array(offsets).reshape(-1, 3))
    got = parts.copy()
    args = (pts, d, ORIGIN[0], ORIGIN[1], 1.0 / RES, 0.25, 0.05, 15, 10)
    _refine_many(got, *args)
    want, margins = twins.refine_many(parts, *args)
    sure = margins >= 1e-7
    np.testing.assert_allclose(got[sure], want[sure], atol=1e-6)
    assert np.all((got[:, 2] >= -math.pi) & (got[:, 2] <= math.pi))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 20), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi),
       st.sampled_from([0, 1, 30]), st.sampled_from([0.0, 0.15]))
def test_judge_endpoints_matches_twin(
    seed: int, x: float, y: float, th: float, m: int, margin: float
) -> None:
    """Wall points seen from one pose and judged at (x, y, th): inliers, free-space and through-the-wall
    outliers."""
    d, cells, walls = _room(seed)
    rng = np.random.default_rng(seed)
    pts = np.concatenate([_scan_of(walls, np.array([0.0, 0.2, 0.3]), m, seed), rng.uniform(-3, 3, (m, 2))])
    origins = np.ascontiguousarray(rng.normal(0, 0.02, pts.shape))
    out = np.zeros(2, dtype=np.int64)
    _judge_endpoints(x, y, th, origins, pts, d, cells, ORIGIN[0], ORIGIN[1], RES, 0.1, margin, out)
    assert tuple(out) == twins.judge_endpoints(
        x, y, th, origins, pts, d, cells, ORIGIN[0], ORIGIN[1], RES, 0.1, margin
    )


# ----------------------------------------------------------------------------- scan, sensor model, robot


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 60), st.floats(0.0, 0.5))
def test_surface_normals_match_twin(seed: int, n: int, holes: float) -> None:
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(-np.pi, np.pi, n))
    r = rng.choice([0.5, 1.0, 3.0], n) + rng.normal(0, 0.02, n)
    e = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    e[: n // 10] = 0.0  # zero-length rays (an endpoint on the sensor)
    o = np.zeros_like(e)
    o[n // 10 :] = rng.normal(0, 0.01, (n - n // 10, 2))
    hit = rng.uniform(size=n) >= holes
    out = np.empty_like(e)
    _surface_normals(o, e, hit, 0.1, 4.0, 0.1, out)
    np.testing.assert_allclose(out, twins.surface_normals(o, e, hit), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 1000), st.lists(st.tuples(st.integers(0, 39), st.integers(0, 29)), max_size=6),
       st.sampled_from([0, 1, 5]))
def test_stamp_obstacles_matches_twin(seed: int, new: list[tuple[int, int]], r: int) -> None:
    d0 = _dist(seed)
    t0 = np.log(np.exp(-0.5 * (d0.astype(np.float64) / 0.05) ** 2) + 0.01).astype(np.float32)
    cells = np.array(new, dtype=np.int64).reshape(-1, 2)
    d, t = d0.copy(), t0.copy()
    _stamp_obstacles(d, t, cells, r, RES, 0.25, 0.05, 0.01)
    d_t, t_t = twins.stamp_obstacles(d0, t0, cells, r, RES, 0.25, 0.05, 0.01)
    np.testing.assert_allclose(d, d_t, atol=1e-7)
    np.testing.assert_allclose(t, t_t, atol=1e-5)


@given(finite, finite, st.floats(-10, 10), st.floats(-1, 1),
       st.one_of(st.floats(-3, 3), st.sampled_from([0.0, 1e-12, -1e-10, 2e-9, math.pi, 2 * math.pi])))
def test_arc_matches_twin(x: float, y: float, th: float, ds: float, dth: float) -> None:
    got = _arc(x, y, th, ds, dth)
    # Near dth = 0 the kernel's ds/dth (sin(th + dth) - sin(th)) cancels: ~1e-16 |ds| / |dth|.
    tol = 1e-12 + 1e-15 * abs(ds) / max(abs(dth), 1e-9)
    np.testing.assert_allclose(
        got, twins.arc(x, y, th, ds, dth), rtol=0, atol=tol + 1e-12 * (abs(x) + abs(y))
    )


# ----------------------------------------------------------------------------- planning


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.tuples(st.just(0), st.integers(0, 30), st.sampled_from([0.0, 1.0, 2.5]) | finite),
            st.tuples(st.just(1), st.just(0), st.just(0.0)),
        ),
        max_size=80,
    )
)
def test_heap_matches_twin(ops: list[tuple[int, int, float]]) -> None:
    """Pushes, key decreases and pops on the 4-ary heap give the keys a plain dict's minimum gives."""
    n = 31
    hk, hn = np.zeros(n), np.zeros(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    keys: dict[int, float] = {}
    size = 0
    for op, node, key in ops:
        if op == 0:
            if node in keys and key >= keys[node]:
                continue  # the callers only ever lower a key
            slot = int(pos[node]) if node in keys else size
            size += node not in keys
            _sift_up(hk, hn, pos, slot, key, node)
            twins.heap_push(keys, node, key)
        elif size:
            top = int(_pop(hk, hn, pos, size))
            size -= 1
            want_node, want_key = twins.heap_pop(keys)
            assert (
                hk[0] == want_key
                or size == 0
                or top == want_node
                or math.isclose(keys.get(top, want_key), want_key)
            )
            if top != want_node:  # a tie: the twin gives back its node and removes the kernel's
                assert keys.pop(top) == want_key
                keys[want_node] = want_key
        assert sorted(hn[:size]) == sorted(keys)
        assert all(hk[pos[k]] == v for k, v in keys.items())
        assert all(hk[(i - 1) >> 2] <= hk[i] for i in range(1, size))


def _padded(a: np.ndarray, fill: float) -> np.ndarray:
    out = np.full((a.shape[0] + 2, a.shape[1] + 2), fill, dtype=a.dtype)
    out[1:-1, 1:-1] = a
    return out.ravel()


@st.composite
def plans(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, tuple[int, int], tuple[int, int]]:
    """A small grid (some walls, a penalty near them or none), a safe start and goal (sometimes the same
    cell)."""
    w, h = draw(st.integers(1, 14)), draw(st.integers(1, 14))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    safe = rng.random((h, w)) >= draw(st.sampled_from([0.0, 0.15, 0.35]))
    penalty = np.where(safe, rng.random((h, w)) * draw(st.sampled_from([0.0, 1.0])), 0.0)
    free = np.argwhere(safe)
    assume(len(free) > 0)
    s = free[draw(st.integers(0, len(free) - 1))]
    g = s if draw(st.integers(0, 5)) == 0 else free[draw(st.integers(0, len(free) - 1))]
    return safe, penalty, (int(s[1]), int(s[0])), (int(g[1]), int(g[0]))


def _run_astar(
    safe: np.ndarray,
    penalty: np.ndarray,
    s: tuple[int, int],
    g: tuple[int, int],
    gen: int,
    bufs: tuple[np.ndarray, ...] | None = None,
) -> tuple[bool, float, np.ndarray, tuple[np.ndarray, ...]]:
    h, w = safe.shape
    pw = w + 2
    n = (h + 2) * pw
    if bufs is None:
        bufs = (np.zeros(n), np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n),
                np.zeros(n, np.int32))
    found, cost, _ = astar(
        _padded(safe.astype(np.uint8), 0),
        _padded(penalty, 0.0),
        pw,
        (s[1] + 1) * pw + s[0] + 1,
        (g[1] + 1) * pw + g[0] + 1,
        *bufs,
        gen,
    )
    return found, cost, bufs[2], bufs


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much]
)
@given(plans(), st.booleans(), st.booleans())
def test_astar_and_build_path_match_twins(
    case: tuple[np.ndarray, np.ndarray, tuple[int, int], tuple[int, int]], prune: bool, smooth: bool
) -> None:
    safe, penalty, s, g = case
    h, w = safe.shape
    # A first search in the same buffers: the generation counter must hide its marks from the second.
    _, _, _, bufs = _run_astar(safe, penalty, g, s, 1)
    found, cost, parent, _ = _run_astar(safe, penalty, s, g, 2, bufs)
    ok_t, cost_t = twins.astar(safe, penalty, s, g)
    assert found is ok_t
    if not found:
        assert cost == math.inf
        return
    assert math.isclose(cost, cost_t, rel_tol=1e-8, abs_tol=1e-12)
    pw = w + 2
    passable = np.ascontiguousarray(safe, dtype=np.uint8).ravel()
    # Quarter-metre cells: world <-> cell coordinates are exact, so a segment through a corner meets it
    # exactly
    # (the kernel's 1e-9 corner tolerance and the twin's exact corners then agree).
    mpc = 0.25
    # off centre; y on the centre line
    sx, sy = ORIGIN[0] + (s[0] + 0.375) * mpc, ORIGIN[1] + (s[1] + 0.5) * mpc
    gx, gy = ORIGIN[0] + g[0] * mpc, ORIGIN[1] + (g[1] + 0.75) * mpc  # x on the cell's border
    args = (parent, (g[1] + 1) * pw + g[0] + 1, pw, sx, sy, gx, gy, passable, w, h, ORIGIN[0], ORIGIN[1], mpc,
            prune, smooth, 0.4, smooth)
    cells, wp, length = build_path(*args, np.zeros((h + 2) * pw + 2, dtype=np.int64))
    cells_t, wp_t, length_t = twins.build_path(*args)
    np.testing.assert_array_equal(cells, cells_t)
    assert tuple(cells[0]) == s and tuple(cells[-1]) == g
    # The chain's cost under the move rules is the cost A* reported.
    steps = np.abs(np.diff(cells, axis=0))
    assert np.all(steps.max(axis=1) == 1) and np.all(safe[cells[:, 1], cells[:, 0]])
    chain = float(
        np.sum(np.where(steps.sum(axis=1) == 2, math.sqrt(2.0), 1.0))
        + penalty[cells[1:, 1], cells[1:, 0]].sum()
    )
    assert math.isclose(chain, cost, rel_tol=1e-9, abs_tol=1e-12)
    np.testing.assert_allclose(wp, wp_t, rtol=0, atol=1e-12)
    assert math.isclose(length, length_t, rel_tol=1e-12, abs_tol=1e-12)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much]
)
@given(plans(), st.sampled_from([0.05, 1.0]), st.sampled_from([2, 8, 0]))
def test_dijkstra_lengths_match_twin(case: tuple[np.ndarray, np.ndarray, tuple[int, int], tuple[int, int]],
                                     step: float, cap: int) -> None:
    safe, _, s, _ = case
    h, w = safe.shape
    pw = w + 2
    dist = np.full((h + 2) * pw, np.inf)
    big = 1 << (4 * dist.size).bit_length()  # > 4n: a cell enters each ring at most 4 times
    ok = dijkstra_lengths(_padded(safe.astype(np.uint8), 0), pw, (s[1] + 1) * pw + s[0] + 1, step, dist,
                          np.zeros(0, dtype=np.uint8), 0, math.inf, cap or big)
    if not ok:  # a ring filled: only ever with a ring smaller than 4n, and it says so
        assert cap and cap <= 4 * dist.size
        return
    got = dist.reshape(h + 2, pw)[1:-1, 1:-1]
    want = twins.dijkstra_lengths(safe, s, step)
    assert np.array_equal(np.isinf(got), np.isinf(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-12, atol=1e-15)


def test_dijkstra_lengths_says_when_its_rings_fill() -> None:
    safe = np.ones((5, 5), dtype=np.uint8)  # open ground: the wavefront holds more than 2 cells
    pw = 7
    dist = np.full(7 * 7, np.inf)
    args = (_padded(safe, 0), pw, 3 * pw + 3, 1.0, dist, np.zeros(0, dtype=np.uint8), 0, math.inf)
    assert not dijkstra_lengths(*args, 2)
    dist.fill(np.inf)
    assert dijkstra_lengths(*args, 256)
    assert dist.reshape(7, 7)[1, 1] == 2 * math.sqrt(2.0)  # the corner, two diagonals from the centre


def test_astar_without_a_path() -> None:
    safe = np.ones((3, 5), dtype=bool)
    safe[:, 2] = False  # a full wall between the two halves
    found, cost, _, _ = _run_astar(safe, np.zeros(safe.shape), (0, 1), (4, 1), 1)
    assert twins.astar(safe, np.zeros(safe.shape), (0, 1), (4, 1)) == (False, math.inf)
    assert not found and cost == math.inf


# Segment ends: anywhere, on cell borders and corners (whole and half cells), and a little off the grid.
seg_coord = st.one_of(st.floats(-0.5, 8.5), st.integers(-1, 17).map(lambda k: k / 2))


@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.1, 0.3]), seg_coord, seg_coord, seg_coord, seg_coord
)
def test_segment_clear_matches_the_exact_supercover(
    seed: int, density: float, x0: float, y0: float, x1: float, y1: float
) -> None:
    w, h = 8, 8
    passable = (np.random.default_rng(seed).random((h, w)) >= density).astype(np.uint8).ravel()
    got = segment_clear(x0, y0, x1, y1, passable, w, h)
    if got != twins.segment_clear(x0, y0, x1, y1, passable, w, h):
        # The kernel treats a corner passed within 1e-9 (segment time) as passed through: only ever stricter.
        assert not got and _near_corner(x0, y0, x1, y1)


def _near_corner(x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether the segment passes within 1e-6 cells of a lattice point without meeting it exactly."""
    if x0 == x1 or y0 == y1:
        return False
    fx0, fy0, fx1, fy1 = (Fraction(v) for v in (x0, y0, x1, y1))  # exact: a 1e-100 miss is still a miss
    for cx in range(math.floor(min(x0, x1)) - 1, math.ceil(max(x0, x1)) + 2):
        t = (cx - fx0) / (fx1 - fx0)
        y = fy0 + t * (fy1 - fy0)
        if -1e-6 <= t <= 1 + 1e-6 and 0 < abs(y - round(y)) < 1e-6:
            return True
    return False


@given(st.integers(-3, 10), st.integers(-3, 10), st.integers(0, 2**32 - 1))
def test_cell_ok_matches_twin(ix: int, iy: int, seed: int) -> None:
    passable = (np.random.default_rng(seed).random(6 * 7) < 0.5).astype(np.uint8)
    assert _cell_ok(ix, iy, passable, 6, 7) == twins.cell_ok(ix, iy, passable, 6, 7)


@given(st.integers(-5, 5), st.floats(0, 1, exclude_max=True), st.one_of(st.floats(-20, 20), st.just(0.0)))
def test_dda_axis_matches_twin(i: int, frac: float, d: float) -> None:
    got = _dda_axis(i, i + frac, d)
    want = twins.dda_axis(i, i + frac, d)
    assert got[0] == want[0]
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12))
def test_pruning_and_shortcutting_match_twins(seed: int, m: int) -> None:
    """A random chain of points in a 10 x 10 grid (consecutive points need not see each other here)."""
    rng = np.random.default_rng(seed)
    w = h = 10
    passable = (rng.random((h, w)) >= 0.15).astype(np.uint8).ravel()
    px = np.round(rng.uniform(0, 10, m) * 2) / 2 if seed % 2 else rng.uniform(0, 10, m)
    py = np.round(rng.uniform(0, 10, m) * 2) / 2 if seed % 2 else rng.uniform(0, 10, m)
    keep = np.zeros(m, dtype=np.int64)
    k = prune_line_of_sight(px, py, passable, w, h, keep)
    assert keep[:k].tolist() == twins.prune_line_of_sight(px, py, passable, w, h)
    k = shortcut_waypoints(px, py, passable, w, h, keep)
    assert keep[:k].tolist() == twins.shortcut_waypoints(px, py, passable, w, h)
