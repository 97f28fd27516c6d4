//! `grasp-design`: gain design and single problems from JSON. See `grasp-design --help`.

use std::io::{self, Write};
use std::path::Path;
use std::process::ExitCode;

use grasp_config::Scenario;
use grasp_design::{cli_lqr, cli_minmax, gains, survey};

const HELP: &str = "\
grasp-design: host tool of the planar grasp controller

USAGE:
  grasp-design lqr                     one LQR problem, JSON on stdin
  grasp-design grip                    grip policies (internal force k), JSON lines on stdin
  grasp-design minmax                  friction-angle min-max problems, JSON lines on stdin
  grasp-design forces                  k-finger force distribution (2 to 6 contacts), JSON lines
  grasp-design gains SCENARIO [--out FILE | --rust]
                                       the gain of a scenario file: JSON, a gains file, or
                                       the table grasp-core compiles in
  grasp-design survey [--count N] [--seed S]
                                       how often the min-max is unbounded on random grasps

lqr
  stdin:  {\"a\":[[..]],\"b\":[[..]],\"q\":[[..]],\"r\":[[..]],\"n\":[[..]],\"discrete\":false}
          (\"n\" and \"discrete\" optional). Cost x'Qx + u'Ru + 2x'Nu, control u = -K x.
  stdout: {\"k\":[[..]],\"s\":[[..]],\"poles\":[[re,im],..]} (closed-loop poles of A - BK)
  Invalid input, or no stabilising solution: exit status 2 and a one-line reason on stderr.

minmax
  stdin, one problem a line: {\"r1\":[x,y],\"r2\":[x,y],\"n1\":[x,y],\"n2\":[x,y],\"f1\":[x,y],\"f2\":[x,y]}
          contact points, inward normals (normalised here), equilibrating forces.
  stdout, one answer a line:
          {\"status\":\"optimal\"|\"unbounded\"|\"infeasible\",\"k\":..,\"theta_deg\":..,\"theta1_deg\":..,\"theta2_deg\":..}
          P1 = f1 + k u, P2 = f2 - k u, u = (r1 - r2)/|r1 - r2|, theta_deg = max(theta1, theta2).
          Unbounded: k is null, theta_deg is the limit as |k| -> infinity.
          A bad line gets {\"error\":\"...\"} and the rest is still processed.

grip
  stdin, one problem a line: the six vectors of minmax, and
          \"mu\":.., \"margin_deg\":.., \"max_force_n\":.., \"policy\":\"none\"|\"paper-rule\"|\"min-max\"|\"least-squeeze\"
          friction coefficient, least-squeeze margin below the cone atan(mu) in degrees,
          force limit |k| <= max_force_n, grip policy.
  stdout, one answer a line:
          {\"k\":..,\"theta1_deg\":..,\"theta2_deg\":..,\"source\":\"..\",\"status\":\"..\",\"force_limited\":..}
          source: zero, crossing, limit, no_root, least_squeeze, best_effort, infeasible;
          status: held, slip_risk, pulling (against the cone atan(mu), without the margin).
          A bad line gets {\"error\":\"...\"} naming the field, and the rest is still processed.

forces
  stdin, one problem a line:
          {\"contacts\":[{\"r\":[x,y],\"n\":[nx,ny]},..],\"wrench\":[fx,fy,tau],
           \"objective\":\"min-max\"|\"least-force\",\"mu\":..,\"margin_deg\":..,
           \"min_normal_n\":..,\"max_normal_n\":..}
          2 to 6 contacts (object frame, inward unit normals), the wrench the fingertip forces
          produce on the object (sum f = [fx, fy], sum r x f = tau); mu and margin_deg only and
          always for least-force; min_normal_n defaults to 0.
          min-max: least largest friction angle; least-force: least total normal force with
          every force inside the cone atan(mu) - margin; both with min_normal_n <= n.f <= max_normal_n.
  stdout, one answer a line:
          {\"status\":\"optimal\",\"forces\":[[fx,fy],..],\"theta_max_deg\":..,\"total_normal_n\":..,\"iterations\":..}
          {\"status\":\"infeasible\",\"reason\":\"bounds\"|\"cones\",\"forces\":null,\"theta_max_deg\":null,\"total_normal_n\":null}
          A bad line gets {\"error\":\"...\"} naming the field, and the rest is still processed.

gains SCENARIO
  Designs and verifies the scenario's gain (continuous or discrete LQR as the file says) and
  prints {\"scenario\",\"design\",\"design_digest\",\"rate_hz\",\"k\",\"s\",\"poles\",\"residual\"} as JSON.
  --out FILE  writes the gains file rt-loop runs on (rt-loop SCENARIO --gains FILE): the gain,
              its poles and residual, and the digest of the scenario values it was designed
              from (model, weights, design, and the rate of a discrete design); rt-loop
              refuses a gains file whose digest differs from its scenario's.
  --rust      prints the GainTable source that grasp-core compiles in (core/src/gains/NAME.rs;
              scripts/regen-gains rewrites them all).

survey
  Draws random grasps (default 100000, seed 1) and prints the share of optimal, unbounded and
  infeasible min-max results as JSON.
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let code = match args.first().map(String::as_str) {
        None | Some("-h" | "--help" | "help") => {
            print!("{HELP}");
            0
        }
        Some("lqr") => cli_lqr::run(
            &mut io::stdin().lock(),
            &mut io::stdout(),
            &mut io::stderr(),
        ),
        Some("grip") => grasp_design::cli_grip::run(
            &mut io::stdin().lock(),
            &mut io::stdout(),
            &mut io::stderr(),
        ),
        Some("minmax") => cli_minmax::run(
            &mut io::stdin().lock(),
            &mut io::stdout(),
            &mut io::stderr(),
        ),
        Some("forces") => grasp_design::cli_forces::run(
            &mut io::stdin().lock(),
            &mut io::stdout(),
            &mut io::stderr(),
        ),
        Some("gains") => run_gains(&args[1..]),
        Some("survey") => run_survey(&args[1..]),
        Some(other) => {
            eprintln!("error: unknown command '{other}' (see grasp-design --help)");
            2
        }
    };
    ExitCode::from(code as u8)
}

fn run_gains(args: &[String]) -> i32 {
    let mut path = None;
    let mut rust = false;
    let mut out_file: Option<String> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--rust" => rust = true,
            "--out" => match it.next() {
                Some(f) => out_file = Some(f.clone()),
                None => {
                    eprintln!("error: gains: --out needs a file name");
                    return 2;
                }
            },
            s if s.starts_with('-') => {
                eprintln!("error: gains: unknown option '{s}'");
                return 2;
            }
            s => path = Some(s.to_string()),
        }
    }
    let Some(path) = path else {
        eprintln!("error: gains: missing SCENARIO (a scenario .toml file)");
        return 2;
    };
    if rust && out_file.is_some() {
        eprintln!("error: gains: --rust and --out exclude each other");
        return 2;
    }
    let s = match Scenario::load(Path::new(&path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let d = match gains::design(&s) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            return 2;
        }
    };
    if let Some(f) = out_file {
        let file = gains::gains_file(&s, &d);
        let text = match serde_json::to_string_pretty(&file) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: gains: {e}");
                return 1;
            }
        };
        if let Err(e) = std::fs::write(&f, text + "\n") {
            eprintln!("error: {f}: {e}");
            return 1;
        }
        eprintln!(
            "grasp-design: {f}: gain of '{}' (design digest {}, residual {:.1e})",
            s.name, file.design_digest, file.residual
        );
        return 0;
    }
    let mut out = io::stdout().lock();
    let res = if rust {
        write!(out, "{}", gains::rust_table(&s, &d.gain))
    } else {
        let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
                .collect()
        };
        let poles: Vec<[f64; 2]> = d.solution.poles.iter().map(|p| [p.re, p.im]).collect();
        let v = serde_json::json!({
            "scenario": s.name,
            "design": if d.problem.discrete { "discrete" } else { "continuous" },
            "design_digest": grasp_config::gains::digest_hex(s.design_digest()),
            "rate_hz": s.control.rate_hz,
            "k": rows(&d.solution.k),
            "s": rows(&d.solution.s),
            "poles": poles,
            "residual": d.solution.residual,
        });
        writeln!(out, "{v}")
    };
    match res {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: writing stdout: {e}");
            1
        }
    }
}

fn run_survey(args: &[String]) -> i32 {
    let mut count = 100_000u64;
    let mut seed = 1u64;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let target = match a.as_str() {
            "--count" => &mut count,
            "--seed" => &mut seed,
            other => {
                eprintln!("error: survey: unknown option '{other}'");
                return 2;
            }
        };
        match it.next().map(|v| v.parse::<u64>()) {
            Some(Ok(v)) => *target = v,
            _ => {
                eprintln!("error: survey: {a} needs a whole number");
                return 2;
            }
        }
    }
    let s = survey::run(count, seed);
    let share = |n: u64| n as f64 / s.total.max(1) as f64;
    println!(
        "{}",
        serde_json::json!({
            "grasps": s.total,
            "seed": seed,
            "optimal": share(s.optimal),
            "unbounded": share(s.unbounded),
            "infeasible": share(s.infeasible),
            "unbounded_limit_below_30deg": share(s.unbounded_below_30deg),
        })
    );
    0
}
