//! `grasp-demo`: the main job. Runs a scenario end to end with the two real processes, with and
//! without contact optimization, and writes the summary, the trajectories and the figures.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use grasp_demo::{plot, trajectory};
use grasp_config::{Scenario, TimingMode};
use grasp_ipc::WaitMode;
use serde_json::{json, Value};

/// Runs SCENARIO end to end: starts the controller (rt-loop) and the plant (plant-sim) as two
/// processes over iceoryx2, once with the scenario's grip policy ("optimized") and once with no
/// internal force, LQR alone ("unoptimized"), then writes into DIR:
///
///   summary.json                  the figures of both runs
///   trajectory.csv                the optimized run (and unoptimized/trajectory.csv)
///   fig5_states.{png,svg} ... fig10_k.{png,svg}   the paper's Fig. 5-10
///
/// rt-loop and plant-sim are taken from the folder of this executable (cargo builds all three
/// into the same target folder), or from --bin-dir.
#[derive(Parser, Debug)]
#[command(version, verbatim_doc_comment)]
struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Timing mode of the plant: lockstep (reproducible) or realtime (deadlines at the rate).
    #[arg(long, value_enum, default_value_t = TimingMode::Lockstep)]
    mode: TimingMode,
    /// How both processes wait for samples.
    #[arg(long, value_enum, default_value_t = WaitMode::BusyPoll)]
    wait: WaitMode,
    /// Folder holding the rt-loop and plant-sim executables.
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Skip the figures.
    #[arg(long)]
    no_plots: bool,
    /// Pin the two processes to CPUs 0 and 1.
    #[arg(long)]
    pin: bool,
}

fn arg_name<T: ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map_or_else(String::new, |p| p.get_name().to_string())
}

struct Run {
    dir: PathBuf,
    plant: Value,
    controller: Value,
    records: Vec<trajectory::Record>,
}

