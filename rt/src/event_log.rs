//! A fixed-size record of a loop's events, written from inside the loop without allocating and
//! read after it: the first `HALF` events and the last `HALF` are kept, the rest are counted.

/// Keeps the first `HALF` and the last `HALF` of the events pushed.
#[derive(Clone, Debug)]
pub struct EventLog<E: Copy, const HALF: usize> {
    first: [Option<E>; HALF],
    last: [Option<E>; HALF],
    total: u64,
}

impl<E: Copy, const HALF: usize> Default for EventLog<E, HALF> {
    fn default() -> Self {
        Self {
            first: [None; HALF],
            last: [None; HALF],
            total: 0,
        }
    }
}

impl<E: Copy, const HALF: usize> EventLog<E, HALF> {
    /// Records an event (constant time, no allocation).
    pub fn push(&mut self, e: E) {
        let n = self.total as usize;
        if n < HALF {
            if let Some(slot) = self.first.get_mut(n) {
                *slot = Some(e);
            }
        } else if let Some(slot) = self.last.get_mut((n - HALF) % HALF) {
            *slot = Some(e);
        }
        self.total += 1;
    }

    /// Events recorded in all.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Events recorded but not kept (between the first and the last half).
    pub fn dropped(&self) -> u64 {
        self.total.saturating_sub(2 * HALF as u64)
    }

    /// The kept events in order (allocates: call after the loop).
    pub fn to_vec(&self) -> Vec<E> {
        let mut v: Vec<E> = self.first.iter().flatten().copied().collect();
        let n = self.total as usize;
        if n > HALF {
            let m = n - HALF;
            let start = if m > HALF { m % HALF } else { 0 };
            for i in 0..m.min(HALF) {
                if let Some(Some(e)) = self.last.get((start + i) % HALF) {
                    v.push(*e);
                }
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_first_and_last_halves_in_order() {
        let mut log = EventLog::<u64, 128>::default();
        for i in 0..10 {
            log.push(i);
        }
        assert_eq!(log.to_vec(), (0..10).collect::<Vec<_>>());
        let mut log = EventLog::<u64, 128>::default();
        let n = 1000u64;
        for i in 0..n {
            log.push(i);
        }
        let v = log.to_vec();
        assert_eq!(v.len(), 256);
        assert_eq!(&v[..128], &(0..128).collect::<Vec<_>>()[..]);
        assert_eq!(&v[128..], &((n - 128)..n).collect::<Vec<_>>()[..]);
        assert_eq!(log.dropped(), n - 256);
        assert_eq!(log.total(), n);
    }
}
