"""What one control period of the MuJoCo plant costs, without the link: MuJoCo's own step
(mj_step) and the plant's whole period (the steps of one period plus the finger rule and the
contact read-out in Python), on a scenario's grip held at its target (the paper's by default).

    plant-mujoco/.venv/bin/python plant-mujoco/tools/cost.py [SCENARIO] [--periods N]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grasp_mujoco.equilibrium import equilibrium_grip
from grasp_mujoco.plant import MujocoPlant
from grasp_mujoco.scenario import load

ROOT = Path(__file__).resolve().parents[2]


def quantiles(v: list[float]) -> str:
    v = sorted(v)
    return f"p50 {v[len(v) // 2]:.1f}, p99 {v[int(0.99 * (len(v) - 1))]:.1f}, max {v[-1]:.1f} us"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "paper.toml")
    ap.add_argument("--periods", type=int, default=5000)
    a = ap.parse_args()
    s = load(a.scenario)
    s = dataclasses.replace(s, initial_state=tuple(s.target))
    grip = equilibrium_grip(s)
    pl = MujocoPlant(s)
    n = pl.options.substeps(s.period_s)
    for _ in range(200):
        pl.step(grip, s.period_s)
    period_us, step_us = [], []
    for _ in range(a.periods):
        t0 = time.perf_counter_ns()
        pl.step(grip, s.period_s)
        period_us.append((time.perf_counter_ns() - t0) / 1e3)
    m, d = pl.model, pl.data
    for _ in range(a.periods):
        t0 = time.perf_counter_ns()
        mujoco.mj_step(m, d)
        step_us.append((time.perf_counter_ns() - t0) / 1e3)
    print(
        f"MuJoCo {mujoco.__version__}, {s.name} ({s.n_contacts} fingers), "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"mj_step (one {pl.options.timestep_s * 1e3:.1f} ms step): {quantiles(step_us)}")
    print(f"plant period ({n} steps, finger rule, contact read-out): {quantiles(period_us)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
