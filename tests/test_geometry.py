"""SE(2) geometry: closed forms, round trips and batch/scalar agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mazebot.geometry import (
    Pose2D,
    angle_diff,
    circular_mean,
    compose,
    interpolate_poses,
    inverse,
    relative,
    transform_points,
    wrap_angle,
)

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-20, 20, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def test_wrap_angle_range_and_values() -> None:
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi / 2) == pytest.approx(-math.pi / 2)
    a = wrap_angle(np.linspace(-30, 30, 1001))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)


def test_angle_diff_short_way() -> None:
    assert angle_diff(math.radians(179), math.radians(-179)) == pytest.approx(math.radians(-2))


def test_compose_closed_form() -> None:
    a = Pose2D(1.0, 2.0, math.pi / 2)
    b = Pose2D(1.0, 0.0, 0.0)
    c = a.compose(b)
    assert (c.x, c.y, c.theta) == pytest.approx((1.0, 3.0, math.pi / 2))


@given(poses)
def test_pose_compose_inverse_is_identity(p: Pose2D) -> None:
    e = p.compose(p.inverse())
    assert (e.x, e.y) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert abs(wrap_angle(e.theta)) == pytest.approx(0.0, abs=1e-9)


@given(poses, poses)
def test_relative_then_compose_round_trip(a: Pose2D, b: Pose2D) -> None:
    r = a.relative(b)
    b2 = a.compose(r)
    assert (b2.x, b2.y) == pytest.approx((b.x, b.y), abs=1e-8)
    assert abs(angle_diff(b2.theta, b.theta)) < 1e-9


@given(poses, poses)
def test_batch_matches_scalar(a: Pose2D, b: Pose2D) -> None:
    c = a.compose(b)
    cb = compose(a.as_array()[None], b.as_array()[None])[0]
    assert cb[:2] == pytest.approx([c.x, c.y], abs=1e-9)
    assert abs(angle_diff(cb[2], c.theta)) < 1e-9
    ib = inverse(a.as_array())
    ia = a.inverse()
    assert ib[:2] == pytest.approx([ia.x, ia.y], abs=1e-9)
    rb = relative(a.as_array(), b.as_array())
    ra = a.relative(b)
    assert rb[:2] == pytest.approx([ra.x, ra.y], abs=1e-8)


def test_transform_points() -> None:
    pts = transform_points([1.0, 1.0, math.pi], np.array([[1.0, 0.0], [0.0, 2.0]]))
    assert pts == pytest.approx(np.array([[0.0, 1.0], [1.0, -1.0]]))


def test_circular_mean_across_pi() -> None:
    assert abs(angle_diff(circular_mean([math.pi - 0.1, -math.pi + 0.1]), math.pi)) < 1e-12
    assert circular_mean([0.0, 1.0], [3.0, 1.0]) == pytest.approx(math.atan2(math.sin(1), 3 + math.cos(1)))


def test_interpolate_poses_short_arc_and_clamp() -> None:
    t = np.array([0.0, 1.0])
    p = np.array([[0.0, 0.0, math.pi - 0.1], [2.0, 0.0, -math.pi + 0.1]])
    mid = interpolate_poses([0.5, -1.0, 2.0], t, p)
    assert mid[0, 0] == pytest.approx(1.0)
    assert abs(angle_diff(mid[0, 2], math.pi)) < 1e-12
    assert mid[1] == pytest.approx(p[0])
    assert mid[2, 0] == pytest.approx(2.0)
