"""Plain-numpy twins of the package's numba kernels, in one place (stumpy's ``tests/naive.py`` pattern).

:data:`TWINS` maps each kernel (``module.name``, as :data:`mazebot.jit.KERNELS` records it) to its twin
here; :data:`ELSEWHERE` names kernels whose twin still lives in another test module (to move here);
:data:`UNTWINNED` lists the kernels without a twin yet. ``test_twins.py`` fails on a kernel in none of them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from mazebot.grid import LOG_ODDS_MAX, LOG_ODDS_MIN, GridSpec
from mazebot.sim import robot as rb
from mazebot.sim.collision import _nearest_wall_point


def solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Twin of refine._solve3: the solution of ``a x = b``, None when (nearly) singular."""
    if not abs(np.linalg.det(a)) > 1e-18:
        return None
    return np.linalg.solve(a, b)


def add_prior(
    x: float, y: float, th: float, mean: np.ndarray, w: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Twin of refine._add_prior: (cost 0.5 dᵀWd, the H term W, the g term W d), theta wrapped."""
    d = np.array([x - mean[0], y - mean[1], (th - mean[2] + math.pi) % (2 * math.pi) - math.pi])
    return 0.5 * float(d @ w @ d), w.copy(), w @ d


def inlier_count(
    x: float,
    y: float,
    th: float,
    pts: np.ndarray,
    dist: np.ndarray,
    origin_x: float,
    origin_y: float,
    inv_res: float,
    thr: float,
) -> int:
    """Twin of refine._inlier_count: endpoints in cells closer than ``thr`` to an obstacle."""
    if pts.shape[0] == 0:
        return 0
    c, s = math.cos(th), math.sin(th)
    fx = (x + c * pts[:, 0] - s * pts[:, 1] - origin_x) * inv_res
    fy = (y + s * pts[:, 0] + c * pts[:, 1] - origin_y) * inv_res
    h, w = dist.shape
    inside = (fx >= 0) & (fy >= 0) & (fx < w) & (fy < h)
    d = dist[fy[inside].astype(int), fx[inside].astype(int)]
    return int(np.count_nonzero(d < thr))


def normal_equations(x: float, y: float, th: float, pts: np.ndarray, dist: np.ndarray, origin_x: float,
                     origin_y: float, inv_res: float, dmax: float, sigma: float
                     ) -> tuple[float, int, float, np.ndarray, np.ndarray]:
    """Twin of refine._normal_equations, vectorised: (cost, inliers, Σd², H (3, 3), g (3,))."""
    s2 = sigma * sigma
    far = 0.5 * s2 * math.log(1.0 + dmax * dmax / s2)
    h, w = dist.shape
    c, s = math.cos(th), math.sin(th)
    px, py = pts[:, 0], pts[:, 1]
    u = (x + c * px - s * py - origin_x) * inv_res - 0.5
    v = (y + s * px + c * py - origin_y) * inv_res - 0.5
    i0 = np.floor(u).astype(np.int64)
    j0 = np.floor(v).astype(np.int64)
    ok = (i0 >= 0) & (j0 >= 0) & (i0 + 1 < w) & (j0 + 1 < h)
    d00 = np.full(len(pts), np.inf)
    d10, d01, d11 = d00.copy(), d00.copy(), d00.copy()
    d00[ok], d10[ok] = dist[j0[ok], i0[ok]], dist[j0[ok], i0[ok] + 1]
    d01[ok], d11[ok] = dist[j0[ok] + 1, i0[ok]], dist[j0[ok] + 1, i0[ok] + 1]
    ok &= (d00 < dmax) & (d10 < dmax) & (d01 < dmax) & (d11 < dmax)
    fa, fb = (u - i0)[ok], (v - j0)[ok]
    d00, d10, d01, d11 = d00[ok], d10[ok], d01[ok], d11[ok]
    d = (1 - fa) * (1 - fb) * d00 + fa * (1 - fb) * d10 + (1 - fa) * fb * d01 + fa * fb * d11
    gu = ((1 - fb) * (d10 - d00) + fb * (d11 - d01)) * inv_res
    gv = ((1 - fa) * (d01 - d00) + fa * (d11 - d10)) * inv_res
    jac = np.stack([gu, gv, gu * (-s * px[ok] - c * py[ok]) + gv * (c * px[ok] - s * py[ok])], axis=1)
    wt = 1.0 / (1.0 + d * d / s2)
    cost = float(np.sum(0.5 * s2 * np.log1p(d * d / s2))) + far * int(np.count_nonzero(~ok))
    return cost, int(ok.sum()), float(np.sum(d * d)), (jac * wt[:, None]).T @ jac, jac.T @ (wt * d)


def field_loglik(particles: np.ndarray, pts: np.ndarray, table: np.ndarray, origin_x: float, origin_y: float,
                 inv_res: float, far: float) -> np.ndarray:
    """Twin of sensor_model._field_loglik: transform, floor to a cell, look up; off-grid endpoints score
    ``far``."""
    out = np.zeros(len(particles))
    h, w = table.shape
    for i, (x, y, th) in enumerate(particles):
        c, s = math.cos(th), math.sin(th)
        fx = (x + c * pts[:, 0] - s * pts[:, 1] - origin_x) * inv_res
        fy = (y + s * pts[:, 0] + c * pts[:, 1] - origin_y) * inv_res
        inside = (fx >= 0) & (fy >= 0) & (fx < w) & (fy < h)
        v = np.full(len(pts), far)
        v[inside] = table[fy[inside].astype(int), fx[inside].astype(int)]
        out[i] = v.sum()
    return out


def octile(ix: int, iy: int, gx: int, gy: int) -> float:
    """Twin of planning._kernels._octile: straight steps plus sqrt(2) per diagonal step."""
    dx, dy = abs(ix - gx), abs(iy - gy)
    return max(dx, dy) - min(dx, dy) + math.sqrt(2.0) * min(dx, dy)


def tail(a: float, lip: float, k: int) -> float:
    """Twin of planning._kernels._tail: the sum of max(0, a - j lip) over j = 1..k."""
    return sum(max(0.0, a - j * lip) for j in range(1, k + 1))


def tail_terms(a: float, lip: float) -> int:
    """Twin of planning._kernels._tail_terms: how many j >= 1 have a - j lip > 0."""
    j = 0
    while a - (j + 1) * lip > 0:
        j += 1
    return j


def system(x: float, y: float, th: float, pts: np.ndarray, dist: np.ndarray, origin_x: float, origin_y: float,
           inv_res: float, dmax: float, sigma: float, prior_mean: np.ndarray, prior_w: np.ndarray
           ) -> tuple[float, int, np.ndarray, np.ndarray]:
    """Twin of refine._system: the scan's IRLS system plus the Gaussian prior's: (cost, inliers, H, g)."""
    cost, n, _, hm, gv = normal_equations(x, y, th, pts, dist, origin_x, origin_y, inv_res, dmax, sigma)
    c_p, h_p, g_p = add_prior(x, y, th, prior_mean, prior_w)
    return cost + c_p, n, hm + h_p, gv + g_p


def levenberg_marquardt(x: float, y: float, th: float, pts: np.ndarray, dist: np.ndarray, origin_x: float,
                        origin_y: float, inv_res: float, dmax: float, sigma: float, iterations: int,
                        min_inliers: int, prior_mean: np.ndarray, prior_w: np.ndarray
                        ) -> tuple[np.ndarray, float, float, int, int, float]:
    """Twin of refine._levenberg_marquardt: (pose, cost at the start, at the end, inliers at the start,
    iterations, margin).

    Each step solves ``(H + λ (diag H + 1e-9)) δ = -g`` with numpy.linalg.solve; a step is taken when it
    lowers the cost and keeps ``min_inliers``, then λ shrinks ×0.3 (floor 1e-7), else λ grows ×10 (stop above
    1e4). ``margin`` is the smallest relative gap seen at a decision (cost comparison, the 1e-5 convergence
    test): below ~1e-9 a kernel compiled with fastmath may decide the other way, and the two runs part.
    """
    pose = np.array([x, y, th], dtype=np.float64)
    args = (pts, dist, origin_x, origin_y, inv_res, dmax, sigma, prior_mean, prior_w)
    cost0, n0, hm, gv = system(*pose, *args)
    cost, lam, it, margin = cost0, 1e-3, 0, math.inf
    if n0 < min_inliers:
        return pose, cost0, cost0, n0, 0, margin
    while it < iterations:
        it += 1
        delta = solve3(hm + lam * np.diag(np.diag(hm) + 1e-9), -gv)
        if delta is None:
            break
        c_new, n_new, h_new, g_new = system(*(pose + delta), *args)
        margin = min(margin, abs(c_new - cost) / (1.0 + abs(cost)))
        if c_new < cost and n_new >= min_inliers:
            pose, cost, hm, gv = pose + delta, c_new, h_new, g_new
            lam = max(lam * 0.3, 1e-7)
            big = float(np.max(np.abs(delta)))
            margin = min(margin, abs(big - 1e-5) / 1e-5)
            if big < 1e-5:
                break
        else:
            lam *= 10.0
            if lam > 1e4:
                break
    return pose, cost0, cost, n0, it, margin


def refine_many(particles: np.ndarray, pts: np.ndarray, dist: np.ndarray, origin_x: float, origin_y: float,
                inv_res: float, dmax: float, sigma: float, iterations: int, min_inliers: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Twin of refine._refine_many: each particle through :func:`levenberg_marquardt` without a prior, theta
    wrapped to [-π, π); returns (new particles (N, 3), each run's decision margin (N,))."""
    out = np.array(particles, dtype=np.float64, copy=True).reshape(-1, 3)
    margins = np.full(len(out), math.inf)
    for i, (x, y, th) in enumerate(out.copy()):
        pose, *_, margins[i] = levenberg_marquardt(
            x,
            y,
            th,
            pts,
            dist,
            origin_x,
            origin_y,
            inv_res,
            dmax,
            sigma,
            iterations,
            min_inliers,
            np.zeros(3),
            np.zeros((3, 3)),
        )
        out[i] = pose[0], pose[1], (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return out, margins


def judge_endpoints(x: float, y: float, th: float, origins: np.ndarray, pts: np.ndarray, dist: np.ndarray,
                    cells: np.ndarray, origin_x: float, origin_y: float, res: float, thr: float, margin: float
                    ) -> tuple[int, int]:
    """Twin of refine._judge_endpoints: (inliers, outliers), see refine.known_inlier_fraction.

    Inlier: the endpoint's cell is within ``thr`` of an obstacle. Outlier: its cell is known free, or the ray
    (sampled every half cell up to ``margin`` before its end) meets an occupied cell.
    """
    h, w = dist.shape
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])

    def cell(p: np.ndarray) -> tuple[int, int] | None:
        fx, fy = (p[0] - origin_x) / res, (p[1] - origin_y) / res
        return (int(fy), int(fx)) if 0 <= fx < w and 0 <= fy < h else None

    n_in = n_out = 0
    for o_r, e_r in zip(origins, pts, strict=True):
        o, e = np.array([x, y]) + rot @ o_r, np.array([x, y]) + rot @ e_r
        k = cell(e)
        if k is not None and dist[k] < thr:
            n_in += 1
        elif k is not None and cells[k] < 0:
            n_out += 1
        else:
            length = float(np.hypot(*(e - o)))
            if length > margin:
                u = (e - o) / length
                hits = [cell(o + u * t) for t in np.arange(0.0, length - margin, 0.5 * res)]
                n_out += any(c is not None and cells[c] > 0 for c in hits)
    return n_in, n_out


