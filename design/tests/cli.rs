//! The JSON contracts (lqr, minmax, grip) and the gains command, through the real
//! `grasp-design` binary.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::io::Write;
use std::process::{Command, Output, Stdio};

use serde_json::Value;

fn run(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_grasp-design"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn lqr_contract_gives_k_s_poles() {
    let out = run(
        &["lqr"],
        r#"{"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]]}"#,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["k", "poles", "s"]);
    // Double integrator, Q = I, R = 1: K = [1, sqrt(3)] (closed form).
    assert!((v["k"][0][0].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!((v["k"][0][1].as_f64().unwrap() - 3f64.sqrt()).abs() < 1e-9);
    assert_eq!(v["poles"].as_array().unwrap().len(), 2);
    for p in v["poles"].as_array().unwrap() {
        assert!(p[0].as_f64().unwrap() < 0.0);
    }
}

#[test]
fn lqr_refusal_is_exit_2_with_one_line() {
    let out = run(
        &["lqr"],
        r#"{"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[-1]]}"#,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains('r'), "{err}");
}

#[test]
fn minmax_contract_line_by_line() {
    let input = concat!(
        r#"{"r1":[0.1,0],"r2":[-0.1,0],"n1":[0,1],"n2":[0,3],"f1":[1,1],"f2":[0,1]}"#,
        "\n",
        "{oops\n",
        r#"{"r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[0,1],"f1":[1,0],"f2":[1,0]}"#,
        "\n",
        r#"{"r1":[0.05,0],"r2":[-0.05,0],"n1":[0,1],"n2":[0,1],"f1":[0,-1],"f2":[0,1]}"#,
        "\n"
    );
    let out = run(&["minmax"], input);
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["status"], "optimal");
    assert!((lines[0]["k"].as_f64().unwrap() + 0.5).abs() < 1e-12);
    let t = lines[0]["theta_deg"].as_f64().unwrap();
    assert!((t - 26.565051177077994).abs() < 1e-9);
    assert!((lines[0]["theta1_deg"].as_f64().unwrap() - t).abs() < 1e-9);
    assert!(lines[1]["error"].is_string());
    assert_eq!(lines[2]["status"], "unbounded");
    assert!(lines[2]["k"].is_null());
    assert_eq!(lines[3]["status"], "infeasible");
}

#[test]
fn gains_json_matches_the_notes_reference() {
    let path = root().join("scenarios/paper.toml");
    let out = run(&["gains", path.to_str().unwrap()], "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["k"][0][0].as_f64().unwrap() - 0.75862).abs() < 1e-5);
    assert!((v["k"][2][1].as_f64().unwrap() - 0.95905).abs() < 1e-5);
    assert_eq!(v["design"], "continuous");
}

/// `gains --out` writes the gains file rt-loop runs on: the verified gain of the JSON output, the
/// poles, and the scenario's design digest, which `grasp_config::gains::resolve` accepts for the
/// scenario and refuses for a changed one.
#[test]
fn gains_out_writes_a_gains_file_that_resolves_for_its_scenario_only() {
    let dir = std::env::temp_dir().join(format!("grasp-design-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = root().join("scenarios/paper.toml");
    let file = dir.join("paper.gains.json");
    let out = run(
        &[
            "gains",
            path.to_str().unwrap(),
            "--out",
            file.to_str().unwrap(),
        ],
        "",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty());
    let json = run(&["gains", path.to_str().unwrap()], "");
    let v: Value = serde_json::from_slice(&json.stdout).unwrap();
    let g: grasp_config::GainsFile =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    for (i, row) in g.gain.iter().enumerate() {
        for (j, k) in row.iter().enumerate() {
            assert_eq!(*k, v["k"][i][j].as_f64().unwrap());
        }
    }
    assert_eq!(g.design_digest, v["design_digest"]);
    assert_eq!(g.poles.len(), 6);
    assert!(g.poles.iter().all(|p| p[0] < 0.0));
    assert!(g.residual < 1e-10);
    let s = grasp_config::Scenario::load(&path).unwrap();
    let none: &[grasp_core::gains::GainTable] = &[];
    let (gain, _) = grasp_config::gains::resolve(&s, &path, Some(&file), none).unwrap();
    assert_eq!(gain.to_vec(), g.gain);
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("[15.0, 12.0, 0.3881]", "[15.0, 12.0, 0.4]");
    let changed = grasp_config::Scenario::parse(&text).unwrap();
    assert!(grasp_config::gains::resolve(&changed, &path, Some(&file), none).is_err());
    // --out and --rust exclude each other; --out needs a value.
    let both = run(
        &[
            "gains",
            path.to_str().unwrap(),
            "--rust",
            "--out",
            file.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(both.status.code(), Some(2));
    let bare = run(&["gains", path.to_str().unwrap(), "--out"], "");
    assert_eq!(bare.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bare.stderr).contains("--out needs a file name"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gains_on_a_bad_file_names_the_field() {
    let dir = std::env::temp_dir().join(format!("grasp-design-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/paper.toml"))
        .unwrap()
        .replace("inertia_kg_m2 = 1.3202e-3", "inertia_kg_m2 = 0.0");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let out = run(&["gains", bad.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("object.inertia_kg_m2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn json_lines(out: &Output) -> Vec<Value> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn grip_contract_line_by_line() {
    let antipodal = r#""r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[0,1],"f1":[1,0],"f2":[1,0]"#;
    let limits = r#""mu":0.5,"margin_deg":2,"max_force_n":20"#;
    let input = [
        format!(r#"{{{antipodal},{limits},"policy":"least-squeeze"}}"#),
        "{oops".to_string(),
        format!(r#"{{{antipodal},{limits},"policy":"min-max"}}"#),
        format!(r#"{{{antipodal},"mu":0.5,"margin_deg":2,"policy":"none"}}"#),
        String::new(),
        format!(r#"{{{antipodal},"mu":0.5,"margin_deg":2,"max_force_n":-1e400,"policy":"none"}}"#),
        format!(r#"{{{antipodal},{limits},"policy":"max-min"}}"#),
        format!(r#"{{{antipodal},"mu":0,"margin_deg":2,"max_force_n":20,"policy":"none"}}"#),
        // 15 N tangential needs 30 N of squeeze at mu = 0.5: over the 20 N limit.
        format!(
            r#"{{"r1":[0,0.05],"r2":[0,-0.05],"n1":[0,-1],"n2":[0,1],"f1":[15,0],"f2":[15,0],{limits},"policy":"least-squeeze"}}"#
        ),
        format!(
            r#"{{"r1":[0.05,0],"r2":[-0.05,0],"n1":[0,1],"n2":[0,1],"f1":[0,-1],"f2":[0,1],{limits},"policy":"paper-rule"}}"#
        ),
    ]
    .join("\n");
    let lines = json_lines(&run(&["grip"], &input));
    assert_eq!(lines.len(), 9, "{lines:?}");
    let keys: Vec<&String> = lines[0].as_object().unwrap().keys().collect();
    assert_eq!(
        keys,
        [
            "force_limited",
            "k",
            "source",
            "status",
            "theta1_deg",
            "theta2_deg"
        ]
    );
    let alpha = 0.5f64.atan() - 2f64.to_radians();
    assert!((lines[0]["k"].as_f64().unwrap() + 1.0 / alpha.tan()).abs() < 1e-12);
    assert!((lines[0]["theta2_deg"].as_f64().unwrap() - alpha.to_degrees()).abs() < 1e-9);
    assert_eq!(lines[0]["source"], "least_squeeze");
    assert_eq!(lines[0]["status"], "held");
    assert_eq!(lines[0]["force_limited"], false);
    assert!(lines[1]["error"]
        .as_str()
        .unwrap()
        .starts_with("invalid input"));
    assert_eq!(lines[2]["k"], -20.0);
    assert_eq!(lines[2]["source"], "limit");
    assert_eq!(lines[2]["force_limited"], true);
    assert_eq!(lines[3]["error"], "max_force_n: missing");
    let e = lines[4]["error"].as_str().unwrap();
    assert!(e.starts_with("max_force_n: not a finite number"), "{e}");
    let e = lines[5]["error"].as_str().unwrap();
    assert!(e.starts_with("policy: unknown policy 'max-min'"), "{e}");
    assert_eq!(
        lines[6]["error"],
        "mu: must be a finite number greater than zero"
    );
    assert_eq!(lines[7]["source"], "best_effort");
    assert_eq!(lines[7]["status"], "slip_risk");
    assert_eq!(lines[7]["k"], -20.0);
    assert_eq!(lines[7]["force_limited"], true);
    // No k makes both push: the paper rule takes a crossing all the same, where finger 1 pulls.
    assert_eq!(lines[8]["source"], "crossing");
    assert_eq!(lines[8]["status"], "pulling");
}

/// Random grasps and limits, as JSON lines for `grip` with `policy`, and the same geometry for
/// `minmax`.
fn random_problems(count: usize, seed: u64, policy: &str) -> (Vec<Value>, String, String) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut problems = Vec::new();
    let (mut grip, mut minmax) = (String::new(), String::new());
    for _ in 0..count {
        let mut v = || [rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2)];
        let (r1, r2) = (v(), v());
        let mut unit = || {
            let a: f64 = rng.gen_range(-3.2..3.2);
            [a.cos(), a.sin()]
        };
        let (n1, n2) = (unit(), unit());
        let mut force = || [rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0)];
        let (f1, f2) = (force(), force());
        let geometry =
            serde_json::json!({"r1": r1, "r2": r2, "n1": n1, "n2": n2, "f1": f1, "f2": f2});
        let mut p = geometry.clone();
        p["mu"] = rng.gen_range(0.2..1.5).into();
        p["margin_deg"] = rng.gen_range(0.5..10.0).into();
        p["max_force_n"] = rng.gen_range(2.0..50.0).into();
        p["policy"] = policy.into();
        grip.push_str(&format!("{p}\n"));
        minmax.push_str(&format!("{geometry}\n"));
        problems.push(p);
    }
    (problems, grip, minmax)
}

fn vec2(v: &Value) -> [f64; 2] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]
}

/// Each finger's (normal component, friction angle in degrees) at k, from the raw vectors.
fn at(p: &Value, k: f64) -> [(f64, f64); 2] {
    let (r1, r2) = (vec2(&p["r1"]), vec2(&p["r2"]));
    let d = [r1[0] - r2[0], r1[1] - r2[1]];
    let l = d[0].hypot(d[1]);
    let u = [d[0] / l, d[1] / l];
    let dirs = [u, [-u[0], -u[1]]];
    let name = [("n1", "f1"), ("n2", "f2")];
    std::array::from_fn(|i| {
        let (n, f) = (vec2(&p[name[i].0]), vec2(&p[name[i].1]));
        let pk = [f[0] + k * dirs[i][0], f[1] + k * dirs[i][1]];
        let nl = n[0].hypot(n[1]);
        let normal = (n[0] * pk[0] + n[1] * pk[1]) / nl;
        let tangential = (n[0] * pk[1] - n[1] * pk[0]) / nl;
        (normal, tangential.abs().atan2(normal).to_degrees())
    })
}

#[test]
fn grip_min_max_agrees_with_the_minmax_command() {
    let (problems, grip, minmax) = random_problems(400, 11, "min-max");
    let (g, m) = (
        json_lines(&run(&["grip"], &grip)),
        json_lines(&run(&["minmax"], &minmax)),
    );
    assert_eq!((g.len(), m.len()), (400, 400));
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for ((p, g), m) in problems.iter().zip(&g).zip(&m) {
        let max = p["max_force_n"].as_f64().unwrap();
        let status = m["status"].as_str().unwrap_or("error");
        let k = g["k"].as_f64();
        match status {
            "optimal" => {
                let km = m["k"].as_f64().unwrap();
                assert_eq!(g["source"], "crossing", "{p} {g} {m}");
                if km.abs() <= max {
                    // The same k and angles as the minmax command, to the bit.
                    assert_eq!(k, Some(km), "{p} {g} {m}");
                    assert_eq!(g["theta1_deg"], m["theta1_deg"], "{p}");
                    assert_eq!(g["theta2_deg"], m["theta2_deg"], "{p}");
                    assert_eq!(g["force_limited"], false);
                    *seen.entry("optimal".into()).or_default() += 1;
                } else {
                    assert_eq!(k, Some(max.copysign(km)), "{p} {g} {m}");
                    assert_eq!(g["force_limited"], true);
                    *seen.entry("optimal beyond the limit".into()).or_default() += 1;
                }
            }
            "unbounded" => {
                // k at the limit, and there the angles are no better than the limit's; both
                // fingers push there unless the pushing interval lies beyond the limit.
                assert_eq!(g["source"], "limit", "{p} {g} {m}");
                assert_eq!(k.map(f64::abs), Some(max), "{p} {g}");
                assert_eq!(g["force_limited"], true);
                let worst = g["theta1_deg"]
                    .as_f64()
                    .unwrap()
                    .max(g["theta2_deg"].as_f64().unwrap());
                assert!(
                    worst >= m["theta_deg"].as_f64().unwrap() - 1e-9,
                    "{p} {g} {m}"
                );
                let [a, b] = at(p, k.unwrap());
                let pushing = a.0 > 0.0 && b.0 > 0.0;
                assert_eq!(pushing, g["status"] != "pulling", "{p} {g}");
                let kind = if pushing {
                    "unbounded"
                } else {
                    "unbounded, pulling at the limit"
                };
                *seen.entry(kind.into()).or_default() += 1;
            }
            "infeasible" => {
                assert_eq!(g["source"], "infeasible", "{p} {g}");
                assert_eq!(k, Some(0.0));
                assert_eq!(g["status"], "pulling");
                *seen.entry("infeasible".into()).or_default() += 1;
            }
            _ => {
                assert_eq!(g["error"], m["error"], "{p}");
                *seen.entry("error".into()).or_default() += 1;
            }
        }
    }
    println!("{seen:?}");
    for kind in [
        "optimal",
        "optimal beyond the limit",
        "unbounded",
        "infeasible",
    ] {
        assert!(seen.get(kind).is_some_and(|n| *n >= 5), "{kind}: {seen:?}");
    }
}

#[test]
fn grip_least_squeeze_against_a_brute_force() {
    let (problems, grip, _) = random_problems(400, 12, "least-squeeze");
    let g = json_lines(&run(&["grip"], &grip));
    assert_eq!(g.len(), 400);
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for (p, g) in problems.iter().zip(&g) {
        let (mu, margin, max) = (
            p["mu"].as_f64().unwrap(),
            p["margin_deg"].as_f64().unwrap(),
            p["max_force_n"].as_f64().unwrap(),
        );
        let alpha = mu.atan().to_degrees() - margin;
        // A k grid over the limit: 8001 even points and +-10^(e/100) from 1e-6 N.
        let mut grid: Vec<f64> = (-4000..=4000)
            .map(|i| max * f64::from(i) / 4000.0)
            .collect();
        for e in -600..=200 {
            let m = 10f64.powf(f64::from(e) / 100.0);
            grid.extend([m, -m]);
        }
        let admissible = |k: f64, slack: f64| {
            k.abs() <= max
                && at(p, k)
                    .iter()
                    .all(|(normal, angle)| *normal > 0.0 && *angle <= alpha + slack)
        };
        let source = g["source"].as_str().unwrap_or("error");
        *seen.entry(source.into()).or_default() += 1;
        if source == "error" {
            assert!(
                g["error"].as_str().unwrap().contains("r1 and r2"),
                "{p} {g}"
            );
            continue;
        }
        let k = g["k"].as_f64().unwrap();
        match source {
            "least_squeeze" => {
                assert!(admissible(k, 1e-7), "{p} {g}");
                assert_eq!(g["status"], "held");
                for &x in &grid {
                    if admissible(x, -1e-7) {
                        assert!(k.abs() <= x.abs() * (1.0 + 1e-12), "{p} {g}: {x}");
                    }
                }
            }
            "best_effort" => {
                assert!(grid.iter().all(|&x| !admissible(x, -1e-7)), "{p} {g}");
                assert!(k.abs() <= max);
            }
            "infeasible" => {
                assert_eq!(k, 0.0);
                let pushes = |x: f64| at(p, x).iter().all(|(n, _)| *n > 0.0);
                assert!(!grid.iter().any(|&x| pushes(x)), "{p} {g}");
            }
            other => panic!("least squeeze reported {other}: {p} {g}"),
        }
    }
    println!("{seen:?}");
    for kind in ["least_squeeze", "best_effort", "infeasible"] {
        assert!(seen.get(kind).is_some_and(|n| *n >= 20), "{kind}: {seen:?}");
    }
}

#[test]
fn forces_contract_line_by_line() {
    // Three fingers at 120 degrees on a disc, 1 N up; a bad line; a load above three times the
    // force limit on parallel normals; six fingers by min-max.
    let ring = |k: usize| {
        (0..k)
            .map(|i| {
                let a = i as f64 * 2.0 * std::f64::consts::PI / k as f64;
                format!(
                    r#"{{"r":[{},{}],"n":[{},{}]}}"#,
                    0.05 * a.cos(),
                    0.05 * a.sin(),
                    -a.cos(),
                    -a.sin()
                )
            })
            .collect::<Vec<_>>()
            .join(",")
    };
    let input = format!(
        "{}\n{}\n{}\n{}\n",
        format_args!(
            r#"{{"contacts":[{}],"wrench":[0,1,0],"objective":"least-force","mu":0.5,"margin_deg":2,"max_normal_n":10}}"#,
            ring(3)
        ),
        r#"{"contacts":[],"wrench":[0,1,0],"objective":"min-max","max_normal_n":10}"#,
        r#"{"contacts":[{"r":[-0.05,0],"n":[0,1]},{"r":[0,0],"n":[0,1]},{"r":[0.05,0],"n":[0,1]}],"wrench":[0,3.3,0],"objective":"min-max","max_normal_n":1}"#,
        format_args!(
            r#"{{"contacts":[{}],"wrench":[0.3,-0.2,0.01],"objective":"min-max","min_normal_n":0.5,"max_normal_n":10}}"#,
            ring(6)
        ),
    );
    let out = run(&["forces"], &input);
    assert!(out.status.success());
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["status"], "optimal", "{}", lines[0]);
    let forces = lines[0]["forces"].as_array().unwrap();
    assert_eq!(forces.len(), 3);
    let fy: f64 = forces.iter().map(|f| f[1].as_f64().unwrap()).sum();
    assert!((fy - 1.0).abs() < 1e-9);
    assert!(lines[0]["theta_max_deg"].as_f64().unwrap() <= 0.5f64.atan().to_degrees() - 2.0 + 1e-7);
    assert!(lines[1]["error"]
        .as_str()
        .unwrap()
        .starts_with("contacts: 0 contacts"));
    assert_eq!(lines[2]["status"], "infeasible");
    assert_eq!(lines[2]["reason"], "bounds");
    assert!(lines[2]["forces"].is_null());
    assert_eq!(lines[3]["status"], "optimal", "{}", lines[3]);
    assert_eq!(lines[3]["forces"].as_array().unwrap().len(), 6);
}
