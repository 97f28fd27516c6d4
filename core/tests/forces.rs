//! The k-finger force distribution (`grasp_core::forces`): the two-finger closed form, corner
//! cases built so that the answer is known, properties on random grasps (equilibrium, bounds,
//! cones, consistency of the two objectives, invariance under scaling and rotation), f32 against
//! f64, and the typed input errors. The comparison with an independent solver (Clarabel) is in
//! `benches/tests/forces_clarabel.rs`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::f64::consts::{FRAC_PI_2, PI};

use grasp_core::forces::{
    contact_components, distribute, distribute_warm, minmax_tolerance_rad, warm_bracket_rad,
    warm_half_width_rad, wrench_of, Contact, Distribution, ForceError, Infeasibility, NormalBounds,
    Objective, Verdict,
};
use grasp_core::minmax::{feasible_interval, lines_from_geometry, solve_lines, Direction, MinMax};
use proptest::prelude::*;

fn contact(r: [f64; 2], normal_angle: f64) -> Contact<f64> {
    Contact {
        r,
        n: [normal_angle.cos(), normal_angle.sin()],
    }
}

fn bounds(min_normal: f64, max_normal: f64) -> NormalBounds<f64> {
    NormalBounds {
        min_normal,
        max_normal,
    }
}

fn optimal<const K: usize>(v: Verdict<f64, K>) -> Distribution<f64, K> {
    match v {
        Verdict::Optimal(d) => d,
        other => panic!("expected optimal, got {other:?}"),
    }
}

/// Checks equilibrium, the normal bounds and (for least force) the cones, and that the
/// reported figures are those of the forces.
fn check_distribution<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    objective: &Objective<f64>,
    b: &NormalBounds<f64>,
    d: &Distribution<f64, K>,
) {
    let scale = b.max_normal;
    let w = wrench_of(contacts, &d.forces);
    let len = contacts
        .iter()
        .map(|c| c.r[0].hypot(c.r[1]))
        .fold(0.0, f64::max)
        .max(1e-300);
    for j in 0..2 {
        assert!((w[j] - wrench[j]).abs() <= 1e-8 * scale, "{w:?} {wrench:?}");
    }
    assert!(
        (w[2] - wrench[2]).abs() <= 1e-8 * scale * len.max(1.0),
        "{w:?} {wrench:?}"
    );
    let mut total = 0.0;
    // The largest angle, ignoring fingers whose force is below 1e-9 of the limit, and counting
    // every finger with any force.
    let (mut theta_big, mut theta_all): (f64, f64) = (0.0, 0.0);
    for (c, f) in contacts.iter().zip(d.forces.iter()) {
        let (p, q) = contact_components(c, *f);
        assert!(
            p >= b.min_normal - 1e-8 * scale,
            "p = {p} below {}",
            b.min_normal
        );
        assert!(
            p <= b.max_normal + 1e-8 * scale,
            "p = {p} above {}",
            b.max_normal
        );
        if let Objective::LeastForce { mu, margin_rad } = *objective {
            let s = (mu.atan() - margin_rad).tan();
            assert!(
                q.abs() <= s * p + 1e-8 * scale,
                "q = {q} outside s p = {}",
                s * p
            );
        }
        total += p;
        let a = if p > 0.0 {
            q.abs().atan2(p)
        } else if q != 0.0 {
            FRAC_PI_2
        } else {
            0.0
        };
        theta_all = theta_all.max(a);
        if f[0].hypot(f[1]) > 1e-9 * scale {
            theta_big = theta_big.max(a);
        }
    }
    assert!((total - d.total_normal).abs() <= 1e-9 * scale * K as f64);
    assert!(
        d.theta_max_rad >= theta_big - 1e-6 && d.theta_max_rad <= theta_all + 1e-6,
        "reported {} computed {theta_big} .. {theta_all}",
        d.theta_max_rad
    );
}

