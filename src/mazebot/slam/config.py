"""Typed configuration of the SLAM core: frozen dataclasses, each default with the source of its value.

Built at the edge (CLI, node config, YAML) and passed in; nothing here is module-level mutable state.
The defaults describe the MBot (RPLidar A1 on a ~0.2 m differential-drive robot, 5 cm grid);
:func:`carmen_profile` and :func:`wean_profile` give the settings for the classic building data sets
(SICK laser, 180 beams over 180 degrees), with each change explained.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field

from ..checks import at_least, fraction, grid_too_large, instance, int8, non_negative, positive
from ..errors import ConfigError

# The most particles a filter may hold (mazebot choice). Memory is no limit (an (N, 3) pose array), time is:
# a filter update costs about 0.8 us per particle (mazebot slam drive_square_no_slam.log --max-scans 400:
# 7.9 ms mean at 10 000 particles, 0.69 ms at 300), so at 100 000 an update takes about the MBot lidar's
# scan period (0.072 s in that log) and the filter no longer keeps up with the scans. Five times the global
# localization's 20 000 (LocalizeConfig.global_particles).
MAX_PARTICLES = 100_000


def particles_problem(n: int) -> str | None:
    """Why ``n`` particles are refused (None when 1 <= n <= :data:`MAX_PARTICLES`)."""
    if n < 1:
        return f"particles must be >= 1, got {n}"
    if n > MAX_PARTICLES:
        return (
            f"{n:,} particles is above the cap of {MAX_PARTICLES:,} (a filter update costs about 0.8 us "
            "per particle: at the cap it already takes the MBot lidar's 0.07 s scan period)"
        )
    return None


class SlamMode(enum.Enum):
    """What the SLAM estimates. Values are the CLI spellings; :attr:`mbot_mode` the MBot's slam_mode."""

    MAP = "map"  # mapping only, poses known (MBot slam_mode 0)
    LOCALIZE = "localize"  # localization only on a given map (MBot slam_mode 2)
    FULL = "full"  # full SLAM (MBot slam_mode 3)

    @property
    def mbot_mode(self) -> int:
        """The ``slam_status_t.slam_mode`` / ``mbot_slam_reset_t.slam_mode`` number (mbot-messages.md)."""
        return {SlamMode.MAP: 0, SlamMode.LOCALIZE: 2, SlamMode.FULL: 3}[self]

    @classmethod
    def from_mbot(cls, mode: int) -> SlamMode:
        table = {0: cls.MAP, 2: cls.LOCALIZE, 3: cls.FULL}
        if mode not in table:
            raise ConfigError(f"slam_mode {mode} is not supported (0 mapping, 2 localization, 3 full SLAM)")
        return table[mode]


# slam_status_t.slam_mode 1, "action only": what the SLAM node reports while full SLAM is lost (the pose
# rides on the action model alone and nothing is mapped; see slam.Slam.lost).
MBOT_ACTION_ONLY = 1


class RayTiming(enum.Enum):
    """How each ray's measurement time is found (for the moving-scan deskew)."""

    AUTO = "auto"  # the message's per-ray times when they are real, else UNIFORM
    PER_RAY = "per_ray"  # trust lidar_t.times[] (µs)
    UNIFORM = "uniform"  # a uniform revolution of one scan period ending at the scan's utime
    NONE = "none"  # every ray at the scan's utime (no deskew; e.g. a SICK laser's 13 ms sweep)


class SensorModelKind(enum.Enum):
    LIKELIHOOD_FIELD = "field"  # Probabilistic Robotics §6.4, on a distance transform of the map
    ENDPOINT = "endpoint"  # the seed's ray-endpoint scoring (§II-C-2): log-odds at/near the endpoint


# The MBot's RPLidar driver stamps each revolution 0.059 s after it ends: drive_square_no_slam.log's scans
# fitted to its arena map as rigid fans, their headings against the gyro's integral (mazebot.sim.fit
# scan_stamp_timing; the simulator's default profile uses the same figure).
MBOT_LIDAR_STAMP_LATENCY_S = 0.059


