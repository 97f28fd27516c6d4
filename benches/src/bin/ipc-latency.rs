//! `ipc-latency`: round trips between two processes pinned to two cores.
//!
//! This process plays the plant: it sends an 80-byte sensor sample and waits for the 128-byte
//! command that answers it, timing each round trip with the monotonic clock into an HDR
//! histogram. The peer is, in turn:
//!
//! | transport      | peer                                                           |
//! |----------------|----------------------------------------------------------------|
//! | `grasp-loop`   | the real `rt-loop` binary over grasp-ipc (controller step inside) |
//! | `iceoryx2-raw` | this binary re-executed as a bare iceoryx2 echo (the floor)    |
//! | `uds`          | this binary as a Unix datagram socket loop (controller step inside) |
//! | `udp`          | this binary as a UDP loopback socket loop (controller step inside) |
//!
//! Each transport runs with spinning receivers (busy-poll; for sockets a non-blocking `recv`
//! in a loop) and with blocking ones (iceoryx2 event listener; blocking `recv`). The raw
//! iceoryx2 floor also runs busy-poll with one event notification per send, which is what
//! grasp-ipc does so that an event-mode peer can always be woken, and busy-poll `+ahead`: the
//! way grasp-ipc uses a port, the next send's chunk loaned while waiting and a received sample
//! released after the answer (the plain floor loans and releases between a sample and its
//! answer). The loop's goal is stated against the plain floor; `+ahead` shows how much of the
//! difference is the transport's use and how much the controller.
//!
//! The parent is pinned to `--parent-cpu` (0), the peer to `--child-cpu` (1), both ask for
//! SCHED_FIFO `--fifo` (80) and mlockall; refusals are reported in the JSON.
//!
//! `ipc-latency --quick --json FILE` is the short run; the full run does 100,000 timed round
//! trips per case after a warm-up.

use std::io::{BufRead, BufReader, Write};
use std::mem::MaybeUninit;
use std::net::UdpSocket;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use benches::paths;
use benches::problems::problem_set;
use benches::stats::{latency_histogram, record, summary};
use benches::wire::{
    decode_command, decode_sensor, encode_command, encode_sensor, COMMAND_BYTES, SENSOR_BYTES,
};
use benches::{machine, BenchError};
use clap::{Parser, ValueEnum};
use grasp_core::controller::Controller;
use grasp_core::gains;
use grasp_ipc::{CommandSample, PlantLink, SensorSample, WaitMode, END_OF_RUN};
use grasp_rt::{self as rt, RtGrant};
use hdrhistogram::Histogram;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{ipc, Node, NodeBuilder, PortFactory, ServiceName, SignalHandlingMode};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use serde_json::{json, Value};

