//! `bench-report`: merges the compute (criterion), IPC and loop-timing results into
//! `report.json`, writes `BENCHMARKS.md` and draws the latency distribution plot.

use std::path::PathBuf;
use std::process::ExitCode;

use benches::baselines::ClarabelLeastSqueeze;
use benches::problems::problem_set;
use benches::{machine, plot, report, BenchError};
use clap::Parser;
use serde_json::{json, Value};

/// Merges the benchmark results into report.json, BENCHMARKS.md and the latency plot.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// The JSON of `ipc-latency`.
    #[arg(long)]
    ipc: PathBuf,
    /// The JSON of `loop-timing`.
    #[arg(long = "loop")]
    loop_timing: PathBuf,
    /// Criterion's output directory (CRITERION_HOME of the compute bench).
    #[arg(long)]
    criterion: PathBuf,
    /// Output directory for report.json and latency.png/svg.
    #[arg(long, default_value = "bench-out")]
    out: PathBuf,
    /// Where to write the Markdown report.
    #[arg(long)]
    markdown: PathBuf,
    /// Also copy the SVG plot here (e.g. next to BENCHMARKS.md, for the committed figures).
    #[arg(long)]
    figure_copy: Option<PathBuf>,
    /// This was a quick run.
    #[arg(long)]
    quick: bool,
    /// Load averages (1, 5, 15 min) at the start of the run, as in /proc/loadavg.
    #[arg(long, num_args = 3)]
    load_start: Vec<f64>,
    /// Hypervisor steal (ms since boot, /proc/stat) at the start of the run.
    #[arg(long)]
    steal_start_ms: Option<u64>,
    /// A file of `step l1 l5 l15` lines: the load average before each step.
    #[arg(long)]
    load_log: Option<PathBuf>,
    /// Load averages at the end of the run (default: as now; give them to re-render a report
    /// from the files of an earlier run).
    #[arg(long, num_args = 3)]
    load_end: Vec<f64>,
    /// Hypervisor steal during the run, ms, when already known (re-rendering an earlier run);
    /// overrides --steal-start-ms.
    #[arg(long)]
    steal_ms: Option<u64>,
    /// Wall time of the whole run, s.
    #[arg(long)]
    wall_time_s: Option<f64>,
}

fn read(path: &PathBuf) -> Result<Value, BenchError> {
    let text = std::fs::read_to_string(path).map_err(BenchError::io_path("reading", path))?;
    serde_json::from_str(&text).map_err(|e| BenchError::parse(path, e))
}

/// Mean interior-point iterations of Clarabel on the problem set.
fn clarabel_iterations() -> Result<f64, BenchError> {
    let set = problem_set()?;
    let first = set
        .problems
        .first()
        .ok_or_else(|| BenchError::Config("empty problem set".into()))?;
    let lp = ClarabelLeastSqueeze::new(&first.lines, &set.limits)?;
    let mut total = 0u64;
    for p in &set.problems {
        total += u64::from(lp.solve_cold(&p.lines, &set.limits)?.iterations);
    }
    Ok(total as f64 / set.problems.len().max(1) as f64)
}

/// Reads the `step l1 l5 l15` lines the script wrote.
fn load_log(path: &PathBuf) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let step = it.next()?;
            let l1: f64 = it.next()?.parse().ok()?;
            Some(json!({"step": step, "load_1min": l1}))
        })
        .collect()
}

fn run(a: &Args) -> Result<(), BenchError> {
    let ipc = read(&a.ipc)?;
    let lt = read(&a.loop_timing)?;
    let est = report::read_criterion(&a.criterion)?;
    let compute_rt = read(&a.criterion.join("rt.json")).unwrap_or(Value::Null);
    let compute = report::compute_json(&est, clarabel_iterations().ok(), compute_rt);
    let targets = report::targets(&compute, &ipc, &lt);
    // The machine as the IPC run saw it (with its RT grant), else as now.
    let mut machine = ipc["machine"].clone();
    if machine.is_null() {
        machine = machine::machine_json(None);
    }
    let steal = a.steal_ms.or_else(|| {
        a.steal_start_ms
            .zip(machine::steal_ms())
            .map(|(s, e)| e.saturating_sub(s))
    });
    let load_end = if a.load_end.len() == 3 {
        Some(json!(a.load_end))
    } else {
        machine::load_average().map(|l| json!(l))
    };
    let mut r = json!({
        "schema": "grasp-benches/1",
        "date": report::utc_date(),
        "quick": a.quick,
        "wall_time_min": a.wall_time_s.map(|s| (s / 6.0).round() / 10.0),
        "machine": machine,
        "load_average_start": if a.load_start.len() == 3 { json!(a.load_start) } else { Value::Null },
        "load_average_end": load_end,
        "hypervisor_steal_ms": steal,
        "load_by_step": a.load_log.as_ref().map(load_log).unwrap_or_default(),
        "compute": compute,
        "ipc": ipc,
        "loop_timing": lt,
        "targets": targets,
    });
    let notes = report::notes(&r);
    if let Value::Object(m) = &mut r {
        m.insert("notes".into(), json!(notes));
    }
    std::fs::create_dir_all(&a.out).map_err(BenchError::io_path("creating", &a.out))?;
    let json_path = a.out.join("report.json");
    std::fs::write(&json_path, format!("{r:#}\n"))
        .map_err(BenchError::io_path("writing", &json_path))?;
    let curves = report::curves(&r["ipc"]);
    let title = format!(
        "IPC round trip, 80 B request / 328 B reply, 2 pinned cores ({}, {})",
        r["machine"]["cpu_model"].as_str().unwrap_or("?"),
        r["date"].as_str().unwrap_or("?")
    );
    match plot::write_latency_plot(&a.out.join("latency"), &curves, &title) {
        Ok([png, svg]) => {
            eprintln!(
                "bench-report: wrote {} and {}",
                png.display(),
                svg.display()
            );
            if let Some(dst) = &a.figure_copy {
                std::fs::copy(&svg, dst)
                    .map_err(BenchError::io_path("copying the plot to", dst))?;
                if let Value::Object(m) = &mut r {
                    m.insert("figure".into(), json!(dst.display().to_string()));
                }
            }
        }
        Err(e) => eprintln!("bench-report: no plot: {e}"),
    }
    std::fs::write(&a.markdown, report::markdown(&r))
        .map_err(BenchError::io_path("writing", &a.markdown))?;
    eprintln!(
        "bench-report: wrote {} and {}",
        json_path.display(),
        a.markdown.display()
    );
    for t in r["targets"].as_array().into_iter().flatten() {
        let res = match t["met"].as_bool() {
            Some(true) => "met   ",
            Some(false) => "MISSED",
            None => "n/a   ",
        };
        eprintln!(
            "  {res} {}: {}",
            t["target"].as_str().unwrap_or("?"),
            t["by"].as_str().unwrap_or("")
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench-report: error: {e}");
            ExitCode::from(3)
        }
    }
}
