//! `grasp-design grip`: the grip policies of `grasp-core` on JSON lines.
//!
//! Each input line is one problem:
//!
//! ```text
//! {"r1":[x,y],"r2":[x,y],"n1":[x,y],"n2":[x,y],"f1":[x,y],"f2":[x,y],
//!  "mu":..,"margin_deg":..,"max_force_n":..,"policy":"none"|"paper-rule"|"min-max"|"least-squeeze"}
//! ```
//!
//! contact points, inward normals (normalised here), equilibrating forces (as for
//! `grasp-design minmax`), the friction coefficient, the least-squeeze margin below the friction
//! cone in degrees, the grip force limit |k| <= max_force_n, and the policy. Each output line is
//!
//! ```text
//! {"k":..,"theta1_deg":..,"theta2_deg":..,"source":"..","status":"..","force_limited":true|false}
//! ```
//!
//! with `P1 = f1 + k u`, `P2 = f2 - k u`, `u = (r1 - r2)/|r1 - r2|`, the friction angles of P1
//! and P2, `source` and `status` the snake_case names of `grasp_core::policy::KSource` and
//! `GripStatus` (`KSource::name`, `GripStatus::name`). A bad line (malformed JSON, a missing or
//! unknown field, a number out of range, an unknown policy, limits `GripLimits::new` refuses,
//! coincident contacts, a zero normal) gets `{"error":"..."}` naming the field, and the rest of
//! the input is still processed. Blank lines are skipped.

use std::io::{BufRead, Write};

use grasp_core::minmax::lines_from_geometry;
use grasp_core::policy::{GripLimits, GripPolicy, LimitsError};
use serde_json::{json, Map, Value};

/// The policy names of the input, in `GripPolicy` order.
const POLICIES: [(&str, GripPolicy); 4] = [
    ("none", GripPolicy::None),
    ("paper-rule", GripPolicy::PaperRule),
    ("min-max", GripPolicy::MinMax),
    ("least-squeeze", GripPolicy::LeastSqueeze),
];

/// The fields of an input line: the six vectors, then the numbers, then the policy.
const VECTORS: [&str; 6] = ["r1", "r2", "n1", "n2", "f1", "f2"];
const NUMBERS: [&str; 3] = ["mu", "margin_deg", "max_force_n"];
const POLICY: &str = "policy";

/// A field that appears in `text` as `"name"` followed by `:`, the last one before byte `end`.
fn last_field_before(text: &str, end: usize) -> Option<&'static str> {
    let head = text.get(..end)?;
    VECTORS
        .iter()
        .chain(NUMBERS.iter())
        .chain(std::iter::once(&POLICY))
        .filter_map(|name| {
            let key = format!("\"{name}\"");
            head.match_indices(key.as_str())
                .filter(|(i, _)| {
                    head.get(i + key.len()..)
                        .is_some_and(|rest| rest.trim_start().starts_with(':'))
                })
                .map(|(i, _)| (i, *name))
                .last()
        })
        .max_by_key(|(i, _)| *i)
        .map(|(_, name)| name)
}

/// The error of a line that is not valid JSON. A number JSON cannot hold in a double (1e400)
/// is refused by the parser; the field it belongs to is named.
fn parse_error(line: &str, e: &serde_json::Error) -> String {
    let msg = e.to_string();
    if msg.starts_with("number out of range") {
        // serde_json counts columns in bytes from 1, pointing at the number's last character.
        if let Some(field) = last_field_before(line, e.column()) {
            return format!("{field}: not a finite number ({msg})");
        }
    }
    format!("invalid input: {msg}")
}

fn vector(obj: &Map<String, Value>, name: &str) -> Result<[f64; 2], String> {
    let v = obj.get(name).ok_or_else(|| format!("{name}: missing"))?;
    match v.as_array().map(Vec::as_slice) {
        Some([x, y]) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Ok([x, y]),
            _ => Err(format!(
                "{name}: expected [x, y], two finite numbers, got {v}"
            )),
        },
        _ => Err(format!(
            "{name}: expected [x, y], two finite numbers, got {v}"
        )),
    }
}

fn number(obj: &Map<String, Value>, name: &str) -> Result<f64, String> {
    let v = obj.get(name).ok_or_else(|| format!("{name}: missing"))?;
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{name}: expected a finite number, got {v}")),
    }
}

