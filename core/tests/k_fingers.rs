//! The controller with three fingers (scenarios/tripod.toml, compiled in as
//! `gains::TRIPOD`): the command balances the LQR wrench exactly, keeps every normal force
//! within the limit, and drives the linear model to the target; f32 agrees with f64.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use grasp_core::controller::{ConfigError, Controller};
use grasp_core::forces::{distribute, Contact, NormalBounds, Objective, Verdict};
use grasp_core::gains::TRIPOD;
use grasp_core::policy::{GripPolicy, GripStatus, KSource};

/// Normal and tangential components of finger i's force (object frame = base frame at phi 0).
fn components(i: usize, f: &[f64; 6]) -> (f64, f64) {
    let n = TRIPOD.normals[i];
    let (fx, fy) = (f[2 * i], f[2 * i + 1]);
    (n[0] * fx + n[1] * fy, -n[1] * fx + n[0] * fy)
}

fn wrench(f: &[f64; 6]) -> [f64; 3] {
    let mut w = [0.0; 3];
    for (i, r) in TRIPOD.contacts_m.iter().enumerate() {
        let (fx, fy) = (f[2 * i], f[2 * i + 1]);
        w[0] += fx;
        w[1] += fy;
        w[2] += r[0] * fy - r[1] * fx;
    }
    w
}

#[test]
fn at_the_target_three_fingers_hold_the_load_no_pair_could() {
    let sut = Controller::<f64, 3, 6>::new(&TRIPOD).unwrap();
    let out = sut.step(&TRIPOD.target).unwrap();
    let w = wrench(&out.forces_n);
    assert!(
        (w[0]).abs() < 1e-9 && (w[1] - 9.0).abs() < 1e-9 && w[2].abs() < 1e-9,
        "{w:?}"
    );
    assert_eq!(out.source, KSource::LeastSqueeze);
    assert_eq!(out.status, GripStatus::Held);
    let alpha = TRIPOD.mu.atan() - TRIPOD.margin_rad;
    for i in 0..3 {
        let (n, t) = components(i, &out.forces_n);
        assert!(
            n > 0.0 && n <= TRIPOD.max_grip_force_n + 1e-9,
            "finger {i}: {n}"
        );
        assert!(t.abs() <= alpha.tan() * n + 1e-9, "finger {i}: {t} {n}");
        assert!(out.theta_rad[i] <= alpha + 1e-9);
    }
    // The bottom finger at its limit: the least total normal force uses it first.
    assert!((components(0, &out.forces_n).0 - 6.0).abs() < 1e-6);
    assert!(out.force_limited);
    // The internal force is the part the distribution added to the equilibrating force.
    let d: f64 = out
        .forces_n
        .iter()
        .zip(out.equilibrating_n)
        .map(|(p, e)| (p - e) * (p - e))
        .sum();
    assert!((out.k_n - d.sqrt()).abs() < 1e-12 && out.k_n > 0.1);
    // Without internal force the side fingers would not press at all: they would lose contact.
    assert!(out.theta_before_rad[1] >= core::f64::consts::FRAC_PI_2 - 1e-9);
}

#[test]
fn min_max_and_none_policies_with_three_fingers() {
    let c = |p| Controller::<f64, 3, 6>::with_policy(&TRIPOD, p).unwrap();
    let x = TRIPOD.target;
    let mm = c(GripPolicy::MinMax).step(&x).unwrap();
    assert_eq!(mm.source, KSource::Crossing);
    let contacts: [Contact<f64>; 3] = core::array::from_fn(|i| Contact {
        r: TRIPOD.contacts_m[i],
        n: TRIPOD.normals[i],
    });
    let bounds = NormalBounds {
        min_normal: 0.0,
        max_normal: TRIPOD.max_grip_force_n,
    };
    let Verdict::Optimal(want) =
        distribute(&contacts, [0.0, 9.0, 0.0], &Objective::MinMax, &bounds).unwrap()
    else {
        panic!("min-max infeasible at the target");
    };
    let got = mm.theta_rad.iter().fold(0.0f64, |m, v| m.max(*v));
    assert!(
        (got - want.theta_max_rad).abs() < 1e-9,
        "{got} vs {}",
        want.theta_max_rad
    );
    let ls = c(GripPolicy::LeastSqueeze).step(&x).unwrap();
    let ls_max = ls.theta_rad.iter().fold(0.0f64, |m, v| m.max(*v));
    assert!(got <= ls_max + 1e-9);
    let none = c(GripPolicy::None).step(&x).unwrap();
    assert_eq!(none.source, KSource::Zero);
    assert_eq!(none.forces_n, none.equilibrating_n);
    assert_eq!(none.k_n, 0.0);
    assert_eq!(none.status, GripStatus::Pulling);
    assert_eq!(
        Controller::<f64, 3, 6>::with_policy(&TRIPOD, GripPolicy::PaperRule),
        Err(ConfigError::Field("grip.policy"))
    );
}

