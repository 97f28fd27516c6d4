//! Force distribution over k = 2..=6 fingers: the fingertip forces that produce a given wrench
//! on the object, with bounded normal forces, by min-max friction angle or by least normal force.
//!
//! ## The problems
//!
//! Contact i has position `r_i` (object frame), inward unit normal `n_i` and tangent
//! `t_i = perp(n_i) = [-n_i[1], n_i[0]]`; `f_i` is the fingertip force on the object, with
//! normal component `p_i = n_i.f_i` and tangential component `q_i = t_i.f_i`. Every problem asks
//! for equilibrium, `sum f_i = [fx, fy]` and `sum r_i x f_i = tau` (`r x f = r_x f_y - r_y f_x`),
//! and `min_normal <= p_i <= max_normal` for every finger.
//!
//! * [`Objective::MinMax`]: minimise `max_i theta_i`, `tan theta_i = |q_i| / p_i`.
//! * [`Objective::LeastForce`]: minimise `sum_i p_i` subject to
//!   `|q_i| <= tan(atan(mu) - margin) p_i`.
//!
//! The friction angle of a finger that carries no force (`p_i = q_i = 0`, possible only with
//! `min_normal = 0`) does not count: such a finger is unused and lies inside every cone
//! (this differs from [`crate::friction`], where a vanished force reads 90 degrees: there the
//! two fingers must both push; here `min_normal > 0` is how a caller requires every finger to
//! push).
//!
//! ## The method
//!
//! For a fixed half-angle `theta` the set of admissible forces of one finger is the trapezoid
//! `{min_normal <= p <= max_normal, |q| <= tan(theta) p}` in the plane: the convex hull of its
//! four corners `(p, q) = (min_normal, +-s min_normal), (max_normal, +-s max_normal)`,
//! `s = tan theta`. Writing each force as a convex combination of its corners turns the problem
//! into a linear program in standard form with `4 K` non-negative weights and `3 + K` equality
//! rows (three of equilibrium, one convexity row per finger). Without a cone (`theta = 90
//! degrees`) the set is the strip `min_normal <= p <= max_normal`: two corners `(min_normal, 0)`,
//! `(max_normal, 0)` and the two rays `(0, +-1)`, again four columns per finger.
//!
//! The programs are solved by a dense two-phase simplex with Bland's rule (which cannot cycle)
//! on a tableau of at most 9 rows by 33 columns, on the stack (2.4 KB in `f64`, 1.2 KB in `f32`).
//! Forces and lengths are scaled first (by `max_normal` and by the largest `|r_i|`) so that the
//! tolerances below are relative to the force limit.
//!
//! * Least force: phase 1 decides feasibility, phase 2 minimises `sum p_i`. When phase 1 finds
//!   no point, the strip program tells [`Infeasibility::Bounds`] from [`Infeasibility::Cones`].
//! * Min-max: the strip program first ([`Infeasibility::Bounds`] when it has no point), then
//!   `theta = 0`, then bisection on `theta` in `[0, pi/2]`: the admissible set grows with
//!   `theta`, so feasibility is monotone and bisection brackets the optimum. Each feasible
//!   answer lowers the upper end to the largest angle its forces actually have.
//!   **Tolerance**: the reported `theta_max_rad` is the largest friction angle of the returned
//!   forces, and exceeds the exact min-max by at most [`minmax_tolerance_rad`]
//!   (`(pi/2) 2^-40 = 1.4e-12` rad in `f64`, `(pi/2) 2^-20 = 1.5e-6` rad in `f32`) plus the
//!   effect of the feasibility tolerance of the linear programs. When no cone narrower than
//!   `90 degrees - minmax_tolerance_rad` admits a solution (some finger would have to push purely
//!   tangentially), the verdict is [`Infeasibility::Cones`].
//!
//! ## Bounded work
//!
//! Each linear program takes at most [`MAX_PIVOTS_PER_LP`] = 256 pivots (counted over both
//! phases); a program that reaches the cap ends the call with [`ForceError::PivotLimit`]. Bland's
//! rule terminates without the cap; the cap is what makes the work bounded, set well above what
//! is seen: over 100,000 random grasps per k (the distribution of `benches::forces_ref`) the
//! largest program took 14, 26, 38, 55 and 71 pivots for k = 2, 3, 4, 5, 6. A min-max call
//! solves at most `2 + 40` programs in `f64` (`2 + 20` in `f32`; with a warm start,
//! [`distribute_warm`], at most one more), a least-force call at most 2.
//! Each pivot costs at most `(3 + K + 1) x (5 K + 3)` multiply-adds (at most 10 x 33). So the
//! worst case of one call is `42 x 256` pivots in `f64` (`22 x 256` in `f32`); typical counts
//! are far lower: 210 to 270 pivots in all for a min-max call on average, 2,300 at most
//! //! ([`Distribution::iterations`] reports them).
//!
//! ```
//! use grasp_core::forces::{distribute, Contact, NormalBounds, Objective, Verdict};
//! // Three fingers at 120 degrees on a disc of radius 0.05 m, holding 1 N upwards.
//! let c = |a: f64| Contact { r: [0.05 * a.cos(), 0.05 * a.sin()], n: [-a.cos(), -a.sin()] };
//! let contacts = [c(0.0), c(2.0944), c(4.18879)];
//! let bounds = NormalBounds { min_normal: 0.0, max_normal: 10.0 };
//! let least = Objective::LeastForce { mu: 0.5, margin_rad: 0.0 };
//! match distribute(&contacts, [0.0, 1.0, 0.0], &least, &bounds).unwrap() {
//!     Verdict::Optimal(d) => {
//!         let sum_y: f64 = d.forces.iter().map(|f| f[1]).sum();
//!         assert!((sum_y - 1.0).abs() < 1e-9);
//!         assert!(d.theta_max_rad <= 0.5_f64.atan() + 1e-9);
//!     }
//!     other => panic!("{other:?}"),
//! }
//! ```

