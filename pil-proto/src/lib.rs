//! Processor-in-the-loop framing between `grasp-bridge` (host) and the PIL firmware
//! (`grasp-fw-pil`, Cortex-M4F under QEMU): one byte stream each way over a UART.
//!
//! A frame on the wire is its body, then a CRC-16 of the body, COBS-encoded and ended by a
//! `0x00` delimiter. The body starts with the protocol [`VERSION`] and a [`Kind`] byte; every
//! field is little-endian. The layout is documented in `firmware/PIL.md`.
//!
//! The receiver ([`Decoder`]) collects bytes up to the next delimiter into a fixed buffer,
//! then decodes COBS, checks the CRC, the version, the kind and the length, in that order, so
//! that a corrupted frame is reported as corrupted (never as another version) and is never
//! half-used: a frame either decodes whole or yields one [`FrameError`]. After any error it
//! resynchronises at the next delimiter. No allocation, no panic on any byte sequence (fuzzed:
//! `fuzz/fuzz_targets/pil_decode.rs`).
//!
//! Floats travel as `f32`: the firmware computes in `f32` and must not link double-precision
//! routines; the bridge converts.
#![cfg_attr(not(test), no_std)]

use crc::{Crc, CRC_16_IBM_SDLC};

/// Protocol version spoken by this build. Bump it when a layout or a meaning changes.
pub const VERSION: u8 = 1;

/// The CRC: CRC-16/X-25 (`CRC_16_IBM_SDLC`, as MAVLink), over the body.
pub const CRC: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_SDLC);

/// Bytes of the common header: version, kind.
pub const HEADER_BYTES: usize = 2;
/// Bytes of the CRC after the body.
pub const CRC_BYTES: usize = 2;

/// Body bytes of a [`SensorFrame`] (header included).
pub const SENSOR_BODY: usize = HEADER_BYTES + 4 + 8 + 6 * 4 + 4;
/// Body bytes of a [`CommandFrame`] (header included).
pub const COMMAND_BODY: usize = HEADER_BYTES + 4 + 8 + 13 * 4 + 4 + ErrorCounts::BYTES;
/// Body bytes of a [`Hello`] frame.
pub const HELLO_BODY: usize = HEADER_BYTES + 8 + 4;
/// Body bytes of a [`Frame::Refuse`] frame.
pub const REFUSE_BODY: usize = HEADER_BYTES + 1;
/// Body bytes of a [`Frame::StatsRequest`] frame.
pub const STATS_REQUEST_BODY: usize = HEADER_BYTES;
/// Body bytes of a [`Stats`] frame.
pub const STATS_BODY: usize = HEADER_BYTES + 4 + 4 + ErrorCounts::BYTES;

/// Largest body of any kind.
pub const MAX_BODY: usize = COMMAND_BODY;
/// Largest encoded frame on the wire: COBS of body + CRC, plus the delimiter.
pub const MAX_WIRE: usize = cobs_max(MAX_BODY + CRC_BYTES) + 1;

/// Wire bytes of a sensor frame (fixed: COBS adds one byte for frames this short).
pub const SENSOR_WIRE: usize = cobs_max(SENSOR_BODY + CRC_BYTES) + 1;
/// Wire bytes of a command frame.
pub const COMMAND_WIRE: usize = cobs_max(COMMAND_BODY + CRC_BYTES) + 1;

/// COBS's worst-case encoded length of `n` bytes.
pub const fn cobs_max(n: usize) -> usize {
    n + n / 254 + 1
}

/// What a frame is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Bridge to firmware: one plant measurement.
    Sensor = 1,
    /// Firmware to bridge: the answer to one sensor frame.
    Command = 2,
    /// Firmware to bridge, at boot: version and the gain table's design digest.
    Hello = 3,
    /// Firmware to bridge: a frame of another version was refused.
    Refuse = 4,
    /// Bridge to firmware: ask for [`Stats`].
    StatsRequest = 5,
    /// Firmware to bridge: error counters and stack high-water mark.
    Stats = 6,
}

impl Kind {
    fn from_u8(b: u8) -> Option<Self> {
        Some(match b {
            1 => Self::Sensor,
            2 => Self::Command,
            3 => Self::Hello,
            4 => Self::Refuse,
            5 => Self::StatsRequest,
            6 => Self::Stats,
            _ => return None,
        })
    }

