//! Rigid-body dynamics of the planar object in its environment springs, driven by two fingertip
//! forces through Coulomb contacts, integrated with RK4 under a zero-order hold.
//!
//! Model (eq 1-2 and 19 of the paper, with the sign of the environment spring as in
//! `NOTES.md` note 1, `M X'' + Ks (X - Xr) = G f_c`):
//!
//! ```text
//! m x''   = Fx  - kx   (x   - xr)
//! m y''   = Fy  - ky   (y   - yr)
//! I phi'' = tau - kphi (phi - phir)
//! ```
//!
//! `F` is the sum of the two applied fingertip forces `f_i` (base frame) and
//! `tau = sum_i (p_ix f_iy - p_iy f_ix)` their moment about the centre of gravity, with the contact
//! points rotated with the object, `p_i = R(phi) r_i` (`NOTES.md` note 2 for the sign). The
//! inward normals rotate with the object too, `n_i(phi) = R(phi) n_i`, and every commanded force
//! passes through [`crate::contact::apply_contact`] with the normal at the current angle before
//! it acts.
//!
//! The state is `X = [x, vx, y, vy, phi, omega]` (base frame, object CG), in m, m/s, rad, rad/s.
//! A negative stiffness is accepted (a scenario may reproduce the paper's printed `+K/m`).

use crate::contact::{apply_contact, ContactFlags};
use core::fmt;

/// Number of state components.
pub const STATE_LEN: usize = 6;

/// Plant state `[x, vx, y, vy, phi, omega]`: m, m/s, m, m/s, rad, rad/s.
pub type State = [f64; STATE_LEN];

/// Index of `x` in [`State`].
pub const IX: usize = 0;
/// Index of `vx` in [`State`].
pub const IVX: usize = 1;
/// Index of `y` in [`State`].
pub const IY: usize = 2;
/// Index of `vy` in [`State`].
pub const IVY: usize = 3;
/// Index of `phi` in [`State`].
pub const IPHI: usize = 4;
/// Index of `omega` in [`State`].
pub const IOMEGA: usize = 5;

/// How far the norm of a configured contact normal may be from 1 before [`PlantParams::validate`]
/// rejects it. Normals within the tolerance are normalised by [`Plant::new`].
pub const NORMAL_TOLERANCE: f64 = 1e-3;

/// Physical parameters of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Object mass, kg (`> 0`).
    pub mass_kg: f64,
    /// Moment of inertia about the CG, kg m^2 (`> 0`).
    pub inertia_kg_m2: f64,
    /// Environment stiffness `[kx (N/m), ky (N/m), kphi (N m/rad)]`.
    pub stiffness: [f64; 3],
    /// Rest pose of the environment springs `[xr (m), yr (m), phir (rad)]`, base frame.
    pub rest_pose: [f64; 3],
    /// Contact points `r_i` relative to the CG, object frame, m.
    pub contacts_m: [[f64; 2]; 2],
    /// Inward unit surface normals `n_i` at the contacts, object frame.
    pub normals: [[f64; 2]; 2],
    /// Coulomb friction coefficient (`>= 0`).
    pub mu: f64,
    /// Optional limit on the magnitude of each fingertip force, N (`> 0`); `None`: unlimited.
    pub actuator_limit_n: Option<f64>,
}

/// Errors of the plant configuration and state.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PlantError {
    /// The mass is not finite and positive.
    InvalidMass(f64),
    /// The inertia is not finite and positive.
    InvalidInertia(f64),
    /// A stiffness component is not finite.
    InvalidStiffness {
        /// Component index (0: x, 1: y, 2: phi).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A rest-pose component is not finite.
    InvalidRestPose {
        /// Component index (0: x, 1: y, 2: phi).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A contact point has a non-finite coordinate.
    InvalidContact {
        /// Contact index (0 or 1).
        contact: usize,
    },
    /// A contact normal is not finite or its norm is not 1 within [`NORMAL_TOLERANCE`].
    InvalidNormal {
        /// Contact index (0 or 1).
        contact: usize,
        /// Norm of the given normal.
        norm: f64,
    },
    /// The friction coefficient is not finite and non-negative.
    InvalidFriction(f64),
    /// The actuator limit is not finite and positive.
    InvalidActuatorLimit(f64),
    /// A state component is not finite.
    InvalidState {
        /// Component index in [`State`].
        index: usize,
        /// The offending value.
        value: f64,
    },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidMass(v) => write!(f, "mass must be finite and > 0 kg, got {v}"),
            Self::InvalidInertia(v) => {
                write!(f, "inertia must be finite and > 0 kg m^2, got {v}")
            }
            Self::InvalidStiffness { index, value } => {
                write!(f, "stiffness component {index} must be finite, got {value}")
            }
            Self::InvalidRestPose { index, value } => {
                write!(f, "rest pose component {index} must be finite, got {value}")
            }
            Self::InvalidContact { contact } => {
                write!(f, "contact point {contact} has a non-finite coordinate")
            }
            Self::InvalidNormal { contact, norm } => write!(
                f,
                "normal {contact} must be a unit vector (|n| - 1 within {NORMAL_TOLERANCE}), \
                 got |n| = {norm}"
            ),
            Self::InvalidFriction(v) => {
                write!(f, "friction coefficient must be finite and >= 0, got {v}")
            }
            Self::InvalidActuatorLimit(v) => {
                write!(f, "actuator limit must be finite and > 0 N, got {v}")
            }
            Self::InvalidState { index, value } => {
                write!(f, "state component {index} must be finite, got {value}")
            }
        }
    }
}

