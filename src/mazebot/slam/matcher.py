"""Scan-to-submap matching by branch and bound over a window (the loop-closure search).

The scan's endpoints are scored against a submap's *hit field* ``P0 = exp(−d² / 2σ²)`` (d: metres from
the cell to the submap's nearest occupied cell), in [0, 1]: the score of a pose is the mean of ``P0`` at
the cells its endpoints fall in. The search covers every pose of a window around a guess: x and y in
whole cells, θ in steps that move the farthest endpoint by about one cell (Olson 2009's correlative
matcher; Hess et al. 2016, "Real-time loop closure in 2D LIDAR SLAM", §V — Cartographer's).

Exhaustive scoring of a ±2 m, ±30° window at 5 cm is 6.6 million poses per angle step; branch and bound
scores far fewer. Precomputed grids ``P_h[y, x] = max P0 over [y, y + 2^h) x [x, x + 2^h)`` give, for
a node of the search tree that stands for the 2^h x 2^h offsets starting at (dx, dy), an upper bound of
all their scores (the mean over endpoints of ``P_h`` at the node's own offset: each endpoint's best cell
among the node's offsets is at most the block's maximum). Depth-first search from the coarsest level,
children best first, prunes every node whose bound is below the best leaf found so far (or below the
acceptance threshold): the result is the exhaustive search's best, exactly (Hess et al. §V-C).

A second search with the first answer's neighbourhood excluded gives the best pose *elsewhere* in the
window: a scan that fits two places almost equally (a corridor seen from inside, a row of identical
rooms) is ambiguous, and the caller rejects it (:mod:`~mazebot.slam.backend`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from ..grid import GridSpec, OccupancyGrid
from ..jit import kernel

FloatArray = NDArray[np.float64]

__all__ = ["MatchGrid", "MatchResult", "best_elsewhere", "match_covariance", "match_scan"]


@kernel
def _pool_level(prev: NDArray[np.float32], s: int, out: NDArray[np.float32]) -> None:
    """One level up: ``out[y, x] = max(prev[y, x], prev[y, x+s], prev[y+s, x], prev[y+s, x+s])`` (off-grid
    cells count 0), so that a level of block 2s is built from the level of block s."""
    h, w = prev.shape
    for y in range(h):
        for x in range(w):
            m = prev[y, x]
            if x + s < w and prev[y, x + s] > m:
                m = prev[y, x + s]
            if y + s < h:
                if prev[y + s, x] > m:
                    m = prev[y + s, x]
                if x + s < w and prev[y + s, x + s] > m:
                    m = prev[y + s, x + s]
            out[y, x] = m


@kernel(inline=True)
def _mean_at(
    level: NDArray[np.float32], cx: NDArray[np.int64], cy: NDArray[np.int64], dx: int, dy: int
) -> float:
    """Mean of ``level`` at the cells (cx + dx, cy + dy); off-grid cells count 0."""
    h, w = level.shape
    total = 0.0
    n = cx.shape[0]
    for k in range(n):
        x = cx[k] + dx
        y = cy[k] + dy
        if 0 <= x < w and 0 <= y < h:
            total += level[y, x]
    return total / n if n > 0 else 0.0


@kernel
def _branch_and_bound(levels: NDArray[np.float32], cells_x: NDArray[np.int64], cells_y: NDArray[np.int64],
                      nx: int, ny: int, min_score: float, ex_dx: int, ex_dy: int, ex_r2: int,
                      out: NDArray[np.float64]) -> int:
    """The best leaf (angle a, offset dx in [0, nx), dy in [0, ny)) scoring above ``min_score``.

    ``levels`` (D, H, W): level h's maxima over blocks of 2^h cells. ``cells_x/cells_y`` (A, M): the
    endpoints' cells at angle a for offset (0, 0). Leaves within ``ex_r2`` (squared cells) of
    ``(ex_dx, ex_dy)`` are excluded (``ex_r2 < 0``: none). ``out`` receives (a, dx, dy, score).
    Returns the nodes scored (0 leaves found when ``out[3] <= min_score``).
    """
    depth = levels.shape[0]
    n_ang = cells_x.shape[0]
    top = depth - 1
    st = 1 << top
    n_top = n_ang * ((nx + st - 1) // st) * ((ny + st - 1) // st)
    cap = n_top + 8 * depth + 8
    s_a = np.empty(cap, dtype=np.int64)
    s_x = np.empty(cap, dtype=np.int64)
    s_y = np.empty(cap, dtype=np.int64)
    s_h = np.empty(cap, dtype=np.int64)
    s_v = np.empty(cap, dtype=np.float64)
    # The top level's nodes, pushed worst first so that the best is popped first.
    vals = np.empty(n_top, dtype=np.float64)
    ta = np.empty(n_top, dtype=np.int64)
    tx = np.empty(n_top, dtype=np.int64)
    ty = np.empty(n_top, dtype=np.int64)
    k = 0
    for a in range(n_ang):
        for dx in range(0, nx, st):
            for dy in range(0, ny, st):
                ta[k] = a
                tx[k] = dx
                ty[k] = dy
                vals[k] = _mean_at(levels[top], cells_x[a], cells_y[a], dx, dy)
                k += 1
    scored = n_top
    order = np.argsort(vals)
    sp = 0
    for q in range(n_top):
        o = order[q]
        if vals[o] > min_score:
            s_a[sp] = ta[o]
            s_x[sp] = tx[o]
            s_y[sp] = ty[o]
            s_h[sp] = top
            s_v[sp] = vals[o]
            sp += 1
    best = min_score
    out[0] = -1.0
    out[1] = -1.0
    out[2] = -1.0
    out[3] = min_score
    cv = np.empty(4, dtype=np.float64)
    cx = np.empty(4, dtype=np.int64)
    cy = np.empty(4, dtype=np.int64)
    while sp > 0:
        sp -= 1
        a = s_a[sp]
        dx = s_x[sp]
        dy = s_y[sp]
        h = s_h[sp]
        v = s_v[sp]
        if v <= best:
            continue
        if h == 0:
            if ex_r2 >= 0 and (dx - ex_dx) * (dx - ex_dx) + (dy - ex_dy) * (dy - ex_dy) <= ex_r2:
                continue
            best = v
            out[0] = a
            out[1] = dx
            out[2] = dy
            out[3] = v
            continue
        half = 1 << (h - 1)
        nc = 0
        for ox in (0, half):
            for oy in (0, half):
                if dx + ox < nx and dy + oy < ny:
                    cx[nc] = dx + ox
                    cy[nc] = dy + oy
                    cv[nc] = _mean_at(levels[h - 1], cells_x[a], cells_y[a], dx + ox, dy + oy)
                    nc += 1
        scored += nc
        # Push the children worst first (insertion order by value: at most four).
        for i in range(nc):
            lo = i
            for j in range(i + 1, nc):
                if cv[j] < cv[lo]:
                    lo = j
            cv[i], cv[lo] = cv[lo], cv[i]
            cx[i], cx[lo] = cx[lo], cx[i]
            cy[i], cy[lo] = cy[lo], cy[i]
        for i in range(nc):
            if cv[i] > best:
                s_a[sp] = a
                s_x[sp] = cx[i]
                s_y[sp] = cy[i]
                s_h[sp] = h - 1
                s_v[sp] = cv[i]
                sp += 1
    return scored


class MatchGrid:
    """A submap's hit field and its max-pooled levels, padded for a search window.

    Args:
        grid: the submap (log-odds; cells > 0 are occupied).
        sigma_m: the hit field's spread (m).
        depth: levels (block sizes 1, 2, ..., 2^(depth-1) cells).
        pad_cells: margin of zero cells around the grid (at least ``2^(depth-1)``, which keeps every bound
            valid: an endpoint left of or below the padded grid has all its children's cells in the zero
            margin, so the zero that an off-grid lookup scores is their maximum).
    """

    def __init__(self, grid: OccupancyGrid, sigma_m: float, depth: int, pad_cells: int) -> None:
        if depth < 1 or pad_cells < 0 or not sigma_m > 0:
            raise ValueError("depth >= 1, pad_cells >= 0 and sigma_m > 0 are needed")
        s = grid.spec
        occ = grid.cells > 0
        if occ.any():
            d = ndimage.distance_transform_edt(~occ) * s.meters_per_cell
            p0 = np.exp(-0.5 * (d / sigma_m) ** 2).astype(np.float32)
        else:
            p0 = np.zeros(s.shape, dtype=np.float32)
        self.pad = max(int(pad_cells), 1 << (depth - 1))
        self.spec = GridSpec(
            s.origin_x - self.pad * s.meters_per_cell,
            s.origin_y - self.pad * s.meters_per_cell,
            s.meters_per_cell,
            s.width + 2 * self.pad,
            s.height + 2 * self.pad,
        )
        base = np.zeros((self.spec.height, self.spec.width), dtype=np.float32)
        base[self.pad : self.pad + s.height, self.pad : self.pad + s.width] = p0
        self.levels = np.empty((depth, *base.shape), dtype=np.float32)
        self.levels[0] = base
        for h in range(1, depth):
            _pool_level(self.levels[h - 1], 1 << (h - 1), self.levels[h])

    @property
    def depth(self) -> int:
        return int(self.levels.shape[0])

    def score(self, pose: ArrayLike, points: ArrayLike) -> float:
        """Mean hit-field value (level 0) of ``points`` (m, 2, robot frame) at ``pose``."""
        p = np.asarray(pose, dtype=np.float64).reshape(3)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return 0.0
        c, s = math.cos(p[2]), math.sin(p[2])
        res = self.spec.meters_per_cell
        ix = np.floor((p[0] + c * pts[:, 0] - s * pts[:, 1] - self.spec.origin_x) / res).astype(np.int64)
        iy = np.floor((p[1] + s * pts[:, 0] + c * pts[:, 1] - self.spec.origin_y) / res).astype(np.int64)
        ok = (ix >= 0) & (iy >= 0) & (ix < self.spec.width) & (iy < self.spec.height)
        return float(self.levels[0][iy[ok], ix[ok]].sum() / pts.shape[0])


@dataclass(frozen=True, slots=True)
class MatchResult:
    """The best pose of the window (3,) and its score, the best score elsewhere (−inf: none above the
    runner-up threshold), and the search-tree nodes scored by both searches."""

    pose: FloatArray
    score: float
    runner_up: float
    nodes_scored: int


def angle_step(points: FloatArray, res_m: float, max_range_m: float) -> float:
    """The heading step that moves the farthest endpoint (at most ``max_range_m``) by about one cell (Hess et
    al. 2016 eq. 7: δθ = acos(1 − r² / 2 d²))."""
    d = float(np.hypot(points[:, 0], points[:, 1]).max()) if points.shape[0] else 1.0
    d = min(max(d, res_m), max_range_m)
    return math.acos(max(-1.0, 1.0 - res_m * res_m / (2.0 * d * d)))


@kernel
def _rotated_cells(cos_t: FloatArray, sin_t: FloatArray, x0: float, y0: float, points: FloatArray,
                   origin_x: float, origin_y: float, res: float, ix: NDArray[np.int64],
                   iy: NDArray[np.int64]) -> None:
    """``ix, iy`` (A, M): the cells of ``points`` (M, 2) turned by each heading (its cos and sin, A) and
    moved to (x0, y0): ``floor((x0 + c px − s py − origin_x) / res)`` and the same in y."""
    for a in range(cos_t.shape[0]):
        c = cos_t[a]
        s = sin_t[a]
        for k in range(points.shape[0]):
            px = points[k, 0]
            py = points[k, 1]
            ix[a, k] = int(math.floor((x0 + c * px - s * py - origin_x) / res))  # noqa: RUF046 - numba
            iy[a, k] = int(math.floor((y0 + s * px + c * py - origin_y) / res))  # noqa: RUF046 - numba


def _discretize(mg: MatchGrid, center: FloatArray, points: FloatArray, half_cells: int, n_half_ang: int,
                step_rad: float) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """The endpoints' cells (A, M) at each heading for the window's corner offset, and the headings (A,)."""
    res = mg.spec.meters_per_cell
    ths = center[2] + step_rad * np.arange(-n_half_ang, n_half_ang + 1)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    ix = np.empty((ths.size, pts.shape[0]), dtype=np.int64)
    iy = np.empty_like(ix)
    _rotated_cells(np.cos(ths), np.sin(ths), float(center[0] - half_cells * res),
                   float(center[1] - half_cells * res), pts, mg.spec.origin_x, mg.spec.origin_y, res, ix, iy)
    return ix, iy, ths


def _window(mg: MatchGrid, points: ArrayLike, center: ArrayLike, half_xy_m: float, half_rad: float,
            max_range_m: float) -> tuple[int, NDArray[np.int64], NDArray[np.int64], FloatArray] | None:
    """A search window of ±``half_xy_m`` and ±``half_rad`` round ``center`` (submap frame): its half width in
    cells and :func:`_discretize`'s cells and headings for ``points`` (m, 2, robot frame); None without
    points. The heading step is :func:`angle_step`'s."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    if pts.shape[0] == 0:
        return None
    c = np.asarray(center, dtype=np.float64).reshape(3)
    res = mg.spec.meters_per_cell
    half = max(0, round(half_xy_m / res))
    step = angle_step(pts, res, max_range_m)
    cx, cy, ths = _discretize(mg, c, pts, half, max(0, math.ceil(half_rad / step)), step)
    return half, cx, cy, ths


