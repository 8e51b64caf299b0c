"""The exploration state machine (seed §II-E), as a pure class driven by ``step(now, map, pose)``.

States (:class:`ExplorationState`), with the wire codes of ``exploration_status_t``:

* ``INITIALIZING`` (0): wait for the first map and pose (a map showing free space near the pose: SLAM
  may publish an empty map before its first scan); that pose is *home*.
* ``EXPLORING_MAP`` (1): find frontiers (:mod:`.frontiers`), pick a target (:mod:`.targets`) by the
  planner's real path length, drive there; replan as the map grows; blacklist what fails.
* ``RETURNING_HOME`` (2): drive to the home pose (position *and* heading as the final waypoint) until
  within ``home_tolerance_m``, and stays there for ``home_settle_s``: the robot is not stopped the moment
  it enters the tolerance but left to finish the path, whose last waypoint is the exact home pose.
* ``COMPLETED_EXPLORATION`` (3): explored and home (or escaped). Terminal.
* ``FAILED_EXPLORATION`` (4): no path home, or nothing explored at all (walled in). Terminal.
* ``ESCAPING`` (mazebot's, escape mode): drive out of the maze through its exit (:mod:`.escape`). On the
  wire it is sent as **RETURNING_HOME** (2): both mean "exploration is over, driving to the final goal",
  which is what an MBot client showing ``exploration_status_t`` needs to know; the summary's ``escaped``
  field records that the final goal was the outside. (EXPLORING_MAP was rejected: after an exploration
  reported COMPLETE, a client would see it start again.)

**Status codes**, as the MBot does it (botlab ``Exploration::executeStateMachine``): every step runs the
current state; a state that continues reports ``IN_PROGRESS``; a state that ends reports ``COMPLETE``
(it reached its goal) or ``FAILED``, and the next state runs in the same step, so one step can report
several ``(state, status)`` pairs, all of which are published in order. The terminal states report
``COMPLETE`` / ``FAILED`` forever.

**Exploring**, evaluated when there is no target, every ``replan_period_s``, or early when the map has
changed by ``replan_changed_cells`` cells:

1. path lengths from the robot over safe cells (:meth:`Planner.path_lengths_from`; the robot's pose is
   moved to the nearest safe cell within the planner's ``start_snap_radius_m`` first, as the planner node
   does with the same config);
2. frontiers and one target each (:class:`~.targets.TargetField`); cells within ``blacklist_radius_m``
   of a failed or already-reached target are not candidates, so such a frontier gets another target;
3. the current target is re-scored; **progress**: if ``max(path length, straight distance)`` to it has
   not dropped by ``progress_epsilon_m`` for ``progress_timeout_s``, it is blacklisted;
4. :func:`~.targets.choose_target` with hysteresis ``switch_margin_m``; a new target is sent as a plan
   request; the same target is re-sent every ``replan_period_s`` while the map keeps changing, so the
   planner replans on the grown map.

A target is *reached* within ``target_reached_m``; it is then recorded (summary ``targets_visited``;
``targets`` lists every target chosen and how it ended) and never chosen again (its frontier, if it is
still there, could not be cleared from there). Exploration is over when no target remains for
``done_confirm_s`` (one more map update, so the last scan counts) or after ``max_consecutive_failures``
failed targets in a row. It then goes home (or escapes) — unless nothing was achieved: no target ever
reached and the robot never moved ``min_travel_m`` from home, which is the walled-in case and ends in
``FAILED_EXPLORATION`` (seed: "no valid paths to remaining frontiers").

**Returning home** fails after ``max_home_attempts`` plan failures (the planner node's empty path is the
judge of "no path home") or progress timeouts; each failure re-sends the home goal from where the robot is.

**Escape** (``escape=True``): after exploring (or at the first exit seen with ``escape_early=True``) the
robot plans to the exit goal of :func:`~.escape.find_exit` and drives there (state ESCAPING). On arrival
the goal is checked again against the grown map; if it still lies outside the maze the run ends in
``COMPLETED_EXPLORATION`` with ``escaped=True``, otherwise that goal is blacklisted and another exit (or
more exploring) follows. With escape on and an exit known, targets outside the maze's wall box are left
to the escape rather than explored (the free margin round the maze need not be mapped); with no exit known
they are explored like any other, since the box may be cut short and "outside" still be maze. No
reachable exit: the robot returns home instead (``escaped=False``). ESCAPING ends in FAILED (and the
explorer goes back to EXPLORING_MAP, or home) when its exits run out.

The core plans nothing itself: it asks for paths (:class:`Action` ``PLAN``) and is told when one failed
(:meth:`Explorer.notify_plan_failed`); the node turns that into ``PLAN_REQUEST`` and the handshake.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..geometry import Pose2D
from ..grid import OccupancyGrid
from ..planning import Planner, PlannerConfig
from ..robot import ROBOT_RADIUS_M
from .escape import CellBox, ExitGoal, find_exit, is_outside, maze_box
from .frontiers import Frontier, find_frontiers
from .targets import Blacklist, Target, TargetField, choose_target, heading_towards


class ExplorationState(enum.IntEnum):
    """Explorer states; values 0..4 are ``exploration_status_t.STATE_*``, ESCAPING is mazebot's."""

    INITIALIZING = 0
    EXPLORING_MAP = 1
    RETURNING_HOME = 2
    COMPLETED_EXPLORATION = 3
    FAILED_EXPLORATION = 4
    ESCAPING = 5

    @property
    def wire(self) -> int:
        """The ``exploration_status_t.state`` code sent for this state (ESCAPING -> RETURNING_HOME)."""
        return int(ExplorationState.RETURNING_HOME) if self is ExplorationState.ESCAPING else int(self)

    @property
    def terminal(self) -> bool:
        return self in (ExplorationState.COMPLETED_EXPLORATION, ExplorationState.FAILED_EXPLORATION)


