//! `grasp_core::forces` against Clarabel on thousands of random grasps with k = 2..6
//! (`benches::forces_ref`): the same verdict (optimal, or infeasible for the same reason), the
//! objective within 1e-6 relative, and forces that satisfy equilibrium and the bounds.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use benches::forces_ref::{
    clarabel_bounds_violation, clarabel_least_force, clarabel_violation, random_problem,
    ForceProblem, RefLp,
};
use grasp_core::forces::{
    contact_components, distribute, wrench_of, Infeasibility, Objective, Verdict,
};
use rand::rngs::StdRng;
use rand::SeedableRng;

/// Problems per k.
const PER_K: usize = 2000;

/// Relative tolerance of the objective.
const REL: f64 = 1e-6;

#[derive(Default, Debug)]
struct Tally {
    optimal: usize,
    bounds: usize,
    cones: usize,
    max_iterations: u32,
}

fn check<const K: usize>(p: &ForceProblem<K>, tally: &mut Tally) -> Result<(), String> {
    let v = distribute(&p.contacts, p.wrench, &p.objective, &p.bounds)
        .map_err(|e| format!("core refused: {e}"))?;
    let hi = p.bounds.max_normal;
    // Whether some forces within the bounds balance the wrench, by Clarabel.
    let strip = || -> Result<bool, String> {
        let v = clarabel_bounds_violation(&p.contacts, p.wrench, &p.bounds)
            .map_err(|e| format!("bounds violation: {e}"))?
            .ok_or_else(|| "clarabel: no forces balance the wrench at all".to_string())?;
        Ok(v <= 1e-9 * hi)
    };
    match v {
        Verdict::Optimal(d) => {
            tally.optimal += 1;
            tally.max_iterations = tally.max_iterations.max(d.iterations);
            let w = wrench_of(&p.contacts, &d.forces);
            for j in 0..3 {
                if (w[j] - p.wrench[j]).abs() > 1e-8 * hi {
                    return Err(format!("equilibrium: {w:?} for {:?}", p.wrench));
                }
            }
            for (c, f) in p.contacts.iter().zip(d.forces.iter()) {
                let (pn, _) = contact_components(c, *f);
                if pn < p.bounds.min_normal - 1e-8 * hi || pn > hi + 1e-8 * hi {
                    return Err(format!("normal force {pn} outside the bounds"));
                }
            }
            match p.objective {
                Objective::LeastForce { .. } => {
                    match clarabel_least_force(p).map_err(|e| format!("least force: {e}"))? {
                        RefLp::Feasible { objective, .. } => {
                            let tol = REL * (objective.abs() + 1e-3 * hi);
                            if (d.total_normal - objective).abs() > tol {
                                return Err(format!(
                                    "least force: core {} clarabel {objective}",
                                    d.total_normal
                                ));
                            }
                        }
                        RefLp::Infeasible => return Err("core optimal, clarabel infeasible".into()),
                    }
                }
                Objective::MinMax => {
                    // Clarabel's least cone violation: none just above the core's angle, some
                    // just below it (below an angle of 0.01 rad the bracket is 1e-8 rad wide).
                    let theta = d.theta_max_rad;
                    let delta = REL * theta.max(1e-2);
                    let viol = |a: f64| {
                        clarabel_violation(&p.contacts, p.wrench, &p.bounds, a.tan())
                            .map_err(|e| format!("violation at {a} rad: {e}"))?
                            .ok_or_else(|| "clarabel: strip infeasible".to_string())
                    };
                    // (Above, never past halfway to 90 degrees.)
                    let up =
                        viol((theta + delta).min(0.5 * (theta + std::f64::consts::FRAC_PI_2)))?;
                    if up > 1e-9 * hi {
                        return Err(format!("min-max {theta}: clarabel violation {up} above it"));
                    }
                    if theta > delta {
                        let low = viol(theta - delta)?;
                        if low <= 1e-10 * hi {
                            return Err(format!(
                                "min-max {theta}: clarabel violation {low} below it: the optimum is lower"
                            ));
                        }
                    }
                }
            }
        }
        Verdict::Infeasible(why) => {
            let expected = match strip()? {
                false => Infeasibility::Bounds,
                true => {
                    let cone = match p.objective {
                        Objective::LeastForce { mu, margin_rad } => (mu.atan() - margin_rad).tan(),
                        // Any cone narrower than 90 degrees: try 89.9 degrees.
                        Objective::MinMax => (std::f64::consts::FRAC_PI_2 - 1e-3).tan(),
                    };
                    let v = clarabel_violation(&p.contacts, p.wrench, &p.bounds, cone)
                        .map_err(|e| format!("violation (core {why:?}): {e}"))?
                        .ok_or_else(|| "clarabel: strip infeasible".to_string())?;
                    if v > 1e-9 * hi {
                        Infeasibility::Cones
                    } else {
                        return Err(format!("core infeasible ({why:?}), clarabel feasible"));
                    }
                }
            };
            if why != expected {
                return Err(format!("core {why:?}, clarabel {expected:?}"));
            }
            match why {
                Infeasibility::Bounds => tally.bounds += 1,
                Infeasibility::Cones => tally.cones += 1,
            }
        }
    }
    Ok(())
}

fn run<const K: usize>(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut tally = Tally::default();
    let mut failures = Vec::new();
    for n in 0..PER_K {
        let p = random_problem::<K, _>(&mut rng);
        if let Err(e) = check(&p, &mut tally) {
            failures.push(format!("problem {n}: {e}\n  {p:?}"));
        }
    }
    println!("k = {K}: {tally:?}, {} disagreements", failures.len());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Both verdicts occur, so that each branch above is exercised.
    assert!(
        tally.optimal > PER_K / 10 && tally.bounds + tally.cones > PER_K / 50,
        "{tally:?}"
    );
}

#[test]
fn two_fingers_agree_with_clarabel() {
    run::<2>(2);
}

#[test]
fn three_fingers_agree_with_clarabel() {
    run::<3>(3);
}

#[test]
fn four_fingers_agree_with_clarabel() {
    run::<4>(4);
}

#[test]
fn five_fingers_agree_with_clarabel() {
    run::<5>(5);
}

#[test]
fn six_fingers_agree_with_clarabel() {
    run::<6>(6);
}