@dataclass(frozen=True, slots=True)
class ScanInputConfig:
    """The lidar and how its ``lidar_t`` messages are read.

    The MBot's ``lidar_t.thetas`` are *clockwise* angles (the RPLidar's own sense): the MBot SLAM maps a
    ray to the world at ``pose.theta - thetas[n]`` (botlab ``moving_laser_scan.cpp``), and scan-to-scan
    rotations in the shared 2017 logs agree with the odometry only with that sign (ICP between
    consecutive scans: RMS misfit 0.009 rad against the odometry's rotations with -theta, 0.055 rad with
    +theta, drive_square_no_slam). Hence ``theta_sign = -1``.
    """

    theta_sign: float = -1.0  # robot-frame angle = theta_sign * theta (botlab moving_laser_scan.cpp)
    min_range_m: float = 0.15  # shorter returns hit the robot itself (botlab moving_laser_scan.cpp: 0.15 m)
    max_range_m: float = 12.0  # RPLidar A1M8 datasheet: 0.15-12 m measuring range
    sensor_x_m: float = 0.0  # lidar on the robot's centre (MBot; botlab assumes the same)
    sensor_y_m: float = 0.0
    sensor_theta_rad: float = 0.0
    timing: RayTiming = RayTiming.AUTO
    # Uniform timing: the rays of a scan are measured in array order, evenly over one revolution that
    # ends at utime (the driver stamps utime once the revolution is complete). Array order is the order
    # in which the driver received the rays: the current MBot driver spreads times[] over the revolution
    # increasing with the index, and the 2017 logs' fake times[] also step up with the index. See the
    # measurements in mazebot.slam.scan.
    scan_period_s: float = 0.0  # 0: estimate from the stream of utimes (median spacing)
    default_period_s: float = 0.1  # until a period is known: RPLidar A1 nominal 10 Hz (datasheet 5.5-10 Hz)
    # Per-ray times count as real when they span at least this fraction of the period (the 2017 logs'
    # times[] step by 1 µs: a ~0.3 ms span for a 200 ms revolution).
    real_times_min_fraction: float = 0.25
    min_valid_rays: int = 20  # fewer valid rays than this: skip the scan (botlab rejects < 100 of ~290)
    no_return_clear_m: float = 0.0  # clear along no-return rays up to this range (0: off; a 0 may be glass)
    # How long before its stamp the revolution ended (the driver's latency), seconds: the scan's rays are
    # placed that much earlier. 0 for logs (their odometry-lidar offset is measured by the offline sync);
    # the MBot's current driver: MBOT_LIDAR_STAMP_LATENCY_S.
    stamp_latency_s: float = 0.0

    def __post_init__(self) -> None:
        if self.theta_sign not in (-1.0, 1.0):
            raise ConfigError(f"lidar theta_sign must be +1 or -1, got {self.theta_sign}")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(f"lidar ranges need 0 <= min < max, got {self.min_range_m}, {self.max_range_m}")
        if self.scan_period_s < 0 or not self.default_period_s > 0:
            raise ConfigError("lidar scan periods must be positive")
        if self.min_valid_rays < 1:
            raise ConfigError("lidar min_valid_rays must be at least 1")
        if not (0.0 <= self.stamp_latency_s < 1.0):
            raise ConfigError(f"lidar stamp_latency_s must lie in [0, 1) s, got {self.stamp_latency_s}")


@dataclass(frozen=True, slots=True)
class MappingConfig:
    """Log-odds ray tracing into the int8 grid."""

    hit_odds: int = 3  # botlab slam_main.cpp --hit-odds default (the MBot's mapping constants)
    miss_odds: int = 1  # botlab slam_main.cpp --miss-odds default
    max_range_m: float = 5.0  # botlab slam.cpp: Mapping(5.0f, ...), rays longer than this are not traced
    meters_per_cell: float = 0.05  # botlab slam.cpp: 10 m x 10 m grid of 0.05 m cells
    width_m: float = 10.0
    height_m: float = 10.0
    grow: bool = True  # enlarge the grid when a ray ends outside it (unknown arenas, building data sets)
    grow_step_m: float = 5.0  # enlarge by whole steps, to reallocate rarely
    # Hits are marked this many cells into the surface, along its normal (see mapping.extend_hits): half a
    # cell puts a surface lying on a cell border into the cell behind it. 0 gives botlab's raw-endpoint rule.
    hit_offset_cells: float = 0.5

    def __post_init__(self) -> None:
        if not 0 < self.hit_odds <= 127 or not 0 <= self.miss_odds <= 127:
            raise ConfigError(
                f"hit/miss odds must lie in 1..127 / 0..127, got {self.hit_odds}, {self.miss_odds}"
            )
        if not self.max_range_m > 0 or not self.meters_per_cell > 0:
            raise ConfigError("mapping max_range_m and meters_per_cell must be positive")
        if not 0.0 <= self.hit_offset_cells <= 1.0:
            raise ConfigError(f"mapping hit_offset_cells must lie in [0, 1], got {self.hit_offset_cells}")
        if not (self.width_m > 0 and self.height_m > 0 and self.grow_step_m > 0):
            raise ConfigError("map size and grow step must be positive")
        w, h = math.ceil(self.width_m / self.meters_per_cell), math.ceil(self.height_m / self.meters_per_cell)
        if (why := grid_too_large(w, h)) is not None:
            raise ConfigError(f"the SLAM map of {self.width_m:g} m x {self.height_m:g} m: {why}")


