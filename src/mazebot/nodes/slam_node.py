"""SLAM on the bus: LIDAR + MBOT_ODOMETRY -> SLAM_POSE, SLAM_MAP, SLAM_PARTICLES, SLAM_STATUS.

The MBot's message set, so MBot tools read it:

* ``SLAM_POSE`` (``pose2D_t``): one per processed scan, stamped with the scan's ``utime``.
* ``SLAM_PARTICLES`` (``particles_t``): the latest cloud at ``particles_rate_hz``, at most
  ``max_particles_published`` (evenly subsampled; weights renormalised), stamped with its scan's utime.
* ``SLAM_MAP`` (``occupancy_grid_t``): at ``map_rate_hz`` when the map changed (localize: the given map,
  once a second), stamped with the clock.
* ``SLAM_STATUS`` (``slam_status_t``): once a second, the MBot slam_mode (0 map, 2 localize, 3 full) and
  the map path; at once, 1 ("action only") when full SLAM gets lost (a kidnap: nothing is mapped and
  the pose rides on odometry until the search relocalizes; :attr:`Slam.lost`) and the mode again when
  it is found.
* ``SLAM_RESET`` (``mbot_slam_reset_t``): restart in the requested mode (``slam_map_location`` is the
  map for localization; ``retain_pose`` keeps the current pose as the start).

Loop closure (``SlamNodeConfig.loop_closure``, full SLAM only, off by default): every filter update is
handed to the back end (:func:`mazebot.slam.backend.feed`) right after its SLAM_POSE is published, with
at most ``loop_closure_max_matches`` scan-to-submap matches (or one graph solution) per update, so the
scan's LIDAR -> SLAM_POSE time does not include it. A solution that moves the filter's pose by more than
``loop_closure_min_shift_m`` or ``loop_closure_min_shift_rad`` moves the filter onto the optimised pose and
the map re-rendered from the graph's nodes (:func:`~mazebot.slam.backend.adopt`); the node then publishes
the corrected SLAM_POSE (the same scan's utime) and SLAM_MAP at once, and says so the way a
relocalization does: SLAM_STATUS slam_mode 1 then the mode again, back to back (the controller drops its
path and stops, the exploration node asks for its goal again from the new pose). A smaller one stays in
the graph (:meth:`~mazebot.slam.backend.LoopClosure.decline`): the filter already agrees with its own map
that closely, and the map re-rendered from the nodes' scans (a sixth of the scans) knows fewer cells: on
``mazebot explore --maze 3 --size 10x10 --loops 0.3 --seed 1``, whose corrections all moved the pose less
than 3.1 cm, handing every one back ended at coverage 0.989 against 0.998 without the back end; with this
threshold the run is the one without it, byte for byte.

A scan is processed once odometry covers its ``utime`` (the end of its revolution); scans wait in a
short queue meanwhile, and a scan that waits too long is dropped and counted. Cleaning and deskew are
:class:`~mazebot.slam.pipeline.ScanPipeline`'s, as offline. :attr:`SlamNode.stats` counts everything;
:attr:`SlamNode.latency` times every processed scan's parts (:mod:`mazebot.nodes.latency`).
"""

from __future__ import annotations

import collections
import importlib
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import channels
from ..errors import InputError
from ..grid import GridSpec, OccupancyGrid
from ..msgs import lidar_t, mbot_slam_reset_t, pose2D_t, slam_status_t
from ..msgs.codec import particles_payload
from ..runner import NodeContext
from ..slam.config import MBOT_ACTION_ONLY, LoopClosureConfig, PoseGraphSolver, SlamConfig, SlamMode
from ..slam.offline import timing_summary
from ..slam.pipeline import ScanPipeline
from ..slam.poses import PoseBuffer
from ..slam.scan import CleanScan
from ..slam.slam import Slam, warmup
from .convert import grid_to_msg
from .latency import LatencyLog, ScanTiming
from .odometry_clock import OdometryClock, extrapolated

