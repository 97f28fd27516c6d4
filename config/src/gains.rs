//! The gain a process runs on. Nothing here solves a Riccati equation: the gain comes from the
//! host, either as a gains file (`grasp-design gains SCENARIO --out FILE`) or as a table
//! compiled into grasp-core ([`grasp_core::gains::ALL`]). Both carry the digest of the scenario
//! values the gain was designed from ([`Scenario::design_digest`]); [`resolve`] refuses a table
//! whose digest differs from the scenario's, and a missing one, with one line that names the
//! command to run.

use std::path::{Path, PathBuf};

use grasp_core::gains::GainTable;
use serde::{Deserialize, Serialize};

use crate::scenario::{GainDesign, Scenario};

/// Version of the gains file format.
pub const GAINS_FORMAT: u32 = 1;

/// A gains file: the verified LQR gain of a scenario and what it was designed from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsFile {
    /// [`GAINS_FORMAT`].
    pub format: u32,
    /// The scenario's name.
    pub scenario: String,
    /// [`Scenario::design_digest`] of the scenario the gain was designed from, 16 hex digits.
    pub design_digest: String,
    /// Continuous or discrete design.
    pub design: GainDesign,
    /// Control rate of the scenario, Hz (the discrete design depends on it).
    pub rate_hz: f64,
    /// K, 4 x 6, row-major: `U = U_ff - K (X - X_target)`.
    pub gain: [[f64; 6]; 4],
    /// Closed-loop poles `[re, im]` (of A - BK; per second for a continuous design, in the z
    /// plane for a discrete one).
    pub poles: Vec<[f64; 2]>,
    /// Relative residual of the Riccati equation at the solution.
    pub residual: f64,
}

/// Digest as written in files and messages: 16 lowercase hex digits.
pub fn digest_hex(d: u64) -> String {
    format!("{d:016x}")
}

/// Where the gain of a run came from.
#[derive(Clone, Debug, PartialEq)]
pub enum GainSource {
    /// A gains file.
    File(PathBuf),
    /// The table of this name compiled into grasp-core.
    Compiled(&'static str),
}

impl std::fmt::Display for GainSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::File(p) => write!(f, "gains file {}", p.display()),
            Self::Compiled(n) => write!(f, "compiled-in table '{n}'"),
        }
    }
}

/// Why no gain could be used. Each message is one line and names the command that fixes it.
#[derive(Clone, Debug, PartialEq)]
pub enum GainsError {
    /// The gains file could not be read.
    Io {
        /// The gains file.
        path: PathBuf,
        /// The OS error text.
        reason: String,
        /// The command that writes it.
        fix: String,
    },
    /// The gains file is not a gains file of this format.
    Malformed {
        /// The gains file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
        /// The command that writes it.
        fix: String,
    },
    /// The table was designed from other scenario values.
    Stale {
        /// Where the table came from.
        source: GainSource,
        /// Its digest.
        table: String,
        /// The scenario's digest.
        scenario: String,
        /// The command that writes a fresh one.
        fix: String,
    },
    /// Neither a gains file was given nor a table of the scenario's name is compiled in.
    Missing {
        /// The scenario's name.
        scenario: String,
        /// The command that writes one.
        fix: String,
    },
    /// The gain holds a non-finite number.
    NonFinite {
        /// Where the table came from.
        source: GainSource,
        /// The command that writes a fresh one.
        fix: String,
    },
}

impl std::fmt::Display for GainsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, reason, fix } => {
                write!(f, "gains file {}: {reason}: run `{fix}`", path.display())
            }
            Self::Malformed { path, reason, fix } => write!(
                f,
                "gains file {}: {reason}: run `{fix}` to write it again",
                path.display()
            ),
            Self::Stale {
                source,
                table,
                scenario,
                fix,
            } => write!(
                f,
                "{source} is stale: designed from scenario values with digest {table}, the \
                 scenario file now gives {scenario}: run `{fix}`"
            ),
            Self::Missing { scenario, fix } => write!(
                f,
                "no gain table for scenario '{scenario}': run `{fix}` and pass the file with \
                 --gains"
            ),
            Self::NonFinite { source, fix } => {
                write!(f, "{source} holds a non-finite gain: run `{fix}`")
            }
        }
    }
}

