//! The instruction-count run: the same steps as `grasp-fw`, with nothing but the trace markers
//! around each call, for QEMU's one-instruction-per-block execution log (`scripts/firmware`).
//! The first marker pair runs back to back: the fixed cost the host subtracts from each window.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use grasp_fw::console::{self, Console};
use grasp_fw::record::{self, Fnv1a64};
use grasp_fw::{data, probe};

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    console::panic(info)
}

#[entry]
fn main() -> ! {
    let mut con = Console::open();
    let ctrl = match probe::build() {
        Ok(c) => c,
        Err(e) => {
            con.line(format_args!("FAIL controller: {e}"));
            console::exit(false)
        }
    };
    // Baseline window: the markers alone.
    probe::step_begin();
    probe::step_end();
    let mut hash = Fnv1a64::new();
    for i in 0..data::SAMPLES {
        let Some(x) = record::state(data::INPUTS, i) else {
            console::exit(false)
        };
        let x = core::hint::black_box(x);
        probe::step_begin();
        let r = probe::step(&ctrl, &x);
        probe::step_end();
        hash.record(&record::encode(&core::hint::black_box(r)));
    }
    let same = hash.finish() == data::OUTPUT_FNV1A64;
    con.line(format_args!(
        "count: {} steps, output_fnv1a64=0x{:016x} match={same}",
        data::SAMPLES,
        hash.finish()
    ));
    console::exit(same)
}
