//! Checks of the command line's numbers before a run: durations in seconds are bounded, so
//! that turning them into a `Duration` (`Duration::from_secs_f64` panics on a value it cannot
//! hold) or adding them to a clock reading cannot fail.

use core::fmt;
use std::time::Duration;

/// Longest duration accepted on the command line, s (about 11.6 days).
pub const MAX_SECONDS: f64 = 1e6;

/// Whether a duration of zero is accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Zero {
    /// Zero is refused: the duration must be above 0.
    Refused,
    /// Zero is accepted (it means something, e.g. "no limit").
    Accepted,
}

/// A duration flag with a value out of range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondsError {
    /// The flag, e.g. `--peer-timeout-s`.
    pub flag: &'static str,
    /// The value given.
    pub value: f64,
    /// Whether zero would have been accepted.
    pub zero: Zero,
}

impl fmt::Display for SecondsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let low = match self.zero {
            Zero::Refused => "> 0",
            Zero::Accepted => ">= 0",
        };
        write!(
            f,
            "{} must be a number of seconds {low} and at most {MAX_SECONDS:e} (found {:?})",
            self.flag, self.value
        )
    }
}

impl core::error::Error for SecondsError {}

/// The value of the duration flag `flag`, in seconds, checked: finite, at most
/// [`MAX_SECONDS`], above 0 or (with [`Zero::Accepted`]) 0.
///
/// # Errors
/// [`SecondsError`] naming the flag.
pub fn seconds(flag: &'static str, value: f64, zero: Zero) -> Result<Duration, SecondsError> {
    let low_ok = match zero {
        Zero::Refused => value > 0.0,
        Zero::Accepted => value >= 0.0,
    };
    if value == 0.0 && low_ok {
        // -0.0 as well.
        Ok(Duration::ZERO)
    } else if value.is_finite() && low_ok && value <= MAX_SECONDS {
        Ok(Duration::from_secs_f64(value))
    } else {
        Err(SecondsError { flag, value, zero })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn durations_in_range_are_accepted() {
        let d = seconds("--peer-timeout-s", 2.5, Zero::Refused).unwrap();
        assert_eq!(d, Duration::from_millis(2500));
        for zero in [0.0, -0.0] {
            let z = seconds("--controller-loss-timeout-s", zero, Zero::Accepted).unwrap();
            assert_eq!(z, Duration::ZERO);
        }
        let max = seconds("--duration-s", MAX_SECONDS, Zero::Refused).unwrap();
        assert_eq!(max, Duration::from_secs(1_000_000));
    }

    #[test]
    fn values_that_would_panic_or_overflow_are_refused_naming_the_flag() {
        for v in [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            1e300,
            2e6,
            -1.0,
            -0.0,
            0.0,
        ] {
            let e = seconds("--peer-timeout-s", v, Zero::Refused).unwrap_err();
            assert_eq!(e.flag, "--peer-timeout-s");
            let msg = e.to_string();
            assert!(
                msg.starts_with("--peer-timeout-s must be a number of seconds > 0"),
                "{msg}"
            );
        }
        let e = seconds("--controller-loss-timeout-s", 1e20, Zero::Accepted).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--controller-loss-timeout-s must be a number of seconds >= 0 and at most 1e6 \
             (found 1e20)"
        );
    }
}
