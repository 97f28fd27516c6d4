//! End-to-end: processor in the loop. The PIL firmware (`grasp-fw-pil`, paper gain table) runs
//! under QEMU (`mps2-an386`), grasp-bridge answers plant-sim's samples with its commands. Needs
//! `qemu-system-arm` on the PATH and the rustup target `thumbv7em-none-eabihf` (scripts/setup);
//! the image is built here, once per test process, in `firmware/target`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use grasp_records::{PlantSummary, TrajectoryRow};
use grasp_tests::{bin, describe, root, services_named, Guard, Scratch};
use serde_json::Value;

/// Simulated seconds of the short runs (1,000 control periods; about 10 s in lock-step).
const DURATION_S: &str = "1.0";

fn paper() -> PathBuf {
    root().join("scenarios/paper.toml")
}

/// The PIL image for the paper scenario, built once per test process and copied out of the
/// firmware's target folder (so that another build there cannot change it under a test).
fn firmware() -> &'static Path {
    static ELF: OnceLock<PathBuf> = OnceLock::new();
    ELF.get_or_init(|| {
        let q = Command::new("qemu-system-arm")
            .arg("--version")
            .stdin(Stdio::null())
            .output();
        assert!(
            q.as_ref().map(|o| o.status.success()).unwrap_or(false),
            "qemu-system-arm is needed by the PIL tests and was not found or does not run \
             (install it with scripts/setup): {q:?}"
        );
        let fw = root().join("firmware");
        let o = Command::new("cargo")
            .args(["build", "-q", "--release", "--bin", "grasp-fw-pil"])
            .current_dir(&fw)
            .env_remove("CARGO_TARGET_DIR")
            .env_remove("GRASP_PIL_TABLE")
            .env_remove("GRASP_PIL_POLICY")
            .stdin(Stdio::null())
            .output()
            .expect("running cargo build in firmware/");
        assert!(
            o.status.success(),
            "building the PIL firmware failed (does `rustup target add thumbv7em-none-eabihf` \
             need to run?):\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let built = fw.join("target/thumbv7em-none-eabihf/release/grasp-fw-pil");
        let elf =
            std::env::temp_dir().join(format!("grasp-e2e-pil-{}.elf", grasp_ipc::unique_run_id()));
        std::fs::copy(&built, &elf).unwrap_or_else(|e| panic!("copying {}: {e}", built.display()));
        elf
    })
}

/// QEMU with the PIL image, its UART0 on a Unix socket server at `sock`.
fn qemu(sock: &Path) -> Guard {
    let mut q = Command::new("qemu-system-arm");
    q.args(["-cpu", "cortex-m4", "-machine", "mps2-an386"])
        .args(["-display", "none", "-monitor", "none"])
        .arg("-serial")
        .arg(format!("unix:{},server=on,wait=on", sock.display()))
        .arg("-kernel")
        .arg(firmware());
    let g = Guard::spawn("qemu-system-arm", q);
    let t0 = Instant::now();
    while !sock.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "QEMU did not create {}",
            sock.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    g
}

fn bridge(id: &str, dir: &Path, extra: &[&str]) -> Guard {
    let mut b = Command::new(bin("grasp-bridge"));
    b.arg(paper())
        .args(["--run-id", id, "--wait", "event"])
        .arg("--serial")
        .arg(dir.join("pil.sock"))
        .arg("--pil-report")
        .arg(dir.join("pil-report.json"))
        .args(extra);
    Guard::spawn("grasp-bridge", b)
}

fn plant(id: &str, dir: &Path, extra: &[&str]) -> Guard {
    let mut p = Command::new(bin("plant-sim"));
    p.arg(paper())
        .args(["--run-id", id, "--wait", "event", "--fifo", "0"])
        .args(["--duration-s", DURATION_S])
        .arg("--out")
        .arg(dir)
        .args(extra);
    Guard::spawn("plant-sim", p)
}

struct Run {
    plant: PlantSummary,
    rows: Vec<TrajectoryRow>,
    pil: Value,
    bridge_stderr: String,
}

