//! The baselines the exact grasp-core code is compared with, on the same problems.
//!
//! * [`golden_section_minmax`]: the min-max of the friction angles by a 1-D numerical search:
//!   golden-section search of `max(theta1, theta2)` over k on the feasible interval, clipped to the
//!   grip force limit. The objective is quasi-convex there (each angle is monotone on either side
//!   of its zero, see `grasp_core::minmax`), so the search converges to the optimum.
//! * [`ClarabelLeastSqueeze`]: the least-squeeze policy as the linear program it is, solved by the
//!   interior-point conic solver Clarabel: variables `(k, t)`, minimise `t` subject to
//!   `-t <= k <= t`, `|a_i + k b_i| <= tan(alpha) (c_i + k d_i)` for both fingers and
//!   `|k| <= max_grip_force`. Two ways of calling it are measured: building a new solver for each
//!   problem ([`ClarabelLeastSqueeze::solve_cold`], what a one-off call costs) and overwriting the
//!   data of one solver built once ([`ClarabelLeastSqueeze::solve_reuse`], the fastest a control
//!   loop could call it).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use grasp_core::minmax::{feasible_interval, objective, Line};
use grasp_core::policy::GripLimits;

use crate::BenchError;

/// The absolute tolerance on k of the golden-section search, N.
pub const GOLDEN_TOLERANCE_N: f64 = 1e-9;

/// The result of the golden-section search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoldenResult {
    /// The internal force found, N.
    pub k: f64,
    /// `max(theta1, theta2)` there, radians.
    pub theta_rad: f64,
    /// Objective evaluations.
    pub evaluations: u32,
}

/// Golden-section search of `max(theta1, theta2)` over k (see the module documentation).
/// `None` when no k makes both fingers push.
pub fn golden_section_minmax(
    lines: &[Line<f64>; 2],
    max_grip_force_n: f64,
    tolerance_n: f64,
) -> Option<GoldenResult> {
    let f = feasible_interval(lines)?;
    let mut lo = f.lo.map_or(-max_grip_force_n, |l| l.max(-max_grip_force_n));
    let mut hi = f.hi.map_or(max_grip_force_n, |h| h.min(max_grip_force_n));
    if lo >= hi {
        return None;
    }
    let inv_phi = (5f64.sqrt() - 1.0) / 2.0;
    let eval = |k: f64| objective(lines, k).0;
    let mut x1 = hi - inv_phi * (hi - lo);
    let mut x2 = lo + inv_phi * (hi - lo);
    let (mut f1, mut f2) = (eval(x1), eval(x2));
    let mut evaluations = 2u32;
    while hi - lo > tolerance_n && evaluations < 200 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - inv_phi * (hi - lo);
            f1 = eval(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + inv_phi * (hi - lo);
            f2 = eval(x2);
        }
        evaluations += 1;
    }
    let k = 0.5 * (lo + hi);
    Some(GoldenResult {
        k,
        theta_rad: eval(k),
        evaluations,
    })
}

/// Rows of the LP: `k - t <= 0`, `-k - t <= 0`, four friction bounds, `k <= max`, `-k <= max`.
const ROWS: usize = 8;

/// The least-squeeze LP for Clarabel (see the module documentation).
pub struct ClarabelLeastSqueeze {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: DefaultSolver<f64>,
}

/// What Clarabel returned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LpResult {
    /// The internal force, N.
    pub k: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

fn settings() -> Result<DefaultSettings<f64>, BenchError> {
    // Presolve off so that data updates are always accepted; no output.
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .map_err(|e| BenchError::Config(format!("clarabel settings: {e:?}")))
}

/// The constraint data `(A, b)` of the LP for these lines.
fn lp_data(lines: &[Line<f64>; 2], limits: &GripLimits<f64>) -> (CscMatrix<f64>, Vec<f64>) {
    let tau = (limits.mu.atan() - limits.margin_rad).tan();
    let max = limits.max_grip_force_n;
    // Column k: every row (structural zeros kept so that the pattern never changes);
    // column t: rows 0 and 1.
    let mut k_col = [0.0; ROWS];
    let mut b = vec![0.0; ROWS];
    k_col[0] = 1.0;
    k_col[1] = -1.0;
    let mut row = 2;
    for l in lines {
        // +-(a + k b) <= tau (c + k d)  <=>  k (+-b - tau d) <= tau c -+ a.
        for s in [1.0, -1.0] {
            k_col[row] = s * l.b - tau * l.d;
            b[row] = tau * l.c - s * l.a;
            row += 1;
        }
    }
    k_col[6] = 1.0;
    k_col[7] = -1.0;
    b[6] = max;
    b[7] = max;
    let mut nz = k_col.to_vec();
    nz.extend([-1.0, -1.0]);
    let a = CscMatrix::new(
        ROWS,
        2,
        vec![0, ROWS, ROWS + 2],
        (0..ROWS).chain([0, 1]).collect(),
        nz,
    );
    (a, b)
}