def match_scan(mg: MatchGrid, points: ArrayLike, center: ArrayLike, *, half_xy_m: float, half_rad: float,
               min_score: float, runner_up_margin: float | None, exclude_m: float, max_range_m: float = 30.0
               ) -> MatchResult | None:
    """The pose within the window around ``center`` (submap frame) where ``points`` (m, 2, robot frame)
    fit ``mg`` best, if it scores above ``min_score``; and the best score elsewhere.

    The runner-up is searched only above ``score − runner_up_margin`` (so most of it prunes at once), over
    leaves more than ``exclude_m`` from the best; ``runner_up_margin=None`` leaves it out (``runner_up``
    −inf: the caller asks :func:`best_elsewhere` over a window that holds this one). Returns None when
    nothing scores above ``min_score``.
    """
    w = _window(mg, points, center, half_xy_m, half_rad, max_range_m)
    if w is None:
        return None
    half, cx, cy, ths = w
    res = mg.spec.meters_per_cell
    c = np.asarray(center, dtype=np.float64).reshape(3)
    n = 2 * half + 1
    out = np.empty(4)
    scored = _branch_and_bound(mg.levels, cx, cy, n, n, float(min_score), 0, 0, -1, out)
    if out[0] < 0:
        return None
    a, dx, dy, score = int(out[0]), int(out[1]), int(out[2]), float(out[3])
    pose = np.array([c[0] + (dx - half) * res, c[1] + (dy - half) * res, math.remainder(ths[a], 2 * math.pi)])
    runner = -math.inf
    if runner_up_margin is not None:
        r_cells = round(exclude_m / res)
        out2 = np.empty(4)
        scored += _branch_and_bound(
            mg.levels, cx, cy, n, n, score - runner_up_margin, dx, dy, r_cells * r_cells, out2
        )
        runner = float(out2[3]) if out2[0] >= 0 else -math.inf
    return MatchResult(pose, score, runner, int(scored))


