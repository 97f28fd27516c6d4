//! The instruction-count run of the three-finger controller: the same steps as
//! `grasp-fw-tripod` (the closed loop of `grasp_fw::tripod`, then the min-max steps), with
//! nothing but the trace markers around each call, for QEMU's one-instruction-per-block
//! execution log (`scripts/firmware`; `host-ref trace --groups` parts the windows of the policies).
//! The first marker pair runs back to back: the fixed cost the host subtracts from each window.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use grasp_core::gains;
use grasp_core::policy::GripPolicy;
use grasp_fw::console::{self, Console};
use grasp_fw::probe::{step_begin, step_end};
use grasp_fw::record::{self, Fnv1a64, WORDS_3};

#[path = "../tripod_probe.rs"]
mod probe;
// Shared with grasp-fw-tripod and host-ref; this run prints no record lines (no `Phase::tag`).
#[path = "../tripod.rs"]
#[allow(dead_code)]
mod tripod;

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    console::panic(info)
}

#[entry]
fn main() -> ! {
    let mut con = Console::open();
    let (least, min_max) = match (
        probe::build(gains::TRIPOD.policy),
        probe::build(GripPolicy::MinMax),
    ) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            con.line(format_args!("FAIL controller: {e}"));
            console::exit(false)
        }
    };
    // Baseline window: the markers alone.
    step_begin();
    step_end();
    let mut hash = Fnv1a64::new();
    let mut refused = 0usize;
    tripod::run(&least, &min_max, |_, _, ctrl, x, warm| {
        let x = core::hint::black_box(*x);
        step_begin();
        let r = probe::step(ctrl, &x, warm);
        step_end();
        refused += usize::from(r.is_err());
        let words: [u32; WORDS_3] = record::encode_k(&core::hint::black_box(r));
        hash.record(&words);
        r
    });
    con.line(format_args!(
        "tripod count: {} + 2 x {} steps, k3_count_fnv1a64=0x{:016x}, refused {refused}",
        tripod::STEPS,
        tripod::MINMAX_STEPS,
        hash.finish()
    ));
    console::exit(refused == 0)
}
