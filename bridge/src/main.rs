//! `grasp-bridge`: processor in the loop. Opens the controller side of the iceoryx2 link
//! exactly as rt-loop does (`grasp_ipc::ControllerLink`), so plant-sim cannot tell the
//! difference, and has every sensor sample answered by the PIL firmware running under QEMU,
//! over QEMU's serial socket (`-serial unix:PATH,server=on,wait=on`).
//!
//! The decisions are in [`machine`] (a pure state machine); this file is the I/O shell: the
//! link, the socket (reconnecting when QEMU dies and a new one listens on the same path), the
//! corruption injector, the report.
#![allow(missing_docs)]

mod inject;
mod machine;

use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use clap::Parser;
use grasp_config::{Scenario, TimingMode};
use grasp_core::policy::GripPolicy;
use grasp_ipc::{ControllerLink, LinkError, WaitMode};
use grasp_records as rec;
use grasp_rt as rt;
use hdrhistogram::Histogram;
use inject::Injector;
use machine::{Bridge, Config, Out};
use pil_proto::{Frame, SensorFrame};
use serde::Serialize;

/// Processor-in-the-loop bridge: answers plant-sim's sensor samples with the firmware's
/// commands. Start QEMU with the PIL image and `-serial unix:PATH,server=on,wait=on`, this
/// bridge with `--serial PATH`, and plant-sim with the same --run-id, in any order:
///
///   qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic -monitor none \
///     -serial unix:/tmp/pil.sock,server=on,wait=on -kernel grasp-fw-pil
///   grasp-bridge scenarios/paper.toml --run-id p1 --serial /tmp/pil.sock
///   plant-sim scenarios/paper.toml --run-id p1 --out out/pil
///
/// A missed answer (bad frame, or none within --answer-timeout-ms) is answered with the last
/// command held (flagged safe hold). When QEMU dies the bridge reconnects to the next QEMU on
/// the same socket and sends it the pending sample. Exit status: 0 at the end of the run, 2 bad
/// arguments, 3 link or serial failure, 4 protocol version or scenario mismatch.
#[derive(Parser, Debug)]
#[command(version, verbatim_doc_comment)]
struct Args {
    /// Scenario file (TOML): its design digest must be the firmware's.
    scenario: PathBuf,
    /// Run id shared with plant-sim.
    #[arg(long)]
    run_id: String,
    /// QEMU's serial socket (Unix domain).
    #[arg(long)]
    serial: PathBuf,
    /// How to wait for sensor samples.
    #[arg(long, value_enum, default_value_t = WaitMode::BusyPoll)]
    wait: WaitMode,
    /// The plant's timing mode (for the report, and in real time the firmware is warmed up
    /// before the plant is answered: QEMU translates code on its first use, about a second).
    #[arg(long, value_enum, default_value_t = TimingMode::Lockstep)]
    mode: TimingMode,
    /// Real time: sensor frames sent to the firmware and answered before the link to the
    /// plant opens (states from the scenario's initial state to its target; the answers are
    /// dropped, the bytes not counted in the report).
    #[arg(long, default_value_t = 200)]
    warm_up_frames: u32,
    /// The policy the firmware was built with (for the report only).
    #[arg(long, value_enum)]
    policy: Option<GripPolicy>,
    /// A sample without an answer after this many milliseconds is held.
    #[arg(long, default_value_t = 50.0)]
    answer_timeout_ms: f64,
    /// Seconds to wait for QEMU's socket (at the start and after losing it) and for the plant.
    #[arg(long, default_value_t = 20.0)]
    connect_timeout_s: f64,
    /// Corrupt this fraction of the frames in each direction (bit flip, dropped or inserted
    /// byte).
    #[arg(long, default_value_t = 0.0)]
    corrupt_rate: f64,
    /// Seed of the corruption.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Test hook: stamp this protocol version into the frames sent.
    #[arg(long)]
    version_override: Option<u8>,
    /// Write rt-loop's report format (rt-report.json) here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the bridge's own record (frames, errors, holds, round trips) here.
    #[arg(long)]
    pil_report: Option<PathBuf>,
}

fn fail(code: u8, msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("grasp-bridge: error: {msg}");
    ExitCode::from(code)
}

