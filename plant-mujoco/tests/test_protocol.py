"""The ctypes mirror of the wire format (protocol v2) against the layout the Rust test generates
and against the published spec (PROTOCOL.md)."""

from __future__ import annotations

import copy
import ctypes
import math

import pytest

from grasp_mujoco import protocol as p


def test_the_mirror_matches_the_rust_layout() -> None:
    assert p.check_layout(p.load_layout()) == []


# Every field of protocol v2 with its offset and size, as the spec gives them (not read from the
# mirror or the layout file: an independent statement of the same numbers).
SENSOR_FIELDS = [
    ("header", 0, 8),
    ("seq", 8, 8),
    ("time_ns", 16, 8),
    ("state", 24, 48),
    ("contact_flags", 72, 4),
    ("n_contacts", 76, 1),
    ("_pad", 77, 3),
]
COMMAND_FIELDS = [
    ("header", 0, 8),
    ("seq", 8, 8),
    ("forces_n", 16, 96),
    ("equilibrating_n", 112, 96),
    ("k_n", 208, 8),
    ("theta_before_rad", 216, 48),
    ("theta_rad", 264, 48),
    ("grip_status", 312, 1),
    ("k_source", 313, 1),
    ("force_limited", 314, 1),
    ("flags", 315, 1),
    ("compute_ns", 316, 4),
    ("n_fingers", 320, 1),
    ("_pad", 321, 7),
]


@pytest.mark.parametrize(
    ("struct", "fields", "size"),
    [(p.SensorSample, SENSOR_FIELDS, 80), (p.CommandSample, COMMAND_FIELDS, 328)],
    ids=["sensor", "command"],
)
def test_sizes_and_offsets_are_those_of_protocol_v2(
    struct: type[ctypes.Structure], fields: list[tuple[str, int, int]], size: int
) -> None:
    assert ctypes.sizeof(struct) == size
    assert ctypes.alignment(struct) == 8
    assert [f[0] for f in struct._fields_] == [f[0] for f in fields]
    for name, offset, nbytes in fields:
        desc = getattr(struct, name)
        assert (desc.offset, desc.size) == (offset, nbytes), name
    # No implicit padding: the fields tile the structure.
    assert sum(f[2] for f in fields) == size


def test_header_version_type_names_and_flag_bits() -> None:
    assert ctypes.sizeof(p.Header) == 8
    assert p.PROTOCOL_VERSION == 2
    assert p.MAX_FINGERS == 6
    assert p.SensorSample.type_name() == "grasp_ipc::SensorSample"
    assert p.CommandSample.type_name() == "grasp_ipc::CommandSample"
    assert p.MAGIC.to_bytes(4, "little") == b"GRSP"
    assert p.TOUCHING == (0x1, 0x2, 0x4, 0x8, 0x10, 0x20)
    assert p.SLIPPING == (0x100, 0x200, 0x400, 0x800, 0x1000, 0x2000)
    assert p.END_OF_RUN == 0x10000
    assert p.SAFE_HOLD_FLAG == 1
    assert p.contact_flags([True, False, True], [False, True, True]) == 0x1 | 0x4 | 0x200 | 0x400


def test_a_drifted_layout_is_reported_field_by_field() -> None:
    layout = p.load_layout()
    drifted = copy.deepcopy(layout)
    fields = drifted["types"]["grasp_ipc::CommandSample"]["fields"]
    next(f for f in fields if f["name"] == "k_n")["offset"] = 216
    drifted["constants"]["command_buffer_size"] = 32
    drifted["services"][0]["payload_type_name"] = "grasp_ipc::Other"
    drifted["protocol_version"] = 1
    drifted["contact_flags"]["end_of_run"] = 256
    problems = p.check_layout(drifted)
    assert any("k_n offset" in m for m in problems), problems
    assert any(m.startswith("constants") for m in problems), problems
    assert any("unknown payload" in m for m in problems), problems
    assert any(m.startswith("protocol_version") for m in problems), problems
    assert any(m.startswith("contact_flags") for m in problems), problems


def test_the_tunnel_limits_and_finger_range_are_the_layouts() -> None:
    c = p.load_layout()["constants"]
    assert (c["tunnel_max_writers"], c["tunnel_max_readers"], c["tunnel_max_nodes"]) == (
        p.Topology.TUNNEL.limits()
    )
    assert c["tunnel_linger_ms"] == p.TUNNEL_LINGER_S * 1000
    assert c["tunnel_wait_slice_us"] == round(p.TUNNEL_WAIT_SLICE_S * 1e6)
    assert c["topology_env"] == p.TOPOLOGY_ENV
    assert (c["min_fingers"], c["max_fingers"]) == (p.MIN_FINGERS, p.MAX_FINGERS)
    layout = copy.deepcopy(p.load_layout())
    layout["constants"]["tunnel_max_writers"] = 3
    assert any(m.startswith("constants") for m in p.check_layout(layout))


def test_the_installed_binding_is_the_contract_version() -> None:
    assert (
        p.installed_iceoryx2_version() == p.ICEORYX2_VERSION == p.load_layout()["iceoryx2_version"]
    )


def _command(n: int = 2) -> p.CommandSample:
    c = p.CommandSample()
    c.header.magic = p.MAGIC
    c.header.version = p.PROTOCOL_VERSION
    c.header.kind = p.KIND_COMMAND
    c.seq = 3
    c.n_fingers = n
    for i in range(2 * n):
        c.forces_n[i] = 1.0 + i
        c.equilibrating_n[i] = 0.5 + i
    for i in range(n):
        c.theta_before_rad[i] = 0.1 * i
        c.theta_rad[i] = 0.2 * i
    c.k_n = -3.0
    return c


