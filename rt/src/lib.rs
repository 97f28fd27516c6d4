//! What a real-time process of this project needs from Linux, apart from its link:
//!
//! * [`setup`](mod@setup): memory locking, CPU pinning, SCHED_FIFO, the monotonic clock and the
//!   termination flag for SIGINT, SIGTERM and SIGHUP.
//! * [`clock`]: sleeping until an absolute CLOCK_MONOTONIC deadline, integer nanoseconds
//!   (resumed after a signal, or returning early on one).
//! * [`event_log`]: one event type ([`event_log::Event`]) and a bounded, preallocated record
//!   of a loop's events, written from inside the loop without allocating and read after it.

pub mod clock;
pub mod event_log;
pub mod setup;

pub use setup::*;
