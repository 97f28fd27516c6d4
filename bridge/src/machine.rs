//! The bridge's decisions, as a pure state machine: every input (a sensor sample from the
//! plant, a frame or an error from the firmware, the serial link coming or going, the clock)
//! is passed in, every decision is a returned [`Out`]. No I/O here; `main.rs` is the shell.
//!
//! * A sensor sample becomes a sensor frame (`f64` to `f32`) once the firmware has said
//!   `Hello` with the scenario's design digest; until then (and while the serial link is
//!   down) it waits, so in lock-step the plant simply waits for its answer.
//! * The firmware's command frame answering the pending sample becomes the plant's command
//!   (`f32` to `f64`). An answer to another sample is stale and dropped.
//! * A missed answer (a bad frame received while waiting, or no answer within the answer
//!   timeout) is answered with a safe hold: the last command repeated, flagged
//!   `SAFE_HOLD_FLAG`, naming the pending sample. The plant applies it like an answer.
//!   Before the firmware's first answer there is no command to hold (repeating the zero
//!   command would open the grip): the sample is sent to the firmware again instead.
//! * A frame of another protocol version, a refusal from the firmware or a firmware built
//!   for another scenario ends the run ([`Fatal`]).

use grasp_ipc::{CommandSample, SensorSample, SAFE_HOLD_FLAG};
use pil_proto::{CommandFrame, ErrorCounts, Frame, FrameError, SensorFrame, Stats, STEP_REFUSED};

/// Settings.
#[derive(Clone, Copy, Debug)]
pub struct Config {
    /// A connected firmware that has not answered within this time has missed the sample, ns.
    pub answer_timeout_ns: u64,
    /// Design digest of the scenario's gain; the firmware's `Hello` must carry the same.
    pub design_digest: u64,
}

/// Why the run cannot go on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fatal {
    /// The firmware's frames are of another protocol version.
    FirmwareVersion {
        /// This bridge's version.
        bridge: u8,
        /// The firmware's.
        firmware: u8,
    },
    /// The firmware refused our frames as of another version.
    Refused {
        /// The firmware's version.
        firmware: u8,
        /// The version of the frame it refused (ours).
        sent: u8,
    },
    /// The firmware was built with the gain of another scenario (or other scenario values).
    Digest {
        /// The scenario's design digest.
        expected: u64,
        /// The firmware's.
        found: u64,
    },
}

impl core::fmt::Display for Fatal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::FirmwareVersion { bridge, firmware } => write!(
                f,
                "PIL protocol version mismatch: the firmware speaks version {firmware}, this bridge version {bridge}"
            ),
            Self::Refused { firmware, sent } => write!(
                f,
                "PIL protocol version mismatch: the firmware (version {firmware}) refused a frame of version {sent} from this bridge"
            ),
            Self::Digest { expected, found } => write!(
                f,
                "the firmware's gain table has design digest {found:#018x}, the scenario's is {expected:#018x}: rebuild the firmware for this scenario"
            ),
        }
    }
}

impl std::error::Error for Fatal {}

/// A decision.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "a command (328 B) moved by value: boxing it would allocate in the loop"
)]
pub enum Out {
    /// Send this frame to the firmware.
    ToFirmware(Frame),
    /// Publish this command to the plant.
    ToPlant(CommandSample),
    /// End the run.
    Fatal(Fatal),
}

