//! Complex Schur decomposition `A = Z T Z*` (Z unitary, T upper triangular) of a small dense
//! matrix: Householder reduction to Hessenberg form, then the single-shift QR iteration with
//! Wilkinson shifts and periodic exceptional shifts.
//!
//! Written here rather than taken from nalgebra because nalgebra 0.33's `Schur` (a real Schur form
//! by the implicit double-shift QR iteration) has no exceptional shifts, and `Schur::new` and the
//! matrix methods `eigenvalues` and `complex_eigenvalues` iterate without bound (they pass
//! `max_niter = 0`, "continues indefinitely until convergence"). On some matrices it does not
//! converge, so those calls never return: the test `nalgebra_schur_does_not_converge_on_these`
//! shows `Schur::try_new` giving up after 100000 iterations on the 6x6 and 8x8 cyclic shifts, a
//! 4x4 zero-diagonal tridiagonal matrix, and the zero matrix of size 3 or more (which it divides
//! by its largest entry, 0, into NaN, so nothing ever converges). This one is bounded and reports
//! failure as `None`.

use nalgebra::DMatrix;
use num_complex::Complex;

/// Complex double precision.
pub(crate) type C64 = Complex<f64>;

/// `A = Z T Z*`, with `Z` unitary and `T` upper triangular (eigenvalues on its diagonal).
#[derive(Debug, Clone)]
pub(crate) struct ComplexSchur {
    /// Unitary Schur vectors.
    pub(crate) z: DMatrix<C64>,
    /// Upper-triangular Schur form.
    pub(crate) t: DMatrix<C64>,
}

impl ComplexSchur {
    /// The eigenvalues, in the order they appear on the diagonal of `T`.
    pub(crate) fn eigenvalues(&self) -> Vec<C64> {
        (0..self.t.nrows()).map(|i| self.t[(i, i)]).collect()
    }
}

/// Schur decomposition of a real matrix (as a complex one).
pub(crate) fn schur_real(a: &DMatrix<f64>) -> Option<ComplexSchur> {
    schur(a.map(|x| C64::new(x, 0.0)))
}

/// Eigenvalues of a real matrix, with real eigenvalues made exactly real and complex ones in
/// exact conjugate pairs (see [`tidy_real_spectrum`]). `None` if the QR iteration failed.
pub(crate) fn eigenvalues_real(a: &DMatrix<f64>) -> Option<Vec<C64>> {
    let scale = a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    schur_real(a).map(|s| tidy_real_spectrum(s.eigenvalues(), scale))
}

/// The eigenvalues of a real matrix come in conjugate pairs; the complex arithmetic leaves a
/// round-off imaginary part on real eigenvalues and pairs that are conjugate only to round-off.
/// Snap imaginary parts below `1e-12 * max(scale, |z|)` to zero, then average each remaining eigenvalue
/// with its nearest conjugate partner. Sorted by real part, then imaginary part.
pub(crate) fn tidy_real_spectrum(mut ev: Vec<C64>, scale: f64) -> Vec<C64> {
    for z in ev.iter_mut() {
        if z.im.abs() <= 1e-12 * scale.max(z.norm()) {
            z.im = 0.0;
        }
    }
    let mut upper: Vec<C64> = ev.iter().copied().filter(|z| z.im > 0.0).collect();
    let mut lower: Vec<C64> = ev.iter().copied().filter(|z| z.im < 0.0).collect();
    let mut out: Vec<C64> = ev.iter().copied().filter(|z| z.im == 0.0).collect();
    if upper.len() == lower.len() {
        while let Some(u) = upper.pop() {
            let mut best = 0;
            let mut best_d = f64::INFINITY;
            for (j, l) in lower.iter().enumerate() {
                let d = (u - l.conj()).norm();
                if d < best_d {
                    best_d = d;
                    best = j;
                }
            }
            let l = lower.swap_remove(best);
            let mid = (u + l.conj()) * 0.5;
            out.push(mid);
            out.push(mid.conj());
        }
    } else {
        out.extend(upper);
        out.extend(lower);
    }
    out.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    out
}

