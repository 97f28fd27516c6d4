//! The controller step: sensor state -> state error -> LQR command -> equilibrating force ->
//! internal force -> fingertip command.
//!
//! ```text
//! U     = U_ff - K (X - X_target)        LQR about the target (K precomputed on the host)
//! U_ff  = G+ Ks (pose_target - rest)     minimum-norm force holding the object at the target
//! Fe    = G+ G U                         equilibrating part (object frame)
//! P     = Fe + k [u; -u]                 internal force chosen by the grip policy
//! ```
//!
//! The forces are turned into the object frame by the measured angle phi, where the grasp
//! geometry is constant, and back into the base frame for the command: the friction angles are
//! those of the actual, rotated contacts. The step is deterministic, allocation-free, of constant
//! cost (one sine and cosine, a fixed candidate set in the min-max) and never panics: a
//! non-finite state is refused with [`StepError::NonFiniteState`], and a command that overflowed
//! is refused with [`StepError::NonFiniteOutput`] rather than sent.

use crate::grasp::Grasp;
use crate::minmax::Line;
use crate::model::{Contact, GraspModel, ModelError, Object};
use crate::policy::{GripLimits, GripPolicy, GripStatus, KSource, LimitsError, PreparedLimits};
use crate::real::{rotate, Real};

/// Everything the controller needs, in `f64` constants: what the host generates from a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSpec {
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
    pub contacts_m: [[f64; 2]; 2],
    /// Inward contact normals, object frame.
    pub normals: [[f64; 2]; 2],
    /// Friction coefficient.
    pub mu: f64,
    /// LQR gain K (4x6), u = -K x.
    pub gain: [[f64; 6]; 4],
    /// Target state `[x, x', y, y', phi, phi']`.
    pub target: [f64; 6],
    /// Initial state of the scenario.
    pub initial_state: [f64; 6],
    /// Grip policy.
    pub policy: GripPolicy,
    /// Friction margin of the least squeeze, radians.
    pub margin_rad: f64,
    /// Largest internal force |k|, N.
    pub max_grip_force_n: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
}

impl ControllerSpec {
    /// The validated grasp model of this spec in type `T`.
    pub fn model<T: Real>(&self) -> Result<GraspModel<T>, ModelError> {
        let v2 = |a: [f64; 2]| [T::c(a[0]), T::c(a[1])];
        let v3 = |a: [f64; 3]| [T::c(a[0]), T::c(a[1]), T::c(a[2])];
        GraspModel::new(
            Object {
                mass_kg: T::c(self.mass_kg),
                inertia_kg_m2: T::c(self.inertia_kg_m2),
                stiffness: v3(self.stiffness),
                rest_pose: v3(self.rest_pose),
            },
            [
                Contact {
                    position_m: v2(self.contacts_m[0]),
                    normal: v2(self.normals[0]),
                },
                Contact {
                    position_m: v2(self.contacts_m[1]),
                    normal: v2(self.normals[1]),
                },
            ],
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
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteState { index } => write!(f, "state[{index}] is not a finite number"),
            Self::NonFiniteOutput => write!(f, "the command overflowed: state far out of range"),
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
    /// `grip.max_force_n` (the spec's `max_grip_force_n`).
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

/// One step's command and diagnostics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput<T> {
    /// Fingertip command `[f1x, f1y, f2x, f2y]`, base frame, N.
    pub forces_n: [T; 4],
    /// The same without internal force (equilibrating part), N.
    pub equilibrating_n: [T; 4],
    /// Internal force k, N.
    pub k_n: T,
    /// Friction angles without internal force, radians.
    pub theta_before_rad: [T; 2],
    /// Friction angles of the command, radians.
    pub theta_rad: [T; 2],
    /// Where k came from.
    pub source: KSource,
    /// What the command does at the contacts.
    pub status: GripStatus,
    /// k was limited to the grip force limit.
    pub force_limited: bool,
}

/// The controller: constant data only, so `step` takes `&self`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controller<T> {
    gain: [[T; 6]; 4],
    target: [T; 6],
    u_ff: [T; 4],
    grasp: Grasp<T>,
    policy: GripPolicy,
    limits: PreparedLimits<T>,
}

impl<T: Real> Controller<T> {
    /// Builds the controller from a spec, validating every number.
    pub fn new(spec: &ControllerSpec) -> Result<Self, ConfigError> {
        Self::with_policy(spec, spec.policy)
    }

    /// Builds the controller from a spec with another grip policy (for comparisons).
    pub fn with_policy(spec: &ControllerSpec, policy: GripPolicy) -> Result<Self, ConfigError> {
        let model = spec.model::<T>()?;
        let grasp = Grasp::new(&model)?;
        let mut gain = [[T::zero(); 6]; 4];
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
        // Holding wrench at the target pose, in the object frame at the target angle.
        let w = model.holding_wrench([target[0], target[2], target[4]]);
        let (s, c) = target[4].sin_cos_native();
        let f = rotate([w[0], w[1]], -s, c);
        let ff_obj = grasp.min_norm_forces([f[0], f[1], w[2]]);
        let p1 = rotate([ff_obj[0], ff_obj[1]], s, c);
        let p2 = rotate([ff_obj[2], ff_obj[3]], s, c);
        Ok(Self {
            gain,
            target,
            u_ff: [p1[0], p1[1], p2[0], p2[1]],
            grasp,
            policy,
            limits: PreparedLimits::new(&limits),
        })
    }

    /// The grip policy in use.
    pub fn policy(&self) -> GripPolicy {
        self.policy
    }

    /// The object-frame grasp geometry.
    pub fn grasp(&self) -> &Grasp<T> {
        &self.grasp
    }

    /// The feed-forward holding force U_ff, base frame, N.
    pub fn feed_forward(&self) -> [T; 4] {
        self.u_ff
    }

    /// One controller step for the measured state `[x, x', y, y', phi, phi']`.
    pub fn step(&self, state: &[T; 6]) -> Result<ControlOutput<T>, StepError> {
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
        let a = rotate([u[0], u[1]], -sin, cos);
        let b = rotate([u[2], u[3]], -sin, cos);
        let fe = self.grasp.equilibrating([a[0], a[1], b[0], b[1]]);
        let g = &self.grasp;
        let lines = [
            Line::new(g.normals[0], [fe[0], fe[1]], g.u),
            Line::new(g.normals[1], [fe[2], fe[3]], [-g.u[0], -g.u[1]]),
        ];
        let zero = T::zero();
        let theta_before_rad = [lines[0].angle(zero), lines[1].angle(zero)];
        let d = self.policy.decide_prepared(&lines, &self.limits);
        let p = self.grasp.with_internal(fe, d.k_n);
        let back = |x: T, y: T| rotate([x, y], sin, cos);
        let (p1, p2) = (back(p[0], p[1]), back(p[2], p[3]));
        let (e1, e2) = (back(fe[0], fe[1]), back(fe[2], fe[3]));
        let out = ControlOutput {
            forces_n: [p1[0], p1[1], p2[0], p2[1]],
            equilibrating_n: [e1[0], e1[1], e2[0], e2[1]],
            k_n: d.k_n,
            theta_before_rad,
            theta_rad: d.theta_rad,
            source: d.source,
            status: d.status,
            force_limited: d.force_limited,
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
