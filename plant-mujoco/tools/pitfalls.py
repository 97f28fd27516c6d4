"""The MuJoCo pitfalls of the README, measured: each physics choice of PhysicsOptions against the
setting it replaces, on the paper scenario's object held at its target by the equilibrium grip
(no controller: the forces that balance the springs there, with the internal force that makes
both friction angles equal, 42 degrees in a 52.4 degree cone; with more fingers the least normal
force 2 degrees inside the cones, grasp_mujoco/equilibrium.py), for one simulated second.

    plant-mujoco/.venv/bin/python plant-mujoco/tools/pitfalls.py [SCENARIO] [--markdown]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from grasp_mujoco.equilibrium import equilibrium_grip
from grasp_mujoco.model import PhysicsOptions
from grasp_mujoco.plant import MujocoPlant
from grasp_mujoco.scenario import Scenario, load

ROOT = Path(__file__).resolve().parents[2]


def hold(s: Scenario, o: PhysicsOptions, command: list[float], seconds: float) -> dict[str, float]:
    """Holds ``command`` from rest at the target; what the fingertips and the object did."""
    at_target = dataclasses.replace(s, initial_state=tuple(s.target))
    pl = MujocoPlant(at_target, o)
    phi0 = s.target[4]

    def tip_in_object(i: int) -> np.ndarray:
        x, _, y, _, phi, _ = pl.state()
        t = np.array(pl.fingertip_position(i)) - np.array([x, y])
        c, sn = math.cos(phi), math.sin(phi)
        return np.array([c * t[0] + sn * t[1], -sn * t[0] + c * t[1]])

    start = [tip_in_object(i) for i in range(pl.n)]
    first = pl.step(command, s.period_s)
    max_slip = list(first.max_slip_speed_m_s)
    depth = 0.0
    periods = round(seconds / s.period_s)
    t0 = time.perf_counter()
    for _ in range(periods - 1):
        r = pl.step(command, s.period_s)
        max_slip = [max(a, b) for a, b in zip(max_slip, r.max_slip_speed_m_s, strict=True)]
        d = pl.data
        if d.ncon:
            depth = max(depth, float(-np.min(d.contact.dist)))
    cost_us = (time.perf_counter() - t0) / max(periods - 1, 1) * 1e6
    drift = []
    for i in range(pl.n):
        nx, ny = s.contacts[i].normal
        tangent = np.array([-ny, nx])
        drift.append(abs(float((tip_in_object(i) - start[i]) @ tangent)))
    x, _, y, _, phi, _ = pl.state()
    c = pl.counters
    return {
        "drift_mm": max(drift) * 1e3,
        "creep_mm_s": max(drift) * 1e3 / seconds,
        "max_slip_mm_s": max(max_slip) * 1e3,
        "depth_mm": depth * 1e3,
        "object_mm": math.hypot(x - s.target[0], y - s.target[2]) * 1e3,
        "rotation_mrad": (phi - phi0) * 1e3,
        "losses": float(sum(c.contact_losses)),
        "first_touch": float(all(first.touching)),
        "cost_us": cost_us,
    }


def release(s: Scenario, o: PhysicsOptions, seconds: float) -> float:
    """Finger 1 commanded to pull (1 N along -n1) from the held grip: its distance from its
    face after ``seconds``, mm."""
    at_target = dataclasses.replace(s, initial_state=tuple(s.target))
    pl = MujocoPlant(at_target, o)
    grip = equilibrium_grip(s)
    n1 = s.contacts[0].normal
    command = [-n1[0], -n1[1], *grip[2:]]
    for _ in range(round(seconds / s.period_s)):
        pl.step(command, s.period_s)
    x, _, y, _, phi, _ = pl.state()
    c, sn = math.cos(phi), math.sin(phi)
    rx, ry = s.contacts[0].position_m
    contact = np.array([x + c * rx - sn * ry, y + sn * rx + c * ry])
    n = np.array([c * n1[0] - sn * n1[1], sn * n1[0] + c * n1[1]])
    gap = float((contact - np.array(pl.fingertip_position(0))) @ n) - o.fingertip_radius_m
    return gap * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "paper.toml")
    ap.add_argument("--seconds", type=float, default=1.0)
    a = ap.parse_args()
    s = load(a.scenario)
    grip = equilibrium_grip(s)
    d = PhysicsOptions()
    print(f"MuJoCo {mujoco.__version__}; grip held at the target: {[round(v, 3) for v in grip]} N")
    cases = [
        ("chosen: elliptic, impratio 10, noslip 10, solref 0.4 ms", d),
        ("noslip 0", dataclasses.replace(d, noslip_iterations=0)),
        ("noslip 0, impratio 1", dataclasses.replace(d, noslip_iterations=0, impratio=1.0)),
        (
            "pyramidal, noslip 0, impratio 1",
            dataclasses.replace(d, cone="pyramidal", noslip_iterations=0, impratio=1.0),
        ),
        ("MuJoCo's default solref (20 ms)", dataclasses.replace(d, solref_timeconst_s=0.02)),
        ("starts at zero penetration", dataclasses.replace(d, initial_penetration_m=0.0)),
    ]
    print(
        "| setting | tip creep, mm/s | largest slip speed, mm/s | depth in face, mm | "
        "object off target, mm | contact losses | touching in step 1 | cost per period, us |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, o in cases:
        r = hold(s, o, grip, a.seconds)
        print(
            f"| {name} | {r['creep_mm_s']:.3g} | {r['max_slip_mm_s']:.3g} | {r['depth_mm']:.3g} | "
            f"{r['object_mm']:.3g} | {r['losses']:.0f} | {'yes' if r['first_touch'] else 'no'} | "
            f"{r['cost_us']:.0f} |"
        )
    with_rule = release(s, d, 0.05)
    without = release(s, dataclasses.replace(d, finger_rule=False), 0.05)
    print(
        f"\nfinger 1 told to pull for 50 ms: {with_rule:.2f} mm off its face with the finger rule, "
        f"{without:.0f} mm without"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