if TYPE_CHECKING:  # the back end (scipy, 0.6 s to import) is imported when loop closure is on
    from ..slam.backend import LoopClosure


@dataclass(frozen=True)
class SlamNodeConfig:
    """Attributes:
    mode: full SLAM (default), localize on ``map_path``, or map (the odometry is taken as the truth).
    particles: particle count (None: :class:`~mazebot.slam.config.FilterConfig`'s default).
    seed: seed of the filter's random generator.
    map_path: the map for localize mode (.map or ROS .yaml).
    grid: full SLAM / map mode: the grid's geometry (e.g. the simulated world's, so the map frame is the
        world frame); None for the MBot's 10 m x 10 m centred on the first pose. The grid grows as needed.
    slam: everything else about the filter.
    map_rate_hz: SLAM_MAP publication rate. 1 Hz: the MBot's SLAM sends every 5th map at ~5 scans/s
        (botlab slam.cpp, "about 1Hz").
    status_rate_hz: SLAM_STATUS rate (1 Hz).
    max_particles_published: SLAM_PARTICLES holds at most this many (the MBot viewer draws ~300).
    particles_rate_hz: SLAM_PARTICLES rate (the latest cloud). 2 Hz: a viewer needs no more (encoded
        from the arrays at once, :func:`~mazebot.msgs.codec.particles_payload`).
    max_queue: scans waiting for odometry; older ones are dropped (counted as skipped_no_odometry).
    odom_history_s: odometry kept for deskew and lookup (s).
    lidar_channel, odometry_channel: input channels.
    odometry_extrapolation_s: a scan this far (s) past the newest odometry is processed at once on the
        odometry carried on at its last velocity, instead of waiting for the next sample
        (:mod:`mazebot.nodes.odometry_clock`); 0 (the default, and the lockstep run's): wait.
    sync_clocks: put the odometry on the lidar's clock from the messages' arrival times (the 2017 logs,
        stamped on two machines); False: one clock (an MBot).
    odometry_lag_s: odometry stamps taken as this late (s; moved by −lag), as ``mazebot slam --sync S``.
    publish_after_pose: SLAM_MAP and SLAM_PARTICLES, when due, are published right after the next
        SLAM_POSE instead of on their timers, so that their encoding (and the map file's writing) never
        holds up a scan that arrives meanwhile (as the MBot's SLAM publishes its pose, then its map);
        their timers still publish them when no scan has been processed for 0.5 s. False (the default,
        and the lockstep run's): on their timers.
    loop_closure: run the loop-closing back end (:mod:`mazebot.slam.backend`) in full SLAM and hand its
        corrections to the filter (``correct_filter`` is set whatever the config says: the node's point
        is to publish the corrected pose and map); None (the default): no back end.
    loop_closure_max_matches: the back end's work per update: at most this many scan-to-submap matches,
        or one solution of the graph with its re-render (:meth:`~mazebot.slam.backend.LoopClosure.step`'s
        ``max_matches``, as ``mazebot.slam.offline.run``'s ``backend_max_matches``); None:
        :data:`mazebot.slam.backend.LIVE_MAX_MATCHES`.
    loop_closure_min_shift_m, loop_closure_min_shift_rad: a graph solution that would move the pose by
        more than either is handed to the filter, published and announced on SLAM_STATUS as a
        relocalization; a smaller one stays in the graph (see the module docstring). 0, 0: every one.
    """

    mode: SlamMode = SlamMode.FULL
    particles: int | None = None
    seed: int = 0
    map_path: str | None = None
    grid: GridSpec | None = None
    slam: SlamConfig = field(default_factory=SlamConfig)
    map_rate_hz: float = 1.0
    status_rate_hz: float = 1.0
    max_particles_published: int = 300
    particles_rate_hz: float = 2.0
    max_queue: int = 8
    odom_history_s: float = 10.0
    lidar_channel: str = channels.LIDAR
    odometry_channel: str = channels.MBOT_ODOMETRY
    odometry_extrapolation_s: float = 0.0
    sync_clocks: bool = False
    odometry_lag_s: float = 0.0
    publish_after_pose: bool = False
    loop_closure: LoopClosureConfig | None = None
    loop_closure_max_matches: int | None = None
    loop_closure_min_shift_m: float = 0.05
    loop_closure_min_shift_rad: float = 0.05


