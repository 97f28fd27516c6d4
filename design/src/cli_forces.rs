//! `grasp-design forces`: the k-finger force distribution of `grasp_core::forces` on JSON lines.
//!
//! Each input line is one problem:
//!
//! ```text
//! {"contacts": [{"r": [x, y], "n": [nx, ny]}, ...], "wrench": [fx, fy, tau],
//!  "objective": "min-max" | "least-force", "mu": m, "margin_deg": d,
//!  "min_normal_n": a, "max_normal_n": b}
//! ```
//!
//! 2 to 6 contacts (object frame, m; inward unit normals), the wrench the fingertip forces must
//! produce on the object (N, N m), the objective, the friction coefficient and the margin below
//! the cone `atan(mu)` in degrees (both for `least-force` only, and required there), and the
//! normal-force bounds in N (`min_normal_n` defaults to 0). Each output line is
//!
//! ```text
//! {"status": "optimal", "forces": [[fx, fy], ...], "theta_max_deg": .., "total_normal_n": .., "iterations": ..}
//! {"status": "infeasible", "reason": "bounds" | "cones", "forces": null, "theta_max_deg": null, "total_normal_n": null}
//! ```
//!
//! `reason`: `bounds` when no forces with normal components within the bounds balance the
//! wrench whatever the friction, `cones` when they do but not inside the cones;
//! `iterations` counts simplex pivots. A bad line (malformed JSON, a missing or unknown field,
//! a number out of range, a value `grasp_core::forces::distribute` refuses) gets
//! `{"error": "..."}` naming the field, and the rest of the input is still processed. Blank
//! lines are skipped.

use std::io::{BufRead, Write};

use grasp_core::forces::{
    distribute, Contact, ForceError, Infeasibility, NormalBounds, Objective, Verdict, MAX_FINGERS,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::cli_minmax::each_line;

/// One contact of an input line.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ContactIn {
    /// Contact point, object frame, m.
    pub r: [f64; 2],
    /// Inward unit normal.
    pub n: [f64; 2],
}

/// The objective of an input line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectiveName {
    /// Minimise the largest friction angle.
    MinMax,
    /// Minimise the total normal force inside the cones of `atan(mu) - margin`.
    LeastForce,
}

/// One input line.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ForcesProblem {
    /// The contacts, 2 to 6.
    pub contacts: Vec<ContactIn>,
    /// `[fx, fy, tau]`, N and N m.
    pub wrench: [f64; 3],
    /// What is minimised.
    pub objective: ObjectiveName,
    /// Friction coefficient (least-force only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// Margin below `atan(mu)`, degrees (least-force only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_deg: Option<f64>,
    /// Least normal force per finger, N (default 0).
    #[serde(default)]
    pub min_normal_n: f64,
    /// Largest normal force per finger, N.
    pub max_normal_n: f64,
}

/// Whether a distribution was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// The optimum.
    Optimal,
    /// No distribution.
    Infeasible,
}

/// Why no distribution exists ([`Infeasibility`] on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reason {
    /// [`Infeasibility::Bounds`].
    Bounds,
    /// [`Infeasibility::Cones`].
    Cones,
}

impl From<Infeasibility> for Reason {
    fn from(i: Infeasibility) -> Self {
        match i {
            Infeasibility::Bounds => Self::Bounds,
            Infeasibility::Cones => Self::Cones,
        }
    }
}

/// One output line (an answer; a refused line is `{"error": ...}` instead).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct ForcesAnswer {
    /// Optimal or infeasible.
    pub status: Status,
    /// Why infeasible (absent when optimal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<Reason>,
    /// Fingertip forces on the object, object frame, N (null when infeasible).
    pub forces: Option<Vec<[f64; 2]>>,
    /// The largest friction angle, degrees (null when infeasible).
    pub theta_max_deg: Option<f64>,
    /// Total normal force, N (null when infeasible).
    pub total_normal_n: Option<f64>,
    /// Simplex pivots (absent when infeasible).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<u32>,
}

