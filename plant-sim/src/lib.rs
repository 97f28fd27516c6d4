//! # plant-sim
//!
//! Simulated plant for the planar grasp controller: the rigid object in its environment springs
//! ([`dynamics`]), driven by the fingertip forces of k = 2 to 6 fingers through Coulomb point
//! contacts ([`contact`], one model per contact) and observed through an optional noisy,
//! quantised sensor ([`sensor`]).
//!
//! The process's loop ([`run`]) is a thin shell of I/O around parts with one concern each:
//! pacing ([`pacer`]), fault injection ([`faults`], [`faulty_link`]), waiting for the
//! controller's answer ([`reply`]), the choice of the command to apply ([`hold`], a pure state
//! machine), what each period leaves behind ([`recorder`], [`health`]) and the output files
//! ([`output`]). [`cli`] checks the command line's durations, [`progress`] prints the progress
//! line.

pub mod cli;
pub mod contact;
pub mod dynamics;
pub mod faults;
pub mod faulty_link;
pub mod health;
pub mod hold;
pub mod output;
pub mod pacer;
pub mod progress;
pub mod recorder;
pub mod reply;
pub mod run;
pub mod sensor;
