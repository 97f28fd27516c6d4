"""The grasp wire protocol (PROTOCOL.md) as ctypes structures, with its constants and checks.

The structures mirror ``grasp_ipc::SensorSample`` and ``grasp_ipc::CommandSample``
(ipc/src/messages.rs) byte for byte; each class's ``type_name()`` is the Rust
``#[type_name]``, which iceoryx2 compares when a service is opened. :func:`check_layout` compares
the mirror with ``ipc/protocol-layout.json``, the layout a Rust test generates from the Rust
types, so the two cannot drift apart unnoticed.
"""

from __future__ import annotations

import ctypes
import enum
import json
import math
import os
import struct
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

PROTOCOL_VERSION = 2
"""Version of the wire protocol spoken here (``grasp_ipc::PROTOCOL_VERSION``)."""

MIN_FINGERS = 2
MAX_FINGERS = 6
"""Contacts (fingers) a sample may carry: 2 to 6 (``grasp_ipc::MAX_FINGERS``)."""

ICEORYX2_VERSION = "0.10.0"
"""The exact iceoryx2 version of the contract (Rust crate and Python binding)."""

MAGIC = int.from_bytes(b"GRSP", "little")
"""Magic number at the start of every sample: ``GRSP`` as a little-endian u32."""

KIND_SENSOR = 1
KIND_COMMAND = 2

TOUCHING_SHIFT = 0
"""``contact_flags`` bit ``TOUCHING_SHIFT + i``: contact ``i + 1`` touching."""
SLIPPING_SHIFT = 8
"""``contact_flags`` bit ``SLIPPING_SHIFT + i``: contact ``i + 1`` slipped in the last period."""
TOUCHING: tuple[int, ...] = tuple(1 << (TOUCHING_SHIFT + i) for i in range(MAX_FINGERS))
"""The touching bit of contact ``i + 1`` at index ``i``."""
SLIPPING: tuple[int, ...] = tuple(1 << (SLIPPING_SHIFT + i) for i in range(MAX_FINGERS))
"""The slipping bit of contact ``i + 1`` at index ``i``."""
END_OF_RUN = 1 << 16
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

TOPOLOGY_ENV = "GRASP_IPC_TOPOLOGY"
"""Selects the :class:`Topology` when a link opens: unset or ``one-host``, or ``tunnel``."""
# The port limits and timing of the tunnel topology, as ipc/src/link.rs has them
# (TUNNEL_MAX_WRITERS, TUNNEL_MAX_READERS, TUNNEL_MAX_NODES, TUNNEL_LINGER, TUNNEL_WAIT_SLICE);
# checked against the constants of protocol-layout.json (check_layout, at start-up and in the
# tests).
TUNNEL_MAX_WRITERS = 2
TUNNEL_MAX_READERS = 2
TUNNEL_MAX_NODES = 2
TUNNEL_LINGER_S = 1.0
"""How long a link under the tunnel topology keeps its ports when closed, so the tunnel forwards
what is still on the services (the end-of-run sample)."""
TUNNEL_WAIT_SLICE_S = 0.0005
"""Under the tunnel topology, how long a reader that woke and found nothing waits before it looks
again: across the tunnel a notification may arrive before the sample it announces
(TUNNEL_WAIT_SLICE)."""


