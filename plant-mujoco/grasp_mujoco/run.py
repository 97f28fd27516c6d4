"""The plant process's loop: plant-sim's run loop (plant-sim/src/run.rs) around MuJoCo.

Same protocol behaviour as plant-sim:

* lock-step: send sample ``seq``, wait for the command answering it, step one period on it;
  nothing depends on wall time.
* real time: samples go out on absolute deadlines ``t0 + i T``; a command later than the next
  deadline is late and the previous one is held; ``command_timeout_periods`` late periods in a
  row make a command timeout (hold or release, as the scenario says). The clock starts with the
  controller's answer to sample 0 (start handshake).
* refused commands are counted by reason and never applied; a protocol version mismatch ends
  the run; safe-hold heartbeats keep a real-time run's command timeout from firing.
* a controller that dies (``kill -9``) is found by iceoryx2's node liveness, its stale resources
  are removed, and the plant waits for a new controller on the same services (at most
  ``controller_loss_timeout_s``), then resumes.
* at the end, one sample with END_OF_RUN.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np

from . import protocol as p
from .link import PeerGone, PlantLink, Refused, WaitMode, cleanup_dead_nodes
from .model import PhysicsOptions
from .plant import MujocoPlant
from .records import (
    check_plant_summary,
    load_schema,
    quantiles_us,
    trajectory_row,
    write_json,
    write_trajectory,
)
from .rt import RtGrant, peak_rss_kb, setup
from .scenario import Scenario

LOCKSTEP_SLICE_NS = 100_000_000
"""Slice of the lock-step wait between two liveness checks of the controller."""
POLL_SLEEP_S = 50e-6
POLL_SPIN_NS = 200_000
EVENT_HALF = 1024
"""The event log keeps the first and the last this many events (plant-sim: 2048 in all)."""


class Stop(Protocol):
    """Something that says whether SIGINT or SIGTERM arrived."""

    def is_set(self) -> bool: ...


class RunError(Exception):
    """Why a run failed."""


class ControllerSilent(RunError):
    """The controller did not answer within the peer timeout."""


class ControllerGone(RunError):
    """The controller process died or left, and no new one came in time."""


class Interrupted(RunError):
    """SIGINT or SIGTERM arrived."""

    def __init__(self, cycles: int) -> None:
        super().__init__(f"interrupted after {cycles} cycles")
        self.cycles = cycles


@dataclass
class RunConfig:
    """How a run is set up (the command line, as plant-sim's ``RunConfig``)."""

    scenario: Scenario
    run_id: str
    mode: str = "lockstep"
    wait: WaitMode = WaitMode.BUSY_POLL
    out_dir: Path | None = None
    label: str = "plant-mujoco"
    progress: bool = False
    peer_timeout_s: float = 10.0
    cpu: int | None = None
    fifo: int | None = None
    record_trajectory: bool = True
    exit_on_controller_loss: bool = False
    controller_loss_timeout_s: float | None = 5.0
    physics: PhysicsOptions = field(default_factory=PhysicsOptions)


@dataclass
class EventLog:
    """First and last :data:`EVENT_HALF` events."""

    first: list[dict[str, Any]] = field(default_factory=list)
    last: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=EVENT_HALF))
    total: int = 0

    def push(self, kind: str, seq: int, span_ns: int = 0) -> None:
        e = {"kind": kind, "t_ns": time.monotonic_ns(), "seq": seq, "span_ns": span_ns}
        (self.first if len(self.first) < EVENT_HALF else self.last).append(e)
        self.total += 1

    def to_list(self) -> list[dict[str, Any]]:
        return self.first + list(self.last)


class _Answer:
    __slots__ = ("command",)

    def __init__(self, command: p.CommandSample) -> None:
        self.command = command


def refusal_reasons() -> list[str]:
    """The reasons plant-summary.json counts refused commands by (records/record-schema.json)."""
    keys = load_schema()["plant_summary"]["keys"]["refused_commands"]["keys"]
    return [k for k in keys if k != "total"]


REFUSED = object()
NOTHING = object()