/// IPC round-trip latency: the full controller loop against the raw iceoryx2 floor, a Unix
/// domain socket and UDP on loopback, busy-poll and blocking, on two pinned cores.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Short run for CI (5,000 round trips per case).
    #[arg(long)]
    quick: bool,
    /// Write the results (JSON) to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Timed round trips per case (default 100,000; 5,000 with --quick).
    #[arg(long)]
    round_trips: Option<u64>,
    /// Untimed warm-up round trips per case (default 10,000; 500 with --quick).
    #[arg(long)]
    warmup: Option<u64>,
    /// Run only these cases, comma-separated `transport:mode` (e.g. `uds:blocking,udp`).
    #[arg(long)]
    only: Option<String>,
    /// The rt-loop binary (default: next to this binary).
    #[arg(long)]
    rt_loop: Option<PathBuf>,
    /// Scenario for rt-loop (default: scenarios/paper.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// SCHED_FIFO priority for both processes (0: none).
    #[arg(long, default_value_t = 80)]
    fifo: i32,
    /// CPU of this (plant) process.
    #[arg(long, default_value_t = 0)]
    parent_cpu: usize,
    /// CPU of the peer process.
    #[arg(long, default_value_t = 1)]
    child_cpu: usize,
    /// Internal: run as the echo peer of this transport.
    #[arg(long, hide = true, value_enum)]
    child: Option<ChildKind>,
    /// Internal: the peer's receive mode.
    #[arg(long, hide = true, value_enum, default_value_t = Wake::Spin)]
    wake: Wake,
    /// Internal: notify an event after each send in busy-poll mode.
    #[arg(long, hide = true)]
    notify: bool,
    /// Internal: loan the next chunk while waiting, release a sample after the answer.
    #[arg(long, hide = true)]
    ahead: bool,
    /// Internal: iceoryx2 run id, or the parent's socket address.
    #[arg(long, hide = true)]
    addr: Option<String>,
    /// Internal: the peer's own socket path (Unix datagram).
    #[arg(long, hide = true)]
    own: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ChildKind {
    Iox,
    Uds,
    Udp,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Wake {
    Spin,
    Block,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Transport {
    GraspLoop,
    IoxRaw,
    Uds,
    Udp,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Self::GraspLoop => "grasp-loop",
            Self::IoxRaw => "iceoryx2-raw",
            Self::Uds => "uds",
            Self::Udp => "udp",
        }
    }
    fn describe(self) -> &'static str {
        match self {
            Self::GraspLoop => "plant over grasp-ipc to the real rt-loop binary (validation, peer checks, controller step)",
            Self::IoxRaw => "bare iceoryx2 publish-subscribe ping-pong, no validation, no controller: the floor (+ahead: the next chunk loaned while waiting, a sample released after the answer, as grasp-ipc does)",
            Self::Uds => "Unix datagram socket, hand-rolled byte encoding, controller step in the peer",
            Self::Udp => "UDP on 127.0.0.1, hand-rolled byte encoding, controller step in the peer",
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Case {
    transport: Transport,
    wake: Wake,
    notify: bool,
    ahead: bool,
}

impl Case {
    fn mode(&self) -> &'static str {
        match (self.transport, self.wake, self.notify, self.ahead) {
            (Transport::Uds | Transport::Udp, Wake::Block, _, _) => "blocking",
            (_, Wake::Block, _, _) => "event",
            (_, Wake::Spin, true, _) => "busy-poll+notify",
            (_, Wake::Spin, false, true) => "busy-poll+ahead",
            (_, Wake::Spin, false, false) => "busy-poll",
        }
    }
    fn label(&self) -> String {
        format!("{}:{}", self.transport.name(), self.mode())
    }
}

const ALL_CASES: [Case; 10] = [
    Case {
        transport: Transport::GraspLoop,
        wake: Wake::Spin,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::IoxRaw,
        wake: Wake::Spin,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::IoxRaw,
        wake: Wake::Spin,
        notify: true,
        ahead: false,
    },
    Case {
        transport: Transport::IoxRaw,
        wake: Wake::Spin,
        notify: false,
        ahead: true,
    },
    Case {
        transport: Transport::Uds,
        wake: Wake::Spin,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::Udp,
        wake: Wake::Spin,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::GraspLoop,
        wake: Wake::Block,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::IoxRaw,
        wake: Wake::Block,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::Uds,
        wake: Wake::Block,
        notify: false,
        ahead: false,
    },
    Case {
        transport: Transport::Udp,
        wake: Wake::Block,
        notify: false,
        ahead: false,
    },
];

/// How long one round trip may take before the peer counts as silent.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a peer waits for the next request before it gives up (its parent died).
const CHILD_IDLE_TIMEOUT: Duration = Duration::from_secs(30);

struct Plan {
    round_trips: u64,
    warmup: u64,
    fifo: Option<i32>,
    child_cpu: usize,
    rt_loop: Option<PathBuf>,
    scenario: PathBuf,
    states: Vec<[f64; 6]>,
    dir: PathBuf,
}

/// A child process that is killed (by its handle) if it is still running when dropped.
struct ChildGuard {
    name: String,
    child: Child,
    stderr_path: PathBuf,
}

impl ChildGuard {
    fn stderr_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.stderr_path).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(8)..].join("\n")
    }

    /// Waits for the child to exit by itself (it was told to), up to `timeout`.
    fn finish(mut self, timeout: Duration) -> Result<(), BenchError> {
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) if status.success() => return Ok(()),
                Ok(Some(status)) => {
                    return Err(BenchError::child(
                        &self.name,
                        format!("exited with {status}: {}", self.stderr_tail()),
                    ))
                }
                Ok(None) if start.elapsed() < timeout => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Ok(None) => {
                    return Err(BenchError::child(
                        &self.name,
                        format!("did not exit within {timeout:?} after the end of the run"),
                    ))
                }
                Err(e) => return Err(BenchError::child(&self.name, format!("wait: {e}"))),
            }
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn spawn(
    name: &str,
    cmd: &mut Command,
    dir: &Path,
    stdout: bool,
) -> Result<ChildGuard, BenchError> {
    let stderr_path = dir.join(format!("{}.stderr", name.replace([':', '/', ' '], "_")));
    let err = std::fs::File::create(&stderr_path)
        .map_err(BenchError::io_path("creating", &stderr_path))?;
    cmd.stdin(Stdio::null())
        .stdout(if stdout {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stderr(err);
    let child = cmd
        .spawn()
        .map_err(|e| BenchError::child(name, format!("cannot start: {e}")))?;
    Ok(ChildGuard {
        name: name.to_string(),
        child,
        stderr_path,
    })
}

/// Reads the echo child's `READY {json}` line.
fn read_ready(guard: &mut ChildGuard) -> Result<Value, BenchError> {
    let out: ChildStdout = guard
        .child
        .stdout
        .take()
        .ok_or_else(|| BenchError::child(&guard.name, "no stdout"))?;
    let mut line = String::new();
    BufReader::new(out)
        .read_line(&mut line)
        .map_err(|e| BenchError::child(&guard.name, format!("reading READY: {e}")))?;
    let json = line.strip_prefix("READY ").ok_or_else(|| {
        BenchError::child(
            &guard.name,
            format!("did not start (said {line:?}): {}", guard.stderr_tail()),
        )
    })?;
    serde_json::from_str(json.trim())
        .map_err(|e| BenchError::child(&guard.name, format!("bad READY line: {e}")))
}

fn progress(label: &str, done: u64, total: u64) {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return;
    }
    eprint!(
        "\ripc-latency {label:<28} {:>3}% ({done}/{total})   ",
        100 * done / total.max(1)
    );
    let _ = std::io::stderr().flush();
}

/// Runs warm-up and timed round trips; `rt(seq, state)` does one round trip.
fn measure(
    label: &str,
    plan: &Plan,
    mut rt: impl FnMut(u64, &[f64; 6]) -> Result<(), BenchError>,
) -> Result<Histogram<u64>, BenchError> {
    let mut h = latency_histogram()?;
    let total = plan.warmup + plan.round_trips;
    let step = (total / 20).max(1);
    let n_states = plan.states.len().max(1);
    for i in 0..total {
        let state = plan
            .states
            .get(i as usize % n_states)
            .copied()
            .unwrap_or([0.0; 6]);
        let t0 = Instant::now();
        rt(i, &state)?;
        let dt = t0.elapsed().as_nanos() as u64;
        if i >= plan.warmup {
            record(&mut h, dt);
        }
        if i % step == 0 {
            progress(label, i, total);
        }
    }
    progress(label, total, total);
    Ok(h)
}

// ---------------------------------------------------------------- grasp-loop (rt-loop binary)

fn grasp_loop(case: &Case, plan: &Plan) -> Result<Value, BenchError> {
    let rt_loop = match &plan.rt_loop {
        Some(p) => p.clone(),
        None => paths::sibling_binary("rt-loop", "rt-loop")?,
    };
    let run_id = grasp_ipc::unique_run_id();
    let report = plan.dir.join(format!("rt-loop-{}.json", case.mode()));
    let (wait, mode) = match case.wake {
        Wake::Spin => ("busy-poll", WaitMode::BusyPoll),
        Wake::Block => ("event", WaitMode::Event),
    };
    let mut cmd = Command::new(&rt_loop);
    cmd.arg(&plan.scenario)
        .args(["--run-id", &run_id, "--wait", wait])
        .args(["--cpu", &plan.child_cpu.to_string()])
        .args(["--fifo", &plan.fifo.unwrap_or(0).to_string()])
        .arg("--report")
        .arg(&report);
    let guard = spawn(&format!("rt-loop ({wait})"), &mut cmd, &plan.dir, false)?;
    let mut link = PlantLink::open(&run_id, mode)
        .map_err(|e| BenchError::Transport(format!("opening the plant link: {e}")))?;
    link.wait_for_peer(Duration::from_secs(30))
        .map_err(|e| BenchError::child(&guard.name, format!("{e}: {}", guard.stderr_tail())))?;
    let h = measure(&case.label(), plan, |seq, state| {
        link.send(SensorSample::new(seq, 0, *state, 0, 2))
            .map_err(|e| BenchError::Transport(format!("send: {e}")))?;
        loop {
            match link.recv_timeout(ANSWER_TIMEOUT) {
                Ok(Some(c)) if c.seq == seq => return Ok(()),
                Ok(Some(_)) => continue,
                Ok(None) => {
                    return Err(BenchError::Transport(format!(
                        "rt-loop did not answer sample {seq} within {ANSWER_TIMEOUT:?}"
                    )))
                }
                Err(e) => return Err(BenchError::Transport(format!("receive: {e}"))),
            }
        }
    })?;
    let end = SensorSample::new(u64::MAX, 0, [0.0; 6], END_OF_RUN, 2);
    link.send(end)
        .map_err(|e| BenchError::Transport(format!("sending end of run: {e}")))?;
    guard.finish(Duration::from_secs(10))?;
    drop(link);
    let rep: Value = std::fs::read_to_string(&report)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(Value::Null);
    Ok(json!({
        "round_trip": summary(&h),
        "peer_rt": rep.get("rt").cloned().unwrap_or(Value::Null),
        "peer_turnaround_ns": rep.get("turnaround_ns").cloned().unwrap_or(Value::Null),
        "peer_compute_ns": rep.get("compute_ns").cloned().unwrap_or(Value::Null),
    }))
}

// ---------------------------------------------------------------- raw iceoryx2

type Svc = ipc::Service;

/// One side of the raw ping-pong: publishes `Tx` (and notifies), subscribes `Rx` (and listens).
struct IoxEnd<
    Tx: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static,
    Rx: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static,
> {
    /// `+ahead`: the chunk of the next send, loaned while waiting (dropped before the ports).
    next: Option<SampleMutUninit<Svc, MaybeUninit<Tx>, ()>>,
    /// `+ahead`: the last sample received, released at the next receive.
    held: Option<Sample<Svc, Rx, ()>>,
    ahead: bool,
    publisher: Publisher<Svc, Tx, ()>,
    subscriber: Subscriber<Svc, Rx, ()>,
    notifier: Notifier<Svc>,
    listener: Option<Listener<Svc>>,
    tx_service: publish_subscribe::PortFactory<Svc, Tx, ()>,
    rx_service: publish_subscribe::PortFactory<Svc, Rx, ()>,
    _tx_event: event::PortFactory<Svc>,
    _rx_event: event::PortFactory<Svc>,
    _node: Node<Svc>,
}

fn iox_err<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> BenchError {
    move |e| BenchError::Transport(format!("iceoryx2 {what}: {e:?}"))
}

fn pubsub<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, BenchError> {
    let name = ServiceName::new(name).map_err(iox_err("service name"))?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(1)
        .history_size(0)
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox_err("publish-subscribe service"))
}

