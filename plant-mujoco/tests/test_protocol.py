"""The ctypes mirror of the wire format against the layout the Rust test generates."""

from __future__ import annotations

import copy
import ctypes
import math

import pytest

from grasp_mujoco import protocol as p


def test_the_mirror_matches_the_rust_layout() -> None:
    assert p.check_layout(p.load_layout()) == []


def test_sizes_offsets_and_type_names_are_the_published_ones() -> None:
    assert ctypes.sizeof(p.Header) == 8
    assert ctypes.sizeof(p.SensorSample) == 80
    assert ctypes.sizeof(p.CommandSample) == 128
    assert ctypes.alignment(p.SensorSample) == ctypes.alignment(p.CommandSample) == 8
    assert p.SensorSample.state.offset == 24
    assert p.SensorSample.contact_flags.offset == 72
    assert p.CommandSample.k_n.offset == 80
    assert p.CommandSample.compute_ns.offset == 124
    assert p.SensorSample.type_name() == "grasp_ipc::SensorSample"
    assert p.CommandSample.type_name() == "grasp_ipc::CommandSample"
    assert p.MAGIC.to_bytes(4, "little") == b"GRSP"


def test_a_drifted_layout_is_reported_field_by_field() -> None:
    layout = p.load_layout()
    drifted = copy.deepcopy(layout)
    fields = drifted["types"]["grasp_ipc::CommandSample"]["fields"]
    next(f for f in fields if f["name"] == "k_n")["offset"] = 88
    drifted["constants"]["command_buffer_size"] = 32
    drifted["services"][0]["payload_type_name"] = "grasp_ipc::Other"
    drifted["protocol_version"] = 2
    problems = p.check_layout(drifted)
    assert any("k_n offset" in m for m in problems), problems
    assert any(m.startswith("constants") for m in problems), problems
    assert any("unknown payload" in m for m in problems), problems
    assert any(m.startswith("protocol_version") for m in problems), problems


def test_the_installed_binding_is_the_contract_version() -> None:
    assert (
        p.installed_iceoryx2_version() == p.ICEORYX2_VERSION == p.load_layout()["iceoryx2_version"]
    )


def _command() -> p.CommandSample:
    c = p.CommandSample()
    c.header.magic = p.MAGIC
    c.header.version = p.PROTOCOL_VERSION
    c.header.kind = p.KIND_COMMAND
    c.seq = 3
    c.forces_n[0] = 1.0
    return c


def test_a_valid_command_passes_and_bad_ones_are_refused_by_reason() -> None:
    p.validate_command(_command())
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
    for name in ("forces_n", "equilibrating_n", "theta_before_rad", "theta_rad"):
        c = _command()
        getattr(c, name)[1] = math.nan
        with pytest.raises(p.NonFinite, match=name):
            p.validate_command(c)
    c = _command()
    c.k_n = math.inf
    with pytest.raises(p.NonFinite, match="k_n"):
        p.validate_command(c)


def test_a_sensor_sample_carries_its_header_state_and_flags() -> None:
    s = p.sensor_sample(7, 123, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], p.CONTACT1_TOUCHING, 1)
    raw = bytes(s)
    assert raw[:4] == b"GRSP"
    assert int.from_bytes(raw[4:6], "little") == p.PROTOCOL_VERSION
    assert int.from_bytes(raw[6:8], "little") == p.KIND_SENSOR
    assert int.from_bytes(raw[8:16], "little") == 7
    assert list(s.state) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert int.from_bytes(raw[72:76], "little") == p.CONTACT1_TOUCHING
    assert raw[76:80] == b"\0\0\0\0"
