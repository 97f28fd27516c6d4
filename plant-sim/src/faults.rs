//! Fault injection: what happens to each period's sensor sample and to the actuators.
//!
//! The faults come from the scenario's `[faults]` section and from `--fault` on the command line
//! (both use [`FaultSpec`]'s grammar, e.g. `drop:0.01`, `freeze:1.0-1.2`). Each period,
//! [`Injector::decide`] says what to do, drawing from its own seeded generator
//! ([`crate::sensor::Rng`], independent of the sensor noise), in the fixed order of the specs,
//! so that a run with faults is as reproducible as one without. With no faults nothing is drawn
//! and nothing changes: lock-step runs stay byte-identical.
//!
//! What each fault does to the sample of period `i` (sequence number `i`):
//!
//! | fault    | effect |
//! |----------|--------|
//! | `drop`   | not sent |
//! | `nan`    | one state component (drawn) replaced by NaN; the link refuses the whole sample |
//! | `dup`    | sent twice |
//! | `delay`  | held back and sent after the sample of period `i + periods` (out of order) |
//! | `freeze` | the sensor repeats its last measurement before the window: values and time stamp |
//! | `stuck`  | the actuators keep the force of the period before the window and ignore commands |
//!
//! When several act in one period: `freeze` decides the measurement, `nan` corrupts it, then
//! `drop` wins over `delay`, which wins over `dup`. `stuck` acts on the actuators alone (a
//! command timeout's `release` does not free a stuck actuator either).

use grasp_config::{FaultKind, FaultSpec, FaultWhen};

use crate::dynamics::Forces;
use crate::health::EventKind;
use crate::sensor::Rng;

/// Number of fault kinds ([`FaultKind::ALL`]).
pub const FAULT_KINDS: usize = FaultKind::ALL.len();

/// The position of `kind` in [`FaultKind::ALL`] (the order of the reports).
pub const fn kind_index(kind: FaultKind) -> usize {
    match kind {
        FaultKind::Drop => 0,
        FaultKind::Nan => 1,
        FaultKind::Duplicate => 2,
        FaultKind::Delay => 3,
        FaultKind::Freeze => 4,
        FaultKind::Stuck => 5,
    }
}

/// A count per fault kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultTally {
    counts: [u64; FAULT_KINDS],
}

impl FaultTally {
    /// The count of `kind`.
    pub fn get(&self, kind: FaultKind) -> u64 {
        self.counts.get(kind_index(kind)).copied().unwrap_or(0)
    }

    /// All kinds together.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    fn add(&mut self, kind: FaultKind, n: u64) {
        if let Some(c) = self.counts.get_mut(kind_index(kind)) {
            *c += n;
        }
    }
}

/// Which fault kinds have a window spec active, indexed by [`kind_index`].
pub type ActiveWindows = [bool; FAULT_KINDS];

/// The fault windows that began and ended between two periods.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowEdges {
    /// Windows active now and not in the previous period.
    pub started: ActiveWindows,
    /// Windows active in the previous period and not now.
    pub ended: ActiveWindows,
}

impl WindowEdges {
    /// The edges between the windows of the previous period, `was`, and those of this one.
    pub fn between(was: ActiveWindows, now: ActiveWindows) -> Self {
        let mut e = Self::default();
        for (i, (w, n)) in was.iter().zip(now.iter()).enumerate() {
            if let (Some(s), Some(d)) = (e.started.get_mut(i), e.ended.get_mut(i)) {
                *s = *n && !*w;
                *d = *w && !*n;
            }
        }
        e
    }

    /// The events to log, in the order of [`FaultKind::ALL`].
    pub fn events(&self) -> impl Iterator<Item = EventKind> + '_ {
        FaultKind::ALL.into_iter().filter_map(|k| {
            let i = kind_index(k);
            if self.started.get(i).copied().unwrap_or(false) {
                Some(EventKind::FaultStart(k))
            } else if self.ended.get(i).copied().unwrap_or(false) {
                Some(EventKind::FaultEnd(k))
            } else {
                None
            }
        })
    }
}