use crate::real::{dot, max, min, norm, perp, Real};

/// The largest number of fingers.
pub const MAX_FINGERS: usize = 6;

/// The largest number of pivots of one linear program (both phases together).
pub const MAX_PIVOTS_PER_LP: u32 = 256;

/// Rows of the largest program: 3 equilibrium rows and one convexity row per finger.
const MAX_ROWS: usize = 3 + MAX_FINGERS;
/// Columns of the largest tableau: 4 weights per finger, one artificial per row.
const MAX_COLS: usize = 4 * MAX_FINGERS + MAX_ROWS;

/// One contact, in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact<S> {
    /// Contact point, m.
    pub r: [S; 2],
    /// Inward unit normal (into the object); the tangent is `perp(n) = [-n[1], n[0]]`.
    pub n: [S; 2],
}

/// What the distribution minimises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Objective<S> {
    /// The largest friction angle, `max_i atan(|t_i.f_i| / n_i.f_i)`.
    MinMax,
    /// The total normal force `sum_i n_i.f_i`, with every force inside the cone of half-angle
    /// `atan(mu) - margin_rad`.
    LeastForce {
        /// Coulomb friction coefficient, finite and greater than zero.
        mu: S,
        /// Margin below the friction-cone angle `atan(mu)`, radians, in `[0, atan(mu))`.
        margin_rad: S,
    },
}

/// Bounds on every finger's normal force `n_i.f_i`, N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalBounds<S> {
    /// The least normal force, N: finite, `>= 0`. Above zero every finger must push.
    pub min_normal: S,
    /// The largest normal force, N: finite, `> 0` and `>= min_normal`.
    pub max_normal: S,
}

/// An optimal distribution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distribution<S, const K: usize> {
    /// Fingertip forces on the object, object frame, N.
    pub forces: [[S; 2]; K],
    /// The largest friction angle of the forces, radians (fingers with no force not counted).
    pub theta_max_rad: S,
    /// `sum_i n_i.f_i`, N.
    pub total_normal: S,
    /// Simplex pivots, over all the linear programs the call solved.
    pub iterations: u32,
}

/// Why no distribution exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Infeasibility {
    /// No forces with normal components within the bounds balance the wrench, whatever the
    /// friction.
    Bounds,
    /// Forces within the bounds balance the wrench, but not inside the cones: for least force
    /// the cones of half-angle `atan(mu) - margin`; for the min-max any cone narrower than 90
    /// degrees (some finger would have to push purely tangentially).
    Cones,
}

impl Infeasibility {
    /// A one-line reason.
    pub const fn reason(self) -> &'static str {
        match self {
            Self::Bounds => "no forces within the normal-force bounds balance the wrench",
            Self::Cones => "forces within the bounds balance the wrench, but not inside the cones",
        }
    }
}

/// The answer of [`distribute`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict<S, const K: usize> {
    /// The optimum.
    Optimal(Distribution<S, K>),
    /// No distribution, and why.
    Infeasible(Infeasibility),
}

/// Input that [`distribute`] refuses, naming the field; and the one work limit it can hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceError {
    /// The number of fingers K is outside `2..=6`.
    FingerCount(usize),
    /// `contacts[i].r` is not finite.
    Position(usize),
    /// `contacts[i].n` is not finite.
    NormalNotFinite(usize),
    /// `contacts[i].n` is not a unit vector (its length is off 1 by more than 1e-3).
    NormalNotUnit(usize),
    /// `wrench[j]` is not finite.
    Wrench(usize),
    /// `min_normal` is not finite or is negative.
    MinNormal,
    /// `max_normal` is not finite or is not greater than zero.
    MaxNormal,
    /// `min_normal > max_normal`.
    BoundsOrder,
    /// `mu` is not finite or is not greater than zero.
    Mu,
    /// `margin_rad` is not finite, negative, or not below `atan(mu)` (no cone left).
    Margin,
    /// A linear program reached [`MAX_PIVOTS_PER_LP`] pivots (not an input error: the bound on
    /// the work of one call).
    PivotLimit,
}

