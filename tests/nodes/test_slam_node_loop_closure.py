"""The SLAM node's live loop closure (SlamNodeConfig.loop_closure) on the in-memory bus, on the room's loop
driven twice and more with exact truth (slam_worlds): closures found and handed to the filter, the
corrected pose and map published at once, a correction announced the way a relocalization is (SLAM_STATUS
1 then 3) so that the controller drops its path, small ones kept in the graph, the published trajectory no
worse, and with the back end off (or in a mode other than full SLAM) nothing of it."""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

import slam_worlds as sw
from mazebot import channels as ch
from mazebot.metrics import ate
from mazebot.msgs import occupancy_grid_t, path2D_t, pose2D_t, slam_status_t
from mazebot.nodes.controller_node import ControllerNode
from mazebot.nodes.slam_node import SlamNode, SlamNodeConfig
from mazebot.runner import Lockstep
from mazebot.slam.config import MBOT_ACTION_ONLY, LoopClosureConfig, SlamMode

# Small submaps, so that the room's loop (11.5 m a lap) driven over four laps closes against earlier laps
# (tests/slam/test_loop_bounded_step.py's settings). The hand-back's mechanics are tested with every
# solution offered to the filter (no guard); test_the_guard_keeps_a_sharp_filter_map tests the guard.
LC = LoopClosureConfig(submap_nodes=10, submap_travel_m=2.0, min_loop_travel_m=4.0, handback_guard=False)
SCAN_HZ = 5.0


@dataclass
class Run:
    node: SlamNode
    seq: object
    events: list[tuple[str, object]]  # (channel, message) in the order published
    controller: ControllerNode | None


def _run(cfg: SlamNodeConfig, *, controller: bool = False, seq=None) -> Run:
    if seq is None:
        seq = sw.sequence(duration_s=50.0, scan_hz=SCAN_HZ, n_rays=180)
    period_us = int(np.median(np.diff([s.utime for s in seq.scans])))
    ls = Lockstep()
    node = SlamNode(ls.ctx, cfg)
    ctl = ControllerNode(ls.ctx) if controller else None
    events: list[tuple[str, object]] = []
    for c, t in ((ch.SLAM_POSE, pose2D_t), (ch.SLAM_STATUS, slam_status_t), (ch.SLAM_MAP, occupancy_grid_t)):
        ls.bus.subscribe(c, t, lambda c_, m: events.append((c_, m)))
    state = {"path_s": -math.inf}

    def give_path(now: float) -> None:
        if ctl is not None and not ctl.follower.active and now - state["path_s"] > 1.0:
            # A path to follow (a straight line far ahead: never finished), given again after each drop.
            p = path2D_t()
            p.utime = ls.ctx.clock.now_utime()
            wps = []
            for x in (0.0, 50.0):
                w = pose2D_t()
                w.x, w.y = x, 0.0
                wps.append(w)
            p.path_length, p.path = len(wps), wps
            ls.bus.publish(ch.CONTROLLER_PATH, p)
            state["path_s"] = now

    sw.feed(ls, seq, revolution_us=period_us, after=give_path)
    ls.run_until(seq.duration_s)
    return Run(node, seq, events, ctl)