@dataclass
class Peer:
    """The plant's side of the controller connection (plant-sim's ``Peer``)."""

    cfg: RunConfig
    stop: Stop
    latency_ns: list[int]
    lost: bool = False
    lost_since: float = 0.0
    trouble_since_ns: int = 0
    stale: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(refusal_reasons(), 0))
    """Refused commands by reason: the keys of ``RefusedCommands`` but ``total``."""
    hold_commands: int = 0
    heartbeat_holds: int = 0
    ignored_heartbeats: int = 0
    answered: int | None = None
    repeat_answers: int = 0
    heartbeat: p.CommandSample | None = None
    losses: int = 0
    returns: int = 0
    recoveries: int = 0
    max_recover_ns: int = 0
    events: EventLog = field(default_factory=EventLog)

    @property
    def lockstep(self) -> bool:
        return self.cfg.mode == "lockstep"

    def trouble(self) -> None:
        if self.trouble_since_ns == 0:
            self.trouble_since_ns = max(time.monotonic_ns(), 1)

    def lose(self, seq: int, dead: bool) -> None:
        if self.lost:
            return
        if dead:
            cleanup_dead_nodes()
        self.lost = True
        self.lost_since = time.monotonic()
        self.losses += 1
        self.trouble()
        self.events.push("controller_dead" if dead else "controller_left", seq)
        if self.cfg.exit_on_controller_loss:
            raise ControllerGone(f"the controller is gone (sample {seq})")

    def check_back(self, link: PlantLink, seq: int) -> bool:
        if self.lost and link.peer_connected():
            self.lost = False
            self.returns += 1
            self.events.push("controller_back", seq)
            return True
        return False

    def recovered(self, seq: int) -> None:
        if self.trouble_since_ns != 0:
            span = time.monotonic_ns() - self.trouble_since_ns
            self.recoveries += 1
            self.max_recover_ns = max(self.max_recover_ns, span)
            self.trouble_since_ns = 0
            self.events.push("recovered", seq, span)

    def refuse(self, e: p.DecodeError) -> None:
        # A peer of another version or finger count is refused altogether. A bad command is
        # counted by reason and never applied, when plant-summary.json has a count for its
        # reason (``RefusedCommands``, as plant-sim counts); one it has no count for (a bad
        # count or a non-zero unused entry, if the record does not count them) ends the run too.
        if isinstance(e, (p.VersionMismatch, p.CountMismatch)) or e.reason not in self.refused:
            raise RunError(f"rejected command from the controller: {e}")
        self.refused[e.reason] += 1

    def gave_up(self) -> bool:
        t = self.cfg.controller_loss_timeout_s
        return self.lost and t is not None and time.monotonic() - self.lost_since >= t

    def wait(
        self, link: PlantLink, seq: int, sample: p.SensorSample, until_ns: int, sent_ns: int
    ) -> object:
        """Waits until ``until_ns`` for the answer to sample ``seq`` (extended in lock-step
        while the controller is lost; the loss timeout bounds the wait then)."""
        self.heartbeat = None
        event_rt = not self.lockstep and link.wait is WaitMode.EVENT
        while True:
            if self.gave_up():
                raise ControllerGone(f"no controller came back (sample {seq})")
            now = time.monotonic_ns()
            if self.lost and self.lockstep:
                if self.stop.is_set():
                    raise Interrupted(seq)
                until_ns = now + LOCKSTEP_SLICE_NS
            if now >= until_ns:
                return NOTHING
            if self.lost:
                if self.check_back(link, seq):
                    if self.lockstep:
                        # Our history reaches the new controller with this send.
                        try:
                            link.send(sample)
                        except Exception:
                            pass
                        until_ns = time.monotonic_ns() + int(self.cfg.peer_timeout_s * 1e9)
                    continue
                time.sleep(min(until_ns - now, 500_000) / 1e9)
                continue
            try:
                if self.lockstep:
                    c = link.recv_timeout(min(until_ns - now, LOCKSTEP_SLICE_NS) / 1e9)
                elif event_rt:
                    c = link.try_recv()
                    if c is None:
                        if not link.peer_connected():
                            raise PeerGone("the controller left")
                        if time.monotonic_ns() - sent_ns >= POLL_SPIN_NS:
                            time.sleep(min((until_ns - now) / 1e9, POLL_SLEEP_S))
                        continue
                else:
                    c = link.recv_timeout((until_ns - now) / 1e9)
            except PeerGone:
                self.lose(seq, False)
                continue
            except Refused as e:
                self.refuse(e.error)
                if self.lockstep:
                    return REFUSED
                continue
            if c is None:
                if self.lockstep and not link.peer_alive():
                    self.lose(seq, link.peer_connected())
                continue
            hold = bool(c.flags & p.SAFE_HOLD_FLAG)
            if not hold and self.answered == c.seq:
                self.repeat_answers += 1
            if c.seq == seq:
                self.latency_ns.append(max(time.monotonic_ns() - sent_ns, 1))
                self.hold_commands += int(hold)
                self.answered = seq
                return _Answer(c)
            if hold and c.seq < seq and not self.lockstep:
                self.heartbeat_holds += 1
                self.heartbeat = c
            elif hold and c.seq < seq:
                self.ignored_heartbeats += 1
            else:
                self.stale += 1


