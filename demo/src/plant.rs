//! Which plant process a run starts: plant-sim (our model, Rust) or plant-mujoco (MuJoCo's
//! contact solver, Python). Both take the same arguments (scenario, `--run-id`, `--wait`,
//! `--mode`, `--out`, `--progress`, `--label`, `--cpu`) and write the same trajectory.csv and
//! plant-summary.json, so the rest of grasp-demo does not know which one ran.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

pub use grasp_records::PlantKind;

/// Environment variable naming the plant-mujoco launcher (default: `plant-mujoco/plant-mujoco`
/// in the workspace this binary was built from).
pub const MUJOCO_LAUNCHER_ENV: &str = "GRASP_PLANT_MUJOCO";

/// The plant-mujoco launcher script (it runs the package in the virtual environment that
/// `scripts/setup-python` makes).
pub fn mujoco_launcher() -> PathBuf {
    std::env::var_os(MUJOCO_LAUNCHER_ENV).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../plant-mujoco/plant-mujoco"),
        |p: OsString| PathBuf::from(p),
    )
}

/// The program of a plant: plant-sim from `bin`, or the plant-mujoco launcher.
pub fn program(kind: PlantKind, bin: &Path) -> PathBuf {
    match kind {
        PlantKind::Sim => bin.join("plant-sim"),
        PlantKind::Mujoco => mujoco_launcher(),
    }
}

/// The plant's process name, for messages.
pub fn name(kind: PlantKind) -> &'static str {
    match kind {
        PlantKind::Sim => "plant-sim",
        PlantKind::Mujoco => "plant-mujoco",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_is_taken_from_the_binary_folder() {
        let bin = Path::new("/x/release");
        assert_eq!(program(PlantKind::Sim, bin), bin.join("plant-sim"));
        assert_eq!(name(PlantKind::Sim), "plant-sim");
    }

    #[test]
    fn mujoco_launcher_is_in_the_workspace() {
        if std::env::var_os(MUJOCO_LAUNCHER_ENV).is_none() {
            let p = program(PlantKind::Mujoco, Path::new("/x/release"));
            assert!(p.ends_with("plant-mujoco/plant-mujoco"));
            assert!(p.exists(), "{} is missing", p.display());
        }
        assert_eq!(name(PlantKind::Mujoco), "plant-mujoco");
    }
}
