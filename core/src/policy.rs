//! Grip policies: how the internal force k is chosen.
//!
//! * [`GripPolicy::PaperRule`]: the paper's rule (section 4.1): among the real roots of the two
//!   quadratics of eq 12, the one with the largest `min(cos theta1, cos theta2)`. It has no answer
//!   when neither quadratic has a real root (then k = 0, [`KSource::NoRoot`]) and it does not see
//!   the limit |k| -> infinity.
//! * [`GripPolicy::MinMax`]: the exact min-max of [`crate::minmax`]; when the infimum is only a
//!   limit, k goes to the grip force limit in that direction (reported as force-limited).
//! * [`GripPolicy::LeastSqueeze`]: the least internal force |k| that keeps both friction angles
//!   at or below `atan(mu) - margin`. Each bound is linear in k (`|a + k b| <= tan(alpha) (c + k d)`
//!   is two half-lines), so the admissible set is an interval, intersected with
//!   `|k| <= max_grip_force`; the answer is its point nearest to 0. When the interval is empty the
//!   best available command is the min-max k restricted to the force limit (the objective is
//!   quasi-convex, so the restricted optimum is the clamp of the unrestricted one; the one
//!   exception is an infimum at a vanishing force, not attained, see [`crate::minmax`]), reported as
//!   [`KSource::BestEffort`]; its status follows from the angles it gives against the friction
//!   cone `atan(mu)` (without the margin): [`GripStatus::SlipRisk`] when a force leaves the cone,
//!   [`GripStatus::Held`] when only the margin is lost. The same fallback answers when the
//!   margin leaves no cone (`margin >= atan(mu)`), and when the admissible set has no point
//!   nearest to zero: its end towards zero is a k where a fingertip force vanishes (a vanished
//!   force does not push, see [`crate::friction`]), so the set is open there; a zero wrench is
//!   the common case.
//! * [`GripPolicy::None`]: no internal force (LQR alone), for comparison.
//!
//! **Default: [`GripPolicy::LeastSqueeze`].** On random grasps the exact min-max is unbounded in
//! a large share of cases: `grasp-design survey --count 1000000` (contact points in a 0.2 m
//! square, normals uniform in angle, forces uniform in [-5, 5] N, seed 1) finds 49.95% optimal,
//! 24.93% unbounded and 25.11% infeasible, so a third of the feasible grasps have their infimum
//! only at infinite squeeze. The pure min-max would drive the grip to its force limit exactly
//! when the grasp is easiest (the contact line inside both friction cones). The
//! least squeeze keeps a stated friction margin with the smallest force, which is what protects a
//! fragile object, and falls back to the min-max when the margin cannot be met.
//! The paper scenario runs the exact min-max, as the paper does.

use crate::minmax::{crossings, search, Line, Search};
use crate::real::{is_positive, max, min, Real};

/// How k is chosen. In scenario files and on command lines: `none`, `paper-rule`, `min-max`,
/// `least-squeeze` (features `serde` and `clap`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum GripPolicy {
    /// No internal force: LQR alone.
    None,
    /// The paper's root selection on eq 12.
    PaperRule,
    /// The exact min-max (crossing or limit).
    MinMax,
    /// The least squeeze within the friction margin.
    #[default]
    LeastSqueeze,
}

/// Physical limits of the grip. Build them with [`GripLimits::new`], which refuses values that
/// would make the policies compute with NaN; a struct literal is taken as given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripLimits<T> {
    /// Coulomb friction coefficient.
    pub mu: T,
    /// Margin below the friction-cone angle `atan(mu)` that the least squeeze keeps, radians.
    pub margin_rad: T,
    /// The largest internal force magnitude |k| a policy may command, N.
    pub max_grip_force_n: T,
}

/// Which grip limit was refused, and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitsError {
    /// `mu` is NaN, infinite, or not greater than zero.
    Mu,
    /// `margin_rad` is NaN, infinite, or negative.
    Margin,
    /// `max_grip_force_n` is NaN, infinite, or not greater than zero.
    MaxGripForce,
}

impl LimitsError {
    /// The name of the refused field of [`GripLimits`].
    pub const fn field(self) -> &'static str {
        match self {
            Self::Mu => "mu",
            Self::Margin => "margin_rad",
            Self::MaxGripForce => "max_grip_force_n",
        }
    }

    /// What the field must be.
    pub const fn requirement(self) -> &'static str {
        match self {
            Self::Mu | Self::MaxGripForce => "must be a finite number greater than zero",
            Self::Margin => "must be a finite number >= 0",
        }
    }
}

impl core::fmt::Display for LimitsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field(), self.requirement())
    }
}

