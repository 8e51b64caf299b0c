"""Numba kernels of the planner. Arrays and scalars only; the public functions in ``astar.py`` validate.

Grids are flattened row-major: cell ``(ix, iy)`` is index ``iy * width + ix``. ``passable`` is a uint8 mask
(1 = safe). A* and Dijkstra take the grid *padded* by one impassable cell on every side (index
``(iy + 1) * (width + 2) + ix + 1``), so a neighbour needs no bounds test; line of sight takes it unpadded.
Continuous coordinates are in *cells*: ``((x - origin_x) / meters_per_cell, ...)``, so cell ``(ix, iy)``
covers ``[ix, ix + 1) x [iy, iy + 1)`` and its centre is ``(ix + 0.5, iy + 0.5)``.

Move set (A* and Dijkstra here; the course harness's BFS implements the same one independently): the 8
neighbours, a diagonal move only when both cells it cuts past are passable too (no corner cutting), so the
straight segment between two consecutive cell centres never touches an unsafe cell.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import kernel

# JIT options: the package's one policy (mazebot.jit); the inline helpers are inlined into their callers.
_jit = kernel
_jit_inline = kernel(inline=True)


SQRT2 = math.sqrt(2.0)
# Neighbour order: 4 straight moves, then 4 diagonals.
DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)
# Two points closer than this in the parametric "time" of a segment are treated as simultaneous
# (a segment through a cell corner touches all four cells).
_CORNER_EPS = 1e-9
# Heap key f - _TIE * g: among equal f, the deeper node first (fewer expansions on open ground).
_TIE = 1e-9


@_jit_inline
def _octile(ix: int, iy: int, gx: int, gy: int) -> float:
    """Octile distance in cells (seed §II-D h-cost, with exact sqrt(2) instead of 1.414)."""
    dx = abs(ix - gx)
    dy = abs(iy - gy)
    if dx < dy:
        return (dy - dx) + SQRT2 * dx
    return (dx - dy) + SQRT2 * dy


@_jit_inline
def _tail(a: float, lip: float, k: int) -> float:
    """``sum_{j=1..k} max(0, a - j * lip)``: the least penalty (exponent 1) of ``k`` cells entered one move
    apart, moving away from a cell whose penalty is ``a`` (see :func:`astar`'s heuristic)."""
    if k <= 0 or a <= lip:
        return 0.0
    m = min(_tail_terms(a, lip), k)
    return m * a - lip * (m * (m + 1) // 2)


@_jit_inline
def _tail_terms(a: float, lip: float) -> int:
    """How many of ``a - j * lip`` (j = 1, 2, ...) are positive (``a, lip > 0``)."""
    m = int(a / lip)
    if m * lip >= a:
        m -= 1
    return m


@_jit_inline
def _sift_up(hk: np.ndarray, hn: np.ndarray, pos: np.ndarray, i: int, key: float, node: int) -> None:
    """Move ``node`` with ``key`` up from heap slot ``i`` (4-ary min-heap, keys stored in the heap)."""
    while i > 0:
        p = (i - 1) >> 2
        pk = hk[p]
        if key < pk:
            hk[i] = pk
            pn = hn[p]
            hn[i] = pn
            pos[pn] = i
            i = p
        else:
            break
    hk[i] = key
    hn[i] = node
    pos[node] = i


@_jit_inline
def _pop(hk: np.ndarray, hn: np.ndarray, pos: np.ndarray, size: int) -> int:
    """Remove and return the heap's top node; ``size`` is the size before the pop (caller decrements)."""
    top = hn[0]
    last = size - 1
    if last > 0:
        lk = hk[last]
        ln = hn[last]
        i = 0
        while True:
            c = 4 * i + 1
            if c >= last:
                break
            m = c
            mk = hk[c]
            e = min(c + 4, last)
            for j in range(c + 1, e):
                kj = hk[j]
                if kj < mk:
                    mk = kj
                    m = j
            if mk < lk:
                hk[i] = mk
                mn = hn[m]
                hn[i] = mn
                pos[mn] = i
                i = m
            else:
                break
        hk[i] = lk
        hn[i] = ln
        pos[ln] = i
    return top


@_jit
def astar(
    passable: np.ndarray,
    penalty: np.ndarray,
    pw: int,
    start: int,
    goal: int,
    g: np.ndarray,
    stamp: np.ndarray,
    parent: np.ndarray,
    pos: np.ndarray,
    hk: np.ndarray,
    hn: np.ndarray,
    gen: int,
    lip: float = 0.0,
) -> tuple[bool, float, int]:
    """A* over passable cells, 8-connected without corner cutting (seed §II-D).

    The grid is *padded*: ``passable`` and ``penalty`` are ``(height + 2) x (width + 2)`` flattened with
    a border of impassable cells, ``pw = width + 2``, and ``start``/``goal`` are padded indices, so
    neighbours need no bounds test. Cost of entering cell n: 1 (straight) or sqrt(2) (diagonal) plus
    ``penalty[n]``; heuristic octile (cells). Open list: a 4-ary min-heap with decrease-key, keyed on
    ``f - 1e-9 g`` (ties go to the deeper node; the relative cost error this allows is <= 1e-9).

    Buffers ``g, stamp, parent, pos, hk, hn`` (one entry per padded cell) are reused across calls: a
    cell is unseen unless ``stamp == gen`` (open) or ``stamp == -gen`` (closed), a generation counter
    instead of a reset.

    ``lip > 0`` adds a lower bound of the penalties still to pay to the octile heuristic; it needs
    penalties of exponent 1, ``penalty = max(0, max_d - d)`` with ``d`` the Euclidean obstacle distance,
    and ``lip`` = the most ``d`` can change in one move (``sqrt(2)`` cells, in the penalty's unit). A path
    from ``n`` to the goal enters at least ``K`` = Chebyshev(n, goal) cells; the j-th has ``d <= d(n) + j
    lip`` (d is 1-Lipschitz), so it pays at least ``penalty[n] - j lip``; likewise the k-th cell before
    the goal (k = 0 the goal) pays at least ``penalty[goal] - k lip``. The larger of the two sums (each
    consistent: one move lowers it by at most the penalty of the cell entered) keeps the heuristic
    consistent, so closed cells stay closed and the cost stays optimal; it is shrunk by 1e-9 so that
    rounding cannot make it overestimate.

    Returns:
        (found, cost of the path in cost units, number of cells expanded).
    """
    offs = (1, -1, pw, -pw, pw + 1, -pw + 1, pw - 1, -pw - 1)
    gx = goal % pw
    gy = goal // pw
    # The goal-side bound by the number of moves left (it stops growing after m_goal + 1 moves).
    a_goal = penalty[goal] if lip > 0.0 else 0.0
    m_goal = _tail_terms(a_goal, lip) if a_goal > 0.0 else 0
    goal_side = np.zeros(m_goal + 2)
    for k in range(1, m_goal + 2):
        goal_side[k] = goal_side[k - 1] + max(0.0, a_goal - (k - 1) * lip)
    closed = -gen
    stamp[start] = gen
    g[start] = 0.0
    parent[start] = -1
    hk[0] = _octile(start % pw, start // pw, gx, gy)
    hn[0] = start
    pos[start] = 0
    size = 1
    expanded = 0
    while size > 0:
        cur = _pop(hk, hn, pos, size)
        size -= 1
        gc = g[cur]
        stamp[cur] = closed
        expanded += 1
        if cur == goal:
            return True, gc, expanded
        cx = cur % pw
        cy = cur // pw
        for k in range(8):
            nb = cur + offs[k]
            if passable[nb] == 0:
                continue
            s = stamp[nb]
            if s == closed:
                continue  # consistent heuristic: a closed cell is never improved
            if k >= 4:
                if passable[cur + DX[k]] == 0 or passable[cur + DY[k] * pw] == 0:
                    continue  # no corner cutting
                ng = gc + SQRT2 + penalty[nb]
            else:
                ng = gc + 1.0 + penalty[nb]
            if s == gen:
                if ng >= g[nb]:
                    continue
                slot = pos[nb]
            else:
                stamp[nb] = gen
                slot = size
                size += 1
            g[nb] = ng
            parent[nb] = cur
            nx = cx + DX[k]
            ny = cy + DY[k]
            h = _octile(nx, ny, gx, gy)
            if lip > 0.0:
                kmin = max(abs(nx - gx), abs(ny - gy))
                bound = goal_side[min(kmin, m_goal + 1)]
                if penalty[nb] > lip:
                    bound = max(bound, _tail(penalty[nb], lip, kmin))
                h += (1.0 - 1e-9) * bound
            key = ng + h - _TIE * ng
            _sift_up(hk, hn, pos, slot, key, nb)
    return False, np.inf, expanded


@_jit
def dijkstra_lengths(passable: np.ndarray, pw: int, start: int, step_m: float, dist: np.ndarray,
                     wanted: np.ndarray, n_wanted: int, at_least_m: float, cap: int) -> bool:
    """Shortest path lengths (metres) from ``start`` over passable cells, same move set as :func:`astar`.

    Padded grid as in :func:`astar`. Geometric lengths only (1 or sqrt(2) cells times ``step_m``),
    without the obstacle penalty. ``dist`` (one per padded cell) must come filled with ``inf``.

    The search stops once ``n_wanted`` cells of ``wanted`` (uint8 per padded cell) are settled and it has
    settled a cell at least ``at_least_m`` away; cells as far as that last one are settled too. A settled
    cell's length is final (Dijkstra settles cells in order of length), so ``dist`` is exact on the cells
    left finite: every cell not farther than the stopping length; the others are ``inf``. ``wanted`` must
    hold ``n_wanted`` cells reachable from ``start``, or the search runs to the end. ``at_least_m = inf``:
    the full search (``wanted`` is then not read when ``n_wanted`` is 0).

    **Two FIFO queues instead of a heap.** With only two edge lengths (a straight and a diagonal step),
    Dijkstra needs no priority queue: cells are settled in order of length, so the entries pushed with
    ``length + straight`` arrive in nondecreasing order, and so do those pushed with ``length +
    diagonal``. Each queue is sorted by construction; the next cell to settle is the smaller of the two
    heads. An entry is stale (skipped) when its cell was settled or got a shorter length after the push.
    Every operation is O(1) instead of a heap's O(log n) (Dial 1969; the k-queue form is in Ahuja,
    Magnanti, Orlin, *Network Flows*, 1993, §4.6). Same lengths as a heap-based Dijkstra.

    The queues are rings of ``cap`` entries (a power of two). They hold the search's wavefront, far
    fewer entries than cells on any map; a cell enters each queue at most 4 times (once per neighbour
    settled before it), so ``cap > 4 * passable.size`` can never fill. Returns False, ``dist``
    unusable, when a ring filled (the caller runs again with a larger ``cap``). A ring of fixed size
    keeps the loop free of reallocation: growing the arrays inside it made the search about 5x slower
    (162 vs 34 ms on a building floor).
    """
    n = passable.shape[0]
    offs = (1, -1, pw, -pw, pw + 1, -pw + 1, pw - 1, -pw - 1)
    mask = cap - 1
    # Ring buffers: cells and their keys, for straight (a) and diagonal (b) steps.
    qa = np.empty(cap, dtype=np.int32)
    ka = np.empty(cap, dtype=np.float64)
    qb = np.empty(cap, dtype=np.int32)
    kb = np.empty(cap, dtype=np.float64)
    ha = 0
    na = 0
    hb = 0
    nb_ = 0
    done = np.zeros(n, dtype=np.uint8)
    diag = SQRT2 * step_m
    dist[start] = 0.0
    qa[0] = start
    ka[0] = 0.0
    na = 1
    left = n_wanted
    stop = np.inf  # the stopping length, once known: settle the ties at it, then end
    while True:
        while na > 0 and (done[qa[ha]] != 0 or ka[ha] > dist[qa[ha]]):
            ha = (ha + 1) & mask
            na -= 1
        while nb_ > 0 and (done[qb[hb]] != 0 or kb[hb] > dist[qb[hb]]):
            hb = (hb + 1) & mask
            nb_ -= 1
        if na == 0 and nb_ == 0:
            break
        if nb_ == 0 or (na > 0 and ka[ha] <= kb[hb]):
            key = ka[ha]
            cur = qa[ha]
            if key > stop:
                break
            ha = (ha + 1) & mask
            na -= 1
        else:
            key = kb[hb]
            cur = qb[hb]
            if key > stop:
                break
            hb = (hb + 1) & mask
            nb_ -= 1
        done[cur] = 1
        if left > 0 and wanted[cur] != 0:
            left -= 1
        if left <= 0 and key >= at_least_m and stop == np.inf:
            stop = key
        dc = dist[cur]
        for k in range(8):
            nb = cur + offs[k]
            if passable[nb] == 0 or done[nb] != 0:
                continue
            if k >= 4:
                if passable[cur + DX[k]] == 0 or passable[cur + DY[k] * pw] == 0:
                    continue
                nd = dc + diag
            else:
                nd = dc + step_m
            if nd < dist[nb]:
                if na == cap or nb_ == cap:
                    return False
                dist[nb] = nd
                if k < 4:
                    t = (ha + na) & mask
                    qa[t] = nb
                    ka[t] = nd
                    na += 1
                else:
                    t = (hb + nb_) & mask
                    qb[t] = nb
                    kb[t] = nd
                    nb_ += 1
    # Cells still queued and not settled: their lengths are not final.
    for i in range(na):
        c = qa[(ha + i) & mask]
        if done[c] == 0:
            dist[c] = np.inf
    for i in range(nb_):
        c = qb[(hb + i) & mask]
        if done[c] == 0:
            dist[c] = np.inf
    return True


@_jit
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
    keep: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Raw cells, waypoints and length of the path A* left in ``parent`` (padded indices, see astar).

    Points: ``(start_x, start_y)`` (world metres, in the first cell), the centres of the inner cells, and
    ``(goal_x, goal_y)`` (in the last cell); pruned by line of sight on the unpadded ``passable`` mask when
    ``prune`` (then shortcut exhaustively when ``smooth``). Headings: seed eq. (3), atan2 of successive
    waypoints — the first faces along the first segment, each later one along the segment arriving at
    it (a zero-length segment keeps the previous heading); the last is ``goal_theta`` if
    ``use_goal_theta``.

    Returns:
        (cells (M, 2) int64 ``ix, iy`` start first, waypoints (K, 3) x, y, theta, length in metres).
    """
    m = 0
    c = goal
    while c >= 0:
        m += 1
        c = parent[c]
    cells = np.empty((m, 2), dtype=np.int64)
    c = goal
    i = m - 1
    while c >= 0:
        cells[i, 0] = c % pw - 1
        cells[i, 1] = c // pw - 1
        i -= 1
        c = parent[c]
    n = max(m, 2)
    px = np.empty(n, dtype=np.float64)
    py = np.empty(n, dtype=np.float64)
    for i in range(m):
        px[i] = cells[i, 0] + 0.5
        py[i] = cells[i, 1] + 0.5
    px[0] = (start_x - origin_x) / mpc
    py[0] = (start_y - origin_y) / mpc
    px[n - 1] = (goal_x - origin_x) / mpc
    py[n - 1] = (goal_y - origin_y) / mpc
    if prune and n > 2:
        k = prune_line_of_sight(px, py, passable, width, height, keep)
        if smooth and k > 2:
            qx = px[keep[:k]]
            qy = py[keep[:k]]
            k = shortcut_waypoints(qx, qy, passable, width, height, keep)
            px = qx[keep[:k]]
            py = qy[keep[:k]]
        else:
            px = px[keep[:k]]
            py = py[keep[:k]]
    k = px.shape[0]
    wp = np.empty((k, 3), dtype=np.float64)
    for i in range(k):
        wp[i, 0] = origin_x + px[i] * mpc
        wp[i, 1] = origin_y + py[i] * mpc
    # Exact endpoints, not re-derived through cell coordinates (they must stay in their cells).
    wp[0, 0] = start_x
    wp[0, 1] = start_y
    wp[k - 1, 0] = goal_x
    wp[k - 1, 1] = goal_y
    length = 0.0
    heading = 0.0
    first = True
    for i in range(k - 1):
        dx = wp[i + 1, 0] - wp[i, 0]
        dy = wp[i + 1, 1] - wp[i, 1]
        d = math.hypot(dx, dy)
        length += d
        if d > 0.0:
            heading = math.atan2(dy, dx)
            if first:
                wp[0, 2] = heading
                first = False
        wp[i + 1, 2] = heading
    if first:
        wp[0, 2] = 0.0
    if use_goal_theta:
        wp[k - 1, 2] = goal_theta
    return cells, wp, length


@_jit_inline
def _cell_ok(ix: int, iy: int, passable: np.ndarray, width: int, height: int) -> bool:
    if ix < 0 or ix >= width or iy < 0 or iy >= height:
        return False
    return passable[iy * width + ix] != 0


@_jit_inline
def _dda_axis(i: int, x0: float, d: float) -> tuple[int, float, float]:
    """One axis of the traversal from ``x0`` in cell ``i`` moving ``d`` cells over the segment: the step
    (+1, -1, 0), the segment "time" per cell, and the time of the first cell border."""
    if d > 0:
        return 1, 1.0 / d, (i + 1 - x0) / d
    if d < 0:
        return -1, -1.0 / d, (x0 - i) / -d
    return 0, np.inf, np.inf


@_jit
def segment_clear(
    x0: float, y0: float, x1: float, y1: float, passable: np.ndarray, width: int, height: int
) -> bool:
    """Whether every cell the segment touches is passable (supercover, Amanatides-Woo traversal).

    Coordinates in cells. Where the segment passes through a cell corner (within a tiny tolerance),
    both cells beside the corner are checked too, so the test errs on the safe side.
    """
    ix = math.floor(x0)
    iy = math.floor(y0)
    ex = math.floor(x1)
    ey = math.floor(y1)
    if not _cell_ok(ix, iy, passable, width, height) or not _cell_ok(ex, ey, passable, width, height):
        return False
    sx, tdx, tmx = _dda_axis(ix, x0, x1 - x0)
    sy, tdy, tmy = _dda_axis(iy, y0, y1 - y0)
    limit = abs(ex - ix) + abs(ey - iy) + 4
    for _ in range(limit):
        if ix == ex and iy == ey:
            return True
        if abs(tmx - tmy) <= _CORNER_EPS:
            if tmx > 1.0 + _CORNER_EPS:
                return True
            if not _cell_ok(ix + sx, iy, passable, width, height):
                return False
            if not _cell_ok(ix, iy + sy, passable, width, height):
                return False
            ix += sx
            iy += sy
            tmx += tdx
            tmy += tdy
        elif tmx < tmy:
            if tmx > 1.0 + _CORNER_EPS:
                return True
            ix += sx
            tmx += tdx
        else:
            if tmy > 1.0 + _CORNER_EPS:
                return True
            iy += sy
            tmy += tdy
        if not _cell_ok(ix, iy, passable, width, height):
            return False
    return True


@_jit
def prune_line_of_sight(px: np.ndarray, py: np.ndarray, passable: np.ndarray, width: int, height: int,
                        keep: np.ndarray) -> int:
    """Greedy line-of-sight pruning of a point chain (cells coordinates); keeps the first and last point.

    From each kept point, the next kept one is a far point it sees: galloping (1, 2, 4, ...) then a
    binary search. Visibility is not monotone along a path, so this need not be the farthest visible
    point, but every kept segment is checked with :func:`segment_clear`. Consecutive raw points are
    assumed to see each other (true for an A* path under the move set above).

    Returns:
        Number of kept indices written to ``keep``.
    """
    m = px.shape[0]
    keep[0] = 0
    k = 1
    a = 0
    while a < m - 1:
        good = a + 1
        bad = m
        step = 2
        while True:
            j = a + step
            if j > m - 1:
                j = m - 1
            if j <= good:
                break
            if segment_clear(px[a], py[a], px[j], py[j], passable, width, height):
                good = j
                if j == m - 1:
                    break
                step *= 2
            else:
                bad = j
                break
        while bad - good > 1:
            mid = (good + bad) // 2
            if segment_clear(px[a], py[a], px[mid], py[mid], passable, width, height):
                good = mid
            else:
                bad = mid
        keep[k] = good
        k += 1
        a = good
    return k


@_jit
def shortcut_waypoints(px: np.ndarray, py: np.ndarray, passable: np.ndarray, width: int, height: int,
                       keep: np.ndarray) -> int:
    """Exhaustive shortcutting: from each kept point, jump to the farthest later point it sees.

    O(K²) segment tests on K points (used on already-pruned waypoints, K is small).
    """
    m = px.shape[0]
    keep[0] = 0
    k = 1
    a = 0
    while a < m - 1:
        j = m - 1
        while j > a + 1 and not segment_clear(px[a], py[a], px[j], py[j], passable, width, height):
            j -= 1
        keep[k] = j
        k += 1
        a = j
    return k
