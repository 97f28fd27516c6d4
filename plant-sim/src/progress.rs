//! The progress line on stderr: cycle, simulated time and share done, at most every 200 ms of
//! wall time (wall time decides only when the line is printed, never what the run does).

use std::time::{Duration, Instant};

/// Shortest wall time between two progress lines.
const EVERY: Duration = Duration::from_millis(200);

/// The progress line of one run.
#[derive(Debug)]
pub struct Progress {
    on: bool,
    label: String,
    total: u64,
    last: Instant,
}

impl Progress {
    /// A progress line labelled `label` for a run of `total` cycles; `on == false` prints
    /// nothing.
    pub fn new(on: bool, label: &str, total: u64) -> Self {
        Self {
            on,
            label: label.to_owned(),
            total,
            last: Instant::now(),
        }
    }

    /// Cycle `i` at simulated time `t_s` is done (the clock is read every 64 cycles only).
    pub fn tick(&mut self, i: u64, t_s: f64) {
        if self.on && i.is_multiple_of(64) && self.last.elapsed() >= EVERY {
            self.last = Instant::now();
            eprint!(
                "\r{}: cycle {i}/{} (t = {t_s:.3} s, {:.0}%)   ",
                self.label,
                self.total,
                100.0 * i as f64 / self.total.max(1) as f64
            );
        }
    }

    /// The run is over after `cycles` cycles.
    pub fn done(&self, cycles: u64) {
        if self.on {
            eprintln!(
                "\r{}: cycle {cycles}/{} done              ",
                self.label, self.total
            );
        }
    }
}
