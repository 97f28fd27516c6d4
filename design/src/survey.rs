//! `grasp-design survey`: how often the exact min-max is unbounded on random grasps.
//!
//! Random grasps: contact points uniform in a 0.2 m square, normals uniform in angle, equilibrating
//! forces uniform in [-5, 5] N per component, with a fixed seed; the share of each result kind is
//! printed. This is the measurement behind the default grip policy (see `grasp_core::policy`).

use grasp_core::minmax::{solve, MinMax};

/// A small deterministic generator (SplitMix64).
#[derive(Clone, Debug)]
pub struct SplitMix(u64);

impl SplitMix {
    /// A generator with this seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

/// Counts of each result kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Survey {
    /// Grasps drawn.
    pub total: u64,
    /// Finite optimum.
    pub optimal: u64,
    /// Infimum only at |k| -> infinity.
    pub unbounded: u64,
    /// No k makes both fingers push.
    pub infeasible: u64,
    /// Unbounded with a limit angle below 30 degrees: the contact line lies within 30 degrees
    /// of both normals, so the pure min-max would squeeze without end an easy grasp.
    pub unbounded_below_30deg: u64,
}

/// Draws `count` random grasps with `seed`.
pub fn run(count: u64, seed: u64) -> Survey {
    let mut rng = SplitMix::new(seed);
    let mut s = Survey::default();
    let tau = std::f64::consts::TAU;
    for _ in 0..count {
        let mut p = || [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)];
        let r = [p(), p()];
        let mut a = || {
            let t = rng.uniform(0.0, tau);
            [t.cos(), t.sin()]
        };
        let n = [a(), a()];
        let mut f = || [rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)];
        let fs = [f(), f()];
        let Ok(m) = solve(r, n, fs) else { continue };
        s.total += 1;
        match m {
            MinMax::Optimal { .. } => s.optimal += 1,
            MinMax::Unbounded {
                theta_limit_rad, ..
            } => {
                s.unbounded += 1;
                if theta_limit_rad.to_degrees() < 30.0 {
                    s.unbounded_below_30deg += 1;
                }
            }
            MinMax::Infeasible => s.infeasible += 1,
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survey_is_deterministic_and_sees_every_kind() {
        let a = run(20_000, 7);
        assert_eq!(a, run(20_000, 7));
        assert_eq!(a.total, a.optimal + a.unbounded + a.infeasible);
        assert!(
            a.optimal > 0 && a.unbounded > 0 && a.infeasible > 0,
            "{a:?}"
        );
    }
}
