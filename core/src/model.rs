//! The planar object, its environment and its contacts (paper eq 2, 19-23): two in the paper,
//! `K` in `2..=`[`MAX_FINGERS`] here.
//!
//! State `X = [x, x', y, y', phi, phi']` (m, m/s, m, m/s, rad, rad/s), input
//! `U = [f1x, f1y, ..., fKx, fKy]` (N, base frame). The object obeys `M X'' + Ks (X - Xr) = G f_c`
//! (eq 19). Two printing errors of the paper are corrected here (NOTES.md notes 1 and 2):
//!
//! * eq 21 prints `+K/m` in A; a spring that pulls the object back to its rest pose gives `-K/m`,
//!   which is what eq 19 says. A scenario can still reproduce the printed matrix with a negative
//!   stiffness.
//! * eq 22, last row: the torque of a force f at r is `x fy - y fx`, so the row is
//!   `[-y1, x1, -y2, x2] / I`; the paper prints `-p_x1` in the second column.

use crate::real::{is_positive, norm, Real};

/// Mass, inertia and the environment that holds the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Object<T> {
    /// Mass, kg (> 0).
    pub mass_kg: T,
    /// Moment of inertia about the centre of mass, kg m^2 (> 0).
    pub inertia_kg_m2: T,
    /// Environment stiffness `[kx N/m, ky N/m, kphi N m/rad]`.
    pub stiffness: [T; 3],
    /// Rest pose of the environment springs `[x m, y m, phi rad]`.
    pub rest_pose: [T; 3],
}

/// One point contact with friction, in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact<T> {
    /// Contact point relative to the centre of mass, object frame, m.
    pub position_m: [T; 2],
    /// Inward surface normal (into the object), object frame; normalised by [`GraspModel::new`].
    pub normal: [T; 2],
}

pub use crate::forces::MAX_FINGERS;

/// `contacts[i].position_m` for `i < MAX_FINGERS`: the field names of errors.
const POSITION_FIELDS: [&str; MAX_FINGERS] = [
    "contacts[0].position_m",
    "contacts[1].position_m",
    "contacts[2].position_m",
    "contacts[3].position_m",
    "contacts[4].position_m",
    "contacts[5].position_m",
];

/// `contacts[i].normal` for `i < MAX_FINGERS`.
const NORMAL_FIELDS: [&str; MAX_FINGERS] = [
    "contacts[0].normal",
    "contacts[1].normal",
    "contacts[2].normal",
    "contacts[3].normal",
    "contacts[4].normal",
    "contacts[5].normal",
];

/// The object held by `K` fingers (two by default, as in the paper), with the friction
/// coefficient of every contact. `K` is checked at compile time: `2 <= K <= MAX_FINGERS`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspModel<T, const K: usize = 2> {
    /// The object and its environment.
    pub object: Object<T>,
    /// The contacts; normals are unit vectors once built.
    pub contacts: [Contact<T>; K],
    /// Coulomb friction coefficient of every contact (> 0).
    pub mu: T,
}

/// What is wrong with a model, naming the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelError {
    /// A field is NaN or infinite.
    NonFinite(&'static str),
    /// A field must be strictly positive.
    NotPositive(&'static str),
    /// A contact normal has zero length (its index).
    ZeroNormal(usize),
    /// Two contact points coincide: for two fingers the internal-force direction is
    /// undefined, and for more the grasp matrix loses rank if all the others coincide too.
    CoincidentContacts,
    /// The number of contacts is not the number of fingers asked for.
    FingerCount {
        /// Contacts found.
        found: usize,
        /// Fingers of the model asked for.
        expected: usize,
    },
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite(field) => write!(f, "{field}: must be a finite number"),
            Self::NotPositive(field) => write!(f, "{field}: must be greater than zero"),
            Self::ZeroNormal(i) => write!(f, "contacts[{i}].normal: must not be the zero vector"),
            Self::FingerCount { found, expected } => {
                write!(f, "contacts: {found} contacts, expected {expected}")
            }
            Self::CoincidentContacts => write!(
                f,
                "contacts: two contact points coincide (for two fingers the internal-force direction is undefined)"
            ),
        }
    }
}

impl core::error::Error for ModelError {}

fn finite<T: Real>(v: T, field: &'static str) -> Result<T, ModelError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ModelError::NonFinite(field))
    }
}

fn positive<T: Real>(v: T, field: &'static str) -> Result<T, ModelError> {
    if finite(v, field)? > T::zero() {
        Ok(v)
    } else {
        Err(ModelError::NotPositive(field))
    }
}