impl std::error::Error for GainsError {}

/// The command that writes the gains file `out` for the scenario file `scenario`.
pub fn fix_command(scenario: &Path, out: &Path) -> String {
    format!(
        "grasp-design gains {} --out {}",
        scenario.display(),
        out.display()
    )
}

/// The gains file path used when none is named: `<scenario stem>.gains.json` beside the
/// scenario file's name, in the current folder (what `grasp-demo` writes into its output
/// folder is passed explicitly).
pub fn default_gains_name(scenario_path: &Path) -> PathBuf {
    let stem = scenario_path
        .file_stem()
        .map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from(format!("{stem}.gains.json"))
}

impl GainsFile {
    /// Reads a gains file; `scenario_path` only shapes the fix named in an error.
    pub fn load(path: &Path, scenario_path: &Path) -> Result<Self, GainsError> {
        let fix = fix_command(scenario_path, path);
        let text = std::fs::read_to_string(path).map_err(|e| GainsError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
            fix: fix.clone(),
        })?;
        let g: GainsFile = serde_json::from_str(&text).map_err(|e| GainsError::Malformed {
            path: path.to_path_buf(),
            reason: e.to_string(),
            fix: fix.clone(),
        })?;
        if g.format != GAINS_FORMAT {
            return Err(GainsError::Malformed {
                path: path.to_path_buf(),
                reason: format!(
                    "format {} (this build reads format {GAINS_FORMAT})",
                    g.format
                ),
                fix,
            });
        }
        Ok(g)
    }
}

fn check_finite(gain: &[[f64; 6]; 4], source: &GainSource, fix: &str) -> Result<(), GainsError> {
    if gain.iter().flatten().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GainsError::NonFinite {
            source: source.clone(),
            fix: fix.to_string(),
        })
    }
}

/// The gain to run `scenario` (read from `scenario_path`) with:
///
/// * with `gains_file`, that file's gain, when its digest is the scenario's;
/// * without, the table in `compiled` named like the scenario, when its digest is the
///   scenario's.
///
/// A stale or missing table is an error that names the command to run.
pub fn resolve(
    scenario: &Scenario,
    scenario_path: &Path,
    gains_file: Option<&Path>,
    compiled: &[GainTable],
) -> Result<([[f64; 6]; 4], GainSource), GainsError> {
    let want = digest_hex(scenario.design_digest());
    match gains_file {
        Some(path) => {
            let fix = fix_command(scenario_path, path);
            let g = GainsFile::load(path, scenario_path)?;
            let source = GainSource::File(path.to_path_buf());
            if g.design_digest != want {
                return Err(GainsError::Stale {
                    source,
                    table: g.design_digest,
                    scenario: want,
                    fix,
                });
            }
            check_finite(&g.gain, &source, &fix)?;
            Ok((g.gain, source))
        }
        None => {
            let fix = fix_command(scenario_path, &default_gains_name(scenario_path));
            let Some(t) = compiled.iter().find(|t| t.spec.name == scenario.name) else {
                return Err(GainsError::Missing {
                    scenario: scenario.name.clone(),
                    fix,
                });
            };
            let source = GainSource::Compiled(t.spec.name);
            let have = digest_hex(t.design_digest);
            if have != want {
                return Err(GainsError::Stale {
                    source,
                    table: have,
                    scenario: want,
                    fix: format!("{fix}` and pass the file with --gains, or `scripts/regen-gains"),
                });
            }
            check_finite(&t.spec.gain, &source, &fix)?;
            Ok((t.spec.gain, source))
        }
    }
}
