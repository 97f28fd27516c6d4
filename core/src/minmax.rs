//! The exact two-finger min-max of the friction angles (paper section 4.1, eq 10-12).
//!
//! With the internal force k along `u = (r1 - r2)/|r1 - r2|`, the fingertip forces are
//! `P1 = F1 + k u` and `P2 = F2 - k u` (eq 8). Each contact's signed tangential and normal
//! components are affine in k:
//!
//! ```text
//! t_i.P_i = a_i + k b_i        n_i.P_i = c_i + k d_i
//! ```
//!
//! (`a1 = t1.F1, b1 = t1.u, c1 = n1.F1, d1 = n1.u`; finger 2 the same with `-u`). Both fingers
//! push on the open interval `F = {k : c_1 + k d_1 > 0 and c_2 + k d_2 > 0}`, the intersection of
//! two half-lines: empty, bounded, half-infinite or the whole line. On `F` we minimise
//! `max(theta_1, theta_2)` with `theta_i = atan(|s_i|)`, `s_i = (a_i + k b_i)/(c_i + k d_i)`.
//!
//! ## Why the optimum is a crossing of eq 12 or a limit
//!
//! `s_i` is linear-fractional, so on `F` (where its denominator keeps its sign) it is monotone:
//! `s_i' = (b_i c_i - a_i d_i)/(c_i + k d_i)^2` has a constant sign. Hence `|s_i|`, and `theta_i`,
//! is monotone on each side of the zero `z_i = -a_i/b_i` of `s_i`. Cut `F` at the zeros `z_1, z_2`
//! and at the crossings, the real roots of the two quadratics of eq 12,
//! `s_1 = s_2` and `s_1 = -s_2`:
//!
//! ```text
//! (a_1 + k b_1)(c_2 + k d_2) -/+ (a_2 + k b_2)(c_1 + k d_1) = 0.
//! ```
//!
//! Between consecutive cuts no angle changes its direction and the two angles do not cross, so
//! the maximum is one monotone angle and its least value lies at an end of the piece. An end is
//! either a cut point, a finite end of `F`, or `k -> +-infinity`. At a finite end of `F` some
//! `c_i + k d_i -> 0+` and `theta_i -> 90 degrees`, while every interior point has both angles
//! below 90 degrees: a finite end is never the minimum. (The one exception is an end where the
//! whole force `P_i` vanishes; then `a_i + k b_i` and `c_i + k d_i` share their root and `s_i` is
//! constant on `F`. When the other angle is constant too, the plateau rule below applies. When it
//! falls towards that end below `theta_i`'s constant, the infimum is approached only at the end,
//! which is not in `F`: there finger i's force has vanished, it does not push (90 degrees, see
//! [`crate::friction`]). The infimum is then not attained, and the search does not chase the
//! vanishing force: it reports the best crossing inside `F` or the probe below, above the
//! infimum. This takes one finger's force exactly along the contact line, `F_i = -k_v dir_i`, for
//! instance a finger with no equilibrating force; a force off the line by any amount has a
//! crossing near `k_v` instead, at which that finger's force is as small.
//! `a_vanishing_end_is_not_chased` below pins the case.) A zero `z_i` is the minimum only when the
//! other angle is not larger there; if it is smaller, `theta_i` alone is the maximum and has its
//! minimum 0 there, so both are 0: a crossing. Hence the infimum is attained at a crossing of
//! eq 12 (where both angles are equal) or is only approached as `|k| -> infinity`, where
//! `theta_i -> atan2(|b_i|, +-d_i)`: the angle between the contact line and the normals. The
//! paper's rule keeps the crossings only; this solver also reports the limit
//! ([`MinMax::Unbounded`]), as happens in an antipodal grasp, where the infimum is 0 degrees at
//! infinite squeeze.
//!
//! The search therefore evaluates only the crossings (and the probe below); the zeros serve the
//! argument, not the search. Degenerate cases are handled by the same candidate search: a quadratic whose leading
//! coefficient vanishes is solved as linear (or has no root when constant); a negative
//! discriminant gives no crossing; roots outside `F` are dropped; when an angle is constant on
//! `F` (a plateau, for instance with zero wrench, where every `k` in `F` is optimal) one interior
//! probe point is added so that a finite optimum is always reported: the midpoint of a bounded
//! `F`, otherwise the point at distance `max(1, |end|)` inside its finite end (for zero wrench:
//! `|k| = 1 N` in the squeezing direction), otherwise `k = 0`.

