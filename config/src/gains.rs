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
    /// K, 2k x 6 for k contacts, row-major: `U = U_ff - K (X - X_target)`.
    pub gain: Vec<[f64; 6]>,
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
    /// The scenario has another number of contacts than the program's fingers.
    Fingers {
        /// The scenario's name.
        scenario: String,
        /// Its number of contacts.
        contacts: usize,
        /// The program's number of fingers.
        fingers: usize,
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
            Self::Fingers {
                scenario,
                contacts,
                fingers,
            } => write!(
                f,
                "contacts: scenario '{scenario}' has {contacts} contacts, this program runs \
                 {fingers} fingers"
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

fn check_finite(gain: &[[f64; 6]], source: &GainSource, fix: &str) -> Result<(), GainsError> {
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
/// A stale or missing table is an error that names the command to run. The program runs `K`
/// fingers (`R = 2K` gain rows): a scenario with another number of contacts is refused, and
/// so is a gains file with another number of rows.
pub fn resolve<const K: usize, const R: usize>(
    scenario: &Scenario,
    scenario_path: &Path,
    gains_file: Option<&Path>,
    compiled: &[GainTable<K, R>],
) -> Result<([[f64; 6]; R], GainSource), GainsError> {
    if scenario.fingers() != K {
        return Err(GainsError::Fingers {
            scenario: scenario.name.clone(),
            contacts: scenario.fingers(),
            fingers: K,
        });
    }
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
            let rows = g.gain.len();
            let gain: [[f64; 6]; R] = g.gain.try_into().map_err(|_| GainsError::Malformed {
                path: path.to_path_buf(),
                reason: format!("gain: {rows} rows, the scenario's {K} contacts need {R}"),
                fix: fix.clone(),
            })?;
            Ok((gain, source))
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
    use super::*;
    use grasp_core::gains::PAPER_TABLE;

    fn paper_text() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/paper.toml"
        ))
        .unwrap()
    }

    /// No compiled-in two-finger table.
    const NONE: &[GainTable] = &[];

    fn paper() -> Scenario {
        Scenario::parse(&paper_text()).unwrap()
    }

    fn with(from: &str, to: &str) -> Scenario {
        let t = paper_text();
        assert!(t.contains(from), "{from}");
        Scenario::parse(&t.replacen(from, to, 1)).unwrap()
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("grasp-config-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join("g.json")
    }

    fn file_for(s: &Scenario, gain: [[f64; 6]; 4]) -> GainsFile {
        GainsFile {
            format: GAINS_FORMAT,
            scenario: s.name.clone(),
            design_digest: digest_hex(s.design_digest()),
            design: s.lqr.design,
            rate_hz: s.control.rate_hz,
            gain: gain.to_vec(),
            poles: vec![[-1.0, 0.0]],
            residual: 1e-15,
        }
    }

    #[test]
    fn the_digest_changes_with_what_the_gain_is_designed_from_and_only_with_that() {
        let base = paper().design_digest();
        for (from, to) in [
            ("mass_kg = 0.05", "mass_kg = 0.051"),
            ("inertia_kg_m2 = 1.3202e-3", "inertia_kg_m2 = 1.3e-3"),
            ("[15.0, 12.0, 0.3881]", "[15.0, 12.5, 0.3881]"),
            ("[0.05, 0.07]", "[0.05, 0.071]"),
            (
                "[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
                "[2.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            ),
            ("[1.0, 0.0, 0.0, 0.0]", "[3.0, 0.0, 0.0, 0.0]"),
            ("design = \"continuous\"", "design = \"discrete\""),
        ] {
            assert_ne!(with(from, to).design_digest(), base, "{from} -> {to}");
        }
        for (from, to) in [
            (
                "normal = [0.5, -0.8660254037844386]",
                "normal = [0.6, -0.8]",
            ),
            ("mu = 1.3", "mu = 1.0"),
            ("0.3345, 0.0, 0.4456", "0.3, 0.0, 0.4"),
            ("rest_pose = [0.0, 0.0, 0.0]", "rest_pose = [0.1, 0.0, 0.0]"),
            ("policy = \"min-max\"", "policy = \"least-squeeze\""),
            ("duration_s = 3.0", "duration_s = 1.0"),
            ("rate_hz = 1000.0", "rate_hz = 500.0"),
        ] {
            assert_eq!(with(from, to).design_digest(), base, "{from} -> {to}");
        }
        // A discrete design depends on the rate.
        let d = with("design = \"continuous\"", "design = \"discrete\"");
        let t = paper_text()
            .replace("design = \"continuous\"", "design = \"discrete\"")
            .replace("rate_hz = 1000.0", "rate_hz = 500.0");
        assert_ne!(
            Scenario::parse(&t).unwrap().design_digest(),
            d.design_digest()
        );
    }

    #[test]
    fn the_compiled_in_paper_table_is_found_by_name_and_digest() {
        let s = paper();
        let (gain, src) =
            resolve(&s, Path::new("scenarios/paper.toml"), None, &[PAPER_TABLE]).unwrap();
        assert_eq!(gain, PAPER_TABLE.spec.gain);
        assert_eq!(src, GainSource::Compiled("paper"));
    }

    #[test]
    fn a_compiled_in_table_designed_from_other_values_is_stale() {
        let s = with("mass_kg = 0.05", "mass_kg = 0.06");
        let e = resolve(&s, Path::new("p.toml"), None, &[PAPER_TABLE]).unwrap_err();
        assert!(matches!(e, GainsError::Stale { .. }), "{e}");
        let m = e.to_string();
        assert!(m.contains("compiled-in table 'paper' is stale"), "{m}");
        assert!(
            m.contains("grasp-design gains p.toml --out p.gains.json"),
            "{m}"
        );
        assert!(!m.contains('\n'));
    }

    #[test]
    fn no_table_of_the_scenario_name_is_missing() {
        let s = Scenario::parse(&paper_text().replacen("name = \"paper\"", "name = \"other\"", 1))
            .unwrap();
        let e = resolve(&s, Path::new("dir/other.toml"), None, &[PAPER_TABLE]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no gain table for scenario 'other': run `grasp-design gains dir/other.toml --out \
             other.gains.json` and pass the file with --gains"
        );
    }

    #[test]
    fn a_gains_file_is_used_when_its_digest_matches_and_refused_when_stale() {
        let s = paper();
        let p = scratch("file");
        let mut gain = PAPER_TABLE.spec.gain;
        gain[0][0] += 1.0; // not the compiled-in one: the file is what is used
        std::fs::write(&p, serde_json::to_string(&file_for(&s, gain)).unwrap()).unwrap();
        let (g, src) = resolve(&s, Path::new("s.toml"), Some(&p), &[PAPER_TABLE]).unwrap();
        assert_eq!((g, src), (gain, GainSource::File(p.clone())));
        let heavier = with("mass_kg = 0.05", "mass_kg = 0.06");
        let e = resolve(&heavier, Path::new("s.toml"), Some(&p), NONE).unwrap_err();
        assert!(matches!(e, GainsError::Stale { .. }), "{e}");
        assert!(
            e.to_string().contains(&format!("--out {}", p.display())),
            "{e}"
        );
    }

    #[test]
    fn a_bad_gains_file_is_refused_by_what_is_wrong() {
        let s = paper();
        let p = scratch("bad");
        let missing = p.with_file_name("absent.json");
        let e = resolve(&s, Path::new("s.toml"), Some(&missing), NONE).unwrap_err();
        assert!(matches!(e, GainsError::Io { .. }), "{e}");
        std::fs::write(&p, "{not json").unwrap();
        let e = resolve(&s, Path::new("s.toml"), Some(&p), NONE).unwrap_err();
        assert!(matches!(e, GainsError::Malformed { .. }), "{e}");
        let mut f = file_for(&s, PAPER_TABLE.spec.gain);
        f.format = 2;
        std::fs::write(&p, serde_json::to_string(&f).unwrap()).unwrap();
        let e = resolve(&s, Path::new("s.toml"), Some(&p), NONE).unwrap_err();
        assert!(e.to_string().contains("format 2"), "{e}");
        // JSON has no NaN; a number beyond f64 is refused by the parser.
        let text = serde_json::to_string(&file_for(&s, PAPER_TABLE.spec.gain))
            .unwrap()
            .replacen("\"gain\":[[", "\"gain\":[[1e999,", 1);
        std::fs::write(&p, text).unwrap();
        let e = resolve(&s, Path::new("s.toml"), Some(&p), NONE).unwrap_err();
        assert!(matches!(e, GainsError::Malformed { .. }), "{e}");
    }

    #[test]
    fn a_gains_file_or_scenario_of_another_finger_count_is_refused() {
        let s = paper();
        let p = scratch("rows");
        let mut f = file_for(&s, PAPER_TABLE.spec.gain);
        f.gain.push([0.0; 6]);
        std::fs::write(&p, serde_json::to_string(&f).unwrap()).unwrap();
        let e = resolve(&s, Path::new("s.toml"), Some(&p), NONE).unwrap_err();
        assert!(matches!(e, GainsError::Malformed { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("gain: 5 rows, the scenario's 2 contacts need 4"),
            "{e}"
        );
        let three: &[GainTable<3, 6>] = &[];
        let e = resolve(&s, Path::new("s.toml"), Some(&p), three).unwrap_err();
        assert_eq!(
            e.to_string(),
            "contacts: scenario 'paper' has 2 contacts, this program runs 3 fingers"
        );
    }

    #[test]
    fn a_compiled_in_table_with_a_non_finite_gain_is_refused() {
        let mut t = PAPER_TABLE;
        t.spec.gain[2][3] = f64::NAN;
        let e = resolve(&paper(), Path::new("s.toml"), None, &[t]).unwrap_err();
        assert!(matches!(e, GainsError::NonFinite { .. }), "{e}");
    }
}
