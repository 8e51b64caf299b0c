"""LoopClosure.step(max_matches=...): the bounded-time step runs at most that many scan-to-submap matches
per call, leaves the rest queued, and after finish() gives the closures the unbounded step gives."""

from __future__ import annotations

import numpy as np
import pytest

import slam_worlds as sw
from mazebot.metrics import ate
from mazebot.slam.backend import LoopClosure
from mazebot.slam.config import LoopClosureConfig, SlamConfig
from mazebot.slam.offline import run

# Small submaps, so that two laps of the room's loop (11.5 m each) hold closures against the first lap;
# every node searched (no search spacing), so that both steps have many matches to defer and compare.
CFG = LoopClosureConfig(submap_nodes=10, submap_travel_m=2.0, min_loop_travel_m=4.0, search_spacing_m=0.0)


@pytest.fixture(scope="module")
def room_run():
    seq = sw.sequence(duration_s=50.0, scan_hz=5.0, n_rays=180)
    res = run(seq, SlamConfig(), np.random.default_rng(1), keep_scans=True)
    return seq, res


def _feed(res, max_matches: int | None) -> tuple[LoopClosure, list[int]]:
    back = LoopClosure(CFG, SlamConfig().mapping, SlamConfig().sensor)
    per_step = []
    for pose, scan in zip(res.poses, res.scans, strict=True):
        back.add(pose, scan)
        before = back.stats.searches
        back.step(max_matches=max_matches)
        per_step.append(back.stats.searches - before)
    back.finish()
    return back, per_step


def test_bounded_step_defers_work_and_finds_the_same_closures(room_run) -> None:
    seq, res = room_run
    full, per_full = _feed(res, None)
    bounded, per_bounded = _feed(res, 1)
    assert full.stats.accepted >= 5 and max(per_full) > 1  # the unbounded step matches several submaps
    assert max(per_bounded) <= 1  # the bounded one never more than one per call
    assert bounded.backlog == 0 and bounded.stats.searches == full.stats.searches  # finish() drains it
    assert bounded.stats.accepted >= full.stats.accepted - 2
    a_full = ate(res.t_s, full.trajectory(), seq.truth_t, seq.truth).rmse_m
    a_bounded = ate(res.t_s, bounded.trajectory(), seq.truth_t, seq.truth).rmse_m
    assert abs(a_full - a_bounded) < 0.01, (a_full, a_bounded)
