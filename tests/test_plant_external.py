"""External vehicles in the plant (issue 10, point 2): the plant reads its simulated plume at
the pose the vehicle's own odometry gives for each step.

* the core entry (``Plant(..., external=True)``: ``advance`` + ``read_at``) against an
  independent bilinear interpolation of the true field (scipy), and its errors;
* ``validate.check_odom`` on real Odometry messages (no rclpy.init);
* a real plant process in external/realtime mode fed by a test probe publishing Odometry on
  a known path: measurement positions equal the path interpolated to each step, values the
  core field there, to 1e-9; a pose outside the domain and stale odometry are withheld with
  their warnings; odometry in another frame, NaN or from the future is counted and dropped;
* bad settings: one line, exit 2 (the plant and ``hazard run``).
"""

from __future__ import annotations

import math
import subprocess
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from graph_helpers import TIMEOUT, hazard_executable, p, ros_env
from hazard_core.errors import HazardCoreError
from hazard_core.plant import Plant
from hazard_core.scenario import load_scenario
from hazard_msgs_py import validate
from hazard_msgs_py.validate import OdomPose, Reasons, Rejection

MS = 1_000_000


@pytest.fixture(scope="module")
def paper() -> Any:
    return load_scenario("paper").with_overrides({"time.t_end": 0.2})


# ---------------------------------------------------------------------------------------------
# hazard_core: the "sample at these positions" entry
# ---------------------------------------------------------------------------------------------


def test_core_external_plant_reads_the_true_field_at_the_given_positions(paper: Any) -> None:
    sim = Plant(paper)  # the field does not depend on the vehicles: a reference
    ext = Plant(paper, external=True)
    mesh = sim.disc.mesh
    interp_at = lambda f, x, y: float(  # noqa: E731
        RegularGridInterpolator((mesh.x_nodes, mesh.y_nodes), f)([[x, y]])[0])
    assert math.isnan(ext.measurements().values[0])  # step 0 waits for read_at
    path = [(0.31, 0.62), (0.5, 0.5), (0.123, 0.877), (0.9, 0.05), (0.4, 0.41)]
    for k, (x, y) in enumerate(path):
        if k:
            sim.step(np.zeros((1, 2)))
            ext.advance()
        ext.read_at([(x, y)])
        m = ext.measurements()
        assert m.k == k and m.t == pytest.approx(k * paper.time.dt)
        np.testing.assert_array_equal(ext.field(), sim.field())  # same integrator, same bits
        assert tuple(m.positions[0]) == (x, y)
        assert m.values[0] == pytest.approx(interp_at(sim.field(), x, y), abs=1e-12)
        assert np.isnan(m.velocities).all()


def test_core_withheld_reading_is_nan_and_feeds_no_mass(paper: Any) -> None:
    """A withheld step gives NaN and no meter update; the next reading's trapezoid bridges the
    gap: the mass is that of a meter fed the readings at t0 and t2 only."""
    from hazard_core.mass import ExposureMeter

    scn = paper
    ext = Plant(scn, external=True)
    ext.read_at([(0.5, 0.5)])
    z0 = ext.measurements().values[0]
    ext.advance()
    ext.read_at([None])
    m1 = ext.measurements()
    assert np.isnan(m1.values[0]) and np.isnan(m1.positions[0]).all()
    assert ext.meters[0].last_t == 0.0  # not fed
    ext.advance()
    ext.read_at([(0.5, 0.5)])
    z2 = ext.measurements().values[0]
    t2 = 2 * scn.time.dt
    g = scn.sensors[0].guidance
    alone = ExposureMeter(g.m_max, positive=g.dose == "positive")
    alone.update(0.0, z0)
    alone.update(t2, z2)
    assert ext.meters[0].m == alone.m
    assert ext.meters[0].last_t == t2 and z2 != 0.0


