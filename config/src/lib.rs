//! The configuration of a grasp run, shared by every process and tool of the project.
//!
//! * [`scenario`]: the scenario file (TOML): object, environment, contacts, friction, LQR
//!   weights, rate, grip policy, run, plant, watchdog. Errors name the field.
//! * [`faults`]: the fault grammar of plant-sim's fault injection.
//! * [`gains`]: the gain a process runs on, precomputed on the host: a gains file written by
//!   `grasp-design gains SCENARIO --out FILE`, or a table compiled into grasp-core; both carry
//!   the digest of the scenario values they were designed from, and a stale one is refused.

pub mod faults;
pub mod gains;
pub mod scenario;

pub use faults::{FaultKind, FaultSpec, FaultWhen, FaultsSection};
pub use gains::{GainSource, GainsError, GainsFile};
pub use scenario::{Scenario, ScenarioError, TimeoutAction, TimingMode};
