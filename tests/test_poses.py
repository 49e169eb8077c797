"""hazard_msgs_py.poses: a vehicle's pose history against closed forms (no rclpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hazard_msgs_py.poses import (
    FrameOffset,
    Pose2D,
    PoseError,
    PoseHistory,
    wrap_angle,
    yaw_from_quaternion,
)

MS = 1_000_000  # ns


def test_linear_path_is_interpolated_exactly_between_off_grid_samples() -> None:
    """x = 0.1 + 0.3 t, y = 0.9 - 0.2 t sampled every 13 ms: any t inside is on the line."""
    h = PoseHistory(timeout_ns=0)
    for j in range(40):
        t = j * 13 * MS
        h.add(t, 0.1 + 0.3 * t / 1e9, 0.9 - 0.2 * t / 1e9, 0.25)
    for t_ns in (0, 1, 10 * MS, 123 * MS + 7, 13 * 39 * MS):
        p = h.at(t_ns)
        assert p is not None
        assert p.x == pytest.approx(0.1 + 0.3 * t_ns / 1e9, abs=1e-15)
        assert p.y == pytest.approx(0.9 - 0.2 * t_ns / 1e9, abs=1e-15)
        assert p.yaw == pytest.approx(0.25, abs=1e-15)


def test_curved_path_gives_the_chord_point() -> None:
    """Samples on a circle: between two of them the pose is the chord point at the time's
    fraction of the interval, not the arc point."""
    r, w = 0.2, 3.0
    h = PoseHistory(timeout_ns=0)
    stamps = [j * 50 * MS for j in range(10)]
    for t in stamps:
        a = w * t / 1e9
        h.add(t, 0.5 + r * math.cos(a), 0.5 + r * math.sin(a), a + math.pi / 2)
    t = 120 * MS  # between 100 ms and 150 ms, 2/5 of the way
    a0, a1 = w * 0.100, w * 0.150
    frac = 0.4
    p = h.at(t)
    assert p is not None
    assert p.x == pytest.approx(0.5 + r * ((1 - frac) * math.cos(a0) + frac * math.cos(a1)),
                                abs=1e-15)
    assert p.y == pytest.approx(0.5 + r * ((1 - frac) * math.sin(a0) + frac * math.sin(a1)),
                                abs=1e-15)
    assert p.yaw == pytest.approx(wrap_angle((1 - frac) * a0 + frac * a1 + math.pi / 2),
                                  abs=1e-15)
    arc = 0.5 + r * math.cos(w * 0.120)
    assert abs(p.x - arc) > 1e-4  # the chord point, not the arc: the rule can be told apart


def test_sample_at_the_stamp_is_returned_as_it_is() -> None:
    h = PoseHistory(timeout_ns=0)
    h.add(0, 0.0, 0.0, 0.0)
    h.add(10 * MS, 0.1, 0.3, 1.0)
    h.add(20 * MS, 0.7, 0.3, 2.0)
    assert h.at(10 * MS) == Pose2D(0.1, 0.3, 1.0)


def test_yaw_takes_the_shorter_arc_across_pi() -> None:
    """3.0 rad to -3.0 rad is 2 pi - 6 = 0.283 rad through pi, not 6 rad through 0."""
    h = PoseHistory(timeout_ns=0)
    h.add(0, 0.0, 0.0, 3.0)
    h.add(100, 0.0, 0.0, -3.0)
    step = 2 * math.pi - 6.0
    quarter = h.at(25)
    half = h.at(50)
    assert quarter is not None and half is not None
    assert quarter.yaw == pytest.approx(3.0 + 0.25 * step, abs=1e-15)
    assert abs(half.yaw) == pytest.approx(math.pi, abs=1e-15)
    three = h.at(75)
    assert three is not None
    assert three.yaw == pytest.approx(-3.0 - 0.25 * step, abs=1e-15)


def test_newest_is_held_up_to_the_timeout_then_stale() -> None:
    h = PoseHistory(timeout_ns=500 * MS)
    h.add(1_000 * MS, 0.2, 0.4, 0.5)
    assert h.at(1_000 * MS + 500 * MS) == Pose2D(0.2, 0.4, 0.5)
    assert h.at(1_000 * MS + 500 * MS + 1) is None
    assert h.age_ns(1_700 * MS) == 700 * MS
    zero = PoseHistory(timeout_ns=0)
    zero.add(5, 1.0, 1.0, 0.0)
    assert zero.at(5) == Pose2D(1.0, 1.0, 0.0)
    assert zero.at(6) is None


def test_no_pose_before_the_oldest_sample_or_when_empty() -> None:
    h = PoseHistory(timeout_ns=10**9)
    assert h.at(0) is None and h.age_ns(0) is None
    assert h.oldest_ns is None and h.newest_ns is None
    h.add(100, 0.5, 0.5, 0.0)
    assert h.at(99) is None
    assert h.at(100) == Pose2D(0.5, 0.5, 0.0)


def test_out_of_order_sample_is_filed_at_its_place() -> None:
    h = PoseHistory(timeout_ns=0)
    assert h.add(0, 0.0, 0.0, 0.0)
    assert h.add(20, 1.0, 0.0, 0.0)
    assert h.at(5) == Pose2D(0.25, 0.0, 0.0)
    assert h.add(10, 0.0, 1.0, 0.0)  # late: between the two
    assert h.at(5) == Pose2D(0.0, 0.5, 0.0)
    assert h.at(15) == Pose2D(0.5, 0.5, 0.0)
    assert (h.oldest_ns, h.newest_ns, len(h)) == (0, 20, 3)


def test_duplicate_stamp_is_refused_and_the_first_stands() -> None:
    h = PoseHistory(timeout_ns=0)
    assert h.add(10, 0.1, 0.1, 0.0)
    assert h.add(20, 0.2, 0.2, 0.0)
    assert not h.add(10, 0.9, 0.9, 1.0)
    assert not h.add(20, 0.9, 0.9, 1.0)
    assert h.at(10) == Pose2D(0.1, 0.1, 0.0)
    assert h.at(20) == Pose2D(0.2, 0.2, 0.0)
    assert len(h) == 2


def test_history_is_bounded_and_refuses_a_sample_older_than_a_full_one() -> None:
    h = PoseHistory(timeout_ns=0, capacity=3)
    for j in range(5):
        assert h.add(10 * j, float(j), 0.0, 0.0)
    assert (len(h), h.oldest_ns, h.newest_ns) == (3, 20, 40)
    assert h.at(15) is None  # evicted
    assert not h.add(5, 9.0, 9.0, 0.0)  # older than everything kept
    assert h.add(25, 2.5, 0.0, 0.0)  # inside: evicts the oldest (20)
    assert (len(h), h.oldest_ns) == (3, 25)
    assert h.at(30) == Pose2D(3.0, 0.0, 0.0)


def test_odom_frame_offset_is_a_rigid_transform() -> None:
    """Odometry frame at (0.3, 0.1) in map, rotated by pi/2: odom (x, y) -> map
    (0.3 - y, 0.1 + x); yaw + pi/2."""
    off = FrameOffset(0.3, 0.1, math.pi / 2)
    h = PoseHistory(timeout_ns=0, offset=off)
    h.add(0, 0.2, 0.0, 0.0)
    h.add(10, 0.2, 0.4, math.pi)
    p = h.at(5)
    assert p is not None
    assert p.x == pytest.approx(0.3 - 0.2, abs=1e-15)
    assert p.y == pytest.approx(0.1 + 0.2, abs=1e-15)
    # yaw 0 -> pi in odom is ambiguous by +-pi; with +pi/2 it goes pi/2 -> -pi/2 (wrapped)
    end = h.at(10)
    assert end is not None
    assert (end.x, end.y) == pytest.approx((0.3 - 0.4, 0.1 + 0.2), abs=1e-15)
    assert end.yaw == pytest.approx(-math.pi / 2, abs=1e-15)


def test_offset_commutes_with_interpolation(rng: np.random.Generator) -> None:
    off = FrameOffset(*rng.uniform(-1, 1, 3))
    plain, moved = PoseHistory(0), PoseHistory(0, offset=off)
    for j in range(6):
        x, y, yaw = rng.uniform(-1, 1, 3)
        plain.add(j * 100, x, y, yaw)
        moved.add(j * 100, x, y, yaw)
    for t in (0, 37, 250, 499):
        a, b = plain.at(t), moved.at(t)
        assert a is not None and b is not None
        want = off.to_map(a.x, a.y, a.yaw)
        assert (b.x, b.y) == pytest.approx((want.x, want.y), abs=1e-14)
        assert wrap_angle(b.yaw - want.yaw) == pytest.approx(0.0, abs=1e-14)


def test_frame_offset_from_sequence_rejects_bad_values() -> None:
    assert FrameOffset.from_sequence([1, 2.0, 0.5]) == FrameOffset(1.0, 2.0, 0.5)
    assert FrameOffset.from_sequence([0.0, 0.0, 0.0]).is_identity
    for bad in ([0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, math.nan, 0.0], [0.0, 0.0, math.inf],
                [True, 0.0, 0.0]):
        with pytest.raises(PoseError) as exc:
            FrameOffset.from_sequence(bad)
        assert str(exc.value).startswith("parameter 'odom_offset' = ")
        assert "allowed [dx, dy, dyaw], three finite numbers (m, m, rad)" in str(exc.value)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi - 1e-9, 3.0])
def test_yaw_from_quaternion_of_a_heading(yaw: float) -> None:
    q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    assert yaw_from_quaternion(*q) == pytest.approx(yaw, abs=1e-12)
    assert yaw_from_quaternion(*(2.5 * c for c in q)) == pytest.approx(yaw, abs=1e-12)


def test_yaw_from_quaternion_ignores_roll_and_pitch() -> None:
    """q = q_z(yaw) q_y(pitch) q_x(roll) (ZYX): the yaw comes back."""
    yaw, pitch, roll = 0.7, 0.2, -0.4
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    assert yaw_from_quaternion(x, y, z, w) == pytest.approx(yaw, abs=1e-12)
    assert yaw_from_quaternion(0.0, 0.0, 0.0, 0.0) == 0.0


def test_bad_arguments_raise_pose_error() -> None:
    with pytest.raises(PoseError, match=r"timeout_ns = -1: allowed an integer >= 0"):
        PoseHistory(-1)
    with pytest.raises(PoseError, match=r"capacity = 1: allowed an integer >= 2"):
        PoseHistory(0, capacity=1)
    h = PoseHistory(0)
    with pytest.raises(PoseError, match=r"stamp_ns = -5: allowed an integer >= 0"):
        h.add(-5, 0.0, 0.0, 0.0)
    with pytest.raises(PoseError, match=r"stamp_ns = 1.5"):
        h.add(1.5, 0.0, 0.0, 0.0)  # type: ignore[arg-type]
    with pytest.raises(PoseError, match=r"x = nan: allowed a finite number"):
        h.add(0, math.nan, 0.0, 0.0)
    assert len(h) == 0
    assert isinstance(PoseError("x"), ValueError)


def test_wrap_angle() -> None:
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * math.pi, abs=1e-15)
    assert wrap_angle(0.5) == 0.5
