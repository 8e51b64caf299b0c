"""SE(2) geometry: the :class:`Pose2D` value type and batch versions on ``(N, 3)`` arrays.

Conventions: x forward, y left, theta counter-clockwise in radians, wrapped to [-pi, pi).
``compose(a, b)`` is ``a ⊕ b`` (b expressed in a's frame, mapped to the world); ``relative(a, b)`` is
``a⁻¹ ⊕ b``, the pose of b seen from a. Batch functions broadcast over leading axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(theta: ArrayLike) -> FloatArray:
    """Wrap angles (radians) to [-pi, pi). Works on scalars and arrays."""
    a = np.asarray(theta, dtype=np.float64)
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)


def wrap_angle_scalar(theta: float) -> float:
    """Wrap one angle (radians) to [-pi, pi) without numpy overhead."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def angle_diff(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Smallest signed difference ``a - b`` (radians), in [-pi, pi)."""
    return wrap_angle(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))


def circular_mean(theta: ArrayLike, weights: ArrayLike | None = None) -> float:
    """Weighted circular mean of angles (radians): atan2 of the mean sine and cosine."""
    t = np.asarray(theta, dtype=np.float64)
    w = np.ones_like(t) if weights is None else np.asarray(weights, dtype=np.float64)
    return float(math.atan2(float(np.sum(w * np.sin(t))), float(np.sum(w * np.cos(t)))))


def compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Batch SE(2) composition ``a ⊕ b`` of poses ``(..., 3)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, th], axis=-1)


def inverse(a: ArrayLike) -> FloatArray:
    """Batch SE(2) inverse of poses ``(..., 3)``."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def relative(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Batch ``a⁻¹ ⊕ b``: the pose of b in the frame of a."""
    return compose(inverse(a), b)


def transform_points(pose: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map points ``(M, 2)`` from the frame of ``pose`` (3,) to the world."""
    p = np.asarray(pose, dtype=np.float64)
    q = np.asarray(points, dtype=np.float64)
    c, s = math.cos(p[2]), math.sin(p[2])
    out = np.empty_like(q)
    out[..., 0] = p[0] + c * q[..., 0] - s * q[..., 1]
    out[..., 1] = p[1] + s * q[..., 0] + c * q[..., 1]
    return out


def interpolate_poses(t_query: ArrayLike, t: ArrayLike, poses: ArrayLike) -> FloatArray:
    """Linearly interpolate poses ``(M, 3)`` stamped ``t`` (M,) at ``t_query``; theta along the short arc.

    Queries outside ``[t[0], t[-1]]`` are clamped to the ends.
    """
    tq = np.asarray(t_query, dtype=np.float64)
    tt = np.asarray(t, dtype=np.float64)
    pp = np.asarray(poses, dtype=np.float64)
    x = np.interp(tq, tt, pp[:, 0])
    y = np.interp(tq, tt, pp[:, 1])
    th = np.interp(tq, tt, np.unwrap(pp[:, 2]))
    return np.stack([x, y, wrap_angle(th)], axis=-1)


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose: ``x``, ``y`` in metres, ``theta`` in radians (kept as given; see ``wrapped``)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @classmethod
    def from_array(cls, a: ArrayLike) -> Pose2D:
        v = np.asarray(a, dtype=np.float64).reshape(3)
        return cls(float(v[0]), float(v[1]), float(v[2]))

    def as_array(self) -> FloatArray:
        return np.array([self.x, self.y, self.theta], dtype=np.float64)

    def wrapped(self) -> Pose2D:
        return Pose2D(self.x, self.y, wrap_angle_scalar(self.theta))

    def compose(self, other: Pose2D) -> Pose2D:
        """``self ⊕ other``."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle_scalar(self.theta + other.theta),
        )

    def inverse(self) -> Pose2D:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle_scalar(-self.theta))

    def relative(self, other: Pose2D) -> Pose2D:
        """``self⁻¹ ⊕ other``: ``other`` seen from ``self``."""
        return self.inverse().compose(other)

    def distance(self, other: Pose2D) -> float:
        """Euclidean distance between the positions (metres)."""
        return math.hypot(other.x - self.x, other.y - self.y)
