//! The controller step: sensor state -> state error -> LQR command -> equilibrating force ->
//! internal force -> fingertip command, for `K` fingers (`2..=MAX_FINGERS`, two by default).
//!
//! ```text
//! U     = U_ff - K (X - X_target)        LQR about the target (K precomputed on the host), 2k
//! U_ff  = G+ Ks (pose_target - rest)     minimum-norm force holding the object at the target
//! Fe    = G+ G U                         equilibrating part (object frame)
//! P     = Fe + k [u; -u]                 two fingers: internal force chosen by the grip policy
//! P     = distribute(G U)                k > 2 fingers: the force distribution of the policy
//! ```
//!
//! With two fingers the internal forces span one dimension and the policies of
//! [`crate::policy`] choose it in closed form. With more they span `2k - 3`, and the forces come
//! from [`crate::forces::distribute`] on the wrench `G U`, which balances it exactly:
//! [`GripPolicy::MinMax`] minimises the largest friction angle, [`GripPolicy::LeastSqueeze`]
//! the total normal force within the friction margin (falling back to the min-max when no
//! force meets it, reported as [`KSource::BestEffort`]), [`GripPolicy::None`] adds no internal
//! force; [`GripPolicy::PaperRule`] is a two-finger rule and refused. Every normal force lies in
//! `[0, grip.max_force_n]`: for k > 2 fingers `max_grip_force_n` bounds each finger's normal
//! force (for two fingers it bounds |k|), and the least normal force is zero: a finger the
//! distribution leaves without force is unused, not pulling ([`UNUSED_FRACTION`]). When no force
//! within the bound balances the wrench, the command is the equilibrating force, reported as
//! [`KSource::Infeasible`].
//!
//! The forces are turned into the object frame by the measured angle phi, where the grasp
//! geometry is constant, and back into the base frame for the command: the friction angles are
//! those of the actual, rotated contacts. The step is deterministic, allocation-free, of constant
//! cost (one sine and cosine, a fixed candidate set in the min-max) and never panics: a
//! non-finite state is refused with [`StepError::NonFiniteState`], and a command that overflowed
//! is refused with [`StepError::NonFiniteOutput`] rather than sent.

use crate::forces::{self, Contact as ForceContact, ForceError, NormalBounds, Objective, Verdict};
use crate::friction::{angle_rad, components};
use crate::grasp::Grasp;
use crate::minmax::Line;
use crate::model::{Contact, GraspModel, ModelError, Object};
use crate::policy::{GripLimits, GripPolicy, GripStatus, KSource, LimitsError, PreparedLimits};
use crate::real::{rotate, Real};

/// Everything the controller needs, in `f64` constants: what the host generates from a scenario.
/// `K` fingers (two by default) and `R = 2K` force components: `gain` has one row per force
/// component (`R` is a parameter of its own because stable Rust cannot write `2 * K` in a type;
/// every use checks `R == 2K` at compile time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSpec<const K: usize = 2, const R: usize = 4> {
    /// Scenario name.
    pub name: &'static str,
    /// Object mass, kg.
    pub mass_kg: f64,
    /// Object inertia, kg m^2.
    pub inertia_kg_m2: f64,
    /// Environment stiffness `[kx N/m, ky N/m, kphi N m/rad]`.
    pub stiffness: [f64; 3],
    /// Environment rest pose `[x m, y m, phi rad]`.
    pub rest_pose: [f64; 3],
    /// Contact points, object frame, m.
    pub contacts_m: [[f64; 2]; K],
    /// Inward contact normals, object frame.
    pub normals: [[f64; 2]; K],
    /// Friction coefficient.
    pub mu: f64,
    /// LQR gain K (2k x 6), u = -K x.
    pub gain: [[f64; 6]; R],
    /// Target state `[x, x', y, y', phi, phi']`.
    pub target: [f64; 6],
    /// Initial state of the scenario.
    pub initial_state: [f64; 6],
    /// Grip policy.
    pub policy: GripPolicy,
    /// Friction margin of the least squeeze, radians.
    pub margin_rad: f64,
    /// Two fingers: the largest internal force |k|, N. More fingers: the largest normal force
    /// of each finger, N.
    pub max_grip_force_n: f64,
    /// More than two fingers: the least normal force of each finger, N (`0`: a finger may
    /// carry nothing, and the distribution may leave it without force, which lets its contact
    /// go). Two fingers: `0` (the internal force k sets both normal forces).
    pub min_finger_force_n: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
}

