//! The three-finger controller on the target: the tripod scenario's f32 controller
//! (`Controller<f32, 3, 6>`, least squeeze) in the closed loop of `grasp_fw::tripod`, then the
//! min-max controller of the same grasp on states of that loop (cold, then warm starts). Prints every step's output
//! record (checked bit for bit by `host-ref tripod`), the worst-case stack of a step of each
//! policy (painted) and the digest of all records; exits with status 1 when a step is refused.
#![no_std]
#![no_main]

use core::fmt::Write;
use cortex_m_rt::entry;
use grasp_core::controller::Controller;
use grasp_core::gains;
use grasp_core::policy::GripPolicy;
use grasp_fw::console::{self, Console, Line};
use grasp_fw::record::{self, Fnv1a64, WORDS_3};
use grasp_fw::stack;
use tripod::Phase;

#[path = "../tripod_probe.rs"]
mod probe;
#[path = "../tripod.rs"]
mod tripod;

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    console::panic(info)
}

#[entry]
fn main() -> ! {
    let mut con = Console::open();
    con.line(format_args!(
        "grasp-fw-tripod: scenario {} ({} fingers) on a Cortex-M4F (mps2-an386), {} closed-loop steps, {} min-max steps cold and warm",
        gains::TRIPOD.name,
        gains::TRIPOD.contacts_m.len(),
        tripod::STEPS,
        tripod::MINMAX_STEPS
    ));
    let (least, new_stack) = stack::measure(|| probe::build(gains::TRIPOD.policy));
    let min_max = probe::build(GripPolicy::MinMax);
    let (least, min_max) = match (least, min_max) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            con.line(format_args!("FAIL controller: {e}"));
            console::exit(false)
        }
    };
    con.line(format_args!(
        "k3_controller_bytes={} k3_stack_new_bytes={new_stack}",
        core::mem::size_of::<Controller<f32, 3, 6>>()
    ));
    let mut hash = Fnv1a64::new();
    // Worst stack (bytes, at step) of each phase, and the refused steps.
    let mut worst = [(0usize, 0usize); 3];
    let mut refused = 0usize;
    tripod::run(&least, &min_max, |phase, i, ctrl, x, warm| {
        let (r, used) = stack::measure(|| probe::step(ctrl, x, warm));
        if let Some(w) = worst.get_mut(phase as usize) {
            if used > w.0 {
                *w = (used, i);
            }
        }
        refused += usize::from(r.is_err());
        let words: [u32; WORDS_3] = record::encode_k(&r);
        hash.record(&words);
        let mut l = Line::new();
        let _ = write!(l, "k3rec {} {i}", phase.tag());
        for w in words {
            let _ = write!(l, " {w:08x}");
        }
        con.send(&mut l);
        r
    });
    for (phase, (bytes, at)) in [Phase::LeastSqueeze, Phase::MinMax, Phase::MinMaxWarm]
        .iter()
        .zip(worst)
    {
        con.line(format_args!(
            "k3_{}_stack_max_bytes={bytes} k3_{}_stack_max_step={at}",
            phase.tag(),
            phase.tag()
        ));
    }
    con.line(format_args!("k3_painted_bytes={}", stack::PAINT_BYTES));
    con.line(format_args!("k3_refused_steps={refused}"));
    con.line(format_args!("k3_output_fnv1a64=0x{:016x}", hash.finish()));
    console::exit(refused == 0)
}
