//! # rt-loop
//!
//! The real-time controller process: waits for each sensor sample from the plant over iceoryx2,
//! runs the `grasp-core` controller step, and publishes the fingertip command. Nothing in the
//! loop allocates, locks or logs: per-cycle compute times go into a preallocated histogram and
//! counters, reported when the run ends.

pub mod control;