use crate::friction::angle_rad;
use crate::real::{dot, is_positive, max, min, norm, perp, Real};

/// The affine components of one finger's force in k: tangential `a + k b`, normal `c + k d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line<T> {
    /// Tangential component at k = 0, N.
    pub a: T,
    /// Tangential rate per unit k.
    pub b: T,
    /// Normal component at k = 0, N.
    pub c: T,
    /// Normal rate per unit k.
    pub d: T,
}

impl<T: Real> Line<T> {
    /// The line of a finger with equilibrating force `f`, inward unit normal `n`, and internal
    /// direction `dir` (`u` for finger 1, `-u` for finger 2), both unit vectors.
    ///
    /// The rates `b = t.dir` and `d = n.dir` are products of unit vectors, in [-1, 1]; a value
    /// within a few ulps of zero is the rounding noise of a perpendicular pair and is taken as
    /// exactly zero, so that a normal perpendicular to the contact line does not turn into a
    /// feasible bound at |k| ~ 1e16.
    pub fn new(n: [T; 2], f: [T; 2], dir: [T; 2]) -> Self {
        let t = perp(n);
        let snap = |v: T| {
            if v.abs() <= T::tie_tolerance() {
                T::zero()
            } else {
                v
            }
        };
        Self {
            a: dot(t, f),
            b: snap(dot(t, dir)),
            c: dot(n, f),
            d: snap(dot(n, dir)),
        }
    }

    /// [`pseudo_angle`] at k: orders like the friction angle.
    #[inline]
    pub fn key(&self, k: T) -> T {
        pseudo_angle((self.a + k * self.b).abs(), self.c + k * self.d)
    }

    /// [`pseudo_angle`] of the limit as k -> +infinity (`positive`) or -infinity.
    #[inline]
    pub fn limit_key(&self, positive: bool) -> T {
        let d = if positive { self.d } else { -self.d };
        pseudo_angle(self.b.abs(), d)
    }

    /// Friction angle at k, radians in [0, pi].
    #[inline]
    pub fn angle(&self, k: T) -> T {
        angle_rad(self.a + k * self.b, self.c + k * self.d)
    }

    /// Normal component at k, N.
    #[inline]
    pub fn normal(&self, k: T) -> T {
        self.c + k * self.d
    }

    /// Cosine of the friction angle at k: 0 (90 degrees) for a vanished force, as
    /// [`crate::friction`] defines it.
    #[inline]
    pub fn cos(&self, k: T) -> T {
        let t = self.a + k * self.b;
        let n = self.c + k * self.d;
        let len = norm([t, n]);
        if len > T::zero() {
            n / len
        } else {
            T::zero()
        }
    }

    /// Limit of the friction angle as k -> +infinity (`positive`) or -infinity.
    #[inline]
    pub fn limit_angle(&self, positive: bool) -> T {
        let d = if positive { self.d } else { -self.d };
        angle_rad(self.b, d)
    }
}

/// Which way k grows without bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// k -> +infinity.
    Positive,
    /// k -> -infinity (in the usual opposed grasp, ever harder squeeze).
    Negative,
}

impl Direction {
    /// +1 or -1.
    pub fn sign<T: Real>(self) -> T {
        match self {
            Self::Positive => T::one(),
            Self::Negative => -T::one(),
        }
    }
}

/// The result of the min-max.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MinMax<T> {
    /// The minimum is attained at a finite k.
    Optimal {
        /// Internal force, N.
        k: T,
        /// `max(theta1, theta2)`, radians.
        theta_rad: T,
        /// Friction angles of both contacts at k, radians.
        thetas_rad: [T; 2],
    },
    /// The infimum is approached only as |k| -> infinity.
    Unbounded {
        /// The direction in which k grows.
        direction: Direction,
        /// The limit of `max(theta1, theta2)`, radians.
        theta_limit_rad: T,
    },
    /// No k makes both fingers push.
    Infeasible,
}