/// A random grasp with K contacts around an object, the normals pointing roughly inwards.
fn grasp<const K: usize>() -> impl Strategy<Value = ([Contact<f64>; K], [f64; 3])> {
    (
        prop::array::uniform::<_, K>((0.0..2.0 * PI, 0.02..0.1f64, -1.0..1.0f64)),
        (-5.0..5.0f64, -5.0..5.0f64, -0.3..0.3f64),
    )
        .prop_map(|(c, (fx, fy, tau))| {
            let contacts =
                c.map(|(a, rad, tilt)| contact([rad * a.cos(), rad * a.sin()], a + PI + tilt));
            (contacts, [fx, fy, tau])
        })
}

// ---- two fingers: the closed form ---------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// For k = 2 the equilibrium leaves one internal force along the contact line, and
    /// `grasp_core::minmax` solves the min-max over it in closed form. Where its optimum is
    /// finite and the force limit does not bind, both agree; where its infimum is a limit, the
    /// bounded problem stays above the limit and approaches it as the force limit grows; where
    /// no internal force makes both fingers push, no bounded distribution exists either.
    #[test]
    fn two_fingers_agree_with_the_closed_form(
        (contacts, _) in grasp::<2>(),
        f in prop::array::uniform4(-5.0..5.0f64),
    ) {
        let fe = [[f[0], f[1]], [f[2], f[3]]];
        let wrench = wrench_of(&contacts, &fe);
        let lines = lines_from_geometry(
            [contacts[0].r, contacts[1].r], [contacts[0].n, contacts[1].n], fe).unwrap();
        let closed = solve_lines(&lines);
        match closed {
            MinMax::Optimal { k, theta_rad, .. } => {
                // Bounds that admit the closed-form optimum with room: the bounded optimum can
                // be no worse, and no better (every two-finger distribution is some k).
                let (p1, p2) = (lines[0].normal(k), lines[1].normal(k));
                let b = bounds(0.5 * p1.min(p2), 2.0 * p1.max(p2) + 1.0);
                let d = optimal(distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap());
                check_distribution(&contacts, wrench, &Objective::MinMax, &b, &d);
                prop_assert!((d.theta_max_rad - theta_rad).abs() <= 1e-8,
                    "core {} closed form {}", d.theta_max_rad, theta_rad);
            }
            MinMax::Unbounded { theta_limit_rad, direction } => {
                // A k inside the feasible half-line, at least 1 N beyond its end: bounds that
                // admit it, then ever larger force limits.
                let f = feasible_interval(&lines).unwrap();
                let end = match direction {
                    Direction::Positive => f.lo.unwrap_or(0.0),
                    Direction::Negative => f.hi.unwrap_or(0.0),
                };
                let k = end + direction.sign::<f64>() * end.abs().max(1.0);
                let (p1, p2) = (lines[0].normal(k), lines[1].normal(k));
                let lo = 0.5 * p1.min(p2);
                prop_assert!(lo > 0.0);
                let mut last = f64::INFINITY;
                for m in [2.0, 20.0, 200.0].map(|s| s * p1.max(p2) + 1.0) {
                    let b = bounds(lo, m);
                    let d = optimal(distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap());
                    check_distribution(&contacts, wrench, &Objective::MinMax, &b, &d);
                    prop_assert!(d.theta_max_rad >= theta_limit_rad - 1e-9);
                    prop_assert!(d.theta_max_rad <= last + 1e-9);
                    last = d.theta_max_rad;
                }
            }
            MinMax::Infeasible => {
                let v = distribute(&contacts, wrench, &Objective::MinMax, &bounds(0.0, 1e3)).unwrap();
                prop_assert_eq!(v, Verdict::Infeasible(Infeasibility::Bounds));
            }
        }
    }
}

// ---- corner cases by construction --------------------------------------------------------

