//! The main job: runs the paper scenario end to end and draws its figures.

pub mod controller;
pub mod plot;
pub mod trajectory;
