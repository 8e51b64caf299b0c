"""A tiny analytic world for the SLAM tests: wall segments, exact ray casting, a drawn grid, recorded runs
(the loop, and the loop with a kidnap), and how far a map's walls are from the world's.

Not a test module: the SLAM tests import it (as they import ``twins``); ``test_slam_world.py`` checks it.
"""

from __future__ import annotations

import math

import numpy as np

from mazebot.grid import GridSpec, OccupancyGrid

# A 6 m x 4 m room with two boxes and a partition: no symmetry, so poses are observable.
SEGMENTS = np.array([
    [-3.0, -2.0, 3.0, -2.0], [3.0, -2.0, 3.0, 2.0], [3.0, 2.0, -3.0, 2.0], [-3.0, 2.0, -3.0, -2.0],
    [-1.5, -0.5, -0.9, -0.5], [-0.9, -0.5, -0.9, 0.3], [-0.9, 0.3, -1.5, 0.3], [-1.5, 0.3, -1.5, -0.5],
    [1.0, 0.8, 1.8, 0.8], [1.8, 0.8, 1.8, 1.2], [1.8, 1.2, 1.0, 1.2], [1.0, 1.2, 1.0, 0.8],
    [0.3, -2.0, 0.3, -1.6],
])


def cast(pose: np.ndarray, angles: np.ndarray, max_range: float = 12.0) -> np.ndarray:
    """Exact ranges from ``pose`` (3,) or per-ray poses (n, 3) along robot-frame ``angles`` (ccw) to the
    nearest segment (0: none within ``max_range``)."""
    p = np.broadcast_to(np.asarray(pose, dtype=float), (len(angles), 3))
    x, y = p[:, 0], p[:, 1]
    d = np.stack([np.cos(p[:, 2] + angles), np.sin(p[:, 2] + angles)], axis=1)
    a, b = SEGMENTS[:, :2], SEGMENTS[:, 2:]
    e = b - a
    out = np.full(len(angles), np.inf)
    for i in range(len(SEGMENTS)):
        den = d[:, 0] * e[i, 1] - d[:, 1] * e[i, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[i, 0] - x) * e[i, 1] - (a[i, 1] - y) * e[i, 0]) / den
            u = ((a[i, 0] - x) * d[:, 1] - (a[i, 1] - y) * d[:, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        out = np.where(ok & (t < out), t, out)
    out[~np.isfinite(out) | (out > max_range)] = 0.0
    return out


def drawn_grid(res: float = 0.05) -> OccupancyGrid:
    """The segments drawn into a grid (occupied 100, everything else inside the room free -100)."""
    # Origin half a cell off so that the walls (multiples of 0.1 m) run along cell centres.
    spec = GridSpec(-3.5 - res / 2, -2.5 - res / 2, res, round(7.0 / res), round(5.0 / res))
    cells = np.full(spec.shape, 0, dtype=np.int8)
    xs, ys = spec.cell_to_world(np.arange(spec.width), np.arange(spec.height))
    inside = (np.abs(xs)[None, :] < 3.0) & (np.abs(ys)[:, None] < 2.0)
    cells[inside] = -100
    for x0, y0, x1, y1 in SEGMENTS:
        n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / (res / 4)))
        px = np.linspace(x0, x1, n)
        py = np.linspace(y0, y1, n)
        ix, iy = spec.world_to_cell(px, py)
        ok = spec.contains(ix, iy)
        cells[iy[ok], ix[ok]] = 100
    return OccupancyGrid(spec, cells)


def mbot_thetas(n: int = 290) -> np.ndarray:
    """Raw lidar_t-style thetas: clockwise angles in [0, 2 pi), increasing with the index."""
    return (np.arange(n) + 0.5) * (2 * math.pi / n)


def raw_scan(pose: np.ndarray, n: int = 290) -> tuple[np.ndarray, np.ndarray]:
    """An MBot-convention scan (ranges, clockwise thetas) from ``pose`` (no motion during it)."""
    th = mbot_thetas(n)
    return cast(pose, -th), th


def loop_pose(t: float, speed: float = 0.4) -> np.ndarray:
    """The robot's pose on an elliptic loop through the room (clear of the boxes), at ``speed`` m/s."""
    cx, cy, ax, by = 0.2, -0.35, 2.2, 1.15
    perim = 2 * math.pi * math.sqrt((ax * ax + by * by) / 2)
    u = 2 * math.pi * speed * t / perim
    x, y = cx + ax * math.cos(u), cy + by * math.sin(u)
    th = math.atan2(by * math.cos(u), -ax * math.sin(u))
    return np.array([x, y, th])


