//! LQR design: reference values (NOTES.md, SciPy), closed forms, random systems against an
//! independent eigenvector method, every refusal, and the `grasp-design lqr` JSON contract.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use grasp_design::cli_lqr;
use grasp_design::lqr::{self, LqrError, LqrProblem, LqrSolution};
use nalgebra::{DMatrix, Schur, SVD};
use num_complex::Complex;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type C64 = Complex<f64>;

fn mat(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, v)
}

// ---------------------------------------------------------------------------------------------
// The paper's model (NOTES.md, section 6 numbers, notes 1-2).

const M: f64 = 0.05;
const INERTIA: f64 = 1.3202e-3;
const KX: f64 = 15.0;
const KY: f64 = 12.0;
const KPHI: f64 = 0.3881;
const R1: (f64, f64) = (0.05, 0.07);
const R2: (f64, f64) = (0.05, 0.0289);

/// `sign = -1`: the physical model (eq 19, restoring springs); `sign = +1`: eq 21 as printed.
fn grasp_model(sign: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::<f64>::zeros(6, 6);
    a[(0, 1)] = 1.0;
    a[(2, 3)] = 1.0;
    a[(4, 5)] = 1.0;
    a[(1, 0)] = sign * KX / M;
    a[(3, 2)] = sign * KY / M;
    a[(5, 4)] = sign * KPHI / INERTIA;
    let mut b = DMatrix::<f64>::zeros(6, 4);
    b[(1, 0)] = 1.0 / M;
    b[(1, 2)] = 1.0 / M;
    b[(3, 1)] = 1.0 / M;
    b[(3, 3)] = 1.0 / M;
    let row = [-R1.1, R1.0, -R2.1, R2.0];
    for (j, v) in row.iter().enumerate() {
        b[(5, j)] = v / INERTIA;
    }
    (a, b)
}

#[test]
fn notes_model_matrices() {
    let (a, b) = grasp_model(-1.0);
    assert!((a[(1, 0)] + 300.0).abs() < 1e-12);
    assert!((a[(3, 2)] + 240.0).abs() < 1e-12);
    assert!((a[(5, 4)] + 293.9706).abs() < 1e-4);
    let expected = [-53.0223, 37.8730, -21.8906, 37.8730];
    for (j, v) in expected.iter().enumerate() {
        assert!((b[(5, j)] - v).abs() < 1e-4, "B[5][{j}]");
    }
}

#[test]
fn notes_reference_gain_matches_python_control() {
    let (a, b) = grasp_model(-1.0);
    let p = LqrProblem::continuous(a, b, DMatrix::identity(6, 6), DMatrix::identity(4, 4));
    let sol = lqr::solve(&p).unwrap();
    #[rustfmt::skip]
    let reference = mat(4, 6, &[
        0.75862, 0.14608, -0.03969, 0.57134, 0.19036, -0.80420,
        1.04968, 0.16231, -0.85002, 0.55108, 0.63417, 0.42014,
        0.27688, 0.95905, -0.70604, -0.24951, 0.19676, -0.02536,
        1.04968, 0.16231, -0.85002, 0.55108, 0.63417, 0.42014,
    ]);
    for i in 0..4 {
        for j in 0..6 {
            assert!(
                (sol.k[(i, j)] - reference[(i, j)]).abs() < 1e-4,
                "K[{i}][{j}] = {} vs {}",
                sol.k[(i, j)],
                reference[(i, j)]
            );
        }
    }
    // Both contacts have x = 0.05, so rows 2 and 4 (index 1 and 3) coincide.
    assert!((sol.k.row(1) - sol.k.row(3)).norm() < 1e-9);
    assert!(sol.residual < 1e-12, "residual {}", sol.residual);
    assert_eq!(sol.poles.len(), 6);
    assert!(sol.poles.iter().all(|z| z.re < 0.0));
    check_continuous(&p, &sol);
}

#[test]
fn notes_printed_sign_variant_row1() {
    let (a, b) = grasp_model(1.0);
    // The open loop is unstable (eigenvalues +-sqrt(300) etc.).
    let p = LqrProblem::continuous(a, b, DMatrix::identity(6, 6), DMatrix::identity(4, 4));
    let sol = lqr::solve(&p).unwrap();
    let reference = [-19.46322, -0.92832, 29.14928, 1.9698, -18.33281, -1.48441];
    for (j, v) in reference.iter().enumerate() {
        assert!(
            (sol.k[(0, j)] - v).abs() < 1e-4,
            "K[0][{j}] = {} vs {v}",
            sol.k[(0, j)]
        );
    }
    check_continuous(&p, &sol);
}

// ---------------------------------------------------------------------------------------------
// SciPy 1.17 `solve_continuous_are` / `solve_discrete_are` with the cross term `s = N`.

/// `(a, b, q, r, n)`.
type Data5 = (
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
);

fn scipy_problem() -> Data5 {
    let a = mat(3, 3, &[0.2, 1.0, -0.5, -1.0, 0.3, 0.4, 0.6, -0.2, -0.1]);
    let b = mat(3, 2, &[1.0, 0.0, 0.5, -1.0, 0.0, 2.0]);
    let q = mat(3, 3, &[2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5]);
    let r = mat(2, 2, &[1.0, 0.2, 0.2, 0.5]);
    let n = mat(3, 2, &[0.1, 0.0, 0.0, 0.2, 0.05, -0.1]);
    (a, b, q, r, n)
}