/// The serial link's state as the bridge sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// No connection to QEMU.
    Disconnected,
    /// Connected, waiting for the firmware's `Hello`.
    AwaitHello,
    /// The firmware is ready for sensor frames.
    Ready,
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sensor frames sent (resends included).
    pub sensor_frames: u64,
    /// Command frames received that answered the pending sample.
    pub answers: u64,
    /// Answers to a sample no longer pending (late after a hold, or duplicates).
    pub stale_answers: u64,
    /// Missed answers answered with a safe hold.
    pub holds: u64,
    /// Of those: a bad frame arrived instead of the answer.
    pub holds_bad_frame: u64,
    /// Of those: no answer within the answer timeout.
    pub holds_timeout: u64,
    /// Samples whose period ended without their answer: a newer sample arrived first (real
    /// time). The plant counted each of them as a late command (it publishes the next sample
    /// only after judging this one), so this is at most the plant's `late_commands`.
    pub superseded: u64,
    /// Pending samples sent again after the firmware (re)started.
    pub resent: u64,
    /// Connections to QEMU after the first.
    pub reconnects: u64,
    /// `Hello` frames received.
    pub hellos: u64,
    /// Steps the firmware's controller refused.
    pub step_refused: u64,
    /// Missed answers before the firmware's first answer: the sample was sent again.
    pub retried: u64,
    /// Receive errors on the bridge's side, by kind.
    pub errors: ErrorCounts,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    sample: SensorSample,
    sent_ns: Option<u64>,
}

/// The bridge state machine.
#[derive(Debug)]
pub struct Bridge {
    cfg: Config,
    phase: Phase,
    pending: Option<Pending>,
    last: Option<CommandSample>,
    connections: u64,
    /// The counters.
    pub counters: Counters,
    /// The firmware's error counters, as last reported (in a command or stats frame).
    pub firmware_errors: ErrorCounts,
    /// The firmware's last stats.
    pub stats: Option<Stats>,
}

/// Widens `src` into the first entries of `dst` (the rest stay zero).
fn widen(dst: &mut [f64], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = f64::from(*s);
    }
}

/// The plant's command carrying the firmware's answer to `seq` (two fingers).
pub fn command_sample(seq: u64, c: &CommandFrame) -> CommandSample {
    let mut s = CommandSample::new(seq, 2);
    widen(&mut s.forces_n, &c.forces_n);
    widen(&mut s.equilibrating_n, &c.equilibrating_n);
    s.k_n = f64::from(c.k_n);
    widen(&mut s.theta_before_rad, &c.theta_before_rad);
    widen(&mut s.theta_rad, &c.theta_rad);
    s.grip_status = c.grip_status;
    s.k_source = c.k_source;
    s.force_limited = c.force_limited;
    s
}

/// The sensor frame of a plant sample (`f64` rounded to `f32`; the sequence number's low 32
/// bits).
pub fn sensor_frame(s: &SensorSample) -> SensorFrame {
    SensorFrame {
        seq: s.seq as u32,
        time_ns: s.time_ns,
        state: s.state.map(|v| v as f32),
        contact_flags: s.contact_flags,
    }
}

impl Bridge {
    /// A bridge with no connection and nothing pending.
    pub fn new(cfg: Config) -> Self {
        Self {
            cfg,
            phase: Phase::Disconnected,
            pending: None,
            last: None,
            connections: 0,
            counters: Counters::default(),
            firmware_errors: ErrorCounts::default(),
            stats: None,
        }
    }

    /// The link state.
    #[allow(dead_code)]
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// True when a sample waits for its answer.
    pub fn waiting(&self) -> bool {
        self.pending.is_some()
    }

    /// The serial link to QEMU is up (the firmware boots and says `Hello`).
    pub fn on_connected(&mut self) {
        self.connections += 1;
        if self.connections > 1 {
            self.counters.reconnects += 1;
        }
        self.phase = Phase::AwaitHello;
    }

    /// The serial link went down (QEMU died or closed): the pending sample waits for the next
    /// firmware.
    pub fn on_disconnected(&mut self) {
        self.phase = Phase::Disconnected;
        if let Some(p) = self.pending.as_mut() {
            p.sent_ns = None;
        }
    }

    /// A sensor sample from the plant.
    pub fn on_sensor(&mut self, sample: SensorSample, now_ns: u64) -> Option<Out> {
        match self.pending {
            Some(p) if p.sent_ns.is_some() && self.phase == Phase::Ready => {
                // Real time: the sample in flight missed its period. One frame is in flight
                // at a time, and a sample that arrives meanwhile is dropped, not sent behind
                // it: frames sent behind would queue in the firmware, and a sample held back
                // until the link is free would start its exchange late, so every answer after
                // one late answer would be late too. The next sample starts on a free link.
                self.counters.superseded += 1;
                None
            }
            _ => {
                if self.pending.is_some() {
                    self.counters.superseded += 1;
                }
                self.pending = Some(Pending {
                    sample,
                    sent_ns: None,
                });
                self.send_pending(now_ns)
            }
        }
    }

