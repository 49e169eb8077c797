"""Publish named kinds of bad messages into a running node graph, from a process of its own.

    python tests/bad_publisher.py SCENARIO.yaml --kinds KIND,KIND,... [--mid-run-after T]
                                                [--dead SENSOR]

Used by ``tests/test_reliability_messages.py``; :data:`KINDS` (what each kind is, which node
must reject it and why) is also what the unit tests in ``tests/test_msgs_validate.py`` build
their messages from. The ROS domain comes from the environment (``ROS_DOMAIN_ID``).

1. Phase "start": once every publisher is matched with the subscribers it needs, publish each
   kind that needs no running graph, then subscribe to ``/clock`` (so a plant started with
   ``min_clock_subscribers`` counting this process waits for this phase).
2. Phase "run": once ``/clock`` has passed ``--mid-run-after`` s and, with ``--dead``, the
   guidance's diagnostics show that sensor inoperative one step earlier (so the observer has
   processed its NaN reading too), publish every kind again with stamps of the moment: the
   next step for content errors, step 0 for stale ones, 1000 steps ahead for future ones.

Prints ``published <phase> <kind>`` per message, then ``done <phase> <clock ns>``, and exits 0.
Exits 1 with a message if a wait times out (60 s).

    python tests/bad_publisher.py SCENARIO.yaml --forge cmd_vel|diagnostics|measurement
                                                [--rate HZ] [--name NODE]

Forge mode (``tests/test_crosstalk.py``): well-formed forgeries, published until the process
is stopped, by a node named ``--name`` (default ``forger``): ``cmd_vel`` for the first sensor
stamped the current step (the latest /clock), at every new /clock and ``--rate`` times a second;
``diagnostics``, every sensor's health with mass 0 for every step of the run, ``--rate`` times
a second; ``measurement``, a flood of the first sensor's reading stamped the next step at
``--rate`` messages a second. Prints ``forging <what>`` once its publisher exists.
"""

from __future__ import annotations

import argparse
import array
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField

from hazard_core.galerkin import TensorMesh
from hazard_core.scenario import Scenario, load_scenario, scenario_from_dict
from hazard_msgs_py import codecs
from hazard_msgs_py.names import Frames, Topics
from hazard_msgs_py.validate import Reasons


def reliability_scenario(t_end: float = 2.0) -> Scenario:
    """The paper scenario with a second sensor, ``sensor_1``, that dies early (small m_max:
    neutral at 0.11 s, averse at 0.25 s, inoperative at 0.41 s) while ``sensor_0`` lives and
    turns neutral at 0.75 s."""
    data = load_scenario("paper").to_dict()
    data["time"]["t_end"] = t_end
    data["sensors"]["sensor_1"] = {"edge": "interior", "position": [0.7, 0.3],
                                   "guidance": {"m_max": 0.6, "m_thresh": 0.3, "eps": 0.1}}
    return scenario_from_dict(data)


FUTURE_STEPS = 1000
"""How far ahead a future message is stamped: beyond every node's window (validate.py)."""
TIMEOUT = 60.0


@dataclass(frozen=True)
class Context:
    """What a builder needs: the scenario, the time to stamp for, and the sensors to use."""

    scenario: Scenario
    now_ns: int
    """The graph's time (the latest /clock, 0 before the run)."""
    sensor: str
    """The sensor whose topics get the bad messages."""
    other: str
    """Another sensor of the scenario (named in frames; the dead one with --dead)."""

    @property
    def dt_ns(self) -> int:
        return codecs.ns_from_seconds(self.scenario.time.dt)

    @property
    def next_ns(self) -> int:
        """The next step: a stamp every node would still use."""
        return self.now_ns + self.dt_ns

    @property
    def mesh(self) -> TensorMesh:
        scn = self.scenario
        dirichlet = frozenset(s for s, b in scn.boundary.items() if b.kind == "dirichlet")
        return TensorMesh(scn.domain.lx, scn.domain.ly, scn.mesh.nx, scn.mesh.ny, dirichlet)

    def position(self, sensor: str | None = None) -> tuple[float, float]:
        spec = next(s for s in self.scenario.sensors if s.name == (sensor or self.sensor))
        return spec.position