impl<const K: usize, const R: usize> ControllerSpec<K, R> {
    /// The number of fingers.
    pub const FINGERS: usize = K;

    /// The validated grasp model of this spec in type `T`.
    pub fn model<T: Real>(&self) -> Result<GraspModel<T, K>, ModelError> {
        const { assert!(R == 2 * K, "R must be 2K") };
        let v2 = |a: [f64; 2]| [T::c(a[0]), T::c(a[1])];
        let v3 = |a: [f64; 3]| [T::c(a[0]), T::c(a[1]), T::c(a[2])];
        let mut contacts = [Contact {
            position_m: [T::zero(); 2],
            normal: [T::zero(); 2],
        }; K];
        for ((c, r), n) in contacts
            .iter_mut()
            .zip(self.contacts_m.iter())
            .zip(self.normals.iter())
        {
            *c = Contact {
                position_m: v2(*r),
                normal: v2(*n),
            };
        }
        GraspModel::new(
            Object {
                mass_kg: T::c(self.mass_kg),
                inertia_kg_m2: T::c(self.inertia_kg_m2),
                stiffness: v3(self.stiffness),
                rest_pose: v3(self.rest_pose),
            },
            contacts,
            T::c(self.mu),
        )
    }
}

/// Why a step was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// `state[index]` is NaN or infinite.
    NonFiniteState {
        /// Index into `[x, x', y, y', phi, phi']`.
        index: usize,
    },
    /// The command overflowed to a non-finite number (the state is far out of range).
    NonFiniteOutput,
    /// More than two fingers: the force distribution refused the step (a linear program
    /// reached its pivot bound, [`ForceError::PivotLimit`]).
    Distribution(ForceError),
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteState { index } => write!(f, "state[{index}] is not a finite number"),
            Self::NonFiniteOutput => write!(f, "the command overflowed: state far out of range"),
            Self::Distribution(e) => write!(f, "force distribution: {e}"),
        }
    }
}

impl core::error::Error for StepError {}

/// Why a controller could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The grasp model is invalid.
    Model(ModelError),
    /// A controller field is not finite or out of range, named as in the scenario file:
    /// `gain`, `target`, `friction.mu`, `grip.margin_deg` (the spec's `margin_rad`),
    /// `grip.max_force_n` (the spec's `max_grip_force_n`), `grip.policy` (the paper rule with
    /// more than two fingers).
    Field(&'static str),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Model(e) => e.fmt(f),
            Self::Field(name) => write!(f, "{name}: not a finite number in range"),
        }
    }
}

impl core::error::Error for ConfigError {}

impl From<ModelError> for ConfigError {
    fn from(e: ModelError) -> Self {
        Self::Model(e)
    }
}

/// One step's command and diagnostics, for `K` fingers and `R = 2K` force components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput<T, const K: usize = 2, const R: usize = 4> {
    /// Fingertip command `[f1x, f1y, ..., fKx, fKy]`, base frame, N.
    pub forces_n: [T; R],
    /// The same without internal force (equilibrating part), N.
    pub equilibrating_n: [T; R],
    /// Two fingers: the internal force k, N. More: the Euclidean norm of the internal forces
    /// `P - Fe` over all fingers, N (never negative).
    pub k_n: T,
    /// Friction angles without internal force, radians.
    pub theta_before_rad: [T; K],
    /// Friction angles of the command, radians.
    pub theta_rad: [T; K],
    /// Where the internal force came from.
    pub source: KSource,
    /// What the command does at the contacts.
    pub status: GripStatus,
    /// Two fingers: k was limited to the grip force limit. More: a finger's normal force is at
    /// the force limit (within 1e-4 relative).
    pub force_limited: bool,
}

