"""The plant's end of the link: its services have exactly the contract's settings."""

from __future__ import annotations

import os
from typing import Any

import iceoryx2 as iox2
import pytest

from grasp_mujoco import protocol as p
from grasp_mujoco.link import LinkError, PlantLink, WaitMode, validate_run_id

RUN = f"pytest-link-{os.getpid()}"


def _event_id(e: Any) -> int | None:
    return None if e is None else int(e.as_value)


def test_run_ids_are_checked_as_grasp_ipc_does() -> None:
    validate_run_id("a-Z_0.9")
    validate_run_id("x" * 64)
    for bad in ("", "x" * 65, "a/b", "a b", "é"):
        with pytest.raises(LinkError):
            validate_run_id(bad)


def test_the_version_hook_is_read_at_open(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(p.VERSION_OVERRIDE_ENV, "7")
    with PlantLink(RUN + "-v", WaitMode.BUSY_POLL, 2) as link:
        assert link.outgoing_version == 7
    monkeypatch.setenv(p.VERSION_OVERRIDE_ENV, "seven")
    with pytest.raises(LinkError, match="seven"):
        PlantLink(RUN + "-w", WaitMode.BUSY_POLL, 2)


def test_a_plant_has_two_to_six_fingers() -> None:
    for n in (1, 7):
        with pytest.raises(LinkError, match=str(n)):
            PlantLink(RUN + "-n", WaitMode.BUSY_POLL, n)


def test_the_services_it_creates_are_those_of_the_layout(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(p.TOPOLOGY_ENV, raising=False)
    layout = p.load_layout()
    with PlantLink(RUN, WaitMode.EVENT, 3) as link:
        assert link.outgoing_version == p.PROTOCOL_VERSION
        assert not link.peer_connected()
        node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        for svc in layout["services"]:
            name = iox2.ServiceName.new(svc["name"].replace("{run_id}", RUN))
            if svc["pattern"] == "publish_subscribe":
                payload = {t.type_name(): t for t in (p.SensorSample, p.CommandSample)}[
                    svc["payload_type_name"]
                ]
                # open() compares the payload's type name, size and alignment with the
                # service's: it succeeds only for the type of the layout.
                cfg = node.service_builder(name).publish_subscribe(payload).open().static_config
                assert cfg.max_publishers == svc["max_publishers"]
                assert cfg.max_subscribers == svc["max_subscribers"]
                assert cfg.max_nodes == svc["max_nodes"]
                assert cfg.history_size == svc["history_size"]
                assert cfg.subscriber_max_buffer_size == svc["subscriber_max_buffer_size"]
                assert cfg.subscriber_max_borrowed_samples == svc["subscriber_max_borrowed_samples"]
                assert cfg.has_safe_overflow == svc["safe_overflow"]
            else:
                cfg = node.service_builder(name).event().open().static_config
                assert cfg.max_notifiers == svc["max_notifiers"]
                assert cfg.max_listeners == svc["max_listeners"]
                assert cfg.max_nodes == svc["max_nodes"]
                assert cfg.event_id_max_value == svc["event_id_max_value"]
                assert _event_id(cfg.notifier_created_event) == svc["notifier_created_event"]
                assert _event_id(cfg.notifier_dropped_event) == svc["notifier_dropped_event"]
                assert _event_id(cfg.notifier_dead_event) == svc["notifier_dead_event"]
        del node


def tunnel_limits() -> tuple[int, int, int]:
    """The tunnel topology's writers, readers and nodes, as protocol-layout.json has them from
    ipc/src/link.rs."""
    c = p.load_layout()["constants"]
    return (c["tunnel_max_writers"], c["tunnel_max_readers"], c["tunnel_max_nodes"])


@pytest.mark.parametrize("topology", ["one-host", "tunnel", None])
def test_the_topology_sets_the_port_limits_of_every_service(
    monkeypatch: pytest.MonkeyPatch, topology: str | None
) -> None:
    if topology is None:
        monkeypatch.delenv(p.TOPOLOGY_ENV, raising=False)
    else:
        monkeypatch.setenv(p.TOPOLOGY_ENV, topology)
    layout = p.load_layout()
    want = tunnel_limits() if topology == "tunnel" else (p.MAX_WRITERS, p.MAX_READERS, p.MAX_NODES)
    # The one-host numbers are the layout's services' own.
    if topology != "tunnel":
        svc = layout["services"][0]
        assert want == (svc["max_publishers"], svc["max_subscribers"], svc["max_nodes"])
    rid = f"{RUN}-topo-{topology}"
    link = PlantLink(rid, WaitMode.BUSY_POLL, 2)
    try:
        assert link.topology.limits() == want
        node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        for svc in layout["services"]:
            name = iox2.ServiceName.new(svc["name"].replace("{run_id}", rid))
            if svc["pattern"] == "publish_subscribe":
                payload = {t.type_name(): t for t in (p.SensorSample, p.CommandSample)}[
                    svc["payload_type_name"]
                ]
                cfg = node.service_builder(name).publish_subscribe(payload).open().static_config
                got = (cfg.max_publishers, cfg.max_subscribers, cfg.max_nodes)
                # Everything else is the one-host setting.
                assert cfg.history_size == svc["history_size"]
                assert cfg.subscriber_max_buffer_size == svc["subscriber_max_buffer_size"]
            else:
                cfg = node.service_builder(name).event().open().static_config
                got = (cfg.max_notifiers, cfg.max_listeners, cfg.max_nodes)
                assert cfg.event_id_max_value == svc["event_id_max_value"]
            assert got == want, svc["name"]
        del node
    finally:
        link.topology = p.Topology.ONE_HOST  # no linger in a unit test
        link.close()


def test_an_unknown_topology_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(p.TOPOLOGY_ENV, "two-hosts")
    with pytest.raises(LinkError, match="GRASP_IPC_TOPOLOGY"):
        PlantLink(RUN + "-t", WaitMode.BUSY_POLL, 2)


def test_a_tunnel_link_keeps_its_ports_for_the_linger_when_closed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import time

    monkeypatch.setenv(p.TOPOLOGY_ENV, "tunnel")
    link = PlantLink(RUN + "-linger", WaitMode.BUSY_POLL, 2)
    t = time.monotonic()
    link.close()
    assert time.monotonic() - t >= p.TUNNEL_LINGER_S