def test_core_external_plant_refuses_misuse(paper: Any) -> None:
    ext = Plant(paper, external=True)
    with pytest.raises(HazardCoreError, match=r"step: the vehicles are external"):
        ext.step(np.zeros((1, 2)))
    with pytest.raises(HazardCoreError, match=r"1 sensors"):
        ext.read_at([(0.5, 0.5), (0.5, 0.5)])
    with pytest.raises(HazardCoreError, match=r"not in the domain"):
        ext.read_at([(1.2, 0.5)])
    with pytest.raises(HazardCoreError, match=r"not in the domain"):
        ext.read_at([(math.nan, 0.5)])
    ext.read_at([(0.5, 0.5)])
    with pytest.raises(HazardCoreError, match=r"step 0 has been read already"):
        ext.read_at([(0.5, 0.5)])
    sim = Plant(paper)
    with pytest.raises(HazardCoreError, match=r"moves its own vehicles"):
        sim.read_at([(0.5, 0.5)])
    with pytest.raises(HazardCoreError, match=r"moves its own vehicles"):
        sim.advance()


def test_core_external_top_edge_sensor_reads_on_its_edge(make_scenario: Any) -> None:
    scn = make_scenario({"boundary": {"top": {"type": "robin", "c": -1.0, "b": 0.0, "f": 1.0}},
                         "sensors": {"top": {"edge": "top", "position": [0.5, 1.0]}}})
    ext = Plant(scn, external=True)
    ext.read_at([(0.3, 0.7)])
    assert tuple(ext.measurements().positions[0]) == (0.3, 1.0)


# ---------------------------------------------------------------------------------------------
# validate.check_odom (real messages, no rclpy.init)
# ---------------------------------------------------------------------------------------------


def _odom(stamp_ns: int, x: float, y: float, yaw: float = 0.0, frame: str = "map") -> Any:
    from nav_msgs.msg import Odometry

    from hazard_msgs_py.codecs import stamp_from_ns

    msg = Odometry()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame
    msg.child_frame_id = "base_link"
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.pose.orientation.w = math.cos(yaw / 2)
    return msg


def test_check_odom_accepts_a_pose_and_decodes_the_yaw() -> None:
    got = validate.check_odom(_odom(5 * MS, 0.25, 0.75, 0.6), "map", 10 * MS, 0)
    assert isinstance(got, OdomPose)
    assert (got.stamp_ns, got.x, got.y) == (5 * MS, 0.25, 0.75)
    assert got.yaw == pytest.approx(0.6, abs=1e-12)


@pytest.mark.parametrize(("msg", "reason", "detail"), [
    (lambda: _odom(0, 0.5, 0.5, frame="odom"), Reasons.FRAME,
     "odom frame_id 'odom', expected 'map' (the plant's odom_frame)"),
    (lambda: _odom(0, math.nan, 0.5), Reasons.NON_FINITE,
     "odom position (nan, 0.5) or orientation (0.0, 0.0, 0.0, 1.0) is not finite"),
    (lambda: _odom(1_200 * MS, 0.5, 0.5), Reasons.FUTURE,
     "odom stamp 1.2 s is 0.2 s after the present 1 s (more than odom_future_tolerance 0.1 s)"),
])
def test_check_odom_rejections(msg: Any, reason: str, detail: str) -> None:
    got = validate.check_odom(msg(), "map", 1_000 * MS, 100 * MS)
    assert got == Rejection(reason, detail)


def test_check_odom_orientation_nan_and_malformed_stamp() -> None:
    m = _odom(0, 0.5, 0.5)
    m.pose.pose.orientation.w = math.inf
    got = validate.check_odom(m, "map", 0, 0)
    assert isinstance(got, Rejection) and got.reason == Reasons.NON_FINITE
    m = _odom(0, 0.5, 0.5)
    m.header.stamp.sec = -1
    got = validate.check_odom(m, "map", 0, 0)
    assert isinstance(got, Rejection) and got.reason == Reasons.MALFORMED
    # at the tolerance's edge: accepted
    assert isinstance(validate.check_odom(_odom(1_100 * MS, 0.5, 0.5), "map", 1_000 * MS,
                                          100 * MS), OdomPose)


# ---------------------------------------------------------------------------------------------
# The plant process with an external vehicle (a probe publishing Odometry on a known path)
# ---------------------------------------------------------------------------------------------

T_END = 1.3
H_NS = 13 * MS  # odometry every 13 ms: off the 10 ms step grid
LEAD_NS = 400 * MS  # the probe publishes each sample this long before the plant's clock
T_STOP_NS = 900 * MS  # no odometry after this
TIMEOUT_S = 0.2
VERTICES = [(0.0, 0.30, 0.50), (0.3, 0.60, 0.70), (0.5, 0.40, 0.30), (0.6, 0.05, 0.30),
            (0.7, -0.10, 0.30), (0.8, 0.10, 0.30), (0.9, 0.20, 0.40)]