/// More than two fingers: a finger whose force components both lie within this fraction of the
/// force limit carries no force. The distribution leaves it unused (with no least normal force it
/// may: the others hold the object), so it counts neither as pulling nor as slipping in the
/// status; its friction angle reads 90 degrees, as every vanished force does
/// ([`crate::friction`]).
pub const UNUSED_FRACTION: f64 = 1e-9;

/// The controller: constant data only, so `step` takes `&self`. `K` fingers (two by default)
/// and `R = 2K` force components, checked at compile time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controller<T, const K: usize = 2, const R: usize = 4> {
    gain: [[T; 6]; R],
    target: [T; 6],
    u_ff: [T; R],
    grasp: Grasp<T, K, R>,
    policy: GripPolicy,
    limits: PreparedLimits<T>,
    /// The friction margin of the least squeeze, radians (the least force of k > 2 fingers).
    margin_rad: T,
    /// More than two fingers: each finger's least normal force, N.
    min_finger_force_n: T,
}

/// The warm start of the min-max of more than two fingers, carried from one step to the next
/// ([`Controller::step_warm`]): the largest friction angle of the last min-max answer, if any,
/// and its change from the answer before.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WarmStart<T> {
    last: Option<(T, T)>,
}

impl<T: Real> WarmStart<T> {
    /// No previous answer: the next min-max is a cold start.
    pub const fn cold() -> Self {
        Self { last: None }
    }

    /// The bracket the next min-max tries first ([`forces::warm_bracket_rad`]), radians.
    pub fn bracket_rad(&self) -> Option<[T; 2]> {
        self.last
            .map(|(theta, change)| forces::warm_bracket_rad(theta, change))
    }

    /// Records a min-max answer's angle; `None` (no answer) makes the next start cold.
    fn update(&mut self, theta_rad: Option<T>) {
        self.last = theta_rad.map(|t| {
            let change = self.last.map_or(T::zero(), |(prev, _)| t - prev);
            (t, change)
        });
    }
}

/// `v[2i], v[2i+1]`, zero out of range (never panics).
#[inline]
fn pair<T: Real, const R: usize>(v: &[T; R], i: usize) -> [T; 2] {
    let g = |j: usize| v.get(j).copied().unwrap_or_else(T::zero);
    [g(2 * i), g(2 * i + 1)]
}

/// Writes `p` into `v[2i], v[2i+1]` (nothing out of range).
#[inline]
fn set_pair<T: Real, const R: usize>(v: &mut [T; R], i: usize, p: [T; 2]) {
    for (j, x) in p.into_iter().enumerate() {
        if let Some(d) = v.get_mut(2 * i + j) {
            *d = x;
        }
    }
}

/// Each finger's pair of `v` turned by the angle of `(sin, cos)`.
#[inline]
fn rotate_all<T: Real, const K: usize, const R: usize>(v: &[T; R], sin: T, cos: T) -> [T; R] {
    let mut out = [T::zero(); R];
    for i in 0..K {
        set_pair(&mut out, i, rotate(pair(v, i), sin, cos));
    }
    out
}

/// What the grip step decided, in the object frame.
struct Grip<T, const K: usize, const R: usize> {
    forces: [T; R],
    k_n: T,
    theta_before_rad: [T; K],
    theta_rad: [T; K],
    source: KSource,
    status: GripStatus,
    force_limited: bool,
}

impl<T: Real, const K: usize, const R: usize> Controller<T, K, R> {
    /// Builds the controller from a spec, validating every number.
    pub fn new(spec: &ControllerSpec<K, R>) -> Result<Self, ConfigError> {
        Self::with_policy(spec, spec.policy)
    }

