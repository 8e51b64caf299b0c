"""The motion controller on the bus: CONTROLLER_PATH in, MBOT_VEL_CMD out (core: control.follower).

Inputs:

* ``CONTROLLER_PATH`` (``path2D_t``, map frame): answered at once on ``MSG_CONFIRM``
  (``mbot_message_received_t`` with ``creation_time`` = the path's utime and ``channel`` =
  CONTROLLER_PATH, the MBot's handshake), then followed. A path with no waypoints stops the robot (how a
  planner says "no path").
* ``MBOT_ODOMETRY`` (``pose2D_t``, odom frame): the pose the loop runs on; kept for ``history_s``.
* ``SLAM_STATUS`` (``slam_status_t``): while its slam_mode is 1 ("action only", the SLAM node's lost
  signal) the robot is held still with zero twists. When the mode changes back the SLAM has relocalized,
  so the path (planned from the old pose) is dropped; the robot waits for the next one.
* ``SLAM_POSE`` (``pose2D_t``, map frame): refreshes the odom->map correction
  ``T_map_odom = slam_pose ⊕ odom_pose(t)⁻¹``, with ``odom_pose(t)`` interpolated in the odometry history
  at the SLAM pose's utime. Until one arrives, map = odom.

Output: ``MBOT_VEL_CMD`` (``twist2D_t``) every ``1 / rate_hz`` s while a path is followed; a zero twist at
the end of the path, on an empty path, and for ``stop_repeat_s`` afterwards (so one lost message cannot
leave the robot moving); silence when idle, leaving the bus to other command sources.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mazebot import channels
from mazebot.control.follower import FollowerConfig, PathFollower
from mazebot.geometry import Pose2D, interpolate_poses
from mazebot.msgs import mbot_message_received_t, path2D_t, pose2D_t, slam_status_t, twist2D_t
from mazebot.runner import NodeContext
from mazebot.slam.config import MBOT_ACTION_ONLY


@dataclass(frozen=True)
class ControllerNodeConfig:
    """Attributes:
    follower: the path follower (mode, limits, tolerances).
    rate_hz: command rate, Hz. 25 Hz: the MBot firmware's control rate (``MAIN_LOOP_HZ``), within the
        issue's 25-50 Hz.
    history_s: odometry kept to match SLAM poses' utimes, s. 2 s: mazebot's choice, covering a SLAM
        update's latency many times.
    stop_repeat_s: how long zero twists are repeated after stopping, s. mazebot's choice.
    """

    follower: FollowerConfig = field(default_factory=FollowerConfig)
    rate_hz: float = 25.0
    history_s: float = 2.0
    stop_repeat_s: float = 0.2

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError(f"controller rate_hz must be positive, got {self.rate_hz}")


class ControllerNode:
    """Path follower node (see the module docstring)."""

    def __init__(self, ctx: NodeContext, config: ControllerNodeConfig = ControllerNodeConfig()) -> None:
        self.ctx = ctx
        self.config = config
        self.follower = PathFollower(config.follower)
        self.odom_pose: Pose2D | None = None
        self.map_from_odom = Pose2D()
        self._hist: collections.deque[tuple[int, float, float, float]] = collections.deque()
        self._stop_until_s = -math.inf
        self._last_tick_s: float | None = None
        self.paths_received = 0
        self.paths_completed = 0
        self.last_twist: tuple[float, float] = (0.0, 0.0)
        self.slam_lost = False  # SLAM_STATUS says "action only": hold still, keep the path
        self.holds = 0
        bus = ctx.bus
        bus.subscribe(channels.CONTROLLER_PATH, path2D_t, self._on_path)
        bus.subscribe(channels.MBOT_ODOMETRY, pose2D_t, self._on_odom)
        bus.subscribe(channels.SLAM_POSE, pose2D_t, self._on_slam)
        bus.subscribe(channels.SLAM_STATUS, slam_status_t, self._on_slam_status)
        ctx.scheduler.every(1.0 / config.rate_hz, self._tick, name="controller")

    # --- frames ---
    @property
    def pose(self) -> Pose2D | None:
        """The robot's pose in the map frame (odometry corrected by the last SLAM pose), or None."""
        if self.odom_pose is None:
            return None
        return self.map_from_odom.compose(self.odom_pose)

    def odom_at(self, utime: int) -> Pose2D | None:
        """Odometry pose at ``utime`` interpolated in the history; None outside it (beyond 0.1 s)."""
        if not self._hist:
            return None
        h = np.array(self._hist, dtype=np.float64)
        t = h[:, 0]
        if utime < t[0] - 1e5 or utime > t[-1] + 1e5:
            return None
        if len(h) == 1:
            return Pose2D(h[0, 1], h[0, 2], h[0, 3])
        return Pose2D.from_array(interpolate_poses(np.array([float(utime)]), t, h[:, 1:])[0])

    # --- inputs ---
    def _on_path(self, _ch: str, msg: Any) -> None:
        self.paths_received += 1
        ack = mbot_message_received_t()
        ack.utime = self.ctx.clock.now_utime()
        ack.creation_time = int(msg.utime)
        ack.channel = channels.CONTROLLER_PATH
        self.ctx.bus.publish(channels.MSG_CONFIRM, ack)
        n = int(msg.path_length)
        pts = np.array([(p.x, p.y, p.theta) for p in msg.path[:n]], dtype=np.float64).reshape(-1, 3)
        if n == 0 or not np.all(np.isfinite(pts)):
            self._stop(abandon=True)
            return
        self.follower.set_path(pts)

    def _on_odom(self, _ch: str, msg: Any) -> None:
        self.odom_pose = Pose2D(float(msg.x), float(msg.y), float(msg.theta))
        self._hist.append((int(msg.utime), self.odom_pose.x, self.odom_pose.y, self.odom_pose.theta))
        cutoff = int(msg.utime) - round(self.config.history_s * 1e6)
        while self._hist and self._hist[0][0] < cutoff:
            self._hist.popleft()

    def _on_slam(self, _ch: str, msg: Any) -> None:
        odom = self.odom_at(int(msg.utime))
        if odom is None:
            odom = self.odom_pose
        if odom is None:
            return
        slam = Pose2D(float(msg.x), float(msg.y), float(msg.theta))
        self.map_from_odom = slam.compose(odom.inverse())

    def _on_slam_status(self, _ch: str, msg: Any) -> None:
        lost = int(msg.slam_mode) == MBOT_ACTION_ONLY
        if lost and not self.slam_lost:
            self.holds += 1
        elif self.slam_lost and not lost and self.follower.active:
            # Relocalized: the pose jumped, and the path was planned from the old one. Stop and wait for
            # the new path that the exploration node asks for at once.
            self._stop(abandon=True)
        self.slam_lost = lost

    # --- output ---
    def _stop(self, abandon: bool = False) -> None:
        if abandon:
            self.follower.stop()
        else:
            self.paths_completed += 1
        self._stop_until_s = self.ctx.clock.now_s() + self.config.stop_repeat_s
        self._publish(0.0, 0.0)

    def _publish(self, vx: float, wz: float) -> None:
        m = twist2D_t()
        m.utime = self.ctx.clock.now_utime()
        m.vx, m.vy, m.wz = vx, 0.0, wz
        self.last_twist = (vx, wz)
        self.ctx.bus.publish(channels.MBOT_VEL_CMD, m)

    def _tick(self, now_s: float) -> None:
        dt = 1.0 / self.config.rate_hz if self._last_tick_s is None else now_s - self._last_tick_s
        self._last_tick_s = now_s
        pose = self.pose
        if self.follower.active and self.slam_lost:
            self._publish(0.0, 0.0)  # the map pose is not known: do not drive on it
            return
        if self.follower.active and pose is not None:
            vx, wz = self.follower.update(pose, dt)
            if not self.follower.active:  # just finished
                self._stop()
                return
            self._publish(vx, wz)
        elif now_s <= self._stop_until_s:
            self._publish(0.0, 0.0)
