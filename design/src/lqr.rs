//! Linear-quadratic regulator design with dynamic sizes: the continuous-time (CARE) and
//! discrete-time (DARE) algebraic Riccati equations with a cross term.
//!
//! Convention (MATLAB `lqr`/`dlqr`, python-control): the control is `u = -K x` and the cost is
//! the integral (or sum) of `x'Qx + u'Ru + 2 x'Nu`.
//!
//! * CARE: `A'S + SA - (SB + N) R^-1 (B'S + N') + Q = 0`, `K = R^-1 (B'S + N')`.
//! * DARE: `A'SA - S - (A'SB + N) (R + B'SB)^-1 (B'SA + N') + Q = 0`,
//!   `K = (R + B'SB)^-1 (B'SA + N')`.
//!
//! [`solve`] first checks the data and refuses, with a typed [`LqrError`], anything for which a
//! stabilizing solution cannot be trusted: wrong shapes, empty or non-finite matrices, `R` not
//! symmetric positive definite, `Q` not symmetric, `[Q N; N' R]` not positive semidefinite,
//! `(A, B)` not stabilizable (a PBH rank test on every unstable or marginal eigenvalue of `A`,
//! and on the mean of each cluster of close eigenvalues, since a defective eigenvalue is computed
//! only to about `sqrt(eps)`),
//! or a mode on the stability boundary that the cost does not see (PBH on `(Q~^1/2, A~)`, see
//! below; no stabilizing solution exists then).
//!
//! Algorithm:
//! 1. The cross term is eliminated: `A~ = A - B R^-1 N'`, `Q~ = Q - N R^-1 N'` (PSD because
//!    `[Q N; N' R]` is), `G = B R^-1 B'`; the equation for `S` becomes one without cross term.
//! 2. DARE: the structure-preserving doubling algorithm (SDA) on `(A~, G, Q~)`. CARE: a Cayley
//!    transform of the Hamiltonian pencil turns the CARE into the same doubling form, then SDA.
//!    Doubling converges quadratically when `(A~, B)` is stabilizable and `(Q~, A~)` detectable,
//!    needs no ordered Schur form and keeps `S` symmetric.
//! 3. Up to a few Newton steps on the original data (Kleinman for the CARE, Hewer for the DARE),
//!    each a Lyapunov or Stein equation solved by Bartels-Stewart on a complex Schur form; a step
//!    is kept only if it lowers the residual and starts from a stabilizing gain.
//! 4. Fallback when that answer fails verification: doubling needs `(Q~, A~)` detectable, while
//!    an LQR problem with an unobservable but unstable mode still has a stabilizing solution. So
//!    the doubling algorithm is run on `Q~ + delta I` (detectable), which yields a stabilizing
//!    gain, and the full Newton iteration on the original data is run from it: from a stabilizing
//!    gain it converges to the stabilizing solution whenever one exists (and fails to converge,
//!    or ends with a pole on the boundary, when none does).
//! 5. Verification before returning: the closed-loop poles `eig(A - BK)` are strictly stable
//!    (with a relative margin of [`STABILITY_MARGIN`]), the relative Riccati residual is below
//!    [`RESIDUAL_TOLERANCE`] and `S` is symmetric positive semidefinite. Otherwise an error is
//!    returned, never a doubtful gain.
//!
//! Limits: all dense O(n^3) steps, meant for small systems (the grasp model has n = 6, m = 4).
//! Extremely ill-conditioned problems (e.g. n of 15 or more with a single, weakly acting input,
//! where `S` reaches 1e11) are refused with [`LqrError::ClosedLoopNotStable`],
//! [`LqrError::NoConvergence`] or [`LqrError::ResidualTooLarge`]; a Schur-method solver returns
//! a gain for them whose relative residual is typically 1e-7 to 1e-4, which the verification
//! here would refuse as well.

mod lyapunov;
mod schur;
mod sda;

use nalgebra::{Cholesky, DMatrix, SymmetricEigen, SVD};
use num_complex::Complex;
use std::fmt;

use schur::C64;

/// The largest accepted relative Riccati residual: the Frobenius norm of the residual divided by
/// the sum of the Frobenius norms of the terms of the equation.
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;

/// Relative margin for "strictly stable". Continuous time: an eigenvalue counts as stable only if
/// `Re(l) < -STABILITY_MARGIN * ||M||_F` (M the matrix whose eigenvalue it is); discrete time:
/// only if `|l| < 1 - STABILITY_MARGIN`. Modes closer to the boundary are treated as marginal:
/// they must be controllable (PBH on `(a, b)`), observable from the reduced state weight (PBH on
/// `(q~^1/2, a~)`, since an unobservable boundary mode is an eigenvalue of the Hamiltonian), and
/// a closed loop that keeps one is refused.
pub const STABILITY_MARGIN: f64 = 1e-8;

/// PBH threshold: a mode `l` is uncontrollable when the smallest singular value of
/// `[(A - l I) / max(||A||_F, |l|), B / ||B||_F]` is at most this.
pub const PBH_TOLERANCE: f64 = 1e-10;

/// Relative asymmetry accepted in `Q` and `R`: `|M[i][j] - M[j][i]| <= SYMMETRY_TOLERANCE *
/// max |M|`. The symmetric part is used.
pub const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// `R` is positive definite when its smallest eigenvalue exceeds `DEFINITENESS_TOLERANCE` times
/// its largest (a larger condition number is numerically singular).
pub const DEFINITENESS_TOLERANCE: f64 = 1e-12;

/// `[Q N; N' R]` (and the solution `S`) count as positive semidefinite when the smallest
/// eigenvalue is at least `-SEMIDEFINITE_TOLERANCE` times the largest magnitude.
pub const SEMIDEFINITE_TOLERANCE: f64 = 1e-10;

/// At most this many Newton refinement steps after the doubling algorithm.
pub const NEWTON_STEPS: usize = 4;

