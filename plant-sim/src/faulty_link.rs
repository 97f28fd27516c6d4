//! The plant's link with the injected faults between the sensor and the controller: a wrapper
//! around the link (or anything that sends sensor samples, [`SampleSink`]) that turns each
//! period's measurement into the sample the controller gets, late, twice, corrupted or not at
//! all, as [`crate::faults`] decides.
//!
//! Per period: [`FaultyLink::begin_period`] draws the period's faults and says which fault
//! windows began or ended; [`FaultyLink::publish`] applies `freeze` (the last measurement
//! before the window again, values and time stamp), `nan` (one component replaced), then
//! `drop`, `delay` (held back, at most [`DELAY_QUEUE`] samples; more go out at once and are
//! counted) or `dup`, and sends the held-back samples that are due after the period's own.
//! With no faults configured nothing is drawn and every sample goes out as measured.
//!
//! The link itself stays reachable ([`FaultyLink::link`]) for receiving and for the samples
//! that are not the period's own (the end-of-run marker, a re-send to a new controller).

use std::collections::VecDeque;

use grasp_ipc::{LinkError, PlantLink, SensorSample};

use crate::faults::{ActiveWindows, FaultTally, Injector, PeriodFaults, WindowEdges, FAULT_KINDS};

/// Most samples held back at once by the `delay` fault (preallocated; more are not delayed).
pub const DELAY_QUEUE: usize = 64;

/// Where sensor samples go.
pub trait SampleSink {
    /// Sends one sample.
    fn send(&mut self, sample: SensorSample) -> Result<(), LinkError>;
}

impl SampleSink for PlantLink {
    fn send(&mut self, sample: SensorSample) -> Result<(), LinkError> {
        PlantLink::send(self, sample)
    }
}

/// The sample of one period, as published.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Published {
    /// The sample (after `freeze` and `nan`).
    pub sample: SensorSample,
    /// It went out in its period and can be decoded: the controller can answer it.
    pub answerable: bool,
}

/// What the faulty link counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Periods in which each fault acted.
    pub injected: FaultTally,
    /// Delays not injected because [`DELAY_QUEUE`] samples were held back already.
    pub delay_skipped: u64,
    /// Sensor samples the transport failed to send.
    pub send_errors: u64,
}

/// The link with fault injection (see the module documentation).
pub struct FaultyLink<L> {
    link: L,
    injector: Injector,
    windows: ActiveWindows,
    frozen: Option<([f64; 6], u64)>,
    delayed: VecDeque<(u64, SensorSample)>,
    delay_skipped: u64,
    send_errors: u64,
    n_contacts: u8,
}

impl<L: SampleSink> FaultyLink<L> {
    /// Wraps `link` of a plant with `n_contacts` contacts (stamped on every sample), injecting
    /// the faults of `injector`.
    pub fn new(link: L, injector: Injector, n_contacts: u8) -> Self {
        Self {
            n_contacts,
            link,
            injector,
            windows: [false; FAULT_KINDS],
            frozen: None,
            delayed: VecDeque::with_capacity(DELAY_QUEUE),
            delay_skipped: 0,
            send_errors: 0,
        }
    }

    /// The link.
    pub fn link(&self) -> &L {
        &self.link
    }

    /// The link, to receive on or to send outside the periods' samples.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The faults of the period that starts at simulated time `t_s`, and the fault windows
    /// that began or ended since the previous period.
    pub fn begin_period(&mut self, t_s: f64) -> (PeriodFaults, WindowEdges) {
        let faults = self.injector.decide(t_s);
        let now = self.injector.windows_at(t_s);
        let edges = WindowEdges::between(self.windows, now);
        self.windows = now;
        (faults, edges)
    }

    /// Publishes the sample of period `seq` from the fresh measurement `measured`, taken at
    /// `time_ns`, under the period's `faults`; then sends the held-back samples that are due.
    pub fn publish(
        &mut self,
        seq: u64,
        faults: &PeriodFaults,
        measured: [f64; 6],
        time_ns: u64,
        contact_flags: u32,
    ) -> Published {
        let (state, time_ns) = match (faults.freeze, self.frozen) {
            (true, Some(f)) => f,
            _ => {
                self.frozen = Some((measured, time_ns));
                (measured, time_ns)
            }
        };
        let mut sample = SensorSample::new(seq, time_ns, state, contact_flags, self.n_contacts);
        if let Some(v) = faults.nan.and_then(|i| sample.state.get_mut(i)) {
            *v = f64::NAN;
        }
        let mut sent_now = false;
        if faults.drop {
        } else if let Some(k) = faults.delay.filter(|_| self.delayed.len() < DELAY_QUEUE) {
            self.delayed
                .push_back((seq.saturating_add(u64::from(k)), sample));
        } else {
            if faults.delay.is_some() {
                self.delay_skipped += 1;
            }
            self.send(sample);
            if faults.duplicate {
                self.send(sample);
            }
            sent_now = true;
        }
        while self.delayed.front().is_some_and(|(due, _)| *due <= seq) {
            if let Some((_, d)) = self.delayed.pop_front() {
                self.send(d);
            }
        }
        Published {
            sample,
            answerable: sent_now && faults.nan.is_none(),
        }
    }

    fn send(&mut self, sample: SensorSample) {
        self.send_errors += u64::from(self.link.send(sample).is_err());
    }