impl ForceError {
    /// The name of the refused field (`"contacts.r"`, `"wrench"`, `"min_normal"`, ...); the
    /// index, for a field of a contact or of the wrench, is in the variant.
    pub const fn field(self) -> &'static str {
        match self {
            Self::FingerCount(_) => "contacts",
            Self::Position(_) => "contacts.r",
            Self::NormalNotFinite(_) | Self::NormalNotUnit(_) => "contacts.n",
            Self::Wrench(_) => "wrench",
            Self::MinNormal => "min_normal",
            Self::MaxNormal | Self::BoundsOrder => "max_normal",
            Self::Mu => "mu",
            Self::Margin => "margin_rad",
            Self::PivotLimit => "iterations",
        }
    }
}

impl core::fmt::Display for ForceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::FingerCount(k) => write!(f, "contacts: {k} contacts, expected 2 to 6"),
            Self::Position(i) => write!(f, "contacts[{i}].r: not a finite vector"),
            Self::NormalNotFinite(i) => write!(f, "contacts[{i}].n: not a finite vector"),
            Self::NormalNotUnit(i) => {
                write!(
                    f,
                    "contacts[{i}].n: not a unit vector (length off 1 by > 1e-3)"
                )
            }
            Self::Wrench(j) => write!(f, "wrench[{j}]: not a finite number"),
            Self::MinNormal => write!(f, "min_normal: must be a finite number >= 0"),
            Self::MaxNormal => write!(f, "max_normal: must be a finite number > 0"),
            Self::BoundsOrder => write!(f, "max_normal: must not be below min_normal"),
            Self::Mu => write!(f, "mu: must be a finite number > 0"),
            Self::Margin => write!(f, "margin_rad: must be finite, >= 0 and below atan(mu)"),
            Self::PivotLimit => write!(
                f,
                "iterations: a linear program reached {MAX_PIVOTS_PER_LP} pivots"
            ),
        }
    }
}

impl core::error::Error for ForceError {}

/// The bisection width of the min-max, radians: `(pi/2) 2^-40` in `f64`, `(pi/2) 2^-20` in `f32`.
pub fn minmax_tolerance_rad<S: Real>() -> S {
    let mut w = S::frac_pi_2();
    for _ in 0..bisection_steps::<S>() {
        w /= S::TWO;
    }
    w
}

fn is_double<S: Real>() -> bool {
    S::default_epsilon() < S::c(1e-10)
}

fn bisection_steps<S: Real>() -> u32 {
    if is_double::<S>() {
        40
    } else {
        20
    }
}

/// Tolerances of the simplex, in scaled units (forces divided by `max_normal`).
#[derive(Clone, Copy)]
struct Tol<S> {
    /// Smallest pivot element and smallest improving reduced cost.
    pivot: S,
    /// Largest phase-1 residual (sum of artificials) still taken as feasible.
    feasible: S,
}

impl<S: Real> Tol<S> {
    fn new() -> Self {
        if is_double::<S>() {
            Self {
                pivot: S::c(1e-11),
                feasible: S::c(1e-11),
            }
        } else {
            Self {
                pivot: S::c(1e-6),
                feasible: S::c(1e-5),
            }
        }
    }
}

/// The admissible set of each finger's force, in contact coordinates `(p, q)`.
#[derive(Clone, Copy)]
enum Set<S> {
    /// `lo <= p <= hi`, `q` free.
    Strip,
    /// `lo <= p <= hi`, `|q| <= s p`.
    Cone(S),
}

/// Checked, scaled data of one call.
struct Problem<S, const K: usize> {
    /// Scaled positions `r_i / length`.
    r: [[S; 2]; K],
    /// Unit normals.
    n: [[S; 2]; K],
    /// Scaled wrench `[fx / force, fy / force, tau / (force length)]`.
    w: [S; 3],
    /// Scaled bounds.
    lo: S,
    hi: S,
    /// Force scale, N.
    force: S,
    tol: Tol<S>,
}

/// A feasible point of one program: each finger's `(p, q)`, scaled, from the tableau, and what
/// [`Problem::finish`] needs to solve its weights afresh (`refine`).
#[derive(Clone, Copy)]
struct Point<S, const K: usize> {
    pq: [[S; 2]; K],
    set: Set<S>,
    basis: [usize; MAX_ROWS],
}

enum Lp<S, const K: usize> {
    Feasible(Point<S, K>),
    Infeasible,
}

/// The tableau: `m` rows of `n` columns (weights, then artificials), right-hand side apart.
struct Tableau<S> {
    a: [[S; MAX_COLS]; MAX_ROWS],
    b: [S; MAX_ROWS],
    basis: [usize; MAX_ROWS],
    m: usize,
    /// Columns in use: the weights and the artificials, `4 K + m`.
    n: usize,
    pivots: u32,
}

