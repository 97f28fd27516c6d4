//! The wire protocol as a contract: pins every public constant, type name, size, offset and port
//! setting of grasp-ipc against `ipc/protocol-layout.json`, the machine-readable layout that a
//! peer in another language checks its mirror against (plant-mujoco's ctypes structs do), and
//! that PROTOCOL.md describes.
//!
//! The JSON is built here from the Rust types and constants, and from the static configuration
//! of the services a real [`ControllerLink`] creates (read back through iceoryx2), then compared
//! with the committed file. After an intended change of the protocol, rewrite the file with
//!
//! ```text
//! GRASP_BLESS=1 cargo test -p grasp-ipc --test protocol_layout
//! ```
//!
//! and bump `PROTOCOL_VERSION` when the layout or the meaning of a field changed.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};

use grasp_ipc::link::{
    EVENT_ID_MAX, MAX_NODES, MAX_READERS, MAX_RUN_ID_LEN, MAX_WRITERS, PEER_DEAD_EVENT,
    PEER_LEFT_EVENT, SAMPLE_EVENT, SUBSCRIBER_MAX_BORROWED_SAMPLES, TOPOLOGY_ENV, TUNNEL_LINGER,
    TUNNEL_MAX_NODES, TUNNEL_MAX_READERS, TUNNEL_MAX_WRITERS, TUNNEL_WAIT_SLICE,
};
use grasp_ipc::messages::{COMMAND_TYPE_NAME, SENSOR_TYPE_NAME};
use grasp_ipc::{
    slipping_bit, touching_bit, unique_run_id, CommandSample, ControllerLink, Header, SensorSample,
    WaitMode, COMMAND_BUFFER_SIZE, CONTACT1_SLIPPING, CONTACT1_TOUCHING, CONTACT2_SLIPPING,
    CONTACT2_TOUCHING, END_OF_RUN, HISTORY_SIZE, KIND_COMMAND, KIND_SENSOR, MAGIC, MAX_FINGERS,
    MIN_FINGERS, PROTOCOL_VERSION, SAFE_HOLD_FLAG, SENSOR_BUFFER_SIZE, SLIPPING_SHIFT,
    TOUCHING_SHIFT, VERSION_OVERRIDE_ENV,
};
use iceoryx2::prelude::*;
use serde_json::{json, Value};

/// The exact iceoryx2 version of the contract (the Python binding has the same one).
const ICEORYX2_VERSION: &str = "0.10.0";

fn layout_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("protocol-layout.json")
}

/// One field: name, offset, element type, element count (1 for scalars), total size.
fn field(name: &str, offset: usize, ty: &str, elem_size: usize, count: usize) -> Value {
    json!({
        "name": name, "offset": offset, "type": ty, "count": count, "size": elem_size * count,
    })
}

/// The fields must tile the struct: no gap, no overlap, the last one ending at its size.
fn check_tiling(type_name: &str, size: usize, fields: &[Value]) {
    let mut end = 0;
    for f in fields {
        let offset = f["offset"].as_u64().unwrap() as usize;
        assert_eq!(
            offset, end,
            "{type_name}: gap or overlap before {}",
            f["name"]
        );
        end = offset + f["size"].as_u64().unwrap() as usize;
    }
    assert_eq!(end, size, "{type_name}: the fields do not fill the struct");
}

fn header_type() -> Value {
    // A new field makes this pattern fail to compile: the layout below must then be updated.
    let Header {
        magic: _,
        version: _,
        kind: _,
    } = Header::new(KIND_SENSOR);
    let fields = vec![
        field("magic", offset_of!(Header, magic), "u32", 4, 1),
        field("version", offset_of!(Header, version), "u16", 2, 1),
        field("kind", offset_of!(Header, kind), "u16", 2, 1),
    ];
    check_tiling("Header", size_of::<Header>(), &fields);
    json!({"size": size_of::<Header>(), "align": align_of::<Header>(), "fields": fields})
}

fn sensor_type() -> Value {
    let SensorSample {
        header: _,
        seq: _,
        time_ns: _,
        state: _,
        contact_flags: _,
        n_contacts: _,
        _pad: _,
    } = SensorSample::new(0, 0, [0.0; 6], 0, 2);
    let fields = vec![
        field(
            "header",
            offset_of!(SensorSample, header),
            "grasp_ipc::Header",
            8,
            1,
        ),
        field("seq", offset_of!(SensorSample, seq), "u64", 8, 1),
        field("time_ns", offset_of!(SensorSample, time_ns), "u64", 8, 1),
        field("state", offset_of!(SensorSample, state), "f64", 8, 6),
        field(
            "contact_flags",
            offset_of!(SensorSample, contact_flags),
            "u32",
            4,
            1,
        ),
        field(
            "n_contacts",
            offset_of!(SensorSample, n_contacts),
            "u8",
            1,
            1,
        ),
        field("_pad", offset_of!(SensorSample, _pad), "u8", 1, 3),
    ];
    check_tiling("SensorSample", size_of::<SensorSample>(), &fields);
    json!({
        "size": size_of::<SensorSample>(), "align": align_of::<SensorSample>(), "fields": fields,
    })
}

