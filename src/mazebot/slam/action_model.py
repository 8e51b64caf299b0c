"""The rotation–translation–rotation action model (seed §II-C-1, Table I; Probabilistic Robotics §5.4).

The odometry step from pose ``a`` to pose ``b`` (both in the odometry frame) is decomposed into a
rotation ``α`` towards the direction of travel, a translation ``ds`` and a final rotation ``dθ − α``::

    ds    = |b_xy − a_xy|
    α     = atan2(b_y − a_y, b_x − a_x) − a_θ     (0 when ds < min_trans_m)
    rot2  = (b_θ − a_θ) − α

Driving backwards (|α| > π/2) flips the translation's sign and α by π ("direction handling", seed).
Each particle applies the step with independent Gaussian noise on the three parts, with standard
deviations (seed Table I plus the rotation-from-translation term, see
:class:`~mazebot.slam.config.ActionModelConfig`)::

    σ_rot1 = k1 |α|       + k_rot_trans |ds|
    σ_trans = k2 |ds|
    σ_rot2 = k1 |rot2|    + k_rot_trans |ds|

Vectorised over an (N, 3) particle array; the noise comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import wrap_angle, wrap_angle_scalar
from .config import ActionModelConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RtrStep:
    """An odometry step decomposed: rotations in radians, translation in metres (signed: < 0 backwards)."""

    rot1: float
    trans: float
    rot2: float

    @property
    def is_small(self) -> bool:
        return self.trans == 0.0 and self.rot1 == 0.0 and self.rot2 == 0.0


def decompose(a: ArrayLike, b: ArrayLike, cfg: ActionModelConfig) -> RtrStep:
    """The RTR decomposition of the odometry step from pose ``a`` (3,) to ``b`` (3,)."""
    pa = np.asarray(a, dtype=np.float64).reshape(3)
    pb = np.asarray(b, dtype=np.float64).reshape(3)
    dx, dy = float(pb[0] - pa[0]), float(pb[1] - pa[1])
    dth = wrap_angle_scalar(float(pb[2] - pa[2]))
    ds = math.hypot(dx, dy)
    if ds < cfg.min_trans_m:
        return RtrStep(0.0, 0.0, dth)  # a pure rotation; a sub-millimetre shift is dropped
    alpha = wrap_angle_scalar(math.atan2(dy, dx) - float(pa[2]))
    if abs(alpha) > math.pi / 2:
        # Backwards: rotate to face *away* from the direction of travel and translate negatively.
        alpha = wrap_angle_scalar(alpha - math.pi)
        ds = -ds
    return RtrStep(alpha, ds, wrap_angle_scalar(dth - alpha))


def noise_std(step: RtrStep, cfg: ActionModelConfig) -> tuple[float, float, float]:
    """Standard deviations (rot1 rad, trans m, rot2 rad) of the step's noise (seed Table I)."""
    ads = abs(step.trans)
    return (
        cfg.k1 * abs(step.rot1) + cfg.k_rot_trans * ads,
        cfg.k2 * ads,
        cfg.k1 * abs(step.rot2) + cfg.k_rot_trans * ads,
    )


def apply_step(particles: FloatArray, rot1: ArrayLike, trans: ArrayLike, rot2: ArrayLike) -> FloatArray:
    """Move each particle (N, 3) by its own (rot1, trans, rot2) (each scalar or (N,)); returns a new array."""
    th1 = particles[:, 2] + np.asarray(rot1, dtype=np.float64)
    tr = np.asarray(trans, dtype=np.float64)
    out = np.empty_like(particles)
    out[:, 0] = particles[:, 0] + tr * np.cos(th1)
    out[:, 1] = particles[:, 1] + tr * np.sin(th1)
    out[:, 2] = wrap_angle(th1 + np.asarray(rot2, dtype=np.float64))
    return out


def sample(particles: ArrayLike, odom_a: ArrayLike, odom_b: ArrayLike, cfg: ActionModelConfig,
           rng: np.random.Generator) -> FloatArray:
    """Propagate particles (N, 3) by the odometry step a → b with sampled RTR noise.

    Args:
        particles: (N, 3) poses (x m, y m, theta rad).
        odom_a: odometry pose (3,) at the previous update.
        odom_b: odometry pose (3,) now.
        cfg: noise parameters.
        rng: the random generator (seeded by the caller).

    Returns:
        New (N, 3) particle poses.
    """
    p = np.asarray(particles, dtype=np.float64).reshape(-1, 3)
    step = decompose(odom_a, odom_b, cfg)
    s1, st, s2 = noise_std(step, cfg)
    n = p.shape[0]
    noise = rng.standard_normal((3, n)) if n else np.zeros((3, 0))
    return apply_step(p, step.rot1 + s1 * noise[0], step.trans + st * noise[1], step.rot2 + s2 * noise[2])


def is_motion_small(odom_a: ArrayLike, odom_b: ArrayLike, cfg: ActionModelConfig) -> bool:
    """Whether the step is below both update thresholds (translation and rotation)."""
    pa = np.asarray(odom_a, dtype=np.float64).reshape(3)
    pb = np.asarray(odom_b, dtype=np.float64).reshape(3)
    return (math.hypot(float(pb[0] - pa[0]), float(pb[1] - pa[1])) < cfg.update_min_trans_m
            and abs(wrap_angle_scalar(float(pb[2] - pa[2]))) < cfg.update_min_rot_rad)