@dataclass
class Held:
    """The command fields the trajectory keeps (plant-sim's ``CommandFields``)."""

    forces_n: tuple[float, ...] = (0.0,) * (2 * p.MAX_FINGERS)
    equilibrating_n: tuple[float, ...] = (0.0,) * (2 * p.MAX_FINGERS)
    k_n: float = 0.0
    theta_before_rad: tuple[float, ...] = (0.0,) * p.MAX_FINGERS
    theta_rad: tuple[float, ...] = (0.0,) * p.MAX_FINGERS
    grip_status: int = 0
    k_source: int = 0
    force_limited: int = 0

    @staticmethod
    def of(c: p.CommandSample) -> Held:
        return Held(
            tuple(c.forces_n),
            tuple(c.equilibrating_n),
            float(c.k_n),
            tuple(c.theta_before_rad),
            tuple(c.theta_rad),
            int(c.grip_status),
            int(c.k_source),
            int(c.force_limited),
        )


@dataclass
class Outcome:
    """The figures of a run."""

    cycles: int
    late_commands: int
    command_timeouts: int
    deadline_misses: int
    send_errors: int
    latency_ns: list[int]
    lateness_ns: list[int]
    step_ns: list[int]
    peer: Peer
    plant: MujocoPlant
    rows: list[tuple[Any, ...]]
    grant: RtGrant
    max_friction_angle_deg: list[float]
    max_slip_speed_m_s: list[float]
    max_tip_along_face_m: list[float]
    """Largest distance of a touching fingertip from its contact point along the face."""
    max_rotation_rad: float
    """Largest rotation of the object from its initial angle."""


def _sleep_until(deadline_ns: int) -> None:
    left = deadline_ns - time.monotonic_ns()
    if left > 200_000:
        time.sleep((left - 150_000) / 1e9)
    while time.monotonic_ns() < deadline_ns:
        pass


class Sensor:
    """Noise then quantisation, as plant-sim's ``SensorModel`` (numpy's generator, not
    plant-sim's: the noise draws differ, their statistics do not)."""

    def __init__(self, s: Scenario) -> None:
        self.std = s.sensor_noise_std
        self.quantum = s.sensor_quantum
        self.active = any(self.std) or any(self.quantum)
        self.rng = np.random.default_rng(s.seed)

    def measure(self, state: list[float]) -> list[float]:
        if not self.active:
            return state
        out = list(state)
        for i in range(6):
            if self.std[i] > 0.0:
                out[i] += self.std[i] * float(self.rng.standard_normal())
            q = self.quantum[i]
            if q > 0.0:
                out[i] = q * round(out[i] / q)
        return out


def _progress(cfg: RunConfig, seq: int, total: int, last: list[float]) -> None:
    if cfg.progress and seq % 64 == 0 and time.monotonic() - last[0] >= 0.2:
        last[0] = time.monotonic()
        pct = 100.0 * seq / max(total, 1)
        sys.stderr.write(f"\r{cfg.label}: cycle {seq}/{total} ({pct:.0f}%)   ")
        sys.stderr.flush()


