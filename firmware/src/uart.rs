//! UART0 of the mps2-an386 board (CMSDK APB UART at `0x4000_4000`, receive interrupt IRQ 0):
//! interrupt-driven receive into a `heapless::spsc::Queue`, polled transmit.
//!
//! QEMU's model holds one received byte at a time (no FIFO) and ignores baud timing, so a
//! polled reader that is busy for a few microseconds overruns; the receive interrupt moves each
//! byte into the queue at once. The queue's producer lives in a `Mutex<RefCell<..>>` that only
//! the interrupt handler uses; the consumer belongs to the main loop.

use core::cell::RefCell;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::interrupt::Mutex;
use heapless::spsc::{Consumer, Producer, Queue};

/// Base address of UART0.
pub const UART0_BASE: usize = 0x4000_4000;
/// IRQ number of UART0's receive interrupt on mps2-an385/an386 (transmit is 1).
pub const UART0_RX_IRQ: i16 = 0;
/// Capacity of the receive queue, bytes (one slot is kept free by the queue): several frames.
pub const RX_QUEUE: usize = 512;

const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INTEN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;
/// NVIC interrupt set-enable register 0.
const NVIC_ISER0: usize = 0xE000_E100;

static PRODUCER: Mutex<RefCell<Option<Producer<'static, u8, RX_QUEUE>>>> =
    Mutex::new(RefCell::new(None));
/// Bytes lost because the queue was full.
static OVERRUNS: AtomicU32 = AtomicU32::new(0);

fn read(offset: usize) -> u32 {
    // SAFETY: UART0's registers are at UART0_BASE on this board (QEMU mps2-an386); the offsets
    // are the CMSDK APB UART's, aligned 32-bit device registers. Reads have no effect on memory
    // (reading DATA pops the received byte, which is what the callers want).
    #[allow(unsafe_code)]
    unsafe {
        core::ptr::read_volatile((UART0_BASE + offset) as *const u32)
    }
}

fn write(addr: usize, v: u32) {
    // SAFETY: `addr` is one of UART0's registers or the NVIC's ISER0 (callers below), aligned
    // 32-bit device registers; writing them touches no memory Rust knows about.
    #[allow(unsafe_code)]
    unsafe {
        core::ptr::write_volatile(addr as *mut u32, v)
    }
}

/// Enables UART0's transmitter, receiver and receive interrupt, hands the queue's producer to
/// the interrupt handler and unmasks IRQ 0. Returns the consumer, or `None` when called twice.
pub fn open() -> Option<Consumer<'static, u8, RX_QUEUE>> {
    let q: &'static mut Queue<u8, RX_QUEUE> =
        cortex_m::singleton!(: Queue<u8, RX_QUEUE> = Queue::new())?;
    let (p, c) = q.split();
    cortex_m::interrupt::free(|cs| PRODUCER.borrow(cs).replace(Some(p)));
    write(UART0_BASE + BAUDDIV, 16);
    write(UART0_BASE + CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INTEN);
    write(NVIC_ISER0, 1 << UART0_RX_IRQ);
    Some(c)
}

/// The receive interrupt: clears the interrupt, then moves the received byte(s) into the
/// queue (or counts them lost). Clearing first matters: QEMU hands the UART the next byte as
/// soon as DATA is read, and a clear after the read loop could wipe that byte's interrupt and
/// leave it unread (and the link stalled) for good.
pub fn on_rx_interrupt() {
    write(UART0_BASE + INTCLEAR, INT_RX);
    while read(STATE) & STATE_RX_FULL != 0 {
        let b = (read(DATA) & 0xFF) as u8;
        let stored = cortex_m::interrupt::free(|cs| match PRODUCER.borrow(cs).try_borrow_mut() {
            Ok(mut p) => p.as_mut().is_some_and(|p| p.enqueue(b).is_ok()),
            Err(_) => false,
        });
        if !stored {
            OVERRUNS.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Bytes lost so far because the queue was full.
pub fn overruns() -> u32 {
    OVERRUNS.load(Ordering::Relaxed)
}

/// Sends `bytes`, waiting while the transmitter is full.
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read(STATE) & STATE_TX_FULL != 0 {}
        write(UART0_BASE + DATA, u32::from(b));
    }
}

/// The next received byte; sleeps (WFI) while none is queued. The queue is checked with
/// interrupts masked, and WFI wakes on a pending interrupt even when masked, so a byte that
/// arrives between the check and the sleep is not slept through.
pub fn next_byte(c: &mut Consumer<'static, u8, RX_QUEUE>) -> u8 {
    loop {
        if let Some(b) = c.dequeue() {
            return b;
        }
        cortex_m::interrupt::free(|_| {
            if !c.ready() {
                cortex_m::asm::wfi();
            }
        });
    }
}
