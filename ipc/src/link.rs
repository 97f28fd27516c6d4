//! Shared-memory transport between `plant-sim` ([`PlantLink`]) and `rt-loop`
//! ([`ControllerLink`]), built on iceoryx2 0.10 (`ipc::Service`).
//!
//! # Services
//!
//! Every run id gets its own four services, so two runs with different ids never cross:
//!
//! | service                       | pattern           | written by | read by    |
//! |-------------------------------|-------------------|------------|------------|
//! | `grasp/<run_id>/sensor`       | publish-subscribe | plant      | controller |
//! | `grasp/<run_id>/command`      | publish-subscribe | controller | plant      |
//! | `grasp/<run_id>/sensor_event` | event             | plant      | controller |
//! | `grasp/<run_id>/command_event`| event             | controller | plant      |
//!
//! A run id is 1 to 64 characters from `[A-Za-z0-9_.-]` (no `/`, so one run's names can never
//! be a prefix trick on another's).
//!
//! Each service admits one writer port, one reader port and two nodes, so a third process
//! that tries to join a running pair fails at `open()` instead of silently stealing samples.
//! With the peer on another host behind an iceoryx2 link tunnel (`GRASP_IPC_TOPOLOGY=tunnel`,
//! [`Topology::Tunnel`]), the tunnel holds a writer and a reader of its own on every service,
//! and the services admit two of each (the local process and the tunnel): to the local process
//! the tunnel's ports are the peer.
//!
//! # Buffers and history
//!
//! The publish-subscribe services keep a history of [`HISTORY_SIZE`] samples and every
//! subscriber has a buffer with safe overflow (the oldest sample is overwritten, a publisher
//! never blocks): [`SENSOR_BUFFER_SIZE`] sensor samples, [`COMMAND_BUFFER_SIZE`] commands. The
//! loop exchanges one sample per period, so a buffer only fills when its reader is several
//! periods late. The history covers samples
//! sent before the reader connected: they are delivered when the writer next updates its
//! connections (in `send`, `wait_for_peer` and while waiting in `try_recv`/`recv_timeout`
//! until the peer is seen).
//!
//! # Waiting
//!
//! Waits end at an absolute deadline on CLOCK_MONOTONIC, in integer nanoseconds
//! (`recv_until_ns`, the clock of `grasp_rt::monotonic_ns`); `recv_timeout` is the same with a
//! deadline `timeout` from now.
//!
//! * [`WaitMode::BusyPoll`]: spins on the subscriber with `core::hint::spin_loop()`; the clock
//!   (the deadline) and the peer's port count are looked at every [`SPIN_CHECK_EVERY`] spins,
//!   not every spin, so that a spin is one look at the subscriber and a sample is seen sooner.
//! * [`WaitMode::Event`]: the reader blocks in `Listener::timed_wait` with the time left. The
//!   event services also emit an event when the peer's notifier is dropped or found dead, so a
//!   reader blocked in `recv_timeout` wakes up when the peer exits. Under
//!   [`Topology::Tunnel`] a single wait lasts at most [`TUNNEL_WAIT_SLICE`]: across the tunnel
//!   a notification may arrive before its sample.
//!
//! The writer notifies the event after every send, and every link always creates its
//! notifier, so a `BusyPoll` writer still wakes an `Event` reader: the two sides may use
//! different wait modes. Without a listener on the other side a notification costs about 15 ns,
//! after the sample is already visible to the peer.
//!
//! # Sending
//!
//! A send writes into a chunk loaned (and written once, so that its cache lines, last read by
//! the peer on its core, are this core's) while the link waited for a sample; it loans on the
//! spot if there was no wait. A received sample is copied out and released at the next
//! receive. So the loan (`Publisher::loan_uninit`) and the release are not on the path from a
//! sample's arrival to its answer; the copies, the validation and the delivery are. Against
//! the plain iceoryx2 ping-pong, which loans and releases on that path, this is what makes the
//! full loop about as fast as the floor (see `benches`, `iceoryx2-raw:busy-poll+ahead`).
//!
//! # Allocation
//!
//! `open()` allocates (names, node, services, ports). After it, grasp-ipc allocates nothing of
//! its own per sample. iceoryx2 0.10 allocates one small object (48 bytes, the
//! reference-counted state of the loaned chunk) inside every `Publisher::loan_uninit`, so each
//! `send` costs exactly one heap allocation and free; 0.10 has no loan-free send. The loan is
//! made ahead (see Sending): by the first look of a wait that finds nothing (`try_recv`,
//! `recv_until_ns`, `recv_timeout`), or by the send itself when it did not wait; apart from it,
//! receiving and waiting are allocation-free, and so is [`PlantLink::peer_connected`].
//! `tests/no_alloc.rs` pins this down. iceoryx2 also allocates once when a connection to a new
//! peer port is established, and its logger formats messages on error paths.
//! [`PlantLink::peer_alive`] reads node state files and allocates: call it after a timeout, not
//! every period.
//!
//! # Threads
//!
//! `ipc::Service` ports are single-threaded: a link is not `Send`. Open it in the thread that
//! uses it.
//!
//! # Shutdown and crashes
//!
//! Dropping a link releases the ports first, then the services, then the node (field order),
//! so a clean exit leaves nothing in shared memory. A process that dies without dropping its
//! link leaves a dead node behind; [`cleanup_dead_nodes`], called by every `open()`, removes
//! such stale resources through iceoryx2's dead-node cleanup.