fn finished(dir: &Path, p: &Output, b: &Output) -> Run {
    assert!(p.status.success(), "plant-sim: {}", describe(p.status, p));
    assert!(
        b.status.success(),
        "grasp-bridge: {}",
        describe(b.status, b)
    );
    let pil: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pil-report.json")).unwrap())
            .unwrap();
    Run {
        plant: grasp_records::read_json(&dir.join("plant-summary.json")).unwrap(),
        rows: grasp_records::read_trajectory(&dir.join("trajectory.csv")).unwrap(),
        pil,
        bridge_stderr: String::from_utf8_lossy(&b.stderr).into_owned(),
    }
}

/// A whole lock-step PIL run of `DURATION_S` with these bridge arguments.
fn pil_run(name: &str, bridge_args: &[&str]) -> (Scratch, Run) {
    let dir = Scratch::new(name);
    let id = grasp_ipc::unique_run_id();
    let q = qemu(&dir.0.join("pil.sock"));
    let b = bridge(&id, &dir.0, bridge_args);
    let p = plant(&id, &dir.0, &[]).wait(Duration::from_secs(240));
    let b = b.wait(Duration::from_secs(30));
    drop(q);
    let run = finished(&dir.0, &p, &b);
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
    (dir, run)
}

fn n(v: &Value, path: &str) -> u64 {
    v.pointer(path)
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("{path} missing in the pil-report: {v:#}"))
}

