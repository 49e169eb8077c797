"""The guidance node: each sensor's accumulated mass, mode and velocity command.

For each stamp t_k it waits for every ``/<sensor>/measurement`` (``intake`` batch: the one
``/plant/readings`` of the step) and ``/observer/error``, runs
hazard_core.Guidance (mass of eq. (8), Table I or II, eqs. (10)-(14)) and publishes
``/<sensor>/cmd_vel`` stamped t_k for every sensor (zero for an inoperative one: its vehicle
holds still, and the lockstep cycle still closes when every sensor is inoperative) and the
sensors' health on ``/diagnostics``: level OK when
sensitive, WARN neutral, ERROR averse, STALE inoperative, with mass, m_thresh, m_max, mode,
life left and the step's located events.

Every input is validated first (:mod:`hazard_msgs_py.validate`); a bad one is dropped, counted
and reported (the node's status ``guidance`` on ``/diagnostics``, beside the sensors'). A
finite reading from a sensor whose mass has reached m_max is rejected: an inoperative sensor
sends NaN. Every input must come from the plant or the observer (or the bag player) alone
(:mod:`hazard_msgs_py.peers`, checked every 0.5 s; with ``peer_check`` ``fail`` another
publisher makes the node exit 1 naming it).

Commands (:mod:`hazard_msgs_py.commands`, issue 10 point 4): each core command goes through
the speed limit (the vehicle's v_max per axis), the geofence (``geofence``, default the
domain: a command that would leave it in one step is clipped at its edge), the frame
(``command_frame`` map, or base_link rotated by the latest ``<sensor>/odom`` yaw) and the
kind (``vehicle_kind`` holonomic or unicycle); with the defaults this is the identity for
every command that stays in the domain, so the lockstep graph equals the core. ``cmd_vel`` is
VOLATILE (no old command reaches a late subscriber) and stamped with the graph's clock (t_k
for step k); the commands of each cmd_vel are held, in order, until it has
``min_command_subscribers`` subscribers. An explicit zero goes out for an inoperative sensor
(every step), on SIGINT/SIGTERM or a failure (the node's last words, sent before it is
destroyed), and while the sensor's odometry (once it has come) or the estimate is older than
``input_timeout`` on the node clock (a steady 20 Hz check sends the zero, stamped now, as
soon as an input goes stale, and warns once per episode naming the topic and its age).
Two settings cut the per-step work of the graph (issue 12; hazard run sets the first in
lockstep, the second for simulated vehicles):
``time_source`` inputs makes that node clock the newest stamp taken in (a reading or an
estimate), so /clock does not wake the node every step; ``odometry`` false takes no
``<sensor>/odom`` (a simulated plant reads each sensor at the pose it publishes as odometry).

With ``state_file`` set, the guidance writes its state (each sensor's mass, last reading, mode
and events; hazard_core.Guidance.state) there after every step, and a guidance started on an
existing file resumes from it: a sensor's exposure is physical and is never reset. The steps
it missed are recomputed from the publishers' history where it still holds them (the mass
integral bridges any gap with the trapezoid of its two ends), without sending their stale
commands again.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections import deque
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ROSClock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from sensor_msgs.msg import PointCloud2

from hazard_core.covariance import ElementCovariance
from hazard_core.guidance import Guidance
from hazard_core.policy import Mode
from hazard_core.scenario import Scenario
from hazard_msgs_py import codecs, commands, peers, qos, validate, wire
from hazard_msgs_py.codecs import CodecError, FieldData, Measurement, SensorHealth
from hazard_msgs_py.intake import LatestReadings, SensorReadings
from hazard_msgs_py.lifecycle import ManagedNode
from hazard_msgs_py.names import Frames, Topics, status_prefix
from hazard_msgs_py.runtime import (
    LAST_WORDS_S,
    ConfigError,
    NodeFailedError,
    RejectionReporter,
    WaitNotice,
    configure,
    quiet_pub,
    quiet_sub,
    run,
    sim_now_ns,
)
from hazard_msgs_py.sync import StampSync

ERROR = "/error"
ESTIMATE = "/estimate"
VARIANCE = "/variance"
SAFETY_PERIOD_S = 0.05
"""Steady period (s) of the input-age check and of the release of held commands."""
HOLD_LOG_S = 5.0
"""While commands are held for missing cmd_vel subscribers, say so this often (s)."""

rel = Topics.relative  # every endpoint is relative to the node's namespace


class StateFile:
    """The guidance's state on disk (JSON), replaced atomically after every step, tagged with
    a digest of the scenario so a file from another run cannot be resumed by mistake."""

    def __init__(self, path: str, scenario: Scenario) -> None:
        self.path = Path(path)
        data = json.dumps(scenario.to_dict(), sort_keys=True, default=str)
        self.digest = hashlib.sha256(data.encode()).hexdigest()[:16]
        self._tmp = self.path.with_name(self.path.name + ".tmp")

    def load(self) -> dict[str, Any] | None:
        """The saved guidance state, None if there is no file; ValueError if unusable."""
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise ValueError(exc.strerror or str(exc)) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not JSON ({exc.msg})") from None
        if not isinstance(data, dict) or data.get("scenario") != self.digest:
            raise ValueError("it was written for another scenario; delete it to start afresh")
        state: dict[str, Any] = data["guidance"]
        return state

    def save(self, state: dict[str, Any]) -> None:
        self._tmp.write_text(json.dumps({"scenario": self.digest, "guidance": state}))
        os.replace(self._tmp, self.path)


class GuidanceNode(ManagedNode):
    def __init__(self) -> None:
        super().__init__("guidance")

    def on_deactivating(self) -> None:
        """Deactivate (or shut down) while active: every vehicle gets its zero first."""
        self.last_words()

    def build(self) -> None:
        """Configure (hazard_msgs_py.lifecycle): the scenario, the guidance, the endpoints."""
        scenario, settings = configure(self, "guidance")
        self.scenario = scenario
        self.core = Guidance(scenario)
        gains = [s for s in scenario.sensors if s.guidance.policy in ("binary", "ternary")
                 and s.guidance.information in ("gain", "weighted")]
        if gains:  # they need whole columns of P, which observer/variance does not carry
            raise ConfigError(f"parameter 'sensors.{gains[0].name}.guidance.information' = "
                              f"'{gains[0].guidance.information}': allowed in the node graph "
                              "error or variance (gain and weighted need the whole covariance:"
                              " python -m hazard_core.study runs them in-process)")
        self.stamped = str(settings["intake"]) == "stamped"
        # time_source inputs: the node's time is the newest stamp it has taken in (_now_ns)
        self.inputs_time = str(settings["time_source"]) == "inputs"
        if self.inputs_time and self.get_parameter("use_sim_time").value:
            raise ConfigError("parameter 'time_source' = 'inputs' needs parameter "
                              "'use_sim_time' = false (the node would follow /clock too)")
        # the estimator's outputs this guidance needs, each a key of its sync
        self.outputs = {key: topic for key, topic, need in (
            (ERROR, Topics.OBSERVER_ERROR, self.core.needs_error),
            (ESTIMATE, Topics.OBSERVER_ESTIMATE, self.core.needs_estimate),
            (VARIANCE, Topics.OBSERVER_VARIANCE, self.core.needs_covariance)) if need}
        self.mesh = self.core.mesh
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        # settings validated together by params (commands.CommandShaper, input_timeout > dt)
        self.shaper = commands.CommandShaper.from_settings(settings, scenario.domain.lx,
                                                           scenario.domain.ly)
        self.v_max = [s.vehicle.v_max for s in scenario.sensors]
        # the geofence looks one step ahead, plus the vehicle's stopping time (its lag)
        self.horizon_s = scenario.time.dt + float(settings["stopping_time"])
        self.input_timeout_ns = codecs.ns_from_seconds(float(settings["input_timeout"]))
        self.min_subscribers = int(settings["min_command_subscribers"])
        self.max_ahead_ns = int(settings["max_steps_ahead"]) * self.dt_ns
        keys = list(self.outputs) or [ERROR]  # baselines only: step on the error field
        if not self.outputs:
            self.outputs = {ERROR: Topics.OBSERVER_ERROR}
        self.sync: StampSync[Measurement | FieldData] = StampSync(
            keys if self.stamped else [*self.names, *keys])
        self.local: dict[int, Any] = {}  # stamp -> local covariance (observer/variance)
        self.pub_cmd = [self.create_publisher(TwistStamped, rel(Topics.cmd_vel(n)), qos.COMMANDS,
                                              event_callbacks=quiet_pub()) for n in self.names]
        self.pub_diag = self.create_publisher(DiagnosticArray, rel(Topics.DIAGNOSTICS),
                                              qos.DIAGNOSTICS, event_callbacks=quiet_pub())
        for key, topic in self.outputs.items():
            self.create_subscription(PointCloud2, rel(topic), partial(self._on_output, key),
                                     qos.FIELDS, event_callbacks=quiet_sub())
        # each sensor's newest odometry: (stamp ns, x m, y m, yaw rad, child frame)
        self.odom: list[tuple[int, float, float, float, str] | None] = [None] * len(self.names)
        for i, n in enumerate(self.names) if settings["odometry"] else ():
            self.create_subscription(Odometry, rel(Topics.odom(n)), partial(self._on_odom, i),
                                     qos.ODOMETRY_IN, event_callbacks=quiet_sub())
        self.newest_error: int | None = None
        self.stale: list[str | None] = [None] * len(self.names)  # why, during an episode
        self._wire_cmd = wire.CmdVelWire()  # pre-serialized TwistStamped (hazard_msgs_py.wire)
        # (stamp ns, serialized TwistStamped) of each held command
        self.held: list[deque[tuple[int, bytes]]] = [deque(maxlen=qos.COMMANDS.depth)
                                                for _ in self.names]
        self.released = [self.min_subscribers == 0] * len(self.names)
        self._held_logged = time.monotonic()
        self.create_timer(SAFETY_PERIOD_S, self._watch,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.expected = validate.Expected.from_scenario(scenario, self.mesh.x_nodes,
                                                        self.mesh.y_nodes)
        self.meters = dict(zip(self.names, self.core.meters, strict=True))
        self.status_prefix = status_prefix(self.get_namespace())  # graphs share /diagnostics
        self.reporter = RejectionReporter(self, "guidance", lambda: self.sync.last_done or 0,
                                          publisher=self.pub_diag)
        # the window of the outputs' stamps: the graph's sim time, or (stamped intake) the
        # node clock, sim or wall, that the observer stamps them with
        now = self._now_ns if self.stamped else lambda: sim_now_ns(self)
        self.intake = validate.SyncIntake(self.sync, self.dt_ns, now, self.reporter.reject,
                                          max_ahead=int(settings["max_steps_ahead"]))
        sim_time = bool(self.get_parameter("use_sim_time").value)
        batch = str(settings["intake"]) == "batch"  # the grid's readings in one message
        rules = peers.inputs("guidance", self.names, sim_time, batch=batch)
        if self.stamped:  # readings may come from any source (a reading_adapter, a driver)
            rules = tuple(r for r in rules if Topics.sensor_of(r.topic) is None)
        self.peers = peers.PeerWatch(self, rules, str(settings["peer_check"]), self.reporter,
                                     NodeFailedError)
        self.readings = LatestReadings(self.names,
                                       codecs.ns_from_seconds(settings["future_tolerance"]),
                                       codecs.ns_from_seconds(settings["reading_gap"]))
        self.origin_ns: int | None = None  # stamped intake: step 0 (0 on sim time)
        self.state = StateFile(settings["state_file"], scenario) if settings["state_file"] \
            else None
        self.catching_up = False
        self.newest_reading = -1
        resumed = self._resume()
        # the one input path of the sensors' readings (hazard_msgs_py.intake), either intake
        self.sensors = SensorReadings(
            self, self.names, self.expected, self.intake, self.reporter,
            sink=self.readings if self.stamped else None,
            on_grid=None if self.stamped else self._on_measurement,
            operative=lambda n: self.meters[n].alive,
            batch=batch)
        self.topics = self.sensors.topics
        self.waiting = WaitNotice(self, "guidance", self.sync, {
            **self.topics,
            **{k: self.resolve_topic_name(rel(t)) for k, t in self.outputs.items()}})
        if self.stamped:
            self.create_timer(0.5, partial(self.sensors.check_gaps, "guidance",
                                           "its dose runs on at its last reading"))
        self.get_logger().info(
            f"guidance: {len(self.names)} sensor(s), policy {scenario.guidance.policy}, "
            f"intake {settings['intake']}, on "
            + ", ".join(self.resolve_topic_name(rel(t)) for t in self.outputs.values())
            + (f"; {resumed}" if resumed else ""))

    def _resume(self) -> str:
        """Restore the guidance from its state file, if there is one (a restart)."""
        if self.state is None:
            return ""
        folder = self.state.path.parent  # checked now: the first save comes after step 1
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            why = "is not a writable directory" if folder.is_dir() or folder.exists() else \
                "does not exist"
            raise ConfigError(f"parameter 'state_file' = '{self.state.path}': directory "
                              f"'{folder}' {why}")
        try:
            saved = self.state.load()
        except ValueError as exc:
            raise ConfigError(f"parameter 'state_file' = '{self.state.path}': cannot resume "
                              f"from it: {exc}") from None
        if saved is None:
            return f"keeping its state in {self.state.path}"
        self.core.restore(saved)
        self.sync.skip_to(self.core.k * self.dt_ns)  # older stamps are history
        self.catching_up = True
        masses = ", ".join(f"{h} m = {st['m']:.4g} ({st['mode']})"
                           for h, st in saved["sensors"].items())
        return (f"resumed from {self.state.path} after t = {self.core.k * self.dt_ns / 1e9:g}"
                f" s: {masses}")

    def _on_measurement(self, name: str, got: Measurement) -> None:
        self.newest_reading = max(self.newest_reading, got.stamp_ns)
        self._process(self.sync.add(name, got.stamp_ns, got))

    def _on_output(self, key: str, msg: PointCloud2) -> None:
        """An estimator output: observer/error, observer/estimate or observer/variance."""
        topic = self.outputs[key]
        local: list[Any] = []

        def check(w: validate.Window) -> FieldData | validate.Rejection:
            got = validate.check_field(msg, self.expected, w, topic.rsplit("/", 1)[-1])
            if key == VARIANCE and isinstance(got, FieldData):
                try:
                    local.append(codecs.decode_variance(msg)[1])
                except CodecError as exc:
                    return validate.Rejection(validate.Reasons.MALFORMED, f"variance: {exc}")
            return got

        got = self.intake.offer(topic, key, check)
        if got is not None:
            self.newest_error = max(self.newest_error or 0, got.stamp_ns)
            if local:
                self.local[got.stamp_ns] = local[0]
            self._process(self.sync.add(key, got.stamp_ns, got))

    def _now_ns(self) -> int:
        """The node's time, int ns: with time_source inputs the newest stamp of an accepted
        reading or estimate (0 before the first), else the node clock (sim time with
        use_sim_time; 0 before the first /clock)."""
        if self.inputs_time:
            return max(self.newest_reading, self.newest_error or 0, 0)
        now: int = self.get_clock().now().nanoseconds
        return now

    def _on_odom(self, i: int, msg: Odometry) -> None:
        """Keep sensor i's newest odometry (frame map, finite, not from the future beyond
        max_steps_ahead steps of the node clock); a bad one is counted and dropped."""
        topic = Topics.odom(self.names[i])
        now = self._now_ns()
        if msg.header.frame_id != Frames.MAP:
            got: validate.OdomPose | validate.Rejection = validate.Rejection(
                validate.Reasons.FRAME, f"odom frame_id {msg.header.frame_id!r}, expected "
                f"{Frames.MAP!r} (the guidance takes odometry in the map frame)")
        else:
            got = validate.check_odom(msg, Frames.MAP, 2**62, 0)
        # before the first /clock (or input) the node's time is 0: odometry stamped beyond
        # the look-ahead from there is future too (a race on start let one in)
        if not isinstance(got, validate.Rejection) and got.stamp_ns > now + self.max_ahead_ns:
            got = validate.Rejection(validate.Reasons.FUTURE, (
                f"odom stamp {got.stamp_ns / 1e9:.9g} s is more than max_steps_ahead = "
                f"{self.max_ahead_ns // self.dt_ns} steps after the node's time "
                f"{now / 1e9:.9g} s"))
        if isinstance(got, validate.Rejection):
            self.reporter.reject(topic, got)
            return
        last = self.odom[i]
        if last is None or got.stamp_ns >= last[0]:
            child = str(msg.child_frame_id) or Frames.base_link(self.names[i])
            self.odom[i] = (got.stamp_ns, got.x, got.y, got.yaw, child)

    def _stale(self, i: int, now: int, estimate_ns: int | None) -> bool:
        """Whether sensor i's inputs are older than input_timeout at ``now`` (node clock):
        its odometry (once one has come) or the estimate stamped ``estimate_ns``. Starts and
        ends the sensor's stale episode, with one log line naming the topic and its age."""
        why = None
        if self.input_timeout_ns > 0 and now > 0:
            limit = f"input_timeout {self.input_timeout_ns / 1e9:g} s"
            odom = self.odom[i]
            if odom is not None and now - odom[0] > self.input_timeout_ns:
                why = (f"{self.resolve_topic_name(rel(Topics.odom(self.names[i])))} is "
                       f"{(now - odom[0]) / 1e9:.3g} s old ({limit})")
            elif estimate_ns is not None and now - estimate_ns > self.input_timeout_ns:
                why = (f"{self.resolve_topic_name(rel(Topics.OBSERVER_ERROR))} is "
                       f"{(now - estimate_ns) / 1e9:.3g} s old ({limit})")
        name = self.names[i]
        if why is not None and self.stale[i] is None:
            self.get_logger().warning(f"guidance: {name}: {why}: zero velocity until it is "
                                      "fresh again")
        elif why is None and self.stale[i] is not None:
            self.get_logger().info(f"guidance: {name}: inputs fresh again; commands resume")
        self.stale[i] = why
        return why is not None

    def _watch(self) -> None:
        """Every SAFETY_PERIOD_S (steady): release held commands whose cmd_vel now has its
        subscribers, and send the zero to a sensor whose inputs have just gone stale."""
        self._release()
        now = self._now_ns()
        for i in range(len(self.names)):
            was = self.stale[i]
            if self._stale(i, now, self.newest_error) and was is None:
                self._send(i, self._encode(i, self.shaper.zero(), now))

    def _release(self) -> None:
        """Publish, in order, the held commands of each cmd_vel that has its subscribers;
        those stamped more than input_timeout before the newest held one are dropped (in
        lockstep the held commands are a few consecutive steps, since the plant waits for
        them; in realtime a vehicle that joins late gets at most input_timeout of them)."""
        waiting = []
        for i, pub in enumerate(self.pub_cmd):
            if self.released[i]:
                continue
            count = pub.get_subscription_count()
            if count >= self.min_subscribers:
                self.released[i] = True
                newest = max(stamp for stamp, _ in self.held[i]) if self.held[i] else 0
                dropped = 0
                while self.held[i]:
                    stamp, msg = self.held[i].popleft()
                    age = newest - stamp
                    if self.input_timeout_ns > 0 and age > self.input_timeout_ns:
                        dropped += 1  # input_timeout older than the newest: never sent
                        continue
                    pub.publish(msg)
                if dropped:
                    self.get_logger().warning(
                        f"guidance: {pub.topic_name} has its subscribers: dropped {dropped} "
                        "held command(s) more than input_timeout older than the newest")
            elif self.held[i]:
                waiting.append(f"{len(self.held[i])} on {pub.topic_name} ({count} "
                               "subscriber(s))")
        t = time.monotonic()
        if waiting and t - self._held_logged >= HOLD_LOG_S:
            self._held_logged = t
            self.get_logger().info(f"guidance: holding commands until each cmd_vel has "
                                   f"{self.min_subscribers} subscriber(s): {'; '.join(waiting)}")

    def _send(self, i: int, msg: tuple[int, bytes]) -> None:
        """Publish on sensor i's cmd_vel, or hold it (in order) until the topic has
        min_command_subscribers subscribers."""
        if not self.released[i]:
            self.held[i].append(msg)
            self._release()
            return
        self.pub_cmd[i].publish(msg[1])

    def _encode(self, i: int, cmd: commands.VehicleCommand, stamp_ns: int) -> tuple[int, bytes]:
        """(stamp_ns, the serialized TwistStamped of ``cmd``): frame map, or the odometry's
        child frame (the body)."""
        odom = self.odom[i]
        frame = Frames.MAP if cmd.frame == "map" else \
            (odom[4] if odom is not None else Frames.base_link(self.names[i]))
        return stamp_ns, self._wire_cmd.encode(cmd.linear_x, cmd.linear_y, stamp_ns, frame,
                                               cmd.angular_z)

    def _command(self, i: int, vx: float, vy: float, pos: Sequence[float], stamp_ns: int,
                 now: int) -> tuple[int, bytes]:
        """Sensor i's command for step ``stamp_ns``: the core's (vx, vy) through the pipeline
        (commands.CommandShaper.shape) at the newer of the step's measured position and the
        odometry, or the zero while its inputs are stale."""
        if self._stale(i, now, stamp_ns):
            return self._encode(i, self.shaper.zero(), stamp_ns)
        odom = self.odom[i]
        x, y = (odom[1], odom[2]) if odom is not None and odom[0] > stamp_ns \
            else (float(pos[0]), float(pos[1]))
        try:
            cmd = self.shaper.shape(vx, vy, x=x, y=y, yaw=odom[3] if odom else None,
                                    dt=self.horizon_s, v_max=self.v_max[i])
        except commands.CommandError as exc:  # a validated position: should not happen
            self.get_logger().error(f"guidance: {self.names[i]}: {exc}: zero velocity")
            cmd = self.shaper.zero()
        return self._encode(i, cmd, stamp_ns)

    def last_words(self) -> None:
        """Before the node goes (SIGINT, SIGTERM, a failure; hazard_msgs_py.runtime.run): a
        zero on every cmd_vel, stamped with the node clock. rmw_fastrtps publishes
        synchronously (the sample is on the wire when publish returns); the writer then stays
        up to LAST_WORDS_S for its readers' acknowledgements (Fast DDS acknowledges on its
        heartbeat, every few seconds by default, so often not within that bound). Commands
        still held are dropped: they would be stale."""
        now = max(self._now_ns(), 0)
        for i, pub in enumerate(self.pub_cmd):
            self.held[i].clear()
            pub.publish(self._encode(i, self.shaper.zero(), now)[1])
        readers = sum(pub.get_subscription_count() for pub in self.pub_cmd)
        deadline = time.monotonic() + LAST_WORDS_S
        acked = all([pub.wait_for_all_acked(Duration(nanoseconds=max(
            0, int((deadline - time.monotonic()) * 1e9)))) for pub in self.pub_cmd])
        self.get_logger().info(
            f"guidance: stopped: zero velocity sent on every cmd_vel ({readers} reader(s), "
            + ("acknowledged)" if acked else f"not yet acknowledged after {LAST_WORDS_S:g} s)"))

    def _process(self, ready: list[tuple[int, dict[str, Measurement | FieldData]]]) -> None:
        for stamp, items in ready:
            local = self.local.pop(stamp, None)
            for old in [t for t in self.local if t < stamp]:
                del self.local[old]
            if self.stamped:
                got = self.readings.at(stamp)
                if got is None:  # a sensor has not read yet: the WaitNotice says which
                    continue
                positions, values = got
                if self.origin_ns is None:
                    clock = self.get_clock()
                    sim = isinstance(clock, ROSClock) and clock.ros_time_is_active
                    self.origin_ns = 0 if sim else stamp
                k = (stamp - self.origin_ns) // self.dt_ns
            else:
                k = round(stamp / self.dt_ns)
                meas = [items[n] for n in self.names]
                positions = np.array([[m.x, m.y] for m in meas if isinstance(m, Measurement)])
                values = np.array([m.value for m in meas if isinstance(m, Measurement)])
            fields = {key: f.values for key, f in items.items()
                      if key in (ERROR, ESTIMATE) and isinstance(f, FieldData)}
            cov = ElementCovariance(self.mesh, local) if local is not None else None
            try:
                out = self.core.update(k, positions, values, fields.get(ERROR),
                                       estimate=fields.get(ESTIMATE), covariance=cov)
            except ValueError as exc:  # validated inputs: should not happen
                self.get_logger().error(f"guidance: step {k} failed: {exc}")
                continue
            # After a restart, steps the plant has already left are recomputed from their
            # history (the mass must integrate them) but their commands would only be stale.
            if self.catching_up and stamp >= self.newest_reading:
                self.catching_up = False
            if not self.catching_up:
                now = self._now_ns()
                for i in range(len(self.pub_cmd)):  # inoperative sensors get zero
                    vx, vy = out.commands[i]
                    self._send(i, self._command(i, float(vx), float(vy), positions[i], stamp,
                                                now))
            events: dict[str, list[tuple[float, str, float]]] = {n: [] for n in self.names}
            for name, ev in out.events:
                events[name].append((ev.t, ev.mode.value, ev.m))
            healths = [SensorHealth(h.name, h.mode.value, h.mass, h.m_thresh, h.m_max,
                                    tuple(events[h.name])) for h in out.health]
            self.pub_diag.publish(codecs.encode_diagnostics(healths, stamp, self.status_prefix))
            if self.state is not None:  # after publishing: a crash in between recomputes k
                self.state.save(self.core.state())
            for name, ev in out.events:
                log = self.get_logger().warn if ev.mode is not Mode.SENSITIVE else \
                    self.get_logger().info
                log(f"{name}: {ev.mode.value} at t = {ev.t:.4f} s (m = {ev.m:.4g})")


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run(GuidanceNode, "guidance", args, last_words=True))


if __name__ == "__main__":
    main()