/// The input field a refused value came from.
fn field_of(e: ForceError) -> String {
    match e {
        ForceError::FingerCount(k) => format!("contacts: {k} contacts, expected 2 to 6"),
        ForceError::Position(i) => format!("contacts[{i}].r: not a finite vector"),
        ForceError::NormalNotFinite(i) => format!("contacts[{i}].n: not a finite vector"),
        ForceError::NormalNotUnit(i) => {
            format!("contacts[{i}].n: not a unit vector (length off 1 by more than 1e-3)")
        }
        ForceError::Wrench(j) => format!("wrench[{j}]: not a finite number"),
        ForceError::MinNormal => "min_normal_n: must be a finite number >= 0".into(),
        ForceError::MaxNormal => "max_normal_n: must be a finite number > 0".into(),
        ForceError::BoundsOrder => "max_normal_n: must not be below min_normal_n".into(),
        ForceError::Mu => "mu: must be a finite number > 0".into(),
        ForceError::Margin => "margin_deg: must be finite, >= 0 and below atan(mu)".into(),
        ForceError::PivotLimit => e.to_string(),
    }
}

fn answer<const K: usize>(
    contacts: &[ContactIn],
    p: &ForcesProblem,
    objective: &Objective<f64>,
) -> Result<ForcesAnswer, String> {
    let c: [ContactIn; K] = contacts
        .try_into()
        .map_err(|_| format!("contacts: {} contacts, expected {K}", contacts.len()))?;
    let c = c.map(|c| Contact { r: c.r, n: c.n });
    let bounds = NormalBounds {
        min_normal: p.min_normal_n,
        max_normal: p.max_normal_n,
    };
    Ok(
        match distribute(&c, p.wrench, objective, &bounds).map_err(field_of)? {
            Verdict::Optimal(d) => ForcesAnswer {
                status: Status::Optimal,
                reason: None,
                forces: Some(d.forces.to_vec()),
                theta_max_deg: Some(d.theta_max_rad.to_degrees()),
                total_normal_n: Some(d.total_normal),
                iterations: Some(d.iterations),
            },
            Verdict::Infeasible(why) => ForcesAnswer {
                status: Status::Infeasible,
                reason: Some(why.into()),
                forces: None,
                theta_max_deg: None,
                total_normal_n: None,
                iterations: None,
            },
        },
    )
}

/// Solves one parsed problem.
pub fn solve(p: &ForcesProblem) -> Result<ForcesAnswer, String> {
    let objective = match (p.objective, p.mu, p.margin_deg) {
        (ObjectiveName::MinMax, None, None) => Objective::MinMax,
        (ObjectiveName::MinMax, Some(_), _) => return Err("mu: only for least-force".into()),
        (ObjectiveName::MinMax, None, Some(_)) => {
            return Err("margin_deg: only for least-force".into())
        }
        (ObjectiveName::LeastForce, Some(mu), Some(m)) => Objective::LeastForce {
            mu,
            margin_rad: m.to_radians(),
        },
        (ObjectiveName::LeastForce, None, _) => {
            return Err("mu: missing (least-force needs it)".into())
        }
        (ObjectiveName::LeastForce, Some(_), None) => {
            return Err("margin_deg: missing (least-force needs it)".into())
        }
    };
    let c = &p.contacts;
    match c.len() {
        2 => answer::<2>(c, p, &objective),
        3 => answer::<3>(c, p, &objective),
        4 => answer::<4>(c, p, &objective),
        5 => answer::<5>(c, p, &objective),
        6 => answer::<6>(c, p, &objective),
        k => Err(format!(
            "contacts: {k} contacts, expected 2 to {MAX_FINGERS}"
        )),
    }
}

/// Solves one input line; the JSON object to print.
pub fn solve_line(line: &str) -> Value {
    let result = serde_json::from_str::<ForcesProblem>(line)
        .map_err(|e| format!("invalid input: {e}"))
        .and_then(|p| solve(&p));
    match result.and_then(|a| serde_json::to_value(a).map_err(|e| e.to_string())) {
        Ok(v) => v,
        Err(e) => serde_json::json!({ "error": e }),
    }
}

