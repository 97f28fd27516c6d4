//! The output files of a run, through the shared record types of grasp-records:
//! `trajectory.csv` ([`grasp_records::TrajectoryRow`], one per period, streamed by the
//! [`crate::recorder::Recorder`] into the writer made here) and `plant-summary.json`
//! ([`grasp_records::PlantSummary`], made from the [`Outcome`] of the run). Neither has a
//! wall-clock column in the trajectory, so lock-step runs give byte-identical trajectories.

use std::path::{Path, PathBuf};

use grasp_config::FaultKind;
use grasp_records::{
    ControllerHealth, EventRecord, FaultCounts, FaultsRecord, PlantSummary, Quantiles, RecordError,
    RefusedCommands, RtRecord, TrajectoryWriter,
};
use hdrhistogram::Histogram;

use crate::faults::FaultTally;
use crate::health::Event;
use crate::hold::{HoldCounters, Refusal};
use crate::run::{Outcome, RunConfig};

/// The trajectory's file name in the output folder.
pub const TRAJECTORY_FILE: &str = "trajectory.csv";

/// The summary's file name in the output folder.
pub const SUMMARY_FILE: &str = "plant-summary.json";

/// Creates the output folder (and its parents).
///
/// # Errors
/// The folder could not be created.
pub fn create_dir(dir: &Path) -> Result<(), RecordError> {
    std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// Creates (truncates) `dir/trajectory.csv` for the recorder to stream into.
///
/// # Errors
/// The file could not be created.
pub fn create_trajectory(dir: &Path) -> Result<TrajectoryWriter, RecordError> {
    TrajectoryWriter::create(&dir.join(TRAJECTORY_FILE))
}

/// Writes `dir/plant-summary.json`; returns its path.
///
/// # Errors
/// The folder or the file could not be written.
pub fn write_summary(dir: &Path, cfg: &RunConfig, o: &Outcome) -> Result<PathBuf, RecordError> {
    create_dir(dir)?;
    let p = dir.join(SUMMARY_FILE);
    grasp_records::write_json(&p, &summary(cfg, o))?;
    Ok(p)
}

/// Percentiles of a histogram of nanoseconds, in microseconds.
pub fn quantiles_us(h: &Histogram<u64>) -> Quantiles {
    let us = |ns: u64| ns as f64 / 1000.0;
    Quantiles {
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        samples: h.len(),
    }
}

/// Injected faults by name.
pub fn fault_counts(t: &FaultTally) -> FaultCounts {
    FaultCounts {
        drop: t.get(FaultKind::Drop),
        nan: t.get(FaultKind::Nan),
        dup: t.get(FaultKind::Duplicate),
        delay: t.get(FaultKind::Delay),
        freeze: t.get(FaultKind::Freeze),
        stuck: t.get(FaultKind::Stuck),
    }
}

/// Refused commands by name.
pub fn refused_commands(k: &HoldCounters) -> RefusedCommands {
    RefusedCommands {
        non_finite: k.refused(Refusal::NonFinite),
        bad_magic: k.refused(Refusal::BadMagic),
        wrong_kind: k.refused(Refusal::WrongKind),
        total: k.refused_total(),
    }
}

/// An event as reported.
pub fn event_record(e: &Event) -> EventRecord {
    EventRecord {
        kind: e.kind.name(),
        t_ns: e.t_ns,
        seq: e.seq,
        span_ns: e.span_ns,
    }
}

/// The summary of a run.
pub fn summary(cfg: &RunConfig, o: &Outcome) -> PlantSummary {
    let h = &o.hold;
    let r = &o.recorded;
    let l = &o.link;
    PlantSummary {
        scenario: cfg.scenario.name.clone(),
        mode: cfg.mode,
        wait: cfg.wait,
        cycles: o.cycles,
        late_commands: h.late_commands,
        command_timeouts: h.command_timeouts,
        stale_commands: h.stale_commands,
        slip_events: o.plant.total_slip_events(),
        contact_losses: o.plant.total_contact_losses(),
        saturations: o.plant.total_saturations(),
        latency_us: quantiles_us(&r.latency_ns),
        deadline_misses: r.deadline_misses,
        faults: FaultsRecord {
            seed: cfg.fault_seed,
            specs: cfg.faults.iter().map(ToString::to_string).collect(),
            injected: fault_counts(&l.injected),
            delay_skipped: l.delay_skipped,
        },
        refused_commands: refused_commands(h),
        hold_commands: h.hold_commands,
        heartbeat_holds: h.heartbeat_holds,
        ignored_heartbeats: h.ignored_heartbeats,
        repeat_answers: h.repeat_answers,
        controller: ControllerHealth {
            losses: h.controller_losses,
            returns: h.controller_returns,
            recoveries: h.recoveries,
            max_recover_ms: h.max_recover_ns as f64 / 1e6,
        },
        send_errors: l.send_errors,
        events: o.events.iter().map(event_record).collect(),
        events_total: o.events_total,
        peak_rss_kb: o.peak_rss_kb,
        on_command_timeout: cfg.scenario.plant.on_command_timeout,
        command_timeout_periods: cfg.scenario.plant.command_timeout_periods,
        wakeup_lateness_us: quantiles_us(&r.wakeup_lateness_ns),
        rt: RtRecord {
            memory_locked: o.grant.memory_locked,
            pinned_cpu: o.grant.pinned_cpu,
            fifo_priority: o.grant.fifo_priority,
        },
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::faults::Injector;
    use crate::health::EventKind;
    use grasp_config::FaultSpec;

    #[test]
    fn quantiles_are_in_microseconds() {
        let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).unwrap();
        for ns in [1_000, 2_000, 3_000, 250_000] {
            h.record(ns).unwrap();
        }
        let q = quantiles_us(&h);
        assert_eq!(q.samples, 4);
        assert!((q.p50 - 2.0).abs() < 0.01, "{q:?}");
        assert!((q.max - 250.0).abs() < 0.5, "{q:?}");
        let empty = quantiles_us(&Histogram::<u64>::new(3).unwrap());
        assert_eq!(empty, Quantiles::default());
    }

    #[test]
    fn injected_faults_are_reported_under_their_spec_names() {
        let specs = ["dup:0-1", "stuck:0-1"]
            .iter()
            .map(|s| FaultSpec::parse(s).unwrap())
            .collect();
        let mut inj = Injector::new(specs, 1);
        for i in 0..3 {
            inj.decide(f64::from(i) * 0.1);
        }
        let c = fault_counts(&inj.injected);
        assert_eq!(
            (c.drop, c.nan, c.dup, c.delay, c.freeze, c.stuck),
            (0, 0, 3, 0, 0, 3)
        );
        // The names of the record are the names of the fault grammar.
        let v = serde_json::to_value(c).unwrap();
        for k in FaultKind::ALL {
            assert!(v.get(k.name()).is_some(), "{}", k.name());
        }
    }

    #[test]
    fn refused_commands_are_reported_by_reason_with_their_total() {
        let k = HoldCounters {
            refused: [3, 1, 2],
            ..HoldCounters::default()
        };
        let r = refused_commands(&k);
        assert_eq!(
            (r.non_finite, r.bad_magic, r.wrong_kind, r.total),
            (3, 1, 2, 6)
        );
        let v = serde_json::to_value(r).unwrap();
        for reason in Refusal::ALL {
            assert_eq!(v[reason.name()], k.refused(reason), "{}", reason.name());
        }
    }

    #[test]
    fn events_keep_their_report_names() {
        let e = Event {
            kind: EventKind::ControllerLost { dead: true },
            t_ns: 5,
            seq: 6,
            span_ns: 7,
        };
        assert_eq!(
            event_record(&e),
            EventRecord {
                kind: "controller_dead".into(),
                t_ns: 5,
                seq: 6,
                span_ns: 7
            }
        );
    }
}