fn event_service(node: &Node<Svc>, name: &str) -> Result<event::PortFactory<Svc>, BenchError> {
    let name = ServiceName::new(name).map_err(iox_err("service name"))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .open_or_create()
        .map_err(iox_err("event service"))
}

impl<Tx, Rx> IoxEnd<Tx, Rx>
where
    Tx: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static,
    Rx: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static,
{
    fn open(
        run_id: &str,
        tx: &str,
        rx: &str,
        listen: bool,
        ahead: bool,
    ) -> Result<Self, BenchError> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(iox_err("node"))?;
        let tx_service = pubsub::<Tx>(&node, &format!("bench/{run_id}/{tx}"))?;
        let rx_service = pubsub::<Rx>(&node, &format!("bench/{run_id}/{rx}"))?;
        let tx_event = event_service(&node, &format!("bench/{run_id}/{tx}_event"))?;
        let rx_event = event_service(&node, &format!("bench/{run_id}/{rx}_event"))?;
        // Listener before subscriber: once the peer sees the subscriber, the listener exists.
        let listener = if listen {
            Some(
                rx_event
                    .listener_builder()
                    .create()
                    .map_err(iox_err("listener"))?,
            )
        } else {
            None
        };
        let subscriber = rx_service
            .subscriber_builder()
            .create()
            .map_err(iox_err("subscriber"))?;
        let notifier = tx_event
            .notifier_builder()
            .create()
            .map_err(iox_err("notifier"))?;
        let publisher = tx_service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(iox_err("publisher"))?;
        Ok(Self {
            next: None,
            held: None,
            ahead,
            publisher,
            subscriber,
            notifier,
            listener,
            tx_service,
            rx_service,
            _tx_event: tx_event,
            _rx_event: rx_event,
            _node: node,
        })
    }

    /// Waits until the peer's subscriber and publisher are on the services, then connects.
    fn connect(&mut self, timeout: Duration) -> Result<(), BenchError> {
        let start = Instant::now();
        while !(self.tx_service.dynamic_config().number_of_subscribers() > 0
            && self.rx_service.dynamic_config().number_of_publishers() > 0)
        {
            if start.elapsed() > timeout {
                return Err(BenchError::Transport(format!(
                    "the iceoryx2 peer did not connect within {timeout:?}"
                )));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.publisher
            .update_connections()
            .map_err(iox_err("connect publisher"))?;
        self.subscriber
            .update_connections()
            .map_err(iox_err("connect subscriber"))?;
        Ok(())
    }

    #[inline]
    fn send(&mut self, value: Tx, notify: bool) -> Result<(), BenchError> {
        let uninit = match self.next.take() {
            Some(loan) => loan,
            None => self.publisher.loan_uninit().map_err(iox_err("loan"))?,
        };
        uninit
            .write_payload(value)
            .send()
            .map_err(iox_err("send"))?;
        if notify {
            self.notifier.notify().map_err(iox_err("notify"))?;
        }
        Ok(())
    }

    /// The next sample, waiting at most `timeout` (spinning, or on the listener).
    #[inline]
    fn recv(&mut self, timeout: Duration) -> Result<Option<Rx>, BenchError> {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            if self.ahead {
                self.held = None;
            }
            if let Some(s) = self.subscriber.receive().map_err(iox_err("receive"))? {
                let value = *s.payload();
                if self.ahead {
                    self.held = Some(s);
                }
                return Ok(Some(value));
            }
            if self.ahead && self.next.is_none() {
                self.next = Some(self.publisher.loan_uninit().map_err(iox_err("loan"))?);
            }
            match &self.listener {
                Some(l) => {
                    let left = timeout.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    l.timed_wait(|_| {}, left).map_err(iox_err("wait"))?;
                }
                None => {
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(1024) && start.elapsed() > timeout {
                        return Ok(None);
                    }
                    core::hint::spin_loop();
                }
            }
        }
    }
}

