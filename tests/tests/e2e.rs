//! End-to-end: the paper scenario with the real binaries (rt-loop, plant-sim, grasp-demo).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::process::Command;
use std::time::Duration;

use grasp_config::TimingMode;
use grasp_core::policy::GripPolicy;
use grasp_records::{ControllerKind, Summary};
use grasp_tests::{bin, describe, root, services_named, Guard, Scratch};

fn paper() -> std::path::PathBuf {
    root().join("scenarios/paper.toml")
}

fn demo(out: &std::path::Path, wait: &str, extra: &[&str]) -> Summary {
    demo_of(&paper(), out, wait, extra)
}

fn demo_of(
    scenario: &std::path::Path,
    out: &std::path::Path,
    wait: &str,
    extra: &[&str],
) -> Summary {
    let mut cmd = Command::new(bin("grasp-demo"));
    cmd.arg(scenario)
        .arg("--out")
        .arg(out)
        .args(["--wait", wait])
        .args(extra);
    let g = Guard::spawn("grasp-demo", cmd);
    let o = g.wait(Duration::from_secs(120));
    assert!(o.status.success(), "{}", describe(o.status, &o));
    grasp_records::read_json(&out.join("summary.json")).unwrap()
}

#[test]
fn paper_scenario_converges_without_losing_a_contact_and_lqr_alone_does_not() {
    let dir = Scratch::new("paper");
    let sum = demo(&dir.0, "event", &[]);
    let (s, u) = (&sum.optimized, &sum.unoptimized);
    // With contact optimization: settles within 2.5 s (paper: about 2 s), every angle below
    // 90 degrees, no contact lost, no slip.
    let settle = s.settling_time_s.expect("settled");
    assert!(settle <= 2.5, "settling time {settle} s");
    assert!(s.max_friction_angle_deg < 90.0, "{s:#?}");
    assert_eq!(
        (s.contact_losses, s.slip_events, s.pulling_periods),
        (0, 0, 0)
    );
    // Equal friction angles at the end (the min-max optimum is a crossing).
    let f = &s.final_friction_angles_deg;
    assert!((f[0] - f[1]).abs() < 1e-6, "{f:?}");
    assert!((s.final_state[0] - 0.3345).abs() < 1e-3);
    assert!((s.final_state[2] - 0.4456).abs() < 1e-3);
    // Without it: infeasible angles (above 90 degrees) and lost contacts.
    assert!(u.max_friction_angle_deg > 90.0);
    assert!(u.contact_losses > 0);
    assert!(u.pulling_periods > 0);
    assert!(u.k_n.min == 0.0 && u.k_n.max == 0.0);
    assert_eq!(u.policy, GripPolicy::None);
    assert_eq!(s.policy, GripPolicy::MinMax);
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
            assert!(sum.figures.contains(&p), "{} not listed", p.display());
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
    assert_eq!((s.cycles, u.cycles), (3000, 3000));
    assert_eq!(s.latency_us.samples, 3000);
    assert_eq!(s.mode, TimingMode::Lockstep);
    assert_eq!(sum.controller, ControllerKind::Host);
    assert!(sum.gains.exists(), "{}", sum.gains.display());
}

