//! Which controller answers the plant: rt-loop on the host (f64), or the PIL firmware
//! (f32, Cortex-M4F under QEMU) through grasp-bridge. Both open the controller side of the same
//! iceoryx2 link; plant-sim cannot tell them apart.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use grasp_records::ControllerKind;

/// The firmware images of a scenario: with its grip policy, and with LQR alone.
#[derive(Clone, Debug)]
pub struct Images {
    /// Built with the scenario's policy.
    pub optimized: PathBuf,
    /// Built with `GRASP_PIL_POLICY=none`.
    pub lqr_alone: PathBuf,
}

/// The firmware workspace (next to this crate in the repository).
fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware")
}

/// Builds the PIL image twice for the scenario's gain table (`grasp-design gains --rust`).
pub fn build_images(bin: &Path, scenario: &Path, out: &Path) -> Result<Images, String> {
    let table = out.join("gains_table.rs");
    let exe = bin.join("grasp-design");
    let o = Command::new(&exe)
        .arg("gains")
        .arg(scenario)
        .arg("--rust")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("starting {}: {e}", exe.display()))?;
    if !o.status.success() {
        return Err(format!(
            "gain table: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    std::fs::write(&table, &o.stdout).map_err(|e| format!("{}: {e}", table.display()))?;
    let table = std::fs::canonicalize(&table).map_err(|e| e.to_string())?;
    let fw = firmware_dir();
    let build = |policy: &str, name: &str| -> Result<PathBuf, String> {
        eprintln!("grasp-demo: building the PIL firmware ({name})");
        let st = Command::new("cargo")
            .args(["build", "-q", "--release", "--bin", "grasp-fw-pil"])
            .current_dir(&fw)
            .env_remove("CARGO_TARGET_DIR")
            .env("GRASP_PIL_TABLE", &table)
            .env("GRASP_PIL_POLICY", policy)
            .stdin(Stdio::null())
            .status()
            .map_err(|e| format!("cargo build in {}: {e}", fw.display()))?;
        if !st.success() {
            return Err(format!("building the PIL firmware failed ({st})"));
        }
        let elf = out.join(name);
        std::fs::copy(
            fw.join("target/thumbv7em-none-eabihf/release/grasp-fw-pil"),
            &elf,
        )
        .map_err(|e| format!("{}: {e}", elf.display()))?;
        Ok(elf)
    };
    Ok(Images {
        optimized: build("", "grasp-fw-pil.elf")?,
        lqr_alone: build("none", "grasp-fw-pil-lqr.elf")?,
    })
}

/// A started controller: the process the demo waits for (rt-loop or grasp-bridge) and, for the
/// MCU, QEMU (killed when this is dropped).
pub struct Started {
    /// rt-loop or grasp-bridge.
    pub child: Child,
    qemu: Option<Child>,
}

impl Drop for Started {
    fn drop(&mut self) {
        if let Some(q) = self.qemu.as_mut() {
            let _ = q.kill();
            let _ = q.wait();
        }
    }
}

/// `program` started through `wrap`, a command line split at spaces (none or empty: started
/// directly), e.g. `nsenter -t PID -m -n --` to start it in another host's namespaces.
pub fn wrapped(wrap: Option<&str>, program: &Path) -> Command {
    let mut words = wrap.unwrap_or("").split_whitespace();
    match words.next() {
        Some(first) => {
            let mut c = Command::new(first);
            c.args(words).arg(program);
            c
        }
        None => Command::new(program),
    }
}

/// What a controller run needs.
pub struct Spec<'a> {
    /// rt-loop / grasp-bridge folder.
    pub bin: &'a Path,
    /// Scenario file.
    pub scenario: &'a Path,
    /// Gains file (rt-loop).
    pub gains: &'a Path,
    /// Run id.
    pub run_id: &'a str,
    /// `--wait` value.
    pub wait: &'a str,
    /// `--mode` value: the plant's timing (rt-loop's watchdog runs on the plant's clock in
    /// lock-step).
    pub mode: &'a str,
    /// The run's folder (reports, the serial socket).
    pub dir: &'a Path,
    /// LQR alone.
    pub lqr_alone: bool,
    /// Pin to CPU 1.
    pub pin: bool,
    /// A command line (split at spaces) that starts rt-loop or grasp-bridge (see grasp-demo
    /// --controller-wrap).
    pub wrap: Option<&'a str>,
}

/// Starts the chosen controller for one run.
pub fn start(
    choice: ControllerKind,
    images: Option<&Images>,
    s: &Spec<'_>,
) -> Result<Started, String> {
    let report = s.dir.join("rt-report.json");
    match (choice, images) {
        (ControllerKind::Host, _) => {
            let mut ctl = wrapped(s.wrap, &s.bin.join("rt-loop"));
            ctl.arg(s.scenario)
                .args(["--run-id", s.run_id, "--wait", s.wait, "--mode", s.mode])
                .arg("--gains")
                .arg(s.gains)
                .arg("--report")
                .arg(&report)
                .stdin(Stdio::null());
            if s.lqr_alone {
                ctl.args(["--policy", "none"]);
            }
            if s.pin {
                ctl.args(["--cpu", "1"]);
            }
            let child = ctl
                .spawn()
                .map_err(|e| format!("starting {}: {e}", s.bin.join("rt-loop").display()))?;
            Ok(Started { child, qemu: None })
        }
        (ControllerKind::McuQemu, None) => Err("the PIL firmware was not built".into()),
        (ControllerKind::McuQemu, Some(img)) => {
            let sock = s.dir.join("pil.sock");
            let _ = std::fs::remove_file(&sock);
            let elf = if s.lqr_alone {
                &img.lqr_alone
            } else {
                &img.optimized
            };
            let qemu = Command::new("qemu-system-arm")
                .args(["-cpu", "cortex-m4", "-machine", "mps2-an386"])
                .args(["-display", "none", "-monitor", "none"])
                .arg("-serial")
                .arg(format!("unix:{},server=on,wait=on", sock.display()))
                .arg("-kernel")
                .arg(elf)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|e| format!("starting qemu-system-arm: {e}"))?;
            let mut started = Started {
                child: Command::new("true")
                    .spawn()
                    .map_err(|e| format!("spawn: {e}"))?,
                qemu: Some(qemu),
            };
            let _ = started.child.wait();
            let t0 = Instant::now();
            while !sock.exists() && t0.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(10));
            }
            let mut b = wrapped(s.wrap, &s.bin.join("grasp-bridge"));
            b.arg(s.scenario)
                .args(["--run-id", s.run_id, "--wait", s.wait, "--mode", s.mode])
                .arg("--serial")
                .arg(&sock)
                .arg("--report")
                .arg(&report)
                .arg("--pil-report")
                .arg(s.dir.join("pil-report.json"))
                .stdin(Stdio::null());
            if s.mode == "lockstep" {
                // Emulation is slow and shares the CPUs: in lock-step only a lost frame is late.
                b.args(["--answer-timeout-ms", "3000"]);
            }
            if s.lqr_alone {
                b.args(["--policy", "none"]);
            }
            started.child = b
                .spawn()
                .map_err(|e| format!("starting {}: {e}", s.bin.join("grasp-bridge").display()))?;
            Ok(started)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrap_goes_before_the_program_and_none_starts_it_directly() {
        let exe = Path::new("/x/release/rt-loop");
        let c = wrapped(Some("nsenter -t 42 -m -n --"), exe);
        assert_eq!(c.get_program(), "nsenter");
        let args: Vec<_> = c.get_args().collect();
        assert_eq!(args, ["-t", "42", "-m", "-n", "--", "/x/release/rt-loop"]);
        for w in [None, Some(""), Some("  ")] {
            let c = wrapped(w, exe);
            assert_eq!(c.get_program(), exe.as_os_str());
            assert_eq!(c.get_args().count(), 0);
        }
    }
}