impl<S: Real> Tableau<S> {
    fn pivot(&mut self, r: usize, c: usize, cost: &mut [S; MAX_COLS], z: &mut S) {
        let (m, n) = (self.m, self.n);
        let (Some(mut prow), Some(&pb)) = (self.a.get(r).copied(), self.b.get(r)) else {
            return;
        };
        let Some(&piv) = prow.get(c) else { return };
        for v in prow.iter_mut().take(n) {
            *v /= piv;
        }
        let pb = pb / piv;
        for (i, (row, bi)) in self.a.iter_mut().zip(self.b.iter_mut()).take(m).enumerate() {
            if i == r {
                *row = prow;
                *bi = pb;
                continue;
            }
            let f = row.get(c).copied().unwrap_or_else(S::zero);
            if f != S::zero() {
                for (x, p) in row.iter_mut().zip(prow.iter()).take(n) {
                    *x -= f * *p;
                }
                *bi -= f * pb;
                if *bi < S::zero() {
                    // Rounding below zero of a value that is zero: keep the basis feasible.
                    *bi = max(*bi, S::zero());
                }
            }
        }
        let f = cost.get(c).copied().unwrap_or_else(S::zero);
        if f != S::zero() {
            for (x, p) in cost.iter_mut().zip(prow.iter()).take(n) {
                *x -= f * *p;
            }
            *z -= f * pb;
        }
        if let Some(bv) = self.basis.get_mut(r) {
            *bv = c;
        }
        self.pivots += 1;
    }

    /// Minimises the reduced costs `cost` (value `z`) over columns `0..ncols` by Bland's rule.
    fn optimise(
        &mut self,
        ncols: usize,
        cost: &mut [S; MAX_COLS],
        z: &mut S,
        tol: S,
    ) -> Result<(), ForceError> {
        loop {
            // Entering: the lowest index with a negative reduced cost.
            let Some(c) = cost.iter().take(ncols).position(|&d| d < -tol) else {
                return Ok(());
            };
            // Leaving: the least ratio; ties to the lowest basic index.
            let mut leave: Option<(usize, S, usize)> = None;
            for (i, (row, &bi)) in self.a.iter().zip(self.b.iter()).take(self.m).enumerate() {
                let aic = row.get(c).copied().unwrap_or_else(S::zero);
                if aic > tol {
                    let ratio = bi / aic;
                    let bv = self.basis.get(i).copied().unwrap_or(usize::MAX);
                    let better = match leave {
                        None => true,
                        Some((_, best, bbv)) => ratio < best || (ratio == best && bv < bbv),
                    };
                    if better {
                        leave = Some((i, ratio, bv));
                    }
                }
            }
            let Some((r, _, _)) = leave else {
                // Unbounded direction: impossible here (every program is bounded below by 0),
                // so the column is a rounding artefact; stop improving.
                return Ok(());
            };
            if self.pivots >= MAX_PIVOTS_PER_LP {
                return Err(ForceError::PivotLimit);
            }
            self.pivot(r, c, cost, z);
        }
    }
}

impl<S: Real, const K: usize> Problem<S, K> {
    fn new(
        contacts: &[Contact<S>; K],
        wrench: [S; 3],
        objective: &Objective<S>,
        bounds: &NormalBounds<S>,
    ) -> Result<Self, ForceError> {
        if !(2..=MAX_FINGERS).contains(&K) {
            return Err(ForceError::FingerCount(K));
        }
        let finite2 = |v: [S; 2]| v[0].is_finite() && v[1].is_finite();
        let mut length = S::zero();
        let mut n = [[S::zero(); 2]; K];
        for (i, (c, ni)) in contacts.iter().zip(n.iter_mut()).enumerate() {
            if !finite2(c.r) {
                return Err(ForceError::Position(i));
            }
            if !finite2(c.n) {
                return Err(ForceError::NormalNotFinite(i));
            }
            let len = norm(c.n);
            if (len - S::one()).abs() > S::c(1e-3) {
                return Err(ForceError::NormalNotUnit(i));
            }
            *ni = [c.n[0] / len, c.n[1] / len];
            length = max(length, norm(c.r));
        }
        for (j, x) in wrench.iter().enumerate() {
            if !x.is_finite() {
                return Err(ForceError::Wrench(j));
            }
        }
        let (lo, hi) = (bounds.min_normal, bounds.max_normal);
        if !(lo.is_finite() && lo >= S::zero()) {
            return Err(ForceError::MinNormal);
        }
        if !(hi.is_finite() && hi > S::zero()) {
            return Err(ForceError::MaxNormal);
        }
        if lo > hi {
            return Err(ForceError::BoundsOrder);
        }
        if let Objective::LeastForce { mu, margin_rad } = *objective {
            if !(mu.is_finite() && mu > S::zero()) {
                return Err(ForceError::Mu);
            }
            if !(margin_rad.is_finite() && margin_rad >= S::zero() && margin_rad < mu.atan()) {
                return Err(ForceError::Margin);
            }
        }
        if !(length > S::zero() && length.is_finite()) {
            length = S::one();
        }
        let force = hi;
        let r = contacts.map(|c| [c.r[0] / length, c.r[1] / length]);
        Ok(Self {
            r,
            n,
            w: [
                wrench[0] / force,
                wrench[1] / force,
                wrench[2] / (force * length),
            ],
            lo: lo / force,
            hi: S::one(),
            force,
            tol: Tol::new(),
        })
    }