/// An LQR design problem. Matrix names in errors are the field names: `a`, `b`, `q`, `r`, `n`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrProblem {
    /// State matrix, `n x n`.
    pub a: DMatrix<f64>,
    /// Input matrix, `n x m`.
    pub b: DMatrix<f64>,
    /// State weight, `n x n`, symmetric.
    pub q: DMatrix<f64>,
    /// Input weight, `m x m`, symmetric positive definite.
    pub r: DMatrix<f64>,
    /// Optional cross weight, `n x m` (absent means zero).
    pub n: Option<DMatrix<f64>>,
    /// `false`: continuous time (CARE); `true`: discrete time (DARE).
    pub discrete: bool,
}

impl LqrProblem {
    /// A continuous-time problem without cross term.
    pub fn continuous(a: DMatrix<f64>, b: DMatrix<f64>, q: DMatrix<f64>, r: DMatrix<f64>) -> Self {
        Self {
            a,
            b,
            q,
            r,
            n: None,
            discrete: false,
        }
    }

    /// A discrete-time problem without cross term.
    pub fn discrete(a: DMatrix<f64>, b: DMatrix<f64>, q: DMatrix<f64>, r: DMatrix<f64>) -> Self {
        Self {
            discrete: true,
            ..Self::continuous(a, b, q, r)
        }
    }

    /// The same problem with cross weight `n`.
    #[must_use]
    pub fn with_cross(self, n: DMatrix<f64>) -> Self {
        Self { n: Some(n), ..self }
    }
}

/// A verified stabilizing LQR solution.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrSolution {
    /// Gain, `m x n`; the control is `u = -K x`.
    pub k: DMatrix<f64>,
    /// Stabilizing solution of the Riccati equation, `n x n`, symmetric positive semidefinite.
    pub s: DMatrix<f64>,
    /// Closed-loop eigenvalues (of `A - BK`), sorted by real part then imaginary part; real ones
    /// have an exactly zero imaginary part and complex ones come in exact conjugate pairs.
    pub poles: Vec<Complex<f64>>,
    /// Relative Riccati residual of `s` (at most [`RESIDUAL_TOLERANCE`]).
    pub residual: f64,
}

