//! The checks of rt-loop's command line, as pure functions (tested without a process).

use std::time::Duration;

use grasp_ipc::WaitMode;

/// The longest duration a flag accepts, s (one day).
pub const MAX_SECONDS: f64 = 86_400.0;

/// Why a command line was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArgError {
    /// A duration flag is not a number in its range (NaN, infinite, negative, too long: any of
    /// them would make `Duration::from_secs_f64` panic or mean nothing).
    Seconds {
        /// The flag.
        flag: &'static str,
        /// The value given.
        value: f64,
        /// The smallest accepted value, s.
        min_s: f64,
        /// The largest accepted value, s.
        max_s: f64,
    },
    /// `--stale-after-periods` outside 1 to 100000.
    StaleAfterPeriods(u32),
    /// `--fifo` outside 0 to 99.
    FifoPriority(i32),
    /// `--fifo` given with `--wait busy-poll` and no `--cpu`: a real-time thread that spins
    /// never yields its CPU, and unpinned the scheduler may run it where the plant runs.
    SpinUnpinned {
        /// The SCHED_FIFO priority asked for.
        priority: i32,
    },
}

impl std::fmt::Display for ArgError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::Seconds {
                flag,
                value,
                min_s,
                max_s,
            } => write!(
                f,
                "{flag} {value:?}: give a number of seconds from {min_s} to {max_s}"
            ),
            Self::StaleAfterPeriods(n) => {
                write!(f, "--stale-after-periods {n}: give 1 to 100000")
            }
            Self::FifoPriority(p) => write!(
                f,
                "--fifo {p}: give a SCHED_FIFO priority from 1 to 99, or 0 for none"
            ),
            Self::SpinUnpinned { priority } => write!(
                f,
                "--fifo {priority} with --wait busy-poll needs --cpu N: a SCHED_FIFO thread that \
                 spins never yields its CPU, and unpinned it can take the plant's and starve it. \
                 Pin it (and the plant to another CPU), or use --wait event, or --fifo 0"
            ),
        }
    }
}

impl std::error::Error for ArgError {}

/// The duration a seconds flag asks for, checked to lie in `[min_s, max_s]` (finite).
pub fn seconds(
    flag: &'static str,
    value: f64,
    min_s: f64,
    max_s: f64,
) -> Result<Duration, ArgError> {
    if value.is_finite() && (min_s..=max_s).contains(&value) && max_s <= MAX_SECONDS {
        Ok(Duration::from_secs_f64(value))
    } else {
        Err(ArgError::Seconds {
            flag,
            value,
            min_s,
            max_s,
        })
    }
}

/// The SCHED_FIFO priority asked for when `--fifo` is not given.
pub const DEFAULT_FIFO_PRIORITY: i32 = 80;

/// The SCHED_FIFO priority to ask for, from `--fifo` (`None` when not given; 0: none). A
/// busy-poll (`wait`) that is not pinned (`cpu`) runs at normal priority: a real-time thread
/// that spins never yields its CPU, and unpinned the scheduler may run it where the plant runs
/// (on a 2-core machine, the plant has nowhere else to go), so without `--fifo` it is not asked
/// for (`Ok((None, true))`: say so), and `--fifo` with it is refused. Otherwise the default is
/// [`DEFAULT_FIFO_PRIORITY`].
pub fn fifo_priority(
    fifo: Option<i32>,
    wait: WaitMode,
    cpu: Option<usize>,
) -> Result<(Option<i32>, bool), ArgError> {
    let spins_unpinned = wait == WaitMode::BusyPoll && cpu.is_none();
    match fifo {
        Some(0) => Ok((None, false)),
        Some(p @ 1..=99) if spins_unpinned => Err(ArgError::SpinUnpinned { priority: p }),
        Some(p @ 1..=99) => Ok((Some(p), false)),
        Some(p) => Err(ArgError::FifoPriority(p)),
        None if spins_unpinned => Ok((None, true)),
        None => Ok((Some(DEFAULT_FIFO_PRIORITY), false)),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn seconds_out_of_range_are_refused_naming_the_flag() {
        for v in [f64::NAN, f64::INFINITY, -1.0, 1e300, MAX_SECONDS + 1.0, 0.0] {
            let e = seconds("--peer-timeout-s", v, 0.001, MAX_SECONDS).unwrap_err();
            assert!(e.to_string().starts_with("--peer-timeout-s "), "{e}");
        }
        assert_eq!(
            seconds("--x", 2.5, 0.0, MAX_SECONDS),
            Ok(Duration::from_millis(2500))
        );
        assert_eq!(seconds("--x", 0.0, 0.0, MAX_SECONDS), Ok(Duration::ZERO));
        assert_eq!(
            seconds("--x", MAX_SECONDS, 0.0, MAX_SECONDS),
            Ok(Duration::from_secs(86_400))
        );
    }

    #[test]
    fn fifo_priorities_are_0_to_99() {
        let pinned = Some(1);
        assert_eq!(
            fifo_priority(Some(0), WaitMode::BusyPoll, pinned),
            Ok((None, false))
        );
        assert_eq!(
            fifo_priority(Some(70), WaitMode::BusyPoll, pinned),
            Ok((Some(70), false))
        );
        assert_eq!(
            fifo_priority(Some(100), WaitMode::Event, None),
            Err(ArgError::FifoPriority(100))
        );
        assert_eq!(
            fifo_priority(Some(-3), WaitMode::Event, None),
            Err(ArgError::FifoPriority(-3))
        );
    }

    #[test]
    fn an_unpinned_busy_poll_runs_at_normal_priority_and_refuses_fifo() {
        assert_eq!(
            fifo_priority(None, WaitMode::BusyPoll, None),
            Ok((None, true))
        );
        assert_eq!(
            fifo_priority(Some(80), WaitMode::BusyPoll, None),
            Err(ArgError::SpinUnpinned { priority: 80 })
        );
        assert_eq!(
            fifo_priority(None, WaitMode::BusyPoll, Some(1)),
            Ok((Some(80), false))
        );
        assert_eq!(
            fifo_priority(None, WaitMode::Event, None),
            Ok((Some(80), false))
        );
        assert_eq!(
            fifo_priority(Some(0), WaitMode::BusyPoll, None),
            Ok((None, false))
        );
        let e = fifo_priority(Some(80), WaitMode::BusyPoll, None).unwrap_err();
        assert!(e.to_string().contains("--cpu"), "{e}");
    }
}
