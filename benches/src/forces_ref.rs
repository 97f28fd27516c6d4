//! The k-finger force distribution (`grasp_core::forces`) against an independent solver:
//! random grasps, and the same problems written directly in the fingers' force components and
//! solved by the interior-point conic solver Clarabel.
//!
//! The reference formulation shares nothing with the core's (which writes each force as a
//! convex combination of the corners of its admissible set and runs a simplex): variables
//! `x = [p_1..p_K, q_1..q_K]` (normal and tangential components), equilibrium as three equality
//! rows, `min_normal <= p_i <= max_normal` and `|q_i| <= s p_i` as inequality rows, objective
//! `sum p_i` or none. The min-max is checked by feasibility on either side of the core's answer
//! (the least cone violation [`clarabel_violation`] on either side of it) and, for timing, solved by the same bisection on Clarabel
//! programs ([`clarabel_minmax`]).
//!
//! The random grasps ([`random_problem`]) put K contacts around an object: contact angle
//! uniform, distance 0.02 to 0.1 m from the origin, inward normal tilted by up to 1 rad (a
//! quarter of the grasps are one-sided instead: every normal along one direction, as fingers
//! pushing from one side; with k >= 3 and any other geometry the tangential forces alone can
//! balance almost any wrench, so only there do the normal bounds decide feasibility often), wrench
//! force uniform in [-5, 5] N per axis and torque in [-0.3, 0.3] N m (a quarter of the time
//! the force is scaled to 0.3 to 1.5 times K times the force limit), force limit uniform in
//! [2, 30] N, least normal force 0 half of the time and otherwise up to 0.3 of the limit;
//! least force (mu in [0.2, 1.2], margin up to half of atan(mu)) or min-max, half each.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use grasp_core::forces::{Contact, NormalBounds, Objective};
use rand::Rng;

use crate::BenchError;

/// One distribution problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceProblem<const K: usize> {
    /// The contacts.
    pub contacts: [Contact<f64>; K],
    /// `[fx, fy, tau]`, N and N m.
    pub wrench: [f64; 3],
    /// What is minimised.
    pub objective: Objective<f64>,
    /// Normal-force bounds.
    pub bounds: NormalBounds<f64>,
}

/// A random grasp (see the module documentation for the distribution).
pub fn random_problem<const K: usize, R: Rng>(rng: &mut R) -> ForceProblem<K> {
    use std::f64::consts::PI;
    // A quarter of the grasps are one-sided: every normal along one direction.
    let one_sided = rng.gen_bool(0.25).then(|| rng.gen_range(0.0..2.0 * PI));
    let contacts = core::array::from_fn(|_| {
        let a: f64 = rng.gen_range(0.0..2.0 * PI);
        let rad: f64 = rng.gen_range(0.02..0.1);
        let na = match one_sided {
            Some(d) => d,
            None => a + PI + rng.gen_range(-1.0..1.0),
        };
        Contact {
            r: [rad * a.cos(), rad * a.sin()],
            n: [na.cos(), na.sin()],
        }
    });
    let mut wrench: [f64; 3] = [
        rng.gen_range(-5.0..5.0),
        rng.gen_range(-5.0..5.0),
        rng.gen_range(-0.3..0.3),
    ];
    let hi: f64 = rng.gen_range(2.0..30.0);
    if rng.gen_bool(0.25) {
        // A heavy load: the force of the wrench scaled to between 0.3 and 1.5 times what K
        // fingers at their limit could push.
        let len = wrench[0].hypot(wrench[1]).max(1e-9);
        let s = rng.gen_range(0.3..1.5) * K as f64 * hi / len;
        wrench[0] *= s;
        wrench[1] *= s;
    }
    let lo = if rng.gen_bool(0.5) {
        0.0
    } else {
        rng.gen_range(0.0..0.3) * hi
    };
    let objective = if rng.gen_bool(0.5) {
        let mu: f64 = rng.gen_range(0.2..1.2);
        Objective::LeastForce {
            mu,
            margin_rad: rng.gen_range(0.0..0.5) * mu.atan(),
        }
    } else {
        Objective::MinMax
    };
    ForceProblem {
        contacts,
        wrench,
        objective,
        bounds: NormalBounds {
            min_normal: lo,
            max_normal: hi,
        },
    }
}

/// What Clarabel found for one program.
#[derive(Clone, Debug, PartialEq)]
pub enum RefLp {
    /// A solution: `[p_1..p_K, q_1..q_K]` and the objective value (`sum p_i`, or 0 for a
    /// feasibility program).
    Feasible {
        /// The components.
        x: Vec<f64>,
        /// The objective value.
        objective: f64,
    },
    /// Clarabel certified the program infeasible.
    Infeasible,
}

