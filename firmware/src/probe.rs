//! The controller call that the cost measurements look at.
//!
//! [`step`] is the one call of `Controller::<f32>::step` in the measuring binaries, kept out of
//! line so that its stack use and instruction count are those of a real call. [`step_begin`]
//! and [`step_end`] are the markers the QEMU execution trace is cut at (the host tool finds them
//! by name in the ELF symbol table): each window from a `step_begin` to the next `step_end`
//! holds one controller step plus the fixed cost of the calls, which a back-to-back pair of
//! markers at start-up measures and the host subtracts.

use grasp_core::controller::{ControlOutput, Controller, StepError};

/// One controller step, out of line.
#[inline(never)]
pub fn step(ctrl: &Controller<f32>, x: &[f32; 6]) -> Result<ControlOutput<f32>, StepError> {
    ctrl.step(x)
}

/// Trace marker: a step window opens.
#[inline(never)]
pub fn step_begin() {
    // An opaque use of a value: keeps the function and its calls in place.
    core::hint::black_box(1u32);
}

/// Trace marker: a step window closes.
#[inline(never)]
pub fn step_end() {
    core::hint::black_box(2u32);
}

/// Builds the paper scenario's f32 controller, out of line (for its stack measurement).
#[inline(never)]
pub fn build() -> Result<Controller<f32>, grasp_core::controller::ConfigError> {
    Controller::<f32>::new(&grasp_core::gains::PAPER)
}