fn iox_raw(case: &Case, plan: &Plan, exe: &Path) -> Result<Value, BenchError> {
    let run_id = grasp_ipc::unique_run_id();
    let block = case.wake == Wake::Block;
    let notify = block || case.notify;
    let mut end =
        IoxEnd::<SensorSample, CommandSample>::open(&run_id, "ping", "pong", block, case.ahead)?;
    let mut cmd = child_command(exe, plan, ChildKind::Iox, case);
    cmd.args(["--addr", &run_id]);
    let mut guard = spawn(&case.label(), &mut cmd, &plan.dir, true)?;
    let ready = read_ready(&mut guard)?;
    end.connect(Duration::from_secs(10))?;
    let h = measure(&case.label(), plan, |seq, state| {
        end.send(SensorSample::new(seq, 0, *state, 0, 2), notify)?;
        loop {
            match end.recv(ANSWER_TIMEOUT)? {
                Some(c) if c.seq == seq => return Ok(()),
                Some(_) => continue,
                None => {
                    return Err(BenchError::Transport(format!(
                        "the iceoryx2 echo did not answer {seq} within {ANSWER_TIMEOUT:?}"
                    )))
                }
            }
        }
    })?;
    end.send(
        SensorSample::new(u64::MAX, 0, [0.0; 6], END_OF_RUN, 2),
        notify,
    )?;
    guard.finish(Duration::from_secs(10))?;
    Ok(
        json!({"round_trip": summary(&h), "peer_rt": ready.get("rt").cloned().unwrap_or(Value::Null)}),
    )
}