impl std::error::Error for PlantError {}

impl PlantParams {
    /// Checks that every parameter is physically meaningful.
    ///
    /// # Errors
    /// The first offending parameter, as a [`PlantError`].
    pub fn validate(&self) -> Result<(), PlantError> {
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return Err(PlantError::InvalidMass(self.mass_kg));
        }
        if !(self.inertia_kg_m2.is_finite() && self.inertia_kg_m2 > 0.0) {
            return Err(PlantError::InvalidInertia(self.inertia_kg_m2));
        }
        for (index, &value) in self.stiffness.iter().enumerate() {
            if !value.is_finite() {
                return Err(PlantError::InvalidStiffness { index, value });
            }
        }
        for (index, &value) in self.rest_pose.iter().enumerate() {
            if !value.is_finite() {
                return Err(PlantError::InvalidRestPose { index, value });
            }
        }
        for (contact, r) in self.contacts_m.iter().enumerate() {
            if !(r[0].is_finite() && r[1].is_finite()) {
                return Err(PlantError::InvalidContact { contact });
            }
        }
        for (contact, n) in self.normals.iter().enumerate() {
            let norm = n[0].hypot(n[1]);
            if !(norm.is_finite() && (norm - 1.0).abs() <= NORMAL_TOLERANCE) {
                return Err(PlantError::InvalidNormal { contact, norm });
            }
        }
        if !(self.mu.is_finite() && self.mu >= 0.0) {
            return Err(PlantError::InvalidFriction(self.mu));
        }
        if let Some(limit) = self.actuator_limit_n {
            if !(limit.is_finite() && limit > 0.0) {
                return Err(PlantError::InvalidActuatorLimit(limit));
            }
        }
        Ok(())
    }
}

fn validate_state(state: &State) -> Result<(), PlantError> {
    for (index, &value) in state.iter().enumerate() {
        if !value.is_finite() {
            return Err(PlantError::InvalidState { index, value });
        }
    }
    Ok(())
}

/// Rotates a planar vector by the angle `phi` (rad, counter-clockwise).
#[must_use]
pub fn rotate(v: [f64; 2], phi: f64) -> [f64; 2] {
    let (s, c) = phi.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// Contact points relative to the CG in the base frame at object angle `phi`: `p_i = R(phi) r_i`.
#[must_use]
pub fn contact_points_base(params: &PlantParams, phi: f64) -> [[f64; 2]; 2] {
    [
        rotate(params.contacts_m[0], phi),
        rotate(params.contacts_m[1], phi),
    ]
}

/// Inward contact normals in the base frame at object angle `phi`: `n_i(phi) = R(phi) n_i`.
#[must_use]
pub fn normals_base(params: &PlantParams, phi: f64) -> [[f64; 2]; 2] {
    [
        rotate(params.normals[0], phi),
        rotate(params.normals[1], phi),
    ]
}

/// Time derivative of the state for forces that act as given (no contact model):
/// `applied_n = [f1x, f1y, f2x, f2y]`, base frame, N, at the rotated contact points.
#[must_use]
pub fn rigid_body_derivative(params: &PlantParams, state: &State, applied_n: &[f64; 4]) -> State {
    let [kx, ky, kphi] = params.stiffness;
    let [xr, yr, phir] = params.rest_pose;
    let p = contact_points_base(params, state[IPHI]);
    let fx = applied_n[0] + applied_n[2];
    let fy = applied_n[1] + applied_n[3];
    let tau = p[0][0] * applied_n[1] - p[0][1] * applied_n[0] + p[1][0] * applied_n[3]
        - p[1][1] * applied_n[2];
    [
        state[IVX],
        (fx - kx * (state[IX] - xr)) / params.mass_kg,
        state[IVY],
        (fy - ky * (state[IY] - yr)) / params.mass_kg,
        state[IOMEGA],
        (tau - kphi * (state[IPHI] - phir)) / params.inertia_kg_m2,
    ]
}

/// One evaluation of the plant: the contact model applied to a command at a state, and the
/// resulting state derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Time derivative of the state.
    pub derivative: State,
    /// Forces that act on the object `[f1x, f1y, f2x, f2y]`, base frame, N.
    pub applied_n: [f64; 4],
    /// Contact flags of both contacts.
    pub flags: [ContactFlags; 2],
}

