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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from ..geometry import compose, relative, wrap_angle
from ..grid import OccupancyGrid
from . import action_model
from .config import SensorModelKind, SlamConfig, SlamMode
from .global_search import SearchResult, coarse_field, global_search, score_poses, trajectory_cloud
from .mapping import centered_spec, extend_hits, grown_spec, regrid, update_map
from .particle_filter import (
    effective_sample_size,
    low_variance_resample,
    normalized_weights,
    spread,
    weighted_mean_pose,
)
from .refine import correlative_search, inlier_fraction, known_inlier_fraction, refine_particles, refine_pose
from .scan import LocalScan, subsample_indices
from .sensor_model import LikelihoodField, SensorModel

FloatArray = NDArray[np.float64]

PHASES = ("predict", "weight", "refine", "resample", "map", "field")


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
    from .scan import local_scan_from_points

    local_scan_from_points(0.0, np.repeat(e, 3, axis=0))  # the surface-normals kernel
    refine_particles(np.zeros((2, 3)), np.repeat(e, 6, axis=0), fld, 1, min_inliers=1)


class Slam:
    """Particle-filter SLAM on an int8 log-odds grid.

    Args:
        config: the whole configuration (its ``mode`` chooses the mode).
        rng: the random generator (seeded by the caller).
        grid: the map: required for localize, optional start map for full SLAM and map modes
            (default: ``mapping.width_m`` x ``height_m`` centred on the first pose). Copied.
        initial_pose: start pose (3,). Localize: None means global initialisation. Full SLAM: None
            means the first odometry pose (the map frame is the odometry frame at the start).
    """

    def __init__(self, config: SlamConfig, *, rng: np.random.Generator, grid: OccupancyGrid | None = None,
                 initial_pose: ArrayLike | None = None) -> None:
        self.cfg = config
        self.mode = config.mode
        self.rng = rng
        if self.mode is SlamMode.LOCALIZE and grid is None:
            raise ConfigError("localization mode needs a map")
        self.grid: OccupancyGrid | None = grid.copy() if grid is not None else None
        # Obstacles of the sensor model: a given map's rule in localize mode, the MBot's (> 0) otherwise.
        self._occupied_above = config.localize.map_occupied_above if self.mode is SlamMode.LOCALIZE else 0
        self.field: LikelihoodField | None = None
        if self.grid is not None and self.mode is not SlamMode.MAP:
            self.field = LikelihoodField(self.grid, config.sensor, occupied_min=self._occupied_above)
        self.sensor = SensorModel(config.sensor)
        self.initial_pose = None if initial_pose is None else np.asarray(initial_pose, dtype=np.float64).reshape(3)
        self.particles = np.zeros((0, 3))
        self.log_w = np.zeros(0)
        self.pose = np.zeros(3) if self.initial_pose is None else self.initial_pose.copy()
        self._odom_prev: FloatArray | None = None
        self._pose_at_prev = self.pose.copy()
        self.updates = 0
        self.filter_updates = 0
        self.resamples = 0
        self.refinements = 0
        self.refine_rejected = 0
        self.searches = 0
        self.search_accepted = 0
        self.map_grows = 0
        self.relocalizations = 0
        self.injected = 0
        self.converged = False
        self.converged_at: int | None = None  # update count when the cloud last (re)converged
        self.first_converged_at: int | None = None
        self.global_init = False
        # Global search (localize mode): the scans since the last global start and its state.
        self._search_odom: list[FloatArray] = []
        self._search_ends: list[FloatArray] = []
        self._search_travel: list[float] = []  # odometry path length at each buffered scan (m)
        self._search_prev: tuple[FloatArray, FloatArray] | None = None  # (best pose, odometry) of the last search
        self._search_coarse: LikelihoodField | None = None
        self._search_count = 0  # scans buffered since the global start
        self.search_runs = 0
        self.lost_episodes = 0  # full SLAM: runs of scans that fit the map too badly to be mapped
        self.scans_not_mapped = 0
        self.lost_gave_up = 0  # episodes that ended without a verdict (relocalize_max_scans)
        self._prev_scan: tuple[LocalScan, FloatArray] | None = None  # (scan, odometry)
        self._this_scan: tuple[LocalScan, FloatArray] | None = None
        self.last_search: SearchResult | None = None
        self._w_slow = math.nan
        self._w_fast = math.nan
        self._lost_count = 0
        self.phase_seconds = dict.fromkeys(PHASES, 0.0)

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
            n = max(n, self.cfg.localize.global_particles)
            self.particles = self._free_cell_poses(n)
            self.global_init = True
            self._clear_search()
            self.converged = False
        else:
            self.particles = np.repeat(pose.reshape(1, 3), n, axis=0)
            if fc.init_std_xy_m > 0 or fc.init_std_theta_rad > 0:
                self.particles[:, :2] += self.rng.normal(0.0, fc.init_std_xy_m, size=(n, 2))
                self.particles[:, 2] = wrap_angle(self.particles[:, 2] + self.rng.normal(0.0, fc.init_std_theta_rad, n))
            self.global_init = False
        self.log_w = np.zeros(self.particles.shape[0])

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
        spec = grown_spec(self.grid.spec, float(min(wx.min(), pose[0])) - margin, float(max(wx.max(), pose[0])) + margin,
                          float(min(wy.min(), pose[1])) - margin, float(max(wy.max(), pose[1])) + margin, mc.grow_step_m)
        if spec is not None:
            self.grid = regrid(self.grid, spec)
            self.map_grows += 1
            if self.field is not None:
                self.field.rebuild(self.grid)

    # ------------------------------------------------------------------ the update

    def _integrate(self, pose: FloatArray, scan: LocalScan, seconds: dict[str, float]) -> None:
        t0 = time.perf_counter()
        self._ensure_grid(pose, scan)
        assert self.grid is not None
        up = update_map(self.grid, pose, scan, self.cfg.mapping)
        t1 = time.perf_counter()
        seconds["map"] += t1 - t0
        if self.field is not None:
            self.field.apply(self.grid, up)
        seconds["field"] += time.perf_counter() - t1

    def _beams(self, scan: LocalScan, k: int) -> tuple[FloatArray, FloatArray]:
        """Subsampled returned beams, endpoints moved as the mapping moves its hits (``extend_hits``), so
        that a beam is scored against the cell the map would mark for it."""
        hit = np.flatnonzero(scan.hit)
        idx = hit[subsample_indices(hit.size, k)]
        o = np.ascontiguousarray(scan.origins[idx])
        assert self.grid is not None
        cells = self.cfg.localize.map_surface_cells if self.mode is SlamMode.LOCALIZE else self.cfg.mapping.hit_offset_cells
        e = extend_hits(scan.ends[idx], np.ones(idx.size, dtype=np.bool_), cells * self.grid.spec.meters_per_cell,
                        scan.normals[idx])
        return o, np.ascontiguousarray(e)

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
        self.updates += 1
        if self.mode is SlamMode.MAP:
            self.pose = odom.copy()
            self._integrate(self.pose, scan, seconds)
            return self._result(scan.t_s, False, False, False, float(self.particles.shape[0]), math.nan, seconds)

        # The previous scan, for the kidnap test (see _agreement); this one replaces it.
        self._prev_scan, self._this_scan = self._this_scan, (scan, odom.copy())
        first = self._odom_prev is None
        if first:
            start = self.initial_pose
            if start is None and self.mode is SlamMode.FULL:
                start = odom.copy()
            if self.mode is SlamMode.FULL:
                assert start is not None
                self._ensure_grid(start, scan)
            self._init_particles(start)
            self._odom_prev = odom.copy()
            if self.mode is SlamMode.FULL:
                assert start is not None
                self.pose = start.copy()
                self._pose_at_prev = self.pose.copy()
                self._integrate(self.pose, scan, seconds)
                return self._result(scan.t_s, False, False, False, float(self.particles.shape[0]), math.nan, seconds)
            # Localize: weight the initial cloud on the first scan.
            return self._filter(odom, scan, seconds, predict=False)

        assert self._odom_prev is not None
        if action_model.is_motion_small(self._odom_prev, odom, self.cfg.action):
            self.pose = compose(self._pose_at_prev, relative(self._odom_prev, odom))
            if self.mode is SlamMode.FULL and not self.lost:  # not while lost (see _filter)
                self._integrate(self.pose, scan, seconds)
            return self._result(scan.t_s, False, False, False, float(self.particles.shape[0]), math.nan, seconds)
        return self._filter(odom, scan, seconds, predict=True)

    def _filter(self, odom: FloatArray, scan: LocalScan, seconds: dict[str, float], *, predict: bool) -> UpdateResult:
        cfg = self.cfg
        assert self._odom_prev is not None
        t0 = time.perf_counter()
        if predict:
            self.particles = action_model.sample(self.particles, self._odom_prev, odom, cfg.action, self.rng)
        self._odom_prev = odom.copy()
        origins, ends = self._beams(scan, cfg.sensor.beams)
        m = ends.shape[0]
        if (self.mode is SlamMode.LOCALIZE and self.global_init and not self.converged and self.field is not None
                and cfg.localize.global_refine_iterations > 0 and not cfg.localize.global_search):
            self.particles = refine_particles(self.particles, ends, self.field, cfg.localize.global_refine_iterations)
        t1 = time.perf_counter()
        seconds["predict"] += t1 - t0

        if m:
            ll = self.sensor.loglik(self.particles, origins, ends, self.field, self.grid)
            self.log_w = self.log_w + ll / cfg.sensor.beam_correlation
        else:
            ll = np.zeros(self.particles.shape[0])
        w = normalized_weights(self.log_w)
        ess = effective_sample_size(w)
        pose = weighted_mean_pose(self.particles, w)
        t2 = time.perf_counter()
        seconds["weight"] += t2 - t1
        self.filter_updates += 1

        refined = False
        mode_localize = self.mode is SlamMode.LOCALIZE
        refine_beams: tuple[FloatArray, FloatArray] | None = None  # shared by the refinement and the lost test
        if cfg.refine.enabled and self.field is not None and cfg.sensor.kind is SensorModelKind.LIKELIHOOD_FIELD \
                and (not mode_localize or self.converged):
            refine_beams = self._beams(scan, cfg.refine.beams)
            rends = refine_beams[1]
            prior = None
            if cfg.refine.prior or (mode_localize and cfg.localize.refine_prior):
                prior = self._cloud_covariance(w, pose)
            # The scan's weight in the filter: beams / beam_correlation independent measurements.
            per = max(1.0, rends.shape[0] * cfg.sensor.beam_correlation / max(1, m))
            res = refine_pose(pose, rends, self.field, cfg.refine, prior_cov=prior, beams_per_measurement=per)
            if res.accepted:
                refined = True
                self.refinements += 1
                if cfg.refine.shift_particles:
                    # Move the cloud rigidly so that its mean lands on the refined pose.
                    corr = relative(pose, res.pose)
                    self.particles = compose(self.particles, corr)
                pose = res.pose
            else:
                self.refine_rejected += 1
            rc = cfg.refine
            if rc.search:
                thr = 2.0 * cfg.sensor.sigma_hit_m
                frac = inlier_fraction(pose, rends, self.field, thr)
                if frac < rc.search_below_inliers:
                    self.searches += 1
                    cand, _ = correlative_search(pose, ends, self.field, half_xy_m=rc.search_half_xy_m,
                                                 step_xy_m=rc.search_step_xy_m, half_th_rad=rc.search_half_rad,
                                                 step_th_rad=rc.search_step_rad)
                    polished = refine_pose(cand, rends, self.field, rc)
                    cand = polished.pose if polished.accepted else cand
                    if inlier_fraction(cand, rends, self.field, thr) >= frac + rc.search_min_gain:
                        self.search_accepted += 1
                        refined = True
                        self.particles = compose(self.particles, relative(pose, cand))
                        pose = cand
        lost_scan = False
        if self.mode is SlamMode.FULL and cfg.refine.relocalize and self.field is not None and self.grid is not None:
            jorig, jends = refine_beams if refine_beams is not None else self._beams(scan, cfg.refine.beams)
            frac, judged = self._judge(pose, jorig, jends)
            if self.lost or (judged >= cfg.refine.relocalize_min_judged
                                     and frac < cfg.refine.relocalize_below_inliers
                                     and self._agreement(odom) < cfg.refine.relocalize_below_agreement):
                # Lost, or still lost: a scan that fits again at the held pose may fit a wrong place (a
                # maze's walls are on a grid); only the search's verdict ends the episode.
                if not self.lost:
                    self._search_coarse = None  # a new episode: the map changed since the last
                    self.lost_episodes += 1
                self.scans_not_mapped += 1
                verdict = self._relocalize(odom, scan, pose, jorig, jends)
                if verdict is None and self._search_count >= cfg.refine.relocalize_max_scans:
                    self.lost_gave_up += 1
                    self._clear_search()  # no verdict: map at the held pose again
                elif verdict is None:
                    lost_scan = True
                else:
                    if math.hypot(verdict[0] - pose[0], verdict[1] - pose[1]) > 0.5 or \
                            abs(math.remainder(verdict[2] - pose[2], 2 * math.pi)) > 0.25:
                        self.relocalizations += 1  # elsewhere: jump (else the held pose was right)
                    self.particles = compose(self.particles, relative(pose, verdict))
                    pose = verdict
                    refined = True
                    self._clear_search()
        t3 = time.perf_counter()
        seconds["refine"] += t3 - t2

        mean_ll = float(ll.max()) / m if m else math.nan
        if mode_localize:
            self._track_fit(ll, w, m)
        self.pose = pose
        self._pose_at_prev = pose.copy()

        resampled = False
        inject = self._injection_fraction() if mode_localize else 0.0
        n_target = self.particles.shape[0]
        if mode_localize and self.global_init and not self.converged:
            if cfg.localize.global_search:
                found = self._search(odom, scan)
                if found is not None:
                    # The search decided: start a tracking cloud on its pose.
                    self._converge()
                    self.particles = self._cloud_at(found, cfg.filter.particles)
                    self.log_w = np.zeros(self.particles.shape[0])
                    self.pose = pose = found
                    self._pose_at_prev = pose.copy()
                    n_target = self.particles.shape[0]
                    w = np.full(n_target, 1.0 / n_target)
                    ess = float(n_target)
            else:
                sp_m, sp_r = spread(self.particles, w)
                if sp_m < cfg.localize.converged_std_m and sp_r < cfg.localize.converged_std_rad:
                    self._converge()
                    n_target = cfg.filter.particles
        if ess < cfg.filter.resample_ess_fraction * self.particles.shape[0] or n_target != self.particles.shape[0] \
                or inject > 0:
            idx = low_variance_resample(w, self.rng, n_target)
            self.particles = self.particles[idx]
            self.log_w = np.zeros(n_target)
            if inject > 0:
                k = int(self.rng.binomial(n_target, inject))
                if k:
                    where = self.rng.choice(n_target, size=k, replace=False)
                    self.particles[where] = self._free_cell_poses(k)
                    self.injected += k
            resampled = True
            self.resamples += 1
        else:
            # Keep log-weights bounded (only differences matter).
            self.log_w = self.log_w - float(np.max(self.log_w))
        t4 = time.perf_counter()
        seconds["resample"] += t4 - t3

        if mode_localize and not self.converged and not self.global_init:
            self._converge()  # a given start pose: tracking from the first scan
        if mode_localize and self._lost_count >= cfg.localize.lost_updates and cfg.localize.recovery:
            # Several scans in a row fit badly: start over from the whole free space.
            self._init_particles(None)
            self.relocalizations += 1
            self._lost_count = 0
            self._w_slow = self._w_fast = math.nan
        if self.mode is SlamMode.FULL and not lost_scan:
            self._integrate(pose, scan, seconds)
        return self._result(scan.t_s, True, refined, resampled, ess, mean_ll, seconds)

    def _converge(self) -> None:
        self.converged = True
        self.converged_at = self.updates
        if self.first_converged_at is None:
            self.first_converged_at = self.updates

    def _cloud_at(self, pose: FloatArray, n: int) -> FloatArray:
        """``n`` particles around ``pose``: the search's lattice and refinement leave a few centimetres."""
        lc = self.cfg.localize
        out = np.repeat(pose.reshape(1, 3), n, axis=0)
        out[:, :2] += self.rng.normal(0.0, lc.search_seed_std_m, size=(n, 2))
        out[:, 2] = wrap_angle(out[:, 2] + self.rng.normal(0.0, lc.search_seed_std_rad, size=n))
        return out

    def _clear_search(self) -> None:
        self._search_odom.clear()
        self._search_ends.clear()
        self._search_travel.clear()
        self._search_prev = None
        self._search_count = 0

    def _buffer_scan(self, odom: FloatArray, scan: LocalScan) -> float:
        """Add this scan to the search window (the last ``search_max_travel_m``); returns the travel since
        the window started (m)."""
        lc = self.cfg.localize
        travel = 0.0
        if self._search_odom:
            prev = self._search_odom[-1]
            travel = self._search_travel[-1] + math.hypot(odom[0] - prev[0], odom[1] - prev[1])
        _, ends = self._beams(scan, lc.search_beams)
        self._search_odom.append(odom.copy())
        self._search_ends.append(ends)
        self._search_travel.append(travel)
        self._search_count += 1
        first = int(np.searchsorted(np.asarray(self._search_travel), travel - lc.search_max_travel_m))
        if first:
            del self._search_odom[:first], self._search_ends[:first], self._search_travel[:first]
        return travel

    def _search_window(self, odom: FloatArray) -> tuple[FloatArray, SearchResult | None, bool]:
        """Search the whole map with the window's scans: (cloud, result, agrees with the last search)."""
        lc = self.cfg.localize
        assert self.grid is not None and self.field is not None
        n = len(self._search_odom)
        ks = np.unique(np.linspace(0, n - 1, lc.search_scans).round().astype(np.int64))
        cloud = trajectory_cloud(odom, np.asarray(self._search_odom)[ks], [self._search_ends[k] for k in ks])
        above = self._occupied_above
        if self._search_coarse is None:
            self._search_coarse = coarse_field(self.grid, self.cfg.sensor, above, lc.search_step_m)
        res = global_search(cloud, self.grid, self.cfg.sensor, free_max_odds=lc.free_max_odds, occupied_above=above,
                            coarse_step_m=lc.search_step_m, angle_step_rad=lc.search_step_rad,
                            fields=(self._search_coarse, self.field))
        self.search_runs += 1
        self.last_search = res
        agrees = False
        if res is not None and self._search_prev is not None:
            expect = compose(self._search_prev[0], relative(self._search_prev[1], odom))
            agrees = (math.hypot(expect[0] - res.pose[0], expect[1] - res.pose[1]) < 0.5
                      and abs(math.remainder(expect[2] - res.pose[2], 2 * math.pi)) < 0.25)
        if res is not None:
            self._search_prev = (res.pose.copy(), odom.copy())
        return cloud, res, agrees

    def _search(self, odom: FloatArray, scan: LocalScan) -> FloatArray | None:
        """Localize mode, global start: buffer this scan; every ``search_every`` updates after enough
        travel, search the whole map (:mod:`~mazebot.slam.global_search`). Returns the current pose when
        the search is decisive."""
        lc = self.cfg.localize
        travel = self._buffer_scan(odom, scan)
        if travel < lc.search_min_travel_m or (self._search_count - 1) % lc.search_every:
            return None
        _, res, agrees = self._search_window(odom)
        lost_level = 0.5 * math.log(self.cfg.sensor.p_floor)
        if res is not None and agrees and res.margin >= lc.search_margin and res.score >= lost_level:
            return res.pose.copy()
        return None

    def _agreement(self, odom: FloatArray) -> float:
        """Fraction of this scan's endpoints within 0.1 m of the previous scan's, moved by the odometry
        between them. A kidnap breaks it for one scan; drift does not. 1 (no evidence) without a previous
        scan, or when the odometry moved more than 0.3 m or 0.3 rad between the two."""
        if self._prev_scan is None or self._this_scan is None:
            return 1.0
        from scipy.spatial import cKDTree

        prev_scan, prev_odom = self._prev_scan
        prev = prev_scan.ends[prev_scan.hit]
        cur = self._this_scan[0].ends[self._this_scan[0].hit]
        if prev.shape[0] == 0 or cur.shape[0] == 0:
            return 1.0
        rel = relative(odom, prev_odom)  # the previous robot frame in the current one
        if math.hypot(rel[0], rel[1]) > 0.3 or abs(rel[2]) > 0.3:
            return 1.0  # too far apart to overlap: no evidence (CARMEN's logs step 1 m between scans)
        c, s = math.cos(rel[2]), math.sin(rel[2])
        moved = np.stack([rel[0] + c * prev[:, 0] - s * prev[:, 1], rel[1] + s * prev[:, 0] + c * prev[:, 1]], axis=1)
        d, _ = cKDTree(moved).query(cur)
        return float(np.mean(d < 0.1))

    def _judge(self, pose: FloatArray, origins: FloatArray, ends: FloatArray) -> tuple[float, int]:
        """(fraction, count) of the endpoints the map can judge that fit it (refine.known_inlier_fraction):
        within 2 sigma of an obstacle; a ray through a wall counts against when it crossed it 3 cells or
        more before its end."""
        assert self.field is not None and self.grid is not None
        return known_inlier_fraction(pose, origins, ends, self.field, self.grid.cells, 2.0 * self.cfg.sensor.sigma_hit_m,
                                     3 * self.grid.spec.meters_per_cell)

    def _relocalize(self, odom: FloatArray, scan: LocalScan, held: FloatArray, rorig: FloatArray,
                    rends: FloatArray) -> FloatArray | None:
        """Full SLAM, lost: search the (frozen) map with the scans since the robot got lost. Returns the
        verdict, the current pose, when the best pose beats any pose elsewhere by ``search_margin``,
        agrees with the previous search, makes this scan fit, and is the held pose or fits by the margin
        better than it (see RefineConfig.relocalize); else None (still lost)."""
        lc, rc = self.cfg.localize, self.cfg.refine
        self._buffer_scan(odom, scan)
        cloud, res, agrees = self._search_window(odom)
        if res is None or not agrees or res.margin < lc.search_margin:
            return None
        assert self.field is not None and self.grid is not None
        near_held = (math.hypot(res.pose[0] - held[0], res.pose[1] - held[1]) < 0.5
                     and abs(math.remainder(res.pose[2] - held[2], 2 * math.pi)) < 0.25)
        if not near_held and float(res.score) < float(score_poses(held.reshape(1, 3), cloud, self.field)[0]) + lc.search_margin:
            return None
        frac, _ = self._judge(res.pose, rorig, rends)
        return res.pose.copy() if frac >= rc.relocalize_below_inliers else None

    @property
    def lost(self) -> bool:
        """Full SLAM: in a lost episode (scans not mapped, the pose held on odometry; see _relocalize)."""
        return self.mode is SlamMode.FULL and bool(self._search_odom)

    def _cloud_covariance(self, w: FloatArray, mean: FloatArray) -> FloatArray:
        """Weighted covariance (3, 3) of the particles about ``mean`` (theta wrapped), with the floors."""
        d = self.particles - mean
        d[:, 2] = wrap_angle(d[:, 2])
        cov = (d * w[:, None]).T @ d
        rc = self.cfg.refine
        cov[0, 0] += rc.prior_floor_xy_m**2
        cov[1, 1] += rc.prior_floor_xy_m**2
        cov[2, 2] += rc.prior_floor_rad**2
        return np.asarray(cov)

    # ------------------------------------------------------------------ localize-mode recovery

    def _track_fit(self, ll: FloatArray, w: FloatArray, m: int) -> None:
        """Update w_slow / w_fast (augmented MCL) and the lost counter from per-beam likelihoods."""
        if m == 0:
            return
        per_beam = np.exp(ll / m)  # geometric-mean per-beam likelihood of each particle, in (0, 1]
        w_avg = float(np.dot(w, per_beam))
        lc = self.cfg.localize
        if math.isnan(self._w_slow):
            self._w_slow = self._w_fast = w_avg
        else:
            self._w_slow += lc.alpha_slow * (w_avg - self._w_slow)
            self._w_fast += lc.alpha_fast * (w_avg - self._w_fast)
        # Lost: even the best particle explains under half of the beams (per-beam log-lik midway between
        # a fit, about -0.5, and the random floor, log p_floor).
        lost_level = 0.5 * math.log(self.cfg.sensor.p_floor)
        if self.converged and float(ll.max()) / m < lost_level:
            self._lost_count += 1
        else:
            self._lost_count = 0

    def _injection_fraction(self) -> float:
        lc = self.cfg.localize
        if not lc.augmented_mcl or math.isnan(self._w_slow) or self._w_slow <= 0 or not self.converged:
            return 0.0
        return max(0.0, 1.0 - self._w_fast / self._w_slow) if self._w_fast < self._w_slow else 0.0

    # ------------------------------------------------------------------ results and views

    def _result(self, t_s: float, filtered: bool, refined: bool, resampled: bool, ess: float, mean_ll: float,
                seconds: dict[str, float]) -> UpdateResult:
        for k, v in seconds.items():
            self.phase_seconds[k] += v
        if self.particles.shape[0]:
            sp_m, sp_r = spread(self.particles, normalized_weights(self.log_w))
        else:
            sp_m = sp_r = math.nan
        return UpdateResult(t_s, self.pose.copy(), filtered, refined, resampled, ess, sp_m, sp_r, self.converged,
                            mean_ll, seconds)

    @property
    def weights(self) -> FloatArray:
        """Normalized particle weights (N,)."""
        return normalized_weights(self.log_w)

    def stats(self) -> dict[str, object]:
        """Counters for summaries."""
        return {
            "mode": self.mode.value,
            "updates": self.updates,
            "filter_updates": self.filter_updates,
            "resamples": self.resamples,
            "refinements": self.refinements,
            "refine_rejected": self.refine_rejected,
            "searches": self.searches,
            "searches_accepted": self.search_accepted,
            "map_grows": self.map_grows,
            "relocalizations": self.relocalizations,
            "injected_particles": self.injected,
            "global_searches": self.search_runs,
            "lost_episodes": self.lost_episodes,
            "scans_not_mapped": self.scans_not_mapped,
            "lost_gave_up": self.lost_gave_up,
            "converged": self.converged,
            "converged_at_update": self.converged_at,
            "first_converged_at_update": self.first_converged_at,
            "particles": int(self.particles.shape[0]),
        }