use core::fmt;
use core::mem::MaybeUninit;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::config::Config;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeState;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::{ConnectionFailure, UpdateConnections};
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::{
    ipc, CallbackProgression, EventId, Node, NodeBuilder, NodeName, PortFactory, ServiceName,
    SignalHandlingMode,
};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::messages::{
    CommandSample, DecodeError, Header, SensorSample, PROTOCOL_VERSION, VERSION_OVERRIDE_ENV,
};

type Svc = ipc::Service;

/// History kept by each publish-subscribe service for a subscriber that connects late.
pub const HISTORY_SIZE: usize = 4;

/// Receive buffer of the controller's sensor subscriber (samples), with safe overflow. A
/// sensor sample older than a few periods carries no news: when the controller stalls, the
/// oldest are overwritten and show up as sequence gaps.
pub const SENSOR_BUFFER_SIZE: usize = 4;

/// Receive buffer of the plant's command subscriber (samples), with safe overflow. Larger than
/// the sensor's for real time: while its sensor is stale the controller sends a safe-hold
/// heartbeat every period, so a plant that stalls for a few periods right after a sample finds
/// the answer followed by several heartbeats; 64 keeps the answer under up to 63 of them (63 ms
/// at 1 kHz) for 8 KiB of shared memory. In lock-step the controller sends one command per
/// sample it answers and no heartbeat (its watchdog runs on the plant's clock), so a lock-step
/// run does not depend on this size.
pub const COMMAND_BUFFER_SIZE: usize = 64;

/// Longest accepted run id.
pub const MAX_RUN_ID_LEN: usize = 64;

/// Event id notified after every sent sample.
pub const SAMPLE_EVENT: EventId = EventId::new(1);
/// Event id emitted by iceoryx2 when the peer's notifier is dropped.
pub const PEER_LEFT_EVENT: EventId = EventId::new(2);
/// Event id emitted by iceoryx2 when the peer's notifier is found dead (during cleanup).
pub const PEER_DEAD_EVENT: EventId = EventId::new(3);
/// Largest event id used on the event services.
pub const EVENT_ID_MAX: usize = 3;

/// Writer ports (publishers, notifiers) admitted on every service ([`Topology::OneHost`]).
pub const MAX_WRITERS: usize = 1;
/// Reader ports (subscribers, listeners) admitted on every service ([`Topology::OneHost`]).
pub const MAX_READERS: usize = 1;
/// Nodes admitted on every service ([`Topology::OneHost`]).
pub const MAX_NODES: usize = 2;
/// Writer ports admitted on every service under [`Topology::Tunnel`]: the local process's and
/// the tunnel's (an iceoryx2 link holds a publisher and a subscriber, a notifier and a
/// listener, on every service it bridges).
pub const TUNNEL_MAX_WRITERS: usize = 2;
/// Reader ports admitted on every service under [`Topology::Tunnel`]: the local process's and
/// the tunnel's.
pub const TUNNEL_MAX_READERS: usize = 2;
/// Nodes admitted on every service under [`Topology::Tunnel`]: the local process and the
/// tunnel.
pub const TUNNEL_MAX_NODES: usize = 2;

/// Environment variable that selects the [`Topology`] when a link is opened: unset or
/// `one-host`, or `tunnel`.
pub const TOPOLOGY_ENV: &str = "GRASP_IPC_TOPOLOGY";

/// Who else is on a run's services, which sets their port limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Topology {
    /// Both processes on one machine: one writer, one reader and two nodes per service, so a
    /// third process that tries to join a running pair fails at `open()`.
    #[default]
    OneHost,
    /// The peer is on another host behind an iceoryx2 link tunnel
    /// (grasp-tunnel, `tunnel/`), which holds a writer and a reader of its own on every
    /// service: two writers, two readers and two nodes per service (the local process and
    /// the tunnel).
    Tunnel,
}

