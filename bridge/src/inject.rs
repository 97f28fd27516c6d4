//! Corruption of the serial bytes, for the fault tests: each frame, in either direction, is
//! corrupted with probability `rate` by one bit flip, one dropped byte or one inserted byte
//! (chosen with equal odds, at a position before its delimiter). Deterministic for a seed.

/// Frames corrupted, by kind and direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Injected {
    /// Bits flipped.
    pub flips: u64,
    /// Bytes dropped.
    pub drops: u64,
    /// Bytes inserted.
    pub inserts: u64,
    /// Of all those: in frames to the firmware.
    pub to_firmware: u64,
    /// Of all those: in frames from the firmware.
    pub from_firmware: u64,
}

impl Injected {
    /// Frames corrupted in all.
    pub fn total(&self) -> u64 {
        self.flips + self.drops + self.inserts
    }
}

/// The injector.
#[derive(Clone, Debug)]
pub struct Injector {
    rate: f64,
    state: u64,
    /// What was injected.
    pub injected: Injected,
}

impl Injector {
    /// Corrupts a frame with probability `rate` (0 to 1), random stream from `seed`.
    pub fn new(rate: f64, seed: u64) -> Self {
        Self {
            rate,
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            injected: Injected::default(),
        }
    }

    fn next(&mut self) -> u64 {
        // splitmix64
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Maybe corrupts `frame` (its bytes, delimiter last). Returns true when it did.
    pub fn corrupt(&mut self, frame: &mut Vec<u8>, to_firmware: bool) -> bool {
        if self.rate <= 0.0 || frame.len() < 2 || self.unit() >= self.rate {
            return false;
        }
        let body = frame.len() - 1;
        let at = (self.next() % body as u64) as usize;
        match self.next() % 3 {
            0 => {
                let bit = self.next() % 8;
                if let Some(b) = frame.get_mut(at) {
                    *b ^= 1 << bit;
                }
                self.injected.flips += 1;
            }
            1 => {
                frame.remove(at);
                self.injected.drops += 1;
            }
            _ => {
                let b = (self.next() % 255 + 1) as u8;
                frame.insert(at, b);
                self.injected.inserts += 1;
            }
        }
        if to_firmware {
            self.injected.to_firmware += 1;
        } else {
            self.injected.from_firmware += 1;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn corrupts_about_the_rate_and_every_corrupted_frame_fails_to_decode() {
        let mut sut = Injector::new(0.1, 7);
        let mut out = [0u8; pil_proto::MAX_WIRE];
        let n = pil_proto::encode(&pil_proto::Frame::StatsRequest, &mut out);
        let mut bad = 0;
        for _ in 0..10_000 {
            let mut f = out[..n].to_vec();
            if sut.corrupt(&mut f, true) {
                let mut d = pil_proto::Decoder::new();
                let got: Vec<_> = f.iter().filter_map(|&b| d.push(b)).collect();
                assert!(got.iter().all(|r| r.is_err()) || got.is_empty(), "{got:?}");
                bad += 1;
            }
        }
        assert_eq!(bad, sut.injected.total());
        assert!((800..1200).contains(&bad), "{bad}");
    }
}