@dataclass(frozen=True, slots=True)
class ActionModelConfig:
    """Rotation–translation–rotation sampling (seed §II-C-1, Table I; Probabilistic Robotics §5.4).

    Standard deviations: rot1 ``k1|α| + k_rot_trans ds``, trans ``k2 ds``, rot2 ``k1|dθ − α| + k_rot_trans
    ds`` (seed Table I, plus the rotation-from-translation term of Probabilistic Robotics Table 5.6, α2,
    which the seed omits: without it, straight runs never widen the heading, and heading is the error a
    slipping wheel makes).
    """

    k1: float = 0.05  # seed Table IV
    k2: float = 0.025  # seed Table IV
    # Heading std per metre of travel: a 1 % wheel-radius mismatch on the MBot's 0.156 m track turns the
    # robot by 0.01 / 0.156 = 0.064 rad per metre (robot.py geometry); we allow about that.
    k_rot_trans: float = 0.05
    # Below this translation the motion is a pure rotation (seed: "thresholding to prevent unnecessary
    # movements"); atan2 of a sub-millimetre step is noise.
    min_trans_m: float = 0.001
    # Motion smaller than both thresholds skips the filter update (Probabilistic Robotics' AMCL
    # update_min_d / update_min_a idea, at the scale of a map cell and of the lidar's 1 degree spacing).
    update_min_trans_m: float = 0.005
    update_min_rot_rad: float = 0.005

    def __post_init__(self) -> None:
        for n in ("k1", "k2", "k_rot_trans", "min_trans_m", "update_min_trans_m", "update_min_rot_rad"):
            v = getattr(self, n)
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigError(f"action model {n} must be >= 0, got {v}")


@dataclass(frozen=True, slots=True)
class SensorModelConfig:
    """Scan likelihood: the likelihood field (default) or the seed's endpoint model."""

    kind: SensorModelKind = SensorModelKind.LIKELIHOOD_FIELD
    # Endpoint-to-obstacle std: quadrature sum of the RPLidar's range error (~1 % of 2-3 m, datasheet),
    # the 5 cm cell's quantisation (0.05/sqrt(12) = 1.4 cm) and deskew/timing residue (a few cm at
    # 0.2 m/s over a 0.1-0.2 s revolution): about 5 cm.
    sigma_hit_m: float = 0.05
    # Distances beyond this are all "far": the field is truncated (Probabilistic Robotics §6.4) and so
    # can be updated locally.
    max_dist_m: float = 0.25
    # Random-measurement floor relative to the Gaussian's peak: PR §6.4 with z_hit 0.9, z_rand 0.1 over a
    # 12 m range: (0.1/12) / (0.9 / (sqrt(2 pi) 0.05)) = 1.2e-3.
    p_floor: float = 1.2e-3
    beams: int = 90  # rays scored per particle, evenly spaced over the scan (4 degrees apart on a 360 scan)
    # Beams of one scan are not independent (map errors, deskew residue, correlated across neighbours);
    # weighting each beam by 1/beam_correlation treats groups of neighbours as one measurement
    # (Probabilistic Robotics §6.4 "the individual beams are not independent"; AMCL's laser_z_hit hack).
    beam_correlation: float = 6.0
    endpoint_occupied_min: int = 0  # endpoint model: log-odds above this count as occupied (grid.py)

    def __post_init__(self) -> None:
        if not (self.sigma_hit_m > 0 and self.max_dist_m > 0 and 0 < self.p_floor < 1):
            raise ConfigError("sensor model sigma_hit_m, max_dist_m must be > 0 and p_floor in (0, 1)")
        if self.beams < 1 or not self.beam_correlation >= 1:
            raise ConfigError("sensor model beams must be >= 1 and beam_correlation >= 1")


@dataclass(frozen=True, slots=True)
class FilterConfig:
    """The particle set."""

    particles: int = 300  # chosen for accuracy and speed on the MBot logs and the simulator (see report)
    resample_ess_fraction: float = 0.5  # resample when ESS < N/2 (Doucet et al. 2000; common practice)
    init_std_xy_m: float = 0.0  # spread of the initial cloud around the start pose (full SLAM: the map
    init_std_theta_rad: float = 0.0  # frame is the start pose, so it is exact)

    def __post_init__(self) -> None:
        if (why := particles_problem(self.particles)) is not None:
            raise ConfigError(why)
        if not 0 <= self.resample_ess_fraction <= 1:
            raise ConfigError("resample_ess_fraction must lie in [0, 1]")