#[test]
fn scipy_reference_care_with_cross_term() {
    let (a, b, q, r, n) = scipy_problem();
    let p = LqrProblem::continuous(a, b, q, r).with_cross(n);
    let sol = lqr::solve(&p).unwrap();
    #[rustfmt::skip]
    let k = mat(2, 3, &[
        1.6242856557165317, 0.3659768723668991, -0.3419327295521354,
        -1.8727393815757933, 0.7811628386500528, 2.066126841139483,
    ]);
    #[rustfmt::skip]
    let s = mat(3, 3, &[
        1.487908787304346, -0.6763420158059458, -0.643927287725268,
        -0.6763420158059458, 2.397102911805711, 1.3304398528020585,
        -0.643927287725268, 1.3304398528020585, 1.1975583637306864,
    ]);
    assert!((&sol.k - k).norm() < 1e-10, "{}", sol.k);
    assert!((&sol.s - s).norm() < 1e-10, "{}", sol.s);
    let expected = [
        C64::new(-1.9997076210628528, -1.2584869526675198),
        C64::new(-1.9997076210628528, 1.2584869526675198),
        C64::new(-0.7589496934031872, 0.0),
    ];
    for (z, e) in sol.poles.iter().zip(expected.iter()) {
        assert!((z - e).norm() < 1e-10, "{z} vs {e}");
    }
    check_continuous(&p, &sol);
}

#[test]
fn scipy_reference_dare_with_cross_term() {
    let (a, b, q, r, n) = scipy_problem();
    let p = LqrProblem::discrete(a, b, q, r).with_cross(n);
    let sol = lqr::solve(&p).unwrap();
    #[rustfmt::skip]
    let k = mat(2, 3, &[
        0.0282182703543263, 0.7044197470536969, -0.2653778852783398,
        0.48551817143593556, -0.08478145186694981, -0.1726615876958152,
    ]);
    #[rustfmt::skip]
    let s = mat(3, 3, &[
        2.6549009543627164, 0.4201795883253911, -0.41154336958421917,
        0.4201795883253911, 1.7459132639502921, -0.34504120054203646,
        -0.41154336958421917, -0.34504120054203646, 0.9401360601563762,
    ]);
    assert!((&sol.k - k).norm() < 1e-10, "{}", sol.k);
    assert!((&sol.s - s).norm() < 1e-10, "{}", sol.s);
    let mut mags: Vec<f64> = sol.poles.iter().map(|z| z.norm()).collect();
    mags.sort_by(f64::total_cmp);
    let expected = [
        0.05973074214874208,
        0.22800123202876293,
        0.22800123202876293,
    ];
    for (m, e) in mags.iter().zip(expected.iter()) {
        assert!((m - e).abs() < 1e-10);
    }
    check_discrete(&p, &sol);
}

// ---------------------------------------------------------------------------------------------
// Independent checks.

fn n_or_zero(p: &LqrProblem) -> DMatrix<f64> {
    p.n.clone()
        .unwrap_or_else(|| DMatrix::zeros(p.a.nrows(), p.b.ncols()))
}

/// Eigenvalues through nalgebra (bounded), for comparing the reported poles.
fn nalgebra_eigenvalues(m: &DMatrix<f64>) -> Vec<C64> {
    let s = Schur::try_new(m.clone(), f64::EPSILON, 100_000).expect("nalgebra schur");
    let mut v: Vec<C64> = s.complex_eigenvalues().iter().copied().collect();
    v.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    v
}

