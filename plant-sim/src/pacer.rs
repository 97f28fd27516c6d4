//! When each period begins, and how long its sample's answer is waited for: lock-step and real
//! time behind one trait, [`Pacer`].
//!
//! * [`Lockstep`]: no wall clock. A period begins when the previous one has ended, and the
//!   answer to every sample the controller can answer is waited for (up to the peer timeout):
//!   the controller's answers pace the run, so two runs are identical bit for bit.
//! * [`RealTime`]: period `i` begins at the absolute deadline `t0 + i T` on CLOCK_MONOTONIC,
//!   in integer nanoseconds. The pacer sleeps (`clock_nanosleep` with `TIMER_ABSTIME`) until
//!   [`SPIN_NS`] before the deadline when more than [`SLEEP_MIN_NS`] are left, then spins on
//!   the clock up to the deadline: the sleep gives the CPU away, the spin takes the kernel's
//!   wake-up latency out. A late period does not move the later deadlines. The answer to the
//!   sample of period `i` is waited for until the deadline of period `i + 1`. The first
//!   answered sample is a start handshake: its answer is waited for up to the peer timeout,
//!   then the clock restarts (`t0` is the time of that answer), so that a controller that
//!   takes a few periods to come up does not leave the object without a command for them.
//!
//! The real-time pacer reads and sleeps on a [`Clock`], so its arithmetic is tested here
//! without sleeping.

/// Real time: the first period's deadline is this long after the pacer is made, ns.
pub const START_DELAY_NS: u64 = 5_000_000;

/// Real time: sleep only when more than this is left to the deadline, ns.
pub const SLEEP_MIN_NS: u64 = 200_000;

/// Real time: wake up this long before the deadline and spin the rest, ns.
pub const SPIN_NS: u64 = 150_000;

/// How a period began.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PeriodStart {
    /// How long after its deadline the period began, ns.
    pub late_ns: u64,
    /// It began a whole period or more after its deadline.
    pub missed: bool,
}

/// How long the answer to a period's sample is waited for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnswerWait {
    /// Not at all: the controller cannot answer this sample (it was not sent, or cannot be
    /// decoded); the period passes with the previous command held (lock-step).
    Skip,
    /// Until this CLOCK_MONOTONIC time, ns; without an answer by then the period goes on with
    /// the previous command held (real time).
    Until(u64),
    /// Up to the peer timeout; no answer by then ends the run. `handshake`: the real-time start
    /// handshake (a refused answer does not count, and the clock restarts with the answer).
    Required {
        /// The real-time start handshake.
        handshake: bool,
    },
}

/// Paces the periods of a run.
pub trait Pacer {
    /// Waits until period `seq` may begin. `None`: no deadline (lock-step).
    fn wait_for_period(&mut self, seq: u64) -> Option<PeriodStart>;

    /// How long the answer to period `seq`'s sample is waited for; `answerable`: the sample
    /// went out now and can be decoded.
    fn answer_wait(&self, seq: u64, answerable: bool) -> AnswerWait;

    /// The start handshake was answered at `now_ns`: period 0 begins then, and the later
    /// deadlines follow from it.
    fn restart(&mut self, now_ns: u64);
}

/// Lock-step: no wall clock.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lockstep;

impl Pacer for Lockstep {
    fn wait_for_period(&mut self, _seq: u64) -> Option<PeriodStart> {
        None
    }

    fn answer_wait(&self, _seq: u64, answerable: bool) -> AnswerWait {
        if answerable {
            AnswerWait::Required { handshake: false }
        } else {
            AnswerWait::Skip
        }
    }

    fn restart(&mut self, _now_ns: u64) {}
}

/// A monotonic clock that can sleep until a time on itself.
pub trait Clock {
    /// Now, ns.
    fn now_ns(&mut self) -> u64;
    /// Sleeps until the clock reads `deadline_ns` (returns at once when it has passed).
    fn sleep_until_ns(&mut self, deadline_ns: u64);
}

/// CLOCK_MONOTONIC, the clock of the event logs and the sample time stamps.
#[derive(Clone, Copy, Debug, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&mut self) -> u64 {
        grasp_rt::monotonic_ns()
    }

    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        grasp_rt::clock::sleep_until_ns(deadline_ns);
    }
}