/// Pairs of antipodal fingers on a disc (normals along the contact lines through the centre).
fn antipodal_pairs<const K: usize>() -> [Contact<f64>; K] {
    core::array::from_fn(|i| {
        let a = (i / 2) as f64 * 0.7 + if i % 2 == 0 { 0.0 } else { PI };
        contact([0.05 * a.cos(), 0.05 * a.sin()], a + PI)
    })
}

#[test]
fn zero_wrench_on_antipodal_pairs_needs_no_friction() {
    let least = Objective::LeastForce {
        mu: 0.3,
        margin_rad: 0.05,
    };
    // Without a lower bound: no force at all.
    let c = antipodal_pairs::<4>();
    let d = optimal(distribute(&c, [0.0; 3], &least, &bounds(0.0, 5.0)).unwrap());
    assert!(d.total_normal.abs() < 1e-12, "{d:?}");
    let d = optimal(distribute(&c, [0.0; 3], &Objective::MinMax, &bounds(0.0, 5.0)).unwrap());
    assert_eq!(d.theta_max_rad, 0.0);
    // With a lower bound: every finger at it, straight along its normal.
    let b = bounds(0.5, 5.0);
    // (Least force leaves the tangential internal forces free: only the total is fixed.)
    let d = optimal(distribute(&c, [0.0; 3], &least, &b).unwrap());
    check_distribution(&c, [0.0; 3], &least, &b, &d);
    assert!((d.total_normal - 2.0).abs() < 1e-9, "{d:?}");
    let d = optimal(distribute(&c, [0.0; 3], &Objective::MinMax, &b).unwrap());
    check_distribution(&c, [0.0; 3], &Objective::MinMax, &b, &d);
    assert!(d.theta_max_rad < 1e-9, "{d:?}");
    let c = antipodal_pairs::<6>();
    let d = optimal(distribute(&c, [0.0; 3], &Objective::MinMax, &b).unwrap());
    check_distribution(&c, [0.0; 3], &Objective::MinMax, &b, &d);
    assert!(d.theta_max_rad < 1e-9, "{d:?}");
}

#[test]
fn a_lower_bound_above_what_the_wrench_allows_is_infeasible() {
    // Three parallel normals (+y): the normal forces add up to fy, so fy = 3 N and a lower
    // bound of 1.2 N each cannot both hold; 0.9 N each can.
    let c = [
        contact([-0.05, 0.0], FRAC_PI_2),
        contact([0.0, 0.0], FRAC_PI_2),
        contact([0.05, 0.0], FRAC_PI_2),
    ];
    let w = [0.0, 3.0, 0.0];
    for obj in [
        Objective::MinMax,
        Objective::LeastForce {
            mu: 0.5,
            margin_rad: 0.0,
        },
    ] {
        assert_eq!(
            distribute(&c, w, &obj, &bounds(1.2, 5.0)).unwrap(),
            Verdict::Infeasible(Infeasibility::Bounds)
        );
        // An upper bound below the share: infeasible too.
        assert_eq!(
            distribute(&c, w, &obj, &bounds(0.0, 0.9)).unwrap(),
            Verdict::Infeasible(Infeasibility::Bounds)
        );
        let b = bounds(0.9, 5.0);
        let d = optimal(distribute(&c, w, &obj, &b).unwrap());
        check_distribution(&c, w, &obj, &b, &d);
        assert!((d.total_normal - 3.0).abs() < 1e-9);
        if obj == Objective::MinMax {
            assert!(d.theta_max_rad < 1e-9, "{d:?}");
        }
    }
}

