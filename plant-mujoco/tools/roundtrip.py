"""The bare round trip of the Python side of the link against the real rt-loop: send a sensor
sample, wait (busy-poll) for the checked command that answers it, no MuJoCo in between.

    plant-mujoco/.venv/bin/python plant-mujoco/tools/roundtrip.py [--samples N] [--cpu C]

rt-loop is started on CPU 1 from $GRASP_BIN_DIR, else $CARGO_TARGET_DIR/release, else
target/release; this process pins itself to --cpu (default 0) and asks for SCHED_FIFO 80.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import iceoryx2 as iox2

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grasp_mujoco import protocol as p
from grasp_mujoco.link import PlantLink, WaitMode
from grasp_mujoco.rt import setup

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--cpu", type=int, default=0)
    a = ap.parse_args()
    iox2.set_log_level(iox2.LogLevel.Error)
    bin_dir = Path(
        os.environ.get("GRASP_BIN_DIR")
        or Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
    )
    rid = f"roundtrip-{os.getpid()}"
    argv = [str(bin_dir / "rt-loop"), str(ROOT / "scenarios" / "paper.toml"), "--run-id", rid]
    argv += ["--cpu", "1"]
    ctl = subprocess.Popen(argv, stderr=subprocess.DEVNULL)
    try:
        grant = setup(a.cpu, 80)
        with PlantLink(rid, WaitMode.BUSY_POLL, 2) as link:
            link.wait_for_peer(10.0)
            rtt = []
            for seq in range(a.samples):
                state = [1e-6 * seq, 0.0, 0.0, 0.0, 0.0, 0.0]
                flags = p.TOUCHING[0] | p.TOUCHING[1]
                s = p.sensor_sample(
                    seq, time.monotonic_ns(), state, flags, link.outgoing_version, 2
                )
                t0 = time.monotonic_ns()
                link.send(s)
                while True:
                    c = link.recv_timeout(1.0)
                    if c is None:
                        sys.exit(f"roundtrip: no answer to sample {seq}")
                    if c.seq == seq:
                        break
                rtt.append(time.monotonic_ns() - t0)
            end = p.sensor_sample(
                a.samples, time.monotonic_ns(), state, p.END_OF_RUN, link.outgoing_version, 2
            )
            link.send(end)
        rtt.sort()
        q = [rtt[int(f * (len(rtt) - 1))] / 1e3 for f in (0.5, 0.99)]
        print(
            f"Python link against rt-loop, {len(rtt)} round trips: p50 {q[0]:.1f} us, "
            f"p99 {q[1]:.1f} us, max {rtt[-1] / 1e3:.1f} us "
            f"(SCHED_FIFO {'yes' if grant.fifo_priority else 'no'}, "
            f"load average {os.getloadavg()[0]:.2f})"
        )
    finally:
        ctl.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
