//! # plant-sim
//!
//! Simulated plant for the two-finger planar grasp controller: the rigid object in its
//! environment springs ([`dynamics`]), driven by fingertip forces through Coulomb point contacts
//! ([`contact`]) and observed through an optional noisy, quantised sensor ([`sensor`]). The run
//! loop ([`run`]) injects faults ([`faults`]) and records what it saw of the controller
//! ([`health`]).

pub mod contact;
pub mod dynamics;
pub mod faults;
pub mod health;
pub mod hold;
pub mod pacer;
pub mod run;
pub mod sensor;