#[test]
fn parallel_normals_carry_a_sideways_force_by_friction_only() {
    // Two fingers pushing up: a sideways force fx needs friction, |fx| <= mu fy at best; the
    // least-force distribution meets the cone exactly with fy = 2 N, fx = 0.6 N at mu = 0.3.
    let c = [
        contact([-0.05, 0.0], FRAC_PI_2),
        contact([0.05, 0.0], FRAC_PI_2),
    ];
    let least = |mu| Objective::LeastForce {
        mu,
        margin_rad: 0.0,
    };
    let b = bounds(0.0, 10.0);
    let w = [0.6, 2.0, 0.0];
    let d = optimal(distribute(&c, w, &least(0.3001), &b).unwrap());
    check_distribution(&c, w, &least(0.3001), &b, &d);
    assert!((d.total_normal - 2.0).abs() < 1e-9);
    assert_eq!(
        distribute(&c, w, &least(0.2999), &b).unwrap(),
        Verdict::Infeasible(Infeasibility::Cones)
    );
    // The min-max spreads the sideways force: both at atan(0.3).
    let d = optimal(distribute(&c, w, &Objective::MinMax, &b).unwrap());
    assert!((d.theta_max_rad - 0.3f64.atan()).abs() < 1e-9, "{d:?}");
    // Pulling is never allowed: a downward force is infeasible within any bounds.
    assert_eq!(
        distribute(&c, [0.0, -1.0, 0.0], &Objective::MinMax, &b).unwrap(),
        Verdict::Infeasible(Infeasibility::Bounds)
    );
}

#[test]
fn the_force_limit_binds_on_a_heavy_load() {
    // Three fingers under a 12 N load on a 4 N limit: each normal at most 4 N, so the load is
    // held only with every finger at its limit and no friction.
    let c = [
        contact([-0.05, 0.0], FRAC_PI_2),
        contact([0.0, -0.01], FRAC_PI_2),
        contact([0.05, 0.0], FRAC_PI_2),
    ];
    let w = [0.0, 12.0, 0.0];
    let b = bounds(0.0, 4.0);
    let d = optimal(distribute(&c, w, &Objective::MinMax, &b).unwrap());
    check_distribution(&c, w, &Objective::MinMax, &b, &d);
    for f in d.forces {
        assert!((f[1] - 4.0).abs() < 1e-9 && f[0].abs() < 1e-9, "{f:?}");
    }
    assert_eq!(
        distribute(&c, [0.0, 12.01, 0.0], &Objective::MinMax, &b).unwrap(),
        Verdict::Infeasible(Infeasibility::Bounds)
    );
}

#[test]
fn a_tangential_only_answer_is_infeasible_for_the_min_max() {
    // Two fingers pushing up, a sideways force and no vertical force: the fingers balance only
    // with zero normal force and friction alone (90 degrees) within the strip.
    let c = [
        contact([-0.05, 0.0], FRAC_PI_2),
        contact([0.05, 0.0], FRAC_PI_2),
    ];
    assert_eq!(
        distribute(&c, [1.0, 0.0, 0.0], &Objective::MinMax, &bounds(0.0, 5.0)).unwrap(),
        Verdict::Infeasible(Infeasibility::Cones)
    );
}

// ---- properties on random grasps -----------------------------------------------------------

