//! End-to-end: the three-finger scenario (scenarios/tripod.toml) with the real binaries, rt-loop
//! and plant-sim over iceoryx2 in lock-step. The part hangs on springs that pull it down with
//! 9 N at the target; each finger may push with 6 N at most, so no two fingers could hold it.
//! Checked on the plant's own record of every period: the part is held at the target, no
//! contact is lost and none slips, every finger pushes (carries load) within the force limit,
//! and every force stays the friction margin inside its cone.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use grasp_config::Scenario;
use grasp_records::{PlantSummary, TrajectoryRow};
use grasp_tests::{bin, describe, root, services_named, Guard, Scratch};

fn tripod() -> PathBuf {
    root().join("scenarios/tripod.toml")
}

fn paper() -> PathBuf {
    root().join("scenarios/paper.toml")
}

/// rt-loop on `controller`'s scenario and plant-sim on `plant`'s, lock-step, with the plant's
/// output in `out`; both processes' outputs.
fn pair(
    controller: &Path,
    plant: &Path,
    out: &Path,
) -> (std::process::Output, std::process::Output) {
    let id = grasp_ipc::unique_run_id();
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(controller)
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"]);
    let ctl = Guard::spawn("rt-loop", ctl);
    let mut p = Command::new(bin("plant-sim"));
    p.arg(plant)
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"])
        .args(["--peer-timeout-s", "10"])
        .arg("--out")
        .arg(out);
    let p = Guard::spawn("plant-sim", p);
    let po = p.wait(Duration::from_secs(120));
    let co = ctl.wait(Duration::from_secs(30));
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
    (co, po)
}

