"""plant-sim against MuJoCo on one scenario: the README's table, timing and overlay figure.

    plant-mujoco/.venv/bin/python plant-mujoco/tools/compare.py --run [--out out/compare]
        runs grasp-demo four times, back to back on the same machine (plant-sim and MuJoCo, lock
        step, busy-poll, then both in real time at the scenario's rate, event wait), then prints
        the tables
    --pin               the two processes on CPUs 0 and 1 (grasp-demo --pin)
    plant-mujoco/.venv/bin/python plant-mujoco/tools/compare.py --out out/compare
        only the tables, from the folders of an earlier --run
    --figure FILE.png   also the overlay figure (PNG and SVG; needs scripts/setup-python --figures)

The binaries come from $GRASP_BIN_DIR, else $CARGO_TARGET_DIR/release, else target/release.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "plant-mujoco"
RUNS = {
    "sim": ("sim", "lockstep"),
    "mujoco": ("mujoco", "lockstep"),
    "sim-rt": ("sim", "realtime"),
    "mujoco-rt": ("mujoco", "realtime"),
}


def bin_dir() -> Path:
    if "GRASP_BIN_DIR" in os.environ:
        return Path(os.environ["GRASP_BIN_DIR"])
    return Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"


def run_all(scenario: Path, out: Path, pin: bool) -> None:
    env = {**os.environ, "GRASP_MUJOCO_PYTHON": sys.executable}
    for name, (kind, mode) in RUNS.items():
        argv = [str(bin_dir() / "grasp-demo"), str(scenario), "--out", str(out / name)]
        argv += ["--plant", kind, "--mode", mode]
        if mode == "realtime":
            # As scripts/bench's loop timing: both processes sleep between samples (two
            # processes spinning under SCHED_FIFO run into the kernel's real-time throttling).
            argv += ["--wait", "event"]
        if pin:
            argv.append("--pin")
        if name != "sim" and name != "mujoco":
            argv.append("--no-plots")
        t0 = time.monotonic()
        r = subprocess.run(argv, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"compare: {' '.join(argv)} failed:\n{r.stderr[-3000:]}")
        print(f"compare: {name} ({kind}, {mode}) in {time.monotonic() - t0:.1f} s", file=sys.stderr)


def load_json(p: Path) -> Any:
    with open(p) as f:
        return json.load(f)


def rows(p: Path) -> list[dict[str, float]]:
    with open(p, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def measured_angles_deg(traj: list[dict[str, float]], normals: list[tuple[float, float]]) -> float:
    """Largest angle between the force that reached the object and the inward normal, over the
    touching periods (plant-sim: after its contact model; MuJoCo: its contact forces)."""
    worst = 0.0
    for r in traj:
        c, s = math.cos(r["phi_rad"]), math.sin(r["phi_rad"])
        for i, (nx, ny) in enumerate(normals):
            if not r[f"touching{i + 1}"]:
                continue
            n = (c * nx - s * ny, s * nx + c * ny)
            f = (r[f"applied{i + 1}x_n"], r[f"applied{i + 1}y_n"])
            fn = f[0] * n[0] + f[1] * n[1]
            ft = -f[0] * n[1] + f[1] * n[0]
            if fn > 0:
                worst = max(worst, math.degrees(math.atan2(abs(ft), fn)))
    return worst


def normals_of(scenario: Path) -> tuple[list[tuple[float, float]], float]:
    sys.path.insert(0, str(PACKAGE))
    from grasp_mujoco.scenario import load

    s = load(scenario)
    return [c.normal for c in s.contacts], math.degrees(math.atan(s.mu))


def fmt(v: float | None, digits: int = 3) -> str:
    return "never" if v is None else f"{v:.{digits}f}"


def table(out: Path, scenario: Path) -> str:
    normals, cone = normals_of(scenario)
    sim, mj = load_json(out / "sim" / "summary.json"), load_json(out / "mujoco" / "summary.json")
    lines = [
        f"| {scenario.name} (lock-step) | plant-sim, min-max | MuJoCo, min-max | "
        "plant-sim, LQR alone | MuJoCo, LQR alone |",
        "|---|---|---|---|---|",
    ]
    cols = []
    for run in ("optimized", "unoptimized"):
        for name, summ in (("sim", sim), ("mujoco", mj)):
            f = summ[run]
            traj = rows(Path(f["trajectory"]))
            extra = None
            if name == "mujoco":
                extra = load_json(out / name / run / "mujoco.json")
            cols.append((f, traj, extra))
    order = [cols[0], cols[1], cols[2], cols[3]]

    def row(label: str, cell: Any) -> None:
        lines.append(f"| {label} | " + " | ".join(cell(*c) for c in order) + " |")

    row("settling time (x, y within 2 %), s", lambda f, t, e: fmt(f["settling_time_s"]))
    row(
        "largest friction angle commanded, deg",
        lambda f, t, e: f"{f['max_friction_angle_deg']:.2f}",
    )
    row(
        f"largest friction angle measured, deg (cone {cone:.2f})",
        lambda f, t, e: (
            f"{measured_angles_deg(t, normals):.2f}"
            + ("" if e is None else f" ({max(e['max_friction_angle_deg']):.2f} per step)")
        ),
    )
    row("contact losses", lambda f, t, e: str(f["contact_losses"]))
    row("slip events (periods with slip)", lambda f, t, e: str(f["slip_events"]))
    row("periods commanded to pull", lambda f, t, e: str(f["pulling_periods"]))
    row(
        "final pose x, y (m), phi (mrad)",
        lambda f, t, e: (
            f"{f['final_state'][0]:.4f}, {f['final_state'][2]:.4f}, {1e3 * f['final_state'][4]:.2f}"
        ),
    )
    row(
        "final friction angles, deg",
        lambda f, t, e: "{:.2f} / {:.2f}".format(*f["final_friction_angles_deg"]),
    )
    row("k final, N", lambda f, t, e: f"{f['k_n']['final']:.3f}")
    return "\n".join(lines)


def timing(out: Path) -> str:
    lines = [
        "| run (optimized) | plant's period (MuJoCo: its 5 steps), p50 / p99 us | round trip "
        "p50 / p99 / max, us | late commands | deadline misses |",
        "|---|---|---|---|---|",
    ]
    for name in RUNS:
        if not (out / name / "summary.json").exists():
            continue
        ps = load_json(out / name / "optimized" / "plant-summary.json")
        lat = ps["latency_us"]
        cost = "-"
        mj = out / name / "optimized" / "mujoco.json"
        if mj.exists():
            c = load_json(mj)["step_cost_us"]
            cost = f"{c['p50']:.0f} / {c['p99']:.0f}"
        kind, mode = RUNS[name]
        label = {"sim": "plant-sim", "mujoco": "MuJoCo"}[kind] + f", {mode}"
        lines.append(
            f"| {label} | {cost} | {lat['p50']:.1f} / {lat['p99']:.1f} / {lat['max']:.0f} | "
            f"{ps['late_commands']} of {ps['cycles']} | {ps['deadline_misses']} |"
        )
    return "\n".join(lines)


def figure(out: Path, path: Path, scenario: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    normals, cone = normals_of(scenario)
    sim, mj = load_json(out / "sim" / "summary.json"), load_json(out / "mujoco" / "summary.json")
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    styles = {
        "sim": dict(color="tab:blue", lw=2.2, alpha=0.6),
        "mujoco": dict(color="tab:red", lw=1.0),
    }
    names = {"sim": "plant-sim", "mujoco": "MuJoCo"}
    for name, summ in (("sim", sim), ("mujoco", mj)):
        t = rows(Path(summ["optimized"]["trajectory"]))
        u = rows(Path(summ["unoptimized"]["trajectory"]))
        ts = [r["t_s"] for r in t]
        st = styles[name]
        ax[0, 0].plot(ts, [r["x_m"] for r in t], **st, label=f"x, {names[name]}")
        ax[0, 0].plot(ts, [r["y_m"] for r in t], **st, ls="--", label=f"y, {names[name]}")
        ax[0, 1].plot(ts, [1e3 * r["phi_rad"] for r in t], **st, label=names[name])
        for i in range(2):
            measured = []
            for r in t:
                c, s = math.cos(r["phi_rad"]), math.sin(r["phi_rad"])
                nx, ny = normals[i]
                n = (c * nx - s * ny, s * nx + c * ny)
                f = (r[f"applied{i + 1}x_n"], r[f"applied{i + 1}y_n"])
                fn, ft = f[0] * n[0] + f[1] * n[1], -f[0] * n[1] + f[1] * n[0]
                measured.append(math.degrees(math.atan2(abs(ft), fn)) if fn > 0 else math.nan)
            ls = "-" if i == 0 else ":"
            ax[1, 0].plot(
                ts, measured, **st, ls=ls, label=f"theta{i + 1} at the object, {names[name]}"
            )
        ax[1, 1].plot([r["t_s"] for r in u], [r["x_m"] for r in u], **st, label=f"x, {names[name]}")
        ax[1, 1].plot(
            [r["t_s"] for r in u], [r["y_m"] for r in u], **st, ls="--", label=f"y, {names[name]}"
        )
    ax[1, 0].axhline(cone, color="k", lw=0.8, ls="-.", label=f"cone {cone:.1f} deg")
    ax[0, 0].set(title="min-max: position of the object", xlabel="t, s", ylabel="m")
    ax[0, 1].set(title="min-max: angle of the object", xlabel="t, s", ylabel="mrad")
    ax[1, 0].set(
        title="min-max: friction angle of the force at each contact",
        xlabel="t, s",
        ylabel="deg",
        ylim=(0, 60),
    )
    ax[1, 1].set(title="LQR alone: position (no contact optimization)", xlabel="t, s", ylabel="m")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(
        f"scenario '{scenario.stem}': plant-sim (thick) and MuJoCo (thin), rt-loop unchanged"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    fig.savefig(path.with_suffix(".svg"))
    print(f"compare: wrote {path} and {path.with_suffix('.svg')}", file=sys.stderr)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "paper.toml")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "compare")
    ap.add_argument("--run", action="store_true", help="run grasp-demo first (four runs)")
    ap.add_argument(
        "--pin",
        action="store_true",
        help="grasp-demo --pin: the plant on CPU 0, rt-loop on CPU 1 (SCHED_FIFO preempts a build)",
    )
    ap.add_argument("--figure", type=Path, help="write the overlay figure (PNG, and SVG beside)")
    a = ap.parse_args()
    if a.run:
        print(f"compare: load average before: {os.getloadavg()[0]:.2f}", file=sys.stderr)
        run_all(a.scenario, a.out, a.pin)
    print(table(a.out, a.scenario))
    print()
    print(timing(a.out))
    if a.figure:
        figure(a.out, a.figure, a.scenario)
    return 0


if __name__ == "__main__":
    sys.exit(main())
