"""Loop-closure acceptance by pairwise consistency (backend.ClosureChecks.pairwise_consistency): the
largest mutually consistent set of a window's candidates is accepted when it clearly dominates and makes
a chain; the candidate sets here are made by hand in a straight chain of nodes 0.2 m apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

import slam_worlds as sw
from mazebot.geometry import compose, relative
from mazebot.slam.backend import (
    Closure,
    ClosureChecks,
    LoopClosure,
    cluster_confidence,
    largest_consistent_set,
)
from mazebot.slam.config import LoopClosureConfig, MappingConfig, SensorModelConfig


def _backend(**checks: float | bool) -> LoopClosure:
    back = LoopClosure(
        LoopClosureConfig(),
        MappingConfig(),
        SensorModelConfig(),
        ClosureChecks(pairwise_consistency=True, **checks),  # type: ignore[arg-type]
    )
    for k in range(30):
        back.graph.add_node(np.array([0.2 * k, 0.0, 0.0]))
        back._travel.append(0.2 * k)
    return back


def _candidate(
    back: LoopClosure, node: int, submap: int, anchor: int, shift_m: float, sigma_m: float = math.nan
) -> Closure:
    """A match of ``node`` against ``submap`` (tied to node ``anchor``) that would move it ``shift_m``
    along x."""
    est = np.asarray(back.graph.nodes)
    z = relative(est[anchor], compose(est[node], np.array([shift_m, 0.0, 0.0])))
    return Closure(node, submap, anchor, np.asarray(z), 0.8, -math.inf, np.eye(3), sigma_m)


def _accepted(back: LoopClosure) -> list[tuple[int, int]]:
    return sorted((c.node, c.submap) for c in back.closures)


def test_a_group_with_one_outlier_is_accepted_and_the_outlier_rejected():
    back = _backend()
    group = [_candidate(back, n, 0, 2, 1.0 + 0.01 * (n - 20)) for n in (20, 21, 22)]
    group.append(_candidate(back, 22, 1, 8, 1.02))
    outlier = _candidate(back, 21, 2, 14, -1.0)  # would move node 21 two metres the other way
    back._candidates = [*group, outlier]
    back._confirm(22)
    assert _accepted(back) == [(20, 0), (21, 0), (22, 0), (22, 1)]
    assert back.stats.accepted == 4 and back.stats.rejected_inconsistent == 1
    assert not back._candidates
    # the graph got the four loop edges (robust), the outlier none
    _, i, j, _, _, robust = back.graph.arrays()
    assert sorted(zip(i[robust].tolist(), j[robust].tolist())) == [(2, 20), (2, 21), (2, 22), (8, 22)]


def test_the_old_rule_holds_the_same_group_back():
    """The same set under the all-agree rule: the one outlier blocks the group (all wait)."""
    back = _backend()
    back.checks = ClosureChecks()
    back._candidates = [_candidate(back, n, 0, 2, 1.0) for n in (20, 21, 22)] + [
        _candidate(back, 22, 1, 8, 1.02),
        _candidate(back, 21, 2, 14, -1.0),
    ]
    back._confirm(22)
    assert back.stats.accepted == 0 and len(back._candidates) == 5


def test_two_equally_large_inconsistent_groups_are_rejected():
    back = _backend()
    a = [_candidate(back, n, 0, 2, 1.0) for n in (20, 21, 22)] + [_candidate(back, 22, 1, 8, 1.0)]
    b = [_candidate(back, n, 2, 14, -1.0) for n in (20, 21, 22)] + [_candidate(back, 21, 3, 6, -1.0)]
    back._candidates = a + b
    back._confirm(22)
    assert back.stats.accepted == 0 and len(back._candidates) == 8  # all wait: one group is false
    # once they leave the window unconfirmed they count as rejected
    back._confirm(40)
    assert back.stats.rejected_inconsistent == 8 and not back._candidates


@pytest.mark.parametrize("dominance", [2.0, 3.0])
def test_a_group_must_dominate_its_rival_by_the_ratio(dominance: float):
    """Four agreeing matches against a rival pair: confidence 4 / 2 = 2."""
    back = _backend(dominance=dominance)
    a = [_candidate(back, n, 0, 2, 1.0) for n in (19, 20, 21)] + [_candidate(back, 22, 1, 8, 1.0)]
    b = [_candidate(back, n, 2, 14, -1.0) for n in (21, 22)]
    back._candidates = a + b
    back._confirm(22)
    assert back.stats.accepted == (4 if dominance <= 2.0 else 0)


def test_a_lone_candidate_is_not_accepted_without_the_chain_rules():
    back = _backend()
    back._candidates = [_candidate(back, 22, 0, 2, 0.5, sigma_m=0.01)]
    back._confirm(22)
    assert back.stats.accepted == 0 and len(back._candidates) == 1
    # three nodes against one submap: not a chain (a corridor's slid scans) unless every one is pinned
    back = _backend()
    back._candidates = [_candidate(back, n, 0, 2, 0.5, sigma_m=0.2) for n in (20, 21, 22)]
    back._confirm(22)
    assert back.stats.accepted == 0
    back = _backend()
    back._candidates = [_candidate(back, n, 0, 2, 0.5, sigma_m=0.01) for n in (20, 21, 22)]
    back._confirm(22)
    assert back.stats.accepted == 3


def test_a_lone_candidate_that_agrees_with_an_accepted_closure_is_accepted():
    back = _backend()
    back._recent = [_candidate(back, n, 0, 2, 0.5) for n in (18, 19)]
    back._candidates = [_candidate(back, 22, 1, 8, 0.52)]
    back._confirm(22)
    assert _accepted(back) == [(22, 1)]
    # ... but not one that contradicts them
    back = _backend()
    back._recent = [_candidate(back, n, 0, 2, 0.5) for n in (18, 19)]
    back._candidates = [_candidate(back, 22, 1, 8, -0.5)]
    back._confirm(22)
    assert back.stats.accepted == 0 and len(back._candidates) == 1


def test_grown_agreement_joins_matches_against_far_apart_submaps():
    """Matches against submaps far apart in travel that disagree by 0.2 m: inconsistent with the chain
    tolerance (0.15 m), consistent when the allowance grows with the travel between the anchors."""
    for per_m, want in ((0.0, 0), (0.05, 4)):
        back = _backend(consistency_per_m=per_m, consistency_max_agree_m=0.3)
        back._candidates = [_candidate(back, n, 0, 0, 1.0) for n in (20, 21)] + [
            _candidate(back, n, 1, 10, 1.2) for n in (21, 22)
        ]
        back._confirm(22)
        assert back.stats.accepted == want, per_m


def test_largest_consistent_set_and_confidence_on_matrices():
    adj = np.zeros((6, 6), dtype=bool)
    adj[np.ix_([0, 1, 2, 3], [0, 1, 2, 3])] = True
    adj[4, 5] = adj[5, 4] = True
    np.fill_diagonal(adj, True)
    assert largest_consistent_set(adj) == [0, 1, 2, 3]
    assert largest_consistent_set(adj, among=np.array([False] * 4 + [True] * 2)) == [4, 5]
    assert cluster_confidence(adj) == pytest.approx(2.0)
    one = np.eye(1, dtype=bool)
    assert largest_consistent_set(one) == [0] and cluster_confidence(one) == math.inf
    assert largest_consistent_set(np.zeros((0, 0), dtype=bool)) == []


@pytest.mark.parametrize(
    ("field", "value"),
    [("dominance", 0.5), ("consistency_per_m", -1.0), ("consistency_max_agree_m", math.nan)],
)
def test_checks_reject_bad_settings(field: str, value: float):
    with pytest.raises(ValueError, match=field):
        ClosureChecks(**{field: value})  # type: ignore[arg-type]


def _replayed(seq, checks: ClosureChecks) -> tuple[LoopClosure, np.ndarray]:
    """The filter's run over ``seq`` handed to a back end with ``checks`` (as offline.run does it, the
    filter never corrected); returns it and, per accepted closure, how far (m) its pose of the node lies
    from the exact truth's."""
    from mazebot.slam.config import SlamConfig
    from mazebot.slam.offline import run

    cfg = SlamConfig()
    res = run(seq, cfg, np.random.default_rng(0), keep_scans=True)
    back = LoopClosure(LoopClosureConfig(), cfg.mapping, cfg.sensor, checks)
    for p, s in zip(res.poses, res.scans, strict=True):
        back.add(p, s)
        back.step()
    back.finish()
    return back, sw.closure_errors(back, res.t_s, seq)


def test_no_false_closure_on_the_repeating_corridor():
    """The doorways repeat every 2 m: a closure one period off would be 2 m wrong (the end-to-end test of
    test_slam_loop_closure, with the pairwise rule)."""
    from test_slam_loop_closure import corridor_run

    back, err = _replayed(corridor_run(), ClosureChecks(pairwise_consistency=True))
    assert back.stats.searches > 0
    assert err.size == 0 or err.max() <= 0.15, np.sort(err)[-5:]


def test_ring_closures_found_and_true():
    from test_slam_loop_closure import ring_run

    back, err = _replayed(ring_run(laps=1.4, speed_m_s=1.0), ClosureChecks(pairwise_consistency=True))
    assert back.stats.accepted >= 10 and back.stats.optimizations >= 1
    assert err.max() <= 0.15, np.sort(err)[-5:]
