//! Where the binaries under test and the scenario are.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::BenchError;

/// The workspace root, as this crate was compiled in.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The paper scenario file: `scenarios/paper.toml` under the current directory, else under the
/// workspace root.
pub fn default_scenario() -> PathBuf {
    let local = PathBuf::from("scenarios/paper.toml");
    if local.is_file() {
        local
    } else {
        workspace_root().join("scenarios/paper.toml")
    }
}

/// The path of a sibling binary of the running one (same target directory), building it with
/// `cargo build --release -p <package>` when it is missing and cargo is at hand (as under
/// `cargo run`).
pub fn sibling_binary(name: &str, package: &str) -> Result<PathBuf, BenchError> {
    let exe = std::env::current_exe().map_err(BenchError::io("locating the running binary"))?;
    let dir = exe
        .parent()
        .ok_or_else(|| BenchError::Config("the running binary has no directory".into()))?;
    let path = dir.join(name);
    if path.is_file() {
        return Ok(path);
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    eprintln!(
        "benches: {} is missing: building it (cargo build --release -p {package})",
        path.display()
    );
    let status = Command::new(cargo)
        .args(["build", "--release", "-p", package])
        .current_dir(workspace_root())
        .status()
        .map_err(BenchError::io(format!("running cargo build -p {package}")))?;
    if status.success() && path.is_file() {
        Ok(path)
    } else {
        Err(BenchError::Config(format!(
            "{} not found and could not be built: run `cargo build --release --workspace` first",
            path.display()
        )))
    }
}

/// A fresh temporary directory for one benchmark run.
pub fn temp_dir(tag: &str) -> Result<PathBuf, BenchError> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let dir =
        std::env::temp_dir().join(format!("grasp-bench-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(BenchError::io_path("creating", &dir))?;
    Ok(dir)
}
