"""The guidance node: each sensor's accumulated mass, mode and velocity command.

For each stamp t_k it waits for every ``/<sensor>/measurement`` and ``/observer/error``, runs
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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from hazard_core.guidance import Guidance
from hazard_core.policy import Mode
from hazard_core.scenario import Scenario
from hazard_msgs_py import codecs, peers, qos, validate
from hazard_msgs_py.codecs import FieldData, Measurement, SensorHealth
from hazard_msgs_py.names import Topics, status_prefix
from hazard_msgs_py.runtime import (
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


class GuidanceNode(Node):
    def __init__(self) -> None:
        super().__init__("guidance")
        scenario, settings = configure(self, "guidance")
        self.scenario = scenario
        self.core = Guidance(scenario)
        if self.core.needs_covariance or self.core.needs_estimate:
            # The node graph carries the error field only; the estimate and its covariance
            # reach the guidance with the vehicle-stack intake (issue 10).
            used = next(s for s in scenario.sensors
                        if s.guidance.policy in ("binary", "ternary")
                        and (s.guidance.information != "error" or s.guidance.averse == "hazard"))
            key, value = (("guidance.information", used.guidance.information)
                          if used.guidance.information != "error"
                          else ("guidance.averse", used.guidance.averse))
            raise ConfigError(f"parameter '{key}' = '{value}' of sensor {used.name}: allowed in "
                              "the node graph only information 'error' with averse "
                              "'information' (truth-free guidance runs in-process: python -m "
                              "hazard_core.study)")
        self.mesh = self.core.mesh
        self.names = [s.name for s in scenario.sensors]
        self.dt_ns = codecs.ns_from_seconds(scenario.time.dt)
        self.sync: StampSync[Measurement | FieldData] = StampSync([*self.names, ERROR])
        self.pub_cmd = [self.create_publisher(TwistStamped, rel(Topics.cmd_vel(n)), qos.LOCKSTEP,
                                              event_callbacks=quiet_pub()) for n in self.names]
        self.pub_diag = self.create_publisher(DiagnosticArray, rel(Topics.DIAGNOSTICS),
                                              qos.DIAGNOSTICS, event_callbacks=quiet_pub())
        for n in self.names:
            self.create_subscription(PointCloud2, rel(Topics.measurement(n)),
                                     lambda msg, n=n: self._on_measurement(n, msg), qos.LOCKSTEP,
                                     event_callbacks=quiet_sub())
        self.create_subscription(PointCloud2, rel(Topics.OBSERVER_ERROR), self._on_error,
                                 qos.FIELDS, event_callbacks=quiet_sub())
        self.expected = validate.Expected.from_scenario(scenario, self.mesh.x_nodes,
                                                        self.mesh.y_nodes)
        self.meters = dict(zip(self.names, self.core.meters, strict=True))
        self.status_prefix = status_prefix(self.get_namespace())  # graphs share /diagnostics
        self.reporter = RejectionReporter(self, "guidance", lambda: self.sync.last_done or 0,
                                          publisher=self.pub_diag)
        self.intake = validate.SyncIntake(self.sync, self.dt_ns, lambda: sim_now_ns(self),
                                          self.reporter.reject,
                                          max_ahead=int(settings["max_steps_ahead"]))
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self.peers = peers.PeerWatch(self, peers.inputs("guidance", self.names, sim_time),
                                     str(settings["peer_check"]), self.reporter,
                                     NodeFailedError)
        self.state = StateFile(settings["state_file"], scenario) if settings["state_file"] \
            else None
        self.catching_up = False
        self.newest_reading = -1
        resumed = self._resume()
        self.waiting = WaitNotice(self, "guidance", self.sync, {
            **{n: self.resolve_topic_name(rel(Topics.measurement(n))) for n in self.names},
            ERROR: self.resolve_topic_name(rel(Topics.OBSERVER_ERROR))})
        self.get_logger().info(
            f"guidance: {len(self.names)} sensor(s), policy {scenario.guidance.policy}"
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

    def _on_measurement(self, name: str, msg: PointCloud2) -> None:
        operative = self.meters[name].alive
        got = self.intake.offer(Topics.measurement(name), name,
                                lambda w: validate.check_measurement(msg, self.expected, name, w,
                                                                     operative))
        if got is not None:
            self.newest_reading = max(self.newest_reading, got.stamp_ns)
            self._process(self.sync.add(name, got.stamp_ns, got))

    def _on_error(self, msg: PointCloud2) -> None:
        got = self.intake.offer(Topics.OBSERVER_ERROR, ERROR, lambda w: validate.check_field(
            msg, self.expected, w, "error field"))
        if got is not None:
            self._process(self.sync.add(ERROR, got.stamp_ns, got))

    def _process(self, ready: list[tuple[int, dict[str, Measurement | FieldData]]]) -> None:
        for stamp, items in ready:
            k = round(stamp / self.dt_ns)
            meas = [items[n] for n in self.names]
            err = items[ERROR]
            assert isinstance(err, FieldData)
            positions = np.array([[m.x, m.y] for m in meas if isinstance(m, Measurement)])
            values = np.array([m.value for m in meas if isinstance(m, Measurement)])
            try:
                out = self.core.update(k, positions, values, err.values)
            except ValueError as exc:  # validated inputs: should not happen
                self.get_logger().error(f"guidance: step {k} failed: {exc}")
                continue
            # After a restart, steps the plant has already left are recomputed from their
            # history (the mass must integrate them) but their commands would only be stale.
            if self.catching_up and stamp >= self.newest_reading:
                self.catching_up = False
            if not self.catching_up:
                for i, pub in enumerate(self.pub_cmd):  # inoperative sensors get zero
                    vx, vy = out.commands[i]
                    pub.publish(codecs.encode_cmd_vel(float(vx), float(vy), stamp))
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
    sys.exit(run(GuidanceNode, "guidance", args))


if __name__ == "__main__":
    main()
