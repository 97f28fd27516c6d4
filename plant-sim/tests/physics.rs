//! Physics tests of the plant: energy conservation, spring periods, static equilibrium, the
//! Coulomb contact model, the torque sign and the sensor noise.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use core::f64::consts::{PI, TAU};
use plant_sim::contact::{apply_contact, tangent_of};
use plant_sim::dynamics::{
    contact_points_base, energy_j, evaluate, normals_base, padded, rigid_body_derivative, rotate,
    Forces, PerContact, Plant, PlantError, PlantParams, FORCE_LEN, IOMEGA, IPHI, IVX, IVY, IX, IY,
    MAX_FINGERS,
};
use plant_sim::sensor::{Rng, Sensor, SensorError, SensorModel};

/// `K` fingers' forces `[f1x, f1y, ...]`, the other components zero.
fn cmd<const N: usize>(f: [f64; N]) -> Forces {
    let mut out = [0.0; FORCE_LEN];
    out[..N].copy_from_slice(&f);
    out
}

/// Flags of two contacts, the unused ones false.
fn two(a: bool, b: bool) -> PerContact<bool> {
    let mut out = [false; MAX_FINGERS];
    out[..2].copy_from_slice(&[a, b]);
    out
}

/// The paper's section 6 object, with normals chosen for the tests (the paper gives none).
fn paper_params() -> PlantParams {
    PlantParams {
        mass_kg: 0.05,
        inertia_kg_m2: 1.3202e-3,
        stiffness: [15.0, 12.0, 0.3881],
        rest_pose: [0.0, 0.0, 0.0],
        n_contacts: 2,
        contacts_m: padded([[0.05, 0.07], [0.05, 0.0289]]),
        normals: padded([[0.0, -1.0], [0.0, 1.0]]),
        mu: 0.5,
        actuator_limit_n: None,
    }
}

/// An antipodal grasp along the x axis: finger 1 on the left face pushing +x, finger 2 on the
/// right face pushing -x.
fn antipodal_params() -> PlantParams {
    PlantParams {
        contacts_m: padded([[-0.05, 0.0], [0.05, 0.0]]),
        normals: padded([[1.0, 0.0], [-1.0, 0.0]]),
        ..paper_params()
    }
}

#[test]
fn free_oscillation_conserves_energy() {
    let params = paper_params();
    let x0 = [0.02, 0.1, -0.03, 0.05, 0.1, -0.5];
    let mut plant = Plant::new(params, x0).unwrap();
    let e0 = energy_j(&params, &x0);
    assert!(e0 > 0.0);
    let period_s = 1e-3;
    // Three periods of the slowest mode (y: 2 pi sqrt(0.05 / 12) = 0.406 s).
    let steps = 1200;
    let mut max_drift = 0.0_f64;
    for _ in 0..steps {
        let report = plant.step(cmd([0.0; 4]), period_s, 10);
        assert_eq!(report.applied_n, [0.0; FORCE_LEN]);
        assert_eq!(report.touching, two(false, false));
        let drift = (energy_j(&params, &report.state) - e0).abs() / e0;
        max_drift = max_drift.max(drift);
    }
    assert!(max_drift < 1e-6, "relative energy drift {max_drift}");
    // Zero command never pushes: each contact is lost once, on the first sub-step.
    assert_eq!(plant.counters().contact_losses, [1, 1, 0, 0, 0, 0]);
    assert_eq!(plant.counters().total_slip_events(), 0);
    assert!((plant.time_s() - 1.2).abs() < 1e-9);
}

