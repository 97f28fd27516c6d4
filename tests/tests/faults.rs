//! Faults and bad input, end to end with the real binaries: injected sensor faults, refused
//! commands, the command timeout, the sensor watchdog, and kill -9 of either process with a
//! restarted peer reconnecting (no manual clean-up of /dev/shm or /tmp/iceoryx2).
//!
//! Real-time runs use the event wait mode (no busy core), generous time limits, unique run ids,
//! and every child is killed when a test fails. The measured detection and recovery times are
//! printed (`cargo test -- --nocapture`) and bounded loosely; RELIABILITY.md has the numbers.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common_faults;

use std::thread;
use std::time::{Duration, Instant};

use common_faults::{
    events, lockstep_shared, now_ns, paper, plant_args, plant_summary, real_time_alone, rt_args,
    rt_report, services_named, Proc, Rows, Scratch,
};
use grasp_config::TimeoutAction;
use grasp_core::controller::Controller;
use grasp_core::gains::PAPER;
use grasp_ipc::SAFE_HOLD_FLAG;
use grasp_ipc::{
    unique_run_id, CommandSample, ControllerLink, PlantLink, SensorSample, WaitMode, END_OF_RUN,
    KIND_COMMAND,
};
use grasp_records::{EndReason, EventRecord, PlantSummary, RejectCounts, RtReport};

const LIMIT: Duration = Duration::from_secs(60);
const MS: f64 = 1e6;

fn ms(ns: u64) -> f64 {
    ns as f64 / MS
}

/// The loss events of `who` ("plant" or "controller"): found dead by its node liveness, or
/// gone from the services because another process's open() cleaned the dead node up first.
fn lost(report: &[EventRecord], who: &str) -> Vec<(u64, u64, u64)> {
    let mut v = events(report, &format!("{who}_dead"));
    v.extend(events(report, &format!("{who}_left")));
    v
}

// ------------------------------------------------------------------ injected faults, lock-step

fn lockstep_with_faults(dir: &Scratch, label: &str) -> (RtReport, PlantSummary) {
    let id = unique_run_id();
    let out = dir.join(label);
    let report = dir.join(&format!("{label}-rt.json"));
    let mut rt = Proc::start(
        dir,
        &format!("{label}-rt"),
        "rt-loop",
        &rt_args(&paper(), &id, &report, &["--mode", "lockstep"]),
    );
    let faults = [
        "drop:0.01",
        "nan:0.01",
        "dup:0.01",
        "delay:0.01:2",
        "freeze:1.0-1.2",
        "stuck:2.0-2.1",
    ];
    let mut extra = vec!["--fault-seed", "11"];
    for f in &faults {
        extra.push("--fault");
        extra.push(f);
    }
    let mut plant = Proc::start(
        dir,
        &format!("{label}-plant"),
        "plant-sim",
        &plant_args(&paper(), &id, &out, &extra),
    );
    plant.wait_ok(LIMIT);
    rt.wait_ok(LIMIT);
    (
        rt_report(&report),
        plant_summary(&out.join("plant-summary.json")),
    )
}

