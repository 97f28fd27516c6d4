"""``plant-mujoco``: the MuJoCo plant process, with plant-sim's command line where it applies.

Start the controller with the same --run-id, in any order::

    rt-loop scenarios/paper.toml --run-id demo1
    plant-mujoco/plant-mujoco scenarios/paper.toml --run-id demo1 --out out/mujoco
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

import iceoryx2 as iox2

from . import protocol
from .link import LinkError, WaitMode
from .model import PhysicsOptions
from .records import check_trajectory_columns, load_schema
from .run import ControllerGone, Interrupted, RunConfig, RunError, run, write_outputs
from .scenario import ScenarioError, load


def _parser() -> argparse.ArgumentParser:
    d = PhysicsOptions()
    ap = argparse.ArgumentParser(
        prog="plant-mujoco",
        description=(
            "The grasped object and its 2 to 6 fingertips simulated by MuJoCo, closing the loop "
            "with "
            "rt-loop over the grasp protocol (PROTOCOL.md): publishes a sensor sample each "
            "control period and applies the command that answers it. touching, slipping, slip "
            "events and contact losses come from MuJoCo's contacts."
        ),
        epilog=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("scenario", type=Path, help="scenario file (TOML)")
    ap.add_argument("--run-id", required=True, help="run id shared with rt-loop")
    ap.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep (one period per command) or realtime (deadlines at the control rate)",
    )
    ap.add_argument(
        "--wait",
        choices=[m.value for m in WaitMode],
        default=WaitMode.BUSY_POLL.value,
        help="how to wait for commands",
    )
    ap.add_argument("--out", type=Path, help="folder for trajectory.csv and plant-summary.json")
    ap.add_argument("--peer-timeout-s", type=float, default=10.0)
    ap.add_argument("--cpu", type=int, help="pin the process to this CPU")
    ap.add_argument("--fifo", type=int, default=80, help="SCHED_FIFO priority; 0 for none")
    ap.add_argument("--progress", action="store_true", help="a progress line on stderr")
    ap.add_argument("--label", default="plant-mujoco", help="label of the progress line")
    ap.add_argument("--duration-s", type=float, help="run for this many simulated seconds")
    ap.add_argument("--no-trajectory", action="store_true", help="do not keep the trajectory")
    ap.add_argument("--exit-on-controller-loss", action="store_true")
    ap.add_argument(
        "--controller-loss-timeout-s",
        type=float,
        default=5.0,
        help="seconds to wait for a new controller after a loss; 0: no limit",
    )
    g = ap.add_argument_group("MuJoCo (defaults: plant-mujoco/README.md)")
    g.add_argument("--timestep-s", type=float, default=d.timestep_s)
    g.add_argument("--solref-timeconst-s", type=float, default=d.solref_timeconst_s)
    g.add_argument("--cone", choices=("elliptic", "pyramidal"), default=d.cone)
    g.add_argument("--impratio", type=float, default=d.impratio)
    g.add_argument("--noslip-iterations", type=int, default=d.noslip_iterations)
    g.add_argument("--fingertip-radius-m", type=float, default=d.fingertip_radius_m)
    g.add_argument("--fingertip-mass-kg", type=float, default=d.fingertip_mass_kg)
    return ap


class _Flag:
    """Set by SIGINT or SIGTERM."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def is_set(self) -> bool:
        return self._event.is_set()

    def set(self, *_: object) -> None:
        self._event.set()


def _check_contracts() -> str | None:
    """The ctypes mirror and the record writer against the layouts the Rust tests generate."""
    try:
        problems = protocol.check_layout(protocol.load_layout())
        problems += check_trajectory_columns(load_schema())
    except OSError as e:
        return f"reading the generated layouts: {e}"
    installed = protocol.installed_iceoryx2_version()
    if installed != protocol.ICEORYX2_VERSION:
        problems.append(
            f"iceoryx2 {installed} installed, the protocol needs {protocol.ICEORYX2_VERSION}"
        )
    return "; ".join(problems) if problems else None


def main(argv: Sequence[str] | None = None) -> int:
    stop = _Flag()
    signal.signal(signal.SIGINT, stop.set)
    signal.signal(signal.SIGTERM, stop.set)
    a = _parser().parse_args(argv)
    iox2.set_log_level(iox2.LogLevel.Error)
    problem = _check_contracts()
    if problem:
        print(f"plant-mujoco: error: protocol contract: {problem}", file=sys.stderr)
        return 2
    try:
        s = load(a.scenario)
        if a.duration_s is not None:
            s = s.with_duration(a.duration_s)
    except ScenarioError as e:
        print(f"plant-mujoco: error: {e}", file=sys.stderr)
        return 2
    if s.has_faults:
        print(
            "plant-mujoco: error: the scenario injects faults ([faults] inject), which only "
            "plant-sim implements",
            file=sys.stderr,
        )
        return 2
    if not (a.peer_timeout_s > 0) or not (a.controller_loss_timeout_s >= 0):
        print("plant-mujoco: error: timeouts must be positive", file=sys.stderr)
        return 2
    physics = PhysicsOptions(
        timestep_s=a.timestep_s,
        solref_timeconst_s=a.solref_timeconst_s,
        cone=a.cone,
        impratio=a.impratio,
        noslip_iterations=a.noslip_iterations,
        fingertip_radius_m=a.fingertip_radius_m,
        fingertip_mass_kg=a.fingertip_mass_kg,
    )
    try:
        physics.substeps(s.period_s)
    except ValueError as e:
        print(f"plant-mujoco: error: --timestep-s: {e}", file=sys.stderr)
        return 2
    cfg = RunConfig(
        scenario=s,
        run_id=a.run_id,
        mode=a.mode,
        wait=WaitMode(a.wait),
        out_dir=a.out,
        label=a.label,
        progress=a.progress,
        peer_timeout_s=a.peer_timeout_s,
        cpu=a.cpu,
        fifo=a.fifo if a.fifo > 0 else None,
        record_trajectory=not a.no_trajectory,
        exit_on_controller_loss=a.exit_on_controller_loss,
        controller_loss_timeout_s=a.controller_loss_timeout_s or None,
        physics=physics,
    )
    try:
        outcome = run(cfg, stop)
    except Interrupted as e:
        print(f"plant-mujoco: stopped by signal after {e.cycles} cycles", file=sys.stderr)
        return 130
    except (RunError, LinkError, ControllerGone) as e:
        print(f"plant-mujoco: error: {e}", file=sys.stderr)
        return 3
    if cfg.out_dir is not None:
        try:
            write_outputs(cfg, outcome)
        except (OSError, RunError) as e:
            print(f"plant-mujoco: error: {e}", file=sys.stderr)
            return 1
    c = outcome.plant.counters
    steps = sorted(outcome.step_ns)
    median_us = steps[len(steps) // 2] / 1000 if steps else 0.0
    print(
        f"plant-mujoco: {outcome.cycles} cycles, {outcome.late_commands} late commands, "
        f"{sum(c.slip_events)} slip events, {sum(c.contact_losses)} contact losses; "
        f"MuJoCo period p50 {median_us:.1f} us",
        file=sys.stderr,
    )
    return 0
