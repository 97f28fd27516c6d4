//! The plant with k = 2 to 6 contacts, by construction: grasps in equilibrium stay at rest, a
//! finger that pulls loses its contact, a force outside its cone slips at `mu f_n`; two contacts
//! give the two-contact formulas bit for bit.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use core::f64::consts::TAU;
use plant_sim::contact::apply_contact;
use plant_sim::dynamics::{
    contact_points_base, evaluate, normals_base, padded, rigid_body_derivative, Forces, Plant,
    PlantError, PlantParams, State, FORCE_LEN, IOMEGA, IPHI, IVX, IVY, IX, IY, MAX_FINGERS,
};
use plant_sim::run::plant_params;
use plant_sim::sensor::Rng;

/// `f` in the first components, the others zero.
fn cmd<const N: usize>(f: [f64; N]) -> Forces {
    let mut out = [0.0; FORCE_LEN];
    out[..N].copy_from_slice(&f);
    out
}

/// scenarios/tripod.toml as the plant sees it.
fn tripod() -> PlantParams {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/tripod.toml");
    plant_params(&grasp_config::Scenario::load(std::path::Path::new(path)).unwrap())
}

/// The tripod at its target, 0.1 m above the springs' rest pose, at rest.
const AT_TARGET: State = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0];

/// Forces that hold the tripod's part at its target: the bottom finger pushes up with 6 N, the
/// side fingers squeeze with 3.5 N and lift 1.5 N each by friction (within mu 3.5 = 1.75 N):
/// 9 N up against the springs' 90 N/m x 0.1 m, no net moment (the lifts are mirror images).
const TRIPOD_HOLD: [f64; 6] = [0.0, 6.0, 3.5, 1.5, -3.5, 1.5];

/// `a` and `b` agree within `tol` component by component.
fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

fn first(k: usize) -> [bool; MAX_FINGERS] {
    core::array::from_fn(|i| i < k)
}

#[test]
fn the_tripod_scenario_gives_the_plant_its_three_contacts() {
    let p = tripod();
    assert_eq!(p.n_contacts, 3);
    assert_eq!(
        p.contacts_m,
        padded([[0.0, -0.03], [-0.03, 0.0], [0.03, 0.0]])
    );
    assert_eq!(p.normals, padded([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]]));
    assert_eq!(p.mu, 0.5);
    p.validate().unwrap();
}

#[test]
fn the_tripod_held_at_its_target_stays_at_rest() {
    let params = tripod();
    let command = cmd(TRIPOD_HOLD);
    let e = evaluate(&params, &AT_TARGET, &command);
    assert_eq!(
        e.applied_n, command,
        "every force inside its cone acts as commanded"
    );
    for (i, f) in e.flags.iter().enumerate() {
        assert_eq!(f.touching, i < 3, "contact {i}");
        assert!(!f.slipping && !f.saturated, "contact {i}");
    }
    for d in e.derivative {
        assert!(d.abs() < 1e-12, "derivative {:?}", e.derivative);
    }
    let mut plant = Plant::new(params, AT_TARGET).unwrap();
    for _ in 0..1000 {
        let r = plant.step(command, 1e-3, 10);
        assert_eq!(r.touching, first(3));
        assert_eq!(r.slipping, [false; MAX_FINGERS]);
        // The period's mean force (RK4 weights over ten sub-steps): the command, to rounding.
        assert!(close(&r.applied_n, &command, 1e-12), "{:?}", r.applied_n);
    }
    let s = plant.state();
    for (a, b) in s.iter().zip(AT_TARGET.iter()) {
        assert!((a - b).abs() < 1e-9, "drifted from {AT_TARGET:?} to {s:?}");
    }
    let c = plant.counters();
    assert_eq!(
        (
            c.total_contact_losses(),
            c.total_slip_events(),
            c.total_saturations()
        ),
        (0, 0, 0)
    );
}

/// `k` contacts evenly around a circle of radius 30 mm, normals pointing at the centre.
fn regular(k: usize) -> PlantParams {
    let mut contacts_m = [[0.0; 2]; MAX_FINGERS];
    let mut normals = [[0.0; 2]; MAX_FINGERS];
    for i in 0..k {
        let a = TAU * i as f64 / k as f64 + 0.3;
        contacts_m[i] = [0.03 * a.cos(), 0.03 * a.sin()];
        normals[i] = [-a.cos(), -a.sin()];
    }
    PlantParams {
        mass_kg: 0.05,
        inertia_kg_m2: 3.0e-5,
        stiffness: [15.0, 90.0, 0.3881],
        rest_pose: [0.0; 3],
        n_contacts: k,
        contacts_m,
        normals,
        mu: 0.5,
        actuator_limit_n: Some(5.0),
    }
}