#[test]
fn injected_faults_are_detected_counted_and_lockstep_stays_reproducible() {
    let _cores = lockstep_shared();
    let dir = Scratch::new("lockstep-faults");
    let (rt, plant) = lockstep_with_faults(&dir, "a");
    let (_, _) = lockstep_with_faults(&dir, "b");
    let a = std::fs::read(dir.join("a/trajectory.csv")).unwrap();
    let b = std::fs::read(dir.join("b/trajectory.csv")).unwrap();
    assert!(
        a == b,
        "two lock-step runs with the same faults and seed differ"
    );

    // Every fault was injected and seen for what it is.
    let inj = plant.faults.injected;
    for (kind, n) in [
        ("drop", inj.drop),
        ("nan", inj.nan),
        ("dup", inj.dup),
        ("delay", inj.delay),
        ("freeze", inj.freeze),
        ("stuck", inj.stuck),
    ] {
        assert!(n > 0, "{kind}: {plant:#?}");
    }
    assert_eq!(plant.faults.injected.freeze, 200);
    assert_eq!(plant.faults.injected.stuck, 100);
    assert!(rt.rejected.non_finite > 0, "{rt:#?}");
    assert!(rt.rejected.frozen >= 150, "{rt:#?}");
    assert!(rt.sequence.duplicates > 0, "{rt:#?}");
    assert!(rt.sequence.reordered > 0, "{rt:#?}");
    assert!(rt.sequence.gaps > 0, "{rt:#?}");
    assert!(rt.watchdog.stale_transitions >= 1);
    assert!(rt.watchdog.recoveries >= 1);
    assert_eq!(rt.end, EndReason::EndOfRun);
    assert!(events(&rt.events, "stale_refused")
        .iter()
        .any(|e| (1000..1010).contains(&e.1)));
    // A duplicated or old sample is never answered twice.
    assert_eq!(plant.repeat_answers, 0, "{plant:#?}");
    assert_eq!(plant.stale_commands, 0, "{plant:#?}");
    assert_eq!(plant.refused_commands.total, 0);
    // The refused (frozen) samples were answered with the safe hold.
    assert_eq!(plant.hold_commands, rt.watchdog.hold_answers);
    assert_eq!(plant.contact_losses, 0, "{plant:#?}");

    let rows = Rows::read(&dir.join("a/trajectory.csv"));
    assert_eq!(rows.len(), 3000);
    assert!(
        rows.all_finite(),
        "a non-finite number reached the trajectory"
    );
    // Frozen sensor: no new motion, the same safe-hold command all through the window.
    let hold = rows.command(1001);
    for i in 1001..1200 {
        assert_eq!(rows.command(i), hold, "row {i}");
    }
    // Stuck actuator: the applied force does not follow the commands.
    let stuck = rows.row(2000).applied1x_n;
    for i in 2000..2100 {
        assert!((rows.row(i).applied1x_n - stuck).abs() < 1e-9, "row {i}");
    }
    // And the object is back at the target by the end.
    assert!((rows.row(2999).x_m - 0.3345).abs() < 1e-3);
    assert!((rows.row(2999).y_m - 0.4456).abs() < 1e-3);
}

// ------------------------------------------------------------------ a controller we write

/// A controller in a thread of this test: answers sample `seq` with `answer(seq, state)`
/// (`None`: no answer) until the end of the run; returns how many it answered.
fn fake_controller(
    id: String,
    answer: impl Fn(u64, &[f64; 6]) -> Option<CommandSample> + Send + 'static,
) -> thread::JoinHandle<u64> {
    thread::spawn(move || {
        let mut link = ControllerLink::open(&id, WaitMode::Event).unwrap();
        link.wait_for_peer(Duration::from_secs(30)).unwrap();
        let mut answered = 0;
        loop {
            match link.recv_timeout(Duration::from_secs(30)) {
                Ok(Some(s)) if s.is_end_of_run() => return answered,
                Ok(Some(s)) => {
                    if let Some(c) = answer(s.seq, &s.state) {
                        link.send(c).unwrap();
                        answered += 1;
                    }
                }
                Ok(None) => panic!("the plant went silent"),
                Err(e) => panic!("fake controller: {e}"),
            }
        }
    })
}

fn good_command(ctrl: &Controller<f64>, seq: u64, state: &[f64; 6]) -> CommandSample {
    CommandSample::from_output(seq, &ctrl.step(state).unwrap())
}

#[test]
fn non_finite_commands_are_refused_counted_and_the_last_good_one_held() {
    let _cores = lockstep_shared();
    let dir = Scratch::new("nan-commands");
    let id = unique_run_id();
    let ctrl = Controller::<f64>::new(&PAPER).unwrap();
    let fake = fake_controller(id.clone(), move |seq, state| {
        let mut c = good_command(&ctrl, seq, state);
        match seq % 10 {
            5 => c.forces_n[1] = f64::NAN,
            7 => c.k_n = f64::INFINITY,
            _ => {}
        }
        Some(c)
    });
    let out = dir.join("plant");
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(&paper(), &id, &out, &["--duration-s", "0.3"]),
    );
    plant.wait_ok(LIMIT);
    assert_eq!(fake.join().unwrap(), 300);
    let s = plant_summary(&out.join("plant-summary.json"));
    assert_eq!(s.refused_commands.non_finite, 60, "{s:#?}");
    assert_eq!(s.late_commands, 60);
    let rows = Rows::read(&out.join("trajectory.csv"));
    assert!(rows.all_finite());
    for i in (5..300).step_by(10) {
        // A refused command is never applied: the previous one is held.
        assert_eq!(rows.command(i), rows.command(i - 1), "row {i}");
        assert!(rows.row(i).late);
    }
}