def best_elsewhere(mg: MatchGrid, points: ArrayLike, pose: ArrayLike, *, half_xy_m: float, half_rad: float,
                   exclude_m: float, min_score: float, max_range_m: float = 30.0) -> float:
    """The best score above ``min_score`` of the window around ``pose`` (submap frame) more than
    ``exclude_m`` from ``pose``'s position (every heading of the window); −inf when none is above it.

    One search answers whether a match at ``pose`` is unique in a larger window: with ``min_score`` its
    score less a margin, anything found is a second place the scan fits about as well.
    """
    w = _window(mg, points, pose, half_xy_m, half_rad, max_range_m)
    if w is None:
        return -math.inf
    half, cx, cy, _ = w
    r_cells = round(exclude_m / mg.spec.meters_per_cell)
    out = np.empty(4)
    _branch_and_bound(mg.levels, cx, cy, 2 * half + 1, 2 * half + 1, float(min_score), half, half,
                      r_cells * r_cells, out)
    return float(out[3]) if out[0] >= 0 else -math.inf


@kernel
def _window_scores(level: NDArray[np.float32], points: FloatArray, x: float, y: float, cos_t: FloatArray,
                   sin_t: FloatArray, off: FloatArray, origin_x: float, origin_y: float, res: float,
                   out: FloatArray) -> None:
    """``out[a, i, j]``: the mean of ``level`` at ``points`` (M, 2, robot frame) placed at
    (x + off[i], y + off[j]) with heading a (its cos and sin); off-grid endpoints count 0."""
    h, w = level.shape
    m = points.shape[0]
    wx = np.empty(m)
    wy = np.empty(m)
    for a in range(cos_t.shape[0]):
        c = cos_t[a]
        s = sin_t[a]
        for k in range(m):
            wx[k] = x + c * points[k, 0] - s * points[k, 1]
            wy[k] = y + s * points[k, 0] + c * points[k, 1]
        for i in range(off.shape[0]):
            for j in range(off.shape[0]):
                total = 0.0
                for k in range(m):
                    ix = int(math.floor((wx[k] + off[i] - origin_x) / res))  # noqa: RUF046 - numba
                    iy = int(math.floor((wy[k] + off[j] - origin_y) / res))  # noqa: RUF046 - numba
                    if 0 <= ix < w and 0 <= iy < h:
                        total += level[iy, ix]
                out[a, i, j] = total / m