/// Times between upward zero crossings of `signal`, linearly interpolated.
fn mean_period(times: &[f64], signal: &[f64]) -> f64 {
    let mut crossings = Vec::new();
    for i in 1..signal.len() {
        if signal[i - 1] < 0.0 && signal[i] >= 0.0 {
            let frac = -signal[i - 1] / (signal[i] - signal[i - 1]);
            crossings.push(times[i - 1] + frac * (times[i] - times[i - 1]));
        }
    }
    assert!(
        crossings.len() >= 3,
        "too few crossings: {}",
        crossings.len()
    );
    (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
}

#[test]
fn free_oscillation_has_spring_periods() {
    let mut params = paper_params();
    params.rest_pose = [0.1, -0.2, 0.05];
    let x0 = [0.1 + 0.01, 0.0, -0.2 - 0.02, 0.0, 0.05 + 0.03, 0.0];
    let mut plant = Plant::new(params, x0).unwrap();
    let period_s = 1e-4;
    let n = 20_000; // 2 s
    let mut t = Vec::with_capacity(n);
    let mut dx = Vec::with_capacity(n);
    let mut dy = Vec::with_capacity(n);
    let mut dphi = Vec::with_capacity(n);
    for _ in 0..n {
        let r = plant.step(cmd([0.0; 4]), period_s, 2);
        t.push(r.time_s);
        dx.push(r.state[IX] - 0.1);
        dy.push(r.state[IY] + 0.2);
        dphi.push(r.state[IPHI] - 0.05);
    }
    let expected = [
        TAU * (params.mass_kg / params.stiffness[0]).sqrt(),
        TAU * (params.mass_kg / params.stiffness[1]).sqrt(),
        TAU * (params.inertia_kg_m2 / params.stiffness[2]).sqrt(),
    ];
    let measured = [
        mean_period(&t, &dx),
        mean_period(&t, &dy),
        mean_period(&t, &dphi),
    ];
    for (m, e) in measured.iter().zip(expected.iter()) {
        assert!((m - e).abs() / e < 1e-4, "period {m} s, expected {e} s");
    }
    // Amplitude is kept (no numerical damping to speak of).
    let amp = dx.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!((amp - 0.01).abs() < 1e-6);
}

/// Fingertip forces that hold the antipodal object at `pose`: equal shares of the spring force,
/// a squeeze along the contact line and a couple perpendicular to it for the spring torque.
fn holding_command(params: &PlantParams, pose: [f64; 3], squeeze_n: f64) -> Forces {
    let [kx, ky, kphi] = params.stiffness;
    let f = [
        kx * (pose[0] - params.rest_pose[0]),
        ky * (pose[1] - params.rest_pose[1]),
    ];
    let tau = kphi * (pose[2] - params.rest_pose[2]);
    let p = contact_points_base(params, pose[2]);
    let n = normals_base(params, pose[2]);
    let d = [p[0][0] - p[1][0], p[0][1] - p[1][1]];
    let len = d[0].hypot(d[1]);
    let v = tangent_of([d[0] / len, d[1] / len]);
    let w = tau / len;
    cmd([
        0.5 * f[0] + squeeze_n * n[0][0] + w * v[0],
        0.5 * f[1] + squeeze_n * n[0][1] + w * v[1],
        0.5 * f[0] + squeeze_n * n[1][0] - w * v[0],
        0.5 * f[1] + squeeze_n * n[1][1] - w * v[1],
    ])
}

#[test]
fn spring_force_holds_pose() {
    let params = antipodal_params();
    for pose in [
        [0.3345, 0.4456, 0.0],
        [0.3345, 0.4456, 0.2],
        [-0.1, 0.05, -0.4],
    ] {
        let command = holding_command(&params, pose, 10.0);
        let x0 = [pose[0], 0.0, pose[1], 0.0, pose[2], 0.0];
        // The command is feasible: both contacts push inside their cones.
        let e = evaluate(&params, &x0, &command);
        for flags in e.flags.iter().take(2) {
            assert!(flags.touching && !flags.slipping && !flags.saturated);
        }
        for (a, c) in e.applied_n.iter().zip(command.iter()) {
            assert_eq!(a, c);
        }
        for d in e.derivative {
            assert!(d.abs() < 1e-12, "derivative {:?}", e.derivative);
        }
        let mut plant = Plant::new(params, x0).unwrap();
        for _ in 0..1000 {
            let r = plant.step(command, 1e-3, 4);
            assert_eq!(r.touching, two(true, true));
        }
        let s = plant.state();
        for (a, b) in s.iter().zip(x0.iter()) {
            assert!((a - b).abs() < 1e-9, "drifted from {x0:?} to {s:?}");
        }
        assert_eq!(plant.counters().total_contact_losses(), 0);
        assert_eq!(plant.counters().total_slip_events(), 0);
    }
}

#[test]
fn contact_pulling_gives_no_force() {
    let out = apply_contact([-1.0, 0.2], [1.0, 0.0], 0.5, None);
    assert_eq!(out.force_n, [0.0, 0.0]);
    assert!(!out.flags.touching);
    assert!(!out.flags.slipping);
    // Purely tangential (f_n = 0) also loses contact.
    let out = apply_contact([0.0, 1.0], [1.0, 0.0], 0.5, None);
    assert_eq!(out.force_n, [0.0, 0.0]);
    assert!(!out.flags.touching);
}

#[test]
fn contact_outside_cone_clamps_to_mu_fn() {
    let normal = [0.0, 1.0]; // tangent (-1, 0)
    let out = apply_contact([3.0, 2.0], normal, 0.5, None);
    assert!(out.flags.touching && out.flags.slipping && !out.flags.saturated);
    // f_n = 2, f_t = -3 -> clamped to -1: force (1, 2).
    assert!((out.force_n[0] - 1.0).abs() < 1e-15);
    assert!((out.force_n[1] - 2.0).abs() < 1e-15);
    let out = apply_contact([-3.0, 2.0], normal, 0.5, None);
    assert!((out.force_n[0] + 1.0).abs() < 1e-15);
    // Frictionless contact transmits only the normal part.
    let out = apply_contact([0.3, 2.0], normal, 0.0, None);
    assert!(out.flags.slipping);
    assert_eq!(out.force_n, [0.0, 2.0]);
}

#[test]
fn contact_inside_cone_passes_through() {
    let n = rotate([1.0, 0.0], 0.7);
    let t = tangent_of(n);
    let cmd = [2.0 * n[0] + 0.9 * t[0], 2.0 * n[1] + 0.9 * t[1]];
    let out = apply_contact(cmd, n, 0.5, None);
    assert!(out.flags.touching && !out.flags.slipping && !out.flags.saturated);
    assert_eq!(out.force_n, cmd);
    // On the cone boundary: still no slip.
    let edge = [2.0 * n[0] + 1.0 * t[0], 2.0 * n[1] + 1.0 * t[1]];
    let out = apply_contact(edge, n, 0.5 + 1e-12, None);
    assert!(!out.flags.slipping);
}

#[test]
fn contact_actuator_limit_scales_magnitude() {
    let out = apply_contact([6.0, 8.0], [0.0, 1.0], 1.0, Some(5.0));
    assert!(out.flags.saturated && out.flags.touching && !out.flags.slipping);
    assert!((out.force_n[0] - 3.0).abs() < 1e-12);
    assert!((out.force_n[1] - 4.0).abs() < 1e-12);
    let out = apply_contact([0.6, 0.8], [0.0, 1.0], 1.0, Some(5.0));
    assert!(!out.flags.saturated);
    assert_eq!(out.force_n, [0.6, 0.8]);
}

#[test]
fn contact_non_finite_command_transmits_nothing() {
    let out = apply_contact([f64::NAN, 1.0], [0.0, 1.0], 0.5, None);
    assert_eq!(out.force_n, [0.0, 0.0]);
    assert!(!out.flags.touching);
}

#[test]
fn plant_counts_losses_slips_and_saturations() {
    let mut params = antipodal_params();
    params.actuator_limit_n = Some(4.0);
    let x0 = [0.0; 6];
    let mut plant = Plant::new(params, x0).unwrap();
    // Finger 1 pushes inside its cone, finger 2 pulls: one loss, on the transition only.
    for _ in 0..3 {
        let r = plant.step(cmd([1.0, 0.1, 1.0, 0.0]), 1e-3, 5);
        assert_eq!(r.touching, two(true, false));
        assert_eq!(r.applied_n[2..], [0.0; FORCE_LEN - 2]);
    }
    assert_eq!(plant.counters().contact_losses, [0, 1, 0, 0, 0, 0]);
    // Finger 2 pushes again: contact re-established; then pulls again: a second loss.
    let r = plant.step(cmd([1.0, 0.0, -1.0, 0.0]), 1e-3, 5);
    assert_eq!(r.touching, two(true, true));
    let r = plant.step(cmd([1.0, 0.0, 1.0, 0.0]), 1e-3, 5);
    assert_eq!(r.touching, two(true, false));
    assert_eq!(r.counters.contact_losses, [0, 2, 0, 0, 0, 0]);
    // Finger 1 outside its cone for three periods of five sub-steps: three slip events.
    for _ in 0..3 {
        let r = plant.step(cmd([1.0, 2.0, -1.0, 0.0]), 1e-3, 5);
        assert_eq!(r.slipping, two(true, false));
    }
    assert_eq!(plant.counters().slip_events, [3, 0, 0, 0, 0, 0]);
    // Finger 2 above the actuator limit for two periods: two saturations.
    for _ in 0..2 {
        let r = plant.step(cmd([1.0, 0.0, -10.0, 0.0]), 1e-3, 5);
        assert_eq!(r.saturated, two(false, true));
        assert!((r.applied_n[2] + 4.0).abs() < 1e-12);
    }
    assert_eq!(plant.counters().saturations, [0, 2, 0, 0, 0, 0]);
}

#[test]
fn normals_rotate_with_the_object() {
    let params = antipodal_params();
    // Turned by 90 degrees, finger 1's inward normal points along +y in the base frame.
    let state = [0.0, 0.0, 0.0, 0.0, PI / 2.0, 0.0];
    let e = evaluate(&params, &state, &cmd([1.0, -0.01, 0.0, -1.0]));
    assert!(
        !e.flags[0].touching,
        "a +x push is (almost) tangential after the turn"
    );
    assert!(e.flags[1].touching);
    let e = evaluate(&params, &state, &cmd([0.0, 1.0, 0.0, -1.0]));
    assert!(e.flags[0].touching && !e.flags[0].slipping);
}

#[test]
fn torque_sign_positive_for_y_force_at_positive_x() {
    let params = PlantParams {
        contacts_m: padded([[0.05, 0.0], [-0.05, 0.0]]),
        normals: padded([[0.0, 1.0], [0.0, 1.0]]),
        ..paper_params()
    };
    let s = [0.0; 6];
    let d = rigid_body_derivative(&params, &s, &cmd([0.0, 1.0, 0.0, 0.0]));
    assert!((d[IOMEGA] - 0.05 / params.inertia_kg_m2).abs() < 1e-9);
    assert!((d[IVY] - 1.0 / params.mass_kg).abs() < 1e-12);
    assert_eq!(d[IVX], 0.0);
    // A +x force at a contact at +y turns the object clockwise (tau = x fy - y fx).
    let up = PlantParams {
        contacts_m: padded([[0.0, 0.05], [0.0, -0.05]]),
        ..params
    };
    let d = rigid_body_derivative(&up, &s, &cmd([1.0, 0.0, 0.0, 0.0]));
    assert!(d[IOMEGA] < 0.0);
    // Through the contact model and the integrator: the object starts turning counter-clockwise.
    let mut plant = Plant::new(params, s).unwrap();
    let r = plant.step(cmd([0.0, 1.0, 0.0, 0.0]), 1e-3, 4);
    assert!(r.state[IOMEGA] > 0.0 && r.state[IPHI] > 0.0);
    let expected = 0.05 / params.inertia_kg_m2 * 1e-3;
    assert!((r.state[IOMEGA] - expected).abs() < 1e-3 * expected);
}

#[test]
fn invalid_parameters_are_typed_errors() {
    let good = paper_params();
    let x0 = [0.0; 6];
    let bad_mass = PlantParams {
        mass_kg: 0.0,
        ..good
    };
    assert_eq!(
        Plant::new(bad_mass, x0).unwrap_err(),
        PlantError::InvalidMass(0.0)
    );
    let bad_normal = PlantParams {
        normals: padded([[0.0, 1.0], [0.5, 0.5]]),
        ..good
    };
    assert!(matches!(
        Plant::new(bad_normal, x0),
        Err(PlantError::InvalidNormal { contact: 1, .. })
    ));
    let bad_mu = PlantParams { mu: -0.1, ..good };
    assert!(matches!(
        bad_mu.validate(),
        Err(PlantError::InvalidFriction(_))
    ));
    let bad_limit = PlantParams {
        actuator_limit_n: Some(0.0),
        ..good
    };
    assert!(bad_limit.validate().is_err());
    let mut bad_state = x0;
    bad_state[IVX] = f64::INFINITY;
    assert!(matches!(
        Plant::new(good, bad_state),
        Err(PlantError::InvalidState { index: 1, .. })
    ));
    // Almost-unit normals are accepted and normalised.
    let almost = PlantParams {
        normals: padded([[0.0, -1.0005], [0.0, 1.0]]),
        ..good
    };
    let plant = Plant::new(almost, x0).unwrap();
    assert!((plant.params().normals[0][1] + 1.0).abs() < 1e-15);
}

#[test]
fn degenerate_step_arguments_do_not_advance() {
    let mut plant = Plant::new(antipodal_params(), [0.01, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    let before = plant.state();
    let r = plant.step(cmd([1.0, 0.0, -1.0, 0.0]), f64::NAN, 4);
    assert_eq!(r.state, before);
    assert_eq!(r.time_s, 0.0);
    assert_eq!(r.applied_n, cmd([1.0, 0.0, -1.0, 0.0]));
    // Zero sub-steps count as one.
    let r = plant.step(cmd([0.0; 4]), 1e-3, 0);
    assert!(r.time_s > 0.0);
    assert!(r.state[IX] < before[IX]);
}

#[test]
fn sensor_noise_is_deterministic_for_a_seed() {
    let model = SensorModel {
        noise_std: [1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2],
        quantum: [0.0; 6],
    };
    let truth = [0.3, 0.0, 0.4, 0.0, 0.01, 0.0];
    let mut a = Sensor::new(model, 42).unwrap();
    let mut b = Sensor::new(model, 42).unwrap();
    let mut c = Sensor::new(model, 43).unwrap();
    let mut any_difference = false;
    for _ in 0..100 {
        let ma = a.measure(&truth);
        let mb = b.measure(&truth);
        let mc = c.measure(&truth);
        assert_eq!(ma.map(f64::to_bits), mb.map(f64::to_bits));
        any_difference |= ma != mc;
        assert!(ma != truth);
    }
    assert!(any_difference, "different seeds give different noise");
    // Known first draws pin the generator down across platforms and refactorings.
    let mut rng = Rng::new(0);
    assert_eq!(rng.next_u64(), 0xE220_A839_7B1D_CDAF);
}

#[test]
fn sensor_noise_statistics() {
    let mut rng = Rng::new(7);
    let n = 200_000;
    let mut sum = 0.0;
    let mut sum_sq = 0.0;
    for _ in 0..n {
        let z = rng.standard_normal();
        assert!(z.is_finite());
        sum += z;
        sum_sq += z * z;
    }
    let mean = sum / f64::from(n);
    let var = sum_sq / f64::from(n) - mean * mean;
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.02, "variance {var}");
    for _ in 0..1000 {
        let u = rng.next_f64();
        assert!((0.0..1.0).contains(&u));
    }
}

#[test]
fn sensor_exact_and_quantised() {
    let truth = [0.123_456_789, -1.5, 3.0e-7, 2.0, -0.25, 1e10];
    let mut exact = Sensor::new(SensorModel::EXACT, 1).unwrap();
    assert_eq!(exact.measure(&truth), truth);
    let q = SensorModel {
        noise_std: [0.0; 6],
        quantum: [1e-3, 0.0, 1e-6, 0.5, 0.1, 0.0],
    };
    let m = q.measure(&truth, &mut Rng::new(1));
    assert!((m[0] - 0.123).abs() < 1e-12);
    assert_eq!(m[1], -1.5);
    assert!(m[2].abs() < 1e-18);
    assert_eq!(m[3], 2.0);
    assert!((m[4] + 0.2).abs() < 1e-12 || (m[4] + 0.3).abs() < 1e-12);
    assert_eq!(m[5], 1e10);
    let bad = SensorModel {
        noise_std: [0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        quantum: [0.0; 6],
    };
    assert!(matches!(
        Sensor::new(bad, 0),
        Err(SensorError::InvalidNoise { index: 1, .. })
    ));
}