/// Runs the command over all input lines; returns the exit status (0, or 1 on an I/O error).
pub fn run(input: &mut dyn BufRead, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    each_line(input, out, err, solve_line)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    const TWO: &str = r#""contacts":[{"r":[0.05,0],"n":[-1,0]},{"r":[-0.05,0],"n":[1,0]}]"#;

    #[test]
    fn optimal_line_has_the_contract_keys() {
        let v = solve_line(&format!(
            r#"{{{TWO},"wrench":[0,1,0],"objective":"least-force","mu":0.5,"margin_deg":0,"max_normal_n":10}}"#
        ));
        assert_eq!(v["status"], "optimal", "{v}");
        // 1 N up held by friction only: each finger 0.5 N tangential, 1 N normal at mu = 0.5.
        assert!(
            (v["total_normal_n"].as_f64().unwrap() - 2.0).abs() < 1e-9,
            "{v}"
        );
        assert!((v["theta_max_deg"].as_f64().unwrap() - 0.5f64.atan().to_degrees()).abs() < 1e-7);
        assert_eq!(v["forces"].as_array().unwrap().len(), 2);
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            [
                "forces",
                "iterations",
                "status",
                "theta_max_deg",
                "total_normal_n"
            ]
        );
    }

    #[test]
    fn infeasible_has_a_reason_and_nulls() {
        let v = solve_line(&format!(
            r#"{{{TWO},"wrench":[0,1,0],"objective":"least-force","mu":0.5,"margin_deg":0,"max_normal_n":0.9}}"#
        ));
        assert_eq!(v["status"], "infeasible", "{v}");
        assert_eq!(v["reason"], "cones");
        assert!(
            v["forces"].is_null() && v["theta_max_deg"].is_null() && v["total_normal_n"].is_null()
        );
    }

    #[test]
    fn bad_values_name_their_field() {
        let cases = [
            (
                r#"{"contacts":[{"r":[0,0],"n":[0,1]}],"wrench":[0,0,0],"objective":"min-max","max_normal_n":1}"#,
                "contacts: 1 contacts",
            ),
            (
                &format!(
                    r#"{{{TWO},"wrench":[0,0,0],"objective":"min-max","max_normal_n":1,"mu":0.5}}"#
                ),
                "mu: only for least-force",
            ),
            (
                &format!(
                    r#"{{{TWO},"wrench":[0,0,0],"objective":"least-force","max_normal_n":1,"mu":0.5}}"#
                ),
                "margin_deg: missing",
            ),
            (
                &format!(
                    r#"{{{TWO},"wrench":[0,0,0],"objective":"least-force","max_normal_n":1,"mu":0.5,"margin_deg":40}}"#
                ),
                "margin_deg: must be",
            ),
            (
                &format!(
                    r#"{{{TWO},"wrench":[0,0,0],"objective":"min-max","max_normal_n":1,"min_normal_n":2}}"#
                ),
                "max_normal_n: must not be below min_normal_n",
            ),
            (
                r#"{"contacts":[{"r":[0,0],"n":[0,1]},{"r":[0,1],"n":[0,2]}],"wrench":[0,0,0],"objective":"min-max","max_normal_n":1}"#,
                "contacts[1].n: not a unit vector",
            ),
            (
                &format!(r#"{{{TWO},"wrench":[0,0,0],"objective":"min-max"}}"#),
                "missing field `max_normal_n`",
            ),
            (
                &format!(
                    r#"{{{TWO},"wrench":[0,0,0],"objective":"min-max","max_normal_n":1,"extra":1}}"#
                ),
                "unknown field `extra`",
            ),
            (
                &format!(r#"{{{TWO},"wrench":[0,0,0],"objective":"fastest","max_normal_n":1}}"#),
                "unknown variant `fastest`",
            ),
        ];
        for (line, expected) in cases {
            let v = solve_line(line);
            let e = v["error"].as_str().unwrap_or_else(|| panic!("{line}: {v}"));
            assert!(e.contains(expected), "{line}: {e}");
        }
    }
}