/// Why [`solve`] refused. `Display` gives one line that starts with the matrix or field at fault.
#[derive(Debug, Clone, PartialEq)]
pub enum LqrError {
    /// A matrix has no rows or no columns.
    Empty {
        /// Which matrix (`a`, `b`, `q`, `r` or `n`).
        matrix: &'static str,
        /// Its number of rows.
        rows: usize,
        /// Its number of columns.
        cols: usize,
    },
    /// A matrix does not have the shape the others imply.
    Shape {
        /// Which matrix.
        matrix: &'static str,
        /// The shape it should have.
        expected: (usize, usize),
        /// The shape it has.
        found: (usize, usize),
        /// Where the expected shape comes from, e.g. "rows must match a".
        rule: &'static str,
    },
    /// An entry is NaN or infinite.
    NonFinite {
        /// Which matrix.
        matrix: &'static str,
        /// Row of the entry (from 0).
        row: usize,
        /// Column of the entry (from 0).
        col: usize,
        /// The entry.
        value: f64,
    },
    /// `q` or `r` is not symmetric (beyond [`SYMMETRY_TOLERANCE`]); the worst pair is named.
    NotSymmetric {
        /// Which matrix.
        matrix: &'static str,
        /// Row of the worst entry (from 0).
        row: usize,
        /// Column of the worst entry (from 0).
        col: usize,
        /// `M[row][col] - M[col][row]`.
        difference: f64,
    },
    /// `r` is not positive definite (see [`DEFINITENESS_TOLERANCE`]).
    NotPositiveDefinite {
        /// Which matrix (`r`).
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// The cost is not positive semidefinite: `q` (without cross term) or `[q n; n' r]`.
    NotPositiveSemidefinite {
        /// `"q"` or `"[q n; n' r]"`.
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// `(a, b)` is not stabilizable: an eigenvalue of `a` that is not strictly stable (see
    /// [`STABILITY_MARGIN`]) fails the PBH rank test `rank [a - lambda I, b] = n`.
    NotStabilizable {
        /// The uncontrollable eigenvalue of `a`.
        eigenvalue: Complex<f64>,
        /// Whether the problem is discrete time (so "unstable" means `|lambda| >= 1`).
        discrete: bool,
        /// The scaled smallest singular value of `[a - lambda I, b]` (see [`PBH_TOLERANCE`]).
        sigma_min: f64,
    },
    /// No stabilizing solution: a mode of the reduced state matrix `a~ = a - b r^-1 n'` on the
    /// stability boundary (within [`STABILITY_MARGIN`]) is unobservable from the reduced state
    /// weight `q~ = q - n r^-1 n'` (PBH: `rank [a~ - lambda I; q~^1/2] < n`), so it is an
    /// eigenvalue of the Hamiltonian (symplectic pencil) and no gain both minimizes and
    /// stabilizes.
    NotDetectable {
        /// The unobservable boundary eigenvalue of `a~` (of `a` without cross term).
        eigenvalue: Complex<f64>,
        /// Whether the problem is discrete time.
        discrete: bool,
        /// Whether a cross term was given (the message then names `a~`, `q~`).
        cross: bool,
        /// The scaled smallest singular value of `[a~ - lambda I; q~^1/2]`.
        sigma_min: f64,
    },
    /// An eigenvalue or singular value computation did not converge.
    Eigen {
        /// The matrix whose decomposition failed.
        matrix: &'static str,
    },
    /// The doubling or the Newton iteration did not converge (or overflowed). After the checks
    /// a stabilizing solution exists in exact arithmetic, so this means the problem is too
    /// ill-conditioned, or within round-off of losing stabilizability or detectability.
    NoConvergence {
        /// Steps taken.
        iterations: usize,
    },
    /// A matrix that must be invertible in the solver was singular.
    Singular {
        /// Which one, e.g. `"r + b'sb"`.
        what: &'static str,
    },
    /// The computed closed loop is not strictly stable (see [`STABILITY_MARGIN`]); the least
    /// stable pole is named. After the checks this means the problem is too ill-conditioned
    /// (e.g. very weakly controllable), or within round-off of losing stabilizability or
    /// detectability.
    ClosedLoopNotStable {
        /// The least stable eigenvalue of `a - b k`.
        pole: Complex<f64>,
        /// Whether the problem is discrete time.
        discrete: bool,
    },
    /// The relative Riccati residual of the computed solution exceeds [`RESIDUAL_TOLERANCE`].
    ResidualTooLarge {
        /// The residual reached.
        residual: f64,
    },
    /// The computed `s` is not positive semidefinite (see [`SEMIDEFINITE_TOLERANCE`]).
    SolutionNotPositiveSemidefinite {
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
}

/// A number with at most 6 significant digits, in plain or exponent notation (`-1e-3`).
fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".to_string();
    }
    let ax = x.abs();
    if (1e-4..1e6).contains(&ax) {
        let digits = (5 - ax.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.5e}");
        match s.split_once('e') {
            Some((mant, exp)) => {
                let mant = if mant.contains('.') {
                    mant.trim_end_matches('0').trim_end_matches('.')
                } else {
                    mant
                };
                format!("{mant}e{exp}")
            }
            None => s,
        }
    }
}

/// A complex number as `re`, or `re+imi` / `re-imi`.
fn cnum(z: Complex<f64>) -> String {
    if z.im == 0.0 {
        num(z.re)
    } else if z.im < 0.0 {
        format!("{}-{}i", num(z.re), num(-z.im))
    } else {
        format!("{}+{}i", num(z.re), num(z.im))
    }
}

impl fmt::Display for LqrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty { matrix, rows, cols } => {
                write!(f, "{matrix}: empty matrix ({rows}x{cols})")
            }
            Self::Shape {
                matrix,
                expected,
                found,
                rule,
            } => write!(
                f,
                "{matrix}: wrong shape: expected {}x{}, found {}x{} ({rule})",
                expected.0, expected.1, found.0, found.1
            ),
            Self::NonFinite {
                matrix,
                row,
                col,
                value,
            } => write!(f, "{matrix}: entry [{row}][{col}] is not finite ({value})"),
            Self::NotSymmetric {
                matrix,
                row,
                col,
                difference,
            } => write!(
                f,
                "{matrix}: not symmetric ({matrix}[{row}][{col}] - {matrix}[{col}][{row}] = {})",
                num(*difference)
            ),
            Self::NotPositiveDefinite {
                matrix,
                min_eigenvalue,
            } => write!(
                f,
                "{matrix}: not positive definite (smallest eigenvalue {})",
                num(*min_eigenvalue)
            ),
            Self::NotPositiveSemidefinite {
                matrix,
                min_eigenvalue,
            } => write!(
                f,
                "{matrix}: not positive semidefinite (smallest eigenvalue {})",
                num(*min_eigenvalue)
            ),
            Self::NotStabilizable {
                eigenvalue,
                discrete,
                sigma_min,
            } => write!(
                f,
                "a, b: not stabilizable: eigenvalue {} of a ({}) is uncontrollable \
                 (smallest singular value of [a - lambda i, b] is {})",
                cnum(*eigenvalue),
                if *discrete {
                    "|lambda| >= 1"
                } else {
                    "Re >= 0"
                },
                num(*sigma_min)
            ),
            Self::NotDetectable {
                eigenvalue,
                discrete,
                cross,
                sigma_min,
            } => {
                let (am, qm) = if *cross {
                    ("a - b r^-1 n'", "q - n r^-1 n'")
                } else {
                    ("a", "q")
                };
                write!(
                    f,
                    "q, a: no stabilizing solution: eigenvalue {} of {am} ({}) is unobservable \
                     from {qm} (smallest singular value of [a - lambda i; q^1/2] is {})",
                    cnum(*eigenvalue),
                    if *discrete { "|lambda| = 1" } else { "Re = 0" },
                    num(*sigma_min)
                )
            }
            Self::Eigen { matrix } => {
                write!(f, "{matrix}: eigenvalue computation did not converge")
            }
            Self::NoConvergence { iterations } => write!(
                f,
                "riccati: no verified stabilizing solution: the iteration did not converge in \
                 {iterations} steps (ill-conditioned problem, or nearly not stabilizable or \
                 not detectable)"
            ),
            Self::Singular { what } => write!(f, "riccati: singular matrix {what}"),
            Self::ClosedLoopNotStable { pole, discrete } => write!(
                f,
                "riccati: no verified stabilizing solution: closed-loop pole {} of a - b k is not \
                 strictly stable ({}; ill-conditioned problem, or nearly not stabilizable or not \
                 detectable)",
                cnum(*pole),
                if *discrete {
                    format!("|z| = {}", num(pole.norm()))
                } else {
                    format!("Re = {}", num(pole.re))
                }
            ),
            Self::ResidualTooLarge { residual } => write!(
                f,
                "riccati: relative residual {} exceeds {} (ill-conditioned problem)",
                num(*residual),
                num(RESIDUAL_TOLERANCE)
            ),
            Self::SolutionNotPositiveSemidefinite { min_eigenvalue } => write!(
                f,
                "s: computed solution not positive semidefinite (smallest eigenvalue {})",
                num(*min_eigenvalue)
            ),
        }
    }
}

impl std::error::Error for LqrError {}

/// Validated data: symmetrized `q`, `r`, and `n` (zero when absent), and the data of the
/// equivalent problem without cross term.
struct Data {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    n: DMatrix<f64>,
    discrete: bool,
    /// Whether a cross term was given.
    cross: bool,
    /// `a~ = a - b r^-1 n'`.
    a_t: DMatrix<f64>,
    /// `q~ = q - n r^-1 n'`, made exactly PSD.
    q_t: DMatrix<f64>,
    /// `g = b r^-1 b'`.
    g: DMatrix<f64>,
}

fn sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0_f64, |acc, x| acc.max(x.abs()))
}

fn check_nonempty(matrix: &'static str, m: &DMatrix<f64>) -> Result<(), LqrError> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return Err(LqrError::Empty {
            matrix,
            rows: m.nrows(),
            cols: m.ncols(),
        });
    }
    Ok(())
}

