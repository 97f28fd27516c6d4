//! Structure-preserving doubling algorithm (SDA) for the Riccati equation in the form
//! `X = A' X (I + G X)^-1 A + H` with `G`, `H` symmetric positive semidefinite, and the Cayley
//! transform that brings a continuous-time equation `A'X + XA - XGX + H = 0` into that form.
//!
//! References: E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm for
//! continuous-time algebraic Riccati equations", Linear Algebra Appl. 396 (2005); W.-W. Lin and
//! S.-F. Xu, SIAM J. Matrix Anal. Appl. 28 (2006) for the convergence theory.

use nalgebra::DMatrix;

/// Why the doubling iteration stopped without an answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SdaFailure {
    /// No convergence within the iteration budget (or the iterates overflowed): typically the
    /// symplectic pencil has eigenvalues on the unit circle, so no stabilizing solution exists.
    NoConvergence(usize),
    /// `I + G H` or a Cayley-transform matrix was singular.
    Singular(&'static str),
}

/// The iteration budget: the error falls like `rho^(2^k)`, so 100 doublings are far more than
/// any problem with a stabilizing solution needs.
pub(crate) const MAX_ITER: usize = 100;

fn sym(m: DMatrix<f64>) -> DMatrix<f64> {
    (&m + m.transpose()) * 0.5
}

/// Doubling iteration; returns the limit of `H_k`, which is the stabilizing solution when one
/// exists, and the number of doublings used.
pub(crate) fn sda(
    a0: DMatrix<f64>,
    g0: DMatrix<f64>,
    h0: DMatrix<f64>,
) -> Result<(DMatrix<f64>, usize), SdaFailure> {
    let n = a0.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let (mut a, mut g, mut h) = (a0, sym(g0), sym(h0));
    let tol = 4.0 * f64::EPSILON * (n as f64).max(1.0);
    for k in 1..=MAX_ITER {
        let w = &eye + &g * &h;
        let lu = w.lu();
        let wa = lu.solve(&a).ok_or(SdaFailure::Singular("i + g h"))?;
        let wg = lu.solve(&g).ok_or(SdaFailure::Singular("i + g h"))?;
        let h_next = sym(&h + a.transpose() * &h * &wa);
        let g_next = sym(&g + &a * wg * a.transpose());
        let a_next = &a * wa;
        if h_next
            .iter()
            .chain(g_next.iter())
            .chain(a_next.iter())
            .any(|x| !x.is_finite())
        {
            return Err(SdaFailure::NoConvergence(k));
        }
        let change = (&h_next - &h).norm();
        let size = h_next.norm();
        a = a_next;
        g = g_next;
        h = h_next;
        if change <= tol * size {
            return Ok((h, k));
        }
    }
    Err(SdaFailure::NoConvergence(MAX_ITER))
}

/// `(A0, G0, H0)`: the data of a Riccati equation in the form that [`sda`] takes.
pub(crate) type Triple = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// Cayley transform of the continuous-time equation `A'X + XA - XGX + H = 0` (G, H symmetric
/// PSD) with parameter `gamma > 0`, giving `(A0, G0, H0)` for [`sda`] with the same stabilizing
/// solution. With `Ag = A - gamma I` and `V = Ag + G Ag^-T H`:
/// `A0 = I + 2 gamma V^-1`, `G0 = 2 gamma V^-1 G Ag^-T`, `H0 = 2 gamma V^-T H Ag^-1`.
/// (Derivation: the pencil `(Ham + gamma I) - mu (Ham - gamma I)` of the Hamiltonian `Ham` is
/// brought to the standard symplectic form `[A0, 0; -H0, I] - mu [I, G0; 0, A0']`; the Cayley map
/// sends the left half plane into the unit disc. `G0` and `H0` are PSD for every `gamma > 0`.)
pub(crate) fn cayley(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    h: &DMatrix<f64>,
    gamma: f64,
) -> Result<Triple, SdaFailure> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let ag = a - &eye * gamma;
    let ag_lu = ag.clone().lu();
    let agt_lu = ag.transpose().lu();
    let ai_g = ag_lu.solve(g).ok_or(SdaFailure::Singular("a - gamma i"))?; // Ag^-1 G
    let ait_h = agt_lu.solve(h).ok_or(SdaFailure::Singular("a - gamma i"))?; // Ag^-T H
    let v = &ag + g * &ait_h;
    let vinv = v
        .try_inverse()
        .ok_or(SdaFailure::Singular("cayley transform"))?;
    let two_g = 2.0 * gamma;
    let a0 = &eye + &vinv * two_g;
    let g0 = sym(&vinv * ai_g.transpose() * two_g);
    let h0 = sym(vinv.transpose() * ait_h.transpose() * two_g);
    Ok((a0, g0, h0))
}

/// A Cayley parameter for which `A - gamma I` is well conditioned: twice a bound on the
/// spectral radius of the Hamiltonian `[A, -G; -H, -A']`, so `|eig(A)| <= gamma / 2`.
pub(crate) fn cayley_gamma(a: &DMatrix<f64>, g: &DMatrix<f64>, h: &DMatrix<f64>) -> f64 {
    let bound = a.norm().max((g.norm() * h.norm()).sqrt());
    if bound > 0.0 && bound.is_finite() {
        2.0 * bound
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn scalar_dare_and_care() {
        // DARE x = a^2 x / (1 + g x) + h with a = 2, g = 1, h = 1: x^2 - 4x - 1 = 0 -> 2 + sqrt(5).
        let m = |v: f64| DMatrix::from_element(1, 1, v);
        let (x, _) = sda(m(2.0), m(1.0), m(1.0)).unwrap();
        assert!((x[(0, 0)] - (2.0 + 5f64.sqrt())).abs() < 1e-12);
        // CARE 2 a x - g x^2 + h = 0 with a = 1, g = 1, h = 1: x = 1 + sqrt(2).
        let (a0, g0, h0) = cayley(&m(1.0), &m(1.0), &m(1.0), 3.0).unwrap();
        let (x, _) = sda(a0, g0, h0).unwrap();
        assert!((x[(0, 0)] - (1.0 + 2f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn marginal_problem_does_not_converge_to_a_stabilizing_answer() {
        // a = 1 (DARE), h = 0: eigenvalue of the pencil on the unit circle when g = 0.
        let m = |v: f64| DMatrix::from_element(1, 1, v);
        let r = sda(m(1.0), m(0.0), m(1.0));
        assert!(matches!(r, Err(SdaFailure::NoConvergence(_))));
    }
}
