//! `grasp-design minmax`: the exact min-max on JSON lines.
//!
//! Each input line is `{"r1":[x,y],"r2":[x,y],"n1":[x,y],"n2":[x,y],"f1":[x,y],"f2":[x,y]}`
//! (contact points, inward normals, normalised here, equilibrating forces); each output line is
//! `{"status":"optimal"|"unbounded"|"infeasible","k":..,"theta_deg":..,"theta1_deg":..,"theta2_deg":..}`
//! with `P1 = f1 + k u`, `P2 = f2 - k u`, `u = (r1 - r2)/|r1 - r2|` and
//! `theta_deg = max(theta1, theta2)`. When unbounded, k is null, theta_deg is the limit and
//! theta1_deg/theta2_deg are each contact's limit angle. A bad line gets `{"error":"..."}` and the
//! rest of the input is still processed. Blank lines are skipped.

use std::io::{BufRead, Write};

use grasp_core::minmax::{lines_from_geometry, solve_lines, Direction, MinMax};
use serde::Deserialize;
use serde_json::{json, Value};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Problem {
    r1: [f64; 2],
    r2: [f64; 2],
    n1: [f64; 2],
    n2: [f64; 2],
    f1: [f64; 2],
    f2: [f64; 2],
}

/// Solves one input line; the JSON object to print.
pub fn solve_line(line: &str) -> Value {
    let p: Problem = match serde_json::from_str(line) {
        Ok(p) => p,
        Err(e) => return json!({ "error": format!("invalid input: {e}") }),
    };
    let lines = match lines_from_geometry([p.r1, p.r2], [p.n1, p.n2], [p.f1, p.f2]) {
        Ok(l) => l,
        Err(e) => return json!({ "error": e.to_string() }),
    };
    match solve_lines(&lines) {
        MinMax::Optimal {
            k,
            theta_rad,
            thetas_rad,
        } => json!({
            "status": "optimal",
            "k": k,
            "theta_deg": theta_rad.to_degrees(),
            "theta1_deg": thetas_rad[0].to_degrees(),
            "theta2_deg": thetas_rad[1].to_degrees(),
        }),
        MinMax::Unbounded {
            direction,
            theta_limit_rad,
        } => {
            let pos = direction == Direction::Positive;
            json!({
                "status": "unbounded",
                "k": null,
                "theta_deg": theta_limit_rad.to_degrees(),
                "theta1_deg": lines[0].limit_angle(pos).to_degrees(),
                "theta2_deg": lines[1].limit_angle(pos).to_degrees(),
            })
        }
        MinMax::Infeasible => json!({
            "status": "infeasible", "k": null, "theta_deg": null,
            "theta1_deg": null, "theta2_deg": null,
        }),
    }
}

/// Runs the command over all input lines; returns the exit status (0, or 1 on an I/O error).
pub fn run(input: &mut dyn BufRead, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    each_line(input, out, err, solve_line)
}

/// Prints `solve(line)` for each non-blank input line (trimmed); the exit status: 0, or 1 on an
/// I/O error. The loop of the JSON-lines commands (`minmax`, `grip`).
pub fn each_line(
    input: &mut dyn BufRead,
    out: &mut dyn Write,
    err: &mut dyn Write,
    solve: fn(&str) -> Value,
) -> i32 {
    let mut line = String::new();
    loop {
        line.clear();
        match input.read_line(&mut line) {
            Ok(0) => return 0,
            Ok(_) => {}
            Err(e) => {
                let _ = writeln!(err, "error: reading stdin: {e}");
                return 1;
            }
        }
        if line.trim().is_empty() {
            continue;
        }
        let v = solve(line.trim());
        if let Err(e) = writeln!(out, "{v}") {
            let _ = writeln!(err, "error: writing stdout: {e}");
            return 1;
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn optimal_line_has_the_contract_keys() {
        let v = solve_line(
            r#"{"r1":[0.1,0],"r2":[-0.1,0],"n1":[0,2],"n2":[0,1],"f1":[1,1],"f2":[0,1]}"#,
        );
        assert_eq!(v["status"], "optimal");
        assert!((v["k"].as_f64().unwrap() + 0.5).abs() < 1e-12);
        assert!((v["theta_deg"].as_f64().unwrap() - 26.565051177077994).abs() < 1e-9);
        assert_eq!(v.as_object().unwrap().len(), 5);
    }

    #[test]
    fn bad_line_gets_an_error_and_the_rest_is_processed() {
        let input = "not json\n{\"r1\":[0,0],\"r2\":[0,0],\"n1\":[0,1],\"n2\":[0,1],\"f1\":[0,1],\"f2\":[0,1]}\n{\"r1\":[0,0.05],\"r2\":[0,-0.05],\"n1\":[0,-1],\"n2\":[0,1],\"f1\":[1,0],\"f2\":[1,0]}\n";
        let mut out = Vec::new();
        let mut err = Vec::new();
        assert_eq!(run(&mut input.as_bytes(), &mut out, &mut err), 0);
        let lines: Vec<Value> = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0]["error"]
            .as_str()
            .unwrap()
            .starts_with("invalid input"));
        assert_eq!(lines[1]["error"], "r1 and r2 coincide: no contact line");
        assert_eq!(lines[2]["status"], "unbounded");
        assert!(lines[2]["k"].is_null());
        assert!(lines[2]["theta_deg"].as_f64().unwrap().abs() < 1e-12);
    }

    #[test]
    fn infeasible_has_nulls() {
        let v = solve_line(
            r#"{"r1":[0.05,0],"r2":[-0.05,0],"n1":[0,1],"n2":[0,1],"f1":[0,-1],"f2":[0,1]}"#,
        );
        assert_eq!(v["status"], "infeasible");
        assert!(v["k"].is_null() && v["theta_deg"].is_null());
    }
}