fn check_shape(
    matrix: &'static str,
    m: &DMatrix<f64>,
    expected: (usize, usize),
    rule: &'static str,
) -> Result<(), LqrError> {
    if m.shape() != expected {
        return Err(LqrError::Shape {
            matrix,
            expected,
            found: m.shape(),
            rule,
        });
    }
    Ok(())
}

fn check_finite(matrix: &'static str, m: &DMatrix<f64>) -> Result<(), LqrError> {
    for row in 0..m.nrows() {
        for col in 0..m.ncols() {
            let value = m[(row, col)];
            if !value.is_finite() {
                return Err(LqrError::NonFinite {
                    matrix,
                    row,
                    col,
                    value,
                });
            }
        }
    }
    Ok(())
}

fn check_symmetric(matrix: &'static str, m: &DMatrix<f64>) -> Result<(), LqrError> {
    let tol = SYMMETRY_TOLERANCE * max_abs(m);
    let mut worst: Option<(usize, usize, f64)> = None;
    for i in 0..m.nrows() {
        for j in (i + 1)..m.ncols() {
            let d = m[(i, j)] - m[(j, i)];
            if d.abs() > tol && worst.is_none_or(|(_, _, w)| d.abs() > w.abs()) {
                worst = Some((i, j, d));
            }
        }
    }
    match worst {
        Some((row, col, difference)) => Err(LqrError::NotSymmetric {
            matrix,
            row,
            col,
            difference,
        }),
        None => Ok(()),
    }
}

/// Eigenvalues of a symmetric matrix, ascending.
fn sym_eigenvalues(matrix: &'static str, m: &DMatrix<f64>) -> Result<Vec<f64>, LqrError> {
    let e = SymmetricEigen::try_new(m.clone(), f64::EPSILON, 10_000 + 100 * m.nrows())
        .ok_or(LqrError::Eigen { matrix })?;
    let mut v: Vec<f64> = e.eigenvalues.iter().copied().collect();
    v.sort_by(f64::total_cmp);
    Ok(v)
}

/// The positive semidefinite part of a symmetric matrix (negative eigenvalues, which the checks
/// allow only at round-off level, are set to zero).
fn psd_part(m: DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let e = SymmetricEigen::try_new(m.clone(), f64::EPSILON, 10_000 + 100 * m.nrows()).ok_or(
        LqrError::Eigen {
            matrix: "q - n r^-1 n'",
        },
    )?;
    if e.eigenvalues.iter().all(|&l| l >= 0.0) {
        return Ok(m);
    }
    let d = DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0)));
    Ok(sym(&(&e.eigenvectors * d * e.eigenvectors.transpose())))
}

/// The PSD square root of a symmetric PSD matrix.
fn psd_sqrt(m: &DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let e = SymmetricEigen::try_new(m.clone(), f64::EPSILON, 10_000 + 100 * m.nrows()).ok_or(
        LqrError::Eigen {
            matrix: "q - n r^-1 n'",
        },
    )?;
    let d = DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0).sqrt()));
    Ok(sym(&(&e.eigenvectors * d * e.eigenvectors.transpose())))
}

/// Shapes, finiteness, symmetry and definiteness; returns the symmetrized data.
fn checked(p: &LqrProblem) -> Result<Data, LqrError> {
    check_nonempty("a", &p.a)?;
    check_nonempty("b", &p.b)?;
    check_nonempty("q", &p.q)?;
    check_nonempty("r", &p.r)?;
    if let Some(n) = &p.n {
        check_nonempty("n", n)?;
    }
    let ns = p.a.nrows();
    check_shape("a", &p.a, (ns, ns), "must be square")?;
    let ms = p.b.ncols();
    check_shape("b", &p.b, (ns, ms), "rows must match a")?;
    check_shape("q", &p.q, (ns, ns), "same size as a")?;
    check_shape("r", &p.r, (ms, ms), "square, size = columns of b")?;
    if let Some(n) = &p.n {
        check_shape("n", n, (ns, ms), "rows of a by columns of b")?;
    }
    check_finite("a", &p.a)?;
    check_finite("b", &p.b)?;
    check_finite("q", &p.q)?;
    check_finite("r", &p.r)?;
    if let Some(n) = &p.n {
        check_finite("n", n)?;
    }
    check_symmetric("r", &p.r)?;
    check_symmetric("q", &p.q)?;
    let r = sym(&p.r);
    let q = sym(&p.q);

    let ev_r = sym_eigenvalues("r", &r)?;
    let (rmin, rmax) = (ev_r[0], ev_r[ev_r.len() - 1]);
    if rmin <= DEFINITENESS_TOLERANCE * rmax.abs() || rmin <= 0.0 {
        return Err(LqrError::NotPositiveDefinite {
            matrix: "r",
            min_eigenvalue: rmin,
        });
    }

    let n = p.n.clone().unwrap_or_else(|| DMatrix::zeros(ns, ms));
    let (name, cost) = if p.n.is_some() {
        let mut c = DMatrix::<f64>::zeros(ns + ms, ns + ms);
        c.view_mut((0, 0), (ns, ns)).copy_from(&q);
        c.view_mut((0, ns), (ns, ms)).copy_from(&n);
        c.view_mut((ns, 0), (ms, ns)).copy_from(&n.transpose());
        c.view_mut((ns, ns), (ms, ms)).copy_from(&r);
        ("[q n; n' r]", c)
    } else {
        ("q", q.clone())
    };
    let ev_c = sym_eigenvalues(name, &cost)?;
    let cmin = ev_c[0];
    let cscale = ev_c.iter().fold(0.0_f64, |m, l| m.max(l.abs()));
    if cmin < -SEMIDEFINITE_TOLERANCE * cscale {
        return Err(LqrError::NotPositiveSemidefinite {
            matrix: name,
            min_eigenvalue: cmin,
        });
    }
    let rchol = Cholesky::new(r.clone()).ok_or(LqrError::NotPositiveDefinite {
        matrix: "r",
        min_eigenvalue: rmin,
    })?;
    let rinv_nt = rchol.solve(&n.transpose());
    let rinv_bt = rchol.solve(&p.b.transpose());
    let a_t = &p.a - &p.b * &rinv_nt;
    let q_t = psd_part(sym(&(&q - &n * &rinv_nt)))?;
    let g = sym(&(&p.b * rinv_bt));
    Ok(Data {
        a: p.a.clone(),
        b: p.b.clone(),
        q,
        r,
        n,
        discrete: p.discrete,
        cross: p.n.is_some(),
        a_t,
        q_t,
        g,
    })
}