impl ClarabelLeastSqueeze {
    /// Builds the solver once, for the structure of the LP (data of `lines`).
    pub fn new(lines: &[Line<f64>; 2], limits: &GripLimits<f64>) -> Result<Self, BenchError> {
        let p = CscMatrix::zeros((2, 2));
        let q = vec![0.0, 1.0];
        let cones = vec![SupportedConeT::NonnegativeConeT(ROWS)];
        let (a, b) = lp_data(lines, limits);
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings()?)
            .map_err(|e| BenchError::Config(format!("clarabel setup: {e:?}")))?;
        Ok(Self {
            p,
            q,
            cones,
            solver,
        })
    }

    fn answer(solver: &DefaultSolver<f64>) -> Result<LpResult, BenchError> {
        let s = &solver.solution;
        match s.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(LpResult {
                k: s.x.first().copied().unwrap_or(f64::NAN),
                iterations: s.iterations,
            }),
            other => Err(BenchError::Config(format!(
                "clarabel did not solve the least-squeeze LP: {other:?}"
            ))),
        }
    }

    /// A new solver for this problem, then solve: the cost of a one-off call.
    pub fn solve_cold(
        &self,
        lines: &[Line<f64>; 2],
        limits: &GripLimits<f64>,
    ) -> Result<LpResult, BenchError> {
        let (a, b) = lp_data(lines, limits);
        let mut solver = DefaultSolver::new(&self.p, &self.q, &a, &b, &self.cones, settings()?)
            .map_err(|e| BenchError::Config(format!("clarabel setup: {e:?}")))?;
        solver.solve();
        Self::answer(&solver)
    }

    /// Overwrites the data of the solver built once, then solve.
    pub fn solve_reuse(
        &mut self,
        lines: &[Line<f64>; 2],
        limits: &GripLimits<f64>,
    ) -> Result<LpResult, BenchError> {
        let (a, b) = lp_data(lines, limits);
        self.solver
            .update_A(&a)
            .and_then(|()| self.solver.update_b(&b))
            .map_err(|e| BenchError::Config(format!("clarabel data update: {e:?}")))?;
        self.solver.solve();
        Self::answer(&self.solver)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::problems::problem_set;
    use grasp_core::minmax::{solve_lines, MinMax};
    use grasp_core::policy::GripPolicy;

    #[test]
    fn golden_section_finds_the_exact_min_max() {
        let set = problem_set().unwrap();
        for p in &set.problems {
            let g = golden_section_minmax(&p.lines, 20.0, GOLDEN_TOLERANCE_N).unwrap();
            let MinMax::Optimal { theta_rad, .. } = solve_lines(&p.lines) else {
                panic!("the problem set keeps finite optima only");
            };
            assert!(
                (g.theta_rad - theta_rad).abs() < 1e-7,
                "{g:?} vs {theta_rad}"
            );
        }
    }

    #[test]
    fn clarabel_agrees_with_the_least_squeeze_policy() {
        let set = problem_set().unwrap();
        let mut lp = ClarabelLeastSqueeze::new(&set.problems[0].lines, &set.limits).unwrap();
        for p in &set.problems {
            let exact = GripPolicy::LeastSqueeze.decide(&p.lines, &set.limits).k_n;
            let cold = lp.solve_cold(&p.lines, &set.limits).unwrap();
            let warm = lp.solve_reuse(&p.lines, &set.limits).unwrap();
            for r in [cold, warm] {
                assert!(
                    (r.k - exact).abs() < 1e-5 * exact.abs().max(1.0),
                    "clarabel {r:?} vs exact {exact}"
                );
            }
        }
    }
}
