//! The exact min-max against a brute-force search over k, on random grasps whose generator
//! produces every case kind: generic optimum, unbounded (antipodal-like), infeasible, zero
//! wrench, degenerate quadratics (normals perpendicular to the contact line), no real root, roots
//! outside the feasible set, coincident contact points.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use grasp_core::minmax::{crossings, feasible_interval, lines_from_geometry, solve, Line, MinMax};
use proptest::prelude::*;

type V = [f64; 2];

/// The grid the brute force searches: +-10^(e/200) for e in [-1200, 1200], and 0.
fn grid() -> Vec<f64> {
    let mut g = vec![0.0];
    for e in -1200..=1200 {
        let m = 10f64.powf(e as f64 / 200.0);
        g.push(m);
        g.push(-m);
    }
    g
}

/// Both fingers push at k: computed from the raw vectors, not from the solver's lines.
fn pushes(r: [V; 2], n: [V; 2], f: [V; 2], k: f64) -> Option<f64> {
    let d = [r[0][0] - r[1][0], r[0][1] - r[1][1]];
    let l = d[0].hypot(d[1]);
    let u = [d[0] / l, d[1] / l];
    let p1 = [f[0][0] + k * u[0], f[0][1] + k * u[1]];
    let p2 = [f[1][0] - k * u[0], f[1][1] - k * u[1]];
    let ang = |n: V, p: V| {
        let nl = n[0].hypot(n[1]);
        let (nx, ny) = (n[0] / nl, n[1] / nl);
        let c = nx * p[0] + ny * p[1];
        let cross = nx * p[1] - ny * p[0];
        (c, cross.abs().atan2(c))
    };
    let (c1, t1) = ang(n[0], p1);
    let (c2, t2) = ang(n[1], p2);
    (c1 > 0.0 && c2 > 0.0).then_some(t1.max(t2))
}

fn brute(r: [V; 2], n: [V; 2], f: [V; 2]) -> Option<f64> {
    grid()
        .into_iter()
        .filter_map(|k| pushes(r, n, f, k))
        .min_by(f64::total_cmp)
}

fn unit(a: f64) -> V {
    [a.cos(), a.sin()]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Generic,
    Antipodal,
    ZeroWrench,
    PerpendicularNormals,
}

fn generic() -> impl Strategy<Value = (Kind, [V; 2], [V; 2], [V; 2])> {
    let ang = -3.2f64..3.2;
    let pos = -0.2f64..0.2;
    let force = -5.0f64..5.0;
    (
        pos.clone(),
        pos.clone(),
        pos.clone(),
        pos,
        ang.clone(),
        ang,
        force.clone(),
        force.clone(),
        force.clone(),
        force,
    )
        .prop_map(|(a, b, c, d, t1, t2, f1, f2, f3, f4)| {
            (
                Kind::Generic,
                [[a, b], [c, d]],
                [unit(t1), unit(t2)],
                [[f1, f2], [f3, f4]],
            )
        })
}

fn case() -> impl Strategy<Value = (Kind, [V; 2], [V; 2], [V; 2])> {
    let ang = -3.2f64..3.2;
    let pos = -0.2f64..0.2;
    let force = -5.0f64..5.0;
    prop_oneof![
        generic(),
        // Contact line along both normals (opposed faces), plus a tilt of the normals.
        (
            ang.clone(),
            -0.3f64..0.3,
            -0.3f64..0.3,
            force.clone(),
            force.clone(),
            force.clone(),
            force.clone()
        )
            .prop_map(|(t, e1, e2, f1, f2, f3, f4)| {
                let u = unit(t);
                let r = [[0.05 * u[0], 0.05 * u[1]], [-0.05 * u[0], -0.05 * u[1]]];
                (
                    Kind::Antipodal,
                    r,
                    [unit(t + std::f64::consts::PI + e1), unit(t + e2)],
                    [[f1, f2], [f3, f4]],
                )
            }),
        (
            pos.clone(),
            pos.clone(),
            pos.clone(),
            pos.clone(),
            ang.clone(),
            ang.clone()
        )
            .prop_map(|(a, b, c, d, t1, t2)| {
                (
                    Kind::ZeroWrench,
                    [[a, b], [c, d]],
                    [unit(t1), unit(t2)],
                    [[0.0; 2]; 2],
                )
            }),
        // Both normals perpendicular to the contact line: d1 = d2 = 0, degenerate quadratics.
        (
            ang.clone(),
            any::<bool>(),
            any::<bool>(),
            force.clone(),
            force.clone(),
            force.clone(),
            force
        )
            .prop_map(|(t, s1, s2, f1, f2, f3, f4)| {
                let u = unit(t);
                let p = [-u[1], u[0]];
                let n1 = if s1 { p } else { [-p[0], -p[1]] };
                let n2 = if s2 { p } else { [-p[0], -p[1]] };
                let r = [[0.05 * u[0], 0.05 * u[1]], [-0.05 * u[0], -0.05 * u[1]]];
                (
                    Kind::PerpendicularNormals,
                    r,
                    [n1, n2],
                    [[f1, f2], [f3, f4]],
                )
            }),
    ]
}