/// The serial side: the socket, the bytes of the frame being received, the counters.
struct Serial {
    path: PathBuf,
    sock: Option<UnixStream>,
    partial: Vec<u8>,
    version: u8,
    inject: Injector,
    bytes_to_fw: u64,
    bytes_from_fw: u64,
}

impl Serial {
    fn connect(&mut self) -> bool {
        match UnixStream::connect(&self.path) {
            Ok(s) => {
                // Reads never block: the loop waits in `wait_readable` (ppoll, to the
                // microsecond), not in a socket read timeout, which the kernel rounds up to
                // whole scheduler ticks (4 ms here), and which held every sample that arrived
                // meanwhile.
                if s.set_nonblocking(true).is_err() {
                    return false;
                }
                self.sock = Some(s);
                self.partial.clear();
                true
            }
            Err(_) => false,
        }
    }

    fn send(&mut self, f: &Frame) -> bool {
        let mut out = [0u8; pil_proto::MAX_WIRE];
        let n = pil_proto::encode_with_version(f, self.version, &mut out);
        let mut bytes = out.get(..n).unwrap_or(&[]).to_vec();
        self.inject.corrupt(&mut bytes, true);
        self.bytes_to_fw += bytes.len() as u64;
        match self.sock.as_mut() {
            Some(s) => write_all_nonblocking(s, &bytes),
            None => false,
        }
    }

    /// Sends `f` uncorrupted and uncounted (the warm-up).
    fn send_clean(&mut self, f: &Frame) -> bool {
        let mut out = [0u8; pil_proto::MAX_WIRE];
        let n = pil_proto::encode_with_version(f, self.version, &mut out);
        match self.sock.as_mut() {
            Some(s) => write_all_nonblocking(s, out.get(..n).unwrap_or(&[])),
            None => false,
        }
    }

    /// Waits until the socket has bytes to read (or closed), at most `timeout_ns`.
    fn wait_readable(&self, timeout_ns: u64) {
        let Some(s) = self.sock.as_ref() else { return };
        let mut fds = [libc::pollfd {
            fd: s.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        }];
        let ts = libc::timespec {
            tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `fds` is a valid array of one pollfd for the call's duration, `ts` a valid
        // timespec; no signal mask is passed. The result (ready, timeout or EINTR) needs no
        // handling: the caller reads without blocking either way.
        #[allow(unsafe_code)]
        unsafe {
            libc::ppoll(fds.as_mut_ptr(), 1, &ts, std::ptr::null());
        }
    }

    /// Reads what is there (waiting at most the read timeout); returns the frames' bytes
    /// (delimiter included), or `None` when the socket closed.
    fn read(&mut self) -> Option<Vec<Vec<u8>>> {
        let s = self.sock.as_mut()?;
        let mut buf = [0u8; 1024];
        let n = match s.read(&mut buf) {
            Ok(0) => return None,
            Ok(n) => n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => 0,
            Err(e) if e.kind() == ErrorKind::Interrupted => 0,
            Err(_) => return None,
        };
        self.bytes_from_fw += n as u64;
        let mut frames = Vec::new();
        for &b in buf.get(..n).unwrap_or(&[]) {
            self.partial.push(b);
            if b == 0 {
                let mut f = std::mem::take(&mut self.partial);
                self.inject.corrupt(&mut f, false);
                frames.push(f);
            }
        }
        Some(frames)
    }
}

/// Writes all of `bytes` to a non-blocking socket, waiting (ppoll) while its buffer is full,
/// for at most a second: a firmware that stopped reading must not block the bridge for good.
fn write_all_nonblocking(s: &mut UnixStream, mut bytes: &[u8]) -> bool {
    let start = rt::monotonic_ns();
    while !bytes.is_empty() {
        match s.write(bytes) {
            Ok(0) => return false,
            Ok(n) => bytes = bytes.get(n..).unwrap_or(&[]),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if rt::monotonic_ns().saturating_sub(start) > 1_000_000_000 {
                    return false;
                }
                std::thread::sleep(Duration::from_micros(50));
            }
            Err(_) => return false,
        }
    }
    true
}