fn same_spectrum(a: &[C64], b: &[C64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let mut rest: Vec<C64> = b.to_vec();
    for z in a {
        let (i, d) = rest
            .iter()
            .enumerate()
            .map(|(i, w)| (i, (z - w).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        assert!(d <= tol, "eigenvalue {z} unmatched (closest at {d})");
        rest.swap_remove(i);
    }
}

fn common_checks(p: &LqrProblem, sol: &LqrSolution) {
    let (ns, ms) = p.b.shape();
    assert_eq!(sol.k.shape(), (ms, ns));
    assert_eq!(sol.s.shape(), (ns, ns));
    assert!(sol.residual <= lqr::RESIDUAL_TOLERANCE);
    // Symmetric positive semidefinite S.
    assert!((&sol.s - sol.s.transpose()).norm() <= 1e-12 * sol.s.norm().max(1e-300));
    // (Round-off relative to the size of S, or to that of a cost-to-go of Q when S is about 0.)
    let ac = &p.a - &p.b * &sol.k;
    let natural = if p.discrete {
        p.q.norm()
    } else {
        p.q.norm() / ac.norm().max(p.a.norm())
    };
    let ev = sol.s.clone().symmetric_eigenvalues();
    let smax = ev.iter().fold(natural, |m, l| m.max(l.abs()));
    assert!(ev.iter().all(|&l| l >= -1e-9 * smax), "S not PSD: {ev}");
    // The poles are the eigenvalues of A - BK and strictly stable.
    let ev = nalgebra_eigenvalues(&ac);
    same_spectrum(&sol.poles, &ev, 1e-7 * ac.norm().max(1.0));
    for z in &sol.poles {
        if p.discrete {
            assert!(z.norm() < 1.0, "pole {z}");
        } else {
            assert!(z.re < 0.0, "pole {z}");
        }
    }
    // Real poles exactly real, complex ones in exact conjugate pairs.
    for z in &sol.poles {
        if z.im != 0.0 {
            assert!(sol.poles.contains(&z.conj()));
        }
    }
}

/// CARE: K = R^-1 (B'S + N') and the residual, computed here from the definitions.
fn check_continuous(p: &LqrProblem, sol: &LqrSolution) {
    common_checks(p, sol);
    let n = n_or_zero(p);
    let l = p.b.transpose() * &sol.s + n.transpose();
    let k = p.r.clone().lu().solve(&l).unwrap();
    assert!(
        (&k - &sol.k).norm() <= 1e-9 * k.norm().max(1e-12),
        "K formula"
    );
    let sa = &sol.s * &p.a;
    let res = sa.transpose() + &sa - l.transpose() * &k + &p.q;
    let scale = 2.0 * sa.norm() + (l.transpose() * &k).norm() + p.q.norm();
    assert!(res.norm() <= 1e-9 * scale.max(1e-300), "CARE residual");
}

/// DARE: K = (R + B'SB)^-1 (B'SA + N') and the residual.
fn check_discrete(p: &LqrProblem, sol: &LqrSolution) {
    common_checks(p, sol);
    let n = n_or_zero(p);
    let s = &sol.s;
    let l = p.b.transpose() * s * &p.a + n.transpose();
    let m = &p.r + p.b.transpose() * s * &p.b;
    let k = m.lu().solve(&l).unwrap();
    assert!(
        (&k - &sol.k).norm() <= 1e-9 * k.norm().max(1e-12),
        "K formula"
    );
    let asa = p.a.transpose() * s * &p.a;
    let res = &asa - s - l.transpose() * &k + &p.q;
    let scale = asa.norm() + s.norm() + (l.transpose() * &k).norm() + p.q.norm();
    assert!(res.norm() <= 1e-9 * scale.max(1e-300), "DARE residual");
}

/// Independent reference: the stable invariant subspace of the Hamiltonian (CARE) or of the
/// symplectic matrix (DARE, needs A~ invertible) from eigenvectors (null vectors by SVD):
/// `[U1; U2]` spans it and `S = U2 U1^-1`. Requires distinct eigenvalues (generic).
fn eigenvector_reference(p: &LqrProblem) -> Option<DMatrix<f64>> {
    let ns = p.a.nrows();
    let n = n_or_zero(p);
    let rinv = p.r.clone().try_inverse()?;
    let a_t = &p.a - &p.b * &rinv * n.transpose();
    let q_t = &p.q - &n * &rinv * n.transpose();
    let g = &p.b * &rinv * p.b.transpose();
    let mut h = DMatrix::<f64>::zeros(2 * ns, 2 * ns);
    if p.discrete {
        let ait = a_t.transpose().try_inverse()?;
        h.view_mut((0, 0), (ns, ns))
            .copy_from(&(&a_t + &g * &ait * &q_t));
        h.view_mut((0, ns), (ns, ns)).copy_from(&(-&g * &ait));
        h.view_mut((ns, 0), (ns, ns)).copy_from(&(-&ait * &q_t));
        h.view_mut((ns, ns), (ns, ns)).copy_from(&ait);
    } else {
        h.view_mut((0, 0), (ns, ns)).copy_from(&a_t);
        h.view_mut((0, ns), (ns, ns)).copy_from(&(-&g));
        h.view_mut((ns, 0), (ns, ns)).copy_from(&(-&q_t));
        h.view_mut((ns, ns), (ns, ns))
            .copy_from(&(-a_t.transpose()));
    }
    let ev = nalgebra_eigenvalues(&h);
    let stable: Vec<C64> = ev
        .into_iter()
        .filter(|z| {
            if p.discrete {
                z.norm() < 1.0
            } else {
                z.re < 0.0
            }
        })
        .collect();
    if stable.len() != ns {
        return None;
    }
    let hc = h.map(|x| C64::new(x, 0.0));
    let mut u = DMatrix::<C64>::zeros(2 * ns, ns);
    for (c, lam) in stable.iter().enumerate() {
        let shifted = &hc - DMatrix::<C64>::identity(2 * ns, 2 * ns) * *lam;
        let svd = SVD::try_new(shifted, false, true, f64::EPSILON, 100_000)?;
        let vt = svd.v_t?;
        let v = vt.row(2 * ns - 1).adjoint();
        u.column_mut(c).copy_from(&v);
    }
    let u1 = u.rows(0, ns).into_owned();
    let u2 = u.rows(ns, ns).into_owned();
    let x = u1.transpose().lu().solve(&u2.transpose())?.transpose(); // U2 U1^-1
    let xr = x.map(|z| z.re);
    let xi = x.map(|z| z.im);
    assert!(xi.norm() <= 1e-6 * xr.norm().max(1.0));
    Some((&xr + xr.transpose()) * 0.5)
}

fn random_problem(rng: &mut StdRng, discrete: bool, cross: bool) -> LqrProblem {
    let ns = rng.gen_range(1..=6);
    let ms = rng.gen_range(1..=3);
    let scale_a = if discrete {
        1.3 / (ns as f64).sqrt()
    } else {
        1.5
    };
    let a = DMatrix::from_fn(ns, ns, |_, _| rng.gen_range(-1.0..1.0) * scale_a);
    let b = DMatrix::from_fn(ns, ms, |_, _| rng.gen_range(-1.0..1.0));
    let w = DMatrix::from_fn(ns + ms, ns + ms, |_, _| rng.gen_range(-1.0..1.0));
    let mut c = &w * w.transpose();
    for i in 0..ns + ms {
        c[(i, i)] += 0.05;
    }
    let q = c.view((0, 0), (ns, ns)).into_owned();
    let r = c.view((ns, ns), (ms, ms)).into_owned();
    let n = c.view((0, ns), (ns, ms)).into_owned();
    LqrProblem {
        a,
        b,
        q,
        r,
        n: if cross { Some(n) } else { None },
        discrete,
    }
}

fn random_systems(discrete: bool, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut compared = 0;
    for case in 0..400 {
        let cross = case % 2 == 1;
        let p = random_problem(&mut rng, discrete, cross);
        let sol = match lqr::solve(&p) {
            Ok(s) => s,
            // Random B is controllable with probability 1; refusals would be a bug.
            Err(e) => panic!("case {case}: {e}"),
        };
        if discrete {
            check_discrete(&p, &sol);
        } else {
            check_continuous(&p, &sol);
        }
        if let Some(x) = eigenvector_reference(&p) {
            let err = (&x - &sol.s).norm() / sol.s.norm().max(1e-12);
            // The eigenvector method is the less accurate one; it fails only when eigenvalues
            // nearly coincide, so allow a generous bound and count the close agreements.
            assert!(
                err < 1e-5,
                "case {case}: S differs from the eigenvector method by {err}"
            );
            compared += 1;
        }
    }
    assert!(compared > 350, "only {compared} comparisons");
}

#[test]
fn random_continuous_systems_with_and_without_cross_term() {
    random_systems(false, 2024);
}

#[test]
fn random_discrete_systems_with_and_without_cross_term() {
    random_systems(true, 4048);
}

#[test]
fn scalar_closed_forms() {
    let mut rng = StdRng::seed_from_u64(99);
    for case in 0..500 {
        let a: f64 = rng.gen_range(-3.0..3.0);
        let b: f64 = rng.gen_range(0.2..2.0) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let r: f64 = rng.gen_range(0.1..3.0);
        let q0: f64 = rng.gen_range(0.0..3.0);
        let n: f64 = rng.gen_range(-1.0..1.0) * (q0 * r).sqrt() * 0.99;
        let q = q0 + 0.01;
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        let discrete = case % 2 == 1;
        let p = LqrProblem {
            a: one(a),
            b: one(b),
            q: one(q),
            r: one(r),
            n: Some(one(n)),
            discrete,
        };
        let sol = lqr::solve(&p).unwrap();
        // CARE: b^2 s^2 + 2 (n b - a r) s + (n^2 - q r) = 0;
        // DARE: b^2 s^2 + (r - r a^2 - q b^2 + 2 a b n) s + (n^2 - r q) = 0;
        // the stabilizing root is the larger one (the product of the roots is <= 0).
        let (c2, c1, c0) = if discrete {
            (
                b * b,
                r - r * a * a - q * b * b + 2.0 * a * b * n,
                n * n - r * q,
            )
        } else {
            (b * b, 2.0 * (n * b - a * r), n * n - q * r)
        };
        let s = (-c1 + (c1 * c1 - 4.0 * c2 * c0).sqrt()) / (2.0 * c2);
        let k = if discrete {
            (b * s * a + n) / (r + b * s * b)
        } else {
            (b * s + n) / r
        };
        assert!(
            (sol.s[(0, 0)] - s).abs() <= 1e-9 * s.abs().max(1.0),
            "case {case}"
        );
        assert!(
            (sol.k[(0, 0)] - k).abs() <= 1e-9 * k.abs().max(1.0),
            "case {case}"
        );
        let pole = a - b * k;
        assert!((sol.poles[0].re - pole).abs() <= 1e-9 * pole.abs().max(1.0));
    }
}

#[test]
fn unobservable_unstable_mode_is_stabilized_anyway() {
    // Q = 0 on an unstable mode: (Q, A) is not detectable, but the stabilizing solution exists
    // (it mirrors the unstable pole). Continuous: A = diag(1, -2), B = [1; 1], Q = diag(0, 1).
    let p = LqrProblem::continuous(
        mat(2, 2, &[1.0, 0.0, 0.0, -2.0]),
        mat(2, 1, &[1.0, 1.0]),
        mat(2, 2, &[0.0, 0.0, 0.0, 1.0]),
        DMatrix::identity(1, 1),
    );
    let sol = lqr::solve(&p).unwrap();
    check_continuous(&p, &sol);
    // Discrete, with a cross term: A = diag(2, 0.5), B = [1; 0.5].
    let p = LqrProblem::discrete(
        mat(2, 2, &[2.0, 0.0, 0.0, 0.5]),
        mat(2, 1, &[1.0, 0.5]),
        mat(2, 2, &[0.0, 0.0, 0.0, 1.0]),
        DMatrix::identity(1, 1),
    )
    .with_cross(mat(2, 1, &[0.0, 0.5]));
    let sol = lqr::solve(&p).unwrap();
    check_discrete(&p, &sol);
    // The scalar case has the closed form s = 2 a / b^2 (continuous) : a = 1, b = 1 -> 2.
    let one = DMatrix::identity(1, 1);
    let p = LqrProblem::continuous(one.clone(), one.clone(), DMatrix::zeros(1, 1), one);
    let sol = lqr::solve(&p).unwrap();
    assert!((sol.s[(0, 0)] - 2.0).abs() < 1e-12);
}

#[test]
fn ill_conditioned_weights_still_verified() {
    // Widely spread weights and time scales.
    let a = mat(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -1e-3, -1.0, -1e2]);
    let b = mat(3, 1, &[0.0, 0.0, 1.0]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e4, 1.0, 1e-4]));
    let r = DMatrix::from_element(1, 1, 1e-2);
    let p = LqrProblem::continuous(a.clone(), b.clone(), q.clone(), r.clone());
    let sol = lqr::solve(&p).unwrap();
    check_continuous(&p, &sol);
    let p = LqrProblem::discrete(
        DMatrix::identity(3, 3) + a * 1e-3,
        b * 1e-3,
        q * 1e-3,
        r * 1e-3,
    );
    let sol = lqr::solve(&p).unwrap();
    check_discrete(&p, &sol);
}