fn check(r: [V; 2], n: [V; 2], f: [V; 2]) -> Result<(), TestCaseError> {
    let sut = solve(r, n, f).unwrap();
    let bf = brute(r, n, f);
    match sut {
        MinMax::Optimal {
            k,
            theta_rad,
            thetas_rad,
        } => {
            let at = pushes(r, n, f, k);
            prop_assert!(
                at.is_some(),
                "optimal k = {k} does not make both fingers push"
            );
            prop_assert!((at.unwrap() - theta_rad).abs() < 1e-9);
            prop_assert!((thetas_rad[0].max(thetas_rad[1]) - theta_rad).abs() < 1e-12);
            if let Some(b) = bf {
                prop_assert!(
                    b >= theta_rad - 1e-9,
                    "grid found {b} below the optimum {theta_rad}"
                );
            }
        }
        MinMax::Unbounded {
            direction,
            theta_limit_rad,
        } => {
            if let Some(b) = bf {
                prop_assert!(
                    b >= theta_limit_rad - 1e-9,
                    "grid found {b} below the limit"
                );
            }
            // Far out in that direction the angles approach the limit from above.
            let s = direction.sign::<f64>();
            let far = pushes(r, n, f, s * 1e9);
            prop_assert!(far.is_some());
            prop_assert!((far.unwrap() - theta_limit_rad).abs() < 1e-6);
        }
        MinMax::Infeasible => {
            prop_assert!(bf.is_none(), "grid found a pushing k: {bf:?}");
        }
    }
    Ok(())
}

/// An f32 optimum agrees with the f64 one: the angle to 1e-3 rad, or, where the angle is steep
/// in k, the squeeze. On a grasp whose pushing interval is narrow the max angle changes by
/// hundreds of rad per N, so the f32 rounding of the inputs and of the crossing moves the angle
/// far more than the squeeze; there the squeeze must agree to a relative 1e-4, and the f32
/// angle must be the true (f64) angle at the f32 squeeze. (Where the angle is flat in k, far out
/// towards the limit, it is the other way round: the angle agrees, the squeeze may not.)
fn agree_optimal(
    r: [V; 2],
    n: [V; 2],
    f: [V; 2],
    (k64, theta64): (f64, f64),
    (k32, theta32): (f32, f32),
) -> Result<(), TestCaseError> {
    let (k32, theta32) = (f64::from(k32), f64::from(theta32));
    if (theta32 - theta64).abs() < 1e-3 {
        return Ok(());
    }
    prop_assert!(
        (k32 - k64).abs() <= 1e-4 * k64.abs().max(1.0),
        "angle: f32 {theta32} vs f64 {theta64}, and k: f32 {k32} vs f64 {k64}"
    );
    let at = pushes(r, n, f, k32);
    prop_assert!(
        at.is_some_and(|t| (t - theta32).abs() < 1e-3),
        "the f32 angle {theta32} is not the angle at its k ({at:?})"
    );
    Ok(())
}