    /// The four columns of finger i, `(p, q, is_vertex)`.
    fn columns(&self, set: Set<S>) -> [([S; 2], bool); 4] {
        let (lo, hi, z, one) = (self.lo, self.hi, S::zero(), S::one());
        match set {
            Set::Strip => [
                ([lo, z], true),
                ([hi, z], true),
                ([z, one], false),
                ([z, -one], false),
            ],
            Set::Cone(s) => [
                ([lo, s * lo], true),
                ([lo, -s * lo], true),
                ([hi, s * hi], true),
                ([hi, -s * hi], true),
            ],
        }
    }

    /// Solves one program: feasibility over `set`, and with `least` the least `sum p`.
    fn solve(&self, set: Set<S>, least: bool, pivots: &mut u32) -> Result<Lp<S, K>, ForceError> {
        let zero = S::zero();
        let m = 3 + K;
        let nw = 4 * K;
        let mut t = Tableau {
            a: [[zero; MAX_COLS]; MAX_ROWS],
            b: [zero; MAX_ROWS],
            basis: [0; MAX_ROWS],
            m,
            n: nw + m,
            pivots: 0,
        };
        let cols = self.columns(set);
        // Column j = 4 i + c: finger i, corner or ray c.
        let mut pcost = [zero; MAX_COLS];
        for j in 0..nw {
            for (row, e) in t.a.iter_mut().zip(self.column(&cols, j)).take(m) {
                if let Some(x) = row.get_mut(j) {
                    *x = e;
                }
            }
            if let (Some(x), Some((pq, _))) = (pcost.get_mut(j), cols.get(j % 4)) {
                *x = pq[0];
            }
        }
        for (i, bi) in t.b.iter_mut().take(m).enumerate() {
            *bi = self.rhs(i);
        }
        // Non-negative right-hand sides, then one artificial per row.
        for (i, (row, bi)) in t.a.iter_mut().zip(t.b.iter_mut()).take(m).enumerate() {
            if *bi < zero {
                for x in row.iter_mut().take(nw) {
                    *x = -*x;
                }
                *bi = -*bi;
            }
            if let Some(x) = row.get_mut(nw + i) {
                *x = S::one();
            }
        }
        for (i, bv) in t.basis.iter_mut().take(m).enumerate() {
            *bv = nw + i;
        }
        // Phase 1: minimise the sum of the artificials. Reduced costs: minus the column sums.
        let mut cost = [zero; MAX_COLS];
        let mut z = zero;
        for (row, &bi) in t.a.iter().zip(t.b.iter()).take(m) {
            for (d, x) in cost.iter_mut().zip(row.iter()).take(nw) {
                *d -= *x;
            }
            z -= bi;
        }
        let tol = self.tol;
        let run = t.optimise(nw + m, &mut cost, &mut z, tol.pivot);
        *pivots += t.pivots;
        run?;
        // z is minus the sum of the artificials. On a residual above the tolerance, the sum
        // is computed again from the basis (`refine`): the tableau's value carries the rounding
        // of every pivot, and on ill-conditioned grasps it alone called feasible programs
        // infeasible.
        if -z > tol.feasible {
            let again = self.refine(&cols, &t.basis).map(|xb| {
                t.basis
                    .iter()
                    .zip(xb.iter())
                    .take(m)
                    .filter(|(&bv, _)| bv >= nw)
                    .fold(zero, |sum, (_, &v)| sum + v)
            });
            if again.is_none_or(|sum| sum > tol.feasible) {
                return Ok(Lp::Infeasible);
            }
        }
        if least {
            // Drive the artificials out of the basis where a weight column can replace them.
            for r in 0..m {
                let bv = t.basis.get(r).copied().unwrap_or(0);
                if bv < nw {
                    continue;
                }
                let row = t.a.get(r).copied().unwrap_or([zero; MAX_COLS]);
                if let Some(c) = row.iter().take(nw).position(|x| x.abs() > tol.pivot) {
                    let mut dummy = [zero; MAX_COLS];
                    let mut dz = zero;
                    let before = t.pivots;
                    t.pivot(r, c, &mut dummy, &mut dz);
                    *pivots += t.pivots - before;
                }
            }
            // Phase 2: reduced costs of sum p over the weight columns only.
            let mut cost = pcost;
            let mut z = zero;
            for (row, (&bv, &bi)) in t.a.iter().zip(t.basis.iter().zip(t.b.iter())).take(m) {
                let cb = if bv < nw {
                    pcost.get(bv).copied().unwrap_or(zero)
                } else {
                    zero
                };
                if cb != zero {
                    for (d, x) in cost.iter_mut().zip(row.iter()).take(nw) {
                        *d -= cb * *x;
                    }
                    z -= cb * bi;
                }
            }
            for d in cost.iter_mut().skip(nw) {
                *d = zero;
            }
            let before = t.pivots;
            let run = t.optimise(nw, &mut cost, &mut z, tol.pivot);
            *pivots += t.pivots - before;
            run?;
        }
        Ok(Lp::Feasible(Point {
            pq: Self::point(&cols, &t.basis, &t.b),
            set,
            basis: t.basis,
        }))
    }