/// Real time: the fake controller answers the first 300 samples, then stays connected but
/// silent. The actuators hold the last command or release, as the scenario says.
fn timeout_run(action: &str) -> (PlantSummary, Rows, [f64; 4]) {
    let dir = Scratch::new(&format!("timeout-{action}"));
    let scenario = dir.scenario(
        "s.toml",
        &format!("command_timeout_periods = 5\non_command_timeout = \"{action}\""),
        "",
    );
    let id = unique_run_id();
    let ctrl = Controller::<f64>::new(&PAPER).unwrap();
    let fake = fake_controller(id.clone(), move |seq, state| {
        (seq < 300).then(|| good_command(&ctrl, seq, state))
    });
    let out = dir.join("plant");
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(
            &scenario,
            &id,
            &out,
            &["--mode", "realtime", "--duration-s", "0.6"],
        ),
    );
    plant.wait_ok(LIMIT);
    fake.join().unwrap();
    let s = plant_summary(&out.join("plant-summary.json"));
    let rows = Rows::read(&out.join("trajectory.csv"));
    // The last command that arrived before the silence.
    let last = (0..300)
        .rev()
        .find(|&i| !rows.row(i).late)
        .map(|i| rows.command(i))
        .unwrap();
    (s, rows, last)
}

#[test]
fn command_timeout_holds_by_default_and_releases_when_told() {
    let _cores = real_time_alone();
    for action in ["hold", "release"] {
        let (s, rows, last) = timeout_run(action);
        assert!(s.command_timeouts >= 1, "{s:#?}");
        let want = if action == "hold" {
            TimeoutAction::Hold
        } else {
            TimeoutAction::Release
        };
        assert_eq!(s.on_command_timeout, want);
        let timeouts = events(&s.events, "command_timeout");
        assert!(timeouts.iter().any(|e| (300..340).contains(&e.1)), "{s:#?}");
        // The controller process stayed alive: not a loss.
        assert_eq!(s.controller.losses, 0);
        for i in 340..rows.len() {
            let want = if action == "hold" { last } else { [0.0; 4] };
            assert_eq!(rows.command(i), want, "{action}: row {i}");
        }
        assert!(last.iter().any(|v| *v != 0.0));
    }
}

// ------------------------------------------------------------------ the sensor watchdog

#[test]
fn stale_sensor_switches_to_the_safe_hold_and_fresh_samples_resume_control() {
    let _cores = real_time_alone();
    let dir = Scratch::new("watchdog");
    let id = unique_run_id();
    let report = dir.join("rt.json");
    let out = dir.join("plant");
    let mut rt = Proc::start(&dir, "rt", "rt-loop", &rt_args(&paper(), &id, &report, &[]));
    // 100 ms without sensor samples in the middle of a 1.2 s real-time run.
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &out,
            &[
                "--mode",
                "realtime",
                "--duration-s",
                "1.2",
                "--fault",
                "drop:0.6-0.7",
            ],
        ),
    );
    plant.wait_ok(LIMIT);
    rt.wait_ok(LIMIT);
    let r = rt_report(&report);
    let p = plant_summary(&out.join("plant-summary.json"));
    let start = events(&p.events, "drop_start");
    let end = events(&p.events, "drop_end");
    assert_eq!((start.len(), end.len()), (1, 1), "{p:#?}");
    let (t_start, t_end) = (start[0].0, end[0].0);
    // Detected: the stale transition inside the window, a few periods after the last sample.
    let stale = events(&r.events, "stale_timeout");
    let detect = stale
        .iter()
        .find(|e| e.0 > t_start && e.0 < t_end)
        .unwrap_or_else(|| panic!("no stale transition in the window: {r:#?}"));
    // Recovered: the first fresh sample after the window.
    let rec = events(&r.events, "recovered");
    let back = rec.iter().find(|e| e.0 > t_end).expect("recovered");
    eprintln!(
        "watchdog: stale {:.2} ms after the last fresh sample ({:.2} ms after the window began), \
         control resumed {:.2} ms after the window ended",
        ms(detect.2),
        ms(detect.0 - t_start),
        ms(back.0 - t_end)
    );
    assert!(ms(detect.2) >= 3.0 && ms(detect.2) < 50.0, "{r:#?}");
    assert!(ms(back.0 - t_end) < 50.0);
    // Safe hold on the controller's own clock: heartbeats, applied by the plant.
    assert!(r.watchdog.heartbeats >= 40, "{r:#?}");
    assert!(p.heartbeat_holds >= 40, "{p:#?}");
    // No new motion while stale: one command, the safe hold, all through the window.
    let rows = Rows::read(&out.join("trajectory.csv"));
    let hold = rows.command(620);
    for i in 620..700 {
        assert_eq!(rows.command(i), hold, "row {i}");
    }
    assert_eq!(p.contact_losses, 0);
    assert_eq!(r.end, EndReason::EndOfRun);
}

