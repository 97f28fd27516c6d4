//! The main job: runs the paper scenario end to end and draws its figures.

pub mod plot;
pub mod trajectory;
