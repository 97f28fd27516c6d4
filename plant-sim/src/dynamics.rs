//! Rigid-body dynamics of the planar object in its environment springs, driven by k = 2 to
//! [`MAX_FINGERS`] fingertip forces through Coulomb contacts, integrated with RK4 under a
//! zero-order hold.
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
//! `F` is the sum of the k applied fingertip forces `f_i` (base frame) and
//! `tau = sum_i (p_ix f_iy - p_iy f_ix)` their moment about the centre of gravity, with the contact
//! points rotated with the object, `p_i = R(phi) r_i` (`NOTES.md` note 2 for the sign). The
//! inward normals rotate with the object too, `n_i(phi) = R(phi) n_i`, and every commanded force
//! passes through [`crate::contact::apply_contact`] with the normal at the current angle before
//! it acts.
//!
//! The state is `X = [x, vx, y, vy, phi, omega]` (base frame, object CG), in m, m/s, rad, rad/s.
//! A negative stiffness is accepted (a scenario may reproduce the paper's printed `+K/m`).
//!
//! The contacts live in fixed arrays of [`MAX_FINGERS`] entries with their number
//! ([`PlantParams::n_contacts`]): nothing is allocated per step, and the entries from
//! `n_contacts` on are unused (zero). Forces are flat arrays of [`FORCE_LEN`] components,
//! `[f1x, f1y, f2x, f2y, ..., f6x, f6y]`, as on the wire. The sums over the contacts run in
//! contact order from `-0.0` (the exact identity of floating-point addition), so that two
//! contacts give bit for bit the results of the two-contact formulas
//! `fx = f1x + f2x`, `tau = p1x f1y - p1y f1x + p2x f2y - p2y f2x`.

use crate::contact::{apply_contact, ContactFlags};
use core::fmt;

pub use grasp_core::forces::MAX_FINGERS;

/// Fewest contacts of a grasp.
pub const MIN_FINGERS: usize = 2;

/// Number of fingertip force components: `[f1x, f1y, ..., f6x, f6y]`.
pub const FORCE_LEN: usize = 2 * MAX_FINGERS;

/// Fingertip forces `[f1x, f1y, ..., f6x, f6y]`, base frame, N; the components of the unused
/// contacts are zero.
pub type Forces = [f64; FORCE_LEN];

/// A per-contact value for every possible contact (entries from the contact count on unused).
pub type PerContact<T> = [T; MAX_FINGERS];