fn iox_child(args: &Args, grant: &RtGrant) -> Result<(), BenchError> {
    let run_id = args
        .addr
        .as_deref()
        .ok_or_else(|| BenchError::Config("--addr (run id) is required".into()))?;
    let block = args.wake == Wake::Block;
    let notify = block || args.notify;
    let mut end =
        IoxEnd::<CommandSample, SensorSample>::open(run_id, "pong", "ping", block, args.ahead)?;
    say_ready(grant, Value::Null)?;
    end.connect(Duration::from_secs(10))?;
    loop {
        let Some(s) = end.recv(CHILD_IDLE_TIMEOUT)? else {
            return Err(BenchError::Transport(
                "no request for 30 s: parent gone".into(),
            ));
        };
        if s.is_end_of_run() {
            return Ok(());
        }
        end.send(CommandSample::new(s.seq, 2), notify)?;
    }
}

// ---------------------------------------------------------------- sockets

/// A connected datagram socket, Unix or UDP.
enum Sock {
    Unix(UnixDatagram),
    Udp(UdpSocket),
}

impl Sock {
    fn set_mode(&self, wake: Wake, timeout: Duration) -> std::io::Result<()> {
        match self {
            Self::Unix(s) => {
                s.set_nonblocking(wake == Wake::Spin)?;
                s.set_read_timeout(Some(timeout))
            }
            Self::Udp(s) => {
                s.set_nonblocking(wake == Wake::Spin)?;
                s.set_read_timeout(Some(timeout))
            }
        }
    }
    #[inline]
    fn send(&self, b: &[u8]) -> std::io::Result<usize> {
        match self {
            Self::Unix(s) => s.send(b),
            Self::Udp(s) => s.send(b),
        }
    }
    #[inline]
    fn recv_raw(&self, b: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Self::Unix(s) => s.recv(b),
            Self::Udp(s) => s.recv(b),
        }
    }
    /// Receives one datagram: spinning on a non-blocking socket, or blocking.
    #[inline]
    fn recv(&self, b: &mut [u8], wake: Wake, timeout: Duration) -> Result<usize, BenchError> {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            match self.recv_raw(b) {
                Ok(n) => return Ok(n),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock && wake == Wake::Spin => {
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(256) && start.elapsed() > timeout {
                        return Err(BenchError::Transport(format!(
                            "no datagram within {timeout:?}"
                        )));
                    }
                    core::hint::spin_loop();
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Err(BenchError::Transport(format!(
                        "no datagram within {timeout:?}"
                    )))
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(BenchError::Transport(format!("recv: {e}"))),
            }
        }
    }
}

