"""The simulator on the bus: motor commands in; encoders, IMU, lidar, ground truth and status out.

:class:`SimNode` wraps :class:`mazebot.sim.simulator.Simulator`. It listens to ``MBOT_MOTOR_PWM_CMD``
(``mbot_motor_pwm_t``), ``MBOT_MOTOR_VEL_CMD`` (``mbot_motor_vel_t``) and ``MBOT_VEL_CMD``
(``twist2D_t``) — a command is stamped with the sim time it arrives at — and publishes, on timers of the
shared scheduler:

============== ================== ============================== ====================================
channel        type               rate (default)                 first message
============== ================== ============================== ====================================
TRUE_POSE      pose2D_t           ``true_pose_hz`` (100 Hz)      t = 0
MBOT_ENCODERS  mbot_encoders_t    ``firmware_hz`` (25 Hz)        t = one firmware period
MBOT_IMU       mbot_imu_t         ``firmware_hz``                with the encoders
MBOT_MOTOR_VEL mbot_motor_vel_t   ``firmware_hz``                the firmware's measured wheel speeds
LIDAR          lidar_t            ``lidar.rate_hz`` (8 Hz)       t = one revolution
SIM_STATUS     sim_status_t       ``status_hz`` (10 Hz)          t = one status period
============== ================== ============================== ====================================

:class:`ScriptedDriveNode` plays a :class:`mazebot.sim.drive.DriveScript` on ``MBOT_VEL_CMD``.
"""

from __future__ import annotations

import numpy as np

from .. import channels as ch
from ..msgs import (
    lidar_t,
    mbot_encoders_t,
    mbot_imu_t,
    mbot_motor_pwm_t,
    mbot_motor_vel_t,
    pose2D_t,
    sim_status_t,
    twist2D_t,
)
from ..runner import NodeContext
from ..sim.drive import DriveScript
from ..sim.simulator import SimConfig, Simulator
from ..sim.world import World


