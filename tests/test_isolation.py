"""Isolation: ``hazard run`` puts its nodes on a domain of their own, discovering on localhost
only, unless told otherwise (issue 5, point 5)."""

from __future__ import annotations

from pathlib import Path

import pytest

from graph_helpers import TOKEN, TOKEN_VAR, Launcher, hazard_executable, ros_env, wait_until

pytestmark = pytest.mark.ros


def _node_environments(launcher_pid: int) -> dict[str, dict[str, str]]:
    """Environment of each hazard node process of this test session, by node name."""
    out: dict[str, dict[str, str]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
            environ = (entry / "environ").read_bytes().decode(errors="replace")
        except OSError:
            continue
        env = dict(v.split("=", 1) for v in environ.split("\0") if "=" in v)
        if env.get(TOKEN_VAR) != TOKEN:
            continue
        for node in ("plant", "observer", "guidance"):
            if f"hazard_{node}/lib/hazard_{node}/{node}" in cmdline:
                out[node] = env
    return out


@pytest.mark.parametrize(("extra", "want_range"), [([], "LOCALHOST"),
                                                  (["--discovery-range", "SUBNET"], "SUBNET")])
def test_hazard_run_isolates_its_nodes(launcher: Launcher, extra: list[str],
                                       want_range: str) -> None:
    base = ros_env(0)
    base.pop("ROS_DOMAIN_ID")  # as a user's shell: no domain chosen
    base.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")
    proc = launcher.start("hazard", [hazard_executable(), "run", "paper", "--policy", "binary",
                                     "--mode", "realtime", "--duration", "60", *extra], base)
    envs: dict[str, dict[str, str]] = {}

    def all_up() -> bool:
        envs.update(_node_environments(proc.pid))
        assert proc.running(), proc.stderr()[-2000:]
        return len(envs) == 3

    wait_until(all_up, 30, "the three nodes of hazard run")
    domains = {e["ROS_DOMAIN_ID"] for e in envs.values()}
    assert len(domains) == 1 and 100 <= int(domains.pop()) <= 230
    assert {e["ROS_AUTOMATIC_DISCOVERY_RANGE"] for e in envs.values()} == {want_range}
    proc.interrupt()
    assert proc.wait(30) == 130