fn policy(obj: &Map<String, Value>) -> Result<GripPolicy, String> {
    let v = obj
        .get(POLICY)
        .ok_or_else(|| format!("{POLICY}: missing"))?;
    let names = || POLICIES.map(|(n, _)| n).join(", ");
    let s = v
        .as_str()
        .ok_or_else(|| format!("{POLICY}: expected one of {}, got {v}", names()))?;
    POLICIES
        .iter()
        .find(|(n, _)| *n == s)
        .map(|(_, p)| *p)
        .ok_or_else(|| format!("{POLICY}: unknown policy '{s}' (one of {})", names()))
}

/// The input field that a refused limit came from.
fn limits_field(e: LimitsError) -> &'static str {
    match e {
        LimitsError::Mu => "mu",
        LimitsError::Margin => "margin_deg",
        LimitsError::MaxGripForce => "max_force_n",
    }
}

fn decide(line: &str) -> Result<Value, String> {
    let obj = match serde_json::from_str::<Value>(line) {
        Ok(Value::Object(obj)) => obj,
        Ok(other) => {
            return Err(format!(
                "invalid input: expected a JSON object, got {other}"
            ))
        }
        Err(e) => return Err(parse_error(line, &e)),
    };
    let known = |k: &str| VECTORS.contains(&k) || NUMBERS.contains(&k) || k == POLICY;
    if let Some(k) = obj.keys().find(|k| !known(k)) {
        return Err(format!("{k}: unknown field"));
    }
    let [r1, r2, n1, n2, f1, f2] = [
        vector(&obj, "r1")?,
        vector(&obj, "r2")?,
        vector(&obj, "n1")?,
        vector(&obj, "n2")?,
        vector(&obj, "f1")?,
        vector(&obj, "f2")?,
    ];
    let (mu, margin_deg, max_force) = (
        number(&obj, "mu")?,
        number(&obj, "margin_deg")?,
        number(&obj, "max_force_n")?,
    );
    let policy = policy(&obj)?;
    let limits = GripLimits::new(mu, margin_deg.to_radians(), max_force)
        .map_err(|e| format!("{}: {}", limits_field(e), e.requirement()))?;
    let lines = lines_from_geometry([r1, r2], [n1, n2], [f1, f2]).map_err(|e| e.to_string())?;
    let d = policy.decide(&lines, &limits);
    Ok(json!({
        "k": d.k_n,
        "theta1_deg": d.theta_rad[0].to_degrees(),
        "theta2_deg": d.theta_rad[1].to_degrees(),
        "source": d.source.name(),
        "status": d.status.name(),
        "force_limited": d.force_limited,
    }))
}

/// Decides one input line; the JSON object to print.
pub fn solve_line(line: &str) -> Value {
    decide(line).unwrap_or_else(|e| json!({ "error": e }))
}