fn check_random<const K: usize>(
    contacts: [Contact<f64>; K],
    wrench: [f64; 3],
    lo_frac: f64,
    hi: f64,
    mu: f64,
    margin_frac: f64,
) -> Result<(), TestCaseError> {
    let b = bounds(lo_frac * hi, hi);
    let margin = margin_frac * mu.atan();
    let least = Objective::LeastForce {
        mu,
        margin_rad: margin,
    };
    let mm = distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap();
    let lf = distribute(&contacts, wrench, &least, &b).unwrap();
    let alpha = mu.atan() - margin;
    match (mm, lf) {
        (Verdict::Optimal(m), Verdict::Optimal(l)) => {
            check_distribution(&contacts, wrench, &Objective::MinMax, &b, &m);
            check_distribution(&contacts, wrench, &least, &b, &l);
            // The min-max angle is the least there is; the least-force one is inside the cone.
            prop_assert!(m.theta_max_rad <= l.theta_max_rad + 1e-7);
            prop_assert!(m.theta_max_rad <= alpha + 1e-7);
        }
        (Verdict::Optimal(m), Verdict::Infeasible(why)) => {
            check_distribution(&contacts, wrench, &Objective::MinMax, &b, &m);
            // Least force infeasible only because the min-max angle is above its cone.
            prop_assert_eq!(why, Infeasibility::Cones);
            prop_assert!(
                m.theta_max_rad >= alpha - 1e-7,
                "{} < {}",
                m.theta_max_rad,
                alpha
            );
        }
        (Verdict::Infeasible(Infeasibility::Bounds), lf) => {
            prop_assert_eq!(lf, Verdict::Infeasible(Infeasibility::Bounds));
        }
        (Verdict::Infeasible(Infeasibility::Cones), lf) => {
            prop_assert_eq!(lf, Verdict::Infeasible(Infeasibility::Cones));
        }
    }
    // Scaling the wrench and the bounds by c scales the forces, keeps the angles.
    let c = 3.7;
    let ws = wrench.map(|x| c * x);
    let bs = bounds(c * b.min_normal, c * b.max_normal);
    match (
        mm,
        distribute(&contacts, ws, &Objective::MinMax, &bs).unwrap(),
    ) {
        (Verdict::Optimal(a), Verdict::Optimal(s)) => {
            prop_assert!((a.theta_max_rad - s.theta_max_rad).abs() <= 1e-7);
        }
        (a, s) => prop_assert_eq!(a, s),
    }
    // Turning the whole grasp (contacts and wrench force) keeps the angles and total normal.
    let (sn, cs) = 0.9f64.sin_cos();
    let rot = |v: [f64; 2]| [cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]];
    let cr = contacts.map(|k| Contact {
        r: rot(k.r),
        n: rot(k.n),
    });
    let f = rot([wrench[0], wrench[1]]);
    let wr = [f[0], f[1], wrench[2]];
    match (lf, distribute(&cr, wr, &least, &b).unwrap()) {
        (Verdict::Optimal(a), Verdict::Optimal(r)) => {
            prop_assert!((a.total_normal - r.total_normal).abs() <= 1e-7 * hi);
        }
        (a, r) => prop_assert_eq!(a, r),
    }
    Ok(())
}

macro_rules! random_grasps {
    ($name:ident, $k:literal) => {
        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]
            #[test]
            fn $name(
                (contacts, wrench) in grasp::<$k>(),
                lo_frac in prop_oneof![Just(0.0), 0.0..0.3f64],
                hi in 2.0..30.0f64,
                mu in 0.2..1.2f64,
                margin_frac in 0.0..0.5f64,
            ) {
                check_random(contacts, wrench, lo_frac, hi, mu, margin_frac)?;
            }
        }
    };
}

random_grasps!(random_grasps_of_two_fingers, 2);
random_grasps!(random_grasps_of_three_fingers, 3);
random_grasps!(random_grasps_of_four_fingers, 4);
random_grasps!(random_grasps_of_five_fingers, 5);
random_grasps!(random_grasps_of_six_fingers, 6);

