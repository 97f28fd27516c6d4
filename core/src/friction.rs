//! Friction angles (paper eq 7, 9, and 10 as NOTES.md note 3 reads it).
//!
//! The friction angle of a fingertip force P against the inward unit normal n is the angle between
//! them: `cos theta = n.P / |P|`. With the contact tangent t = n turned by +90 degrees,
//! `tan theta = |t.P| / (n.P)`, and we evaluate `theta = atan2(|t.P|, n.P)`, which is exact in
//! [0, pi] and well defined when n.P <= 0 (the finger would pull: theta >= 90 degrees).

use crate::real::{dot, perp, Real};

/// Signed tangential and normal components of a force at a contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Components<T> {
    /// t.P: along the contact tangent t = n turned by +90 degrees, N.
    pub tangential_n: T,
    /// n.P: along the inward normal, N; positive when the finger pushes.
    pub normal_n: T,
}

/// Splits a force into its tangential and normal components for the inward unit normal `n`.
#[inline]
pub fn components<T: Real>(n: [T; 2], p: [T; 2]) -> Components<T> {
    Components {
        tangential_n: dot(perp(n), p),
        normal_n: dot(n, p),
    }
}

/// Friction angle in radians, in [0, pi], from the signed components.
///
/// ```
/// use grasp_core::friction::angle_rad;
/// let a: f64 = angle_rad(1.0, 1.0);
/// assert!((a.to_degrees() - 45.0).abs() < 1e-12);
/// assert!((angle_rad(0.0_f64, -1.0) - core::f64::consts::PI).abs() < 1e-12);
/// ```
#[inline]
pub fn angle_rad<T: Real>(tangential: T, normal: T) -> T {
    tangential.abs().atan2_native(normal)
}

/// Friction angle in radians of the force `p` at a contact with inward unit normal `n`.
#[inline]
pub fn angle_of<T: Real>(n: [T; 2], p: [T; 2]) -> T {
    let c = components(n, p);
    angle_rad(c.tangential_n, c.normal_n)
}