impl core::error::Error for LimitsError {}

impl<T: Real> GripLimits<T> {
    /// Checked limits: `mu` finite and greater than zero, `margin_rad` finite and not negative
    /// (a margin of `atan(mu)` or more is allowed: it leaves no cone, and the least squeeze falls
    /// back to the min-max), `max_grip_force_n` finite and greater than zero.
    ///
    /// ```
    /// use grasp_core::policy::{GripLimits, LimitsError};
    /// assert!(GripLimits::new(0.5_f64, 0.03, 20.0).is_ok());
    /// assert_eq!(GripLimits::new(0.5_f64, f64::NAN, 20.0), Err(LimitsError::Margin));
    /// assert_eq!(
    ///     GripLimits::new(0.5_f64, 0.03, f64::INFINITY).unwrap_err().to_string(),
    ///     "max_grip_force_n: must be a finite number greater than zero"
    /// );
    /// ```
    pub fn new(mu: T, margin_rad: T, max_grip_force_n: T) -> Result<Self, LimitsError> {
        let limits = Self {
            mu,
            margin_rad,
            max_grip_force_n,
        };
        limits.check()?;
        Ok(limits)
    }

    /// The checks of [`GripLimits::new`], for limits built as a struct literal; the first field
    /// that fails, in the order mu, margin, force limit.
    pub fn check(&self) -> Result<(), LimitsError> {
        let zero = T::zero();
        if !(self.mu.is_finite() && self.mu > zero) {
            return Err(LimitsError::Mu);
        }
        if !(self.margin_rad.is_finite() && self.margin_rad >= zero) {
            return Err(LimitsError::Margin);
        }
        if !(self.max_grip_force_n.is_finite() && self.max_grip_force_n > zero) {
            return Err(LimitsError::MaxGripForce);
        }
        Ok(())
    }
}

/// Where the chosen k came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum KSource {
    /// No internal force requested (policy None).
    Zero = 0,
    /// A crossing of eq 12 (paper rule or min-max optimum); with more than two fingers, the
    /// min-max optimum of [`crate::forces::distribute`].
    Crossing = 1,
    /// The min-max infimum is a limit: k at the force limit in its direction.
    Limit = 2,
    /// Paper rule: neither quadratic had a real root; k = 0.
    NoRoot = 3,
    /// Least squeeze: the admissible point nearest to zero; with more than two fingers, the
    /// least total normal force within the margin.
    LeastSqueeze = 4,
    /// No k within the limits meets the margin: the best available (min-max within the limit).
    BestEffort = 5,
    /// No k makes both fingers push: k = 0. With more than two fingers: no force within the
    /// normal-force bounds balances the wrench, and the command is the equilibrating force.
    Infeasible = 6,
}

impl KSource {
    /// The snake_case name of the variant (`"least_squeeze"`, `"best_effort"`, ...), as the
    /// host tools print it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Zero => "zero",
            Self::Crossing => "crossing",
            Self::Limit => "limit",
            Self::NoRoot => "no_root",
            Self::LeastSqueeze => "least_squeeze",
            Self::BestEffort => "best_effort",
            Self::Infeasible => "infeasible",
        }
    }
}

/// What the chosen command does at the contacts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum GripStatus {
    /// Both fingers push and both forces lie inside their friction cones.
    Held = 0,
    /// Both fingers push, but a force lies outside its friction cone: the contact would slip.
    SlipRisk = 1,
    /// A finger would have to pull, or its force vanishes (friction angle of 90 degrees or more,
    /// see [`crate::friction`]): contact loss.
    Pulling = 2,
}

impl GripStatus {
    /// The status of forces of which every finger pushes (`pushing`) or not, all inside their
    /// friction cones (`inside`) or not: a finger that pulls outranks a force outside its cone.
    pub const fn of(pushing: bool, inside: bool) -> Self {
        if !pushing {
            Self::Pulling
        } else if inside {
            Self::Held
        } else {
            Self::SlipRisk
        }
    }

    /// The snake_case name of the variant (`"held"`, `"slip_risk"`, `"pulling"`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Held => "held",
            Self::SlipRisk => "slip_risk",
            Self::Pulling => "pulling",
        }
    }
}

/// The policy's decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripDecision<T> {
    /// Internal force, N (negative squeezes in an opposed grasp).
    pub k_n: T,
    /// Friction angles at k, radians.
    pub theta_rad: [T; 2],
    /// Where k came from.
    pub source: KSource,
    /// What the command does at the contacts.
    pub status: GripStatus,
    /// k was limited to `max_grip_force_n`.
    pub force_limited: bool,
}

