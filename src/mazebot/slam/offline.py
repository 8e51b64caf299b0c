"""Run SLAM over a recorded sequence held in arrays (no file formats here: readers live in ``io``).

A :class:`~mazebot.slam.sequence.Sequence` is what any log reader produces: raw scans, the odometry (on
the scans' clock), and optionally ground truth and known poses. :func:`run` feeds it through a
:class:`~mazebot.slam.pipeline.ScanPipeline` and a :class:`~mazebot.slam.slam.Slam`, and returns the
trajectory (one row per processed scan, stamped with the scan's reference time) and timings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..geometry import compose, relative
from ..grid import OccupancyGrid
from .config import LoopClosureConfig, SlamConfig, SlamMode
from .pipeline import ScanPipeline
from .poses import PoseBuffer
from .scan import LocalScan
from .sequence import RawScan, Sequence
from .slam import Slam, UpdateResult, warmup
from .sync import LagEstimate, estimate_odometry_lag

if TYPE_CHECKING:
    from .backend import LoopClosure

__all__ = ["RawScan", "RunResult", "Sequence", "apply_sync", "measure_lag", "run", "timing_summary"]

FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class RunResult:
    """Trajectory and timings of a run."""

    t_s: FloatArray
    poses: FloatArray
    updates: list[UpdateResult]
    slam: Slam
    pipeline: ScanPipeline
    wall_s: float
    scans: list[LocalScan] = field(default_factory=list)  # the deskewed scans, when kept
    loop_closure: dict[str, Any] | None = None  # the back end's summary (LoopClosureStats), when it ran
    backend_seconds: list[float] = field(default_factory=list)  # per update: the back end's own time (s)
    backend: LoopClosure | None = None  # the back end itself, when it ran

    def update_seconds(self, which: str = "total") -> FloatArray:
        """Per-update wall times (s): ``total``, ``filter`` (predict+weight+resample) or a phase name."""
        if which == "total":
            return np.array([u.total_seconds for u in self.updates])
        if which == "filter":
            return np.array([u.filter_seconds for u in self.updates])
        return np.array([u.seconds.get(which, 0.0) for u in self.updates])


def run(
    seq: Sequence,
    cfg: SlamConfig,
    rng: np.random.Generator,
    *,
    grid: OccupancyGrid | None = None,
    initial_pose: FloatArray | None = None,
    keep_scans: bool = False,
    progress: Callable[[int, int], None] | None = None,
    on_update: Callable[[Slam, FloatArray, UpdateResult], None] | None = None,
    loop_closure: LoopClosureConfig | None = None,
    backend_max_matches: int | None = None,
) -> RunResult:
    """Process every scan of ``seq``.

    Args:
        seq: the recording.
        cfg: SLAM configuration (mode included).
        rng: random generator.
        grid: the map for localize mode (or a start map).
        initial_pose: see :class:`~mazebot.slam.slam.Slam`.
        keep_scans: keep each processed scan's :class:`~mazebot.slam.scan.LocalScan` in the result.
        progress: called as ``progress(done, total)`` after each scan.
        on_update: called as ``on_update(slam, odom_pose, result)`` after every filter update (before the
            result is checked for a finite pose), e.g. to look at the particles.
        loop_closure: run the loop-closing back end (:mod:`.backend`) beside the filter, full SLAM only.
        backend_max_matches: bound the back end's work per update (:meth:`LoopClosure.step`'s
            ``max_matches``: a bounded-time step; what is left waits for the next updates and the end of the
            run); None does all of it at each update.

    Returns:
        The trajectory, per-update results and the final filter.
    """
    t_wall0 = time.perf_counter()
    warmup()
    odom = PoseBuffer()
    odom.extend(seq.odom_t, seq.odom)
    stamps = np.array([s.utime for s in seq.scans], dtype=np.float64) * 1e-6
    d = np.diff(stamps)
    d = d[d > 0]
    period = float(np.median(d)) if d.size else None
    pipe = ScanPipeline(cfg.lidar, period_hint_s=period)
    slam = Slam(cfg, rng=rng, grid=grid, initial_pose=initial_pose)
    ts: list[float] = []
    poses: list[FloatArray] = []
    updates: list[UpdateResult] = []
    kept: list[LocalScan] = []
    back = None
    if loop_closure is not None and cfg.mode is SlamMode.FULL:
        from .backend import LoopClosure

        back = LoopClosure(loop_closure, cfg.mapping, cfg.sensor)
    back_s: list[float] = []
    handed: list[bool] = []  # per kept pose: whether the back end was given it
    jumps = 0
    n = len(seq.scans)
    for i, s in enumerate(seq.scans):
        prepared = pipe.prepare(s.ranges, s.thetas, s.times_us, s.utime, odom)
        if prepared is not None:
            ref, local = prepared
            res = slam.update(ref, local)
            if on_update is not None:
                on_update(slam, ref, res)
            if np.isfinite(res.pose).all():
                ts.append(res.t_s)
                poses.append(res.pose)
                updates.append(res)
                if keep_scans:
                    kept.append(local)
                if back is not None:
                    handed.append(not slam.lost)  # a lost filter's pose is not a node (feed)
                    back_s.append(_back_step(back, slam, res, local, jumps, backend_max_matches))
                    jumps = slam.jumps
        if progress is not None:
            progress(i + 1, n)
    out = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    summary = None
    if back is not None:
        back.finish()
        out, graph = _choose(back, out, np.asarray(handed, dtype=np.bool_))
        if graph:
            grid_final = back.render_all(slam.grid.spec if slam.grid is not None else None)
            from .backend import adopt

            adopt(slam, grid_final, out[-1])
        summary = back.summary()
    wall = time.perf_counter() - t_wall0
    return RunResult(
        np.asarray(ts, dtype=np.float64), out, updates, slam, pipe, wall, kept, summary, back_s, back
    )


def _choose(back: LoopClosure, poses: FloatArray, handed: NDArray[np.bool_]) -> tuple[FloatArray, bool]:
    """:meth:`LoopClosure.choose` over the poses the back end was given (``handed``); when it keeps the
    graph's trajectory, every pose it was not given (the filter was lost) moves as the nearest earlier pose
    it was given moved (the first one's, before any). Returns the run's trajectory and whether it is the
    graph's."""
    idx = np.flatnonzero(handed)
    if idx.size == 0:
        return poses, False
    if idx.size == poses.shape[0]:
        return back.choose(poses)
    sub, graph = back.choose(poses[idx])
    if not graph:
        return poses, False
    out = poses.copy()
    out[idx] = sub
    for k in np.flatnonzero(~handed):
        q = max(int(np.searchsorted(idx, k)) - 1, 0)  # position in idx of the pose it moves with
        out[k] = compose(sub[q], relative(poses[idx[q]], poses[k]))
    return out, True


def _back_step(
    back: LoopClosure,
    slam: Slam,
    res: UpdateResult,
    scan: LocalScan,
    jumps: int,
    max_matches: int | None = None,
) -> float:
    """Hand one update to the back end (:func:`~mazebot.slam.backend.feed`: a node, its pending work, at
    most ``max_matches`` matches, a correction applied); returns its time (s)."""
    from .backend import feed

    t0 = time.perf_counter()
    feed(back, slam, res.pose, scan, weak=slam.jumps != jumps, max_matches=max_matches)
    return time.perf_counter() - t0


def measure_lag(seq: Sequence, cfg: SlamConfig) -> LagEstimate:
    """The odometry–lidar lag of a sequence (:func:`~mazebot.slam.sync.estimate_odometry_lag`)."""
    odom = PoseBuffer()
    odom.extend(seq.odom_t, seq.odom)
    stamps = np.array([s.utime for s in seq.scans], dtype=np.float64) * 1e-6
    d = np.diff(stamps)
    d = d[d > 0]
    pipe = ScanPipeline(cfg.lidar, period_hint_s=float(np.median(d)) if d.size else None)
    clean = [
        c for c in (pipe.clean(s.ranges, s.thetas, s.times_us, s.utime) for s in seq.scans) if c is not None
    ]
    return estimate_odometry_lag(clean, odom)


def apply_sync(seq: Sequence, cfg: SlamConfig, sync: str) -> dict[str, Any]:
    """Measure (``auto``) or take (a number, seconds) the odometry–lidar lag and move odometry by −lag.

    Returns the summary's ``sync`` entry: the mode, the lag (s) and whether it was applied (``auto`` adds the
    :class:`~mazebot.slam.sync.LagEstimate`'s fit figures).
    """
    if sync == "off":
        return {"mode": "off", "lag_s": 0.0, "applied": False}
    if sync == "auto":
        est = measure_lag(seq, cfg)
        if est.applied:
            seq.odom_t = seq.odom_t - est.lag_s
        return {"mode": "auto", **est.as_dict()}
    try:
        lag = float(sync)
    except ValueError:
        raise ConfigError(f"--sync: expected auto, off or a number of seconds, got {sync!r}") from None
    if not (math.isfinite(lag) and abs(lag) < 5.0):
        raise ConfigError(f"--sync: lag must be finite and under 5 s, got {sync}")
    seq.odom_t = seq.odom_t - lag
    return {"mode": "given", "lag_s": lag, "applied": True}


def timing_summary(values_s: FloatArray) -> dict[str, float]:
    """Mean, median, p95, std and max of per-update times, in milliseconds."""
    v = np.asarray(values_s, dtype=np.float64) * 1e3
    if v.size == 0:
        return {
            "mean_ms": math.nan,
            "median_ms": math.nan,
            "p95_ms": math.nan,
            "std_ms": math.nan,
            "max_ms": math.nan,
        }
    return {
        "mean_ms": float(v.mean()),
        "median_ms": float(np.median(v)),
        "p95_ms": float(np.percentile(v, 95)),
        "std_ms": float(v.std()),
        "max_ms": float(v.max()),
    }


def mode_needs_map(mode: SlamMode) -> bool:
    return mode is SlamMode.LOCALIZE
