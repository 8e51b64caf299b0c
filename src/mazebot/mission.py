"""The main job: simulator, odometry, SLAM, planner, controller and exploration as nodes on one bus.

``mazebot explore`` builds a :class:`Mission` from an :class:`ExploreConfig` and runs it. In simulation
(the default) every node shares one lockstep clock on ``memq://``; the run is deterministic for a seed
and as fast as the CPU allows (``realtime`` paces it). With ``lcm_url`` the nodes run on that bus on
the wall clock, so any of them can live on a real robot instead (``sim=False`` when the robot is real).

Frames: the odometry is reset to the world's start pose at t = 0, so the SLAM map frame starts on the
world frame; what SLAM gets wrong afterwards is measured, not aligned away (``slam_error_m`` beside the
SE(2)-aligned ``slam_ate_m``).

Artifacts, written as they are made (see :mod:`mazebot.io.atomic`): ``run.log`` (every channel, flushed
per event; a big SLAM_MAP less often, :class:`MapLogThinning`), ``summary.json``, ``map.map`` and
``map.png`` (replaced atomically every ``snapshot_period_s`` of sim time, at least ``snapshot_wall_s`` of
wall time apart, and at the end, in every outcome).
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import channels as ch
from .errors import ConfigError
from .geometry import Pose2D, wrap_angle
from .grid import OccupancyGrid
from .io.atomic import atomic_write_json
from .io.mapfile import write_map
from .metrics import associate, ate_associated, coverage, map_accuracy
from .msgs import occupancy_grid_t, pose2D_t, sim_status_t
from .nodes.controller_node import ControllerNode, ControllerNodeConfig
from .nodes.convert import grid_from_msg
from .nodes.exploration_node import ExplorationNode, ExplorationNodeConfig
from .nodes.odometry_node import OdometryNode, OdometryNodeConfig
from .nodes.planner_node import PlannerNode, PlannerNodeConfig
from .nodes.sim_node import SimNode
from .nodes.slam_node import SlamNode, SlamNodeConfig
from .render import explore_figure
from .runner import Lockstep, NodeContext, WallLoop
from .sim.maze import PLANNER_CLEARANCE_M
from .sim.noise import NoiseProfile, default_profile
from .sim.simulator import SimConfig
from .sim.world import ESCAPE_MARGIN_M, World
from .slam.config import MBOT_LIDAR_STAMP_LATENCY_S, particles_problem
from .slam.poses import PoseBuffer

EXIT_COMPLETED = 0
EXIT_FAILED = 1

# summary.json's schema (docs/summary-json.md). 2: ``home_error_m`` became ``true_home_error_m`` (the
# simulator's final true pose) and the explorer's ``exploration.home_error_m`` became
# ``exploration.estimated_home_error_m`` (its own, SLAM, pose): two figures under one name.
SUMMARY_SCHEMA_VERSION = 2


@dataclass(frozen=True)
class FaultConfig:
    """Faults injected into a simulated run (all seeded through the run's seed).

    Attributes:
        lidar_dropout: extra fraction of lidar rays returned as 0 (no return), on top of the sensor's own.
        msg_loss: fraction of messages on the bus lost (every channel but TRUE_POSE and SIM_STATUS, which
            are the simulator's truth, and the odometry reset that aligns the frames at the start: not
            robot traffic).
        slip_std: wheel slip process std (fraction of travel lost, see ``sim.robot.BodyConfig``).
        gyro_bias_rad_s: z-gyro bias, rad/s (replaces the sim's default residual bias).
        kidnap_at_s: sim time at which the robot is teleported (None: never).
        kidnap_by: (dx, dy, dtheta) of the teleport in the robot's frame, metres and radians; a kidnap
            that would put the robot in a wall is shortened until it fits.
    """

    lidar_dropout: float = 0.0
    msg_loss: float = 0.0
    slip_std: float = 0.0
    gyro_bias_rad_s: float | None = None
    kidnap_at_s: float | None = None
    kidnap_by: tuple[float, float, float] = (0.0, 0.5, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("lidar_dropout", "msg_loss"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ConfigError(f"{name} must lie in [0, 1), got {v}")
        if not 0.0 <= self.slip_std < 1.0:
            raise ConfigError(f"slip must lie in [0, 1), got {self.slip_std}")

    @property
    def any(self) -> bool:
        return bool(
            self.lidar_dropout
            or self.msg_loss
            or self.slip_std
            or self.gyro_bias_rad_s is not None
            or self.kidnap_at_s is not None
        )


@dataclass(frozen=True)
class ExploreConfig:
    """One run of the main job.

    Attributes:
        world: the truth world (with its start pose).
        out_dir: where the artifacts go.
        escape: leave the maze through its exit once it is known.
        max_sim_s: watchdog on sim time: the run ends FAILED past it.
        seed: the run's seed (sim noise, particle filter).
        particles: particle count of the SLAM filter (None: SLAM's default).
        realtime: pace the lockstep clock to the wall clock. speed: then sim time runs this many times
            the wall clock (1: real time).
        view: serve the live viewer. port: its port (0: a free one). host: the address it binds.
        control: give the viewer's page robot controls (:mod:`mazebot.viewer.control`); the SLAM node
            then also takes MBot mode switches on MBOT_SYSTEM_RESET (:class:`~.nodes.mbot_slam.MbotSlamNode`),
            and the run does not end with the exploration: it goes on until Ctrl-C or ``max_sim_s``.
        hold_view: when the run ends, keep the page up showing its final state until
        :meth:`Mission.hold_viewer`
            returns (Ctrl-C).
        foxglove: serve a Foxglove WebSocket (:mod:`mazebot.viewer.foxglove_bridge`) on ``foxglove_port``.
        lcm_url: run on this bus on the wall clock instead of a lockstep memq:// bus.
        sim: run the simulator (False when the robot is real).
        progress: print a progress line to stderr.
        snapshot_period_s: how often summary.json and the maps are rewritten, sim seconds ...
        snapshot_wall_s: ... and at least this many wall seconds apart: a headless run goes 10-30x
            real time, and rewriting a building floor's map and summary every 10 sim-s cost a fifth of
            its time.
        faults: injected faults (on top of the noise profile).
        noise: the simulated robot's noise profile (None: the realistic default,
        ``sim/profiles/default.yaml``);
            recorded in summary.json.
    """

    world: World
    out_dir: Path
    escape: bool = False
    max_sim_s: float = 900.0
    seed: int = 0
    particles: int | None = None
    realtime: bool = False
    speed: float = 1.0
    view: bool = False
    port: int = 8765
    host: str = "127.0.0.1"
    control: bool = False
    hold_view: bool = False
    foxglove: bool = False
    foxglove_port: int = 8766
    lcm_url: str | None = None
    sim: bool = True
    progress: bool = True
    snapshot_period_s: float = 10.0
    snapshot_wall_s: float = 5.0
    faults: FaultConfig = field(default_factory=FaultConfig)
    noise: NoiseProfile | None = None
    controller: ControllerNodeConfig = field(default_factory=ControllerNodeConfig)
    exploration: ExplorationNodeConfig = field(default_factory=ExplorationNodeConfig)
    slam: SlamNodeConfig | None = None
    # Rays without a return clear the free space they cross up to this range (metres; 0: off): an exit
    # onto open space or the world's edge shows free cells beyond it though nothing is there to be seen
    # (issue 17). 2 m: the far side of a maze cell or two; SLAM scores no such ray (only returns weigh).
    clear_no_return_m: float = 2.0
    # The planner's robot radius when driving: the MBot's 0.1 m disc, plus half a 5 cm cell (obstacle
    # distances are measured between cell centres, and a wall face lies half a cell nearer), plus 2.5 cm
    # for tracking and SLAM error. The course checker's 0.1 m is a rule about cell centres, not a margin.
    # One value with the mazes' corridor check (sim.maze.PLANNER_CLEARANCE_M, 0.15 m).
    clearance_radius_m: float = PLANNER_CLEARANCE_M

    def __post_init__(self) -> None:
        if not self.max_sim_s > 0:
            raise ConfigError(f"max-sim-s must be positive, got {self.max_sim_s}")
        if not (self.clear_no_return_m >= 0 and math.isfinite(self.clear_no_return_m)):
            raise ConfigError(f"clear_no_return_m must be zero or more, got {self.clear_no_return_m}")
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise ConfigError(f"speed must be positive, got {self.speed}")
        if self.particles is not None and (why := particles_problem(self.particles)) is not None:
            raise ConfigError(why)


class MapLogThinning:
    """Which SLAM_MAP messages go into run.log: one at most every ``max(1 s, cells / cells_per_s)``.

    The SLAM publishes its map at 1 Hz (the MBot's rate); a maze's map (~50k cells) is logged as sent, but
    a building floor's (420k-1M cells) filled 1.5-3.9 GB an hour. At 100k cells per second of sim time the
    map takes at most ~360 MB an hour of log, a map every 4-10 s on a floor; the last one is always
    written (:meth:`Lockstep.record`), and map.map holds the final map whole.
    """

    def __init__(self, cells_per_s: float = 100_000.0) -> None:
        self.cells_per_s = cells_per_s
        self._last_utime: int | None = None

    def keep(self, channel: str, data: bytes, utime: int) -> bool:
        if channel != ch.SLAM_MAP:
            return True
        period_us = 1e6 * max(1.0, len(data) / self.cells_per_s)  # one byte per cell, plus a header
        if self._last_utime is not None and utime - self._last_utime < period_us - 1e3:
            return False
        self._last_utime = utime
        return True


class _Truth:
    """The evaluator: records truth and estimates from the bus (not robot software: it reads TRUE_POSE)."""

    def __init__(self, ctx: NodeContext) -> None:
        # Growing arrays, not lists: the summary scores the whole trajectory every few seconds, and turning
        # lists of an hour's poses into arrays each time took 170 ms (61 s of a floor run's 478).
        self.true = PoseBuffer()
        self.slam = PoseBuffer()
        self.map_msg: Any = None
        self.sim_status: Any = None
        ctx.bus.subscribe(ch.TRUE_POSE, pose2D_t, self._true)
        ctx.bus.subscribe(ch.SLAM_POSE, pose2D_t, self._slam)
        ctx.bus.subscribe(ch.SLAM_MAP, occupancy_grid_t, self._map)
        ctx.bus.subscribe(ch.SIM_STATUS, sim_status_t, self._status)

    def _true(self, _c: str, m: Any) -> None:
        self.true.append(m.utime * 1e-6, m.x, m.y, m.theta)

    def _slam(self, _c: str, m: Any) -> None:
        self.slam.append(m.utime * 1e-6, m.x, m.y, m.theta)

    def _map(self, _c: str, m: Any) -> None:
        self.map_msg = m

    def _status(self, _c: str, m: Any) -> None:
        self.sim_status = m

    @property
    def true_pose(self) -> Pose2D | None:
        if not len(self.true):
            return None
        x, y, th = self.true.poses[-1]
        return Pose2D(float(x), float(y), wrap_angle(float(th)))  # the buffer keeps theta unwrapped


class Mission:
    """Builds the nodes of one run and drives them to an end (see the module docstring)."""

    def __init__(self, config: ExploreConfig) -> None:
        self.config = config
        self.out = Path(config.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.world = config.world
        self.home = config.world.start
        self._wall0 = time.perf_counter()
        rng = np.random.SeedSequence(config.seed)
        sim_seed, slam_seed, fault_seed = (int(s.generate_state(1)[0]) for s in rng.spawn(3))
        self._fault_rng = np.random.default_rng(fault_seed)
        if config.lcm_url is None:
            self.loop: Lockstep | WallLoop = Lockstep(realtime=config.realtime, speed=config.speed)
        else:
            self.loop = WallLoop(config.lcm_url)
        ctx = self.loop.ctx
        self.ctx = ctx
        if isinstance(self.loop, Lockstep):
            self.loop.record(self.out / "run.log", keep=MapLogThinning().keep)
        self._install_message_loss()
        self.truth = _Truth(ctx)
        self.sim: SimNode | None = None
        if config.sim:
            self.sim = SimNode(ctx, self.world, self._sim_config(), sim_seed)
        self.odometry = OdometryNode(ctx, OdometryNodeConfig())
        slam_cfg = config.slam or SlamNodeConfig()
        # The SLAM map starts as the MBot's (10 m x 10 m round the start) on the world's cells, so the map
        # frame is the world frame, and grows as the robot sees more: on a building floor of 1000 x 1000
        # world cells it ended at 600 x 700, and the run went 15.6x real time instead of 12.6x (the same
        # machine, loaded), every whole-map step (planner, frontiers, map messages) the smaller for it.
        mapping = slam_cfg.slam.mapping
        grid = slam_cfg.grid or self.world.grid.spec.window(
            self.home.x, self.home.y, mapping.width_m, mapping.height_m
        )
        slam_cfg = replace(
            slam_cfg,
            grid=grid,
            seed=slam_seed,
            **({"particles": config.particles} if config.particles else {}),
        )
        # The SLAM knows its lidar's stamp latency as a calibrated constant of the robot: the simulated
        # robot's own (its profile), or the MBot driver's measured one for a real robot.
        latency = self._sim_config().lidar.stamp_latency_s if config.sim else MBOT_LIDAR_STAMP_LATENCY_S
        lidar = replace(
            slam_cfg.slam.lidar, no_return_clear_m=config.clear_no_return_m, stamp_latency_s=latency
        )
        slam_cfg = replace(slam_cfg, slam=replace(slam_cfg.slam, lidar=lidar))
        if config.control:
            from .nodes.mbot_slam import MbotSlamNode, MbotSlamOptions

            self.slam: SlamNode = MbotSlamNode(
                ctx,
                slam_cfg,
                MbotSlamOptions(),
                say=lambda s: print(f"slam: {s}", file=sys.stderr, flush=True),
            )
        else:
            self.slam = SlamNode(ctx, slam_cfg)
        exp_cfg = config.exploration
        explorer = replace(
            exp_cfg.explorer,
            escape=config.escape,
            escape_margin_m=ESCAPE_MARGIN_M,
            planner=replace(exp_cfg.explorer.planner, robot_radius_m=config.clearance_radius_m),
        )
        exp_cfg = replace(exp_cfg, explorer=explorer)
        # One planner configuration for both: targets the explorer judges reachable must be plannable.
        self.planner = PlannerNode(ctx, PlannerNodeConfig(planner=exp_cfg.explorer.planner))
        self.controller = ControllerNode(ctx, config.controller)
        self.exploration = ExplorationNode(ctx, exp_cfg)
        self.viewer: Any = None
        if config.view:
            from .viewer import start_live_viewer

            state, server, node = start_live_viewer(
                ctx, host=config.host, port=config.port, control=config.control, map_dir=self.out
            )
            self.viewer = (state, server, node)
            pace = (
                ""
                if not isinstance(self.loop, Lockstep)
                else (
                    "; the simulation runs in real time"
                    + (f" x{config.speed:g}" if config.speed != 1 else " (--speed X: X times the wall clock)")
                )
            )
            controls = (
                " with robot controls (the run goes on after exploration until Ctrl-C)"
                if config.control
                else ""
            )
            print(f"viewer: {server.url}{controls}{pace}", file=sys.stderr, flush=True)
        self.foxglove: Any = None
        if config.foxglove:
            from .viewer.foxglove_bridge import LiveFoxglove

            self.foxglove = LiveFoxglove(ctx, port=config.foxglove_port)
            print(f"foxglove: {self.foxglove.url}", file=sys.stderr, flush=True)
        # Put the odometry (and so the SLAM map frame) on the world frame at the start.
        reset = pose2D_t()
        reset.utime = ctx.clock.now_utime()
        reset.x, reset.y, reset.theta = self.home.x, self.home.y, self.home.theta
        ctx.bus.publish(ch.MBOT_ODOMETRY_RESET, reset)
        ctx.bus.drain()
        self._kidnapped = False
        self._last_snapshot_s = -math.inf
        self._last_snapshot_wall = -math.inf
        self.reason = ""
        self.interrupted = False

    # ------------------------------------------------------------------ set-up helpers

    @property
    def noise(self) -> NoiseProfile:
        """The noise profile of the simulated robot."""
        return default_profile() if self.config.noise is None else self.config.noise

    def _sim_config(self) -> SimConfig:
        c = self.noise.apply(SimConfig())
        f = self.config.faults
        if f.lidar_dropout:
            c = replace(
                c, lidar=replace(c.lidar, dropout_prob=min(0.99, c.lidar.dropout_prob + f.lidar_dropout))
            )
        if f.slip_std:
            c = replace(c, body=replace(c.body, slip_std=f.slip_std))
        if f.gyro_bias_rad_s is not None:
            c = replace(c, imu=replace(c.imu, gyro_bias_rad_s=f.gyro_bias_rad_s))
        return c

    def _install_message_loss(self) -> None:
        p = self.config.faults.msg_loss
        if not p:
            return
        rng = self._fault_rng
        # The odometry reset at t = 0 is the harness putting the map frame on the world frame, not robot
        # traffic: lost, it left SLAM's map right but rotated a quarter turn from the truth it is scored on
        # (summary slam_error_m 2 m, coverage 0.08 at 20 % loss, bench faults seed 8).
        keep = {ch.TRUE_POSE, ch.SIM_STATUS, ch.MBOT_ODOMETRY_RESET}
        self.loop.bus.set_drop_filter(lambda channel: channel not in keep and bool(rng.random() < p))

    # ------------------------------------------------------------------ running

    @property
    def done(self) -> bool:
        return self.exploration.done

    def _maybe_kidnap(self, t_s: float) -> None:
        f = self.config.faults
        if self._kidnapped or f.kidnap_at_s is None or t_s < f.kidnap_at_s or self.sim is None:
            return
        self._kidnapped = True
        self.sim.sim.kidnap(t_s, f.kidnap_by)

    def run(self) -> tuple[dict[str, Any], int]:
        """Run to the end; returns the summary and the exit code (0 completed, 1 failed).

        SIGINT (Ctrl-C) and SIGTERM ask the loop to stop between two events: the handler only sets a
        flag. A KeyboardInterrupt raised at an arbitrary point was not reliable: in runs with numba's
        cache cold (kernels compiling, inside bus callbacks, when the signal came) one was lost and the
        run went on to the end, and another ended the run without its final summary. A second signal
        raises KeyboardInterrupt, for a loop that does not come back.
        """
        cfg = self.config
        step_s = 1.0
        self._stop_signal: int | None = None

        def request_stop(signum: int, _frame: object) -> None:
            if self._stop_signal is not None:
                raise KeyboardInterrupt
            self._stop_signal = signum

        def stop() -> bool:
            # With robot controls the user is in charge: the run goes on after exploration ends (to drive
            # on by hand) until Ctrl-C or max_sim_s.
            return (self.done and not cfg.control) or self._stop_signal is not None

        old_term = signal.signal(signal.SIGTERM, request_stop)
        old_int = signal.signal(signal.SIGINT, request_stop)
        try:
            if isinstance(self.loop, Lockstep):
                t = 0.0
                while not stop() and t < cfg.max_sim_s:
                    t = self.loop.run_until(min(cfg.max_sim_s, t + step_s), stop=stop)
                    self._tick(t)
                if self.done:  # let the final status and the stop command go out and be logged
                    self.loop.run_until(t + 0.5)
            else:
                t0 = time.time()
                while not stop() and time.time() - t0 < cfg.max_sim_s:
                    self.loop.run(stop=stop, max_s=step_s)
                    self._tick(time.time() - t0)
            if self._stop_signal is not None and not self.done:
                self.interrupted = True
                self.reason = "interrupted"
            elif not self.done:
                self.reason = f"watchdog: {cfg.max_sim_s:g} s of sim time without finishing"
        except KeyboardInterrupt:
            self.interrupted = True
            self.reason = "interrupted"
        finally:
            signal.signal(signal.SIGTERM, old_term)
            signal.signal(signal.SIGINT, old_int)
        summary = self.write_artifacts(final=True)
        self.close(keep_viewer=cfg.hold_view and not self.interrupted, final_state=summary["final_state"])
        code = EXIT_COMPLETED if summary["final_state"] == "COMPLETED_EXPLORATION" else EXIT_FAILED
        return summary, code

    def _tick(self, t_s: float) -> None:
        self._maybe_kidnap(t_s)
        if self.viewer is not None:
            self._feed_viewer()
        cfg = self.config
        wall = time.perf_counter()
        if (t_s - self._last_snapshot_s >= cfg.snapshot_period_s
                and wall - self._last_snapshot_wall >= cfg.snapshot_wall_s):
            self._last_snapshot_s = t_s
            self._last_snapshot_wall = wall
            s = self.write_artifacts(final=False)
            if self.config.progress:
                self._progress(s)

    def _progress(self, s: dict[str, Any]) -> None:
        cov = s["coverage"]
        print(
            f"[explore] t={s['sim_time_s']:7.1f} s  {s['final_state']:<22} coverage={cov:5.3f}  "
            f"targets={len(s['exploration']['targets'])}  x{s['realtime_factor']:.1f} real time",
            file=sys.stderr,
            flush=True,
        )

    def _feed_viewer(self) -> None:
        state = self.viewer[0]
        ex = self.exploration.explorer
        spec = None if ex.grid is None else ex.grid.spec
        fronts = (
            []
            if spec is None
            else [np.column_stack(spec.cell_to_world(f.cells[:, 0], f.cells[:, 1])) for f in ex.frontiers]
        )
        target = None if ex.target is None else (ex.target.x, ex.target.y)
        state.update_frontiers(fronts, target)  # metres, both
        grid = self.slam_grid()
        nums: dict[str, Any] = {
            "sim_time_s": self.ctx.clock.now_s(),
            "pf_update_ms": self.slam.mean_update_ms(),
        }
        if grid is not None:
            nums["coverage"] = self._coverage(grid)
        st = self.truth.sim_status
        if st is not None:
            nums["collisions"] = int(st.collisions)
            nums["distance_m"] = float(st.distance_m)
        state.update_numbers(**nums)

    # ------------------------------------------------------------------ evaluation

    def slam_grid(self) -> OccupancyGrid | None:
        g = self.slam.grid()
        if g is not None:
            return g
        return None if self.truth.map_msg is None else grid_from_msg(self.truth.map_msg)

    def _inside(self) -> Any:
        return None if self.world.maze is None else ~self.world.outside_mask()

    def _coverage(self, grid: OccupancyGrid) -> float:
        return coverage(self.world.grid, grid, (self.home.x, self.home.y), self._inside())

    def summary(self) -> dict[str, Any]:
        now = self.ctx.clock.now_s()
        wall = time.perf_counter() - self._wall0
        grid = self.slam_grid()
        ex = self.exploration.summary()
        tp = self.truth.true_pose
        st = self.truth.sim_status
        slam_ate = slam_err = None
        tr, sl = self.truth.true, self.truth.slam
        if len(sl) >= 2 and len(tr) >= 2:
            try:
                e, r = associate(sl.t, sl.poses, tr.t, tr.poses)
                slam_ate = ate_associated(e, r).rmse_m
                slam_err = ate_associated(e, r, align=False).rmse_m
            except ValueError:
                pass
        final_state = ex["final_state"]
        if not self.done and (self.reason or self.interrupted):
            final_state = "FAILED_EXPLORATION"
        home_err = None if tp is None else self.home.distance(tp)
        reason = self.reason or ex.get("reason") or ""
        escaped = bool(st.escaped) if st is not None else bool(ex.get("escaped"))
        depth = None if tp is None else self.world.escape_depth_m(tp.x, tp.y)
        if ex.get("escaped") and not escaped and st is not None and self.done:
            # One definition of "out" for the explorer and the truth: the headline must not claim more.
            final_state = "FAILED_EXPLORATION"
            reason = (
                f"the explorer stopped as escaped ({reason}), but in truth the robot is "
                f"{0.0 if depth is None else depth:.2f} m past the maze's outer boundary "
                f"(out means {ESCAPE_MARGIN_M:g} m)"
            )
        completed = final_state == "COMPLETED_EXPLORATION"
        return {
            "schema_version": SUMMARY_SCHEMA_VERSION,  # of summary.json: docs/summary-json.md
            "final_state": final_state,
            "reason": reason,
            "in_progress": not (self.done or self.reason or self.interrupted),
            "interrupted": self.interrupted,
            "returned_home": bool(completed and not self.config.escape and home_err is not None),
            "true_home_error_m": home_err,
            "escape": self.config.escape,
            "escaped": escaped,
            "escape_depth_m": depth,
            "coverage": 0.0 if grid is None else self._coverage(grid),
            "map_accuracy": 0.0 if grid is None else map_accuracy(self.world.grid, grid),
            "collisions": int(st.collisions) if st is not None else 0,
            "sim_time_s": now,
            "wall_time_s": wall,
            "realtime_factor": now / wall if wall > 0 else 0.0,
            "distance_m": float(st.distance_m) if st is not None else 0.0,
            "slam_ate_m": slam_ate,
            "slam_error_m": slam_err,
            "world": self.world.name,
            "maze": None
            if self.world.maze is None
            else {
                "seed": self.world.maze.seed,
                "cols": self.world.maze.cols,
                "rows": self.world.maze.rows,
                "cell_m": self.world.maze.cell_m,
                "exit": self.world.maze.exit_cell is not None,
            },
            "home": [self.home.x, self.home.y, self.home.theta],
            "final_true_pose": None if tp is None else [tp.x, tp.y, tp.theta],
            "seed": self.config.seed,
            "faults": {k: v for k, v in self.config.faults.__dict__.items()},
            "noise": self.noise.as_dict() if self.config.sim else None,
            "slam": self.slam.summary(),
            "exploration": ex,
            "bus": {
                "published": dict(self.loop.bus.published),
                "decode_errors": dict(self.loop.bus.decode_errors),
            },
        }

    def write_artifacts(self, final: bool) -> dict[str, Any]:
        s = self.summary()
        grid = self.slam_grid()
        if grid is not None:
            write_map(self.out / "map.map", grid)
            if final or self.config.view:
                self.render_png(grid, s)
        atomic_write_json(self.out / "summary.json", s)
        return s

    def render_png(self, grid: OccupancyGrid, s: dict[str, Any]) -> None:
        explore_figure(
            self.out / "map.png",
            self.world,
            grid,
            self.truth.true.poses,
            self.truth.slam.poses,
            s,
        )

    def close(self, keep_viewer: bool = False, final_state: str = "") -> None:
        """Stop everything; with ``keep_viewer`` the page stays up showing the end (see
        :meth:`hold_viewer`)."""
        if self.viewer is not None:
            state, server, _ = self.viewer
            if keep_viewer:
                if server.commander is not None:
                    server.commander.end("the run has ended: the robot takes no more commands")
                state.update_run_ended(f"run ended: {final_state}" if final_state else "run ended")
            else:
                self._close_viewer()
        if self.foxglove is not None:
            self.foxglove.close()
            self.foxglove = None
        if isinstance(self.loop, Lockstep):
            self.loop.close()

    def _close_viewer(self) -> None:
        if self.viewer is not None:
            _, server, node = self.viewer
            server.stop()
            node.close()
            self.viewer = None

    def hold_viewer(self) -> None:
        """Keep a page kept by ``hold_view`` up until Ctrl-C (or its server stops), then close it."""
        if self.viewer is None:
            return
        server = self.viewer[1]
        print(f"viewer: {server.url} keeps the final state; Ctrl-C to close it", file=sys.stderr, flush=True)
        try:
            while server.running:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            self._close_viewer()


def run_explore(config: ExploreConfig) -> tuple[dict[str, Any], int]:
    """Build and run one mission; the summary is written in every outcome."""
    return Mission(config).run()


__all__ = [
    "EXIT_COMPLETED",
    "EXIT_FAILED",
    "SUMMARY_SCHEMA_VERSION",
    "ExploreConfig",
    "FaultConfig",
    "Mission",
    "run_explore",
]