/// What happens in one period.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PeriodFaults {
    /// The sample is not sent.
    pub drop: bool,
    /// This state component is replaced by NaN.
    pub nan: Option<usize>,
    /// The sample is sent twice.
    pub duplicate: bool,
    /// The sample is held back this many periods.
    pub delay: Option<u32>,
    /// The sensor repeats its last measurement.
    pub freeze: bool,
    /// The actuators are stuck.
    pub stuck: bool,
}

impl PeriodFaults {
    /// Whether the fault of `kind` acts in this period.
    pub fn has(&self, kind: FaultKind) -> bool {
        match kind {
            FaultKind::Drop => self.drop,
            FaultKind::Nan => self.nan.is_some(),
            FaultKind::Duplicate => self.duplicate,
            FaultKind::Delay => self.delay.is_some(),
            FaultKind::Freeze => self.freeze,
            FaultKind::Stuck => self.stuck,
        }
    }
}

/// The seeded fault source of one run.
#[derive(Clone, Debug)]
pub struct Injector {
    specs: Vec<FaultSpec>,
    rng: Rng,
    /// Periods in which each kind acted.
    pub injected: FaultTally,
}

impl Injector {
    /// An injector for `specs`, seeded with `seed`.
    pub fn new(specs: Vec<FaultSpec>, seed: u64) -> Self {
        Self {
            specs,
            rng: Rng::new(seed),
            injected: FaultTally::default(),
        }
    }

    /// Whether any fault is configured.
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// The specs in use.
    pub fn specs(&self) -> &[FaultSpec] {
        &self.specs
    }

    /// The kinds whose *window* specs are active at `t_s` (for the start and end events; the
    /// probability faults act too often to log).
    pub fn windows_at(&self, t_s: f64) -> ActiveWindows {
        let mut on = [false; FAULT_KINDS];
        for spec in &self.specs {
            if spec.when.window_active(t_s) {
                if let Some(o) = on.get_mut(kind_index(spec.kind)) {
                    *o = true;
                }
            }
        }
        on
    }

    /// Decides the faults of the period that starts at simulated time `t_s` (no allocation).
    pub fn decide(&mut self, t_s: f64) -> PeriodFaults {
        let mut f = PeriodFaults::default();
        for spec in &self.specs {
            let on = match spec.when {
                FaultWhen::Probability(p) => self.rng.next_f64() < p,
                FaultWhen::Window { .. } => spec.when.window_active(t_s),
            };
            if !on {
                continue;
            }
            match spec.kind {
                FaultKind::Drop => f.drop = true,
                FaultKind::Nan => {
                    if f.nan.is_none() {
                        f.nan = Some((self.rng.next_u64() % 6) as usize);
                    }
                }
                FaultKind::Duplicate => f.duplicate = true,
                FaultKind::Delay => {
                    f.delay = Some(f.delay.map_or(spec.periods, |d| d.max(spec.periods)))
                }
                FaultKind::Freeze => f.freeze = true,
                FaultKind::Stuck => f.stuck = true,
            }
        }
        for kind in FaultKind::ALL {
            self.injected.add(kind, u64::from(f.has(kind)));
        }
        f
    }
}

/// The actuators under the `stuck` fault: over a stuck window they keep the force they applied
/// in the period before it, whatever is commanded (a `release` on command timeout does not
/// free them either).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Actuators {
    stuck: bool,
    stuck_n: Forces,
    last_n: Forces,
}