impl<T: Real, const K: usize> GraspModel<T, K> {
    /// Validates and builds a model: finite numbers, positive mass, inertia and friction,
    /// non-zero normals (normalised here), pairwise distinct contact points.
    pub fn new(object: Object<T>, contacts: [Contact<T>; K], mu: T) -> Result<Self, ModelError> {
        const {
            assert!(
                K >= 2 && K <= MAX_FINGERS,
                "a grasp has 2 to MAX_FINGERS contacts"
            )
        };
        positive(object.mass_kg, "object.mass_kg")?;
        positive(object.inertia_kg_m2, "object.inertia_kg_m2")?;
        for s in object.stiffness {
            finite(s, "environment.stiffness")?;
        }
        for s in object.rest_pose {
            finite(s, "environment.rest_pose")?;
        }
        positive(mu, "friction.mu")?;
        let mut built = contacts;
        for (i, c) in built.iter_mut().enumerate() {
            let pos = POSITION_FIELDS.get(i).copied().unwrap_or("contacts");
            let nrm = NORMAL_FIELDS.get(i).copied().unwrap_or("contacts");
            finite(c.position_m[0], pos)?;
            finite(c.position_m[1], pos)?;
            finite(c.normal[0], nrm)?;
            finite(c.normal[1], nrm)?;
            let len = norm(c.normal);
            if !is_positive(len) || !len.is_finite() {
                return Err(ModelError::ZeroNormal(i));
            }
            c.normal = [c.normal[0] / len, c.normal[1] / len];
        }
        for (i, a) in built.iter().enumerate() {
            for b in built.iter().skip(i + 1) {
                let d = [
                    a.position_m[0] - b.position_m[0],
                    a.position_m[1] - b.position_m[1],
                ];
                if !is_positive(norm(d)) {
                    return Err(ModelError::CoincidentContacts);
                }
            }
        }
        Ok(Self {
            object,
            contacts: built,
            mu,
        })
    }

    /// The state matrix A of `X' = A X + B U` about the rest pose (eq 19 with eq 21 corrected
    /// as the module doc says). Row-major.
    pub fn state_matrix(&self) -> [[T; 6]; 6] {
        let o = &self.object;
        let z = T::zero();
        let one = T::one();
        let mut a = [[z; 6]; 6];
        a[0][1] = one;
        a[2][3] = one;
        a[4][5] = one;
        a[1][0] = -o.stiffness[0] / o.mass_kg;
        a[3][2] = -o.stiffness[1] / o.mass_kg;
        a[5][4] = -o.stiffness[2] / o.inertia_kg_m2;
        a
    }

    /// The input matrix B (6 x 2K) with the object at phi = 0 (eq 22 corrected), as the two
    /// columns of each finger: `columns[i][0]` multiplies `f_ix`, `columns[i][1]` `f_iy`.
    pub fn input_columns(&self) -> [[[T; 6]; 2]; K] {
        let o = &self.object;
        let z = T::zero();
        let im = T::one() / o.mass_kg;
        let ii = T::one() / o.inertia_kg_m2;
        self.contacts.map(|c| {
            [
                [z, im, z, z, z, -c.position_m[1] * ii],
                [z, z, z, im, z, c.position_m[0] * ii],
            ]
        })
    }

    /// The wrench `[Fx N, Fy N, tau N m]` that holds the object still at `pose` against the
    /// environment springs: `Ks (pose - rest)`.
    pub fn holding_wrench(&self, pose: [T; 3]) -> [T; 3] {
        let o = &self.object;
        [
            o.stiffness[0] * (pose[0] - o.rest_pose[0]),
            o.stiffness[1] * (pose[1] - o.rest_pose[1]),
            o.stiffness[2] * (pose[2] - o.rest_pose[2]),
        ]
    }
}

impl<T: Real> GraspModel<T, 2> {
    /// The linear model `X' = A X + B U` of the two-finger grasp about the rest pose with the
    /// object at phi = 0 (eq 19 with eq 21-22 corrected as the module doc says). Row-major
    /// arrays: [`Self::state_matrix`] and [`Self::input_columns`] as a 6x4 matrix.
    pub fn state_matrices(&self) -> ([[T; 6]; 6], [[T; 4]; 6]) {
        let mut b = [[T::zero(); 4]; 6];
        for (f, cols) in self.input_columns().iter().enumerate() {
            for (j, col) in cols.iter().enumerate() {
                for (row, v) in b.iter_mut().zip(col.iter()) {
                    if let Some(dst) = row.get_mut(2 * f + j) {
                        *dst = *v;
                    }
                }
            }
        }
        (self.state_matrix(), b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> GraspModel<f64> {
        crate::gains::PAPER.model::<f64>().unwrap()
    }

    #[test]
    fn matrices_match_notes_reference_entries() {
        let (a, b) = paper().state_matrices();
        assert!((a[1][0] + 300.0).abs() < 1e-12);
        assert!((a[3][2] + 240.0).abs() < 1e-12);
        assert!((a[5][4] + 293.9706).abs() < 1e-4);
        let row = [-53.0223, 37.8730, -21.8906, 37.8730];
        for (got, want) in b[5].iter().zip(row) {
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        }
        assert!((b[1][0] - 20.0).abs() < 1e-12 && (b[3][3] - 20.0).abs() < 1e-12);
    }

    #[test]
    fn bad_fields_are_named() {
        let m = paper();
        let mut o = m.object;
        o.mass_kg = 0.0;
        assert_eq!(
            GraspModel::new(o, m.contacts, m.mu),
            Err(ModelError::NotPositive("object.mass_kg"))
        );
        let mut c = m.contacts;
        c[1].normal = [0.0, 0.0];
        assert_eq!(
            GraspModel::new(m.object, c, m.mu),
            Err(ModelError::ZeroNormal(1))
        );
        let mut c = m.contacts;
        c[1].position_m = c[0].position_m;
        assert_eq!(
            GraspModel::new(m.object, c, m.mu),
            Err(ModelError::CoincidentContacts)
        );
        let mut c = m.contacts;
        c[0].position_m[1] = f64::NAN;
        assert_eq!(
            GraspModel::new(m.object, c, m.mu),
            Err(ModelError::NonFinite("contacts[0].position_m"))
        );
    }
}
