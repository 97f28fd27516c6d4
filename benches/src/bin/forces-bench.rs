//! `forces-bench`: the k-finger force distribution of `grasp_core::forces` against Clarabel on
//! the same random grasps (`benches::forces_ref`), per k = 2..6.
//!
//! For each k it draws `--count` problems (default 400, seed `--seed`, default 1) and times,
//! one call per problem, each problem in turn:
//!
//! * least force: `distribute` (f64) against Clarabel on the least-force LP;
//! * min-max: `distribute` (f64) against the same bisection (40 steps, the core's f64 count) on
//!   Clarabel feasibility programs (`forces_ref::clarabel_minmax`).
//!
//! Clarabel builds a new solver for each program (the pattern changes with k and with the
//! objective). Every call is timed alone (`Instant` around it); the figures are the median, p90
//! and p99 over the calls, in microseconds, and the ratio of the medians (Clarabel / core).
//! Prints one JSON object per k and objective, then a table. Timing only: nothing is asserted.
//!
//! `cargo run --release -p benches --bin forces-bench -- [--count N] [--seed S]`

use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use benches::forces_ref::{clarabel_least_force, clarabel_minmax, random_problem, ForceProblem};
use benches::stats::{latency_histogram, record};
use benches::BenchError;
use grasp_core::forces::{distribute, Objective};
use hdrhistogram::Histogram;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde_json::json;

struct Row {
    k: usize,
    objective: &'static str,
    core: Histogram<u64>,
    clarabel: Histogram<u64>,
}

fn time_ns(f: impl FnOnce()) -> u64 {
    let t = Instant::now();
    f();
    t.elapsed().as_nanos() as u64
}

fn bench_k<const K: usize>(count: usize, seed: u64) -> Result<[Row; 2], BenchError> {
    let mut rng = StdRng::seed_from_u64(seed.wrapping_add(K as u64));
    let mut least = Vec::new();
    let mut minmax = Vec::new();
    while least.len() < count || minmax.len() < count {
        let p: ForceProblem<K> = random_problem(&mut rng);
        match p.objective {
            Objective::LeastForce { .. } if least.len() < count => least.push(p),
            Objective::MinMax if minmax.len() < count => minmax.push(p),
            _ => {}
        }
    }
    let mut rows = [
        Row {
            k: K,
            objective: "least-force",
            core: latency_histogram()?,
            clarabel: latency_histogram()?,
        },
        Row {
            k: K,
            objective: "min-max",
            core: latency_histogram()?,
            clarabel: latency_histogram()?,
        },
    ];
    for (row, set) in rows.iter_mut().zip([&least, &minmax]) {
        for p in set {
            let mut refused = None;
            let ns = time_ns(|| {
                refused = distribute(
                    black_box(&p.contacts),
                    black_box(p.wrench),
                    &p.objective,
                    &p.bounds,
                )
                .err();
            });
            if let Some(e) = refused {
                return Err(BenchError::Config(format!("core refused a problem: {e}")));
            }
            record(&mut row.core, ns);
            let mut failed = None;
            let ns = time_ns(|| {
                let r = match p.objective {
                    Objective::LeastForce { .. } => clarabel_least_force(p).map(|_| ()),
                    Objective::MinMax => clarabel_minmax(p, 40).map(|_| ()),
                };
                failed = r.err();
            });
            if let Some(e) = failed {
                return Err(e);
            }
            record(&mut row.clarabel, ns);
        }
    }
    Ok(rows)
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1000.0
}

fn run() -> Result<(), BenchError> {
    let mut count = 400usize;
    let mut seed = 1u64;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .and_then(|v| v.parse::<u64>().ok())
                .ok_or_else(|| BenchError::Config(format!("{name} needs a whole number")))
        };
        match a.as_str() {
            "--count" => count = value("--count")? as usize,
            "--seed" => seed = value("--seed")?,
            other => return Err(BenchError::Config(format!("unknown option {other}"))),
        }
    }
    let mut rows = Vec::new();
    rows.extend(bench_k::<2>(count, seed)?);
    rows.extend(bench_k::<3>(count, seed)?);
    rows.extend(bench_k::<4>(count, seed)?);
    rows.extend(bench_k::<5>(count, seed)?);
    rows.extend(bench_k::<6>(count, seed)?);
    for r in &rows {
        println!(
            "{}",
            json!({
                "k": r.k,
                "objective": r.objective,
                "calls": r.core.len(),
                "core_us": {"p50": us(&r.core, 0.5), "p90": us(&r.core, 0.9), "p99": us(&r.core, 0.99)},
                "clarabel_us": {"p50": us(&r.clarabel, 0.5), "p90": us(&r.clarabel, 0.9), "p99": us(&r.clarabel, 0.99)},
                "ratio_p50": us(&r.clarabel, 0.5) / us(&r.core, 0.5),
            })
        );
    }
    println!();
    println!(
        "{:>2} {:<12} {:>10} {:>10} {:>10} {:>12} {:>12} {:>12} {:>8}",
        "k", "objective", "core p50", "p90", "p99", "clarabel p50", "p90", "p99", "ratio"
    );
    for r in &rows {
        println!(
            "{:>2} {:<12} {:>8.1}us {:>8.1}us {:>8.1}us {:>10.1}us {:>10.1}us {:>10.1}us {:>7.1}x",
            r.k,
            r.objective,
            us(&r.core, 0.5),
            us(&r.core, 0.9),
            us(&r.core, 0.99),
            us(&r.clarabel, 0.5),
            us(&r.clarabel, 0.9),
            us(&r.clarabel, 0.99),
            us(&r.clarabel, 0.5) / us(&r.core, 0.5),
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("forces-bench: error: {e}");
            ExitCode::from(2)
        }
    }
}
