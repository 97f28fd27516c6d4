//! Processor in the loop: the scenario's f32 controller answers sensor frames from
//! `grasp-bridge` on UART0 with command frames (framing: the `pil-proto` crate,
//! `firmware/PIL.md`).
//!
//! At boot it sends a `Hello` frame (protocol version, the gain table's design digest), then
//! for every valid sensor frame steps `Controller<f32>` once between the trace markers of
//! [`grasp_fw::probe`] (for the instruction count) and sends the command frame. Bad frames are
//! counted by kind and never answered; a frame of another protocol version is answered with a
//! `Refuse` frame naming the version found. The gain table is the one `build.rs` was given
//! (`GRASP_PIL_TABLE`, default: the paper scenario's).
#![no_std]
#![no_main]

use cortex_m_rt::{entry, exception};
use grasp_core::controller::{ControlOutput, Controller, ControllerSpec};
use grasp_core::gains::GainTable;
use grasp_core::policy::GripPolicy;
use grasp_fw::{pilstack, probe, uart};
use pil_proto::{CommandFrame, ErrorCounts, Frame, FrameError, Hello, Stats, STEP_REFUSED};

/// The gain table this image was built with.
const TABLE: GainTable = include!(concat!(env!("OUT_DIR"), "/pil_table.rs"));

/// The policy override this image was built with (`GRASP_PIL_POLICY=none`: LQR alone).
const POLICY: Option<GripPolicy> = include!(concat!(env!("OUT_DIR"), "/pil_policy.rs"));

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    cortex_m::asm::udf()
}

/// All interrupts land here (no device crate); only UART0's receive interrupt is enabled.
#[exception]
#[allow(unsafe_code)]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn == uart::UART0_RX_IRQ {
        uart::on_rx_interrupt();
    }
}

#[inline(never)]
fn send(frame: &Frame) {
    let mut out = [0u8; pil_proto::MAX_WIRE];
    let n = pil_proto::encode(frame, &mut out);
    uart::send(out.get(..n).unwrap_or(&[]));
}

fn command(
    seq: u32,
    time_ns: u64,
    r: &Result<ControlOutput<f32>, grasp_core::controller::StepError>,
    errors: ErrorCounts,
) -> CommandFrame {
    let mut c = CommandFrame {
        seq,
        time_ns,
        errors,
        ..CommandFrame::default()
    };
    match r {
        Ok(o) => {
            c.forces_n = o.forces_n;
            c.equilibrating_n = o.equilibrating_n;
            c.k_n = o.k_n;
            c.theta_before_rad = o.theta_before_rad;
            c.theta_rad = o.theta_rad;
            c.grip_status = o.status as u8;
            c.k_source = o.source as u8;
            c.force_limited = u8::from(o.force_limited);
        }
        Err(_) => c.flags = STEP_REFUSED,
    }
    c
}

/// Builds the controller into a static (its 308 bytes off the stack), in a frame of its own
/// that is gone before the loop starts: the stack's high-water mark is the larger of the two
/// phases, not their sum.
#[inline(never)]
fn build() -> Option<&'static Controller<f32>> {
    let spec = ControllerSpec {
        policy: POLICY.unwrap_or(TABLE.spec.policy),
        ..TABLE.spec
    };
    let c = Controller::<f32>::new(&spec).ok()?;
    let c: &'static mut Controller<f32> = cortex_m::singleton!(: Controller<f32> = c)?;
    Some(c)
}

/// What the loop keeps between frames.
struct Loop {
    ctrl: &'static Controller<f32>,
    errors: ErrorCounts,
    answered: u32,
}

/// One received byte. The decoder's buffer lives in a static; the decoding (COBS into a
/// buffer of its own, the decoded frame) and the answer take stack only in this call.
#[inline(never)]
fn on_byte(l: &mut Loop, dec: &mut pil_proto::Decoder, b: u8) {
    if let Some(got) = dec.push(b) {
        handle(l, got);
    }
}

/// Handles one received frame (or receive error) and sends the answer.
fn handle(l: &mut Loop, got: Result<Frame, FrameError>) {
    l.errors.overrun = uart::overruns() as u16;
    match got {
        Ok(Frame::Sensor(s)) => {
            probe::step_begin();
            let r = probe::step(l.ctrl, &s.state);
            probe::step_end();
            l.answered = l.answered.wrapping_add(1);
            send(&Frame::Command(command(s.seq, s.time_ns, &r, l.errors)));
        }
        Ok(Frame::StatsRequest) => send(&Frame::Stats(Stats {
            answered: l.answered,
            stack_bytes: pilstack::used(),
            errors: l.errors,
        })),
        Ok(f) => l.errors.count(FrameError::UnexpectedKind {
            kind: f.kind() as u8,
        }),
        Err(e) => {
            l.errors.count(e);
            if let FrameError::Version { found, .. } = e {
                send(&Frame::Refuse { found });
            }
        }
    }
}

#[entry]
fn main() -> ! {
    pilstack::paint();
    // The markers' own cost: one back-to-back pair before any step (see probe).
    probe::step_begin();
    probe::step_end();
    let Some(ctrl) = build() else {
        cortex_m::asm::udf()
    };
    let Some(mut rx) = uart::open() else {
        cortex_m::asm::udf()
    };
    send(&Frame::Hello(Hello {
        design_digest: TABLE.design_digest,
        boot: 0,
    }));
    let Some(dec) = cortex_m::singleton!(: pil_proto::Decoder = pil_proto::Decoder::new()) else {
        cortex_m::asm::udf()
    };
    let mut l = Loop {
        ctrl,
        errors: ErrorCounts::default(),
        answered: 0,
    };
    loop {
        let b = uart::next_byte(&mut rx);
        on_byte(&mut l, dec, b);
    }
}