def recorded_run(truth_at, duration_s: float, *, odom_truth_at=None, scan_hz: float = 10.0,
                 odom_hz: float = 50.0, n_rays: int = 290, seed: int = 0,
                 noise: tuple[float, float, float] = (0.05, 0.025, 0.05), name: str = "room"):
    """A recorded run in the room along ``truth_at(t)`` (a pose): MBot-style scans with per-ray motion,
    noisy odometry of ``odom_truth_at`` (default ``truth_at``; another where the odometry misses a
    teleport), exact truth."""
    from mazebot.slam.offline import RawScan, Sequence
    from mazebot.slam.synthetic import synthetic_odometry

    period = 1.0 / scan_hz
    th = mbot_thetas(n_rays)
    scans = []
    for k in range(1, round(duration_s * scan_hz)):
        t_end = k * period
        times = t_end - period * (1 - (np.arange(n_rays) + 1) / n_rays)
        poses = np.array([truth_at(t) for t in times])
        scans.append(RawScan(round(t_end * 1e6), cast(poses, -th), th, None))
    ot = np.arange(0.0, duration_s + 0.5, 1.0 / odom_hz)
    truth = np.array([truth_at(t) for t in ot])
    odom_truth = truth if odom_truth_at is None else np.array([odom_truth_at(t) for t in ot])
    odom = synthetic_odometry(odom_truth, np.random.default_rng(seed), *noise)
    return Sequence(name, scans, ot, odom, ot.copy(), truth, duration_s, {"format": "test"})


def sequence(duration_s: float = 20.0, scan_hz: float = 10.0, odom_hz: float = 50.0, n_rays: int = 290,
             seed: int = 0, noise: tuple[float, float, float] = (0.05, 0.025, 0.05)):
    """A recorded run on the room's loop (:func:`loop_pose`)."""
    return recorded_run(loop_pose, duration_s, scan_hz=scan_hz, odom_hz=odom_hz, n_rays=n_rays, seed=seed,
                        noise=noise)


def wall_distances(grid: OccupancyGrid) -> np.ndarray:
    """Each occupied cell's distance (m) from its centre to the nearest of the world's segments."""
    occ = np.argwhere(grid.cells > 0)
    x, y = grid.spec.cell_to_world(occ[:, 1], occ[:, 0])
    d = np.full(len(occ), np.inf)
    for ax, ay, bx, by in SEGMENTS:
        ex, ey = bx - ax, by - ay
        t = np.clip(((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey), 0, 1)
        d = np.minimum(d, np.hypot(x - ax - t * ex, y - ay - t * ey))
    return d


def kidnapped_room(t_kidnap: float, jump_s: float, duration_s: float = 24.0):
    """The room's loop with a teleport at ``t_kidnap``: from there the robot is where the loop was
    ``jump_s`` seconds later (earlier if negative); the odometry never sees the teleport."""
    from mazebot.geometry import compose, relative

    def truth_at(t):
        return loop_pose(t if t < t_kidnap else t + jump_s)

    def odom_truth_at(t):
        if t < t_kidnap:
            return loop_pose(t)
        return compose(loop_pose(t_kidnap), relative(loop_pose(t_kidnap + jump_s), loop_pose(t + jump_s)))

    return recorded_run(truth_at, duration_s, odom_truth_at=odom_truth_at, seed=4, name="kidnapped room")


def closure_errors(back, t_s: np.ndarray, seq) -> np.ndarray:
    """Per accepted closure of the back end ``back`` (its scans handed in at times ``t_s``): how far (m) its
    measured pose of the node lies from the truth's (the relation between the node and the submap node it
    is tied to, from the exact truth of ``seq`` at their scans' times)."""
    from mazebot.geometry import interpolate_poses, relative

    first: dict[int, int] = {}
    for k, n in enumerate(back._traj_node):
        first.setdefault(n, k)
    truth = interpolate_poses(t_s, seq.truth_t, seq.truth)
    out = []
    for c in back.closures:
        z = relative(truth[first[c.anchor]], truth[first[c.node]])
        out.append(math.hypot(z[0] - c.pose[0], z[1] - c.pose[1]))
    return np.asarray(out)


def lidar_msg(scan, revolution_us: int = 0):
    """``scan`` (a recorded run's scan) as a ``lidar_t``: ray times spread over one revolution of
    ``revolution_us`` ending at the scan's stamp (0: every ray at the stamp)."""
    from mazebot.msgs import lidar_t

    m = lidar_t()
    m.utime = scan.utime
    n = len(scan.ranges)
    m.num_ranges = n
    m.ranges = scan.ranges.tolist()
    m.thetas = scan.thetas.tolist()
    m.times = [scan.utime - round(revolution_us * (1 - (k + 1) / n)) for k in range(n)]
    m.intensities = [0.0] * n
    return m


def feed(ls, run, *, with_odometry: bool = True, revolution_us: int = 0, after=None) -> None:
    """A 50 Hz timer on ``ls`` publishing ``run``'s odometry (MBOT_ODOMETRY) and, when due, its scans
    (LIDAR, :func:`lidar_msg`); ``after(now)``, if given, runs at the end of each tick."""
    from mazebot import channels as ch
    from mazebot.msgs import pose2D_t

    state = {"scan": 0, "odom": 0}

    def tick(now: float) -> None:
        while with_odometry and state["odom"] < len(run.odom_t) and run.odom_t[state["odom"]] <= now + 1e-9:
            i = state["odom"]
            m = pose2D_t()
            m.utime = round(run.odom_t[i] * 1e6)
            m.x, m.y, m.theta = (float(v) for v in run.odom[i])
            ls.bus.publish(ch.MBOT_ODOMETRY, m)
            state["odom"] += 1
        while state["scan"] < len(run.scans) and run.scans[state["scan"]].utime * 1e-6 <= now + 1e-9:
            ls.bus.publish(ch.LIDAR, lidar_msg(run.scans[state["scan"]], revolution_us))
            state["scan"] += 1
        if after is not None:
            after(now)

    ls.scheduler.every(0.02, tick, phase_s=0.0)
