//! # grasp-core
//!
//! The controller core of a planar grasp with two fingers, after "Optimal Control of Planar
//! Grasping", and with up to [`forces::MAX_FINGERS`] (the const generic `K` of the model, the
//! grasp and the controller; two by default).
//! `no_std`, allocation-free and panic-free on fixed-size arrays; generic over `f32` (Cortex-M4F)
//! and `f64` (host).
//!
//! The data path reads top to bottom, one module per step:
//!
//! 1. [`model`]: the planar object, its environment and the k contacts; the linear model A, B.
//! 2. [`grasp`]: the grasp matrix G, its pseudo-inverse and the internal-force direction.
//! 3. [`friction`]: friction angles of a fingertip force against the contact normal.
//! 4. [`minmax`]: the exact two-finger min-max of the friction angles over the internal force k.
//! 5. [`policy`]: grip policies that choose k (paper rule, exact min-max, least squeeze); with
//!    more than two fingers, [`forces`]: the force distribution (min-max, least force).
//! 6. [`controller`]: U = U_ff - K (X - X_target), equilibrating part, internal force, command.
//!
//! Beyond two fingers, [`forces`] distributes a wrench over k = 2..=6 contacts within bounds on
//! each normal force, by min-max friction angle (bisection on the angle over a small linear
//! program, tolerance stated) or by least total normal force inside friction cones with a
//! margin (one linear program); a dense two-phase simplex with Bland's rule and a hard pivot cap,
//! on a stack tableau of at most 9 x 33. For k = 2 its min-max agrees with [`minmax`].
//!
//! Gains come precomputed from the host ([`gains`]): nothing here solves a Riccati equation.
//!
//! ```
//! use grasp_core::{controller::Controller, gains};
//! let ctrl = Controller::<f64>::new(&gains::PAPER).unwrap();
//! // At the target the command is the holding force, shared with equal friction angles.
//! let out = ctrl.step(&gains::PAPER.target).unwrap();
//! let total = [out.forces_n[0] + out.forces_n[2], out.forces_n[1] + out.forces_n[3]];
//! assert!((total[0] - 15.0 * 0.3345).abs() < 1e-9);
//! assert!((total[1] - 12.0 * 0.4456).abs() < 1e-9);
//! assert!((out.theta_rad[0] - out.theta_rad[1]).abs() < 1e-9);
//! ```
#![cfg_attr(not(any(test, doctest, feature = "std")), no_std)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::todo,
    clippy::unimplemented,
    clippy::unreachable
)]
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing,
        clippy::panic,
        clippy::needless_range_loop
    )
)]

#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
mod arm_fpu;
pub mod controller;
pub mod forces;
pub mod friction;
pub mod gains;
pub mod grasp;
pub mod minmax;
pub mod model;
pub mod policy;
pub mod real;

pub use real::Real;