def match_covariance(mg: MatchGrid, points: ArrayLike, pose: ArrayLike, *, half_xy_m: float, half_rad: float,
                     n_rad: int, information_points: float) -> FloatArray:
    """The covariance (3, 3, submap frame) of a match at ``pose``: the spread of the score surface around it
    (Olson 2009, "Real-time correlative scan matching", §III-C: the covariance of the poses of a window,
    each weighted by its likelihood).

    Every pose of a grid of cells within ``half_xy_m`` and ``2 n_rad + 1`` headings within ``half_rad`` is
    scored (mean hit field, as the search); its likelihood is ``exp(information_points · (score − best))``,
    i.e. the score counts as that many independent endpoints. A scan that pins the pose gives a covariance
    of a few centimetres; a scan along a featureless corridor one that stretches along it (the slide the
    score cannot see), so that its edge does not pull the graph along the corridor.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(pose, dtype=np.float64).reshape(3)
    res = mg.spec.meters_per_cell
    h = max(1, round(half_xy_m / res))
    off = np.arange(-h, h + 1, dtype=np.float64) * res
    dth = np.linspace(-half_rad, half_rad, 2 * n_rad + 1) if n_rad > 0 else np.zeros(1)
    scores = np.zeros((dth.size, off.size, off.size))  # [heading, x offset, y offset]
    if pts.shape[0]:
        _window_scores(mg.levels[0], np.ascontiguousarray(pts), float(p[0]), float(p[1]),
                       np.cos(p[2] + dth), np.sin(p[2] + dth), off, mg.spec.origin_x, mg.spec.origin_y, res,
                       scores)
    w = np.exp(information_points * (scores - scores.max()))
    w /= w.sum()
    gth, gx, gy = np.meshgrid(dth, off, off, indexing="ij")
    g = np.stack([gx.ravel(), gy.ravel(), gth.ravel()], axis=1)
    mu = w.ravel() @ g
    dev = g - mu
    cov = (dev * w.ravel()[:, None]).T @ dev
    # The grid's own resolution: a cell and a heading step (uniform within one: width² / 12).
    step = dth[1] - dth[0] if dth.size > 1 else half_rad
    return np.asarray(
        cov + np.diag([res * res / 12.0, res * res / 12.0, step * step / 12.0]), dtype=np.float64
    )
