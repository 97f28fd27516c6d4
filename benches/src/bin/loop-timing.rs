//! `loop-timing`: wake-up lateness and deadline misses of the real-time loop.
//!
//! For each rate (1 kHz and 10 kHz) it writes a copy of the scenario with that `[control]
//! rate_hz` and the run's `[run] duration_s`, starts `rt-loop` (pinned to cpu 1) and
//! `plant-sim --mode realtime` (pinned to cpu 0), both asking for SCHED_FIFO 80, and reads the
//! plant's `plant-summary.json`: how late each period's sensor sample went out after its
//! absolute deadline (p50, p99, p99.9, max), the periods whose sample went out a whole period or
//! more late (deadline misses), and the commands that missed their period (late commands).
//!
//! Then, on the same machine in the same run, the reference: `cyclictest -m -p 80 -i 1000 -l N
//! -q` (and `-i 100` for 10 kHz) over the same number of periods, parsing its min, average and
//! max wake-up latency. If cyclictest is not installed (Debian package rt-tests), that row is
//! skipped and the JSON says so.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use benches::{machine, paths, BenchError};
use clap::{Parser, ValueEnum};
use serde_json::{json, Value};

/// Wake-up lateness and deadline misses of plant-sim (realtime mode) against rt-loop at 1 kHz
/// and 10 kHz, next to cyclictest on the same machine.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Short run for CI (3 s at 1 kHz, 2 s at 10 kHz).
    #[arg(long)]
    quick: bool,
    /// Write the results (JSON) to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Seconds at 1 kHz (default 60; 3 with --quick).
    #[arg(long)]
    duration_1k: Option<f64>,
    /// Seconds at 10 kHz (default 20; 2 with --quick).
    #[arg(long)]
    duration_10k: Option<f64>,
    /// How both processes wait for the other's sample.
    #[arg(long, value_enum, default_value_t = Wait::Event)]
    wait: Wait,
    /// SCHED_FIFO priority for both processes and cyclictest.
    #[arg(long, default_value_t = 80)]
    fifo: i32,
    /// Skip cyclictest.
    #[arg(long)]
    no_cyclictest: bool,
    /// The rt-loop binary (default: next to this binary).
    #[arg(long)]
    rt_loop: Option<PathBuf>,
    /// The plant-sim binary (default: next to this binary).
    #[arg(long)]
    plant_sim: Option<PathBuf>,
    /// The scenario to run (default: scenarios/paper.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Wait {
    Event,
    BusyPoll,
}

impl Wait {
    fn arg(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::BusyPoll => "busy-poll",
        }
    }
}

/// The scenario text with `[control] rate_hz` and `[run] duration_s` replaced.
fn scenario_copy(src: &Path, rate_hz: f64, duration_s: f64) -> Result<String, BenchError> {
    let text = std::fs::read_to_string(src).map_err(BenchError::io_path("reading", src))?;
    let mut v: toml::Table = text.parse().map_err(|e| BenchError::parse(src, e))?;
    let mut set = |table: &str, key: &str, value: f64| -> Result<(), BenchError> {
        let t = v
            .get_mut(table)
            .and_then(toml::Value::as_table_mut)
            .ok_or_else(|| BenchError::parse(src, format!("no [{table}] table")))?;
        t.insert(key.to_string(), toml::Value::Float(value));
        Ok(())
    };
    set("control", "rate_hz", rate_hz)?;
    set("run", "duration_s", duration_s)?;
    toml::to_string(&v).map_err(|e| BenchError::parse(src, e))
}

fn stderr_tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(6)..].join("\n")
}

fn read_json(path: &Path) -> Result<Value, BenchError> {
    let text = std::fs::read_to_string(path).map_err(BenchError::io_path("reading", path))?;
    serde_json::from_str(&text).map_err(|e| BenchError::parse(path, e))
}

struct Bins {
    rt_loop: PathBuf,
    plant_sim: PathBuf,
    scenario: PathBuf,
}

