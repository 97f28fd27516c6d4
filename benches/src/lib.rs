//! # benches
//!
//! Benchmarks of the grasp controller, measured the same way on any Linux machine, side by side
//! with the floor of the transport and the usual alternatives:
//!
//! * compute (criterion bench `compute`): the controller step in `f32` and `f64`, the min-max
//!   alone, each grip policy, and two baselines on the same problems: a golden-section search over
//!   k for the min-max and the least-squeeze LP solved by Clarabel ([`baselines`]);
//! * IPC round trips on two cores (binary `ipc-latency`): the full loop against the real `rt-loop`
//!   binary, a raw iceoryx2 ping-pong (the floor), a Unix domain socket and UDP on loopback;
//! * loop timing (binary `loop-timing`): wake-up lateness and deadline misses of `plant-sim
//!   --mode realtime` against `rt-loop` at 1 kHz and 10 kHz, next to `cyclictest`;
//! * k-finger force distribution (binary `forces-bench`): `grasp_core::forces` against Clarabel on
//!   the same random grasps ([`forces_ref`]), per k, with the median and percentiles of each;
//! * the report (binary `bench-report`): `report.json`, `BENCHMARKS.md` and the latency plot.
//!
//! `scripts/bench` runs all of it.

pub mod baselines;
pub mod error;
pub mod forces_ref;
pub mod machine;
pub mod paths;
pub mod plot;
pub mod problems;
pub mod report;
pub mod stats;
pub mod wire;

pub use error::BenchError;