#[test]
fn fine_step_discretization_approaches_the_continuous_gain() {
    // Forward-Euler discretization with step h of the SciPy example: the DARE gain of
    // (I + hA, hB, hQ, hR, hN) tends to the CARE gain as h -> 0 (error O(h)).
    let (a, b, q, r, n) = scipy_problem();
    let kc = lqr::solve(
        &LqrProblem::continuous(a.clone(), b.clone(), q.clone(), r.clone()).with_cross(n.clone()),
    )
    .unwrap()
    .k;
    let mut errs = vec![];
    for h in [1e-2, 1e-3] {
        let p = LqrProblem::discrete(DMatrix::identity(3, 3) + &a * h, &b * h, &q * h, &r * h)
            .with_cross(&n * h);
        let kd = lqr::solve(&p).unwrap().k;
        errs.push((kd - &kc).norm() / kc.norm());
    }
    assert!(errs[1] < 1e-2, "{errs:?}");
    assert!(errs[1] < errs[0] / 5.0, "{errs:?}");
}

// ---------------------------------------------------------------------------------------------
// Refusals.

fn base() -> LqrProblem {
    LqrProblem::continuous(
        mat(2, 2, &[0.0, 1.0, -1.0, 0.0]),
        mat(2, 1, &[0.0, 1.0]),
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1),
    )
}