    /// Builds the controller from a spec with another grip policy (for comparisons).
    pub fn with_policy(
        spec: &ControllerSpec<K, R>,
        policy: GripPolicy,
    ) -> Result<Self, ConfigError> {
        const { assert!(R == 2 * K, "R must be 2K") };
        let model = spec.model::<T>()?;
        let grasp = Grasp::new(&model)?;
        if K > 2 && policy == GripPolicy::PaperRule {
            return Err(ConfigError::Field("grip.policy"));
        }
        let mut gain = [[T::zero(); 6]; R];
        // Every number is converted first and checked in T: a value too large for f32 becomes
        // infinite and is refused, and no f64 arithmetic runs on a single-precision target.
        for (dst, src) in gain.iter_mut().zip(spec.gain.iter()) {
            for (d, s) in dst.iter_mut().zip(src.iter()) {
                *d = T::c(*s);
                if !d.is_finite() {
                    return Err(ConfigError::Field("gain"));
                }
            }
        }
        let mut target = [T::zero(); 6];
        for (d, s) in target.iter_mut().zip(spec.target.iter()) {
            *d = T::c(*s);
            if !d.is_finite() {
                return Err(ConfigError::Field("target"));
            }
        }
        // Checked in T too: a force limit too large for f32 becomes infinite and is refused.
        let limits = GripLimits::new(model.mu, T::c(spec.margin_rad), T::c(spec.max_grip_force_n))
            .map_err(|e| {
                ConfigError::Field(match e {
                    LimitsError::Mu => "friction.mu",
                    LimitsError::Margin => "grip.margin_deg",
                    LimitsError::MaxGripForce => "grip.max_force_n",
                })
            })?;
        // Two fingers: no least force (k sets both normal forces). More: finite, >= 0, below
        // the largest normal force.
        let min_finger_force_n = T::c(spec.min_finger_force_n);
        let min_ok = if K == 2 {
            min_finger_force_n == T::zero()
        } else {
            min_finger_force_n.is_finite()
                && min_finger_force_n >= T::zero()
                && min_finger_force_n < limits.max_grip_force_n
        };
        if !min_ok {
            return Err(ConfigError::Field("grip.min_force_n"));
        }
        // Holding wrench at the target pose, in the object frame at the target angle.
        let w = model.holding_wrench([target[0], target[2], target[4]]);
        let (s, c) = target[4].sin_cos_native();
        let f = rotate([w[0], w[1]], -s, c);
        let ff_obj = grasp.min_norm_forces([f[0], f[1], w[2]]);
        let u_ff = rotate_all::<T, K, R>(&ff_obj, s, c);
        Ok(Self {
            gain,
            target,
            u_ff,
            grasp,
            policy,
            limits: PreparedLimits::new(&limits),
            margin_rad: limits.margin_rad,
            min_finger_force_n,
        })
    }

    /// The grip policy in use.
    pub fn policy(&self) -> GripPolicy {
        self.policy
    }

    /// The object-frame grasp geometry.
    pub fn grasp(&self) -> &Grasp<T, K, R> {
        &self.grasp
    }

    /// The feed-forward holding force U_ff, base frame, N.
    pub fn feed_forward(&self) -> [T; R] {
        self.u_ff
    }

    /// One controller step for the measured state `[x, x', y, y', phi, phi']`.
    pub fn step(&self, state: &[T; 6]) -> Result<ControlOutput<T, K, R>, StepError> {
        self.step_with(state, None)
    }

    /// [`Self::step`] with a warm start for the min-max of more than two fingers: `warm` holds
    /// the largest friction angle of the previous step's min-max and is updated
    /// ([`forces::distribute_warm`]; the same tolerance, fewer linear programs when the optimum
    /// moved little). With two fingers, or a policy that solves no min-max, it is the same step.
    pub fn step_warm(
        &self,
        state: &[T; 6],
        warm: &mut WarmStart<T>,
    ) -> Result<ControlOutput<T, K, R>, StepError> {
        self.step_with(state, Some(warm))
    }

