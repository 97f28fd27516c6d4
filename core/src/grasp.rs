//! The planar grasp matrix and the force decomposition (paper eq 3-5 and 8), for `K` fingers.
//!
//! For two contacts at `r_i = (x_i, y_i)` the planar grasp matrix (NOTES.md note 4) is
//! `G = [G_1 G_2]`, `G_i = [[1, 0], [0, 1], [-y_i, x_i]]` (3x4), mapping the fingertip forces
//! `[f1x, f1y, f2x, f2y]` to the object wrench `[Fx, Fy, tau]`. Every fingertip force splits into
//! the minimum-norm (equilibrating) part `G+ G f` and a null-space part; for two fingers the null
//! space is the single internal force along the contact line, `[k u, -k u]` with
//! `u = (r1 - r2)/|r1 - r2|` (eq 8): `G [u; -u] = 0` because `u` is parallel to `r1 - r2`.
//!
//! Everything here is in the object frame, where the geometry is constant; the controller turns
//! the forces into the object frame and back, so nothing is recomputed per step.

use crate::model::{GraspModel, ModelError};
use crate::real::{is_positive, norm, perp, Real};

/// The constant object-frame geometry of a grasp with `K` fingers (two by default) and `R = 2K`
/// force components (checked at compile time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp<T, const K: usize = 2, const R: usize = 4> {
    /// Pseudo-inverse `G+ = G' (G G')^-1`, R x 3.
    pub pinv: [[T; 3]; R],
    /// Projector onto the row space of G: `G+ G`, R x R (symmetric).
    pub projector: [[T; R]; R],
    /// Unit direction `u12 = (r1 - r2)/|r1 - r2|` of the first two contacts: the internal-force
    /// direction of a two-finger grasp.
    pub u: [T; 2],
    /// Contact points, m.
    pub positions_m: [[T; 2]; K],
    /// Inward unit normals.
    pub normals: [[T; 2]; K],
    /// Contact tangents, each normal turned by +90 degrees.
    pub tangents: [[T; 2]; K],
}

/// The grasp matrix `G` (3x4) for contact points `r1`, `r2`.
pub fn grasp_matrix<T: Real>(r1: [T; 2], r2: [T; 2]) -> [[T; 4]; 3] {
    grasp_matrix_k(&[r1, r2])
}

/// The grasp matrix `G = [G_1 ... G_K]` (3 x R, R = 2K) for contact points `r`.
pub fn grasp_matrix_k<T: Real, const K: usize, const R: usize>(r: &[[T; 2]; K]) -> [[T; R]; 3] {
    const { assert!(R == 2 * K, "R must be 2K") };
    let (z, o) = (T::zero(), T::one());
    let mut g = [[z; R]; 3];
    for (i, ri) in r.iter().enumerate() {
        let cols = [[o, z, -ri[1]], [z, o, ri[0]]];
        for (j, col) in cols.iter().enumerate() {
            for (row, v) in g.iter_mut().zip(col.iter()) {
                if let Some(dst) = row.get_mut(2 * i + j) {
                    *dst = *v;
                }
            }
        }
    }
    g
}

impl<T: Real, const K: usize, const R: usize> Grasp<T, K, R> {
    /// Builds the geometry of a validated model.
    ///
    /// `det(G G') = K^2 sum_i |r_i - r_mean|^2`, so G has full row rank exactly when the points
    /// do not all coincide (for two fingers `2 |r1 - r2|^2`).
    pub fn new(model: &GraspModel<T, K>) -> Result<Self, ModelError> {
        const { assert!(R == 2 * K, "R must be 2K") };
        let positions_m = model.contacts.map(|c| c.position_m);
        let (r1, r2) = match (positions_m.first(), positions_m.get(1)) {
            (Some(a), Some(b)) => (*a, *b),
            _ => return Err(ModelError::CoincidentContacts),
        };
        let d = [r1[0] - r2[0], r1[1] - r2[1]];
        let len = norm(d);
        if !is_positive(len) {
            return Err(ModelError::CoincidentContacts);
        }
        let g: [[T; R]; 3] = grasp_matrix_k(&positions_m);
        // G G' (3x3, symmetric).
        let mut m = [[T::zero(); 3]; 3];
        for (i, mi) in m.iter_mut().enumerate() {
            for (j, mij) in mi.iter_mut().enumerate() {
                let mut s = T::zero();
                for c in 0..R {
                    s += at(&g, i, c) * at(&g, j, c);
                }
                *mij = s;
            }
        }
        let inv = inverse3(&m).ok_or(ModelError::CoincidentContacts)?;
        // G+ = G' inv.
        let mut pinv = [[T::zero(); 3]; R];
        for (r, row) in pinv.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                let mut s = T::zero();
                for k in 0..3 {
                    s += at(&g, k, r) * at(&inv, k, c);
                }
                *v = s;
            }
        }
        let mut projector = [[T::zero(); R]; R];
        for (r, row) in projector.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                let mut s = T::zero();
                for k in 0..3 {
                    s += at(&pinv, r, k) * at(&g, k, c);
                }
                *v = s;
            }
        }
        let normals = model.contacts.map(|c| c.normal);
        Ok(Self {
            pinv,
            projector,
            u: [d[0] / len, d[1] / len],
            positions_m,
            normals,
            tangents: normals.map(perp),
        })
    }

    /// Minimum-norm fingertip forces `G+ w` for the object-frame wrench `w`.
    pub fn min_norm_forces(&self, w: [T; 3]) -> [T; R] {
        let mut f = [T::zero(); R];
        for (fi, row) in f.iter_mut().zip(self.pinv.iter()) {
            *fi = row[0] * w[0] + row[1] * w[1] + row[2] * w[2];
        }
        f
    }

    /// The equilibrating part `G+ G f` of fingertip forces `f` (object frame).
    pub fn equilibrating(&self, f: [T; R]) -> [T; R] {
        let mut out = [T::zero(); R];
        for (o, row) in out.iter_mut().zip(self.projector.iter()) {
            // Summed left to right from the first product, as `p0 f0 + p1 f1 + ...` is.
            let mut terms = row.iter().zip(f.iter()).map(|(p, x)| *p * *x);
            let first = terms.next().unwrap_or_else(T::zero);
            *o = terms.fold(first, |s, t| s + t);
        }
        out
    }

    /// The object wrench `G f = [Fx, Fy, tau]` of fingertip forces `f` (object frame).
    pub fn wrench(&self, f: [T; R]) -> [T; 3] {
        let mut w = [T::zero(); 3];
        for (i, r) in self.positions_m.iter().enumerate() {
            let (fx, fy) = (at1(&f, 2 * i), at1(&f, 2 * i + 1));
            w[0] += fx;
            w[1] += fy;
            w[2] += r[0] * fy - r[1] * fx;
        }
        w
    }
}

