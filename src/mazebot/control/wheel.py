"""The MBot firmware's lowest loop: body twist -> wheel speed setpoints -> PWM duties.

Structure follows the MBot firmware's controller (``mbot_motor_vel_ctlr`` / ``mbot_ctlr``, seed §II-B): an
optional body yaw-rate loop corrects the commanded ``wz``; the corrected twist becomes wheel speed
setpoints (:func:`mazebot.robot.wheels_from_body`, right wheel mirrored); one PID per wheel turns the speed
error into a duty added to the calibration's feed-forward duty (:meth:`MotorCalibration.duty_for_speed`).

Units of the gains (the firmware's):

* wheel loops (``left``, ``right``): error = wheel **rim** speed setpoint - measured rim speed, i.e.
  ``R (ω_sp - ω_meas)`` in **m/s** (ω in the motor's own sense, R the wheel radius); output = PWM duty
  (dimensionless, -1..1). So ``kp = 0.26`` adds 0.26 duty per m/s of error and ``kd`` is duty per m/s².
  Why m/s and not rad/s: the seed's Table III gains are only stable in these units. With the Table II
  plant gain (~17 rad/s per unit duty), a 25 Hz loop and any motor time constant from 0.05 to 0.3 s,
  ``kd = 0.025`` duty/(rad/s²) puts a closed-loop pole outside the unit circle (|z| = 1.8-8.8), whereas
  in m/s the largest pole is |z| = 0.55-0.86 (eigenvalues of the sampled PD loop, worked in the tests).
* yaw-rate loop (``wz``): error = commanded - measured body yaw rate, **rad/s**; output = a yaw-rate
  correction in rad/s added to the commanded ``wz`` before the wheel setpoints are computed.

``use_filter=False`` reproduces the seed's controller: raw (unfiltered) measured speeds and a plain
derivative of the error (seed §II-B-3); ``use_filter=True`` low-passes the measured wheel speeds and yaw
rate at ``speed_filter_hz`` and the derivative (on the measurement) at ``derivative_filter_hz``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mazebot.robot import MotorCalibration, RobotParams, wheels_from_body

from .pid import PID, LowPass, PIDGains

# Seed Table III: final controller gains.
SEED_WHEEL_GAINS = PIDGains(kp=0.26, ki=0.0, kd=0.025)
SEED_WZ_GAINS = PIDGains(kp=0.75, ki=0.0, kd=0.0)


@dataclass(frozen=True, slots=True)
class WheelControllerConfig:
    """Gains and filters of :class:`WheelVelocityController` (see the module docstring for gain units).

    Attributes:
        left: left wheel PID, error in m/s of wheel rim speed, output duty. Seed Table III (0.26, 0, 0.025).
        right: right wheel PID, as ``left``. Seed Table III.
        wz: yaw-rate PID, error in rad/s, output rad/s of yaw-rate correction. Seed Table III (0.75, 0, 0).
        speed_filter_hz: cutoff of the first-order low-pass on measured wheel speeds and yaw rate, Hz.
            mazebot's choice (the seed had none): well below the 12.5 Hz Nyquist rate of the MBot's 25 Hz
            control loop, well above the ~2 Hz closed-loop bandwidth.
        derivative_filter_hz: cutoff of the low-pass on the derivative term, Hz. mazebot's choice, as above.
        use_filter: True for the filtered controller, False for the seed's unfiltered one (§II-B-3).
        use_wz_loop: run the yaw-rate loop when a measured yaw rate is given (seed §II-B-1: it had one).
        use_feedforward: add the calibration's duty for the setpoint (seed §II-A-1, Table II).
        max_duty: output clamp, |duty| <= max_duty (the MBot's PWM range is -1..1).
        max_wz_correction_rad_s: clamp on the yaw-rate loop's correction. mazebot's choice (the MBot's
            max turn rate is about pi rad/s).
    """

    left: PIDGains = field(default_factory=lambda: SEED_WHEEL_GAINS)
    right: PIDGains = field(default_factory=lambda: SEED_WHEEL_GAINS)
    wz: PIDGains = field(default_factory=lambda: SEED_WZ_GAINS)
    speed_filter_hz: float = 5.0
    derivative_filter_hz: float = 5.0
    use_filter: bool = True
    use_wz_loop: bool = True
    use_feedforward: bool = True
    max_duty: float = 1.0
    max_wz_correction_rad_s: float = math.pi

    def __post_init__(self) -> None:
        if not 0.0 < self.max_duty <= 1.0:
            raise ValueError(f"max_duty must be in (0, 1], got {self.max_duty}")


DEFAULT_CONFIG = WheelControllerConfig()
SEED_UNFILTERED = WheelControllerConfig(use_filter=False)
"""The seed's final controller: Table III gains, no low-pass filters."""
DEFAULT_CALIBRATION = MotorCalibration()  # seed Table II means
DEFAULT_PARAMS = RobotParams()  # MBot Classic


class WheelVelocityController:
    """Per-wheel speed PIDs with calibration feed-forward and an optional yaw-rate loop.

    Wheel speeds are rad/s in each motor's own sense (right mirrored: forward = left +, right -); duties
    are in the same sense, -max_duty..max_duty. A wheel whose setpoint is exactly zero gets zero duty
    and its PID is reset (the firmware stops a motor commanded to stop rather than servoing in the dead
    band).
    """

    def __init__(self, config: WheelControllerConfig = DEFAULT_CONFIG,
                 calibration: MotorCalibration = DEFAULT_CALIBRATION,
                 params: RobotParams = DEFAULT_PARAMS) -> None:
        self.config = config
        self.calibration = calibration
        self.params = params
        cut_speed = config.speed_filter_hz if config.use_filter else 0.0
        self._wheel_pid = [
            PID(g, out_min=-config.max_duty, out_max=config.max_duty,
                derivative_filter_hz=config.derivative_filter_hz, filtered=config.use_filter)
            for g in (config.left, config.right)
        ]
        self._wz_pid = PID(config.wz, out_min=-config.max_wz_correction_rad_s,
                           out_max=config.max_wz_correction_rad_s,
                           derivative_filter_hz=config.derivative_filter_hz, filtered=config.use_filter)
        self._speed_lpf = [LowPass(cut_speed), LowPass(cut_speed)]
        self._wz_lpf = LowPass(cut_speed)
        self.setpoints: tuple[float, float] = (0.0, 0.0)
        self.filtered_speeds: tuple[float, float] = (0.0, 0.0)
        self.duties: tuple[float, float] = (0.0, 0.0)

    def reset(self) -> None:
        """Forget all PID and filter state."""
        for pid in (*self._wheel_pid, self._wz_pid):
            pid.reset()
        for f in (*self._speed_lpf, self._wz_lpf):
            f.reset()
        self.setpoints = (0.0, 0.0)
        self.filtered_speeds = (0.0, 0.0)
        self.duties = (0.0, 0.0)

    def update_body(self, vx_cmd: float, wz_cmd: float, wheel_speeds_meas: tuple[float, float], dt_s: float,
                    wz_meas: float | None = None) -> tuple[float, float]:
        """Duties ``(left, right)`` for a body twist command.

        Args:
            vx_cmd: forward speed command, m/s.
            wz_cmd: yaw-rate command, rad/s (counter-clockwise positive).
            wheel_speeds_meas: measured ``(vL, vR)``, rad/s, motor sense (right mirrored).
            dt_s: control period, s.
            wz_meas: measured yaw rate (e.g. the gyro), rad/s; the yaw-rate loop runs only when given and
                ``use_wz_loop`` is set.
        """
        wz_sp = wz_cmd
        if self.config.use_wz_loop and wz_meas is not None:
            if vx_cmd == 0.0 and wz_cmd == 0.0:
                self._wz_pid.reset()
                self._wz_lpf.reset()
            else:
                wz_f = self._wz_lpf.update(wz_meas, dt_s)
                wz_sp = wz_cmd + self._wz_pid.update(wz_cmd, wz_f, dt_s)
        return self.update_wheels(wheels_from_body(vx_cmd, wz_sp, self.params), wheel_speeds_meas, dt_s)

    def update_wheels(self, setpoints: tuple[float, float], wheel_speeds_meas: tuple[float, float],
                      dt_s: float) -> tuple[float, float]:
        """Duties ``(left, right)`` for wheel speed setpoints ``(vL, vR)`` in rad/s, motor sense."""
        duties = [0.0, 0.0]
        filt = [0.0, 0.0]
        r = self.params.wheel_radius_m
        for i in (0, 1):
            meas_f = self._speed_lpf[i].update(float(wheel_speeds_meas[i]), dt_s)
            filt[i] = meas_f
            sp = float(setpoints[i])
            if sp == 0.0:
                self._wheel_pid[i].reset()
                continue
            ff = self.calibration.duty_for_speed(i, sp) if self.config.use_feedforward else 0.0
            # Error in rim speed, m/s (see the module docstring for why).
            duties[i] = self._wheel_pid[i].update(r * sp, r * meas_f, dt_s, feedforward=ff)
        self.setpoints = (float(setpoints[0]), float(setpoints[1]))
        self.filtered_speeds = (filt[0], filt[1])
        self.duties = (duties[0], duties[1])
        return self.duties