// ------------------------------------------------------------------ a plant we write

/// Sends `s` and returns the commands received within `within` (all of them).
fn exchange(link: &mut PlantLink, s: SensorSample, within: Duration) -> Vec<CommandSample> {
    link.send(s).unwrap();
    collect(link, within)
}

fn collect(link: &mut PlantLink, within: Duration) -> Vec<CommandSample> {
    let until = Instant::now() + within;
    let mut got = Vec::new();
    loop {
        let now = Instant::now();
        if now >= until {
            return got;
        }
        if let Some(c) = link.recv_timeout(until - now).unwrap() {
            got.push(c);
        }
    }
}

fn near_target(i: u64) -> [f64; 6] {
    let mut s = PAPER.target;
    s[0] -= 0.01 + 1e-4 * i as f64;
    s
}

#[test]
fn rt_loop_refuses_bad_samples_by_reason_and_never_answers_twice() {
    let _cores = real_time_alone();
    let dir = Scratch::new("screening");
    let id = unique_run_id();
    let report = dir.join("rt.json");
    // No heartbeats in this test: only answers.
    let mut rt = Proc::start(
        &dir,
        "rt",
        "rt-loop",
        &rt_args(&paper(), &id, &report, &["--stale-after-periods", "100000"]),
    );
    let mut link = PlantLink::open(&id, WaitMode::Event).unwrap();
    link.wait_for_peer(Duration::from_secs(30)).unwrap();
    let w = Duration::from_millis(300);
    let t = |i: u64| 1_000_000 + i * 1_000_000;
    let sample = |i: u64, state| SensorSample::new(i, t(i), state, 0, 2);

    let one = |got: Vec<CommandSample>, seq: u64, hold: bool| -> CommandSample {
        assert_eq!(got.len(), 1, "sample {seq}: {got:?}");
        assert_eq!(got[0].seq, seq);
        assert_eq!(got[0].flags & SAFE_HOLD_FLAG != 0, hold, "sample {seq}");
        got[0]
    };
    let c0 = one(exchange(&mut link, sample(0, near_target(0)), w), 0, false);
    let mut far = near_target(1);
    far[2] += 3.0;
    let h1 = one(exchange(&mut link, sample(1, far), w), 1, true);
    assert_eq!(
        h1.forces_n, c0.forces_n,
        "the hold repeats the last (held) command"
    );
    let mut fast = near_target(2);
    fast[1] = -50.0;
    one(exchange(&mut link, sample(2, fast), w), 2, true);
    one(exchange(&mut link, sample(3, near_target(3)), w), 3, false);
    // Duplicate: not answered.
    assert!(exchange(&mut link, sample(3, near_target(3)), w).is_empty());
    // Gap (4 and 5 missing), then 5 late: the late one is not answered.
    let s6 = sample(6, near_target(6));
    one(exchange(&mut link, s6, w), 6, false);
    assert!(exchange(&mut link, sample(5, near_target(5)), w).is_empty());
    // Frozen: sample 6's measurement again under a new number.
    let mut frozen = s6;
    frozen.seq = 7;
    one(exchange(&mut link, frozen, w), 7, true);
    // Undecodable (NaN, wrong kind, bad magic): counted, cannot be answered.
    let mut nan = near_target(8);
    nan[4] = f64::NAN;
    assert!(exchange(&mut link, sample(8, nan), w).is_empty());
    let mut kind = sample(9, near_target(9));
    kind.header.kind = KIND_COMMAND;
    assert!(exchange(&mut link, kind, w).is_empty());
    let mut magic = sample(10, near_target(10));
    magic.header.magic = 0x1234_5678;
    assert!(exchange(&mut link, magic, w).is_empty());
    one(
        exchange(&mut link, sample(11, near_target(11)), w),
        11,
        false,
    );
    link.send(SensorSample::new(12, t(12), near_target(12), END_OF_RUN, 2))
        .unwrap();
    rt.wait_ok(LIMIT);
    let r = rt_report(&report);
    let want = RejectCounts {
        position_range: 1,
        speed_range: 1,
        frozen: 1,
        non_finite: 1,
        wrong_kind: 1,
        bad_magic: 1,
        angle_range: 0,
        step_refused: 0,
        angular_speed_range: 0,
    };
    assert_eq!(r.rejected, want, "{r:#?}");
    assert_eq!(r.sequence.duplicates, 1);
    assert_eq!(r.sequence.reordered, 1);
    assert_eq!(r.sequence.gaps, 2, "6 after 3, and 11 after 7");
    assert_eq!(r.cycles, 4);
    assert_eq!(r.watchdog.hold_answers, 3);
}

