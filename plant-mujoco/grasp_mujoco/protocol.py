"""The grasp wire protocol (PROTOCOL.md) as ctypes structures, with its constants and checks.

The structures mirror ``grasp_ipc::SensorSample`` and ``grasp_ipc::CommandSample``
(ipc/src/messages.rs) byte for byte; each class's ``type_name()`` is the Rust
``#[type_name]``, which iceoryx2 compares when a service is opened. :func:`check_layout` compares
the mirror with ``ipc/protocol-layout.json``, the layout a Rust test generates from the Rust
types, so the two cannot drift apart unnoticed.
"""

from __future__ import annotations

import ctypes
import json
import math
import struct
from importlib import metadata
from pathlib import Path
from typing import Any

PROTOCOL_VERSION = 1
"""Version of the wire protocol spoken here (``grasp_ipc::PROTOCOL_VERSION``)."""

ICEORYX2_VERSION = "0.10.0"
"""The exact iceoryx2 version of the contract (Rust crate and Python binding)."""

MAGIC = int.from_bytes(b"GRSP", "little")
"""Magic number at the start of every sample: ``GRSP`` as a little-endian u32."""

KIND_SENSOR = 1
KIND_COMMAND = 2

CONTACT1_TOUCHING = 1 << 0
CONTACT2_TOUCHING = 1 << 1
CONTACT1_SLIPPING = 1 << 2
CONTACT2_SLIPPING = 1 << 3
END_OF_RUN = 1 << 8
SAFE_HOLD_FLAG = 1 << 0

VERSION_OVERRIDE_ENV = "GRASP_PROTOCOL_VERSION_OVERRIDE"
"""Test hook: stamp this version instead of :data:`PROTOCOL_VERSION` (read once at open)."""

# Port settings of every service (ipc/src/link.rs); a peer must create and open the services with
# exactly these, or the other side's open fails (e.g. DoesNotSupportRequestedMinBufferSize).
MAX_WRITERS = 1
MAX_READERS = 1
MAX_NODES = 2
HISTORY_SIZE = 4
SENSOR_BUFFER_SIZE = 4
COMMAND_BUFFER_SIZE = 64
SUBSCRIBER_MAX_BORROWED_SAMPLES = 1
SAMPLE_EVENT = 1
PEER_LEFT_EVENT = 2
PEER_DEAD_EVENT = 3
EVENT_ID_MAX = 3
MAX_RUN_ID_LEN = 64

REPO_ROOT = Path(__file__).resolve().parents[2]
LAYOUT_FILE = REPO_ROOT / "ipc" / "protocol-layout.json"


class Header(ctypes.Structure):
    """``grasp_ipc::Header``: magic, version, kind."""

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint16),
        ("kind", ctypes.c_uint16),
    ]

    @staticmethod
    def type_name() -> str:
        return "grasp_ipc::Header"


