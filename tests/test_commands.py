"""Safe commands (issue 10, point 4): the pure functions of hazard_msgs_py.commands against
closed forms, and the guidance settings that select them (one line naming the parameter)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_msgs_py.commands import (
    CommandError,
    CommandShaper,
    Geofence,
    OffboardControlMode,
    OffboardHeartbeat,
    UnicycleGains,
    body_to_world,
    check_input_timeout,
    enu_to_ned,
    geofence_clip,
    px4_offboard_mode,
    px4_velocity_setpoint,
    speed_limit,
    timestamp_us,
    unicycle,
    world_to_body,
    yaw_enu_to_ned,
)
from hazard_msgs_py.params import ParameterError, resolve

UNIT = Geofence.of_domain(1.0, 1.0)
DT = 0.1

# ---------------------------------------------------------------------------------------------
# Speed limit
# ---------------------------------------------------------------------------------------------


def test_speed_limit_saturates_each_axis_like_the_core_vehicle() -> None:
    assert speed_limit(0.9, -0.2, 0.5) == (0.5, -0.2)
    assert speed_limit(-3.0, 3.0, 0.5) == (-0.5, 0.5)
    assert speed_limit(math.nan, math.inf, 0.5) == (0.0, 0.0)
    v = (0.1234567890123, -0.3)  # within the limit: the same floats, bit for bit
    assert speed_limit(*v, 0.5) == v


# ---------------------------------------------------------------------------------------------
# Geofence: each edge and corner, inside and outside
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("pos", "vel", "want"), [
    ((0.95, 0.5), (1.0, 0.0), (0.5, 0.0)),     # right edge: stops at x = 1 in one step
    ((0.05, 0.5), (-1.0, 0.0), (-0.5, 0.0)),   # left edge
    ((0.5, 0.95), (0.0, 1.0), (0.0, 0.5)),     # top edge
    ((0.5, 0.05), (0.0, -1.0), (0.0, -0.5)),   # bottom edge
    ((0.95, 0.98), (1.0, 1.0), (0.5, 0.2)),    # top-right corner: each axis on its own
    ((0.02, 0.04), (-1.0, -1.0), (-0.2, -0.4)),  # bottom-left corner
    ((0.98, 0.03), (0.4, -0.6), (0.2, -0.3)),  # bottom-right corner
    ((0.01, 0.99), (-0.3, 0.3), (-0.1, 0.1)),  # top-left corner
    ((1.0, 0.5), (0.3, 0.2), (0.0, 0.2)),      # on the wall, pushing out: slides along it
])
def test_geofence_clips_at_each_edge_and_corner(pos: tuple[float, float],
                                                vel: tuple[float, float],
                                                want: tuple[float, float]) -> None:
    got = geofence_clip(*pos, *vel, DT, UNIT)
    assert_allclose(got, want, rtol=0, atol=1e-12)
    end = np.array(pos) + DT * np.array(got)
    assert np.all(end >= -1e-12) and np.all(end <= 1.0 + 1e-12), end


def test_geofence_leaves_a_command_that_stays_inside_unchanged_bit_for_bit() -> None:
    v = (0.29510433093940525, -0.29510433093940525)
    assert geofence_clip(0.34802582077172195, 0.6948454538284237, *v, 0.01, UNIT) == v
    assert geofence_clip(0.9, 0.1, 1.0, -1.0, DT, UNIT) == (1.0, -1.0)  # lands on the corner


@pytest.mark.parametrize(("pos", "vel", "want"), [
    ((1.2, 0.5), (0.5, 0.0), (0.0, 0.0)),      # beyond the right edge, pushing further: 0
    ((1.2, 0.5), (-0.5, 0.0), (-0.5, 0.0)),    # ... coming back: kept
    ((-0.1, 0.5), (-0.5, 0.3), (0.0, 0.3)),    # beyond the left edge
    ((-0.1, 0.5), (2.0, 0.0), (2.0, 0.0)),     # back in, not beyond the far edge (x = 0.1)
    ((-0.5, 1.5), (20.0, -20.0), (15.0, -15.0)),  # back in fast: stops at the far edges
])
def test_a_vehicle_outside_may_only_move_back_inside(pos: tuple[float, float],
                                                     vel: tuple[float, float],
                                                     want: tuple[float, float]) -> None:
    assert_allclose(geofence_clip(*pos, *vel, DT, UNIT), want, rtol=0, atol=1e-12)


def test_a_configured_geofence_is_a_rectangle_inside_the_domain() -> None:
    fence = Geofence.from_sequence([0.2, 0.1, 0.8, 0.9], 1.0, 1.0)
    assert_allclose(geofence_clip(0.75, 0.5, 1.0, 0.0, DT, fence), (0.5, 0.0), atol=1e-12)
    assert Geofence.from_sequence([], 2.0, 3.0) == Geofence(0.0, 0.0, 2.0, 3.0)
    for bad in ([0.2, 0.1, 0.8], [0.8, 0.1, 0.2, 0.9], [0.2, 0.1, 1.5, 0.9],
                [-0.1, 0.0, 0.5, 0.5], [0.1, 0.1, math.nan, 0.9], [0.1, 0.1, True, 0.9]):
        with pytest.raises(CommandError, match=r"^parameter 'geofence' = .*allowed \[\] "):
            Geofence.from_sequence(bad, 1.0, 1.0)
    with pytest.raises(CommandError, match="dt"):
        geofence_clip(0.5, 0.5, 0.1, 0.1, 0.0, UNIT)


# ---------------------------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------------------------


def test_world_to_body_on_known_headings() -> None:
    assert_allclose(world_to_body(1.0, 0.0, 0.0), (1.0, 0.0), atol=1e-15)
    assert_allclose(world_to_body(1.0, 0.0, math.pi / 2), (0.0, -1.0), atol=1e-15)  # facing +y
    assert_allclose(world_to_body(0.0, 1.0, math.pi / 2), (1.0, 0.0), atol=1e-15)   # straight on
    assert_allclose(world_to_body(1.0, 1.0, math.pi / 4), (math.sqrt(2), 0.0), atol=1e-15)
    assert_allclose(world_to_body(0.3, -0.4, math.pi), (-0.3, 0.4), atol=1e-15)


def test_rotation_round_trip(rng: np.random.Generator) -> None:
    for vx, vy, yaw in rng.uniform(-4.0, 4.0, size=(200, 3)):
        bx, by = world_to_body(vx, vy, yaw)
        assert math.hypot(bx, by) == pytest.approx(math.hypot(vx, vy), rel=1e-14)
        assert_allclose(body_to_world(bx, by, yaw), (vx, vy), rtol=0, atol=1e-14)


# ---------------------------------------------------------------------------------------------
# Unicycle
# ---------------------------------------------------------------------------------------------

GAINS = UnicycleGains(k_v=1.0, k_w=2.0, w_max=1.5)


def test_unicycle_on_known_headings() -> None:
    # aligned: full speed along the heading, no turn
    assert unicycle(0.3, 0.0, 0.0, GAINS, 0.5) == (0.3, 0.0)
    # 30 degrees off to the left: v = |d| cos 30, w = k_w * 30 degrees
    v, w = unicycle(0.4 * math.cos(math.pi / 6), 0.4 * math.sin(math.pi / 6), 0.0, GAINS, 0.5)
    assert v == pytest.approx(0.4 * math.cos(math.pi / 6), rel=1e-14)
    assert w == pytest.approx(2.0 * math.pi / 6, rel=1e-14)
    # to the right (negative error), heading +y, desired +x: v = 0 (perpendicular), w = -w_max
    v, w = unicycle(0.4, 0.0, math.pi / 2, GAINS, 0.5)
    assert v == pytest.approx(0.0, abs=1e-15) and w == -1.5
    # behind: no reverse, a turn in place
    v, w = unicycle(-0.4, 0.0, 0.0, GAINS, 0.5)
    assert v == 0.0 and abs(w) == 1.5
    # the speed limit and the gain on v
    assert unicycle(2.0, 0.0, 0.0, UnicycleGains(3.0, 2.0, 1.5), 0.5) == (0.5, 0.0)
    assert unicycle(0.1, 0.0, 0.0, UnicycleGains(3.0, 2.0, 1.5), 0.5) == pytest.approx((0.3, 0))
    # a zero desired velocity is a zero command
    assert unicycle(0.0, 0.0, 1.0, GAINS, 0.5) == (0.0, 0.0)
    # heading error wrapped across +-pi: yaw 170 degrees, desired at -170 degrees: +20 degrees
    d = math.radians(-170.0)
    v, w = unicycle(math.cos(d), math.sin(d), math.radians(170.0), GAINS, 5.0)
    assert w == pytest.approx(2.0 * math.radians(20.0), rel=1e-12)
    assert v == pytest.approx(math.cos(math.radians(20.0)), rel=1e-12)


def test_unicycle_gains_must_be_positive() -> None:
    for kw in ({"k_v": 0.0}, {"k_w": -1.0}, {"w_max": math.inf}):
        with pytest.raises(CommandError, match=r"^parameter 'unicycle_.*allowed a finite"):
            UnicycleGains(**kw)


# ---------------------------------------------------------------------------------------------
# The pipeline
# ---------------------------------------------------------------------------------------------


def test_default_pipeline_is_the_identity_inside_the_domain() -> None:
    shaper = CommandShaper(UNIT)
    v = (0.29510433093940525, -0.1)
    cmd = shaper.shape(*v, x=0.5, y=0.5, yaw=None, dt=0.01, v_max=0.29510433093940525)
    assert (cmd.linear_x, cmd.linear_y, cmd.angular_z, cmd.frame) == (*v, 0.0, "map")


def test_pipeline_order_limit_fence_frame_kind() -> None:
    # limit first (1.0 -> 0.5), then the fence (x = 0.98: 0.2 m/s in dt 0.1), then the frame
    body = CommandShaper(UNIT, frame="base_link")
    cmd = body.shape(1.0, 0.0, x=0.98, y=0.5, yaw=math.pi / 2, dt=DT, v_max=0.5)
    assert_allclose((cmd.linear_x, cmd.linear_y), (0.0, -0.2), atol=1e-12)
    assert cmd.frame == "base_link"
    # no heading yet: a base_link command is the zero
    assert body.shape(0.1, 0.1, x=0.5, y=0.5, yaw=None, dt=DT, v_max=0.5).is_zero
    uni = CommandShaper(UNIT, frame="base_link", kind="unicycle", gains=GAINS)
    cmd = uni.shape(0.0, 0.3, x=0.5, y=0.5, yaw=math.pi / 2, dt=DT, v_max=0.5)
    assert (cmd.linear_x, cmd.linear_y, cmd.angular_z) == pytest.approx((0.3, 0.0, 0.0))
    assert uni.zero().is_zero and uni.zero().frame == "base_link"


def test_shaper_rejects_bad_settings_with_one_line() -> None:
    with pytest.raises(CommandError, match=r"^parameter 'command_frame' = 'odom': allowed map, "
                                           r"base_link$"):
        CommandShaper(UNIT, frame="odom")
    with pytest.raises(CommandError, match=r"^parameter 'vehicle_kind' = 'car': allowed "
                                           r"holonomic, unicycle$"):
        CommandShaper(UNIT, kind="car")
    with pytest.raises(CommandError, match="needs parameter 'command_frame' = 'base_link'"):
        CommandShaper(UNIT, kind="unicycle")


def test_input_timeout_is_zero_or_more_than_dt() -> None:
    assert check_input_timeout(0.0, 0.01) == 0.0
    assert check_input_timeout(0.5, 0.01) == 0.5
    for bad in (-1.0, 0.01, 0.005, math.nan):
        with pytest.raises(CommandError, match=r"^parameter 'input_timeout' = .*allowed 0 "):
            check_input_timeout(bad, 0.01)


@pytest.mark.parametrize(("overrides", "line"), [
    ({"command_frame": "odom"}, "parameter 'command_frame' = 'odom': allowed map, base_link"),
    ({"vehicle_kind": "car"}, "parameter 'vehicle_kind' = 'car': allowed holonomic, unicycle"),
    ({"input_timeout": -1.0}, "parameter 'input_timeout' = -1.0: allowed [0, inf]"),
    ({"input_timeout": 0.01}, "parameter 'input_timeout' = 0.01: allowed 0 (off) or more than "
                              "time.dt = 0.01 s"),
    ({"min_command_subscribers": -1}, "parameter 'min_command_subscribers' = -1: allowed "
                                      "[0, 1000]"),
    ({"geofence": "all"}, "parameter 'geofence' = 'all': allowed [] (the domain) or "
                          "[xmin, ymin, xmax, ymax] (m)"),
])
def test_guidance_settings_are_validated_in_one_line(overrides: dict[str, object],
                                                     line: str) -> None:
    with pytest.raises(ParameterError) as info:
        resolve("guidance", overrides)
    assert str(info.value) == line


def test_guidance_settings_defaults_and_the_domain_fence() -> None:
    _, settings = resolve("guidance", {})
    assert settings["command_frame"] == "map" and settings["vehicle_kind"] == "holonomic"
    assert settings["geofence"] == [0.0, 0.0, 1.0, 1.0]  # [] is the domain, declared as such
    assert settings["min_command_subscribers"] == 1 and settings["input_timeout"] == 1.0
    _, settings = resolve("guidance", {"command_frame": "base_link", "vehicle_kind": "unicycle",
                                       "geofence": [0.1, 0.2, 0.9, 0.8]})
    assert settings["geofence"] == [0.1, 0.2, 0.9, 0.8]


# ---------------------------------------------------------------------------------------------
# PX4
# ---------------------------------------------------------------------------------------------


def test_enu_to_ned_on_known_vectors() -> None:
    assert enu_to_ned(1.0, 0.0, 0.0) == (0.0, 1.0, -0.0)   # east is NED y
    assert enu_to_ned(0.0, 1.0, 0.0) == (1.0, 0.0, -0.0)   # north is NED x
    assert enu_to_ned(0.0, 0.0, 1.0) == (0.0, 0.0, -1.0)   # up is -down
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)  # facing east
    assert yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)  # facing north
    assert yaw_enu_to_ned(math.pi) == pytest.approx(-math.pi / 2)  # west
    assert yaw_enu_to_ned(-math.pi / 2) == pytest.approx(math.pi)  # south (wrapped to pi)


def test_trajectory_setpoint_is_velocity_only_with_nan_elsewhere() -> None:
    sp = px4_velocity_setpoint(0.3, -0.2, 0.0, timestamp_us(1_234_567_891))
    assert sp.timestamp == 1_234_567
    assert sp.velocity == (-0.2, 0.3, -0.0)
    for unused in (sp.position, sp.acceleration, sp.jerk, (sp.yaw, sp.yawspeed)):
        assert all(math.isnan(v) for v in unused)
    assert px4_velocity_setpoint(0.0, 0.0, 0.0, 0, yaw=0.0).yaw == pytest.approx(math.pi / 2)
    with pytest.raises(CommandError, match="vx"):
        px4_velocity_setpoint(math.nan, 0.0, 0.0, 0)
    with pytest.raises(CommandError, match="uint64"):
        timestamp_us(-1)
    mode = px4_offboard_mode(sp.timestamp)
    assert mode == OffboardControlMode(timestamp=1_234_567, position=False, velocity=True,
                                       acceleration=False, attitude=False, body_rate=False,
                                       thrust_and_torque=False, direct_actuator=False)


def test_heartbeat_goes_out_faster_than_2_hz() -> None:
    beat = OffboardHeartbeat()  # 10 Hz
    ms = 1_000_000
    sent = [t for t in range(0, 2000 * ms, 20 * ms) if beat.due(t)]  # a 50 Hz setpoint loop
    assert sent[0] == 0
    assert set(np.diff(sent)) == {100 * ms}
    assert len(sent) == 20
    # an irregular caller: every gap is at most the period plus the caller's longest tick
    beat = OffboardHeartbeat(0.25)
    ticks = np.cumsum(np.random.default_rng(1).uniform(1, 60, size=400)).astype(int) * ms
    sent = [int(t) for t in ticks if beat.due(int(t))]
    gaps = np.diff(sent)
    assert gaps.min() >= 250 * ms and gaps.max() <= 310 * ms < 500 * ms
    assert beat.last_ns == sent[-1]
    for bad in (0.5, 0.0, 1.0, math.nan):
        with pytest.raises(CommandError, match=r"allowed \(0, 0.5\) s"):
            OffboardHeartbeat(bad)


# ---------------------------------------------------------------------------------------------
# QoS of the commands and of the guidance's odometry input
# ---------------------------------------------------------------------------------------------


def test_cmd_vel_is_volatile_and_every_odometry_writer_matches_the_guidance() -> None:
    from rclpy.qos import (
        DurabilityPolicy,
        QoSCompatibility,
        QoSProfile,
        ReliabilityPolicy,
        qos_check_compatible,
    )

    from hazard_msgs_py import qos

    assert qos.COMMANDS.durability == DurabilityPolicy.VOLATILE
    assert qos.COMMANDS.reliability == ReliabilityPolicy.RELIABLE
    for name in ("/s1/cmd_vel", "/robot1/s1/cmd_vel"):
        assert qos.for_topic(name) is qos.COMMANDS
    assert qos.for_topic("/s1/odom") is qos.LOCKSTEP
    # a VOLATILE writer serves VOLATILE readers only: no transient-local replay to anyone
    assert qos_check_compatible(qos.COMMANDS, qos.COMMANDS)[0] == QoSCompatibility.OK
    assert qos_check_compatible(qos.COMMANDS, qos.LOCKSTEP)[0] == QoSCompatibility.ERROR
    # the guidance's odometry subscription takes the plant's and a vehicle stack's writers
    sensor_data = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    for writer in (qos.LOCKSTEP, sensor_data, qos.COMMANDS):
        assert qos_check_compatible(writer, qos.ODOMETRY_IN)[0] == QoSCompatibility.OK


def test_commands_module_imports_no_ros() -> None:
    import subprocess
    import sys

    code = ("import sys; import hazard_msgs_py.commands; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'geometry_msgs', 'nav_msgs', 'sensor_msgs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]", out.stdout