fn max_angle(rows: &[TrajectoryRow]) -> f64 {
    rows.iter()
        .flat_map(|r| [r.theta1_deg, r.theta2_deg])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

#[test]
fn lockstep_pil_run_holds_the_grasp_and_matches_the_host_controller() {
    // The host f64 controller, same plant, same duration.
    let host = Scratch::new("pil-host");
    let id = grasp_ipc::unique_run_id();
    let mut ctl = Command::new(bin("rt-loop"));
    ctl.arg(paper())
        .args(["--run-id", &id, "--wait", "event", "--fifo", "0"]);
    let ctl = Guard::spawn("rt-loop", ctl);
    let p = plant(&id, &host.0, &[]).wait(Duration::from_secs(60));
    let c = ctl.wait(Duration::from_secs(30));
    assert!(p.status.success(), "plant-sim: {}", describe(p.status, &p));
    assert!(c.status.success(), "rt-loop: {}", describe(c.status, &c));
    let h_sum: PlantSummary = grasp_records::read_json(&host.0.join("plant-summary.json")).unwrap();
    let h = grasp_records::read_trajectory(&host.0.join("trajectory.csv")).unwrap();

    let (_dir, m) = pil_run("pil-lockstep", &["--answer-timeout-ms", "3000"]);
    let s = &m.plant;
    assert_eq!((s.cycles, h_sum.cycles), (1000, 1000));
    assert_eq!((s.contact_losses, s.slip_events), (0, 0), "{s:#?}");
    assert_eq!((h_sum.contact_losses, h_sum.slip_events), (0, 0));
    // Every sample answered by the firmware, none held.
    assert_eq!((s.hold_commands, s.late_commands), (0, 0), "{s:#?}");
    assert_eq!(n(&m.pil, "/answers"), 1000, "{}", m.pil);
    assert_eq!(n(&m.pil, "/holds"), 0);
    assert_eq!(n(&m.pil, "/firmware_answered"), 1000);
    assert_eq!(n(&m.pil, "/bridge_errors/total"), 0);
    assert_eq!(n(&m.pil, "/firmware_errors/total"), 0);
    // 46-byte sensor frames in, 88-byte commands out (and the hello and the stats at the end).
    let (to, from) = (
        n(&m.pil, "/bytes_to_firmware"),
        n(&m.pil, "/bytes_from_firmware"),
    );
    assert!((46_000..46_100).contains(&to), "{to} bytes to the firmware");
    assert!(
        (88_000..88_200).contains(&from),
        "{from} bytes from the firmware"
    );
    // The bounds against the host f64 run.
    assert_eq!(m.rows.len(), h.len());
    let (a_mcu, a_host) = (max_angle(&m.rows), max_angle(&h));
    assert!(a_host > 40.0, "largest friction angle {a_host}");
    assert!(
        (a_mcu - a_host).abs() < 0.05,
        "largest friction angle: firmware {a_mcu} deg, host {a_host} deg"
    );
    let (fm, fh) = (m.rows.last().unwrap(), h.last().unwrap());
    assert_eq!(fm.t_s, fh.t_s);
    for (name, a, b) in [
        ("x", fm.x_m, fh.x_m),
        ("y", fm.y_m, fh.y_m),
        ("phi", fm.phi_rad, fh.phi_rad),
    ] {
        assert!(
            (a - b).abs() < 1e-5,
            "final {name}: firmware {a}, host {b} (difference {})",
            (a - b).abs()
        );
    }
    // f32 on the board, f64 on the host: close, not the same numbers.
    assert!(m.rows.iter().zip(&h).any(|(a, b)| a.k_n != b.k_n));
}

#[test]
fn corrupted_link_bytes_are_all_counted_and_no_contact_is_lost() {
    // About 1 % of the frames each way get a bit flip, a dropped or an inserted byte. A sample
    // whose frame is corrupted on the way in is not answered (the bridge holds after the answer
    // timeout); a corrupted answer is held at once.
    let (_dir, m) = pil_run(
        "pil-corrupt",
        &[
            "--corrupt-rate",
            "0.01",
            "--seed",
            "3",
            "--answer-timeout-ms",
            "500",
        ],
    );
    let (s, r) = (&m.plant, &m.pil);
    assert_eq!(s.cycles, 1000);
    assert_eq!((s.contact_losses, s.slip_events), (0, 0), "{s:#?}");
    let to_fw = n(r, "/injected/to_firmware");
    let from_fw = n(r, "/injected/from_firmware");
    assert!(
        to_fw >= 3 && from_fw >= 3,
        "too few injected to test: {r:#}"
    );
    assert_eq!(n(r, "/injected/total"), to_fw + from_fw);
    // Every injected error counted where it arrived (a flip that makes a 0x00 splits a frame
    // in two, so at most twice), and no error that was not injected.
    let fw_err = n(r, "/firmware_errors/total");
    let br_err = n(r, "/bridge_errors/total");
    assert!(
        (to_fw..=2 * to_fw).contains(&fw_err),
        "firmware counted {fw_err} errors, {to_fw} injected: {r:#}"
    );
    assert!(
        (from_fw..=2 * from_fw).contains(&br_err),
        "bridge counted {br_err} errors, {from_fw} injected: {r:#}"
    );
    assert_eq!(n(r, "/firmware_errors/version"), 0);
    assert_eq!(n(r, "/bridge_errors/version"), 0);
    // The firmware answered exactly the frames that reached it intact (a sample missed before
    // the first answer is sent again, not held).
    let sent = n(r, "/sensor_frames");
    assert_eq!(sent, 1000 + n(r, "/retried") + n(r, "/resent"), "{r:#}");
    assert_eq!(n(r, "/firmware_answered") + to_fw, sent, "{r:#}");
    // Each corrupted frame is one missed answer: a held command (seen by the plant as one), or
    // before the first answer a resend.
    assert!(
        n(r, "/holds") + n(r, "/retried") >= to_fw + from_fw,
        "{r:#}"
    );
    assert!(n(r, "/holds") > 0);
    assert_eq!(s.hold_commands, n(r, "/holds"), "{s:#?}\n{r:#}");
    assert_eq!(n(r, "/answers") + n(r, "/holds"), 1000);
    assert!(m.bridge_stderr.contains("injected"), "{}", m.bridge_stderr);
}

#[test]
fn a_frame_of_another_protocol_version_is_refused_naming_both_versions() {
    let dir = Scratch::new("pil-version");
    let id = grasp_ipc::unique_run_id();
    let q = qemu(&dir.0.join("pil.sock"));
    let b = bridge(&id, &dir.0, &["--version-override", "2"]);
    let p = plant(&id, &dir.0, &["--exit-on-controller-loss"]);
    let b = b.wait(Duration::from_secs(60));
    let p = p.wait(Duration::from_secs(60));
    drop(q);
    assert_eq!(b.status.code(), Some(4), "{}", describe(b.status, &b));
    let err = String::from_utf8_lossy(&b.stderr);
    assert!(
        err.contains(
            "PIL protocol version mismatch: the firmware (version 1) refused a frame of \
             version 2 from this bridge"
        ),
        "{err}"
    );
    assert!(
        !p.status.success(),
        "the plant must not carry on without its controller: {}",
        describe(p.status, &p)
    );
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

#[test]
fn kill_9_of_qemu_mid_run_holds_then_a_restarted_qemu_resumes_the_loop() {
    let dir = Scratch::new("pil-restart");
    let id = grasp_ipc::unique_run_id();
    let sock = dir.0.join("pil.sock");
    let q = qemu(&sock);
    let b = bridge(&id, &dir.0, &["--answer-timeout-ms", "500"]);
    let p = plant(&id, &dir.0, &["--peer-timeout-s", "30"]);
    // Wait until the loop runs: trajectory rows are streamed to the file.
    let traj = dir.0.join("trajectory.csv");
    let t0 = Instant::now();
    while std::fs::metadata(&traj).map(|m| m.len()).unwrap_or(0) < 20_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the PIL loop did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    q.signal("KILL");
    let _ = q.wait(Duration::from_secs(10));
    // Down for a while: the bridge holds the plant's samples; then a new QEMU on the same
    // socket path, nothing cleaned up by hand.
    std::thread::sleep(Duration::from_millis(1500));
    let q2 = qemu(&sock);
    let p = p.wait(Duration::from_secs(240));
    let b = b.wait(Duration::from_secs(30));
    drop(q2);
    let m = finished(&dir.0, &p, &b);
    let (s, r) = (&m.plant, &m.pil);
    assert_eq!(s.cycles, 1000, "{s:#?}");
    assert_eq!((s.contact_losses, s.slip_events), (0, 0), "{s:#?}");
    // Two firmware boots. The bridge may also get in once more while the killed QEMU's
    // listening socket is being torn down (closed at once, harmless).
    assert_eq!(n(r, "/hellos"), 2, "{r:#}\n{}", m.bridge_stderr);
    assert!(n(r, "/reconnects") >= 1, "{r:#}");
    // The sample in flight when QEMU died went to the restarted firmware; meanwhile the
    // lock-step plant waited (its longest wait for a command is the outage).
    assert_eq!(n(r, "/resent"), 1, "{r:#}");
    assert!(s.latency_us.max > 1.5e6, "{:?}", s.latency_us);
    assert_eq!(s.hold_commands, n(r, "/holds"));
    // The second firmware answered the rest of the run.
    let answered = n(r, "/firmware_answered");
    assert!(
        (100..1000).contains(&answered),
        "the restarted firmware answered {answered}: {r:#}"
    );
    assert_eq!(n(r, "/answers") + n(r, "/holds"), 1000, "{r:#}");
    assert!(
        services_named(&id).is_empty(),
        "stale services: {:?}",
        services_named(&id)
    );
}

/// The paper scenario, `duration_s` simulated seconds, written into `dir`.
fn short_paper(dir: &Path, duration_s: &str) -> PathBuf {
    let text = std::fs::read_to_string(paper()).unwrap();
    assert!(
        text.contains("duration_s = 3.0"),
        "scenarios/paper.toml changed its duration"
    );
    let p = dir.join("paper-short.toml");
    std::fs::write(
        &p,
        text.replace("duration_s = 3.0", &format!("duration_s = {duration_s}")),
    )
    .unwrap();
    p
}

fn json(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn realtime_mcu_demo_runs_at_the_scenario_rate_and_counts_its_late_commands() {
    // Built (and copied) first: grasp-demo builds the same image in firmware/target below, and
    // the other tests must not copy its build.
    let _ = firmware();
    let dir = Scratch::new("pil-realtime");
    let scenario = short_paper(&dir.0, "0.3");
    let out = dir.0.join("out");
    let mut d = Command::new(bin("grasp-demo"));
    d.arg(&scenario).arg("--out").arg(&out).args([
        "--controller",
        "mcu",
        "--mode",
        "realtime",
        "--wait",
        "event",
    ]);
    let o = Guard::spawn("grasp-demo", d).wait(Duration::from_secs(600));
    assert!(o.status.success(), "grasp-demo: {}", describe(o.status, &o));

    let sum = json(&out.join("summary.json"));
    assert_eq!(sum["controller"], "mcu-qemu", "{sum:#}");
    let figures = sum["figures"].as_array().expect("figures");
    assert!(!figures.is_empty());
    for f in figures {
        let f = Path::new(f.as_str().unwrap());
        assert!(
            std::fs::metadata(f).map(|m| m.len() > 0).unwrap_or(false),
            "{}",
            f.display()
        );
    }
    for run in ["optimized", "unoptimized"] {
        let fig = &sum[run];
        assert_eq!(fig["mode"], "realtime", "{run}: {fig:#}");
        assert_eq!(fig["cycles"], 300, "{run}");
        let plant = json(&out.join(run).join("plant-summary.json"));
        let rtr = json(&out.join(run).join("rt-report.json"));
        let pil = json(&out.join(run).join("pil-report.json"));
        // Item by item as the host rt-loop run reports them: the plant's count in the summary.
        assert_eq!(plant["mode"], "realtime");
        assert_eq!(fig["late_commands"], plant["late_commands"], "{run}");
        assert_eq!(rtr["mode"], "realtime", "the bridge's rt-report: {rtr:#}");
        assert_eq!(rtr["gain_source"]["kind"], "firmware");
        assert_eq!(pil["mode"], "realtime");
        let rows = grasp_records::read_trajectory(&out.join(run).join("trajectory.csv")).unwrap();
        assert_eq!(rows.len(), 300, "{run}");
        // The late commands, counted on both sides. Every sample the bridge saw superseded
        // before its answer was late at the plant (the plant publishes the next sample only
        // after judging the last); every command the plant applied or dropped as stale came
        // from the bridge, and the bridge sent no more than those, the heartbeat holds and
        // the one in flight when the run ended.
        let cycles = n(&plant, "/cycles");
        let late = n(&plant, "/late_commands");
        let stale = n(&plant, "/stale_commands");
        let heartbeats = n(&plant, "/heartbeat_holds");
        let sent = n(&pil, "/commands_sent");
        let superseded = n(&pil, "/superseded");
        assert!(late <= cycles);
        assert!(
            superseded <= late,
            "{run}: {superseded} samples superseded at the bridge, {late} late at the plant"
        );
        assert!(
            (cycles - late) + stale <= sent && sent <= (cycles - late) + stale + heartbeats + 1,
            "{run}: the bridge sent {sent} commands; the plant applied {} and dropped {stale} \
             as stale ({heartbeats} heartbeat holds)",
            cycles - late
        );
        // The firmware was warmed up, then answered every frame it was sent, uncorrupted.
        let warm = n(&pil, "/warm_up_frames");
        assert_eq!(warm, 200);
        assert_eq!(
            n(&pil, "/firmware_answered"),
            n(&pil, "/sensor_frames") + warm,
            "{pil:#}"
        );
        assert_eq!(n(&pil, "/firmware_errors/total"), 0, "{pil:#}");
        assert_eq!(n(&pil, "/bridge_errors/total"), 0, "{pil:#}");
        assert!(n(&pil, "/firmware_stack_bytes") > 0);
    }
    // The README's comparison tool reads these folders: the same run on both sides gives a
    // zero difference in the table, and the figure is written.
    let figs = dir.0.join("figs");
    let o = Command::new(bin("grasp-pil-compare"))
        .arg("--host")
        .arg(&out)
        .arg("--mcu")
        .arg(&out)
        .arg("--figure-dir")
        .arg(&figs)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "grasp-pil-compare: {}",
        describe(o.status, &o)
    );
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("| largest friction angle |") && table.contains("| 0.0e0 deg |"),
        "{table}"
    );
    for ext in ["png", "svg"] {
        let f = figs.join(format!("pil_host_vs_mcu.{ext}"));
        assert!(
            std::fs::metadata(&f)
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{}",
            f.display()
        );
    }
}
