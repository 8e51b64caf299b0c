"""The exploration state machine: every transition, status codes, blacklisting, progress, hysteresis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mazebot.errors import ConfigError
from mazebot.exploration import (
    CommandKind,
    ExplorationState,
    ExplorationStatus,
    Explorer,
    ExplorerConfig,
)
from mazebot.geometry import Pose2D
from mazebot.grid import GridSpec, OccupancyGrid
from mazebot.msgs import exploration_status_t

FREE, OCC, UNK = -100, 100, 0
S = ExplorationState
ST = ExplorationStatus
MPC = 0.05


def _spec(w: int, h: int) -> GridSpec:
    return GridSpec(0.0, 0.0, MPC, w, h)


def _at(ix: float, iy: float, theta: float = 0.0) -> Pose2D:
    """The pose at the centre of cell (ix, iy)."""
    return Pose2D((ix + 0.5) * MPC, (iy + 0.5) * MPC, theta)


def room(unknown_right: bool = True, unknown_left: bool = False) -> OccupancyGrid:
    """40 x 40 cells (2 m x 2 m): border walls, free inside; unknown blocks at the right / left side."""
    cells = np.full((40, 40), FREE, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCC
    if unknown_right:
        cells[1:39, 30:39] = UNK
    if unknown_left:
        cells[1:39, 1:10] = UNK
    return OccupancyGrid(_spec(40, 40), cells)


def pairs(action) -> list[tuple[S, ST]]:
    return [(r.state, r.status) for r in action.reports]


def test_state_codes_match_the_wire_constants() -> None:
    m = exploration_status_t
    assert [S.INITIALIZING, S.EXPLORING_MAP, S.RETURNING_HOME, S.COMPLETED_EXPLORATION,
            S.FAILED_EXPLORATION] == [m.STATE_INITIALIZING, m.STATE_EXPLORING_MAP, m.STATE_RETURNING_HOME,
                                      m.STATE_COMPLETED_EXPLORATION, m.STATE_FAILED_EXPLORATION]
    assert [ST.IN_PROGRESS, ST.COMPLETE, ST.FAILED] == [
        m.STATUS_IN_PROGRESS, m.STATUS_COMPLETE, m.STATUS_FAILED]
    assert S.ESCAPING.wire == m.STATE_RETURNING_HOME
    assert [s.wire for s in S if s is not S.ESCAPING] == [0, 1, 2, 3, 4]


def test_initializing_waits_for_map_and_pose_then_explores_with_home_the_first_pose() -> None:
    e = Explorer()
    a = e.step(0.0, None, None)
    assert pairs(a) == [(S.INITIALIZING, ST.IN_PROGRESS)] and a.command is CommandKind.NONE
    assert pairs(e.step(0.2, room(), None)) == [(S.INITIALIZING, ST.IN_PROGRESS)]
    a = e.step(0.4, None, _at(8, 20))
    assert pairs(a) == [(S.INITIALIZING, ST.COMPLETE), (S.EXPLORING_MAP, ST.IN_PROGRESS)]
    assert e.home == _at(8, 20)
    assert e.state is S.EXPLORING_MAP


def test_an_empty_first_map_is_not_explored() -> None:
    # SLAM may publish its map before the first scan is in: all unknown. That is not "walled in".
    e = Explorer()
    empty = OccupancyGrid.empty(_spec(40, 40))
    for t in (0.0, 1.0, 2.0, 3.0):
        assert pairs(e.step(t, empty, _at(8, 20))) == [(S.INITIALIZING, ST.IN_PROGRESS)]
    assert e.home is None
    a = e.step(3.2, room(), _at(9, 20))
    assert pairs(a)[0] == (S.INITIALIZING, ST.COMPLETE) and e.home == _at(9, 20)


def test_full_run_explore_return_home_complete() -> None:
    e = Explorer()
    grid = room()
    a = e.step(0.0, grid, _at(8, 20))
    assert pairs(a) == [(S.INITIALIZING, ST.COMPLETE), (S.EXPLORING_MAP, ST.IN_PROGRESS)]
    assert a.command is CommandKind.PLAN
    goal = a.goal
    assert goal is not None and e.target is not None
    # The target is a known free cell by the frontier (the ix 29 column, next to the unknown block).
    gx, gy = grid.spec.world_to_cell_scalar(goal.x, goal.y)
    assert grid.cells[gy, gx] < 0 and 21 <= gx <= 29
    # Nothing new while the robot drives: no command, the same target.
    a = e.step(0.2, grid, _at(12, 20))
    assert pairs(a) == [(S.EXPLORING_MAP, ST.IN_PROGRESS)] and a.command is CommandKind.NONE
    # Arrival: the map is now fully known, so there is no frontier left.
    known = room(unknown_right=False)
    a = e.step(0.4, known, Pose2D(goal.x, goal.y, 0.0))
    assert pairs(a) == [(S.EXPLORING_MAP, ST.IN_PROGRESS)]  # waits done_confirm_s before giving up
    assert e.targets_visited == [(goal.x, goal.y)]
    a = e.step(1.4, known, Pose2D(goal.x, goal.y, 0.0))
    assert pairs(a) == [(S.EXPLORING_MAP, ST.COMPLETE), (S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert a.command is CommandKind.PLAN and a.goal == _at(8, 20)  # home, with its heading
    a = e.step(1.6, known, _at(12, 20))
    assert pairs(a) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]
    a = e.step(1.8, known, Pose2D(_at(8, 20).x + 0.03, _at(8, 20).y, 0.0))  # 3 cm from home
    assert pairs(a) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]  # not stopped there: the path goes on to home
    assert a.command is CommandKind.NONE
    a = e.step(2.8, known, _at(8, 20))  # home, and settled for home_settle_s
    assert pairs(a) == [(S.RETURNING_HOME, ST.COMPLETE), (S.COMPLETED_EXPLORATION, ST.COMPLETE)]
    assert a.command is CommandKind.STOP
    assert e.done
    assert pairs(e.step(3.0, known, _at(8, 20))) == [(S.COMPLETED_EXPLORATION, ST.COMPLETE)]
    s = e.summary().as_dict()
    assert s["final_state"] == "COMPLETED_EXPLORATION" and s["status"] == "COMPLETE" and not s["escaped"]
    assert s["targets_visited"] == [(goal.x, goal.y)] and s["blacklist_size"] == 0
    assert [(t["x"], t["y"], t["outcome"]) for t in s["targets"]] == [(goal.x, goal.y, "reached")]
    assert s["estimated_home_error_m"] == pytest.approx(0.0)
    assert s["reason"] == "explored and home (within 0.05 m)"
    assert [t[1:] for t in s["transitions"]] == [
        ("INITIALIZING", "EXPLORING_MAP"), ("EXPLORING_MAP", "RETURNING_HOME"),
        ("RETURNING_HOME", "COMPLETED_EXPLORATION")]


def _box(frontier_outside: bool) -> OccupancyGrid:
    """A 6 x 6 free box walled in, unknown outside; optionally a free patch outside the wall next to
    unknown cells (a frontier the robot cannot reach)."""
    cells = np.full((30, 30), UNK, dtype=np.int8)
    cells[10:18, 10:18] = OCC
    cells[11:17, 11:17] = FREE
    if frontier_outside:
        cells[10:18, 18:22] = FREE
    return OccupancyGrid(_spec(30, 30), cells)


@pytest.mark.parametrize("frontier_outside", [False, True])
def test_walled_in_robot_fails(frontier_outside: bool) -> None:
    e = Explorer()
    grid = _box(frontier_outside)
    a = e.step(0.0, grid, _at(14, 14))
    assert pairs(a) == [(S.INITIALIZING, ST.COMPLETE), (S.EXPLORING_MAP, ST.IN_PROGRESS)]
    assert a.command is CommandKind.NONE  # nothing to go to
    assert (len(e.frontiers) > 0) == frontier_outside
    a = e.step(1.0, grid, _at(14, 14))
    assert pairs(a) == [(S.EXPLORING_MAP, ST.FAILED), (S.FAILED_EXPLORATION, ST.FAILED)]
    assert a.command is CommandKind.STOP
    assert e.done and e.summary().final_state == "FAILED_EXPLORATION"
    assert e.summary().reason.startswith("walled in: ")
    assert pairs(e.step(1.2, grid, _at(14, 14))) == [(S.FAILED_EXPLORATION, ST.FAILED)]


def test_no_path_blacklists_the_target_and_another_is_chosen() -> None:
    e = Explorer()
    grid = room()
    first = e.step(0.0, grid, _at(8, 20)).goal
    assert first is not None
    e.notify_plan_failed(0.1, "no path")
    a = e.step(0.2, grid, _at(8, 20))
    assert a.command is CommandKind.PLAN
    assert a.goal is not None
    assert math.hypot(a.goal.x - first.x, a.goal.y - first.y) > e.config.blacklist_radius_m
    assert len(e.blacklist) == 1 and e.blacklist.entries[0].reason == "no path"
    assert [r.outcome for r in e.history] == ["failed: no path", "pursued"]
    assert len(e.summary().blacklist) == 1


def test_progress_timeout_blacklists_the_target() -> None:
    cfg = ExplorerConfig(progress_timeout_s=10.0, replan_period_s=2.0)
    e = Explorer(cfg)
    grid = room()
    first = e.step(0.0, grid, _at(8, 20)).goal
    assert first is not None
    t, goal = 0.0, first
    while goal == first and t < 20.0:  # the robot never moves
        t += 2.0
        a = e.step(t, grid, _at(8, 20))
        goal = a.goal if a.command is CommandKind.PLAN else goal
    assert 10.0 < t <= 12.0 + 1e-9  # the first evaluation after the timeout
    assert e.counts.progress_timeouts == 1
    assert e.blacklist.entries[0].reason == "progress timeout"
    assert goal is not None and math.hypot(goal.x - first.x, goal.y - first.y) > cfg.blacklist_radius_m


def test_progress_resets_the_timeout() -> None:
    cfg = ExplorerConfig(progress_timeout_s=5.0, replan_period_s=1.0)
    e = Explorer(cfg)
    grid = room()
    goal = e.step(0.0, grid, _at(4, 20)).goal
    assert goal is not None
    for k in range(1, 10):  # 9 s at 0.1 m/s towards the target: always progressing
        e.step(float(k), grid, _at(4 + 2 * k, 20))
    assert e.counts.progress_timeouts == 0 and len(e.blacklist) == 0


def test_failures_in_a_row_end_exploration() -> None:
    cfg = ExplorerConfig(max_consecutive_failures=3)
    e = Explorer(cfg)
    grid = room()
    e.step(0.0, grid, _at(8, 20))
    e.step(0.1, grid, _at(15, 20))  # moved 0.35 m: not "nothing achieved"
    t = 0.1
    for _ in range(3):
        e.notify_plan_failed(t)
        t += 0.2
        e.step(t, grid, _at(15, 20))
    assert e.state is S.RETURNING_HOME
    assert len(e.blacklist) == 3


def test_returning_home_fails_when_no_path_home() -> None:
    e = Explorer(ExplorerConfig(max_home_attempts=3))
    known = room(unknown_right=False)
    e.step(0.0, known, _at(8, 20))
    a = e.step(1.2, known, _at(20, 20))  # moved away; nothing to explore
    assert pairs(a) == [(S.EXPLORING_MAP, ST.COMPLETE), (S.RETURNING_HOME, ST.IN_PROGRESS)]
    reports = []
    t = 1.2
    for _ in range(3):
        e.notify_plan_failed(t, "no path")
        t += 0.2
        reports += pairs(e.step(t, known, _at(20, 20)))
    assert reports[-2:] == [(S.RETURNING_HOME, ST.FAILED), (S.FAILED_EXPLORATION, ST.FAILED)]
    assert e.done and e.summary().final_state == "FAILED_EXPLORATION"
    assert e.summary().reason == "could not get home: no path to home (3 attempts)"


def test_a_failed_home_plan_is_sent_again_on_a_new_map_or_after_the_replan_period() -> None:
    e = Explorer(ExplorerConfig(max_home_attempts=3, replan_period_s=3.0))
    known = room(unknown_right=False)
    e.step(0.0, known, _at(8, 20))
    a = e.step(1.2, known, _at(20, 20))
    assert a.command is CommandKind.PLAN  # home
    e.notify_plan_failed(1.3, "no path")
    # The same map and pose: the planner would answer the same; no new request until one changes.
    assert all(e.step(t, known, _at(20, 20)).command is not CommandKind.PLAN for t in (1.4, 2.0, 3.0))
    assert e.step(3.4, known.copy(), _at(20, 20)).command is CommandKind.PLAN  # a new map: again
    e.notify_plan_failed(3.5, "no path")
    assert e.step(4.0, None, _at(20, 20)).command is not CommandKind.PLAN
    assert e.step(6.5, None, _at(20, 20)).command is CommandKind.PLAN  # replan_period_s later: again
    assert e.state is S.RETURNING_HOME


def test_returning_home_fails_after_repeated_progress_timeouts() -> None:
    e = Explorer(ExplorerConfig(max_home_attempts=2, progress_timeout_s=4.0, replan_period_s=1.0))
    known = room(unknown_right=False)
    e.step(0.0, known, _at(8, 20))
    e.step(1.2, known, _at(20, 20))
    assert e.state is S.RETURNING_HOME
    t = 1.2
    while not e.done and t < 30:
        t += 1.0
        e.step(t, known, _at(20, 20))  # stuck
    assert e.state is S.FAILED_EXPLORATION and e.counts.progress_timeouts == 2
    assert 9.0 < t < 13.0


def test_hysteresis_no_oscillation_between_two_equal_frontiers() -> None:
    e = Explorer(ExplorerConfig(replan_period_s=1.0))
    grid = room(unknown_right=True, unknown_left=True)  # two mirror-image frontiers
    first = e.step(0.0, grid, _at(19.5, 20)).goal
    assert first is not None
    left = first.x < 1.0
    # The robot drifts 0.1 m towards the other frontier and back, several times: the target stays.
    sign = 1 if left else -1
    for k in range(1, 9):
        off = 2 * sign if k % 2 else 0
        a = e.step(float(k), grid, _at(19.5 + off, 20))
        assert a.command is not CommandKind.PLAN or a.goal == first
    assert e.counts.target_switches == 0
    # Far over on the other side, the other frontier is cheaper by more than the margin: switch.
    a = e.step(10.0, grid, _at(19.5 + 12 * sign, 20))
    assert a.command is CommandKind.PLAN and a.goal is not None and (a.goal.x < 1.0) != left
    assert e.counts.target_switches == 1
    assert [r.outcome for r in e.history] == ["switched", "pursued"]


def test_path_is_refreshed_when_the_map_changes() -> None:
    e = Explorer(ExplorerConfig(replan_period_s=1.0))
    grid = room()
    goal = e.step(0.0, grid, _at(8, 20)).goal
    assert e.step(1.0, grid, _at(9, 20)).command is CommandKind.NONE  # same map: no resend
    grown = room()
    grown.cells[1:5, 30:39] = FREE  # a corner of the unknown block got mapped
    a = e.step(2.0, grown, _at(10, 20))
    assert a.command is CommandKind.PLAN and a.goal == goal
    assert e.counts.path_refreshes == 1


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="progress_timeout_s must be a finite number > 0"):
        ExplorerConfig(progress_timeout_s=0.0)
    with pytest.raises(ConfigError, match="max_home_attempts must be a whole number >= 1"):
        ExplorerConfig(max_home_attempts=0)


def test_home_must_be_held_for_the_settle_time() -> None:
    e = Explorer(ExplorerConfig(home_settle_s=1.0))
    known = room(unknown_right=False)
    home = _at(8, 20)
    e.step(0.0, known, home)
    e.step(1.2, known, _at(20, 20))
    assert e.state is S.RETURNING_HOME
    near, away = Pose2D(home.x + 0.04, home.y, 0.0), Pose2D(home.x + 0.08, home.y, 0.0)
    assert pairs(e.step(2.0, known, near)) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert pairs(e.step(2.5, known, away)) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]  # overshoot: timer reset
    assert pairs(e.step(3.2, known, near)) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert pairs(e.step(3.9, known, near)) == [(S.RETURNING_HOME, ST.IN_PROGRESS)]
    assert pairs(e.step(4.2, known, near))[-1] == (S.COMPLETED_EXPLORATION, ST.COMPLETE)