def surface_normals(origins: np.ndarray, ends: np.ndarray, hit: np.ndarray, min_gap_m: float = 0.1,
                    spacing_factor: float = 4.0, max_dphi_rad: float = 0.1) -> np.ndarray:
    """Plain-numpy twin of scan._surface_normals (through ``surface_normals``; vectorised over the rays)."""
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

    def usable(j: np.ndarray) -> np.ndarray:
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


def stamp_obstacles(
    dist: np.ndarray,
    table: np.ndarray,
    cells_xy: np.ndarray,
    r: int,
    res: float,
    max_dist: float,
    sigma: float,
    p_floor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Twin of sensor_model._stamp_obstacles, returning new (dist, table): every cell within ``r`` cells
    (Chebyshev) of a new obstacle takes the distance to its centre (capped at ``max_dist``) if nearer, and
    the field's log-likelihood of it, ``log(exp(-d²/2σ²) + p_floor) - log(1 + p_floor)``."""
    d_out, t_out = dist.copy(), table.copy()
    if len(cells_xy) == 0:
        return d_out, t_out
    yy, xx = np.mgrid[0 : dist.shape[0], 0 : dist.shape[1]]
    dx = xx[..., None] - cells_xy[:, 0]
    dy = yy[..., None] - cells_xy[:, 1]
    d = np.where((np.abs(dx) <= r) & (np.abs(dy) <= r), np.minimum(res * np.hypot(dx, dy), max_dist), np.inf)
    d = d.min(axis=-1).astype(np.float32)
    lower = d < dist
    d_out[lower] = d[lower]
    q = d[lower].astype(np.float64) / sigma
    t_out[lower] = (np.log(np.exp(-0.5 * q * q) + p_floor) - math.log1p(p_floor)).astype(np.float32)
    return d_out, t_out


def arc(x: float, y: float, th: float, ds: float, dth: float) -> tuple[float, float]:
    """Twin of sim.robot._arc: the end of an arc of length ``ds`` turning by ``dth``, as its chord.

    The chord has length ``ds · sin(dth/2) / (dth/2)`` (np.sinc, no branch for a straight line) and points
    along the mean heading ``th + dth/2``.
    """
    chord = ds * float(np.sinc(dth / (2 * math.pi)))
    return x + chord * math.cos(th + 0.5 * dth), y + chord * math.sin(th + 0.5 * dth)


def heap_push(keys: dict[int, float], node: int, key: float) -> None:
    """Twin of planning._sift_up as the heap's callers use it: insert ``node``, or lower its key."""
    keys[node] = key


def heap_pop(keys: dict[int, float]) -> tuple[int, float]:
    """Twin of planning._pop: remove and return a node with the smallest key (and the key)."""
    node = min(keys, key=keys.__getitem__)
    return node, keys.pop(node)


def _moves(safe: np.ndarray) -> list[tuple[int, int, int, int, float]]:
    """Every legal move (x, y) -> (x', y') with its length in cells: 8 neighbours, both cells beside a
    diagonal passable (no corner cutting)."""
    h, w = safe.shape
    out = []
    for y, x in zip(*np.nonzero(safe), strict=True):
        for dx, dy in itertools.product((-1, 0, 1), repeat=2):
            nx, ny = x + dx, y + dy
            if (dx, dy) == (0, 0) or not (0 <= nx < w and 0 <= ny < h) or not safe[ny, nx]:
                continue
            if dx and dy and not (safe[y, nx] and safe[ny, x]):
                continue
            out.append((int(x), int(y), int(nx), int(ny), math.sqrt(2.0) if dx and dy else 1.0))
    return out


def _shortest(safe: np.ndarray, penalty: np.ndarray, step: float, start: tuple[int, int]) -> np.ndarray:
    """scipy's Dijkstra from ``start`` over the move graph; entering cell c costs ``step · length +
    penalty[c]``."""
    h, w = safe.shape
    m = _moves(safe)
    rows = [y * w + x for x, y, *_ in m]
    cols = [ny * w + nx for _, _, nx, ny, _ in m]
    wts = [step * ln + penalty[ny, nx] for _, _, nx, ny, ln in m]
    graph = csr_matrix((wts, (rows, cols)), shape=(h * w, h * w))
    if not safe[start[1], start[0]]:
        return np.full((h, w), np.inf)
    return dijkstra(graph, directed=True, indices=start[1] * w + start[0]).reshape(h, w)


def astar(
    safe: np.ndarray, penalty: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> tuple[bool, float]:
    """Twin of planning._kernels.astar on the unpadded grid: (found, cost), the cost by scipy's Dijkstra
    (steps of 1 or sqrt(2) plus the entered cell's penalty)."""
    cost = float(_shortest(safe, penalty, 1.0, start)[goal[1], goal[0]])
    return math.isfinite(cost), cost


def dijkstra_lengths(safe: np.ndarray, start: tuple[int, int], step_m: float) -> np.ndarray:
    """Twin of planning._kernels.dijkstra_lengths (full search) on the unpadded grid: lengths (h, w) in
    metres, inf unreached; stopped: :func:`lengths_until`."""
    return _shortest(safe, np.zeros(safe.shape), step_m, start)


def lengths_until(safe: np.ndarray, start: tuple[int, int], step_m: float, wanted: np.ndarray,
                  at_least_m: float) -> tuple[np.ndarray, float]:
    """Twin of planning._kernels.dijkstra_lengths stopped (``wanted``, ``at_least_m``): (lengths, R), scipy's
    full lengths where they are at most the stopping length R (the farthest wanted reachable cell, or else the
    nearest length of at least ``at_least_m``; inf when there is none), inf elsewhere."""
    full = dijkstra_lengths(safe, start, step_m)
    reach = wanted & np.isfinite(full)
    r = float(full[reach].max()) if reach.any() else -math.inf
    if r < at_least_m:
        beyond = full[np.isfinite(full) & (full >= at_least_m)]
        r = float(beyond.min()) if beyond.size else math.inf
    return np.where(full <= r, full, np.inf), r


def cell_ok(ix: int, iy: int, passable: np.ndarray, width: int, height: int) -> bool:
    """Twin of planning._cell_ok: inside the grid and passable (flat row-major mask)."""
    return bool(ix in range(width) and iy in range(height) and passable.reshape(height, width)[iy, ix])


def dda_axis(i: int, x0: float, d: float) -> tuple[int, float, float]:
    """Twin of planning._dda_axis: (sign of d, segment time per cell, time to the first border ahead)."""
    if d == 0:
        return 0, math.inf, math.inf
    border = i + 1 if d > 0 else i
    return (1 if d > 0 else -1), 1.0 / abs(d), abs(border - x0) / abs(d)


def segment_cells(x0: float, y0: float, x1: float, y1: float) -> set[tuple[int, int]]:
    """The cells the segment touches, in exact rational arithmetic: every half-open cell [i, i+1) x [j, j+1)
    holding one of its points, and the four cells around every lattice point where it crosses a vertical and a
    horizontal cell border at once (the safe side at a corner). Brute force over the bounding box."""
    fx0, fy0, fx1, fy1 = (Fraction(v) for v in (x0, y0, x1, y1))
    dx, dy = fx1 - fx0, fy1 - fy0

    def slab(o: Fraction, d: Fraction, i: int) -> tuple[Fraction, bool, Fraction, bool] | None:
        """Times t with o + t d in [i, i + 1): (lo, lo closed, hi, hi closed), None if never."""
        if d == 0:
            return (Fraction(-10), True, Fraction(10), True) if i <= o < i + 1 else None
        a, b = (i - o) / d, (i + 1 - o) / d
        return (a, True, b, False) if d > 0 else (b, False, a, True)

    out = set()
    for ix in range(math.floor(min(fx0, fx1)), math.floor(max(fx0, fx1)) + 1):
        for iy in range(math.floor(min(fy0, fy1)), math.floor(max(fy0, fy1)) + 1):
            sx, sy = slab(fx0, dx, ix), slab(fy0, dy, iy)
            if sx is None or sy is None:
                continue
            lo = max((sx[0], sx[1]), (sy[0], sy[1]), (Fraction(0), True), key=lambda p: (p[0], not p[1]))
            hi = min((sx[2], sx[3]), (sy[2], sy[3]), (Fraction(1), True), key=lambda p: (p[0], p[1]))
            if lo[0] < hi[0] or (lo[0] == hi[0] and lo[1] and hi[1]):
                out.add((ix, iy))
    if dx != 0 and dy != 0:
        for cx in range(math.ceil(min(fx0, fx1)), math.floor(max(fx0, fx1)) + 1):
            t = (cx - fx0) / dx
            cy = fy0 + t * dy
            # A corner inside the segment always; at the start when it leaves the start's cell there (moving
            # down both axes), at the end when it enters the end's cell there (moving up one axis at least).
            cross = 0 < t < 1 or (t == 0 and dx < 0 and dy < 0) or (t == 1 and (dx > 0 or dy > 0))
            if 0 <= t <= 1 and cy.denominator == 1 and cross:
                out |= {(cx - 1, int(cy) - 1), (cx, int(cy) - 1), (cx - 1, int(cy)), (cx, int(cy))}
    return out


def segment_clear(
    x0: float, y0: float, x1: float, y1: float, passable: np.ndarray, width: int, height: int
) -> bool:
    """Twin of planning.segment_clear: every cell of :func:`segment_cells` is inside the grid and passable."""
    return all(cell_ok(ix, iy, passable, width, height) for ix, iy in segment_cells(x0, y0, x1, y1))


def prune_line_of_sight(
    px: np.ndarray, py: np.ndarray, passable: np.ndarray, width: int, height: int
) -> list[int]:
    """Twin of planning.prune_line_of_sight: the kept indices. From each kept point a, try a + 2, a + 4, a +
    8, ... (capped at the last point) while :func:`segment_clear` holds; then bisect between the last clear
    and the first blocked index."""
    m = len(px)

    def sees(a: int, j: int) -> bool:
        return segment_clear(px[a], py[a], px[j], py[j], passable, width, height)

    keep, a = [0], 0
    while a < m - 1:
        good, bad, step = a + 1, m, 2
        while (j := min(a + step, m - 1)) > good:
            if not sees(a, j):
                bad = j
                break
            good, step = j, 2 * step
        while bad - good > 1:
            mid = (good + bad) // 2
            good, bad = (mid, bad) if sees(a, mid) else (good, mid)
        keep.append(good)
        a = good
    return keep


def shortcut_waypoints(
    px: np.ndarray, py: np.ndarray, passable: np.ndarray, width: int, height: int
) -> list[int]:
    """Twin of planning.shortcut_waypoints: the kept indices, each the farthest later point its predecessor
    sees (the next point if it sees none farther)."""
    keep, m = [0], len(px)
    while keep[-1] < m - 1:
        a = keep[-1]
        seen = [
            j for j in range(a + 2, m) if segment_clear(px[a], py[a], px[j], py[j], passable, width, height)
        ]
        keep.append(max(seen, default=a + 1))
    return keep


def build_path(
    parent: np.ndarray,
    goal: int,
    pw: int,
    start_x: float,
    start_y: float,
    goal_x: float,
    goal_y: float,
    passable: np.ndarray,
    width: int,
    height: int,
    origin_x: float,
    origin_y: float,
    mpc: float,
    prune: bool,
    smooth: bool,
    goal_theta: float,
    use_goal_theta: bool,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Twin of planning.build_path: (cells (M, 2), waypoints (K, 3), length in metres).

    The chain of parents from ``goal`` back to the root (-1), unpadded; its points are the exact start, the
    inner cell centres and the exact goal (in cells); pruned and smoothed by the twins above; headings are
    those of the segments (the first faces the first non-empty segment, a zero-length segment keeps the
    previous heading), the last ``goal_theta`` if asked.
    """
    chain = [goal]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    cells = np.array([(c % pw - 1, c // pw - 1) for c in reversed(chain)], dtype=np.int64)
    pts = [((cx + 0.5), (cy + 0.5)) for cx, cy in cells]
    pts = [((start_x - origin_x) / mpc, (start_y - origin_y) / mpc), *pts[1:-1],
           ((goal_x - origin_x) / mpc, (goal_y - origin_y) / mpc)]
    px, py = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    if prune and len(px) > 2:
        k = prune_line_of_sight(px, py, passable, width, height)
        px, py = px[k], py[k]
        if smooth and len(px) > 2:
            k = shortcut_waypoints(px, py, passable, width, height)
            px, py = px[k], py[k]
    xy = np.stack([origin_x + px * mpc, origin_y + py * mpc], axis=1)
    xy[0], xy[-1] = (start_x, start_y), (goal_x, goal_y)
    seg = np.diff(xy, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    angles = [math.atan2(dy, dx) for (dx, dy), ln in zip(seg, lengths, strict=True) if ln > 0]
    theta, heading = [angles[0] if angles else 0.0], 0.0
    for (dx, dy), ln in zip(seg, lengths, strict=True):
        heading = math.atan2(dy, dx) if ln > 0 else heading
        theta.append(heading)
    if use_goal_theta:
        theta[-1] = goal_theta
    return cells, np.column_stack([xy, theta]), float(lengths.sum())


def trace_rays(
    cells: np.ndarray,
    spec: GridSpec,
    pose: Any,
    origins: np.ndarray,
    ends: np.ndarray,
    hit: np.ndarray,
    hit_odds: int,
    miss_odds: int,
    max_range: float,
) -> tuple[np.ndarray, list[Any], list[Any]]:
    """Twin of slam.mapping._trace_rays, plain Python: Bresenham from each ray's origin cell, pass -miss,
    endpoint +hit, clamped."""
    cells = cells.astype(np.int64).copy()
    h, w = cells.shape
    px, py, pth = pose
    c, s = math.cos(pth), math.sin(pth)
    became: list[tuple[int, int]] = []
    freed: list[tuple[int, int]] = []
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


def endpoint_loglik(
    particles: np.ndarray,
    origins: np.ndarray,
    pts: np.ndarray,
    cells: np.ndarray,
    spec: GridSpec,
    occ_min: int,
    log_floor: float,
) -> np.ndarray:
    """Twin of sensor_model._endpoint_loglik: per beam, full score for an obstacle in the endpoint's cell,
    half for one a cell before or after along the ray; ``log_floor · (1 - score)`` summed per particle."""
    out = np.zeros(len(particles))
    for i, (x, y, th) in enumerate(particles):
        c, s = math.cos(th), math.sin(th)
        acc = 0.0
        for (ox, oy), (ex, ey) in zip(origins, pts, strict=True):
            d = np.array([ex - ox, ey - oy])
            n = math.sqrt(d[0] * d[0] + d[1] * d[1])  # as the kernel: a 1e-183 m ray has length 0 there
            d = d / n * spec.meters_per_cell if n > 0 else d
            score = 0.0
            for k, f in ((0, 0.0), (1, -1.0), (2, 1.0)):
                qx, qy = ex + f * d[0], ey + f * d[1]
                wx, wy = x + c * qx - s * qy, y + s * qx + c * qy
                fx = (wx - spec.origin_x) / spec.meters_per_cell
                fy = (wy - spec.origin_y) / spec.meters_per_cell
                if 0 <= fx < spec.width and 0 <= fy < spec.height and int(cells[int(fy), int(fx)]) > occ_min:
                    score = 1.0 if k == 0 else 0.5
                    break
            acc += log_floor * (1.0 - score)
        out[i] = acc
    return out


def cast(occ: np.ndarray, spec: GridSpec, ox: float, oy: float, dx: float, dy: float,
         max_range: float) -> float:
    """Twin of sim.lidar._cast_one (and _cast_rays per ray), plain numpy: for every occupied cell, the
    interval of ray parameters t >= 0 inside its half-open square; the smallest entry among non-empty
    intervals within range. Independent of any cell walking."""
    iy, ix = np.nonzero(occ)
    if ix.size == 0:
        return math.inf
    g0x, g0y, res = spec.origin_x, spec.origin_y, spec.meters_per_cell
    ix = ix.astype(np.int64)
    iy = iy.astype(np.int64)
    parts = []
    with np.errstate(over="ignore", divide="ignore"):
        _axes(parts, ox, oy, dx, dy, ix, iy, g0x, g0y, res)
    n = ix.size
    parts.append((np.zeros(n), np.ones(n, bool), np.full(n, np.inf), np.zeros(n, bool)))  # t >= 0
    lo = np.max([p[0] for p in parts], axis=0)
    hi = np.min([p[2] for p in parts], axis=0)
    lo_closed = np.all([(p[0] != lo) | p[1] for p in parts], axis=0)
    hi_closed = np.all([(p[2] != hi) | p[3] for p in parts], axis=0)
    nonempty = (lo < hi) | ((lo == hi) & lo_closed & hi_closed)
    hit = nonempty & (lo <= max_range)
    return float(np.min(lo[hit])) + 0.0 if np.any(hit) else math.inf


def _axes(
    parts: list[Any],
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    ix: np.ndarray,
    iy: np.ndarray,
    g0x: float,
    g0y: float,
    res: float,
) -> None:
    """Per axis, each cell's interval (lo, lo closed, hi, hi closed) of t with the ray inside its half-open
    slab."""
    for o, d, c, g0 in ((ox, dx, ix, g0x), (oy, dy, iy, g0y)):
        e0 = g0 + c * res  # the same float expressions as the kernel's cell borders
        e1 = g0 + (c + 1) * res
        if d > 0:
            parts.append(((e0 - o) / d, np.ones_like(e0, bool), (e1 - o) / d, np.zeros_like(e0, bool)))
        elif d < 0:
            parts.append(((e1 - o) / d, np.zeros_like(e0, bool), (e0 - o) / d, np.ones_like(e0, bool)))
        else:
            inside = (e0 <= o) & (o < e1)
            parts.append((np.where(inside, -np.inf, np.inf), np.ones_like(e0, bool),
                          np.where(inside, np.inf, -np.inf), np.zeros_like(e0, bool)))


def _padded(occ: np.ndarray, pad: int) -> np.ndarray:
    out = np.ones((occ.shape[0] + 2 * pad, occ.shape[1] + 2 * pad), bool)
    out[pad:-pad, pad:-pad] = occ
    return out


def disc_hits(occ: np.ndarray, spec: GridSpec, x: float, y: float, r: float) -> bool:
    """Twin of sim.collision._disc_hits, numpy: the distance from the centre to every wall square (off-grid
    cells are walls) is below r."""
    pad = math.ceil((r + 0.3) / spec.meters_per_cell) + 2  # covers centres up to 0.2 m off the grid
    po = _padded(occ.astype(bool), pad)
    iy, ix = np.nonzero(po)
    res = spec.meters_per_cell
    x0 = spec.origin_x + (ix - pad) * res
    y0 = spec.origin_y + (iy - pad) * res
    dx = np.maximum.reduce([x0 - x, np.zeros_like(x0), x - (x0 + res)])
    dy = np.maximum.reduce([y0 - y, np.zeros_like(y0), y - (y0 + res)])
    return bool(np.any(dx * dx + dy * dy < r * r))


def nearest_wall_distance(occ: np.ndarray, spec: GridSpec, x: float, y: float) -> float:
    """Twin of sim.collision._nearest_wall_point's distance: to the nearest wall square (off-grid cells are
    walls)."""
    pad = 4
    po = _padded(occ.astype(bool), pad)
    iy, ix = np.nonzero(po)
    res = spec.meters_per_cell
    x0 = spec.origin_x + (ix - pad) * res
    y0 = spec.origin_y + (iy - pad) * res
    qx = np.clip(x, x0, x0 + res)
    qy = np.clip(y, y0, y0 + res)
    return float(np.min(np.hypot(x - qx, y - qy)))


def integrate(
    state: np.ndarray,
    targets: np.ndarray,
    n: int,
    dt: float,
    tau: float,
    radii: np.ndarray,
    base_r: float,
    slip_a: float,
    slip_b: float,
    noise: np.ndarray,
    occ: np.ndarray,
    spec: GridSpec,
    robot_r: float,
    max_check: float,
    release: float,
    slide: bool,
) -> list[tuple[float, float, float]]:
    """Twin of sim.robot._integrate, plain Python: the step of robot.py's docstring, with the numpy twins for
    the wall tests."""
    def arc(x: float, y: float, th: float, ds: float, dth: float) -> tuple[float, float]:
        if abs(dth) < 1e-9:
            m = th + 0.5 * dth
            return x + ds * math.cos(m), y + ds * math.sin(m)
        rr = ds / dth
        return x + rr * (math.sin(th + dth) - math.sin(th)), y - rr * (math.cos(th + dth) - math.cos(th))

    def hits(x: float, y: float, r: float = robot_r) -> bool:
        return disc_hits(occ, spec, x, y, r)

    s = state
    poses = []
    e = math.exp(-dt / tau) if tau > 0 else 0.0
    for k in range(n):
        dang = [0.0, 0.0]
        for i in range(2):
            w0, u = s[rb.WL + i], targets[i]
            if tau > 0:
                s[rb.WL + i] = u + (w0 - u) * e
                dang[i] = u * dt + (w0 - u) * tau * (1 - e)
            else:
                s[rb.WL + i] = u
                dang[i] = u * dt
            s[rb.AL + i] += dang[i]
        fl = fr = 0.0
        if slip_b > 0:
            s[rb.ZL] = slip_a * s[rb.ZL] + slip_b * noise[k, 0]
            s[rb.ZR] = slip_a * s[rb.ZR] + slip_b * noise[k, 1]
            fl, fr = min(abs(s[rb.ZL]), 0.95), min(abs(s[rb.ZR]), 0.95)
        gl, gr = dang[0] * radii[0] * (1 - fl), dang[1] * radii[1] * (1 - fr)
        ds, dth = 0.5 * (gl - gr), (-gl - gr) / (2 * base_r)
        x, y, th = s[rb.X], s[rb.Y], s[rb.TH]
        nchk = max(1, math.ceil(abs(ds) / max_check))
        f_ok, f_hit, hit = 0.0, 1.0, False
        for j in range(1, nchk + 1):
            f = j / nchk
            if hits(*arc(x, y, th, ds * f, dth * f)):
                hit, f_hit = True, f
                break
            f_ok = f
        if hit:
            lo, hi = f_ok, f_hit
            for _ in range(rb.BISECTION_ITERATIONS):
                mid = 0.5 * (lo + hi)
                if hits(*arc(x, y, th, ds * mid, dth * mid)):
                    hi = mid
                else:
                    lo = mid
            xn, yn = arc(x, y, th, ds * lo, dth * lo)
            moved = abs(ds) * lo
            if slide:
                xe, ye = arc(x, y, th, ds, dth)
                rx, ry = xe - xn, ye - yn
                qx, qy, dq = _nearest_wall_point(occ.astype(np.uint8), spec.origin_x, spec.origin_y,
                                                 spec.meters_per_cell, xn, yn, robot_r + spec.meters_per_cell)
                if 0 < dq < math.inf:
                    nx, ny = (xn - qx) / dq, (yn - qy) / dq
                    into = rx * nx + ry * ny
                    if into < 0:
                        rx, ry = rx - into * nx, ry - into * ny
                    nsl = max(1, math.ceil(math.hypot(rx, ry) / max_check))
                    g_ok = 0.0
                    for j in range(1, nsl + 1):
                        if hits(xn + j / nsl * rx, yn + j / nsl * ry):
                            break
                        g_ok = j / nsl
                    xn, yn = xn + g_ok * rx, yn + g_ok * ry
                    moved += g_ok * math.hypot(rx, ry)
            if s[rb.CONTACT] == 0:
                s[rb.COLLISIONS] += 1
            s[rb.CONTACT] = 1
        else:
            moved = abs(ds)
            xn, yn = arc(x, y, th, ds, dth)
            if s[rb.CONTACT] != 0 and not hits(xn, yn, robot_r + release):
                s[rb.CONTACT] = 0
        if s[rb.CONTACT] != 0:
            s[rb.CONTACT_S] += dt
        s[rb.X], s[rb.Y], s[rb.TH] = xn, yn, th + dth
        s[rb.DIST] += moved
        s[rb.VX], s[rb.WZ] = math.copysign(moved, ds) / dt, dth / dt
        poses.append((xn, yn, th + dth))
    return poses


TWINS: dict[str, Callable[..., Any]] = {
    "mazebot.slam.refine._solve3": solve3,
    "mazebot.slam.refine._add_prior": add_prior,
    "mazebot.slam.refine._inlier_count": inlier_count,
    "mazebot.slam.refine._normal_equations": normal_equations,
    "mazebot.slam.refine._system": system,
    "mazebot.slam.refine._levenberg_marquardt": levenberg_marquardt,
    "mazebot.slam.refine._refine_many": refine_many,
    "mazebot.slam.refine._judge_endpoints": judge_endpoints,
    "mazebot.slam.scan._surface_normals": surface_normals,
    "mazebot.slam.mapping._trace_rays": trace_rays,
    "mazebot.slam.sensor_model._field_loglik": field_loglik,
    "mazebot.slam.sensor_model._endpoint_loglik": endpoint_loglik,
    "mazebot.slam.sensor_model._stamp_obstacles": stamp_obstacles,
    "mazebot.sim.lidar._cast_one": cast,
    "mazebot.sim.lidar._cast_rays": cast,
    "mazebot.sim.collision._disc_hits": disc_hits,
    "mazebot.sim.collision._nearest_wall_point": nearest_wall_distance,
    "mazebot.sim.robot._arc": arc,
    "mazebot.sim.robot._integrate": integrate,
    "mazebot.planning._kernels._octile": octile,
    "mazebot.planning._kernels._tail": tail,
    "mazebot.planning._kernels._tail_terms": tail_terms,
    "mazebot.planning._kernels._sift_up": heap_push,
    "mazebot.planning._kernels._pop": heap_pop,
    "mazebot.planning._kernels.astar": astar,
    "mazebot.planning._kernels.dijkstra_lengths": dijkstra_lengths,
    "mazebot.planning._kernels.build_path": build_path,
    "mazebot.planning._kernels._cell_ok": cell_ok,
    "mazebot.planning._kernels._dda_axis": dda_axis,
    "mazebot.planning._kernels.segment_clear": segment_clear,
    "mazebot.planning._kernels.prune_line_of_sight": prune_line_of_sight,
    "mazebot.planning._kernels.shortcut_waypoints": shortcut_waypoints,
}

# Kernels whose twin lives in another test module (none left: keep it so).
ELSEWHERE: dict[str, str] = {}

# Kernels without a twin, tested through their public wrapper only (none left: keep it so).
UNTWINNED: frozenset[str] = frozenset()


def all_kernels() -> set[str]:
    """Every kernel this module accounts for."""
    return set(TWINS) | set(ELSEWHERE) | set(UNTWINNED)


# ---------------------------------------------------------------------------------------------------------
# Loop closure: the branch-and-bound matcher's kernels (mazebot.slam.matcher). Kept in one block at the end
# (and registered by the update below) so that edits elsewhere in this file do not collide with it.


def pool_level(prev: np.ndarray, s: int) -> np.ndarray:
    """Twin of matcher._pool_level: the maximum of four shifted copies, off-grid cells 0."""
    h, w = prev.shape
    p = np.zeros((h + s, w + s), dtype=prev.dtype)
    p[:h, :w] = prev
    return np.maximum(
        np.maximum(p[:h, :w], p[:h, s : s + w]), np.maximum(p[s : s + h, :w], p[s : s + h, s : s + w])
    )


def block_max(base: np.ndarray, k: int) -> np.ndarray:
    """What a level of block ``k`` means: ``out[y, x] = max base[y : y + k, x : x + k]`` (off-grid 0)."""
    h, w = base.shape
    p = np.zeros((h + k, w + k), dtype=base.dtype)
    p[:h, :w] = base
    out = np.zeros_like(base)
    for oy in range(k):
        for ox in range(k):
            out = np.maximum(out, p[oy : oy + h, ox : ox + w])
    return out


def mean_at(level: np.ndarray, cx: np.ndarray, cy: np.ndarray, dx: int, dy: int) -> float:
    """Twin of matcher._mean_at: the mean of ``level`` at the shifted cells, off-grid 0."""
    if cx.size == 0:
        return 0.0
    h, w = level.shape
    x, y = cx + dx, cy + dy
    ok = (x >= 0) & (y >= 0) & (x < w) & (y < h)
    return float(level[y[ok], x[ok]].astype(np.float64).sum() / cx.size)


def branch_and_bound(
    levels: np.ndarray,
    cells_x: np.ndarray,
    cells_y: np.ndarray,
    nx: int,
    ny: int,
    min_score: float,
    ex_dx: int,
    ex_dy: int,
    ex_r2: int,
) -> tuple[int, int, int, float] | None:
    """Twin of matcher._branch_and_bound: the exhaustive search over every leaf (a, dx, dy) on level 0 outside
    the exclusion disc; the best above ``min_score`` as (a, dx, dy, score), or None."""
    best: tuple[int, int, int, float] | None = None
    for a in range(cells_x.shape[0]):
        for dx in range(nx):
            for dy in range(ny):
                if ex_r2 >= 0 and (dx - ex_dx) ** 2 + (dy - ex_dy) ** 2 <= ex_r2:
                    continue
                v = mean_at(levels[0], cells_x[a], cells_y[a], dx, dy)
                if v > min_score and (best is None or v > best[3]):
                    best = (a, dx, dy, v)
    return best


def rotated_cells(
    cos_t: np.ndarray, sin_t: np.ndarray, x0: float, y0: float, points: np.ndarray, origin_x: float,
    origin_y: float, res: float
) -> tuple[np.ndarray, np.ndarray]:
    """Twin of matcher._rotated_cells: the (A, M) cells of the turned and moved points, by broadcasting."""
    c, s = cos_t[:, None], sin_t[:, None]
    wx = x0 + c * points[None, :, 0] - s * points[None, :, 1]
    wy = y0 + s * points[None, :, 0] + c * points[None, :, 1]
    return np.floor((wx - origin_x) / res).astype(np.int64), np.floor((wy - origin_y) / res).astype(np.int64)


def window_scores(
    level: np.ndarray, points: np.ndarray, x: float, y: float, cos_t: np.ndarray, sin_t: np.ndarray,
    off: np.ndarray, origin_x: float, origin_y: float, res: float
) -> np.ndarray:
    """Twin of matcher._window_scores: the (A, X, Y) mean hit field of the shifted, turned points."""
    h, w = level.shape
    out = np.zeros((cos_t.size, off.size, off.size))
    for a, (c, s) in enumerate(zip(cos_t, sin_t, strict=True)):
        wx = x + c * points[:, 0] - s * points[:, 1]
        wy = y + s * points[:, 0] + c * points[:, 1]
        ix = np.floor((wx[None, :] + off[:, None] - origin_x) / res).astype(np.int64)  # (X, M)
        iy = np.floor((wy[None, :] + off[:, None] - origin_y) / res).astype(np.int64)  # (Y, M)
        ok = ((ix >= 0) & (ix < w))[:, None, :] & ((iy >= 0) & (iy < h))[None, :, :]
        v = level[np.clip(iy, 0, h - 1)[None, :, :], np.clip(ix, 0, w - 1)[:, None, :]].astype(np.float64)
        out[a] = np.where(ok, v, 0.0).mean(axis=2)
    return out


TWINS.update({
    "mazebot.slam.matcher._window_scores": window_scores,
    "mazebot.slam.matcher._rotated_cells": rotated_cells,
    "mazebot.slam.matcher._pool_level": pool_level,
    "mazebot.slam.matcher._mean_at": mean_at,
    "mazebot.slam.matcher._branch_and_bound": branch_and_bound,
})