/// Applies the contact model (normals at the state's angle) to `command_n` and returns the
/// state derivative with the transmitted forces.
#[must_use]
pub fn evaluate(params: &PlantParams, state: &State, command_n: &[f64; 4]) -> Evaluation {
    let normals = normals_base(params, state[IPHI]);
    let c1 = apply_contact(
        [command_n[0], command_n[1]],
        normals[0],
        params.mu,
        params.actuator_limit_n,
    );
    let c2 = apply_contact(
        [command_n[2], command_n[3]],
        normals[1],
        params.mu,
        params.actuator_limit_n,
    );
    let applied_n = [c1.force_n[0], c1.force_n[1], c2.force_n[0], c2.force_n[1]];
    Evaluation {
        derivative: rigid_body_derivative(params, state, &applied_n),
        applied_n,
        flags: [c1.flags, c2.flags],
    }
}

/// Mechanical energy of the object in its environment springs, J: kinetic energy plus the
/// energy stored in the three springs. Conserved when no fingertip force acts.
#[must_use]
pub fn energy_j(params: &PlantParams, state: &State) -> f64 {
    let [kx, ky, kphi] = params.stiffness;
    let [xr, yr, phir] = params.rest_pose;
    let dx = state[IX] - xr;
    let dy = state[IY] - yr;
    let dphi = state[IPHI] - phir;
    0.5 * params.mass_kg * (state[IVX] * state[IVX] + state[IVY] * state[IVY])
        + 0.5 * params.inertia_kg_m2 * state[IOMEGA] * state[IOMEGA]
        + 0.5 * (kx * dx * dx + ky * dy * dy + kphi * dphi * dphi)
}

/// Cumulative event counters, per contact (index 0: finger 1, index 1: finger 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EventCounters {
    /// Number of periods in which the contact slipped at some sub-step.
    pub slip_events: [u64; 2],
    /// Number of transitions from touching to lost.
    pub contact_losses: [u64; 2],
    /// Number of periods in which the fingertip force saturated at some sub-step.
    pub saturations: [u64; 2],
}

impl EventCounters {
    /// Slip events of both contacts together.
    #[must_use]
    pub fn total_slip_events(&self) -> u64 {
        self.slip_events[0] + self.slip_events[1]
    }

    /// Contact losses of both contacts together.
    #[must_use]
    pub fn total_contact_losses(&self) -> u64 {
        self.contact_losses[0] + self.contact_losses[1]
    }

    /// Saturations of both contacts together.
    #[must_use]
    pub fn total_saturations(&self) -> u64 {
        self.saturations[0] + self.saturations[1]
    }
}

/// What happened during one [`Plant::step`].
///
/// The contact model is evaluated at every RK4 stage (the normals rotate with the object); the
/// flags and event counts are taken from the evaluation at the start of each sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Forces that acted on the object `[f1x, f1y, f2x, f2y]`, base frame, N: the mean over the
    /// period with the RK4 stage weights (the impulse of the period divided by its length). For
    /// a zero period: the forces at the current state.
    pub applied_n: [f64; 4],
    /// `true` if the contact was touching at every sub-step of the period.
    pub touching: [bool; 2],
    /// `true` if the contact slipped at some sub-step of the period.
    pub slipping: [bool; 2],
    /// `true` if the fingertip force saturated at some sub-step of the period.
    pub saturated: [bool; 2],
    /// Cumulative counters since the plant was created.
    pub counters: EventCounters,
    /// State at the end of the period.
    pub state: State,
    /// Simulated time at the end of the period, s.
    pub time_s: f64,
}

/// The simulated object: state, time, contact status and event counters.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    state: State,
    time_s: f64,
    touching: [bool; 2],
    counters: EventCounters,
}