/// Runs the command over all input lines; returns the exit status (0, or 1 on an I/O error).
pub fn run(input: &mut dyn BufRead, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    crate::cli_minmax::each_line(input, out, err, solve_line)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    const ANTIPODAL: &str =
        r#""r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[0,1],"f1":[1,0],"f2":[1,0]"#;

    fn line(limits_and_policy: &str) -> Value {
        solve_line(&format!("{{{ANTIPODAL},{limits_and_policy}}}"))
    }

    #[test]
    fn least_squeeze_line_has_the_contract_keys_and_values() {
        let v = line(r#""mu":0.5,"margin_deg":2,"max_force_n":20,"policy":"least-squeeze""#);
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(
            keys,
            [
                "force_limited",
                "k",
                "source",
                "status",
                "theta1_deg",
                "theta2_deg"
            ]
        );
        // 1 N tangential at each finger: the squeeze must give 1/tan(alpha) of normal force.
        let alpha = 0.5f64.atan() - 2f64.to_radians();
        assert!((v["k"].as_f64().unwrap() + 1.0 / alpha.tan()).abs() < 1e-12);
        assert!((v["theta1_deg"].as_f64().unwrap() - alpha.to_degrees()).abs() < 1e-9);
        assert_eq!(v["source"], "least_squeeze");
        assert_eq!(v["status"], "held");
        assert_eq!(v["force_limited"], false);
    }

    #[test]
    fn each_policy_by_name() {
        let limits = r#""mu":0.5,"margin_deg":2,"max_force_n":20"#;
        let v = line(&format!(r#"{limits},"policy":"none""#));
        assert_eq!((v["k"].as_f64(), &v["source"]), (Some(0.0), &json!("zero")));
        assert_eq!(v["status"], "pulling");
        let v = line(&format!(r#"{limits},"policy":"min-max""#));
        assert_eq!(
            (v["k"].as_f64(), &v["source"]),
            (Some(-20.0), &json!("limit"))
        );
        assert_eq!(v["force_limited"], true);
        let v = line(&format!(r#"{limits},"policy":"paper-rule""#));
        assert_eq!(v["source"], "crossing");
    }

    #[test]
    fn bad_lines_name_the_field() {
        let good = r#""mu":0.5,"margin_deg":2,"max_force_n":20,"policy":"min-max""#;
        let err = |v: Value| v["error"].as_str().unwrap().to_string();
        assert!(err(solve_line("{oops")).starts_with("invalid input"));
        assert!(err(solve_line("[1, 2]")).starts_with("invalid input: expected a JSON object"));
        let e = err(line(
            r#""mu":1e400,"margin_deg":2,"max_force_n":20,"policy":"min-max""#,
        ));
        assert!(e.starts_with("mu: not a finite number"), "{e}");
        let e = err(solve_line(&format!(
            r#"{{"r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[-1e999,1],"f1":[1,0],"f2":[1,0],{good}}}"#
        )));
        assert!(e.starts_with("n2: not a finite number"), "{e}");
        let e = err(line(
            r#""margin_deg":2,"max_force_n":20,"policy":"min-max""#,
        ));
        assert_eq!(e, "mu: missing");
        let e = err(line(
            r#""mu":"x","margin_deg":2,"max_force_n":20,"policy":"min-max""#,
        ));
        assert_eq!(e, "mu: expected a finite number, got \"x\"");
        let e = err(line(
            r#""mu":0,"margin_deg":2,"max_force_n":20,"policy":"min-max""#,
        ));
        assert_eq!(e, "mu: must be a finite number greater than zero");
        let e = err(line(
            r#""mu":0.5,"margin_deg":-1,"max_force_n":20,"policy":"min-max""#,
        ));
        assert_eq!(e, "margin_deg: must be a finite number >= 0");
        let e = err(line(
            r#""mu":0.5,"margin_deg":2,"max_force_n":0,"policy":"min-max""#,
        ));
        assert_eq!(e, "max_force_n: must be a finite number greater than zero");
        let e = err(line(
            r#""mu":0.5,"margin_deg":2,"max_force_n":20,"policy":"squeeze""#,
        ));
        assert!(e.starts_with("policy: unknown policy 'squeeze' (one of none, paper-rule"));
        let e = err(line(
            r#""mu":0.5,"margin_deg":2,"max_force_n":20,"policy":3"#,
        ));
        assert!(e.starts_with("policy: expected one of"), "{e}");
        let e = err(line(&format!(r#"{good},"extra":1"#)));
        assert_eq!(e, "extra: unknown field");
        let e = err(solve_line(&format!(
            r#"{{"r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[0],"f1":[1,0],"f2":[1,0],{good}}}"#
        )));
        assert_eq!(e, "n2: expected [x, y], two finite numbers, got [0]");
        let e = err(solve_line(&format!(
            r#"{{"r1":[0,0.05],"r2":[0,0.05],"n1":[0,-1],"n2":[0,1],"f1":[1,0],"f2":[1,0],{good}}}"#
        )));
        assert_eq!(e, "r1 and r2 coincide: no contact line");
        let e = err(solve_line(&format!(
            r#"{{"r1":[0,0.05],"r2":[0,-0.05],"n1":[0,0],"n2":[0,1],"f1":[1,0],"f2":[1,0],{good}}}"#
        )));
        assert_eq!(e, "n1 is the zero vector");
    }

    #[test]
    fn the_field_of_a_number_out_of_range_is_the_last_key_before_it() {
        let l = r#"{"mu" : 0.5, "f1": [1, 1e400]}"#;
        let e = serde_json::from_str::<Value>(l).unwrap_err();
        assert_eq!(last_field_before(l, e.column()), Some("f1"));
        // A key's name inside a string value is not a key.
        let l = r#"{"policy":"mu","max_force_n":-1e400}"#;
        let e = serde_json::from_str::<Value>(l).unwrap_err();
        assert_eq!(last_field_before(l, e.column()), Some("max_force_n"));
        assert_eq!(last_field_before(r#"{"x":1e400}"#, 10), None);
    }
}