/// Solves one program with Clarabel: equilibrium, the normal bounds, the cones `|q_i| <= s p_i`
/// when `cone` is `Some(s)`, and with `least` the least `sum p_i`.
pub fn clarabel_lp<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    bounds: &NormalBounds<f64>,
    cone: Option<f64>,
    least: bool,
) -> Result<RefLp, BenchError> {
    let n = 2 * K;
    let ineq = if cone.is_some() { 4 * K } else { 2 * K };
    let rows = 3 + ineq;
    // Dense column-major, then CSC.
    let mut dense = vec![vec![0.0; rows]; n];
    let mut b = vec![0.0; rows];
    b[..3].copy_from_slice(&wrench);
    for (i, c) in contacts.iter().enumerate() {
        let nn = c.n;
        let t = [-nn[1], nn[0]];
        let cross = |v: [f64; 2]| c.r[0] * v[1] - c.r[1] * v[0];
        dense[i][..3].copy_from_slice(&[nn[0], nn[1], cross(nn)]);
        dense[K + i][..3].copy_from_slice(&[t[0], t[1], cross(t)]);
        // -p <= -lo, p <= hi.
        dense[i][3 + 2 * i] = -1.0;
        b[3 + 2 * i] = -bounds.min_normal;
        dense[i][3 + 2 * i + 1] = 1.0;
        b[3 + 2 * i + 1] = bounds.max_normal;
        if let Some(s) = cone {
            // q - s p <= 0, -q - s p <= 0.
            let r0 = 3 + 2 * K + 2 * i;
            dense[K + i][r0] = 1.0;
            dense[i][r0] = -s;
            dense[K + i][r0 + 1] = -1.0;
            dense[i][r0 + 1] = -s;
        }
    }
    let q: Vec<f64> = (0..n)
        .map(|j| if least && j < K { 1.0 } else { 0.0 })
        .collect();
    Ok(match solve_dense(&dense, &b, &q, ineq, false)? {
        Some(x) => RefLp::Feasible {
            objective: if least { x[..K].iter().sum() } else { 0.0 },
            x,
        },
        None => RefLp::Infeasible,
    })
}

/// The least cone violation at half-angle `atan(s)`: the least `v >= 0` such that forces in
/// equilibrium within the normal bounds have `|q_i| <= s p_i + v` (N), by Clarabel; `None` when
/// no forces within the bounds balance the wrench. Unlike a feasibility program this one always
/// has an optimum, so it stays well posed at the min-max angle itself, where the feasible set
/// shrinks to a point: `v = 0` at and above the min-max angle, `v > 0` below it.
pub fn clarabel_violation<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    bounds: &NormalBounds<f64>,
    s: f64,
) -> Result<Option<f64>, BenchError> {
    violation(contacts, wrench, bounds, s, true)
}

/// [`clarabel_violation`] with Clarabel's tolerances tightened to 1e-12 (`tight`) or its
/// defaults (1e-8).
fn violation<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    bounds: &NormalBounds<f64>,
    s: f64,
    tight: bool,
) -> Result<Option<f64>, BenchError> {
    let n = 2 * K + 1;
    let ineq = 4 * K + 1;
    let rows = 3 + ineq;
    let mut dense = vec![vec![0.0; rows]; n];
    let mut b = vec![0.0; rows];
    b[..3].copy_from_slice(&wrench);
    for (i, c) in contacts.iter().enumerate() {
        let nn = c.n;
        let t = [-nn[1], nn[0]];
        let cross = |v: [f64; 2]| c.r[0] * v[1] - c.r[1] * v[0];
        dense[i][..3].copy_from_slice(&[nn[0], nn[1], cross(nn)]);
        dense[K + i][..3].copy_from_slice(&[t[0], t[1], cross(t)]);
        dense[i][3 + 2 * i] = -1.0;
        b[3 + 2 * i] = -bounds.min_normal;
        dense[i][3 + 2 * i + 1] = 1.0;
        b[3 + 2 * i + 1] = bounds.max_normal;
        // q - s p - v <= 0, -q - s p - v <= 0.
        let r0 = 3 + 2 * K + 2 * i;
        dense[K + i][r0] = 1.0;
        dense[i][r0] = -s;
        dense[2 * K][r0] = -1.0;
        dense[K + i][r0 + 1] = -1.0;
        dense[i][r0 + 1] = -s;
        dense[2 * K][r0 + 1] = -1.0;
    }
    // -v <= 0.
    dense[2 * K][rows - 1] = -1.0;
    let mut q = vec![0.0; n];
    q[2 * K] = 1.0;
    match solve_dense(&dense, &b, &q, ineq, tight)? {
        Some(x) => Ok(Some(x[2 * K])),
        None => Ok(None),
    }
}