impl Topology {
    /// The value of [`TOPOLOGY_ENV`], as written there.
    pub const fn name(self) -> &'static str {
        match self {
            Topology::OneHost => "one-host",
            Topology::Tunnel => "tunnel",
        }
    }

    /// Reads [`TOPOLOGY_ENV`] (unset: [`Topology::OneHost`]).
    ///
    /// # Errors
    /// [`LinkError::InvalidTopology`] for any other value than `one-host` or `tunnel`.
    pub fn from_env() -> Result<Self, LinkError> {
        match std::env::var_os(TOPOLOGY_ENV) {
            None => Ok(Topology::OneHost),
            Some(raw) => {
                let text = raw.to_string_lossy();
                [Topology::OneHost, Topology::Tunnel]
                    .into_iter()
                    .find(|t| t.name() == text.trim())
                    .ok_or(LinkError::InvalidTopology {
                        value: text.into_owned(),
                    })
            }
        }
    }

    /// Writer ports, reader ports and nodes admitted on every service.
    pub const fn limits(self) -> (usize, usize, usize) {
        match self {
            Topology::OneHost => (MAX_WRITERS, MAX_READERS, MAX_NODES),
            Topology::Tunnel => (TUNNEL_MAX_WRITERS, TUNNEL_MAX_READERS, TUNNEL_MAX_NODES),
        }
    }
}
/// Samples a subscriber may hold at once (each is copied out and released at once).
pub const SUBSCRIBER_MAX_BORROWED_SAMPLES: usize = 1;

/// How long `cleanup_dead_nodes` waits for another process that is cleaning the same node.
const CLEANUP_WAIT: Duration = Duration::from_millis(500);

/// Until the peer is seen, event-mode waits are cut into slices of this length so that the
/// history can be pushed to a late subscriber.
const PEER_POLL_SLICE: Duration = Duration::from_millis(5);

/// Busy-poll iterations between two looks at the clock and at the peer's port count (both
/// also on the first iteration). At about 100 ns a spin, the deadline is kept to a few us.
pub const SPIN_CHECK_EVERY: u32 = 32;

/// Messages that travel over a link (implemented by [`SensorSample`] and [`CommandSample`]).
pub(crate) trait Message:
    Copy + fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static
{
    /// Checks the header and the content.
    fn validate(&self) -> Result<(), DecodeError>;
    /// The receiver's check that the peer's finger count is `expected`.
    fn check_count(&self, expected: usize) -> Result<(), DecodeError>;
    /// The header, for stamping the outgoing version.
    fn header_mut(&mut self) -> &mut Header;
    /// The receive buffer of a subscriber to this message (samples).
    const BUFFER_SIZE: usize;
}

impl Message for SensorSample {
    const BUFFER_SIZE: usize = SENSOR_BUFFER_SIZE;
    fn validate(&self) -> Result<(), DecodeError> {
        SensorSample::validate(self)
    }
    fn check_count(&self, expected: usize) -> Result<(), DecodeError> {
        SensorSample::check_count(self, expected)
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

impl Message for CommandSample {
    const BUFFER_SIZE: usize = COMMAND_BUFFER_SIZE;
    fn validate(&self) -> Result<(), DecodeError> {
        CommandSample::validate(self)
    }
    fn check_count(&self, expected: usize) -> Result<(), DecodeError> {
        CommandSample::check_count(self, expected)
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

/// Lowers iceoryx2's own logging to errors (it otherwise warns that no config file was loaded,
/// which is the intended set-up here). Call once at start-up.
pub fn quiet_transport_logs() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// How a receiver waits for the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Spin on the subscriber (lowest latency, burns a core).
    #[default]
    BusyPoll,
    /// Block on an iceoryx2 event listener that the peer notifies after every send.
    Event,
}

/// An iceoryx2 failure after `open()`. It carries iceoryx2's own (`Copy`) error, so creating
/// it never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransportError {
    /// Loaning a shared-memory sample from the publisher failed.
    Loan(LoanError),
    /// Delivering a sample failed.
    Send(SendError),
    /// Receiving a sample failed.
    Receive(ReceiveError),
    /// Notifying the peer's listener failed.
    Notify(NotifierNotifyError),
    /// Waiting on the event listener failed.
    Wait(ListenerWaitError),
    /// Updating the connections to the peer's ports failed.
    Connection(ConnectionFailure),
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransportError::Loan(e) => write!(f, "loaning a sample failed ({e:?})"),
            TransportError::Send(e) => write!(f, "sending a sample failed ({e:?})"),
            TransportError::Receive(e) => write!(f, "receiving a sample failed ({e:?})"),
            TransportError::Notify(e) => write!(f, "notifying the peer failed ({e:?})"),
            TransportError::Wait(e) => write!(f, "waiting for an event failed ({e:?})"),
            TransportError::Connection(e) => {
                write!(f, "connecting to the peer's ports failed ({e:?})")
            }
        }
    }
}