impl Plant {
    /// Creates a plant at state `x0`, time 0, both contacts touching (the object starts held).
    ///
    /// Normals within [`NORMAL_TOLERANCE`] of unit length are normalised.
    ///
    /// # Errors
    /// [`PlantError`] if a parameter is invalid ([`PlantParams::validate`]) or `x0` is not
    /// finite.
    pub fn new(params: PlantParams, x0: State) -> Result<Self, PlantError> {
        params.validate()?;
        validate_state(&x0)?;
        let mut params = params;
        for n in &mut params.normals {
            let norm = n[0].hypot(n[1]);
            *n = [n[0] / norm, n[1] / norm];
        }
        Ok(Self {
            params,
            state: x0,
            time_s: 0.0,
            touching: [true, true],
            counters: EventCounters::default(),
        })
    }

    /// Parameters in use (normals normalised).
    #[must_use]
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Current state.
    #[must_use]
    pub fn state(&self) -> State {
        self.state
    }

    /// Simulated time, s.
    #[must_use]
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Contact status at the last evaluation (initially both touching).
    #[must_use]
    pub fn touching(&self) -> [bool; 2] {
        self.touching
    }

    /// Cumulative event counters.
    #[must_use]
    pub fn counters(&self) -> EventCounters {
        self.counters
    }

    /// Replaces the state (time, contact status and counters are kept).
    ///
    /// # Errors
    /// [`PlantError::InvalidState`] if a component is not finite; the state is then unchanged.
    pub fn set_state(&mut self, state: State) -> Result<(), PlantError> {
        validate_state(&state)?;
        self.state = state;
        Ok(())
    }

    /// Advances the plant by one control period with the command `[f1x, f1y, f2x, f2y]` (base
    /// frame, N) held constant (zero-order hold), integrating with classic RK4 in `substeps`
    /// equal sub-steps.
    ///
    /// `substeps == 0` is taken as 1. A period that is not finite and positive does not advance
    /// the state or the time; the contact model is still evaluated once at the current state and
    /// reported. A non-finite command component makes that finger transmit nothing (see
    /// [`crate::contact`]). Does not allocate.
    pub fn step(&mut self, command: [f64; 4], period_s: f64, substeps: u32) -> StepReport {
        let n = substeps.max(1);
        let advance = period_s.is_finite() && period_s > 0.0;
        let h = if advance {
            period_s / f64::from(n)
        } else {
            0.0
        };

        let mut mean = [0.0; 4];
        let mut touching_all = [true; 2];
        let mut slip_any = [false; 2];
        let mut sat_any = [false; 2];

        for _ in 0..n {
            let s0 = self.state;
            let e1 = evaluate(&self.params, &s0, &command);
            for i in 0..2 {
                let flags = e1.flags[i];
                if self.touching[i] && !flags.touching {
                    self.counters.contact_losses[i] += 1;
                }
                self.touching[i] = flags.touching;
                touching_all[i] &= flags.touching;
                slip_any[i] |= flags.slipping;
                sat_any[i] |= flags.saturated;
            }
            if !advance {
                mean = e1.applied_n;
                break;
            }

            let k1 = e1.derivative;
            let e2 = evaluate(&self.params, &axpy(&s0, 0.5 * h, &k1), &command);
            let k2 = e2.derivative;
            let e3 = evaluate(&self.params, &axpy(&s0, 0.5 * h, &k2), &command);
            let k3 = e3.derivative;
            let e4 = evaluate(&self.params, &axpy(&s0, h, &k3), &command);
            let k4 = e4.derivative;

            let mut next = s0;
            for (j, v) in next.iter_mut().enumerate() {
                *v += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            self.state = next;

            let w = 1.0 / (6.0 * f64::from(n));
            for (j, m) in mean.iter_mut().enumerate() {
                *m += w
                    * (e1.applied_n[j]
                        + 2.0 * e2.applied_n[j]
                        + 2.0 * e3.applied_n[j]
                        + e4.applied_n[j]);
            }
        }

        for i in 0..2 {
            if slip_any[i] {
                self.counters.slip_events[i] += 1;
            }
            if sat_any[i] {
                self.counters.saturations[i] += 1;
            }
        }
        if advance {
            self.time_s += period_s;
        }

        StepReport {
            applied_n: mean,
            touching: touching_all,
            slipping: slip_any,
            saturated: sat_any,
            counters: self.counters,
            state: self.state,
            time_s: self.time_s,
        }
    }
}

/// `x + a * d`, component-wise.
fn axpy(x: &State, a: f64, d: &State) -> State {
    let mut out = *x;
    for (o, di) in out.iter_mut().zip(d.iter()) {
        *o += a * di;
    }
    out
}