    fn step_with(
        &self,
        state: &[T; 6],
        warm: Option<&mut WarmStart<T>>,
    ) -> Result<ControlOutput<T, K, R>, StepError> {
        // One check of the sum (NaN and infinities propagate into it); the index only on failure.
        let total = state.iter().fold(T::zero(), |a, v| a + *v);
        if !total.is_finite() {
            let index = state.iter().position(|v| !v.is_finite()).unwrap_or(0);
            if state.iter().all(|v| v.is_finite()) {
                // Finite entries whose sum overflowed: far out of any range.
                return Err(StepError::NonFiniteOutput);
            }
            return Err(StepError::NonFiniteState { index });
        }
        // LQR command about the target.
        let mut u = self.u_ff;
        for (ui, row) in u.iter_mut().zip(self.gain.iter()) {
            let mut s = T::zero();
            for ((g, x), t) in row.iter().zip(state.iter()).zip(self.target.iter()) {
                s += *g * (*x - *t);
            }
            *ui -= s;
        }
        // Into the object frame, where the geometry is constant.
        let [_, _, _, _, phi, _] = *state;
        let (sin, cos) = phi.sin_cos_native();
        let a = rotate_all::<T, K, R>(&u, -sin, cos);
        let fe = self.grasp.equilibrating(a);
        let grip = if K == 2 {
            self.two_fingers(&fe)
        } else {
            self.distribute(&a, &fe, warm)?
        };
        let out = ControlOutput {
            forces_n: rotate_all::<T, K, R>(&grip.forces, sin, cos),
            equilibrating_n: rotate_all::<T, K, R>(&fe, sin, cos),
            k_n: grip.k_n,
            theta_before_rad: grip.theta_before_rad,
            theta_rad: grip.theta_rad,
            source: grip.source,
            status: grip.status,
            force_limited: grip.force_limited,
        };
        // The angles are finite whenever the forces are; NaN and infinities propagate into the
        // sum, and a sum that overflows from finite forces is refused too (far out of range).
        let total = out
            .forces_n
            .iter()
            .chain(out.equilibrating_n.iter())
            .fold(out.k_n, |a, v| a + *v);
        if total.is_finite() {
            Ok(out)
        } else {
            Err(StepError::NonFiniteOutput)
        }
    }

    /// Two fingers: the internal force k along the contact line, chosen by the grip policy in
    /// closed form.
    fn two_fingers(&self, fe: &[T; R]) -> Grip<T, K, R> {
        let g = &self.grasp;
        let n = |i: usize| g.normals.get(i).copied().unwrap_or([T::zero(); 2]);
        let u = g.u;
        let lines = [
            Line::new(n(0), pair(fe, 0), u),
            Line::new(n(1), pair(fe, 1), [-u[0], -u[1]]),
        ];
        let zero = T::zero();
        let d = self.policy.decide_prepared(&lines, &self.limits);
        let mut forces = *fe;
        let [f1, f2] = [pair(fe, 0), pair(fe, 1)];
        set_pair(&mut forces, 0, [f1[0] + d.k_n * u[0], f1[1] + d.k_n * u[1]]);
        set_pair(&mut forces, 1, [f2[0] - d.k_n * u[0], f2[1] - d.k_n * u[1]]);
        let mut theta_before_rad = [zero; K];
        let mut theta_rad = [zero; K];
        for (i, l) in lines.iter().enumerate() {
            if let Some(t) = theta_before_rad.get_mut(i) {
                *t = l.angle(zero);
            }
            if let (Some(t), Some(v)) = (theta_rad.get_mut(i), d.theta_rad.get(i)) {
                *t = *v;
            }
        }
        Grip {
            forces,
            k_n: d.k_n,
            theta_before_rad,
            theta_rad,
            source: d.source,
            status: d.status,
            force_limited: d.force_limited,
        }
    }

