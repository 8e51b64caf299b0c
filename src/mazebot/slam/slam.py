"""The SLAM filter: one class, three modes (map with known poses, localize on a given map, full SLAM).

Per scan, :meth:`Slam.update` takes the odometry pose at the scan's reference time and the deskewed
scan (:class:`~mazebot.slam.scan.LocalScan`), and returns the pose estimate at that time:

- **map**: the given pose is the truth; the scan is traced into the grid.
- **localize**: particles move by the RTR action model, are weighted by the sensor model on the fixed
  map, and are resampled by low-variance resampling when the ESS falls below N/2. Without a start pose
  the particles are spread over the map's free cells (global localization, with
  ``localize.global_particles`` until the cloud has converged, then ``filter.particles``). Recovery:
  augmented MCL (Probabilistic Robotics Table 8.3: random particles with probability
  ``max(0, 1 − w_fast/w_slow)``), and a fresh global start after several scans that fit the map badly.
- **full**: as localize, on a single shared map that grows with the run and is updated after
  weighting with the estimated pose (the MBot's and the seed's design, not one map per particle); the
  likelihood field is refreshed locally around cells whose occupancy flipped.

The estimate is the weighted mean (circular mean for theta), optionally refined against the map
(:mod:`~mazebot.slam.refine`); with ``refine.shift_particles`` the cloud follows the correction.

The state is held by small pieces, each testable alone: :mod:`.particles` (the particle set),
:mod:`.search_window` (the scans of the last metres and the global searches over them), :mod:`.lost`
(the kidnap test), :mod:`.recovery` (localize mode's fit tracking, full SLAM's relocalization) and
:mod:`.stats` (counters and the typed summary).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..checks import grid_too_large
from ..errors import ConfigError
from ..geometry import compose, relative, wrap_angle
from ..grid import GridSpec, OccupancyGrid
from . import action_model
from .config import SensorModelKind, SlamConfig, SlamMode
from .global_search import SearchResult
from .lost import KidnapTest, lost_level
from .mapping import centered_spec, extend_hits, grown_spec, regrid, update_map
from .particle_filter import (
    effective_sample_size,
    low_variance_resample,
    normalized_weights,
    spread,
    weighted_mean_pose,
)
from .particles import ParticleSet
from .recovery import FitTracker, VerdictCheck, VerifyConfig, relocalize
from .refine import correlative_search, inlier_fraction, known_inlier_fraction, refine_pose
from .scan import LocalScan, subsample_indices
from .search_window import SearchWindow, same_place
from .sensor_model import LikelihoodField, SensorModel
from .stats import PHASES, SlamCounters, SlamStats

FloatArray = NDArray[np.float64]

__all__ = ["PHASES", "Slam", "SlamStats", "UpdateResult", "warmup"]


class _Laps:
    """Adds the wall time since the last lap to a phase of ``seconds``."""

    def __init__(self, seconds: dict[str, float]) -> None:
        self.seconds = seconds
        self.t = time.perf_counter()

    def lap(self, phase: str) -> None:
        t = time.perf_counter()
        self.seconds[phase] += t - self.t
        self.t = t


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """The outcome of one :meth:`Slam.update`.

    Attributes:
        t_s: the scan's reference time (s).
        pose: the estimate (3,) at ``t_s``: x, y metres, theta radians.
        filtered: the filter ran (False when the motion since the last update was below threshold).
        refined: the scan-to-map refinement was accepted.
        resampled: the particles were resampled.
        ess: effective sample size after weighting (N when not filtered).
        spread_m: weighted position std of the particles (m).
        spread_rad: circular heading std of the particles (rad).
        converged: localize mode: the cloud is concentrated (see LocalizeConfig).
        mean_beam_loglik: the best particle's mean per-beam log-likelihood before refinement (0 is a
            perfect fit, ``log p_floor`` nothing fits); NaN when the filter did not run.
        seconds: wall time per phase (predict, weight, refine, resample, map, field).
    """

    t_s: float
    pose: FloatArray
    filtered: bool
    refined: bool
    resampled: bool
    ess: float
    spread_m: float
    spread_rad: float
    converged: bool
    mean_beam_loglik: float
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def filter_seconds(self) -> float:
        """Wall time of the particle-filter part (predict + weight + resample), seconds."""
        return sum(self.seconds.get(k, 0.0) for k in ("predict", "weight", "resample"))

    @property
    def total_seconds(self) -> float:
        return sum(self.seconds.values())


def warmup() -> None:
    """Compile (or load from numba's cache) every SLAM kernel on tiny inputs, so timings exclude it."""
    from ..grid import GridSpec
    from .config import RefineConfig, SensorModelConfig
    from .mapping import trace_rays
    from .scan import local_scan_from_points

    spec = GridSpec(-1.0, -1.0, 0.1, 20, 20)
    grid = OccupancyGrid.empty(spec)
    o = np.zeros((4, 2))
    e = np.array([[0.5, 0.0], [0.0, 0.5], [-0.5, 0.0], [0.0, -0.5]])
    h = np.ones(4, dtype=bool)
    trace_rays(grid.cells, spec, np.zeros(3), o, e, h, 3, 1, 5.0)
    for kind in SensorModelKind:
        sc = SensorModelConfig(kind=kind)
        fld = LikelihoodField(grid, sc)
        SensorModel(sc).loglik(np.zeros((2, 3)), o, e, fld, grid)
    fld = LikelihoodField(grid, SensorModelConfig())
    refine_pose(np.zeros(3), np.repeat(e, 6, axis=0), fld, RefineConfig(min_inliers=1))
    inlier_fraction(np.zeros(3), e, fld, 0.1)
    correlative_search(np.zeros(3), e, fld, half_xy_m=0.1, step_xy_m=0.1, half_th_rad=0.1, step_th_rad=0.1)
    known_inlier_fraction(np.zeros(3), o, e, fld, grid.cells, 0.1, 0.3)
    local_scan_from_points(0.0, np.repeat(e, 3, axis=0))  # the surface-normals kernel


class Slam:
    """Particle-filter SLAM on an int8 log-odds grid.

    The state lives in small pieces: the particle set (:class:`~.particles.ParticleSet`), the
    global-search window (:class:`~.search_window.SearchWindow`), the kidnap test (:mod:`.lost`), the
    localize mode's fit tracking (:mod:`.recovery`) and the counters (:mod:`.stats`); this class runs
    the phases of an update over them.

    Args:
        config: the whole configuration (its ``mode`` chooses the mode).
        rng: the random generator (seeded by the caller).
        grid: the map: required for localize, optional start map for full SLAM and map modes
            (default: ``mapping.width_m`` x ``height_m`` centred on the first pose). Copied.
        initial_pose: start pose (3,). Localize: None means global initialisation. Full SLAM: None
            means the first odometry pose (the map frame is the odometry frame at the start).
    """

    def __init__(
        self,
        config: SlamConfig,
        *,
        rng: np.random.Generator,
        grid: OccupancyGrid | None = None,
        initial_pose: ArrayLike | None = None,
    ) -> None:
        self.cfg = config
        self.mode = config.mode
        self.rng = rng
        if self.mode is SlamMode.LOCALIZE and grid is None:
            raise ConfigError("localization mode needs a map")
        self.grid: OccupancyGrid | None = grid.copy() if grid is not None else None
        # Obstacles of the sensor model: a given map's rule in localize mode, the MBot's (> 0) otherwise.
        occupied_above = config.localize.map_occupied_above if self.mode is SlamMode.LOCALIZE else 0
        self.field: LikelihoodField | None = None
        if self.grid is not None and self.mode is not SlamMode.MAP:
            self.field = LikelihoodField(self.grid, config.sensor, occupied_min=occupied_above)
        self.sensor = SensorModel(config.sensor)
        self.initial_pose = (
            None if initial_pose is None else np.asarray(initial_pose, dtype=np.float64).reshape(3)
        )
        self.cloud = ParticleSet()
        self.pose = np.zeros(3) if self.initial_pose is None else self.initial_pose.copy()
        self._odom_prev: FloatArray | None = None
        self._pose_at_prev = self.pose.copy()
        self.counters = SlamCounters()
        self.converged = False
        self.global_init = False
        self.window = SearchWindow(config.localize, config.sensor, occupied_above)
        self.kidnap = KidnapTest(config.refine, config.sensor)
        self.fit = FitTracker(config)
        self._lost_scans = 0  # full SLAM: scans of the current lost episode (0: not lost)
        # full SLAM: (spec, cell box, its cells before) of the last mapped scan (see _undo_last_scan)
        self._undo: tuple[GridSpec, tuple[int, int, int, int], NDArray[np.int8]] | None = None
        self.verify = VerdictCheck(VerifyConfig(), config.sensor)  # full SLAM: the last episode's end

    # ------------------------------------------------------------------ views (the public API)

    @property
    def particles(self) -> FloatArray:
        """Particle poses (N, 3)."""
        return self.cloud.poses

    @property
    def log_w(self) -> FloatArray:
        return self.cloud.log_w

    @property
    def weights(self) -> FloatArray:
        """Normalized particle weights (N,)."""
        return self.cloud.weights

    @property
    def lost(self) -> bool:
        """Full SLAM: in a lost episode (scans not mapped, the pose held on odometry; see _check_lost)."""
        return self.mode is SlamMode.FULL and self._lost_scans > 0

    @property
    def phase_seconds(self) -> dict[str, float]:
        """Wall time per phase over the run (s)."""
        return self.counters.phase_seconds

    @property
    def last_search(self) -> SearchResult | None:
        return self.window.last

    @property
    def search_runs(self) -> int:
        return self.window.runs

    @property
    def relocalizations(self) -> int:
        return self.counters.relocalizations

    @property
    def jumps(self) -> int:
        """Updates where the pose did not follow from the last one by tracking: relocalisations, correlative
        searches accepted (a jump of up to the search window onto the map) and lost episodes begun. The
        back end weakens its edge across one (:meth:`~mazebot.slam.backend.LoopClosure.add`): such a step
        re-aligns the pose to the map instead of measuring the motion."""
        c = self.counters
        return c.relocalizations + c.search_accepted + c.lost_episodes

    @property
    def converged_at(self) -> int | None:
        """Update count when the cloud last (re)converged."""
        return self.counters.converged_at

    @property
    def first_converged_at(self) -> int | None:
        return self.counters.first_converged_at

    @property
    def updates(self) -> int:
        return self.counters.updates

    def statistics(self) -> SlamStats:
        """The counters, typed."""
        return SlamStats.of(
            self.mode.value,
            self.counters,
            global_searches=self.window.runs,
            converged=self.converged,
            particles=self.cloud.n,
        )

    def stats(self) -> dict[str, object]:
        """Counters for summaries (``statistics().as_dict()``)."""
        return self.statistics().as_dict()

    # ------------------------------------------------------------------ set-up

    def _free_cell_poses(self, n: int) -> FloatArray:
        assert self.grid is not None
        g = self.grid
        free = np.flatnonzero(g.cells.reshape(-1) < self.cfg.localize.free_max_odds)
        if free.size == 0:
            raise ConfigError("the map has no free cells to spread particles over")
        pick = free[self.rng.integers(0, free.size, size=n)]
        iy, ix = np.divmod(pick, g.spec.width)
        res = g.spec.meters_per_cell
        out = np.empty((n, 3))
        out[:, 0] = g.spec.origin_x + (ix + self.rng.random(n)) * res
        out[:, 1] = g.spec.origin_y + (iy + self.rng.random(n)) * res
        out[:, 2] = self.rng.uniform(-math.pi, math.pi, size=n)
        return out

    def _init_particles(self, pose: FloatArray | None) -> None:
        fc = self.cfg.filter
        n = fc.particles
        if pose is None:
            self.cloud.reset(self._free_cell_poses(max(n, self.cfg.localize.global_particles)))
            self.global_init = True
            self.window.clear()
            self.converged = False
            return
        poses = np.repeat(pose.reshape(1, 3), n, axis=0)
        if fc.init_std_xy_m > 0 or fc.init_std_theta_rad > 0:
            poses[:, :2] += self.rng.normal(0.0, fc.init_std_xy_m, size=(n, 2))
            poses[:, 2] = wrap_angle(poses[:, 2] + self.rng.normal(0.0, fc.init_std_theta_rad, n))
        self.cloud.reset(poses)
        self.global_init = False

    def _ensure_grid(self, pose: FloatArray, scan: LocalScan) -> None:
        """Create the grid at the first pose, or grow it so that this scan's rays fit."""
        mc = self.cfg.mapping
        if self.grid is None:
            self.grid = OccupancyGrid.empty(centered_spec(mc, float(pose[0]), float(pose[1])))
            if self.mode is not SlamMode.MAP:
                self.field = LikelihoodField(self.grid, self.cfg.sensor)
        if not mc.grow or scan.n == 0:
            return
        c, s = math.cos(pose[2]), math.sin(pose[2])
        e = scan.ends
        rng = np.hypot(e[:, 0] - scan.origins[:, 0], e[:, 1] - scan.origins[:, 1])
        f = np.minimum(1.0, mc.max_range_m / np.maximum(rng, 1e-12))
        lx = scan.origins[:, 0] + (e[:, 0] - scan.origins[:, 0]) * f
        ly = scan.origins[:, 1] + (e[:, 1] - scan.origins[:, 1]) * f
        wx = pose[0] + c * lx - s * ly
        wy = pose[1] + s * lx + c * ly
        margin = self.cfg.sensor.max_dist_m + 2 * mc.meters_per_cell
        spec = grown_spec(
            self.grid.spec,
            float(min(wx.min(), pose[0])) - margin,
            float(max(wx.max(), pose[0])) + margin,
            float(min(wy.min(), pose[1])) - margin,
            float(max(wy.max(), pose[1])) + margin,
            mc.grow_step_m,
        )
        if spec is not None and grid_too_large(spec.width, spec.height) is not None:
            # At mazebot's grid cap the map stops growing (rays past its edge are not mapped) rather than
            # take the memory a runaway pose would ask for; counted, so a summary shows it.
            self.counters.map_grow_refused += 1
            return
        if spec is not None:
            self.grid = regrid(self.grid, spec)
            self.counters.map_grows += 1
            if self.field is not None:
                self.field.rebuild(self.grid)

    # ------------------------------------------------------------------ the update

    def _integrate(
        self, pose: FloatArray, scan: LocalScan, seconds: dict[str, float], odom: FloatArray | None = None
    ) -> None:
        """Trace ``scan`` into the map at ``pose``; full SLAM keeps it (at odometry ``odom``) as the kidnap
        test's reference."""
        laps = _Laps(seconds)
        if odom is not None:
            self.kidnap.scans.mapped(scan, odom)
        self._ensure_grid(pose, scan)
        assert self.grid is not None
        if odom is not None and self.mode is SlamMode.FULL and self.cfg.refine.relocalize:
            self._keep_undo(pose)
        up = update_map(self.grid, pose, scan, self.cfg.mapping)
        laps.lap("map")
        if self.field is not None:
            self.field.apply(self.grid, up)
        laps.lap("field")

    def _keep_undo(self, pose: FloatArray) -> None:
        """Keep the cells the scan about to be mapped at ``pose`` can touch (within the mapping range)."""
        assert self.grid is not None
        sp = self.grid.spec
        r = self.cfg.mapping.max_range_m + 2 * sp.meters_per_cell
        ix0, iy0 = sp.world_to_cell_scalar(pose[0] - r, pose[1] - r)
        ix1, iy1 = sp.world_to_cell_scalar(pose[0] + r, pose[1] + r)
        ix0, iy0 = max(ix0, 0), max(iy0, 0)
        ix1, iy1 = min(ix1, sp.width - 1), min(iy1, sp.height - 1)
        box = (ix0, iy0, ix1, iy1)
        self._undo = (sp, box, self.grid.cells[iy0 : iy1 + 1, ix0 : ix1 + 1].copy())

    def _undo_last_scan(self) -> None:
        """A kidnap was found: take the last mapped scan out of the map again. It was swept partly after
        the jump when the jump came within its revolution and the scan still passed the kidnap test (half
        of it fits): mapped at the old pose, its rays laid faint free cells across walls and hits in free
        space (replayed, maze 9: a fan of such cells made the right verdict fit the old map at 0.74)."""
        undo, self._undo = self._undo, None
        if undo is None or self.grid is None or undo[0] != self.grid.spec:
            return  # nothing kept, or the grid has grown since
        _, (ix0, iy0, ix1, iy1), cells = undo
        self.grid.cells[iy0 : iy1 + 1, ix0 : ix1 + 1] = cells
        if self.field is not None:
            self.field.update_box(self.grid, (ix0, iy0, ix1, iy1))
        self.counters.scans_undone += 1

    def _beams(self, scan: LocalScan, k: int) -> tuple[FloatArray, FloatArray]:
        """Subsampled returned beams, endpoints moved as the mapping moves its hits (``extend_hits``), so
        that a beam is scored against the cell the map would mark for it."""
        hit = np.flatnonzero(scan.hit)
        idx = hit[subsample_indices(hit.size, k)]
        o = np.ascontiguousarray(scan.origins[idx])
        assert self.grid is not None
        cells = (
            self.cfg.localize.map_surface_cells
            if self.mode is SlamMode.LOCALIZE
            else self.cfg.mapping.hit_offset_cells
        )
        e = extend_hits(
            scan.ends[idx],
            np.ones(idx.size, dtype=np.bool_),
            cells * self.grid.spec.meters_per_cell,
            scan.normals[idx],
        )
        return o, np.ascontiguousarray(e)

    def _set_pose(self, pose: FloatArray) -> None:
        self.pose = pose
        self._pose_at_prev = pose.copy()

    def update(self, odom_pose: ArrayLike, scan: LocalScan) -> UpdateResult:
        """Process one scan.

        Args:
            odom_pose: odometry pose (3,) at ``scan.t_s`` (map mode: the known pose).
            scan: the deskewed scan in the robot frame at ``scan.t_s``.

        Returns:
            The estimate at ``scan.t_s`` and what the update did.
        """
        odom = np.asarray(odom_pose, dtype=np.float64).reshape(3)
        if not np.isfinite(odom).all():
            raise ValueError(f"odometry pose must be finite, got {odom}")
        seconds = dict.fromkeys(PHASES, 0.0)
        self.counters.updates += 1
        if self.mode is SlamMode.MAP:
            self.pose = odom.copy()
            self._integrate(self.pose, scan, seconds)
            return self._result(scan.t_s, False, False, False, float(self.cloud.n), math.nan, seconds)
        if self._odom_prev is None:
            return self._first(odom, scan, seconds)
        if action_model.is_motion_small(self._odom_prev, odom, self.cfg.action):
            pose = compose(self._pose_at_prev, relative(self._odom_prev, odom))
            if self.mode is SlamMode.FULL and (self.lost or self._suspect(pose, scan)):
                # Every scan of a lost episode goes to the search: the controller holds the robot still
                # while SLAM is lost, so waiting for motion would never end the episode. And a scan that
                # no longer fits although the odometry says the robot stood still (a robot picked up at
                # rest) gets the whole update, with the lost test, instead of being mapped.
                return self._filter(odom, scan, seconds, predict=True)
            if self.mode is SlamMode.FULL:
                self._integrate(pose, scan, seconds, odom)
            self.pose = pose
            return self._result(scan.t_s, False, False, False, float(self.cloud.n), math.nan, seconds)
        return self._filter(odom, scan, seconds, predict=True)

    def _suspect(self, pose: FloatArray, scan: LocalScan) -> bool:
        """Full SLAM: too few of the scan's endpoints fit the map at ``pose`` (the lost test's fit half)."""
        rc = self.cfg.refine
        if not rc.relocalize or self.field is None or self.grid is None:
            return False
        origins, ends = self._beams(scan, rc.beams)
        return self.kidnap.suspect(pose, origins, ends, self.field, self.grid)

    def _first(self, odom: FloatArray, scan: LocalScan, seconds: dict[str, float]) -> UpdateResult:
        """The first scan: full SLAM maps it at the start pose; localize weights the initial cloud on it."""
        start = self.initial_pose
        if self.mode is SlamMode.FULL:
            start = odom.copy() if start is None else start
            self._ensure_grid(start, scan)
        self._init_particles(start)
        self._odom_prev = odom.copy()
        if self.mode is not SlamMode.FULL:
            return self._filter(odom, scan, seconds, predict=False)
        assert start is not None
        self._set_pose(start.copy())
        self._integrate(self.pose, scan, seconds, odom)
        return self._result(scan.t_s, False, False, False, float(self.cloud.n), math.nan, seconds)

    def _filter(
        self, odom: FloatArray, scan: LocalScan, seconds: dict[str, float], *, predict: bool
    ) -> UpdateResult:
        """One filter update, in phases: predict, weight, refine (and the lost test), resample, map."""
        laps = _Laps(seconds)
        origins, ends = self._predict(odom, scan, predict)
        laps.lap("predict")
        ll, w, ess, pose = self._weight(origins, ends)
        laps.lap("weight")
        m = ends.shape[0]
        pose, refined, beams = self._refine(scan, pose, w, m, ends)
        pose, relocated, lost_scan = self._check_lost(odom, scan, pose, beams)
        laps.lap("refine")
        localize = self.mode is SlamMode.LOCALIZE
        if localize:
            self.fit.update(ll, w, m, self.converged)
        self._set_pose(pose)
        inject = self.fit.injection_fraction(self.converged) if localize else 0.0
        n_target = self.cloud.n
        if localize and self.global_init and not self.converged:
            w, ess, n_target = self._global_start(odom, scan, w, ess)
        resampled = self._resample(w, ess, n_target, inject)
        laps.lap("resample")
        if localize:
            self._localize_recovery()
        if self.mode is SlamMode.FULL and not lost_scan:
            self._integrate(pose, scan, seconds, odom)
        mean_ll = float(ll.max()) / m if m else math.nan
        return self._result(scan.t_s, True, refined or relocated, resampled, ess, mean_ll, seconds)

    def _predict(self, odom: FloatArray, scan: LocalScan, predict: bool) -> tuple[FloatArray, FloatArray]:
        """Move the particles by the action model; returns the beams (origins, ends) the filter scores."""
        assert self._odom_prev is not None
        if predict:
            self.cloud.poses = action_model.sample(
                self.cloud.poses, self._odom_prev, odom, self.cfg.action, self.rng
            )
        self._odom_prev = odom.copy()
        return self._beams(scan, self.cfg.sensor.beams)

    def _weight(
        self, origins: FloatArray, ends: FloatArray
    ) -> tuple[FloatArray, FloatArray, float, FloatArray]:
        """Weight the particles by the scan: (log-likelihoods, weights, ESS, weighted mean pose)."""
        if ends.shape[0]:
            ll = self.sensor.loglik(self.cloud.poses, origins, ends, self.field, self.grid)
            self.cloud.log_w = self.cloud.log_w + ll / self.cfg.sensor.beam_correlation
        else:
            ll = np.zeros(self.cloud.n)
        w = normalized_weights(self.cloud.log_w)
        self.counters.filter_updates += 1
        return ll, w, effective_sample_size(w), weighted_mean_pose(self.cloud.poses, w)

    def _refine(
        self, scan: LocalScan, pose: FloatArray, w: FloatArray, m: int, ends: FloatArray
    ) -> tuple[FloatArray, bool, tuple[FloatArray, FloatArray] | None]:
        """Scan-to-map refinement of the mean, then a correlative search when the scan still fits badly.

        Returns (pose, refined, the refinement's beams or None when it did not run; the lost test reuses
        them)."""
        cfg = self.cfg
        localize = self.mode is SlamMode.LOCALIZE
        if (
            not cfg.refine.enabled
            or self.field is None
            or cfg.sensor.kind is not SensorModelKind.LIKELIHOOD_FIELD
            or (localize and not self.converged)
        ):
            return pose, False, None
        beams = self._beams(scan, cfg.refine.beams)
        rends = beams[1]
        prior = None
        if cfg.refine.prior or (localize and cfg.localize.refine_prior):
            prior = self.cloud.covariance(w, pose, cfg.refine.prior_floor_xy_m, cfg.refine.prior_floor_rad)
        # The scan's weight in the filter: beams / beam_correlation independent measurements.
        per = max(1.0, rends.shape[0] * cfg.sensor.beam_correlation / max(1, m))
        res = refine_pose(pose, rends, self.field, cfg.refine, prior_cov=prior, beams_per_measurement=per)
        refined = res.accepted
        if res.accepted:
            self.counters.refinements += 1
            if cfg.refine.shift_particles:  # the cloud follows the correction (its mean lands on the pose)
                self.cloud.move(pose, res.pose)
            pose = res.pose
        else:
            self.counters.refine_rejected += 1
        if cfg.refine.search:
            found = self._search_nearby(pose, ends, rends)
            if found is not None:
                self.cloud.move(pose, found)
                pose, refined = found, True
        return pose, refined, beams

    def _search_nearby(self, pose: FloatArray, ends: FloatArray, rends: FloatArray) -> FloatArray | None:
        """When few endpoints fit at ``pose``, search a window around it (RefineConfig.search); returns
        a pose that fits by ``search_min_gain`` better, else None."""
        rc = self.cfg.refine
        assert self.field is not None
        thr = 2.0 * self.cfg.sensor.sigma_hit_m
        frac = inlier_fraction(pose, rends, self.field, thr)
        if frac >= rc.search_below_inliers:
            return None
        self.counters.searches += 1
        cand, _ = correlative_search(
            pose,
            ends,
            self.field,
            half_xy_m=rc.search_half_xy_m,
            step_xy_m=rc.search_step_xy_m,
            half_th_rad=rc.search_half_rad,
            step_th_rad=rc.search_step_rad,
        )
        polished = refine_pose(cand, rends, self.field, rc)
        cand = polished.pose if polished.accepted else cand
        if inlier_fraction(cand, rends, self.field, thr) < frac + rc.search_min_gain:
            return None
        self.counters.search_accepted += 1
        return cand

    def _check_lost(
        self, odom: FloatArray, scan: LocalScan, pose: FloatArray, beams: tuple[FloatArray, FloatArray] | None
    ) -> tuple[FloatArray, bool, bool]:
        """Full SLAM: start, continue or end a lost episode. Returns (pose, relocalized, lost: do not map
        this scan)."""
        rc = self.cfg.refine
        if self.mode is not SlamMode.FULL or not rc.relocalize or self.field is None or self.grid is None:
            return pose, False, False
        reopened = False
        if not self.lost:
            jorig, jends = beams if beams is not None else self._beams(scan, rc.beams)
            kidnapped = self.kidnap.kidnapped(pose, odom, scan, jorig, jends, self.field, self.grid)
            if self.verify.active and not kidnapped:
                reopened = self._verify(pose, odom, jorig, jends)
            if not (kidnapped or reopened):
                return pose, False, False
            if kidnapped:
                self.verify.stop()  # a new kidnap: the last episode's check no longer applies
        # Lost, or still lost: a scan that fits again at the held pose may fit a wrong place (a maze's
        # walls are on a grid); only the search's verdict ends the episode.
        self.counters.scans_not_mapped += 1
        self._lost_scans += 1
        if self._lost_scans == 1:
            # A new episode. Its first scan is not searched: it was likely swept partly before the jump
            # and partly after (a revolution lasts 0.125 s), and such a blend fits a mirror place of a
            # maze better than the true one (bench faults, maze 4: a verdict 1 m off, half a turn).
            if not reopened:
                self._undo_last_scan()
            self.window.clear()
            self.window.forget_map()  # the map changed since the last episode
            self.counters.lost_episodes += 1
            return pose, False, True
        search_ends = self._beams(scan, self.cfg.localize.search_beams)[1]
        verdict = relocalize(
            self.window,
            odom,
            search_ends,
            pose,
            self.grid,
            self.field,
            self.cfg,
            self.verify.refuted_now(odom),
        )
        if verdict is None:
            if self._lost_scans < rc.relocalize_max_scans:
                return pose, False, True
            self.counters.lost_gave_up += 1
            self._end_episode(odom)  # no verdict: map at the held pose again
            return pose, False, False
        if not same_place(verdict, pose):
            self.counters.relocalizations += 1  # elsewhere: jump (else the held pose was right)
        self.cloud.move(pose, verdict)
        self._end_episode(odom)
        return verdict, True, False

    def _end_episode(self, odom: FloatArray) -> None:
        """Mapping resumes at the episode's verdict (or held pose): check it on the scans that follow."""
        self.window.clear()
        self._lost_scans = 0
        assert self.grid is not None
        self.verify.stop(forget_refuted=False)
        self.verify.start(self.grid, odom, self.cfg.localize.free_max_odds)

    def _verify(self, pose: FloatArray, odom: FloatArray, origins: FloatArray, ends: FloatArray) -> bool:
        """Judge a scan after an episode's end (:class:`~.recovery.VerdictCheck`); True when the scans
        refute the verdict: the map is then as it was at the episode's end, and a new episode opens."""
        rc = self.cfg.refine
        outcome = self.verify.judge(
            pose, odom, origins, ends, rc.relocalize_min_judged, rc.relocalize_below_inliers
        )
        if outcome is None:
            return False
        kept = self.verify.kept_grid
        if not outcome:
            self.verify.stop()  # borne out
            return False
        assert kept is not None and self.field is not None
        self.verify.refute(pose, odom)
        self.verify.stop(forget_refuted=False)
        self.counters.verdicts_reopened += 1
        self.grid = kept  # what was mapped since stood on the refuted pose
        self.field.rebuild(self.grid)
        self._undo = None
        return True

    def _global_start(
        self, odom: FloatArray, scan: LocalScan, w: FloatArray, ess: float
    ) -> tuple[FloatArray, float, int]:
        """Localize mode, global start: has the search (or the cloud's spread) decided the pose?

        Returns (weights, ESS, particles wanted after resampling)."""
        lc = self.cfg.localize
        if not lc.global_search:
            sp_m, sp_r = spread(self.cloud.poses, w)
            if sp_m < lc.converged_std_m and sp_r < lc.converged_std_rad:
                self._converge()
                return w, ess, self.cfg.filter.particles
            return w, ess, self.cloud.n
        found = self._search(odom, scan)
        if found is None:
            return w, ess, self.cloud.n
        # The search decided: start a tracking cloud on its pose.
        self._converge()
        self.cloud.reset(self._cloud_at(found, self.cfg.filter.particles))
        self._set_pose(found)
        n = self.cloud.n
        return np.full(n, 1.0 / n), float(n), n

    def _resample(self, w: FloatArray, ess: float, n_target: int, inject: float) -> bool:
        """Low-variance resampling when the ESS is low, the count changes, or particles are injected."""
        n = self.cloud.n
        if not (ess < self.cfg.filter.resample_ess_fraction * n or n_target != n or inject > 0):
            # bounded (only differences matter)
            self.cloud.log_w = self.cloud.log_w - float(np.max(self.cloud.log_w))
            return False
        idx = low_variance_resample(w, self.rng, n_target)
        self.cloud.reset(self.cloud.poses[idx])
        if inject > 0:
            k = int(self.rng.binomial(n_target, inject))
            if k:
                where = self.rng.choice(n_target, size=k, replace=False)
                self.cloud.poses[where] = self._free_cell_poses(k)
                self.counters.injected += k
        self.counters.resamples += 1
        return True

    def _localize_recovery(self) -> None:
        """A given start pose tracks from the first scan; several bad scans in a row start over globally."""
        if not self.converged and not self.global_init:
            self._converge()
        if self.fit.lost and self.cfg.localize.recovery:
            self._init_particles(None)
            self.counters.relocalizations += 1
            self.fit.reset()

    def _converge(self) -> None:
        self.converged = True
        self.counters.converged_now()

    def _cloud_at(self, pose: FloatArray, n: int) -> FloatArray:
        """``n`` particles around ``pose``: the search's lattice and refinement leave a few centimetres."""
        lc = self.cfg.localize
        out = np.repeat(pose.reshape(1, 3), n, axis=0)
        out[:, :2] += self.rng.normal(0.0, lc.search_seed_std_m, size=(n, 2))
        out[:, 2] = wrap_angle(out[:, 2] + self.rng.normal(0.0, lc.search_seed_std_rad, size=n))
        return out

    def _search(self, odom: FloatArray, scan: LocalScan) -> FloatArray | None:
        """Localize mode, global start: buffer this scan; every ``search_every`` updates after enough
        travel, search the whole map (:mod:`~mazebot.slam.global_search`). Returns the current pose when
        the search is decisive."""
        assert self.grid is not None and self.field is not None
        lc = self.cfg.localize
        travel = self.window.add(odom, self._beams(scan, lc.search_beams)[1])
        if not self.window.due(travel):
            return None
        _, res, agrees = self.window.search(odom, self.grid, self.field)
        if (
            res is not None
            and agrees
            and res.margin >= lc.search_margin
            and res.score >= lost_level(self.cfg.sensor)
        ):
            return res.pose.copy()
        return None

    # ------------------------------------------------------------------ results

    def _result(
        self,
        t_s: float,
        filtered: bool,
        refined: bool,
        resampled: bool,
        ess: float,
        mean_ll: float,
        seconds: dict[str, float],
    ) -> UpdateResult:
        for k, v in seconds.items():
            self.counters.phase_seconds[k] += v
        sp_m, sp_r = self.cloud.spread()
        return UpdateResult(
            t_s,
            self.pose.copy(),
            filtered,
            refined,
            resampled,
            ess,
            sp_m,
            sp_r,
            self.converged,
            mean_ll,
            seconds,
        )
