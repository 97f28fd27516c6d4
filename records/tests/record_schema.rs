//! The shape of the record files that a plant in another language writes (plant-mujoco):
//! pins `records/record-schema.json`, generated here from [`TrajectoryRow`] and
//! [`PlantSummary`], so that the Python writer checks its columns and keys against the Rust types
//! and the two cannot drift. After an intended change of a record type, rewrite it with
//!
//! ```text
//! GRASP_BLESS=1 cargo test -p grasp-records --test record_schema
//! ```

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use grasp_config::{TimeoutAction, TimingMode};
use grasp_ipc::WaitMode;
use grasp_records::{
    ControllerHealth, EventRecord, FaultCounts, FaultsRecord, PlantKind, PlantSummary, Quantiles,
    RefusedCommands, RtRecord, TrajectoryRow,
};
use serde_json::{json, Map, Value};

fn schema_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("record-schema.json")
}

/// The csv header of trajectory.csv, as the csv writer makes it from the field names.
fn trajectory_columns() -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(TrajectoryRow::default()).unwrap();
    let bytes = w.into_inner().unwrap();
    let text = String::from_utf8(bytes).unwrap();
    let header = text.lines().next().unwrap();
    header.split(',').map(str::to_owned).collect()
}

/// The columns whose cells are 0 or 1 (and empty for an absent finger).
fn bit_columns() -> Vec<String> {
    let mut c: Vec<String> = [
        "force_limited",
        "touching1",
        "touching2",
        "slipping1",
        "slipping2",
        "late",
    ]
    .map(String::from)
    .to_vec();
    for i in 3..=6 {
        c.push(format!("touching{i}"));
        c.push(format!("slipping{i}"));
    }
    c
}

/// The columns a two-finger row leaves empty: those of fingers 3 to 6.
fn optional_columns() -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(TrajectoryRow::default()).unwrap();
    let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let cells: Vec<&str> = lines.next().unwrap().split(',').collect();
    header
        .iter()
        .zip(cells)
        .filter(|(_, cell)| cell.is_empty())
        .map(|(name, _)| (*name).to_owned())
        .collect()
}

/// A plant summary with every optional value present (`some`) or absent.
fn plant_summary(some: bool) -> PlantSummary {
    let q = Quantiles {
        p50: 1.5,
        p99: 2.5,
        p999: 3.5,
        max: 4.5,
        samples: 7,
    };
    PlantSummary {
        scenario: "s".into(),
        mode: TimingMode::Lockstep,
        wait: WaitMode::BusyPoll,
        cycles: 1,
        late_commands: 1,
        command_timeouts: 1,
        stale_commands: 1,
        slip_events: 1,
        contact_losses: 1,
        saturations: 1,
        latency_us: q,
        deadline_misses: 1,
        faults: FaultsRecord {
            seed: 1,
            specs: vec!["drop:0.1".into()],
            injected: FaultCounts::default(),
            delay_skipped: 1,
        },
        refused_commands: RefusedCommands::default(),
        hold_commands: 1,
        heartbeat_holds: 1,
        ignored_heartbeats: 1,
        repeat_answers: 1,
        controller: ControllerHealth {
            losses: 1,
            returns: 1,
            recoveries: 1,
            max_recover_ms: 1.5,
        },
        send_errors: 1,
        events: vec![EventRecord {
            kind: "recovered".into(),
            t_ns: 1,
            seq: 1,
            span_ns: 1,
        }],
        events_total: 1,
        peak_rss_kb: some.then_some(1),
        on_command_timeout: TimeoutAction::Hold,
        command_timeout_periods: 1,
        wakeup_lateness_us: q,
        rt: RtRecord {
            memory_locked: true,
            pinned_cpu: some.then_some(1),
            fifo_priority: some.then_some(1),
        },
    }
}

