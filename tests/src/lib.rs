//! Helpers of the end-to-end tests: where the real binaries are, child processes that are
//! killed when a test fails, and a look at the iceoryx2 services a run left behind.
//!
//! The binaries are the release builds in the workspace's target folder; build them first with
//! `cargo build --release --workspace` (scripts/test does).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The folder with the release binaries (`target/release`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    // target/<profile>/deps/<test>: the binaries are in target/release whatever the profile.
    let target = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .expect("target folder")
        .to_path_buf();
    target.join("release")
}

/// The path of a release binary; panics with the command to build it when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is missing: run `cargo build --release --workspace` first",
        p.display()
    );
    p
}

/// A scratch folder for one test, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A new empty folder under the system temp folder.
    pub fn new(name: &str) -> Self {
        let p =
            std::env::temp_dir().join(format!("grasp-e2e-{name}-{}", grasp_ipc::unique_run_id()));
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child process killed on drop unless it was waited for.
pub struct Guard {
    child: Option<Child>,
    name: String,
}

impl Guard {
    /// Spawns `cmd` with stdout and stderr captured.
    pub fn spawn(name: &str, mut cmd: Command) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self {
            child: Some(child),
            name: name.to_string(),
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Sends a signal (by name, e.g. "TERM", "INT", "KILL").
    pub fn signal(&self, sig: &str) {
        let st = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.pid().to_string())
            .status()
            .unwrap();
        assert!(st.success(), "kill -{sig} {}", self.pid());
    }

    /// Waits at most `limit` for the exit; panics (killing it) when it does not exit in time.
    pub fn wait(mut self, limit: Duration) -> Output {
        let start = Instant::now();
        let mut child = self.child.take().unwrap();
        loop {
            if child.try_wait().unwrap().is_some() {
                return child.wait_with_output().unwrap();
            }
            if start.elapsed() > limit {
                let _ = child.kill();
                let out = child.wait_with_output().unwrap();
                panic!(
                    "{} did not exit within {limit:?}; stderr:\n{}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The names of the iceoryx2 services on this machine whose name contains `needle`.
pub fn services_named(needle: &str) -> Vec<String> {
    set_log_level(LogLevel::Error);
    let mut found = Vec::new();
    let _ = ipc::Service::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if name.contains(needle) {
            found.push(name);
        }
        CallbackProgression::Continue
    });
    found
}

/// A short description of an exit for assertion messages.
pub fn describe(status: ExitStatus, out: &Output) -> String {
    format!(
        "{status}; stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    )
}
