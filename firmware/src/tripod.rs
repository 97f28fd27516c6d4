//! The three-finger closed loop that the firmware runs and the host reference repeats
//! (`host-ref` includes this file): the tripod scenario's f32 controller
//! (`Controller<f32, 3, 6>` from `gains::TRIPOD`, policy least squeeze) drives a rigid-body plant
//! from the scenario's initial state towards its target, [`STEPS`] control periods of 1 ms.
//!
//! The plant is the scenario's object on its springs with the commanded fingertip forces acting
//! at the rotated contact points (no contact model: the forces act as commanded):
//!
//! ```text
//! m x''     = sum f_ix - kx (x - x0)
//! m y''     = sum f_iy - ky (y - y0)
//! I phi''   = sum (R(phi) r_i) x f_i - kphi (phi - phi0)
//! ```
//!
//! integrated by [`SUBSTEPS`] semi-implicit Euler substeps a period, in f32 with the basic
//! operations and the core's `sin_cos` (the Rust libm) only, so that the firmware and the host
//! compute the same bits. A refused step (which the run does not have) leaves the forces at
//! zero for the period.
//!
//! [`MINMAX_STEPS`] consecutive states of the loop, from step [`MINMAX_FROM`] on, are also
//! given to the min-max controller of the same grasp
//! (`Controller::with_policy(&gains::TRIPOD, GripPolicy::MinMax)`), the expensive policy: once
//! with cold starts ([`Phase::MinMax`]) and once with the warm start carried from step to step
//! ([`Phase::MinMaxWarm`], `Controller::step_warm`, primed on the state before the first).

use grasp_core::controller::{ControlOutput, Controller, ControllerSpec, StepError, WarmStart};
use grasp_core::real::{rotate, Real};

/// Control periods of the closed-loop run (0.2 s at 1 kHz: the rise towards the target; kept
/// short because every step is traced instruction by instruction in `scripts/firmware`).
pub const STEPS: usize = 200;
/// Plant substeps a control period.
pub const SUBSTEPS: usize = 10;
/// The first state of the loop that the min-max controller is stepped on: in the rise, where
/// the min-max angle grows by about half a degree a step (the hard case for a warm start).
pub const MINMAX_FROM: usize = 60;
/// Min-max steps of each kind (cold, warm): the states `MINMAX_FROM..MINMAX_FROM + MINMAX_STEPS`.
pub const MINMAX_STEPS: usize = 6;

/// The rigid-body plant of the tripod scenario, f32.
#[derive(Clone, Copy, Debug)]
pub struct Plant {
    state: [f32; 6],
    inv_mass: f32,
    inv_inertia: f32,
    stiffness: [f32; 3],
    rest_pose: [f32; 3],
    contacts_m: [[f32; 2]; 3],
    dt_s: f32,
}

impl Plant {
    /// The plant of a three-finger spec, at the spec's initial state.
    pub fn new(spec: &ControllerSpec<3, 6>) -> Self {
        let c = <f32 as Real>::c;
        Self {
            state: spec.initial_state.map(c),
            inv_mass: 1.0 / c(spec.mass_kg),
            inv_inertia: 1.0 / c(spec.inertia_kg_m2),
            stiffness: spec.stiffness.map(c),
            rest_pose: spec.rest_pose.map(c),
            contacts_m: spec.contacts_m.map(|r| r.map(c)),
            dt_s: 1.0 / (c(spec.rate_hz) * SUBSTEPS as f32),
        }
    }

    /// The state `[x, x', y, y', phi, phi']`.
    pub fn state(&self) -> [f32; 6] {
        self.state
    }

