//! Precomputed controller tables, generated on the host from scenario files.
//!
//! Nothing in this crate solves a Riccati equation. Each table is written by
//! `grasp-design gains scenarios/<name>.toml --rust > core/src/gains/<name>.rs`
//! (`scripts/regen-gains` does all of them), and a test of `grasp-design` regenerates every table
//! and fails on any drift between the scenario file and the committed table.
//!
//! Each table carries the digest of the scenario values its gain was designed from
//! (`grasp_config::Scenario::design_digest`: the model, the weights, the design and, for a
//! discrete design, the rate), so a process that runs a scenario file can tell whether a
//! compiled-in gain still belongs to it.

use crate::controller::ControllerSpec;
#[allow(unused_imports)]
use crate::policy::GripPolicy;

/// A precomputed controller table of `K` fingers (two by default; `R = 2K` gain rows) and where
/// its gain came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GainTable<const K: usize = 2, const R: usize = 4> {
    /// FNV-1a 64 digest of the scenario values the gain was designed from.
    pub design_digest: u64,
    /// The controller, with its gain.
    pub spec: ControllerSpec<K, R>,
}

/// The paper's section 6 scenario (`scenarios/paper.toml`).
pub const PAPER_TABLE: GainTable = include!("gains/paper.rs");

/// The paper's controller (the spec of [`PAPER_TABLE`]).
pub const PAPER: ControllerSpec = PAPER_TABLE.spec;

/// Three fingers lift a part no two of them could hold (`scenarios/tripod.toml`).
pub const TRIPOD_TABLE: GainTable<3, 6> = include!("gains/tripod.rs");

/// The three-finger controller (the spec of [`TRIPOD_TABLE`]).
pub const TRIPOD: ControllerSpec<3, 6> = TRIPOD_TABLE.spec;

/// Every three-finger table compiled in, for lookup by scenario name.
pub const ALL_3: &[GainTable<3, 6>] = &[TRIPOD_TABLE];

/// Every two-finger table compiled in, for lookup by scenario name.
pub const ALL: &[GainTable] = &[PAPER_TABLE];