"""(t s, x m, y m): a polygon path that leaves the domain (x < 0) around t = 0.63..0.75 s."""


def _path(t: float) -> tuple[float, float]:
    ts, xs, ys = zip(*VERTICES, strict=True)
    return float(np.interp(t, ts, xs)), float(np.interp(t, ts, ys))


def test_plant_reads_the_plume_at_the_external_vehicles_odometry(launcher: Any, probe: Any,
                                                                domain_id: int) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2

    from hazard_msgs_py import codecs, qos
    from hazard_msgs_py.node_status import decode_node_status

    scn = load_scenario("paper").with_overrides({"time.t_end": T_END})
    meas = probe.record("/sensor_0/measurement", PointCloud2, qos.LOCKSTEP)
    probe.record("/plant/field", PointCloud2, qos.FIELDS)  # the start gate waits for a reader
    clock = probe.record("/clock", Clock, qos.CLOCK)
    diag = probe.record("/diagnostics", DiagnosticArray, qos.DIAGNOSTICS)
    odom_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    odom = probe.publisher("/sensor_0/odom", Odometry, odom_qos)
    probe.publisher("/sensor_0/cmd_vel", TwistStamped, qos.LOCKSTEP)  # stands in for guidance
    plant = launcher.node("plant", domain_id, [
        *p("time.t_end", T_END), *p("mode", "realtime"), *p("rate", 0.5),
        *p("vehicles", "external"), *p("odom_timeout", TIMEOUT_S),
        *p("odom_future_tolerance", 1.0), *p("min_clock_subscribers", 1)])
    plant.wait_for_output("plant: scenario")
    assert "external vehicles (odometry in 'map', sim time, odom_timeout 0.2 s)" in (
        plant.output())
    probe.spin_until(lambda: odom.get_subscription_count() > 0, TIMEOUT,
                     "the plant's odometry subscription", [plant])

    samples = [(j * H_NS, *_path(j * H_NS / 1e9)) for j in range(T_STOP_NS // H_NS + 1)]
    sent = 0
    bad_sent = False

    def pump() -> bool:
        """Publish every sample stamped up to the plant's clock + LEAD; the bad ones once the
        run is going. True once the plant has reached t_end. Nothing before the first /clock:
        the plant's best-effort reader drops what comes before it has matched our writer,
        and its start (the gate) is when it has."""
        nonlocal sent, bad_sent
        if not clock.messages:
            return False
        now = codecs.decode_clock(clock.messages[-1])
        while sent < len(samples) and samples[sent][0] <= now + LEAD_NS:
            t, x, y = samples[sent]
            odom.publish(_odom(t, x, y, 0.1 * sent))
            sent += 1
        if not bad_sent and now >= 100 * MS:
            bad_sent = True
            odom.publish(_odom(350 * MS + 1, 0.9, 0.9, frame="odom"))  # another frame
            odom.publish(_odom(360 * MS + 1, math.nan, 0.9))  # non-finite
            odom.publish(_odom(now + 5_000 * MS, 0.9, 0.9))  # far in the future
        return "plant: reached t_end" in plant.output()

    probe.spin_until(pump, TIMEOUT, "the plant to reach t_end", [plant], probe.stamp_summary)
    # the plant neither publishes odometry nor takes commands: the vehicle does both
    assert probe.node.count_publishers("/sensor_0/odom") == 1
    assert probe.node.count_subscribers("/sensor_0/cmd_vel") == 0
    probe.spin_until(lambda: len(meas.messages) > 0 and max(meas.stamps) >= T_STOP_NS, TIMEOUT,
                     "the last measurements", [plant])
    assert plant.stop() in (0, -2, 130)

    dt_ns = codecs.ns_from_seconds(scn.time.dt)
    got = {}
    for msg in meas.messages:
        m = codecs.decode_measurement(msg)
        got.setdefault(m.stamp_ns, m)
    # the reference: the core's true field at each step (it does not depend on the vehicles)
    ref = Plant(scn)
    mesh = ref.disc.mesh
    fields = [ref.field()]
    for _ in range(scn.time.steps):
        ref.step(np.zeros((1, 2)))
        fields.append(ref.field())
    st = np.array([s[0] for s in samples], dtype=np.float64)
    sx = np.array([s[1] for s in samples])
    sy = np.array([s[2] for s in samples])
    first = min(got)
    assert first <= 100 * MS, f"first reading only at {first / 1e9:g} s"
    checked = withheld_outside = 0
    for k in range(first // dt_ns, scn.time.steps + 1):
        t = k * dt_ns
        if t <= T_STOP_NS:
            x, y = float(np.interp(t, st, sx)), float(np.interp(t, st, sy))
        elif t - samples[-1][0] <= TIMEOUT_S * 1e9:
            x, y = samples[-1][1], samples[-1][2]  # the newest held
        else:
            assert t not in got, f"a reading at t = {t / 1e9:g} s from stale odometry"
            continue
        if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
            assert t not in got, f"a reading at t = {t / 1e9:g} s from outside the domain"
            withheld_outside += 1
            continue
        assert t in got, f"no reading at t = {t / 1e9:g} s (pose ({x:g}, {y:g}))"
        m = got[t]
        assert (m.x, m.y) == pytest.approx((x, y), abs=1e-9), f"t = {t / 1e9:g} s"
        interp = RegularGridInterpolator((mesh.x_nodes, mesh.y_nodes), fields[k])
        assert m.value == pytest.approx(float(interp([[m.x, m.y]])[0]), abs=1e-9)
        checked += 1
    assert checked >= 90 and withheld_outside >= 8, (checked, withheld_outside)
    assert not [t for t in got if t % dt_ns], "a reading off the step grid"

    out = plant.output()
    outside = [ln for ln in out.splitlines() if "is outside the domain [0, 1] x [0, 1]" in ln]
    assert outside and "plant: sensor_0: reading withheld: pose (-" in outside[0], out[-3000:]
    assert "(the simulated plume exists inside it only)" in outside[0]
    stale = [ln for ln in out.splitlines() if "its newest odometry is" in ln]
    assert len(stale) == 1, stale  # once per episode
    age = float(stale[0].split("its newest odometry is ")[1].split(" s old")[0])
    assert TIMEOUT_S < age <= TIMEOUT_S + 0.0101
    assert f"(odom_timeout {TIMEOUT_S:g} s)" in stale[0]
    assert "plant: sensor_0: readings resume at t = " in out

    counts = {}
    for msg in diag.messages:
        counts.update(decode_node_status(msg, ("plant",)))
    plant_counts = counts["plant"]
    assert plant_counts[Reasons.FRAME] == 1
    assert plant_counts[Reasons.NON_FINITE] == 1
    assert plant_counts[Reasons.FUTURE] == 1
    assert sum(plant_counts.values()) == 3, plant_counts
    assert "/sensor_0/odom" in out and "frame: odom frame_id 'odom'" in out


# ---------------------------------------------------------------------------------------------
# Bad settings: one line, exit code 2
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("params", "line"), [
    (p("vehicles", "boats"), "plant: error: parameter 'vehicles' = 'boats': allowed simulated, "
     "external"),
    (p("odom_timeout", -1.0), "plant: error: parameter 'odom_timeout' = -1.0: allowed [0, inf]"),
    (["-p", "odom_offset:=[1.0, 2.0]"], "plant: error: parameter 'odom_offset' = [1.0, 2.0]: "
     "allowed [dx, dy, dyaw], three finite numbers (m, m, rad)"),
    (["-p", "odom_offset:=[0.0, .nan, 0.0]"], "plant: error: parameter 'odom_offset' = "
     "[0.0, nan, 0.0]: allowed [dx, dy, dyaw], three finite numbers (m, m, rad)"),
    (p("vehicles", "external"), "plant: error: parameter 'vehicles' = 'external' needs "
     "parameter 'mode' = 'realtime', got 'mode' = 'lockstep' (lockstep steps on the commands "
     "of simulated vehicles)"),
    (p("odom_timeout", 1.0), "plant: error: parameter 'odom_timeout' has no effect with "
     "'vehicles' = 'simulated': allowed only with 'vehicles' = 'external'"),
    ([*p("vehicles", "external"), *p("mode", "realtime"), *p("command_timeout", 1.0)],
     "plant: error: parameter 'command_timeout' has no effect with 'vehicles' = 'external': "
     "allowed only with 'vehicles' = 'simulated'"),
    ([*p("vehicles", "external"), *p("mode", "realtime"), *p("odom_time", "wall"),
      *p("rate", 2.0)], "plant: error: parameter 'odom_time' = 'wall' needs parameter 'rate' "
     "= 1.0, got 'rate' = 2.0 (wall-clock odometry stamps map onto step times one to one)"),
])
def test_bad_external_settings_exit_2_with_one_line(launcher: Any, domain_id: int,
                                                    params: list[str], line: str) -> None:
    proc = launcher.node("plant", domain_id, params)
    assert proc.wait() == 2, proc.output()
    assert proc.stderr().strip().splitlines() == [line]


@pytest.mark.parametrize(("args", "line"), [
    (["--vehicles", "external", "--mode", "lockstep"],
     "hazard run: error: --vehicles external needs --mode realtime, got --mode lockstep "
     "(lockstep steps on the commands of simulated vehicles)"),
    (["--vehicles", "external", "--odom-time", "wall", "--rate", "2"],
     "hazard run: error: --odom-time wall needs --vehicles external and --rate 1, got "
     "--vehicles external --rate 2"),
    (["--odom-time", "wall"],
     "hazard run: error: --odom-time wall needs --vehicles external and --rate 1, got "
     "--vehicles simulated --rate 1"),
])
def test_hazard_run_bad_vehicle_options_exit_2(domain_id: int, args: list[str],
                                               line: str) -> None:
    done = subprocess.run([hazard_executable(), "run", *args], env=ros_env(domain_id),
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [line]
    assert done.stdout == ""


def test_wall_clock_odometry_maps_onto_step_times(launcher: Any, probe: Any,
                                                   domain_id: int) -> None:
    """``odom_time: wall``: the vehicle stamps with system time; step k is read at the plant's
    start (system time of step 0) + k dt. The probe drives x linearly in wall time,
    x = 0.2 + 0.05 (t_wall - T0), so every reading's x gives the wall time it was taken at:
    those times must be epoch + k dt for one epoch (to 1 us) that lies between the plant's
    launch and the probe's first /clock; the values are the core field there (1e-9)."""
    import time

    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2

    from hazard_msgs_py import codecs, qos

    t_end = 0.4
    scn = load_scenario("paper").with_overrides({"time.t_end": t_end})
    meas = probe.record("/sensor_0/measurement", PointCloud2, qos.LOCKSTEP)
    probe.record("/plant/field", PointCloud2, qos.FIELDS)
    clock = probe.record("/clock", Clock, qos.CLOCK)
    odom = probe.publisher("/sensor_0/odom", Odometry, 10)
    probe.publisher("/sensor_0/cmd_vel", TwistStamped, qos.LOCKSTEP)
    launched = time.time_ns()
    plant = launcher.node("plant", domain_id, [
        *p("time.t_end", t_end), *p("mode", "realtime"), *p("rate", 1.0),
        *p("vehicles", "external"), *p("odom_time", "wall"), *p("odom_timeout", 0.5),
        *p("odom_future_tolerance", 0.3), *p("min_clock_subscribers", 1)])
    step_ns, lead_ns = 7 * MS, 150 * MS
    state = {"next": launched, "first_clock": 0, "t0": launched}

    def x_at(stamp: int) -> float:
        return 0.2 + 0.05 * (stamp - state["t0"]) / 1e9

    def pump() -> bool:
        """Odometry as time goes by, stamped up to now + lead, from before the plant starts
        (a burst at once would still be on its way while the first steps are read)."""
        now = time.time_ns()
        if clock.messages and not state["first_clock"]:
            state["first_clock"] = now
            odom.publish(_odom(now + 1_000 * MS, 0.5, 0.5))  # 1 s ahead: future
        while state["next"] <= now + lead_ns:
            s = state["next"]
            odom.publish(_odom(s, x_at(s), 0.5))
            state["next"] += step_ns
        return "plant: reached t_end" in plant.output()

    probe.spin_until(pump, TIMEOUT, "the plant to reach t_end", [plant], probe.stamp_summary)
    probe.spin_until(lambda: max(meas.stamps, default=-1) >= round(t_end * 1e9), TIMEOUT,
                     "the last measurement", [plant])
    assert plant.stop() in (0, -2, 130)
    got = {}
    for msg in meas.messages:
        m = codecs.decode_measurement(msg)
        got.setdefault(m.stamp_ns, m)
    dt_ns = codecs.ns_from_seconds(scn.time.dt)
    # The first steps have no odometry at or before their time (withheld): a sample stamped
    # t was sent at t - lead, before the plant's reader had matched the probe's writer.
    first = min(got)
    assert first <= lead_ns + 50 * MS, sorted(got)
    assert set(got) == set(range(first, scn.time.steps * dt_ns + 1, dt_ns)), sorted(got)
    epochs = [state["t0"] + (m.x - 0.2) / 0.05 * 1e9 - t for t, m in got.items()]
    assert max(epochs) - min(epochs) < 1_000, sorted(  # 1 us
        (t // dt_ns, round(e - min(epochs))) for t, e in zip(got, epochs, strict=True))
    assert launched < min(epochs) <= state["first_clock"]
    ref = Plant(scn)
    mesh = ref.disc.mesh
    for k in range(scn.time.steps + 1):
        if k:
            ref.step(np.zeros((1, 2)))
        if k * dt_ns not in got:
            continue
        m = got[k * dt_ns]
        assert m.y == 0.5
        interp = RegularGridInterpolator((mesh.x_nodes, mesh.y_nodes), ref.field())
        assert m.value == pytest.approx(float(interp([[m.x, m.y]])[0]), abs=1e-9)
    out = plant.output()
    assert "future: odom stamp" in out and "(more than odom_future_tolerance 0.3 s)" in out


def test_hazard_run_external_starts_the_plant_without_vehicles_and_waits_for_them(
        domain_id: int, tmp_path: Any) -> None:
    """``hazard run --vehicles external`` gives the plant ``vehicles: external`` in realtime;
    with no vehicle on the domain the plant says it waits for the odometry publishers, and
    the run ends as stalled (exit 1)."""
    logs = tmp_path / "logs"
    done = subprocess.run([hazard_executable(), "run", "--vehicles", "external", "--policy",
                           "binary", "--duration", "0.2", "--domain-id", str(domain_id),
                           "--log-dir", str(logs), "--stall-timeout", "12"],
                          env=ros_env(domain_id), capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert done.returncode == 1, done.stderr
    # the plant says it waits 5 s after it is active; on a loaded machine the bring-up took
    # more than 2 s of a 7 s stall timeout, so the line never came: 12 s leaves room
    assert "made no progress for 12 s" in done.stderr
    plant_log = (logs / "binary" / "plant.log").read_text()
    assert "realtime, external vehicles (odometry in 'map', sim time" in plant_log
    assert ("plant: waiting for the vehicles (<sensor>/odom publishers), the guidance "
            "(cmd_vel publishers) and the observer (/plant/field subscriber)") in plant_log


def test_wall_clock_odometry_refuses_a_rate_change(launcher: Any, probe: Any,
                                                   domain_id: int) -> None:
    """``odom_time: wall`` maps wall stamps onto step times one to one: a later ``rate``
    other than 1 is refused with the reason; rate 1 is accepted."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    plant = launcher.node("plant", domain_id, [
        *p("mode", "realtime"), *p("vehicles", "external"), *p("odom_time", "wall")])
    plant.wait_for_output("plant: scenario")
    client = probe.node.create_client(SetParameters, "/plant/set_parameters")
    probe.spin_until(client.service_is_ready, TIMEOUT, "the plant's parameter service",
                     [plant])

    def set_rate(value: float) -> Any:
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name="rate", value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))]
        future = client.call_async(req)
        probe.spin_until(future.done, TIMEOUT, "the set_parameters answer", [plant])
        return future.result().results[0]

    refused = set_rate(2.0)
    assert not refused.successful
    assert refused.reason == ("rate: odom_time 'wall' needs rate 1.0 (wall-clock odometry "
                              "stamps map onto step times one to one)")
    assert set_rate(1.0).successful
