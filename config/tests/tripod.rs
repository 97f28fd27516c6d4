//! The claim of scenarios/tripod.toml: no two of its fingers can hold the part at the target
//! within the force limit and the friction cones, and the three together can, with the margin.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use std::path::Path;

use grasp_config::Scenario;
use grasp_core::forces::{distribute, Contact, Infeasibility, NormalBounds, Objective, Verdict};

fn tripod() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/tripod.toml")).unwrap()
}

fn contact(s: &Scenario, i: usize) -> Contact<f64> {
    let c = &s.contacts[i];
    let len = c.normal[0].hypot(c.normal[1]);
    Contact {
        r: c.position_m,
        n: [c.normal[0] / len, c.normal[1] / len],
    }
}

/// The wrench the fingers must apply at the target: the springs' pull, `Ks (target - rest)`.
fn holding_wrench(s: &Scenario) -> [f64; 3] {
    let k = s.environment.stiffness;
    let r = s.environment.rest_pose;
    let t = s.run.target;
    [
        k[0] * (t[0] - r[0]),
        k[1] * (t[2] - r[1]),
        k[2] * (t[4] - r[2]),
    ]
}

#[test]
fn no_two_fingers_hold_the_part_within_the_limit_and_three_do() {
    let s = tripod();
    assert_eq!(s.fingers(), 3);
    let w = holding_wrench(&s);
    assert!((w[1] - 9.0).abs() < 1e-12, "{w:?}");
    let bounds = NormalBounds {
        min_normal: 0.0,
        max_normal: s.grip.max_force_n,
    };
    // Within the friction cone itself (no margin): what the part needs to be held at all.
    let cone = Objective::LeastForce {
        mu: s.friction.mu,
        margin_rad: 0.0,
    };
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let pair = [contact(&s, i), contact(&s, j)];
        let v = distribute(&pair, w, &cone, &bounds).unwrap();
        assert!(
            matches!(v, Verdict::Infeasible(_)),
            "fingers {i} and {j} hold the part alone: {v:?}"
        );
        // The min-max of the pair needs friction angles beyond the cone: it would slip.
        match distribute(&pair, w, &Objective::MinMax, &bounds).unwrap() {
            Verdict::Optimal(d) => assert!(
                d.theta_max_rad > s.friction.mu.atan(),
                "{i} {j}: {} deg",
                d.theta_max_rad.to_degrees()
            ),
            Verdict::Infeasible(why) => assert_eq!(why, Infeasibility::Bounds, "{i} {j}"),
        }
    }
    // All three, with the scenario's margin.
    let all = [contact(&s, 0), contact(&s, 1), contact(&s, 2)];
    let margin = Objective::LeastForce {
        mu: s.friction.mu,
        margin_rad: s.grip.margin_deg.to_radians(),
    };
    let Verdict::Optimal(d) = distribute(&all, w, &margin, &bounds).unwrap() else {
        panic!("three fingers cannot hold the part");
    };
    let alpha = s.friction.mu.atan() - s.grip.margin_deg.to_radians();
    let mut sum = [0.0, 0.0, 0.0];
    for (c, f) in all.iter().zip(d.forces) {
        let normal = c.n[0] * f[0] + c.n[1] * f[1];
        let tangential = -c.n[1] * f[0] + c.n[0] * f[1];
        assert!(normal > 0.0 && normal <= s.grip.max_force_n + 1e-9, "{f:?}");
        assert!(tangential.abs() <= alpha.tan() * normal + 1e-9, "{f:?}");
        sum[0] += f[0];
        sum[1] += f[1];
        sum[2] += c.r[0] * f[1] - c.r[1] * f[0];
    }
    for (a, b) in sum.iter().zip(w) {
        assert!((a - b).abs() < 1e-9, "{sum:?} vs {w:?}");
    }
    // The bottom finger pushes at its limit; the sides share the rest by friction.
    assert!(
        (d.forces[0][1] - s.grip.max_force_n).abs() < 1e-6,
        "{:?}",
        d.forces
    );
}

/// `grip.min_force_n`: refused with two contacts (k sets both normal forces), and refused when
/// negative, not finite, or not below `grip.max_force_n`; the tripod's own value reaches the
/// controller spec.
#[test]
fn the_least_finger_force_is_checked_and_reaches_the_spec() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let tripod_text = std::fs::read_to_string(root.join("tripod.toml")).unwrap();
    let paper_text = std::fs::read_to_string(root.join("paper.toml")).unwrap();
    let s = Scenario::parse(&tripod_text).unwrap();
    assert_eq!(s.grip.min_force_n, 0.5);
    assert_eq!(
        s.spec_k::<3, 6>([[0.0; 6]; 6]).unwrap().min_finger_force_n,
        0.5
    );
    for bad in ["-0.1", "6.0", "7.5", "nan", "inf"] {
        let text = tripod_text.replace("min_force_n = 0.5", &format!("min_force_n = {bad}"));
        let e = Scenario::parse(&text).unwrap_err().to_string();
        assert!(e.contains("grip.min_force_n"), "{bad}: {e}");
    }
    let text = paper_text.replace("[grip]", "[grip]\nmin_force_n = 0.5");
    let e = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        e.contains("grip.min_force_n") && e.contains("more than two"),
        "{e}"
    );
    // Absent: 0 (a finger may carry nothing).
    let text = tripod_text.replace("min_force_n = 0.5", "");
    assert_eq!(Scenario::parse(&text).unwrap().grip.min_force_n, 0.0);
}