/// The grip limits with what every step needs computed once: the friction coefficient, the
/// force limit, and the tangent of the least-squeeze angle `atan(mu) - margin`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedLimits<T> {
    /// Coulomb friction coefficient.
    pub mu: T,
    /// The largest internal force magnitude |k|, N.
    pub max_grip_force_n: T,
    /// `tan(atan(mu) - margin)`, `None` when the margin leaves no cone.
    pub margin_tan: Option<T>,
}

impl<T: Real> PreparedLimits<T> {
    /// Computes the derived values (one arctangent and one tangent). The limits are taken as
    /// given: check them first ([`GripLimits::new`] or [`GripLimits::check`]).
    pub fn new(limits: &GripLimits<T>) -> Self {
        let alpha = limits.mu.atan() - limits.margin_rad;
        Self {
            mu: limits.mu,
            max_grip_force_n: limits.max_grip_force_n,
            margin_tan: (alpha > T::zero()).then(|| alpha.tan_native()),
        }
    }
}

impl GripPolicy {
    /// Chooses k for the two fingers' lines (object frame, from the equilibrating forces).
    pub fn decide<T: Real>(self, lines: &[Line<T>; 2], limits: &GripLimits<T>) -> GripDecision<T> {
        self.decide_prepared(lines, &PreparedLimits::new(limits))
    }

    /// [`Self::decide`] with the limits prepared once (what the controller step uses).
    pub fn decide_prepared<T: Real>(
        self,
        lines: &[Line<T>; 2],
        limits: &PreparedLimits<T>,
    ) -> GripDecision<T> {
        let (k, source) = match self {
            Self::None => (T::zero(), KSource::Zero),
            Self::PaperRule => paper_rule(lines),
            Self::MinMax => min_max_k(lines),
            Self::LeastSqueeze => least_squeeze(lines, limits),
        };
        finish(lines, limits, k, source)
    }
}

fn finish<T: Real>(
    lines: &[Line<T>; 2],
    limits: &PreparedLimits<T>,
    k: T,
    source: KSource,
) -> GripDecision<T> {
    let lim = limits.max_grip_force_n;
    let (k, force_limited) = if k > lim {
        (lim, true)
    } else if k < -lim {
        (-lim, true)
    } else {
        (k, false)
    };
    let theta = [lines[0].angle(k), lines[1].angle(k)];
    // theta <= atan(mu) exactly when |t.P| <= mu n.P: no arctangent needed for the status.
    let mut pushing = true;
    let mut inside = true;
    for l in lines {
        let n = l.normal(k);
        pushing &= n > T::zero();
        inside &= (l.a + k * l.b).abs() <= limits.mu * n;
    }
    let status = GripStatus::of(pushing, inside);
    GripDecision {
        k_n: k,
        theta_rad: theta,
        source,
        status,
        force_limited,
    }
}

fn paper_rule<T: Real>(lines: &[Line<T>; 2]) -> (T, KSource) {
    let mut best: Option<(T, T)> = None;
    for k in crossings(lines).into_iter().flatten() {
        if !k.is_finite() {
            continue;
        }
        let score = min(lines[0].cos(k), lines[1].cos(k));
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((k, score));
        }
    }
    match best {
        Some((k, _)) => (k, KSource::Crossing),
        None => (T::zero(), KSource::NoRoot),
    }
}

fn min_max_k<T: Real>(lines: &[Line<T>; 2]) -> (T, KSource) {
    match search(lines) {
        Search::Optimal(k) => (k, KSource::Crossing),
        // The infimum lies at infinity: ask for an infinite k and let the force limit (reported
        // as force-limited) bring it back.
        Search::Unbounded(direction) => (direction.sign::<T>() * T::INFINITY, KSource::Limit),
        Search::Infeasible => (T::zero(), KSource::Infeasible),
    }
}

/// The interval of k with `|a + k b| <= tau (c + k d)` for both fingers and `|k| <= max`.
fn margin_interval<T: Real>(lines: &[Line<T>; 2], tau: T, limit: T) -> Option<(T, T)> {
    let mut lo = -limit;
    let mut hi = limit;
    for l in lines {
        // +-(a + k b) <= tau (c + k d)  <=>  k (+-b - tau d) <= tau c -+ a.
        for s in [T::one(), -T::one()] {
            let coef = s * l.b - tau * l.d;
            let rhs = tau * l.c - s * l.a;
            if coef > T::zero() {
                hi = min(hi, rhs / coef);
            } else if coef < T::zero() {
                lo = max(lo, rhs / coef);
            } else if rhs < T::zero() {
                return None;
            }
        }
    }
    if lo <= hi {
        Some((lo, hi))
    } else {
        None
    }
}

