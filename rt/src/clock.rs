//! Absolute-deadline sleep on CLOCK_MONOTONIC, in integer nanoseconds (the clock of
//! [`crate::monotonic_ns`]).
//!
//! A loop that sleeps *until* `t0 + i T` rather than *for* `T` does not drift: a late wake-up
//! shortens the next sleep instead of pushing every later deadline back.
#![allow(unsafe_code)] // clock_nanosleep, with its safety argument below.

/// Nanoseconds in a second.
const NS_PER_S: u64 = 1_000_000_000;

/// Sleeps until CLOCK_MONOTONIC reads `deadline_ns` (`clock_nanosleep` with `TIMER_ABSTIME`).
/// Returns at once when the deadline has passed. A signal does not cut the sleep short: the
/// sleep is resumed with the same absolute deadline (a caller that must react to a signal
/// checks its flag after the return; the deadline bounds the delay).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = timespec_of(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec that lives across the call; the remaining-time
        // pointer may be null with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// `deadline_ns` as a timespec (seconds saturated at `time_t::MAX`).
fn timespec_of(deadline_ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: libc::time_t::try_from(deadline_ns / NS_PER_S).unwrap_or(libc::time_t::MAX),
        // Below 1e9: fits every c_long.
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    }
}

/// Sleeps until CLOCK_MONOTONIC reads `deadline_ns` (`clock_nanosleep` with `TIMER_ABSTIME`:
/// an absolute deadline, so a late wake-up or a preemption never shifts the next one). Returns
/// at once when the deadline has passed, and early when a signal handler ran (EINTR), so that
/// the caller can look at its termination flag; callers re-read the clock and sleep again.
pub fn sleep_until_ns_or_signal(deadline_ns: u64) {
    let ts = timespec_of(deadline_ns);
    // SAFETY: `ts` is a valid timespec that lives across the call; the remaining-time pointer
    // may be null with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            core::ptr::null_mut(),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timespec_splits_seconds_and_nanoseconds() {
        let ts = timespec_of(12 * NS_PER_S + 345);
        assert_eq!((ts.tv_sec, ts.tv_nsec), (12, 345));
        let ts = timespec_of(u64::MAX);
        assert_eq!(ts.tv_nsec, (u64::MAX % NS_PER_S) as libc::c_long);
    }

    #[test]
    fn sleeps_until_the_deadline_and_not_before() {
        let start = crate::monotonic_ns();
        let deadline = start + 2_000_000;
        sleep_until_ns(deadline);
        assert!(crate::monotonic_ns() >= deadline);
    }

    #[test]
    fn a_past_deadline_returns_at_once() {
        let start = crate::monotonic_ns();
        sleep_until_ns(start.saturating_sub(NS_PER_S));
        // Generous: only a sleep of the magnitude of the (past) deadline would fail this.
        assert!(crate::monotonic_ns() - start < NS_PER_S / 2);
    }
}