/// Whether an eigenvalue is strictly stable, `scale` being the Frobenius norm of its matrix.
fn strictly_stable(z: Complex<f64>, discrete: bool, scale: f64) -> bool {
    if discrete {
        z.norm() < 1.0 - STABILITY_MARGIN
    } else {
        z.re < -STABILITY_MARGIN * scale
    }
}

/// Smallest singular value of `[(M - lambda I) / max(||M||_F, |lambda|), C / ||C||_F]`
/// (`stack = false`, C beside: controllability) or of the same blocks stacked (`stack = true`,
/// C below: observability).
fn pbh_sigma(
    m: &DMatrix<f64>,
    c: &DMatrix<f64>,
    lam: C64,
    stack: bool,
    what: &'static str,
) -> Result<f64, LqrError> {
    let ns = m.nrows();
    let sm = m.norm().max(lam.norm());
    let sm = if sm > 0.0 { sm } else { 1.0 };
    let nc = c.norm();
    let sc = if nc > 0.0 { nc } else { 1.0 };
    let shifted = DMatrix::<C64>::from_fn(ns, ns, |i, j| {
        let diag = if i == j { lam } else { C64::new(0.0, 0.0) };
        (C64::new(m[(i, j)], 0.0) - diag) / sm
    });
    let cc = c.map(|x| C64::new(x / sc, 0.0));
    // Tall form either way: [shifted'; c'] (controllability) or [shifted; c] (observability).
    let (top, bottom) = if stack {
        (shifted, cc)
    } else {
        (shifted.adjoint(), cc.adjoint())
    };
    let mut tall = DMatrix::<C64>::zeros(top.nrows() + bottom.nrows(), ns);
    tall.view_mut((0, 0), (top.nrows(), ns)).copy_from(&top);
    tall.view_mut((top.nrows(), 0), (bottom.nrows(), ns))
        .copy_from(&bottom);
    let svd = SVD::try_new(tall, false, false, f64::EPSILON, 10_000 + 100 * ns)
        .ok_or(LqrError::Eigen { matrix: what })?;
    Ok(svd
        .singular_values
        .iter()
        .fold(f64::INFINITY, |acc, &s| acc.min(s)))
}

/// Whether an eigenvalue lies within the margin of the stability boundary.
fn on_boundary(z: Complex<f64>, discrete: bool, scale: f64) -> bool {
    if discrete {
        (z.norm() - 1.0).abs() <= STABILITY_MARGIN
    } else {
        z.re.abs() <= STABILITY_MARGIN * scale
    }
}

/// Relative distance below which eigenvalues are grouped when choosing PBH test points.
const CLUSTER_TOLERANCE: f64 = 1e-4;

/// Test points for PBH tests: the eigenvalues selected by `keep`, preceded by the mean of every
/// cluster of nearby eigenvalues (within `CLUSTER_TOLERANCE * scale`) whose mean or one of whose
/// members is selected. A defective eigenvalue (Jordan block of size k) is computed only to about `eps^(1/k)`,
/// and so is the PBH singular value at the computed points; the mean of its cluster is accurate
/// to round-off. At a point that is not an eigenvalue the PBH matrix has full rank, so the extra
/// points cannot create false refusals.
fn pbh_points(ev: &[C64], scale: f64, keep: impl Fn(C64) -> bool) -> Vec<C64> {
    let tol = CLUSTER_TOLERANCE * scale;
    let mut cluster_of: Vec<usize> = (0..ev.len()).collect();
    // Single linkage, O(n^2) unions (n is small).
    for i in 0..ev.len() {
        for j in (i + 1)..ev.len() {
            if (ev[i] - ev[j]).norm() <= tol {
                let (ci, cj) = (cluster_of[i], cluster_of[j]);
                if ci != cj {
                    for c in cluster_of.iter_mut() {
                        if *c == cj {
                            *c = ci;
                        }
                    }
                }
            }
        }
    }
    let mut points = Vec::new();
    let mut seen = Vec::new();
    for i in 0..ev.len() {
        let c = cluster_of[i];
        if seen.contains(&c) {
            continue;
        }
        seen.push(c);
        let members: Vec<C64> = (0..ev.len())
            .filter(|&j| cluster_of[j] == c)
            .map(|j| ev[j])
            .collect();
        if members.len() > 1 {
            let mut mean = members.iter().sum::<C64>() / members.len() as f64;
            if mean.im.abs() <= 1e-12 * scale.max(mean.norm()) {
                mean.im = 0.0;
            }
            if keep(mean) || members.iter().any(|&z| keep(z)) {
                points.push(mean);
            }
        }
    }
    let mut last: Option<C64> = None;
    for &z in ev {
        if keep(z) && last != Some(z) {
            points.push(z);
        }
        last = Some(z);
    }
    points
}

/// PBH test on every eigenvalue of `a` that is not strictly stable.
fn check_stabilizable(d: &Data) -> Result<(), LqrError> {
    let ev = schur::eigenvalues_real(&d.a).ok_or(LqrError::Eigen { matrix: "a" })?;
    let na = d.a.norm();
    let points = pbh_points(&ev, na, |z| !strictly_stable(z, d.discrete, na));
    for lam in points {
        let sigma_min = pbh_sigma(&d.a, &d.b, lam, false, "[a - lambda i, b]")?;
        if sigma_min <= PBH_TOLERANCE {
            return Err(LqrError::NotStabilizable {
                eigenvalue: lam,
                discrete: d.discrete,
                sigma_min,
            });
        }
    }
    Ok(())
}

