//! Flash and RAM of the three-finger controller alone: builds the tripod scenario's f32
//! controller (`Controller<f32, 3, 6>`, the force distribution of `grasp_core::forces` with
//! both objectives: the least squeeze falls back to the min-max) and steps it on states it cannot
//! see at compile time, with nothing else linked but the runtime (compare `size-base`). Not
//! meant to be run.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m_rt::entry;
use grasp_core::{controller::Controller, gains};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    cortex_m::asm::udf()
}

#[entry]
fn main() -> ! {
    let Ok(ctrl) = Controller::<f32, 3, 6>::new(&gains::TRIPOD) else {
        cortex_m::asm::udf()
    };
    loop {
        let x: [f32; 6] = black_box([0.0; 6]);
        black_box(ctrl.step(&x)).ok();
    }
}