/// Pads the `K` given contact vectors to [`MAX_FINGERS`] entries with zeros (the unused ones).
#[must_use]
pub const fn padded<const K: usize>(v: [[f64; 2]; K]) -> PerContact<[f64; 2]> {
    const {
        assert!(
            K >= MIN_FINGERS && K <= MAX_FINGERS,
            "2 to MAX_FINGERS contacts"
        )
    };
    let mut out = [[0.0; 2]; MAX_FINGERS];
    let mut i = 0;
    while i < K {
        out[i] = v[i];
        i += 1;
    }
    out
}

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
    /// Number of contacts k, [`MIN_FINGERS`] to [`MAX_FINGERS`].
    pub n_contacts: usize,
    /// Contact points `r_i` relative to the CG, object frame, m; zero from `n_contacts` on.
    pub contacts_m: PerContact<[f64; 2]>,
    /// Inward unit surface normals `n_i` at the contacts, object frame; zero from
    /// `n_contacts` on.
    pub normals: PerContact<[f64; 2]>,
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
    /// The number of contacts is not within [`MIN_FINGERS`] to [`MAX_FINGERS`].
    InvalidContactCount(usize),
    /// A contact point has a non-finite coordinate.
    InvalidContact {
        /// Contact index (0 to `n_contacts - 1`).
        contact: usize,
    },
    /// An unused contact entry (index `n_contacts` or more) has a non-zero point or normal.
    UnusedContactNotZero {
        /// Contact index (`n_contacts` to `MAX_FINGERS - 1`).
        contact: usize,
    },
    /// A contact normal is not finite or its norm is not 1 within [`NORMAL_TOLERANCE`].
    InvalidNormal {
        /// Contact index (0 to `n_contacts - 1`).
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
            Self::InvalidContactCount(n) => write!(
                f,
                "number of contacts must be {MIN_FINGERS} to {MAX_FINGERS}, got {n}"
            ),
            Self::InvalidContact { contact } => {
                write!(f, "contact point {contact} has a non-finite coordinate")
            }
            Self::UnusedContactNotZero { contact } => write!(
                f,
                "contact {contact} is unused (beyond the number of contacts) but its point or \
                 normal is not zero"
            ),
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
        let k = self.n_contacts;
        if !(MIN_FINGERS..=MAX_FINGERS).contains(&k) {
            return Err(PlantError::InvalidContactCount(k));
        }
        for (contact, r) in self.contacts_m.iter().enumerate().take(k) {
            if !(r[0].is_finite() && r[1].is_finite()) {
                return Err(PlantError::InvalidContact { contact });
            }
        }
        for (contact, n) in self.normals.iter().enumerate().take(k) {
            let norm = n[0].hypot(n[1]);
            if !(norm.is_finite() && (norm - 1.0).abs() <= NORMAL_TOLERANCE) {
                return Err(PlantError::InvalidNormal { contact, norm });
            }
        }
        let unused = self.contacts_m.iter().zip(self.normals.iter()).enumerate();
        for (contact, (r, n)) in unused.skip(k) {
            if *r != [0.0; 2] || *n != [0.0; 2] {
                return Err(PlantError::UnusedContactNotZero { contact });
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

/// The first `k` vectors rotated by `phi`, the others left zero.
fn rotated(v: &PerContact<[f64; 2]>, k: usize, phi: f64) -> PerContact<[f64; 2]> {
    let mut out = [[0.0; 2]; MAX_FINGERS];
    for (o, r) in out.iter_mut().zip(v.iter()).take(k) {
        *o = rotate(*r, phi);
    }
    out
}

/// Contact points relative to the CG in the base frame at object angle `phi`: `p_i = R(phi) r_i`
/// (the unused entries zero).
#[must_use]
pub fn contact_points_base(params: &PlantParams, phi: f64) -> PerContact<[f64; 2]> {
    rotated(&params.contacts_m, params.n_contacts, phi)
}

/// Inward contact normals in the base frame at object angle `phi`: `n_i(phi) = R(phi) n_i`
/// (the unused entries zero).
#[must_use]
pub fn normals_base(params: &PlantParams, phi: f64) -> PerContact<[f64; 2]> {
    rotated(&params.normals, params.n_contacts, phi)
}

/// Time derivative of the state for forces that act as given (no contact model):
/// `applied_n = [f1x, f1y, ..., f6x, f6y]`, base frame, N, at the rotated contact points (the
/// components of the unused contacts are ignored).
#[must_use]
pub fn rigid_body_derivative(params: &PlantParams, state: &State, applied_n: &Forces) -> State {
    let [kx, ky, kphi] = params.stiffness;
    let [xr, yr, phir] = params.rest_pose;
    let p = contact_points_base(params, state[IPHI]);
    // From -0.0, the exact identity of addition: two contacts sum as f1x + f2x, and the moment
    // as ((p1x f1y - p1y f1x) + p2x f2y) - p2y f2x, bit for bit.
    let (mut fx, mut fy, mut tau) = (-0.0, -0.0, -0.0);
    for (f, pi) in applied_n
        .chunks_exact(2)
        .zip(p.iter())
        .take(params.n_contacts)
    {
        let [f_x, f_y] = [f[0], f[1]];
        fx += f_x;
        fy += f_y;
        tau = tau + pi[0] * f_y - pi[1] * f_x;
    }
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
    /// Forces that act on the object `[f1x, f1y, ..., f6x, f6y]`, base frame, N (zero for the
    /// unused contacts).
    pub applied_n: Forces,
    /// Contact flags of every contact (all false for the unused ones).
    pub flags: PerContact<ContactFlags>,
}

/// Applies the contact model (normals at the state's angle) to `command_n` and returns the
/// state derivative with the transmitted forces.
#[must_use]
pub fn evaluate(params: &PlantParams, state: &State, command_n: &Forces) -> Evaluation {
    let normals = normals_base(params, state[IPHI]);
    let mut applied_n = [0.0; FORCE_LEN];
    let mut flags = [ContactFlags::default(); MAX_FINGERS];
    let contacts = applied_n
        .chunks_exact_mut(2)
        .zip(command_n.chunks_exact(2))
        .zip(normals.iter().zip(flags.iter_mut()))
        .take(params.n_contacts);
    for ((applied, command), (normal, flag)) in contacts {
        let c = apply_contact(
            [command[0], command[1]],
            *normal,
            params.mu,
            params.actuator_limit_n,
        );
        applied.copy_from_slice(&c.force_n);
        *flag = c.flags;
    }
    Evaluation {
        derivative: rigid_body_derivative(params, state, &applied_n),
        applied_n,
        flags,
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

/// Cumulative event counters, per contact (index 0: finger 1, ..., index 5: finger 6; the
/// unused contacts stay at zero).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EventCounters {
    /// Number of periods in which the contact slipped at some sub-step.
    pub slip_events: PerContact<u64>,
    /// Number of transitions from touching to lost.
    pub contact_losses: PerContact<u64>,
    /// Number of periods in which the fingertip force saturated at some sub-step.
    pub saturations: PerContact<u64>,
}

impl EventCounters {
    /// Slip events of every contact together.
    #[must_use]
    pub fn total_slip_events(&self) -> u64 {
        self.slip_events.iter().sum()
    }

    /// Contact losses of every contact together.
    #[must_use]
    pub fn total_contact_losses(&self) -> u64 {
        self.contact_losses.iter().sum()
    }

    /// Saturations of every contact together.
    #[must_use]
    pub fn total_saturations(&self) -> u64 {
        self.saturations.iter().sum()
    }
}

/// What happened during one [`Plant::step`].
///
/// The contact model is evaluated at every RK4 stage (the normals rotate with the object); the
/// flags and event counts are taken from the evaluation at the start of each sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Forces that acted on the object `[f1x, f1y, ..., f6x, f6y]`, base frame, N: the mean
    /// over the period with the RK4 stage weights (the impulse of the period divided by its
    /// length). For a zero period: the forces at the current state. Zero for unused contacts.
    pub applied_n: Forces,
    /// `true` if the contact was touching at every sub-step of the period (false for the
    /// unused contacts).
    pub touching: PerContact<bool>,
    /// `true` if the contact slipped at some sub-step of the period.
    pub slipping: PerContact<bool>,
    /// `true` if the fingertip force saturated at some sub-step of the period.
    pub saturated: PerContact<bool>,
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
    touching: PerContact<bool>,
    counters: EventCounters,
}

/// `true` for the first `k` contacts.
fn first(k: usize) -> PerContact<bool> {
    core::array::from_fn(|i| i < k)
}

impl Plant {
    /// Creates a plant at state `x0`, time 0, every contact touching (the object starts held).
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
        for n in params.normals.iter_mut().take(params.n_contacts) {
            let norm = n[0].hypot(n[1]);
            *n = [n[0] / norm, n[1] / norm];
        }
        Ok(Self {
            params,
            state: x0,
            time_s: 0.0,
            touching: first(params.n_contacts),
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

    /// Number of contacts.
    #[must_use]
    pub fn n_contacts(&self) -> usize {
        self.params.n_contacts
    }

    /// Contact status at the last evaluation (initially every contact touching; the unused
    /// ones false).
    #[must_use]
    pub fn touching(&self) -> PerContact<bool> {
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

    /// Advances the plant by one control period with the command `[f1x, f1y, ..., f6x, f6y]`
    /// (base frame, N; the components of the unused contacts are ignored) held constant (zero-order hold), integrating with classic RK4 in `substeps`
    /// equal sub-steps.
    ///
    /// `substeps == 0` is taken as 1. A period that is not finite and positive does not advance
    /// the state or the time; the contact model is still evaluated once at the current state and
    /// reported. A non-finite command component makes that finger transmit nothing (see
    /// [`crate::contact`]). Does not allocate.
    pub fn step(&mut self, command: Forces, period_s: f64, substeps: u32) -> StepReport {
        let n = substeps.max(1);
        let advance = period_s.is_finite() && period_s > 0.0;
        let h = if advance {
            period_s / f64::from(n)
        } else {
            0.0
        };

        let k = self.params.n_contacts;
        let mut mean = [0.0; FORCE_LEN];
        let mut touching_all = first(k);
        let mut slip_any = [false; MAX_FINGERS];
        let mut sat_any = [false; MAX_FINGERS];

        for _ in 0..n {
            let s0 = self.state;
            let e1 = evaluate(&self.params, &s0, &command);
            for i in 0..k {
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

        for i in 0..k {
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