#[test]
fn symmetric_grasps_of_two_to_six_fingers_squeezing_at_rest_stay_at_rest() {
    for k in 2..=MAX_FINGERS {
        let params = regular(k);
        // Every finger pushes 2 N along its normal: the forces cancel, and so do their moments
        // (each acts through the centre).
        let n = normals_base(&params, 0.0);
        let mut command = [0.0; FORCE_LEN];
        for i in 0..k {
            command[2 * i] = 2.0 * n[i][0];
            command[2 * i + 1] = 2.0 * n[i][1];
        }
        let mut plant = Plant::new(params, [0.0; 6]).unwrap();
        for _ in 0..500 {
            let r = plant.step(command, 1e-3, 10);
            assert_eq!(r.touching, first(k), "k = {k}");
            assert_eq!(r.slipping, [false; MAX_FINGERS], "k = {k}");
        }
        let s = plant.state();
        assert!(
            s.iter().all(|v| v.abs() < 1e-12),
            "k = {k}: drifted to {s:?}"
        );
        assert_eq!(plant.counters().total_contact_losses(), 0, "k = {k}");
    }
}

#[test]
fn a_finger_pulled_off_loses_its_contact_and_the_others_keep_theirs() {
    let mut plant = Plant::new(tripod(), AT_TARGET).unwrap();
    // Finger 3 pulls outward (+x against its normal -x): no force at contact 3.
    let mut command = cmd(TRIPOD_HOLD);
    command[4] = 1.0;
    for _ in 0..5 {
        let r = plant.step(command, 1e-3, 10);
        assert_eq!(r.touching, [true, true, false, false, false, false]);
        assert_eq!(r.applied_n[4..6], [0.0, 0.0]);
        assert!(close(&r.applied_n[..4], &command[..4], 1e-12));
    }
    // Counted once, at the transition.
    assert_eq!(plant.counters().contact_losses, [0, 0, 1, 0, 0, 0]);
    // Finger 2's squeeze is no longer balanced: the part moves to +x, and (finger 3's lift
    // gone) falls.
    let s = plant.state();
    assert!(s[IVX] > 0.0 && s[IX] > 0.0, "{s:?}");
    assert!(s[IVY] < 0.0, "{s:?}");
    // Pushing again re-establishes the contact without a new loss.
    let r = plant.step(cmd(TRIPOD_HOLD), 1e-3, 10);
    assert_eq!(r.touching, first(3));
    assert_eq!(r.counters.contact_losses, [0, 0, 1, 0, 0, 0]);
}

#[test]
fn a_finger_pushed_past_its_cone_slips_at_mu_times_its_normal_force() {
    let mut plant = Plant::new(tripod(), AT_TARGET).unwrap();
    // Finger 2 asks for 2 N of lift with 3.5 N normal force: mu 3.5 = 1.75 N is all it gets.
    let mut command = cmd(TRIPOD_HOLD);
    command[3] = 2.0;
    let e = evaluate(plant.params(), &AT_TARGET, &command);
    assert!(e.flags[1].slipping && e.flags[1].touching);
    assert_eq!(e.applied_n[2..4], [3.5, 1.75]);
    assert!(e
        .flags
        .iter()
        .enumerate()
        .all(|(i, f)| f.slipping == (i == 1)));
    for period in 1..=3 {
        let r = plant.step(command, 1e-3, 10);
        assert_eq!(
            r.slipping,
            [false, true, false, false, false, false],
            "period {period}"
        );
        assert_eq!(r.touching, first(3));
        // The mean over the period, as the part begins to turn (by 1 mrad in 3 ms): mu f_n,
        // not the 2 N asked for.
        assert!(
            close(&r.applied_n[2..4], &[3.5, 1.75], 1e-2),
            "{:?}",
            r.applied_n
        );
        assert_eq!(r.counters.slip_events, [0, period, 0, 0, 0, 0]);
    }
    // 9.25 N of lift against 9 N: the part rises and turns (finger 2, on the left face,
    // lifts more than finger 3: clockwise).
    let s = plant.state();
    assert!(s[IVY] > 0.0, "{s:?}");
    assert!(s[IOMEGA] < 0.0 && s[IPHI] < 0.0, "{s:?}");
}

