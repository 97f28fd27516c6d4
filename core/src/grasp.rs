//! The planar grasp matrix and the force decomposition (paper eq 3-5 and 8).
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

/// The constant object-frame geometry of a two-finger grasp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp<T> {
    /// Pseudo-inverse `G+ = G' (G G')^-1`, 4x3.
    pub pinv: [[T; 3]; 4],
    /// Projector onto the row space of G: `G+ G`, 4x4 (symmetric).
    pub projector: [[T; 4]; 4],
    /// Unit internal-force direction `u12 = (r1 - r2)/|r1 - r2|`.
    pub u: [T; 2],
    /// Inward unit normals.
    pub normals: [[T; 2]; 2],
    /// Contact tangents, each normal turned by +90 degrees.
    pub tangents: [[T; 2]; 2],
}

/// The grasp matrix `G` (3x4) for contact points `r1`, `r2`.
pub fn grasp_matrix<T: Real>(r1: [T; 2], r2: [T; 2]) -> [[T; 4]; 3] {
    let (z, o) = (T::zero(), T::one());
    [[o, z, o, z], [z, o, z, o], [-r1[1], r1[0], -r2[1], r2[0]]]
}

impl<T: Real> Grasp<T> {
    /// Builds the geometry of a validated model.
    ///
    /// `det(G G') = 2 |r1 - r2|^2`, so G has full row rank exactly when the points differ.
    pub fn new(model: &GraspModel<T>) -> Result<Self, ModelError> {
        let [c1, c2] = model.contacts;
        let (r1, r2) = (c1.position_m, c2.position_m);
        let d = [r1[0] - r2[0], r1[1] - r2[1]];
        let len = norm(d);
        if !is_positive(len) {
            return Err(ModelError::CoincidentContacts);
        }
        let g = grasp_matrix(r1, r2);
        // G G' (3x3, symmetric).
        let mut m = [[T::zero(); 3]; 3];
        for (i, mi) in m.iter_mut().enumerate() {
            for (j, mij) in mi.iter_mut().enumerate() {
                let mut s = T::zero();
                for c in 0..4 {
                    s += at(&g, i, c) * at(&g, j, c);
                }
                *mij = s;
            }
        }
        let inv = inverse3(&m).ok_or(ModelError::CoincidentContacts)?;
        // G+ = G' inv.
        let mut pinv = [[T::zero(); 3]; 4];
        for (r, row) in pinv.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                let mut s = T::zero();
                for k in 0..3 {
                    s += at(&g, k, r) * at(&inv, k, c);
                }
                *v = s;
            }
        }
        let mut projector = [[T::zero(); 4]; 4];
        for (r, row) in projector.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                let mut s = T::zero();
                for k in 0..3 {
                    s += at(&pinv, r, k) * at(&g, k, c);
                }
                *v = s;
            }
        }
        let normals = [c1.normal, c2.normal];
        Ok(Self {
            pinv,
            projector,
            u: [d[0] / len, d[1] / len],
            normals,
            tangents: [perp(normals[0]), perp(normals[1])],
        })
    }

    /// Minimum-norm fingertip forces `G+ w` for the object-frame wrench `w`.
    pub fn min_norm_forces(&self, w: [T; 3]) -> [T; 4] {
        let mut f = [T::zero(); 4];
        for (fi, row) in f.iter_mut().zip(self.pinv.iter()) {
            *fi = row[0] * w[0] + row[1] * w[1] + row[2] * w[2];
        }
        f
    }

    /// The equilibrating part `G+ G f` of fingertip forces `f` (object frame).
    pub fn equilibrating(&self, f: [T; 4]) -> [T; 4] {
        let mut out = [T::zero(); 4];
        for (o, row) in out.iter_mut().zip(self.projector.iter()) {
            *o = row[0] * f[0] + row[1] * f[1] + row[2] * f[2] + row[3] * f[3];
        }
        out
    }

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
        let sut = Grasp::new(&m).unwrap();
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
        let sut = Grasp::new(&crate::gains::PAPER.model::<f64>().unwrap()).unwrap();
        let f = sut.min_norm_forces([15.0 * 0.3345, 12.0 * 0.4456, 0.0]);
        // The reference values from an independent pseudo-inverse (numpy.linalg.pinv).
        let want = [2.97698905, 2.6736, 2.04051095, 2.6736];
        for (a, b) in f.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
    }
}
