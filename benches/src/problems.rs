//! The problems every compute benchmark runs on: controller states around the paper scenario's
//! target, and the two fingers' lines (`t.P = a + k b`, `n.P = c + k d`) the grip policy sees
//! in those states.
//!
//! The states are deterministic (a fixed linear congruential generator), so every run and every
//! machine benchmarks the same inputs. They perturb the target pose by up to 0.1 m and 0.1 rad
//! and the rates by up to 0.2 m/s and 0.2 rad/s: the range the paper scenario passes through while
//! it settles. Only states in which the least-squeeze margin can be met and the min-max has a
//! finite optimum are kept, so every baseline solves the same kind of problem as the exact code
//! (no fall-back branches).

use grasp_core::controller::Controller;
use grasp_core::gains;
use grasp_core::minmax::{solve_lines, Line, MinMax};
use grasp_core::policy::{GripLimits, GripPolicy, KSource};
use grasp_core::real::rotate;

use crate::BenchError;

/// How many problems the benchmarks cycle through (a power of two: the index is masked).
pub const PROBLEM_COUNT: usize = 64;

/// One benchmark problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Problem {
    /// Controller state `[x, x', y, y', phi, phi']`.
    pub state: [f64; 6],
    /// The fingers' lines in the object frame, as the controller step builds them.
    pub lines: [Line<f64>; 2],
}

/// The problem set and the limits of the paper scenario.
#[derive(Clone, Debug)]
pub struct ProblemSet {
    /// Exactly [`PROBLEM_COUNT`] problems.
    pub problems: Vec<Problem>,
    /// Grip limits of the paper scenario (friction, margin, force limit).
    pub limits: GripLimits<f64>,
    /// Candidate states drawn to find the problems (the others were not of the kept kind).
    pub drawn: usize,
}

struct Lcg(u64);

impl Lcg {
    /// Uniform in [-1, 1).
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// The grip limits the paper scenario's controller uses.
pub fn paper_limits() -> GripLimits<f64> {
    GripLimits {
        mu: gains::PAPER.mu,
        margin_rad: gains::PAPER.margin_rad,
        max_grip_force_n: gains::PAPER.max_grip_force_n,
    }
}

/// The lines the controller's grip policy sees in `state`: the equilibrating forces of the
/// step (with no internal force), turned into the object frame.
pub fn lines_for(ctrl: &Controller<f64>, state: &[f64; 6]) -> Result<[Line<f64>; 2], BenchError> {
    let out = ctrl.step(state).map_err(|e| {
        BenchError::Config(format!("controller step refused a benchmark state: {e}"))
    })?;
    let (sin, cos) = state[4].sin_cos();
    let e = out.equilibrating_n;
    let f1 = rotate([e[0], e[1]], -sin, cos);
    let f2 = rotate([e[2], e[3]], -sin, cos);
    let g = ctrl.grasp();
    Ok([
        Line::new(g.normals[0], f1, g.u),
        Line::new(g.normals[1], f2, [-g.u[0], -g.u[1]]),
    ])
}

/// Builds the deterministic problem set (see the module documentation).
pub fn problem_set() -> Result<ProblemSet, BenchError> {
    let ctrl = Controller::<f64>::with_policy(&gains::PAPER, GripPolicy::None)
        .map_err(|e| BenchError::Config(format!("paper controller: {e}")))?;
    let limits = paper_limits();
    let target = gains::PAPER.target;
    let scale = [0.1, 0.2, 0.1, 0.2, 0.1, 0.2];
    let mut rng = Lcg(0x6772_6173_7021);
    let mut problems = Vec::with_capacity(PROBLEM_COUNT);
    let mut drawn = 0usize;
    while problems.len() < PROBLEM_COUNT {
        drawn += 1;
        if drawn > 100 * PROBLEM_COUNT {
            return Err(BenchError::Config(format!(
                "only {} of {drawn} drawn states gave a least-squeeze problem with a finite min-max",
                problems.len()
            )));
        }
        let mut state = target;
        for (s, k) in state.iter_mut().zip(scale) {
            *s += k * rng.next();
        }
        let lines = lines_for(&ctrl, &state)?;
        let ls = GripPolicy::LeastSqueeze.decide(&lines, &limits);
        let finite = matches!(solve_lines(&lines), MinMax::Optimal { .. });
        if ls.source == KSource::LeastSqueeze && finite {
            problems.push(Problem { state, lines });
        }
    }
    Ok(ProblemSet {
        problems,
        limits,
        drawn,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::unwrap_used)]
    fn lines_match_what_the_controller_step_decides() {
        let set = problem_set().unwrap();
        assert_eq!(set.problems.len(), PROBLEM_COUNT);
        let ctrl = Controller::<f64>::with_policy(&gains::PAPER, GripPolicy::LeastSqueeze).unwrap();
        for p in &set.problems {
            let from_lines = GripPolicy::LeastSqueeze.decide(&p.lines, &set.limits);
            let from_step = ctrl.step(&p.state).unwrap();
            assert!(
                (from_lines.k_n - from_step.k_n).abs() < 1e-9 * from_step.k_n.abs().max(1.0),
                "{} vs {}",
                from_lines.k_n,
                from_step.k_n
            );
        }
    }
}
