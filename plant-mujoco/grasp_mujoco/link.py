"""The plant's end of the grasp link over iceoryx2 (PROTOCOL.md), as ``grasp_ipc::PlantLink``.

Publishes :class:`~grasp_mujoco.protocol.SensorSample` on ``grasp/<run_id>/sensor``, subscribes
:class:`~grasp_mujoco.protocol.CommandSample` on ``grasp/<run_id>/command``, notifies
``grasp/<run_id>/sensor_event`` after every send and (in the event wait mode) listens on
``grasp/<run_id>/command_event``. Services are opened or created with exactly the settings of
ipc/src/link.rs, so either side may start first; ``GRASP_IPC_TOPOLOGY=tunnel`` gives them the
port limits of grasp-ipc's tunnel topology (the peer behind an iceoryx2 link tunnel).
"""

from __future__ import annotations

import ctypes
import enum
import os
import re
import time
from collections.abc import Callable
from typing import Any

import iceoryx2 as iox2

from . import protocol as p

_RUN_ID = re.compile(rf"^[A-Za-z0-9_.-]{{1,{p.MAX_RUN_ID_LEN}}}$")

_CLEANUP_WAIT = iox2.Duration.from_millis(500)
_PEER_POLL_SLICE_S = 0.005
_PEER_CHECK_SPINS = 64


class WaitMode(enum.Enum):
    """How the plant waits for a command (``grasp_ipc::WaitMode``)."""

    BUSY_POLL = "busy-poll"
    EVENT = "event"


class LinkError(Exception):
    """A failure of the link."""


class PeerTimeout(LinkError):
    """The controller did not connect in time."""


class PeerGone(LinkError):
    """The controller was connected and its writer port has left the service."""


class Refused(LinkError):
    """A received command was refused (its :class:`~grasp_mujoco.protocol.DecodeError`)."""

    def __init__(self, error: p.DecodeError) -> None:
        super().__init__(str(error))
        self.error = error


def validate_run_id(run_id: str) -> None:
    """Raises :class:`LinkError` unless the run id is 1 to 64 characters of ``[A-Za-z0-9_.-]``."""
    if not _RUN_ID.match(run_id):
        raise LinkError(
            f"invalid run id {run_id!r}: use 1 to {p.MAX_RUN_ID_LEN} characters from [A-Za-z0-9_.-]"
        )


def version_override_from_env() -> int | None:
    """The version stamped instead of PROTOCOL_VERSION under the test hook, if set."""
    raw = os.environ.get(p.VERSION_OVERRIDE_ENV)
    if raw is None:
        return None
    try:
        v = int(raw.strip())
    except ValueError as e:
        raise LinkError(f"invalid {p.VERSION_OVERRIDE_ENV} value {raw!r}") from e
    if not 0 <= v <= 0xFFFF:
        raise LinkError(f"invalid {p.VERSION_OVERRIDE_ENV} value {raw!r}")
    return None if v == p.PROTOCOL_VERSION else v


def cleanup_dead_nodes() -> int:
    """Removes the stale resources of every dead iceoryx2 node; returns how many were removed."""
    cleaned = 0
    try:
        states = iox2.Node.list(iox2.ServiceType.Ipc, iox2.config.global_config())
    except Exception:  # a listing failure only means fewer nodes are cleaned
        return 0
    for state in states:
        if isinstance(state, iox2.NodeState.Dead):
            try:
                state._0.blocking_remove_stale_resources(_CLEANUP_WAIT)
                cleaned += 1
            except Exception:  # e.g. missing permissions: skipped, as in grasp-ipc
                pass
    return cleaned


def _has_dead_foreign_node(service: Any, own: Any) -> bool:
    """A node other than ``own`` attached to ``service`` is dead (False when unreadable)."""
    try:
        states = service.nodes
    except Exception:
        return False
    own_value = own.value
    return any(
        isinstance(state, iox2.NodeState.Dead) and state._0.id.value != own_value
        for state in states
    )