    /// Each finger's `(p, q)` from the values of the basic variables.
    fn point(
        cols: &[([S; 2], bool); 4],
        basis: &[usize; MAX_ROWS],
        basic: &[S; MAX_ROWS],
    ) -> [[S; 2]; K] {
        let zero = S::zero();
        let (m, nw) = (3 + K, 4 * K);
        let mut x = [zero; MAX_COLS];
        for (&bv, &bi) in basis.iter().zip(basic.iter()).take(m) {
            if bv < nw {
                if let Some(v) = x.get_mut(bv) {
                    *v = bi;
                }
            }
        }
        let mut pq = [[zero; 2]; K];
        for (i, f) in pq.iter_mut().enumerate() {
            for (c, (corner, _)) in cols.iter().enumerate() {
                let wgt = x.get(4 * i + c).copied().unwrap_or(zero);
                f[0] += wgt * corner[0];
                f[1] += wgt * corner[1];
            }
        }
        pq
    }

    /// Column `j = 4 i + c` of the equality rows (before any row is negated): finger `i`'s
    /// corner or ray `c` as a force and torque, then a one in finger `i`'s convexity row when
    /// `c` is a corner.
    fn column(&self, cols: &[([S; 2], bool); 4], j: usize) -> [S; MAX_ROWS] {
        let mut e = [S::zero(); MAX_ROWS];
        let (i, c) = (j / 4, j % 4);
        let (Some(ri), Some(ni), Some((pq, vertex))) = (self.r.get(i), self.n.get(i), cols.get(c))
        else {
            return e;
        };
        let ti = perp(*ni);
        let f = [pq[0] * ni[0] + pq[1] * ti[0], pq[0] * ni[1] + pq[1] * ti[1]];
        for (x, v) in e.iter_mut().zip([f[0], f[1], ri[0] * f[1] - ri[1] * f[0]]) {
            *x = v;
        }
        if *vertex {
            if let Some(x) = e.get_mut(3 + i) {
                *x = S::one();
            }
        }
        e
    }

    /// Right-hand side of equality row `i`: the scaled wrench, then a one per finger.
    fn rhs(&self, i: usize) -> S {
        self.w.get(i).copied().unwrap_or_else(S::one)
    }

    /// The values of the basic variables of the final basis, solved afresh from the original
    /// columns: `B x_B = [w, 1, ..., 1]` by Gaussian elimination with partial pivoting on the
    /// `m x m` basis matrix (an artificial's column is the unit vector of its row, negated where
    /// the row was: where its right-hand side is negative). The tableau's own right-hand side carries the rounding of every pivot: on
    /// ill-conditioned grasps (friction angles near 90 degrees, force limits far above the
    /// wrench) that moved equilibrium by more than 1e-8 of the force limit; this is the
    /// accuracy of one `m x m` solve. `None` (the tableau's values are used) when the matrix is
    /// numerically singular or a weight comes out below `-tol.feasible`.
    fn refine(
        &self,
        cols: &[([S; 2], bool); 4],
        basis: &[usize; MAX_ROWS],
    ) -> Option<[S; MAX_ROWS]> {
        let (zero, one) = (S::zero(), S::one());
        let (m, nw) = (3 + K, 4 * K);
        // Row-major basis matrix with the right-hand side as its last column.
        let mut a = [[zero; MAX_ROWS + 1]; MAX_ROWS];
        for (k, &bv) in basis.iter().enumerate().take(m) {
            let col = if bv < nw {
                self.column(cols, bv)
            } else {
                let mut e = [zero; MAX_ROWS];
                let i = bv - nw;
                if let Some(x) = e.get_mut(i) {
                    *x = if self.rhs(i) < zero { -one } else { one };
                }
                e
            };
            for (row, v) in a.iter_mut().zip(col).take(m) {
                *row.get_mut(k)? = v;
            }
        }
        for (i, row) in a.iter_mut().enumerate().take(m) {
            *row.get_mut(m)? = self.rhs(i);
        }
        for c in 0..m {
            // Partial pivoting: the largest entry of column c at or below row c.
            let mut p = c;
            for r in c + 1..m {
                if a.get(r)?.get(c)?.abs() > a.get(p)?.get(c)?.abs() {
                    p = r;
                }
            }
            a.swap(c, p);
            let prow = *a.get(c)?;
            let piv = *prow.get(c)?;
            if piv.abs() <= self.tol.pivot {
                return None;
            }
            for row in a.iter_mut().take(m).skip(c + 1) {
                let f = *row.get(c)? / piv;
                if f != zero {
                    for (x, pv) in row.iter_mut().zip(prow.iter()).take(m + 1).skip(c) {
                        *x -= f * *pv;
                    }
                }
            }
        }
        let mut x = [zero; MAX_ROWS];
        for c in (0..m).rev() {
            let row = a.get(c)?;
            let mut v = *row.get(m)?;
            for (aij, xj) in row.iter().zip(x.iter()).take(m).skip(c + 1) {
                v -= *aij * *xj;
            }
            let xc = v / *row.get(c)?;
            if !xc.is_finite() || xc < -self.tol.feasible {
                return None;
            }
            *x.get_mut(c)? = xc;
        }
        Some(x)
    }

