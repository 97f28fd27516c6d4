//! `grasp-demo`: the main job. Runs a scenario end to end with the two real processes, with and
//! without contact optimization, and writes the summary, the trajectories and the figures.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use grasp_config::{Scenario, TimingMode};
use grasp_demo::controller;
use grasp_demo::{plot, trajectory};
use grasp_ipc::WaitMode;
use grasp_records::{
    ControllerKind, KRange, PlantSummary, RtPair, RtReport, RunFigures, Summary, TrajectoryRow,
};

mod plant;
use plant::PlantKind;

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
    /// The plant: plant-sim (our model) or mujoco (plant-mujoco, MuJoCo's contacts; needs
    /// scripts/setup-python).
    #[arg(long, value_enum, default_value_t = PlantKind::Sim)]
    plant: PlantKind,
    /// The controller: rt-loop on the host (f64), or the PIL firmware under QEMU (f32) through
    /// grasp-bridge (builds the firmware for the scenario's gain table first).
    #[arg(long, value_enum, default_value_t = ControllerKind::Host)]
    controller: ControllerKind,
    /// A command line (split at spaces) that starts the controller's iceoryx2 end, rt-loop or
    /// grasp-bridge, e.g. in another network and mount namespace: `nsenter -t PID -m -n --`
    /// (scripts/two-hosts). QEMU is not wrapped: the bridge reaches it by a Unix socket in the
    /// run's folder.
    #[arg(long, value_name = "CMD")]
    controller_wrap: Option<String>,
    /// A command line (split at spaces) that starts the plant, as --controller-wrap.
    #[arg(long, value_name = "CMD")]
    plant_wrap: Option<String>,
    /// Run ids PREFIX-optimized and PREFIX-unoptimized instead of unique ones (so that a
    /// tunnel started beforehand can name the runs' services, see scripts/two-hosts).
    #[arg(long, value_name = "PREFIX")]
    run_id_prefix: Option<String>,
    /// Start the plant this many ms after the controller. Across a tunnel: the controller's
    /// host then has its bridges up before the plant's first sample, which Zenoh would drop
    /// if sent before the other side subscribed (scripts/two-hosts).
    #[arg(long, value_name = "MS", default_value_t = 0)]
    plant_after_ms: u64,
    /// Longest time a run may take, s (default: 60 s plus three times the scenario's duration).
    #[arg(long, value_name = "S")]
    time_limit_s: Option<f64>,
}

fn arg_name<T: ValueEnum>(v: &T) -> String {
    v.to_possible_value()
        .map_or_else(String::new, |p| p.get_name().to_string())
}

struct Run {
    dir: PathBuf,
    plant: PlantSummary,
    controller: RtReport,
    records: Vec<TrajectoryRow>,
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
    let mut plant_done_at: Option<Instant> = None;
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
        if p.is_some() && plant_done_at.is_none() {
            plant_done_at = Some(Instant::now());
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
            || plant_done_at.is_some_and(|t| t.elapsed() > Duration::from_secs(5));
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
    images: Option<&controller::Images>,
    bin: &Path,
    gains: &Path,
    s: &Scenario,
    label: &str,
    lqr_alone: bool,
) -> Result<Run, String> {
    let dir = a.out.join(label);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let run_id = a
        .run_id_prefix
        .as_ref()
        .map_or_else(grasp_ipc::unique_run_id, |p| format!("{p}-{label}"));
    let wait = arg_name(&a.wait);
    let mut started = controller::start(
        a.controller,
        images,
        &controller::Spec {
            bin,
            scenario: &a.scenario,
            gains,
            run_id: &run_id,
            wait: &wait,
            mode: &arg_name(&a.mode),
            dir: &dir,
            lqr_alone,
            pin: a.pin,
            wrap: a.controller_wrap.as_deref(),
        },
    )?;
    let ctl = &mut started.child;
    std::thread::sleep(Duration::from_millis(a.plant_after_ms));
    let mut plant = controller::wrapped(a.plant_wrap.as_deref(), &plant::program(a.plant, bin));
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
            return Err(format!(
                "starting {}: {e}",
                plant::program(a.plant, bin).display()
            ));
        }
    };
    // Generous: lockstep runs take well under a second per 1000 cycles here.
    let limit = Duration::from_secs_f64(
        a.time_limit_s
            .unwrap_or(60.0 + 3.0 * s.run.duration_s)
            .clamp(1.0, 86_400.0),
    );
    let (pc, cc) = wait_pair(&mut plant, ctl, limit);
    match (pc, cc) {
        (Ok(0), Ok(0)) => {}
        (p, c) => {
            return Err(format!(
                "{label} run failed: {} {p:?}, rt-loop {c:?}",
                plant::name(a.plant)
            ))
        }
    }
    let plant: PlantSummary =
        grasp_records::read_json(&dir.join("plant-summary.json")).map_err(|e| e.to_string())?;
    let controller: RtReport =
        grasp_records::read_json(&dir.join("rt-report.json")).map_err(|e| e.to_string())?;
    let records =
        grasp_records::read_trajectory(&dir.join("trajectory.csv")).map_err(|e| e.to_string())?;
    Ok(Run {
        dir,
        plant,
        controller,
        records,
    })
}