@dataclass(frozen=True, slots=True)
class RefineConfig:
    """Scan-to-map refinement of the filter's pose (Gauss–Newton on the distance field)."""

    enabled: bool = True
    iterations: int = 12
    max_correction_m: float = 0.25  # a larger jump is not a refinement: reject it
    max_correction_rad: float = 0.25
    min_inliers: int = 20
    beams: int = 240  # more rays than the filter: one pose, so cost is small
    shift_particles: bool = True  # move the whole cloud by the correction (keeps it on the refined pose)
    # Optionally refine to the posterior mode of scan x cloud: a Gaussian prior with the particle cloud's
    # covariance (at least the floors below); the scan counts as (beams / beam_correlation)-many
    # independent measurements, as in the filter's weights. Off by default: a single-map filter's cloud
    # is overconfident, and the prior then holds the pose off the map (measured on every log: relation
    # errors fall, e.g. Intel 0.027 -> 0.019 m, but ATE rises, 2017-12-08 0.032 -> 0.077 m, simulator
    # obstacle world 0.008 -> 0.055 m). Without it each scan snaps the pose to the map on its own, a
    # jitter of up to half a cell between consecutive scans.
    prior: bool = False
    # Floors of the prior's std: a collapsed cloud (all copies of one particle) still lets the scan move
    # the pose by a fraction of a 5 cm cell (0.01 m) and of the 1-degree beam spacing (0.005 rad).
    prior_floor_xy_m: float = 0.01
    prior_floor_rad: float = 0.005
    # Recovery search: when fewer than this fraction of the endpoints lie within 2 sigma_hit of the map
    # after refinement, the odometry step was probably wrong (a wheel slipping in a turn: the 2017-12-08
    # log turns its wheels by 0.9 rad in one second while lidar and motion capture see the robot still),
    # so search a window around the pose exhaustively, as a correlative scan matcher does (Olson 2009).
    search: bool = True
    search_below_inliers: float = 0.8
    # Accept the search only if it raises the inlier fraction this much: a fifth of the scan. A scan that
    # sees a mapped place from a pose off by more than the window fits nowhere in it, and at 0.1 its best
    # compromise got through: on ACES (re-entering the first loop ~1.4 m off) jumps of 12-21 deg that
    # raised the fraction by 0.10-0.13 were wrong (seed 201 mapped on 12 deg off, 2.82 m ATE), while the
    # right jumps of CSAIL's hard turns (15-21 deg) raised it by 0.29-0.50. Unseen seeds 301-303
    # (mazebot slam --odom-noise default --loop-closure): ACES 0.171/0.122/0.553 -> 0.136/0.282/0.161 m,
    # CSAIL, Intel and Freiburg 079 unchanged; the simulated mazes make no such searches, and kidnaps
    # (mazebot bench faults --faults kidnap_at_s --seeds 1-10) and the MBot logs are unchanged.
    search_min_gain: float = 0.2
    # Window: a slip of the MBot's wheels for one 0.2 s revolution at its 1 rad/s turn rate is at most
    # 0.2 rad; +-0.35 rad and +-0.2 m leave margin. Steps: one 5 cm cell and 0.02 rad (0.02 rad moves a
    # 2.5 m endpoint by one cell); the Gauss-Newton polish that follows takes it below the grid.
    search_half_xy_m: float = 0.2
    search_step_xy_m: float = 0.05
    search_half_rad: float = 0.35
    search_step_rad: float = 0.02
    # Full SLAM, lost: when fewer than this fraction of the endpoints that the map can judge (near an
    # obstacle, or in known free space) fit after the search, the pose is wrong by more than the search
    # window (a kidnap). The scan is then not mapped (one mapped scan at a wrong pose makes the next
    # ones fit it), and the scans since are searched over the whole map (slam.global_search, the
    # localize mode's settings) until one pose fits by the localize mode's margin better than the pose
    # held and than any pose elsewhere, twice in a row. In the explore runs the lowest fraction of a
    # scan was 0.98; the kidnap's first scan, 0.57.
    relocalize: bool = True
    relocalize_below_inliers: float = 0.8
    relocalize_min_judged: int = 30
    # ... and when the scan also disagrees with the previous one moved by odometry: under this fraction
    # of its endpoints within 0.1 m of the previous scan's. A kidnap breaks that agreement (the maze
    # kidnap's first scan: 0.67; the explore runs' lowest 0.97, 2017-12-08's 0.80); a loop that brings
    # a drifted robot back to old walls does not, and without this test ACES lost 433 scans' mapping.
    relocalize_below_agreement: float = 0.75
    # An episode without a verdict after this many scans (30 s at the MBot's 8 Hz) ends at the held pose,
    # mapping again, so that a false alarm costs some mapping, not the rest of the run. A symmetric
    # partial map needs new viewpoints: the controller creeps about 1 m in that time
    # (control.lost_creep); 40 scans (5 s) ended episodes before the robot had moved.
    relocalize_max_scans: int = 240

    def __post_init__(self) -> None:
        at_least(self, 0, "iterations", "relocalize_min_judged")
        at_least(self, 1, "min_inliers", "beams", "relocalize_max_scans")
        positive(self, "max_correction_m", "max_correction_rad", "search_step_xy_m", "search_step_rad")
        non_negative(self, "prior_floor_xy_m", "prior_floor_rad", "search_half_xy_m", "search_half_rad")
        fraction(
            self,
            "search_below_inliers",
            "search_min_gain",
            "relocalize_below_inliers",
            "relocalize_below_agreement",
        )