/// `v` rotated by `phi` (rad).
fn rotate(v: [f64; 2], phi: f64) -> [f64; 2] {
    let (s, c) = phi.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// One finger in one period, as the plant recorded it.
struct FingerLoad {
    /// The contact touched.
    touching: bool,
    /// Normal force of the applied force, N.
    normal_n: f64,
}

/// What the plant recorded of one tripod run: per period, its time and its fingers.
struct Loads {
    periods: Vec<(f64, Vec<FingerLoad>)>,
}

/// Runs the tripod (rt-loop and plant-sim, lock-step) and checks what holds in every run: 3000
/// periods, three fingers in every row, no slip, nothing late or refused, the part at the
/// target, every applied force within the limit and the margin inside its cone.
fn tripod_run(dir: &Path) -> (PlantSummary, Loads) {
    let (c, p) = pair(&tripod(), &tripod(), dir);
    assert!(p.status.success(), "plant-sim: {}", describe(p.status, &p));
    assert!(c.status.success(), "rt-loop: {}", describe(c.status, &c));

    let scenario = Scenario::load(&tripod()).unwrap();
    let limit_n = scenario.grip.max_force_n;
    let cone_minus_margin_deg = scenario.friction.mu.atan().to_degrees() - scenario.grip.margin_deg;
    let target = scenario.run.target;

    let sum: PlantSummary = grasp_records::read_json(&dir.join("plant-summary.json")).unwrap();
    assert_eq!(sum.cycles, 3000);
    assert_eq!(
        (
            sum.slip_events,
            sum.late_commands,
            sum.refused_commands.total
        ),
        (0, 0, 0),
        "{sum:#?}"
    );
    let rows: Vec<TrajectoryRow> =
        grasp_records::read_trajectory(&dir.join("trajectory.csv")).unwrap();
    assert_eq!(rows.len(), 3000);
    let mut periods = Vec::with_capacity(rows.len());
    for r in &rows {
        assert_eq!(r.n_fingers(), 3, "t = {} s", r.t_s);
        assert_eq!(r.inconsistent_finger(), None, "t = {} s", r.t_s);
        let mut fingers = Vec::new();
        for (i, (f, c)) in r.fingers().zip(&scenario.contacts).enumerate() {
            let at = format!("finger {} at t = {} s", i + 1, r.t_s);
            assert!(!f.slipping, "{at}");
            // The force the contact transmitted, split along the normal at the part's angle.
            let n = rotate(c.normal, r.phi_rad);
            let t = [-n[1], n[0]];
            let normal_n = n[0] * f.applied_n[0] + n[1] * f.applied_n[1];
            let tangential_n = t[0] * f.applied_n[0] + t[1] * f.applied_n[1];
            let angle_deg = tangential_n.abs().atan2(normal_n).to_degrees();
            let unused = f.force_n == [0.0, 0.0];
            assert!(
                normal_n <= limit_n + 1e-9,
                "{at}: {normal_n} N > {limit_n} N"
            );
            if f.touching {
                assert!(
                    angle_deg <= cone_minus_margin_deg + 1e-6,
                    "{at}: applied force at {angle_deg} deg"
                );
            }
            if !unused {
                // The controller's own angle of its command, within the margin.
                assert!(
                    f.theta_deg <= cone_minus_margin_deg + 1e-6,
                    "{at}: commanded angle {} deg",
                    f.theta_deg
                );
            }
            fingers.push(FingerLoad {
                touching: f.touching,
                normal_n,
            });
        }
        periods.push((r.t_s, fingers));
    }
    // At the target from 0.5 s on: x and y within 1 mm, phi within 1 mrad.
    for r in rows.iter().filter(|r| r.t_s >= 0.5) {
        let s = r.state();
        assert!(
            (s[0] - target[0]).abs() < 1e-3
                && (s[2] - target[2]).abs() < 1e-3
                && (s[4] - target[4]).abs() < 1e-3,
            "t = {} s: {s:?}",
            r.t_s
        );
    }
    // The bottom finger is at its limit at the end: the load is more than it can carry alone.
    let bottom_n = periods.last().unwrap().1[0].normal_n;
    assert!(
        (bottom_n - limit_n).abs() < 1e-6,
        "bottom finger {bottom_n} N"
    );
    (sum, Loads { periods })
}

#[test]
fn the_tripod_holds_its_part_at_the_target_within_the_force_limit_and_inside_the_margin() {
    let dir = Scratch::new("tripod");
    let (_, loads) = tripod_run(&dir.0);
    // Once the part is lifted off the springs' rest pose (from 0.1 s on), every finger touches
    // and carries load in every period: the side fingers' friction lifts it with the bottom
    // finger at its limit.
    for (t_s, fingers) in loads.periods.iter().filter(|(t, _)| *t >= 0.1) {
        for (i, FingerLoad { touching, normal_n }) in fingers.iter().enumerate() {
            assert!(
                *touching && *normal_n > 0.5,
                "finger {} at t = {t_s} s: {normal_n} N",
                i + 1
            );
        }
    }
}

/// The whole run, the start included: no contact lost, every finger loaded in every period.
/// The scenario's `grip.min_force_n` (0.5 N) is what makes this hold: with no least force the
/// controller left fingers 2 and 3 without any force for 0.012 to 0.051 s, while the bottom
/// finger alone lifted the part, and the plant counted two contacts let go.
#[test]
fn the_tripod_keeps_every_finger_loaded_from_the_first_period_without_losing_a_contact() {
    let dir = Scratch::new("tripod-strict");
    let (sum, loads) = tripod_run(&dir.0);
    assert_eq!(sum.contact_losses, 0, "{sum:#?}");
    for (t_s, fingers) in &loads.periods {
        for (i, FingerLoad { touching, normal_n }) in fingers.iter().enumerate() {
            assert!(
                *touching && *normal_n > 0.0,
                "finger {} at t = {t_s} s: {normal_n} N",
                i + 1
            );
        }
    }
}

#[test]
fn a_controller_of_another_finger_count_is_refused_and_the_plant_does_not_carry_on() {
    let dir = Scratch::new("tripod-mismatch");
    // rt-loop runs the two-finger paper scenario, the plant the three-finger tripod: the
    // controller refuses the plant's first sample, naming both counts.
    let (c, p) = pair(&paper(), &tripod(), &dir.0);
    assert!(!c.status.success(), "rt-loop: {}", describe(c.status, &c));
    let err = String::from_utf8_lossy(&c.stderr);
    assert!(
        err.contains("this side's scenario has 2 contacts, peer sent n_contacts = 3"),
        "{err}"
    );
    assert!(!p.status.success(), "plant-sim: {}", describe(p.status, &p));
}