fn one_line(e: &LqrError) -> String {
    let s = e.to_string();
    assert!(!s.contains('\n'), "multi-line message: {s}");
    s
}

#[test]
fn shape_mismatches_name_the_matrix() {
    let mut p = base();
    p.a = DMatrix::zeros(2, 3);
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(
            e,
            LqrError::Shape {
                matrix: "a",
                expected: (2, 2),
                found: (2, 3),
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        one_line(&e),
        "a: wrong shape: expected 2x2, found 2x3 (must be square)"
    );

    let mut p = base();
    p.b = DMatrix::zeros(3, 1);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(
        e,
        LqrError::Shape {
            matrix: "b",
            expected: (2, 1),
            found: (3, 1),
            ..
        }
    ));
    assert!(one_line(&e).starts_with("b: wrong shape: expected 2x1, found 3x1"));

    let mut p = base();
    p.q = DMatrix::identity(3, 3);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(e, LqrError::Shape { matrix: "q", .. }), "{e:?}");

    let mut p = base();
    p.r = DMatrix::identity(2, 2);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(
        e,
        LqrError::Shape {
            matrix: "r",
            expected: (1, 1),
            found: (2, 2),
            ..
        }
    ));

    let p = base().with_cross(DMatrix::zeros(1, 2));
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(
        e,
        LqrError::Shape {
            matrix: "n",
            expected: (2, 1),
            found: (1, 2),
            ..
        }
    ));
    assert!(one_line(&e).starts_with("n: "));
}

#[test]
fn empty_matrices_are_refused() {
    let mut p = base();
    p.a = DMatrix::zeros(0, 0);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(e, LqrError::Empty { matrix: "a", .. }), "{e:?}");
    assert_eq!(one_line(&e), "a: empty matrix (0x0)");
    let mut p = base();
    p.b = DMatrix::zeros(2, 0);
    assert!(matches!(
        lqr::solve(&p).unwrap_err(),
        LqrError::Empty {
            matrix: "b",
            rows: 2,
            cols: 0
        }
    ));
}

#[test]
fn non_finite_entries_are_refused_with_position() {
    for (name, val) in [
        ("a", f64::NAN),
        ("b", f64::INFINITY),
        ("q", f64::NEG_INFINITY),
    ] {
        let mut p = base();
        match name {
            "a" => p.a[(1, 0)] = val,
            "b" => p.b[(1, 0)] = val,
            _ => p.q[(1, 0)] = val,
        }
        let e = lqr::solve(&p).unwrap_err();
        match &e {
            LqrError::NonFinite {
                matrix, row, col, ..
            } => {
                assert_eq!((*matrix, *row, *col), (name, 1, 0));
            }
            other => panic!("{other:?}"),
        }
        assert!(one_line(&e).starts_with(&format!("{name}: entry [1][0] is not finite")));
    }
    let mut p = base().with_cross(DMatrix::zeros(2, 1));
    if let Some(n) = p.n.as_mut() {
        n[(0, 0)] = f64::NAN;
    }
    assert!(matches!(
        lqr::solve(&p).unwrap_err(),
        LqrError::NonFinite {
            matrix: "n",
            row: 0,
            col: 0,
            ..
        }
    ));
}

#[test]
fn r_not_positive_definite_is_refused() {
    let mut p = base();
    p.r = DMatrix::from_element(1, 1, -1e-3);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(
        e,
        LqrError::NotPositiveDefinite { matrix: "r", .. }
    ));
    assert_eq!(
        one_line(&e),
        "r: not positive definite (smallest eigenvalue -0.001)"
    );
    // Singular R.
    let mut p = base();
    p.b = mat(2, 2, &[0.0, 0.0, 1.0, 1.0]);
    p.r = mat(2, 2, &[1.0, 1.0, 1.0, 1.0]);
    assert!(matches!(
        lqr::solve(&p).unwrap_err(),
        LqrError::NotPositiveDefinite { matrix: "r", .. }
    ));
}

#[test]
fn r_and_q_not_symmetric_are_refused() {
    let mut p = base();
    p.b = mat(2, 2, &[0.0, 0.0, 1.0, 1.0]);
    p.r = mat(2, 2, &[2.0, 0.5, 0.0, 2.0]);
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(
            e,
            LqrError::NotSymmetric {
                matrix: "r",
                row: 0,
                col: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(one_line(&e), "r: not symmetric (r[0][1] - r[1][0] = 0.5)");
    let mut p = base();
    p.q = mat(2, 2, &[1.0, 0.0, 1e-3, 1.0]);
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotSymmetric { matrix: "q", .. }),
        "{e:?}"
    );
    // Round-off asymmetry is accepted.
    let mut p = base();
    p.q = mat(2, 2, &[1.0, 1e-17, 0.0, 1.0]);
    assert!(lqr::solve(&p).is_ok());
}