/// Real time: absolute deadlines `t0 + i T` (see the module documentation).
#[derive(Clone, Debug)]
pub struct RealTime<C: Clock> {
    clock: C,
    t0_ns: u64,
    period_ns: u64,
}

impl<C: Clock> RealTime<C> {
    /// A pacer with period `period_ns` whose first deadline is [`START_DELAY_NS`] from now.
    pub fn new(mut clock: C, period_ns: u64) -> Self {
        let t0_ns = clock.now_ns().saturating_add(START_DELAY_NS);
        Self {
            clock,
            t0_ns,
            period_ns,
        }
    }

    /// The deadline of period `seq`, CLOCK_MONOTONIC ns.
    pub fn deadline_ns(&self, seq: u64) -> u64 {
        self.t0_ns
            .saturating_add(seq.saturating_mul(self.period_ns))
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }
}

impl<C: Clock> Pacer for RealTime<C> {
    fn wait_for_period(&mut self, seq: u64) -> Option<PeriodStart> {
        let deadline = self.deadline_ns(seq);
        let now = self.clock.now_ns();
        if deadline > now {
            if deadline - now > SLEEP_MIN_NS {
                self.clock.sleep_until_ns(deadline - SPIN_NS);
            }
            while self.clock.now_ns() < deadline {
                std::hint::spin_loop();
            }
        }
        let late_ns = self.clock.now_ns().saturating_sub(deadline);
        Some(PeriodStart {
            late_ns,
            missed: late_ns >= self.period_ns,
        })
    }

    fn answer_wait(&self, seq: u64, answerable: bool) -> AnswerWait {
        if seq == 0 && answerable {
            AnswerWait::Required { handshake: true }
        } else {
            AnswerWait::Until(self.deadline_ns(seq.saturating_add(1)))
        }
    }

