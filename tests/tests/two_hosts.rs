//! Controller and plant on two hosts through iceoryx2's Zenoh link tunnel (`scripts/two-hosts`):
//! two network namespaces joined by a veth pair, each with private /dev/shm and /tmp/iceoryx2,
//! made and removed by the script. Needs root and network namespaces: where they cannot be made
//! the script says so and these tests fail (they never skip). Needs the tunnel, grasp-tunnel
//! (`tunnel/`), built by `scripts/tunnel-build`. Built only with the `two-hosts` feature:
//! `bash scripts/test-two-hosts` (the end of `scripts/test`) waits for the tunnel's build and
//! runs these.
//!
//! The figures (round trip, tunnel CPU, outage times) are printed, never asserted: the machine
//! is shared.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common_faults;

use std::path::{Path, PathBuf};
use std::process::Command;

use common_faults::{
    events, paper, plant_summary, real_time_alone, root, rt_report, services_named, Rows, Scratch,
};
use grasp_records::{EndReason, Summary};

/// The target folder of the binaries under test (the script runs them from there).
fn target_dir() -> PathBuf {
    grasp_tests::bin_dir()
        .parent()
        .expect("target folder")
        .to_path_buf()
}

/// Runs `bash scripts/two-hosts ARGS`; panics with its output when it fails.
fn two_hosts(args: &[&str]) {
    let out = Command::new("bash")
        .arg(root().join("scripts/two-hosts"))
        .args(args)
        .env("CARGO_TARGET_DIR", target_dir())
        .env_remove("GRASP_IPC_TOPOLOGY")
        .output()
        .expect("bash");
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(
        out.status.success(),
        "scripts/two-hosts {args:?} failed ({}):\n{stderr}",
        out.status
    );
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The lock-step trajectories of both runs (with and without contact optimization) across the
/// tunnel are byte for byte those of the one-host runs in the same `out` (compared here again,
/// not only by the script).
fn assert_lockstep_identical_to_one_host(out: &Path, what: &str) {
    for run in ["optimized", "unoptimized"] {
        let two = read(&out.join("lockstep").join(run).join("trajectory.csv"));
        let one = read(
            &out.join("one-host/lockstep")
                .join(run)
                .join("trajectory.csv"),
        );
        assert!(two.len() > 1000, "{what}, {run}: {} bytes", two.len());
        assert!(two == one, "{run}: the two-host {what} trajectory differs");
    }
}

#[test]
fn two_hosts_lockstep_is_byte_identical_to_one_host_and_real_time_is_measured() {
    let _cores = real_time_alone();
    let dir = Scratch::new("two-hosts");
    let out = dir.join("paper");
    let scenario = paper();
    two_hosts(&[scenario.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_lockstep_identical_to_one_host(&out, "plant-sim");
    {
        let mode = "lockstep";
        let s: Summary = grasp_records::read_json(&out.join(mode).join("summary.json")).unwrap();
        assert_eq!(s.optimized.cycles, 3000, "{mode}: {s:#?}");
        assert!(s.optimized.latency_us.samples > 0);
        if mode == "lockstep" {
            assert_eq!(s.optimized.contact_losses, 0);
            assert_eq!(s.optimized.late_commands, 0);
        }
        eprintln!(
            "two hosts, {mode}: round trip p50 {:.0} us, p99 {:.0} us, max {:.0} us; late commands {} of {}",
            s.optimized.latency_us.p50,
            s.optimized.latency_us.p99,
            s.optimized.latency_us.max,
            s.optimized.late_commands,
            s.optimized.cycles
        );
        for f in [
            "fig5_states.png",
            "fig9_friction_angles.svg",
            "trajectory.csv",
        ] {
            assert!(out.join(mode).join(f).exists(), "{mode}/{f}");
        }
    }
    // Real time: the plant ran its 3000 periods across the tunnel (the late commands are
    // measured, not asserted).
    let p = plant_summary(&out.join("realtime/optimized/plant-summary.json"));
    assert_eq!(p.cycles, 3000);
    let figures: serde_json::Value =
        serde_json::from_slice(&read(&out.join("two-hosts.json"))).unwrap();
    assert_eq!(
        figures["lockstep_trajectories_identical_to_one_host"],
        serde_json::Value::Bool(true)
    );
    eprintln!("{}", serde_json::to_string_pretty(&figures).unwrap());
    // The runs lived in the hosts' own iceoryx2 domains: none of their services is in this
    // machine's.
    assert!(
        services_named("grasp/th").is_empty(),
        "{:?}",
        services_named("grasp/th")
    );
}

#[test]
fn the_mujoco_plant_across_the_tunnel_is_byte_identical_to_one_host_in_lockstep() {
    let _cores = real_time_alone();
    let dir = Scratch::new("two-hosts-mujoco");
    let out = dir.join("paper");
    let scenario = paper();
    two_hosts(&[
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--plant",
        "mujoco",
    ]);
    let s: Summary = grasp_records::read_json(&out.join("lockstep/summary.json")).unwrap();
    assert_eq!(s.plant, grasp_records::PlantKind::Mujoco, "{s:#?}");
    assert_eq!(s.optimized.cycles, 3000, "{s:#?}");
    assert_lockstep_identical_to_one_host(&out, "MuJoCo");
    let p = plant_summary(&out.join("realtime/optimized/plant-summary.json"));
    assert_eq!(p.cycles, 3000);
}

#[test]
fn the_pil_firmware_and_bridge_across_the_tunnel_are_byte_identical_to_one_host_in_lockstep() {
    let _cores = real_time_alone();
    let dir = Scratch::new("two-hosts-pil");
    // The paper scenario cut to 0.3 s: under QEMU a lock-step period takes 3-7 ms.
    let text = String::from_utf8(read(&paper())).unwrap();
    assert!(text.contains("\nduration_s = 3.0\n"));
    let scenario = dir.join("paper-0.3s.toml");
    std::fs::write(
        &scenario,
        text.replace("\nduration_s = 3.0\n", "\nduration_s = 0.3\n"),
    )
    .unwrap();
    let out = dir.join("run");
    two_hosts(&[
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--controller",
        "mcu",
    ]);
    assert_lockstep_identical_to_one_host(&out, "PIL");
    for run in ["optimized", "unoptimized"] {
        // The firmware answered every period (no hold, no timeout) on both hosts' runs.
        let p = plant_summary(&out.join("lockstep").join(run).join("plant-summary.json"));
        assert_eq!(p.cycles, 300, "{p:#?}");
        assert_eq!(p.command_timeouts, 0, "{p:#?}");
    }
    let figures: serde_json::Value =
        serde_json::from_slice(&read(&out.join("two-hosts.json"))).unwrap();
    assert_eq!(figures["realtime_skipped"], serde_json::Value::Bool(true));
    eprintln!(
        "PIL across the tunnel, lock-step round trip: {}",
        figures["lockstep_round_trip"]
    );
}

/// The control rate of the fault runs: the paper scenario at 250 Hz, not 1 kHz. At 1 kHz the
/// tunnel's discoveries (milliseconds each) make some commands late without any fault, and on
/// this shared 2-core VM under load most of them (see the README, Two hosts): a run whose
/// commands are late without a fault cannot show the hold and the resume of one.
const FAULT_RATE_HZ: &str = "250";

/// One real-time run across the tunnel with fault `kind` 1.5 s in; checks that the plant's
/// command timeout held the last command, rt-loop's watchdog went to the safe hold, both
/// resumed, no contact was lost and the run ended normally.
fn fault_run(kind: &str) {
    let _cores = real_time_alone();
    let dir = Scratch::new(kind);
    let out = dir.join("run");
    let scenario = paper();
    two_hosts(&[
        "fault",
        kind,
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--rate-hz",
        FAULT_RATE_HZ,
    ]);
    let p = plant_summary(&out.join("plant-summary.json"));
    let r = rt_report(&out.join("rt-report.json"));
    assert_eq!(r.end, EndReason::EndOfRun, "{r:#?}");
    assert_eq!(p.contact_losses, 0, "{p:#?}");
    // The plant: a command timeout, the last command held through it, then control again.
    let timeouts = events(&p.events, "command_timeout");
    assert!(!timeouts.is_empty(), "no command timeout: {p:#?}");
    assert!(p.controller.recoveries >= 1, "{p:#?}");
    let rows = Rows::read(&out.join("trajectory.csv"));
    let k0 = usize::try_from(timeouts[0].1).unwrap();
    let back = events(&p.events, "recovered");
    let k1 = back
        .iter()
        .map(|e| usize::try_from(e.1).unwrap())
        .find(|&k| k > k0)
        .unwrap_or_else(|| panic!("no recovery after the timeout: {p:#?}"));
    let held = rows.command(k0);
    for i in k0..k1.min(rows.len()) {
        assert_eq!(rows.command(i), held, "row {i}: the held command changed");
    }
    // rt-loop: stale sensor, safe hold, recovered.
    assert!(r.watchdog.stale_transitions >= 1, "{r:#?}");
    assert!(r.watchdog.recoveries >= 1, "{r:#?}");
    assert!(r.watchdog.heartbeats >= 1, "{r:#?}");
    // The tunnels never took the fault for a peer to refuse (a killed peer is leaving, not
    // silent).
    for log in ["tunnel-a.log", "tunnel-b.log"] {
        let text = String::from_utf8_lossy(&read(&out.join(log))).into_owned();
        assert!(!text.contains("refused"), "{log}:\n{text}");
    }
    // Back on target after the outage.
    let last = rows.row(rows.len() - 1);
    assert!((last.x_m - 0.3345).abs() < 2e-3, "{last:?}");
    eprintln!(
        "{kind}: plant command timeouts {}, held {} periods (rows {k0}..{k1}), longest recovery \
         {:.1} ms, controller losses/returns {}/{}; rt-loop stale {} times, longest {:.1} ms, \
         {} safe-hold heartbeats, plant losses/returns {}/{}; late commands {} of {}",
        p.command_timeouts,
        k1 - k0,
        p.controller.max_recover_ms,
        p.controller.losses,
        p.controller.returns,
        r.watchdog.stale_transitions,
        r.watchdog.max_stale_ms,
        r.watchdog.heartbeats,
        r.plant.losses,
        r.plant.returns,
        p.late_commands,
        p.cycles
    );
}

#[test]
fn tunnel_killed_on_the_controller_host_plant_holds_controller_holds_both_resume() {
    fault_run("tunnel-kill-a");
}

#[test]
fn tunnel_killed_on_the_plant_host_plant_holds_controller_holds_both_resume() {
    fault_run("tunnel-kill-b");
}

#[test]
fn link_cut_for_200_ms_plant_holds_controller_holds_both_resume() {
    fault_run("link-cut");
}

#[test]
fn a_peer_with_another_protocol_version_is_refused_across_the_tunnel() {
    let _cores = real_time_alone();
    let dir = Scratch::new("two-hosts-version");
    let out = dir.join("run");
    let scenario = paper();
    let ours = grasp_ipc::PROTOCOL_VERSION;
    let theirs = ours.wrapping_add(1);
    two_hosts(&[
        "version",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--peer-version",
        &theirs.to_string(),
    ]);
    let log = String::from_utf8_lossy(&read(&out.join("rt-loop.log"))).into_owned();
    let expected =
        format!("protocol version mismatch: this build speaks {ours}, peer sent {theirs}");
    assert!(log.contains(&expected), "expected {expected:?} in:\n{log}");
}

/// The iceoryx2 version the tunnel is built with, from tunnel/Cargo.lock (not from the
/// tunnel: the check must not take the version from what it checks).
fn tunnel_iceoryx2_version() -> String {
    let lock = String::from_utf8(read(&root().join("tunnel/Cargo.lock"))).unwrap();
    let at = lock
        .find("name = \"iceoryx2\"\nversion = \"")
        .expect("iceoryx2 in tunnel/Cargo.lock");
    let rest = &lock[at + "name = \"iceoryx2\"\nversion = \"".len()..];
    rest[..rest.find('"').unwrap()].to_owned()
}

#[test]
fn a_peer_with_another_iceoryx2_version_is_refused_across_the_tunnel_and_bridged_once_replaced() {
    let _cores = real_time_alone();
    let dir = Scratch::new("two-hosts-iceoryx2");
    let out = dir.join("run");
    let scenario = paper();
    let ours = tunnel_iceoryx2_version();
    let theirs = "0.9.0";
    assert_ne!(ours, theirs);
    two_hosts(&[
        "iceoryx2-version",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--peer-iceoryx2",
        theirs,
    ]);
    let text = |f: &str| String::from_utf8_lossy(&read(&out.join(f))).into_owned();
    let (a, b) = (text("tunnel-a.log"), text("tunnel-b.log"));
    // Each side names both versions.
    let refusal = |peer: &str, this: &str| {
        format!("runs iceoryx2 {peer}, this tunnel iceoryx2 {this}: refused, nothing is bridged")
    };
    assert!(a.contains(&refusal(theirs, &ours)), "host a:\n{a}");
    assert!(b.contains(&refusal(&ours, theirs)), "host b:\n{b}");
    // Nothing crossed while refused: host a's tunnel bridged nothing before the peer was
    // replaced, and both ends of the refused run gave up on their peer.
    let refused_at = a.find("refused, nothing is bridged").unwrap();
    let opened_at = a
        .find("opening the link")
        .unwrap_or_else(|| panic!("host a never opened its link again:\n{a}"));
    assert!(opened_at > refused_at, "host a:\n{a}");
    assert!(
        !a[..opened_at].contains("grasp-tunnel: bridging"),
        "host a bridged while refusing:\n{a}"
    );
    // Host b's log holds its hooked run, then its run without the hook.
    assert_eq!(
        b.matches("grasp-tunnel: started").count(),
        2,
        "host b:\n{b}"
    );
    let hooked = &b[..b.rfind("grasp-tunnel: started").unwrap()];
    assert!(
        hooked.contains(&format!("posing as a tunnel built with iceoryx2 {theirs}")),
        "host b:\n{b}"
    );
    assert!(
        !hooked.contains("grasp-tunnel: bridging"),
        "host b bridged while refusing:\n{b}"
    );
    for f in ["refused-rt-loop.log", "refused-plant.log"] {
        let log = text(f);
        assert!(log.contains("peer did not connect"), "{f}:\n{log}");
    }
    // After host b's tunnel came back with this iceoryx2: a real-time second crossed, host a's
    // tunnel never restarted.
    assert_eq!(
        a.matches("grasp-tunnel: started").count(),
        1,
        "host a:\n{a}"
    );
    let p = plant_summary(&out.join("plant-summary.json"));
    assert!(p.cycles >= 900, "{p:#?}");
    assert!(p.latency_us.samples > 0, "{p:#?}");
    let r = rt_report(&out.join("rt-report.json"));
    assert_eq!(r.end, EndReason::EndOfRun, "{r:#?}");
}