    /// More than two fingers: the forces of [`forces::distribute`] for the wrench `G a` of the
    /// object-frame command `a`, whose equilibrating part is `fe`.
    fn distribute(
        &self,
        a: &[T; R],
        fe: &[T; R],
        mut warm: Option<&mut WarmStart<T>>,
    ) -> Result<Grip<T, K, R>, StepError> {
        let zero = T::zero();
        let angles = |f: &[T; R]| {
            let mut th = [zero; K];
            for (i, (t, n)) in th.iter_mut().zip(self.grasp.normals.iter()).enumerate() {
                let c = components(*n, pair(f, i));
                *t = angle_rad(c.tangential_n, c.normal_n);
            }
            th
        };
        let theta_before_rad = angles(fe);
        let wrench = self.grasp.wrench(*a);
        let g = &self.grasp;
        let mut contacts = [ForceContact {
            r: [zero; 2],
            n: [zero; 2],
        }; K];
        for ((dst, r), n) in contacts
            .iter_mut()
            .zip(g.positions_m.iter())
            .zip(g.normals.iter())
        {
            *dst = ForceContact { r: *r, n: *n };
        }
        let bounds = NormalBounds {
            min_normal: self.min_finger_force_n,
            max_normal: self.limits.max_grip_force_n,
        };
        // The contacts and bounds were checked when the controller was built: the wrench is the
        // one input left, and it is not finite only when the command overflowed.
        let mut solve =
            |objective: &Objective<T>| {
                let hint = warm.as_ref().and_then(|w| w.bracket_rad());
                let v = forces::distribute_warm(&contacts, wrench, objective, &bounds, hint)
                    .map_err(|e| match e {
                        ForceError::Wrench(_) => StepError::NonFiniteOutput,
                        other => StepError::Distribution(other),
                    });
                if let (Some(w), Objective::MinMax) = (warm.as_deref_mut(), objective) {
                    w.update(match v {
                        Ok(Verdict::Optimal(d)) => Some(d.theta_max_rad),
                        _ => None,
                    });
                }
                v
            };
        let least = Objective::LeastForce {
            mu: self.limits.mu,
            margin_rad: self.margin_rad,
        };
        let (verdict, source) = match self.policy {
            GripPolicy::None => (None, KSource::Zero),
            GripPolicy::MinMax | GripPolicy::PaperRule => {
                (Some(solve(&Objective::MinMax)?), KSource::Crossing)
            }
            // A margin that leaves no cone has no least force: the least squeeze falls back to
            // the min-max at every step, as for two fingers.
            GripPolicy::LeastSqueeze if self.limits.margin_tan.is_none() => {
                (Some(solve(&Objective::MinMax)?), KSource::BestEffort)
            }
            GripPolicy::LeastSqueeze => match solve(&least)? {
                v @ Verdict::Optimal(_) => (Some(v), KSource::LeastSqueeze),
                Verdict::Infeasible(_) => (Some(solve(&Objective::MinMax)?), KSource::BestEffort),
            },
        };
        let (forces, source) = match verdict {
            None => (*fe, source),
            Some(Verdict::Optimal(d)) => {
                let mut f = [zero; R];
                for (i, p) in d.forces.iter().enumerate() {
                    set_pair(&mut f, i, *p);
                }
                (f, source)
            }
            Some(Verdict::Infeasible(_)) => (*fe, KSource::Infeasible),
        };
        let mut internal_sq = zero;
        for (p, e) in forces.iter().zip(fe.iter()) {
            internal_sq += (*p - *e) * (*p - *e);
        }
        let mut pushing = true;
        let mut inside = true;
        let mut at_limit = false;
        let max_normal = bounds.max_normal;
        let near = max_normal * (T::one() - T::c(1e-4));
        let unused = max_normal * T::c(UNUSED_FRACTION);
        let mut used = 0usize;
        for (i, n) in self.grasp.normals.iter().enumerate() {
            let c = components(*n, pair(&forces, i));
            if c.normal_n.abs() <= unused && c.tangential_n.abs() <= unused {
                continue;
            }
            used += 1;
            pushing &= c.normal_n > zero;
            inside &= c.tangential_n.abs() <= self.limits.mu * c.normal_n;
            at_limit |= c.normal_n >= near;
        }
        pushing &= used > 0;
        let status = GripStatus::of(pushing, inside);
        Ok(Grip {
            forces,
            k_n: internal_sq.root(),
            theta_before_rad,
            theta_rad: angles(&forces),
            source,
            status,
            force_limited: at_limit,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::PAPER;

    #[test]
    fn non_finite_state_is_refused_with_its_index() {
        let sut = Controller::<f64>::new(&PAPER).unwrap();
        let mut x = PAPER.target;
        x[3] = f64::NAN;
        assert_eq!(sut.step(&x), Err(StepError::NonFiniteState { index: 3 }));
    }

    #[test]
    fn non_finite_grip_limits_are_refused_naming_the_field() {
        for (margin, force, field) in [
            (f64::NAN, 20.0, "grip.margin_deg"),
            (f64::INFINITY, 20.0, "grip.margin_deg"),
            (-0.1, 20.0, "grip.margin_deg"),
            (0.03, f64::NAN, "grip.max_force_n"),
            (0.03, f64::INFINITY, "grip.max_force_n"),
            (0.03, 0.0, "grip.max_force_n"),
        ] {
            let spec = ControllerSpec {
                margin_rad: margin,
                max_grip_force_n: force,
                ..PAPER
            };
            for policy in [GripPolicy::MinMax, GripPolicy::LeastSqueeze] {
                let e = Controller::<f64>::with_policy(&spec, policy).unwrap_err();
                assert_eq!(e, ConfigError::Field(field), "{margin} {force}");
                assert_eq!(
                    e.to_string(),
                    format!("{field}: not a finite number in range")
                );
                let e = Controller::<f32>::with_policy(&spec, policy).unwrap_err();
                assert_eq!(e, ConfigError::Field(field));
            }
        }
        // Finite in f64, infinite in f32: refused by the f32 controller only.
        let spec = ControllerSpec {
            max_grip_force_n: 1e39,
            ..PAPER
        };
        assert!(Controller::<f64>::new(&spec).is_ok());
        assert_eq!(
            Controller::<f32>::new(&spec),
            Err(ConfigError::Field("grip.max_force_n"))
        );
        // mu is part of the model and refused there, by name.
        let spec = ControllerSpec {
            mu: f64::NAN,
            ..PAPER
        };
        assert_eq!(
            Controller::<f64>::new(&spec),
            Err(ConfigError::Model(ModelError::NonFinite("friction.mu")))
        );
    }

    #[test]
    fn a_vanished_equilibrating_force_reads_90_degrees_before_the_squeeze() {
        // No environment force and the target at the rest pose: at the target the command
        // before the internal force is zero at both fingers.
        let spec = ControllerSpec {
            stiffness: [0.0; 3],
            ..PAPER
        };
        for policy in [
            GripPolicy::None,
            GripPolicy::MinMax,
            GripPolicy::LeastSqueeze,
        ] {
            let sut = Controller::<f64>::with_policy(&spec, policy).unwrap();
            let out = sut.step(&spec.target).unwrap();
            assert_eq!(out.equilibrating_n, [0.0; 4]);
            assert_eq!(out.theta_before_rad, [core::f64::consts::FRAC_PI_2; 2]);
            if policy == GripPolicy::None {
                assert_eq!(out.theta_rad, out.theta_before_rad);
                assert_eq!(out.status, GripStatus::Pulling);
            } else {
                assert!(out.k_n != 0.0, "{policy:?}");
            }
        }
    }

    #[test]
    fn huge_finite_state_never_gives_a_non_finite_command() {
        let sut = Controller::<f32>::new(&PAPER).unwrap();
        let x = [f32::MAX, -f32::MAX, f32::MAX, 0.0, 1e30, f32::MAX];
        match sut.step(&x) {
            Ok(o) => assert!(o.forces_n.iter().all(|v| v.is_finite())),
            Err(e) => assert_eq!(e, StepError::NonFiniteOutput),
        }
    }

    #[test]
    fn equilibrating_force_holds_the_target_in_f32_and_f64() {
        let a = Controller::<f64>::new(&PAPER).unwrap();
        let b = Controller::<f32>::new(&PAPER).unwrap();
        let xa = PAPER.target;
        let xb = xa.map(|v| v as f32);
        let (oa, ob) = (a.step(&xa).unwrap(), b.step(&xb).unwrap());
        for (x, y) in oa.forces_n.iter().zip(ob.forces_n.iter()) {
            assert!((x - f64::from(*y)).abs() < 1e-5 * x.abs().max(1.0));
        }
    }
}