/// `X' = A X + B U` with the three fingers' B at phi = 0 and the springs in A.
fn deriv(x: &[f64; 6], u: &[f64; 6]) -> [f64; 6] {
    let m = TRIPOD.mass_kg;
    let i = TRIPOD.inertia_kg_m2;
    let k = TRIPOD.stiffness;
    let w = wrench(u);
    [
        x[1],
        (w[0] - k[0] * x[0]) / m,
        x[3],
        (w[1] - k[1] * x[2]) / m,
        x[5],
        (w[2] - k[2] * x[4]) / i,
    ]
}

#[test]
fn the_closed_loop_lifts_the_part_to_the_target_and_f32_agrees() {
    let c64 = Controller::<f64, 3, 6>::new(&TRIPOD).unwrap();
    let c32 = Controller::<f32, 3, 6>::new(&TRIPOD).unwrap();
    let dt = 1.0 / TRIPOD.rate_hz;
    let mut x = TRIPOD.initial_state;
    let mut held = 0;
    let mut worst = 0.0f64;
    let steps = 3000;
    let mut settled_at = 0;
    let mut peak_normal = 0.0f64;
    for n in 0..steps {
        if (x[2] - TRIPOD.target[2]).abs() > 0.002 {
            settled_at = n + 1;
        }
        let o = c64.step(&x).unwrap();
        let o32 = c32.step(&x.map(|v| v as f32)).unwrap();
        let scale = o.forces_n.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (p, q) in o.forces_n.iter().zip(o32.forces_n) {
            worst = worst.max((p - f64::from(q)).abs() / scale);
        }
        assert_ne!(o.status, GripStatus::Pulling, "at {x:?}");
        held += usize::from(o.status == GripStatus::Held);
        for i in 0..3 {
            peak_normal = peak_normal.max(components(i, &o.forces_n).0);
        }
        // Ten Euler sub-steps per period with the command held (zero-order hold).
        for _ in 0..10 {
            let d = deriv(&x, &o.forces_n);
            for (xi, di) in x.iter_mut().zip(d) {
                *xi += di * dt / 10.0;
            }
        }
    }
    println!(
        "tripod closed loop: {held}/{steps} periods held, y within 2 mm of the target from {:.3} s, \
         peak normal force {peak_normal:.3} N, worst f32 force difference {worst:.2e} of the largest force",
        settled_at as f64 * dt
    );
    assert!(peak_normal <= TRIPOD.max_grip_force_n + 1e-9);
    for (a, b) in x.iter().zip(TRIPOD.target) {
        assert!((a - b).abs() < 1e-3, "{x:?}");
    }
    assert_eq!(held, steps);
    assert!(worst < 1e-3, "{worst}");
}

