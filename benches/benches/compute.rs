//! Compute benchmarks (criterion): the controller step in `f32` and `f64`, the min-max alone,
//! each grip policy, and the baselines on the same problems: golden-section search over k for
//! the min-max, and Clarabel on the least-squeeze LP (a new solver per call, and one solver whose
//! data is overwritten).
//!
//! Every benchmark cycles through the same [`PROBLEM_COUNT`] problems
//! (`benches::problems`), one problem per call, so the figure is the time per call on a mix of
//! states rather than on one state the branch predictor has learnt.
//!
//! `cargo bench -p benches --bench compute` (criterion options after `--`, e.g. `--quick`).
//!
//! With the environment variable `GRASP_BENCH_CPU=N` the bench pins itself to cpu N and asks for
//! SCHED_FIFO 80 and mlockall first (as `scripts/bench` does), so that other work on the machine
//! does not preempt the measurement; what was granted is written to `rt.json` in
//! `CRITERION_HOME` when that is set.

use std::hint::black_box;
use std::process::ExitCode;

use benches::baselines::{golden_section_minmax, ClarabelLeastSqueeze, GOLDEN_TOLERANCE_N};
use benches::problems::{problem_set, ProblemSet, PROBLEM_COUNT};
use benches::BenchError;
use criterion::Criterion;
use grasp_core::controller::Controller;
use grasp_core::gains;
use grasp_core::minmax::solve_lines;
use grasp_core::policy::{GripPolicy, PreparedLimits};

const MASK: usize = PROBLEM_COUNT - 1;

fn controllers<T: grasp_core::Real>() -> Result<[(&'static str, Controller<T>); 2], BenchError> {
    let build = |p: GripPolicy| {
        Controller::<T>::with_policy(&gains::PAPER, p)
            .map_err(|e| BenchError::Config(format!("controller: {e}")))
    };
    Ok([
        ("min_max", build(GripPolicy::MinMax)?),
        ("least_squeeze", build(GripPolicy::LeastSqueeze)?),
    ])
}

fn bench_steps(c: &mut Criterion, set: &ProblemSet) -> Result<(), BenchError> {
    let states64: Vec<[f64; 6]> = set.problems.iter().map(|p| p.state).collect();
    let states32: Vec<[f32; 6]> = states64.iter().map(|s| s.map(|v| v as f32)).collect();
    let mut g = c.benchmark_group("step");
    for (name, ctrl) in controllers::<f64>()? {
        let mut i = 0usize;
        g.bench_function(format!("f64_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) & MASK;
                black_box(ctrl.step(black_box(&states64[i])))
            })
        });
    }
    for (name, ctrl) in controllers::<f32>()? {
        let mut i = 0usize;
        g.bench_function(format!("f32_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) & MASK;
                black_box(ctrl.step(black_box(&states32[i])))
            })
        });
    }
    g.finish();
    Ok(())
}

fn bench_minmax(c: &mut Criterion, set: &ProblemSet) {
    let lines: Vec<_> = set.problems.iter().map(|p| p.lines).collect();
    let mut g = c.benchmark_group("minmax");
    let mut i = 0usize;
    g.bench_function("exact_f64", |b| {
        b.iter(|| {
            i = (i + 1) & MASK;
            black_box(solve_lines(black_box(&lines[i])))
        })
    });
    let max = set.limits.max_grip_force_n;
    g.bench_function("golden_section_f64", |b| {
        b.iter(|| {
            i = (i + 1) & MASK;
            black_box(golden_section_minmax(
                black_box(&lines[i]),
                max,
                GOLDEN_TOLERANCE_N,
            ))
        })
    });
    g.finish();
}

fn bench_policies(c: &mut Criterion, set: &ProblemSet) {
    let lines: Vec<_> = set.problems.iter().map(|p| p.lines).collect();
    // Prepared once, as the controller step does (one atan and one tan).
    let limits = PreparedLimits::new(&set.limits);
    let mut g = c.benchmark_group("policy");
    for (name, policy) in [
        ("none", GripPolicy::None),
        ("paper_rule", GripPolicy::PaperRule),
        ("min_max", GripPolicy::MinMax),
        ("least_squeeze", GripPolicy::LeastSqueeze),
    ] {
        let mut i = 0usize;
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) & MASK;
                black_box(policy.decide_prepared(black_box(&lines[i]), &limits))
            })
        });
    }
    g.finish();
}

fn bench_clarabel(c: &mut Criterion, set: &ProblemSet) -> Result<(), BenchError> {
    let lines: Vec<_> = set.problems.iter().map(|p| p.lines).collect();
    let first = lines
        .first()
        .ok_or_else(|| BenchError::Config("empty problem set".into()))?;
    let mut lp = ClarabelLeastSqueeze::new(first, &set.limits)?;
    // Solve each problem once outside the timing, so that a failure is an error, not a figure.
    for l in &lines {
        lp.solve_cold(l, &set.limits)?;
        lp.solve_reuse(l, &set.limits)?;
    }
    let mut g = c.benchmark_group("clarabel");
    let mut i = 0usize;
    g.bench_function("least_squeeze_lp_new_solver", |b| {
        b.iter(|| {
            i = (i + 1) & MASK;
            black_box(lp.solve_cold(black_box(&lines[i]), &set.limits).ok())
        })
    });
    g.bench_function("least_squeeze_lp_reused_solver", |b| {
        b.iter(|| {
            i = (i + 1) & MASK;
            black_box(lp.solve_reuse(black_box(&lines[i]), &set.limits).ok())
        })
    });
    g.finish();
    Ok(())
}

/// Pins and raises the priority when `GRASP_BENCH_CPU` asks for it; records the grant.
fn realtime_setup() -> Result<(), BenchError> {
    let Some(cpu) = std::env::var_os("GRASP_BENCH_CPU") else {
        return Ok(());
    };
    let cpu: usize = cpu
        .to_string_lossy()
        .trim()
        .parse()
        .map_err(|_| BenchError::Config("GRASP_BENCH_CPU must be a cpu number".into()))?;
    let grant = grasp_rt::setup(Some(cpu), Some(80));
    for r in &grant.refusals {
        eprintln!("compute bench: {r}");
    }
    if let Some(home) = std::env::var_os("CRITERION_HOME") {
        let dir = std::path::PathBuf::from(home);
        std::fs::create_dir_all(&dir).map_err(BenchError::io_path("creating", &dir))?;
        let path = dir.join("rt.json");
        std::fs::write(&path, benches::machine::grant_json(&grant).to_string())
            .map_err(BenchError::io_path("writing", &path))?;
    }
    Ok(())
}

fn run() -> Result<(), BenchError> {
    realtime_setup()?;
    let set = problem_set()?;
    let mut c = Criterion::default().configure_from_args();
    bench_steps(&mut c, &set)?;
    bench_minmax(&mut c, &set);
    bench_policies(&mut c, &set);
    bench_clarabel(&mut c, &set)?;
    c.final_summary();
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("compute bench: error: {e}");
            ExitCode::from(2)
        }
    }
}