#[test]
fn rt_loop_watchdog_publishes_the_hold_on_its_own_clock_and_resumes() {
    let _cores = real_time_alone();
    let dir = Scratch::new("heartbeat");
    let id = unique_run_id();
    let report = dir.join("rt.json");
    let mut rt = Proc::start(&dir, "rt", "rt-loop", &rt_args(&paper(), &id, &report, &[]));
    let mut link = PlantLink::open(&id, WaitMode::Event).unwrap();
    link.wait_for_peer(Duration::from_secs(30)).unwrap();
    link.send(SensorSample::new(0, 1, near_target(0), 0, 2))
        .unwrap();
    // The answer, then nothing from us: safe-hold heartbeats, one a period.
    let got = collect(&mut link, Duration::from_millis(60));
    let first_hb = got.iter().position(|c| c.flags & SAFE_HOLD_FLAG != 0);
    assert_eq!(got[0].seq, 0);
    assert_eq!(got[0].flags, 0, "{got:?}");
    let hb = &got[first_hb.expect("heartbeats")..];
    // About 57 on a quiet machine; a loaded one (no SCHED_FIFO here) loses some periods.
    assert!(hb.len() >= 10, "{} heartbeats in 60 ms", hb.len());
    for c in hb {
        assert_eq!((c.seq, c.flags), (0, SAFE_HOLD_FLAG));
        assert_eq!(c.forces_n, got[0].forces_n);
        assert!(c.validate().is_ok());
    }
    // Fresh sample: control again at once.
    let c = exchange(
        &mut link,
        SensorSample::new(1, 2, near_target(1), 0, 2),
        Duration::from_millis(5),
    );
    assert!(
        c.iter().any(|c| c.seq == 1 && c.flags == 0),
        "no control answer: {c:?}"
    );
    link.send(SensorSample::new(2, 3, near_target(2), END_OF_RUN, 2))
        .unwrap();
    rt.wait_ok(LIMIT);
    let r = rt_report(&report);
    // Stale after sample 0, recovered by sample 1 (and maybe stale again before the end).
    assert!(r.watchdog.stale_transitions >= 1, "{r:#?}");
    assert!(r.watchdog.recoveries >= 1, "{r:#?}");
    let stale = events(&r.events, "stale_timeout");
    let rec = events(&r.events, "recovered");
    assert!(stale[0].0 < rec[0].0 && rec[0].1 == 1, "{r:#?}");
    eprintln!(
        "watchdog: stale {:.2} ms after the last sample",
        ms(stale[0].2)
    );
    assert!(ms(stale[0].2) >= 3.0 && ms(stale[0].2) < 30.0, "{r:#?}");
}

// ------------------------------------------------------------------ kill -9 and restart