    /// The body length of this kind, header included.
    pub const fn body_bytes(self) -> usize {
        match self {
            Self::Sensor => SENSOR_BODY,
            Self::Command => COMMAND_BODY,
            Self::Hello => HELLO_BODY,
            Self::Refuse => REFUSE_BODY,
            Self::StatsRequest => STATS_REQUEST_BODY,
            Self::Stats => STATS_BODY,
        }
    }
}

/// One plant measurement.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorFrame {
    /// The plant's sequence number, low 32 bits.
    pub seq: u32,
    /// The plant's time stamp of the measurement, ns.
    pub time_ns: u64,
    /// Object state x, x', y, y', phi, phi' (m, m/s, rad, rad/s).
    pub state: [f32; 6],
    /// The plant's contact flags (`grasp_ipc` bits).
    pub contact_flags: u32,
}

/// Receive errors seen by one side, by kind (wrapping counters).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ErrorCounts {
    /// Bytes past [`MAX_WIRE`] without a delimiter (the frame is dropped).
    pub too_long: u16,
    /// Not valid COBS.
    pub cobs: u16,
    /// CRC mismatch.
    pub crc: u16,
    /// Wrong length for the kind, or shorter than header + CRC.
    pub length: u16,
    /// Unknown or unexpected kind.
    pub kind: u16,
    /// Another protocol version.
    pub version: u16,
    /// Received bytes lost because the receive queue was full.
    pub overrun: u16,
}

impl ErrorCounts {
    /// Encoded size.
    pub const BYTES: usize = 14;

    /// Counts one error.
    pub fn count(&mut self, e: FrameError) {
        let c = match e {
            FrameError::TooLong => &mut self.too_long,
            FrameError::Cobs => &mut self.cobs,
            FrameError::Crc => &mut self.crc,
            FrameError::Length { .. } => &mut self.length,
            FrameError::UnknownKind { .. } | FrameError::UnexpectedKind { .. } => &mut self.kind,
            FrameError::Version { .. } => &mut self.version,
        };
        *c = c.wrapping_add(1);
    }

    /// All counters added.
    pub fn total(&self) -> u32 {
        [
            self.too_long,
            self.cobs,
            self.crc,
            self.length,
            self.kind,
            self.version,
            self.overrun,
        ]
        .iter()
        .map(|&v| u32::from(v))
        .sum()
    }

    fn put(&self, w: &mut Writer<'_>) {
        for v in [
            self.too_long,
            self.cobs,
            self.crc,
            self.length,
            self.kind,
            self.version,
            self.overrun,
        ] {
            w.u16(v);
        }
    }

    fn get(r: &mut Reader<'_>) -> Self {
        Self {
            too_long: r.u16(),
            cobs: r.u16(),
            crc: r.u16(),
            length: r.u16(),
            kind: r.u16(),
            version: r.u16(),
            overrun: r.u16(),
        }
    }
}

/// The firmware's answer to one [`SensorFrame`]: a controller step's output in `f32`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandFrame {
    /// The sequence number of the sensor frame answered.
    pub seq: u32,
    /// The time stamp of the sensor frame answered, ns.
    pub time_ns: u64,
    /// Fingertip command f1x, f1y, f2x, f2y, N.
    pub forces_n: [f32; 4],
    /// Its equilibrating part, N.
    pub equilibrating_n: [f32; 4],
    /// Internal force, N.
    pub k_n: f32,
    /// Friction angles without internal force, rad.
    pub theta_before_rad: [f32; 2],
    /// Friction angles of the command, rad.
    pub theta_rad: [f32; 2],
    /// `GripStatus as u8`.
    pub grip_status: u8,
    /// `KSource as u8`.
    pub k_source: u8,
    /// 1 when k was limited.
    pub force_limited: u8,
    /// [`STEP_REFUSED`] when the controller refused the state (the floats are zero).
    pub flags: u8,
    /// The firmware's receive errors so far.
    pub errors: ErrorCounts,
}

/// [`CommandFrame::flags`]: the controller refused the step (non-finite state or output).
pub const STEP_REFUSED: u8 = 1;

/// Sent once at boot by the firmware.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Hello {
    /// Design digest of the gain table the image was built with.
    pub design_digest: u64,
    /// Boot counter or other identification (0 today).
    pub boot: u32,
}

/// The firmware's counters, on request.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Sensor frames answered.
    pub answered: u32,
    /// Deepest stack use since boot, bytes (stack painting), or `u32::MAX` when unknown.
    pub stack_bytes: u32,
    /// Receive errors.
    pub errors: ErrorCounts,
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    /// See [`SensorFrame`].
    Sensor(SensorFrame),
    /// See [`CommandFrame`].
    Command(CommandFrame),
    /// See [`Hello`].
    Hello(Hello),
    /// The sender refused a frame of version `found` (its own version is [`VERSION`]).
    Refuse {
        /// The version found in the refused frame.
        found: u8,
    },
    /// Ask for [`Stats`].
    StatsRequest,
    /// See [`Stats`].
    Stats(Stats),
}

