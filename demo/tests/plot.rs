//! The figures: all twelve files are written from a synthetic trajectory and look like images;
//! a missing font is a typed error naming the path.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use grasp_demo::plot::{write_figures, write_figures_with_font, PlotError};
use grasp_records::{FingerRow, TrajectoryRow};
use std::path::{Path, PathBuf};

const STEMS: [&str; 6] = [
    "fig5_states",
    "fig6_equilibrating_forces",
    "fig7_total_forces",
    "fig8_internal_force",
    "fig9_friction_angles",
    "fig10_k",
];

/// A damped approach from 0 to `target`.
fn approach(target: f64, t: f64) -> f64 {
    let (a, w) = (2.5, 3.0);
    target * (1.0 - (-a * t).exp() * ((w * t).cos() + a / w * (w * t).sin()))
}

/// A run shaped like the paper's: the object is driven from the rest pose to
/// (0.3345, 0.4456, 0) in about 2 s.
fn synthetic(optimized: bool) -> Vec<TrajectoryRow> {
    let dt = 0.005;
    (0..600)
        .map(|i| {
            let t = f64::from(i) * dt;
            // Without optimization the lost contacts slow the approach down.
            let tl = if optimized { t } else { 0.8 * t };
            let x = approach(0.3345, tl);
            let y = approach(0.4456, tl);
            let phi = 0.05 * (-3.0 * t).exp() * (5.0 * t).sin();
            let vx = (approach(0.3345, tl + 1e-6) - x) / 1e-6;
            let vy = (approach(0.4456, tl + 1e-6) - y) / 1e-6;
            let omega = 0.05 * (-3.0 * t).exp() * (5.0 * (5.0 * t).cos() - 3.0 * (5.0 * t).sin());
            let decay = (-3.0 * t).exp();
            let eq = [
                2.5 + 3.0 * decay * (4.0 * t).cos(),
                2.7 + 2.0 * decay,
                2.5 - 1.5 * decay * (4.0 * t).sin(),
                2.7 + 2.0 * decay,
            ];
            let k = if optimized {
                -0.0074 - 0.2156 * (t / 0.1) * (1.0 - t / 0.1).exp()
            } else {
                0.0
            };
            // u12 along -y for contacts one above the other.
            let forces = [eq[0], eq[1] - k, eq[2], eq[3] + k];
            let before = [
                (43.0 + 80.0 * decay * (6.0 * t).cos()).clamp(0.0, 180.0),
                (43.0 + 60.0 * decay).clamp(0.0, 180.0),
            ];
            let mut after = [
                43.0 + 20.0 * decay * (6.0 * t).sin(),
                43.0 + 20.0 * decay * (6.0 * t).sin(),
            ];
            if i == 37 {
                after = [f64::NAN, f64::NAN]; // a zero force: angle undefined
            }
            let theta = if optimized { after } else { before };
            let f = if optimized { forces } else { eq };
            TrajectoryRow {
                t_s: t,
                x_m: x,
                vx_m_s: vx,
                y_m: y,
                vy_m_s: vy,
                phi_rad: phi,
                omega_rad_s: omega,
                f1x_n: f[0],
                f1y_n: f[1],
                f2x_n: f[2],
                f2y_n: f[3],
                fe1x_n: eq[0],
                fe1y_n: eq[1],
                fe2x_n: eq[2],
                fe2y_n: eq[3],
                k_n: k,
                theta1_before_deg: before[0],
                theta2_before_deg: before[1],
                theta1_deg: theta[0],
                theta2_deg: theta[1],
                touching1: theta[0].is_nan() || theta[0] < 90.0,
                touching2: theta[1] < 90.0,
                slipping1: theta[0] > 30.0 && theta[0] < 90.0,
                ..TrajectoryRow::default()
            }
        })
        .collect()
}

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("plot-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn check_files(dir: &Path, written: &[PathBuf]) {
    assert_eq!(written.len(), 12);
    for stem in STEMS {
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        assert!(written.contains(&png) && written.contains(&svg), "{stem}");
        let bytes = std::fs::read(&png).unwrap();
        assert!(
            bytes.len() > 10_000,
            "{} is only {} bytes",
            png.display(),
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("<svg"), "{}", svg.display());
        assert!(
            text.len() > 10_000,
            "{} is only {} bytes",
            svg.display(),
            text.len()
        );
        // The legend and axis texts made it into the file.
        assert!(text.contains("time [s]"), "{}", svg.display());
    }
}

