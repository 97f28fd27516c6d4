//! The three-finger controller calls that the tripod binaries measure (included by
//! `src/bin/tripod.rs` and `src/bin/tripod_count.rs` as their `probe` module, so that
//! `host-ref trace` finds the step by the name `probe::step`, between the trace markers of
//! `grasp_fw::probe`). They live in the binaries rather than in the library so that the
//! two-finger binaries are compiled exactly as without them.

use grasp_core::controller::{ConfigError, ControlOutput, Controller, StepError, WarmStart};
use grasp_core::policy::GripPolicy;

/// One three-finger controller step, out of line; with the min-max warm start when `warm` is
/// given (`Controller::step_warm`).
#[inline(never)]
pub fn step(
    ctrl: &Controller<f32, 3, 6>,
    x: &[f32; 6],
    warm: Option<&mut WarmStart<f32>>,
) -> Result<ControlOutput<f32, 3, 6>, StepError> {
    match warm {
        Some(w) => ctrl.step_warm(x, w),
        None => ctrl.step(x),
    }
}

/// Builds the tripod scenario's f32 controller with `policy` (the scenario's least squeeze, or
/// the min-max for comparison), out of line (for its stack measurement).
#[inline(never)]
pub fn build(policy: GripPolicy) -> Result<Controller<f32, 3, 6>, ConfigError> {
    Controller::<f32, 3, 6>::with_policy(&grasp_core::gains::TRIPOD, policy)
}
