//! # rt-loop
//!
//! The real-time controller process: waits for each sensor sample from the plant over iceoryx2,
//! runs the `grasp-core` controller step, and publishes the fingertip command. The loop locks
//! nothing and logs nothing; its counters, histograms and event log are allocated before it
//! starts, and per-cycle compute times go into the preallocated histograms, reported when the
//! run ends. The one allocation per cycle is iceoryx2's: 0.10 allocates a small object inside
//! every send (`Publisher::loan_uninit`, see grasp-ipc); the fault path (plant lost, liveness
//! checks) allocates too.
//!
//! Bad input and faults are handled by the [`supervisor`] (sample screening, sequence tracking,
//! the sensor watchdog on the controller's clock in real time or on the plant's in lock-step,
//! and the safe hold) and recorded in a fixed-size [`events`] log; the loop in [`control`]
//! survives the loss of the plant process and waits for a new one. [`cli`] checks the command
//! line.

pub mod cli;
pub mod control;
pub mod events;
pub mod supervisor;