fn figures(s: &Scenario, r: &Run) -> RunFigures {
    let rows = &r.records;
    let k = rows.iter().map(|x| x.k_n);
    let last = rows.last().copied().unwrap_or_default();
    RunFigures {
        cycles: r.plant.cycles,
        settling_time_s: trajectory::settling_time_s(rows, s.run.initial_state, s.run.target),
        max_friction_angle_deg: trajectory::max_friction_angle_deg(rows),
        max_friction_angles_deg: trajectory::max_friction_angles_deg(rows),
        pulling_periods: trajectory::pulling_periods(rows),
        final_friction_angles_deg: trajectory::friction_angles_deg(&last),
        k_n: KRange {
            min: k.clone().fold(f64::INFINITY, f64::min),
            max: k.fold(f64::NEG_INFINITY, f64::max),
            r#final: last.k_n,
        },
        final_state: last.state(),
        slip_events: r.plant.slip_events,
        contact_losses: r.plant.contact_losses,
        late_commands: r.plant.late_commands,
        latency_us: r.plant.latency_us,
        compute_ns: r.controller.compute_ns,
        mode: r.plant.mode,
        wait: r.plant.wait,
        policy: r.controller.policy,
        rt: RtPair {
            plant: r.plant.rt.clone(),
            controller: r.controller.rt.clone(),
        },
        trajectory: r.dir.join("trajectory.csv"),
    }
}

/// The printed table: the figures of both runs, with the digits that carry meaning.
fn table(sum: &Summary) -> String {
    use std::fmt::Write as _;
    let (o, u) = (&sum.optimized, &sum.unoptimized);
    let settle = |f: &RunFigures| {
        f.settling_time_s
            .map_or("never".into(), |t| format!("{t:.3}"))
    };
    let deg = |v: f64| format!("{v:.2}");
    let each = |a: &[f64]| {
        a.iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let rows: [(&str, String, String); 10] = [
        ("settling time, s", settle(o), settle(u)),
        (
            "max friction angle, deg",
            deg(o.max_friction_angle_deg),
            deg(u.max_friction_angle_deg),
        ),
        (
            "max angle per finger, deg",
            each(&o.max_friction_angles_deg),
            each(&u.max_friction_angles_deg),
        ),
        (
            "final angles, deg",
            each(&o.final_friction_angles_deg),
            each(&u.final_friction_angles_deg),
        ),
        (
            "k final (min), N",
            format!("{:.3} ({:.3})", o.k_n.r#final, o.k_n.min),
            format!("{:.3} ({:.3})", u.k_n.r#final, u.k_n.min),
        ),
        (
            "periods pulling",
            o.pulling_periods.to_string(),
            u.pulling_periods.to_string(),
        ),
        (
            "slip events",
            o.slip_events.to_string(),
            u.slip_events.to_string(),
        ),
        (
            "contact losses",
            o.contact_losses.to_string(),
            u.contact_losses.to_string(),
        ),
        (
            "late commands",
            o.late_commands.to_string(),
            u.late_commands.to_string(),
        ),
        (
            "latency p50 / p99, us",
            format!("{:.2} / {:.2}", o.latency_us.p50, o.latency_us.p99),
            format!("{:.2} / {:.2}", u.latency_us.p50, u.latency_us.p99),
        ),
    ];
    let mut t = format!("\n{:<26} {:>18} {:>18}\n", "", "optimized", "LQR alone");
    for (name, a, b) in rows {
        let _ = writeln!(t, "{name:<26} {a:>18} {b:>18}");
    }
    t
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
    let images = match a.controller {
        ControllerKind::Host => Ok(None),
        ControllerKind::McuQemu => make_gains(&a, &bin)
            .and_then(|_| controller::build_images(&bin, &a.scenario, &a.out).map(Some)),
    };
    let runs = images.and_then(|img| {
        let img = img.as_ref();
        make_gains(&a, &bin).and_then(|g| {
            run_once(&a, img, &bin, &g, &s, "optimized", false)
                .and_then(|o| run_once(&a, img, &bin, &g, &s, "unoptimized", true).map(|u| (o, u)))
        })
    });
    let (opt, unopt) = match runs {
        Ok(r) => r,
        Err(e) => {
            eprintln!("grasp-demo: error: {e}");
            return ExitCode::from(3);
        }
    };
    let mut summary = Summary {
        scenario: s.name.clone(),
        controller: a.controller,
        plant: a.plant,
        gains: a.out.join("gains.json"),
        optimized: figures(&s, &opt),
        unoptimized: figures(&s, &unopt),
        figures: Vec::new(),
    };
    let top = a.out.join("trajectory.csv");
    if let Err(e) = std::fs::copy(opt.dir.join("trajectory.csv"), &top) {
        eprintln!("grasp-demo: error: {}: {e}", top.display());
        return ExitCode::from(1);
    }
    if !a.no_plots {
        match plot::write_figures(
            &a.out,
            &opt.records,
            &unopt.records,
            &format!("scenario '{}'", s.name),
        ) {
            Ok(files) => summary.figures = files,
            Err(e) => {
                eprintln!("grasp-demo: error: figures: {e}");
                return ExitCode::from(1);
            }
        }
    }
    let path = a.out.join("summary.json");
    if let Err(e) = grasp_records::write_json(&path, &summary) {
        eprintln!("grasp-demo: error: {e}");
        return ExitCode::from(1);
    }
    eprint!("{}", table(&summary));
    eprintln!("written to {}", path.display());
    ExitCode::SUCCESS
}
