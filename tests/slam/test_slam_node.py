"""The SLAM node on an in-process bus: MBot messages out, counters, reset to localization."""

from __future__ import annotations

import collections

import numpy as np
import pytest

import slam_worlds as sw
from mazebot import channels as ch
from mazebot.io.mapfile import write_map
from mazebot.metrics import ate
from mazebot.msgs import (
    mbot_slam_reset_t,
    occupancy_grid_t,
    particles_t,
    pose2D_t,
    slam_status_t,
)
from mazebot.nodes.slam_node import SlamNode, SlamNodeConfig
from mazebot.runner import Lockstep
from slam_worlds import drawn_grid, kidnapped_room, sequence


def _feed(ls: Lockstep, room, with_odometry: bool = True) -> None:
    """A 50 Hz timer publishing the room's odometry and, when due, its scans (as lidar_t)."""
    sw.feed(ls, room, with_odometry=with_odometry)


def _listen(ls: Lockstep) -> dict[str, list]:
    got: dict[str, list] = collections.defaultdict(list)
    for c, t in ((ch.SLAM_POSE, pose2D_t), (ch.SLAM_MAP, occupancy_grid_t), (ch.SLAM_PARTICLES, particles_t),
                 (ch.SLAM_STATUS, slam_status_t)):
        ls.bus.subscribe(c, t, lambda c_, m: got[c_].append(m))
    return got


def test_node_publishes_pose_map_particles_status():
    room = sequence(duration_s=6.0, seed=1)
    ls = Lockstep()
    node = SlamNode(ls.ctx, SlamNodeConfig(particles=400, max_particles_published=300))
    got = _listen(ls)
    _feed(ls, room)
    ls.run_until(6.0)
    poses = got[ch.SLAM_POSE]
    assert len(poses) >= len(room.scans) - 2
    t = np.array([m.utime for m in poses]) * 1e-6
    assert set(np.round(t * 1e6).astype(int)) <= {s.utime for s in room.scans}  # stamped with the scans
    p = np.array([[m.x, m.y, m.theta] for m in poses])
    assert ate(t, p, room.truth_t, room.truth).rmse_m < 0.03
    assert 4 <= len(got[ch.SLAM_MAP]) <= 7  # ~1 Hz
    m = got[ch.SLAM_MAP][-1]
    assert m.num_cells == m.width * m.height == len(m.cells) and max(m.cells) > 0
    parts = got[ch.SLAM_PARTICLES]
    assert 8 <= len(parts) <= 13  # ~2 Hz
    assert all(0 < q.num_particles <= 300 for q in parts)
    assert sum(x.weight for x in parts[-1].particles) == pytest.approx(1.0)
    assert {s.slam_mode for s in got[ch.SLAM_STATUS]} == {3}
    st = node.stats
    assert st["updates"] == len(poses) and st["scans_received"] == len(room.scans)
    assert node.mean_update_ms() > 0 and node.summary()["update_time"]["mean_ms"] > 0
    assert node.grid() is not None


def test_scans_without_odometry_are_dropped_and_counted():
    room = sequence(duration_s=2.0)
    ls = Lockstep()
    node = SlamNode(ls.ctx, SlamNodeConfig(particles=50, max_queue=3))
    got = _listen(ls)
    _feed(ls, room, with_odometry=False)
    ls.run_until(2.0)
    assert not got[ch.SLAM_POSE]
    assert node.stats["skipped_no_odometry"] == len(room.scans) - 3 and node.stats["scans_queued"] == 3


def test_reset_switches_to_localization(tmp_path):
    room = sequence(duration_s=4.0, seed=2)
    mp = tmp_path / "room.map"
    write_map(mp, drawn_grid())
    ls = Lockstep()
    node = SlamNode(ls.ctx, SlamNodeConfig(particles=200))
    got = _listen(ls)
    r = mbot_slam_reset_t()
    r.utime, r.slam_mode, r.slam_map_location, r.retain_pose = 0, 2, str(mp), False
    ls.bus.publish(ch.SLAM_RESET, r)
    bad = mbot_slam_reset_t()
    bad.utime, bad.slam_mode, bad.slam_map_location, bad.retain_pose = 0, 7, "", False
    ls.bus.publish(ch.SLAM_RESET, bad)
    _feed(ls, room)
    ls.run_until(4.0)
    assert node.slam.mode.value == "localize" and node.stats["bad_resets"] == 1
    assert got[ch.SLAM_STATUS][-1].slam_mode == 2 and got[ch.SLAM_STATUS][-1].map_path == str(mp)
    last = got[ch.SLAM_POSE][-1]
    truth = room.truth[np.searchsorted(room.truth_t, last.utime * 1e-6)]
    assert np.hypot(last.x - truth[0], last.y - truth[1]) < 0.1


def test_node_says_lost_at_once_and_found_again():
    """A kidnap in the room (slam_worlds.kidnapped_room): SLAM_STATUS turns to 1 ("action only") on the first
    lost scan and back to 3 when the search relocalizes."""
    room = kidnapped_room(t_kidnap=16.0, jump_s=-5.0, duration_s=18.0)
    ls = Lockstep()
    node = SlamNode(ls.ctx, SlamNodeConfig())
    got = _listen(ls)
    _feed(ls, room)
    ls.run_until(18.0)
    modes = [(m.utime * 1e-6, m.slam_mode) for m in got[ch.SLAM_STATUS]]
    lost = [t for t, m in modes if m == 1]
    assert lost and 16.0 <= lost[0] < 16.3
    assert any(m == 3 and t > lost[-1] for t, m in modes)  # found again
    assert node.stats["lost_episodes"] == 1 and node.stats["found_again"] == 1