class ExplorationStatus(enum.IntEnum):
    """``exploration_status_t.STATUS_*``."""

    IN_PROGRESS = 0
    COMPLETE = 1
    FAILED = 2


class CommandKind(enum.Enum):
    """What the node should do with the robot now."""

    NONE = "none"  # nothing new: keep following the current path
    PLAN = "plan"  # request a path to ``Action.goal`` (new goal, or the same one on a grown map)
    STOP = "stop"  # stop the robot (an empty path)


@dataclass(frozen=True, slots=True)
class StatusReport:
    """One ``(state, status)`` pair to publish."""

    state: ExplorationState
    status: ExplorationStatus


@dataclass(frozen=True, slots=True)
class Action:
    """The result of one :meth:`Explorer.step`.

    Attributes:
        reports: The ``(state, status)`` pairs of every state run in this step, in order.
        command: What to do with the robot.
        goal: The goal pose (metres, radians) when ``command`` is PLAN.
    """

    reports: tuple[StatusReport, ...]
    command: CommandKind = CommandKind.NONE
    goal: Pose2D | None = None


def _default_planner() -> PlannerConfig:
    # Unknown cells are not obstacles (the planner's default, the course checker's rule): with them as
    # obstacles, every LIDAR hole in a corridor is inflated into a block, and a frontier behind one looks
    # unreachable, ending exploration early. unknown_is_obstacle=True (paths only through known free
    # space) works too when the planner node gets the same config. A start moved up to 3 robot radii:
    # SLAM's pose error (seed §III: RMSE ~0.114 m) can put the robot inside a wall's inflation, and it
    # must still be able to leave. The planner node must use this same config for the reachability judged
    # here to hold (see the node's docs).
    return PlannerConfig(start_snap_radius_m=3.0 * ROBOT_RADIUS_M)