class SimNode:
    """The simulated MBot (firmware, sensors and truth) as a node.

    Args:
        ctx: bus, clock and scheduler.
        world: the truth world.
        config: the simulated robot.
        rng: a seeded generator (or int seed) for every noise source.
        publish_motor_vel: also publish the firmware's measured wheel speeds on MBOT_MOTOR_VEL.
    """

    def __init__(self, ctx: NodeContext, world: World, config: SimConfig = SimConfig(),
                 rng: np.random.Generator | int | None = None, *, publish_motor_vel: bool = True) -> None:
        self.ctx = ctx
        self.config = config
        self.sim = Simulator(world, config, rng)
        self.publish_motor_vel = publish_motor_vel
        bus = ctx.bus
        bus.subscribe(ch.MBOT_MOTOR_PWM_CMD, mbot_motor_pwm_t, self._on_pwm)
        bus.subscribe(ch.MBOT_MOTOR_VEL_CMD, mbot_motor_vel_t, self._on_wheel_vel)
        bus.subscribe(ch.MBOT_VEL_CMD, twist2D_t, self._on_twist)
        t0 = ctx.clock.now_s()
        sch = ctx.scheduler
        fw_period = 1.0 / config.firmware_hz
        # Registration order fixes the order of timers due at the same instant: truth first, then the
        # firmware (which sets new duties), the lidar and the status.
        sch.every(1.0 / config.true_pose_hz, self._true_pose, phase_s=t0, name="sim.true_pose")
        sch.every(fw_period, self._firmware, phase_s=t0 + fw_period, name="sim.firmware")
        if config.lidar_enabled:
            lp = config.lidar.period_s
            sch.every(lp, self._lidar, phase_s=t0 + lp, name="sim.lidar")
        sp = 1.0 / config.status_hz
        sch.every(sp, self._status, phase_s=t0 + sp, name="sim.status")
        self._t0 = t0

    # The simulator's clock starts at 0 at the node's creation; messages carry the bus clock's utime.
    def _sim_t(self, now_s: float) -> float:
        return now_s - self._t0

    def _utime(self, now_s: float) -> int:
        return round(now_s * 1e6)

    def _on_pwm(self, _ch: str, msg: mbot_motor_pwm_t) -> None:
        self.sim.command_pwm(self._sim_t(self.ctx.clock.now_s()), msg.pwm[0], msg.pwm[1])

    def _on_wheel_vel(self, _ch: str, msg: mbot_motor_vel_t) -> None:
        self.sim.command_wheels(self._sim_t(self.ctx.clock.now_s()), msg.velocity[0], msg.velocity[1])

    def _on_twist(self, _ch: str, msg: twist2D_t) -> None:
        self.sim.command_body(self._sim_t(self.ctx.clock.now_s()), msg.vx, msg.wz)

    def _true_pose(self, now_s: float) -> None:
        p = self.sim.true_pose(self._sim_t(now_s))
        m = pose2D_t()
        m.utime = self._utime(now_s)
        m.x, m.y, m.theta = p.x, p.y, p.theta
        self.ctx.bus.publish(ch.TRUE_POSE, m)

    def _firmware(self, now_s: float) -> None:
        step = self.sim.firmware_tick(self._sim_t(now_s))
        utime = self._utime(now_s)
        enc = mbot_encoders_t()
        enc.utime = utime
        enc.ticks = [step.encoders.ticks[0], step.encoders.ticks[1], 0]
        enc.delta_ticks = [step.encoders.delta_ticks[0], step.encoders.delta_ticks[1], 0]
        enc.delta_time = step.encoders.delta_time_us
        self.ctx.bus.publish(ch.MBOT_ENCODERS, enc)
        imu = mbot_imu_t()
        imu.utime = utime
        r = step.imu
        imu.gyro, imu.accel, imu.mag = list(r.gyro), list(r.accel), [0.0, 0.0, 0.0]
        imu.angles_rpy, imu.angles_quat, imu.temp = list(r.angles_rpy), list(r.angles_quat), r.temp
        self.ctx.bus.publish(ch.MBOT_IMU, imu)
        if self.publish_motor_vel:
            mv = mbot_motor_vel_t()
            mv.utime = utime
            mv.velocity = [step.measured_speeds[0], step.measured_speeds[1], 0.0]
            self.ctx.bus.publish(ch.MBOT_MOTOR_VEL, mv)

    def _lidar(self, now_s: float) -> None:
        scan = self.sim.lidar_scan(self._sim_t(now_s))
        m = lidar_t()
        m.utime = self._utime(now_s)
        shift = m.utime - scan.utime  # 0 unless the node was created after t = 0
        m.num_ranges = int(scan.ranges.shape[0])
        m.ranges = scan.ranges.tolist()
        m.thetas = scan.thetas.tolist()
        m.times = (scan.times + shift).tolist()
        m.intensities = scan.intensities.tolist()
        self.ctx.bus.publish(ch.LIDAR, m)

    def _status(self, now_s: float) -> None:
        s = self.sim.status(self._sim_t(now_s))
        m = sim_status_t()
        m.utime = self._utime(now_s)
        m.collisions = s.collisions
        m.in_contact = s.in_contact
        m.contact_s = s.contact_s
        m.distance_m = s.distance_m
        m.command_mode = s.command_mode
        m.escaped = s.escaped
        self.ctx.bus.publish(ch.SIM_STATUS, m)


class ScriptedDriveNode:
    """Publishes a drive script's twist on ``MBOT_VEL_CMD`` at ``rate_hz`` until the script ends.

    Args:
        ctx: bus, clock and scheduler.
        script: the segments, timed from the node's creation.
        rate_hz: command rate. 10 Hz: mazebot's choice, well inside the firmware's 1 s command timeout.
    """

    def __init__(self, ctx: NodeContext, script: DriveScript, rate_hz: float = 10.0) -> None:
        self.ctx = ctx
        self.script = script
        self._t0 = ctx.clock.now_s()
        self.done = False
        self._timer = ctx.scheduler.every(1.0 / rate_hz, self._tick, phase_s=self._t0, name="drive.script")

    @property
    def end_s(self) -> float:
        """Bus time at which the script ends."""
        return self._t0 + self.script.duration_s

    def _tick(self, now_s: float) -> None:
        cmd = self.script.command_at(now_s - self._t0)
        if cmd is None:
            cmd = (0.0, 0.0)
            self.done = True
            self.ctx.scheduler.cancel(self._timer)
        m = twist2D_t()
        m.utime = round(now_s * 1e6)
        m.vx, m.vy, m.wz = cmd[0], 0.0, cmd[1]
        self.ctx.bus.publish(ch.MBOT_VEL_CMD, m)