/// Complex Givens rotation `G = [c, s; -conj(s), c]` with `G [a; b] = [r; 0]`.
fn givens(a: C64, b: C64) -> (f64, C64) {
    let na = a.norm();
    let nb = b.norm();
    if nb == 0.0 {
        return (1.0, C64::new(0.0, 0.0));
    }
    if na == 0.0 {
        return (0.0, b.conj() / nb);
    }
    let norm = na.hypot(nb);
    let phase = a / na;
    (na / norm, phase * b.conj() / norm)
}

/// The eigenvalue of `[[a, b], [c, d]]` closest to `d`.
fn wilkinson_shift(a: C64, b: C64, c: C64, d: C64) -> C64 {
    let p = (a - d) * 0.5;
    let bc = b * c;
    let disc = (p * p + bc).sqrt();
    let plus = p + disc;
    let minus = p - disc;
    let den = if plus.norm() >= minus.norm() {
        plus
    } else {
        minus
    };
    if den.norm() == 0.0 {
        d
    } else {
        d - bc / den
    }
}

/// Complex Schur decomposition. `None` if an entry is not finite or the QR iteration did not
/// converge within its iteration budget.
pub(crate) fn schur(a: DMatrix<C64>) -> Option<ComplexSchur> {
    let n = a.nrows();
    if n != a.ncols() {
        return None;
    }
    if a.iter().any(|x| !x.re.is_finite() || !x.im.is_finite()) {
        return None;
    }
    let mut z = DMatrix::<C64>::identity(n, n);
    let scale = a.iter().fold(0.0_f64, |m, x| m.max(x.norm()));
    if n <= 1 || scale == 0.0 {
        return Some(ComplexSchur { z, t: a });
    }
    let mut h = a / C64::new(scale, 0.0);
    hessenberg(&mut h, &mut z);

    let eps = f64::EPSILON;
    let hnorm = h.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
    let max_total = 100 * n + 200;
    let mut total = 0usize;
    let mut iter = 0usize;
    let mut hi = n - 1;
    while hi > 0 {
        // Find the start `l` of the unreduced block ending at `hi`.
        let mut l = hi;
        while l > 0 {
            let mut s = h[(l - 1, l - 1)].norm() + h[(l, l)].norm();
            if s == 0.0 {
                s = hnorm;
            }
            if h[(l, l - 1)].norm() <= eps * s {
                h[(l, l - 1)] = C64::new(0.0, 0.0);
                break;
            }
            l -= 1;
        }
        if l == hi {
            hi -= 1;
            iter = 0;
            continue;
        }
        iter += 1;
        total += 1;
        if total > max_total {
            return None;
        }
        let mu = if iter.is_multiple_of(10) {
            // Exceptional shift: breaks the cycles that a Wilkinson shift can fall into.
            let mut e = h[(hi, hi - 1)].norm();
            if hi >= l + 2 {
                e += h[(hi - 1, hi - 2)].norm();
            }
            h[(hi, hi)] + C64::new(0.75 * e, 0.4 * e)
        } else {
            wilkinson_shift(
                h[(hi - 1, hi - 1)],
                h[(hi - 1, hi)],
                h[(hi, hi - 1)],
                h[(hi, hi)],
            )
        };
        qr_step(&mut h, &mut z, l, hi, mu);
    }
    // Exact zeros below the diagonal, and undo the scaling.
    for j in 0..n {
        for i in (j + 1)..n {
            h[(i, j)] = C64::new(0.0, 0.0);
        }
    }
    let t = h * C64::new(scale, 0.0);
    Some(ComplexSchur { z, t })
}