def test_a_valid_command_passes_and_bad_headers_are_refused_by_reason() -> None:
    for n in range(2, 7):
        p.validate_command(_command(n), n)
    cases: list[tuple[str, type[p.DecodeError], str]] = [
        ("magic", p.BadMagic, "bad_magic"),
        ("version", p.VersionMismatch, "version_mismatch"),
        ("kind", p.WrongKind, "wrong_kind"),
    ]
    for field, error, reason in cases:
        c = _command()
        setattr(c.header, field, getattr(c.header, field) + 1)
        with pytest.raises(error) as e:
            p.validate_command(c)
        assert e.value.reason == reason
    c = _command()
    c.header.version = 1
    with pytest.raises(p.VersionMismatch, match="this build speaks 2, peer sent 1"):
        p.validate_command(c)


@pytest.mark.parametrize("n", [0, 1, 7, 255])
def test_a_count_outside_two_to_six_is_refused_naming_the_field(n: int) -> None:
    c = _command(2)
    c.n_fingers = n
    with pytest.raises(p.BadCount, match="n_fingers") as e:
        p.validate_command(c)
    assert (e.value.field, e.value.found, e.value.reason) == ("n_fingers", n, "bad_count")


@pytest.mark.parametrize("n", [2, 3, 6])
def test_a_non_finite_value_in_use_is_refused_naming_the_field(n: int) -> None:
    for name, used in (
        ("forces_n", 2 * n),
        ("equilibrating_n", 2 * n),
        ("theta_before_rad", n),
        ("theta_rad", n),
    ):
        for bad in (math.nan, math.inf, -math.inf):
            c = _command(n)
            getattr(c, name)[used - 1] = bad
            with pytest.raises(p.NonFinite, match=rf"{name}\[{used - 1}\]"):
                p.validate_command(c, n)
    c = _command(n)
    c.k_n = math.inf
    with pytest.raises(p.NonFinite, match="k_n"):
        p.validate_command(c, n)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_a_value_in_an_unused_slot_or_the_padding_is_refused(n: int) -> None:
    for name, used, length in (
        ("forces_n", 2 * n, 12),
        ("equilibrating_n", 2 * n, 12),
        ("theta_before_rad", n, 6),
        ("theta_rad", n, 6),
    ):
        for index in (used, length - 1):
            for bad in (1e-300, -2.0, math.nan):
                c = _command(n)
                getattr(c, name)[index] = bad
                with pytest.raises(p.UnusedNotZero) as e:
                    p.validate_command(c, n)
                assert (e.value.field, e.value.index) == (name, index)
                assert f"{name}[{index}]" in str(e.value)
    for index in range(7):
        c = _command(n)
        c._pad[index] = 1
        with pytest.raises(p.UnusedNotZero) as e:
            p.validate_command(c, n)
        assert (e.value.field, e.value.index) == ("_pad", index)
    # Minus zero is zero.
    c = _command(n)
    c.forces_n[11] = -0.0
    p.validate_command(c, n)


def test_a_command_for_another_number_of_fingers_is_refused_naming_both() -> None:
    with pytest.raises(p.CountMismatch) as e:
        p.validate_command(_command(2), 3)
    text = str(e.value)
    assert text == (
        "finger count mismatch: this side's scenario has 3 contacts, peer sent n_fingers = 2"
    )
    assert (e.value.found, e.value.expected) == (2, 3)
    # The count is checked after the content: a malformed command is refused for that.
    c = _command(2)
    c.forces_n[0] = math.nan
    with pytest.raises(p.NonFinite):
        p.validate_command(c, 3)


def test_a_sensor_sample_carries_its_header_state_flags_and_count() -> None:
    flags = p.contact_flags([True, True, False], [False, False, True])
    s = p.sensor_sample(7, 123, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], flags, p.PROTOCOL_VERSION, 3)
    raw = bytes(s)
    assert len(raw) == 80
    assert raw[:4] == b"GRSP"
    assert int.from_bytes(raw[4:6], "little") == 2
    assert int.from_bytes(raw[6:8], "little") == p.KIND_SENSOR
    assert int.from_bytes(raw[8:16], "little") == 7
    assert int.from_bytes(raw[16:24], "little") == 123
    assert list(s.state) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert int.from_bytes(raw[72:76], "little") == 0x1 | 0x2 | 0x400
    assert raw[76] == 3
    assert raw[77:80] == b"\0\0\0"


def test_the_topology_is_read_from_the_environment_as_grasp_ipc_does() -> None:
    assert p.Topology.from_env({}) is p.Topology.ONE_HOST
    assert p.Topology.from_env({p.TOPOLOGY_ENV: "one-host"}) is p.Topology.ONE_HOST
    assert p.Topology.from_env({p.TOPOLOGY_ENV: " tunnel\n"}) is p.Topology.TUNNEL
    with pytest.raises(ValueError, match="GRASP_IPC_TOPOLOGY"):
        p.Topology.from_env({p.TOPOLOGY_ENV: "Tunnel"})
    assert p.Topology.ONE_HOST.limits() == (1, 1, 2)
    assert p.Topology.TUNNEL.limits() == (2, 2, 2)