impl Frame {
    /// The kind byte.
    pub const fn kind(&self) -> Kind {
        match self {
            Self::Sensor(_) => Kind::Sensor,
            Self::Command(_) => Kind::Command,
            Self::Hello(_) => Kind::Hello,
            Self::Refuse { .. } => Kind::Refuse,
            Self::StatsRequest => Kind::StatsRequest,
            Self::Stats(_) => Kind::Stats,
        }
    }
}

/// Why received bytes did not make a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// More than [`MAX_WIRE`] bytes without a delimiter.
    TooLong,
    /// Not valid COBS.
    Cobs,
    /// The CRC does not match.
    Crc,
    /// The body is not the length of its kind.
    Length {
        /// Kind byte (0 when the frame was too short to have one).
        kind: u8,
        /// Body bytes found.
        found: usize,
    },
    /// The kind byte is not a [`Kind`].
    UnknownKind {
        /// The byte.
        kind: u8,
    },
    /// A valid frame of a kind this side does not take (e.g. a command sent to the firmware).
    UnexpectedKind {
        /// The kind.
        kind: u8,
    },
    /// Another protocol version: refused.
    Version {
        /// This build's version ([`VERSION`]).
        expected: u8,
        /// The version in the frame.
        found: u8,
    },
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::TooLong => write!(f, "frame longer than {MAX_WIRE} bytes"),
            Self::Cobs => write!(f, "bad COBS encoding"),
            Self::Crc => write!(f, "CRC mismatch"),
            Self::Length { kind, found } => {
                write!(f, "frame of kind {kind} with a {found}-byte body")
            }
            Self::UnknownKind { kind } => write!(f, "unknown frame kind {kind}"),
            Self::UnexpectedKind { kind } => write!(f, "unexpected frame kind {kind}"),
            Self::Version { expected, found } => write!(
                f,
                "PIL protocol version mismatch: this side speaks version {expected}, the frame is version {found}"
            ),
        }
    }
}

impl core::error::Error for FrameError {}

struct Writer<'a> {
    buf: &'a mut [u8; MAX_BODY + CRC_BYTES],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            if let Some(slot) = self.buf.get_mut(self.at) {
                *slot = x;
            }
            self.at += 1;
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.u32(x.to_bits());
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.buf.get(self.at + i).copied().unwrap_or(0);
        }
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32s<const N: usize>(&mut self) -> [f32; N] {
        let mut out = [0f32; N];
        for o in &mut out {
            *o = f32::from_bits(self.u32());
        }
        out
    }
}

/// Encodes `frame` with version `version` (normally [`VERSION`]; another only to test the
/// refusal) into `out`: body, CRC, COBS, delimiter. Returns the bytes written.
pub fn encode_with_version(frame: &Frame, version: u8, out: &mut [u8; MAX_WIRE]) -> usize {
    let mut body = [0u8; MAX_BODY + CRC_BYTES];
    let mut w = Writer {
        buf: &mut body,
        at: 0,
    };
    w.u8(version);
    w.u8(frame.kind() as u8);
    match frame {
        Frame::Sensor(s) => {
            w.u32(s.seq);
            w.u64(s.time_ns);
            w.f32s(&s.state);
            w.u32(s.contact_flags);
        }
        Frame::Command(c) => {
            w.u32(c.seq);
            w.u64(c.time_ns);
            w.f32s(&c.forces_n);
            w.f32s(&c.equilibrating_n);
            w.f32s(&[c.k_n]);
            w.f32s(&c.theta_before_rad);
            w.f32s(&c.theta_rad);
            w.bytes(&[c.grip_status, c.k_source, c.force_limited, c.flags]);
            c.errors.put(&mut w);
        }
        Frame::Hello(h) => {
            w.u64(h.design_digest);
            w.u32(h.boot);
        }
        Frame::Refuse { found } => w.u8(*found),
        Frame::StatsRequest => {}
        Frame::Stats(s) => {
            w.u32(s.answered);
            w.u32(s.stack_bytes);
            s.errors.put(&mut w);
        }
    }
    let n = w.at.min(MAX_BODY);
    let crc = CRC.checksum(body.get(..n).unwrap_or(&[]));
    let [lo, hi] = crc.to_le_bytes();
    if let Some(s) = body.get_mut(n..n + 2) {
        s.copy_from_slice(&[lo, hi]);
    }
    let src = body.get(..n + CRC_BYTES).unwrap_or(&[]);
    let len = match out.get_mut(..MAX_WIRE - 1) {
        Some(dst) => cobs::try_encode(src, dst).unwrap_or(0),
        None => 0,
    };
    if let Some(d) = out.get_mut(len) {
        *d = 0;
    }
    len + 1
}

