//! The scalar type: `f32` on the microcontroller, `f64` on the host.

use nalgebra::RealField;

/// A real scalar the controller can run in: implemented for `f32` and `f64`.
pub trait Real: RealField + Copy {
    /// Converts an `f64` constant into this type (rounding to nearest for `f32`).
    fn c(x: f64) -> Self;
    /// Converts to `f64` (exact for both implementations).
    fn to_f64(self) -> f64;
    /// A tolerance a few hundred ulps wide around 1, used to tell ties from real improvements.
    fn tie_tolerance() -> Self;
}

impl Real for f32 {
    #[inline]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline]
    fn tie_tolerance() -> Self {
        64.0 * f32::EPSILON
    }
}

impl Real for f64 {
    #[inline]
    fn c(x: f64) -> Self {
        x
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn tie_tolerance() -> Self {
        64.0 * f64::EPSILON
    }
}

/// Dot product of two plane vectors.
#[inline]
pub fn dot<T: Real>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

/// The vector turned by +90 degrees: the contact tangent of a normal.
#[inline]
pub fn perp<T: Real>(a: [T; 2]) -> [T; 2] {
    [-a[1], a[0]]
}

/// Rotates a plane vector by the angle whose sine and cosine are given.
#[inline]
pub fn rotate<T: Real>(v: [T; 2], sin: T, cos: T) -> [T; 2] {
    [cos * v[0] - sin * v[1], sin * v[0] + cos * v[1]]
}

/// Euclidean norm of a plane vector.
#[inline]
pub fn norm<T: Real>(v: [T; 2]) -> T {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

/// `x > 0`, false for NaN: `!is_positive(x)` reads "zero, negative or not a number".
#[inline]
pub fn is_positive<T: Real>(x: T) -> bool {
    x > T::zero()
}
