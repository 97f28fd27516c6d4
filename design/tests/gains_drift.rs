//! The gain tables committed in grasp-core match what their scenario files give today.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use grasp_config::Scenario;
use grasp_design::gains;

#[test]
fn committed_gain_tables_match_their_scenarios() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut checked = 0;
    for entry in std::fs::read_dir(root.join("core/src/gains")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let scenario = Scenario::load(&root.join(format!("scenarios/{name}.toml"))).unwrap();
        let design = gains::design(&scenario).unwrap();
        let want = gains::rust_table(&scenario, &design.gain);
        let have = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            have, want,
            "core/src/gains/{name}.rs drifted from scenarios/{name}.toml: run scripts/regen-gains"
        );
        checked += 1;
    }
    assert!(checked >= 1);
}

#[test]
fn paper_gain_matches_the_notes_reference() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let s = Scenario::load(&root.join("scenarios/paper.toml")).unwrap();
    let d = gains::design(&s).unwrap();
    // NOTES.md, python-control 0.10 lqr(A, B, I6, I4).
    let want = [
        [0.75862, 0.14608, -0.03969, 0.57134, 0.19036, -0.80420],
        [1.04968, 0.16231, -0.85002, 0.55108, 0.63417, 0.42014],
        [0.27688, 0.95905, -0.70604, -0.24951, 0.19676, -0.02536],
        [1.04968, 0.16231, -0.85002, 0.55108, 0.63417, 0.42014],
    ];
    for (r, w) in d.gain.iter().zip(want) {
        for (a, b) in r.iter().zip(w) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
    assert!(d.solution.poles.iter().all(|p| p.re < 0.0));
}

#[test]
fn discrete_design_is_stable_and_tends_to_the_continuous_gain() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let base = std::fs::read_to_string(root.join("scenarios/paper.toml"))
        .unwrap()
        .replace("design = \"continuous\"", "design = \"discrete\"");
    let c = gains::design(&Scenario::load(&root.join("scenarios/paper.toml")).unwrap()).unwrap();
    let mut last = f64::INFINITY;
    for rate in ["1000.0", "10000.0", "100000.0"] {
        let text = base.replace("rate_hz = 1000.0", &format!("rate_hz = {rate}"));
        let s = Scenario::parse(&text).unwrap();
        let d = gains::design(&s).unwrap();
        assert!(d.solution.poles.iter().all(|p| p.norm() < 1.0));
        let diff = d
            .gain
            .iter()
            .flatten()
            .zip(c.gain.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // The ZOH discrete gain differs from the continuous one by O(T): about 0.15 at 1 kHz
        // (scipy.linalg.solve_discrete_are on the same discretisation agrees), 0.015 at 10 kHz.
        assert!(diff < last / 5.0, "rate {rate}: {diff} after {last}");
        last = diff;
    }
    assert!(last < 0.005, "{last}");
}
