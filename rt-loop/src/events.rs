//! What the loop records of its transitions (stale, recovered, plant lost, ...): the kinds of
//! [`grasp_rt::event_log::Event`], and the fixed-size log they go into, written from inside the
//! loop without allocating or logging, printed after it.

/// How many events the log keeps: the first [`EVENT_CAPACITY`]` / 2` and the last
/// [`EVENT_CAPACITY`]` / 2`; the events in between are counted, not kept.
pub const EVENT_CAPACITY: usize = 2048;

const HALF: usize = EVENT_CAPACITY / 2;

/// Why the sensor was declared stale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StaleCause {
    /// No fresh, valid sample for `stale_after_periods` periods of the watchdog's clock (the
    /// controller's in real time, the plant's in lock-step).
    Timeout,
    /// `stale_after_periods` samples in a row were refused (non-finite, out of range, frozen).
    Refused,
    /// The plant process left or died.
    PlantLost,
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    /// The sensor went stale: safe hold from here.
    Stale(StaleCause),
    /// A fresh, valid sample arrived after a stale spell: back to control.
    Recovered,
    /// The plant's samples restarted from a lower sequence number with a later time stamp: a
    /// restarted plant process.
    SeqRestart,
    /// The plant process is gone (`dead`: found dead by iceoryx2's node liveness and cleaned
    /// up; otherwise it left the service).
    PlantLost {
        /// Found dead (crashed, killed), rather than gone cleanly.
        dead: bool,
    },
    /// A plant process connected again after a loss.
    PlantBack,
}

impl EventKind {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Stale(StaleCause::Timeout) => "stale_timeout",
            Self::Stale(StaleCause::Refused) => "stale_refused",
            Self::Stale(StaleCause::PlantLost) => "stale_plant_lost",
            Self::Recovered => "recovered",
            Self::SeqRestart => "seq_restart",
            Self::PlantLost { dead: true } => "plant_dead",
            Self::PlantLost { dead: false } => "plant_left",
            Self::PlantBack => "plant_back",
        }
    }
}

/// One event: what, when (on the watchdog's clock: CLOCK_MONOTONIC ns in real time, comparable
/// across the processes of the machine; the plant's clock in lock-step, see
/// [`crate::supervisor`]), the last sequence number seen, and for `Stale(Timeout)` the ns since
/// the last fresh sample, for `Recovered` the ns the sensor was stale (0 otherwise).
pub type Event = grasp_rt::event_log::Event<EventKind>;

/// The fixed-size event log: the first and last `EVENT_CAPACITY / 2` events, preallocated with
/// the supervisor (64 KiB).
pub type EventLog = grasp_rt::event_log::EventLog<Event, HALF>;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn ev(i: u64) -> Event {
        Event {
            kind: EventKind::Recovered,
            t_ns: i,
            seq: i,
            span_ns: 0,
        }
    }

    #[test]
    fn keeps_first_and_last_halves_in_order() {
        let mut sut = EventLog::default();
        for i in 0..10 {
            sut.push(ev(i));
        }
        let v: Vec<u64> = sut.iter().map(|e| e.t_ns).collect();
        assert_eq!(v, (0..10).collect::<Vec<_>>());
        let mut sut = EventLog::default();
        let n = 3 * EVENT_CAPACITY as u64 + 17;
        for i in 0..n {
            sut.push(ev(i));
        }
        let v: Vec<u64> = sut.to_vec().iter().map(|e| e.t_ns).collect();
        assert_eq!(v.len(), EVENT_CAPACITY);
        assert_eq!(&v[..HALF], &(0..HALF as u64).collect::<Vec<_>>()[..]);
        assert_eq!(&v[HALF..], &((n - HALF as u64)..n).collect::<Vec<_>>()[..]);
        assert_eq!(sut.dropped(), n - EVENT_CAPACITY as u64);
        assert_eq!(sut.total(), n);
    }

    #[test]
    fn the_log_is_64_kib_held_inline() {
        assert_eq!(core::mem::size_of::<Event>(), 32);
        assert!(core::mem::size_of::<EventLog>() < 65_536 + 64);
    }
}