    /// The largest friction angle of a point; fingers without force do not count, a finger
    /// with a tangential force only counts 90 degrees. On a point of a cone program every
    /// finger has `|q| <= s p` by construction (non-negative weights of the corners), so its
    /// angle is at most `atan(s)`, and `p = 0` there means no force at all.
    fn theta_max(&self, pt: &Point<S, K>) -> S {
        let mut theta = S::zero();
        for [p, q] in pt.pq {
            let a = if p > S::zero() {
                q.abs().atan2_native(p)
            } else if q != S::zero() {
                S::frac_pi_2()
            } else {
                S::zero()
            };
            theta = max(theta, a);
        }
        theta
    }

    /// The answer from the point of the program that gave it, its weights solved afresh from
    /// the original columns of its basis where that works (`refine`; once per call, not per
    /// program: the bisection only needs each program's verdict and largest angle).
    fn finish(&self, pt: &Point<S, K>, iterations: u32) -> Distribution<S, K> {
        let cols = self.columns(pt.set);
        let refined = self.refine(&cols, &pt.basis).map(|basic| Point {
            pq: Self::point(&cols, &pt.basis, &basic),
            ..*pt
        });
        let pt = refined.as_ref().unwrap_or(pt);
        let mut forces = [[S::zero(); 2]; K];
        let mut total = S::zero();
        for ((f, [p, q]), n) in forces.iter_mut().zip(pt.pq).zip(self.n.iter()) {
            let t = perp(*n);
            let (p, q) = (p * self.force, q * self.force);
            *f = [p * n[0] + q * t[0], p * n[1] + q * t[1]];
            total += p;
        }
        Distribution {
            forces,
            theta_max_rad: self.theta_max(pt),
            total_normal: total,
            iterations,
        }
    }

    /// The min-max; `warm`: the bracket to try first (see [`distribute_warm`]).
    fn min_max(&self, warm: Option<[S; 2]>) -> Result<Verdict<S, K>, ForceError> {
        let mut pivots = 0u32;
        let mut lo = S::zero();
        let mut hi = S::frac_pi_2();
        let mut best: Option<Point<S, K>> = None;
        // Warm start: the cones at the upper and the lower end of the guessed bracket. A
        // feasible upper cone is a feasible point and an upper bound (the strip is then not
        // needed); an infeasible lower cone is a lower bound above zero (so is the zero cone).
        // A probe that fails only moves the other end, and the cold steps below take over.
        if let Some([down, up]) = warm.filter(|[a, b]| a.is_finite() && b.is_finite() && a < b) {
            if up > lo && up < hi {
                match self.solve(Set::Cone(up.tan_native()), false, &mut pivots)? {
                    Lp::Feasible(pt) => {
                        hi = min(up, self.theta_max(&pt));
                        best = Some(pt);
                    }
                    Lp::Infeasible => lo = up,
                }
            }
            if best.is_some() && down > lo && down < hi {
                match self.solve(Set::Cone(down.tan_native()), false, &mut pivots)? {
                    Lp::Feasible(pt) => {
                        hi = min(down, self.theta_max(&pt));
                        best = Some(pt);
                    }
                    Lp::Infeasible => lo = down,
                }
            }
        }
        if best.is_none() {
            let strip = match self.solve(Set::Strip, false, &mut pivots)? {
                Lp::Feasible(pt) => pt,
                Lp::Infeasible => return Ok(Verdict::Infeasible(Infeasibility::Bounds)),
            };
            let strip_theta = self.theta_max(&strip);
            if strip_theta < hi {
                hi = strip_theta;
                best = Some(strip);
            }
        }
        // A lower bound above zero means the zero cone has no point either.
        if lo == S::zero() {
            if let Lp::Feasible(pt) = self.solve(Set::Cone(S::zero()), false, &mut pivots)? {
                return Ok(Verdict::Optimal(self.finish(&pt, pivots)));
            }
        }
        let width = minmax_tolerance_rad::<S>();
        for _ in 0..bisection_steps::<S>() {
            if hi - lo <= width {
                break;
            }
            let mid = lo + (hi - lo) / S::TWO;
            match self.solve(Set::Cone(mid.tan_native()), false, &mut pivots)? {
                Lp::Feasible(pt) => {
                    hi = min(mid, self.theta_max(&pt));
                    best = Some(pt);
                }
                Lp::Infeasible => lo = mid,
            }
        }
        Ok(match best {
            Some(pt) => Verdict::Optimal(self.finish(&pt, pivots)),
            None => Verdict::Infeasible(Infeasibility::Cones),
        })
    }

