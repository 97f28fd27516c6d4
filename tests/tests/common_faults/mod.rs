//! Helpers of the fault tests (tests/tests/faults.rs): the real binaries, child processes killed
//! when a test fails (their output kept in files, shown on failure), scratch folders, scenario
//! variants, and reading the reports.
//!
//! The binaries are the release builds in the workspace's target folder; build them first with
//! `cargo build --release --workspace` (scripts/test does).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, dead_code)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

use grasp_records::{EventRecord, PlantSummary, RtReport, TrajectoryRow};

pub use grasp_tests::{bin, root, services_named};

/// The paper scenario.
pub fn paper() -> PathBuf {
    root().join("scenarios/paper.toml")
}

static CORES: RwLock<()> = RwLock::new(());

/// Held by a test whose processes keep real-time deadlines: it runs alone. The machine has two
/// cores; real-time pairs of several tests at once would measure their contention (hundreds of
/// late periods), not the behaviour under test.
pub fn real_time_alone() -> RwLockWriteGuard<'static, ()> {
    CORES.write().unwrap_or_else(|e| e.into_inner())
}

/// Held by a lock-step test: it may run beside other lock-step tests, not beside a real-time one.
pub fn lockstep_shared() -> RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
}

/// CLOCK_MONOTONIC, ns: the clock of the reports' event times.
pub fn now_ns() -> u64 {
    grasp_rt::monotonic_ns()
}

/// A scratch folder for one test, removed when dropped (kept when the test panicked).
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A new empty folder under the system temp folder.
    pub fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!(
            "grasp-faults-{name}-{}",
            grasp_ipc::unique_run_id()
        ));
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }

    /// A path inside.
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }

    /// The paper scenario with extra `[plant]` keys (`plant_keys`, one `key = value` a line)
    /// and extra sections (`sections`), written here.
    pub fn scenario(&self, name: &str, plant_keys: &str, sections: &str) -> PathBuf {
        let text = std::fs::read_to_string(paper()).unwrap();
        assert!(
            text.trim_end().ends_with("substeps = 10"),
            "the paper scenario no longer ends with its [plant] section"
        );
        let p = self.0.join(name);
        std::fs::write(&p, format!("{text}\n{plant_keys}\n\n{sections}\n")).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A child process, killed (SIGKILL) on drop unless it exited; its stdout and stderr go to
/// files in the scratch folder.
pub struct Proc {
    child: Child,
    name: String,
    err_path: PathBuf,
    done: Option<ExitStatus>,
}

impl Proc {
    /// Starts `bin` with `args`; output into `<dir>/<name>.out|.err`.
    pub fn start(dir: &Scratch, name: &str, bin_name: &str, args: &[String]) -> Self {
        let out = File::create(dir.join(&format!("{name}.out"))).unwrap();
        let err_path = dir.join(&format!("{name}.err"));
        let err = File::create(&err_path).unwrap();
        let child = Command::new(bin(bin_name))
            .args(args)
            .env_remove("GRASP_PROTOCOL_VERSION_OVERRIDE")
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self {
            child,
            name: name.to_string(),
            err_path,
            done: None,
        }
    }

    /// What the process wrote on stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err_path).unwrap_or_default()
    }

    /// SIGKILL now (no destructor runs in the child); returns the time of the kill.
    pub fn kill9(&mut self) -> u64 {
        let t = now_ns();
        self.child.kill().unwrap();
        self.done = Some(self.child.wait().unwrap());
        t
    }

    /// Waits at most `limit` for the exit; panics (killing it) when it does not exit in time.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        if let Some(s) = self.done {
            return s;
        }
        let start = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                self.done = Some(s);
                return s;
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "{} did not exit within {limit:?}; stderr:\n{}",
                    self.name,
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for a successful exit, panicking with the stderr otherwise.
    pub fn wait_ok(&mut self, limit: Duration) {
        let s = self.wait(limit);
        assert!(
            s.success(),
            "{} failed ({s}):\n{}",
            self.name,
            self.stderr()
        );
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        self.done.is_none() && self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.done.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `args` as owned strings.
pub fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// Arguments of either binary for a run: the scenario, the run id, event wait, no SCHED_FIFO,
/// then `own` and `extra`.
fn run_args(scenario: &Path, run_id: &str, own: &[String], extra: &[&str]) -> Vec<String> {
    let mut v = vec![
        scenario.display().to_string(),
        "--run-id".into(),
        run_id.into(),
        "--wait".into(),
        "event".into(),
        "--fifo".into(),
        "0".into(),
    ];
    v.extend_from_slice(own);
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// rt-loop arguments for a run: event wait, no SCHED_FIFO, a report file.
pub fn rt_args(scenario: &Path, run_id: &str, report: &Path, extra: &[&str]) -> Vec<String> {
    let own = ["--report".into(), report.display().to_string()];
    run_args(scenario, run_id, &own, extra)
}

/// plant-sim arguments for a run: event wait, no SCHED_FIFO, an output folder.
pub fn plant_args(scenario: &Path, run_id: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let own = [
        "--out".into(),
        out.display().to_string(),
        "--peer-timeout-s".into(),
        "30".into(),
    ];
    run_args(scenario, run_id, &own, extra)
}

/// Reads rt-loop's report.
pub fn rt_report(p: &Path) -> RtReport {
    grasp_records::read_json(p).unwrap_or_else(|e| panic!("{e}"))
}

/// Reads plant-sim's summary.
pub fn plant_summary(p: &Path) -> PlantSummary {
    grasp_records::read_json(p).unwrap_or_else(|e| panic!("{e}"))
}

/// Events of one kind: `(t_ns, seq, span_ns)`.
pub fn events(events: &[EventRecord], kind: &str) -> Vec<(u64, u64, u64)> {
    events
        .iter()
        .filter(|e| e.kind == kind)
        .map(|e| (e.t_ns, e.seq, e.span_ns))
        .collect()
}

/// A trajectory.csv, read with the record type plant-sim writes it with.
pub struct Rows(pub Vec<TrajectoryRow>);

impl Rows {
    /// Reads trajectory.csv.
    pub fn read(p: &Path) -> Self {
        Self(grasp_records::read_trajectory(p).unwrap_or_else(|e| panic!("{e}")))
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &TrajectoryRow {
        &self.0[i]
    }

    /// The commanded forces of row `i`.
    pub fn command(&self, i: usize) -> [f64; 4] {
        self.0[i].forces_n()
    }

    /// Every number finite (the friction angles of a vanished force are NaN by definition and
    /// are not counted).
    pub fn all_finite(&self) -> bool {
        self.0.iter().all(|r| {
            r.state()
                .iter()
                .chain(&r.forces_n())
                .chain(&r.equilibrating_n())
                .chain(&r.applied_n())
                .chain(&[r.t_s, r.k_n])
                .all(|v| v.is_finite())
        })
    }
}
