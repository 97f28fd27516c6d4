//! The f32 controller (Cortex-M4F) and the f64 controller (host) agree to f32 precision over the
//! paper scenario: the closed loop runs in f64 on the linear model, and at every period both
//! controllers are fed the same state.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use grasp_core::controller::Controller;
use grasp_core::gains::PAPER;
use grasp_core::policy::{GripPolicy, KSource};

fn deriv(
    a: &[[f64; 6]; 6],
    b: &[[f64; 4]; 6],
    x: &[f64; 6],
    u: &[f64; 4],
    off: &[f64; 6],
) -> [f64; 6] {
    let mut d = [0.0; 6];
    for i in 0..6 {
        d[i] = (0..6).map(|j| a[i][j] * x[j]).sum::<f64>()
            + (0..4).map(|j| b[i][j] * u[j]).sum::<f64>()
            + off[i];
    }
    d
}

/// The worst relative force difference and the worst angle difference between the f32 and
/// f64 controllers over the paper run with `policy`, and how often each source occurred.
fn run(policy: GripPolicy) -> (f64, f64, [usize; 7]) {
    let model = PAPER.model::<f64>().unwrap();
    let (a, b) = model.state_matrices();
    let c64 = Controller::<f64>::with_policy(&PAPER, policy).unwrap();
    let c32 = Controller::<f32>::with_policy(&PAPER, policy).unwrap();
    let off = [0.0; 6];
    let dt = 1.0 / PAPER.rate_hz;
    let mut x = PAPER.initial_state;
    let mut worst_force = 0.0f64;
    let mut worst_angle = 0.0f64;
    let mut sources = [0usize; 7];
    for _ in 0..3000 {
        let o64 = c64.step(&x).unwrap();
        let o32 = c32.step(&x.map(|v| v as f32)).unwrap();
        let scale = o64.forces_n.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (p, q) in o64.forces_n.iter().zip(o32.forces_n) {
            worst_force = worst_force.max((p - f64::from(q)).abs() / scale);
        }
        for (p, q) in o64.theta_rad.iter().zip(o32.theta_rad) {
            worst_angle = worst_angle.max((p - f64::from(q)).abs());
        }
        assert_eq!(o64.source, o32.source);
        assert_eq!(o64.status, o32.status);
        sources[o64.source as usize] += 1;
        // RK4 on the linear model with the f64 command held over the period.
        let u = o64.forces_n;
        let k1 = deriv(&a, &b, &x, &u, &off);
        let x2: [f64; 6] = std::array::from_fn(|i| x[i] + 0.5 * dt * k1[i]);
        let k2 = deriv(&a, &b, &x2, &u, &off);
        let x3: [f64; 6] = std::array::from_fn(|i| x[i] + 0.5 * dt * k2[i]);
        let k3 = deriv(&a, &b, &x3, &u, &off);
        let x4: [f64; 6] = std::array::from_fn(|i| x[i] + dt * k3[i]);
        let k4 = deriv(&a, &b, &x4, &u, &off);
        x = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    // The run converged to the target (the linear model has no rotation effects).
    assert!((x[0] - PAPER.target[0]).abs() < 1e-4 && (x[2] - PAPER.target[2]).abs() < 1e-4);
    (worst_force, worst_angle, sources)
}

#[test]
fn f32_and_f64_agree_to_f32_precision_over_the_paper_run() {
    let (worst_force, worst_angle, _) = run(PAPER.policy);
    println!("worst relative force difference {worst_force:e}, worst angle difference {worst_angle:e} rad");
    // f32 has a 6e-8 unit roundoff; the step chains a few dozen operations.
    assert!(worst_force < 1e-5, "{worst_force:e}");
    assert!(worst_angle < 1e-5, "{worst_angle:e}");
}

/// The same with the default policy, the least squeeze: the squeeze, set where an angle meets
/// the margin, agrees to f32 precision too, and both precisions take the same branch at every
/// step. Most steps keep the margin; 14 steps of the transient (41 to 54 ms) cannot (the
/// min-max there lies inside the friction cone but above the margin angle) and fall back to the
/// min-max.
#[test]
fn f32_and_f64_least_squeeze_agree_over_the_paper_run() {
    let (worst_force, worst_angle, sources) = run(GripPolicy::LeastSqueeze);
    println!(
        "least squeeze: worst relative force difference {worst_force:e}, worst angle difference \
         {worst_angle:e} rad, sources {sources:?}"
    );
    let (least, best) = (
        sources[KSource::LeastSqueeze as usize],
        sources[KSource::BestEffort as usize],
    );
    assert_eq!(least + best, 3000, "{sources:?}");
    assert!(least > 2900 && best > 0, "{sources:?}");
    assert!(worst_force < 1e-5, "{worst_force:e}");
    assert!(worst_angle < 1e-5, "{worst_angle:e}");
}