    /// One control period under the fingertip forces `[f1x, f1y, f2x, f2y, f3x, f3y]` (base
    /// frame, N), held for the period.
    pub fn advance(&mut self, forces_n: &[f32; 6]) {
        let [fx, fy] = [
            forces_n[0] + forces_n[2] + forces_n[4],
            forces_n[1] + forces_n[3] + forces_n[5],
        ];
        for _ in 0..SUBSTEPS {
            let [x, vx, y, vy, phi, omega] = self.state;
            let (sin, cos) = phi.sin_cos_native();
            let mut tau = 0.0f32;
            for (i, r) in self.contacts_m.iter().enumerate() {
                let p = rotate(*r, sin, cos);
                let f = [forces_n[2 * i], forces_n[2 * i + 1]];
                tau += p[0] * f[1] - p[1] * f[0];
            }
            let [kx, ky, kphi] = self.stiffness;
            let [x0, y0, phi0] = self.rest_pose;
            let ax = (fx - kx * (x - x0)) * self.inv_mass;
            let ay = (fy - ky * (y - y0)) * self.inv_mass;
            let alpha = (tau - kphi * (phi - phi0)) * self.inv_inertia;
            let (vx, vy, omega) = (
                vx + ax * self.dt_s,
                vy + ay * self.dt_s,
                omega + alpha * self.dt_s,
            );
            self.state = [
                x + vx * self.dt_s,
                vx,
                y + vy * self.dt_s,
                vy,
                phi + omega * self.dt_s,
                omega,
            ];
        }
    }
}

/// The forces a step result applies: the command, or zero for a refused step.
pub fn applied(result: &StepResult) -> [f32; 6] {
    match result {
        Ok(o) => o.forces_n,
        Err(_) => [0.0; 6],
    }
}

/// Which controller a step of [`run`] belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// The closed loop, the scenario's least squeeze: step `i` of [`STEPS`].
    LeastSqueeze,
    /// The min-max controller, cold starts, on state `MINMAX_FROM + i` of the closed loop:
    /// step `i` of [`MINMAX_STEPS`].
    MinMax,
    /// The same with the warm start of the previous step.
    MinMaxWarm,
}

impl Phase {
    /// The short name of the phase in the firmware's record lines (`ls`, `mm`).
    pub const fn tag(self) -> &'static str {
        match self {
            Self::LeastSqueeze => "ls",
            Self::MinMax => "mm",
            Self::MinMaxWarm => "mmw",
        }
    }
}

/// The run: [`STEPS`] closed-loop steps of `least` (the scenario's controller) on the plant,
/// then [`MINMAX_STEPS`] steps of `min_max` on the states from [`MINMAX_FROM`] on, cold, then
/// warm. `step(phase, i, controller, state, warm)` makes each step (with the warm start when
/// `warm` is given; and measures or records it) and returns its result, which the loop applies
/// to the plant.
pub fn run<F>(least: &Controller<f32, 3, 6>, min_max: &Controller<f32, 3, 6>, mut step: F)
where
    F: FnMut(
        Phase,
        usize,
        &Controller<f32, 3, 6>,
        &[f32; 6],
        Option<&mut WarmStart<f32>>,
    ) -> StepResult,
{
    let mut plant = Plant::new(&grasp_core::gains::TRIPOD);
    // The state before the first min-max step (to prime the warm start), then the steps'.
    let mut kept = [[0.0f32; 6]; MINMAX_STEPS + 1];
    for i in 0..STEPS {
        let x = plant.state();
        if let Some(k) = (i + 1)
            .checked_sub(MINMAX_FROM)
            .and_then(|j| kept.get_mut(j))
        {
            *k = x;
        }
        let r = step(Phase::LeastSqueeze, i, least, &x, None);
        plant.advance(&applied(&r));
    }
    let (first, steps) = kept.split_at(1);
    for (i, x) in steps.iter().enumerate() {
        let _ = step(Phase::MinMax, i, min_max, x, None);
    }
    let mut warm = WarmStart::cold();
    if let Some(x) = first.first() {
        let _ = min_max.step_warm(x, &mut warm);
    }
    for (i, x) in steps.iter().enumerate() {
        let _ = step(Phase::MinMaxWarm, i, min_max, x, Some(&mut warm));
    }
}

/// The result of one three-finger step.
pub type StepResult = Result<ControlOutput<f32, 3, 6>, StepError>;
