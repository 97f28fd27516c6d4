//! Worst-case stack of a call, measured by painting.
//!
//! [`measure`] fills the free stack just below the current stack pointer with [`PATTERN`], runs
//! the call, and finds the lowest word that no longer holds the pattern: the call's stack use
//! (its own frame and everything it called) is the distance from the stack pointer at the call
//! to that word. A value that happens to equal the pattern at the deepest point would hide up to
//! one word; the painted depth [`PAINT_BYTES`] is eight times the two-finger step's 1 KiB budget
//! and twice the three-finger step's 4 KiB, so an overrun is seen rather than wrapped.

/// The paint.
pub const PATTERN: u32 = 0x5A5A_C3C3;
/// How deep below the stack pointer the paint reaches, bytes.
pub const PAINT_BYTES: usize = 8192;
/// Lowest address the paint may touch: well above `.data`/`.bss` at the start of RAM
/// (`memory.x`: RAM at 0x2000_0000, 4 MiB; the stack starts at its top).
const PAINT_FLOOR: usize = 0x2001_0000;

/// Runs `f` on painted stack; returns its result and the bytes of stack it used.
///
/// Inlined so that the stack pointer read here is the one `f`'s callee is called with.
#[inline(always)]
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let sp = cortex_m::register::msp::read() as usize;
    let words = PAINT_BYTES / 4;
    let base = sp.saturating_sub(PAINT_BYTES);
    if base < PAINT_FLOOR {
        // Not where the stack should be: measure nothing rather than paint over data.
        return (f(), usize::MAX);
    }
    for i in 0..words {
        // SAFETY: [base, sp) is the free part of the stack: below the current stack pointer,
        // inside RAM and above .data/.bss (checked against PAINT_FLOOR), and no interrupt or
        // exception handler runs concurrently (none is enabled). Nothing live is stored there.
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::write_volatile((base + 4 * i) as *mut u32, PATTERN);
        }
    }
    let r = f();
    let mut used = PAINT_BYTES;
    for i in 0..words {
        // SAFETY: the same words, read back; aligned and inside RAM.
        #[allow(unsafe_code)]
        let w = unsafe { core::ptr::read_volatile((base + 4 * i) as *const u32) };
        if w != PATTERN {
            used = sp - (base + 4 * i);
            break;
        }
        if i + 1 == words {
            used = 0;
        }
    }
    (r, used)
}