def run(cfg: RunConfig, stop: Stop) -> Outcome:
    """Runs the plant side of one run."""
    s = cfg.scenario
    plant = MujocoPlant(s, cfg.physics)
    sensor = Sensor(s)
    cycles = s.cycles
    period = s.period_s
    period_ns = round(period * 1e9)
    timeout_periods = s.command_timeout_periods
    liveness_periods = max(s.liveness_check_periods, 1)
    realtime = cfg.mode == "realtime"
    k = s.n_contacts
    link = PlantLink(cfg.run_id, cfg.wait, k)
    try:
        grant = setup(cfg.cpu, cfg.fifo)
        for r in grant.refusals:
            print(f"plant-mujoco: {r}", file=sys.stderr)
        if not link.wait_for_peer(cfg.peer_timeout_s, stop.is_set):
            raise Interrupted(0)
        latency: list[int] = []
        lateness: list[int] = []
        step_ns: list[int] = []
        peer = Peer(cfg, stop, latency)
        rows: list[tuple[Any, ...]] = []
        late = timeouts = late_run = misses = send_errors = 0
        held = Held()
        touching = [True] * k
        slipping = [False] * k
        angle_max = [0.0] * k
        slip_max = [0.0] * k
        along_max = [0.0] * k
        rotation_max = 0.0
        t0 = time.monotonic_ns() + 5_000_000
        progress_last = [time.monotonic()]
        # No collection pauses inside the loop: everything it makes is freed by reference count.
        gc.collect()
        gc.freeze()
        gc.disable()
        for seq in range(cycles):
            if stop.is_set():
                raise Interrupted(seq)
            deadline = t0 + period_ns * seq
            if realtime:
                _sleep_until(deadline)
                late_by = time.monotonic_ns() - deadline
                lateness.append(max(late_by, 1))
                if late_by >= period_ns:
                    misses += 1
            t_s = seq * period
            state = plant.state()
            sample = p.sensor_sample(
                seq,
                time.monotonic_ns(),
                sensor.measure(state),
                p.contact_flags(touching, slipping),
                link.outgoing_version,
                k,
            )
            if peer.lost:
                peer.check_back(link, seq)
            sent = time.monotonic_ns()
            try:
                link.send(sample)
            except Exception:
                send_errors += 1
            handshake = realtime and seq == 0
            if realtime and not handshake:
                reply = peer.wait(link, seq, sample, deadline + period_ns, sent)
            else:
                until = sent + int(cfg.peer_timeout_s * 1e9)
                reply = peer.wait(link, seq, sample, until, sent)
                answered = isinstance(reply, _Answer) or (reply is REFUSED and not handshake)
                if not answered:
                    if link.peer_alive():
                        raise ControllerSilent(f"the controller did not answer sample {seq}")
                    raise ControllerGone(f"the controller is gone (sample {seq})")
                if handshake:
                    t0 = time.monotonic_ns()
            is_late = False
            if isinstance(reply, _Answer):
                held = Held.of(reply.command)
                late_run = 0
                peer.recovered(seq)
            elif reply is NOTHING and peer.heartbeat is not None:
                held = Held.of(peer.heartbeat)
                peer.heartbeat = None
                late_run = 0
                peer.recovered(seq)
            else:
                is_late = True
                late += 1
                late_run += 1
                if late_run == timeout_periods:
                    timeouts += 1
                    peer.trouble()
                    peer.events.push("command_timeout", seq)
                since = max(late_run - timeout_periods, 0)
                if (
                    realtime
                    and late_run >= timeout_periods
                    and not peer.lost
                    and since % liveness_periods == 0
                    and not link.peer_alive()
                ):
                    peer.lose(seq, link.peer_connected())
                if late_run >= timeout_periods and s.on_command_timeout == "release":
                    held = Held()
            start = time.perf_counter_ns()
            rep = plant.step(list(held.forces_n), period)
            step_ns.append(time.perf_counter_ns() - start)
            touching = rep.touching
            slipping = rep.slipping
            for i in range(k):
                angle_max[i] = max(angle_max[i], rep.max_friction_angle_deg[i])
                slip_max[i] = max(slip_max[i], rep.max_slip_speed_m_s[i])
                if rep.touching[i]:
                    along_max[i] = max(along_max[i], abs(plant.tip_on_face(i)[0]))
            rotation_max = max(rotation_max, abs(plant.state()[4] - s.initial_state[4]))
            if cfg.record_trajectory:
                rows.append(
                    trajectory_row(
                        t_s,
                        state,
                        held.forces_n,
                        held.equilibrating_n,
                        held.k_n,
                        [math.degrees(v) for v in held.theta_before_rad[:k]],
                        [math.degrees(v) for v in held.theta_rad[:k]],
                        held.grip_status,
                        held.k_source,
                        held.force_limited,
                        touching,
                        slipping,
                        rep.applied_n,
                        is_late,
                    )
                )
            _progress(cfg, seq, cycles, progress_last)
        gc.enable()
        if peer.lost:
            raise ControllerGone("the run ended without its controller")
        end = p.sensor_sample(
            cycles, time.monotonic_ns(), plant.state(), p.END_OF_RUN, link.outgoing_version, k
        )
        try:
            link.send(end)
        except Exception:
            send_errors += 1
        if cfg.progress:
            sys.stderr.write(f"\r{cfg.label}: cycle {cycles}/{cycles} done              \n")
        return Outcome(
            cycles=cycles,
            late_commands=late,
            command_timeouts=timeouts,
            deadline_misses=misses,
            send_errors=send_errors,
            latency_ns=latency,
            lateness_ns=lateness,
            step_ns=step_ns,
            peer=peer,
            plant=plant,
            rows=rows,
            grant=grant,
            max_friction_angle_deg=angle_max,
            max_slip_speed_m_s=slip_max,
            max_tip_along_face_m=along_max,
            max_rotation_rad=rotation_max,
        )
    finally:
        gc.enable()
        link.close()