impl<T: Real> Grasp<T, 2, 4> {
    /// Adds the internal force k along the contact line: `P1 = F1 + k u`, `P2 = F2 - k u`.
    pub fn with_internal(&self, fe: [T; 4], k: T) -> [T; 4] {
        [
            fe[0] + k * self.u[0],
            fe[1] + k * self.u[1],
            fe[2] - k * self.u[0],
            fe[3] - k * self.u[1],
        ]
    }
}

/// Reads `v[i]`, zero when out of range (never panics).
#[inline]
fn at1<T: Real, const N: usize>(v: &[T; N], i: usize) -> T {
    v.get(i).copied().unwrap_or_else(T::zero)
}

/// Reads `m[r][c]` of a fixed-size matrix, zero when out of range (never panics).
#[inline]
fn at<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R], r: usize, c: usize) -> T {
    m.get(r)
        .and_then(|row| row.get(c))
        .copied()
        .unwrap_or_else(T::zero)
}

/// Inverse of a 3x3 matrix by cofactors; `None` when singular or not finite.
fn inverse3<T: Real>(m: &[[T; 3]; 3]) -> Option<[[T; 3]; 3]> {
    let [[a, b, c], [d, e, f], [g, h, i]] = *m;
    let co = [
        [e * i - f * h, c * h - b * i, b * f - c * e],
        [f * g - d * i, a * i - c * g, c * d - a * f],
        [d * h - e * g, b * g - a * h, a * e - b * d],
    ];
    let det = a * co[0][0] + b * co[1][0] + c * co[2][0];
    if det == T::zero() || !det.is_finite() {
        return None;
    }
    let mut out = co;
    for row in out.iter_mut() {
        for v in row.iter_mut() {
            *v /= det;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinv_is_a_right_inverse_and_internal_force_is_in_the_null_space() {
        let m = crate::gains::PAPER.model::<f64>().unwrap();
        let sut = Grasp::<f64>::new(&m).unwrap();
        let g = grasp_matrix(m.contacts[0].position_m, m.contacts[1].position_m);
        for r in 0..3 {
            for c in 0..3 {
                let s: f64 = (0..4).map(|k| g[r][k] * sut.pinv[k][c]).sum();
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((s - want).abs() < 1e-12);
            }
        }
        let n = sut.with_internal([0.0; 4], 1.0);
        for row in g {
            let s: f64 = row.iter().zip(n).map(|(a, b)| a * b).sum();
            assert!(s.abs() < 1e-15);
        }
        // The projector is idempotent and removes the internal force.
        let p = sut.equilibrating(n);
        assert!(p.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn min_norm_forces_hold_the_paper_target() {
        // NOTES.md: the fingers must hold (kx 0.3345, ky 0.4456) at the target.
        let sut = Grasp::<f64>::new(&crate::gains::PAPER.model::<f64>().unwrap()).unwrap();
        let f = sut.min_norm_forces([15.0 * 0.3345, 12.0 * 0.4456, 0.0]);
        // The reference values from an independent pseudo-inverse (numpy.linalg.pinv).
        let want = [2.97698905, 2.6736, 2.04051095, 2.6736];
        for (a, b) in f.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
    }
}