fn command_type() -> Value {
    let CommandSample {
        header: _,
        seq: _,
        forces_n: _,
        equilibrating_n: _,
        k_n: _,
        theta_before_rad: _,
        theta_rad: _,
        grip_status: _,
        k_source: _,
        force_limited: _,
        flags: _,
        compute_ns: _,
        n_fingers: _,
        _pad: _,
    } = CommandSample::new(0, 2);
    let o = |name: &str| match name {
        "header" => offset_of!(CommandSample, header),
        "seq" => offset_of!(CommandSample, seq),
        "forces_n" => offset_of!(CommandSample, forces_n),
        "equilibrating_n" => offset_of!(CommandSample, equilibrating_n),
        "k_n" => offset_of!(CommandSample, k_n),
        "theta_before_rad" => offset_of!(CommandSample, theta_before_rad),
        "theta_rad" => offset_of!(CommandSample, theta_rad),
        "grip_status" => offset_of!(CommandSample, grip_status),
        "k_source" => offset_of!(CommandSample, k_source),
        "force_limited" => offset_of!(CommandSample, force_limited),
        "flags" => offset_of!(CommandSample, flags),
        "compute_ns" => offset_of!(CommandSample, compute_ns),
        "n_fingers" => offset_of!(CommandSample, n_fingers),
        "_pad" => offset_of!(CommandSample, _pad),
        other => panic!("no field {other}"),
    };
    let fields = vec![
        field("header", o("header"), "grasp_ipc::Header", 8, 1),
        field("seq", o("seq"), "u64", 8, 1),
        field("forces_n", o("forces_n"), "f64", 8, 2 * MAX_FINGERS),
        field(
            "equilibrating_n",
            o("equilibrating_n"),
            "f64",
            8,
            2 * MAX_FINGERS,
        ),
        field("k_n", o("k_n"), "f64", 8, 1),
        field(
            "theta_before_rad",
            o("theta_before_rad"),
            "f64",
            8,
            MAX_FINGERS,
        ),
        field("theta_rad", o("theta_rad"), "f64", 8, MAX_FINGERS),
        field("grip_status", o("grip_status"), "u8", 1, 1),
        field("k_source", o("k_source"), "u8", 1, 1),
        field("force_limited", o("force_limited"), "u8", 1, 1),
        field("flags", o("flags"), "u8", 1, 1),
        field("compute_ns", o("compute_ns"), "u32", 4, 1),
        field("n_fingers", o("n_fingers"), "u8", 1, 1),
        field("_pad", o("_pad"), "u8", 1, 7),
    ];
    check_tiling("CommandSample", size_of::<CommandSample>(), &fields);
    json!({
        "size": size_of::<CommandSample>(), "align": align_of::<CommandSample>(), "fields": fields,
    })
}

fn event_id(e: EventId) -> usize {
    e.as_value()
}

fn opt_event_id(e: Option<EventId>) -> Value {
    e.map_or(Value::Null, |e| json!(e.as_value()))
}