// ---- f32 against f64 ------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// The same problem in f32 and f64: the same verdict unless the f64 optimum is within the
    /// f32 tolerance of a verdict boundary (or needs forces of more than 5 times the force
    /// limit), and the same figures within f32 precision.
    #[test]
    fn f32_agrees_with_f64((contacts, wrench) in grasp::<3>(), hi in 2.0..30.0f64, mu in 0.2..1.2f64, least in any::<bool>()) {
        let b = bounds(0.0, hi);
        let obj = if least { Objective::LeastForce { mu, margin_rad: 0.0 } } else { Objective::MinMax };
        let c32 = contacts.map(|c| Contact { r: c.r.map(|x| x as f32), n: c.n.map(|x| x as f32) });
        let obj32 = match obj {
            Objective::MinMax => Objective::MinMax,
            Objective::LeastForce { mu, margin_rad } => Objective::LeastForce { mu: mu as f32, margin_rad: margin_rad as f32 },
        };
        let b32 = NormalBounds { min_normal: 0.0f32, max_normal: hi as f32 };
        let v64 = distribute(&contacts, wrench, &obj, &b).unwrap();
        let v32 = distribute(&c32, wrench.map(|x| x as f32), &obj32, &b32).unwrap();
        // A problem whose verdict changes when the bounds move by 1e-3 relative is on a boundary
        // that f32 cannot resolve.
        let near_boundary = || {
            let wider = distribute(&contacts, wrench, &obj, &bounds(0.0, hi * 1.001)).unwrap();
            let narrower = distribute(&contacts, wrench, &obj, &bounds(0.0, hi * 0.999)).unwrap();
            let tight_mu = match obj {
                Objective::LeastForce { mu, .. } => [0.999, 1.001].iter().any(|s| {
                    let o = Objective::LeastForce { mu: mu * s, margin_rad: 0.0 };
                    core::mem::discriminant(&distribute(&contacts, wrench, &o, &b).unwrap())
                        != core::mem::discriminant(&v64)
                }),
                Objective::MinMax => false,
            };
            let huge = |v: Verdict<f64, 3>| matches!(v, Verdict::Optimal(d)
                if d.forces.iter().any(|f| f[0].hypot(f[1]) > 5.0 * hi));
            let mm64 = distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap();
            core::mem::discriminant(&wider) != core::mem::discriminant(&narrower) || tight_mu
                || huge(mm64)
                // Forces far above the force limit (large tangential parts at nearly 90 degrees)
                // are beyond what f32 resolves relative to the limit.
                || huge(v64)
        };
        match (v64, v32) {
            (Verdict::Optimal(d), Verdict::Optimal(s)) => {
                let dt = (d.theta_max_rad - f64::from(s.theta_max_rad)).abs();
                prop_assert!(dt <= 2e-3 || near_boundary(), "theta {} vs {}", d.theta_max_rad, s.theta_max_rad);
                if least {
                    let dn = (d.total_normal - f64::from(s.total_normal)).abs();
                    prop_assert!(dn <= 1e-3 * hi || near_boundary(), "total {} vs {}", d.total_normal, s.total_normal);
                }
            }
            (Verdict::Infeasible(a), Verdict::Infeasible(s)) => prop_assert!(a == s || near_boundary()),
            _ => prop_assert!(near_boundary(), "{v64:?} vs {v32:?}"),
        }
    }
}

// ---- input errors ----------------------------------------------------------------------------