@dataclass
class _Received:
    """A LIDAR message's arrival: its utime, wall clock (s) and perf counter (ns) at the callback's entry,
    and the decode and cleaning times (ns)."""

    utime: int
    arrive_s: float
    entry_ns: int
    decode_ns: int
    clean_ns: int = 0
    queued_ns: int = 0


class SlamNode:
    """The SLAM node (see the module docstring)."""

    def __init__(self, ctx: NodeContext, config: SlamNodeConfig = SlamNodeConfig()) -> None:
        self.ctx = ctx
        self.config = config
        if not (config.map_rate_hz > 0 and config.status_rate_hz > 0):
            raise InputError("slam node: map_rate_hz and status_rate_hz must be positive")
        if not 0.0 <= config.odometry_extrapolation_s < 1.0:
            raise InputError("slam node: odometry_extrapolation_s must lie in [0, 1) s")
        if config.loop_closure_max_matches is not None and config.loop_closure_max_matches < 1:
            raise InputError("slam node: loop_closure_max_matches must be at least 1")
        if not (config.loop_closure_min_shift_m >= 0 and config.loop_closure_min_shift_rad >= 0):
            raise InputError(
                "slam node: loop_closure_min_shift_m and loop_closure_min_shift_rad must be >= 0"
            )
        warmup()
        if config.loop_closure is not None:  # imported now, not in the first scan's or closure's handling
            importlib.import_module("mazebot.slam.backend")
            if config.loop_closure.solver is PoseGraphSolver.GTSAM:
                importlib.import_module("gtsam")  # 0.25 s
        self.odom = PoseBuffer(max_age_s=config.odom_history_s)
        self.pipeline = ScanPipeline(config.slam.lidar)
        self._queue: collections.deque[tuple[CleanScan, _Received]] = collections.deque()
        self.latency = LatencyLog()
        self._rx: _Received | None = None
        self.odom_clock = OdometryClock(config.sync_clocks, config.odometry_lag_s)
        self._due: set[str] = set()  # "map", "particles": to publish after the next pose
        self._last_pose_s = -math.inf  # clock time of the last SLAM_POSE
        self.update_s: list[float] = []
        self.counters: collections.Counter[str] = collections.Counter()
        self.map_path: str | None = config.map_path
        self._map_dirty = False
        self._particles_utime: int | None = None
        self._lost = False
        self.slam = self._make_slam(config.mode, config.map_path, None)
        # The loop-closing back end, for the filter it was made for (a reset makes a new filter: a new one).
        self.backend: LoopClosure | None = None
        self._backend_slam: Slam | None = None
        self._jumps = 0  # the filter's jumps at its previous update (Slam.jumps: a weak edge after one)
        self._fresh_map = False  # the filter's map was empty before the back end's first node
        self._lost_at_start = 0  # the filter's lost episodes when the back end started
        self.backend_s: list[float] = []  # per update with the back end on: its time (s) ...
        self.with_backend_s: list[float] = []  # ... and the filter's update and its time together
        self.jumps: list[tuple[float, float]] = []  # per correction handed to the filter: (m, rad) moved
        bus = ctx.bus
        self._decode_lidar = bus.decoder_for(lidar_t)  # timed in _on_lidar_raw
        bus.subscribe_raw(config.lidar_channel, self._on_lidar_raw)
        bus.subscribe(config.odometry_channel, pose2D_t, self._on_odometry)
        bus.subscribe(channels.SLAM_RESET, mbot_slam_reset_t, self._on_reset)
        ctx.scheduler.every(1.0 / config.map_rate_hz, self._map_timer, name="slam-map")
        ctx.scheduler.every(1.0 / config.status_rate_hz, self._publish_status, name="slam-status")
        if config.particles_rate_hz > 0:
            ctx.scheduler.every(1.0 / config.particles_rate_hz, self._particles_timer, name="slam-particles")

    # ------------------------------------------------------------------ set-up

    def _make_slam(self, mode: SlamMode, map_path: str | None, start: np.ndarray | None) -> Slam:
        c = self.config
        cfg = c.slam.replace(mode=mode)
        if c.particles is not None:
            cfg = cfg.with_particles(c.particles)
        grid = None
        if mode is SlamMode.LOCALIZE:
            if not map_path:
                raise InputError("slam node: localize mode needs a map file (map_path)")
            from ..io.mapfile import load_grid

            grid = load_grid(Path(map_path))
        elif c.grid is not None:
            grid = OccupancyGrid.empty(c.grid)
        rng = np.random.default_rng(c.seed + self.counters["resets"])
        self._map_dirty = True
        return Slam(cfg, rng=rng, grid=grid, initial_pose=start)

    # ------------------------------------------------------------------ inputs

    def _on_odometry(self, _ch: str, msg: Any) -> None:
        self.odom_clock.heard_odometry(self.ctx.clock.now_s(), int(msg.utime))
        if not self.odom.append(msg.utime * 1e-6, float(msg.x), float(msg.y), float(msg.theta)):
            self.counters["odometry_rejected"] += 1
            return
        self._drain()

    def _on_lidar_raw(self, ch: str, data: bytes) -> None:
        """Decode a LIDAR message (timed) and hand it to :meth:`_on_lidar`."""
        arrive_s, t0 = time.time(), time.perf_counter_ns()
        msg = self._decode_lidar(ch, data)
        if msg is None:
            return
        self._rx = _Received(int(msg.utime), arrive_s, t0, time.perf_counter_ns() - t0)
        try:
            self._on_lidar(ch, msg)
        finally:
            self._rx = None

    def _on_lidar(self, _ch: str, msg: Any) -> None:
        self.counters["scans_received"] += 1
        self.odom_clock.heard_lidar(self.ctx.clock.now_s(), int(msg.utime))
        rx = self._rx or _Received(int(msg.utime), time.time(), time.perf_counter_ns(), 0)
        times = msg.times if len(msg.times) == len(msg.ranges) else None
        t0 = time.perf_counter_ns()
        scan = self.pipeline.clean(msg.ranges, msg.thetas, times, int(msg.utime))
        if scan is None:
            return
        rx.clean_ns = time.perf_counter_ns() - t0
        rx.queued_ns = time.perf_counter_ns()
        self._queue.append((scan, rx))
        while len(self._queue) > self.config.max_queue:
            self._queue.popleft()
            self.pipeline.stats.skipped_no_odometry += 1
            self.pipeline.stats.scans_used -= 1
        self._drain()

    def _on_reset(self, _ch: str, msg: Any) -> None:
        try:
            mode = SlamMode.from_mbot(int(msg.slam_mode))
        except InputError:
            self.counters["bad_resets"] += 1
            return
        path = str(msg.slam_map_location) or self.map_path
        start = self.slam.pose.copy() if bool(msg.retain_pose) else None
        try:
            slam = self._make_slam(mode, path, start)
        except InputError:
            self.counters["bad_resets"] += 1
            return
        self.counters["resets"] += 1
        self.slam = slam
        self.map_path = path if mode is SlamMode.LOCALIZE else self.map_path
        self._queue.clear()

    def _drain(self) -> None:
        """Process queued scans that odometry now covers."""
        while self._queue and len(self.odom):
            ahead_s = self._queue[0][0].t_s + self.odom_clock.offset_s - self.odom.t_last
            if ahead_s > 0 and not (ahead_s <= self.config.odometry_extrapolation_s and len(self.odom) >= 2):
                break
            scan, rx = self._queue.popleft()
            t_start = time.perf_counter_ns()
            prepared = self._deskew(scan, max(0.0, ahead_s))
            if prepared is None:
                continue
            ref, local = prepared
            if self.config.loop_closure is not None and self._backend_slam is not self.slam:
                # A filter the back end has not seen: does its map start empty (see _loop_closure)?
                self._fresh_map = self.slam.grid is None or not bool(self.slam.grid.cells.any())
            t_update, cpu0 = time.perf_counter_ns(), time.thread_time_ns()
            res = self.slam.update(ref, local)
            t_done, cpu1 = time.perf_counter_ns(), time.thread_time_ns()
            self.update_s.append((t_done - t_update) * 1e-9)
            if not np.isfinite(res.pose).all():  # pragma: no cover - the filter never yields NaN
                self.counters["nan_poses"] += 1
                continue
            utime = round(scan.t_s * 1e6)
            pose = pose2D_t()
            pose.utime = utime
            pose.x, pose.y, pose.theta = (float(v) for v in res.pose)
            self.ctx.bus.publish(channels.SLAM_POSE, pose)
            t_pub = time.perf_counter_ns()
            ms = 1e-6
            self.latency.add(
                ScanTiming(
                    utime=rx.utime,
                    pose_utime=utime,
                    arrive_s=rx.arrive_s,
                    decode_ms=rx.decode_ns * ms,
                    clean_ms=rx.clean_ns * ms,
                    wait_ms=(t_start - rx.queued_ns) * ms,
                    extrapolated_ms=1e3 * max(0.0, ahead_s),
                    deskew_ms=(t_update - t_start) * ms,
                    update_ms=(t_done - t_update) * ms,
                    update_cpu_ms=(cpu1 - cpu0) * ms,
                    map_ms=1e3 * (res.seconds.get("map", 0.0) + res.seconds.get("field", 0.0)),
                    publish_ms=(t_pub - t_done) * ms,
                    total_ms=(t_pub - rx.entry_ns) * ms,
                )
            )
            if self.slam.lost != self._lost:
                # Lost or found again: say so at once (the controller holds the robot while lost).
                self._lost = self.slam.lost
                self.counters["lost_episodes" if self._lost else "found_again"] += 1
                self._publish_status(0.0)
            self._particles_utime = utime
            self._last_pose_s = self.ctx.clock.now_s()
            if self.slam.mode is not SlamMode.LOCALIZE:
                self._map_dirty = True
            if self.config.loop_closure is not None and self.slam.mode is SlamMode.FULL:
                self._loop_closure(res.pose, local, utime, self.update_s[-1])
        self._publish_due()

    def _loop_closure(self, pose: np.ndarray, local: Any, utime: int, update_s: float) -> None:
        """The back end's share of one update (after its SLAM_POSE; ``update_s``: the filter's time for
        it); a correction is published at once."""
        assert self.config.loop_closure is not None
        from ..slam.backend import LoopClosure, feed

        if self._backend_slam is not self.slam:  # the first update, or a new filter after a reset
            if self.backend is not None:
                self.counters["loop_closure_restarts"] += 1
            c = self.slam.cfg
            lc = replace(self.config.loop_closure, correct_filter=True)
            self.backend = LoopClosure(lc, c.mapping, c.sensor, keep_scans=False)  # live: bounded memory
            self._backend_slam = self.slam
            self._jumps = self.slam.jumps
            self._lost_at_start = self.slam.counters.lost_episodes
        assert self.backend is not None
        t0 = time.perf_counter()
        before = self.slam.pose.copy()
        hand_back = self.hand_back
        corr = feed(
            self.backend,
            self.slam,
            pose,
            local,
            weak=self.slam.jumps != self._jumps,
            max_matches=self.max_matches,
            min_shift_m=self.config.loop_closure_min_shift_m if hand_back else math.inf,
            min_shift_rad=self.config.loop_closure_min_shift_rad if hand_back else math.inf,
        )
        self._jumps = self.slam.jumps
        self.backend_s.append(time.perf_counter() - t0)
        self.with_backend_s.append(update_s + self.backend_s[-1])
        if corr is None:
            return
        after = self.slam.pose
        moved_m = math.hypot(after[0] - before[0], after[1] - before[1])
        moved_rad = abs(math.remainder(after[2] - before[2], 2 * math.pi))
        self.jumps.append((moved_m, moved_rad))
        msg = pose2D_t()
        msg.utime = utime
        msg.x, msg.y, msg.theta = (float(v) for v in after)
        self.ctx.bus.publish(channels.SLAM_POSE, msg)
        self._map_dirty = True
        self._publish_map(self.ctx.clock.now_s())
        self._due.discard("map")
        # The relocalization signal (mode 1, then the mode): consumers drop what they planned on the old
        # pose and map.
        self.counters["jumps_signalled"] += 1
        status = slam_status_t()
        status.utime = self.ctx.clock.now_utime()
        status.slam_mode = MBOT_ACTION_ONLY
        status.map_path = self.map_path or ""
        self.ctx.bus.publish(channels.SLAM_STATUS, status)
        self._publish_status(0.0)

    def _deskew(self, scan: CleanScan, ahead_s: float) -> tuple[np.ndarray, Any] | None:
        """Odometry at the scan's time (on the odometry's clock; carried on ``ahead_s`` past the newest
        sample) and the deskewed scan."""
        d = self.odom_clock.offset_s
        if d != 0.0:
            scan = replace(scan, t_s=scan.t_s + d, times_s=scan.times_s + d)
        odom = self.odom
        if ahead_s > 0:
            odom = extrapolated(odom, float(scan.times_s.min(initial=scan.t_s)), scan.t_s)
        return self.pipeline.deskew(scan, odom)

    # ------------------------------------------------------------------ timers

    def _scans_coming(self) -> bool:
        return self.ctx.clock.now_s() - self._last_pose_s < 0.5

    def _map_timer(self, now: float) -> None:
        if self.config.publish_after_pose and self._scans_coming():
            self._due.add("map")
        else:
            self._publish_map(now)

    def _particles_timer(self, now: float) -> None:
        if self.config.publish_after_pose and self._scans_coming():
            self._due.add("particles")
        else:
            self._publish_particles(now)

    def _publish_due(self) -> None:
        """The map and particles whose time came while scans were being processed (publish_after_pose)."""
        if not self._due:
            return
        now = self.ctx.clock.now_s()
        if "map" in self._due:
            self._publish_map(now)
        if "particles" in self._due:
            self._publish_particles(now)
        self._due.clear()

    # ------------------------------------------------------------------ outputs

    def _publish_particles(self, _now: float) -> None:
        utime = self._particles_utime
        p = self.slam.particles
        if utime is None or p.shape[0] == 0:
            return
        self._particles_utime = None
        w = self.slam.weights
        k = self.config.max_particles_published
        if p.shape[0] > k:
            idx = np.linspace(0, p.shape[0] - 1, k).astype(np.int64)
            p, w = p[idx], w[idx]
            s = float(w.sum())
            w = w / s if s > 0 else np.full(len(w), 1.0 / len(w))
        self.ctx.bus.publish_raw(channels.SLAM_PARTICLES, particles_payload(utime, p, w))

    def _publish_map(self, _now: float) -> None:
        g = self.slam.grid
        if g is None or not self._map_dirty:
            return
        self.ctx.bus.publish(channels.SLAM_MAP, grid_to_msg(g, self.ctx.clock.now_utime()))
        self.counters["maps_published"] += 1
        self._map_dirty = self.slam.mode is SlamMode.LOCALIZE  # the fixed map is re-sent at the map rate

    def _publish_status(self, _now: float) -> None:
        msg = slam_status_t()
        msg.utime = self.ctx.clock.now_utime()
        msg.slam_mode = MBOT_ACTION_ONLY if self.slam.lost else self.slam.mode.mbot_mode
        msg.map_path = self.map_path or ""
        self.ctx.bus.publish(channels.SLAM_STATUS, msg)

    # ------------------------------------------------------------------ views

    def grid(self) -> OccupancyGrid | None:
        """A copy of the current map (None before the first scan in full SLAM)."""
        return None if self.slam.grid is None else self.slam.grid.copy()

    def mean_update_ms(self) -> float:
        return 1e3 * float(np.mean(self.update_s)) if self.update_s else math.nan

    @property
    def stats(self) -> dict[str, Any]:
        """Counters: scans received/used/skipped by reason, rays cleaned, updates, odometry rejects."""
        return {
            **self.pipeline.stats.as_dict(),
            "scans_skipped": self.pipeline.stats.scans_skipped,
            "scans_queued": len(self._queue),
            "updates": len(self.update_s),
            **dict(self.counters),
        }

    def summary(self) -> dict[str, Any]:
        """Counters, per-update timing (ms) and the filter's own counters, for a run's summary (with the
        back end on, its ``loop_closure`` entry too)."""
        out = {
            "mode": self.slam.mode.value,
            "particles": int(self.slam.particles.shape[0]),
            "update_time": timing_summary(np.asarray(self.update_s)),
            "stats": self.stats,
            "filter": self.slam.stats(),
        }
        if self.config.loop_closure is not None:
            out["loop_closure"] = self.loop_closure_summary()
        return out

    @property
    def hand_back(self) -> bool:
        """Whether the back end's corrections may go to the filter: the map they re-render must be the
        filter's own. So the filter's map was empty when the back end started (not a loaded or resumed
        map, which the nodes do not hold), and the filter has not been lost since (a lost episode takes
        back scans it had mapped, and a refuted verdict all it mapped since, while the back end keeps
        them as nodes: kidnapped at 30 s, ``explore --maze 1 --size 4x4 --seed 1 --kidnap-at 30`` handed
        back a 0.99 m correction onto them and ended 0.99 m from home, SLAM ATE 0.34 m against 0.003 m).
        Otherwise the graph goes on, and its solutions stay in it."""
        return (
            self._fresh_map
            and self._backend_slam is self.slam
            and self.slam.counters.lost_episodes == self._lost_at_start
        )

    @property
    def max_matches(self) -> int:
        """The back end's bound per update (``loop_closure_max_matches`` or the back end's default)."""
        from ..slam.backend import LIVE_MAX_MATCHES

        m = self.config.loop_closure_max_matches
        return LIVE_MAX_MATCHES if m is None else m

    def loop_closure_summary(self) -> dict[str, Any]:
        """The back end's summary (:meth:`LoopClosure.summary`; its ``optimize_time`` is the time per
        closure handed to the filter, re-render included), its time per update (``step_time``), the filter
        update and the back end together (``update_with_backend_time``), and the corrections' sizes."""
        out: dict[str, Any] = self.backend.summary() if self.backend is not None else {}
        j = np.asarray(self.jumps, dtype=np.float64).reshape(-1, 2)
        out.update(
            {
                "max_matches_per_update": self.max_matches,
                "hand_back": self.hand_back,
                "backlog": self.backend.backlog if self.backend is not None else 0,
                "step_time": timing_summary(np.asarray(self.backend_s)),
                "update_with_backend_time": timing_summary(np.asarray(self.with_backend_s)),
                "corrections_applied": int(j.shape[0]),
                "corrections_kept_in_graph": (
                    self.backend.stats.optimizations - self.backend.stats.corrections
                )
                if self.backend is not None
                else 0,
                "jumps_signalled": int(self.counters["jumps_signalled"]),
                "max_jump_m": float(j[:, 0].max()) if j.size else 0.0,
                "max_jump_rad": float(j[:, 1].max()) if j.size else 0.0,
            }
        )
        return out


__all__ = ["SlamNode", "SlamNodeConfig"]