/// The two-contact rigid body as it was written for two fingers.
fn two_contact_reference(p: &PlantParams, s: &State, a: &[f64; 4]) -> State {
    let [kx, ky, kphi] = p.stiffness;
    let [xr, yr, phir] = p.rest_pose;
    let q = contact_points_base(p, s[IPHI]);
    let fx = a[0] + a[2];
    let fy = a[1] + a[3];
    let tau = q[0][0] * a[1] - q[0][1] * a[0] + q[1][0] * a[3] - q[1][1] * a[2];
    [
        s[IVX],
        (fx - kx * (s[IX] - xr)) / p.mass_kg,
        s[IVY],
        (fy - ky * (s[IY] - yr)) / p.mass_kg,
        s[IOMEGA],
        (tau - kphi * (s[IPHI] - phir)) / p.inertia_kg_m2,
    ]
}

#[test]
fn two_contacts_give_the_two_contact_formulas_bit_for_bit() {
    let mut rng = Rng::new(12);
    let mut u = |scale: f64| scale * (2.0 * rng.next_f64() - 1.0);
    for case in 0..20_000 {
        let params = PlantParams {
            n_contacts: 2,
            contacts_m: padded([[u(0.1), u(0.1)], [u(0.1), u(0.1)]]),
            normals: padded([[1.0, 0.0], [-1.0, 0.0]]),
            ..regular(2)
        };
        let s = [u(1.0), u(1.0), u(1.0), u(1.0), u(3.0), u(10.0)];
        // Signed zeros too: the sums must not turn -0.0 into 0.0.
        let mut a = [u(10.0), u(10.0), u(10.0), u(10.0)];
        if case % 7 == 0 {
            a = [-0.0, 0.0, -0.0, -0.0];
        }
        let got = rigid_body_derivative(&params, &s, &cmd(a));
        let want = two_contact_reference(&params, &s, &a);
        assert_eq!(
            got.map(f64::to_bits),
            want.map(f64::to_bits),
            "case {case}: {got:?} != {want:?}"
        );
        // The contact model acts on each finger's pair as it did.
        let e = evaluate(&params, &s, &cmd(a));
        let n = normals_base(&params, s[IPHI]);
        for i in 0..2 {
            let c = apply_contact([a[2 * i], a[2 * i + 1]], n[i], params.mu, Some(5.0));
            assert_eq!(e.applied_n[2 * i..2 * i + 2], c.force_n, "case {case}");
            assert_eq!(e.flags[i], c.flags, "case {case}");
        }
        assert_eq!(e.applied_n[4..], [0.0; FORCE_LEN - 4]);
    }
}

#[test]
fn the_forces_of_unused_contacts_are_ignored() {
    let mut a = Plant::new(tripod(), AT_TARGET).unwrap();
    let mut b = Plant::new(tripod(), AT_TARGET).unwrap();
    let mut noisy = cmd(TRIPOD_HOLD);
    noisy[6..].copy_from_slice(&[5.0, -3.0, 1.0, 1.0, -2.0, 7.0]);
    for _ in 0..10 {
        let ra = a.step(cmd(TRIPOD_HOLD), 1e-3, 10);
        let rb = b.step(noisy, 1e-3, 10);
        assert_eq!(ra, rb);
    }
}

#[test]
fn the_contact_count_and_the_unused_entries_are_checked() {
    let good = tripod();
    for n in [0, 1, MAX_FINGERS + 1] {
        let p = PlantParams {
            n_contacts: n,
            ..good
        };
        assert_eq!(
            Plant::new(p, AT_TARGET).unwrap_err(),
            PlantError::InvalidContactCount(n)
        );
    }
    let mut p = good;
    p.contacts_m[4] = [0.01, 0.0];
    assert_eq!(
        p.validate(),
        Err(PlantError::UnusedContactNotZero { contact: 4 })
    );
    let mut p = good;
    p.normals[3] = [1.0, 0.0];
    assert_eq!(
        p.validate(),
        Err(PlantError::UnusedContactNotZero { contact: 3 })
    );
    assert!(PlantError::UnusedContactNotZero { contact: 3 }
        .to_string()
        .contains("contact 3 is unused"));
    // Six contacts, every entry used: accepted.
    regular(MAX_FINGERS).validate().unwrap();
    // A bad normal beyond the second contact is named.
    let mut p = good;
    p.normals[2] = [0.5, 0.5];
    assert!(matches!(
        p.validate(),
        Err(PlantError::InvalidNormal { contact: 2, .. })
    ));
}
