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
    /// Sine and cosine computed in this type's own arithmetic. For `f32` no step goes through
    /// `f64` (libm's `sinf`/`cosf` do, which costs double-precision soft-float on a Cortex-M4F);
    /// `f64` keeps `ComplexField::sin_cos`.
    fn sin_cos_native(self) -> (Self, Self);
    /// Tangent in this type's own arithmetic (`f32`: the quotient of [`Real::sin_cos_native`];
    /// libm's `tanf` also goes through `f64`).
    fn tan_native(self) -> Self;
    /// `atan2(self, x)`, the angle of the point `(x, self)`, in [-pi, pi]. For `f32` with
    /// `x > 0` it is `atan(|self| / x)` with the sign of `self`, which is exactly what libm's
    /// `atan2f` computes there, without its special-case tests (a third of its instructions);
    /// for `f64` with `x > 0` the same with libm's `atan` (the bits of libm's `atan2`);
    /// otherwise `RealField::atan2`.
    fn atan2_native(self, x: Self) -> Self;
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
    #[inline]
    fn sin_cos_native(self) -> (Self, Self) {
        sin_cos_f32(self)
    }
    #[inline]
    fn tan_native(self) -> Self {
        let (s, c) = sin_cos_f32(self);
        s / c
    }
    #[inline]
    fn atan2_native(self, x: Self) -> Self {
        if x > 0.0 {
            let z = nalgebra::ComplexField::atan(self.abs() / x);
            if self.is_sign_negative() {
                -z
            } else {
                z
            }
        } else {
            RealField::atan2(self, x)
        }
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
    #[inline]
    fn sin_cos_native(self) -> (Self, Self) {
        nalgebra::ComplexField::sin_cos(self)
    }
    #[inline]
    fn tan_native(self) -> Self {
        nalgebra::ComplexField::tan(self)
    }
    #[inline]
    fn atan2_native(self, x: Self) -> Self {
        // For x > 0 this is what libm's `atan2` computes, without its special-case tests (the
        // same bits); a sixth of the step's time on the host. Elsewhere, `RealField::atan2`.
        if x > 0.0 {
            let z = libm::atan(self.abs() / x);
            if self.is_sign_negative() {
                -z
            } else {
                z
            }
        } else {
            RealField::atan2(self, x)
        }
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

/// The larger of two numbers; the other one when one is NaN (IEEE 754 maxNum, like libm's
/// `fmax`). Inline comparisons: on the Cortex-M4F (no VMAXNM) `f32::max` is a call to `fmaxf`.
#[inline]
pub fn max<T: Real>(x: T, y: T) -> T {
    #[allow(clippy::eq_op)] // x != x: x is NaN
    let x_nan = x != x;
    if x_nan || x < y {
        y
    } else {
        x
    }
}

/// The smaller of two numbers; the other one when one is NaN (IEEE 754 minNum, like libm's
/// `fmin`). Inline comparisons, see [`max`].
#[inline]
pub fn min<T: Real>(x: T, y: T) -> T {
    #[allow(clippy::eq_op)] // y != y: y is NaN
    let y_nan = y != y;
    if y_nan || x < y {
        x
    } else {
        y
    }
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

/// Sine and cosine of an `f32` in `f32` arithmetic only (no `f64` step, no FMA).
///
/// Cody-Waite reduction by multiples of pi/4 with a three-part pi/4, then the minimax
/// polynomials of Cephes `sinf`/`cosf` on [-pi/4, pi/4] and the octant's swap and signs.
/// Within 2 ulp of the exact values for |x| <= 4096 (see the tests); beyond that the reduction
/// loses accuracy, but both values stay within [-1, 1] in magnitude up to rounding.
/// NaN gives NaN.
fn sin_cos_f32(x: f32) -> (f32, f32) {
    const FOUR_OVER_PI: f32 = 1.273_239_5;
    const DP1: f32 = 0.785_156_25;
    const DP2: f32 = 2.418_756_5e-4;
    const DP3: f32 = 3.774_895e-8;
    let ax = x.abs();
    // Octant index, rounded up to even so that the remainder lies in [-pi/4, pi/4]. The cast
    // saturates (and maps NaN to 0), so this never overflows for j < u32::MAX.
    let mut j = (ax * FOUR_OVER_PI) as u32;
    j = j.saturating_add(j & 1);
    let y = j as f32;
    let r = ((ax - y * DP1) - y * DP2) - y * DP3;
    // r can pass pi/4 by a rounding of j; outside the accurate range it can go far. Keeping it
    // within [-1, 1] (where the polynomials stay within [-1, 1]) bounds the values without
    // touching the accurate range (the comparisons are false for NaN, which passes through).
    let r = r.clamp(-1.0, 1.0);
    let z = r * r;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * r + r;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    let (sv, cv) = match j & 7 {
        0 => (s, c),
        2 => (c, -s),
        4 => (-s, -c),
        _ => (-c, s),
    };
    (if x < 0.0 { -sv } else { sv }, cv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit patterns across the whole range, with the special values in.
    fn sweep_f64() -> impl Iterator<Item = f64> {
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e-300,
            1e300,
        ];
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let random = (0..20_000).map(move |_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            f64::from_bits(state)
        });
        let plain = (-400..=400).map(|i| f64::from(i) * 0.0173);
        special
            .into_iter()
            .chain(plain)
            .chain(random)
            .filter(|v| !v.is_nan())
    }

    #[test]
    fn f64_atan2_for_positive_x_is_libm_atan2_to_the_bit() {
        let xs: Vec<f64> = sweep_f64()
            .filter(|x| *x > 0.0)
            .step_by(5)
            .take(60)
            .collect();
        let mut n = 0;
        for y in sweep_f64() {
            for &x in &xs {
                let (got, want) = (y.atan2_native(x), libm::atan2(y, x));
                assert_eq!(got.to_bits(), want.to_bits(), "atan2({y:e}, {x:e})");
                n += 1;
            }
        }
        assert!(n > 1_000_000);
    }

    fn ulps(a: f32, b: f32) -> u64 {
        let ord = |x: f32| -> i64 {
            let b = x.to_bits();
            if b >> 31 == 1 {
                -i64::from(b & 0x7fff_ffff) - 1
            } else {
                i64::from(b)
            }
        };
        ord(a).abs_diff(ord(b))
    }

    #[test]
    fn f32_sin_cos_is_within_2_ulp_of_the_exact_values() {
        let mut worst = (0u64, 0.0f32);
        let mut check = |x: f32| {
            let (s, c) = sin_cos_f32(x);
            let (es, ec) = ((x as f64).sin() as f32, (x as f64).cos() as f32);
            for (got, want) in [(s, es), (c, ec)] {
                // Near a zero the relative ulp is meaningless: use the absolute error there.
                let u = if want.abs() < 1e-3 {
                    ((got - want).abs() / f32::EPSILON * 1e3) as u64 / 1000
                } else {
                    ulps(got, want)
                };
                if u > worst.0 {
                    worst = (u, x);
                }
            }
        };
        for i in 0..2_000_000u32 {
            check(-4096.0 + 8192.0 * (i as f32) / 2_000_000.0);
        }
        for i in 0..2_000_000u32 {
            check(-4.0 + 8.0 * (i as f32) / 2_000_000.0);
        }
        let mut b = 0x3000_0000u32; // every 97th f32 from 4.7e-10 up to 4096
        while f32::from_bits(b) <= 4096.0 {
            check(f32::from_bits(b));
            check(-f32::from_bits(b));
            b += 97;
        }
        println!("worst {} ulp at {}", worst.0, worst.1);
        assert!(worst.0 <= 2, "{} ulp at {}", worst.0, worst.1);
    }

    #[test]
    fn f32_sin_cos_stays_bounded_far_out() {
        for x in [1e5f32, 3e7, 1e20, f32::MAX, -1e30] {
            let (s, c) = sin_cos_f32(x);
            assert!(
                s.abs() <= 1.0 + 1e-6 && c.abs() <= 1.0 + 1e-6,
                "{x}: {s} {c}"
            );
        }
        assert!(sin_cos_f32(f32::NAN).0.is_nan());
    }
}
