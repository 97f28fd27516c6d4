//! The byte encoding of the samples for the socket baselines.
//!
//! A hand-rolled socket loop has to serialise: each field is written little-endian at the offset
//! it has in the `#[repr(C)]` struct, so the datagrams are exactly as long as the iceoryx2
//! payloads ([`SENSOR_BYTES`] and [`COMMAND_BYTES`]).

use grasp_ipc::{CommandSample, DecodeError, Header, SensorSample, KIND_COMMAND, KIND_SENSOR};

/// Size of an encoded [`SensorSample`], bytes.
pub const SENSOR_BYTES: usize = core::mem::size_of::<SensorSample>();
/// Size of an encoded [`CommandSample`], bytes.
pub const COMMAND_BYTES: usize = core::mem::size_of::<CommandSample>();

struct Writer<'a, const N: usize> {
    buf: &'a mut [u8; N],
    at: usize,
}

impl<const N: usize> Writer<'_, N> {
    fn put(&mut self, bytes: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.at..self.at + bytes.len()) {
            dst.copy_from_slice(bytes);
        }
        self.at += bytes.len();
    }
    fn header(&mut self, h: &Header) {
        self.put(&h.magic.to_le_bytes());
        self.put(&h.version.to_le_bytes());
        self.put(&h.kind.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.put(&x.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const M: usize>(&mut self) -> [u8; M] {
        let mut out = [0u8; M];
        if let Some(src) = self.buf.get(self.at..self.at + M) {
            out.copy_from_slice(src);
        }
        self.at += M;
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
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn f64s<const M: usize>(&mut self) -> [f64; M] {
        let mut out = [0.0; M];
        for v in &mut out {
            *v = self.f64();
        }
        out
    }
    fn header(&mut self) -> Header {
        Header {
            magic: self.u32(),
            version: self.u16(),
            kind: self.u16(),
        }
    }
}

/// Encodes a sensor sample.
pub fn encode_sensor(s: &SensorSample, buf: &mut [u8; SENSOR_BYTES]) {
    let mut w = Writer { buf, at: 0 };
    w.header(&s.header);
    w.put(&s.seq.to_le_bytes());
    w.put(&s.time_ns.to_le_bytes());
    w.f64s(&s.state);
    w.put(&s.contact_flags.to_le_bytes());
    w.put(&[s.n_contacts]);
    w.put(&s._pad);
}

/// Decodes and validates a sensor sample.
pub fn decode_sensor(buf: &[u8; SENSOR_BYTES]) -> Result<SensorSample, DecodeError> {
    let mut r = Reader { buf, at: 0 };
    let header = r.header();
    header.validate(KIND_SENSOR)?;
    let s = SensorSample {
        header,
        seq: r.u64(),
        time_ns: r.u64(),
        state: r.f64s(),
        contact_flags: r.u32(),
        n_contacts: r.u8(),
        _pad: r.take(),
    };
    s.validate()?;
    Ok(s)
}

/// Encodes a command sample.
pub fn encode_command(c: &CommandSample, buf: &mut [u8; COMMAND_BYTES]) {
    let mut w = Writer { buf, at: 0 };
    w.header(&c.header);
    w.put(&c.seq.to_le_bytes());
    w.f64s(&c.forces_n);
    w.f64s(&c.equilibrating_n);
    w.f64s(&[c.k_n]);
    w.f64s(&c.theta_before_rad);
    w.f64s(&c.theta_rad);
    w.put(&[c.grip_status, c.k_source, c.force_limited, c.flags]);
    w.put(&c.compute_ns.to_le_bytes());
    w.put(&[c.n_fingers]);
    w.put(&c._pad);
}

/// Decodes and validates a command sample.
pub fn decode_command(buf: &[u8; COMMAND_BYTES]) -> Result<CommandSample, DecodeError> {
    let mut r = Reader { buf, at: 0 };
    let header = r.header();
    header.validate(KIND_COMMAND)?;
    let c = CommandSample {
        header,
        seq: r.u64(),
        forces_n: r.f64s(),
        equilibrating_n: r.f64s(),
        k_n: r.f64(),
        theta_before_rad: r.f64s(),
        theta_rad: r.f64s(),
        grip_status: r.u8(),
        k_source: r.u8(),
        force_limited: r.u8(),
        flags: r.u8(),
        compute_ns: r.u32(),
        n_fingers: r.u8(),
        _pad: r.take(),
    };
    c.validate()?;
    Ok(c)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn samples_round_trip_through_bytes() {
        let s = SensorSample::new(7, 99, [1.0, -2.0, 3.5, 0.0, 0.25, -1e-3], 3, 2);
        let mut three = SensorSample::new(8, 100, [0.5; 6], 0x1_0407, 3);
        let mut b3 = [0u8; SENSOR_BYTES];
        encode_sensor(&three, &mut b3);
        assert_eq!(decode_sensor(&b3).unwrap(), three);
        three._pad[1] = 1;
        encode_sensor(&three, &mut b3);
        assert!(decode_sensor(&b3).is_err());
        let mut b = [0u8; SENSOR_BYTES];
        encode_sensor(&s, &mut b);
        assert_eq!(decode_sensor(&b).unwrap(), s);
        let mut c = CommandSample::new(7, 3);
        c.forces_n[..6].copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        c.k_n = -0.5;
        c.theta_rad[..3].copy_from_slice(&[0.1, 0.2, 0.3]);
        c.grip_status = 1;
        c.compute_ns = 123;
        let mut b = [0u8; COMMAND_BYTES];
        encode_command(&c, &mut b);
        assert_eq!(decode_command(&b).unwrap(), c);
        assert_eq!((SENSOR_BYTES, COMMAND_BYTES), (80, 328));
    }

    #[test]
    fn a_foreign_datagram_is_refused() {
        let b = [0u8; SENSOR_BYTES];
        assert!(decode_sensor(&b).is_err());
    }
}
