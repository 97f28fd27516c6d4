//! # rt-loop
//!
//! The real-time controller process: waits for each sensor sample from the plant over iceoryx2,
//! runs the `grasp-core` controller step, and publishes the fingertip command. Nothing in the
//! loop allocates, locks or logs: per-cycle compute times go into a preallocated histogram and
//! counters, reported when the run ends.
//!
//! Bad input and faults are handled by the [`supervisor`] (sample screening, sequence tracking,
//! the sensor watchdog and the safe hold) and recorded in a fixed-size [`events`] log; the loop
//! in [`control`] survives the loss of the plant process and waits for a new one.

pub mod control;
pub mod events;
pub mod supervisor;