/// Householder reduction of `h` to upper Hessenberg form, accumulating into `z`.
fn hessenberg(h: &mut DMatrix<C64>, z: &mut DMatrix<C64>) {
    let n = h.nrows();
    for k in 0..n.saturating_sub(2) {
        let alpha = (k + 1..n).map(|i| h[(i, k)].norm_sqr()).sum::<f64>().sqrt();
        if alpha == 0.0 {
            continue;
        }
        let x0 = h[(k + 1, k)];
        let phase = if x0.norm() == 0.0 {
            C64::new(1.0, 0.0)
        } else {
            x0 / x0.norm()
        };
        let mut v: Vec<C64> = (k + 1..n).map(|i| h[(i, k)]).collect();
        v[0] += phase * alpha;
        let beta = v.iter().map(|x| x.norm_sqr()).sum::<f64>();
        if beta == 0.0 {
            continue;
        }
        let f = 2.0 / beta;
        // h <- P h (rows k+1..n), P = I - f v v*.
        for j in 0..n {
            let s: C64 = v
                .iter()
                .enumerate()
                .map(|(i, vi)| vi.conj() * h[(k + 1 + i, j)])
                .sum();
            for (i, vi) in v.iter().enumerate() {
                h[(k + 1 + i, j)] -= *vi * s * f;
            }
        }
        // h <- h P and z <- z P (columns k+1..n).
        for m in [&mut *h, &mut *z] {
            for i in 0..n {
                let s: C64 = v
                    .iter()
                    .enumerate()
                    .map(|(j, vj)| m[(i, k + 1 + j)] * vj)
                    .sum();
                for (j, vj) in v.iter().enumerate() {
                    m[(i, k + 1 + j)] -= s * vj.conj() * f;
                }
            }
        }
        for i in (k + 2)..n {
            h[(i, k)] = C64::new(0.0, 0.0);
        }
    }
}

