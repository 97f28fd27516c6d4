//! A bounded record of a loop's events, written from inside the loop without allocating and
//! read after it: the first `HALF` events and the newest `HALF` are kept, the ones in between
//! are counted.
//!
//! Both halves are fixed-capacity `heapless` containers held inline ([`heapless::Vec`] for the
//! first events, [`heapless::HistoryBuffer`] for the newest), so the whole log is allocated once,
//! with its owner, before the loop starts: [`EventLog::push`] never allocates, whatever the
//! number of events. With [`Event`]`<K>` (32 bytes for a kind of at most 8 bytes) and
//! `HALF = 1024`, a log takes 64 KiB plus its counter.

use heapless::{HistoryBuffer, Vec};

/// One event of a loop: what happened, when, at which sequence number, and the span it
/// measures. `K` says what happened (each process has its own kinds).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Event<K> {
    /// What happened.
    pub kind: K,
    /// When, ns, on the clock of the loop that logged it (CLOCK_MONOTONIC unless that loop
    /// says otherwise).
    pub t_ns: u64,
    /// The sequence number (sample, period) the loop was at.
    pub seq: u64,
    /// A span the event measures, ns (0 when none).
    pub span_ns: u64,
}

/// Keeps the first `HALF` and the newest `HALF` of the events pushed; counts them all.
#[derive(Clone, Debug)]
pub struct EventLog<E, const HALF: usize> {
    first: Vec<E, HALF>,
    newest: HistoryBuffer<E, HALF>,
    total: u64,
}

impl<E, const HALF: usize> Default for EventLog<E, HALF> {
    fn default() -> Self {
        Self::new()
    }
}

impl<E, const HALF: usize> EventLog<E, HALF> {
    /// An empty log.
    pub const fn new() -> Self {
        Self {
            first: Vec::new(),
            newest: HistoryBuffer::new(),
            total: 0,
        }
    }

    /// Records an event: constant time, no allocation. Once the first half is full, the event
    /// goes into the newest half, overwriting its oldest one.
    pub fn push(&mut self, e: E) {
        if let Err(e) = self.first.push(e) {
            self.newest.write(e);
        }
        self.total = self.total.saturating_add(1);
    }

    /// Events recorded in all.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Events recorded but not kept (between the first and the newest half).
    pub fn dropped(&self) -> u64 {
        self.total.saturating_sub(self.len() as u64)
    }

    /// Events kept (at most `2 * HALF`).
    pub fn len(&self) -> usize {
        self.first.len() + self.newest.len()
    }

    /// Whether no event was recorded.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The kept events in order: the first half, then the newest, oldest first. No allocation.
    pub fn iter(&self) -> impl Iterator<Item = &E> + '_ {
        self.first.iter().chain(self.newest.oldest_ordered())
    }
}

impl<E: Clone, const HALF: usize> EventLog<E, HALF> {
    /// The kept events in order (allocates: call after the loop).
    pub fn to_vec(&self) -> std::vec::Vec<E> {
        self.iter().cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_first_and_last_halves_in_order() {
        let mut sut = EventLog::<u64, 128>::default();
        for i in 0..10 {
            sut.push(i);
        }
        assert_eq!(sut.to_vec(), (0..10).collect::<std::vec::Vec<_>>());
        assert_eq!((sut.len(), sut.dropped(), sut.total()), (10, 0, 10));
        let mut sut = EventLog::<u64, 128>::default();
        let n = 1000u64;
        for i in 0..n {
            sut.push(i);
        }
        let v = sut.to_vec();
        assert_eq!(v.len(), 256);
        assert_eq!(&v[..128], &(0..128).collect::<std::vec::Vec<_>>()[..]);
        assert_eq!(&v[128..], &((n - 128)..n).collect::<std::vec::Vec<_>>()[..]);
        assert_eq!(sut.dropped(), n - 256);
        assert_eq!(sut.total(), n);
    }

    #[test]
    fn the_newest_half_fills_before_anything_is_dropped() {
        let mut sut = EventLog::<u64, 4>::new();
        for i in 0..8 {
            sut.push(i);
        }
        assert_eq!(sut.to_vec(), (0..8).collect::<std::vec::Vec<_>>());
        assert_eq!(sut.dropped(), 0);
        sut.push(8);
        assert_eq!(sut.to_vec(), vec![0, 1, 2, 3, 5, 6, 7, 8]);
        assert_eq!(sut.dropped(), 1);
    }

    #[test]
    fn an_event_log_of_1024_and_1024_events_is_64_kib_inline() {
        #[derive(Clone, Copy)]
        #[allow(dead_code)]
        enum Kind {
            A,
            B { dead: bool },
        }
        let size = core::mem::size_of::<EventLog<Event<Kind>, 1024>>();
        assert_eq!(core::mem::size_of::<Event<Kind>>(), 32);
        assert!((65_536..65_536 + 64).contains(&size), "{size}");
    }
}