/// Found by the property test below: both fingers push only for k in a narrow window near
/// -5.17 N, where the max angle changes by about 500 rad per N. The f32 squeeze is within
/// 2.1e-6 (relative) of the f64 one, its angle 5.7e-3 rad above.
#[test]
fn f32_on_a_steep_narrow_grasp_is_as_good_as_its_squeeze() {
    let r = [
        [-0.05849290637545715, -0.09739466039783189],
        [-0.1292759782102522, -0.06369283568520553],
    ];
    let n = [
        [-0.9926827659699093, 0.1207515057725173],
        [-0.9094727453574954, -0.4157635451213829],
    ];
    let f = [
        [4.434478149473286, -2.481351546081214],
        [-4.665377451373552, 2.2193607537173676],
    ];
    let c = |v: [V; 2]| v.map(|x| x.map(|y| y as f32));
    let (
        MinMax::Optimal {
            k: k64,
            theta_rad: t64,
            ..
        },
        MinMax::Optimal {
            k: k32,
            theta_rad: t32,
            ..
        },
    ) = (solve(r, n, f).unwrap(), solve(c(r), c(n), c(f)).unwrap())
    else {
        panic!("both optimal expected");
    };
    // The f64 optimum is the brute-force one, on a grid 100 times finer than `grid()`.
    let fine = (-60_000..=-40_000)
        .filter_map(|i| pushes(r, n, f, f64::from(i) * 1e-4))
        .min_by(f64::total_cmp)
        .unwrap();
    assert!(fine >= t64 - 1e-12 && fine - t64 < 1e-3, "{fine} vs {t64}");
    assert!(
        (f64::from(t32) - t64).abs() > 1e-3,
        "no longer steep: test the case again"
    );
    agree_optimal(r, n, f, (k64, t64), (k32, t32)).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    #[test]
    fn min_max_matches_brute_force((_kind, r, n, f) in case()) {
        let d = (r[0][0] - r[1][0]).hypot(r[0][1] - r[1][1]);
        prop_assume!(d > 1e-6);
        check(r, n, f)?;
    }

    #[test]
    fn f32_solver_agrees_with_f64_on_generic_grasps((_kind, r, n, f) in generic()) {
        let d = (r[0][0] - r[1][0]).hypot(r[0][1] - r[1][1]);
        prop_assume!(d > 1e-3);
        let a = solve(r, n, f).unwrap();
        let c = |v: [V; 2]| v.map(|x| x.map(|y| y as f32));
        let b = solve(c(r), c(n), c(f)).unwrap();
        match (a, b) {
            (MinMax::Optimal { k: k64, theta_rad: x, .. }, MinMax::Optimal { k: k32, theta_rad: y, .. }) => {
                agree_optimal(r, n, f, (k64, x), (k32, y))?;
            }
            (MinMax::Infeasible, MinMax::Infeasible) => {}
            (MinMax::Unbounded { theta_limit_rad: x, .. }, MinMax::Unbounded { theta_limit_rad: y, .. }) => {
                prop_assert!((x - f64::from(y)).abs() < 1e-4);
            }
            // Where the optimum lies within rounding of 90 degrees (a normal force of a few ulps),
            // f32 may find no squeeze that keeps both normals positive: see
            // `f32_may_call_infeasible_an_optimum_within_rounding_of_90_degrees`.
            (x, MinMax::Infeasible) if near_right_angle(angle(&x)) => {}
            (MinMax::Infeasible, y) if near_right_angle(angle(&y)) => {}
            // Near a tie between a crossing and the limit the two precisions may differ in kind;
            // the value must still agree.
            (x, y) => {
                let (v, w) = (angle(&x).unwrap_or(f64::NAN), angle(&y).unwrap_or(f64::NAN));
                prop_assert!((v - w).abs() < 1e-3, "{x:?} vs {y:?}");
            }
        }
    }
}

/// How close to 90 degrees an optimum must be for the f32 solver to be excused for calling the
/// grasp infeasible: at 1e-3 rad from it the normal force is 1e-3 of the force, some 8,000 f32
/// ulps, so a verdict flip beyond this is a real disagreement.
const RIGHT_ANGLE_SLACK_RAD: f64 = 1e-3;

/// The optimal (or limit) angle of a verdict, in f64; `None` when infeasible.
fn angle<T: Into<f64> + Copy>(m: &MinMax<T>) -> Option<f64> {
    match *m {
        MinMax::Optimal { theta_rad, .. } => Some(theta_rad.into()),
        MinMax::Unbounded {
            theta_limit_rad, ..
        } => Some(theta_limit_rad.into()),
        MinMax::Infeasible => None,
    }
}

fn near_right_angle(theta: Option<f64>) -> bool {
    theta.is_some_and(|t| t > core::f64::consts::FRAC_PI_2 - RIGHT_ANGLE_SLACK_RAD)
}

/// A zero wrench on a grasp whose contact line is within 3e-4 degrees of perpendicular to one
/// normal: the best squeeze leaves that finger at 89.9997 degrees. f64 resolves the tiny positive
/// normal force; in f32 it rounds away and no squeeze keeps both normals positive. Found by the
/// property test above (a random case), kept here so that it runs every time.
#[test]
fn f32_may_call_infeasible_an_optimum_within_rounding_of_90_degrees() {
    let r = [
        [0.089711580658117, 0.03387358747075838],
        [0.023759543670557704, -0.11241129663474761],
    ];
    let n = [[1.0, 0.0], [0.9116308015166156, -0.4110100749691825]];
    let f = [[0.0, 0.0], [0.0, 0.0]];
    let a = solve(r, n, f).unwrap();
    assert!(near_right_angle(angle(&a)), "f64: {a:?}");
    let c = |v: [V; 2]| v.map(|x| x.map(|y| y as f32));
    let b = solve(c(r), c(n), c(f)).unwrap();
    // f32 either calls it infeasible (excused only because the optimum is this close to 90
    // degrees) or finds an angle just as close to it.
    assert!(
        angle(&b).is_none() || near_right_angle(angle(&b)),
        "f32: {b:?}"
    );
}