@dataclass(frozen=True, slots=True)
class LocalizeConfig:
    """Localization-only mode: global initialisation and recovery."""

    global_particles: int = 20000  # particles for a global start over the free cells
    # Converged when the cloud's position std is below this (metres) and heading std below the angle.
    converged_std_m: float = 0.3
    converged_std_rad: float = 0.2
    # Recovery from a wrong pose: after `lost_updates` scans in a row whose best particle explains
    # under half of the beams (mean per-beam log-likelihood below half the random floor's), start over
    # with a global initialisation.
    recovery: bool = True
    lost_updates: int = 3
    # Augmented MCL (Probabilistic Robotics Table 8.3): averages of the per-beam likelihood; random
    # particles with probability max(0, 1 - w_fast / w_slow). Rates: ROS amcl's recovery_alpha_slow /
    # recovery_alpha_fast examples (0.001, 0.1). Off by default: in the Wean logs people walking past
    # lower the short-term fit often enough that injections scatter a correct cloud (robotdata1: 54k
    # particles injected over 713 scans); the lost test above handles a wrong pose.
    augmented_mcl: bool = False
    alpha_slow: float = 0.001
    alpha_fast: float = 0.1
    # Particles (global start, recovery) are drawn over confidently free cells: log-odds below this.
    # -20 is P(occupied) < 0.22 on the Wean map's 16-per-nat scale (io/wean.py) and 20 passes of the
    # MBot's miss_odds 1; it keeps particles out of the half-seen space behind walls of a building map
    # (the Wean map's grey areas) and out of barely observed cells of a SLAM map.
    free_max_odds: int = -20
    # Global search (mazebot.slam.global_search): a global start is decided by scoring the last metres of
    # scans, chained by odometry, over the whole map, not by the cloud's spread: on robotdata1 the
    # spread test fired after 0.2 m of travel on a cluttered room that fits single scans better than the
    # true corridor does (and after each of its 3 relocalizations, again on a wrong place).
    # False: the cloud's spread decides (converged_std_*). 20000 particles over a building leave ~0.3 m
    # and ~10 degrees between neighbours, wider than the sensor model's sigma, so that rarely works on a
    # building map; the per-particle scan-matching proposal that once helped it was removed (no run used it).
    global_search: bool = True
    search_every: int = 10  # filter updates between searches
    search_min_travel_m: float = 2.0  # travel since the global start before the first search
    search_max_travel_m: float = 6.0  # the window: scans of at most the last metres (odometry drift grows)
    search_scans: int = 30  # scans of the window in the cloud (evenly spaced)
    search_beams: int = 30  # beams per scan in the cloud
    search_step_m: float = 0.4  # the lattice over the free cells; the coarse field's sigma
    search_step_rad: float = 0.087  # 5 degrees
    # Decided when the best pose's mean per-beam log-likelihood beats the best pose elsewhere (another
    # basin: 0.25 m or 0.25 rad away) by this much, fits at least as well as the lost test demands, and agrees
    # with the
    # previous search (moved by odometry) within 0.5 m and 0.25 rad. On robotdata1 a single viewpoint
    # (0.2 m of travel) gave a wrong answer with margin 0.17; after 3 m of travel the right one had 0.15.
    search_margin: float = 0.1
    search_seed_std_m: float = 0.05  # the tracking cloud started on a decided search
    search_seed_std_rad: float = 0.02
    # Localize mode refines the pose to the posterior mode of scan x cloud (refine.prior), whatever
    # refine.prior says for full SLAM. On a given map the cloud's spread is the real uncertainty, and
    # without it a corridor lets the refinement slide the pose along its axis: on robotdata1, two runs
    # without the prior parted by 3.4 m after the corridor's west end; with it (or without refinement)
    # they agree to 5 cm over the whole log.
    refine_prior: bool = True
    # Where a given map keeps its surfaces: this many cells in front of its occupied cells' centres,
    # along the normal (beams are scored that far behind their endpoints, as the mapping's
    # hit_offset_cells does for maps this SLAM builds). 0: a map made by marking the cell that holds each
    # endpoint (the Wean map, CARMEN's and botlab's maps). On the Wean logs 0.5 (the SLAM's own rule, wrongly
    # applied to a foreign map) took robotdata3's median error after convergence from 0.03 m to 0.09 m.
    map_surface_cells: float = 0.0
    # A given map's cell is an obstacle for the sensor model when its log-odds exceed this. 0 is the
    # MBot's rule (its maps hold walls seen a few times at 1..19). A building map drawn with
    # probabilities (the Wean map) holds its unobserved interiors near P = 0.5, slightly above: counted as
    # obstacles, they are blobs in which every endpoint scores as a perfect fit (see wean_profile).
    map_occupied_above: int = 0

    def __post_init__(self) -> None:
        at_least(self, 1, "global_particles", "lost_updates", "search_every", "search_scans", "search_beams")
        if (why := particles_problem(self.global_particles)) is not None:
            raise ConfigError(f"global {why}")
        positive(
            self,
            "converged_std_m",
            "converged_std_rad",
            "search_max_travel_m",
            "search_step_m",
            "search_step_rad",
        )
        non_negative(
            self,
            "search_min_travel_m",
            "search_margin",
            "search_seed_std_m",
            "search_seed_std_rad",
            "map_surface_cells",
        )
        fraction(self, "alpha_slow", "alpha_fast")
        int8(self, "free_max_odds", "map_occupied_above")