/// The JSON type of a value: object (with its keys), array (with its items), or a leaf.
fn shape(v: &Value) -> Value {
    match v {
        Value::Object(m) => {
            let keys: Map<String, Value> = m.iter().map(|(k, v)| (k.clone(), shape(v))).collect();
            json!({"type": "object", "keys": keys})
        }
        Value::Array(a) => json!({"type": "array", "items": a.first().map_or(Value::Null, shape)}),
        Value::String(_) => json!("string"),
        Value::Number(n) if n.is_u64() || n.is_i64() => json!("integer"),
        Value::Number(_) => json!("number"),
        Value::Bool(_) => json!("boolean"),
        Value::Null => json!("null"),
    }
}

/// The two shapes merged: where a leaf is `null` in one, it is nullable.
fn merge(a: &Value, b: &Value) -> Value {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut out = Map::new();
            for (k, v) in x {
                let w = y.get(k).expect("same keys");
                out.insert(k.clone(), merge(v, w));
            }
            Value::Object(out)
        }
        (x, y) if x == y => x.clone(),
        (Value::String(t), Value::String(n)) if n == "null" => json!(format!("{t}|null")),
        (Value::String(n), Value::String(t)) if n == "null" => json!(format!("{t}|null")),
        (x, y) => panic!("shapes differ: {x} vs {y}"),
    }
}

fn names<T: serde::Serialize>(variants: &[T]) -> Value {
    Value::Array(
        variants
            .iter()
            .map(|v| serde_json::to_value(v).unwrap())
            .collect(),
    )
}

fn schema() -> Value {
    let with = shape(&serde_json::to_value(plant_summary(true)).unwrap());
    let without = shape(&serde_json::to_value(plant_summary(false)).unwrap());
    json!({
        "comment": "Generated by records/tests/record_schema.rs from grasp-records (GRASP_BLESS=1 cargo test -p grasp-records --test record_schema). Do not edit by hand.",
        "trajectory_csv": {
            "columns": trajectory_columns(),
            "bit_columns": bit_columns(),
            "optional_columns": optional_columns(),
            "optional_columns_comment": "empty (no text between the commas) when the run has fewer fingers than the column's finger number, filled otherwise",
            "integer_columns": ["grip_status", "k_source"],
        },
        "plant_summary": merge(&with, &without),
        "enums": {
            "mode": names(&[TimingMode::Lockstep, TimingMode::Realtime]),
            "wait": names(&[WaitMode::BusyPoll, WaitMode::Event]),
            "on_command_timeout": names(&[TimeoutAction::Hold, TimeoutAction::Release]),
            "plant": names(&[PlantKind::Sim, PlantKind::Mujoco]),
        },
    })
}

#[test]
fn trajectory_columns_are_the_field_names() {
    let cols = trajectory_columns();
    assert_eq!(cols.len(), 72);
    assert_eq!(cols.first().map(String::as_str), Some("t_s"));
    assert_eq!(cols[31], "late");
    assert_eq!(cols[32], "f3x_n");
    assert_eq!(cols.last().map(String::as_str), Some("applied6y_n"));
    // The optional columns are exactly those after `late`.
    assert_eq!(optional_columns(), cols[32..].to_vec());
    assert!(bit_columns().iter().all(|c| cols.contains(c)));
}

#[test]
fn plant_kinds_are_kebab_case() {
    assert_eq!(
        names(&[PlantKind::Sim, PlantKind::Mujoco]),
        json!(["sim", "mujoco"])
    );
    assert_eq!(PlantKind::default(), PlantKind::Sim);
}

#[test]
fn schema_file_matches_the_rust_types() {
    let now = schema();
    let path = schema_file();
    if std::env::var_os("GRASP_BLESS").is_some() {
        let text = serde_json::to_string_pretty(&now).unwrap();
        std::fs::write(&path, format!("{text}\n")).unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; write it with GRASP_BLESS=1 cargo test -p grasp-records --test record_schema",
            path.display()
        )
    });
    let committed: Value = serde_json::from_str(&text).unwrap();
    assert!(
        committed == now,
        "{} differs from the record types: rewrite it with \
         GRASP_BLESS=1 cargo test -p grasp-records --test record_schema (and update \
         plant-mujoco if its writer must follow)\nnow:\n{}",
        path.display(),
        serde_json::to_string_pretty(&now).unwrap()
    );
}