#[test]
fn cost_not_positive_semidefinite_is_refused() {
    // Q, R fine on their own, but N too large: [Q N; N' R] is indefinite.
    let p = base().with_cross(mat(2, 1, &[2.0, 0.0]));
    let e = lqr::solve(&p).unwrap_err();
    match &e {
        LqrError::NotPositiveSemidefinite {
            matrix,
            min_eigenvalue,
        } => {
            assert_eq!(*matrix, "[q n; n' r]");
            assert!((min_eigenvalue - (1.0 - 2.0)).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        one_line(&e),
        "[q n; n' r]: not positive semidefinite (smallest eigenvalue -1)"
    );
    // Without a cross term the check is on Q itself.
    let mut p = base();
    p.q = mat(2, 2, &[1.0, 0.0, 0.0, -0.5]);
    let e = lqr::solve(&p).unwrap_err();
    assert!(matches!(
        e,
        LqrError::NotPositiveSemidefinite { matrix: "q", .. }
    ));
    // The boundary (Q = N R^-1 N') is accepted.
    let p = LqrProblem::continuous(
        mat(2, 2, &[-1.0, 1.0, 0.0, -2.0]),
        mat(2, 1, &[0.0, 1.0]),
        mat(2, 2, &[1.0, 0.0, 0.0, 0.0]),
        DMatrix::identity(1, 1),
    )
    .with_cross(mat(2, 1, &[1.0, 0.0]));
    assert!(matches!(lqr::validate(&p), Ok(())));
}

#[test]
fn not_stabilizable_names_the_eigenvalue() {
    // Continuous: the mode at +1.5 is unstable and B does not reach it.
    let p = LqrProblem::continuous(
        mat(3, 3, &[1.5, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, -2.0]),
        mat(3, 1, &[0.0, 0.0, 1.0]),
        DMatrix::identity(3, 3),
        DMatrix::identity(1, 1),
    );
    let e = lqr::solve(&p).unwrap_err();
    match &e {
        LqrError::NotStabilizable {
            eigenvalue,
            discrete,
            ..
        } => {
            assert!((eigenvalue - C64::new(1.5, 0.0)).norm() < 1e-12);
            assert!(!discrete);
        }
        other => panic!("{other:?}"),
    }
    let msg = one_line(&e);
    assert!(
        msg.starts_with("a, b: not stabilizable: eigenvalue 1.5 of a (Re >= 0) is uncontrollable"),
        "{msg}"
    );
    // An uncontrollable complex pair on the imaginary axis (marginal) is refused too.
    let p = LqrProblem::continuous(
        mat(3, 3, &[0.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
        mat(3, 1, &[0.0, 0.0, 1.0]),
        DMatrix::identity(3, 3),
        DMatrix::identity(1, 1),
    );
    let e = lqr::solve(&p).unwrap_err();
    match &e {
        LqrError::NotStabilizable { eigenvalue, .. } => {
            // The first of the pair in the sorted spectrum (by real, then imaginary part).
            assert!(eigenvalue.re.abs() < 1e-12 && (eigenvalue.im + 2.0).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    assert!(one_line(&e).contains("eigenvalue 0-2i of a (Re >= 0) is uncontrollable"));
    // Discrete: the mode at 1.2 is outside the unit circle and uncontrollable, while the
    // uncontrollable mode at 0.5 is stable and allowed.
    let p = LqrProblem::discrete(
        mat(3, 3, &[1.2, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0]),
        mat(3, 1, &[0.0, 0.0, 1.0]),
        DMatrix::identity(3, 3),
        DMatrix::identity(1, 1),
    );
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotStabilizable { eigenvalue, discrete: true, .. }
            if (eigenvalue - C64::new(1.2, 0.0)).norm() < 1e-12),
        "{e:?}"
    );
    assert!(one_line(&e).contains("(|lambda| >= 1)"));
    // Stable uncontrollable modes are fine: continuous A = diag(-1, 2), B reaches only mode 2.
    let p = LqrProblem::continuous(
        mat(2, 2, &[-1.0, 0.0, 0.0, 2.0]),
        mat(2, 1, &[0.0, 1.0]),
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1),
    );
    let sol = lqr::solve(&p).unwrap();
    check_continuous(&p, &sol);
}

#[test]
fn no_stabilizing_solution_is_refused() {
    // A = [0 1; -1 0] (poles +-i), Q = 0: the oscillation is unobservable on the imaginary
    // axis, so the minimal cost 0 is reached only by doing nothing: no stabilizing solution.
    let mut p = base();
    p.q = DMatrix::zeros(2, 2);
    let e = lqr::solve(&p).unwrap_err();
    match &e {
        LqrError::NotDetectable { eigenvalue, .. } => {
            assert!(eigenvalue.re.abs() < 1e-12 && (eigenvalue.im.abs() - 1.0).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    let msg = one_line(&e);
    assert!(
        msg.starts_with("q, a: no stabilizing solution: eigenvalue 0"),
        "{msg}"
    );
    // A marginal integrator left without weight next to a weighted unstable mode.
    let p = LqrProblem::continuous(
        mat(2, 2, &[0.0, 0.0, 0.0, 1.0]),
        DMatrix::identity(2, 2),
        mat(2, 2, &[0.0, 0.0, 0.0, 1.0]),
        DMatrix::identity(2, 2),
    );
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotDetectable { eigenvalue, .. } if eigenvalue.norm() < 1e-12),
        "{e:?}"
    );
    // A blind spot made by the cross term: cost (x + u)^2 with x' = x + u. The gain u = -x costs
    // nothing and leaves the pole at 0: a~ = a - b n / r = 0, q~ = q - n^2 / r = 0.
    let one = || DMatrix::from_element(1, 1, 1.0);
    let p = LqrProblem::continuous(one(), one(), one(), one()).with_cross(one());
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotDetectable { cross: true, eigenvalue, .. } if eigenvalue.norm() < 1e-12),
        "{e:?}"
    );
    assert!(one_line(&e).contains("of a - b r^-1 n'"));
    // Discrete: a rotation on the unit circle with no weight on it.
    let c = 0.6_f64;
    let s = 0.8_f64;
    let p = LqrProblem::discrete(
        mat(2, 2, &[c, -s, s, c]),
        mat(2, 1, &[0.0, 1.0]),
        DMatrix::zeros(2, 2),
        DMatrix::identity(1, 1),
    );
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotDetectable { discrete: true, eigenvalue, .. }
            if (eigenvalue.norm() - 1.0).abs() < 1e-12),
        "{e:?}"
    );
    assert!(one_line(&e).contains("(|lambda| = 1)"));
    // Discrete cross-term blind spot: x+ = 2x + u, cost (x + u)^2, so a~ = 1, q~ = 0.
    let p = LqrProblem::discrete(DMatrix::from_element(1, 1, 2.0), one(), one(), one())
        .with_cross(one());
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(
            e,
            LqrError::NotDetectable {
                cross: true,
                discrete: true,
                ..
            }
        ),
        "{e:?}"
    );
    // A double (defective) integrator, uncontrollable: the eigenvalue is computed only to
    // about 1e-8, the PBH test must still find it.
    let p = LqrProblem::continuous(
        mat(3, 3, &[0.0, 0.0, 0.0, 0.17, 1.99, 2.0, 2.79, 0.0, 0.0]),
        mat(3, 1, &[0.0, -1.0, 2.1]),
        DMatrix::identity(3, 3),
        DMatrix::identity(1, 1),
    );
    let e = lqr::solve(&p).unwrap_err();
    assert!(
        matches!(e, LqrError::NotStabilizable { eigenvalue, .. } if eigenvalue.norm() < 1e-6),
        "{e:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// The CLI.

fn run_cli(input: &str) -> (i32, String, String) {
    let mut inp = input.as_bytes();
    let mut out = Vec::new();
    let mut err = Vec::new();
    let code = cli_lqr::run(&mut inp, &mut out, &mut err);
    (
        code,
        String::from_utf8(out).unwrap(),
        String::from_utf8(err).unwrap(),
    )
}

fn assert_refused(input: &str, starts: &str) -> String {
    let (code, out, err) = run_cli(input);
    assert_eq!(code, 2, "exit status for {input}");
    assert!(out.is_empty(), "stdout must be empty, got {out}");
    assert!(err.ends_with('\n'));
    assert_eq!(err.matches('\n').count(), 1, "one line: {err}");
    assert!(err.starts_with(starts), "{err}");
    err
}

#[test]
fn cli_success_json_contract() {
    let input = r#"{"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]]}"#;
    let (code, out, err) = run_cli(input);
    assert_eq!(code, 0, "{err}");
    assert!(err.is_empty());
    assert!(out.ends_with('\n'));
    assert_eq!(out.matches('\n').count(), 1, "exactly one line");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let obj = v.as_object().unwrap();
    let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    let mut sorted = keys.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, ["k", "poles", "s"]);
    assert!(out.starts_with(r#"{"k":"#), "key order k, s, poles: {out}");
    let k = obj["k"].as_array().unwrap();
    assert_eq!(k.len(), 1);
    let k0: Vec<f64> = k[0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!((k0[0] - 1.0).abs() < 1e-12 && (k0[1] - 3f64.sqrt()).abs() < 1e-12);
    let s = obj["s"].as_array().unwrap();
    assert_eq!(s.len(), 2);
    assert!(s.iter().all(|row| row.as_array().unwrap().len() == 2));
    let poles = obj["poles"].as_array().unwrap();
    assert_eq!(poles.len(), 2);
    for pole in poles {
        let pair = pole.as_array().unwrap();
        assert_eq!(pair.len(), 2);
        assert!(pair[0].as_f64().unwrap() < 0.0);
    }
    // Poles of the double integrator with K = [1, sqrt 3]: -(sqrt3/2) +- i/2.
    let im: f64 = poles[1].as_array().unwrap()[1].as_f64().unwrap();
    assert!((im.abs() - 0.5).abs() < 1e-12);
}

#[test]
fn cli_discrete_and_cross_term_and_null_n() {
    let input = r#"{"a":[[1.1]],"b":[[1]],"q":[[1]],"r":[[1]],"n":[[0.2]],"discrete":true}"#;
    let (code, out, _) = run_cli(input);
    assert_eq!(code, 0);
    let expected = lqr::solve(
        &LqrProblem::discrete(
            DMatrix::from_element(1, 1, 1.1),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 1.0),
        )
        .with_cross(DMatrix::from_element(1, 1, 0.2)),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let k = v["k"][0][0].as_f64().unwrap();
    assert_eq!(k, expected.k[(0, 0)]);
    let input = "  {\"a\":[[1]],\"b\":[[1]],\"q\":[[1]],\"r\":[[1]],\"n\":null}\n\n";
    let (code, out, _) = run_cli(input);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["s"][0][0].as_f64().unwrap() - (1.0 + 2f64.sqrt())).abs() < 1e-12);
}

#[test]
fn cli_refusals_exit_2_with_one_line() {
    assert_refused(
        r#"{"a":[[0,1],[0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]]}"#,
        "error: a: ragged rows: row 1 has 1 entries, row 0 has 2",
    );
    assert_refused(
        r#"{"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]],"x":1}"#,
        "error: input: unknown field `x`",
    );
    assert_refused(
        r#"{"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]]}"#,
        "error: input: missing field `r`",
    );
    assert_refused("not json", "error: input:");
    assert_refused("", "error: input:");
    assert_refused(
        r#"{"a":[[1]],"b":[[1]],"q":[[1]],"r":[[1]]} {"a":[[1]]}"#,
        "error: input: trailing characters",
    );
    assert_refused(
        r#"{"a":[[1]],"b":[[1]],"q":[[1]],"r":[[1]],"discrete":"yes"}"#,
        "error: input:",
    );
    assert_refused(
        r#"{"a":[[1]],"b":[[1]],"q":[[1]],"r":[[-1e-3]]}"#,
        "error: r: not positive definite (smallest eigenvalue -0.001)",
    );
    assert_refused(
        r#"{"a":[[1,0],[0,-1]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]]}"#,
        "error: a, b: not stabilizable: eigenvalue 1 of a (Re >= 0) is uncontrollable",
    );
    assert_refused(
        r#"{"a":[[1,0],[0,1]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]]}"#,
        "error: a, b: not stabilizable",
    );
    assert_refused(
        r#"{"a":[[1]],"b":[[1,2]],"q":[[1]],"r":[[1]]}"#,
        "error: r: wrong shape: expected 2x2, found 1x1",
    );
    assert_refused(
        r#"{"a":[],"b":[[1]],"q":[[1]],"r":[[1]]}"#,
        "error: a: empty matrix (0x0)",
    );
    assert_refused(
        r#"{"a":[[1]],"b":[[1]],"q":[[1]],"r":[[1]],"n":[[5]]}"#,
        "error: [q n; n' r]: not positive semidefinite",
    );
    assert_refused(
        r#"{"a":[[1]],"b":[[1]],"q":[[1e999]],"r":[[1]]}"#,
        "error: input:",
    );
}

#[test]
fn cli_reads_from_any_reader() {
    struct Failing;
    impl std::io::Read for Failing {
        fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
            Err(std::io::Error::other("boom"))
        }
    }
    let mut out = Vec::new();
    let mut err = Vec::new();
    let code = cli_lqr::run(&mut Failing, &mut out, &mut err);
    assert_eq!(code, cli_lqr::EXIT_IO);
    assert!(out.is_empty());
    assert_eq!(
        String::from_utf8(err).unwrap(),
        "error: reading stdin: boom\n"
    );
    // Trait objects work too.
    let mut inp: &[u8] = br#"{"a":[[0]],"b":[[1]],"q":[[1]],"r":[[1]]}"#;
    let reader: &mut dyn std::io::Read = &mut inp;
    let mut out = Vec::new();
    let writer: &mut dyn std::io::Write = &mut out;
    let mut err = Vec::new();
    assert_eq!(cli_lqr::run(reader, writer, &mut err), 0);
}

// ---------------------------------------------------------------------------------------------
// Properties.

fn json_matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let arr = v.as_array().unwrap();
    let c = arr[0].as_array().unwrap().len();
    DMatrix::from_fn(arr.len(), c, |i, j| arr[i][j].as_f64().unwrap())
}