@dataclass(frozen=True, slots=True)
class SlamConfig:
    """Everything the SLAM core needs; build at the edge and pass in."""

    mode: SlamMode = SlamMode.FULL
    lidar: ScanInputConfig = field(default_factory=ScanInputConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    action: ActionModelConfig = field(default_factory=ActionModelConfig)
    sensor: SensorModelConfig = field(default_factory=SensorModelConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    localize: LocalizeConfig = field(default_factory=LocalizeConfig)

    def __post_init__(self) -> None:
        for name, cls in (
            ("mode", SlamMode),
            ("lidar", ScanInputConfig),
            ("mapping", MappingConfig),
            ("action", ActionModelConfig),
            ("sensor", SensorModelConfig),
            ("filter", FilterConfig),
            ("refine", RefineConfig),
            ("localize", LocalizeConfig),
        ):
            instance(self, name, cls)

    def replace(self, **changes: object) -> SlamConfig:
        """A copy with top-level fields replaced (``cfg.replace(mode=SlamMode.MAP)``)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def with_particles(self, n: int) -> SlamConfig:
        return dataclasses.replace(self, filter=dataclasses.replace(self.filter, particles=n))


def carmen_profile(base: SlamConfig | None = None) -> SlamConfig:
    """Settings for CARMEN building logs (SICK LMS: 180 beams over 180°, 1 cm range resolution).

    Changes from the MBot defaults, each from the sensor: counter-clockwise beam angles (CARMEN's
    order), no deskew (a SICK sweep takes 13 ms), readings of 50 m and more mean "no return" in these logs
    (81.83 m fills the gaps); rays are traced to 20 m instead of the MBot's 5 m (a 0.5-1 degree SICK beam
    spreads over 18-35 cm at 20 m, a few cells; building corridors are longer than 5 m); the grid starts at
    20 m x 20 m and grows in 10 m steps.
    """
    b = base or SlamConfig()
    return dataclasses.replace(
        b,
        lidar=dataclasses.replace(
            b.lidar,
            theta_sign=1.0,
            timing=RayTiming.NONE,
            min_range_m=0.05,
            max_range_m=49.9,
            min_valid_rays=10,
        ),
        mapping=dataclasses.replace(
            b.mapping, max_range_m=20.0, width_m=20.0, height_m=20.0, grow_step_m=10.0
        ),
    )


def wean_profile(base: SlamConfig | None = None) -> SlamConfig:
    """Settings for the CMU Wean Hall logs: a 10 cm map, SICK-like laser 25 cm ahead of the centre.

    The laser's 180 readings run counter-clockwise from the right (instruct.txt); ranges are in cm in
    the file and converted by :mod:`mazebot.io.wean`; 8183 cm (the device's max) means no return.
    """
    b = base or SlamConfig()
    return dataclasses.replace(
        b,
        mode=SlamMode.LOCALIZE,
        lidar=dataclasses.replace(
            b.lidar,
            theta_sign=1.0,
            timing=RayTiming.NONE,
            min_range_m=0.05,
            max_range_m=81.0,
            sensor_x_m=0.25,
            min_valid_rays=10,
        ),
        # 10 cm cells and a rougher map (hand-made probabilities): a wider endpoint spread.
        sensor=dataclasses.replace(b.sensor, sigma_hit_m=0.1, max_dist_m=0.5),
        mapping=dataclasses.replace(b.mapping, meters_per_cell=0.1, max_range_m=20.0),
        # The map's unobserved interiors (rooms never entered) hold P(occupied) 0.52-0.65: not walls. An
        # obstacle is P > 0.78 (log-odds 20 on its 16-per-nat scale), the mirror of free_max_odds' P < 0.22.
        localize=dataclasses.replace(b.localize, map_occupied_above=20),
    )


class RobustKernel(enum.Enum):
    """The loss of a pose-graph edge on its Mahalanobis distance ``c = sqrt(eᵀ Ω e)`` (scale δ)."""

    NONE = "none"  # c² / 2
    HUBER = "huber"  # quadratic to δ, then linear: a false closure pulls with a bounded force
    CAUCHY = "cauchy"  # δ²/2 log(1 + c²/δ²): a false closure far from consistent pulls with almost none


class PoseGraphSolver(enum.Enum):
    GTSAM = "gtsam"  # GTSAM's Levenberg–Marquardt (pip install gtsam)
    SCIPY = "scipy"  # mazebot.slam.pose_graph.solve: sparse LM on scipy.sparse


@dataclass(frozen=True, slots=True)
class LoopClosureConfig:
    """The loop-closing back end (:mod:`mazebot.slam.backend`): submaps, the matcher, the pose graph.

    Nodes are the filter's poses every ``node_min_trans_m`` / ``node_min_rot_rad`` of its motion; every
    ``submap_nodes`` nodes make a submap. Each new node's scan is matched against the finished submaps
    more than ``min_loop_travel_m`` of travel behind it whose window reaches it.
    """

    node_min_trans_m: float = 0.2  # a node per 0.2 m or 0.2 rad (Cartographer's motion filter: 0.2 m)
    node_min_rot_rad: float = 0.2
    submap_nodes: int = 20  # nodes per submap (4 m of travel at the node spacing) ...
    # ... or fewer when they span this much travel: a submap is traced at the filter's relative poses,
    # whose error grows with the distance (the CARMEN logs' scans are ~1 m apart: 20 nodes were 20 m, and
    # closures against their far ends erred by 0.1 m on ACES).
    submap_travel_m: float = 5.0
    min_loop_travel_m: float = 5.0  # submaps within this travel behind a node are its local map, not a loop
    # The search window around the graph's estimate: the filter drifts by well under 1 m per loop on the
    # CARMEN logs (ATE 0.06-0.28 m without closure); Cartographer's constraint builder uses 7 m and 30°.
    window_xy_m: float = 1.5
    window_rad: float = 0.5
    # At most this many submaps are searched per node, those whose nodes came nearest it first (Intel:
    # 35,000 searches for 905 nodes without a budget). Unbounded by default: a budget of 3 cut CSAIL's
    # searches from 6623 to 1130 but left ACES (seed 0) without a single match (found 0, ATE 0.26 m).
    max_searches_per_node: int = 1000
    # ... and only those whose nodes came within this of the node's estimate: a scan matches the walls
    # seen from near where it is taken. Freiburg 079, tuning seed 1, first 2500 scans: 69 % of the
    # searches were farther than 5 m, and they made 6 % of the matches found (the found matches' distance:
    # median 1.5 m, 95th percentile 5.3 m). A large value (1e9) searches every submap in reach.
    search_near_m: float = 5.0
    # A submap is searched again only by a node at least this far (travel) or this far (heading) from the
    # last node that searched it: a scan a few decimetres on from the last one searched sees the same
    # walls, and its match against the same submap adds little (Cartographer samples each submap's
    # constraint searches at a fixed ratio, 0.3; a spacing in metres does not thin the logs whose scans
    # are already a metre apart, ACES, and thins Freiburg 079's, 0.2 m apart). 0 searches every node.
    search_spacing_m: float = 0.5
    search_spacing_rad: float = 0.5
    match_points: int = 180  # endpoints matched (evenly subsampled hits)
    match_max_range_m: float = 15.0  # endpoints farther than this are not matched (few cells apart in angle)
    hit_sigma_m: float = 0.05  # the hit field's spread: one 5 cm cell
    depth: int = 7  # branch-and-bound levels (blocks up to 64 cells: Cartographer's branch_and_bound_depth 7)
    # A closure needs this mean hit-field score, and the best pose more than ``exclude_m`` away must score
    # at least ``runner_up_margin`` lower (else the scan fits two places of the window: ambiguous).
    min_score: float = 0.55
    runner_up_margin: float = 0.05
    exclude_m: float = 0.4
    # A match becomes a closure when ``min_chain`` matches of distinct nodes among the last ``chain_nodes``
    # would move their nodes alike (within ``chain_agree_m`` and ``chain_agree_rad``), or when it agrees with
    # a closure accepted among them (slam_toolbox asks for a chain of 10 scans; see backend._confirm).
    min_chain: int = 3
    chain_nodes: int = 10
    # ... and only when those matches were made against at least ``min_chain_submaps`` different submaps,
    # and no other match of those nodes, nor a closure accepted among them, would move them otherwise
    # (backend._confirm): consecutive scans of a corridor slid along it agree with each other, but not with
    # the match of the same scans against the submap that really holds the place.
    min_chain_submaps: int = 2
    # A match must also be the unambiguous best of a window of +-verify_xy_m around it: a structure that
    # repeats with a period longer than the search window (a corridor's doorways every 2 m) shows only one
    # of its copies to the search; the larger window holds two. At twice window_xy_m or more it holds the
    # search window too (verify_holds_window), and one search answers for both
    # (backend.LoopClosure._runner_up).
    verify_xy_m: float = 3.0
    chain_agree_m: float = 0.15
    chain_agree_rad: float = 0.05
    # Edge standard deviations. Loop closures: a cell and about half a degree. The filter's relative poses
    # between nodes: a centimetre plus 5 % of the distance, half a degree plus 0.02 rad per metre.
    # How nodes are tied together (Hess et al. 2016 §V-A): False, each to the previous node by the
    # filter's step (a chain: the steps' errors add up); True, each to the anchor of the submap it was
    # drawn into, by its pose in that frame (Cartographer's structure: the filter's poses err by
    # centimetres against its own local map, an error that does not grow along a submap), and closures
    # tie a node to an old submap's anchor.
    submap_edges: bool = False
    loop_sigma_xy_m: float = 0.05
    loop_sigma_rad: float = 0.01
    odom_sigma_xy_m: float = 0.01
    odom_sigma_per_m: float = 0.05
    odom_sigma_rad: float = 0.01
    odom_sigma_rad_per_m: float = 0.02
    # A closure's covariance from its score surface (matcher.match_covariance): a window of +-cov_half_xy_m
    # and 2 cov_n_rad + 1 headings within +-cov_half_rad, the score counting as cov_information_points
    # independent endpoints (a 2 cm match std across a wall that half the endpoints see, with the 5 cm hit
    # field). Along a featureless corridor the window's half width bounds the std (0.5 m: 0.29 m).
    cov_half_xy_m: float = 0.5
    cov_half_rad: float = 0.05
    cov_n_rad: int = 3
    cov_information_points: float = 12.0
    # Off by default: on the ring-corridor test run it took the graph's ATE from 0.19 to 0.05 m, but on
    # CSAIL (seed 0, no filter correction) from 0.09 to 0.19 m.
    closure_covariance: bool = False
    kernel: RobustKernel = RobustKernel.HUBER
    kernel_delta: float = 1.0  # in standard deviations (the edges' Mahalanobis distance)
    solver: PoseGraphSolver = PoseGraphSolver.GTSAM
    optimize_every_nodes: int = 5  # after a closure, at most one optimisation per this many nodes
    # After an optimisation the filter takes the corrected pose and a map re-rendered from the nodes' scans
    # at the optimised poses (the filter then tracks against walls that no longer double). Off by default:
    # the offline run only solves the graph and keeps the filter as it is. Handing back (ATE against the
    # corrected poses, the filter's relocalisation off, seeds 0/1): ACES 0.281/0.167 m alone -> 0.116/0.160
    # with hand-back, 0.142/0.167 without; but CSAIL 0.093/0.105 -> 0.165/0.108 with, 0.093/0.105 without
    # (a correction moves the filter onto the graph's error, and the filter maps on from there).
    correct_filter: bool = False
    # ... and only when the correction sharpens the map round the robot: the scans of the nodes within
    # handback_radius_m of it (at most handback_max_nodes, the nearest) agree better with the map they
    # draw at the optimised poses than at the poses the filter's map was drawn at
    # (submaps.scan_consistency, the final choice's measure, kept local). A filter whose map is already
    # consistent keeps it: the graph's own drift over a building is then not handed to it.
    # Sharper means by handback_margin at least (a fraction of the filter's): two maps equally sharp
    # score a few per cent apart by chance (the cells' quantisation), and a hand-back on a coin flip
    # passes on the graph's drift (the Intel floor, explored: 32 of 123 solutions passed without it).
    handback_guard: bool = True
    handback_radius_m: float = 10.0
    handback_max_nodes: int = 150
    handback_margin: float = 0.05

    @property
    def verify_holds_window(self) -> bool:
        """The verify window, centred on a match, holds the whole search window (the match lies within
        ``window_xy_m`` of the search window's centre): at least twice as wide."""
        return self.verify_xy_m >= 2 * self.window_xy_m

    def __post_init__(self) -> None:
        positive(
            self,
            "node_min_trans_m",
            "node_min_rot_rad",
            "submap_travel_m",
            "window_xy_m",
            "verify_xy_m",
            "window_rad",
            "match_max_range_m",
            "hit_sigma_m",
            "exclude_m",
            "cov_half_xy_m",
            "cov_half_rad",
            "cov_information_points",
            "chain_agree_m",
            "chain_agree_rad",
            "loop_sigma_xy_m",
            "loop_sigma_rad",
            "odom_sigma_xy_m",
            "odom_sigma_rad",
            "kernel_delta",
        )
        non_negative(
            self,
            "cov_n_rad",
            "min_loop_travel_m",
            "search_spacing_m",
            "search_spacing_rad",
            "search_near_m",
            "handback_radius_m",
            "runner_up_margin",
            "odom_sigma_per_m",
            "odom_sigma_rad_per_m",
        )
        at_least(self, 2, "submap_nodes")
        at_least(
            self,
            1,
            "depth",
            "match_points",
            "max_searches_per_node",
            "handback_max_nodes",
            "optimize_every_nodes",
            "min_chain",
            "chain_nodes",
            "min_chain_submaps",
        )
        fraction(self, "min_score", "handback_margin")
        instance(self, "kernel", RobustKernel)
        instance(self, "solver", PoseGraphSolver)