    fn send_pending(&mut self, now_ns: u64) -> Option<Out> {
        if self.phase != Phase::Ready {
            return None;
        }
        let p = self.pending.as_mut()?;
        p.sent_ns = Some(now_ns);
        self.counters.sensor_frames += 1;
        Some(Out::ToFirmware(Frame::Sensor(sensor_frame(&p.sample))))
    }

    /// No command to hold yet: the pending sample goes to the firmware again.
    fn retry(&mut self, now_ns: u64) -> Option<Out> {
        self.counters.retried += 1;
        self.send_pending(now_ns)
    }

    fn hold(&mut self) -> Option<Out> {
        let p = self.pending.take()?;
        self.counters.holds += 1;
        let mut c = self
            .last
            .unwrap_or_else(|| CommandSample::new(p.sample.seq, 2));
        c.seq = p.sample.seq;
        c.flags = SAFE_HOLD_FLAG;
        c.compute_ns = 0;
        Some(Out::ToPlant(c))
    }

    /// A frame, or a receive error, from the firmware.
    pub fn on_frame(&mut self, got: Result<Frame, FrameError>, now_ns: u64) -> Option<Out> {
        let f = match got {
            Ok(f) => f,
            Err(FrameError::Version { expected, found }) => {
                self.counters
                    .errors
                    .count(FrameError::Version { expected, found });
                return Some(Out::Fatal(Fatal::FirmwareVersion {
                    bridge: expected,
                    firmware: found,
                }));
            }
            Err(e) => {
                self.counters.errors.count(e);
                let sent = self.pending.is_some_and(|p| p.sent_ns.is_some());
                if sent && self.phase == Phase::Ready {
                    if self.last.is_none() {
                        return self.retry(now_ns);
                    }
                    self.counters.holds_bad_frame += 1;
                    return self.hold();
                }
                return None;
            }
        };
        match f {
            Frame::Hello(h) => {
                self.counters.hellos += 1;
                if h.design_digest != self.cfg.design_digest {
                    return Some(Out::Fatal(Fatal::Digest {
                        expected: self.cfg.design_digest,
                        found: h.design_digest,
                    }));
                }
                self.phase = Phase::Ready;
                if self.pending.is_some() && self.counters.sensor_frames > 0 {
                    self.counters.resent += 1;
                }
                self.send_pending(now_ns)
            }
            Frame::Command(c) => {
                self.firmware_errors = c.errors;
                match self.pending {
                    Some(p) if p.sent_ns.is_some() && p.sample.seq as u32 == c.seq => {
                        self.pending = None;
                        self.counters.answers += 1;
                        if c.flags & STEP_REFUSED != 0 {
                            self.counters.step_refused += 1;
                            return self.hold();
                        }
                        let cmd = command_sample(p.sample.seq, &c);
                        self.last = Some(cmd);
                        Some(Out::ToPlant(cmd))
                    }
                    _ => {
                        self.counters.stale_answers += 1;
                        None
                    }
                }
            }
            Frame::Refuse { found } => Some(Out::Fatal(Fatal::Refused {
                firmware: pil_proto::VERSION,
                sent: found,
            })),
            Frame::Stats(s) => {
                self.firmware_errors = s.errors;
                self.stats = Some(s);
                None
            }
            Frame::Sensor(_) | Frame::StatsRequest => {
                self.counters.errors.count(FrameError::UnexpectedKind {
                    kind: f.kind() as u8,
                });
                None
            }
        }
    }