#[test]
fn controller_killed_mid_run_plant_holds_and_a_restarted_controller_resumes() {
    let _cores = real_time_alone();
    let dir = Scratch::new("kill-controller");
    let id = unique_run_id();
    let out = dir.join("plant");
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &out,
            &["--mode", "realtime", "--duration-s", "5"],
        ),
    );
    let mut rt1 = Proc::start(
        &dir,
        "rt1",
        "rt-loop",
        &rt_args(&paper(), &id, &dir.join("rt1.json"), &[]),
    );
    thread::sleep(Duration::from_millis(1800));
    assert!(plant.running() && rt1.running());
    let t_kill = rt1.kill9();
    thread::sleep(Duration::from_millis(500));
    let t_restart = now_ns();
    let report2 = dir.join("rt2.json");
    let mut rt2 = Proc::start(
        &dir,
        "rt2",
        "rt-loop",
        &rt_args(&paper(), &id, &report2, &[]),
    );
    plant.wait_ok(LIMIT);
    rt2.wait_ok(LIMIT);
    let p = plant_summary(&out.join("plant-summary.json"));
    assert_eq!(p.controller.losses, 1, "{p:#?}");
    assert_eq!(p.controller.returns, 1);
    let dead = lost(&p.events, "controller");
    let back = events(&p.events, "controller_back");
    assert_eq!((dead.len(), back.len()), (1, 1), "{p:#?}");
    let rec = events(&p.events, "recovered");
    let first = rec.iter().find(|e| e.0 > back[0].0).expect("recovered");
    let timeout = events(&p.events, "command_timeout");
    let to = timeout
        .iter()
        .find(|e| e.0 > t_kill)
        .expect("command timeout");
    eprintln!(
        "controller kill -9: command timeout {:.2} ms, dead and cleaned up {:.2} ms after the kill; \
         restarted rt-loop connected {:.1} ms after its start, first command {:.2} ms after connecting",
        ms(to.0 - t_kill),
        ms(dead[0].0 - t_kill),
        ms(back[0].0 - t_restart),
        ms(first.0 - back[0].0)
    );
    assert!(ms(dead[0].0 - t_kill) < 1000.0);
    // The actuators held through the outage: same command, no contact lost.
    let rows = Rows::read(&out.join("trajectory.csv"));
    let k_dead = dead[0].1 as usize;
    let k_back = back[0].1 as usize;
    assert!(
        k_back > k_dead + 300,
        "the outage lasted {} periods",
        k_back - k_dead
    );
    let held = rows.command(k_dead);
    for i in k_dead..k_back {
        assert_eq!(rows.command(i), held, "row {i}");
    }
    assert_eq!(p.contact_losses, 0);
    assert!((rows.row(rows.len() - 1).x_m - 0.3345).abs() < 2e-3);
    let r2 = rt_report(&report2);
    assert_eq!(r2.end, EndReason::EndOfRun);
    assert!(r2.cycles > 1000, "{r2:#?}");
    assert!(services_named(&id).is_empty(), "{:?}", services_named(&id));
}

#[test]
fn plant_killed_mid_run_controller_holds_and_a_restarted_plant_resumes() {
    let _cores = real_time_alone();
    let dir = Scratch::new("kill-plant");
    let id = unique_run_id();
    let report = dir.join("rt.json");
    let mut rt = Proc::start(&dir, "rt", "rt-loop", &rt_args(&paper(), &id, &report, &[]));
    let mut plant1 = Proc::start(
        &dir,
        "plant1",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &dir.join("p1"),
            &["--mode", "realtime", "--duration-s", "5"],
        ),
    );
    thread::sleep(Duration::from_millis(1500));
    assert!(plant1.running() && rt.running());
    let t_kill = plant1.kill9();
    thread::sleep(Duration::from_millis(300));
    assert!(rt.running(), "rt-loop must survive the plant");
    let t_restart = now_ns();
    let out2 = dir.join("p2");
    let mut plant2 = Proc::start(
        &dir,
        "plant2",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &out2,
            &["--mode", "realtime", "--duration-s", "1.5"],
        ),
    );
    plant2.wait_ok(LIMIT);
    rt.wait_ok(LIMIT);
    let r = rt_report(&report);
    assert_eq!(r.end, EndReason::EndOfRun);
    assert_eq!(r.plant.losses, 1, "{r:#?}");
    assert_eq!(r.plant.returns, 1);
    let stale = events(&r.events, "stale_timeout");
    let st = stale.iter().find(|e| e.0 > t_kill).expect("stale");
    let dead = lost(&r.events, "plant");
    let back = events(&r.events, "plant_back");
    assert_eq!((dead.len(), back.len()), (1, 1), "{r:#?}");
    let rec = events(&r.events, "recovered");
    let first = rec.iter().find(|e| e.0 > back[0].0).expect("recovered");
    eprintln!(
        "plant kill -9: sensor stale {:.2} ms, plant dead and cleaned up {:.2} ms after the kill; \
         restarted plant-sim connected {:.1} ms after its start, control resumed {:.2} ms after connecting",
        ms(st.0 - t_kill),
        ms(dead[0].0 - t_kill),
        ms(back[0].0 - t_restart),
        ms(first.0 - back[0].0)
    );
    assert!(ms(dead[0].0 - t_kill) < 1000.0);
    let p2 = plant_summary(&out2.join("plant-summary.json"));
    assert_eq!(p2.cycles, 1500);
    assert_eq!(p2.contact_losses, 0, "{p2:#?}");
    // Control resumed: most periods answered (a loaded machine makes some late), and the
    // object went to the target as in a fresh run.
    assert!(p2.late_commands < 750, "{p2:#?}");
    let rows = Rows::read(&out2.join("trajectory.csv"));
    assert!((rows.row(rows.len() - 1).x_m - 0.3345).abs() < 2e-3);
    assert!(services_named(&id).is_empty(), "{:?}", services_named(&id));
}

