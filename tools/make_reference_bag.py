"""Record the reference bag committed under bags/reference (tests/test_bags.py replays it).

    python tools/make_reference_bag.py [--out bags/reference]

The paper scenario on a coarse mesh (10 x 10 elements) for 1.2 s with the ternary policy: long
enough for the neutral switch (a located event in /diagnostics), small enough to commit
(zstd chunks). Every topic of the graph is kept except /observer/estimate, which is the
plant field minus the error and so adds nothing a replay needs. Rerun it only when a change
to the numerics or the messages is intended; the test then fails until the new bag is
committed, which is the point.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from hazard_bag.reader import open_bag
from hazard_bag.writer import BagWriter
from hazard_core.scenario import load_scenario

OVERRIDES = {"mesh.nx": 10, "mesh.ny": 10, "time.t_end": 1.2}
POLICY = "ternary"
DROPPED = ("/observer/estimate",)


def copy_bag(src: Path, dst: Path, drop: tuple[str, ...]) -> None:
    """Copy a bag message by message (same times, QoS and metadata) without ``drop``."""
    bag = open_bag(src)
    with BagWriter(dst, compression="zstd", custom_data=bag.custom) as out:
        for name, t in bag.topics.items():
            if name not in drop:
                out.add_topic(name, t.type, t.profiles, t.type_hash)
        for m in bag.messages():
            if m.topic not in drop:
                out.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="bags/reference")
    args = ap.parse_args()
    out = Path(args.out)
    scn = load_scenario("paper").with_overrides(OVERRIDES).with_policy(POLICY)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "reference.yaml"
        data = scn.to_dict()
        data["name"] = "paper-coarse-reference"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        bag = Path(tmp) / out.name
        cmd = ["hazard", "run", str(path), "--policy", POLICY, "--record", str(bag),
               "--compression", "zstd"]
        code = subprocess.call(cmd)
        if code != 0:
            return code
        if out.exists():
            shutil.rmtree(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        copy_bag(bag, out, drop=DROPPED)
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"{out}: {size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