#[test]
fn writes_all_twelve_figures() {
    let dir = out_dir("both-runs");
    let opt = synthetic(true);
    let unopt = synthetic(false);
    let written = write_figures(&dir, &opt, &unopt, "synthetic run").unwrap();
    check_files(&dir, &written);
    let fig9 = std::fs::read_to_string(dir.join("fig9_friction_angles.svg")).unwrap();
    assert!(fig9.contains("LQR alone"));
    assert!(fig9.contains("contact 1 lost"));
}

#[test]
fn a_three_finger_run_draws_every_finger() {
    let dir = out_dir("three-fingers");
    let three = |optimized: bool| -> Vec<TrajectoryRow> {
        synthetic(optimized)
            .into_iter()
            .enumerate()
            .map(|(i, mut r)| {
                let t = r.t_s;
                r.set_finger(
                    2,
                    Some(FingerRow {
                        force_n: [-0.5 * r.f1x_n, 2.0 + t],
                        equilibrating_n: [-0.5 * r.fe1x_n, 2.0],
                        theta_before_deg: 20.0,
                        theta_deg: 25.0 + t,
                        touching: i % 50 != 7,
                        slipping: false,
                        applied_n: [0.0, 2.0],
                    }),
                );
                r
            })
            .collect()
    };
    let (opt, unopt) = (three(true), three(false));
    assert_eq!(opt[0].n_fingers(), 3);
    let written = write_figures(&dir, &opt, &unopt, "three fingers").unwrap();
    check_files(&dir, &written);
    let text = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
    let fig7 = text("fig7_total_forces");
    assert!(fig7.contains("f3x [N]") && fig7.contains("f3y [N]"), "fig7");
    let fig9 = text("fig9_friction_angles");
    assert!(fig9.contains("θ3, with contact optimization"), "fig9");
    assert!(fig9.contains("contact 3 lost"), "fig9");
    // A two-finger run has no third finger anywhere.
    let two = out_dir("two-fingers-only");
    write_figures(&two, &synthetic(true), &synthetic(false), "two").unwrap();
    let fig7 = std::fs::read_to_string(two.join("fig7_total_forces.svg")).unwrap();
    assert!(fig7.contains("f2y [N]") && !fig7.contains("f3x"));
}

#[test]
fn writes_figures_without_the_unoptimized_run() {
    let dir = out_dir("optimized-only");
    let written = write_figures(&dir, &synthetic(true), &[], "optimized only").unwrap();
    check_files(&dir, &written);
    let fig9 = std::fs::read_to_string(dir.join("fig9_friction_angles.svg")).unwrap();
    assert!(fig9.contains("before optimization"));
}

#[test]
fn missing_font_is_a_typed_error_naming_the_path() {
    let dir = out_dir("no-font");
    let font = Path::new("/nonexistent/fonts/NoSuchFont.ttf");
    let err = write_figures_with_font(&dir, &synthetic(true), &[], "x", font).unwrap_err();
    match &err {
        PlotError::FontMissing { path, .. } => assert_eq!(path, font),
        other => panic!("unexpected error {other:?}"),
    }
    assert!(err
        .to_string()
        .contains("/nonexistent/fonts/NoSuchFont.ttf"));
    assert!(err.to_string().contains("fonts-dejavu-core"));
    assert!(!dir.exists(), "nothing is written without a font");
}

#[test]
fn a_file_that_is_not_a_font_is_rejected() {
    let dir = out_dir("bad-font");
    std::fs::create_dir_all(&dir).unwrap();
    let fake = dir.join("fake.ttf");
    std::fs::write(&fake, b"not a font").unwrap();
    let err = write_figures_with_font(&dir, &synthetic(true), &[], "x", &fake).unwrap_err();
    assert!(matches!(err, PlotError::FontInvalid { ref path } if *path == fake));
}

#[test]
fn empty_trajectory_is_an_error() {
    let dir = out_dir("empty");
    let err = write_figures(&dir, &[], &synthetic(false), "x").unwrap_err();
    assert!(matches!(err, PlotError::EmptyTrajectory));
}