/// A spec of `K` fingers on a circle of 30 mm around the centre of mass, normals inward, with
/// the tripod's object and limits and a load of (1.5, 3) N at the target (the gain does not act
/// at the target).
fn ring<const K: usize, const R: usize>() -> grasp_core::controller::ControllerSpec<K, R> {
    let mut contacts_m = [[0.0; 2]; K];
    let mut normals = [[0.0; 2]; K];
    for i in 0..K {
        // From the bottom (-90 degrees), evenly spaced.
        let a = -core::f64::consts::FRAC_PI_2 + 2.0 * core::f64::consts::PI * i as f64 / K as f64;
        contacts_m[i] = [0.03 * a.cos(), 0.03 * a.sin()];
        normals[i] = [-a.cos(), -a.sin()];
    }
    grasp_core::controller::ControllerSpec {
        name: "ring",
        mass_kg: TRIPOD.mass_kg,
        inertia_kg_m2: TRIPOD.inertia_kg_m2,
        stiffness: [15.0, 30.0, TRIPOD.stiffness[2]],
        rest_pose: TRIPOD.rest_pose,
        contacts_m,
        normals,
        mu: TRIPOD.mu,
        gain: [[0.0; 6]; R],
        target: [0.1, 0.0, 0.1, 0.0, 0.0, 0.0],
        initial_state: TRIPOD.initial_state,
        policy: GripPolicy::LeastSqueeze,
        margin_rad: TRIPOD.margin_rad,
        max_grip_force_n: TRIPOD.max_grip_force_n,
        min_finger_force_n: 0.0,
        rate_hz: TRIPOD.rate_hz,
    }
}

fn ring_holds<const K: usize, const R: usize>() {
    let spec = ring::<K, R>();
    for policy in [GripPolicy::LeastSqueeze, GripPolicy::MinMax] {
        {
            let sut = Controller::<f64, K, R>::with_policy(&spec, policy).unwrap();
            let out = sut.step(&spec.target).unwrap();
            let mut w = [0.0; 3];
            for i in 0..K {
                let (fx, fy) = (out.forces_n[2 * i], out.forces_n[2 * i + 1]);
                let r = spec.contacts_m[i];
                w[0] += fx;
                w[1] += fy;
                w[2] += r[0] * fy - r[1] * fx;
                let n = spec.normals[i];
                let normal = n[0] * fx + n[1] * fy;
                assert!(
                    (-1e-9..=spec.max_grip_force_n + 1e-9).contains(&normal),
                    "K {K} {policy:?} finger {i}: {normal}"
                );
            }
            // Equilibrium to the linear programs' feasibility tolerance (about 1e-9 of the
            // force limit).
            assert!(
                (w[0] - 1.5).abs() < 1e-7 && (w[1] - 3.0).abs() < 1e-7 && w[2].abs() < 1e-9,
                "K {K} {policy:?}: {w:?}"
            );
            assert_eq!(out.status, GripStatus::Held, "K {K} {policy:?}");
        }
        // f32 gives the same status and forces to f32 precision.
        let a = Controller::<f64, K, R>::with_policy(&spec, policy).unwrap();
        let b = Controller::<f32, K, R>::with_policy(&spec, policy).unwrap();
        let (oa, ob) = (
            a.step(&spec.target).unwrap(),
            b.step(&spec.target.map(|v| v as f32)).unwrap(),
        );
        assert_eq!(oa.status, ob.status, "K {K} {policy:?}");
        let wa: f64 = (0..K).map(|i| oa.forces_n[2 * i + 1]).sum();
        let wb: f64 = (0..K).map(|i| f64::from(ob.forces_n[2 * i + 1])).sum();
        assert!((wa - wb).abs() < 1e-4, "K {K} {policy:?}: {wa} vs {wb}");
    }
}

#[test]
fn four_five_and_six_fingers_on_a_ring_hold_the_load_within_the_limit() {
    ring_holds::<3, 6>();
    ring_holds::<4, 8>();
    ring_holds::<5, 10>();
    ring_holds::<6, 12>();
}