/// The least normal-bound violation: the least `v >= 0` such that forces in equilibrium have
/// `min_normal - v <= p_i <= max_normal + v` (tangential components free), N, by Clarabel.
/// Zero exactly when some forces within the bounds balance the wrench; like
/// [`clarabel_violation`] always well posed (whenever the contacts span all wrenches), where
/// the plain feasibility program can leave Clarabel without a verdict (parallel normals).
pub fn clarabel_bounds_violation<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    bounds: &NormalBounds<f64>,
) -> Result<Option<f64>, BenchError> {
    let n = 2 * K + 1;
    let ineq = 2 * K + 1;
    let rows = 3 + ineq;
    let mut dense = vec![vec![0.0; rows]; n];
    let mut b = vec![0.0; rows];
    b[..3].copy_from_slice(&wrench);
    for (i, c) in contacts.iter().enumerate() {
        let nn = c.n;
        let t = [-nn[1], nn[0]];
        let cross = |v: [f64; 2]| c.r[0] * v[1] - c.r[1] * v[0];
        dense[i][..3].copy_from_slice(&[nn[0], nn[1], cross(nn)]);
        dense[K + i][..3].copy_from_slice(&[t[0], t[1], cross(t)]);
        // -p - v <= -lo, p - v <= hi.
        dense[i][3 + 2 * i] = -1.0;
        dense[2 * K][3 + 2 * i] = -1.0;
        b[3 + 2 * i] = -bounds.min_normal;
        dense[i][3 + 2 * i + 1] = 1.0;
        dense[2 * K][3 + 2 * i + 1] = -1.0;
        b[3 + 2 * i + 1] = bounds.max_normal;
    }
    dense[2 * K][rows - 1] = -1.0;
    let mut q = vec![0.0; n];
    q[2 * K] = 1.0;
    Ok(solve_dense(&dense, &b, &q, ineq, true)?.map(|x| x[2 * K]))
}

/// Solves `min q.x` subject to rows 0..3 of `A x = b` and the rest `A x <= b` (dense columns);
/// `None` when Clarabel certifies infeasibility.
fn solve_dense(
    dense: &[Vec<f64>],
    b: &[f64],
    q: &[f64],
    ineq: usize,
    tight: bool,
) -> Result<Option<Vec<f64>>, BenchError> {
    let rows = b.len();
    let n = dense.len();
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in dense {
        for (r, &v) in col.iter().enumerate() {
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows, n, colptr, rowval, nzval);
    let p = CscMatrix::zeros((n, n));
    let cones = [
        SupportedConeT::ZeroConeT(3),
        SupportedConeT::NonnegativeConeT(ineq),
    ];
    // Tight tolerances first when asked; Clarabel's defaults when those make no progress.
    let mut last = SolverStatus::Unsolved;
    for tight in [tight, false] {
        let mut builder = DefaultSettingsBuilder::default();
        builder.verbose(false);
        if tight {
            builder
                .tol_gap_abs(1e-12)
                .tol_gap_rel(1e-12)
                .tol_feas(1e-12)
                .max_iter(400);
        }
        let settings = builder
            .build()
            .map_err(|e| BenchError::Config(format!("clarabel settings: {e:?}")))?;
        let mut solver = DefaultSolver::new(&p, q, &a, b, &cones, settings)
            .map_err(|e| BenchError::Config(format!("clarabel setup: {e:?}")))?;
        solver.solve();
        let s = &solver.solution;
        match s.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => return Ok(Some(s.x.clone())),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Ok(None)
            }
            other => last = other,
        }
        if !tight {
            break;
        }
    }
    Err(BenchError::Config(format!(
        "clarabel gave no verdict: {last:?}"
    )))
}

/// The min-max by the core's method on Clarabel programs: the bounds first
/// ([`clarabel_bounds_violation`]), then bisection on the angle over `[0, pi/2]` for `steps`
/// steps, an angle counting as feasible when its least cone violation ([`clarabel_violation`])
/// is at most `1e-9 max_normal`, with Clarabel's default tolerances. `None` when no forces
/// within the bounds balance the wrench.
pub fn clarabel_minmax<const K: usize>(
    p: &ForceProblem<K>,
    steps: u32,
) -> Result<Option<f64>, BenchError> {
    let tol = 1e-9 * p.bounds.max_normal;
    match clarabel_bounds_violation(&p.contacts, p.wrench, &p.bounds)? {
        Some(v) if v <= tol => {}
        _ => return Ok(None),
    }
    let (mut lo, mut hi) = (0.0f64, std::f64::consts::FRAC_PI_2);
    for _ in 0..steps {
        let mid = 0.5 * (lo + hi);
        match violation(&p.contacts, p.wrench, &p.bounds, mid.tan(), false)? {
            Some(v) if v <= tol => hi = mid,
            _ => lo = mid,
        }
    }
    Ok(Some(hi))
}

/// The least-force program for Clarabel, with the cone of `atan(mu) - margin`.
pub fn clarabel_least_force<const K: usize>(p: &ForceProblem<K>) -> Result<RefLp, BenchError> {
    let s = match p.objective {
        Objective::LeastForce { mu, margin_rad } => (mu.atan() - margin_rad).tan(),
        Objective::MinMax => {
            return Err(BenchError::Config(
                "clarabel_least_force on a min-max problem".into(),
            ))
        }
    };
    clarabel_lp(&p.contacts, p.wrench, &p.bounds, Some(s), true)
}
