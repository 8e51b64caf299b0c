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
judge of "no path home") or progress timeouts; each failure re-sends the home goal from where the robot is,
once a new map has come or ``replan_period_s`` has passed (the same map and pose give the same answer).

**Escape** (``escape=True``): after exploring (or at the first exit seen with ``escape_early=True``) the
robot plans to the exit goal of :func:`~.escape.find_exit` and drives there (state ESCAPING). On arrival
the goal is checked again against the grown map; if it still lies outside the maze the run ends in
``COMPLETED_EXPLORATION`` with ``escaped=True``, otherwise that goal is blacklisted and another exit (or
more exploring) follows. With escape on and an exit known, targets outside the maze's wall box are left
to the escape rather than explored (the free margin round the maze need not be mapped); with no exit known
they are explored only to :func:`~.escape.explore_depth_m` past the box (the box may be cut short and
"outside" still be maze, but open space past an exit has frontiers without end); before a box is found,
targets within that depth of every wall seen come first (:func:`~.escape.walls_box`). No
reachable exit: the robot returns home instead (``escaped=False``). ESCAPING ends in FAILED (and the
explorer goes back to EXPLORING_MAP, or home) when its exits run out.

The core plans nothing itself: it asks for paths (:class:`Action` ``PLAN``) and is told when one failed
(:meth:`Explorer.notify_plan_failed`); the node turns that into ``PLAN_REQUEST`` and the handshake.

The explorer is the state machine only; each part of its state lives where it can be tested alone: the
value types in :mod:`.types`, the settings in :mod:`.config`, progress, the target record and blacklist
and the home attempts in :mod:`.progress`, the map evaluation and its schedule in :mod:`.evaluation`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..geometry import Pose2D
from ..grid import OccupancyGrid
from .config import ExplorerConfig
from .escape import ExitGoal, cell_depth_m, depth_m, explore_depth_m, pose_outside, walls_box
from .evaluation import Evaluation, MapEvaluator, ReplanSchedule
from .frontiers import Frontier
from .progress import HomeAttempts, ProgressTracker, TargetLog, remaining_m
from .targets import Blacklist, Target, choose_target, heading_towards
from .types import (
    Action,
    CommandKind,
    ExplorationCounts,
    ExplorationState,
    ExplorationStatus,
    ExplorerSummary,
    StatusReport,
    TargetRecord,
)

_State = ExplorationState
_Status = ExplorationStatus
_Outcome = tuple[ExplorationStatus, ExplorationState]  # how a state's step ended, and the next state


