//! Stack high-water mark of a long-running image: [`paint`] fills the free stack once at boot,
//! [`used`] finds the deepest word overwritten since, measured from the top of the stack.

/// The paint.
const PATTERN: u32 = 0x5A5A_C3C3;
/// How deep below the stack pointer at boot the paint reaches, bytes (4 x the 2 KiB budget).
const PAINT_BYTES: usize = 8192;
/// The top of the stack (cortex-m-rt's default `_stack_start`: the end of RAM in `memory.x`).
const STACK_TOP: usize = 0x2040_0000;
/// Lowest address the paint may touch (well above `.data`/`.bss`).
const PAINT_FLOOR: usize = 0x2001_0000;
/// Bytes left unpainted just below the stack pointer (the caller's frame).
const GUARD: usize = 64;

fn bounds() -> (usize, usize) {
    let sp = cortex_m::register::msp::read() as usize;
    let hi = sp.saturating_sub(GUARD) & !3;
    let lo = STACK_TOP.saturating_sub(PAINT_BYTES).max(PAINT_FLOOR);
    (lo, hi.max(lo))
}

/// Paints the free stack below the current stack pointer. Call once, first thing in `main`.
#[inline(never)]
pub fn paint() {
    let (lo, hi) = bounds();
    let mut a = lo;
    while a < hi {
        // SAFETY: [lo, hi) lies below the current stack pointer (minus a guard), inside RAM and
        // above .data/.bss (PAINT_FLOOR); nothing live is stored there and no interrupt is
        // enabled yet.
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::write_volatile(a as *mut u32, PATTERN);
        }
        a += 4;
    }
}

/// Deepest stack use since [`paint`], bytes from the top of the stack.
pub fn used() -> u32 {
    let lo = STACK_TOP.saturating_sub(PAINT_BYTES).max(PAINT_FLOOR);
    let mut a = lo;
    while a < STACK_TOP {
        // SAFETY: an aligned word of RAM, read only.
        #[allow(unsafe_code)]
        let w = unsafe { core::ptr::read_volatile(a as *const u32) };
        if w != PATTERN {
            break;
        }
        a += 4;
    }
    (STACK_TOP - a) as u32
}