/// Connects to QEMU, takes the firmware's `Hello` (through the state machine, which checks
/// the version and the design digest) and has `frames` sensor frames answered, so that QEMU
/// has translated the controller's code before the first real-time deadline. The states go
/// from the scenario's initial state to its target.
fn warm_up(
    serial: &mut Serial,
    bridge: &mut Bridge,
    scenario: &Scenario,
    frames: u32,
    timeout_ns: u64,
) -> Result<(), (u8, String)> {
    let start = rt::monotonic_ns();
    let late = |what: &str| {
        (
            3u8,
            format!("warm-up: {what} within {} s", timeout_ns / 1_000_000_000),
        )
    };
    while serial.sock.is_none() {
        if serial.connect() {
            bridge.on_connected();
        } else if rt::monotonic_ns() - start > timeout_ns {
            return Err(late("no QEMU"));
        } else {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let mut dec = pil_proto::Decoder::new();
    while bridge.phase() != machine::Phase::Ready {
        if rt::monotonic_ns() - start > timeout_ns {
            return Err(late("no hello"));
        }
        serial.wait_readable(1_000_000);
        let frames = serial
            .read()
            .ok_or((3, "warm-up: QEMU closed the link".to_string()))?;
        for b in frames.into_iter().flatten() {
            if let Some(r) = dec.push(b) {
                if let Some(Out::Fatal(f)) = bridge.on_frame(r, rt::monotonic_ns()) {
                    return Err((4, f.to_string()));
                }
            }
        }
    }
    let (x0, x1) = (scenario.run.initial_state, scenario.run.target);
    for i in 0..frames {
        let w = f64::from(i) / f64::from(frames.max(2) - 1);
        let seq = u32::MAX - i;
        let f = Frame::Sensor(SensorFrame {
            seq,
            time_ns: 0,
            state: std::array::from_fn(|j| (x0[j] + w * (x1[j] - x0[j])) as f32),
            contact_flags: 3,
        });
        if !serial.send_clean(&f) {
            return Err((3, "warm-up: writing to QEMU failed".to_string()));
        }
        let mut answered = false;
        while !answered {
            if rt::monotonic_ns() - start > timeout_ns {
                return Err(late("no answer"));
            }
            serial.wait_readable(1_000_000);
            let frames = serial
                .read()
                .ok_or((3, "warm-up: QEMU closed the link".to_string()))?;
            for b in frames.into_iter().flatten() {
                if let Some(Ok(Frame::Command(c))) = dec.push(b) {
                    answered |= c.seq == seq;
                }
            }
        }
    }
    serial.bytes_from_fw = 0;
    Ok(())
}

#[derive(Serialize)]
struct PilRecord {
    scenario: String,
    mode: TimingMode,
    warm_up_frames: u32,
    samples_received: u64,
    /// Commands published to the plant (answers and holds).
    commands_sent: u64,
    protocol_version: u8,
    sensor_frame_bytes: usize,
    command_frame_bytes: usize,
    bytes_to_firmware: u64,
    bytes_from_firmware: u64,
    sensor_frames: u64,
    answers: u64,
    stale_answers: u64,
    holds: u64,
    holds_bad_frame: u64,
    holds_timeout: u64,
    superseded: u64,
    resent: u64,
    retried: u64,
    reconnects: u64,
    hellos: u64,
    step_refused: u64,
    bridge_errors: Errors,
    firmware_errors: Errors,
    firmware_answered: Option<u32>,
    firmware_stack_bytes: Option<u32>,
    injected: Injected,
    round_trip_us: rec::Quantiles,
    wall_s: f64,
    samples_per_s: f64,
}

#[derive(Serialize)]
struct Errors {
    too_long: u16,
    cobs: u16,
    crc: u16,
    length: u16,
    kind: u16,
    version: u16,
    overrun: u16,
    total: u32,
}

impl From<pil_proto::ErrorCounts> for Errors {
    fn from(e: pil_proto::ErrorCounts) -> Self {
        Self {
            too_long: e.too_long,
            cobs: e.cobs,
            crc: e.crc,
            length: e.length,
            kind: e.kind,
            version: e.version,
            overrun: e.overrun,
            total: e.total(),
        }
    }
}

#[derive(Serialize)]
struct Injected {
    flips: u64,
    drops: u64,
    inserts: u64,
    to_firmware: u64,
    from_firmware: u64,
    total: u64,
}

fn quantiles(h: &Histogram<u64>, scale: f64) -> rec::Quantiles {
    let q = |v: u64| v as f64 / scale;
    rec::Quantiles {
        p50: q(h.value_at_quantile(0.5)),
        p99: q(h.value_at_quantile(0.99)),
        p999: q(h.value_at_quantile(0.999)),
        max: q(h.max()),
        samples: h.len(),
    }
}

enum End {
    RunOver,
    Signal,
    Fatal,
}

fn main() -> ExitCode {
    let a = Args::parse();
    grasp_ipc::quiet_transport_logs();
    let scenario = match Scenario::load(&a.scenario) {
        Ok(s) => s,
        Err(e) => return fail(2, e),
    };
    if scenario.fingers() != 2 {
        return fail(
            2,
            format_args!(
                "contacts: scenario '{}' has {} contacts; the processor-in-the-loop firmware \
                 runs two fingers",
                scenario.name,
                scenario.fingers()
            ),
        );
    }
    let in_range = |v: f64| v.is_finite() && v > 0.0 && v < 1e6;
    if !in_range(a.answer_timeout_ms)
        || !in_range(a.connect_timeout_s)
        || !(0.0..=1.0).contains(&a.corrupt_rate)
    {
        return fail(
            2,
            "--answer-timeout-ms, --connect-timeout-s or --corrupt-rate out of range",
        );
    }
    let stop = match rt::termination_flag() {
        Ok(f) => f,
        Err(e) => return fail(1, format!("installing signal handlers: {e}")),
    };
    let connect_timeout_ns = (a.connect_timeout_s * 1e9) as u64;
    let warm_up_frames = match a.mode {
        TimingMode::Realtime => a.warm_up_frames,
        TimingMode::Lockstep => 0,
    };
    let mut bridge = Bridge::new(Config {
        answer_timeout_ns: (a.answer_timeout_ms * 1e6) as u64,
        design_digest: scenario.design_digest(),
    });
    let mut serial = Serial {
        path: a.serial.clone(),
        sock: None,
        partial: Vec::new(),
        version: a.version_override.unwrap_or(pil_proto::VERSION),
        inject: Injector::new(a.corrupt_rate, a.seed),
        bytes_to_fw: 0,
        bytes_from_fw: 0,
    };
    if warm_up_frames > 0 {
        if let Err((code, msg)) = warm_up(
            &mut serial,
            &mut bridge,
            &scenario,
            warm_up_frames,
            connect_timeout_ns,
        ) {
            return fail(code, msg);
        }
        eprintln!("grasp-bridge: firmware warmed up ({warm_up_frames} frames answered)");
    }
    let mut link = match ControllerLink::open(&a.run_id, a.wait) {
        Ok(l) => l,
        Err(e) => return fail(3, e),
    };
    // A plant of another number of contacts is refused like one of another version.
    link.expect_count(2);
    let Ok(mut rtt) = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3) else {
        return fail(1, "histogram");
    };
    let mut lost_since = rt::monotonic_ns();
    // Arrival times of the latest samples, by sequence number (the round trip of an answer is
    // measured from its own sample's arrival).
    let mut arrivals: std::collections::VecDeque<(u64, u64)> = std::collections::VecDeque::new();
    let mut samples_received = 0u64;
    let mut commands_sent = 0u64;
    let start = rt::monotonic_ns();
    let mut first_sample: Option<u64> = None;
    let mut status_counts = rec::StatusCounts::default();
    let mut sources = [0u64; 7];
    let mut limited = 0u64;
    let mut send_errors = 0u64;

    let end = 'run: loop {
        if stop.load(Ordering::Relaxed) {
            break End::Signal;
        }
        let now = rt::monotonic_ns();
        let mut outs: Vec<Out> = Vec::new();
        if serial.sock.is_none() {
            if serial.connect() {
                bridge.on_connected();
                eprintln!("grasp-bridge: connected to {}", a.serial.display());
            } else if now.saturating_sub(lost_since) > connect_timeout_ns {
                return fail(
                    3,
                    format!(
                        "no QEMU on {} for {} s",
                        a.serial.display(),
                        a.connect_timeout_s
                    ),
                );
            } else {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        // The plant: wait for a sample when none is pending, else just look.
        let got = if bridge.waiting() {
            // The answer is due: wait on the socket (busy-poll: spin), looking at the plant
            // every 100 us (in real time a new sample supersedes the pending one).
            if a.wait == WaitMode::Event {
                serial.wait_readable(100_000);
            }
            link.try_recv()
        } else {
            link.recv_timeout(Duration::from_millis(1))
        };
        match got {
            Ok(Some(s)) if s.is_end_of_run() => break End::RunOver,
            Ok(Some(s)) => {
                let t = rt::monotonic_ns();
                first_sample.get_or_insert(t);
                samples_received += 1;
                if arrivals.len() == 8 {
                    arrivals.pop_front();
                }
                arrivals.push_back((s.seq, t));
                outs.extend(bridge.on_sensor(s, t));
            }
            Ok(None) => {}
            Err(LinkError::PeerGone) => break End::RunOver,
            Err(LinkError::Decode(e)) => {
                eprintln!("grasp-bridge: refusing a plant sample: {e}");
                // Another version or finger count, or a plant that fills what its count leaves
                // unused: refused altogether (as rt-loop does).
                if matches!(
                    e,
                    grasp_ipc::DecodeError::VersionMismatch { .. }
                        | grasp_ipc::DecodeError::BadCount { .. }
                        | grasp_ipc::DecodeError::CountMismatch { .. }
                        | grasp_ipc::DecodeError::UnusedNotZero { .. }
                ) {
                    return fail(4, e);
                }
            }
            Err(e) => return fail(3, e),
        }
        // The firmware.
        if serial.sock.is_some() {
            match serial.read() {
                Some(frames) => {
                    let t = rt::monotonic_ns();
                    let mut dec = pil_proto::Decoder::new();
                    for f in frames {
                        for b in f {
                            if let Some(r) = dec.push(b) {
                                outs.extend(bridge.on_frame(r, t));
                            }
                        }
                    }
                }
                None => {
                    eprintln!("grasp-bridge: QEMU closed the serial link; waiting for a new one");
                    serial.sock = None;
                    bridge.on_disconnected();
                    lost_since = rt::monotonic_ns();
                }
            }
        }
        outs.extend(bridge.on_tick(rt::monotonic_ns()));
        for o in outs {
            match o {
                Out::ToFirmware(f) => {
                    if !serial.send(&f) {
                        // Noticed on the next read.
                    }
                }
                Out::ToPlant(c) => {
                    let t = rt::monotonic_ns();
                    if c.flags == 0 {
                        if let Some(&(_, s)) = arrivals.iter().find(|(q, _)| *q == c.seq) {
                            let _ = rtt.record(t.saturating_sub(s).max(1));
                        }
                        match c.grip_status {
                            0 => status_counts.held += 1,
                            1 => status_counts.slip_risk += 1,
                            _ => status_counts.pulling += 1,
                        }
                        if let Some(v) = sources.get_mut(usize::from(c.k_source)) {
                            *v += 1;
                        }
                        limited += u64::from(c.force_limited);
                    }
                    if link.send(c).is_err() {
                        send_errors += 1;
                    } else {
                        commands_sent += 1;
                    }
                }
                Out::Fatal(f) => {
                    eprintln!("grasp-bridge: error: {f}");
                    break 'run End::Fatal;
                }
            }
        }
    };
    let wall_s = first_sample.map_or(0.0, |t| (rt::monotonic_ns() - t) as f64 / 1e9);
    let _ = start;
    // The firmware's own counters and stack high-water mark.
    if serial.sock.is_some() && !matches!(end, End::Fatal) {
        // No corruption of the closing exchange.
        let injected = serial.inject.injected;
        serial.inject = Injector::new(0.0, 0);
        serial.inject.injected = injected;
        for _ in 0..3 {
            serial.send(&Frame::StatsRequest);
            let t0 = rt::monotonic_ns();
            while bridge.stats.is_none() && rt::monotonic_ns() - t0 < 200_000_000 {
                serial.wait_readable(1_000_000);
                let Some(frames) = serial.read() else { break };
                let mut dec = pil_proto::Decoder::new();
                for b in frames.into_iter().flatten() {
                    if let Some(r) = dec.push(b) {
                        let _ = bridge.on_frame(r, rt::monotonic_ns());
                    }
                }
            }
            if bridge.stats.is_some() {
                break;
            }
        }
    }
    let k = bridge.counters;
    let answered = k.answers.saturating_sub(k.step_refused);
    let samples_per_s = if wall_s > 0.0 {
        answered as f64 / wall_s
    } else {
        0.0
    };
    let inj = serial.inject.injected;
    let pil = PilRecord {
        scenario: scenario.name.clone(),
        mode: a.mode,
        warm_up_frames,
        samples_received,
        commands_sent,
        protocol_version: pil_proto::VERSION,
        sensor_frame_bytes: pil_proto::SENSOR_WIRE,
        command_frame_bytes: pil_proto::COMMAND_WIRE,
        bytes_to_firmware: serial.bytes_to_fw,
        bytes_from_firmware: serial.bytes_from_fw,
        sensor_frames: k.sensor_frames,
        answers: k.answers,
        stale_answers: k.stale_answers,
        holds: k.holds,
        holds_bad_frame: k.holds_bad_frame,
        holds_timeout: k.holds_timeout,
        superseded: k.superseded,
        resent: k.resent,
        retried: k.retried,
        reconnects: k.reconnects,
        hellos: k.hellos,
        step_refused: k.step_refused,
        bridge_errors: k.errors.into(),
        firmware_errors: bridge.firmware_errors.into(),
        firmware_answered: bridge.stats.map(|s| s.answered),
        firmware_stack_bytes: bridge.stats.map(|s| s.stack_bytes),
        injected: Injected {
            flips: inj.flips,
            drops: inj.drops,
            inserts: inj.inserts,
            to_firmware: inj.to_firmware,
            from_firmware: inj.from_firmware,
            total: inj.total(),
        },
        round_trip_us: quantiles(&rtt, 1e3),
        wall_s,
        samples_per_s,
    };
    if let Some(p) = &a.pil_report {
        if let Err(e) = write_json(p, &pil) {
            return fail(1, e);
        }
    }
    let policy = a.policy.unwrap_or(scenario.grip.policy);
    if let Some(p) = &a.report {
        let r = rec::RtReport {
            policy,
            gain_source: rec::GainSourceRecord::Firmware {
                table: scenario.name.clone(),
            },
            mode: a.mode,
            wait: a.wait,
            cycles: answered,
            rejected_samples: 0,
            step_errors: k.step_refused,
            status: status_counts,
            k_source: rec::KSourceCounts {
                zero: sources[0],
                crossing: sources[1],
                limit: sources[2],
                no_root: sources[3],
                least_squeeze: sources[4],
                best_effort: sources[5],
                infeasible: sources[6],
            },
            force_limited: limited,
            rejected: rec::RejectCounts::default(),
            sequence: rec::SequenceCounts::default(),
            watchdog: rec::WatchdogRecord::default(),
            plant: rec::PlantHealth::default(),
            send_errors,
            events: Vec::new(),
            events_total: 0,
            peak_rss_kb: None,
            compute_ns: rec::Quantiles::default(),
            turnaround_ns: quantiles(&rtt, 1.0),
            end: match end {
                End::Signal => rec::EndReason::Signal,
                _ => rec::EndReason::EndOfRun,
            },
            rt: rec::RtRecord::default(),
        };
        if let Err(e) = rec::write_json(p, &r) {
            return fail(1, e);
        }
    }
    eprintln!(
        "grasp-bridge: {} answers, {} holds ({} bad frames, {} timeouts), {} stale, {} reconnects; errors bridge {} firmware {}; injected {}; round trip p50 {:.1} us p99 {:.1} us max {:.1} us; {:.0} samples/s",
        k.answers, k.holds, k.holds_bad_frame, k.holds_timeout, k.stale_answers, k.reconnects,
        k.errors.total(), bridge.firmware_errors.total(), inj.total(),
        pil.round_trip_us.p50, pil.round_trip_us.p99, pil.round_trip_us.max, samples_per_s
    );
    match end {
        End::RunOver => ExitCode::SUCCESS,
        End::Signal => ExitCode::from(130),
        End::Fatal => ExitCode::from(4),
    }
}

fn write_json<T: Serialize>(p: &Path, v: &T) -> Result<(), String> {
    let s = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    std::fs::write(p, s + "\n").map_err(|e| format!("{}: {e}", p.display()))
}