#[test]
fn bad_input_is_refused_naming_the_field() {
    let good = [contact([0.05, 0.0], PI), contact([-0.05, 0.0], 0.0)];
    let b = bounds(0.0, 5.0);
    let w = [0.0, 0.0, 0.0];
    let mm = Objective::MinMax;
    let mut c = good;
    c[1].r[0] = f64::NAN;
    assert_eq!(distribute(&c, w, &mm, &b), Err(ForceError::Position(1)));
    let mut c = good;
    c[0].n = [f64::INFINITY, 0.0];
    assert_eq!(
        distribute(&c, w, &mm, &b),
        Err(ForceError::NormalNotFinite(0))
    );
    let mut c = good;
    c[1].n = [0.0, 2.0];
    let e = distribute(&c, w, &mm, &b).unwrap_err();
    assert_eq!(e, ForceError::NormalNotUnit(1));
    assert_eq!(e.field(), "contacts.n");
    assert!(e.to_string().starts_with("contacts[1].n: "), "{e}");
    assert_eq!(
        distribute(&good, [0.0, 0.0, f64::NAN], &mm, &b),
        Err(ForceError::Wrench(2))
    );
    assert_eq!(
        distribute(&good, w, &mm, &bounds(-1.0, 5.0)),
        Err(ForceError::MinNormal)
    );
    assert_eq!(
        distribute(&good, w, &mm, &bounds(0.0, 0.0)),
        Err(ForceError::MaxNormal)
    );
    assert_eq!(
        distribute(&good, w, &mm, &bounds(0.0, f64::INFINITY)),
        Err(ForceError::MaxNormal)
    );
    assert_eq!(
        distribute(&good, w, &mm, &bounds(6.0, 5.0)),
        Err(ForceError::BoundsOrder)
    );
    let lf = |mu, margin_rad| Objective::LeastForce { mu, margin_rad };
    assert_eq!(distribute(&good, w, &lf(0.0, 0.0), &b), Err(ForceError::Mu));
    assert_eq!(
        distribute(&good, w, &lf(f64::NAN, 0.0), &b),
        Err(ForceError::Mu)
    );
    assert_eq!(
        distribute(&good, w, &lf(0.5, -0.1), &b),
        Err(ForceError::Margin)
    );
    assert_eq!(
        distribute(&good, w, &lf(0.5, 0.5f64.atan()), &b),
        Err(ForceError::Margin)
    );
    let one = [good[0]];
    assert_eq!(
        distribute(&one, [0.0; 3], &mm, &b),
        Err(ForceError::FingerCount(1))
    );
    let seven = [good[0]; 7];
    assert_eq!(
        distribute(&seven, [0.0; 3], &mm, &b),
        Err(ForceError::FingerCount(7))
    );
}

#[test]
fn the_stated_min_max_tolerance() {
    assert!((minmax_tolerance_rad::<f64>() - FRAC_PI_2 / 2f64.powi(40)).abs() < 1e-25);
    assert!((f64::from(minmax_tolerance_rad::<f32>()) - FRAC_PI_2 / 2f64.powi(20)).abs() < 1e-12);
}

// ---- warm start of the min-max ---------------------------------------------------------------

/// The warm and the cold min-max of one problem: the same verdict, and angles within the stated
/// tolerance of each other (both lie within it above the exact min-max; `slack` covers the
/// programs' feasibility tolerance).
fn check_warm<const K: usize>(
    contacts: &[Contact<f64>; K],
    wrench: [f64; 3],
    b: &NormalBounds<f64>,
    hint: Option<[f64; 2]>,
) -> Result<(Verdict<f64, K>, Verdict<f64, K>), TestCaseError> {
    let cold = distribute(contacts, wrench, &Objective::MinMax, b).unwrap();
    let warm = distribute_warm(contacts, wrench, &Objective::MinMax, b, hint).unwrap();
    let slack = 1e-9;
    match (cold, warm) {
        (Verdict::Optimal(c), Verdict::Optimal(w)) => {
            check_distribution(contacts, wrench, &Objective::MinMax, b, &w);
            prop_assert!(
                (c.theta_max_rad - w.theta_max_rad).abs() <= minmax_tolerance_rad::<f64>() + slack,
                "cold {} warm {} (hint {hint:?})",
                c.theta_max_rad,
                w.theta_max_rad
            );
        }
        (c, w) => prop_assert_eq!(c, w, "hint {:?}", hint),
    }
    Ok((cold, warm))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Any bracket, near the optimum (holding it or beside it) or anywhere in (0, 90 degrees):
    /// the warm start finds the cold answer's angle within the tolerance, with the same verdict.
    #[test]
    fn a_warm_start_keeps_the_min_max_within_its_tolerance(
        (contacts, wrench) in grasp::<3>(),
        lo_frac in prop_oneof![Just(0.0), 0.0..0.3f64],
        hi in 2.0..30.0f64,
        near in any::<bool>(),
        offset in -3.0..3.0f64,
        change in -4.0..4.0f64,
        anywhere in 1e-6..FRAC_PI_2,
    ) {
        let b = bounds(lo_frac * hi, hi);
        let cold = distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap();
        let d = warm_half_width_rad::<f64>();
        // Near: a bracket from an angle within three half-widths of the optimum, moved on by a
        // change of up to four (so it holds the optimum or lies beside it).
        let hint = match cold {
            Verdict::Optimal(o) if near => {
                Some(warm_bracket_rad(o.theta_max_rad + offset * d, change * d))
            }
            _ => Some(warm_bracket_rad(anywhere, 0.0)),
        };
        check_warm(&contacts, wrench, &b, hint)?;
    }

    #[test]
    fn a_warm_start_of_five_fingers_keeps_the_min_max_within_its_tolerance(
        (contacts, wrench) in grasp::<5>(),
        hi in 2.0..30.0f64,
        offset in -3.0..3.0f64,
    ) {
        let b = bounds(0.0, hi);
        let hint = match distribute(&contacts, wrench, &Objective::MinMax, &b).unwrap() {
            Verdict::Optimal(d) => Some(warm_bracket_rad(d.theta_max_rad + offset * warm_half_width_rad::<f64>(), 0.0)),
            _ => Some(warm_bracket_rad(0.3, 0.0)),
        };
        check_warm(&contacts, wrench, &b, hint)?;
    }
}