fn socket_case(case: &Case, plan: &Plan, exe: &Path) -> Result<Value, BenchError> {
    let label = case.label();
    let mut cmd = child_command(exe, plan, child_kind(case.transport), case);
    let (sock, guard, ready) = match case.transport {
        Transport::Uds => {
            let own = plan.dir.join(format!("parent-{}.sock", case.mode()));
            let peer = plan.dir.join(format!("child-{}.sock", case.mode()));
            let s = UnixDatagram::bind(&own).map_err(BenchError::io_path("binding", &own))?;
            cmd.arg("--addr").arg(&own).arg("--own").arg(&peer);
            let mut g = spawn(&label, &mut cmd, &plan.dir, true)?;
            let ready = read_ready(&mut g)?;
            s.connect(&peer)
                .map_err(BenchError::io_path("connecting", &peer))?;
            (Sock::Unix(s), g, ready)
        }
        _ => {
            let s = UdpSocket::bind("127.0.0.1:0").map_err(BenchError::io("binding UDP"))?;
            let addr = s.local_addr().map_err(BenchError::io("UDP address"))?;
            cmd.args(["--addr", &addr.to_string()]);
            let mut g = spawn(&label, &mut cmd, &plan.dir, true)?;
            let ready = read_ready(&mut g)?;
            let peer = ready
                .get("addr")
                .and_then(Value::as_str)
                .ok_or_else(|| BenchError::child(&label, "READY without addr"))?
                .to_string();
            s.connect(&peer)
                .map_err(BenchError::io(format!("connecting to {peer}")))?;
            (Sock::Udp(s), g, ready)
        }
    };
    sock.set_mode(case.wake, ANSWER_TIMEOUT)
        .map_err(BenchError::io("socket options"))?;
    let mut out = [0u8; SENSOR_BYTES];
    let mut inb = [0u8; COMMAND_BYTES + 16];
    let h = measure(&label, plan, |seq, state| {
        encode_sensor(&SensorSample::new(seq, 0, *state, 0, 2), &mut out);
        sock.send(&out)
            .map_err(|e| BenchError::Transport(format!("send: {e}")))?;
        loop {
            let n = sock.recv(&mut inb, case.wake, ANSWER_TIMEOUT)?;
            let bytes: &[u8; COMMAND_BYTES] = inb
                .get(..n)
                .and_then(|b| b.try_into().ok())
                .ok_or_else(|| BenchError::Transport(format!("a {n}-byte answer")))?;
            let c = decode_command(bytes)
                .map_err(|e| BenchError::Transport(format!("answer refused: {e}")))?;
            if c.seq == seq {
                return Ok(());
            }
        }
    })?;
    encode_sensor(
        &SensorSample::new(u64::MAX, 0, [0.0; 6], END_OF_RUN, 2),
        &mut out,
    );
    let _ = sock.send(&out);
    guard.finish(Duration::from_secs(10))?;
    Ok(
        json!({"round_trip": summary(&h), "peer_rt": ready.get("rt").cloned().unwrap_or(Value::Null)}),
    )
}