def open_pubsub(
    node: Any,
    name: iox2.ServiceName,
    payload: type[ctypes.Structure],
    buffer: int,
    topology: p.Topology,
) -> Any:
    """Opens or creates a publish-subscribe service with the settings of ipc/src/link.rs."""
    writers, readers, nodes = topology.limits()
    return (
        node.service_builder(name)
        .publish_subscribe(payload)
        .max_publishers(writers)
        .max_subscribers(readers)
        .max_nodes(nodes)
        .history_size(p.HISTORY_SIZE)
        .subscriber_max_buffer_size(buffer)
        .subscriber_max_borrowed_samples(p.SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(True)
        .open_or_create()
    )


def open_event(node: Any, name: iox2.ServiceName, topology: p.Topology) -> Any:
    """Opens or creates an event service with the settings of ipc/src/link.rs."""
    writers, readers, nodes = topology.limits()
    return (
        node.service_builder(name)
        .event()
        .max_notifiers(writers)
        .max_listeners(readers)
        .max_nodes(nodes)
        .event_id_max_value(p.EVENT_ID_MAX)
        .disable_notifier_created_event()
        .notifier_dropped_event(iox2.EventId.new(p.PEER_LEFT_EVENT))
        .notifier_dead_event(iox2.EventId.new(p.PEER_DEAD_EVENT))
        .disable_deadline()
        .open_or_create()
    )


class PlantLink:
    """The plant side: publishes sensor samples, subscribes commands."""

    def __init__(self, run_id: str, wait: WaitMode, n_fingers: int) -> None:
        """Opens the plant's end of run ``run_id``; commands for another number of fingers than
        ``n_fingers`` (the scenario's contacts) are refused."""
        validate_run_id(run_id)
        if not p.MIN_FINGERS <= n_fingers <= p.MAX_FINGERS:
            raise LinkError(
                f"a plant has {p.MIN_FINGERS} to {p.MAX_FINGERS} fingers, not {n_fingers}"
            )
        self.run_id = run_id
        self.n_fingers = n_fingers
        self.wait = wait
        self.version_override = version_override_from_env()
        try:
            self.topology = p.Topology.from_env()
        except ValueError as e:
            raise LinkError(str(e)) from None
        self.peer_seen = False
        cleanup_dead_nodes()
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(f"grasp-plant-{run_id}"))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        try:
            self.tx_service = self._pubsub("sensor", p.SensorSample, p.SENSOR_BUFFER_SIZE)
            self.rx_service = self._pubsub("command", p.CommandSample, p.COMMAND_BUFFER_SIZE)
            self.tx_event = self._event("sensor_event")
            self.rx_event = self._event("command_event")
        except Exception as e:  # iceoryx2's open errors: the peer created other settings
            writers, readers, nodes = self.topology.limits()
            raise LinkError(
                f"opening the services of run {run_id} failed: {e} (this side asks for "
                f"{writers} writers, {readers} readers and {nodes} nodes per service, the "
                f"{self.topology.value} topology of {p.TOPOLOGY_ENV})"
            ) from None
        # The listener before the subscriber: once the peer sees our subscriber, our listener
        # exists too.
        self.listener = (
            self.rx_event.listener_builder().create() if wait is WaitMode.EVENT else None
        )
        self.subscriber = (
            self.rx_service.subscriber_builder().buffer_size(p.COMMAND_BUFFER_SIZE).create()
        )
        self.notifier = (
            self.tx_event.notifier_builder()
            .default_event_id(iox2.EventId.new(p.SAMPLE_EVENT))
            .create()
        )
        self.publisher = self.tx_service.publisher_builder().max_loaned_samples(1).create()

    def _name(self, topic: str) -> iox2.ServiceName:
        return iox2.ServiceName.new(f"grasp/{self.run_id}/{topic}")

    def _pubsub(self, topic: str, payload: type[ctypes.Structure], buffer: int) -> Any:
        return open_pubsub(self.node, self._name(topic), payload, buffer, self.topology)

    def _event(self, topic: str) -> Any:
        return open_event(self.node, self._name(topic), self.topology)

    @property
    def outgoing_version(self) -> int:
        """The protocol version stamped into outgoing headers."""
        return p.PROTOCOL_VERSION if self.version_override is None else self.version_override

    def close(self) -> None:
        """Releases the ports (writer first), the services, then the node. Under the tunnel
        topology the ports stay for :data:`~grasp_mujoco.protocol.TUNNEL_LINGER_S` first, so the
        tunnel forwards what is still on the services (as grasp-ipc's links do)."""
        if self.topology.linger_s > 0.0 and getattr(self, "publisher", None) is not None:
            time.sleep(self.topology.linger_s)
        for name in (
            "publisher",
            "subscriber",
            "notifier",
            "listener",
            "tx_service",
            "rx_service",
            "tx_event",
            "rx_event",
            "node",
        ):
            obj = getattr(self, name, None)
            if obj is not None and hasattr(obj, "delete"):
                obj.delete()
            setattr(self, name, None)

    def __enter__(self) -> PlantLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, sample: p.SensorSample) -> None:
        """Publishes one sample and notifies the controller's listener."""
        if self.version_override is not None:
            sample.header.version = self.version_override
        self.publisher.loan_uninit().write_payload(sample).send()
        self.notifier.notify()

    def peer_connected(self) -> bool:
        """The controller's subscriber and publisher are on the services."""
        subscribers: int = self.tx_service.dynamic_config.number_of_subscribers
        publishers: int = self.rx_service.dynamic_config.number_of_publishers
        return subscribers > 0 and publishers > 0

    def peer_alive(self) -> bool:
        """Connected, and no node on our services but ours is dead (reads node files)."""
        if not self.peer_connected():
            return False
        own = self.node.id
        return not (
            _has_dead_foreign_node(self.rx_service, own)
            or _has_dead_foreign_node(self.tx_service, own)
        )

    def _peer_found(self) -> None:
        self.publisher.update_connections()
        self.notifier.notify()
        self.peer_seen = True

    def _note_peer(self) -> None:
        if not self.peer_seen:
            self.publisher.update_connections()
            if self.peer_connected():
                self._peer_found()

    def _peer_left(self) -> bool:
        publishers: int = self.rx_service.dynamic_config.number_of_publishers
        return self.peer_seen and publishers == 0

    def wait_for_peer(self, timeout_s: float, stop: Callable[[], bool] = lambda: False) -> bool:
        """Waits (1 ms sleeps) until the controller's ports are on the services; False when
        ``stop()`` said so first."""
        until = time.monotonic() + timeout_s
        while not self.peer_connected():
            if stop():
                return False
            if time.monotonic() >= until:
                raise PeerTimeout(f"the controller did not connect within {timeout_s} s")
            time.sleep(0.001)
        self._peer_found()
        return True

    def try_recv(self) -> p.CommandSample | None:
        """The oldest unread command, validated, or None; a refused one raises :class:`Refused`."""
        self._note_peer()
        sample = self.subscriber.receive()
        if sample is None:
            return None
        value = p.CommandSample.from_buffer_copy(sample.payload().contents)
        sample.delete()
        try:
            p.validate_command(value, self.n_fingers)
        except p.DecodeError as e:
            raise Refused(e) from None
        return value

    def _drain_or_gone(self) -> p.CommandSample:
        c = self.try_recv()
        if c is None:
            raise PeerGone("the controller is gone: its writer port left the service")
        return c

    def recv_timeout(self, timeout_s: float) -> p.CommandSample | None:
        """Waits at most ``timeout_s`` for a command (busy poll or event); None on timeout."""
        start = time.monotonic()
        if self.listener is None:
            spins = 0
            while True:
                c = self.try_recv()
                if c is not None:
                    return c
                spins += 1
                if spins % _PEER_CHECK_SPINS == 0 and self._peer_left():
                    return self._drain_or_gone()
                if time.monotonic() - start >= timeout_s:
                    return None
        # Across the tunnel a notification may come before its sample (grasp-ipc's
        # TUNNEL_WAIT_SLICE). A woken reader that finds nothing then sleeps in steps of that
        # slice instead of waiting on the listener again: the binding's timed_wait overshoots
        # short timeouts by milliseconds (measured here: 8 ms for 0.5 ms).
        poll_s = None
        while True:
            c = self.try_recv()
            if c is not None:
                return c
            if self._peer_left():
                return self._drain_or_gone()
            elapsed = time.monotonic() - start
            if elapsed >= timeout_s:
                return None
            slice_s = timeout_s - elapsed
            if not self.peer_seen:
                slice_s = min(slice_s, _PEER_POLL_SLICE_S)
            if poll_s is not None:
                time.sleep(min(slice_s, poll_s))
                continue
            try:
                woke = self.listener.timed_wait(iox2.Duration.from_secs_f64(slice_s))
                if woke:
                    poll_s = self.topology.wait_slice_s
            except iox2.ListenerWaitError as e:
                if "InterruptSignal" in repr(e):
                    # A signal cut the wait short: hand control back, so the caller can look at
                    # its termination flag.
                    return None
                raise LinkError(f"waiting for an event failed: {e!r}") from e