class Topology(enum.Enum):
    """Who else is on a run's services, which sets their port limits (``grasp_ipc::Topology``)."""

    ONE_HOST = "one-host"
    """Both processes on one machine: one writer, one reader and two nodes per service."""
    TUNNEL = "tunnel"
    """The peer is behind an iceoryx2 link tunnel, which holds a writer and a reader of its own
    on every service: two writers, two readers and two nodes per service."""

    @staticmethod
    def from_env(environ: Mapping[str, str] | None = None) -> Topology:
        """Reads :data:`TOPOLOGY_ENV` (unset: ONE_HOST); another value raises ValueError."""
        raw = (os.environ if environ is None else environ).get(TOPOLOGY_ENV)
        if raw is None:
            return Topology.ONE_HOST
        for t in Topology:
            if t.value == raw.strip():
                return t
        raise ValueError(f"invalid {TOPOLOGY_ENV} value {raw!r}: expected one-host or tunnel")

    def limits(self) -> tuple[int, int, int]:
        """Writer ports, reader ports and nodes admitted on every service."""
        if self is Topology.TUNNEL:
            return (TUNNEL_MAX_WRITERS, TUNNEL_MAX_READERS, TUNNEL_MAX_NODES)
        return (MAX_WRITERS, MAX_READERS, MAX_NODES)

    @property
    def linger_s(self) -> float:
        """How long a closing link keeps its ports."""
        return TUNNEL_LINGER_S if self is Topology.TUNNEL else 0.0

    @property
    def wait_slice_s(self) -> float | None:
        """How long a woken reader that found nothing waits before it looks again, if it does
        not wait on the listener again (the tunnel topology)."""
        return TUNNEL_WAIT_SLICE_S if self is Topology.TUNNEL else None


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
        ("n_contacts", ctypes.c_uint8),
        ("_pad", ctypes.c_uint8 * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "grasp_ipc::SensorSample"


class CommandSample(ctypes.Structure):
    """``grasp_ipc::CommandSample``: the controller's answer to one sensor sample."""

    _fields_ = [
        ("header", Header),
        ("seq", ctypes.c_uint64),
        ("forces_n", ctypes.c_double * (2 * MAX_FINGERS)),
        ("equilibrating_n", ctypes.c_double * (2 * MAX_FINGERS)),
        ("k_n", ctypes.c_double),
        ("theta_before_rad", ctypes.c_double * MAX_FINGERS),
        ("theta_rad", ctypes.c_double * MAX_FINGERS),
        ("grip_status", ctypes.c_uint8),
        ("k_source", ctypes.c_uint8),
        ("force_limited", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("compute_ns", ctypes.c_uint32),
        ("n_fingers", ctypes.c_uint8),
        ("_pad", ctypes.c_uint8 * 7),
    ]

    @staticmethod
    def type_name() -> str:
        return "grasp_ipc::CommandSample"


_SENSOR = struct.Struct("<IHHQQ6dIB3x")
"""The bytes of a SensorSample: header, seq, time_ns, state, contact_flags, n_contacts, _pad."""


def contact_flags(touching: Sequence[bool], slipping: Sequence[bool]) -> int:
    """The ``contact_flags`` of a sensor sample for contacts 1, 2, ... (one entry each)."""
    f = 0
    for i, t in enumerate(touching):
        if t:
            f |= TOUCHING[i]
    for i, s in enumerate(slipping):
        if s:
            f |= SLIPPING[i]
    return f


def sensor_sample(
    seq: int,
    time_ns: int,
    state: Sequence[float],
    contact_flags: int,
    version: int,
    n_contacts: int,
) -> SensorSample:
    """A sensor sample with a filled header (``version`` normally :data:`PROTOCOL_VERSION`)
    from a plant of ``n_contacts`` contacts."""
    raw = _SENSOR.pack(MAGIC, version, KIND_SENSOR, seq, time_ns, *state, contact_flags, n_contacts)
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
    """A float field in use holds NaN or an infinity."""

    reason = "non_finite"


class BadCount(DecodeError):
    """The sample's count of fingers (contacts) is outside 2 to 6."""

    reason = "bad_count"

    def __init__(self, field: str, found: int) -> None:
        super().__init__(
            f"bad count in field {field}: {found} (expected {MIN_FINGERS} to {MAX_FINGERS})"
        )
        self.field = field
        self.found = found


class UnusedNotZero(DecodeError):
    """An entry beyond the sample's count, or padding, is not zero."""

    reason = "unused_not_zero"

    def __init__(self, field: str, index: int) -> None:
        super().__init__(f"non-zero value in unused field {field}[{index}]")
        self.field = field
        self.index = index


class CountMismatch(DecodeError):
    """A valid sample for another number of fingers than this side's scenario: the run must
    end, as on a version mismatch."""

    reason = "count_mismatch"

    def __init__(self, field: str, found: int, expected: int) -> None:
        super().__init__(
            f"finger count mismatch: this side's scenario has {expected} contacts, peer sent "
            f"{field} = {found}"
        )
        self.field = field
        self.found = found
        self.expected = expected


_HEADER = struct.Struct("<IHH")
_FORCES = 2 * MAX_FINGERS
_COMMAND_FLOATS = struct.Struct(f"<{2 * _FORCES + 1 + 2 * MAX_FINGERS}d")
"""forces_n, equilibrating_n, k_n, theta_before_rad, theta_rad: 37 f64 from offset 16."""
_COMMAND_TAIL = struct.Struct("<B7B")
"""n_fingers and _pad, from offset 320."""
_FLOAT_FIELDS: tuple[tuple[str, int, int], ...] = (
    ("forces_n", 0, _FORCES),
    ("equilibrating_n", _FORCES, _FORCES),
    ("k_n", 2 * _FORCES, 1),
    ("theta_before_rad", 2 * _FORCES + 1, MAX_FINGERS),
    ("theta_rad", 2 * _FORCES + 1 + MAX_FINGERS, MAX_FINGERS),
)
"""Each float field: name, first index in :data:`_COMMAND_FLOATS`, length."""


def _check_header(magic: int, version: int, kind: int, expected_kind: int) -> None:
    if magic != MAGIC:
        raise BadMagic(f"bad magic number {magic:#010x} (expected {MAGIC:#010x})")
    if version != PROTOCOL_VERSION:
        raise VersionMismatch(
            f"protocol version mismatch: this build speaks {PROTOCOL_VERSION}, peer sent {version}"
        )
    if kind != expected_kind:
        raise WrongKind(f"wrong sample kind: expected {expected_kind}, found {kind}")


def validate_header(h: Header, expected_kind: int) -> None:
    """Checks magic, version and kind, as ``Header::validate``."""
    _check_header(h.magic, h.version, h.kind, expected_kind)


def _used(field: str, n: int) -> int:
    """Entries of a float field in use for ``n`` fingers."""
    if field in ("forces_n", "equilibrating_n"):
        return 2 * n
    if field == "k_n":
        return 1
    return n


def validate_command(c: CommandSample, expected_fingers: int | None = None) -> None:
    """Checks a command as ``CommandSample::validate``: the header, ``n_fingers`` in 2 to 6,
    then field by field every entry in use finite and every unused one zero, then the padding;
    then, when ``expected_fingers`` is given, that the command is for that many fingers
    (``CommandSample::check_count``)."""
    magic, version, kind = _HEADER.unpack_from(c, 0)
    _check_header(magic, version, kind, KIND_COMMAND)
    n, *pad = _COMMAND_TAIL.unpack_from(c, CommandSample.n_fingers.offset)
    if not MIN_FINGERS <= n <= MAX_FINGERS:
        raise BadCount("n_fingers", n)
    floats = _COMMAND_FLOATS.unpack_from(c, CommandSample.forces_n.offset)
    used: list[float] = []
    unused: list[float] = []
    for name, start, length in _FLOAT_FIELDS:
        k = _used(name, n)
        used += floats[start : start + k]
        unused += floats[start + k : start + length]
    # A finite sum has no NaN or infinity in it (either makes the sum non-finite); only a sum
    # that is not finite, or an unused entry that is not zero, needs the field-by-field look
    # (in the Rust order, which also accepts a mere overflow of the sum).
    if not math.isfinite(sum(used)) or any(v != 0.0 for v in unused):
        for name, start, length in _FLOAT_FIELDS:
            k = _used(name, n)
            for i in range(k):
                if not math.isfinite(floats[start + i]):
                    raise NonFinite(f"non-finite value in field {name}[{i}]")
            for i in range(k, length):
                if floats[start + i] != 0.0:
                    raise UnusedNotZero(name, i)
    for i, b in enumerate(pad):
        if b != 0:
            raise UnusedNotZero("_pad", i)
    if expected_fingers is not None and n != expected_fingers:
        raise CountMismatch("n_fingers", n, expected_fingers)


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
    flags: dict[str, int] = {f"contact{i + 1}_touching": bit for i, bit in enumerate(TOUCHING)}
    flags |= {f"contact{i + 1}_slipping": bit for i, bit in enumerate(SLIPPING)}
    flags |= {
        "touching_shift": TOUCHING_SHIFT,
        "slipping_shift": SLIPPING_SHIFT,
        "end_of_run": END_OF_RUN,
    }
    expect("contact_flags", flags, layout["contact_flags"])
    expect("command_flags.safe_hold", SAFE_HOLD_FLAG, layout["command_flags"]["safe_hold"])
    constants: dict[str, int | str] = {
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
        "min_fingers": MIN_FINGERS,
        "max_fingers": MAX_FINGERS,
        "topology_env": TOPOLOGY_ENV,
        "tunnel_max_writers": TUNNEL_MAX_WRITERS,
        "tunnel_max_readers": TUNNEL_MAX_READERS,
        "tunnel_max_nodes": TUNNEL_MAX_NODES,
        "tunnel_linger_ms": round(TUNNEL_LINGER_S * 1000),
        "tunnel_wait_slice_us": round(TUNNEL_WAIT_SLICE_S * 1e6),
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
