//! The cost of one k = 3 force distribution (`grasp_core::forces::distribute::<f32, 3>`) on the
//! Cortex-M4F: its stack, by painting, and its executed instructions, between the trace markers
//! of `grasp_fw::probe` (counted by `host-ref trace` from QEMU's one-instruction-per-block execution log).
//! Three fingers at 120 degrees on a disc of radius 0.05 m hold 1 N up and 0.02 N m; both
//! objectives, min-max and least force (mu 0.5, margin 2 degrees), normal forces in [0.1, 10] N.
//! The first marker pair runs back to back: the fixed cost the host subtracts from each window.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use grasp_core::forces::{distribute, Contact, ForceError, NormalBounds, Objective, Verdict};
use grasp_fw::console::{self, Console};
use grasp_fw::probe::{step_begin, step_end};
use grasp_fw::stack;

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    console::panic(info)
}

/// cos and sin of 0, 120 and 240 degrees.
const DIRS: [[f32; 2]; 3] = [[1.0, 0.0], [-0.5, 0.866_025_4], [-0.5, -0.866_025_4]];

/// The measured call: `host-ref trace` finds it by the name `probe::step` and checks that each
/// marker window holds it (the controller's `grasp_fw::probe::step` is not linked here).
mod probe {
    use super::*;

    /// One call, out of line, so that its stack and instructions are those of a real call.
    #[inline(never)]
    pub fn step(objective: &Objective<f32>) -> Result<Verdict<f32, 3>, ForceError> {
        let contacts = DIRS.map(|d| Contact {
            r: [0.05 * d[0], 0.05 * d[1]],
            n: [-d[0], -d[1]],
        });
        let bounds = NormalBounds {
            min_normal: 0.1,
            max_normal: 10.0,
        };
        distribute(
            core::hint::black_box(&contacts),
            core::hint::black_box([0.0, 1.0, 0.02]),
            objective,
            &bounds,
        )
    }
}

#[entry]
fn main() -> ! {
    let mut con = Console::open();
    let objectives = [
        ("min-max", Objective::MinMax),
        (
            "least-force",
            Objective::LeastForce {
                mu: 0.5,
                margin_rad: 0.034_906_585,
            },
        ),
    ];
    // Baseline window: the markers alone.
    step_begin();
    step_end();
    let mut ok = true;
    for (name, o) in &objectives {
        let (r, used) = stack::measure(|| probe::step(core::hint::black_box(o)));
        step_begin();
        let again = probe::step(core::hint::black_box(o));
        step_end();
        match r {
            Ok(Verdict::Optimal(d)) => con.line(format_args!(
                "forces_k3 {name}: stack_bytes={used} theta_max_rad={} total_normal_n={} pivots={} same={}",
                d.theta_max_rad,
                d.total_normal,
                d.iterations,
                again == r
            )),
            other => {
                ok = false;
                con.line(format_args!("FAIL forces_k3 {name}: {other:?}"));
            }
        }
    }
    console::exit(ok)
}