    /// The clock: a connected firmware that has not answered within the timeout missed the
    /// sample.
    pub fn on_tick(&mut self, now_ns: u64) -> Option<Out> {
        let sent = self.pending.and_then(|p| p.sent_ns)?;
        if self.phase == Phase::Ready && now_ns.saturating_sub(sent) >= self.cfg.answer_timeout_ns {
            if self.last.is_none() {
                return self.retry(now_ns);
            }
            self.counters.holds_timeout += 1;
            return self.hold();
        }
        None
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use pil_proto::Hello;

    const DIGEST: u64 = 0x1234;

    fn ready() -> Bridge {
        let mut sut = Bridge::new(Config {
            answer_timeout_ns: 1_000,
            design_digest: DIGEST,
        });
        sut.on_connected();
        assert_eq!(sut.on_frame(Ok(hello(DIGEST)), 0), None);
        sut
    }

    fn hello(d: u64) -> Frame {
        Frame::Hello(Hello {
            design_digest: d,
            boot: 0,
        })
    }

    fn sample(seq: u64) -> SensorSample {
        SensorSample::new(seq, seq * 1_000_000, [0.1; 6], 3, 2)
    }

    fn answer(seq: u32, f: f32) -> Frame {
        Frame::Command(CommandFrame {
            seq,
            forces_n: [f; 4],
            ..CommandFrame::default()
        })
    }

    #[test]
    fn a_sample_waits_for_the_hello_and_is_sent_then() {
        let mut sut = Bridge::new(Config {
            answer_timeout_ns: 1_000,
            design_digest: DIGEST,
        });
        assert_eq!(sut.on_sensor(sample(0), 0), None);
        sut.on_connected();
        assert_eq!(sut.on_tick(10_000), None);
        let out = sut.on_frame(Ok(hello(DIGEST)), 5);
        assert!(matches!(out, Some(Out::ToFirmware(Frame::Sensor(s))) if s.seq == 0));
    }

    #[test]
    fn the_answer_to_the_pending_sample_goes_to_the_plant_in_f64() {
        let mut sut = ready();
        sut.on_sensor(sample(5), 0);
        let out = sut.on_frame(Ok(answer(5, 1.5)), 10);
        let Some(Out::ToPlant(c)) = out else {
            panic!("{out:?}")
        };
        assert_eq!((c.seq, c.forces(), c.flags), (5, &[1.5; 4][..], 0));
        assert_eq!(sut.on_frame(Ok(answer(5, 1.5)), 11), None);
        assert_eq!(sut.counters.stale_answers, 1);
    }

    #[test]
    fn a_bad_frame_or_a_timeout_is_answered_with_the_last_command_held() {
        let mut sut = ready();
        sut.on_sensor(sample(1), 0);
        sut.on_frame(Ok(answer(1, 2.0)), 1);
        sut.on_sensor(sample(2), 2);
        let out = sut.on_frame(Err(FrameError::Crc), 3);
        let Some(Out::ToPlant(c)) = out else {
            panic!("{out:?}")
        };
        assert_eq!(
            (c.seq, c.forces(), c.flags),
            (2, &[2.0; 4][..], SAFE_HOLD_FLAG)
        );
        sut.on_sensor(sample(3), 4);
        assert_eq!(sut.on_tick(500), None);
        let Some(Out::ToPlant(c)) = sut.on_tick(1_004) else {
            panic!()
        };
        assert_eq!((c.seq, c.flags), (3, SAFE_HOLD_FLAG));
        assert_eq!(sut.on_frame(Ok(answer(3, 9.0)), 1_100), None);
        let k = sut.counters;
        assert_eq!(
            (k.holds, k.holds_bad_frame, k.holds_timeout, k.errors.crc),
            (2, 1, 1, 1)
        );
    }

    #[test]
    fn before_the_first_answer_a_missed_sample_is_sent_again_not_held_at_zero() {
        let mut sut = ready();
        assert!(sut.on_sensor(sample(0), 0).is_some());
        let out = sut.on_tick(1_000);
        assert!(
            matches!(out, Some(Out::ToFirmware(Frame::Sensor(s))) if s.seq == 0),
            "{out:?}"
        );
        let out = sut.on_frame(Err(FrameError::Crc), 1_500);
        assert!(matches!(out, Some(Out::ToFirmware(Frame::Sensor(s))) if s.seq == 0));
        // The late answer to the first send still answers the sample.
        let Some(Out::ToPlant(c)) = sut.on_frame(Ok(answer(0, 4.0)), 1_600) else {
            panic!()
        };
        assert_eq!((c.seq, c.forces(), c.flags), (0, &[4.0; 4][..], 0));
        assert_eq!(sut.on_frame(Ok(answer(0, 4.0)), 1_700), None);
        let k = sut.counters;
        assert_eq!(
            (k.retried, k.holds, k.sensor_frames, k.stale_answers),
            (2, 0, 3, 1)
        );
        // From then on a miss is a hold of that command.
        sut.on_sensor(sample(1), 2_000);
        let Some(Out::ToPlant(c)) = sut.on_tick(3_000) else {
            panic!()
        };
        assert_eq!(
            (c.seq, c.forces(), c.flags),
            (1, &[4.0; 4][..], SAFE_HOLD_FLAG)
        );
    }

    #[test]
    fn in_real_time_one_frame_is_in_flight_and_samples_meanwhile_are_dropped() {
        let mut sut = ready();
        assert!(sut.on_sensor(sample(1), 0).is_some());
        // Two samples arrive before the answer to 1: neither is sent.
        assert_eq!(sut.on_sensor(sample(2), 1_000), None);
        assert_eq!(sut.on_sensor(sample(3), 2_000), None);
        assert!(sut.waiting());
        // The late answer to 1 still goes to the plant (which judges it late).
        let Some(Out::ToPlant(c)) = sut.on_frame(Ok(answer(1, 1.0)), 2_500) else {
            panic!()
        };
        assert_eq!(c.seq, 1);
        assert!(!sut.waiting());
        // The next sample goes out at once, on a free link.
        let out = sut.on_sensor(sample(4), 3_000);
        assert!(
            matches!(out, Some(Out::ToFirmware(Frame::Sensor(s))) if s.seq == 4),
            "{out:?}"
        );
        let Some(Out::ToPlant(c)) = sut.on_frame(Ok(answer(4, 4.0)), 3_400) else {
            panic!()
        };
        assert_eq!(c.seq, 4);
        let k = sut.counters;
        assert_eq!(
            (k.superseded, k.sensor_frames, k.answers, k.stale_answers),
            (2, 2, 2, 0)
        );
    }

    #[test]
    fn a_restarted_firmware_gets_the_pending_sample_again() {
        let mut sut = ready();
        assert!(sut.on_sensor(sample(7), 0).is_some());
        sut.on_disconnected();
        assert_eq!(sut.on_tick(1_000_000), None);
        sut.on_connected();
        let out = sut.on_frame(Ok(hello(DIGEST)), 2_000_000);
        assert!(matches!(out, Some(Out::ToFirmware(Frame::Sensor(s))) if s.seq == 7));
        assert_eq!((sut.counters.reconnects, sut.counters.resent), (1, 1));
    }

    #[test]
    fn another_version_another_scenario_or_a_refusal_ends_the_run_naming_both() {
        let mut sut = ready();
        let out = sut.on_frame(
            Err(FrameError::Version {
                expected: 1,
                found: 3,
            }),
            0,
        );
        let Some(Out::Fatal(f)) = out else { panic!() };
        assert_eq!(
            f.to_string(),
            "PIL protocol version mismatch: the firmware speaks version 3, this bridge version 1"
        );
        let Some(Out::Fatal(f)) = sut.on_frame(Ok(Frame::Refuse { found: 2 }), 0) else {
            panic!()
        };
        assert!(
            f.to_string()
                .contains("(version 1) refused a frame of version 2"),
            "{f}"
        );
        let mut sut = Bridge::new(Config {
            answer_timeout_ns: 1,
            design_digest: DIGEST,
        });
        sut.on_connected();
        let out = sut.on_frame(Ok(hello(99)), 0);
        assert!(matches!(
            out,
            Some(Out::Fatal(Fatal::Digest {
                expected: DIGEST,
                found: 99
            }))
        ));
    }
}
