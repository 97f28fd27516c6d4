//! The runtime alone (vector table, reset handler, an idle `main`): the baseline that
//! `size-ctrl` is compared with. Not meant to be run.
#![no_std]
#![no_main]

use cortex_m_rt::entry;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    cortex_m::asm::udf()
}

#[entry]
fn main() -> ! {
    loop {
        core::hint::black_box(());
    }
}