/// Classifies what the solver met on the way: used to show the generator covers every case.
#[derive(Debug, Default)]
struct Seen {
    optimal: usize,
    unbounded: usize,
    infeasible: usize,
    zero_wrench: usize,
    linear_or_constant_quadratic: usize,
    no_real_root: usize,
    root_outside_feasible_set: usize,
}

fn classify(seen: &mut Seen, kind: Kind, lines: &[Line<f64>; 2], result: &MinMax<f64>) {
    match result {
        MinMax::Optimal { .. } => seen.optimal += 1,
        MinMax::Unbounded { .. } => seen.unbounded += 1,
        MinMax::Infeasible => seen.infeasible += 1,
    }
    if kind == Kind::ZeroWrench {
        seen.zero_wrench += 1;
    }
    let [l1, l2] = lines;
    for sigma in [-1.0, 1.0] {
        let q2 = l1.b * l2.d + sigma * l2.b * l1.d;
        let q1 = l1.a * l2.d + l1.b * l2.c + sigma * (l2.a * l1.d + l2.b * l1.c);
        let q0 = l1.a * l2.c + sigma * l2.a * l1.c;
        if q2 == 0.0 {
            seen.linear_or_constant_quadratic += 1;
        } else if q1 * q1 - 4.0 * q2 * q0 < 0.0 {
            seen.no_real_root += 1;
        }
    }
    if let Some(f) = feasible_interval(lines) {
        if crossings(lines)
            .into_iter()
            .flatten()
            .any(|k| !f.contains(k))
        {
            seen.root_outside_feasible_set += 1;
        }
    }
}

#[test]
fn generator_covers_every_case_kind() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strat = case();
    let mut seen = Seen::default();
    for _ in 0..4000 {
        let (kind, r, n, f) = strat.new_tree(&mut runner).unwrap().current();
        let Ok(lines) = lines_from_geometry(r, n, f) else {
            continue;
        };
        let res = solve(r, n, f).unwrap();
        classify(&mut seen, kind, &lines, &res);
    }
    println!("{seen:?}");
    assert!(seen.optimal > 100, "{seen:?}");
    assert!(seen.unbounded > 100, "{seen:?}");
    assert!(seen.infeasible > 100, "{seen:?}");
    assert!(seen.zero_wrench > 100, "{seen:?}");
    assert!(seen.linear_or_constant_quadratic > 100, "{seen:?}");
    assert!(seen.no_real_root > 100, "{seen:?}");
    assert!(seen.root_outside_feasible_set > 100, "{seen:?}");
}

#[test]
fn coincident_contacts_are_an_error_not_a_result() {
    let r = [[0.01, 0.02], [0.01, 0.02]];
    assert!(solve(r, [[0.0, 1.0]; 2], [[1.0, 1.0]; 2]).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20000))]
    /// The pseudo-angle the search compares orders angles exactly as atan2 does.
    #[test]
    fn pseudo_angle_orders_like_the_angle(
        a in -std::f64::consts::PI..std::f64::consts::PI,
        b in -std::f64::consts::PI..std::f64::consts::PI,
        ra in 1e-3f64..1e3,
        rb in 1e-3f64..1e3,
    ) {
        use grasp_core::minmax::pseudo_angle;
        let (ta, na) = ((ra * a.sin()).abs(), ra * a.cos());
        let (tb, nb) = ((rb * b.sin()).abs(), rb * b.cos());
        let (xa, xb) = (ta.atan2(na), tb.atan2(nb));
        let (pa, pb) = (pseudo_angle(ta, na), pseudo_angle(tb, nb));
        if (xa - xb).abs() > 1e-9 {
            prop_assert_eq!(xa < xb, pa < pb, "angles {} {} pseudo {} {}", xa, xb, pa, pb);
        }
        prop_assert!((0.0..=2.0).contains(&pa));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(50000))]
    /// The integer-only conversions agree with the hardware's, bit for bit.
    #[test]
    fn soft_conversions_match_as_casts(bits in any::<u64>(), small in any::<u32>()) {
        use grasp_core::real::{f32_to_f64, f64_to_f32};
        let x = f64::from_bits(bits);
        let (a, b) = (f64_to_f32(x), x as f32);
        prop_assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "{x:e}: {a:e} vs {b:e}");
        // Values in the f32 range, where rounding matters most.
        let y = f64::from(f32::from_bits(small)) * (1.0 + f64::from(small % 1000) * 1e-9);
        let (c, d) = (f64_to_f32(y), y as f32);
        prop_assert!(c.to_bits() == d.to_bits() || (c.is_nan() && d.is_nan()), "{y:e}: {c:e} vs {d:e}");
        let z = f32::from_bits(small);
        let (e, g) = (f32_to_f64(z), f64::from(z));
        prop_assert!(e.to_bits() == g.to_bits() || (e.is_nan() && g.is_nan()), "{z:e}");
    }
}