/// Waits for both processes; when one fails, the other is stopped (SIGTERM, then SIGKILL).
fn wait_pair(
    plant: &mut Child,
    ctl: &mut Child,
    limit: Duration,
) -> (Result<i32, String>, Result<i32, String>) {
    let start = Instant::now();
    let mut p: Option<Result<i32, String>> = None;
    let mut c: Option<Result<i32, String>> = None;
    let mut failed_at: Option<Instant> = None;
    loop {
        for (slot, child, name) in [
            (&mut p, &mut *plant, "plant-sim"),
            (&mut c, &mut *ctl, "rt-loop"),
        ] {
            if slot.is_none() {
                match child.try_wait() {
                    Ok(Some(st)) => *slot = Some(Ok(st.code().unwrap_or(-1))),
                    Ok(None) => {}
                    Err(e) => *slot = Some(Err(format!("{name}: {e}"))),
                }
            }
        }
        if let (Some(pp), Some(cc)) = (&p, &c) {
            return (pp.clone(), cc.clone());
        }
        let one_failed =
            matches!(p, Some(ref r) if r != &Ok(0)) || matches!(c, Some(ref r) if r != &Ok(0));
        if one_failed && failed_at.is_none() {
            failed_at = Some(Instant::now());
            for (slot, child) in [(&p, &*plant), (&c, &*ctl)] {
                if slot.is_none() {
                    terminate(child);
                }
            }
        }
        let overdue = start.elapsed() > limit
            || failed_at.is_some_and(|t| t.elapsed() > Duration::from_secs(3))
            || (p.is_some() && c.is_none() && start.elapsed() > limit / 2);
        if overdue {
            for (slot, child, name) in [
                (&mut p, &mut *plant, "plant-sim"),
                (&mut c, &mut *ctl, "rt-loop"),
            ] {
                if slot.is_none() {
                    let _ = child.kill();
                    let _ = child.wait();
                    *slot = Some(Err(format!("{name} did not exit in time: killed")));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn terminate(child: &Child) {
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
}

/// Designs the scenario's gain on the host (`grasp-design gains SCENARIO --out FILE`), the
/// table rt-loop runs on.
fn make_gains(a: &Args, bin: &Path) -> Result<PathBuf, String> {
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let file = a.out.join("gains.json");
    let exe = bin.join("grasp-design");
    let out = Command::new(&exe)
        .arg("gains")
        .arg(&a.scenario)
        .arg("--out")
        .arg(&file)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("starting {}: {e}", exe.display()))?;
    if !out.status.success() {
        return Err(format!(
            "designing the gain: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(file)
}

fn run_once(
    a: &Args,
    bin: &Path,
    gains: &Path,
    s: &Scenario,
    label: &str,
    lqr_alone: bool,
) -> Result<Run, String> {
    let dir = a.out.join(label);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let run_id = grasp_ipc::unique_run_id();
    let wait = arg_name(&a.wait);
    let mut ctl = Command::new(bin.join("rt-loop"));
    ctl.arg(&a.scenario)
        .args(["--run-id", &run_id, "--wait", &wait])
        .arg("--gains")
        .arg(gains)
        .arg("--report")
        .arg(dir.join("rt-report.json"))
        .stdin(Stdio::null());
    if lqr_alone {
        ctl.args(["--policy", "none"]);
    }
    if a.pin {
        ctl.args(["--cpu", "1"]);
    }
    let mut ctl = ctl
        .spawn()
        .map_err(|e| format!("starting {}: {e}", bin.join("rt-loop").display()))?;
    let mut plant = Command::new(bin.join("plant-sim"));
    plant
        .arg(&a.scenario)
        .args([
            "--run-id",
            &run_id,
            "--wait",
            &wait,
            "--mode",
            &arg_name(&a.mode),
        ])
        .arg("--out")
        .arg(&dir)
        .args(["--progress", "--label", &format!("{} {label}", s.name)])
        .stdin(Stdio::null());
    if a.pin {
        plant.args(["--cpu", "0"]);
    }
    let mut plant = match plant.spawn() {
        Ok(p) => p,
        Err(e) => {
            let _ = ctl.kill();
            let _ = ctl.wait();
            return Err(format!("starting {}: {e}", bin.join("plant-sim").display()));
        }
    };
    // Generous: lockstep runs take well under a second per 1000 cycles here.
    let limit = Duration::from_secs_f64(60.0 + 3.0 * s.run.duration_s);
    let (pc, cc) = wait_pair(&mut plant, &mut ctl, limit);
    match (pc, cc) {
        (Ok(0), Ok(0)) => {}
        (p, c) => {
            return Err(format!(
                "{label} run failed: plant-sim {p:?}, rt-loop {c:?}"
            ))
        }
    }
    let read_json = |p: PathBuf| -> Result<Value, String> {
        let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
    };
    let plant = read_json(dir.join("plant-summary.json"))?;
    let controller = read_json(dir.join("rt-report.json"))?;
    let records = trajectory::read(&dir.join("trajectory.csv")).map_err(|e| e.to_string())?;
    Ok(Run {
        dir,
        plant,
        controller,
        records,
    })
}

fn figures(s: &Scenario, r: &Run) -> Value {
    let rows = &r.records;
    let k_min = rows.iter().map(|x| x.row.k_n).fold(f64::INFINITY, f64::min);
    let k_max = rows
        .iter()
        .map(|x| x.row.k_n)
        .fold(f64::NEG_INFINITY, f64::max);
    let last = rows.last().map(|x| x.row).unwrap_or_default();
    json!({
        "cycles": r.plant["cycles"],
        "settling_time_s": trajectory::settling_time_s(rows, s.run.initial_state, s.run.target),
        "max_friction_angle_deg": trajectory::max_friction_angle_deg(rows),
        "pulling_periods": trajectory::pulling_periods(rows),
        "final_friction_angles_deg": last.theta_deg,
        "k_n": {"min": k_min, "max": k_max, "final": last.k_n},
        "final_state": last.state,
        "slip_events": r.plant["slip_events"],
        "contact_losses": r.plant["contact_losses"],
        "late_commands": r.plant["late_commands"],
        "latency_us": r.plant["latency_us"],
        "compute_ns": r.controller["compute_ns"],
        "mode": r.plant["mode"],
        "wait": r.plant["wait"],
        "policy": r.controller["policy"],
        "rt": {"plant": r.plant["rt"], "controller": r.controller["rt"]},
        "trajectory": r.dir.join("trajectory.csv").display().to_string(),
    })
}

fn main() -> ExitCode {
    let a = Args::parse();
    let s = match Scenario::load(&a.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("grasp-demo: error: {e}");
            return ExitCode::from(2);
        }
    };
    let bin = match &a.bin_dir {
        Some(b) => b.clone(),
        None => match std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
        {
            Some(b) => b,
            None => {
                eprintln!("grasp-demo: error: cannot find my own folder; pass --bin-dir");
                return ExitCode::from(2);
            }
        },
    };
    let runs = make_gains(&a, &bin).and_then(|g| {
        run_once(&a, &bin, &g, &s, "optimized", false)
            .and_then(|o| run_once(&a, &bin, &g, &s, "unoptimized", true).map(|u| (o, u)))
    });
    let (opt, unopt) = match runs {
        Ok(r) => r,
        Err(e) => {
            eprintln!("grasp-demo: error: {e}");
            return ExitCode::from(3);
        }
    };
    let mut summary = figures(&s, &opt);
    summary["scenario"] = json!(s.name);
    summary["unoptimized"] = figures(&s, &unopt);
    let top = a.out.join("trajectory.csv");
    if let Err(e) = std::fs::copy(opt.dir.join("trajectory.csv"), &top) {
        eprintln!("grasp-demo: error: {}: {e}", top.display());
        return ExitCode::from(1);
    }
    if !a.no_plots {
        let o: Vec<plot::TrajRow> = opt.records.iter().map(|r| r.row).collect();
        let u: Vec<plot::TrajRow> = unopt.records.iter().map(|r| r.row).collect();
        match plot::write_figures(&a.out, &o, &u, &format!("scenario '{}'", s.name)) {
            Ok(files) => {
                summary["figures"] = json!(files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>())
            }
            Err(e) => {
                eprintln!("grasp-demo: error: figures: {e}");
                return ExitCode::from(1);
            }
        }
    }
    let path = a.out.join("summary.json");
    if let Err(e) = std::fs::write(&path, format!("{summary:#}\n")) {
        eprintln!("grasp-demo: error: {}: {e}", path.display());
        return ExitCode::from(1);
    }
    let f = |v: &Value, k: &str| v[k].to_string();
    eprintln!("\n{:<28} {:>14} {:>14}", "", "optimized", "LQR alone");
    for (name, key) in [
        ("settling time, s", "settling_time_s"),
        ("max friction angle, deg", "max_friction_angle_deg"),
        ("periods pulling", "pulling_periods"),
        ("slip events", "slip_events"),
        ("contact losses", "contact_losses"),
        ("late commands", "late_commands"),
    ] {
        eprintln!(
            "{name:<28} {:>14} {:>14}",
            f(&summary, key),
            f(&summary["unoptimized"], key)
        );
    }
    eprintln!(
        "latency p50/p99 us: {} / {}; written to {}",
        summary["latency_us"]["p50"],
        summary["latency_us"]["p99"],
        path.display()
    );
    ExitCode::SUCCESS
}
