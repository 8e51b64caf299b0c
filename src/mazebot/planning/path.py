"""Waypoint chains: headings by atan2 of successive waypoints (seed eq. 3) and lengths."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def headings(xy: NDArray[np.float64], goal_theta: float | None = None) -> NDArray[np.float64]:
    """Heading of each waypoint (radians), seed eq. (3): ``theta = atan2(dy, dx)``.

    The first waypoint faces along the first segment (the way the robot leaves); every later waypoint
    faces along the segment that arrives at it (the way the robot is driving when it gets there). A
    zero-length segment keeps the previous heading. ``goal_theta``, when given, replaces the last one.

    Args:
        xy: Waypoint positions, shape (K, 2), metres.
        goal_theta: Heading wanted at the goal (radians), or None.

    Returns:
        Shape (K,), radians in [-pi, pi].
    """
    k = xy.shape[0]
    theta = np.zeros(k, dtype=np.float64)
    if k == 0:
        return theta
    d = np.diff(xy, axis=0)
    seg = np.arctan2(d[:, 1], d[:, 0]) if k > 1 else np.zeros(0)
    zero = np.hypot(d[:, 0], d[:, 1]) == 0.0 if k > 1 else np.zeros(0, dtype=bool)
    prev = 0.0
    for i in range(k - 1):
        if not zero[i]:
            prev = float(seg[i])
        theta[i + 1] = prev
    first = next((float(seg[i]) for i in range(k - 1) if not zero[i]), 0.0)
    theta[0] = first
    if goal_theta is not None and math.isfinite(goal_theta):
        theta[-1] = goal_theta
    return theta


def path_length(xy: NDArray[np.float64]) -> float:
    """Sum of the segment lengths of a waypoint chain, shape (K, 2), metres."""
    if xy.shape[0] < 2:
        return 0.0
    d = np.diff(xy, axis=0)
    return float(np.sum(np.hypot(d[:, 0], d[:, 1])))
