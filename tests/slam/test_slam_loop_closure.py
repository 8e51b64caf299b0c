"""The loop-closing back end end to end on recorded runs with exact truth: a closure found and applied on a
run that goes round a ring corridor twice (the ATE falls, the walls stop doubling), and no false closure
in a corridor whose features repeat."""

from __future__ import annotations

import math

import numpy as np
import pytest

import slam_worlds as sw
from mazebot.geometry import compose, relative
from mazebot.slam.config import LoopClosureConfig, SlamConfig
from mazebot.slam.offline import RawScan, Sequence, run
from mazebot.slam.submaps import scan_consistency

N_RAYS = 180
SCAN_HZ = 5.0
MAX_RANGE_M = 6.0  # the lidar sees one corridor, never across the ring


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


# A ring corridor 2 m wide round a 10 m x 6 m block, with pillars and niches at irregular places so that
# every stretch of it looks different from the others.
RING = np.array(_box(-7.0, -5.0, 7.0, 5.0) + _box(-5.0, -3.0, 5.0, 3.0) + _box(-3.2, 4.6, -2.8, 5.0)
                + _box(1.5, -5.0, 2.3, -4.7) + _box(6.6, 1.0, 7.0, 1.6) + _box(-7.0, -1.8, -6.7, -0.6)
                + _box(4.2, 3.0, 4.5, 3.4) + _box(-1.0, -3.4, -0.4, -3.0))
# A straight corridor 20 m long whose doorways repeat every 2 m: seen from inside, every stretch is alike.
CORRIDOR = np.array(
    [[-1.0, -1.0, 21.0, -1.0], [-1.0, 1.0, 21.0, 1.0], [-1.0, -1.0, -1.0, 1.0], [21.0, -1.0, 21.0, 1.0]]
    + [s for k in range(10) for s in _box(2.0 * k + 0.6, 1.0, 2.0 * k + 1.4, 1.5)[:1]]
)