/// PBH test of `(q~^1/2, a~)` on every eigenvalue of `a~` on the stability boundary: such an
/// unobservable mode is an eigenvalue of the Hamiltonian, and then no stabilizing solution
/// exists. (Unobservable modes off the boundary are fine: doubling may miss them, the Newton
/// fallback does not.)
fn check_boundary_detectable(d: &Data) -> Result<(), LqrError> {
    let ev = schur::eigenvalues_real(&d.a_t).ok_or(LqrError::Eigen {
        matrix: "a - b r^-1 n'",
    })?;
    let scale = d.a_t.norm();
    let mut root: Option<DMatrix<f64>> = None;
    let points = pbh_points(&ev, scale, |z| on_boundary(z, d.discrete, scale));
    for lam in points {
        if !on_boundary(lam, d.discrete, scale) {
            continue;
        }
        let c = match &root {
            Some(c) => c.clone(),
            None => {
                let c = psd_sqrt(&d.q_t)?;
                root = Some(c.clone());
                c
            }
        };
        let sigma_min = pbh_sigma(&d.a_t, &c, lam, true, "[a - lambda i; q^1/2]")?;
        if sigma_min <= PBH_TOLERANCE {
            return Err(LqrError::NotDetectable {
                eigenvalue: lam,
                discrete: d.discrete,
                cross: d.cross,
                sigma_min,
            });
        }
    }
    Ok(())
}

/// Gain for a given `s`: CARE `R^-1 (B'S + N')`, DARE `(R + B'SB)^-1 (B'SA + N')`.
/// Also returns `L` (the right-hand side) so that the residual's term `L'K` is at hand.
fn gain(d: &Data, s: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let bt_s = d.b.transpose() * s;
    let (m, l) = if d.discrete {
        (sym(&(&d.r + &bt_s * &d.b)), &bt_s * &d.a + d.n.transpose())
    } else {
        (d.r.clone(), bt_s + d.n.transpose())
    };
    let k = match Cholesky::new(m.clone()) {
        Some(ch) => ch.solve(&l),
        None => m.lu().solve(&l)?,
    };
    if k.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some((k, l))
}

/// Relative Riccati residual of `s` (infinite if the gain cannot be formed).
fn residual(d: &Data, s: &DMatrix<f64>) -> f64 {
    let Some((k, l)) = gain(d, s) else {
        return f64::INFINITY;
    };
    let lk = l.transpose() * &k;
    let (res, denom) = if d.discrete {
        let asa = d.a.transpose() * s * &d.a;
        let res = &asa - s - &lk + &d.q;
        let denom = asa.norm() + s.norm() + lk.norm() + d.q.norm();
        (res, denom)
    } else {
        let sa = s * &d.a;
        let res = sa.transpose() + &sa - &lk + &d.q;
        let denom = 2.0 * sa.norm() + lk.norm() + d.q.norm();
        (res, denom)
    };
    let r = res.norm();
    if !r.is_finite() {
        f64::INFINITY
    } else if denom > 0.0 {
        r / denom
    } else {
        r
    }
}

/// Doubling-algorithm solution after eliminating the cross term, with `delta I` added to the
/// reduced state weight `Q~` (`delta = 0` for the problem itself).
fn doubling(d: &Data, delta: f64) -> Result<DMatrix<f64>, LqrError> {
    let ns = d.a.nrows();
    let a_t = d.a_t.clone();
    let mut q_t = d.q_t.clone();
    let g = d.g.clone();
    if delta > 0.0 {
        q_t += DMatrix::<f64>::identity(ns, ns) * delta;
    }
    let map = |e: sda::SdaFailure| match e {
        sda::SdaFailure::NoConvergence(iterations) => LqrError::NoConvergence { iterations },
        sda::SdaFailure::Singular(what) => LqrError::Singular { what },
    };
    let (s, _) = if d.discrete {
        sda::sda(a_t, g, q_t).map_err(map)?
    } else {
        let gamma = sda::cayley_gamma(&a_t, &g, &q_t);
        let (a0, g0, h0) = sda::cayley(&a_t, &g, &q_t, gamma).map_err(map)?;
        sda::sda(a0, g0, h0).map_err(map)?
    };
    Ok(sym(&s))
}

/// The regularization for the fallback path: a weight `delta` of the size the problem suggests
/// (`||Q||`, or when that is zero by dimensions `||A||^2 / ||G||` resp. `1 / ||G||` with
/// `||G|| ~ ||B||^2 / ||R||`), times `1e-4`.
fn fallback_delta(d: &Data) -> f64 {
    let g = d.b.norm().powi(2) / d.r.norm().max(f64::MIN_POSITIVE);
    let base = if d.q.norm() > 0.0 {
        d.q.norm()
    } else if g > 0.0 {
        if d.discrete {
            1.0 / g
        } else {
            d.a.norm().powi(2) / g
        }
    } else {
        0.0
    };
    if base > 0.0 && base.is_finite() {
        1e-4 * base
    } else {
        1.0
    }
}

/// The gain for `s` if it is stabilizing; otherwise the least stable closed-loop pole as an
/// error.
fn stabilizing_gain(d: &Data, s: &DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let (k, _) = gain(d, s).ok_or(LqrError::Singular {
        what: if d.discrete { "r + b'sb" } else { "r" },
    })?;
    let ac = &d.a - &d.b * &k;
    let poles = schur::eigenvalues_real(&ac).ok_or(LqrError::Eigen { matrix: "a - b k" })?;
    check_poles(d, &ac, &poles)?;
    Ok(k)
}

/// One Newton step (Kleinman for the CARE, Hewer for the DARE) from the stabilizing gain `k`:
/// the cost matrix of the fixed gain, `Q - NK - K'N' + K'RK`, through a Lyapunov / Stein solve.
fn newton_step(d: &Data, k: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let kind = if d.discrete {
        lyapunov::Kind::Stein
    } else {
        lyapunov::Kind::Lyapunov
    };
    let ac = &d.a - &d.b * k;
    let nk = &d.n * k;
    let qk = sym(&(&d.q - &nk - nk.transpose() + k.transpose() * &d.r * k));
    lyapunov::solve(kind, &ac, &qk)
}