@dataclass(frozen=True, slots=True)
class ExplorerConfig:
    """Exploration settings (metres, seconds). Each default's source or reason is given beside it.

    Attributes:
        planner: Planner settings used to judge reachability; give the planner node the same.
        min_frontier_size_m: Smallest frontier kept (metres of frontier cells).
        min_unknown_area_m2: Smallest unknown region that counts as unexplored space (square metres).
        target_search_radius_m: How far from its frontier a target may lie (metres).
        gain_per_m: λ of the cost ``path_length - λ size`` (see :mod:`.targets`).
        switch_margin_m: Hysteresis: a new target must be cheaper by this much (metres of cost).
        blacklist_radius_m: Radius around failed or reached targets where no target is chosen (metres).
        target_reached_m: A frontier target counts as reached within this distance (metres).
        home_tolerance_m: Home is reached within this distance (metres).
        home_settle_s: ... and after staying within it this long (seconds), so the path is finished.
        replan_period_s: Evaluate frontiers (and refresh the path on a changed map) this often (seconds).
        replan_changed_cells: Evaluate early when this many cells changed class since the last evaluation.
        progress_timeout_s: No progress towards the target for this long blacklists it (seconds).
        progress_epsilon_m: Decrease of the remaining distance that counts as progress (metres).
        done_confirm_s: Exploration ends only after no target was found for this long (seconds).
        max_consecutive_failures: Give up exploring after this many failed targets in a row.
        max_home_attempts: Fail after this many failed attempts to get home in a row.
        min_travel_m: Moving less than this from home, having reached nothing, means "walled in".
        escape: Drive out of the maze through its exit instead of returning home.
        escape_early: Escape as soon as an exit is seen, not only once exploration is over.
        escape_margin_m: How far past the maze's walls an exit goal must lie (metres).
        escape_merge_cells: Dilation (cells) joining wall pieces when finding the maze's extent.
        escape_min_wall_fraction: Wall components smaller than this fraction are ignored (see :mod:`.escape`).
        escape_min_ring_coverage: Fraction of its box's border a wall component must cover to be the maze.
        escape_min_side_coverage: Fraction of each side of its box it must cover.
    """

    planner: PlannerConfig = field(default_factory=_default_planner)
    # Three cells at 5 cm: drops one- and two-cell speckle (a ray grazing a wall); explore_lite's 0.75 m
    # suits corridors of metres, not a maze of 0.4 m corridors, where a side opening seen at an angle
    # shows only a few frontier cells (mazebot choice).
    min_frontier_size_m: float = 0.15
    # The robot's footprint (pi r^2 = 0.031 m², 13 cells at 5 cm): a smaller unknown pocket (between far
    # LIDAR rays, in a corner) hides nothing the robot could drive into (mazebot choice).
    min_unknown_area_m2: float = math.pi * ROBOT_RADIUS_M**2
    # Safe cells keep the robot radius (0.1 m, 3 cells with the boundary) from walls (and, with unknown as
    # obstacles, from unknown cells); 0.4 m leaves room for a target in front of a frontier in a 0.4 m
    # corridor either way, and the LIDAR sees the frontier from there (mazebot choice).
    target_search_radius_m: float = 0.4
    gain_per_m: float = 1.0 / 3.0  # explore_lite params.yaml: gain_scale 1.0 / potential_scale 3.0
    # Above the jitter of a path length between map updates (a few cells, ~0.15 m) and of the gain term
    # when a frontier grows by a metre (λ · 1 m = 0.33 m) (mazebot choice).
    switch_margin_m: float = 0.5
    blacklist_radius_m: float = 0.25  # explore_lite goalOnBlacklist: 5 cells at 0.05 m
    # Wider than a path follower's stopping tolerance so a robot that stops at the end of its path has
    # reached it; botlab's exploration forks use 0.025-0.1 m (kReachedPositionThreshold) (mazebot choice).
    target_reached_m: float = 0.15
    home_tolerance_m: float = 0.05  # botlab kReachedPositionThreshold 0.05 m; the job's home error target
    # Two SLAM pose updates at 2-5 Hz; the last 5 cm at the controller's approach speed take less (mazebot
    # choice).
    home_settle_s: float = 1.0
    # explore_lite re-plans at planner_frequency: 1 Hz by default, 0.25 Hz in m-explore-ros2's params.yaml;
    # 3 s lies between (mazebot choice): the MBot drives 0.6 m at 0.2 m/s (seed §II-B-4) in that time.
    replan_period_s: float = 3.0
    replan_changed_cells: int = 200  # 0.5 m² at 5 cm: a new stretch of corridor (mazebot choice)
    progress_timeout_s: float = 30.0  # explore_lite progress_timeout default
    progress_epsilon_m: float = 0.05  # one cell at 5 cm: path lengths move in cell steps
    done_confirm_s: float = 1.0  # about two SLAM map updates (mazebot choice)
    max_consecutive_failures: int = 5  # mazebot choice: 5 x 30 s timeouts is long enough to give up
    max_home_attempts: int = 3  # mazebot choice
    min_travel_m: float = 2.0 * ROBOT_RADIUS_M  # one robot diameter
    escape: bool = False
    escape_early: bool = False
    # The middle of mazebot's generated free margin (one 0.5 m maze cell): the disc ends 0.15 m past the
    # outer wall's face, and the cell keeps the robot radius from the world's edge (mazebot choice).
    escape_margin_m: float = 0.25
    escape_merge_cells: int = 2  # bridges gaps < 0.2 m (4 cells): narrower than the robot, never an exit
    escape_min_wall_fraction: float = 0.25  # mazebot choice, see escape.py
    escape_min_ring_coverage: float = 0.75  # a maze's outer wall: ~0.95; an L-shaped piece: ~0.5
    escape_min_side_coverage: float = 0.5  # a dead end's open side: ~0.3 (see escape.py)

    def __post_init__(self) -> None:
        positive = ("min_frontier_size_m", "target_search_radius_m", "blacklist_radius_m", "target_reached_m",
                    "home_tolerance_m", "replan_period_s", "progress_timeout_s", "escape_margin_m")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"exploration {name} must be a positive number, got {v}")
        nonneg = ("gain_per_m", "switch_margin_m", "progress_epsilon_m", "home_settle_s", "done_confirm_s",
                  "min_unknown_area_m2",
                  "min_travel_m", "escape_min_wall_fraction", "escape_min_ring_coverage",
                  "escape_min_side_coverage")
        for name in nonneg:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"exploration {name} must be a number >= 0, got {v}")
        for name in ("max_consecutive_failures", "max_home_attempts"):
            if getattr(self, name) < 1:
                raise ConfigError(f"exploration {name} must be at least 1, got {getattr(self, name)}")
        if self.replan_changed_cells < 1 or self.escape_merge_cells < 0:
            raise ConfigError("exploration replan_changed_cells must be >= 1 and escape_merge_cells >= 0")


@dataclass(slots=True)
class TargetRecord:
    """One frontier target pursued and how it ended.

    Attributes:
        x: Target x (metres).
        y: Target y (metres).
        chosen_s: When it was chosen (seconds).
        outcome: "pursued" (still), "reached", "cleared" (its frontier was explored before arrival),
            "switched" (a cheaper target by more than the margin), "failed: <reason>", or "abandoned"
            (exploration ended).
        ended_s: When it ended (seconds), None while pursued.
    """

    x: float
    y: float
    chosen_s: float
    outcome: str = "pursued"
    ended_s: float | None = None


@dataclass(slots=True)
class _Evaluation:
    """What one evaluation of the map found."""

    planner: Planner
    lengths: NDArray[np.float64]
    frontiers: list[Frontier]
    field: TargetField
    box: CellBox | None
    exit: ExitGoal | None


