//! The controller on the target: runs the paper scenario's f32 controller over the embedded
//! trajectory, prints every step's output record, the worst-case stack of a step and the digest
//! of all records, and exits with status 0 when the digest is the host f32 run's, 1 otherwise.
//!
//! ```text
//! cargo run --release --bin grasp-fw      # from firmware/, under QEMU (see .cargo/config.toml)
//! ```
#![no_std]
#![no_main]

use core::fmt::Write;
use cortex_m_rt::entry;
use grasp_core::{controller::Controller, gains};
use grasp_fw::console::{self, Console, Line};
use grasp_fw::record::{self, Fnv1a64};
use grasp_fw::{data, probe, stack};

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    console::panic(info)
}

#[entry]
fn main() -> ! {
    let mut con = Console::open();
    con.line(format_args!(
        "grasp-fw: scenario {} on a Cortex-M4F (mps2-an386), {} samples",
        gains::PAPER.name,
        data::SAMPLES
    ));
    // cortex-m-rt's reset handler has set CP10/CP11 to full access (bits 20..24 of CPACR).
    if let Some(p) = cortex_m::Peripherals::take() {
        let cpacr = p.SCB.cpacr.read();
        let on = cpacr & (0xF << 20) == 0xF << 20;
        con.line(format_args!("fpu_cpacr=0x{cpacr:08x} fpu_enabled={on}"));
    }
    let mut ok = true;

    let mut inputs = Fnv1a64::new();
    inputs.bytes(data::INPUTS);
    if data::INPUTS.len() != data::SAMPLES * record::STATE_BYTES
        || inputs.finish() != data::INPUT_FNV1A64
    {
        con.line(format_args!(
            "FAIL inputs: {} bytes, digest 0x{:016x}, expected 0x{:016x}",
            data::INPUTS.len(),
            inputs.finish(),
            data::INPUT_FNV1A64
        ));
        ok = false;
    }

    let (built, new_stack) = stack::measure(probe::build);
    let ctrl = match built {
        Ok(c) => c,
        Err(e) => {
            con.line(format_args!("FAIL controller: {e}"));
            console::exit(false)
        }
    };
    con.line(format_args!(
        "controller_bytes={} stack_new_bytes={new_stack}",
        core::mem::size_of::<Controller<f32>>()
    ));

    let mut hash = Fnv1a64::new();
    let (mut worst, mut worst_at, mut refused) = (0usize, 0usize, 0usize);
    for i in 0..data::SAMPLES {
        let Some(x) = record::state(data::INPUTS, i) else {
            ok = false;
            break;
        };
        let (r, used) = stack::measure(|| probe::step(&ctrl, &x));
        if used > worst {
            (worst, worst_at) = (used, i);
        }
        refused += usize::from(r.is_err());
        let words = record::encode(&r);
        hash.record(&words);
        let mut l = Line::new();
        let _ = write!(l, "rec {i}");
        for w in words {
            let _ = write!(l, " {w:08x}");
        }
        con.send(&mut l);
    }
    con.line(format_args!(
        "stack_step_max_bytes={worst} at_sample={worst_at} painted_bytes={}",
        stack::PAINT_BYTES
    ));
    con.line(format_args!("refused_steps={refused}"));
    let same = hash.finish() == data::OUTPUT_FNV1A64;
    con.line(format_args!(
        "output_fnv1a64=0x{:016x} expected_fnv1a64=0x{:016x} match={same}",
        hash.finish(),
        data::OUTPUT_FNV1A64
    ));
    ok &= same;
    con.line(format_args!("result={}", if ok { "PASS" } else { "FAIL" }));
    console::exit(ok)
}