impl core::error::Error for TransportError {}

/// Errors of the links.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkError {
    /// The run id is empty, too long or contains a character outside `[A-Za-z0-9_.-]`.
    InvalidRunId {
        /// The rejected run id.
        run_id: String,
    },
    /// `GRASP_PROTOCOL_VERSION_OVERRIDE` is set but is not an integer in `0..=65535`.
    InvalidVersionOverride {
        /// The rejected value.
        value: String,
    },
    /// `GRASP_IPC_TOPOLOGY` is set but is neither `one-host` nor `tunnel`.
    InvalidTopology {
        /// The rejected value.
        value: String,
    },
    /// An iceoryx2 call failed while opening the link.
    Setup {
        /// The step that failed.
        step: &'static str,
        /// iceoryx2's error (Debug text, formatted at open time).
        detail: String,
    },
    /// An iceoryx2 call failed after `open()`.
    Transport(TransportError),
    /// A received sample was invalid (wrong magic, version or kind, or a non-finite value).
    Decode(DecodeError),
    /// The peer did not connect within the given time.
    PeerTimeout {
        /// How long `wait_for_peer` waited.
        waited: Duration,
    },
    /// The peer was connected and its writer port has left the service (it exited, or it
    /// died and its stale resources were cleaned up).
    PeerGone,
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::InvalidRunId { run_id } => write!(
                f,
                "invalid run id {run_id:?}: use 1 to {MAX_RUN_ID_LEN} characters from [A-Za-z0-9_.-]"
            ),
            LinkError::InvalidVersionOverride { value } => write!(
                f,
                "invalid {VERSION_OVERRIDE_ENV} value {value:?}: expected an integer in 0..=65535"
            ),
            LinkError::InvalidTopology { value } => write!(
                f,
                "invalid {TOPOLOGY_ENV} value {value:?}: expected one-host or tunnel"
            ),
            LinkError::Setup { step, detail } => {
                write!(f, "iceoryx2 setup failed ({step}): {detail}")
            }
            LinkError::Transport(e) => write!(f, "iceoryx2 transport error: {e}"),
            LinkError::Decode(e) => write!(f, "rejected sample from peer: {e}"),
            LinkError::PeerTimeout { waited } => {
                write!(f, "peer did not connect within {waited:?}")
            }
            LinkError::PeerGone => write!(f, "peer is gone: its writer port left the service"),
        }
    }
}

impl core::error::Error for LinkError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            LinkError::Transport(e) => Some(e),
            LinkError::Decode(e) => Some(e),
            _ => None,
        }
    }
}

impl From<DecodeError> for LinkError {
    fn from(e: DecodeError) -> Self {
        LinkError::Decode(e)
    }
}

impl From<TransportError> for LinkError {
    fn from(e: TransportError) -> Self {
        LinkError::Transport(e)
    }
}

/// Removes the stale resources of every dead iceoryx2 node on this machine (processes that
/// died without dropping their node), using iceoryx2's own dead-node cleanup
/// (`Node::list` + `DeadNodeView::blocking_remove_stale_resources`). Returns how many dead
/// nodes were removed. Never fails: nodes that cannot be removed (e.g. missing permissions)
/// are skipped. Called by every `open()`.
pub fn cleanup_dead_nodes() -> usize {
    let mut cleaned = 0usize;
    let listed = Node::<Svc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.blocking_remove_stale_resources(CLEANUP_WAIT).is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    // A listing failure (permissions, interrupt) only means fewer nodes were cleaned.
    let _ = listed;
    cleaned
}

/// A run id that is unique on this machine: `<pid>-<unix time ns>-<counter>`.
pub fn unique_run_id() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("{}-{nanos}-{n}", std::process::id())
}

fn validate_run_id(run_id: &str) -> Result<(), LinkError> {
    let ok = !run_id.is_empty()
        && run_id.len() <= MAX_RUN_ID_LEN
        && run_id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if ok {
        Ok(())
    } else {
        Err(LinkError::InvalidRunId {
            run_id: run_id.to_owned(),
        })
    }
}

/// Reads the test hook `GRASP_PROTOCOL_VERSION_OVERRIDE` (once per `open()`).
fn version_override_from_env() -> Result<Option<u16>, LinkError> {
    match std::env::var_os(VERSION_OVERRIDE_ENV) {
        None => Ok(None),
        Some(raw) => {
            let text = raw.to_string_lossy();
            match text.trim().parse::<u16>() {
                Ok(v) if v == PROTOCOL_VERSION => Ok(None),
                Ok(v) => Ok(Some(v)),
                Err(_) => Err(LinkError::InvalidVersionOverride {
                    value: text.into_owned(),
                }),
            }
        }
    }
}