fn run_loop(
    bins: &Bins,
    args: &Args,
    rate_hz: f64,
    duration_s: f64,
    dir: &Path,
) -> Result<Value, BenchError> {
    let label = format!("loop-timing {} kHz", rate_hz / 1000.0);
    let scen = dir.join(format!("scenario-{rate_hz}.toml"));
    std::fs::write(&scen, scenario_copy(&bins.scenario, rate_hz, duration_s)?)
        .map_err(BenchError::io_path("writing", &scen))?;
    let out = dir.join(format!("out-{rate_hz}"));
    let run_id = grasp_ipc::unique_run_id();
    let fifo = args.fifo.to_string();
    let ctl_err = dir.join(format!("rt-loop-{rate_hz}.stderr"));
    let ctl_report = dir.join(format!("rt-loop-{rate_hz}.json"));
    let ctl_stderr =
        std::fs::File::create(&ctl_err).map_err(BenchError::io_path("creating", &ctl_err))?;
    let mut ctl = Command::new(&bins.rt_loop)
        .arg(&scen)
        .args(["--run-id", &run_id, "--mode", "realtime"])
        .args(["--wait", args.wait.arg(), "--cpu", "1"])
        .args(["--fifo", &fifo])
        .arg("--report")
        .arg(&ctl_report)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(ctl_stderr)
        .spawn()
        .map_err(|e| BenchError::child("rt-loop", format!("cannot start: {e}")))?;
    let progress = std::io::stderr().is_terminal();
    let mut plant = Command::new(&bins.plant_sim);
    plant
        .arg(&scen)
        .args([
            "--run-id",
            &run_id,
            "--mode",
            "realtime",
            "--wait",
            args.wait.arg(),
        ])
        .args(["--cpu", "0", "--fifo", &fifo])
        .arg("--out")
        .arg(&out)
        .args(["--label", &label])
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    if progress {
        plant.arg("--progress");
    }
    eprintln!(
        "{label}: {duration_s} s of plant-sim --mode realtime against rt-loop ({} wait)",
        args.wait.arg()
    );
    let steal0 = machine::steal_ms();
    let status = plant.status();
    let steal = machine::steal_ms()
        .zip(steal0)
        .map(|(b, a)| b.saturating_sub(a));
    let plant_ok = matches!(&status, Ok(s) if s.success());
    // rt-loop ends with the plant's end-of-run sample (or when the plant is gone).
    let ctl_status = ctl.wait();
    if !plant_ok {
        return Err(BenchError::child(
            "plant-sim",
            format!("{status:?}; rt-loop said: {}", stderr_tail(&ctl_err)),
        ));
    }
    if !matches!(&ctl_status, Ok(s) if s.success()) {
        return Err(BenchError::child(
            "rt-loop",
            format!("{ctl_status:?}: {}", stderr_tail(&ctl_err)),
        ));
    }
    let summary = read_json(&out.join("plant-summary.json"))?;
    let ctl_rep = read_json(&ctl_report).unwrap_or(Value::Null);
    let _ = std::fs::remove_dir_all(&out);
    let wl = &summary["wakeup_lateness_us"];
    eprintln!(
        "{label}: wake-up lateness p50 {} us, p99 {} us, max {} us; {} deadline misses, {} late commands",
        wl["p50"], wl["p99"], wl["max"], summary["deadline_misses"], summary["late_commands"]
    );
    Ok(json!({
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "wait": args.wait.arg(),
        "cycles": summary["cycles"],
        "wakeup_lateness_us": {
            "unit": "us",
            "p50": wl["p50"], "p99": wl["p99"], "p999": wl["p999"], "max": wl["max"],
            "samples": wl["samples"],
        },
        "deadline_misses": summary["deadline_misses"],
        "late_commands": summary["late_commands"],
        "command_timeouts": summary["command_timeouts"],
        "round_trip_us": summary["latency_us"],
        "plant_rt": summary["rt"],
        "hypervisor_steal_ms": steal,
        "controller_rt": ctl_rep.get("rt").cloned().unwrap_or(Value::Null),
    }))
}

/// Parses cyclictest's summary line `T: 0 (pid) P:80 I:1000 C: 60000 Min: 2 Act: 3 Avg: 3 Max: 45`.
fn parse_cyclictest(out: &str) -> Option<(u64, f64, f64, f64)> {
    let line = out
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with("T:"))?;
    let field = |name: &str| -> Option<f64> {
        let rest = line.split(name).nth(1)?;
        rest.split_whitespace().next()?.parse().ok()
    };
    Some((
        field("C:")? as u64,
        field("Min:")?,
        field("Avg:")?,
        field("Max:")?,
    ))
}