    fn restart(&mut self, now_ns: u64) {
        self.t0_ns = now_ns;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const T: u64 = 1_000_000;

    /// A clock that advances `tick_ns` at every read and wakes up `wake_late_ns` after the time
    /// asked for; it keeps the times it was asked to sleep until.
    #[derive(Default)]
    struct FakeClock {
        now: u64,
        tick_ns: u64,
        wake_late_ns: u64,
        sleeps: Vec<u64>,
    }

    impl Clock for FakeClock {
        fn now_ns(&mut self) -> u64 {
            self.now += self.tick_ns;
            self.now
        }
        fn sleep_until_ns(&mut self, deadline_ns: u64) {
            self.sleeps.push(deadline_ns);
            self.now = self.now.max(deadline_ns + self.wake_late_ns);
        }
    }

    fn clock_at(now: u64) -> FakeClock {
        FakeClock {
            now,
            tick_ns: 100,
            ..FakeClock::default()
        }
    }

    #[test]
    fn the_first_deadline_is_the_start_delay_from_now() {
        let sut = RealTime::new(clock_at(1_000), T);
        assert_eq!(sut.deadline_ns(0), 1_100 + START_DELAY_NS);
        assert_eq!(sut.deadline_ns(3), 1_100 + START_DELAY_NS + 3 * T);
    }

    #[test]
    fn sleeps_until_just_before_the_deadline_then_spins_to_it() {
        let mut sut = RealTime::new(clock_at(0), T);
        let deadline = sut.deadline_ns(0);
        let start = sut.wait_for_period(0).unwrap();
        assert_eq!(sut.clock().sleeps, vec![deadline - SPIN_NS]);
        // The spin ends at the first read at or after the deadline: one tick late at most.
        assert!(start.late_ns <= 200, "{start:?}");
    }

    #[test]
    fn a_short_wait_only_spins() {
        let mut sut = RealTime::new(clock_at(0), T);
        sut.restart(10 * T);
        sut.clock.now = 10 * T + T - SLEEP_MIN_NS / 2;
        let start = sut.wait_for_period(1).unwrap();
        assert!(sut.clock().sleeps.is_empty());
        assert!(start.late_ns <= 200, "{start:?}");
    }

    #[test]
    fn deadlines_are_absolute_so_a_late_period_does_not_delay_the_next() {
        let mut sut = RealTime::new(clock_at(0), T);
        let t0 = sut.deadline_ns(0);
        // Period 1 begins 1.5 periods late (the process was preempted).
        sut.clock.now = t0 + T + T + T / 2;
        let late = sut.wait_for_period(1).unwrap();
        assert!(late.missed && late.late_ns >= 3 * T / 2, "{late:?}");
        assert!(sut.clock().sleeps.is_empty());
        // Period 2's deadline is still t0 + 2 T: it is already past, no sleep.
        let next = sut.wait_for_period(2).unwrap();
        assert!(next.late_ns >= T / 2 && next.late_ns < T, "{next:?}");
        // Period 3 is on time again.
        let on_time = sut.wait_for_period(3).unwrap();
        assert_eq!(sut.clock().sleeps, vec![t0 + 3 * T - SPIN_NS]);
        assert!(on_time.late_ns <= 200, "{on_time:?}");
    }

    #[test]
    fn a_period_late_by_a_whole_period_is_a_miss() {
        let mut sut = RealTime::new(clock_at(0), T);
        let t0 = sut.deadline_ns(0);
        sut.clock.tick_ns = 0;
        sut.clock.now = t0 + T;
        assert_eq!(
            sut.wait_for_period(0),
            Some(PeriodStart {
                late_ns: T,
                missed: true
            })
        );
        sut.clock.now = t0 + T + T - 1;
        assert_eq!(
            sut.wait_for_period(1),
            Some(PeriodStart {
                late_ns: T - 1,
                missed: false
            })
        );
    }

    #[test]
    fn a_late_wake_up_from_the_sleep_is_measured() {
        let mut sut = RealTime::new(clock_at(0), T);
        sut.clock.wake_late_ns = SPIN_NS + 40_000;
        let start = sut.wait_for_period(0).unwrap();
        assert!(
            (40_000..40_300).contains(&start.late_ns),
            "{}",
            start.late_ns
        );
    }

    #[test]
    fn real_time_waits_for_an_answer_until_the_next_deadline() {
        let sut = RealTime::new(clock_at(0), T);
        assert_eq!(
            sut.answer_wait(5, true),
            AnswerWait::Until(sut.deadline_ns(6))
        );
        // A sample the controller cannot answer still has its period to wait in (a safe-hold
        // heartbeat may come).
        assert_eq!(
            sut.answer_wait(5, false),
            AnswerWait::Until(sut.deadline_ns(6))
        );
    }

    #[test]
    fn the_first_answerable_sample_in_real_time_is_the_start_handshake() {
        let mut sut = RealTime::new(clock_at(0), T);
        assert_eq!(
            sut.answer_wait(0, true),
            AnswerWait::Required { handshake: true }
        );
        // A dropped sample 0 is no handshake: its period passes on the clock.
        assert_eq!(
            sut.answer_wait(0, false),
            AnswerWait::Until(sut.deadline_ns(1))
        );
        // The clock restarts with the handshake's answer.
        sut.restart(77 * T);
        assert_eq!(sut.deadline_ns(1), 78 * T);
        assert_eq!(sut.answer_wait(1, true), AnswerWait::Until(79 * T));
    }

    #[test]
    fn lockstep_has_no_deadlines_and_waits_for_every_answer_it_can_get() {
        let mut sut = Lockstep;
        assert_eq!(sut.wait_for_period(0), None);
        assert_eq!(
            sut.answer_wait(0, true),
            AnswerWait::Required { handshake: false }
        );
        assert_eq!(
            sut.answer_wait(9, true),
            AnswerWait::Required { handshake: false }
        );
        assert_eq!(sut.answer_wait(9, false), AnswerWait::Skip);
    }

    #[test]
    fn deadlines_saturate_instead_of_wrapping() {
        let sut = RealTime::new(clock_at(u64::MAX - START_DELAY_NS), T);
        assert_eq!(sut.deadline_ns(u64::MAX), u64::MAX);
    }
}
