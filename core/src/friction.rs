//! Friction angles (paper eq 7, 9, and 10 as NOTES.md note 3 reads it).
//!
//! The friction angle of a fingertip force P against the inward unit normal n is the angle between
//! them: `cos theta = n.P / |P|`. With the contact tangent t = n turned by +90 degrees,
//! `tan theta = |t.P| / (n.P)`, and we evaluate `theta = atan2(|t.P|, n.P)`, which is exact in
//! [0, pi] and well defined when n.P <= 0 (the finger would pull: theta >= 90 degrees).
//!
//! ## A vanished force
//!
//! When the fingertip force vanishes (`t.P = n.P = 0`) the angle between P and n is undefined, and
//! `atan2` would give 0 (or pi for a normal component of -0): a vanished force would read as a
//! perfect grip. Its friction angle is defined as **90 degrees**, everywhere in this crate
//! ([`angle_rad`], [`crate::minmax::pseudo_angle`], [`crate::minmax::Line::cos`], and through
//! them the policies and the controller step). That is the physical reading: a finger that
//! exerts no force does not push (the normal component is 0, as for a purely tangential force,
//! whose angle is 90 degrees too), but it does not have to pull either (above 90 degrees). So
//! the rule is simply `n.P = 0 <=> theta = 90 degrees`, with or without a tangential part; it
//! keeps `theta < 90 degrees <=> the finger pushes` true for every force, and a vanished force is
//! never inside a friction cone (which is narrower than 90 degrees), so no policy or status can
//! count it as a grip. Only exact zeros are caught: a force of rounding-noise size keeps its
//! computed direction (no tolerance would be right for every force scale).

use crate::real::{dot, is_positive, perp, Real};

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

/// Friction angle in radians, in [0, pi], from the signed components; 90 degrees for a vanished
/// force (see the module doc).
///
/// ```
/// use grasp_core::friction::angle_rad;
/// use core::f64::consts::{FRAC_PI_2, PI};
/// let a: f64 = angle_rad(1.0, 1.0);
/// assert!((a.to_degrees() - 45.0).abs() < 1e-12);
/// assert!((angle_rad(0.0_f64, -1.0) - PI).abs() < 1e-12);
/// assert_eq!(angle_rad(0.0_f64, 0.0), FRAC_PI_2);
/// ```
#[inline]
pub fn angle_rad<T: Real>(tangential: T, normal: T) -> T {
    let t = tangential.abs();
    // The usual case first, so that it costs no more than atan2 alone (its own test of the sign
    // of the normal component folds into this one).
    if is_positive(normal) {
        t.atan2_native(normal)
    } else if normal == T::zero() {
        // atan2(|t|, +-0) is already pi/2 for t != 0; only t = 0 needs the definition.
        T::frac_pi_2()
    } else {
        t.atan2_native(normal)
    }
}

/// Friction angle in radians of the force `p` at a contact with inward unit normal `n`.
#[inline]
pub fn angle_of<T: Real>(n: [T; 2], p: [T; 2]) -> T {
    let c = components(n, p);
    angle_rad(c.tangential_n, c.normal_n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn a_vanished_force_has_the_friction_angle_90_degrees() {
        for (t, n) in [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0)] {
            assert_eq!(angle_rad::<f64>(t, n), FRAC_PI_2, "({t:?}, {n:?})");
            assert_eq!(
                angle_rad::<f32>(t as f32, n as f32),
                core::f32::consts::FRAC_PI_2
            );
        }
        assert_eq!(angle_of::<f64>([0.0, 1.0], [0.0, 0.0]), FRAC_PI_2);
        assert_eq!(angle_of::<f64>([0.6, -0.8], [-0.0, 0.0]), FRAC_PI_2);
    }

    #[test]
    fn the_definition_is_the_value_of_a_purely_tangential_force() {
        // n.P = 0 gives 90 degrees with or without a tangential part: the vanished force is the
        // same case, not a special value. Bit for bit what atan2 gives for t != 0.
        for t in [1e-30, 1.0, -3.5, 1e30] {
            assert_eq!(angle_rad::<f64>(t, 0.0), FRAC_PI_2);
            assert_eq!(angle_rad::<f64>(t, -0.0), FRAC_PI_2);
            assert_eq!(libm::atan2(f64::abs(t), 0.0), FRAC_PI_2);
            let t32 = t as f32;
            assert_eq!(angle_rad::<f32>(t32, 0.0), libm::atan2f(t32.abs(), 0.0));
        }
        // Both sides of the pushing boundary stay where they were.
        assert!(angle_rad::<f64>(0.0, 1e-300) == 0.0);
        assert!((angle_rad::<f64>(0.0, -1e-300) - core::f64::consts::PI).abs() < 1e-15);
    }
}