fn socket_child(args: &Args, grant: &RtGrant, kind: ChildKind) -> Result<(), BenchError> {
    let parent = args
        .addr
        .as_deref()
        .ok_or_else(|| BenchError::Config("--addr is required".into()))?;
    let ctrl = Controller::<f64>::new(&gains::PAPER)
        .map_err(|e| BenchError::Config(format!("controller: {e}")))?;
    let (sock, extra) = match kind {
        ChildKind::Uds => {
            let own = args
                .own
                .as_deref()
                .ok_or_else(|| BenchError::Config("--own is required".into()))?;
            let s = UnixDatagram::bind(own).map_err(BenchError::io_path("binding", own))?;
            s.connect(parent)
                .map_err(BenchError::io(format!("connecting to {parent}")))?;
            (Sock::Unix(s), Value::Null)
        }
        _ => {
            let s = UdpSocket::bind("127.0.0.1:0").map_err(BenchError::io("binding UDP"))?;
            s.connect(parent)
                .map_err(BenchError::io(format!("connecting to {parent}")))?;
            let addr = s.local_addr().map_err(BenchError::io("UDP address"))?;
            (Sock::Udp(s), json!(addr.to_string()))
        }
    };
    sock.set_mode(args.wake, CHILD_IDLE_TIMEOUT)
        .map_err(BenchError::io("socket options"))?;
    say_ready(grant, extra)?;
    let mut inb = [0u8; SENSOR_BYTES + 16];
    let mut out = [0u8; COMMAND_BYTES];
    loop {
        let n = sock.recv(&mut inb, args.wake, CHILD_IDLE_TIMEOUT)?;
        let Some(bytes) = inb
            .get(..n)
            .and_then(|b| <&[u8; SENSOR_BYTES]>::try_from(b).ok())
        else {
            continue;
        };
        let Ok(s) = decode_sensor(bytes) else {
            continue;
        };
        if s.is_end_of_run() {
            return Ok(());
        }
        let cmd = match ctrl.step(&s.state) {
            Ok(o) => CommandSample::from_output(s.seq, &o),
            Err(_) => CommandSample::new(s.seq, 2),
        };
        encode_command(&cmd, &mut out);
        sock.send(&out)
            .map_err(|e| BenchError::Transport(format!("send: {e}")))?;
    }
}

// ---------------------------------------------------------------- plumbing

fn child_kind(t: Transport) -> ChildKind {
    match t {
        Transport::Uds => ChildKind::Uds,
        Transport::Udp => ChildKind::Udp,
        _ => ChildKind::Iox,
    }
}

fn child_command(exe: &Path, plan: &Plan, kind: ChildKind, case: &Case) -> Command {
    let mut cmd = Command::new(exe);
    let kind = match kind {
        ChildKind::Iox => "iox",
        ChildKind::Uds => "uds",
        ChildKind::Udp => "udp",
    };
    let wake = match case.wake {
        Wake::Spin => "spin",
        Wake::Block => "block",
    };
    cmd.args(["--child", kind, "--wake", wake])
        .args(["--child-cpu", &plan.child_cpu.to_string()])
        .args(["--fifo", &plan.fifo.unwrap_or(0).to_string()]);
    if case.notify {
        cmd.arg("--notify");
    }
    if case.ahead {
        cmd.arg("--ahead");
    }
    cmd
}

fn say_ready(grant: &RtGrant, addr: Value) -> Result<(), BenchError> {
    let line = json!({"rt": machine::grant_json(grant), "addr": addr});
    let mut out = std::io::stdout().lock();
    writeln!(out, "READY {line}")
        .and_then(|()| out.flush())
        .map_err(BenchError::io("writing READY"))
}

fn run_child(args: &Args, kind: ChildKind) -> Result<(), BenchError> {
    let fifo = (args.fifo > 0).then_some(args.fifo);
    let grant = rt::setup(Some(args.child_cpu), fifo);
    match kind {
        ChildKind::Iox => iox_child(args, &grant),
        k => socket_child(args, &grant, k),
    }
}

