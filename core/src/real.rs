//! The scalar type: `f32` on the microcontroller, `f64` on the host.

use nalgebra::RealField;

/// A real scalar the controller can run in: implemented for `f32` and `f64`.
pub trait Real: RealField + Copy {
    /// 2.
    const TWO: Self;
    /// 4.
    const FOUR: Self;
    /// Positive infinity.
    const INFINITY: Self;
    /// Converts an `f64` constant into this type (rounding to nearest, ties to even, for `f32`).
    ///
    /// For `f32` this is done on the bits with integer operations ([`f64_to_f32`]), so a build for
    /// a single-precision FPU links no double-precision soft-float routine.
    fn c(x: f64) -> Self;
    /// Converts to `f64` (exact for both implementations).
    fn to_f64(self) -> f64;
    /// A tolerance a few hundred ulps wide around 1, used to tell ties from real improvements.
    fn tie_tolerance() -> Self;
    /// The correctly rounded square root: the FPU's `vsqrt.f32` on a hard-float Arm target,
    /// libm's (also correctly rounded, so the results agree bit for bit) elsewhere.
    fn root(self) -> Self;
}

impl Real for f32 {
    const TWO: Self = 2.0;
    const FOUR: Self = 4.0;
    const INFINITY: Self = f32::INFINITY;
    #[inline]
    fn c(x: f64) -> Self {
        f64_to_f32(x)
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f32_to_f64(self)
    }
    #[inline]
    fn tie_tolerance() -> Self {
        64.0 * f32::EPSILON
    }
    #[inline]
    fn root(self) -> Self {
        sqrt_f32(self)
    }
}

#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
use crate::arm_fpu::sqrt_f32;

#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
fn sqrt_f32(x: f32) -> f32 {
    libm::sqrtf(x)
}

impl Real for f64 {
    const TWO: Self = 2.0;
    const FOUR: Self = 4.0;
    const INFINITY: Self = f64::INFINITY;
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
    #[inline]
    fn root(self) -> Self {
        libm::sqrt(self)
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
    (v[0] * v[0] + v[1] * v[1]).root()
}

/// `x > 0`, false for NaN: `!is_positive(x)` reads "zero, negative or not a number".
#[inline]
pub fn is_positive<T: Real>(x: T) -> bool {
    x > T::zero()
}

/// `x as f32` (round to nearest, ties to even; NaN stays NaN) computed on the bits with integer
/// operations only.
///
/// ```
/// use grasp_core::real::f64_to_f32;
/// for x in [0.1, -1.3202e-3, 1e-40, 3.5e38, f64::MIN_POSITIVE, 16777217.0] {
///     assert_eq!(f64_to_f32(x).to_bits(), (x as f32).to_bits());
/// }
/// ```
pub fn f64_to_f32(x: f64) -> f32 {
    let b = x.to_bits();
    let sign = ((b >> 32) as u32) & 0x8000_0000;
    let exp = ((b >> 52) & 0x7ff) as i32;
    let man = b & 0x000f_ffff_ffff_ffff;
    if exp == 0x7ff {
        if man == 0 {
            return f32::from_bits(sign | 0x7f80_0000);
        }
        return f32::from_bits(sign | 0x7fc0_0000 | ((man >> 29) as u32));
    }
    if exp == 0 {
        // f64 subnormals lie far below half the least f32 subnormal.
        return f32::from_bits(sign);
    }
    let e = exp - 1023;
    let full = man | (1u64 << 52);
    let round = |m: u64, shift: u32| -> u64 {
        let q = m >> shift;
        let rem = m & ((1u64 << shift) - 1);
        let half = 1u64 << (shift - 1);
        if rem > half || (rem == half && q & 1 == 1) {
            q + 1
        } else {
            q
        }
    };
    if e >= -126 {
        let mut m = round(full, 29);
        let mut e32 = e + 127;
        if m == 1 << 24 {
            m >>= 1;
            e32 += 1;
        }
        if e32 >= 255 {
            return f32::from_bits(sign | 0x7f80_0000);
        }
        return f32::from_bits(sign | ((e32 as u32) << 23) | ((m as u32) & 0x007f_ffff));
    }
    // An f32 subnormal (or zero): units of 2^-149.
    let shift = (29 - 126 - e) as u32;
    if shift >= 63 {
        return f32::from_bits(sign);
    }
    // A carry into bit 23 gives the least normal number, whose bits are the same.
    f32::from_bits(sign | round(full, shift) as u32)
}

/// `x as f64` (exact) computed on the bits with integer operations only.
pub fn f32_to_f64(x: f32) -> f64 {
    let b = x.to_bits();
    let sign = u64::from(b & 0x8000_0000) << 32;
    let exp = (b >> 23) & 0xff;
    let man = u64::from(b & 0x007f_ffff);
    if exp == 0xff {
        return f64::from_bits(sign | 0x7ff0_0000_0000_0000 | (man << 29));
    }
    if exp == 0 {
        if man == 0 {
            return f64::from_bits(sign);
        }
        // Normalise the subnormal: value = man 2^-149 = 1.f 2^(p - 149), p its top bit.
        let p = 63 - man.leading_zeros();
        let m = (man << (52 - p)) & 0x000f_ffff_ffff_ffff;
        let e = u64::from(p) + 1023 - 149;
        return f64::from_bits(sign | (e << 52) | m);
    }
    let e = u64::from(exp) + 1023 - 127;
    f64::from_bits(sign | (e << 52) | (man << 29))
}