def plant_summary(cfg: RunConfig, o: Outcome) -> dict[str, Any]:
    """plant-summary.json, with the keys of ``grasp_records::PlantSummary``."""
    c = o.plant.counters
    peer = o.peer
    refused = dict(peer.refused)
    refused["total"] = sum(peer.refused.values())
    return {
        "scenario": cfg.scenario.name,
        "mode": cfg.mode,
        "wait": cfg.wait.value,
        "cycles": o.cycles,
        "late_commands": o.late_commands,
        "command_timeouts": o.command_timeouts,
        "stale_commands": peer.stale,
        "slip_events": sum(c.slip_events),
        "contact_losses": sum(c.contact_losses),
        "saturations": sum(c.saturations),
        "latency_us": quantiles_us(o.latency_ns),
        "deadline_misses": o.deadline_misses,
        "faults": {
            "seed": 0,
            "specs": [],
            "injected": {k: 0 for k in ("drop", "nan", "dup", "delay", "freeze", "stuck")},
            "delay_skipped": 0,
        },
        "refused_commands": refused,
        "hold_commands": peer.hold_commands,
        "heartbeat_holds": peer.heartbeat_holds,
        "ignored_heartbeats": peer.ignored_heartbeats,
        "repeat_answers": peer.repeat_answers,
        "controller": {
            "losses": peer.losses,
            "returns": peer.returns,
            "recoveries": peer.recoveries,
            "max_recover_ms": peer.max_recover_ns / 1e6,
        },
        "send_errors": o.send_errors,
        "events": peer.events.to_list(),
        "events_total": peer.events.total,
        "peak_rss_kb": peak_rss_kb(),
        "on_command_timeout": cfg.scenario.on_command_timeout,
        "command_timeout_periods": cfg.scenario.command_timeout_periods,
        "wakeup_lateness_us": quantiles_us(o.lateness_ns),
        "rt": o.grant.record(),
    }


def mujoco_summary(cfg: RunConfig, o: Outcome) -> dict[str, Any]:
    """mujoco.json: what only this plant knows (its physics, its cost, its contacts)."""
    ph = cfg.physics
    c = o.plant.counters
    return {
        "run_id": cfg.run_id,
        "mujoco_version": mujoco.__version__,
        "iceoryx2_version": p.installed_iceoryx2_version(),
        "physics": {k: v for k, v in ph.__dict__.items()},
        "substeps": ph.substeps(cfg.scenario.period_s),
        "step_cost_us": quantiles_us(o.step_ns),
        "round_trip_us": quantiles_us(o.latency_ns),
        "max_friction_angle_deg": o.max_friction_angle_deg,
        "cone_angle_deg": math.degrees(math.atan(cfg.scenario.mu)),
        "max_slip_speed_m_s": o.max_slip_speed_m_s,
        "slip_events": c.slip_events,
        "contact_losses": c.contact_losses,
        "final_tip_depth_mm": [o.plant.tip_on_face(i)[1] * 1e3 for i in range(o.plant.n)],
        "max_tip_along_face_mm": [v * 1e3 for v in o.max_tip_along_face_m],
        "max_rotation_rad": o.max_rotation_rad,
        "radius_times_max_rotation_mm": ph.fingertip_radius_m * o.max_rotation_rad * 1e3,
    }


def write_outputs(cfg: RunConfig, o: Outcome) -> None:
    """Writes trajectory.csv, plant-summary.json (checked against the Rust type) and
    mujoco.json into the output folder."""
    assert cfg.out_dir is not None
    cfg.out_dir.mkdir(parents=True, exist_ok=True)
    if cfg.record_trajectory:
        write_trajectory(cfg.out_dir / "trajectory.csv", o.rows)
    summary = plant_summary(cfg, o)
    problems = check_plant_summary(summary, load_schema())
    if problems:
        raise RunError("plant-summary.json does not fit PlantSummary: " + "; ".join(problems))
    write_json(cfg.out_dir / "plant-summary.json", summary)
    write_json(cfg.out_dir / "mujoco.json", mujoco_summary(cfg, o))
