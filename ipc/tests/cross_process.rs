//! Tests across two processes: this test binary re-runs itself as a child (`child_entry`)
//! with environment variables that tell the child what to do. Without them `child_entry` is a
//! no-op, so a normal `cargo test` run passes it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use grasp_ipc::{
    cleanup_dead_nodes, unique_run_id, CommandSample, ControllerLink, DecodeError, LinkError,
    PlantLink, SensorSample, WaitMode, PROTOCOL_VERSION, TOPOLOGY_ENV, VERSION_OVERRIDE_ENV,
};

const CHILD_ROLE_ENV: &str = "GRASP_IPC_TEST_CHILD_ROLE";
const CHILD_RUN_ENV: &str = "GRASP_IPC_TEST_CHILD_RUN_ID";
const WAIT: Duration = Duration::from_secs(20);

fn spawn_child(role: &str, run_id: &str, version_override: Option<&str>) -> Child {
    spawn_child_with(role, run_id, version_override, None)
}

fn spawn_child_with(
    role: &str,
    run_id: &str,
    version_override: Option<&str>,
    topology: Option<&str>,
) -> Child {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    if let Some(t) = topology {
        cmd.env(TOPOLOGY_ENV, t);
    } else {
        cmd.env_remove(TOPOLOGY_ENV);
    }
    cmd.args(["--exact", "child_entry", "--nocapture", "--test-threads=1"])
        .env(CHILD_ROLE_ENV, role)
        .env(CHILD_RUN_ENV, run_id)
        .env_remove(VERSION_OVERRIDE_ENV)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(v) = version_override {
        cmd.env(VERSION_OVERRIDE_ENV, v);
    }
    cmd.spawn().unwrap()
}

/// The child side (plant). Does nothing unless started by one of the tests below.
#[test]
fn child_entry() {
    let (Ok(role), Ok(run_id)) = (std::env::var(CHILD_ROLE_ENV), std::env::var(CHILD_RUN_ENV))
    else {
        return;
    };
    if role == "ports" {
        // Opens the plant side, then tries to add writer ports next to it, as a tunnel does.
        let _link = PlantLink::open(&run_id, WaitMode::BusyPoll).unwrap();
        let node = iceoryx2::prelude::NodeBuilder::new()
            .create::<iceoryx2::prelude::ipc::Service>()
            .unwrap();
        let name = iceoryx2::prelude::ServiceName::new(&format!("grasp/{run_id}/sensor")).unwrap();
        let service = node
            .service_builder(&name)
            .publish_subscribe::<SensorSample>()
            .open()
            .unwrap();
        let second = service.publisher_builder().create();
        let third = service.publisher_builder().create();
        println!(
            "child: second writer {}, third writer {}",
            second.is_ok(),
            third.is_ok()
        );
        return;
    }
    let mut link = PlantLink::open(&run_id, WaitMode::BusyPoll).unwrap();
    match role.as_str() {
        "version" => {
            // GRASP_PROTOCOL_VERSION_OVERRIDE=1 was read once, at open(): a version-1 peer.
            assert_eq!(link.outgoing_version(), 1);
            link.wait_for_peer(WAIT).unwrap();
            link.send(SensorSample::new(0, 0, [0.0; 6], 0, 2)).unwrap();
            // The controller rejects our sample but answers anyway; its version-2 command
            // is accepted here (this build still speaks PROTOCOL_VERSION).
            let cmd = link.recv_timeout(WAIT).unwrap().expect("command");
            assert_eq!(cmd.header.version, PROTOCOL_VERSION);
            println!("child: command accepted");
        }
        "linger" => {
            link.wait_for_peer(WAIT).unwrap();
            link.send(SensorSample::new(0, 0, [0.0; 6], 0, 2)).unwrap();
            println!("child: sent, waiting to be killed");
            std::thread::sleep(Duration::from_secs(120));
        }
        other => panic!("unknown child role {other}"),
    }
}

#[test]
fn version_override_is_refused_by_the_peer() {
    let run = unique_run_id();
    let mut link = ControllerLink::open(&run, WaitMode::Event).unwrap();
    let child = spawn_child("version", &run, Some("1"));
    link.wait_for_peer(WAIT).unwrap();

    let err = link.recv_timeout(WAIT).unwrap_err();
    assert_eq!(
        err,
        LinkError::Decode(DecodeError::VersionMismatch {
            expected: 2,
            found: 1
        })
    );
    let text = err.to_string();
    eprintln!("controller: {text}");
    assert!(text.contains("protocol version mismatch: this build speaks 2, peer sent 1"));

    link.send(CommandSample::new(0, 2)).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "child failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn invalid_version_override_is_refused_at_open() {
    let run = unique_run_id();
    let mut child = spawn_child("version", &run, Some("two"));
    let deadline = Instant::now() + WAIT;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "child did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    let out = child.wait_with_output().unwrap();
    assert!(!status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("InvalidVersionOverride"),
        "unexpected child output: {stderr}"
    );
}

fn child_output(mut child: Child) -> (bool, String, String) {
    let deadline = Instant::now() + WAIT;
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "child did not exit");
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn invalid_topology_is_refused_at_open_naming_the_variable() {
    let run = unique_run_id();
    let (ok, _, stderr) = child_output(spawn_child_with("version", &run, None, Some("sideways")));
    assert!(!ok);
    assert!(
        stderr.contains("InvalidTopology") && stderr.contains("sideways"),
        "unexpected child output: {stderr}"
    );
}

/// One host: a second writer on a running service is refused. Tunnel: the tunnel's writer is
/// admitted next to the local process's, a third is refused.
#[test]
fn the_topology_sets_how_many_writers_a_service_admits() {
    for (topology, expected) in [
        (None, "second writer false, third writer false"),
        (Some("one-host"), "second writer false, third writer false"),
        (Some("tunnel"), "second writer true, third writer false"),
    ] {
        let run = unique_run_id();
        let (ok, stdout, stderr) = child_output(spawn_child_with("ports", &run, None, topology));
        assert!(ok, "{topology:?}: {stderr}");
        assert!(stdout.contains(expected), "{topology:?}: {stdout}");
    }
}

/// A peer killed with SIGKILL leaves a dead node: `peer_alive` notices it, the dead-node
/// cleanup removes its stale ports, and the survivor then sees `PeerGone`.
#[test]
fn killed_peer_is_detected_and_cleaned_up() {
    let run = unique_run_id();
    let mut link = ControllerLink::open(&run, WaitMode::Event).unwrap();
    let mut child = spawn_child("linger", &run, None);
    link.wait_for_peer(WAIT).unwrap();
    let s = link.recv_timeout(WAIT).unwrap().expect("sensor sample");
    assert_eq!(s.seq, 0);
    assert!(link.peer_alive());

    child.kill().unwrap(); // SIGKILL: no destructor runs in the child
    child.wait().unwrap();

    // Dead (or already cleaned up by some other process creating a node meanwhile).
    assert!(!link.peer_alive());
    let cleaned = cleanup_dead_nodes();
    eprintln!("cleanup_dead_nodes removed {cleaned} node(s)");
    assert!(
        !link.peer_connected(),
        "stale ports of the dead peer remain"
    );
    assert_eq!(
        link.recv_timeout(Duration::from_secs(1)),
        Err(LinkError::PeerGone)
    );
}
