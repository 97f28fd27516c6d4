//! The data format shared by the firmware and the host reference (`host-ref` includes this file).
//!
//! * Inputs (`data/inputs.bin`): `SAMPLES` states `[x, x', y, y', phi, phi']`, six `f32` each,
//!   little-endian, 24 bytes a sample.
//! * Outputs (`data/expected.bin`, and the firmware's `rec` lines): one record of [`WORDS`] `u32`
//!   words a sample, little-endian in the file. Words 0..13 are the `f32` bit patterns of
//!   `forces_n[0..4]`, `equilibrating_n[0..4]`, `k_n`, `theta_before_rad[0..2]`,
//!   `theta_rad[0..2]`; word 13 packs `source | status << 8 | force_limited << 16`. A refused
//!   step has zero float words and word 13 = `0xFF00_0000 | error code` (see [`encode`]).
//! * The digest of a run is FNV-1a (64-bit) over the little-endian bytes of all records in order.
//! * K fingers ([`encode_k`], the three-finger run of `src/tripod.rs`): the same layout with
//!   `3 R + 2 = 6 K + 2` words: `forces_n[0..2K]`, `equilibrating_n[0..2K]`, `k_n`,
//!   `theta_before_rad[0..K]`, `theta_rad[0..K]`, then the flags word.

use grasp_core::controller::{ControlOutput, StepError};

/// Words in one output record.
pub const WORDS: usize = 14;
/// Bytes of one input state.
pub const STATE_BYTES: usize = 24;
/// Bytes of one output record.
pub const RECORD_BYTES: usize = WORDS * 4;
/// Names of the record words, for reports.
pub const FIELDS: [&str; WORDS] = [
    "f1x",
    "f1y",
    "f2x",
    "f2y",
    "fe1x",
    "fe1y",
    "fe2x",
    "fe2y",
    "k",
    "theta1_before",
    "theta2_before",
    "theta1",
    "theta2",
    "flags",
];

/// Decodes state `i` from the little-endian input table, `None` past its end.
pub fn state(table: &[u8], i: usize) -> Option<[f32; 6]> {
    let start = i.checked_mul(STATE_BYTES)?;
    let bytes = table.get(start..start.checked_add(STATE_BYTES)?)?;
    let mut out = [0.0f32; 6];
    for (v, chunk) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        let mut w = [0u8; 4];
        w.copy_from_slice(chunk);
        *v = f32::from_le_bytes(w);
    }
    Some(out)
}

/// The record of one two-finger step's result.
pub fn encode(result: &Result<ControlOutput<f32>, StepError>) -> [u32; WORDS] {
    encode_k(result)
}

/// Words in the record of a three-finger step ([`encode_k`]).
pub const WORDS_3: usize = 20;

/// The record of one K-finger step's result: `W = 3 R + 2` words (checked at compile time).
pub fn encode_k<const K: usize, const R: usize, const W: usize>(
    result: &Result<ControlOutput<f32, K, R>, StepError>,
) -> [u32; W] {
    const { assert!(R == 2 * K && W == 3 * R + 2, "W must be 3R + 2 = 6K + 2") };
    let mut w = [0u32; W];
    match result {
        Ok(o) => {
            let floats = o
                .forces_n
                .iter()
                .chain(o.equilibrating_n.iter())
                .chain(core::iter::once(&o.k_n))
                .chain(o.theta_before_rad.iter())
                .chain(o.theta_rad.iter());
            for (dst, v) in w.iter_mut().zip(floats) {
                *dst = v.to_bits();
            }
            w[W - 1] = u32::from(o.source as u8)
                | u32::from(o.status as u8) << 8
                | u32::from(o.force_limited) << 16;
        }
        Err(e) => {
            let code = match e {
                StepError::NonFiniteState { index } => 0x10 | (*index as u32 & 0x0f),
                StepError::NonFiniteOutput => 0x20,
                StepError::Distribution(_) => 0x30,
            };
            w[W - 1] = 0xFF00_0000 | code;
        }
    }
    w
}

/// FNV-1a, 64-bit.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a64(u64);

impl Default for Fnv1a64 {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a64 {
    /// The offset basis.
    pub const fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    /// Hashes bytes.
    pub fn bytes(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Hashes a record as its little-endian bytes.
    pub fn record(&mut self, words: &[u32]) {
        for w in words {
            self.bytes(&w.to_le_bytes());
        }
    }

    /// The digest so far.
    pub const fn finish(&self) -> u64 {
        self.0
    }
}
