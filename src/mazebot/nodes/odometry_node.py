"""Odometry on the bus: MBOT_ENCODERS (+ MBOT_IMU) -> MBOT_ODOMETRY, reset by MBOT_ODOMETRY_RESET.

One ``pose2D_t`` is published per encoder message, stamped with the encoder message's ``utime`` (the
sensor's time, so a consumer can pair it with scans of the same clock). Both encoder generations are
accepted on MBOT_ENCODERS, told apart by fingerprint: the current ``mbot_encoders_t`` (motor sense,
``delta_time`` in µs) and the 2017 ``mbot_encoder_t`` (right delta positive forward: negated here, period
from utime differences); likewise the IMU's ``gyro[2]`` in rad/s (current) or deg/s (2017), see
:mod:`mazebot.io.odometry_log`. With gyrodometry on, the step uses the mean gyro rate of the IMU messages
received since the previous encoder message (or the latest one when none arrived).

A ``pose2D_t`` on MBOT_ODOMETRY_RESET sets the pose and is echoed at once on MBOT_ODOMETRY.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mazebot import channels
from mazebot.geometry import Pose2D
from mazebot.msgs import mbot_encoder_t, mbot_encoders_t, mbot_imu_2017_t, mbot_imu_t, pose2D_t
from mazebot.odometry.wheel import GyrodometryConfig, WheelOdometry
from mazebot.robot import RobotParams
from mazebot.runner import NodeContext


@dataclass(frozen=True)
class OdometryNodeConfig:
    """Attributes:
    gyrodometry: use the gyro for heading when it disagrees with the wheels (seed §II-A-3).
    gyro: threshold, bias and scale of gyrodometry (defaults: :class:`GyrodometryConfig`).
    params: the robot's constants (default MBot Classic; use ``mazebot.odometry.wheel.MBOT_2017`` for
        the 2017 robot).
    output_channel: where poses go (default MBOT_ODOMETRY, as the MBot firmware publishes it).
    """

    gyrodometry: bool = False
    gyro: GyrodometryConfig = field(default_factory=GyrodometryConfig)
    params: RobotParams = field(default_factory=RobotParams)
    output_channel: str = channels.MBOT_ODOMETRY


_FP_ENC = mbot_encoders_t._get_packed_fingerprint()
_FP_ENC17 = mbot_encoder_t._get_packed_fingerprint()
_FP_IMU = mbot_imu_t._get_packed_fingerprint()
_FP_IMU17 = mbot_imu_2017_t._get_packed_fingerprint()


class OdometryNode:
    """Wheel odometry / gyrodometry node (see the module docstring)."""

    def __init__(self, ctx: NodeContext, config: OdometryNodeConfig = OdometryNodeConfig()) -> None:
        self.ctx = ctx
        self.config = config
        self.odo = WheelOdometry(config.params, config.gyro if config.gyrodometry else None)
        self._last_enc_utime: int | None = None
        self._gyro_sum = 0.0
        self._gyro_n = 0
        self._gyro_last: float | None = None
        self.ignored = 0
        ctx.bus.subscribe_raw(channels.MBOT_ENCODERS, self._on_encoders)
        ctx.bus.subscribe_raw(channels.MBOT_IMU, self._on_imu)
        ctx.bus.subscribe(channels.MBOT_ODOMETRY_RESET, pose2D_t, self._on_reset)

    # --- inputs ---
    def _on_imu(self, _ch: str, data: bytes) -> None:
        fp = data[:8]
        try:
            if fp == _FP_IMU:
                g = float(mbot_imu_t.decode(data).gyro[2])
            elif fp == _FP_IMU17:
                g = math.radians(float(mbot_imu_2017_t.decode(data).gyro[2]))
            else:
                self.ignored += 1
                return
        except Exception:
            self.ignored += 1
            return
        if math.isfinite(g):
            self._gyro_sum += g
            self._gyro_n += 1
            self._gyro_last = g

    def _on_encoders(self, _ch: str, data: bytes) -> None:
        fp = data[:8]
        m: Any
        try:
            if fp == _FP_ENC:
                m = mbot_encoders_t.decode(data)
                dl, dr = int(m.delta_ticks[0]), int(m.delta_ticks[1])
                dt = m.delta_time * 1e-6
            elif fp == _FP_ENC17:
                m = mbot_encoder_t.decode(data)
                dl, dr = int(m.left_delta), -int(m.right_delta)  # 2017: right already flipped
                dt = -1.0
            else:
                self.ignored += 1
                return
        except Exception:
            self.ignored += 1
            return
        utime = int(m.utime)
        prev = self._last_enc_utime
        self._last_enc_utime = utime
        if dt <= 0.0:
            dt = (utime - prev) * 1e-6 if prev is not None else 0.0
        if prev is None and fp == _FP_ENC17:
            return  # the first 2017 delta is relative to a reading we never saw
        gyro = None
        if self._gyro_n:
            gyro = self._gyro_sum / self._gyro_n
        elif self._gyro_last is not None:
            gyro = self._gyro_last
        self._gyro_sum, self._gyro_n = 0.0, 0
        pose = self.odo.update(dl, dr, dt, gyro)
        self._publish(pose, utime)

    def _on_reset(self, _ch: str, msg: Any) -> None:
        self.odo.reset(Pose2D(float(msg.x), float(msg.y), float(msg.theta)))
        self._publish(self.odo.pose, self.ctx.clock.now_utime())

    def _publish(self, pose: Pose2D, utime: int) -> None:
        out = pose2D_t()
        out.utime = utime
        out.x, out.y, out.theta = pose.x, pose.y, pose.theta
        self.ctx.bus.publish(self.config.output_channel, out)