fn setup<E: fmt::Debug>(step: &'static str) -> impl FnOnce(E) -> LinkError {
    move |e| LinkError::Setup {
        step,
        detail: format!("{e:?}"),
    }
}

fn service_name(run_id: &str, topic: &str) -> Result<ServiceName, LinkError> {
    ServiceName::new(&format!("grasp/{run_id}/{topic}")).map_err(setup("service name"))
}

fn open_pubsub<T: Message>(
    node: &Node<Svc>,
    run_id: &str,
    topic: &str,
    topology: Topology,
) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, LinkError> {
    let (writers, readers, nodes) = topology.limits();
    node.service_builder(&service_name(run_id, topic)?)
        .publish_subscribe::<T>()
        .max_publishers(writers)
        .max_subscribers(readers)
        .max_nodes(nodes)
        .history_size(HISTORY_SIZE)
        .subscriber_max_buffer_size(T::BUFFER_SIZE)
        .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(setup("open publish-subscribe service"))
}

fn open_event(
    node: &Node<Svc>,
    run_id: &str,
    topic: &str,
    topology: Topology,
) -> Result<event::PortFactory<Svc>, LinkError> {
    let (writers, readers, nodes) = topology.limits();
    node.service_builder(&service_name(run_id, &format!("{topic}_event"))?)
        .event()
        .max_notifiers(writers)
        .max_listeners(readers)
        .max_nodes(nodes)
        .event_id_max_value(EVENT_ID_MAX)
        .disable_notifier_created_event()
        .notifier_dropped_event(PEER_LEFT_EVENT)
        .notifier_dead_event(PEER_DEAD_EVENT)
        .disable_deadline()
        .open_or_create()
        .map_err(setup("open event service"))
}

/// One side of the link: writes `Tx`, reads `Rx`.
///
/// Fields drop in declaration order: ports (writer first, so the peer sees our writer leave
/// before our "notifier dropped" event wakes it), then services, then the node.
struct Endpoint<Tx: Message, Rx: Message> {
    /// The chunk the next `send` writes into, loaned while waiting for a sample (so the loan,
    /// and the allocation iceoryx2 makes in it, happen while the peer works, not between a
    /// sample's arrival and its answer). Dropped first: its chunk belongs to the publisher.
    next_loan: Option<SampleMutUninit<Svc, MaybeUninit<Tx>, ()>>,
    /// The last sample received, held until the next receive: its release (a write the peer's
    /// publisher reads back) then happens after our answer, not between the sample's arrival
    /// and the answer. At most one (the services admit one borrowed sample per subscriber).
    held: Option<Sample<Svc, Rx, ()>>,
    publisher: Publisher<Svc, Tx, ()>,
    subscriber: Subscriber<Svc, Rx, ()>,
    notifier: Notifier<Svc>,
    listener: Option<Listener<Svc>>,
    tx_service: publish_subscribe::PortFactory<Svc, Tx, ()>,
    rx_service: publish_subscribe::PortFactory<Svc, Rx, ()>,
    tx_event: event::PortFactory<Svc>,
    rx_event: event::PortFactory<Svc>,
    node: Node<Svc>,
    run_id: String,
    mode: WaitMode,
    version_override: Option<u16>,
    expected_count: Option<usize>,
    peer_seen: bool,
    topology: Topology,
}

/// How long a link under [`Topology::Tunnel`] keeps its ports when dropped: the tunnel, woken
/// by the last send's notification, forwards what is still on the services (the plant's
/// end-of-run sample) before it sees the process gone and closes its bridges.
pub const TUNNEL_LINGER: Duration = Duration::from_millis(1000);

/// The longest single wait on the listener under [`Topology::Tunnel`]. The tunnel moves a
/// service's samples and its event's notifications over two bridges, one after the other, so on
/// the receiving host a notification may come before the sample it announces: the reader wakes,
/// finds nothing, and would then sleep to its deadline on a notification already used (in
/// lock-step a plant's 100 ms slice, seen as round trips of 50-100 ms). Under the tunnel
/// topology it looks again after at most this long.
pub const TUNNEL_WAIT_SLICE: Duration = Duration::from_micros(500);

impl<Tx: Message, Rx: Message> Drop for Endpoint<Tx, Rx> {
    fn drop(&mut self) {
        if self.topology == Topology::Tunnel {
            std::thread::sleep(TUNNEL_LINGER);
        }
    }
}