/// The static configuration of the four services as iceoryx2 stores them, read through a
/// second node from the services a real `ControllerLink` created.
fn live_services() -> Value {
    grasp_ipc::quiet_transport_logs();
    let run_id = unique_run_id();
    let _link = ControllerLink::open(&run_id, WaitMode::Event).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let name = |topic: &str| ServiceName::new(&format!("grasp/{run_id}/{topic}")).unwrap();
    let pubsub = |topic: &str, writer: &str, reader: &str, details: (&str, usize, usize)| {
        let cfg = if topic == "sensor" {
            *node
                .service_builder(&name(topic))
                .publish_subscribe::<SensorSample>()
                .open()
                .unwrap()
                .static_config()
        } else {
            *node
                .service_builder(&name(topic))
                .publish_subscribe::<CommandSample>()
                .open()
                .unwrap()
                .static_config()
        };
        let payload = cfg.message_type_details().payload;
        let header = cfg.message_type_details().user_header;
        assert_eq!(payload.type_name().to_string(), details.0);
        assert_eq!(payload.size(), details.1);
        assert_eq!(payload.alignment(), details.2);
        json!({
            "name": format!("grasp/{{run_id}}/{topic}"),
            "pattern": "publish_subscribe",
            "writer": writer,
            "reader": reader,
            "payload_type_name": payload.type_name().to_string(),
            "payload_size": payload.size(),
            "payload_align": payload.alignment(),
            "user_header_type_name": header.type_name().to_string(),
            "user_header_size": header.size(),
            "max_publishers": cfg.max_publishers(),
            "max_subscribers": cfg.max_subscribers(),
            "max_nodes": cfg.max_nodes(),
            "history_size": cfg.history_size(),
            "subscriber_max_buffer_size": cfg.subscriber_max_buffer_size(),
            "subscriber_max_borrowed_samples": cfg.subscriber_max_borrowed_samples(),
            "safe_overflow": cfg.has_safe_overflow(),
        })
    };
    let event = |topic: &str, writer: &str, reader: &str| {
        let svc = node
            .service_builder(&name(&format!("{topic}_event")))
            .event()
            .open()
            .unwrap();
        let cfg = svc.static_config();
        json!({
            "name": format!("grasp/{{run_id}}/{topic}_event"),
            "pattern": "event",
            "writer": writer,
            "reader": reader,
            "max_notifiers": cfg.max_notifiers(),
            "max_listeners": cfg.max_listeners(),
            "max_nodes": cfg.max_nodes(),
            "event_id_max_value": cfg.event_id_max_value(),
            "notifier_created_event": opt_event_id(cfg.notifier_created_event()),
            "notifier_dropped_event": opt_event_id(cfg.notifier_dropped_event()),
            "notifier_dead_event": opt_event_id(cfg.notifier_dead_event()),
            "deadline_ns": cfg.deadline().map_or(Value::Null, |d| json!(d.as_nanos() as u64)),
            "sample_event": event_id(SAMPLE_EVENT),
        })
    };
    let sensor = (
        SENSOR_TYPE_NAME,
        size_of::<SensorSample>(),
        align_of::<SensorSample>(),
    );
    let command = (
        COMMAND_TYPE_NAME,
        size_of::<CommandSample>(),
        align_of::<CommandSample>(),
    );
    json!([
        pubsub("sensor", "plant", "controller", sensor),
        pubsub("command", "controller", "plant", command),
        event("sensor", "plant", "controller"),
        event("command", "controller", "plant"),
    ])
}

/// The layout from the constants alone (no service): what the services must agree with.
fn constants() -> Value {
    json!({
        "max_writers": MAX_WRITERS,
        "max_readers": MAX_READERS,
        "max_nodes": MAX_NODES,
        "history_size": HISTORY_SIZE,
        "sensor_buffer_size": SENSOR_BUFFER_SIZE,
        "command_buffer_size": COMMAND_BUFFER_SIZE,
        "subscriber_max_borrowed_samples": SUBSCRIBER_MAX_BORROWED_SAMPLES,
        "sample_event": event_id(SAMPLE_EVENT),
        "peer_left_event": event_id(PEER_LEFT_EVENT),
        "peer_dead_event": event_id(PEER_DEAD_EVENT),
        "event_id_max_value": EVENT_ID_MAX,
        "min_fingers": MIN_FINGERS,
        "max_fingers": MAX_FINGERS,
        // Topology::Tunnel (GRASP_IPC_TOPOLOGY=tunnel): the limits of every service.
        "topology_env": TOPOLOGY_ENV,
        "tunnel_max_writers": TUNNEL_MAX_WRITERS,
        "tunnel_max_readers": TUNNEL_MAX_READERS,
        "tunnel_max_nodes": TUNNEL_MAX_NODES,
        "tunnel_linger_ms": TUNNEL_LINGER.as_millis() as u64,
        "tunnel_wait_slice_us": TUNNEL_WAIT_SLICE.as_micros() as u64,
    })
}

/// The contact flag bits: `contact{i}_touching`, `contact{i}_slipping` for contacts 1 to 6,
/// the shifts, and the end of run.
fn contact_flags() -> Value {
    let mut m = serde_json::Map::new();
    for i in 0..MAX_FINGERS {
        m.insert(format!("contact{}_touching", i + 1), json!(touching_bit(i)));
        m.insert(format!("contact{}_slipping", i + 1), json!(slipping_bit(i)));
    }
    // The constants of the first two, by their own names.
    assert_eq!(m["contact1_touching"], json!(CONTACT1_TOUCHING));
    assert_eq!(m["contact2_touching"], json!(CONTACT2_TOUCHING));
    assert_eq!(m["contact1_slipping"], json!(CONTACT1_SLIPPING));
    assert_eq!(m["contact2_slipping"], json!(CONTACT2_SLIPPING));
    m.insert("touching_shift".into(), json!(TOUCHING_SHIFT));
    m.insert("slipping_shift".into(), json!(SLIPPING_SHIFT));
    m.insert("end_of_run".into(), json!(END_OF_RUN));
    Value::Object(m)
}