fn least_squeeze<T: Real>(lines: &[Line<T>; 2], limits: &PreparedLimits<T>) -> (T, KSource) {
    if let Some(tau) = limits.margin_tan {
        if let Some((lo, hi)) = margin_interval(lines, tau, limits.max_grip_force_n) {
            // The admissible set also needs both normals strictly positive; with tau > 0 the
            // bounds imply c + k d >= 0, equal to 0 only where the force vanishes. Checked at k
            // itself, as the min-max search does: the ends of the feasible interval are rounded.
            let k = min(max(T::zero(), lo), hi);
            if is_positive(lines[0].normal(k)) && is_positive(lines[1].normal(k)) {
                return (k, KSource::LeastSqueeze);
            }
        }
    }
    match min_max_k(lines) {
        (_, KSource::Infeasible) => (T::zero(), KSource::Infeasible),
        (k, _) => (k, KSource::BestEffort),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::minmax::lines_from_geometry;

    fn limits() -> GripLimits<f64> {
        GripLimits {
            mu: 0.5,
            margin_rad: 2f64.to_radians(),
            max_grip_force_n: 20.0,
        }
    }

    fn antipodal(fx: f64) -> [Line<f64>; 2] {
        lines_from_geometry(
            [[0.0, 0.05], [0.0, -0.05]],
            [[0.0, -1.0], [0.0, 1.0]],
            [[fx, 0.0], [fx, 0.0]],
        )
        .unwrap()
    }

    #[test]
    fn least_squeeze_meets_the_margin_exactly() {
        let lines = antipodal(1.0);
        let sut = GripPolicy::LeastSqueeze.decide(&lines, &limits());
        assert_eq!(sut.source, KSource::LeastSqueeze);
        assert_eq!(sut.status, GripStatus::Held);
        let alpha = 0.5f64.atan() - 2f64.to_radians();
        // Tangential 1 N: the normal force must be 1/tan(alpha); the squeeze supplies it all.
        assert!((sut.k_n + 1.0 / alpha.tan()).abs() < 1e-12);
        assert!((sut.theta_rad[0] - alpha).abs() < 1e-12);
    }

    #[test]
    fn min_max_on_antipodal_goes_to_the_force_limit_and_says_so() {
        let sut = GripPolicy::MinMax.decide(&antipodal(1.0), &limits());
        assert_eq!(sut.source, KSource::Limit);
        assert!(sut.force_limited);
        assert_eq!(sut.k_n, -20.0);
        assert_eq!(sut.status, GripStatus::Held);
    }

    #[test]
    fn slip_risk_carries_the_best_command_within_the_limit() {
        // 15 N tangential at each finger needs 30 N of squeeze at mu = 0.5: over the 20 N limit.
        let sut = GripPolicy::LeastSqueeze.decide(&antipodal(15.0), &limits());
        assert_eq!(sut.source, KSource::BestEffort);
        assert_eq!(sut.status, GripStatus::SlipRisk);
        assert_eq!(sut.k_n, -20.0);
        assert!(sut.force_limited);
    }

    #[test]
    fn no_internal_force_when_lqr_alone() {
        let sut = GripPolicy::None.decide(&antipodal(1.0), &limits());
        assert_eq!(sut.k_n, 0.0);
        assert_eq!(sut.status, GripStatus::Pulling);
    }

    #[test]
    fn limits_refuse_non_finite_and_out_of_range_values_naming_the_field() {
        let (nan, inf) = (f64::NAN, f64::INFINITY);
        assert_eq!(GripLimits::new(0.5, 0.03, 20.0).unwrap().check(), Ok(()));
        for mu in [nan, inf, -inf, 0.0, -0.5] {
            assert_eq!(
                GripLimits::new(mu, 0.03, 20.0),
                Err(LimitsError::Mu),
                "{mu}"
            );
        }
        for m in [nan, inf, -inf, -1e-9] {
            assert_eq!(
                GripLimits::new(0.5, m, 20.0),
                Err(LimitsError::Margin),
                "{m}"
            );
        }
        for f in [nan, inf, -inf, 0.0, -1.0] {
            let e = GripLimits::new(0.5, 0.03, f);
            assert_eq!(e, Err(LimitsError::MaxGripForce), "{f}");
        }
        // A margin of the whole cone or more is a limit, not an error: it leaves no cone.
        let wide = GripLimits::new(0.5, 1.0, 20.0).unwrap();
        assert_eq!(PreparedLimits::new(&wide).margin_tan, None);
        // In f32 as well, and the first bad field is named.
        assert_eq!(
            GripLimits::new(f32::NAN, f32::NAN, f32::NAN),
            Err(LimitsError::Mu)
        );
        assert_eq!(
            GripLimits::new(0.5f32, 0.0, f32::INFINITY),
            Err(LimitsError::MaxGripForce)
        );
        assert_eq!(
            LimitsError::Mu.to_string(),
            "mu: must be a finite number greater than zero"
        );
        assert_eq!(
            LimitsError::Margin.to_string(),
            "margin_rad: must be a finite number >= 0"
        );
        // A literal with a NaN field is what `check` is for.
        let bad = GripLimits {
            max_grip_force_n: nan,
            ..limits()
        };
        assert_eq!(bad.check(), Err(LimitsError::MaxGripForce));
    }

    #[test]
    fn enum_names_are_the_snake_case_variant_names() {
        let sources = [
            (KSource::Zero, "zero"),
            (KSource::Crossing, "crossing"),
            (KSource::Limit, "limit"),
            (KSource::NoRoot, "no_root"),
            (KSource::LeastSqueeze, "least_squeeze"),
            (KSource::BestEffort, "best_effort"),
            (KSource::Infeasible, "infeasible"),
        ];
        for (i, (s, name)) in sources.iter().enumerate() {
            assert_eq!(s.name(), *name);
            assert_eq!(*s as usize, i);
        }
        let statuses = [
            (GripStatus::Held, "held"),
            (GripStatus::SlipRisk, "slip_risk"),
            (GripStatus::Pulling, "pulling"),
        ];
        for (i, (s, name)) in statuses.iter().enumerate() {
            assert_eq!(s.name(), *name);
            assert_eq!(*s as usize, i);
        }
    }

    #[test]
    fn least_squeeze_on_a_zero_wrench_falls_back_to_the_min_max() {
        // Nothing to hold: every squeeze k < 0 meets the margin, k = 0 is where both forces
        // vanish (no push), so the admissible set has no least |k|. The fallback is the min-max
        // plateau point (1 N of squeeze), inside the cones.
        let lines = lines_from_geometry(
            [[0.0, 0.05], [0.0, -0.05]],
            [[0.0, -1.0], [0.0, 1.0]],
            [[0.0, 0.0], [0.0, 0.0]],
        )
        .unwrap();
        let sut = GripPolicy::LeastSqueeze.decide(&lines, &limits());
        assert_eq!(sut.source, KSource::BestEffort);
        assert_eq!(sut.k_n, -1.0);
        assert_eq!(sut.status, GripStatus::Held);
        assert_eq!(sut.theta_rad, [0.0, 0.0]);
        // No internal force: both forces vanish, 90 degrees, contact loss.
        let none = GripPolicy::None.decide(&lines, &limits());
        assert_eq!(none.theta_rad, [core::f64::consts::FRAC_PI_2; 2]);
        assert_eq!(none.status, GripStatus::Pulling);
    }

    #[test]
    fn paper_rule_prefers_a_vanished_force_to_a_pulling_one() {
        // Crossings at k = -1 and k = 1. At k = -1 finger 1's force vanishes and finger 2 pulls
        // (cos -1); at k = 1 finger 1's force is tangential and finger 2's vanishes, both at
        // 90 degrees (cos 0), no pull: the better of the two. (Were a vanished force scored as
        // the worst angle, both would tie at -1 and the first root, -1, would be taken.)
        let lines = [
            Line {
                a: 1.0,
                b: 1.0,
                c: 0.0,
                d: 0.0,
            },
            Line {
                a: 0.0,
                b: 0.0,
                c: -1.0,
                d: 1.0,
            },
        ];
        let sut = GripPolicy::PaperRule.decide(&lines, &limits());
        assert_eq!(sut.source, KSource::Crossing);
        assert_eq!(sut.k_n, 1.0);
        assert_eq!(sut.status, GripStatus::Pulling);
        assert_eq!(sut.theta_rad, [core::f64::consts::FRAC_PI_2; 2]);
    }

    #[test]
    fn paper_rule_picks_the_equal_angle_root() {
        let lines = lines_from_geometry(
            [[0.1, 0.0], [-0.1, 0.0]],
            [[0.0, 1.0], [0.0, 1.0]],
            [[1.0, 1.0], [0.0, 1.0]],
        )
        .unwrap();
        let sut = GripPolicy::PaperRule.decide(&lines, &limits());
        assert_eq!(sut.source, KSource::Crossing);
        assert!((sut.k_n + 0.5).abs() < 1e-12);
    }
}
