"""What the back end takes from the filter and gives back to it: a weak edge across a stretch the filter did
not track (a jump onto the map, a lost episode), the guard on a hand-back (only a solution that sharpens
the map round the robot), and the per-submap search spacing."""

from __future__ import annotations

import types

import numpy as np
import pytest

import slam_worlds as sw
from mazebot.slam.backend import LoopClosure, feed
from mazebot.slam.config import LoopClosureConfig, SlamConfig
from mazebot.slam.offline import run
from mazebot.slam.slam import Slam


@pytest.fixture(scope="module")
def room_run():
    """The room's loop, 12 s: scans and the exact poses at them."""
    seq = sw.sequence(duration_s=12.0)
    res = run(seq, SlamConfig(), np.random.default_rng(0), keep_scans=True)
    from mazebot.geometry import interpolate_poses

    return res.scans, interpolate_poses(res.t_s, seq.truth_t, seq.truth)


def _back(cfg: LoopClosureConfig | None = None) -> LoopClosure:
    c = SlamConfig()
    return LoopClosure(cfg or LoopClosureConfig(), c.mapping, c.sensor)


def _edge_sigmas(back: LoopClosure) -> np.ndarray:
    """The x standard deviation of each edge (m)."""
    _, _, _, _, info, _ = back.graph.arrays()
    return 1.0 / np.sqrt(info[:, 0, 0])


def test_jumps_count_searches_relocalizations_and_lost_episodes() -> None:
    slam = Slam(SlamConfig(), rng=np.random.default_rng(0))
    assert slam.jumps == 0
    slam.counters.search_accepted += 1
    slam.counters.lost_episodes += 1
    slam.counters.relocalizations += 1
    assert slam.jumps == 3


def test_a_step_across_a_lost_stretch_or_a_jump_is_weak(room_run) -> None:
    scans, truth = room_run
    back = _back()
    slam = types.SimpleNamespace(lost=False)
    for k in range(6):  # 0.24 m apart: a node each
        feed(back, slam, truth[6 * k], scans[6 * k])
    steady = _edge_sigmas(back)
    assert steady.size >= 3 and steady.max() < 0.1  # the filter's steps: centimetres
    slam.lost = True
    n = back.graph.n_nodes
    feed(back, slam, truth[36], scans[36])  # lost: no node, but the next step spans it
    slam.lost = False
    assert back.graph.n_nodes == n
    feed(back, slam, truth[37], scans[37])  # 4 cm on: a node all the same, weakly tied
    assert back.graph.n_nodes == n + 1 and _edge_sigmas(back)[-1] == pytest.approx(1.0)
    feed(back, slam, truth[38], scans[38], weak=True)  # the filter jumped (Slam.jumps changed)
    assert back.graph.n_nodes == n + 2 and _edge_sigmas(back)[-1] == pytest.approx(1.0)
    feed(back, slam, truth[44], scans[44])
    assert _edge_sigmas(back)[-1] < 0.1


def test_sharpens_compares_the_solution_with_the_filters_map(room_run) -> None:
    scans, truth = room_run
    back = _back()
    for k in range(0, len(scans), 2):
        back.add(truth[k], scans[k])
    true = back.node_poses().copy()
    bent = true.copy()
    bent[len(bent) // 2 :, 1] += 0.3  # the second half off by 0.3 m: its walls double
    # The filter's map drawn at the true poses; a solution that bends it is not handed back.
    back.graph.set_poses(bent)
    assert not back.sharpens()
    # The filter's map drawn bent; the solution straightens it.
    back.adopted()
    back.graph.set_poses(true)
    assert back.sharpens()


def test_search_spacing_skips_a_submap_searched_from_nearly_here() -> None:
    back = _back(LoopClosureConfig(search_spacing_m=0.5, search_spacing_rad=0.5))
    for k in range(5):
        back.graph.add_node(np.array([0.2 * k, 0.0, 0.0]))
        back._travel.append(0.2 * k)
    est = back.node_poses()
    assert not back._searched_recently(0, 2, est)  # never searched
    back._searched_by[0] = 0
    assert back._searched_recently(0, 2, est)  # 0.4 m on
    assert not back._searched_recently(0, 3, est)  # 0.6 m on
    back.graph.nodes[2] = np.array([0.4, 0.0, 0.6])
    assert not back._searched_recently(0, 2, back.node_poses())  # turned 0.6 rad: another view
    assert not _back()._searched_recently(0, 2, est)  # 0: every node searches