impl Actuators {
    /// The force applied over this period, N, for the `commanded` one (every finger's).
    pub fn apply(&mut self, stuck: bool, commanded_n: Forces) -> Forces {
        if stuck && !self.stuck {
            self.stuck_n = self.last_n;
        }
        let applied = if stuck { self.stuck_n } else { commanded_n };
        self.stuck = stuck;
        self.last_n = applied;
        applied
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn specs(t: &[&str]) -> Vec<FaultSpec> {
        t.iter().map(|s| FaultSpec::parse(s).unwrap()).collect()
    }

    #[test]
    fn no_faults_draw_nothing() {
        let mut sut = Injector::new(Vec::new(), 3);
        for i in 0..100 {
            assert_eq!(sut.decide(i as f64 * 1e-3), PeriodFaults::default());
        }
        assert_eq!(sut.rng, Rng::new(3));
    }

    #[test]
    fn probabilities_are_seeded_and_close_to_their_rate() {
        let run = |seed| {
            let mut sut = Injector::new(specs(&["drop:0.1", "nan:0.05"]), seed);
            let v: Vec<PeriodFaults> = (0..10_000).map(|i| sut.decide(i as f64 * 1e-3)).collect();
            (v, sut.injected)
        };
        let (a, ca) = run(7);
        let (b, _) = run(7);
        let (c, _) = run(8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!((900..1100).contains(&ca.get(FaultKind::Drop)), "{ca:?}");
        assert!((400..600).contains(&ca.get(FaultKind::Nan)), "{ca:?}");
    }

    #[test]
    fn windows_act_over_their_span_only() {
        let mut sut = Injector::new(specs(&["freeze:1.0-1.2", "stuck:2-2.1/10"]), 1);
        assert!(!sut.decide(0.999).freeze);
        assert!(sut.decide(1.0).freeze);
        assert!(sut.decide(1.199).freeze);
        assert!(!sut.decide(1.2).freeze);
        assert!(sut.decide(2.05).stuck);
        assert!(sut.decide(12.05).stuck);
        assert!(!sut.decide(12.15).stuck);
        assert_eq!(sut.injected.get(FaultKind::Freeze), 2);
        assert_eq!(sut.injected.get(FaultKind::Stuck), 2);
        assert_eq!(sut.injected.total(), 4);
    }

    #[test]
    fn kind_index_follows_the_report_order() {
        for (i, k) in FaultKind::ALL.into_iter().enumerate() {
            assert_eq!(kind_index(k), i, "{k:?}");
        }
    }

    #[test]
    fn window_edges_give_start_and_end_events_in_report_order() {
        let sut = Injector::new(specs(&["stuck:1-2", "drop:1-3", "nan:0.5"]), 1);
        let was = sut.windows_at(0.5);
        let now = sut.windows_at(1.5);
        let kinds: Vec<EventKind> = WindowEdges::between(was, now).events().collect();
        assert_eq!(
            kinds,
            vec![
                EventKind::FaultStart(FaultKind::Drop),
                EventKind::FaultStart(FaultKind::Stuck)
            ]
        );
        let later = sut.windows_at(2.5);
        let kinds: Vec<EventKind> = WindowEdges::between(now, later).events().collect();
        assert_eq!(kinds, vec![EventKind::FaultEnd(FaultKind::Stuck)]);
        assert_eq!(WindowEdges::between(later, later).events().count(), 0);
        // Probability faults have no window.
        assert!(!sut.windows_at(1.5)[kind_index(FaultKind::Nan)]);
    }

    #[test]
    fn stuck_actuators_keep_the_force_of_the_period_before_the_window() {
        let mut sut = Actuators::default();
        let f = |v: f64| -> Forces { core::array::from_fn(|i| v + i as f64) };
        assert_eq!(sut.apply(false, f(1.0)), f(1.0));
        assert_eq!(sut.apply(false, f(2.0)), f(2.0));
        assert_eq!(sut.apply(true, f(3.0)), f(2.0));
        assert_eq!(sut.apply(true, f(0.0)), f(2.0));
        assert_eq!(sut.apply(false, f(4.0)), f(4.0));
        // A second window keeps the force before it, not the one of the first.
        assert_eq!(sut.apply(true, f(5.0)), f(4.0));
    }
}