    fn least_force(&self, mu: S, margin_rad: S) -> Result<Verdict<S, K>, ForceError> {
        let mut pivots = 0u32;
        let s = (mu.atan() - margin_rad).tan_native();
        match self.solve(Set::Cone(s), true, &mut pivots)? {
            Lp::Feasible(pt) => Ok(Verdict::Optimal(self.finish(&pt, pivots))),
            Lp::Infeasible => Ok(Verdict::Infeasible(
                match self.solve(Set::Strip, false, &mut pivots)? {
                    Lp::Feasible(_) => Infeasibility::Cones,
                    Lp::Infeasible => Infeasibility::Bounds,
                },
            )),
        }
    }
}

/// The fingertip forces that produce `wrench = [fx, fy, tau]` on the object (`sum f_i = [fx,
/// fy]`, `sum r_i x f_i = tau`) within the normal-force bounds, optimal for `objective`; see the
/// module doc for the problems, the method, the tolerance and the worst-case work.
///
/// Errors: input refused ([`ForceError`] names the field), or [`ForceError::PivotLimit`].
pub fn distribute<S: Real, const K: usize>(
    contacts: &[Contact<S>; K],
    wrench: [S; 3],
    objective: &Objective<S>,
    bounds: &NormalBounds<S>,
) -> Result<Verdict<S, K>, ForceError> {
    distribute_warm(contacts, wrench, objective, bounds, None)
}

/// [`distribute`] with a warm start for the min-max: `bracket_rad = [a, b]`, a guess of the
/// interval that holds the optimal angle (from the previous controller step's answer, on a
/// nearby wrench: [`warm_bracket_rad`]), is tried first: the cone of half-angle `b` (feasible:
/// an upper bound and a point) and the cone of `a` (infeasible: a lower bound), and the
/// bisection continues inside `[a, b]` instead of `[0, 90 degrees]`: in `f32`, with a bracket
/// of `2^-n` of the cold one, `n - 2` programs fewer when the guess holds the optimum. When it
/// does not, the probe that failed only moves the other end of the cold bracket, and the call
/// costs at most one program more than a cold one (`3 + 20` programs in `f32`, `3 + 40` in
/// `f64`). The answer has the same tolerance as a cold call: its `theta_max_rad` is the largest
/// angle of its forces and exceeds the exact min-max by at most [`minmax_tolerance_rad`] (plus
/// the effect of the programs' feasibility tolerance); the forces themselves may differ from a
/// cold call's where the optimum is not unique. `None`, or ends that are not finite or not in
/// order, is a cold start (the same call, bit for bit, as [`distribute`]); an end outside
/// `(0, 90 degrees)` is not tried; least force ignores the bracket.
pub fn distribute_warm<S: Real, const K: usize>(
    contacts: &[Contact<S>; K],
    wrench: [S; 3],
    objective: &Objective<S>,
    bounds: &NormalBounds<S>,
    bracket_rad: Option<[S; 2]>,
) -> Result<Verdict<S, K>, ForceError> {
    let problem = Problem::new(contacts, wrench, objective, bounds)?;
    match *objective {
        Objective::MinMax => problem.min_max(bracket_rad),
        Objective::LeastForce { mu, margin_rad } => problem.least_force(mu, margin_rad),
    }
}

/// The least half-width of a warm bracket, radians: `(pi/2) 2^-10`, 0.088 degrees.
pub fn warm_half_width_rad<S: Real>() -> S {
    let mut w = S::frac_pi_2();
    for _ in 0..10 {
        w /= S::TWO;
    }
    w
}

/// The bracket a controller step tries first ([`distribute_warm`]), from the last two answers:
/// the last angle `theta_rad` moved on by its last change `change_rad` (zero after one answer),
/// give or take half that change and at least [`warm_half_width_rad`].
pub fn warm_bracket_rad<S: Real>(theta_rad: S, change_rad: S) -> [S; 2] {
    let centre = theta_rad + change_rad;
    let w = max(warm_half_width_rad::<S>(), change_rad.abs() / S::TWO);
    [centre - w, centre + w]
}

/// The wrench `[fx, fy, tau]` that forces at the contacts produce on the object.
pub fn wrench_of<S: Real, const K: usize>(
    contacts: &[Contact<S>; K],
    forces: &[[S; 2]; K],
) -> [S; 3] {
    let mut w = [S::zero(); 3];
    for (c, f) in contacts.iter().zip(forces.iter()) {
        w[0] += f[0];
        w[1] += f[1];
        w[2] += c.r[0] * f[1] - c.r[1] * f[0];
    }
    w
}

/// Normal and tangential components `(n.f, t.f)` of a force at a contact.
pub fn contact_components<S: Real>(c: &Contact<S>, f: [S; 2]) -> (S, S) {
    (dot(c.n, f), dot(perp(c.n), f))
}