fn layout() -> Value {
    json!({
        "comment": "Generated by ipc/tests/protocol_layout.rs from grasp-ipc (GRASP_BLESS=1 cargo test -p grasp-ipc --test protocol_layout); described in PROTOCOL.md. Do not edit by hand.",
        "protocol_version": PROTOCOL_VERSION,
        "iceoryx2_version": ICEORYX2_VERSION,
        "service_type": "ipc",
        "byte_order": "little",
        "magic": MAGIC,
        "magic_ascii": "GRSP",
        "kinds": {"sensor": KIND_SENSOR, "command": KIND_COMMAND},
        "version_override_env": VERSION_OVERRIDE_ENV,
        "run_id": {"max_len": MAX_RUN_ID_LEN, "charset": "A-Za-z0-9_.-"},
        "node_names": {"plant": "grasp-plant-{run_id}", "controller": "grasp-controller-{run_id}"},
        "contact_flags": contact_flags(),
        "command_flags": {"safe_hold": SAFE_HOLD_FLAG},
        "types": {
            "grasp_ipc::Header": header_type(),
            SENSOR_TYPE_NAME: sensor_type(),
            COMMAND_TYPE_NAME: command_type(),
        },
        "constants": constants(),
        "services": live_services(),
    })
}

#[test]
fn type_names_are_the_published_ones() {
    // SAFETY: `type_name` only returns the `&'static str` of the `#[type_name]` attribute.
    #[allow(unsafe_code)]
    let (sensor, command, header) = unsafe {
        (
            <SensorSample as ZeroCopySend>::type_name(),
            <CommandSample as ZeroCopySend>::type_name(),
            <Header as ZeroCopySend>::type_name(),
        )
    };
    assert_eq!(sensor, SENSOR_TYPE_NAME);
    assert_eq!(command, COMMAND_TYPE_NAME);
    assert_eq!(sensor, "grasp_ipc::SensorSample");
    assert_eq!(command, "grasp_ipc::CommandSample");
    assert_eq!(header, "grasp_ipc::Header");
}

#[test]
fn services_are_created_with_the_published_constants() {
    let c = constants();
    let services = live_services();
    for s in services.as_array().unwrap() {
        if s["pattern"] == "publish_subscribe" {
            assert_eq!(s["max_publishers"], c["max_writers"]);
            assert_eq!(s["max_subscribers"], c["max_readers"]);
            assert_eq!(s["max_nodes"], c["max_nodes"]);
            assert_eq!(s["history_size"], c["history_size"]);
            assert_eq!(
                s["subscriber_max_borrowed_samples"],
                c["subscriber_max_borrowed_samples"]
            );
            assert_eq!(s["safe_overflow"], true);
            let buffer = if s["payload_type_name"] == SENSOR_TYPE_NAME {
                &c["sensor_buffer_size"]
            } else {
                &c["command_buffer_size"]
            };
            assert_eq!(&s["subscriber_max_buffer_size"], buffer);
        } else {
            assert_eq!(s["max_notifiers"], c["max_writers"]);
            assert_eq!(s["max_listeners"], c["max_readers"]);
            assert_eq!(s["max_nodes"], c["max_nodes"]);
            assert_eq!(s["event_id_max_value"], c["event_id_max_value"]);
            assert_eq!(s["notifier_created_event"], Value::Null);
            assert_eq!(s["notifier_dropped_event"], c["peer_left_event"]);
            assert_eq!(s["notifier_dead_event"], c["peer_dead_event"]);
        }
    }
}

#[test]
fn iceoryx2_is_pinned_to_the_contract_version() {
    let manifest =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    assert!(
        manifest.contains(&format!("iceoryx2 = \"={ICEORYX2_VERSION}\"")),
        "ipc/Cargo.toml must pin iceoryx2 = \"={ICEORYX2_VERSION}\""
    );
    let lock = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.lock"))
        .unwrap();
    assert!(
        lock.contains(&format!(
            "name = \"iceoryx2\"\nversion = \"{ICEORYX2_VERSION}\""
        )),
        "Cargo.lock must resolve iceoryx2 {ICEORYX2_VERSION}"
    );
}

#[test]
fn layout_file_matches_the_rust_types() {
    let now = layout();
    let path = layout_file();
    if std::env::var_os("GRASP_BLESS").is_some() {
        let text = serde_json::to_string_pretty(&now).unwrap();
        std::fs::write(&path, format!("{text}\n")).unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; write it with GRASP_BLESS=1 cargo test -p grasp-ipc --test protocol_layout",
            path.display()
        )
    });
    let committed: Value = serde_json::from_str(&text).unwrap();
    assert!(
        committed == now,
        "{} differs from the Rust types: the wire protocol changed. If intended, bump \
         PROTOCOL_VERSION, update PROTOCOL.md and rewrite the file with \
         GRASP_BLESS=1 cargo test -p grasp-ipc --test protocol_layout\nnow:\n{}",
        path.display(),
        serde_json::to_string_pretty(&now).unwrap()
    );
}