def _published(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """The SLAM_POSE trajectory as a consumer keeps it: the latest pose per stamp."""
    last: dict[int, tuple[float, float, float]] = {}
    for c, m in run.events:
        if c == ch.SLAM_POSE:
            last[int(m.utime)] = (m.x, m.y, m.theta)
    t = np.array(sorted(last), dtype=np.float64)
    return t * 1e-6, np.array([last[int(k)] for k in t])


@pytest.fixture(scope="module")
def off() -> Run:
    return _run(SlamNodeConfig(particles=100))


@pytest.fixture(scope="module")
def on() -> Run:
    # Every solution handed back and announced (thresholds 0: the room's corrections are millimetres), a
    # controller listening.
    cfg = SlamNodeConfig(particles=100, loop_closure=LC, loop_closure_min_shift_m=0.0,
                         loop_closure_min_shift_rad=0.0)
    return _run(cfg, controller=True)


def test_closures_found_applied_and_published_at_once(on: Run) -> None:
    lc = on.node.summary()["loop_closure"]
    assert lc["accepted"] > 0 and lc["corrections"] > 0
    assert lc["corrections_applied"] == lc["corrections"] == lc["optimizations"] == len(on.node.jumps)
    assert lc["step_time"]["max_ms"] > 0 and lc["optimize_time"]["n"] == lc["optimizations"]
    back = on.node.backend
    assert back is not None and not back._traj_scan and len(back._scans) == back.n_nodes  # nodes' scans only
    # Each correction: the scan's SLAM_POSE again, moved, then the re-rendered map, then the signal.
    ev = on.events
    repeats = [k for k in range(1, len(ev)) if ev[k][0] == ch.SLAM_POSE
               and any(ev[q][0] == ch.SLAM_POSE and ev[q][1].utime == ev[k][1].utime for q in range(k))]
    assert len(repeats) == lc["corrections"]
    for k in repeats:
        first = next(q for q in range(k) if ev[q][0] == ch.SLAM_POSE and ev[q][1].utime == ev[k][1].utime)
        a, b = ev[first][1], ev[k][1]
        moved = math.hypot(a.x - b.x, a.y - b.y)
        assert any(math.isclose(moved, j[0], rel_tol=1e-4, abs_tol=1e-5) for j in on.node.jumps)
        assert [c for c, _ in ev[k + 1:k + 4]] == [ch.SLAM_MAP, ch.SLAM_STATUS, ch.SLAM_STATUS]
        assert [int(m.slam_mode) for _, m in ev[k + 2:k + 4]] == [MBOT_ACTION_ONLY, SlamMode.FULL.mbot_mode]


def test_consumers_see_the_jump(on: Run) -> None:
    """The controller takes each announced jump as a relocalization: a hold counted, its path dropped."""
    lc = on.node.summary()["loop_closure"]
    assert lc["jumps_signalled"] == lc["corrections"] > 0
    assert on.controller is not None and on.controller.holds == lc["jumps_signalled"]
    assert not on.controller.slam_lost  # the mode came back at once


def test_published_trajectory_no_worse_with_closures(on: Run, off: Run) -> None:
    a_off = ate(*_published(off), off.seq.truth_t, off.seq.truth).rmse_m
    a_on = ate(*_published(on), on.seq.truth_t, on.seq.truth).rmse_m
    # The filter on exact scans is within millimetres here: the closures may not make it better, and must
    # not make it worse by more than a few millimetres.
    assert a_on <= a_off + 0.005, (a_on, a_off)
    # The filter's map was replaced by the graph's re-render, which still holds the room's walls.
    g = on.node.grid()
    assert g is not None and np.median(sw.wall_distances(g)) < 0.05


def test_small_corrections_stay_in_the_graph(on: Run) -> None:
    """Over the threshold: handed back and announced; under it: neither (the filter keeps its map)."""
    small = max(j[0] for j in on.node.jumps) * 0.5  # a threshold some corrections of ``on`` pass
    cfg = SlamNodeConfig(particles=100, loop_closure=LC, loop_closure_min_shift_m=small,
                         loop_closure_min_shift_rad=math.inf)
    run = _run(cfg)
    lc = run.node.summary()["loop_closure"]
    assert lc["optimizations"] > lc["corrections"] > 0 and lc["corrections_kept_in_graph"] > 0
    assert all(j[0] > small for j in run.node.jumps) and len(run.node.jumps) == lc["corrections"]
    statuses = [int(m.slam_mode) for c, m in run.events if c == ch.SLAM_STATUS]
    assert statuses.count(MBOT_ACTION_ONLY) == lc["jumps_signalled"] == lc["corrections"]


def test_every_correction_kept_in_the_graph_changes_nothing(off: Run) -> None:
    """Thresholds no solution passes: the back end runs, and the published poses are those without it."""
    run = _run(SlamNodeConfig(particles=100, loop_closure=LC, loop_closure_min_shift_m=math.inf,
                              loop_closure_min_shift_rad=math.inf))
    lc = run.node.summary()["loop_closure"]
    assert lc["optimizations"] > 0 and lc["corrections"] == 0
    t_on, p_on = _published(run)
    t_off, p_off = _published(off)
    assert np.array_equal(t_on, t_off) and np.array_equal(p_on, p_off)


def test_the_guard_keeps_a_sharp_filter_map(off: Run) -> None:
    """With the guard (the default), a solution is handed back only when it sharpens the map round the
    robot: on exact scans the filter's map is as sharp as the graph's, the solutions stay in the graph."""
    guarded = dataclasses.replace(LC, handback_guard=True)
    run = _run(SlamNodeConfig(particles=100, loop_closure=guarded, loop_closure_min_shift_m=0.0,
                              loop_closure_min_shift_rad=0.0))
    lc = run.node.summary()["loop_closure"]
    assert lc["optimizations"] > 0 and lc["corrections_declined"] > 0
    assert lc["corrections"] + lc["corrections_declined"] == lc["optimizations"]
    a_off = ate(*_published(off), off.seq.truth_t, off.seq.truth).rmse_m
    a_run = ate(*_published(run), run.seq.truth_t, run.seq.truth).rmse_m
    assert a_run <= a_off + 0.005, (a_run, a_off)


def test_off_no_back_end_and_no_signal(off: Run) -> None:
    s = off.node.summary()
    assert "loop_closure" not in s and off.node.backend is None and not off.node.backend_s
    assert MBOT_ACTION_ONLY not in [int(m.slam_mode) for c, m in off.events if c == ch.SLAM_STATUS]
    kinds = collections.Counter(c for c, _ in off.events)
    assert kinds[ch.SLAM_POSE] == s["stats"]["updates"]  # one pose per update, none repeated


def test_bad_settings_are_one_line_errors() -> None:
    from mazebot.errors import InputError

    ls = Lockstep()
    with pytest.raises(InputError, match="loop_closure_max_matches"):
        SlamNode(ls.ctx, SlamNodeConfig(loop_closure=LC, loop_closure_max_matches=0))
    with pytest.raises(InputError, match="loop_closure_min_shift"):
        SlamNode(ls.ctx, SlamNodeConfig(loop_closure=LC, loop_closure_min_shift_m=-1.0))


def test_no_back_end_outside_full_slam() -> None:
    """Map mode (the odometry taken as the truth) has nothing to correct: the back end never starts."""
    run = _run(SlamNodeConfig(mode=SlamMode.MAP, particles=100, loop_closure=LC))
    assert run.node.backend is None and not run.node.backend_s
    assert run.node.summary()["loop_closure"]["corrections_applied"] == 0


def test_no_correction_handed_back_once_the_filter_was_lost() -> None:
    """A kidnap: the lost episode takes back scans the filter had mapped, which the back end keeps as
    nodes; a re-render from them would bring them back. The graph goes on, the filter is left alone."""
    t_kidnap = 40.0
    room = sw.kidnapped_room(t_kidnap=t_kidnap, jump_s=-5.0, duration_s=50.0)
    cfg = SlamNodeConfig(particles=100, loop_closure=LC, loop_closure_min_shift_m=0.0,
                         loop_closure_min_shift_rad=0.0)
    run = _run(cfg, seq=room)
    lc = run.node.summary()["loop_closure"]
    assert run.node.stats["lost_episodes"] >= 1 and not lc["hand_back"]
    seen: set[int] = set()
    handed_back = []
    for c, m in run.events:
        if c == ch.SLAM_POSE:
            if m.utime in seen:
                handed_back.append(m.utime)
            seen.add(m.utime)
    assert handed_back and lc["optimizations"] > len(handed_back)  # before the kidnap; solved after it too
    assert max(handed_back) < t_kidnap * 1e6