def _classes(grid: OccupancyGrid) -> NDArray[np.int8]:
    return np.sign(grid.cells).astype(np.int8)


class Explorer:
    """The exploration state machine. Feed it with :meth:`step`; see the module docstring.

    Args:
        config: Exploration settings.
    """

    def __init__(self, config: ExplorerConfig | None = None) -> None:
        self.config = config if config is not None else ExplorerConfig()
        self.state = ExplorationState.INITIALIZING
        self.status = ExplorationStatus.IN_PROGRESS
        self.home: Pose2D | None = None
        self.pose: Pose2D | None = None
        self.grid: OccupancyGrid | None = None
        self.goal: Pose2D | None = None  # the goal last requested
        self.target: Target | None = None  # the frontier target pursued (EXPLORING_MAP)
        self.exit_goal: ExitGoal | None = None  # the exit pursued (ESCAPING)
        self.blacklist = Blacklist(self.config.blacklist_radius_m)  # targets that failed
        self.reached = Blacklist(self.config.blacklist_radius_m)  # targets reached: not chosen again
        self.targets_visited: list[tuple[float, float]] = []  # reached
        self.history: list[TargetRecord] = []  # every target chosen, with its outcome
        self.escaped = False
        self.transitions: list[tuple[float, ExplorationState, ExplorationState]] = []
        self.frontiers: list[Frontier] = []  # of the last evaluation, for display
        self.counts: dict[str, int] = {
            "evaluations": 0, "plan_requests": 0, "targets_chosen": 0, "target_switches": 0,
            "path_refreshes": 0, "progress_timeouts": 0, "plan_failures": 0, "relocalizations": 0,
        }
        self._planner: Planner | None = None
        self._planner_grid: OccupancyGrid | None = None
        self._eval_classes: NDArray[np.int8] | None = None
        self._request_classes: NDArray[np.int8] | None = None
        self._last_eval_s = -math.inf
        self._last_request_s = -math.inf
        self._force_eval = True
        self._best_remaining = math.inf
        self._last_progress_s = 0.0
        self._empty_since_s: float | None = None
        self._failures = 0  # consecutive failed targets
        self._home_failures = 0
        self._escape_failures = 0  # exits failed in a row
        self._home_since_s: float | None = None  # since when the robot is within the home tolerance
        self._home_why = ""
        self.reason = ""  # why the last phase ended (summary "reason")
        self._max_travel_m = 0.0
        self._command = CommandKind.NONE
        self._command_goal: Pose2D | None = None
        self._resend = False
        self._last_lengths: NDArray[np.float64] | None = None

    # ------------------------------------------------------------------ public

    @property
    def done(self) -> bool:
        """Whether the explorer is in a terminal state."""
        return self.state.terminal

    def step(self, now_s: float, grid: OccupancyGrid | None, pose: Pose2D | None) -> Action:
        """Run the state machine once.

        Args:
            now_s: Current time (seconds).
            grid: The latest SLAM map, or None if none has arrived (a new object means a new map).
            pose: The latest SLAM pose, or None.

        Returns:
            The :class:`Action`: status reports to publish and what to do with the robot.
        """
        if grid is not None:
            self.grid = grid
        if pose is not None:
            self.pose = pose
            if self.home is not None:
                self._max_travel_m = max(self._max_travel_m, self.home.distance(pose))
        self._command, self._command_goal = CommandKind.NONE, None
        reports: list[StatusReport] = []
        for _ in range(8):  # bounded: each transition moves on; ESCAPING <-> EXPLORING at most once a step
            state = self.state
            status, nxt = self._run(state, now_s)
            reports.append(StatusReport(state, status))
            self.status = status
            if nxt is state:
                break
            self._enter(nxt, now_s)
        return Action(tuple(reports), self._command, self._command_goal)

    def notify_relocalized(self, now_s: float) -> None:
        """The SLAM was lost and has relocalized: the pose jumped, so the path in hand was planned from
        somewhere else. Ask for the current goal again at once, and look at the frontiers again."""
        self.counts["relocalizations"] += 1
        self._force_eval = True
        if self.goal is not None and not self.state.terminal:
            self._request(self.goal, now_s)

    def notify_plan_failed(self, now_s: float, reason: str = "no path") -> None:
        """The planner found no path to the goal last requested (or the request went unanswered)."""
        self.counts["plan_failures"] += 1
        if self.state is ExplorationState.EXPLORING_MAP and self.target is not None:
            self._fail_target(now_s, reason)
        elif self.state is ExplorationState.ESCAPING and self.exit_goal is not None:
            self.blacklist.add(self.exit_goal.x, self.exit_goal.y, now_s, f"exit: {reason}")
            self._escape_failures += 1
            self.exit_goal = None
            self._force_eval = True
        elif self.state is ExplorationState.RETURNING_HOME:
            self._home_failures += 1
            self._home_why = f"{reason} to home"
            self._resend = True

    def summary(self) -> dict[str, Any]:
        """A plain-data summary of the run so far (for the explore job's report)."""
        home_error = None if self.home is None or self.pose is None else self.home.distance(self.pose)
        return {
            "final_state": self.state.name,
            "status": self.status.name,
            "reason": self.reason,
            "escaped": self.escaped,
            "home": None if self.home is None else (self.home.x, self.home.y, self.home.theta),
            "home_error_m": home_error,
            "targets_visited": list(self.targets_visited),
            "targets": [
                {"x": r.x, "y": r.y, "chosen_s": r.chosen_s, "outcome": r.outcome, "ended_s": r.ended_s}
                for r in self.history
            ],
            "blacklist_size": len(self.blacklist),
            "blacklist": [(e.x, e.y, e.reason) for e in self.blacklist.entries],
            "replans": self.counts["target_switches"] + self.counts["path_refreshes"],
            "exit": None if self.exit_goal is None else (self.exit_goal.x, self.exit_goal.y),
            "max_travel_from_home_m": self._max_travel_m,
            "transitions": [(t, a.name, b.name) for t, a, b in self.transitions],
            **self.counts,
        }

    # ------------------------------------------------------------------ machinery

    def _run(self, state: ExplorationState, now_s: float) -> tuple[ExplorationStatus, ExplorationState]:
        if state is ExplorationState.INITIALIZING:
            return self._initializing()
        if state is ExplorationState.EXPLORING_MAP:
            return self._exploring(now_s)
        if state is ExplorationState.RETURNING_HOME:
            return self._returning_home(now_s)
        if state is ExplorationState.ESCAPING:
            return self._escaping(now_s)
        if state is ExplorationState.COMPLETED_EXPLORATION:
            return ExplorationStatus.COMPLETE, state
        return ExplorationStatus.FAILED, state

    def _enter(self, state: ExplorationState, now_s: float) -> None:
        self.transitions.append((now_s, self.state, state))
        self.state = state
        self._force_eval = True
        self._empty_since_s = None
        self._best_remaining = math.inf
        self._last_progress_s = now_s
        self.goal = None
        if state is not ExplorationState.EXPLORING_MAP:
            if self.target is not None:
                self._end_target("abandoned", now_s)
            self.target = None
        if state.terminal:
            self._issue(CommandKind.STOP, None)
        elif state is ExplorationState.RETURNING_HOME:
            self._home_failures = 0
        elif state is ExplorationState.ESCAPING and self.exit_goal is not None:
            self._pursue_exit(self.exit_goal, self._last_lengths, now_s)
            self._force_eval = False  # the exit was found by this step's evaluation

    def _issue(self, kind: CommandKind, goal: Pose2D | None) -> None:
        self._command, self._command_goal = kind, goal

    def _request(self, goal: Pose2D, now_s: float) -> None:
        """Ask for a path to ``goal`` now."""
        self.goal = goal
        self._issue(CommandKind.PLAN, goal)
        self.counts["plan_requests"] += 1
        self._last_request_s = now_s
        self._request_classes = None if self.grid is None else _classes(self.grid)

    def _map_changed(self, since: NDArray[np.int8] | None) -> int:
        """Cells whose class (occupied / free / unknown) changed since ``since`` (all cells if unknown)."""
        if self.grid is None:
            return 0
        if since is None or since.shape != self.grid.cells.shape:
            return int(self.grid.cells.size)
        return int(np.count_nonzero(_classes(self.grid) != since))

    def _refresh_due(self, now_s: float) -> bool:
        """Re-send the same goal: ``replan_period_s`` passed and the map changed since the last request."""
        if now_s - self._last_request_s < self.config.replan_period_s:
            return False
        return self._map_changed(self._request_classes) > 0

    def _eval_due(self, now_s: float) -> bool:
        if self._force_eval or now_s - self._last_eval_s >= self.config.replan_period_s:
            return True
        return self._map_changed(self._eval_classes) >= self.config.replan_changed_cells

    def _planner_now(self) -> Planner:
        assert self.grid is not None
        if self._planner is None or self._planner_grid is not self.grid:
            self._planner = Planner(self.grid, self.config.planner)
            self._planner_grid = self.grid
        return self._planner

    def _evaluate(self, now_s: float) -> _Evaluation:
        """Path lengths, frontiers, targets and (in escape mode) the maze box and exit, for this instant."""
        assert self.grid is not None and self.pose is not None and self.home is not None
        cfg = self.config
        grid = self.grid
        planner = self._planner_now()
        start = planner.nearest_safe_cell((self.pose.x, self.pose.y), cfg.planner.start_snap_radius_m)
        if start is None:
            lengths = np.full(grid.spec.shape, np.inf)
        else:
            lengths = planner.path_lengths_from(grid.spec.cell_to_world_scalar(*start))
        mpc = grid.spec.meters_per_cell
        min_cells = max(1, math.ceil(cfg.min_frontier_size_m / mpc - 1e-9))
        min_unknown = max(1, math.ceil(cfg.min_unknown_area_m2 / (mpc * mpc) - 1e-9))
        frontiers = find_frontiers(grid, min_cells, min_unknown)
        excluded = self._blacklisted_mask(grid)
        tf = self._target_field(planner, lengths, frontiers, excluded)
        box = exit_goal = None
        if cfg.escape:
            home_cell = grid.spec.world_to_cell_scalar(self.home.x, self.home.y)
            box = maze_box(grid, home_cell, merge_cells=cfg.escape_merge_cells,
                           min_wall_fraction=cfg.escape_min_wall_fraction,
                           min_ring_coverage=cfg.escape_min_ring_coverage,
                           min_side_coverage=cfg.escape_min_side_coverage,
                           frame_cells=self._frame_cells(grid.spec.meters_per_cell))
            if box is not None and self._escape_failures < cfg.max_consecutive_failures:
                exit_goal = find_exit(grid, box, planner.safe, lengths, cfg.escape_margin_m,
                                      excluded=excluded)
        self.frontiers = frontiers
        self.counts["evaluations"] += 1
        self._last_eval_s = now_s
        self._eval_classes = _classes(grid)
        self._force_eval = False
        self._last_lengths = lengths
        return _Evaluation(planner, lengths, frontiers, tf, box, exit_goal)

    def _frame_cells(self, meters_per_cell: float) -> int:
        """The frame of :func:`~.escape.maze_box`: escape margin plus robot radius, in cells."""
        cfg = self.config
        return max(1, math.floor((cfg.escape_margin_m + cfg.planner.robot_radius_m) / meters_per_cell + 1e-9))

    def _target_field(self, planner: Planner, lengths: NDArray[np.float64], frontiers: list[Frontier],
                      excluded: NDArray[np.bool_] | None) -> TargetField:
        assert self.grid is not None
        cfg = self.config
        return TargetField(frontiers, self.grid.free, planner.safe, lengths, self.grid.spec,
                           search_radius_m=cfg.target_search_radius_m, gain_per_m=cfg.gain_per_m,
                           excluded=excluded)

    def _blacklisted_mask(self, grid: OccupancyGrid) -> NDArray[np.bool_] | None:
        entries = self.blacklist.entries + self.reached.entries
        if not entries:
            return None
        h, w = grid.spec.shape
        cx, cy = grid.spec.cell_to_world(np.arange(w), np.arange(h))
        gx, gy = np.meshgrid(cx, cy)
        mask = np.zeros((h, w), dtype=bool)
        r2 = self.config.blacklist_radius_m ** 2
        for e in entries:
            mask |= (gx - e.x) ** 2 + (gy - e.y) ** 2 <= r2
        return mask

    def _remaining(self, lengths: NDArray[np.float64], cell: tuple[int, int], x: float, y: float) -> float:
        """Progress measure: max(path length from the robot, straight-line distance) to a goal (metres)."""
        assert self.pose is not None
        return max(float(lengths[cell[1], cell[0]]), math.hypot(x - self.pose.x, y - self.pose.y))

    def _progress_timed_out(self, now_s: float, remaining: float) -> bool:
        if remaining < self._best_remaining - self.config.progress_epsilon_m:
            self._best_remaining = remaining
            self._last_progress_s = now_s
            return False
        return now_s - self._last_progress_s > self.config.progress_timeout_s

    def _end_target(self, outcome: str, now_s: float) -> None:
        if self.history and self.history[-1].outcome == "pursued":
            self.history[-1].outcome = outcome
            self.history[-1].ended_s = now_s

    def _fail_target(self, now_s: float, reason: str) -> None:
        assert self.target is not None
        self._end_target(f"failed: {reason}", now_s)
        self.blacklist.add(self.target.x, self.target.y, now_s, reason)
        self._failures += 1
        self.target = None
        self._force_eval = True
        self._issue(CommandKind.STOP, None)

    def _goal_for(self, t: Target, frontiers: list[Frontier]) -> Pose2D:
        """Goal pose of a frontier target: face the frontier's centroid."""
        default = 0.0 if self.pose is None else self.pose.theta
        return Pose2D(t.x, t.y, heading_towards(t.xy, frontiers[t.frontier_index].centroid_xy, default))

    def _achieved_nothing(self) -> bool:
        return not self.targets_visited and self._max_travel_m < self.config.min_travel_m

    @staticmethod
    def _room_to_move_m(lengths: NDArray[np.float64]) -> float:
        """The longest safe path from the robot (metres): 0 when it cannot move at all."""
        finite = lengths[np.isfinite(lengths)]
        return float(finite.max()) if finite.size else 0.0

    # ------------------------------------------------------------------ states

    def _map_shows_the_robot(self) -> bool:
        """Whether the map has a free cell within the planner's start snap radius of the pose.

        SLAM's first map may be published before any scan was added (all unknown); exploring it would find
        nothing and end as "walled in".
        """
        assert self.grid is not None and self.pose is not None
        spec = self.grid.spec
        r = max(self.config.planner.start_snap_radius_m, spec.meters_per_cell)
        ix0, iy0 = spec.world_to_cell_scalar(self.pose.x - r, self.pose.y - r)
        ix1, iy1 = spec.world_to_cell_scalar(self.pose.x + r, self.pose.y + r)
        ix0, iy0 = max(ix0, 0), max(iy0, 0)
        ix1, iy1 = min(ix1, spec.width - 1), min(iy1, spec.height - 1)
        return ix0 <= ix1 and iy0 <= iy1 and bool((self.grid.cells[iy0:iy1 + 1, ix0:ix1 + 1] < 0).any())

    def _initializing(self) -> tuple[ExplorationStatus, ExplorationState]:
        if self.grid is None or self.pose is None or not self._map_shows_the_robot():
            return ExplorationStatus.IN_PROGRESS, ExplorationState.INITIALIZING
        self.home = self.pose
        return ExplorationStatus.COMPLETE, ExplorationState.EXPLORING_MAP

    def _exploring(self, now_s: float) -> tuple[ExplorationStatus, ExplorationState]:
        cfg = self.config
        assert self.pose is not None
        stay = (ExplorationStatus.IN_PROGRESS, ExplorationState.EXPLORING_MAP)
        if self.target is not None and math.hypot(self.target.x - self.pose.x,
                                                  self.target.y - self.pose.y) <= cfg.target_reached_m:
            self.targets_visited.append(self.target.xy)
            self._end_target("reached", now_s)
            self.reached.add(self.target.x, self.target.y, now_s, "reached")
            self._failures = 0
            self.target = None
            self._force_eval = True
        if not self._eval_due(now_s):
            return stay
        ev = self._evaluate(now_s)
        if cfg.escape and cfg.escape_early and ev.exit is not None:
            self.exit_goal = ev.exit
            self.reason = "an exit was seen: escaping"
            return ExplorationStatus.COMPLETE, ExplorationState.ESCAPING

        current: Target | None = None
        if self.target is not None:
            current = ev.field.score_cell(*self.target.cell)
            if current is not None:
                remaining = self._remaining(ev.lengths, current.cell, current.x, current.y)
                if self._progress_timed_out(now_s, remaining):
                    self.counts["progress_timeouts"] += 1
                    self._fail_target(now_s, "progress timeout")
                    current = None
                    assert self.grid is not None  # targets again, without the one that just failed
                    ev.field = self._target_field(ev.planner, ev.lengths, ev.frontiers,
                                                  self._blacklisted_mask(self.grid))
        candidates = list(ev.field.targets)  # blacklisted and reached cells are already excluded
        if cfg.escape and ev.box is not None and ev.exit is not None:  # leave the outside to the escape
            box = ev.box
            candidates = [t for t in candidates if box.contains(*t.cell)]
        chosen = choose_target(candidates, current, cfg.switch_margin_m)
        if self._failures >= cfg.max_consecutive_failures:
            chosen = None

        if chosen is None:
            if self.target is not None:  # the current target is no longer a target (cleared or unsafe)
                self._end_target("cleared", now_s)
                self.target = None
                self._issue(CommandKind.STOP, None)
            if self._empty_since_s is None:
                self._empty_since_s = now_s
            waiting = now_s - self._empty_since_s < cfg.done_confirm_s - 1e-9
            if waiting and self._failures < cfg.max_consecutive_failures:
                self._force_eval = True  # look again on the next step
                return stay
            if self._failures >= cfg.max_consecutive_failures:
                why = f"gave up after {self._failures} failed targets in a row"
            elif ev.frontiers:
                why = f"no reachable frontier left ({len(ev.frontiers)} unreachable or blacklisted)"
            else:
                why = "no frontier left"
            if cfg.escape and ev.exit is not None:  # an exit is reachable: not walled in
                self.exit_goal = ev.exit
                self.reason = f"{why}: escaping"
                return ExplorationStatus.COMPLETE, ExplorationState.ESCAPING
            if self._achieved_nothing() and self._room_to_move_m(ev.lengths) < cfg.min_travel_m:
                # Walled in: nothing explored and nowhere to go. A room seen whole from the start (no
                # frontier, but safe space to move in) is explored, not failed.
                self.reason = f"walled in: {why}, and the robot never got anywhere"
                return ExplorationStatus.FAILED, ExplorationState.FAILED_EXPLORATION
            self.reason = f"{why}: returning home"
            return ExplorationStatus.COMPLETE, ExplorationState.RETURNING_HOME

        self._empty_since_s = None
        if current is None or chosen.cell != current.cell:
            if current is not None:
                self.counts["target_switches"] += 1
                self._end_target("switched", now_s)
            elif self.target is not None:
                self._end_target("cleared", now_s)
            self.target = chosen
            self.history.append(TargetRecord(chosen.x, chosen.y, now_s))
            self.counts["targets_chosen"] += 1
            self._best_remaining = self._remaining(ev.lengths, chosen.cell, chosen.x, chosen.y)
            self._last_progress_s = now_s
            self._request(self._goal_for(chosen, ev.frontiers), now_s)
        else:
            self.target = chosen
            if self._refresh_due(now_s) and self.goal is not None:
                self.counts["path_refreshes"] += 1
                self._request(self.goal, now_s)
        return stay

    def _returning_home(self, now_s: float) -> tuple[ExplorationStatus, ExplorationState]:
        cfg = self.config
        assert self.pose is not None and self.home is not None
        stay = (ExplorationStatus.IN_PROGRESS, ExplorationState.RETURNING_HOME)
        home = self.home
        if home.distance(self.pose) <= cfg.home_tolerance_m:
            if self._home_since_s is None:
                self._home_since_s = now_s
            if now_s - self._home_since_s >= cfg.home_settle_s - 1e-9:
                self.reason = f"explored and home (within {cfg.home_tolerance_m:g} m)"
                return ExplorationStatus.COMPLETE, ExplorationState.COMPLETED_EXPLORATION
        else:
            self._home_since_s = None
        if self._home_failures >= cfg.max_home_attempts:
            self.reason = f"could not get home: {self._home_why} ({self._home_failures} attempts)"
            return ExplorationStatus.FAILED, ExplorationState.FAILED_EXPLORATION
        if self.goal is None or self._resend:  # first step here, or the last request failed
            self._resend = False
            self._request(home, now_s)
        if not self._eval_due(now_s):
            return stay
        # The planner node is the judge of "no path" (notify_plan_failed); here only progress is checked.
        ev = self._evaluate(now_s)
        cell = ev.planner.nearest_safe_cell((home.x, home.y), cfg.planner.goal_snap_radius_m)
        length = math.inf if cell is None else float(ev.lengths[cell[1], cell[0]])
        straight = home.distance(self.pose)
        remaining = max(length, straight) if math.isfinite(length) else straight
        if self._progress_timed_out(now_s, remaining):
            self.counts["progress_timeouts"] += 1
            self._home_failures += 1
            self._home_why = "no progress towards home"
            if self._home_failures >= cfg.max_home_attempts:
                self.reason = f"could not get home: {self._home_why} ({self._home_failures} attempts)"
                return ExplorationStatus.FAILED, ExplorationState.FAILED_EXPLORATION
            self._best_remaining = remaining  # a fresh attempt from where the robot is
            self._last_progress_s = now_s
            self._request(home, now_s)
        elif self._refresh_due(now_s):
            self.counts["path_refreshes"] += 1
            self._request(home, now_s)
        return stay

    def _find_exit(self, ev: _Evaluation) -> ExitGoal | None:
        """The exit of ``ev`` recomputed against the current blacklist."""
        if ev.box is None or self.grid is None:
            return None
        if self._escape_failures >= self.config.max_consecutive_failures:
            return None
        return find_exit(self.grid, ev.box, ev.planner.safe, ev.lengths, self.config.escape_margin_m,
                         excluded=self._blacklisted_mask(self.grid))

    def _exit_valid(self, ev: _Evaluation, g: ExitGoal) -> bool:
        """Whether ``g`` still lies outside the maze (on the grown map) and is reachable."""
        if ev.box is None or self.grid is None:
            return False
        return is_outside(ev.box, g.cell, self.config.escape_margin_m, self.grid.spec.meters_per_cell) \
            and bool(np.isfinite(ev.lengths[g.cell[1], g.cell[0]]))

    def _pursue_exit(self, g: ExitGoal, lengths: NDArray[np.float64] | None, now_s: float) -> None:
        self.exit_goal = g
        if lengths is None:
            self._best_remaining = g.path_length_m
        else:
            self._best_remaining = self._remaining(lengths, g.cell, g.x, g.y)
        self._last_progress_s = now_s
        self._request(Pose2D(g.x, g.y, g.theta), now_s)

    def _escaping(self, now_s: float) -> tuple[ExplorationStatus, ExplorationState]:
        cfg = self.config
        assert self.pose is not None
        stay = (ExplorationStatus.IN_PROGRESS, ExplorationState.ESCAPING)
        g = self.exit_goal
        reached = g is not None and math.hypot(g.x - self.pose.x, g.y - self.pose.y) <= cfg.target_reached_m
        if g is not None and not reached and not self._eval_due(now_s):
            return stay
        ev = self._evaluate(now_s)
        if g is not None and reached:
            if ev.box is not None and self.grid is not None and is_outside(
                    ev.box, g.cell, cfg.escape_margin_m, self.grid.spec.meters_per_cell):
                self.escaped = True
                self.reason = f"escaped: out of the maze at ({g.x:.2f}, {g.y:.2f})"
                return ExplorationStatus.COMPLETE, ExplorationState.COMPLETED_EXPLORATION
            self.reached.add(g.x, g.y, now_s, "exit inside the maze after all")
            self._escape_failures += 1
            g = None
        elif g is not None and self._exit_valid(ev, g):
            if self._progress_timed_out(now_s, self._remaining(ev.lengths, g.cell, g.x, g.y)):
                self.counts["progress_timeouts"] += 1
                self.blacklist.add(g.x, g.y, now_s, "exit: progress timeout")
                self._escape_failures += 1
                g = None
            else:
                if self._refresh_due(now_s) and self.goal is not None:
                    self.counts["path_refreshes"] += 1
                    self._request(self.goal, now_s)
                return stay
        else:
            g = None
        self.exit_goal = None
        new = self._find_exit(ev)
        if new is not None:
            self._pursue_exit(new, ev.lengths, now_s)
            return stay
        # No exit left: explore on if there is something to explore, else go home.
        if ev.field.targets and self._failures < cfg.max_consecutive_failures:
            self.reason = "no reachable exit left: exploring on"
            return ExplorationStatus.FAILED, ExplorationState.EXPLORING_MAP
        self.reason = "no reachable exit left: returning home"
        return ExplorationStatus.FAILED, ExplorationState.RETURNING_HOME