/// Encodes `frame` with [`VERSION`]; see [`encode_with_version`].
pub fn encode(frame: &Frame, out: &mut [u8; MAX_WIRE]) -> usize {
    encode_with_version(frame, VERSION, out)
}

/// Decodes one frame's bytes (COBS-encoded, without the delimiter). A 0x00 byte (a delimiter)
/// inside is a COBS error: only the canonical encoding of a frame is accepted.
pub fn decode(wire: &[u8]) -> Result<Frame, FrameError> {
    if wire.len() > MAX_WIRE - 1 {
        return Err(FrameError::TooLong);
    }
    // A plain loop: `contains` brings a word-at-a-time search, 500 bytes of flash.
    for &b in wire {
        if b == 0 {
            return Err(FrameError::Cobs);
        }
    }
    let mut raw = [0u8; MAX_WIRE];
    let n = cobs::decode(wire, &mut raw).map_err(|_| FrameError::Cobs)?;
    let raw = raw.get(..n).ok_or(FrameError::Cobs)?;
    if n < HEADER_BYTES + CRC_BYTES {
        return Err(FrameError::Length {
            kind: 0,
            found: n.saturating_sub(CRC_BYTES),
        });
    }
    let (body, crc) = raw.split_at(n - CRC_BYTES);
    let want = u16::from_le_bytes([crc[0], crc[1]]);
    if CRC.checksum(body) != want {
        return Err(FrameError::Crc);
    }
    let (version, kind) = (body[0], body[1]);
    if version != VERSION {
        return Err(FrameError::Version {
            expected: VERSION,
            found: version,
        });
    }
    let k = Kind::from_u8(kind).ok_or(FrameError::UnknownKind { kind })?;
    if body.len() != k.body_bytes() {
        return Err(FrameError::Length {
            kind,
            found: body.len(),
        });
    }
    let mut r = Reader {
        buf: body,
        at: HEADER_BYTES,
    };
    Ok(match k {
        Kind::Sensor => Frame::Sensor(SensorFrame {
            seq: r.u32(),
            time_ns: r.u64(),
            state: r.f32s(),
            contact_flags: r.u32(),
        }),
        Kind::Command => {
            let seq = r.u32();
            let time_ns = r.u64();
            let forces_n = r.f32s();
            let equilibrating_n = r.f32s();
            let [k_n] = r.f32s();
            let theta_before_rad = r.f32s();
            let theta_rad = r.f32s();
            Frame::Command(CommandFrame {
                seq,
                time_ns,
                forces_n,
                equilibrating_n,
                k_n,
                theta_before_rad,
                theta_rad,
                grip_status: r.u8(),
                k_source: r.u8(),
                force_limited: r.u8(),
                flags: r.u8(),
                errors: ErrorCounts::get(&mut r),
            })
        }
        Kind::Hello => Frame::Hello(Hello {
            design_digest: r.u64(),
            boot: r.u32(),
        }),
        Kind::Refuse => Frame::Refuse { found: r.u8() },
        Kind::StatsRequest => Frame::StatsRequest,
        Kind::Stats => Frame::Stats(Stats {
            answered: r.u32(),
            stack_bytes: r.u32(),
            errors: ErrorCounts::get(&mut r),
        }),
    })
}