class SensorSample(ctypes.Structure):
    """``grasp_ipc::SensorSample``: one measurement of the plant, sent once per period."""

    _fields_ = [
        ("header", Header),
        ("seq", ctypes.c_uint64),
        ("time_ns", ctypes.c_uint64),
        ("state", ctypes.c_double * 6),
        ("contact_flags", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "grasp_ipc::SensorSample"


class CommandSample(ctypes.Structure):
    """``grasp_ipc::CommandSample``: the controller's answer to one sensor sample."""

    _fields_ = [
        ("header", Header),
        ("seq", ctypes.c_uint64),
        ("forces_n", ctypes.c_double * 4),
        ("equilibrating_n", ctypes.c_double * 4),
        ("k_n", ctypes.c_double),
        ("theta_before_rad", ctypes.c_double * 2),
        ("theta_rad", ctypes.c_double * 2),
        ("grip_status", ctypes.c_uint8),
        ("k_source", ctypes.c_uint8),
        ("force_limited", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("compute_ns", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "grasp_ipc::CommandSample"


_SENSOR = struct.Struct("<IHHQQ6dII")
"""The bytes of a SensorSample: header, seq, time_ns, state, contact_flags, _pad."""


def sensor_sample(
    seq: int, time_ns: int, state: list[float], contact_flags: int, version: int
) -> SensorSample:
    """A sensor sample with a filled header (``version`` normally :data:`PROTOCOL_VERSION`)."""
    raw = _SENSOR.pack(MAGIC, version, KIND_SENSOR, seq, time_ns, *state, contact_flags, 0)
    return SensorSample.from_buffer_copy(raw)


class DecodeError(Exception):
    """A received sample was refused (``grasp_ipc::DecodeError``)."""

    reason = "decode"


class BadMagic(DecodeError):
    """Not a grasp sample at all."""

    reason = "bad_magic"


class VersionMismatch(DecodeError):
    """The peer speaks another protocol version: the run must end."""

    reason = "version_mismatch"


class WrongKind(DecodeError):
    """Another kind of sample than the one expected on this service."""

    reason = "wrong_kind"


class NonFinite(DecodeError):
    """A float field holds NaN or an infinity."""

    reason = "non_finite"


_HEADER = struct.Struct("<IHH")
_COMMAND_FLOATS = struct.Struct("<13d")
"""forces_n, equilibrating_n, k_n, theta_before_rad, theta_rad: 13 f64 from offset 16."""


def _check_header(magic: int, version: int, kind: int, expected_kind: int) -> None:
    if magic != MAGIC:
        raise BadMagic(f"bad magic number {magic:#010x} (expected {MAGIC:#010x})")
    if version != PROTOCOL_VERSION:
        raise VersionMismatch(
            f"protocol version mismatch: this plant speaks {PROTOCOL_VERSION}, peer sent {version}"
        )
    if kind != expected_kind:
        raise WrongKind(f"wrong sample kind: expected {expected_kind}, found {kind}")


def validate_header(h: Header, expected_kind: int) -> None:
    """Checks magic, version and kind, as ``Header::validate``."""
    _check_header(h.magic, h.version, h.kind, expected_kind)


def validate_command(c: CommandSample) -> None:
    """Checks the header and that every float is finite, as ``CommandSample::validate``."""
    magic, version, kind = _HEADER.unpack_from(c, 0)
    _check_header(magic, version, kind, KIND_COMMAND)
    # A finite sum has no NaN or infinity in it (either makes the sum non-finite); only a sum
    # that is not finite needs the field-by-field look (which also accepts a mere overflow).
    if math.isfinite(sum(_COMMAND_FLOATS.unpack_from(c, 16))):
        return
    for name in ("forces_n", "equilibrating_n", "theta_before_rad", "theta_rad"):
        for i, v in enumerate(getattr(c, name)):
            if not math.isfinite(v):
                raise NonFinite(f"non-finite value in field {name}[{i}]")
    if not math.isfinite(c.k_n):
        raise NonFinite("non-finite value in field k_n[0]")


_SCALARS: dict[str, type[Any]] = {
    "u8": ctypes.c_uint8,
    "u16": ctypes.c_uint16,
    "u32": ctypes.c_uint32,
    "u64": ctypes.c_uint64,
    "f64": ctypes.c_double,
}

_STRUCTS: dict[str, type[ctypes.Structure]] = {
    "grasp_ipc::Header": Header,
    "grasp_ipc::SensorSample": SensorSample,
    "grasp_ipc::CommandSample": CommandSample,
}


def load_layout(path: Path = LAYOUT_FILE) -> dict[str, Any]:
    """Reads the machine-readable layout generated by ipc/tests/protocol_layout.rs."""
    with open(path, encoding="utf-8") as f:
        layout: dict[str, Any] = json.load(f)
    return layout


def _element(ty: Any) -> tuple[Any, int]:
    """The element type and count of a ctypes field type (count 1 for scalars)."""
    if issubclass(ty, ctypes.Array):
        return ty._type_, int(ty._length_)
    return ty, 1


def _type_matches(name: str, ty: type[Any]) -> bool:
    if name in _STRUCTS:
        return ty is _STRUCTS[name]
    scalar = _SCALARS.get(name)
    return (
        scalar is not None
        and ctypes.sizeof(scalar) == ctypes.sizeof(ty)
        and ((scalar is ctypes.c_double) == (ty is ctypes.c_double))
    )


def check_layout(layout: dict[str, Any]) -> list[str]:
    """Every difference between this ctypes mirror and the Rust layout (empty: they agree)."""
    problems: list[str] = []

    def expect(what: str, ours: object, theirs: object) -> None:
        if ours != theirs:
            problems.append(f"{what}: here {ours!r}, Rust {theirs!r}")

    expect("protocol_version", PROTOCOL_VERSION, layout["protocol_version"])
    expect("iceoryx2_version", ICEORYX2_VERSION, layout["iceoryx2_version"])
    expect("byte_order", "little", layout["byte_order"])
    expect("magic", MAGIC, layout["magic"])
    expect("kinds.sensor", KIND_SENSOR, layout["kinds"]["sensor"])
    expect("kinds.command", KIND_COMMAND, layout["kinds"]["command"])
    expect("version_override_env", VERSION_OVERRIDE_ENV, layout["version_override_env"])
    expect("run_id.max_len", MAX_RUN_ID_LEN, layout["run_id"]["max_len"])
    flags = {
        "contact1_touching": CONTACT1_TOUCHING,
        "contact2_touching": CONTACT2_TOUCHING,
        "contact1_slipping": CONTACT1_SLIPPING,
        "contact2_slipping": CONTACT2_SLIPPING,
        "end_of_run": END_OF_RUN,
    }
    expect("contact_flags", flags, layout["contact_flags"])
    expect("command_flags.safe_hold", SAFE_HOLD_FLAG, layout["command_flags"]["safe_hold"])
    constants = {
        "max_writers": MAX_WRITERS,
        "max_readers": MAX_READERS,
        "max_nodes": MAX_NODES,
        "history_size": HISTORY_SIZE,
        "sensor_buffer_size": SENSOR_BUFFER_SIZE,
        "command_buffer_size": COMMAND_BUFFER_SIZE,
        "subscriber_max_borrowed_samples": SUBSCRIBER_MAX_BORROWED_SAMPLES,
        "sample_event": SAMPLE_EVENT,
        "peer_left_event": PEER_LEFT_EVENT,
        "peer_dead_event": PEER_DEAD_EVENT,
        "event_id_max_value": EVENT_ID_MAX,
    }
    expect("constants", constants, layout["constants"])
    expect("types", sorted(_STRUCTS), sorted(layout["types"]))
    for type_name, spec in layout["types"].items():
        struct: Any = _STRUCTS.get(type_name)
        if struct is None:
            continue
        if type_name != "grasp_ipc::Header":
            expect(f"{type_name} type_name()", struct.type_name(), type_name)
        expect(f"{type_name} size", ctypes.sizeof(struct), spec["size"])
        expect(f"{type_name} align", ctypes.alignment(struct), spec["align"])
        ours = [f[0] for f in struct._fields_]
        expect(f"{type_name} fields", ours, [f["name"] for f in spec["fields"]])
        for f in spec["fields"]:
            desc = getattr(struct, f["name"], None)
            if desc is None:
                continue
            expect(f"{type_name}.{f['name']} offset", desc.offset, f["offset"])
            expect(f"{type_name}.{f['name']} size", desc.size, f["size"])
            ty = {g[0]: g[1] for g in struct._fields_}[f["name"]]
            elem, count = _element(ty)
            expect(f"{type_name}.{f['name']} count", count, f["count"])
            if not _type_matches(f["type"], elem):
                problems.append(f"{type_name}.{f['name']}: element type differs from {f['type']}")
    buffers = {
        SensorSample.type_name(): SENSOR_BUFFER_SIZE,
        CommandSample.type_name(): COMMAND_BUFFER_SIZE,
    }
    for svc in layout["services"]:
        if svc["pattern"] == "publish_subscribe":
            t = svc["payload_type_name"]
            struct = _STRUCTS.get(t)
            if struct is None:
                problems.append(f"{svc['name']}: unknown payload {t}")
                continue
            expect(f"{svc['name']} payload size", ctypes.sizeof(struct), svc["payload_size"])
            expect(f"{svc['name']} payload align", ctypes.alignment(struct), svc["payload_align"])
            expect(f"{svc['name']} user header", "()", svc["user_header_type_name"])
            expect(f"{svc['name']} max_publishers", MAX_WRITERS, svc["max_publishers"])
            expect(f"{svc['name']} max_subscribers", MAX_READERS, svc["max_subscribers"])
            expect(f"{svc['name']} max_nodes", MAX_NODES, svc["max_nodes"])
            expect(f"{svc['name']} history_size", HISTORY_SIZE, svc["history_size"])
            expect(
                f"{svc['name']} subscriber_max_buffer_size",
                buffers.get(t),
                svc["subscriber_max_buffer_size"],
            )
            expect(
                f"{svc['name']} subscriber_max_borrowed_samples",
                SUBSCRIBER_MAX_BORROWED_SAMPLES,
                svc["subscriber_max_borrowed_samples"],
            )
            expect(f"{svc['name']} safe_overflow", True, svc["safe_overflow"])
        else:
            expect(f"{svc['name']} max_notifiers", MAX_WRITERS, svc["max_notifiers"])
            expect(f"{svc['name']} max_listeners", MAX_READERS, svc["max_listeners"])
            expect(f"{svc['name']} max_nodes", MAX_NODES, svc["max_nodes"])
            expect(f"{svc['name']} event_id_max_value", EVENT_ID_MAX, svc["event_id_max_value"])
            expect(f"{svc['name']} created event", None, svc["notifier_created_event"])
            expect(f"{svc['name']} dropped event", PEER_LEFT_EVENT, svc["notifier_dropped_event"])
            expect(f"{svc['name']} dead event", PEER_DEAD_EVENT, svc["notifier_dead_event"])
            expect(f"{svc['name']} deadline", None, svc["deadline_ns"])
            expect(f"{svc['name']} sample event", SAMPLE_EVENT, svc["sample_event"])
    return problems


def installed_iceoryx2_version() -> str:
    """The version of the installed iceoryx2 Python binding."""
    return metadata.version("iceoryx2")
