//! The two JSON contracts and the gains command, through the real `grasp-design` binary.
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