/// The min-max controller of the tripod in its closed loop, stepped with and without the warm
/// start on the same states: the same source and status at every step, the command balancing the
/// same wrench, and the largest friction angle within the bisection tolerance of the cold one
/// (plus the linear programs' feasibility tolerance) in f64; in f32 as close to the f64 angle as
/// the cold step's.
#[test]
fn the_warm_started_min_max_controller_agrees_with_the_cold_one() {
    use grasp_core::controller::WarmStart;
    use grasp_core::forces::minmax_tolerance_rad;
    let c64 = Controller::<f64, 3, 6>::with_policy(&TRIPOD, GripPolicy::MinMax).unwrap();
    let c32 = Controller::<f32, 3, 6>::with_policy(&TRIPOD, GripPolicy::MinMax).unwrap();
    let (mut w64, mut w32) = (WarmStart::cold(), WarmStart::cold());
    let dt = 1.0 / TRIPOD.rate_hz;
    let mut x = TRIPOD.initial_state;
    let largest = |t: &[f64; 3]| {
        t.iter()
            .copied()
            .filter(|a| *a < core::f64::consts::FRAC_PI_2)
            .fold(0.0, f64::max)
    };
    for n in 0..400 {
        let cold = c64.step(&x).unwrap();
        let warm = c64.step_warm(&x, &mut w64).unwrap();
        assert_eq!(
            (cold.source, cold.status),
            (warm.source, warm.status),
            "step {n}"
        );
        let (wc, ww) = (wrench(&cold.forces_n), wrench(&warm.forces_n));
        for (a, b) in wc.iter().zip(ww) {
            assert!((a - b).abs() < 1e-9, "step {n}: {wc:?} {ww:?}");
        }
        let (tc, tw) = (largest(&cold.theta_rad), largest(&warm.theta_rad));
        assert!(
            (tc - tw).abs() <= minmax_tolerance_rad::<f64>() + 1e-9,
            "step {n}: cold {tc} warm {tw}"
        );
        assert!(w64.bracket_rad().is_some());
        let x32 = x.map(|v| v as f32);
        let cold32 = c32.step(&x32).unwrap();
        let warm32 = c32.step_warm(&x32, &mut w32).unwrap();
        let l32 = |t: &[f32; 3]| {
            t.iter()
                .copied()
                .filter(|a| *a < core::f32::consts::FRAC_PI_2)
                .fold(0.0f32, f32::max)
        };
        // In f32 the programs' feasibility tolerance (1e-5 of the force limit) dominates: the
        // warm answer is as close to the f64 min-max as the cold one (within 1e-5 rad, and the
        // f32 bisection tolerance).
        let err = |t: &[f32; 3]| (f64::from(l32(t)) - tc).abs();
        let (ec, ew) = (err(&cold32.theta_rad), err(&warm32.theta_rad));
        assert!(
            ew <= ec.max(1e-5) + f64::from(minmax_tolerance_rad::<f32>()),
            "step {n}: f32 warm {ew} cold {ec} from the f64 angle {tc}"
        );
        for _ in 0..10 {
            let d = deriv(&x, &cold.forces_n);
            for (xi, di) in x.iter_mut().zip(d) {
                *xi += di * dt / 10.0;
            }
        }
    }
}

/// The tripod's least finger force: every finger pushes with at least it at every step of the
/// rise (none is left without force, so no contact is let go), and a spec whose least force is
/// negative, not finite or not below the limit is refused, as is any with two fingers.
#[test]
fn every_finger_pushes_at_least_the_least_force_and_bad_values_are_refused() {
    use grasp_core::forces::contact_components;
    let sut = Controller::<f64, 3, 6>::new(&TRIPOD).unwrap();
    let min = TRIPOD.min_finger_force_n;
    assert!(min > 0.0);
    for i in 0..=100 {
        let y = 0.1 * f64::from(i) / 100.0;
        let out = sut.step(&[0.0, 0.0, y, 0.3, 0.0, 0.0]).unwrap();
        for (j, (r, n)) in TRIPOD
            .contacts_m
            .iter()
            .zip(TRIPOD.normals.iter())
            .enumerate()
        {
            let c = Contact { r: *r, n: *n };
            let (p, _) = contact_components(&c, [out.forces_n[2 * j], out.forces_n[2 * j + 1]]);
            assert!(p >= min - 1e-9, "finger {j} at y = {y}: {p} N");
        }
    }
    for bad in [-0.1, f64::NAN, f64::INFINITY, TRIPOD.max_grip_force_n] {
        let spec = grasp_core::controller::ControllerSpec {
            min_finger_force_n: bad,
            ..TRIPOD
        };
        assert_eq!(
            Controller::<f64, 3, 6>::new(&spec),
            Err(ConfigError::Field("grip.min_force_n")),
            "{bad}"
        );
    }
    let two = grasp_core::controller::ControllerSpec {
        min_finger_force_n: 0.5,
        ..grasp_core::gains::PAPER
    };
    assert_eq!(
        Controller::<f64>::new(&two),
        Err(ConfigError::Field("grip.min_force_n"))
    );
}