fn cyclictest(args: &Args, rate_hz: f64, duration_s: f64) -> Value {
    let interval_us = (1e6 / rate_hz).round() as u64;
    let loops = (duration_s * rate_hz).round() as u64;
    let argv = [
        "-m".to_string(),
        "-p".into(),
        args.fifo.to_string(),
        "-i".into(),
        interval_us.to_string(),
        "-l".into(),
        loops.to_string(),
        "-q".into(),
    ];
    let command = format!("cyclictest {}", argv.join(" "));
    eprintln!(
        "loop-timing {} kHz: {command} ({duration_s} s)",
        rate_hz / 1000.0
    );
    let steal0 = machine::steal_ms();
    let out = Command::new("cyclictest")
        .args(&argv)
        .stdin(Stdio::null())
        .output();
    let steal = machine::steal_ms()
        .zip(steal0)
        .map(|(b, a)| b.saturating_sub(a));
    let out = match out {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!("loop-timing: cyclictest is not installed (Debian package rt-tests: apt-get install rt-tests): skipping its row");
            return json!({"rate_hz": rate_hz, "command": command, "skipped": "cyclictest is not installed (Debian package rt-tests)"});
        }
        Err(e) => {
            return json!({"rate_hz": rate_hz, "command": command, "skipped": format!("cannot run cyclictest: {e}")})
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    match parse_cyclictest(&text) {
        Some((count, min, avg, max)) if out.status.success() => {
            eprintln!(
                "loop-timing {} kHz: cyclictest min {min} us, avg {avg} us, max {max} us over {count} loops",
                rate_hz / 1000.0
            );
            json!({
                "rate_hz": rate_hz, "command": command, "loops": count,
                "latency_us": {"unit": "us", "min": min, "avg": avg, "max": max},
                "hypervisor_steal_ms": steal,
            })
        }
        _ => {
            let err = String::from_utf8_lossy(&out.stderr);
            eprintln!(
                "loop-timing: cyclictest failed ({}): {}",
                out.status,
                err.trim()
            );
            json!({"rate_hz": rate_hz, "command": command,
                   "skipped": format!("cyclictest failed ({}): {}", out.status, err.trim())})
        }
    }
}

fn run(args: &Args) -> Result<Value, BenchError> {
    let d1 = args
        .duration_1k
        .unwrap_or(if args.quick { 3.0 } else { 60.0 });
    let d10 = args
        .duration_10k
        .unwrap_or(if args.quick { 2.0 } else { 20.0 });
    for d in [d1, d10] {
        if !(d.is_finite() && d > 0.0) {
            return Err(BenchError::Config("durations must be numbers > 0".into()));
        }
    }
    let bins = Bins {
        rt_loop: match &args.rt_loop {
            Some(p) => p.clone(),
            None => paths::sibling_binary("rt-loop", "rt-loop")?,
        },
        plant_sim: match &args.plant_sim {
            Some(p) => p.clone(),
            None => paths::sibling_binary("plant-sim", "plant-sim")?,
        },
        scenario: args
            .scenario
            .clone()
            .unwrap_or_else(paths::default_scenario),
    };
    let dir = paths::temp_dir("loop")?;
    let machine = machine::machine_json(None);
    let mut loops = Vec::new();
    let mut cyclic = Vec::new();
    for (rate, d) in [(1000.0, d1), (10_000.0, d10)] {
        let r = run_loop(&bins, args, rate, d, &dir);
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(e);
            }
        };
        loops.push(r);
        if !args.no_cyclictest {
            cyclic.push(cyclictest(args, rate, d));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(json!({
        "tool": "loop-timing",
        "quick": args.quick,
        "machine": machine,
        "loops": loops,
        "cyclictest": cyclic,
    }))
}

fn main() -> ExitCode {
    let args = Args::parse();
    benches::report::finish("loop-timing", run(&args), args.json.as_deref())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_cyclictest_summary() {
        let out = "# /dev/cpu_dma_latency set to 0us\nT: 0 (20471) P:80 I:1000 C:   2000 Min:     17 Act:   76 Avg:   29 Max:    5354\n";
        assert_eq!(parse_cyclictest(out), Some((2000, 17.0, 29.0, 5354.0)));
        assert_eq!(parse_cyclictest("nothing"), None);
    }

    #[test]
    fn scenario_copy_sets_rate_and_duration() {
        let src = paths::workspace_root().join("scenarios/paper.toml");
        let text = scenario_copy(&src, 10_000.0, 2.5).unwrap();
        let v: toml::Table = text.parse().unwrap();
        assert_eq!(v["control"]["rate_hz"].as_float(), Some(10_000.0));
        assert_eq!(v["run"]["duration_s"].as_float(), Some(2.5));
    }
}