impl<Tx: Message, Rx: Message> Endpoint<Tx, Rx> {
    fn open(
        run_id: &str,
        mode: WaitMode,
        role: &str,
        tx_topic: &str,
        rx_topic: &str,
    ) -> Result<Self, LinkError> {
        validate_run_id(run_id)?;
        let version_override = version_override_from_env()?;
        let topology = Topology::from_env()?;

        // A crashed previous run must never block this one.
        cleanup_dead_nodes();

        let node_name =
            NodeName::new(&format!("grasp-{role}-{run_id}")).map_err(setup("node name"))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            // Leave SIGINT/SIGTERM to the application (default disposition): a process killed
            // that way leaves a dead node that the next open() cleans up.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(setup("create node"))?;

        let tx_service = open_pubsub::<Tx>(&node, run_id, tx_topic, topology)?;
        let rx_service = open_pubsub::<Rx>(&node, run_id, rx_topic, topology)?;
        let tx_event = open_event(&node, run_id, tx_topic, topology)?;
        let rx_event = open_event(&node, run_id, rx_topic, topology)?;

        // The listener is created before the subscriber: once the peer sees our subscriber,
        // our listener exists too.
        let listener = match mode {
            WaitMode::Event => Some(
                rx_event
                    .listener_builder()
                    .create()
                    .map_err(setup("create listener"))?,
            ),
            WaitMode::BusyPoll => None,
        };
        let subscriber = rx_service
            .subscriber_builder()
            .buffer_size(Rx::BUFFER_SIZE)
            .create()
            .map_err(setup("create subscriber"))?;
        let notifier = tx_event
            .notifier_builder()
            .default_event_id(SAMPLE_EVENT)
            .create()
            .map_err(setup("create notifier"))?;
        let publisher = tx_service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(setup("create publisher"))?;

        Ok(Self {
            next_loan: publisher.loan_uninit().ok(),
            held: None,
            publisher,
            subscriber,
            notifier,
            listener,
            tx_service,
            rx_service,
            tx_event,
            rx_event,
            node,
            run_id: run_id.to_owned(),
            mode,
            version_override,
            expected_count: None,
            peer_seen: false,
            topology,
        })
    }

    fn send(&mut self, mut sample: Tx) -> Result<(), LinkError> {
        if let Some(version) = self.version_override {
            sample.header_mut().version = version;
        }
        let uninit = match self.next_loan.take() {
            Some(loan) => loan,
            None => self.publisher.loan_uninit().map_err(TransportError::Loan)?,
        };
        uninit
            .write_payload(sample)
            .send()
            .map_err(TransportError::Send)?;
        self.notifier.notify().map_err(TransportError::Notify)?;
        Ok(())
    }

    /// While waiting (nothing received): loan the chunk of the next send if there is none. A
    /// loan failure here shows again, and is reported, in that send's own loan.
    fn prepare_next_send(&mut self) {
        if self.next_loan.is_none() {
            self.next_loan = self.publisher.loan_uninit().ok();
            if let Some(loan) = &mut self.next_loan {
                // Take the chunk's cache lines now: its last reader was the peer, on another
                // core, and the send's copy then writes into this core's cache.
                *loan.payload_mut() = MaybeUninit::zeroed();
            }
        }
    }

    /// Until the peer is seen: push history to a late subscriber and look for the peer.
    fn note_peer(&mut self) -> Result<(), LinkError> {
        if !self.peer_seen {
            self.publisher
                .update_connections()
                .map_err(TransportError::Connection)?;
            if self.peer_connected() {
                self.peer_found()?;
            }
        }
        Ok(())
    }

    /// The peer's ports are all there: connect to them, and wake the peer in case it blocks
    /// on its listener while our history was delivered to it (history delivery does not
    /// notify). The peer creates its listener before its subscriber, so it exists by now.
    fn peer_found(&mut self) -> Result<(), LinkError> {
        self.publisher
            .update_connections()
            .map_err(TransportError::Connection)?;
        self.subscriber
            .update_connections()
            .map_err(TransportError::Connection)?;
        self.notifier.notify().map_err(TransportError::Notify)?;
        self.peer_seen = true;
        Ok(())
    }

    /// True when the peer had connected and its writer port is no longer on the service.
    fn peer_left(&self) -> bool {
        self.peer_seen && self.rx_service.dynamic_config().number_of_publishers() == 0
    }

