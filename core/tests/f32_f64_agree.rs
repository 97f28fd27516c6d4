//! The f32 controller (Cortex-M4F) and the f64 controller (host) agree to f32 precision over the
//! paper scenario: the closed loop runs in f64 on the linear model, and at every period both
//! controllers are fed the same state.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use grasp_core::controller::Controller;
use grasp_core::gains::PAPER;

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

#[test]
fn f32_and_f64_agree_to_f32_precision_over_the_paper_run() {
    let model = PAPER.model::<f64>().unwrap();
    let (a, b) = model.state_matrices();
    let c64 = Controller::<f64>::new(&PAPER).unwrap();
    let c32 = Controller::<f32>::new(&PAPER).unwrap();
    let off = [0.0; 6];
    let dt = 1.0 / PAPER.rate_hz;
    let mut x = PAPER.initial_state;
    let mut worst_force = 0.0f64;
    let mut worst_angle = 0.0f64;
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
    println!("worst relative force difference {worst_force:e}, worst angle difference {worst_angle:e} rad");
    // f32 has a 6e-8 unit roundoff; the step chains a few dozen operations.
    assert!(worst_force < 1e-5, "{worst_force:e}");
    assert!(worst_angle < 1e-5, "{worst_angle:e}");
    // The run converged to the target (the linear model has no rotation effects).
    assert!((x[0] - PAPER.target[0]).abs() < 1e-4 && (x[2] - PAPER.target[2]).abs() < 1e-4);
}
