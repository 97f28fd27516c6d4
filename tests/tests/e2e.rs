//! End-to-end: the paper scenario with the real binaries (rt-loop, plant-sim, grasp-demo).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::process::Command;
use std::time::Duration;

use grasp_tests::{bin, describe, root, services_named, Guard, Scratch};
use serde_json::Value;

fn paper() -> std::path::PathBuf {
    root().join("scenarios/paper.toml")
}

fn demo(out: &std::path::Path, wait: &str, extra: &[&str]) -> Value {
    let mut cmd = Command::new(bin("grasp-demo"));
    cmd.arg(paper())
        .arg("--out")
        .arg(out)
        .args(["--wait", wait])
        .args(extra);
    let g = Guard::spawn("grasp-demo", cmd);
    let o = g.wait(Duration::from_secs(120));
    assert!(o.status.success(), "{}", describe(o.status, &o));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn paper_scenario_converges_without_losing_a_contact_and_lqr_alone_does_not() {
    let dir = Scratch::new("paper");
    let s = demo(&dir.0, "event", &[]);
    // With contact optimization: settles within 2.5 s (paper: about 2 s), every angle below
    // 90 degrees, no contact lost, no slip.
    let settle = s["settling_time_s"].as_f64().expect("settled");
    assert!(settle <= 2.5, "settling time {settle} s");
    let max_angle = s["max_friction_angle_deg"].as_f64().unwrap();
    assert!(max_angle < 90.0, "{max_angle}");
    assert_eq!(s["contact_losses"], 0);
    assert_eq!(s["slip_events"], 0);
    assert_eq!(s["pulling_periods"], 0);
    // Equal friction angles at the end (the min-max optimum is a crossing).
    let f = &s["final_friction_angles_deg"];
    assert!((f[0].as_f64().unwrap() - f[1].as_f64().unwrap()).abs() < 1e-6);
    let fs = &s["final_state"];
    assert!((fs[0].as_f64().unwrap() - 0.3345).abs() < 1e-3);
    assert!((fs[2].as_f64().unwrap() - 0.4456).abs() < 1e-3);
    // Without it: infeasible angles (above 90 degrees) and lost contacts.
    let u = &s["unoptimized"];
    assert!(u["max_friction_angle_deg"].as_f64().unwrap() > 90.0);
    assert!(u["contact_losses"].as_u64().unwrap() > 0);
    assert!(u["pulling_periods"].as_u64().unwrap() > 0);
    assert!(u["k_n"]["min"] == 0.0 && u["k_n"]["max"] == 0.0);
    // The figures of the paper's Fig. 5-10, PNG and SVG.
    for name in [
        "fig5_states",
        "fig6_equilibrating_forces",
        "fig7_total_forces",
        "fig8_internal_force",
        "fig9_friction_angles",
        "fig10_k",
    ] {
        for ext in ["png", "svg"] {
            let p = dir.0.join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
    for key in ["cycles", "late_commands", "latency_us", "mode"] {
        assert!(!s[key].is_null(), "summary.json lacks {key}");
        assert!(!u[key].is_null(), "unoptimized lacks {key}");
    }
    for q in ["p50", "p99", "p999", "max"] {
        assert!(s["latency_us"][q].as_f64().unwrap() > 0.0);
    }
    assert_eq!(s["cycles"], 3000);
    assert_eq!(s["mode"], "lockstep");
}

#[test]
fn two_lockstep_runs_give_identical_trajectory_files() {
    let a = Scratch::new("lockstep-a");
    let b = Scratch::new("lockstep-b");
    demo(&a.0, "event", &["--no-plots"]);
    demo(&b.0, "busy-poll", &["--no-plots"]);
    for f in ["trajectory.csv", "unoptimized/trajectory.csv"] {
        let x = std::fs::read(a.0.join(f)).unwrap();
        let y = std::fs::read(b.0.join(f)).unwrap();
        assert!(x.len() > 100_000, "{f} is too short");
        assert!(x == y, "{f} differs between two lockstep runs");
    }
}

fn pair(run_id: &str, plant_args: &[&str], ctl_env: Option<(&str, &str)>) -> (Guard, Guard) {
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(paper())
        .args(["--run-id", run_id, "--wait", "event", "--fifo", "0"]);
    if let Some((k, v)) = ctl_env {
        ctl.env(k, v);
    }
    let ctl = Guard::spawn("rt-loop", ctl);
    let mut plant = Command::new(bin("plant-sim"));
    plant
        .arg(paper())
        .args([
            "--run-id",
            run_id,
            "--wait",
            "event",
            "--fifo",
            "0",
            "--peer-timeout-s",
            "10",
        ])
        .args(plant_args);
    (ctl, Guard::spawn("plant-sim", plant))
}

#[test]
fn protocol_version_mismatch_is_refused_by_the_controller() {
    let id = grasp_ipc::unique_run_id();
    // The plant stamps version 2; this rt-loop speaks 1.
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(paper())
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"]);
    let ctl = Guard::spawn("rt-loop", ctl);
    let mut plant = Command::new(bin("plant-sim"));
    plant
        .arg(paper())
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"])
        .env("GRASP_PROTOCOL_VERSION_OVERRIDE", "2");
    let plant = Guard::spawn("plant-sim", plant);
    let c = ctl.wait(Duration::from_secs(30));
    let p = plant.wait(Duration::from_secs(30));
    assert_eq!(c.status.code(), Some(4), "{}", describe(c.status, &c));
    let err = String::from_utf8_lossy(&c.stderr);
    assert!(
        err.contains("protocol version mismatch: this build speaks 1, peer sent 2"),
        "{err}"
    );
    assert!(
        !p.status.success(),
        "the plant must not carry on without its controller"
    );
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

#[test]
fn protocol_version_mismatch_is_refused_by_the_plant() {
    let id = grasp_ipc::unique_run_id();
    let (ctl, plant) = pair(&id, &[], Some(("GRASP_PROTOCOL_VERSION_OVERRIDE", "7")));
    let p = plant.wait(Duration::from_secs(30));
    let c = ctl.wait(Duration::from_secs(30));
    assert!(!p.status.success(), "{}", describe(p.status, &p));
    let err = String::from_utf8_lossy(&p.stderr);
    assert!(
        err.contains("protocol version mismatch: this build speaks 1, peer sent 7"),
        "{err}"
    );
    // The plant never applied a command it could not read.
    assert!(
        String::from_utf8_lossy(&c.stderr).contains("PlantGone"),
        "{}",
        describe(c.status, &c)
    );
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

#[test]
fn sigterm_ends_both_processes_cleanly_and_leaves_no_services() {
    let id = grasp_ipc::unique_run_id();
    // Real time, 3 s: long enough to interrupt in the middle.
    let (ctl, plant) = pair(&id, &["--mode", "realtime"], None);
    std::thread::sleep(Duration::from_millis(800));
    assert!(
        !services_named(&id).is_empty(),
        "the run's services should exist while it runs"
    );
    ctl.signal("TERM");
    let c = ctl.wait(Duration::from_secs(10));
    assert_eq!(c.status.code(), Some(130), "{}", describe(c.status, &c));
    // The plant sees the controller leave and ends with an error status, not a hang.
    let p = plant.wait(Duration::from_secs(10));
    assert!(!p.status.success());
    assert!(
        String::from_utf8_lossy(&p.stderr).contains("controller"),
        "{}",
        describe(p.status, &p)
    );
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

#[test]
fn sigint_to_the_plant_ends_the_controller_too() {
    let id = grasp_ipc::unique_run_id();
    let (ctl, plant) = pair(&id, &["--mode", "realtime"], None);
    std::thread::sleep(Duration::from_millis(800));
    plant.signal("INT");
    let p = plant.wait(Duration::from_secs(10));
    assert_eq!(p.status.code(), Some(130), "{}", describe(p.status, &p));
    let c = ctl.wait(Duration::from_secs(10));
    assert!(c.status.success(), "{}", describe(c.status, &c));
    assert!(String::from_utf8_lossy(&c.stderr).contains("PlantGone"));
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

#[test]
fn a_bad_scenario_file_is_refused_naming_the_field() {
    let dir = Scratch::new("bad-scenario");
    let text = std::fs::read_to_string(paper())
        .unwrap()
        .replace("mu = 1.3", "mu = -1.3");
    let bad = dir.0.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    for exe in ["rt-loop", "plant-sim"] {
        let mut cmd = Command::new(bin(exe));
        cmd.arg(&bad).args(["--run-id", "x"]);
        let o = Guard::spawn(exe, cmd).wait(Duration::from_secs(20));
        assert_eq!(
            o.status.code(),
            Some(2),
            "{exe}: {}",
            describe(o.status, &o)
        );
        assert!(String::from_utf8_lossy(&o.stderr).contains("friction.mu"));
    }
}