    fn try_recv(&mut self) -> Result<Option<Rx>, LinkError> {
        self.note_peer()?;
        // One borrowed sample at a time: release the previous one first.
        self.held = None;
        let Some(sample) = self.subscriber.receive().map_err(TransportError::Receive)? else {
            self.prepare_next_send();
            return Ok(None);
        };
        // Copy out of shared memory; the sample is released later (see `held`).
        let value = *sample.payload();
        self.held = Some(sample);
        value.validate()?;
        if let Some(n) = self.expected_count {
            value.check_count(n)?;
        }
        Ok(Some(value))
    }

    /// After the peer left: deliver what is still buffered, then report `PeerGone`.
    fn drain_or_gone(&mut self) -> Result<Option<Rx>, LinkError> {
        match self.try_recv()? {
            Some(v) => Ok(Some(v)),
            None => Err(LinkError::PeerGone),
        }
    }

    fn recv_until_ns(&mut self, deadline_ns: u64) -> Result<Option<Rx>, LinkError> {
        if self.listener.is_none() {
            let mut spins: u32 = 0;
            loop {
                if let Some(v) = self.try_recv()? {
                    return Ok(Some(v));
                }
                if spins.is_multiple_of(SPIN_CHECK_EVERY) {
                    if self.peer_left() {
                        return self.drain_or_gone();
                    }
                    if grasp_rt::monotonic_ns() >= deadline_ns {
                        return Ok(None);
                    }
                }
                spins = spins.wrapping_add(1);
                core::hint::spin_loop();
            }
        }
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            if self.peer_left() {
                return self.drain_or_gone();
            }
            let now = grasp_rt::monotonic_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            let mut slice = Duration::from_nanos(deadline_ns - now);
            if !self.peer_seen {
                slice = slice.min(PEER_POLL_SLICE);
            }
            if self.topology == Topology::Tunnel {
                slice = slice.min(TUNNEL_WAIT_SLICE);
            }
            if let Some(listener) = &self.listener {
                // Sample, peer-left and peer-dead events all just wake us up; the loop then
                // looks at the subscriber and the peer's port count.
                match listener.timed_wait(|_| {}, slice) {
                    Ok(_) => {}
                    // A signal (SIGINT, SIGTERM) cut the wait short: hand control back so the
                    // caller can look at its termination flag.
                    Err(ListenerWaitError::InterruptSignal) => return Ok(None),
                    Err(e) => return Err(TransportError::Wait(e).into()),
                }
            }
        }
    }

    fn peer_connected(&self) -> bool {
        self.tx_service.dynamic_config().number_of_subscribers() > 0
            && self.rx_service.dynamic_config().number_of_publishers() > 0
    }

    fn wait_for_peer(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        loop {
            if self.peer_connected() {
                return self.peer_found();
            }
            if start.elapsed() >= timeout {
                return Err(LinkError::PeerTimeout { waited: timeout });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn peer_alive(&self) -> bool {
        if !self.peer_connected() {
            return false;
        }
        let own = *self.node.id();
        !has_dead_foreign_node(&self.rx_service, own)
            && !has_dead_foreign_node(&self.tx_service, own)
    }
}

/// True when a node other than `own` attached to `service` is dead. If the node list cannot
/// be read, the answer is `false` (the caller's port counts are all we know).
fn has_dead_foreign_node<P: PortFactory<Service = Svc>>(service: &P, own: UniqueNodeId) -> bool {
    let mut dead = false;
    let _ = service.nodes(|state| {
        if matches!(state, NodeState::Dead(_)) && *state.node_id() != own {
            dead = true;
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    dead
}

impl<Tx: Message, Rx: Message> fmt::Debug for Endpoint<Tx, Rx> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Link")
            .field("run_id", &self.run_id)
            .field("mode", &self.mode)
            .field("version_override", &self.version_override)
            .field("expected_count", &self.expected_count)
            .field("peer_seen", &self.peer_seen)
            .field("tx_event", &self.tx_event.name())
            .field("rx_event", &self.rx_event.name())
            .finish_non_exhaustive()
    }
}

macro_rules! link_type {
    (
        $(#[$doc:meta])*
        $name:ident, role = $role:literal, tx = $tx:ty, tx_topic = $tx_topic:literal,
        rx = $rx:ty, rx_topic = $rx_topic:literal
    ) => {
        $(#[$doc])*
        #[derive(Debug)]
        pub struct $name {
            inner: Endpoint<$tx, $rx>,
        }

        impl $name {
            #[doc = concat!(
                "Opens the link for run `run_id`: publishes `", stringify!($tx),
                "` on `grasp/<run_id>/", $tx_topic, "` and subscribes `", stringify!($rx),
                "` on `grasp/<run_id>/", $rx_topic, "`.\n\n",
                "Cleans up dead nodes first, reads `GRASP_PROTOCOL_VERSION_OVERRIDE` and ",
                "`GRASP_IPC_TOPOLOGY` ([`Topology`]) once, ",
                "creates the node, the four services and the ports. Allocates; the per-sample ",
                "calls do not (see the module documentation for iceoryx2's one allocation per loan)."
            )]
            pub fn open(run_id: &str, mode: WaitMode) -> Result<Self, LinkError> {
                Ok(Self {
                    inner: Endpoint::open(run_id, mode, $role, $tx_topic, $rx_topic)?,
                })
            }

            /// Sends one sample (zero-copy: `write_payload` into the chunk loaned ahead, see the
            /// module documentation, then `send`) and notifies the peer's listener. The sample is not validated here (the receiver does); its header
            /// version is replaced only under the `GRASP_PROTOCOL_VERSION_OVERRIDE` test hook.
            /// A sample sent while no peer is connected is kept in the service history
            /// ([`HISTORY_SIZE`]). iceoryx2 0.10 allocates one 48-byte object inside each loan,
            /// so each send allocates once (see the module documentation).
            pub fn send(&mut self, sample: $tx) -> Result<(), LinkError> {
                self.inner.send(sample)
            }

            /// From now on, refuse every received sample whose finger count (`n_contacts`,
            /// `n_fingers`) is not `n`, this side's scenario's number of contacts, with
            /// [`DecodeError::CountMismatch`] (after the sample's own validation). Without
            /// it any count of `2..=6` is accepted.
            pub fn expect_count(&mut self, n: usize) {
                self.inner.expected_count = Some(n);
            }

            /// Returns the oldest unread sample, validated (and its count checked, see
            /// [`Self::expect_count`]), or `None`. An invalid sample is consumed and reported
            /// as [`LinkError::Decode`].
            pub fn try_recv(&mut self) -> Result<Option<$rx>, LinkError> {
                self.inner.try_recv()
            }

            /// Waits at most `timeout` for the next sample: [`Self::recv_until_ns`] with the
            /// deadline `timeout` from now.
            pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<$rx>, LinkError> {
                let timeout_ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
                self.inner
                    .recv_until_ns(grasp_rt::monotonic_ns().saturating_add(timeout_ns))
            }

            /// Waits until CLOCK_MONOTONIC reads `deadline_ns` at the latest for the next
            /// sample (busy poll or event, see [`WaitMode`]). `Ok(None)` at the deadline (a
            /// deadline already past still looks once); [`LinkError::PeerGone`] once the peer's
            /// writer has left and nothing is buffered any more. A peer that crashed keeps its
            /// ports until cleaned up, so after a timeout ask [`Self::peer_alive`].
            pub fn recv_until_ns(&mut self, deadline_ns: u64) -> Result<Option<$rx>, LinkError> {
                self.inner.recv_until_ns(deadline_ns)
            }

            /// Waits (sleeping 1 ms between checks) until the peer's subscriber and publisher
            /// are on the services, then connects to them.
            pub fn wait_for_peer(&mut self, timeout: Duration) -> Result<(), LinkError> {
                self.inner.wait_for_peer(timeout)
            }

            /// True when the peer's subscriber and publisher are on the services (two atomic
            /// loads, no allocation). Stays true for a crashed peer until its stale resources
            /// are cleaned up; see [`Self::peer_alive`].
            pub fn peer_connected(&self) -> bool {
                self.inner.peer_connected()
            }

            /// True when the peer is connected and no node attached to this link's services
            /// (other than our own) is dead. Detects a crashed (e.g. killed) peer. Reads node
            /// state files and allocates: call it after a timeout, not every period.
            pub fn peer_alive(&self) -> bool {
                self.inner.peer_alive()
            }

            /// The run id this link was opened with.
            pub fn run_id(&self) -> &str {
                &self.inner.run_id
            }

            /// The wait mode this link was opened with.
            pub fn wait_mode(&self) -> WaitMode {
                self.inner.mode
            }

            /// The protocol version stamped into outgoing headers ([`PROTOCOL_VERSION`]
            /// unless the `GRASP_PROTOCOL_VERSION_OVERRIDE` test hook is set).
            pub fn outgoing_version(&self) -> u16 {
                self.inner.version_override.unwrap_or(PROTOCOL_VERSION)
            }
        }
    };
}

link_type!(
    /// The plant side: publishes [`SensorSample`], subscribes [`CommandSample`].
    PlantLink, role = "plant", tx = SensorSample, tx_topic = "sensor",
    rx = CommandSample, rx_topic = "command"
);

link_type!(
    /// The controller side: subscribes [`SensorSample`], publishes [`CommandSample`].
    ControllerLink, role = "controller", tx = CommandSample, tx_topic = "command",
    rx = SensorSample, rx_topic = "sensor"
);
