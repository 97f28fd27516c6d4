//! Lyapunov (`A'X + XA + C = 0`) and Stein (`A'XA - X + C = 0`) equations for real `A` and
//! symmetric `C`, by the Bartels-Stewart method on the complex Schur form `A = Z T Z*`: with
//! `Y = Z* X Z` and `F = Z* C Z` they become `T*Y + YT = -F` and `T*YT - Y = -F`, solved entry by
//! entry in O(n^3) because `T` is triangular.

use super::schur::{schur_real, C64};
use nalgebra::DMatrix;

/// Which of the two equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// Continuous time: `A'X + XA + C = 0`.
    Lyapunov,
    /// Discrete time: `A'XA - X + C = 0`.
    Stein,
}

/// Solve the equation of `kind` for `X` (returned symmetrized). `None` when the Schur form
/// failed or the equation is (numerically) singular: `conj(l_i) + l_j = 0` (Lyapunov) or
/// `conj(l_i) l_j = 1` (Stein) for eigenvalues `l` of `A`. A stable `A` is never singular.
pub(crate) fn solve(kind: Kind, a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let sch = schur_real(a)?;
    let (z, t) = (&sch.z, &sch.t);
    let cc = c.map(|x| C64::new(x, 0.0));
    let f = z.adjoint() * cc * z;
    let tnorm = t.iter().fold(0.0_f64, |m, x| m.max(x.norm()));
    let tiny = 1e3
        * f64::EPSILON
        * match kind {
            Kind::Lyapunov => tnorm.max(f64::MIN_POSITIVE),
            Kind::Stein => 1.0_f64.max(tnorm * tnorm),
        };
    let zero = C64::new(0.0, 0.0);
    let mut y = DMatrix::<C64>::zeros(n, n);
    match kind {
        Kind::Lyapunov => {
            // sum_{k<=i} conj(t_ki) y_kj + sum_{l<=j} y_il t_lj = -f_ij
            for i in 0..n {
                for j in 0..n {
                    let mut rhs = -f[(i, j)];
                    for k in 0..i {
                        rhs -= t[(k, i)].conj() * y[(k, j)];
                    }
                    for l in 0..j {
                        rhs -= y[(i, l)] * t[(l, j)];
                    }
                    let d = t[(i, i)].conj() + t[(j, j)];
                    if d.norm() <= tiny {
                        return None;
                    }
                    y[(i, j)] = rhs / d;
                }
            }
        }
        Kind::Stein => {
            // Row i: conj(t_ii) (Y T)_ij - y_ij = -f_ij - sum_{k<i} conj(t_ki) (Y T)_kj.
            let mut yt = DMatrix::<C64>::zeros(n, n);
            for i in 0..n {
                let tii = t[(i, i)].conj();
                for j in 0..n {
                    let mut rhs = -f[(i, j)];
                    for k in 0..i {
                        rhs -= t[(k, i)].conj() * yt[(k, j)];
                    }
                    let mut partial = zero;
                    for l in 0..j {
                        partial += y[(i, l)] * t[(l, j)];
                    }
                    rhs -= tii * partial;
                    let d = tii * t[(j, j)] - C64::new(1.0, 0.0);
                    if d.norm() <= tiny {
                        return None;
                    }
                    y[(i, j)] = rhs / d;
                }
                for j in 0..n {
                    let mut s = zero;
                    for l in 0..=j {
                        s += y[(i, l)] * t[(l, j)];
                    }
                    yt[(i, j)] = s;
                }
            }
        }
    }
    let x = z * y * z.adjoint();
    let xr = x.map(|v| v.re);
    if xr.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some((&xr + xr.transpose()) * 0.5)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Independent reference: the Kronecker (vectorized) form solved by LU.
    fn kron_solve(kind: Kind, a: &DMatrix<f64>, c: &DMatrix<f64>) -> DMatrix<f64> {
        let n = a.nrows();
        let at = a.transpose();
        let mut m = DMatrix::<f64>::zeros(n * n, n * n);
        // vec(A'X) = (I kron A') vec X; vec(XA) = (A' kron I) vec X; vec(A'XA) = (A' kron A') vec X.
        for p in 0..n {
            for q in 0..n {
                for r in 0..n {
                    for s in 0..n {
                        let row = p * n + q;
                        let col = r * n + s;
                        let v = match kind {
                            Kind::Lyapunov => {
                                let i_kron_at = if p == r { at[(q, s)] } else { 0.0 };
                                let at_kron_i = if q == s { at[(p, r)] } else { 0.0 };
                                i_kron_at + at_kron_i
                            }
                            Kind::Stein => {
                                at[(p, r)] * at[(q, s)] - if row == col { 1.0 } else { 0.0 }
                            }
                        };
                        m[(row, col)] = v;
                    }
                }
            }
        }
        let rhs = DMatrix::from_fn(n * n, 1, |k, _| -c[(k % n, k / n)]);
        let v = m.lu().solve(&rhs).unwrap();
        DMatrix::from_fn(n, n, |i, j| v[(j * n + i, 0)])
    }

    fn random_stable(rng: &mut rand::rngs::StdRng, n: usize, kind: Kind) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let ev = super::super::schur::eigenvalues_real(&a).unwrap();
        match kind {
            Kind::Lyapunov => {
                let m = ev.iter().map(|z| z.re).fold(f64::MIN, f64::max);
                a - DMatrix::identity(n, n) * (m + 0.5)
            }
            Kind::Stein => {
                let r = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
                a * (0.9 / r.max(1e-3))
            }
        }
    }

    #[test]
    fn matches_kronecker_reference() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for kind in [Kind::Lyapunov, Kind::Stein] {
            for _ in 0..100 {
                let n = rng.gen_range(1..=7);
                let a = random_stable(&mut rng, n, kind);
                let w = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
                let c = &w * w.transpose();
                let x = solve(kind, &a, &c).unwrap();
                let xr = kron_solve(kind, &a, &c);
                assert!((&x - &xr).norm() <= 1e-9 * xr.norm().max(1.0), "{kind:?}");
                let res = match kind {
                    Kind::Lyapunov => a.transpose() * &x + &x * &a + &c,
                    Kind::Stein => a.transpose() * &x * &a - &x + &c,
                };
                assert!(res.norm() <= 1e-10 * (x.norm() * a.norm().max(1.0) + c.norm()));
            }
        }
    }

    #[test]
    fn singular_equation_is_refused() {
        // Eigenvalues +1 and -1: conj(1) + (-1) = 0 makes the Lyapunov operator singular.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
        let c = DMatrix::identity(2, 2);
        assert!(solve(Kind::Lyapunov, &a, &c).is_none());
        // Eigenvalue 1 makes the Stein operator singular.
        assert!(solve(Kind::Stein, &a, &c).is_none());
    }
}