/// Newton polish after the doubling algorithm: at most [`NEWTON_STEPS`] steps, each from a
/// stabilizing gain and kept only if it lowers the residual.
fn polish(d: &Data, mut s: DMatrix<f64>) -> DMatrix<f64> {
    let mut res = residual(d, &s);
    for _ in 0..NEWTON_STEPS {
        if res <= 4.0 * f64::EPSILON {
            break;
        }
        let Ok(k) = stabilizing_gain(d, &s) else {
            break;
        };
        let Some(next) = newton_step(d, &k) else {
            break;
        };
        let next_res = residual(d, &next);
        if next_res < res {
            s = next;
            res = next_res;
        } else {
            break;
        }
    }
    s
}

/// Full Newton iteration from `s` (whose gain must be stabilizing). From a stabilizing gain the
/// iterates stay stabilizing and decrease to the maximal solution, which is the stabilizing one
/// when that exists; convergence is then quadratic. Stops when the relative change is below
/// `1e-12`, or stagnates at round-off level below `1e-8`.
fn newton(d: &Data, mut s: DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let mut last_change = f64::INFINITY;
    for _ in 0..NEWTON_MAX_ITER {
        let k = stabilizing_gain(d, &s)?;
        let next = newton_step(d, &k).ok_or(LqrError::Singular {
            what: "closed-loop lyapunov equation",
        })?;
        let change = (&next - &s).norm();
        let size = next.norm();
        s = next;
        if change <= 1e-12 * size || (change <= 1e-8 * size && change >= last_change) {
            return Ok(s);
        }
        last_change = change;
    }
    Err(LqrError::NoConvergence {
        iterations: NEWTON_MAX_ITER,
    })
}

/// Iteration budget of the fallback Newton iteration.
const NEWTON_MAX_ITER: usize = 100;

/// Check everything and solve the LQR problem; see the [module docs](self) for the conventions,
/// the checks and the algorithm. Returns only verified stabilizing solutions.
pub fn solve(p: &LqrProblem) -> Result<LqrSolution, LqrError> {
    let d = checked(p)?;
    check_stabilizable(&d)?;
    check_boundary_detectable(&d)?;
    let first = doubling(&d, 0.0).and_then(|s0| verify(&d, polish(&d, s0)));
    let first_err = match first {
        Ok(sol) => return Ok(sol),
        Err(e) => e,
    };
    // Fallback: the doubling algorithm needs (q~, a~) detectable. Without it, regularize q~ to
    // get a stabilizing gain, then Newton on the real data converges to the stabilizing solution
    // if there is one.
    let second = doubling(&d, fallback_delta(&d))
        .and_then(|s1| newton(&d, s1))
        .and_then(|s| verify(&d, polish(&d, s)));
    match second {
        Ok(sol) => Ok(sol),
        Err(second_err) => {
            if matches!(first_err, LqrError::ClosedLoopNotStable { .. }) {
                Err(first_err)
            } else if matches!(second_err, LqrError::ClosedLoopNotStable { .. }) {
                Err(second_err)
            } else {
                Err(first_err)
            }
        }
    }
}

/// Only the checks that [`solve`] makes before solving (shapes, values, definiteness,
/// stabilizability, no unobservable mode on the stability boundary).
pub fn validate(p: &LqrProblem) -> Result<(), LqrError> {
    let d = checked(p)?;
    check_stabilizable(&d)?;
    check_boundary_detectable(&d)
}

/// Refuse unless every pole is strictly stable; the least stable one is named.
fn check_poles(d: &Data, ac: &DMatrix<f64>, poles: &[C64]) -> Result<(), LqrError> {
    let scale = ac.norm();
    let worst = poles.iter().copied().max_by(|x, y| {
        if d.discrete {
            x.norm().total_cmp(&y.norm())
        } else {
            x.re.total_cmp(&y.re)
        }
    });
    match worst {
        Some(pole) if !strictly_stable(pole, d.discrete, scale) => {
            Err(LqrError::ClosedLoopNotStable {
                pole,
                discrete: d.discrete,
            })
        }
        _ => Ok(()),
    }
}

