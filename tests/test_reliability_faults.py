"""Faults (issue 5, point 3): nodes killed and restarted mid-run.

* lockstep: the plant waits for a missing guidance with a periodic log and resumes when it
  comes back; the restarted guidance resumes every sensor's mass from its state file, so the
  run equals the undisturbed core run exactly; the recorder keeps every message; without a
  restart the plant gives up after ``peer_timeout`` with one clear error;
* realtime: the observer, then the guidance, are killed and restarted and the graph recovers;
  while the guidance is down the vehicle stops on the command timeout; the restarted guidance
  resumes the mass instead of starting from 0.

Every test starts real processes on a domain of its own and waits on conditions.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from graph_helpers import INSTALL, Launcher, NodeProcess, Probe, p, ros_env
from hazard_bag.reader import open_bag
from hazard_core.scenario import load_scenario
from hazard_core.simulation import TrajectoryRecorder, simulate
from hazard_msgs_py import codecs
from hazard_msgs_py.names import Topics

pytestmark = [pytest.mark.ros, pytest.mark.filterwarnings(
    r"ignore:module 'sre_\w+' is deprecated:DeprecationWarning")]

WIDE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Health:
    """Sensor health from /diagnostics by stamp (first copy of a stamp wins)."""

    def __init__(self, probe: Probe) -> None:
        self.rec = probe.record(Topics.DIAGNOSTICS, DiagnosticArray, WIDE)
        self._seen = 0
        self._by_stamp: dict[int, Any] = {}

    @property
    def by_stamp(self) -> dict[int, Any]:
        for msg in self.rec.messages[self._seen:]:
            healths = codecs.decode_diagnostics(msg)
            if healths:
                self._by_stamp.setdefault(codecs.ns_from_stamp(msg.header.stamp), healths[0])
        self._seen = len(self.rec.messages)
        return self._by_stamp

    @property
    def last(self) -> int:
        return max(self.by_stamp, default=-1)


def _kill(proc: NodeProcess) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)


def _scenario(tmp: Path, t_end: float, policy: str) -> Path:
    import yaml

    scn = load_scenario("paper").with_policy(policy).with_overrides({"time.t_end": t_end})
    path = tmp / "scenario.yaml"
    path.write_text(yaml.safe_dump(scn.to_dict(), sort_keys=False))
    return path


def test_lockstep_guidance_restart_resumes_exactly(tmp_path: Path, domain_id: int,
                                                    launcher: Launcher, probe: Probe) -> None:
    scn_path = _scenario(tmp_path, 20.0, "binary")  # the paper's run: averse, then dead
    scn = load_scenario(str(scn_path))
    state = tmp_path / "guidance_state.json"
    health = Health(probe)
    recorder = launcher.start("recorder", [
        str(INSTALL / "hazard_bag/lib/hazard_bag/recorder"), "--ros-args",
        *p("output", tmp_path / "bag"), *p("scenario", scn_path),
        "-p", f"topics:=[{', '.join(Topics.graph([x.name for x in scn.sensors]))}]"],
        ros_env(domain_id))
    sim = p("use_sim_time", True)
    # cmd_vel is volatile: each guidance holds its commands for the plant and the recorder
    guidance_params = [*p("scenario", scn_path), *sim, *p("state_file", state),
                       *p("min_command_subscribers", 2)]
    procs = launcher.graph(domain_id, common=p("scenario", scn_path),
                           plant=[*p("wait_log_period", 0.5), *p("min_clock_subscribers", 3)],
                           observer=sim, guidance=guidance_params[2:])
    dt = codecs.ns_from_seconds(scn.time.dt)

    def saved_step() -> int:
        try:
            return int(json.loads(state.read_text())["guidance"]["k"])
        except (OSError, ValueError, KeyError):
            return -1

    # kill mid-run on the guidance's own progress (its state file): the probe may lag, and
    # what a killed publisher sent but a reader had not yet taken can die with it (Fast DDS
    # shares the writer's memory), so the probe's record of the first guidance may have gaps.
    # Not before the recorder has the first guidance's commands: on a loaded CI machine it
    # matched the cmd_vel writer only after 3 s, and a killed writer's history dies with it.
    recorded = [f"first message on {t}" for t in (Topics.cmd_vel(scn.sensors[0].name),
                                                  Topics.OBSERVER_ERROR)]
    probe.spin_until(lambda: saved_step() >= 300 and all(r in recorder.output()
                                                         for r in recorded),
                     60, "the guidance past step 300 and the recorder holding its commands",
                     [*procs.values(), recorder])
    _kill(procs["guidance"])
    k_saved = saved_step()
    procs["plant"].wait_for_output("no command for", timeout=20)
    assert k_saved < scn.time.steps, "the run ended before the guidance was killed"
    restarted = launcher.node("guidance", domain_id, guidance_params)
    end = scn.time.steps * dt
    probe.spin_until(lambda: health.last >= end, 60, "the run to finish after the restart",
                     [procs["plant"], procs["observer"], restarted])
    assert f"after t = {k_saved * scn.time.dt:g} s" in restarted.output(), (
        restarted.output()[-2000:])
    # every health received equals the undisturbed core run: mass and mode at every step
    # (what the killed guidance published but never delivered is simply absent)
    core = TrajectoryRecorder()
    simulate(scn, [core])
    for stamp, h in health.by_stamp.items():
        k = stamp // dt
        assert h.mass == pytest.approx(core.mass[k][0], abs=1e-9), f"mass at step {k}"
        assert h.mode == core.modes[k][0], f"mode at step {k}"
    after = [k for k in range(k_saved + 1, scn.time.steps + 1) if k * dt not in health.by_stamp]
    assert not after, f"the restarted guidance skipped steps {after[:10]}"
    # its located events (here the death, after the restart) are the core's to 1e-9
    want = [(e.t, e.mode.value) for e in simulate(scn).events[scn.sensors[0].name]]
    late = [(t, mode) for stamp, h in sorted(health.by_stamp.items()) if stamp > k_saved * dt
            for t, mode, _m in h.events]
    want_late = [w for w in want if w[0] > k_saved * scn.time.dt]
    assert [m for _, m in late] == [m for _, m in want_late]
    assert [t for t, _ in late] == pytest.approx([t for t, _ in want_late], abs=1e-9)
    # the recorder, which saw the guidance go and come back, lost nothing it had
    recorder.interrupt()
    assert recorder.wait(40) == 0
    bag = open_bag(tmp_path / "bag")
    for topic in (Topics.cmd_vel(scn.sensors[0].name), Topics.OBSERVER_ERROR):
        stamps = {codecs.ns_from_stamp(msg.header.stamp) for _, msg in bag.decoded([topic])}
        first = min(stamps)
        assert stamps == set(range(first, end + 1, dt)), f"{topic}: a gap in the recording"
        assert first < k_saved * dt, f"{topic}: recorded only from {first / 1e9} s"


def test_lockstep_plant_gives_up_on_a_missing_peer(tmp_path: Path, domain_id: int,
                                                   launcher: Launcher, probe: Probe) -> None:
    scn_path = _scenario(tmp_path, 60.0, "binary")
    health = Health(probe)
    sim = p("use_sim_time", True)
    procs = launcher.graph(domain_id, common=p("scenario", scn_path),
                           plant=[*p("peer_timeout", 3.0), *p("wait_log_period", 1.0)],
                           observer=sim, guidance=sim)
    probe.spin_until(lambda: health.last >= 50_000_000, what="the run past 0.05 s",
                     procs=procs.values())
    _kill(procs["guidance"])
    code = procs["plant"].wait(30)
    assert code == 1, procs["plant"].output()[-2000:]
    err = procs["plant"].stderr()
    assert "Traceback" not in err
    assert "no command" in err and "/cmd_vel" in err and "peer_timeout" in err, err[-2000:]


def test_realtime_observer_then_guidance_restart(tmp_path: Path, domain_id: int,
                                                 launcher: Launcher, probe: Probe) -> None:
    scn_path = _scenario(tmp_path, 600.0, "ternary")
    state = tmp_path / "guidance_state.json"
    sensor = load_scenario(str(scn_path)).sensors[0].name
    health = Health(probe)
    errors = probe.record(Topics.OBSERVER_ERROR, PointCloud2, WIDE).stamps
    odom_rec = probe.record(Topics.odom(sensor), Odometry, WIDE)
    sim = p("use_sim_time", True)
    obs_params = [*p("scenario", scn_path), *sim]
    gui_params = [*p("scenario", scn_path), *sim, *p("state_file", state)]
    procs = launcher.graph(domain_id, common=p("scenario", scn_path),
                           plant=[*p("mode", "realtime"), *p("rate", 1.0),
                                  *p("command_timeout", 0.3)],
                           observer=sim, guidance=[*sim, *p("state_file", state)])
    probe.spin_until(lambda: health.last >= 1_000_000_000, what="the run past 1 s",
                     procs=procs.values())

    # 1. the observer dies and comes back: its error field resumes
    probe.spin_until(lambda: bool(errors), what="the observer's error field",
                     procs=procs.values(), status=probe.stamp_summary)
    _kill(procs["observer"])
    down = max(errors)
    observer = launcher.node("observer", domain_id, obs_params)
    probe.spin_until(lambda: max(errors) > down + 500_000_000, 60,
                     "the restarted observer's error field", [procs["plant"], observer])

    # 2. the guidance dies: the vehicle stops on the command timeout
    mass_before = health.by_stamp[health.last].mass
    assert mass_before > 0.0
    _kill(procs["guidance"])
    assert odom_rec.stamps, probe.stamp_summary()
    killed_at = max(odom_rec.stamps)

    def stopped() -> bool:
        odom = [codecs.decode_odom(m) for m in odom_rec.messages[-20:]]
        late = [o for o in odom if o.stamp_ns > killed_at + 600_000_000]
        return len(late) >= 5 and all(o.vx == 0.0 and o.vy == 0.0 for o in late[-5:])

    probe.spin_until(stopped, 30, "the vehicle to stop without commands",
                     [procs["plant"], observer])
    # 3. it comes back and resumes the mass (never from 0)
    last = health.last
    guidance = launcher.node("guidance", domain_id, gui_params)
    probe.spin_until(lambda: health.last > last + 500_000_000, 60,
                     "the restarted guidance's health", [procs["plant"], observer, guidance])
    after = [h.mass for k, h in sorted(health.by_stamp.items()) if k > last]
    assert after and min(after) >= mass_before, (mass_before, after[:5])
    assert "resumed" in guidance.output(), guidance.output()[-2000:]