#[test]
fn lockstep_plant_waits_for_a_restarted_controller() {
    let _cores = lockstep_shared();
    let dir = Scratch::new("kill-controller-lockstep");
    let id = unique_run_id();
    let out = dir.join("plant");
    // Long enough in simulated time (600 000 periods, a few seconds of wall time) that the
    // kill lands mid-run even on a fast machine.
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &out,
            &["--duration-s", "600", "--no-trajectory"],
        ),
    );
    let mut rt1 = Proc::start(
        &dir,
        "rt1",
        "rt-loop",
        &rt_args(
            &paper(),
            &id,
            &dir.join("rt1.json"),
            &["--mode", "lockstep"],
        ),
    );
    thread::sleep(Duration::from_millis(800));
    assert!(
        plant.running() && rt1.running(),
        "the run ended before the kill"
    );
    let t_kill = rt1.kill9();
    thread::sleep(Duration::from_millis(300));
    let t_restart = now_ns();
    let report2 = dir.join("rt2.json");
    let mut rt2 = Proc::start(
        &dir,
        "rt2",
        "rt-loop",
        &rt_args(&paper(), &id, &report2, &["--mode", "lockstep"]),
    );
    plant.wait_ok(Duration::from_secs(180));
    rt2.wait_ok(LIMIT);
    let p = plant_summary(&out.join("plant-summary.json"));
    assert_eq!(p.cycles, 600_000);
    let dead = lost(&p.events, "controller");
    let back = events(&p.events, "controller_back");
    assert_eq!((dead.len(), back.len()), (1, 1), "{p:#?}");
    let rec = events(&p.events, "recovered");
    let first = rec.iter().find(|e| e.0 > back[0].0).expect("recovered");
    eprintln!(
        "lock-step controller kill -9: found dead and cleaned up {:.1} ms after the kill; \
         restarted rt-loop connected {:.1} ms after its start, answered {:.2} ms later",
        ms(dead[0].0 - t_kill),
        ms(back[0].0 - t_restart),
        ms(first.0 - back[0].0)
    );
    assert!(ms(dead[0].0 - t_kill) < 2000.0);
    assert_eq!(p.contact_losses, 0);
    assert_eq!(rt_report(&report2).end, EndReason::EndOfRun);
}

#[test]
fn exit_on_plant_loss_ends_the_controller_at_once() {
    let _cores = real_time_alone();
    let dir = Scratch::new("exit-on-loss");
    let id = unique_run_id();
    let report = dir.join("rt.json");
    let mut rt = Proc::start(
        &dir,
        "rt",
        "rt-loop",
        &rt_args(&paper(), &id, &report, &["--exit-on-plant-loss"]),
    );
    let mut plant = Proc::start(
        &dir,
        "plant",
        "plant-sim",
        &plant_args(
            &paper(),
            &id,
            &dir.join("p"),
            &["--mode", "realtime", "--duration-s", "5"],
        ),
    );
    thread::sleep(Duration::from_millis(1000));
    let t_kill = plant.kill9();
    rt.wait_ok(Duration::from_secs(10));
    let t_exit = now_ns();
    let r = rt_report(&report);
    assert_eq!(r.end, EndReason::PlantGone, "{r:#?}");
    assert_eq!(lost(&r.events, "plant").len(), 1);
    assert!(ms(t_exit - t_kill) < 5000.0);
    assert!(services_named(&id).is_empty(), "{:?}", services_named(&id));
}