fn selected(only: Option<&str>) -> Result<Vec<Case>, BenchError> {
    let Some(only) = only else {
        return Ok(ALL_CASES.to_vec());
    };
    let mut out = Vec::new();
    for want in only.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let hits: Vec<Case> = ALL_CASES
            .iter()
            .filter(|c| c.label() == want || c.transport.name() == want)
            .copied()
            .collect();
        if hits.is_empty() {
            let names: Vec<String> = ALL_CASES.iter().map(Case::label).collect();
            return Err(BenchError::Config(format!(
                "--only: unknown case {want:?}; cases: {}",
                names.join(", ")
            )));
        }
        out.extend(hits);
    }
    Ok(out)
}

fn run(args: &Args) -> Result<Value, BenchError> {
    let cases = selected(args.only.as_deref())?;
    let fifo = (args.fifo > 0).then_some(args.fifo);
    let exe = std::env::current_exe().map_err(BenchError::io("locating this binary"))?;
    let states: Vec<[f64; 6]> = problem_set()?.problems.iter().map(|p| p.state).collect();
    let plan = Plan {
        round_trips: args
            .round_trips
            .unwrap_or(if args.quick { 5_000 } else { 100_000 }),
        warmup: args.warmup.unwrap_or(if args.quick { 500 } else { 10_000 }),
        fifo,
        child_cpu: args.child_cpu,
        rt_loop: args.rt_loop.clone(),
        scenario: args
            .scenario
            .clone()
            .unwrap_or_else(paths::default_scenario),
        states,
        dir: paths::temp_dir("ipc")?,
    };
    if plan.round_trips == 0 {
        return Err(BenchError::Config(
            "--round-trips must be at least 1".into(),
        ));
    }
    let grant = rt::setup(Some(args.parent_cpu), fifo);
    for r in &grant.refusals {
        eprintln!("ipc-latency: {r}");
    }
    let machine = machine::machine_json(Some(&grant));
    let mut results = Vec::new();
    for case in &cases {
        let r = match case.transport {
            Transport::GraspLoop => grasp_loop(case, &plan),
            Transport::IoxRaw => iox_raw(case, &plan, &exe),
            Transport::Uds | Transport::Udp => socket_case(case, &plan, &exe),
        };
        let mut r = match r {
            Ok(r) => r,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&plan.dir);
                return Err(BenchError::child(case.label(), e.to_string()));
            }
        };
        let rt = r["round_trip"].clone();
        eprintln!(
            "\ripc-latency {:<28} p50 {:>7} ns  p99 {:>7} ns  p99.9 {:>7} ns  max {:>8} ns",
            case.label(),
            rt["p50"],
            rt["p99"],
            rt["p999"],
            rt["max"]
        );
        if let Value::Object(m) = &mut r {
            m.insert("transport".into(), json!(case.transport.name()));
            m.insert("mode".into(), json!(case.mode()));
            m.insert(
                "receiver".into(),
                json!(match case.wake {
                    Wake::Spin => "spinning",
                    Wake::Block => "blocking",
                }),
            );
            m.insert("description".into(), json!(case.transport.describe()));
            m.insert(
                "controller_in_loop".into(),
                json!(case.transport != Transport::IoxRaw),
            );
            // Flat copies of the headline figures, ns.
            for k in ["p50", "p90", "p99", "p999", "max"] {
                m.insert(k.into(), rt[k].clone());
            }
            m.insert("unit".into(), json!("ns"));
        }
        results.push(r);
    }
    let _ = std::fs::remove_dir_all(&plan.dir);
    Ok(json!({
        "tool": "ipc-latency",
        "quick": args.quick,
        "round_trips_per_case": plan.round_trips,
        "warmup_per_case": plan.warmup,
        "payload_bytes": {"request": SENSOR_BYTES, "reply": COMMAND_BYTES},
        "cpus": {"plant": args.parent_cpu, "peer": args.child_cpu},
        "machine": machine,
        "results": results,
    }))
}

fn main() -> ExitCode {
    let args = Args::parse();
    grasp_ipc::quiet_transport_logs();
    if let Some(kind) = args.child {
        return match run_child(&args, kind) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("ipc-latency child: error: {e}");
                ExitCode::from(3)
            }
        };
    }
    benches::report::finish("ipc-latency", run(&args), args.json.as_deref())
}