/// Byte-at-a-time receiver: collects bytes up to a delimiter, then [`decode`]s them.
#[derive(Clone, Debug)]
pub struct Decoder {
    buf: [u8; MAX_WIRE],
    len: usize,
    overflow: bool,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty receiver.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_WIRE],
            len: 0,
            overflow: false,
        }
    }

    /// Takes one byte; at a delimiter returns the frame or the error (empty frames, i.e. two
    /// delimiters in a row, are skipped).
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, FrameError>> {
        if byte != 0 {
            match self.buf.get_mut(self.len) {
                Some(slot) if self.len < MAX_WIRE - 1 => {
                    *slot = byte;
                    self.len += 1;
                }
                _ => self.overflow = true,
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            return Some(Err(FrameError::TooLong));
        }
        if len == 0 {
            return None;
        }
        Some(decode(self.buf.get(..len).unwrap_or(&[])))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn wire(f: &Frame) -> ([u8; MAX_WIRE], usize) {
        let mut out = [0u8; MAX_WIRE];
        let n = encode(f, &mut out);
        (out, n)
    }

    fn feed(d: &mut Decoder, bytes: &[u8]) -> Vec<Result<Frame, FrameError>> {
        bytes.iter().filter_map(|&b| d.push(b)).collect()
    }

    fn command() -> Frame {
        Frame::Command(CommandFrame {
            seq: 7,
            time_ns: 7_000_000,
            forces_n: [1.0, -2.0, 3.5, 0.25],
            equilibrating_n: [0.5; 4],
            k_n: 1.25,
            theta_before_rad: [0.1, 0.2],
            theta_rad: [0.3, -0.4],
            grip_status: 1,
            k_source: 4,
            force_limited: 0,
            flags: 0,
            errors: ErrorCounts {
                crc: 3,
                ..ErrorCounts::default()
            },
        })
    }

    #[test]
    fn every_kind_round_trips_with_its_stated_wire_size() {
        let sensor = Frame::Sensor(SensorFrame {
            seq: u32::MAX,
            time_ns: u64::MAX - 1,
            state: [0.0, -0.0, 1e-30, f32::MAX, 0.3345, -1.0],
            contact_flags: 3,
        });
        for f in [
            sensor,
            command(),
            Frame::Hello(Hello {
                design_digest: 0x5deb_782a_80dd_189b,
                boot: 0,
            }),
            Frame::Refuse { found: 9 },
            Frame::StatsRequest,
            Frame::Stats(Stats::default()),
        ] {
            let (w, n) = wire(&f);
            assert_eq!(w[n - 1], 0);
            assert!(w[..n - 1].iter().all(|&b| b != 0));
            assert_eq!(decode(&w[..n - 1]), Ok(f));
        }
        assert_eq!(wire(&sensor).1, SENSOR_WIRE);
        assert_eq!(wire(&command()).1, COMMAND_WIRE);
        assert_eq!((SENSOR_WIRE, COMMAND_WIRE), (46, 88));
    }

    #[test]
    fn a_flipped_bit_is_a_crc_or_framing_error_and_the_next_frame_decodes() {
        let (w, n) = wire(&command());
        for bit in 0..(n - 1) * 8 {
            let mut bad = w;
            bad[bit / 8] ^= 1 << (bit % 8);
            let mut sut = Decoder::new();
            let mut got = feed(&mut sut, &bad[..n]);
            assert!(!got.is_empty(), "bit {bit}");
            assert!(got.iter().all(|r| r.is_err()), "bit {bit}: {got:?}");
            got = feed(&mut sut, &w[..n]);
            assert_eq!(got, vec![Ok(command())], "bit {bit}");
        }
    }

    #[test]
    fn another_version_is_refused_naming_both_versions() {
        let mut out = [0u8; MAX_WIRE];
        let n = encode_with_version(&Frame::StatsRequest, 2, &mut out);
        let e = decode(&out[..n - 1]).unwrap_err();
        assert_eq!(
            e,
            FrameError::Version {
                expected: 1,
                found: 2
            }
        );
        assert_eq!(
            e.to_string(),
            "PIL protocol version mismatch: this side speaks version 1, the frame is version 2"
        );
    }

    #[test]
    fn a_delimiter_inside_the_bytes_of_a_frame_is_a_cobs_error() {
        let (w, n) = wire(&Frame::Refuse { found: 135 });
        let mut bad = vec![0u8];
        bad.extend_from_slice(&w[..n - 1]);
        assert_eq!(decode(&bad), Err(FrameError::Cobs));
        bad.rotate_left(1);
        assert_eq!(decode(&bad), Err(FrameError::Cobs));
        assert_eq!(decode(&w[..n - 1]), Ok(Frame::Refuse { found: 135 }));
    }

    #[test]
    fn an_endless_frame_is_dropped_and_counted_once() {
        let mut sut = Decoder::new();
        let got = feed(&mut sut, &[0x55; 3 * MAX_WIRE]);
        assert!(got.is_empty());
        assert_eq!(sut.push(0), Some(Err(FrameError::TooLong)));
        let (w, n) = wire(&command());
        assert_eq!(feed(&mut sut, &w[..n]), vec![Ok(command())]);
    }
}