/// Geometry the min-max cannot work with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeometryError {
    /// The contact points coincide: no contact line.
    CoincidentContacts,
    /// A normal is the zero vector (index 0 or 1).
    ZeroNormal(usize),
    /// An input is NaN or infinite.
    NonFinite,
}

impl core::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::CoincidentContacts => write!(f, "r1 and r2 coincide: no contact line"),
            Self::ZeroNormal(0) => write!(f, "n1 is the zero vector"),
            Self::ZeroNormal(_) => write!(f, "n2 is the zero vector"),
            Self::NonFinite => write!(f, "an input is not a finite number"),
        }
    }
}

impl core::error::Error for GeometryError {}

/// The open feasible interval `(lo, hi)`, `None` for an infinite end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval<T> {
    /// Lower end (exclusive); `None` for -infinity.
    pub lo: Option<T>,
    /// Upper end (exclusive); `None` for +infinity.
    pub hi: Option<T>,
}

impl<T: Real> Interval<T> {
    /// Whether k lies strictly inside.
    #[inline]
    pub fn contains(&self, k: T) -> bool {
        self.lo.is_none_or(|lo| k > lo) && self.hi.is_none_or(|hi| k < hi)
    }
}

/// The k for which both normal components are positive; `None` when empty.
pub fn feasible_interval<T: Real>(lines: &[Line<T>; 2]) -> Option<Interval<T>> {
    let mut lo: Option<T> = None;
    let mut hi: Option<T> = None;
    for l in lines {
        if l.d > T::zero() {
            let b = -l.c / l.d;
            lo = Some(lo.map_or(b, |v| max(v, b)));
        } else if l.d < T::zero() {
            let b = -l.c / l.d;
            hi = Some(hi.map_or(b, |v| min(v, b)));
        } else if !is_positive(l.c) {
            return None;
        }
    }
    if let (Some(l), Some(h)) = (lo, hi) {
        if !is_positive(h - l) {
            return None;
        }
    }
    Some(Interval { lo, hi })
}

/// The real roots of `q2 k^2 + q1 k + q0` (numerically stable form; degenerate cases solved as
/// linear or constant). At most two.
pub fn quadratic_roots<T: Real>(q2: T, q1: T, q0: T) -> [Option<T>; 2] {
    let zero = T::zero();
    if q2 == zero {
        if q1 == zero {
            return [None, None];
        }
        return [Some(-q0 / q1), None];
    }
    let disc = q1 * q1 - T::FOUR * q2 * q0;
    if disc < zero {
        return [None, None];
    }
    let sq = disc.root();
    let q = if q1 >= zero {
        -(q1 + sq) / T::TWO
    } else {
        -(q1 - sq) / T::TWO
    };
    if q == zero {
        // q1 = 0 and disc = 0, hence q0 = 0: a double root at 0.
        return [Some(zero), None];
    }
    [Some(q / q2), Some(q0 / q)]
}

/// The crossings of eq 12: roots of `s1 = s2` and of `s1 = -s2` (up to four).
pub fn crossings<T: Real>(lines: &[Line<T>; 2]) -> [Option<T>; 4] {
    let [l1, l2] = lines;
    let mut out = [None; 4];
    for (slot, sigma) in [(0usize, -T::one()), (2usize, T::one())] {
        let q2 = l1.b * l2.d + sigma * l2.b * l1.d;
        let q1 = l1.a * l2.d + l1.b * l2.c + sigma * (l2.a * l1.d + l2.b * l1.c);
        let q0 = l1.a * l2.c + sigma * l2.a * l1.c;
        let [r0, r1] = quadratic_roots(q2, q1, q0);
        if let Some(s) = out.get_mut(slot) {
            *s = r0;
        }
        if let Some(s) = out.get_mut(slot + 1) {
            *s = r1;
        }
    }
    out
}

