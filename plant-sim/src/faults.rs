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

use crate::sensor::Rng;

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
    /// Periods in which each kind acted, indexed like [`FaultKind::ALL`].
    pub injected: [u64; 6],
}

impl Injector {
    /// An injector for `specs`, seeded with `seed`.
    pub fn new(specs: Vec<FaultSpec>, seed: u64) -> Self {
        Self {
            specs,
            rng: Rng::new(seed),
            injected: [0; 6],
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
    pub fn windows_at(&self, t_s: f64) -> [bool; 6] {
        let mut on = [false; 6];
        for spec in &self.specs {
            if spec.when.window_active(t_s) {
                if let Some(i) = FaultKind::ALL.iter().position(|k| *k == spec.kind) {
                    if let Some(o) = on.get_mut(i) {
                        *o = true;
                    }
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
        for (count, kind) in self.injected.iter_mut().zip(FaultKind::ALL) {
            *count += u64::from(f.has(kind));
        }
        f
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
        assert!((900..1100).contains(&ca[0]), "{ca:?}");
        assert!((400..600).contains(&ca[1]), "{ca:?}");
        assert!(a.iter().all(|f| f.nan.is_none_or(|i| i < 6)));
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
        assert_eq!(sut.injected[4], 2);
        assert_eq!(sut.injected[5], 2);
    }
}