    /// What was injected and sent.
    pub fn counters(&self) -> LinkCounters {
        LinkCounters {
            injected: self.injector.injected,
            delay_skipped: self.delay_skipped,
            send_errors: self.send_errors,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use grasp_config::{FaultKind, FaultSpec};

    /// Keeps what was sent; fails the sends whose index is in `fail`.
    #[derive(Default)]
    struct Wire {
        sent: Vec<SensorSample>,
        fail: Vec<usize>,
        calls: usize,
    }

    impl SampleSink for Wire {
        fn send(&mut self, sample: SensorSample) -> Result<(), LinkError> {
            self.calls += 1;
            if self.fail.contains(&(self.calls - 1)) {
                return Err(LinkError::PeerGone);
            }
            self.sent.push(sample);
            Ok(())
        }
    }

    fn sut(faults: &[&str]) -> FaultyLink<Wire> {
        let specs = faults
            .iter()
            .map(|s| FaultSpec::parse(s).unwrap())
            .collect();
        FaultyLink::new(Wire::default(), Injector::new(specs, 5), 3)
    }

    const T: f64 = 1e-3;

    /// Runs periods `0..n`, measuring `seq as f64` in every component at time `1000 + seq`.
    fn run(sut: &mut FaultyLink<Wire>, n: u64) -> Vec<Published> {
        (0..n)
            .map(|seq| {
                let (f, _) = sut.begin_period(seq as f64 * T);
                sut.publish(seq, &f, [seq as f64; 6], 1000 + seq, 0)
            })
            .collect()
    }

    fn seqs(w: &Wire) -> Vec<u64> {
        w.sent.iter().map(|s| s.seq).collect()
    }

    #[test]
    fn without_faults_every_sample_goes_out_once_as_measured() {
        let mut sut = sut(&[]);
        let p = run(&mut sut, 5);
        assert!(p.iter().all(|p| p.answerable));
        assert_eq!(seqs(sut.link()), vec![0, 1, 2, 3, 4]);
        let s = sut.link().sent[3];
        assert_eq!((s.state, s.time_ns), ([3.0; 6], 1003));
        assert_eq!(sut.counters(), LinkCounters::default());
    }

    #[test]
    fn dropped_samples_are_not_sent_and_not_answerable() {
        let mut sut = sut(&["drop:0.002-0.004"]);
        let p = run(&mut sut, 5);
        assert_eq!(seqs(sut.link()), vec![0, 1, 4]);
        assert!(!p[2].answerable && !p[3].answerable && p[4].answerable);
        assert_eq!(sut.counters().injected.get(FaultKind::Drop), 2);
    }

    #[test]
    fn delayed_samples_go_out_after_the_samples_of_their_delay() {
        let mut sut = sut(&["delay:0.001-0.002:2"]);
        let p = run(&mut sut, 5);
        assert_eq!(seqs(sut.link()), vec![0, 2, 3, 1, 4]);
        assert!(!p[1].answerable);
    }

    #[test]
    fn a_full_delay_queue_sends_at_once_and_counts_the_skip() {
        let mut sut = sut(&["delay:0-1:1000"]);
        let p = run(&mut sut, DELAY_QUEUE as u64 + 2);
        assert_eq!(seqs(sut.link()), vec![64, 65]);
        assert!(p[64].answerable);
        assert_eq!(sut.counters().delay_skipped, 2);
    }

    #[test]
    fn duplicated_samples_go_out_twice() {
        let mut sut = sut(&["dup:0.001-0.002"]);
        run(&mut sut, 3);
        assert_eq!(seqs(sut.link()), vec![0, 1, 1, 2]);
    }

    #[test]
    fn nan_corrupts_one_component_and_the_sample_cannot_be_answered() {
        let mut sut = sut(&["nan:1"]);
        let p = run(&mut sut, 3);
        for (seq, p) in p.iter().enumerate() {
            assert!(!p.answerable);
            assert_eq!(p.sample.state.iter().filter(|v| v.is_nan()).count(), 1);
            assert_eq!(sut.link().sent[seq].seq, seq as u64);
        }
    }

    #[test]
    fn a_frozen_sensor_repeats_the_last_measurement_before_the_window() {
        let mut sut = sut(&["freeze:0.002-0.004"]);
        let p = run(&mut sut, 5);
        for seq in [2, 3] {
            assert_eq!(p[seq].sample.seq, seq as u64);
            assert_eq!(
                (p[seq].sample.state, p[seq].sample.time_ns),
                ([1.0; 6], 1001)
            );
            assert!(p[seq].answerable);
        }
        assert_eq!((p[4].sample.state, p[4].sample.time_ns), ([4.0; 6], 1004));
    }

    #[test]
    fn window_edges_are_reported_once_each() {
        let mut sut = sut(&["stuck:0.002-0.004"]);
        let edges: Vec<_> = (0..6u64)
            .map(|seq| sut.begin_period(seq as f64 * T).1.events().count())
            .collect();
        assert_eq!(edges, vec![0, 0, 1, 0, 1, 0]);
    }

    #[test]
    fn failed_sends_are_counted() {
        let mut sut = sut(&["dup:0-1"]);
        sut.link_mut().fail = vec![1, 2];
        run(&mut sut, 2);
        assert_eq!(sut.counters().send_errors, 2);
        assert_eq!(seqs(sut.link()), vec![0, 1]);
    }
}
