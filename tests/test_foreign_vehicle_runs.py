"""The graph with a foreign vehicle (issue 10, point 8): runs 1 and 3.

The vehicle is tests/foreign_vehicle.py, a stack that knows only standard messages (first-order
lag tau = 0.2 s, odometry at 50 Hz with 20 ms latency and 1 mm noise), in namespace
``/sensor_0``, on the plant's ``/clock`` (use_sim_time). The plant runs with ``vehicles:
external`` (it does not move the sensor; it samples its simulated field at the vehicle's
odometry), the observer and the guidance in realtime mode on the same clock.

* run 1: every reading's pose is the vehicle's odometry at the reading's stamp, exactly (1e-9
  m) by the plant's rule (hazard_msgs_py.poses): interpolated between the samples around it,
  or the newest sample held when none was newer yet (no older than ``odom_timeout``); the
  vehicle stays in the domain; and the dose on
  /diagnostics is monotone and equals the exact integral of the positive part of the
  piecewise-linear readings over the stamps the guidance processed (``guidance.dose:
  positive``, hazard_core.mass), computed here independently;
* run 3: the vehicle is killed (its odometry stops): every command on ``/sensor_0/cmd_vel``
  from ``input_timeout`` after its last odometry on is zero, and an explicit zero comes.

Found with it: the odometry trails the present by its latency, so at a step's time the plant
has no sample after it and holds the newest one (every reading in run 1 is held): the reading
is taken up to latency + one odometry period behind the vehicle (about 16 mm at 0.4 m/s here).

* run 2: no plant. The vehicle on wall time; a gas "driver" in the test publishes a bare
  std_msgs/Float64 at 10 Hz, the plume (the scenario's PDE solved here by hazard_core) at the
  vehicle's odometry position; the reading_adapter pairs it with the odometry; the observer and
  the guidance run the stamped intake on wall time, the guidance on the truth-free variance of
  a Kalman filter (observer/variance): the estimate's error falls (from 1.23 to about 0.05;
  the same estimator without readings ends at 0.057, a comparison printed but too close to
  assert), and the vehicle gets non-zero commands, moves and stays in the domain.
"""

from __future__ import annotations

import bisect
import itertools
import math
import signal
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from graph_helpers import Launcher, NodeProcess, Probe, p
from hazard_core.scenario import load_scenario
from hazard_msgs_py import codecs