#[test]
fn a_hint_that_is_not_an_angle_is_a_cold_start() {
    let c = [
        contact([0.05, 0.0], PI + 0.2),
        contact([-0.05, 0.01], -0.1),
        contact([0.0, -0.05], FRAC_PI_2),
    ];
    let b = bounds(0.0, 10.0);
    let w = [0.3, 1.0, 0.01];
    let cold = distribute(&c, w, &Objective::MinMax, &b).unwrap();
    // Not finite, not in order, or with both ends outside (0, 90 degrees).
    for hint in [
        None,
        Some([f64::NAN, 0.5]),
        Some([0.2, f64::INFINITY]),
        Some([0.5, 0.2]),
        Some([0.3, 0.3]),
        Some([-0.2, 0.0]),
        Some([FRAC_PI_2, 3.0]),
    ] {
        let warm = distribute_warm(&c, w, &Objective::MinMax, &b, hint).unwrap();
        assert_eq!(warm, cold, "{hint:?}");
    }
}

/// A wrench that moves a little each step, as a controller's does: the warm start from the
/// previous steps' angles (the bracket of `warm_bracket_rad`, as `Controller::step_warm` makes
/// it) finds every step's min-max within the tolerance, with fewer simplex pivots over the run
/// than cold starts.
#[test]
fn a_warm_start_along_a_moving_wrench_saves_pivots() {
    let c = [
        contact([0.0, -0.03], FRAC_PI_2),
        contact([-0.03, 0.0], 0.0),
        contact([0.03, 0.0], PI),
    ];
    let b = bounds(0.0, 6.0);
    let (mut cold_pivots, mut warm_pivots) = (0u64, 0u64);
    let mut last: Option<(f64, f64)> = None;
    for i in 0..200 {
        let hint = last.map(|(theta, change)| warm_bracket_rad(theta, change));
        let t = f64::from(i) * 1e-3;
        let wrench = [
            0.4 * (7.0 * t).sin(),
            9.0 + 1.5 * (3.0 * t).cos(),
            0.02 * (5.0 * t).sin(),
        ];
        let (cold, warm) = check_warm(&c, wrench, &b, hint).unwrap();
        let (Verdict::Optimal(cd), Verdict::Optimal(wd)) = (cold, warm) else {
            panic!("step {i}: {cold:?} {warm:?}");
        };
        cold_pivots += u64::from(cd.iterations);
        warm_pivots += u64::from(wd.iterations);
        last = Some((
            wd.theta_max_rad,
            last.map_or(0.0, |(prev, _)| wd.theta_max_rad - prev),
        ));
    }
    assert!(
        warm_pivots < cold_pivots,
        "warm {warm_pivots} cold {cold_pivots}"
    );
}
