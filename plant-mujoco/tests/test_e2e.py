"""End to end: the real rt-loop binary (and grasp-demo) against the MuJoCo plant process.

Needs the release binaries of the workspace (`cargo build --release --workspace`; their folder
is found as in conftest.bin_dir). Every process is killed when a test fails.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import iceoryx2 as iox2
import pytest
from conftest import PACKAGE, PAPER, ROOT, TRIPOD, rust_bin

from grasp_mujoco import protocol as p
from grasp_mujoco import records
from grasp_mujoco.link import open_event, open_pubsub

LAUNCHER = PACKAGE / "plant-mujoco"
LIMIT_S = 120.0


class Proc:
    """A child process with its output in files, killed at the end of the test."""

    def __init__(self, dir: Path, label: str, argv: list[str], env: dict[str, str]) -> None:
        self.label = label
        self.out: IO[bytes] = open(dir / f"{label}.out", "wb")
        self.err_path = dir / f"{label}.err"
        self.err: IO[bytes] = open(self.err_path, "wb")
        self.p = subprocess.Popen(
            argv, stdout=self.out, stderr=self.err, stdin=subprocess.DEVNULL, env=env
        )

    def running(self) -> bool:
        return self.p.poll() is None

    def kill9(self) -> int:
        t = time.monotonic_ns()
        self.p.send_signal(signal.SIGKILL)
        self.p.wait()
        return t

    def wait(self, timeout_s: float = LIMIT_S) -> int:
        try:
            return self.p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"{self.label} did not exit in {timeout_s} s:\n{self.stderr()}")

    def wait_ok(self, timeout_s: float = LIMIT_S) -> None:
        code = self.wait(timeout_s)
        assert code == 0, f"{self.label} exited with {code}:\n{self.stderr()}"

    def stderr(self) -> str:
        self.err.flush()
        return self.err_path.read_text(errors="replace")[-4000:]

    def close(self) -> None:
        if self.running():
            self.p.kill()
            self.p.wait()
        self.out.close()
        self.err.close()


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.close()


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["GRASP_MUJOCO_PYTHON"] = sys.executable
    e.pop(p.VERSION_OVERRIDE_ENV, None)
    return e


def run_id(name: str) -> str:
    return f"pyt-{name}-{os.getpid()}-{time.monotonic_ns() % 10**9}"


def rt_loop(
    procs: list[Proc], dir: Path, label: str, rid: str, *extra: str, e: dict[str, str] | None = None
) -> Proc:
    argv = [str(rust_bin("rt-loop")), str(PAPER), "--run-id", rid]
    argv += ["--report", str(dir / f"{label}.json"), *extra]
    proc = Proc(dir, label, argv, e or env())
    procs.append(proc)
    return proc


def plant(
    procs: list[Proc],
    dir: Path,
    label: str,
    rid: str,
    *extra: str,
    e: dict[str, str] | None = None,
    scenario: Path = PAPER,
) -> Proc:
    argv = [str(LAUNCHER), str(scenario), "--run-id", rid, "--out", str(dir / label), *extra]
    proc = Proc(dir, label, argv, e or env())
    procs.append(proc)
    return proc


def read_json(path: Path) -> Any:
    with open(path) as f:
        return json.load(f)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def events(log: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [e for e in log if e["kind"] == kind]


def wait_for_node(name: str, timeout_s: float = 20.0) -> None:
    """Waits until an iceoryx2 node of this name is alive (the process opened its link)."""
    until = time.monotonic() + timeout_s
    while time.monotonic() < until:
        for state in iox2.Node.list(iox2.ServiceType.Ipc, iox2.config.global_config()):
            if isinstance(state, iox2.NodeState.Alive):
                details = state._0.details
                if details is not None and details.name.as_str() == name:
                    return
        time.sleep(0.01)
    pytest.fail(f"no node {name} after {timeout_s} s")


def services_named(rid: str) -> list[str]:
    """The iceoryx2 services of a run that are still on this machine."""
    names = []
    for d in iox2.Service.list(iox2.config.global_config(), iox2.ServiceType.Ipc):
        name = d.name().to_string()
        if f"/{rid}/" in name:
            names.append(name)
    return names


def test_grasp_demo_runs_both_runs_against_the_mujoco_plant(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    r = subprocess.run(
        [str(rust_bin("grasp-demo")), str(PAPER), "--plant", "mujoco", "--out", str(out)],
        env={**env(), "GRASP_PLANT_MUJOCO": str(LAUNCHER)},
        capture_output=True,
        text=True,
        timeout=LIMIT_S,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    # grasp-demo read the plant's trajectory.csv and plant-summary.json with the Rust record
    # types to make this summary.
    s = read_json(out / "summary.json")
    assert s["plant"] == "mujoco"
    assert s["controller"] == "host"
    o, u = s["optimized"], s["unoptimized"]
    assert o["policy"] == "min-max" and u["policy"] == "none"
    assert o["cycles"] == u["cycles"] == 3000
    # With contact optimization the grasp holds in MuJoCo: no contact lost, no slip.
    assert o["contact_losses"] == 0
    assert o["slip_events"] == 0
    assert o["settling_time_s"] is not None and o["settling_time_s"] < 0.6
    assert o["max_friction_angle_deg"] < 52.4
    assert abs(o["final_state"][0] - 0.3345) < 1e-3 and abs(o["final_state"][2] - 0.4456) < 1e-3
    # LQR alone makes finger 1 pull: MuJoCo loses that contact.
    assert u["contact_losses"] > 0
    assert u["settling_time_s"] is None
    for f in s["figures"]:
        assert Path(f).exists(), f
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.split(",") == list(records.TRAJECTORY_COLUMNS)
    plant_summary = read_json(out / "optimized" / "plant-summary.json")
    assert records.check_plant_summary(plant_summary, records.load_schema()) == []
    cost = read_json(out / "optimized" / "mujoco.json")["step_cost_us"]
    print(f"MuJoCo plant, one 1 ms period (5 MuJoCo steps): p50 {cost['p50']:.0f} us")


def test_lockstep_runs_are_byte_identical_whatever_the_wait_mode(
    tmp_path: Path, procs: list[Proc]
) -> None:
    texts = []
    for k, wait in enumerate(("busy-poll", "event")):
        rid = run_id(f"repro{k}")
        ctl = rt_loop(procs, tmp_path, f"rt{k}", rid, "--wait", wait)
        pl = plant(procs, tmp_path, f"p{k}", rid, "--duration-s", "0.5", "--wait", wait)
        pl.wait_ok()
        ctl.wait_ok()
        texts.append((tmp_path / f"p{k}" / "trajectory.csv").read_bytes())
    assert texts[0] == texts[1]
    assert len(texts[0].splitlines()) == 501
    # Both processes left cleanly: nothing of the runs is left in shared memory.
    for k in range(2):
        assert services_named(run_id_of(tmp_path, f"p{k}")) == []


def run_id_of(dir: Path, label: str) -> str:
    return str(read_json(dir / label / "mujoco.json")["run_id"])


def test_lockstep_plant_waits_for_a_restarted_controller(tmp_path: Path, procs: list[Proc]) -> None:
    rid = run_id("killctl-ls")
    # 20000 periods: several seconds of wall time, so the kill lands mid-run.
    pl = plant(procs, tmp_path, "p", rid, "--duration-s", "20", "--no-trajectory")
    rt1 = rt_loop(procs, tmp_path, "rt1", rid)
    wait_for_node(f"grasp-plant-{rid}")
    time.sleep(1.0)
    assert pl.running() and rt1.running(), "the run ended before the kill"
    t_kill = rt1.kill9()
    time.sleep(0.3)
    rt2 = rt_loop(procs, tmp_path, "rt2", rid)
    pl.wait_ok()
    rt2.wait_ok()
    s = read_json(tmp_path / "p" / "plant-summary.json")
    assert s["cycles"] == 20000
    dead = events(s["events"], "controller_dead")
    back = events(s["events"], "controller_back")
    assert len(dead) == 1 and len(back) == 1, s["events"]
    assert (dead[0]["t_ns"] - t_kill) / 1e6 < 2000.0
    assert s["contact_losses"] == 0
    assert read_json(tmp_path / "rt2.json")["end"] == "EndOfRun"
    assert services_named(rid) == []


def test_a_real_time_run_keeps_the_rate_and_the_grasp(tmp_path: Path, procs: list[Proc]) -> None:
    rid = run_id("rt")
    ctl = rt_loop(procs, tmp_path, "rt", rid)
    pl = plant(procs, tmp_path, "p", rid, "--mode", "realtime", "--duration-s", "1.5")
    pl.wait_ok()
    ctl.wait_ok()
    s = read_json(tmp_path / "p" / "plant-summary.json")
    assert s["mode"] == "realtime" and s["cycles"] == 1500
    assert s["contact_losses"] == 0
    # Most periods answered in time (a loaded machine makes some late: plant-sim's real-time
    # tests allow half).
    assert s["late_commands"] < 750, s
    last = rows(tmp_path / "p" / "trajectory.csv")[-1]
    assert abs(float(last["x_m"]) - 0.3345) < 2e-3
    rep = read_json(tmp_path / "rt.json")
    assert rep["end"] == "EndOfRun"
    print(
        f"real time 1 kHz: {s['late_commands']} late of 1500, round trip p50 "
        f"{s['latency_us']['p50']:.0f} us, p99 {s['latency_us']['p99']:.0f} us"
    )


def test_controller_killed_mid_run_plant_holds_and_a_restarted_controller_resumes(
    tmp_path: Path, procs: list[Proc]
) -> None:
    rid = run_id("killctl")
    pl = plant(procs, tmp_path, "p", rid, "--mode", "realtime", "--duration-s", "4")
    rt1 = rt_loop(procs, tmp_path, "rt1", rid)
    wait_for_node(f"grasp-plant-{rid}")
    time.sleep(1.8)
    assert pl.running() and rt1.running(), pl.stderr()
    t_kill = rt1.kill9()
    time.sleep(0.5)
    rt2 = rt_loop(procs, tmp_path, "rt2", rid)
    pl.wait_ok()
    rt2.wait_ok()
    s = read_json(tmp_path / "p" / "plant-summary.json")
    assert s["controller"]["losses"] == 1 and s["controller"]["returns"] == 1, s
    # Found dead by iceoryx2's node liveness (not gone: a killed process leaves its ports).
    dead = events(s["events"], "controller_dead")
    back = events(s["events"], "controller_back")
    assert len(dead) == 1 and len(back) == 1, s["events"]
    assert (dead[0]["t_ns"] - t_kill) / 1e6 < 1000.0
    # The actuators held the last command through the outage: no contact lost.
    assert s["contact_losses"] == 0, s
    traj = rows(tmp_path / "p" / "trajectory.csv")
    k_dead, k_back = dead[0]["seq"], back[0]["seq"]
    assert k_back > k_dead + 300
    held = [traj[k_dead][c] for c in ("f1x_n", "f1y_n", "f2x_n", "f2y_n")]
    for i in range(k_dead, k_back):
        assert [traj[i][c] for c in ("f1x_n", "f1y_n", "f2x_n", "f2y_n")] == held, i
    assert abs(float(traj[-1]["x_m"]) - 0.3345) < 2e-3
    assert read_json(tmp_path / "rt2.json")["end"] == "EndOfRun"


def test_plant_killed_mid_run_controller_holds_and_a_restarted_plant_resumes(
    tmp_path: Path, procs: list[Proc]
) -> None:
    rid = run_id("killplant")
    ctl = rt_loop(procs, tmp_path, "rt", rid)
    p1 = plant(procs, tmp_path, "p1", rid, "--mode", "realtime", "--duration-s", "5")
    wait_for_node(f"grasp-plant-{rid}")
    time.sleep(1.5)
    assert p1.running() and ctl.running(), p1.stderr()
    t_kill = p1.kill9()
    time.sleep(0.3)
    assert ctl.running(), "rt-loop must survive the plant"
    p2 = plant(procs, tmp_path, "p2", rid, "--mode", "realtime", "--duration-s", "1.5")
    p2.wait_ok()
    ctl.wait_ok()
    rep = read_json(tmp_path / "rt.json")
    assert rep["end"] == "EndOfRun"
    assert rep["plant"] == {"losses": 1, "returns": 1}, rep["plant"]
    dead = [e for e in rep["events"] if e["kind"] in ("plant_dead", "plant_left")]
    assert len(dead) == 1 and (dead[0]["t_ns"] - t_kill) / 1e6 < 1000.0, rep["events"]
    s = read_json(tmp_path / "p2" / "plant-summary.json")
    assert s["cycles"] == 1500 and s["contact_losses"] == 0, s
    assert s["late_commands"] < 750
    assert abs(float(rows(tmp_path / "p2" / "trajectory.csv")[-1]["x_m"]) - 0.3345) < 2e-3


def test_sigterm_ends_the_plant_cleanly(tmp_path: Path, procs: list[Proc]) -> None:
    rid = run_id("term")
    ctl = rt_loop(procs, tmp_path, "rt", rid, "--wait", "event", "--plant-loss-timeout-s", "1")
    pl = plant(procs, tmp_path, "p", rid, "--duration-s", "60", "--wait", "event")
    wait_for_node(f"grasp-plant-{rid}")
    time.sleep(1.0)
    assert pl.running() and ctl.running(), pl.stderr()
    pl.p.send_signal(signal.SIGTERM)
    assert pl.wait(5.0) == 130, pl.stderr()
    assert "stopped by signal" in pl.stderr()
    ctl.wait_ok()
    assert read_json(tmp_path / "rt.json")["end"] == "PlantGone"
    assert services_named(rid) == []
    # A plant told to stop while it waits for its controller stops too.
    lone_id = run_id("lone")
    lone = plant(procs, tmp_path, "lone", lone_id)
    wait_for_node(f"grasp-plant-{lone_id}")
    lone.p.send_signal(signal.SIGTERM)
    assert lone.wait(5.0) == 130, lone.stderr()


def test_a_plant_of_another_protocol_version_is_refused(tmp_path: Path, procs: list[Proc]) -> None:
    rid = run_id("ver")
    ctl = rt_loop(procs, tmp_path, "rt", rid)
    pl = plant(procs, tmp_path, "p", rid, e={**env(), p.VERSION_OVERRIDE_ENV: "99"})
    assert ctl.wait() == 4, ctl.stderr()
    assert "version" in ctl.stderr()
    pl.close()


def test_a_controller_of_another_protocol_version_is_refused(
    tmp_path: Path, procs: list[Proc]
) -> None:
    rid = run_id("ver2")
    ctl = rt_loop(procs, tmp_path, "rt", rid, e={**env(), p.VERSION_OVERRIDE_ENV: "99"})
    pl = plant(procs, tmp_path, "p", rid)
    assert pl.wait() == 3, pl.stderr()
    assert "protocol version mismatch" in pl.stderr()
    ctl.close()


def test_the_command_line_refuses_what_it_cannot_do(tmp_path: Path) -> None:
    faults = tmp_path / "faults.toml"
    faults.write_text(PAPER.read_text() + '\n[faults]\ninject = ["drop:0.01"]\n')
    for args, code, text in [
        ([str(faults), "--run-id", "x"], 2, "only plant-sim"),
        ([str(PAPER), "--run-id", "x", "--timestep-s", "3e-4"], 2, "multiple"),
        ([str(ROOT / "nope.toml"), "--run-id", "x"], 2, "nope.toml"),
        ([str(PAPER), "--run-id", "a/b", "--peer-timeout-s", "0.1"], 3, "invalid run id"),
    ]:
        r = subprocess.run([str(LAUNCHER), *args], env=env(), capture_output=True, text=True)
        assert r.returncode == code, (args, r.stderr)
        assert text in r.stderr, r.stderr


class ControllerStub:
    """The controller's end of a run's services, opened from Python with the settings of
    ipc/src/link.rs: a controller that answers with whatever command a test makes."""

    def __init__(self, rid: str) -> None:
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(f"grasp-controller-{rid}"))
            .create(iox2.ServiceType.Ipc)
        )
        one = p.Topology.ONE_HOST

        def name(topic: str) -> iox2.ServiceName:
            return iox2.ServiceName.new(f"grasp/{rid}/{topic}")

        sensor = open_pubsub(self.node, name("sensor"), p.SensorSample, p.SENSOR_BUFFER_SIZE, one)
        command = open_pubsub(
            self.node, name("command"), p.CommandSample, p.COMMAND_BUFFER_SIZE, one
        )
        self.services = [sensor, command]
        self.events = [
            open_event(self.node, name(t), one) for t in ("sensor_event", "command_event")
        ]
        self.subscriber = sensor.subscriber_builder().buffer_size(p.SENSOR_BUFFER_SIZE).create()
        self.notifier = (
            self.events[1].notifier_builder().default_event_id(iox2.EventId.new(1)).create()
        )
        self.publisher = command.publisher_builder().max_loaned_samples(1).create()

    def receive(self, timeout_s: float) -> p.SensorSample:
        until = time.monotonic() + timeout_s
        while time.monotonic() < until:
            self.publisher.update_connections()
            sample = self.subscriber.receive()
            if sample is not None:
                value = p.SensorSample.from_buffer_copy(sample.payload().contents)
                sample.delete()
                return value
            time.sleep(0.001)
        pytest.fail(f"no sensor sample within {timeout_s} s")

    def send(self, c: p.CommandSample) -> None:
        self.publisher.loan_uninit().write_payload(c).send()
        self.notifier.notify()

    def close(self) -> None:
        for obj in (self.publisher, self.notifier, self.subscriber, *self.events, *self.services):
            if hasattr(obj, "delete"):
                obj.delete()
        del self.node


def test_a_command_for_another_number_of_fingers_ends_the_run(
    tmp_path: Path, procs: list[Proc]
) -> None:
    rid = run_id("count")
    pl = plant(procs, tmp_path, "p", rid, scenario=TRIPOD)
    stub = ControllerStub(rid)
    try:
        s = stub.receive(30.0)
        # The tripod plant says it has three contacts, all touching at the start.
        assert (s.seq, s.n_contacts, s.header.version) == (0, 3, p.PROTOCOL_VERSION)
        assert s.contact_flags == p.TOUCHING[0] | p.TOUCHING[1] | p.TOUCHING[2]
        c = p.CommandSample()
        c.header.magic, c.header.version, c.header.kind = p.MAGIC, p.PROTOCOL_VERSION, 2
        c.seq = s.seq
        c.n_fingers = 2
        c.forces_n[1] = 1.0
        stub.send(c)
        assert pl.wait(30.0) == 3, pl.stderr()
    finally:
        stub.close()
    err = pl.stderr()
    assert "finger count mismatch" in err and "n_fingers = 2" in err and "3 contacts" in err, err
    assert not (tmp_path / "p" / "plant-summary.json").exists()


def test_under_the_tunnel_topology_both_sides_open_the_same_services(
    tmp_path: Path, procs: list[Proc]
) -> None:
    # iceoryx2 refuses to open a service that admits fewer ports than the opener asks for, so
    # each side starts first once: a plant asking for more than rt-loop created, or the other
    # way round, fails at open.
    tunnel = {**env(), p.TOPOLOGY_ENV: "tunnel"}
    for first in ("rt-loop", "plant"):
        rid = run_id(f"tunnel-{first}")
        if first == "rt-loop":
            ctl = rt_loop(procs, tmp_path, f"rt-{first}", rid, e=tunnel)
            wait_for_node(f"grasp-controller-{rid}")
            pl = plant(procs, tmp_path, f"p-{first}", rid, "--duration-s", "0.2", e=tunnel)
        else:
            pl = plant(procs, tmp_path, f"p-{first}", rid, "--duration-s", "0.2", e=tunnel)
            wait_for_node(f"grasp-plant-{rid}")
            ctl = rt_loop(procs, tmp_path, f"rt-{first}", rid, e=tunnel)
        pl.wait_ok()
        ctl.wait_ok()
        assert read_json(tmp_path / f"p-{first}" / "plant-summary.json")["cycles"] == 200
        assert read_json(tmp_path / f"rt-{first}.json")["end"] == "EndOfRun"
    # Without the variable on the plant's side, a tunnel rt-loop's services admit what the
    # plant asks for, but a tunnel plant cannot open a one-host rt-loop's.
    rid = run_id("tunnel-mixed")
    ctl = rt_loop(procs, tmp_path, "rt-mixed", rid)
    wait_for_node(f"grasp-controller-{rid}")
    pl = plant(procs, tmp_path, "p-mixed", rid, e=tunnel)
    assert pl.wait(30.0) != 0
    assert "DoesNotSupportRequestedAmountOfPublishers" in pl.stderr(), pl.stderr()
    assert "the tunnel topology of GRASP_IPC_TOPOLOGY" in pl.stderr(), pl.stderr()
    ctl.close()


def test_rt_loop_refuses_a_plant_with_another_number_of_contacts(
    tmp_path: Path, procs: list[Proc]
) -> None:
    rid = run_id("count-rt")
    ctl = rt_loop(procs, tmp_path, "rt", rid)
    pl = plant(procs, tmp_path, "p", rid, "--controller-loss-timeout-s", "1", scenario=TRIPOD)
    code = ctl.wait()
    err = ctl.stderr()
    assert code == 4, err
    assert "finger count mismatch" in err and "2 contacts" in err and "n_contacts = 3" in err, err
    assert pl.wait() != 0


def test_grasp_demo_runs_the_tripod_against_the_mujoco_plant(tmp_path: Path) -> None:
    out = tmp_path / "tripod"
    r = subprocess.run(
        [str(rust_bin("grasp-demo")), str(TRIPOD), "--plant", "mujoco", "--out", str(out)],
        env={**env(), "GRASP_PLANT_MUJOCO": str(LAUNCHER)},
        capture_output=True,
        text=True,
        timeout=LIMIT_S,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    s = read_json(out / "summary.json")
    assert s["plant"] == "mujoco"
    o = s["optimized"]
    assert o["policy"] == "least-squeeze" and o["cycles"] == 3000
    # Three fingers lift the part 0.1 m against the 9 N spring force and hold it there.
    assert o["settling_time_s"] is not None and o["settling_time_s"] < 0.5
    x, _, y, _, phi, _ = o["final_state"]
    assert abs(x) < 1e-3 and abs(y - 0.1) < 1e-3 and abs(phi) < 1e-2
    assert o["pulling_periods"] == 0
    cone = 26.565
    assert [round(a, 2) for a in o["final_friction_angles_deg"][1:]] == [round(cone - 2.0, 2)] * 2
    rows_ = rows(out / "optimized" / "trajectory.csv")
    # Finger 1 pushes up all along; once the part has settled, all three touch and none slips.
    assert all(row["touching1"] == "1" and row["slipping1"] == "0" for row in rows_)
    held = [row for row in rows_ if float(row["t_s"]) >= 0.2]
    for i in (1, 2, 3):
        assert all(row[f"touching{i}"] == "1" and row[f"slipping{i}"] == "0" for row in held), i
    # Finger 3's columns are filled, those of fingers 4 to 6 empty.
    assert all(rows_[-1][c] != "" for c in records.TRAJECTORY_COLUMNS[32:42])
    assert all(rows_[-1][c] == "" for c in records.TRAJECTORY_COLUMNS[42:])
    m = read_json(out / "optimized" / "mujoco.json")
    assert len(m["contact_losses"]) == 3 and m["contact_losses"][0] == 0
    # LQR alone (equilibrating forces only) cannot hold the part: it sinks.
    assert abs(s["unoptimized"]["final_state"][2] - 0.1) > 0.01
    for f in s["figures"]:
        assert Path(f).exists(), f
