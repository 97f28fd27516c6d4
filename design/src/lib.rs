//! # grasp-design
//!
//! The host side of the grasp controller: LQR gain design (continuous and discrete, with cross
//! term, checked before and after solving), scenario files, the gain tables that `grasp-core`
//! embeds, and the `grasp-design` command line tool (see `grasp-design --help`).

pub mod cli_forces;
pub mod cli_grip;
pub mod cli_lqr;
pub mod cli_minmax;
pub mod gains;
pub mod lqr;
pub mod survey;