/// The figures README.md states for `bash scripts/main-job` (lock-step, identical on every
/// run), to the digits it prints them with. A change that moves one of them fails here: update
/// the README's table with it.
#[test]
fn the_readme_figures_of_the_lockstep_paper_run_are_those_of_the_code() {
    let dir = Scratch::new("golden");
    let sum = demo(&dir.0, "busy-poll", &["--no-plots"]);
    let (s, u) = (&sum.optimized, &sum.unoptimized);
    let r = |v: f64, digits: i32| (v * 10f64.powi(digits)).round() / 10f64.powi(digits);
    assert_eq!(s.settling_time_s.map(|t| r(t, 3)), Some(0.422), "{s:#?}");
    assert_eq!(r(s.max_friction_angle_deg, 2), 50.74);
    let angles: Vec<f64> = s
        .final_friction_angles_deg
        .iter()
        .map(|a| r(*a, 2))
        .collect();
    assert_eq!(angles, [42.08, 42.08]);
    assert_eq!(r(s.k_n.min, 2), -3.65);
    assert_eq!(r(s.k_n.r#final, 2), -3.64);
    assert_eq!((s.slip_events, s.contact_losses), (0, 0));
    assert_eq!(u.settling_time_s, None, "{u:#?}");
    assert_eq!(r(u.max_friction_angle_deg, 2), 99.47);
    assert_eq!(u.pulling_periods, 2870);
    assert_eq!((u.slip_events, u.contact_losses), (130, 2));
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
    // The plant stamps version 1 (a peer of the two-finger protocol); this rt-loop speaks 2.
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(paper())
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"]);
    let ctl = Guard::spawn("rt-loop", ctl);
    let mut plant = Command::new(bin("plant-sim"));
    plant
        .arg(paper())
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"])
        .env("GRASP_PROTOCOL_VERSION_OVERRIDE", "1");
    let plant = Guard::spawn("plant-sim", plant);
    assert_controller_refused_the_plant(
        ctl,
        plant,
        &id,
        "protocol version mismatch: this build speaks 2, peer sent 1",
    );
}

/// rt-loop refused the plant's samples (exit 4, `expected` in its stderr), the plant did not
/// carry on without it, and no service of the run is left behind.
fn assert_controller_refused_the_plant(ctl: Guard, plant: Guard, id: &str, expected: &str) {
    let c = ctl.wait(Duration::from_secs(30));
    let p = plant.wait(Duration::from_secs(30));
    assert_eq!(c.status.code(), Some(4), "{}", describe(c.status, &c));
    let err = String::from_utf8_lossy(&c.stderr);
    assert!(err.contains(expected), "expected {expected:?} in: {err}");
    assert!(
        !p.status.success(),
        "the plant must not carry on without its controller"
    );
    assert!(
        services_named(id).is_empty(),
        "stale services: {:?}",
        services_named(id)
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
        err.contains("protocol version mismatch: this build speaks 2, peer sent 7"),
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

#[test]
fn a_plant_with_another_number_of_contacts_is_refused_by_the_controller_naming_both() {
    // rt-loop runs the three-finger tripod, plant-sim the two-finger paper scenario: rt-loop
    // refuses the plant's first sample as it refuses another protocol version (exit 4), and
    // never sends a command.
    let id = grasp_ipc::unique_run_id();
    let tripod = root().join("scenarios/tripod.toml");
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(&tripod).args([
        "--run-id", &id, "--wait", "event", "--fifo", "0", "--mode", "lockstep",
    ]);
    let ctl = Guard::spawn("rt-loop", ctl);
    let mut plant = Command::new(bin("plant-sim"));
    plant.arg(paper()).args([
        "--run-id", &id, "--wait", "event", "--fifo", "0", "--mode", "lockstep",
    ]);
    let plant = Guard::spawn("plant-sim", plant);
    assert_controller_refused_the_plant(
        ctl,
        plant,
        &id,
        "refusing the plant's samples: finger count mismatch: this side's scenario has 3 \
         contacts, peer sent n_contacts = 2",
    );
}

/// rt-loop's one line on stderr and its exit status, for a start that must be refused.
fn refused_start(args: &[&std::ffi::OsStr]) -> String {
    let mut cmd = Command::new(bin("rt-loop"));
    cmd.args(args).args(["--run-id", "never-started"]);
    let o = Guard::spawn("rt-loop", cmd).wait(Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2), "{}", describe(o.status, &o));
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn rt_loop_refuses_a_missing_or_stale_gain_table_naming_the_command_to_run() {
    let dir = Scratch::new("gains");
    // No table is compiled in for the antipodal scenario, and no gains file is given.
    let anti = root().join("scenarios/antipodal.toml");
    let err = refused_start(&[anti.as_os_str()]);
    assert!(
        err.contains("no gain table for scenario 'antipodal'"),
        "{err}"
    );
    assert!(err.contains("grasp-design gains"), "{err}");
    // A gains file made for the paper scenario, then the scenario's mass changes: stale.
    let gains = dir.0.join("paper.gains.json");
    let st = Command::new(bin("grasp-design"))
        .arg("gains")
        .arg(paper())
        .arg("--out")
        .arg(&gains)
        .status()
        .unwrap();
    assert!(st.success());
    let heavier = dir.0.join("heavier.toml");
    let text = std::fs::read_to_string(paper()).unwrap();
    std::fs::write(&heavier, text.replace("mass_kg = 0.05", "mass_kg = 0.06")).unwrap();
    let err = refused_start(&[heavier.as_os_str(), "--gains".as_ref(), gains.as_os_str()]);
    assert!(err.contains("is stale"), "{err}");
    assert!(
        err.contains(&format!(
            "grasp-design gains {} --out {}",
            heavier.display(),
            gains.display()
        )),
        "{err}"
    );
    // The compiled-in paper table is stale for the heavier scenario too (same name).
    let err = refused_start(&[heavier.as_os_str()]);
    assert!(err.contains("compiled-in table 'paper' is stale"), "{err}");
    // A different target does not enter the gain: the same gains file is accepted, and the
    // start then fails only for want of a plant (exit 3, not 2).
    let moved = dir.0.join("moved.toml");
    std::fs::write(&moved, text.replace("0.3345, 0.0, 0.4456", "0.3, 0.0, 0.4")).unwrap();
    let mut cmd = Command::new(bin("rt-loop"));
    cmd.arg(&moved).arg("--gains").arg(&gains).args([
        "--run-id",
        &grasp_ipc::unique_run_id(),
        "--peer-timeout-s",
        "0.2",
        "--fifo",
        "0",
    ]);
    let o = Guard::spawn("rt-loop", cmd).wait(Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(3), "{}", describe(o.status, &o));
    // A malformed gains file is refused with the command that writes it again.
    std::fs::write(&gains, "{\"format\": 1}").unwrap();
    let err = refused_start(&[paper().as_os_str(), "--gains".as_ref(), gains.as_os_str()]);
    assert!(
        err.contains("missing field") && err.contains("to write it again"),
        "{err}"
    );
}

/// The second scenario: an antipodal pinch, where the exact min-max is unbounded. The default
/// policy, the least squeeze, holds the object with every friction angle at or inside the
/// margin; LQR alone makes the fingers pull.
#[test]
fn antipodal_scenario_runs_the_least_squeeze_end_to_end() {
    let dir = Scratch::new("antipodal");
    let anti = root().join("scenarios/antipodal.toml");
    let sum = demo_of(&anti, &dir.0, "busy-poll", &[]);
    let (s, u) = (&sum.optimized, &sum.unoptimized);
    assert_eq!(s.policy, GripPolicy::LeastSqueeze);
    let cone_minus_margin = 1.3f64.atan().to_degrees() - 10.0;
    assert!(
        s.max_friction_angle_deg <= cone_minus_margin + 1e-9,
        "{} > {cone_minus_margin}",
        s.max_friction_angle_deg
    );
    assert_eq!(
        (s.contact_losses, s.slip_events, s.pulling_periods),
        (0, 0, 0)
    );
    assert!(s.settling_time_s.is_some(), "{s:#?}");
    // A squeeze is needed: the holding force has a large part across the contact line.
    assert!(s.k_n.r#final < -1.0, "{s:#?}");
    assert!(u.pulling_periods > 0, "{u:#?}");
    assert_eq!(sum.figures.len(), 12);
}

#[test]
fn the_pil_bridge_refuses_a_scenario_of_other_than_two_fingers_at_start() {
    // The processor-in-the-loop firmware runs the two-finger controller: grasp-bridge refuses
    // the tripod before it opens anything (no firmware, no link needed).
    let mut cmd = Command::new(bin("grasp-bridge"));
    cmd.arg(root().join("scenarios/tripod.toml")).args([
        "--run-id",
        "never-started",
        "--serial",
        "/nonexistent/grasp-bridge.sock",
    ]);
    let o = Guard::spawn("grasp-bridge", cmd).wait(Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2), "{}", describe(o.status, &o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(
            "contacts: scenario 'tripod' has 3 contacts; the processor-in-the-loop firmware runs \
             two fingers"
        ),
        "{err}"
    );
}
