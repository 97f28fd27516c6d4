//! What the plant saw of the controller and of the injected faults: a fixed-size event log
//! written in the loop without allocating, and the process's peak memory.

use grasp_config::FaultKind;

/// Events kept: the first half and the last half of this many; the rest are counted.
pub const EVENT_CAPACITY: usize = 2048;

const HALF: usize = EVENT_CAPACITY / 2;

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    /// `command_timeout_periods` periods in a row without a command: hold or release.
    CommandTimeout,
    /// The controller process is gone (`dead`: found dead by iceoryx2's node liveness and its
    /// stale resources removed; otherwise it left the service).
    ControllerLost {
        /// Found dead rather than gone cleanly.
        dead: bool,
    },
    /// A controller process connected again.
    ControllerBack,
    /// The first valid command after a timeout or a loss.
    Recovered,
    /// A fault window began.
    FaultStart(FaultKind),
    /// A fault window ended.
    FaultEnd(FaultKind),
}

impl EventKind {
    /// The name used in reports.
    pub fn name(self) -> String {
        match self {
            Self::CommandTimeout => "command_timeout".into(),
            Self::ControllerLost { dead: true } => "controller_dead".into(),
            Self::ControllerLost { dead: false } => "controller_left".into(),
            Self::ControllerBack => "controller_back".into(),
            Self::Recovered => "recovered".into(),
            Self::FaultStart(k) => format!("{}_start", k.name()),
            Self::FaultEnd(k) => format!("{}_end", k.name()),
        }
    }
}

/// One event: what, when (CLOCK_MONOTONIC ns, comparable across the machine's processes), in
/// which period (`seq`, the sample sequence number), and for `Recovered` how long since the
/// timeout or loss (`span_ns`). The one event type of both processes.
pub type Event = grasp_rt::event_log::Event<EventKind>;

/// The fixed-size event log: the first and last `EVENT_CAPACITY / 2` events.
pub type EventLog = grasp_rt::event_log::EventLog<Event, HALF>;

/// Peak resident set size of this process (`VmHWM` in /proc/self/status), kB.
pub fn peak_rss_kb() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_keeps_the_first_and_last_events() {
        let mut log = EventLog::default();
        let n = 3 * EVENT_CAPACITY as u64 + 17;
        for i in 0..n {
            log.push(Event {
                kind: EventKind::CommandTimeout,
                t_ns: i,
                seq: i,
                span_ns: 0,
            });
        }
        let v = log.to_vec();
        assert_eq!(v.len(), EVENT_CAPACITY);
        assert_eq!(v[0].t_ns, 0);
        assert_eq!(v[HALF - 1].t_ns, HALF as u64 - 1);
        assert_eq!(v[HALF].t_ns, n - HALF as u64);
        assert_eq!(v[EVENT_CAPACITY - 1].t_ns, n - 1);
    }

    #[test]
    fn peak_memory_is_read_from_proc() {
        assert!(peak_rss_kb().is_some_and(|k| k > 0));
    }
}