fn arb_matrix(rows: usize, cols: usize) -> impl Strategy<Value = Vec<Vec<f64>>> {
    proptest::collection::vec(proptest::collection::vec(-5.0f64..5.0, cols), rows)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Whatever the numbers, the CLI answers 0 with a verified answer or 2 with one line.
    #[test]
    fn cli_never_panics_and_answers_are_verified(
        ns in 1usize..4,
        ms in 1usize..3,
        discrete in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut gen = |r: usize, c: usize| -> Vec<Vec<f64>> {
            (0..r).map(|_| (0..c).map(|_| {
                // Mix of exact zeros, small integers and reals to hit degenerate cases.
                match rng.gen_range(0..4) {
                    0 => 0.0,
                    1 => f64::from(rng.gen_range(-2i32..=2)),
                    _ => rng.gen_range(-3.0..3.0),
                }
            }).collect()).collect()
        };
        let a = gen(ns, ns);
        let b = gen(ns, ms);
        let (q, r, n) = if seed % 4 == 0 {
            // Raw numbers: mostly refused by the checks.
            (gen(ns, ns), gen(ms, ms), gen(ns, ms))
        } else {
            // A PSD cost W W' (singular when W has zero rows), R made definite unless seed % 4 == 3.
            let w = gen(ns + ms, ns + ms);
            let w = DMatrix::from_fn(ns + ms, ns + ms, |i, j| w[i][j]);
            let mut c = &w * w.transpose();
            if seed % 4 != 3 {
                for i in ns..ns + ms {
                    c[(i, i)] += 0.5;
                }
            }
            let rows = |r0: usize, c0: usize, nr: usize, nc: usize| -> Vec<Vec<f64>> {
                (0..nr).map(|i| (0..nc).map(|j| c[(r0 + i, c0 + j)]).collect()).collect()
            };
            (rows(0, 0, ns, ns), rows(ns, ns, ms, ms), rows(0, ns, ns, ms))
        };
        let req = serde_json::json!({"a": a, "b": b, "q": q, "r": r, "n": n, "discrete": discrete});
        let (code, out, err) = run_cli(&req.to_string());
        prop_assert!(code == 0 || code == 2);
        if code == 0 {
            prop_assert!(err.is_empty());
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            // serde_json prints and parses f64 exactly (the workspace enables its
            // `float_roundtrip` feature): the CLI solved the generated numbers, and its answer
            // is the library's to the bit.
            let m = |x: &Vec<Vec<f64>>| DMatrix::from_fn(x.len(), x[0].len(), |i, j| x[i][j]);
            let p = LqrProblem { a: m(&a), b: m(&b), q: m(&q), r: m(&r), n: Some(m(&n)), discrete };
            let sol = lqr::solve(&p).unwrap();
            prop_assert_eq!(json_matrix(&v["k"]), sol.k.clone());
            prop_assert_eq!(json_matrix(&v["s"]), sol.s.clone());
            if discrete { check_discrete(&p, &sol) } else { check_continuous(&p, &sol) }
        } else {
            prop_assert!(out.is_empty());
            prop_assert_eq!(err.matches('\n').count(), 1);
            prop_assert!(err.starts_with("error: "));
        }
    }

    /// Well-posed random problems (Q = W W', R = V V' + I, small cross term) always solve.
    #[test]
    fn well_posed_problems_always_solve(
        a in arb_matrix(3, 3),
        b in arb_matrix(3, 2),
        w in arb_matrix(5, 5),
        discrete in any::<bool>(),
    ) {
        let to_m = |x: &Vec<Vec<f64>>| DMatrix::from_fn(x.len(), x[0].len(), |i, j| x[i][j]);
        let w = to_m(&w);
        let mut c = &w * w.transpose();
        for i in 0..5 { c[(i, i)] += 0.1; }
        let a = to_m(&a) * if discrete { 0.4 } else { 1.0 };
        let p = LqrProblem {
            a,
            b: to_m(&b),
            q: c.view((0, 0), (3, 3)).into_owned(),
            r: c.view((3, 3), (2, 2)).into_owned(),
            n: Some(c.view((0, 3), (3, 2)).into_owned()),
            discrete,
        };
        let sol = lqr::solve(&p).unwrap();
        if discrete { check_discrete(&p, &sol) } else { check_continuous(&p, &sol) }
    }
}