/// One explicitly shifted QR step on the unreduced Hessenberg block `l..=hi` of `h`, applied as a
/// unitary similarity to the whole of `h` (so that `h` tends to the full Schur form) and
/// accumulated into `z`.
fn qr_step(h: &mut DMatrix<C64>, z: &mut DMatrix<C64>, l: usize, hi: usize, mu: C64) {
    let n = h.nrows();
    for k in l..=hi {
        h[(k, k)] -= mu;
    }
    let mut rots = Vec::with_capacity(hi - l);
    for k in l..hi {
        let (c, s) = givens(h[(k, k)], h[(k + 1, k)]);
        for j in k..n {
            let x = h[(k, j)];
            let y = h[(k + 1, j)];
            h[(k, j)] = x * c + s * y;
            h[(k + 1, j)] = -s.conj() * x + y * c;
        }
        h[(k + 1, k)] = C64::new(0.0, 0.0);
        rots.push((k, c, s));
    }
    for &(k, c, s) in &rots {
        for i in 0..=(k + 1) {
            let x = h[(i, k)];
            let y = h[(i, k + 1)];
            h[(i, k)] = x * c + y * s.conj();
            h[(i, k + 1)] = -x * s + y * c;
        }
        for i in 0..n {
            let x = z[(i, k)];
            let y = z[(i, k + 1)];
            z[(i, k)] = x * c + y * s.conj();
            z[(i, k + 1)] = -x * s + y * c;
        }
    }
    for k in l..=hi {
        h[(k, k)] += mu;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use rand::{Rng, SeedableRng};

    fn check(a: &DMatrix<f64>) -> ComplexSchur {
        let s = schur_real(a).expect("schur converges");
        let n = a.nrows();
        let ac = a.map(|x| C64::new(x, 0.0));
        let back = &s.z * &s.t * s.z.adjoint();
        let scale = a.norm().max(1.0);
        assert!((back - ac).norm() <= 1e-12 * scale, "A = Z T Z*");
        let unit = s.z.adjoint() * &s.z - DMatrix::<C64>::identity(n, n);
        assert!(unit.norm() <= 1e-12, "Z unitary");
        for j in 0..n {
            for i in (j + 1)..n {
                assert_eq!(s.t[(i, j)], C64::new(0.0, 0.0), "T triangular");
            }
        }
        s
    }

    #[test]
    fn random_matrices_decompose() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..300 {
            let n = rng.gen_range(1..=12);
            let s: f64 = 10f64.powi(rng.gen_range(-3..=3));
            let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0) * s);
            let sch = check(&a);
            let tr: C64 = sch.eigenvalues().iter().sum();
            assert!((tr.re - a.trace()).abs() <= 1e-10 * s * n as f64);
            assert!(tr.im.abs() <= 1e-10 * s * n as f64);
        }
    }

    fn cyclic(n: usize) -> DMatrix<f64> {
        let mut cyc = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            cyc[((i + 1) % n, i)] = 1.0;
        }
        cyc
    }

    fn zero_diagonal_tridiagonal() -> DMatrix<f64> {
        let mut tri = DMatrix::<f64>::zeros(4, 4);
        for i in 0..3 {
            tri[(i, i + 1)] = 0.5 + 0.03 * i as f64;
            tri[(i + 1, i)] = 0.5 + 0.03 * i as f64;
        }
        tri
    }

    /// The reason for this module (see its doc): with an iteration bound, nalgebra 0.33's Schur
    /// gives up on these; without one (`Schur::new`, `eigenvalues`) it would never return.
    #[test]
    fn nalgebra_schur_does_not_converge_on_these() {
        let stalls = [
            ("zero 3x3", DMatrix::<f64>::zeros(3, 3)),
            ("zero 6x6", DMatrix::<f64>::zeros(6, 6)),
            ("cyclic 6x6", cyclic(6)),
            ("cyclic 8x8", cyclic(8)),
            ("zero-diagonal tridiagonal 4x4", zero_diagonal_tridiagonal()),
        ];
        for (name, a) in stalls {
            let theirs = nalgebra::Schur::try_new(a.clone(), f64::EPSILON, 100_000);
            assert!(theirs.is_none(), "{name}: nalgebra's Schur converges now");
            check(&a);
        }
    }

    #[test]
    fn matrices_that_stall_plain_francis_converge() {
        // The zero matrix, cyclic shifts and a zero-diagonal tridiagonal matrix (nalgebra's
        // Schur does not converge on the 6x6 and 8x8 cyclic shifts and on this tridiagonal
        // matrix, see above; it does on the 5x5 shift), a companion matrix and a Jordan block.
        let zero = DMatrix::<f64>::zeros(6, 6);
        let s = check(&zero);
        assert!(s.eigenvalues().iter().all(|z| z.norm() == 0.0));
        for n in [5, 6, 8] {
            let cyc = cyclic(n);
            let ev = eigenvalues_real(&cyc).unwrap();
            for z in &ev {
                assert!((z.norm() - 1.0).abs() < 1e-12);
                assert!((z.powu(n as u32) - C64::new(1.0, 0.0)).norm() < 1e-11);
            }
            check(&cyc);
        }
        check(&zero_diagonal_tridiagonal());
        let mut comp = DMatrix::<f64>::zeros(11, 11);
        for i in 1..11 {
            comp[(i, i - 1)] = 1.0;
        }
        comp[(0, 10)] = 1.7748092111017977;
        check(&comp);
        let mut jordan = DMatrix::<f64>::identity(4, 4);
        for i in 0..3 {
            jordan[(i, i + 1)] = 1.0;
        }
        check(&jordan);
    }

    #[test]
    fn tidy_spectrum_pairs_conjugates() {
        let ev = vec![
            C64::new(1.0, 1e-17),
            C64::new(-2.0, 3.0 + 1e-15),
            C64::new(-2.0 + 1e-15, -3.0),
        ];
        let t = tidy_real_spectrum(ev, 3.0);
        assert_eq!(t.len(), 3);
        assert_eq!(t[0], t[1].conj());
        assert!(t[0].im < 0.0);
        assert_eq!(t[2], C64::new(1.0, 0.0));
    }

    #[test]
    fn non_finite_is_refused() {
        let mut a = DMatrix::<f64>::identity(3, 3);
        a[(1, 2)] = f64::NAN;
        assert!(schur_real(&a).is_none());
    }
}