/// `max(theta1, theta2)` at k, with both angles.
#[inline]
pub fn objective<T: Real>(lines: &[Line<T>; 2], k: T) -> (T, [T; 2]) {
    let t = [lines[0].angle(k), lines[1].angle(k)];
    (max(t[0], t[1]), t)
}

fn probe<T: Real>(f: &Interval<T>) -> T {
    let one = T::one();
    match (f.lo, f.hi) {
        (Some(l), Some(h)) => l + (h - l) / T::TWO,
        (Some(l), None) => l + max(l.abs(), one),
        (None, Some(h)) => h - max(h.abs(), one),
        (None, None) => T::zero(),
    }
}

/// What the search over k finds, without the angles (see [`solve_lines`] for those).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Search<T> {
    /// The minimum is attained at this finite k.
    Optimal(T),
    /// The infimum is approached only as k grows without bound in this direction.
    Unbounded(Direction),
    /// No k makes both fingers push.
    Infeasible,
}

/// The exact min-max search over k on prepared lines (see the module doc).
///
/// Candidates are compared by [`pseudo_angle`], which orders friction angles exactly as the
/// angles themselves, so no arctangent is evaluated here: the controller step computes the
/// angles of the chosen k only.
pub fn search<T: Real>(lines: &[Line<T>; 2]) -> Search<T> {
    let Some(f) = feasible_interval(lines) else {
        return Search::Infeasible;
    };
    // Open ends as infinities: `lo < k < hi` also refuses infinite and NaN candidates.
    let (lo, hi) = (f.lo.unwrap_or(-T::INFINITY), f.hi.unwrap_or(T::INFINITY));
    let consider = |k: T, best: Option<(T, T)>| {
        // Both normal components checked at k itself too: at a crossing where a whole
        // fingertip force vanishes, the computed end of F may round to just beyond k.
        if lo < k && k < hi && is_positive(lines[0].normal(k)) && is_positive(lines[1].normal(k)) {
            let v = max(lines[0].key(k), lines[1].key(k));
            if best.is_none_or(|(_, bv)| v < bv) {
                return Some((k, v));
            }
        }
        best
    };
    let mut best: Option<(T, T)> = None;
    for k in crossings(lines).into_iter().flatten() {
        best = consider(k, best);
    }
    // The interior probe matters only where no crossing lies in F (on a plateau the quadratics
    // vanish identically); elsewhere the minimum over F is at a crossing or a limit.
    if best.is_none() {
        best = consider(probe(&f), best);
    }
    let mut limit: Option<(Direction, T)> = None;
    if f.hi.is_none() {
        let v = max(lines[0].limit_key(true), lines[1].limit_key(true));
        limit = Some((Direction::Positive, v));
    }
    if f.lo.is_none() {
        let v = max(lines[0].limit_key(false), lines[1].limit_key(false));
        if limit.is_none_or(|(_, lv)| v < lv) {
            limit = Some((Direction::Negative, v));
        }
    }
    match (best, limit) {
        (Some((k, v)), Some((dir, lv))) => {
            if lv < v - T::tie_tolerance() * max(v, T::one()) {
                Search::Unbounded(dir)
            } else {
                Search::Optimal(k)
            }
        }
        (Some((k, _)), None) => Search::Optimal(k),
        (None, Some((dir, _))) => Search::Unbounded(dir),
        // The probe always lies inside a non-empty F; kept for completeness.
        (None, None) => Search::Infeasible,
    }
}

/// The exact min-max over k on prepared lines, with the angles (see the module doc).
pub fn solve_lines<T: Real>(lines: &[Line<T>; 2]) -> MinMax<T> {
    match search(lines) {
        Search::Optimal(k) => {
            let (theta_rad, thetas_rad) = objective(lines, k);
            MinMax::Optimal {
                k,
                theta_rad,
                thetas_rad,
            }
        }
        Search::Unbounded(direction) => {
            let pos = direction == Direction::Positive;
            MinMax::Unbounded {
                direction,
                theta_limit_rad: max(lines[0].limit_angle(pos), lines[1].limit_angle(pos)),
            }
        }
        Search::Infeasible => MinMax::Infeasible,
    }
}