class Explorer:
    """The exploration state machine. Feed it with :meth:`step`; see the module docstring.

    Args:
        config: Exploration settings.
    """

    def __init__(self, config: ExplorerConfig | None = None) -> None:
        self.config = config if config is not None else ExplorerConfig()
        cfg = self.config
        self.state = _State.INITIALIZING
        self.status = _Status.IN_PROGRESS
        self.home: Pose2D | None = None
        self.pose: Pose2D | None = None
        self.grid: OccupancyGrid | None = None
        self.goal: Pose2D | None = None  # the goal last requested
        self.target: Target | None = None  # the frontier target pursued (EXPLORING_MAP)
        self.exit_goal: ExitGoal | None = None  # the exit pursued (ESCAPING)
        self.escaped = False
        self.reason = ""  # why the last phase ended (summary "reason")
        self.transitions: list[tuple[float, ExplorationState, ExplorationState]] = []
        self.counts = ExplorationCounts()
        self.log = TargetLog(cfg.blacklist_radius_m)  # targets chosen, reached, failed
        self.progress = ProgressTracker(cfg.progress_epsilon_m, cfg.progress_timeout_s)  # towards the goal
        self.evaluator = MapEvaluator(cfg)
        self.schedule = ReplanSchedule(cfg.replan_period_s, cfg.replan_changed_cells)
        self._home = HomeAttempts()
        self._empty_since_s: float | None = None  # since when no target was found (EXPLORING_MAP)
        self._command: tuple[CommandKind, Pose2D | None] = (CommandKind.NONE, None)  # of this step
        self.slam_lost = False  # between notify_lost and notify_relocalized: nothing is judged on the pose
        self._explore_again = False  # relocalized while returning home: the map was judged on another pose

    # ------------------------------------------------------------------ public

    @property
    def done(self) -> bool:
        """Whether the explorer is in a terminal state."""
        return self.state.terminal

    @property
    def blacklist(self) -> Blacklist:
        """The targets and exits that failed."""
        return self.log.blacklist

    @property
    def reached(self) -> Blacklist:
        """The targets reached (never chosen again)."""
        return self.log.reached

    @property
    def history(self) -> list[TargetRecord]:
        """Every target chosen, with its outcome."""
        return self.log.history

    @property
    def targets_visited(self) -> list[tuple[float, float]]:
        """The targets reached ``(x, y)`` (metres), in order."""
        return self.log.visited

    @property
    def frontiers(self) -> list[Frontier]:
        """The frontiers of the last evaluation (for display)."""
        last = self.evaluator.last
        return [] if last is None else last.frontiers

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
                self.log.moved(self.home.distance(pose))
        reports: list[StatusReport] = []
        if self.slam_lost and not self.state.terminal:
            # The pose rides on odometry from where the SLAM lost itself, and may be anywhere: no target,
            # home or exit is reached on it, and no progress is judged (kidnap loop, maze 10: the run
            # completed "home" on a wrong pose at the scan the SLAM found its verdict wrong).
            reports.append(StatusReport(self.state, _Status.IN_PROGRESS))
            action = Action(tuple(reports), *self._command)
            self._command = (CommandKind.NONE, None)
            return action
        for _ in range(8):  # bounded: each transition moves on; ESCAPING <-> EXPLORING at most once a step
            state = self.state
            status, nxt = self._run(state, now_s)
            reports.append(StatusReport(state, status))
            self.status = status
            if nxt is state:
                break
            self._enter(nxt, now_s)
        # The command is cleared only once it is handed out: one issued between steps (a re-request after a
        # relocalization) goes out with the next action instead of being dropped.
        action = Action(tuple(reports), *self._command)
        self._command = (CommandKind.NONE, None)
        return action

    def notify_lost(self, now_s: float) -> None:
        """The SLAM is lost (SLAM_STATUS says "action only"): until :meth:`notify_relocalized`, each step
        only reports the state in progress (the controller holds the robot meanwhile)."""
        self.slam_lost = True

    def notify_relocalized(self, now_s: float) -> None:
        """The SLAM was lost and has relocalized: the pose jumped, so the path in hand was planned from
        somewhere else. Ask for the current goal again at once, and look at the frontiers again; the time
        spent lost counts against no progress timeout. Returning home, explore again first: the map was
        judged explored on the old pose."""
        was_lost, self.slam_lost = self.slam_lost, False
        if was_lost:
            self.progress.restart(now_s)
        if self.state is _State.RETURNING_HOME:
            self._explore_again = True
        self.counts.relocalizations += 1
        self.schedule.force = True
        if self.goal is not None and not self.state.terminal:
            self._request(self.goal, now_s)

    def notify_plan_failed(self, now_s: float, reason: str = "no path") -> None:
        """The planner found no path to the goal last requested (or the request went unanswered)."""
        self.counts.plan_failures += 1
        if self.state is _State.EXPLORING_MAP and self.target is not None:
            self._fail_target(now_s, reason)
        elif self.state is _State.ESCAPING and self.exit_goal is not None:
            self.log.fail_exit(self.exit_goal, now_s, reason)
            self.exit_goal = None
            self.schedule.force = True
        elif self.state is _State.RETURNING_HOME:
            self._home.fail(f"{reason} to home", resend=True, now_s=now_s, grid=self.grid)

    def summary(self) -> ExplorerSummary:
        """What the run did so far (for the explore job's report; ``as_dict()`` for JSON)."""
        home, pose = self.home, self.pose
        return ExplorerSummary(
            final_state=self.state.name,
            status=self.status.name,
            reason=self.reason,
            escaped=self.escaped,
            home=None if home is None else (home.x, home.y, home.theta),
            home_error_m=None if home is None or pose is None else home.distance(pose),
            targets_visited=tuple(self.log.visited),
            targets=tuple(replace(r) for r in self.log.history),
            blacklist=tuple(self.log.blacklist.entries),
            exit=None if self.exit_goal is None else (self.exit_goal.x, self.exit_goal.y),
            max_travel_from_home_m=self.log.max_travel_m,
            transitions=tuple(self.transitions),
            counts=replace(self.counts),
        )

    # ------------------------------------------------------------------ machinery

    def _run(self, state: ExplorationState, now_s: float) -> _Outcome:
        if state is _State.INITIALIZING:
            return self._initializing()
        if state is _State.EXPLORING_MAP:
            return self._exploring(now_s)
        if state is _State.RETURNING_HOME:
            return self._returning_home(now_s)
        if state is _State.ESCAPING:
            return self._escaping(now_s)
        if state is _State.COMPLETED_EXPLORATION:
            return _Status.COMPLETE, state
        return _Status.FAILED, state

    def _enter(self, state: ExplorationState, now_s: float) -> None:
        self.transitions.append((now_s, self.state, state))
        self.state = state
        self.schedule.force = True
        self._empty_since_s = None
        self.progress.restart(now_s)
        self.goal = None
        if state is not _State.EXPLORING_MAP:
            if self.target is not None:
                self.log.end("abandoned", now_s)
            self.target = None
        if state.terminal:
            self._issue(CommandKind.STOP, None)
        elif state is _State.RETURNING_HOME:
            self._home = HomeAttempts()
        elif state is _State.ESCAPING and self.exit_goal is not None:
            self._pursue_exit(self.exit_goal, self.evaluator.last, now_s)
            self.schedule.force = False  # the exit was found by this step's evaluation

    def _issue(self, kind: CommandKind, goal: Pose2D | None) -> None:
        self._command = (kind, goal)

    def _request(self, goal: Pose2D, now_s: float) -> None:
        """Ask for a path to ``goal`` now."""
        self.goal = goal
        self._issue(CommandKind.PLAN, goal)
        self.counts.plan_requests += 1
        self.schedule.requested(now_s, self.grid)

    def _refresh_path(self, now_s: float) -> None:
        """Send the current goal again when the map has changed since it was sent (every replan period)."""
        if self.goal is not None and self.schedule.refresh_due(now_s, self.grid):
            self.counts.path_refreshes += 1
            self._request(self.goal, now_s)

    def _evaluate(self, now_s: float) -> Evaluation:
        """Evaluate the map now (:class:`~.evaluation.MapEvaluator`), less the failed and reached targets."""
        assert self.grid is not None and self.pose is not None and self.home is not None
        exits = self.log.exit_failures < self.config.max_consecutive_failures
        ev = self.evaluator.evaluate(
            self.grid, self.pose, self.home, self.log.excluded(self.grid.spec), exits=exits
        )
        self.counts.evaluations += 1
        self.schedule.evaluated(now_s, self.grid)
        return ev

    def _remaining(self, ev: Evaluation, cell: tuple[int, int], x: float, y: float) -> float:
        assert self.pose is not None
        return remaining_m(ev.lengths, cell, x, y, self.pose)

    def _fail_target(self, now_s: float, reason: str) -> None:
        assert self.target is not None
        self.log.fail(self.target, now_s, reason)
        self.target = None
        self.schedule.force = True
        self._issue(CommandKind.STOP, None)

    def _goal_for(self, t: Target, frontiers: list[Frontier]) -> Pose2D:
        """Goal pose of a frontier target: face the frontier's centroid."""
        default = 0.0 if self.pose is None else self.pose.theta
        return Pose2D(t.x, t.y, heading_towards(t.xy, frontiers[t.frontier_index].centroid_xy, default))

    # ------------------------------------------------------------------ INITIALIZING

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
        return ix0 <= ix1 and iy0 <= iy1 and bool((self.grid.cells[iy0 : iy1 + 1, ix0 : ix1 + 1] < 0).any())

    def _initializing(self) -> _Outcome:
        if self.grid is None or self.pose is None or not self._map_shows_the_robot():
            return _Status.IN_PROGRESS, _State.INITIALIZING
        self.home = self.pose
        return _Status.COMPLETE, _State.EXPLORING_MAP

    # ------------------------------------------------------------------ EXPLORING_MAP

    def _exploring(self, now_s: float) -> _Outcome:
        cfg = self.config
        self._check_target_reached(now_s)
        if not self.schedule.evaluation_due(now_s, self.grid):
            return _Status.IN_PROGRESS, _State.EXPLORING_MAP
        ev = self._evaluate(now_s)
        if cfg.escape and cfg.escape_early and ev.exit is not None:
            return self._start_escape(ev.exit, "an exit was seen")
        ev, current = self._rescore_target(ev, now_s)
        candidates, first = self._candidates(ev)
        if current is not None and first and all(t.cell != current.cell for t in candidates):
            current = None  # out in open space while targets near the walls seen are left: choose again
        chosen = choose_target(candidates, current, cfg.switch_margin_m)
        if chosen is None or self.log.failures >= cfg.max_consecutive_failures:
            return self._no_target(ev, now_s)
        self._empty_since_s = None
        self._pursue(chosen, current, ev, now_s)
        return _Status.IN_PROGRESS, _State.EXPLORING_MAP

    def _check_target_reached(self, now_s: float) -> None:
        assert self.pose is not None
        t = self.target
        if t is not None and math.hypot(t.x - self.pose.x, t.y - self.pose.y) <= self.config.target_reached_m:
            self.log.reach(t, now_s)
            self.target = None
            self.schedule.force = True

    def _rescore_target(self, ev: Evaluation, now_s: float) -> tuple[Evaluation, Target | None]:
        """The current target scored on ``ev`` (None when it is no target any more, or made no progress:
        then it is blacklisted and ``ev``'s targets are found again without it)."""
        current = None if self.target is None else ev.field.score_cell(*self.target.cell)
        if current is None:
            return ev, None
        if not self.progress.timed_out(now_s, self._remaining(ev, current.cell, current.x, current.y)):
            return ev, current
        self.counts.progress_timeouts += 1
        self._fail_target(now_s, "progress timeout")
        return self.evaluator.retarget(ev, self.log.excluded(ev.grid.spec)), None

    def _candidates(self, ev: Evaluation) -> tuple[list[Target], bool]:
        """The targets to choose from (blacklisted and reached cells are already excluded), and whether
        they are only those put first (escape mode, no maze box yet: the current target, if not among
        them, is dropped)."""
        box, cfg = ev.box, self.config
        if not cfg.escape:
            return list(ev.field.targets), False
        res = ev.grid.spec.meters_per_cell
        targets = ev.field.targets
        cells = np.array([t.cell for t in targets], dtype=np.int64).reshape(-1, 2)
        if box is None:
            # No maze box yet: what lies within an exit's depth of the walls seen comes first (the unseen
            # stretch of outer wall is there); open space farther out only when nothing nearer is left.
            walls = walls_box(ev.grid)
            if walls is None:
                return list(targets), False
            depth = cell_depth_m(walls, cells[:, 0], cells[:, 1], res)
            limit = explore_depth_m(cfg.escape_margin_m, res)
            near = [t for t, d in zip(targets, depth, strict=True) if d <= limit + 1e-9]
            return (near, len(near) < len(targets)) if near else (list(targets), False)
        # Leave the outside to the escape once an exit is known; before, look only as far out as an exit
        # needs (open space past the exit has frontiers without end).
        limit = 0.0 if ev.exit is not None else explore_depth_m(cfg.escape_margin_m, res)
        depth = cell_depth_m(box, cells[:, 0], cells[:, 1], res)
        return [t for t, d in zip(targets, depth, strict=True) if d <= limit + 1e-9], False

    def _pursue(self, chosen: Target, current: Target | None, ev: Evaluation, now_s: float) -> None:
        """Follow ``chosen``: keep the current target (refreshing its path), or switch to a new one."""
        if current is not None and chosen.cell == current.cell:
            self.target = chosen
            self._refresh_path(now_s)
            return
        if current is not None:
            self.counts.target_switches += 1
            self.log.end("switched", now_s)
        elif self.target is not None:
            self.log.end("cleared", now_s)
        self.target = chosen
        self.log.chosen(chosen, now_s)
        self.counts.targets_chosen += 1
        self.progress.restart(now_s, self._remaining(ev, chosen.cell, chosen.x, chosen.y))
        self._request(self._goal_for(chosen, ev.frontiers), now_s)

    def _no_target(self, ev: Evaluation, now_s: float) -> _Outcome:
        """Nothing to pursue: wait ``done_confirm_s``, then escape, go home, or fail (walled in)."""
        cfg = self.config
        if self.target is not None:  # the current target is no longer a target (cleared or unsafe)
            self.log.end("cleared", now_s)
            self.target = None
            self._issue(CommandKind.STOP, None)
        if self._empty_since_s is None:
            self._empty_since_s = now_s
        gave_up = self.log.failures >= cfg.max_consecutive_failures
        if not gave_up and now_s - self._empty_since_s < cfg.done_confirm_s - 1e-9:
            self.schedule.force = True  # look again on the next step
            return _Status.IN_PROGRESS, _State.EXPLORING_MAP
        why = self._why_done(ev, gave_up)
        if cfg.escape and ev.exit is not None:  # an exit is reachable: not walled in
            return self._start_escape(ev.exit, why)
        if self.log.achieved_nothing(cfg.min_travel_m) and ev.room_to_move_m() < cfg.min_travel_m:
            # Walled in: nothing explored and nowhere to go. A room seen whole from the start (no
            # frontier, but safe space to move in) is explored, not failed.
            self.reason = f"walled in: {why}, and the robot never got anywhere"
            return _Status.FAILED, _State.FAILED_EXPLORATION
        self.reason = f"{why}: returning home"
        return _Status.COMPLETE, _State.RETURNING_HOME

    def _why_done(self, ev: Evaluation, gave_up: bool) -> str:
        if gave_up:
            return f"gave up after {self.log.failures} failed targets in a row"
        if ev.frontiers:
            return f"no reachable frontier left ({len(ev.frontiers)} unreachable or blacklisted)"
        return "no frontier left"

    def _start_escape(self, g: ExitGoal, why: str) -> _Outcome:
        self.exit_goal = g
        self.reason = f"{why}: escaping"
        return _Status.COMPLETE, _State.ESCAPING

    # ------------------------------------------------------------------ RETURNING_HOME

    def _returning_home(self, now_s: float) -> _Outcome:
        cfg = self.config
        assert self.pose is not None and self.home is not None
        if self._explore_again:
            # "Explored" was judged on the map and pose before the SLAM relocalized: the pose was wrong
            # then, and the map may be smaller now (a refuted verdict takes back what was mapped on it).
            # Kidnap loop, maze 13: refuted while driving home, the robot stood in space the kept map had
            # not seen, found no path home three times and failed, its SLAM right again.
            self._explore_again = False
            self.reason = "relocalized while returning home: exploring again"
            return _Status.FAILED, _State.EXPLORING_MAP
        home = self.home
        if self._home.settled(now_s, home.distance(self.pose) <= cfg.home_tolerance_m, cfg.home_settle_s):
            self.reason = f"explored and home (within {cfg.home_tolerance_m:g} m)"
            return _Status.COMPLETE, _State.COMPLETED_EXPLORATION
        if self._home.failures >= cfg.max_home_attempts:
            return self._home_failed()
        if self.goal is None or self._home.resend_due(now_s, self.grid, cfg.replan_period_s):
            self._home.resend = False  # first step here, or the last request failed on another map
            self._request(home, now_s)
        if not self.schedule.evaluation_due(now_s, self.grid):
            return _Status.IN_PROGRESS, _State.RETURNING_HOME
        # The planner node is the judge of "no path" (notify_plan_failed); here only progress is checked.
        remaining = self._remaining_home(self._evaluate(now_s))
        if not self.progress.timed_out(now_s, remaining):
            self._refresh_path(now_s)  # the goal is home
            return _Status.IN_PROGRESS, _State.RETURNING_HOME
        self.counts.progress_timeouts += 1
        self._home.fail("no progress towards home")
        if self._home.failures >= cfg.max_home_attempts:
            return self._home_failed()
        self.progress.restart(now_s, remaining)  # a fresh attempt from where the robot is
        self._request(home, now_s)
        return _Status.IN_PROGRESS, _State.RETURNING_HOME

    def _remaining_home(self, ev: Evaluation) -> float:
        """Progress measure towards home; the straight distance alone when home is unreachable."""
        assert self.pose is not None and self.home is not None
        home = self.home
        cell = ev.planner.nearest_safe_cell((home.x, home.y), self.config.planner.goal_snap_radius_m)
        length = math.inf if cell is None else ev.length_at(cell)
        straight = home.distance(self.pose)
        return max(length, straight) if math.isfinite(length) else straight

    def _home_failed(self) -> _Outcome:
        self.reason = f"could not get home: {self._home.why} ({self._home.failures} attempts)"
        return _Status.FAILED, _State.FAILED_EXPLORATION

    # ------------------------------------------------------------------ ESCAPING

    def _escaping(self, now_s: float) -> _Outcome:
        assert self.pose is not None
        g = self.exit_goal
        reach_m = self.config.target_reached_m
        reached = g is not None and math.hypot(g.x - self.pose.x, g.y - self.pose.y) <= reach_m
        # Out by the last evaluation's box: confirm on the map as it is now (the box may have grown).
        out = g is not None and self._out_of_maze(self.evaluator.last)
        if g is not None and not (reached or out) and not self.schedule.evaluation_due(now_s, self.grid):
            return _Status.IN_PROGRESS, _State.ESCAPING
        ev = self._evaluate(now_s)
        if g is not None and self._out_of_maze(ev):
            assert ev.box is not None
            depth = depth_m(ev.box, ev.grid.spec, self.pose.x, self.pose.y)
            self.escaped = True
            self.reason = f"escaped: {depth:.2f} m out of the maze at ({self.pose.x:.2f}, {self.pose.y:.2f})"
            return _Status.COMPLETE, _State.COMPLETED_EXPLORATION
        if g is not None and reached and not self.evaluator.outside(ev, g.cell):
            self.log.exit_inside(g, now_s)
        elif g is not None and self.evaluator.exit_valid(ev, g):  # on the way, or driving its last metres
            if not self.progress.timed_out(now_s, self._remaining(ev, g.cell, g.x, g.y)):
                self._refresh_path(now_s)
                return _Status.IN_PROGRESS, _State.ESCAPING
            self.counts.progress_timeouts += 1
            self.log.fail_exit(g, now_s, "progress timeout")
        return self._next_exit(ev, now_s)

    def _out_of_maze(self, ev: Evaluation | None) -> bool:
        """The stop decision: the robot's centre far enough past ``ev``'s maze box
        (:func:`.escape.pose_outside`)."""
        assert self.pose is not None
        return (
            ev is not None
            and ev.box is not None
            and pose_outside(ev.box, ev.grid.spec, self.pose.x, self.pose.y, self.config.escape_margin_m)
        )

    def _next_exit(self, ev: Evaluation, now_s: float) -> _Outcome:
        """The exit in hand is gone: pursue another, else explore on if there is more, else go home."""
        self.exit_goal = None
        new = None
        if self.log.exit_failures < self.config.max_consecutive_failures:
            new = self.evaluator.find_exit(ev, self.log.excluded(ev.grid.spec))
        if new is not None:
            self._pursue_exit(new, ev, now_s)
            return _Status.IN_PROGRESS, _State.ESCAPING
        if ev.field.targets and self.log.failures < self.config.max_consecutive_failures:
            self.reason = "no reachable exit left: exploring on"
            return _Status.FAILED, _State.EXPLORING_MAP
        self.reason = "no reachable exit left: returning home"
        return _Status.FAILED, _State.RETURNING_HOME

    def _pursue_exit(self, g: ExitGoal, ev: Evaluation | None, now_s: float) -> None:
        self.exit_goal = g
        self.progress.restart(now_s, g.path_length_m if ev is None else self._remaining(ev, g.cell, g.x, g.y))
        self._request(Pose2D(g.x, g.y, g.theta), now_s)