/// Final verification: closed-loop stability, residual, `s` positive semidefinite.
fn verify(d: &Data, s: DMatrix<f64>) -> Result<LqrSolution, LqrError> {
    if s.iter().any(|x| !x.is_finite()) {
        return Err(LqrError::ResidualTooLarge {
            residual: f64::INFINITY,
        });
    }
    let (k, _) = gain(d, &s).ok_or(LqrError::Singular {
        what: if d.discrete { "r + b'sb" } else { "r" },
    })?;
    let ac = &d.a - &d.b * &k;
    let poles = schur::eigenvalues_real(&ac).ok_or(LqrError::Eigen { matrix: "a - b k" })?;
    check_poles(d, &ac, &poles)?;
    let residual = residual(d, &s);
    if residual.is_nan() || residual > RESIDUAL_TOLERANCE {
        return Err(LqrError::ResidualTooLarge { residual });
    }
    let ev_s = sym_eigenvalues("s", &s)?;
    let smin = ev_s[0];
    // Scale: the size of S itself, or (when S is about zero) the size a cost-to-go of Q has:
    // ||Q|| (discrete) or ||Q|| / ||A - BK|| (continuous).
    let natural = if d.discrete {
        d.q.norm()
    } else {
        d.q.norm() / ac.norm().max(d.a.norm()).max(f64::MIN_POSITIVE)
    };
    let sscale = ev_s.iter().fold(natural, |m, l| m.max(l.abs()));
    if smin < -SEMIDEFINITE_TOLERANCE * sscale {
        return Err(LqrError::SolutionNotPositiveSemidefinite {
            min_eigenvalue: smin,
        });
    }
    Ok(LqrSolution {
        k,
        s,
        poles,
        residual,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, v)
    }

    #[test]
    fn number_formatting() {
        assert_eq!(num(-1e-3), "-0.001");
        assert_eq!(num(-1e-5), "-1e-5");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1.5), "1.5");
        assert_eq!(num(-293.97061051), "-293.971");
        assert_eq!(num(2.5e7), "2.5e7");
        assert_eq!(cnum(Complex::new(1.0, -2.0)), "1-2i");
        assert_eq!(cnum(Complex::new(0.5, 0.25)), "0.5+0.25i");
    }

    #[test]
    fn double_integrator_closed_form() {
        // A = [0 1; 0 0], B = [0; 1], Q = I, R = 1: K = [1, sqrt(3)].
        let p = LqrProblem::continuous(
            m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            m(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
            DMatrix::identity(1, 1),
        );
        let sol = solve(&p).unwrap();
        assert!((sol.k[(0, 0)] - 1.0).abs() < 1e-12);
        assert!((sol.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-12);
        assert!(sol.residual < 1e-14);
    }

    #[test]
    fn zero_state_matrix_is_handled() {
        // A = 0 (pure integrators): Schur of the zero matrix must not produce NaN.
        let p = LqrProblem::continuous(
            DMatrix::zeros(3, 3),
            DMatrix::identity(3, 3),
            DMatrix::identity(3, 3),
            DMatrix::identity(3, 3),
        );
        let sol = solve(&p).unwrap();
        assert!((sol.k - DMatrix::<f64>::identity(3, 3)).norm() < 1e-12);
    }

    #[test]
    fn stable_plant_without_state_cost_gives_zero_gain() {
        let p = LqrProblem::discrete(
            m(2, 2, &[0.5, 0.1, 0.0, -0.3]),
            m(2, 1, &[1.0, 1.0]),
            DMatrix::zeros(2, 2),
            DMatrix::identity(1, 1),
        );
        let sol = solve(&p).unwrap();
        assert!(sol.k.norm() < 1e-14);
        assert!(sol.s.norm() < 1e-14);
    }

    #[test]
    fn undetectable_marginal_mode_is_refused() {
        // A = 0, Q = 0: the only Riccati solution S = 0 leaves the closed-loop pole at 0.
        let p = LqrProblem::continuous(
            DMatrix::zeros(1, 1),
            DMatrix::identity(1, 1),
            DMatrix::zeros(1, 1),
            DMatrix::identity(1, 1),
        );
        let e = solve(&p).unwrap_err();
        assert!(
            matches!(e, LqrError::NotDetectable { eigenvalue, discrete: false, cross: false, .. }
                if eigenvalue == Complex::new(0.0, 0.0)),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "q, a: no stabilizing solution: eigenvalue 0 of a (Re = 0) is unobservable from q \
             (smallest singular value of [a - lambda i; q^1/2] is 0)"
        );
        // Discrete analogue: A = 1, Q = 0.
        let p = LqrProblem::discrete(
            DMatrix::identity(1, 1),
            DMatrix::identity(1, 1),
            DMatrix::zeros(1, 1),
            DMatrix::identity(1, 1),
        );
        let e = solve(&p).unwrap_err();
        assert!(
            matches!(e, LqrError::NotDetectable { discrete: true, .. }),
            "{e:?}"
        );
        // Even past the checks, verification refuses the non-stabilizing S = 0 ...
        let p = LqrProblem::continuous(
            DMatrix::zeros(1, 1),
            DMatrix::identity(1, 1),
            DMatrix::zeros(1, 1),
            DMatrix::identity(1, 1),
        );
        let d = checked(&p).unwrap();
        let s0 = doubling(&d, 0.0).unwrap();
        assert!(matches!(
            verify(&d, s0),
            Err(LqrError::ClosedLoopNotStable { .. })
        ));
        // ... and the Newton fallback does not converge to a stabilizing answer.
        let s1 = doubling(&d, fallback_delta(&d)).unwrap();
        assert!(matches!(
            newton(&d, s1),
            Err(LqrError::NoConvergence { .. })
        ));
    }

    #[test]
    fn verification_refuses_a_wrong_solution() {
        let p = LqrProblem::continuous(
            m(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            m(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
            DMatrix::identity(1, 1),
        );
        let d = checked(&p).unwrap();
        let good = solve(&p).unwrap().s;
        // Stabilizing but not a solution.
        let e = verify(&d, &good * 1.01).unwrap_err();
        assert!(matches!(e, LqrError::ResidualTooLarge { .. }), "{e:?}");
        assert!(e.to_string().starts_with("riccati: relative residual"));
        // Not stabilizing.
        let e = verify(&d, DMatrix::zeros(2, 2)).unwrap_err();
        assert!(matches!(e, LqrError::ClosedLoopNotStable { .. }), "{e:?}");
        // Not finite.
        let e = verify(&d, DMatrix::from_element(2, 2, f64::NAN)).unwrap_err();
        assert!(matches!(e, LqrError::ResidualTooLarge { .. }), "{e:?}");
    }

    #[test]
    fn unobservable_unstable_mode_is_still_stabilized() {
        // A = 1, B = 1, Q = 0, R = 1: stabilizing solution s = 2 (k = 2, pole -1), not s = 0.
        let one = DMatrix::identity(1, 1);
        let p = LqrProblem::continuous(one.clone(), one.clone(), DMatrix::zeros(1, 1), one);
        let sol = solve(&p).unwrap();
        assert!((sol.s[(0, 0)] - 2.0).abs() < 1e-12);
        assert!((sol.poles[0].re + 1.0).abs() < 1e-12);
    }

    #[test]
    fn newton_refinement_keeps_the_answer() {
        let p = LqrProblem::continuous(
            m(2, 2, &[1.0, 2.0, -3.0, 0.5]),
            m(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
            DMatrix::identity(1, 1),
        );
        let d = checked(&p).unwrap();
        let s0 = doubling(&d, 0.0).unwrap();
        let s1 = polish(&d, s0.clone());
        assert!((&s1 - &s0).norm() < 1e-10 * s0.norm());
        assert!(residual(&d, &s1) <= residual(&d, &s0));
    }
}