def cast(segments: np.ndarray, poses: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Exact ranges from per-ray ``poses`` (n, 3) along robot-frame ``angles`` (ccw); 0 beyond range."""
    x, y = poses[:, 0], poses[:, 1]
    d = np.stack([np.cos(poses[:, 2] + angles), np.sin(poses[:, 2] + angles)], axis=1)
    out = np.full(len(angles), np.inf)
    for x0, y0, x1, y1 in segments:
        ex, ey = x1 - x0, y1 - y0
        den = d[:, 0] * ey - d[:, 1] * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((x0 - x) * ey - (y0 - y) * ex) / den
            u = ((x0 - x) * d[:, 1] - (y0 - y) * d[:, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        out = np.where(ok & (t < out), t, out)
    out[~np.isfinite(out) | (out > MAX_RANGE_M)] = 0.0
    return out


def _track(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed dense curve (n, 2) as arc lengths (n,), points and headings (tangent directions)."""
    d = np.diff(xy, axis=0, append=xy[:1])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return s, np.vstack([xy, xy[:1]]), np.concatenate([th, th[:1] + 2 * math.pi])


# The ring corridor's centreline: a superellipse through (+-6, 0) and (0, +-4), 0.8 m clear of the block's
# corners, driven counter-clockwise.
_U = np.linspace(0.0, 2 * math.pi, 20000, endpoint=False)
RING_TRACK = _track(np.stack([6.0 * np.sign(np.cos(_U)) * np.abs(np.cos(_U)) ** 0.25,
                              4.0 * np.sign(np.sin(_U)) * np.abs(np.sin(_U)) ** 0.25], axis=1))


def track_pose(track: tuple[np.ndarray, np.ndarray, np.ndarray], dist_m: np.ndarray) -> np.ndarray:
    """Poses (n, 3) ``dist_m`` metres along a closed track (laps repeat)."""
    s, xy, th = track
    lap = s[-1]
    k, r = np.divmod(np.asarray(dist_m, dtype=np.float64), lap)
    out = np.stack(
        [np.interp(r, s, xy[:, 0]), np.interp(r, s, xy[:, 1]), np.interp(r, s, th) + 2 * math.pi * k], axis=1
    )
    out[:, 2] = np.remainder(out[:, 2] + math.pi, 2 * math.pi) - math.pi
    return out


def record(
    segments: np.ndarray,
    truth_at,
    duration_s: float,
    *,
    turn_scale: float = 1.0,
    trans_scale: float = 1.0,
    odom_hz: float = 50.0,
) -> Sequence:
    """A run: MBot-convention scans (clockwise thetas, per-ray motion) cast in ``segments`` from the truth
    ``truth_at(t (n,)) -> (n, 3)``, and odometry that integrates the truth's increments with its rotation
    scaled by ``turn_scale`` and its translation by ``trans_scale`` (a miscalibrated robot: the drift a
    filter has to correct and, over a loop, cannot quite)."""
    period = 1.0 / SCAN_HZ
    th = (np.arange(N_RAYS) + 0.5) * (2 * math.pi / N_RAYS)
    scans = []
    for k in range(1, round(duration_s * SCAN_HZ)):
        t_end = k * period
        times = t_end - period * (1 - (np.arange(N_RAYS) + 1) / N_RAYS)
        scans.append(RawScan(round(t_end * 1e6), cast(segments, truth_at(times), -th), th, None))
    ot = np.arange(0.0, duration_s + 0.5, 1.0 / odom_hz)
    truth = truth_at(ot)
    inc = relative(truth[:-1], truth[1:])
    inc[:, :2] *= trans_scale
    inc[:, 2] *= turn_scale
    odom = [truth[0]]
    for d in inc:
        odom.append(compose(odom[-1], d))
    return Sequence("ring", scans, ot, np.asarray(odom), ot.copy(), truth, duration_s, {"format": "test"})


def ring_run(laps: float = 2.0, speed_m_s: float = 0.8) -> Sequence:
    lap = RING_TRACK[0][-1]
    return record(RING, lambda t: track_pose(RING_TRACK, speed_m_s * np.asarray(t)), laps * lap / speed_m_s,
                  turn_scale=1.02, trans_scale=1.03)


def corridor_run(speed_m_s: float = 0.8) -> Sequence:
    """Up the repeating corridor and back (18 m each way), turning on the spot at the far end."""
    turn_s = math.pi / 1.0
    leg_s = 18.0 / speed_m_s

    def at(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        s = np.clip(t, 0, leg_s) * speed_m_s - np.clip(t - leg_s - turn_s, 0, leg_s) * speed_m_s
        th = np.clip(t - leg_s, 0, turn_s) * 1.0
        return np.stack([s, np.zeros_like(s), th], axis=1)

    return record(CORRIDOR, at, 2 * leg_s + turn_s, turn_scale=1.02, trans_scale=1.03)


def closure_errors(seq: Sequence, res) -> np.ndarray:
    """Per accepted closure: how far (m) its measured pose of the node lies from the truth's
    (:func:`slam_worlds.closure_errors`)."""
    back = res.backend
    assert len(back._traj_node) == len(res.t_s)  # every filter pose was handed to the back end
    return sw.closure_errors(back, res.t_s, seq)


@pytest.mark.parametrize("submap_edges", [False, True])
def test_ring_twice_closures_found_and_true(submap_edges: bool):
    seq = ring_run(laps=1.4, speed_m_s=1.0)
    res = run(seq, SlamConfig(), np.random.default_rng(0),
              loop_closure=LoopClosureConfig(submap_edges=submap_edges))
    lc = res.loop_closure
    assert lc is not None and lc["accepted"] >= 10 and lc["optimizations"] >= 1
    err = closure_errors(seq, res)
    # Every accepted closure is a true one: its pose of the node within 0.15 m of the exact truth.
    assert err.max() <= 0.15, np.sort(err)[-5:]


@pytest.mark.parametrize("submap_edges", [False, True])
def test_repeating_corridor_no_false_closure(submap_edges: bool):
    seq = corridor_run()
    res = run(
        seq, SlamConfig(), np.random.default_rng(0), loop_closure=LoopClosureConfig(submap_edges=submap_edges)
    )
    lc = res.loop_closure
    assert lc is not None and lc["searches"] > 0  # the way back passes the submaps of the way out
    err = closure_errors(seq, res)
    # The doorways repeat every 2 m: a closure one period off would be 2 m wrong.
    assert err.size == 0 or err.max() <= 0.15, np.sort(err)[-5:]


def test_scan_consistency_sees_a_doubled_wall():
    """The truth-free measure LoopClosure.choose uses: a scan moved off its place scores worse."""
    seq = ring_run(laps=0.3)
    res = run(seq, SlamConfig(), np.random.default_rng(0), keep_scans=True)
    from mazebot.geometry import interpolate_poses

    truth = interpolate_poses(res.t_s, seq.truth_t, seq.truth)
    bent = truth.copy()
    bent[len(bent) // 2:, 1] += 0.3  # the second half 0.3 m to the side: its walls double
    m = SlamConfig().mapping
    # Weakly: 0.024 -> 0.028 m here (a doubled wall's hits are partly cleared by the other copy's rays).
    assert scan_consistency(bent, res.scans, m) > scan_consistency(truth, res.scans, m)


def _candidates_test_backend():
    from mazebot.slam.backend import LoopClosure
    from mazebot.slam.config import MappingConfig, SensorModelConfig

    back = LoopClosure(LoopClosureConfig(), MappingConfig(), SensorModelConfig())
    for k in range(30):
        back.graph.add_node(np.array([0.2 * k, 0.0, 0.0]))
    return back


def _candidate(back, node: int, submap: int, anchor: int, shift_m: float):
    """A match of ``node`` against ``submap`` (tied to node ``anchor``) that would move it ``shift_m`` along
    x."""
    from mazebot.slam.backend import Closure

    est = np.asarray(back.graph.nodes)
    z = relative(est[anchor], compose(est[node], np.array([shift_m, 0.0, 0.0])))
    return Closure(node, submap, anchor, np.asarray(z), 0.8, -math.inf, np.eye(3))


def test_confirm_needs_two_submaps_and_no_contradiction():
    """_confirm: three nodes that agree against one submap only are not enough (a corridor's scans slid
    along it agree with each other); with a second submap agreeing they are accepted, unless another
    match of those nodes would move them elsewhere."""
    back = _candidates_test_backend()
    back._candidates = [_candidate(back, n, 0, 2, 1.0) for n in (20, 21, 22)]
    back._confirm(22)
    assert back.stats.accepted == 0

    back = _candidates_test_backend()
    back._candidates = [_candidate(back, n, 0, 2, 1.0) for n in (20, 21, 22)] + [
        _candidate(back, 22, 1, 8, 1.02)
    ]
    back._confirm(22)
    assert back.stats.accepted == 4 and not back._candidates

    back = _candidates_test_backend()
    back._candidates = (
        [_candidate(back, n, 0, 2, 1.0) for n in (20, 21, 22)]
        + [_candidate(back, 22, 1, 8, 1.02)]
        + [_candidate(back, 21, 2, 14, -1.0)]
    )
    back._confirm(22)
    assert back.stats.accepted == 0 and len(back._candidates) == 5  # all wait: one of the two groups is false


def test_submaps_far_from_the_node_are_not_searched():
    """``search_near_m``: a submap is searched only where one of its nodes came within it of the node. On
    the ring's second lap every revisit passes within centimetres of the first lap's nodes; with 1 mm no
    submap qualifies (counted as ``searches_far``), with the default the closures come as before."""
    seq = ring_run(laps=1.4, speed_m_s=1.0)
    lc_cfg = LoopClosureConfig(search_near_m=1e-3)
    none = run(seq, SlamConfig(), np.random.default_rng(0), loop_closure=lc_cfg)
    lc = none.loop_closure
    assert lc is not None and lc["searches"] == 0 and lc["searches_far"] > 0 and lc["accepted"] == 0
    near = run(seq, SlamConfig(), np.random.default_rng(0), loop_closure=LoopClosureConfig())
    assert near.loop_closure is not None and near.loop_closure["accepted"] >= 10
