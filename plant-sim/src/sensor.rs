//! Sensor model: additive Gaussian noise and quantisation of the true state.
//!
//! The random numbers come from a small self-contained generator (SplitMix64 with the
//! Box-Muller transform), so that a run is bit-for-bit reproducible from its seed on every
//! platform, with no external dependency.
//!
//! A [`SensorModel`] with zero noise and zero quantum passes the state through exactly.

use crate::dynamics::{State, STATE_LEN};
use core::fmt;

/// Noise and quantisation of the six measured state components.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorModel {
    /// Standard deviation of the additive Gaussian noise per component (units of the state);
    /// 0 means no noise.
    pub noise_std: [f64; STATE_LEN],
    /// Quantisation step per component (units of the state): the measurement is rounded to the
    /// nearest multiple; 0 means no quantisation.
    pub quantum: [f64; STATE_LEN],
}

/// Errors of the sensor configuration.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SensorError {
    /// A noise standard deviation is negative or not finite.
    InvalidNoise {
        /// Component index in the state.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A quantum is negative or not finite.
    InvalidQuantum {
        /// Component index in the state.
        index: usize,
        /// The offending value.
        value: f64,
    },
}

impl fmt::Display for SensorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidNoise { index, value } => write!(
                f,
                "noise standard deviation {index} must be finite and >= 0, got {value}"
            ),
            Self::InvalidQuantum { index, value } => {
                write!(f, "quantum {index} must be finite and >= 0, got {value}")
            }
        }
    }
}

impl std::error::Error for SensorError {}

impl SensorModel {
    /// A sensor that measures the state exactly.
    pub const EXACT: Self = Self {
        noise_std: [0.0; STATE_LEN],
        quantum: [0.0; STATE_LEN],
    };

    /// Checks that every standard deviation and quantum is finite and non-negative.
    ///
    /// # Errors
    /// The first offending component, as a [`SensorError`].
    pub fn validate(&self) -> Result<(), SensorError> {
        for (index, &value) in self.noise_std.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensorError::InvalidNoise { index, value });
            }
        }
        for (index, &value) in self.quantum.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensorError::InvalidQuantum { index, value });
            }
        }
        Ok(())
    }

    /// Measures `true_state`: adds `noise_std[i]` times a standard normal draw from `rng`, then
    /// rounds to the nearest multiple of `quantum[i]`. Components with zero noise draw nothing
    /// from `rng`; components with zero noise and zero quantum are passed through exactly.
    #[must_use]
    pub fn measure(&self, true_state: &State, rng: &mut Rng) -> State {
        let mut out = *true_state;
        for (i, v) in out.iter_mut().enumerate() {
            let std = self.noise_std[i];
            if std > 0.0 {
                *v += std * rng.standard_normal();
            }
            let q = self.quantum[i];
            if q > 0.0 {
                *v = q * (*v / q).round();
            }
        }
        out
    }
}

/// Deterministic pseudo-random generator: SplitMix64 for uniform draws, Box-Muller for normal
/// draws (the second value of each pair is kept for the next call).
#[derive(Debug, Clone, PartialEq)]
pub struct Rng {
    state: u64,
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator seeded with `seed`; equal seeds give equal sequences.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare_normal: None,
        }
    }

    /// Next uniformly distributed 64-bit value (SplitMix64).
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Next uniform value in `[0, 1)`, with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        // 2^-53: the top 53 bits of the draw become the mantissa exactly.
        const SCALE: f64 = 1.0 / 9_007_199_254_740_992.0;
        (self.next_u64() >> 11) as f64 * SCALE
    }

    /// Next standard normal value (mean 0, standard deviation 1), Box-Muller transform.
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }
}

/// A sensor model with its own seeded generator.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    model: SensorModel,
    rng: Rng,
}

impl Sensor {
    /// A sensor with `model`, its noise drawn from a generator seeded with `seed`.
    ///
    /// # Errors
    /// [`SensorError`] if the model is invalid ([`SensorModel::validate`]).
    pub fn new(model: SensorModel, seed: u64) -> Result<Self, SensorError> {
        model.validate()?;
        Ok(Self {
            model,
            rng: Rng::new(seed),
        })
    }

    /// The model in use.
    #[must_use]
    pub fn model(&self) -> &SensorModel {
        &self.model
    }

    /// Measures `true_state` (see [`SensorModel::measure`]).
    pub fn measure(&mut self, true_state: &State) -> State {
        self.model.measure(true_state, &mut self.rng)
    }
}