/// A number that orders friction angles exactly as the angles do, without an arctangent.
///
/// With `|t| = |P| sin theta` and `n = |P| cos theta` for theta in [0, pi]:
/// `|t| / (|t| + n)` for `n >= 0` (0 to 1 as theta goes from 0 to 90 degrees) and
/// `2 - |t| / (|t| - n)` for `n < 0` (1 to 2 as theta goes on to 180 degrees). Both pieces are
/// strictly increasing in theta and meet at 1. A vanished force gets 1, the value of 90 degrees,
/// as [`crate::friction`] defines its angle.
///
/// ```
/// use grasp_core::minmax::pseudo_angle;
/// let a: f64 = pseudo_angle(1.0, 3.0); // 18.4 degrees
/// let b: f64 = pseudo_angle(1.0, 1.0); // 45 degrees
/// let c: f64 = pseudo_angle(1.0, -1.0); // 135 degrees
/// assert!(a < b && b < c);
/// assert_eq!(b, 0.5);
/// assert_eq!(c, 1.5);
/// assert_eq!(pseudo_angle(0.0_f64, 0.0), 1.0); // a vanished force: 90 degrees
/// ```
#[inline]
pub fn pseudo_angle<T: Real>(t_abs: T, n: T) -> T {
    let zero = T::zero();
    if n >= zero {
        let d = t_abs + n;
        if d > zero {
            t_abs / d
        } else {
            T::one()
        }
    } else {
        T::TWO - t_abs / (t_abs - n)
    }
}