pytestmark = [pytest.mark.ros, pytest.mark.filterwarnings(
    r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")]

NS = "/sensor_0"
SENSOR = "sensor_0"
LATENCY = 0.02  # s
NOISE = 0.001  # m
TAU = 0.2  # s
ODOM_TIMEOUT = 0.5  # s (plant)
INPUT_TIMEOUT = 0.4  # s (guidance); shorter than the plant's, so it acts first
SLACK = 1.0  # s, wall: timer periods, transport and a loaded machine's scheduling
STAMP_SLACK = 0.3  # s, graph clock: the guidance's check period (0.05 s) and its scheduling

WIDE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

@dataclass(frozen=True)
class Odom:
    """A vehicle odometry sample: stamp (int ns, sim time) and map position (m)."""

    stamp_ns: int
    x: float
    y: float


@dataclass(frozen=True)
class Cmd:
    """A received command: stamp (ns, sim), receipt (ns, system clock), world velocity."""

    stamp_ns: int
    received_ns: int
    vx: float
    vy: float


class Rig:
    """The probe's recordings of one run."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        self.odom: list[Odom] = []
        self.cmds: list[Cmd] = []
        self.odom_sub = probe.node.create_subscription(Odometry, f"{NS}/odom", self._on_odom,
                                                       VOLATILE)
        self.cmd_sub = probe.node.create_subscription(TwistStamped, f"{NS}/cmd_vel",
                                                      self._on_cmd, VOLATILE)
        self.meas = probe.record(f"{NS}/measurement", PointCloud2, WIDE)
        self.diag = probe.record("/diagnostics", DiagnosticArray, WIDE)

    def _on_odom(self, m: Odometry) -> None:
        self.odom.append(Odom(codecs.ns_from_stamp(m.header.stamp), m.pose.pose.position.x,
                              m.pose.pose.position.y))

    def _on_cmd(self, m: TwistStamped) -> None:
        self.cmds.append(Cmd(codecs.ns_from_stamp(m.header.stamp), time.time_ns(),
                             m.twist.linear.x, m.twist.linear.y))

    def masses(self) -> dict[int, float]:
        """The sensor's mass by /diagnostics stamp (first copy of a stamp wins)."""
        out: dict[int, float] = {}
        for msg in self.diag.messages:
            for h in codecs.decode_diagnostics(msg):
                if h.sensor == SENSOR:
                    out.setdefault(codecs.ns_from_stamp(msg.header.stamp), h.mass)
        return out

    def readings(self) -> dict[int, codecs.Measurement]:
        out: dict[int, codecs.Measurement] = {}
        for msg in self.meas.messages:
            m = codecs.decode_measurement(msg)
            out.setdefault(m.stamp_ns, m)
        return out

    def last_diag_ns(self) -> int:
        return max(self.diag.stamps, default=-1)


def _start(launcher: Launcher, domain: int, probe: Probe, t_end: float,
           guidance: list[str] | None = None) -> tuple[Rig, NodeProcess, dict[str, NodeProcess]]:
    """The vehicle at the scenario's start, then the graph; the probe matched first."""
    scn = load_scenario("paper")
    x0, y0 = scn.sensors[0].position
    assert scn.sensors[0].name == SENSOR
    rig = Rig(probe)
    sim = p("use_sim_time", True)
    vehicle = launcher.vehicle(domain, NS, [
        *sim, *p("x0", float(x0)), *p("y0", float(y0)), *p("tau", TAU),
        *p("latency", LATENCY), *p("noise_std", NOISE), *p("seed", 3)])
    probe.spin_until(lambda: rig.odom_sub.get_publisher_count() > 0, 30,
                     "the vehicle's odometry publisher", [vehicle])
    common = [*p("scenario", "paper"), *p("time.t_end", t_end)]
    procs = launcher.graph(domain, common=common,
                           plant=[*p("mode", "realtime"), *p("rate", 1.0),
                                  *p("vehicles", "external"),
                                  *p("odom_timeout", ODOM_TIMEOUT)],
                           observer=sim, guidance=[*sim, *(guidance or [])])
    return rig, vehicle, procs


def _interp(odom: list[Odom], t_ns: int) -> tuple[float, float] | None:
    """Position linearly interpolated between the samples around t_ns (None outside)."""
    stamps = [o.stamp_ns for o in odom]
    i = bisect.bisect_left(stamps, t_ns)
    if i < len(odom) and stamps[i] == t_ns:
        return odom[i].x, odom[i].y
    if i == 0 or i == len(odom):
        return None
    a, b = odom[i - 1], odom[i]
    w = (t_ns - a.stamp_ns) / (b.stamp_ns - a.stamp_ns)
    return a.x + w * (b.x - a.x), a.y + w * (b.y - a.y)


def _positive_dose(t0: float, t1: float, z0: float, z1: float) -> float:
    """Exact integral over [t0, t1] of max(z, 0) for z linear from z0 to z1."""
    h = t1 - t0
    if z0 >= 0.0 and z1 >= 0.0:
        return 0.5 * h * (z0 + z1)
    if z0 <= 0.0 and z1 <= 0.0:
        return 0.0
    pos = max(z0, z1)
    return 0.5 * h * pos * pos / (abs(z0) + abs(z1))


def test_run1_reading_poses_domain_and_dose(launcher: Launcher, domain_id: int,
                                            probe: Probe) -> None:
    t_end = 6.0
    scn = load_scenario("paper").with_overrides({"time.t_end": t_end})
    rig, vehicle, procs = _start(launcher, domain_id, probe, t_end)
    watched = [vehicle, *procs.values()]
    procs["plant"].wait_for_output("reached t_end", 120)
    end_ns = codecs.ns_from_seconds(t_end)
    probe.spin_until(lambda: rig.last_diag_ns() >= end_ns, 30, "the guidance's health at t_end",
                     watched, probe.stamp_summary)

    odom = sorted(rig.odom, key=lambda o: o.stamp_ns)
    readings = rig.readings()
    assert len(readings) >= 0.5 * scn.time.steps, (
        f"{len(readings)} readings of {scn.time.steps} steps; plant:\n"
        + procs["plant"].output()[-2000:])
    odom_ns = [o.stamp_ns for o in odom]
    timeout_ns = codecs.ns_from_seconds(ODOM_TIMEOUT)
    interpolated = held = 0
    worst = 0.0
    ages: list[float] = []  # of the held samples (s)
    for t_ns, m in sorted(readings.items()):
        assert m.frame_id == "map"
        want = _interp(odom, t_ns)
        if want is not None and math.hypot(m.x - want[0], m.y - want[1]) <= 1e-9:
            interpolated += 1
            continue
        # Else the plant had not all the samples the probe has: the newest one it had, held
        # (at most odom_timeout old), or a chord between two samples around t_ns with one
        # between them lost (the plant subscribes best effort).
        i = bisect.bisect_right(odom_ns, t_ns)
        before = [o for o in odom[:i] if t_ns - o.stamp_ns <= timeout_ns]
        after = odom[i:i + 25]
        chords = [_interp([a, b], t_ns) for a in before for b in after]
        match = [c for c in [*((o.x, o.y) for o in before), *chords]
                 if c is not None and math.hypot(m.x - c[0], m.y - c[1]) <= 1e-9]
        assert match, (f"reading at t = {t_ns / 1e9:g} s at ({m.x:.6f}, {m.y:.6f}) is neither "
                       f"the odometry interpolated there ({want}) nor a sample of the last "
                       f"{ODOM_TIMEOUT} s held")
        held += 1
        ages += [(t_ns - o.stamp_ns) / 1e9 for o in before if math.hypot(m.x - o.x,
                                                                         m.y - o.y) <= 1e-9][-1:]
        if want is not None:
            worst = max(worst, math.hypot(m.x - want[0], m.y - want[1]))
    v_bound = math.sqrt(2.0) * scn.sensors[0].vehicle.v_max
    assert worst <= v_bound * ODOM_TIMEOUT + 6 * NOISE, worst
    assert interpolated + held == len(readings)

    # the vehicle moved under the guidance's commands and stayed in the domain
    lx, ly = scn.domain.lx, scn.domain.ly
    assert math.hypot(odom[-1].x - odom[0].x, odom[-1].y - odom[0].y) > 0.05, (odom[0], odom[-1])
    outside = [o for o in odom if not (-5 * NOISE <= o.x <= lx + 5 * NOISE
                                       and -5 * NOISE <= o.y <= ly + 5 * NOISE)]
    assert not outside, f"{len(outside)} odometry samples outside the domain, e.g. {outside[0]}"

    # the dose: monotone, the exact positive-part trapezoid of the readings it integrated
    masses = rig.masses()
    stamps = sorted(masses)
    assert len(stamps) >= 0.5 * scn.time.steps, len(stamps)
    assert all(s in readings for s in stamps), "a health stamp without a reading"
    m_max = scn.sensors[0].guidance.m_max
    assert scn.sensors[0].guidance.dose == "positive"
    ref = 0.0
    alive = True  # until the reference reaches m_max or a reading is NaN (inoperative)
    assert masses[stamps[0]] == 0.0, masses[stamps[0]]
    for a, b in itertools.pairwise(stamps):
        assert masses[b] >= masses[a], (b, masses[a], masses[b])
        za, zb = readings[a].value, readings[b].value
        if not (alive and math.isfinite(za) and math.isfinite(zb)):
            alive = False
            continue
        ref = min(m_max, ref + _positive_dose(a / 1e9, b / 1e9, za, zb))
        alive = ref < m_max
        assert abs(masses[b] - ref) <= 1e-9 * max(1.0, ref), (b / 1e9, masses[b], ref)
    assert masses[stamps[-1]] > 0.1, masses[stamps[-1]]
    print(f"run 1: {len(readings)} readings ({interpolated} interpolated, {held} held, held "
          f"at most {worst * 1e3:.2f} mm off, their age median "
          f"{statistics.median(ages or [0.0]):.3f} s, max {max(ages, default=0):.3f} s), "
          f"{len(stamps)} doses, m = "
          f"{masses[stamps[-1]]:.4f}, vehicle ({odom[0].x:.3f}, {odom[0].y:.3f}) -> "
          f"({odom[-1].x:.3f}, {odom[-1].y:.3f}) m, x in [{min(o.x for o in odom):.3f}, "
          f"{max(o.x for o in odom):.3f}], y in [{min(o.y for o in odom):.3f}, "
          f"{max(o.y for o in odom):.3f}]")
    for proc in watched:
        assert "Traceback" not in proc.output(), proc.output()[-2000:]


def test_run3_killed_vehicle_gets_zero_commands(launcher: Launcher, domain_id: int,
                                                probe: Probe) -> None:
    rig, vehicle, procs = _start(launcher, domain_id, probe, 60.0,
                                 guidance=p("input_timeout", INPUT_TIMEOUT))
    watched = [vehicle, *procs.values()]

    def moved() -> bool:  # the vehicle follows the guidance: their endpoints are matched
        return bool(rig.odom) and math.hypot(rig.odom[-1].x - rig.odom[0].x,
                                             rig.odom[-1].y - rig.odom[0].y) > 10 * NOISE

    probe.spin_until(moved, 120, "the vehicle to move on the guidance's commands", watched,
                     probe.stamp_summary)
    moving_since = rig.last_diag_ns()
    probe.spin_until(lambda: rig.last_diag_ns() >= moving_since + 500_000_000, 60,
                     "0.5 s more of the run", watched, probe.stamp_summary)
    vehicle.popen.send_signal(signal.SIGKILL)
    killed_ns = time.time_ns()
    vehicle.wait(10)
    n_before = len(rig.cmds)
    timeout_ns = codecs.ns_from_seconds(INPUT_TIMEOUT)
    slack_ns = codecs.ns_from_seconds(SLACK)

    def zero_after() -> Cmd | None:
        return next((c for c in rig.cmds[n_before:] if c.vx == 0.0 and c.vy == 0.0), None)

    probe.spin_until(lambda: zero_after() is not None, INPUT_TIMEOUT + 30,
                     "an explicit zero command after the kill", procs.values())
    zero = zero_after()
    assert zero is not None
    # watch 1.5 s more for any non-zero command (a window to observe an absence)
    window_end = zero.received_ns + 1_500_000_000
    probe.spin_until(lambda: time.time_ns() > window_end, 30, "1.5 s after the zero",
                     procs.values())
    last_odom = max(o.stamp_ns for o in rig.odom)  # what was in flight has come by now
    assert zero.received_ns - killed_ns <= timeout_ns + slack_ns, (
        f"first zero {(zero.received_ns - killed_ns) / 1e9:.3f} s after the kill")
    # on the graph's clock: the zero comes once the newest odometry is input_timeout old
    # (plus the guidance's check period and scheduling), not before (but for a few samples
    # its best-effort subscription may have lost)
    age = (zero.stamp_ns - last_odom) / 1e9
    assert INPUT_TIMEOUT - 0.1 < age <= INPUT_TIMEOUT + STAMP_SLACK, (
        f"zero stamped {age:.3f} s after the last odometry, input_timeout {INPUT_TIMEOUT} s")
    after = rig.cmds[rig.cmds.index(zero):]
    moving = [c for c in after if c.vx != 0.0 or c.vy != 0.0]
    assert not moving, (f"{len(moving)} non-zero commands after the zero (the odometry stays "
                        f"stale), e.g. {moving[0]}")
    out = procs["guidance"].output()
    assert "Traceback" not in out, out[-2000:]
    said = [line for line in out.splitlines() if f"{NS}/odom is " in line
            and f"input_timeout {INPUT_TIMEOUT:g} s" in line and "zero velocity" in line]
    assert len(said) == 1, f"the guidance's stale-odometry warning, once:\n{out[-2000:]}"
    after = rig.cmds[n_before:]
    last_moving = max((c.stamp_ns for c in after if c.vx or c.vy), default=last_odom)
    print(f"run 3: {n_before} commands before the kill; after it {len(after)} "
          f"({sum(c.vx != 0.0 or c.vy != 0.0 for c in after)} non-zero, the last of them "
          f"stamped {(last_moving - last_odom) / 1e9:.3f} s after the last odometry); first "
          "zero received "
          f"{(zero.received_ns - killed_ns) / 1e9:.3f} s after the kill, stamped "
          f"{(zero.stamp_ns - last_odom) / 1e9:.3f} s after the last odometry (input_timeout "
          f"{INPUT_TIMEOUT} s)")


def test_run2_no_plant_readings_at_10_hz_with_wall_stamps(launcher: Launcher, domain_id: int,
                                                          probe: Probe, tmp_path: Path) -> None:
    import numpy as np
    import yaml
    from std_msgs.msg import Float64

    from hazard_core.observer import Observer
    from hazard_core.plant import Plant
    from hazard_msgs_py import qos
    from hazard_msgs_py.names import Topics

    scn = load_scenario("paper").with_overrides({
        "guidance.information": "variance", "observer.kind": "kalman", "time.t_end": 60.0})
    path = tmp_path / "truth_free.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    x0, y0 = scn.sensors[0].position
    rig = Rig(probe)
    est = probe.record(Topics.OBSERVER_ESTIMATE, PointCloud2, qos.FIELDS)
    err = probe.record(Topics.OBSERVER_ERROR, PointCloud2, qos.FIELDS)
    gas = probe.publisher(f"{NS}/reading", Float64, qos.READINGS)
    vehicle = launcher.vehicle(domain_id, NS, [*p("x0", float(x0)), *p("y0", float(y0)),
                                               *p("tau", TAU), *p("latency", LATENCY),
                                               *p("noise_std", NOISE), *p("seed", 5)])
    adapter = launcher.node("reading_adapter", domain_id, [*p("sensor", SENSOR)])
    stamped = [*p("scenario", str(path)), *p("intake", "stamped"), *p("max_latency", 0.3)]
    observer = launcher.node("observer", domain_id, stamped)
    guidance = launcher.node("guidance", domain_id, [*stamped, *p("input_timeout", 1.0),
                                                     *p("stopping_time", 4 * TAU)])
    watched = [vehicle, adapter, observer, guidance]
    probe.spin_until(lambda: bool(est.messages) and bool(rig.odom)
                     and gas.get_subscription_count() > 0, 60,
                     "the first estimate, odometry and the adapter", watched)
    assert "on /observer/variance" in guidance.output(), guidance.output()[-2000:]
    origin = min(est.stamps)  # the observer's step 0 (wall time floored to dt)
    dt = codecs.ns_from_seconds(scn.time.dt)
    truth = Plant(scn)  # the plume, solved here on the observer's steps
    fields: dict[int, np.ndarray] = {0: truth.field()}
    still = np.zeros((1, 2))

    def plume_at(k: int) -> np.ndarray:
        while truth.k < k:
            truth.step(still)  # its own vehicle is not used: only the field
            fields[truth.k] = truth.field()
        return fields[k]

    clock = probe.node.get_clock()
    mesh = truth.disc.mesh
    end = clock.now().nanoseconds + 6_000_000_000
    next_reading = clock.now().nanoseconds
    while clock.now().nanoseconds < end:  # 6 s of readings at 10 Hz, wall stamps
        now = clock.now().nanoseconds
        if now >= next_reading:
            here = rig.odom[-1]  # (noise may put it a hair outside the domain)
            x, y = min(max(here.x, 0.0), 1.0), min(max(here.y, 0.0), 1.0)
            k = (now - origin) // dt
            gas.publish(Float64(data=float(mesh.value_at(plume_at(k), x, y))))
            next_reading += 100_000_000
        for proc in watched:
            assert proc.running(), proc.output()[-2000:]
        probe.executor.spin_once(timeout_sec=0.005)
    assert err.messages == []  # no truth in the graph: no error field
    # the estimate's error against the plume, at its steps, and the same estimator's without
    # readings (open loop, the same steps)
    got = {codecs.ns_from_stamp(m.header.stamp): codecs.decode_field(m).values
           for m in est.messages}
    steps = sorted(got)
    blind = Observer(scn)
    nan = np.array([math.nan])
    errors, open_loop = [], []
    for stamp in steps:
        k = (stamp - origin) // dt
        u = plume_at(k)
        errors.append(float(np.sqrt(np.mean((got[stamp] - u) ** 2))))
        open_loop.append(float(np.sqrt(np.mean(
            (blind.update(k, np.array([[x0, y0]]), nan).estimate - u) ** 2))))
    assert len(steps) > 300, len(steps)
    early, late = errors[len(errors) // 10], statistics.median(errors[-50:])
    assert late < 0.7 * early, f"estimate error {early:.3g} -> {late:.3g}: it did not fall"
    # The same estimator without readings ends close by (0.057 against 0.049-0.057 with them
    # in repeated runs: one sensor gains little here), so that comparison is reported, not
    # asserted: it is fragile.
    blind_late = statistics.median(open_loop[-50:])
    print(f"run 2: error {early:.4g} -> {late:.4g}; without readings {blind_late:.4g}")
    moving = [c for c in rig.cmds if math.hypot(c.vx, c.vy) > 1e-6]
    assert len(moving) > 100, (f"{len(moving)} non-zero commands of {len(rig.cmds)}; "
                               f"guidance: {guidance.output()[-3000:]}")
    assert math.hypot(rig.odom[-1].x - x0, rig.odom[-1].y - y0) > 0.05, "the vehicle stayed"
    edge = 5 * NOISE  # the odometry's noise about a vehicle stopped at the fence
    outside = [o for o in rig.odom if not (-edge <= o.x <= 1.0 + edge
                                           and -edge <= o.y <= 1.0 + edge)]
    assert not outside, f"the vehicle left the domain: {outside[0]}"
