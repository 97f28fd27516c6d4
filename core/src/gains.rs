//! Precomputed controller tables, generated on the host from scenario files.
//!
//! Nothing in this crate solves a Riccati equation. Each table is written by
//! `grasp-design gains scenarios/<name>.toml --rust > core/src/gains/<name>.rs`
//! (`scripts/regen-gains` does all of them), and a test of `grasp-design` regenerates every table
//! and fails on any drift between the scenario file and the committed table.

use crate::controller::ControllerSpec;
#[allow(unused_imports)]
use crate::policy::GripPolicy;

/// The paper's section 6 scenario (`scenarios/paper.toml`).
pub const PAPER: ControllerSpec = include!("gains/paper.rs");