def _patch(msg: PointCloud2, index: int, value: float) -> PointCloud2:
    """Set float64 number ``index`` of the cloud's data (x, y, z, value per point)."""
    data = np.frombuffer(bytes(msg.data), dtype="<f8").copy()
    data[index] = value
    out = array.array("B")
    out.frombytes(data.tobytes())
    msg.data = out
    return msg


def _meas(ctx: Context, stamp_ns: int | None = None, frame: str = Frames.MAP,
          sensor: str | None = None, x: float | None = None) -> PointCloud2:
    px, py = ctx.position(sensor)
    return codecs.encode_measurement(px if x is None else x, py, 0.5,
                                     ctx.next_ns if stamp_ns is None else stamp_ns, frame)


def _two_points(ctx: Context) -> PointCloud2:
    px, py = ctx.position()
    return codecs.encode_field([px, min(px + 0.01, ctx.scenario.domain.lx)], [py],
                               np.ones((2, 1)), ctx.next_ns)


def _float32_value(ctx: Context) -> PointCloud2:
    msg = _meas(ctx)
    msg.fields[3].datatype = PointField.FLOAT32
    return msg


def _field(ctx: Context, stamp_ns: int | None = None, frame: str = Frames.MAP,
           nodes: tuple[Any, Any] | None = None, nan: bool = False) -> PointCloud2:
    mesh = ctx.mesh
    x, y = nodes if nodes is not None else (mesh.x_nodes, mesh.y_nodes)
    values = np.zeros((len(x), len(y)))
    if nan:
        values[len(x) // 2, len(y) // 2] = math.nan
    return codecs.encode_field(x, y, values, ctx.next_ns if stamp_ns is None else stamp_ns,
                               frame)


def _coarse(ctx: Context) -> PointCloud2:
    return _field(ctx, nodes=(np.linspace(0.0, ctx.scenario.domain.lx, 11),
                              np.linspace(0.0, ctx.scenario.domain.ly, 11)))


def _shifted(ctx: Context) -> PointCloud2:
    mesh = ctx.mesh
    return _field(ctx, nodes=(0.5 * mesh.x_nodes, mesh.y_nodes))


def _cmd(ctx: Context, stamp_ns: int | None = None, frame: str = Frames.MAP,
         vx: float = 0.1) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = codecs.stamp_from_ns(ctx.now_ns if stamp_ns is None else stamp_ns)
    msg.header.frame_id = frame
    msg.twist.linear.x = vx
    msg.twist.linear.y = -0.1
    return msg


def _bad_nanosec(ctx: Context) -> TwistStamped:
    msg = _cmd(ctx)
    msg.header.stamp.nanosec = 2_000_000_000
    return msg


def _future(ctx: Context) -> int:
    return ctx.now_ns + FUTURE_STEPS * ctx.dt_ns


Builder = Callable[[Context], Any]


@dataclass(frozen=True)
class Kind:
    """One kind of bad message: its topic (from the context), type, builder, the nodes that
    must reject it with their reason, and whether it needs a running graph (``run``) or a dead
    sensor (``dead``)."""

    topic: Callable[[Context], str]
    msg_type: type
    build: Builder
    rejected_by: Mapping[str, str]
    run_only: bool = False
    dead: bool = False


def _on_meas(ctx: Context) -> str:
    return Topics.measurement(ctx.sensor)


def _on_dead(ctx: Context) -> str:
    return Topics.measurement(ctx.other)


def _on_cmd(ctx: Context) -> str:
    return Topics.cmd_vel(ctx.sensor)


def _on_field(ctx: Context) -> str:
    return Topics.PLANT_FIELD


def _on_error(ctx: Context) -> str:
    return Topics.OBSERVER_ERROR


R = Reasons
BOTH = ("observer", "guidance")


def _both(reason: str) -> dict[str, str]:
    return dict.fromkeys(BOTH, reason)


KINDS: dict[str, Kind] = {
    # /<sensor>/measurement: the observer and the guidance
    "meas_nan_x": Kind(_on_meas, PointCloud2, lambda c: _patch(_meas(c), 0, math.nan),
                       _both(R.NON_FINITE)),
    "meas_inf_value": Kind(_on_meas, PointCloud2, lambda c: _patch(_meas(c), 3, math.inf),
                           _both(R.NON_FINITE)),
    "meas_two_points": Kind(_on_meas, PointCloud2, _two_points, _both(R.SIZE)),
    "meas_float32": Kind(_on_meas, PointCloud2, _float32_value, _both(R.MALFORMED)),
    "meas_frame": Kind(_on_meas, PointCloud2, lambda c: _meas(c, frame="odom"),
                       _both(R.FRAME)),
    "meas_other_sensor": Kind(_on_meas, PointCloud2,
                              lambda c: _meas(c, frame=Frames.base_link(c.other)),
                              _both(R.UNKNOWN_SENSOR)),
    "meas_outside": Kind(_on_meas, PointCloud2,
                         lambda c: _meas(c, x=1.5 * c.scenario.domain.lx),
                         _both(R.OUTSIDE_DOMAIN)),
    "meas_off_grid": Kind(_on_meas, PointCloud2, lambda c: _meas(c, stamp_ns=c.next_ns + 1),
                          _both(R.OFF_GRID)),
    "meas_future": Kind(_on_meas, PointCloud2, lambda c: _meas(c, stamp_ns=_future(c)),
                        _both(R.FUTURE)),
    "meas_stale": Kind(_on_meas, PointCloud2, lambda c: _meas(c, stamp_ns=0),
                       _both(R.STALE), run_only=True),
    "meas_dead": Kind(_on_dead, PointCloud2, lambda c: _meas(c, sensor=c.other),
                      _both(R.DEAD_SENSOR), run_only=True, dead=True),
    # /plant/field: the observer
    "field_coarse": Kind(_on_field, PointCloud2, _coarse, {"observer": R.SIZE}),
    "field_shifted": Kind(_on_field, PointCloud2, _shifted, {"observer": R.GEOMETRY}),
    "field_nan": Kind(_on_field, PointCloud2, lambda c: _field(c, nan=True),
                      {"observer": R.NON_FINITE}),
    "field_frame": Kind(_on_field, PointCloud2, lambda c: _field(c, frame="odom"),
                        {"observer": R.FRAME}),
    "field_off_grid": Kind(_on_field, PointCloud2, lambda c: _field(c, stamp_ns=c.next_ns + 1),
                           {"observer": R.OFF_GRID}),
    "field_future": Kind(_on_field, PointCloud2, lambda c: _field(c, stamp_ns=_future(c)),
                         {"observer": R.FUTURE}),
    "field_stale": Kind(_on_field, PointCloud2, lambda c: _field(c, stamp_ns=0),
                        {"observer": R.STALE}, run_only=True),
    # /observer/error: the guidance
    "error_coarse": Kind(_on_error, PointCloud2, _coarse, {"guidance": R.SIZE}),
    "error_shifted": Kind(_on_error, PointCloud2, _shifted, {"guidance": R.GEOMETRY}),
    "error_nan": Kind(_on_error, PointCloud2, lambda c: _field(c, nan=True),
                      {"guidance": R.NON_FINITE}),
    "error_frame": Kind(_on_error, PointCloud2, lambda c: _field(c, frame=Frames.base_link(
        c.sensor)), {"guidance": R.FRAME}),
    "error_future": Kind(_on_error, PointCloud2, lambda c: _field(c, stamp_ns=_future(c)),
                         {"guidance": R.FUTURE}),
    "error_stale": Kind(_on_error, PointCloud2, lambda c: _field(c, stamp_ns=0),
                        {"guidance": R.STALE}, run_only=True),
    # /<sensor>/cmd_vel: the plant (stamped its current step unless the kind is about stamps)
    "cmd_nan": Kind(_on_cmd, TwistStamped, lambda c: _cmd(c, vx=math.nan),
                    {"plant": R.NON_FINITE}),
    "cmd_frame": Kind(_on_cmd, TwistStamped, lambda c: _cmd(c, frame="odom"),
                      {"plant": R.FRAME}),
    "cmd_other_sensor": Kind(_on_cmd, TwistStamped,
                             lambda c: _cmd(c, frame=Frames.base_link(c.other)),
                             {"plant": R.UNKNOWN_SENSOR}),
    "cmd_unknown_sensor": Kind(_on_cmd, TwistStamped,
                               lambda c: _cmd(c, frame=Frames.base_link("ghost")),
                               {"plant": R.UNKNOWN_SENSOR}),
    "cmd_bad_nanosec": Kind(_on_cmd, TwistStamped, _bad_nanosec, {"plant": R.MALFORMED}),
    "cmd_off_grid": Kind(_on_cmd, TwistStamped, lambda c: _cmd(c, stamp_ns=c.now_ns + 1),
                         {"plant": R.OFF_GRID}),
    "cmd_future": Kind(_on_cmd, TwistStamped, lambda c: _cmd(c, stamp_ns=_future(c)),
                       {"plant": R.FUTURE}),
    "cmd_stale": Kind(_on_cmd, TwistStamped, lambda c: _cmd(c, stamp_ns=0),
                      {"plant": R.STALE}, run_only=True),
}


def forge(scn: Scenario, what: str, rate: float, name: str) -> int:
    """Forge mode (see the module docstring); runs until SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from hazard_msgs_py import qos

    rclpy.init()
    node = rclpy.create_node(name, start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    sensors = [s.name for s in scn.sensors]
    ctx = Context(scn, 0, sensors[0], sensors[-1])
    clock_ns = [-1]
    node.create_subscription(Clock, Topics.CLOCK,
                             lambda m: clock_ns.__setitem__(0, max(clock_ns[0],
                                                                   codecs.decode_clock(m))),
                             qos.CLOCK)
    if what == "cmd_vel":
        pub = node.create_publisher(TwistStamped, Topics.cmd_vel(ctx.sensor), qos.LOCKSTEP)

        def send() -> None:
            if clock_ns[0] >= 0:
                pub.publish(codecs.encode_cmd_vel(0.3, 0.3, clock_ns[0]))
    elif what == "diagnostics":
        from hazard_msgs_py.codecs import SensorHealth

        pub = node.create_publisher(DiagnosticArray, Topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        specs = scn.sensors

        def send() -> None:
            for k in range(scn.time.steps + 1):
                pub.publish(codecs.encode_diagnostics(
                    [SensorHealth(s.name, "sensitive", 0.0, s.guidance.m_thresh,
                                  s.guidance.m_max, ()) for s in specs], k * ctx.dt_ns))
    elif what == "measurement":
        pub = node.create_publisher(PointCloud2, Topics.measurement(ctx.sensor), qos.LOCKSTEP)

        def send() -> None:
            now = max(clock_ns[0], 0)
            pub.publish(_meas(Context(scn, now, ctx.sensor, ctx.other)))
    else:
        print(f"bad_publisher: --forge {what}: allowed cmd_vel, diagnostics, measurement",
              file=sys.stderr)
        return 2
    last_clock = [-1]
    period = max(1.0 / rate, 0.01)  # a fast flood goes out in batches, 100 a second
    batch = max(1, round(rate * period))

    def on_tick() -> None:
        for _ in range(batch):
            send()

    node.create_timer(period, on_tick)
    print(f"forging {what}", flush=True)
    try:
        while True:
            executor.spin_once(timeout_sec=0.01)
            if what == "cmd_vel" and clock_ns[0] != last_clock[0]:
                last_clock[0] = clock_ns[0]
                send()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _subscribers_needed(kind: Kind) -> int:
    return len(kind.rejected_by)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bad_publisher.py")
    ap.add_argument("scenario")
    ap.add_argument("--kinds", help="comma-separated names of KINDS")
    ap.add_argument("--forge", help="forge mode: cmd_vel, diagnostics or measurement")
    ap.add_argument("--rate", type=float, default=20.0, help="forge mode: messages per s")
    ap.add_argument("--name", default="forger", help="forge mode: the node name")
    ap.add_argument("--mid-run-after", type=float, default=0.2,
                    help="phase run starts once /clock passes this (s)")
    ap.add_argument("--dead", help="a sensor that dies early: phase run waits for it")
    args = ap.parse_args(argv)
    if args.forge:
        return forge(load_scenario(args.scenario), args.forge, args.rate, args.name)
    if not args.kinds:
        print("bad_publisher: give --kinds or --forge", file=sys.stderr)
        return 2
    names = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in names if k not in KINDS]
    if unknown:
        print(f"bad_publisher: unknown kind(s) {unknown}", file=sys.stderr)
        return 2
    scn = load_scenario(args.scenario)
    sensors = [s.name for s in scn.sensors]
    other = args.dead or (sensors[1] if len(sensors) > 1 else "ghost")
    sensor = next(s for s in sensors if s != other)

    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from hazard_msgs_py import qos

    rclpy.init()
    node = rclpy.create_node("bad_publisher", start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin_until(pred: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not pred():
            if time.monotonic() > deadline:
                raise TimeoutError(f"bad_publisher: timed out waiting for {what}")
            executor.spin_once(timeout_sec=0.02)

    base = Context(scn, 0, sensor, other)
    pubs: dict[str, Any] = {}
    for name in names:
        kind = KINDS[name]
        topic = kind.topic(base)
        if topic not in pubs:
            fields = (Topics.PLANT_FIELD, Topics.OBSERVER_ERROR)
            profile = qos.FIELDS if topic in fields else qos.LOCKSTEP
            pubs[topic] = node.create_publisher(kind.msg_type, topic, profile)
    need = {kind.topic(base): _subscribers_needed(kind) for kind in map(KINDS.get, names)
            if kind is not None}
    clock_ns = [-1]
    dead_seen: list[int] = []  # stamps of diagnostics showing the dead sensor inoperative
    try:
        spin_until(lambda: all(pubs[t].get_subscription_count() >= n for t, n in need.items()),
                   f"subscribers on {sorted(need)}")
        for name in names:
            kind = KINDS[name]
            if kind.run_only:
                continue
            pubs[kind.topic(base)].publish(kind.build(base))
            print(f"published start {name}", flush=True)
        print("done start 0", flush=True)

        def on_clock(msg: Clock) -> None:
            clock_ns[0] = max(clock_ns[0], codecs.decode_clock(msg))

        def on_diag(msg: DiagnosticArray) -> None:
            for h in codecs.decode_diagnostics(msg):
                if h.sensor == other and h.mode == "inoperative":
                    dead_seen.append(codecs.ns_from_stamp(msg.header.stamp))

        node.create_subscription(Clock, Topics.CLOCK, on_clock, qos.CLOCK)
        if args.dead:
            node.create_subscription(DiagnosticArray, Topics.DIAGNOSTICS, on_diag,
                                     qos.DIAGNOSTICS)
        after_ns = codecs.ns_from_seconds(args.mid_run_after)
        spin_until(lambda: clock_ns[0] >= after_ns, f"/clock past {args.mid_run_after} s")
        if args.dead:
            spin_until(lambda: len(set(dead_seen)) >= 2, f"{other} inoperative for two steps")
        ctx = Context(scn, clock_ns[0], sensor, other)
        for name in names:
            kind = KINDS[name]
            pubs[kind.topic(ctx)].publish(kind.build(ctx))
            print(f"published run {name}", flush=True)
        executor.spin_once(timeout_sec=0.0)
        print(f"done run {clock_ns[0]}", flush=True)
        # Stay until the messages are acknowledged by every matched reader (reliable QoS).
        for pub in pubs.values():
            pub.wait_for_all_acked(timeout=Duration(seconds=10))
    except TimeoutError as exc:
        print(exc, file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