/// Builds the two lines from contact points, inward normals (normalised here) and equilibrating
/// forces: `P1 = f1 + k u`, `P2 = f2 - k u`, `u = (r1 - r2)/|r1 - r2|`.
pub fn lines_from_geometry<T: Real>(
    r: [[T; 2]; 2],
    n: [[T; 2]; 2],
    f: [[T; 2]; 2],
) -> Result<[Line<T>; 2], GeometryError> {
    let all = r.iter().chain(n.iter()).chain(f.iter()).flatten();
    if all.into_iter().any(|v| !v.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    let [r1, r2] = r;
    let d = [r1[0] - r2[0], r1[1] - r2[1]];
    let len = norm(d);
    if !is_positive(len) || !len.is_finite() {
        return Err(GeometryError::CoincidentContacts);
    }
    let u = [d[0] / len, d[1] / len];
    let mut unit = [[T::zero(); 2]; 2];
    for (i, (dst, src)) in unit.iter_mut().zip(n).enumerate() {
        let l = norm(src);
        if !is_positive(l) || !l.is_finite() {
            return Err(GeometryError::ZeroNormal(i));
        }
        *dst = [src[0] / l, src[1] / l];
    }
    let [f1, f2] = f;
    Ok([
        Line::new(unit[0], f1, u),
        Line::new(unit[1], f2, [-u[0], -u[1]]),
    ])
}

/// The min-max from geometry: see [`lines_from_geometry`] and the module doc.
///
/// ```
/// use grasp_core::minmax::{solve, MinMax};
/// // Two fingers below the object pushing up, contact line horizontal.
/// let r = [[0.1, 0.0], [-0.1, 0.0]];
/// let n = [[0.0, 1.0], [0.0, 1.0]];
/// let f = [[1.0, 1.0], [0.0, 1.0]];
/// match solve(r, n, f).unwrap() {
///     MinMax::Optimal { k, theta_rad, thetas_rad } => {
///         // Equal angles: P1 = (1 + k, 1), P2 = (-k, 1), so k = -1/2 and 26.565 degrees.
///         assert!((k + 0.5_f64).abs() < 1e-12);
///         assert!((theta_rad.to_degrees() - 26.565051177).abs() < 1e-8);
///         assert!((thetas_rad[0] - thetas_rad[1]).abs() < 1e-12);
///     }
///     other => panic!("{other:?}"),
/// }
/// ```
pub fn solve<T: Real>(
    r: [[T; 2]; 2],
    n: [[T; 2]; 2],
    f: [[T; 2]; 2],
) -> Result<MinMax<T>, GeometryError> {
    Ok(solve_lines(&lines_from_geometry(r, n, f)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(x: f64) -> f64 {
        x.to_degrees()
    }

    #[test]
    fn antipodal_grasp_is_unbounded_with_zero_limit() {
        // Fingers on top and bottom faces, contact line along both normals.
        let r: [[f64; 2]; 2] = [[0.0, 0.05], [0.0, -0.05]];
        let n = [[0.0, -1.0], [0.0, 1.0]];
        let f = [[0.5, 0.1], [0.5, 0.1]];
        match solve(r, n, f).unwrap() {
            MinMax::Unbounded {
                direction,
                theta_limit_rad,
            } => {
                assert_eq!(direction, Direction::Negative);
                // Exactly 0: the contact line's tangential rate is snapped to 0 (Line::new).
                assert_eq!(theta_limit_rad, 0.0);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn infeasible_when_no_k_makes_both_push() {
        // Both normals perpendicular to the contact line and one finger pulls.
        let r = [[0.05, 0.0], [-0.05, 0.0]];
        let n = [[0.0, 1.0], [0.0, 1.0]];
        let f = [[0.0, -1.0], [0.0, 1.0]];
        assert_eq!(solve(r, n, f).unwrap(), MinMax::Infeasible);
    }

    #[test]
    fn zero_wrench_gives_unit_squeeze_on_the_plateau() {
        let r = [[0.05, 0.01], [-0.05, 0.0]];
        let n = [[-0.9, 0.3], [1.0, 0.2]];
        let f = [[0.0, 0.0], [0.0, 0.0]];
        match solve(r, n, f).unwrap() {
            MinMax::Optimal { k, theta_rad, .. } => {
                assert!((k + 1.0_f64).abs() < 1e-12, "{k}");
                let l = lines_from_geometry(r, n, f).unwrap();
                // The angles are constant on F, equal to the limit angles.
                let lim = l[0].limit_angle(false).max(l[1].limit_angle(false));
                assert!((theta_rad - lim).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn coincident_contacts_and_zero_normals_are_errors() {
        let f = [[0.0, 1.0], [0.0, 1.0]];
        let n = [[0.0, 1.0], [0.0, 1.0]];
        assert_eq!(
            solve([[1.0, 1.0], [1.0, 1.0]], n, f),
            Err(GeometryError::CoincidentContacts)
        );
        assert_eq!(
            solve([[1.0, 1.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 0.0]], f),
            Err(GeometryError::ZeroNormal(1))
        );
        assert_eq!(
            solve([[1.0, f64::NAN], [0.0, 1.0]], n, f),
            Err(GeometryError::NonFinite)
        );
    }

    #[test]
    fn a_crossing_where_a_fingertip_force_vanishes_is_not_taken() {
        // Found by fuzzing: finger 2's force vanishes at k = 19.158 (a crossing), and the
        // computed end of F rounded to just above it.
        let r = [[1.0, 0.0], [-10.719, 0.0]];
        let n = [[1.0, 0.0], [19.158, -10.678]];
        let f = [[2.048, 0.0], [19.158, 0.0]];
        match solve(r, n, f).unwrap() {
            MinMax::Optimal { k, thetas_rad, .. } => {
                let l = lines_from_geometry(r, n, f).unwrap();
                assert!(l[0].normal(k) > 0.0 && l[1].normal(k) > 0.0, "k = {k}");
                assert!(thetas_rad[1] > 0.1, "{thetas_rad:?}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_vanished_force_reads_90_degrees_in_every_measure() {
        // Finger 1's force vanishes at k = -1: P1 = (1, 0) + k (1, 0).
        let l = Line::<f64> {
            a: 1.0,
            b: 1.0,
            c: 0.0,
            d: 0.0,
        };
        let v = Line::<f64> {
            a: 0.0,
            b: 0.0,
            c: 0.0,
            d: 0.0,
        };
        for (line, k) in [(l, -1.0), (v, 0.0), (v, 3.0)] {
            assert_eq!(line.angle(k), core::f64::consts::FRAC_PI_2);
            assert_eq!(line.cos(k), 0.0);
            assert_eq!(line.key(k), 1.0);
            // The same values as a purely tangential force (n.P = 0, t.P != 0).
            let tangential = Line { a: 2.0, ..line };
            assert_eq!(tangential.angle(k), line.angle(k));
            assert_eq!(tangential.cos(k), line.cos(k));
            assert_eq!(tangential.key(k), line.key(k));
        }
        // Ordering: below every pulling force, above every pushing one.
        assert!(pseudo_angle(0.0_f64, 0.0) > pseudo_angle(1.0, 1e-10));
        assert!(pseudo_angle(0.0_f64, 0.0) < pseudo_angle(1.0, -1e-10));
    }

    #[test]
    fn a_vanishing_end_is_not_chased() {
        // Found by the least-squeeze brute force: finger 1 has no equilibrating force, so P1 = k u
        // pushes for k < 0 at 0 degrees and vanishes at k = 0; finger 2's angle falls towards
        // k = 0, where it is 0. The infimum, 0, is approached only as k -> 0-, where finger 1
        // stops pushing: not attained. The search reports its probe (1 N inside the end).
        let r: [[f64; 2]; 2] = [[0.01, 0.0], [-0.01, 0.0]];
        let n = [[-1.0, 0.0], [0.9907141808447217, 0.13596106749055734]];
        let f = [[0.0, 0.0], [0.19814283616894435, 0.02719221349811147]];
        match solve(r, n, f).unwrap() {
            MinMax::Optimal { k, thetas_rad, .. } => {
                assert_eq!(k, -1.0);
                assert_eq!(thetas_rad[0], 0.0);
                assert!((thetas_rad[1] - 0.11369206690055085).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        let l = lines_from_geometry(r, n, f).unwrap();
        let near = objective(&l, -1e-9).0;
        assert!(near < 1e-9 && l[0].normal(-1e-9) > 0.0, "{near}");
        // Off the line by 1e-9 N: an ordinary crossing near the end, with a tiny finger-1 force.
        let f = [[0.0, 1e-9], f[1]];
        match solve(r, n, f).unwrap() {
            MinMax::Optimal { k, theta_rad, .. } => {
                assert!(k < 0.0 && k > -1e-4 && theta_rad < 1e-4, "{k} {theta_rad}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn quadratic_degenerate_forms() {
        assert_eq!(quadratic_roots(0.0, 0.0, 1.0), [None, None]);
        assert_eq!(quadratic_roots(0.0, 2.0, -4.0), [Some(2.0), None]);
        assert_eq!(quadratic_roots(1.0, 0.0, 1.0), [None, None]);
        assert_eq!(quadratic_roots(1.0, 0.0, 0.0), [Some(0.0), None]);
        let [a, b] = quadratic_roots(1.0, -3.0, 2.0);
        let mut r = [a.unwrap(), b.unwrap()];
        r.sort_by(f64::total_cmp);
        assert_eq!(r, [1.0, 2.0]);
        // Tiny leading coefficient: the stable form keeps the ordinary root exact (q0 / q, with
        // q = -1), the other one is q / q2.
        let [a, b] = quadratic_roots(1e-20_f64, 1.0, -1.0);
        assert_eq!(b, Some(1.0));
        assert!(a.unwrap() < -9.9e19);
    }

    #[test]
    fn optimum_equalises_angles_in_the_paper_steady_state() {
        let m = crate::gains::PAPER.model::<f64>().unwrap();
        let g = crate::grasp::Grasp::<f64>::new(&m).unwrap();
        let fe = g.min_norm_forces([15.0 * 0.3345, 12.0 * 0.4456, 0.0]);
        let r = [m.contacts[0].position_m, m.contacts[1].position_m];
        let n = [m.contacts[0].normal, m.contacts[1].normal];
        match solve(r, n, [[fe[0], fe[1]], [fe[2], fe[3]]]).unwrap() {
            MinMax::Optimal {
                theta_rad,
                thetas_rad,
                ..
            } => {
                assert!((thetas_rad[0] - thetas_rad[1]).abs() < 1e-10);
                assert!(deg(theta_rad) > 35.0 && deg(theta_rad) < 50.0);
            }
            other => panic!("{other:?}"),
        }
    }
}
