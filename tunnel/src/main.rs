//! `grasp-tunnel`: forwards the iceoryx2 services of this host to another host over Zenoh, and
//! theirs to this one, on iceoryx2's link-tunnel library (`iceoryx2-link`,
//! `iceoryx2-link-tunnel`, `iceoryx2-integrations-zenoh-link-carrier`, 0.10.0).
//!
//! Unlike the upstream command line (`iox2-link-tunnel-zenoh`), which runs a discovery
//! (listing every local service and the peer's offers: milliseconds of CPU) on every wake-up,
//! this one moves samples on every wake-up and discovers only on a timer: every
//! `--discover-fast-ms` while nothing is bridged yet (at start, and after the peer went away),
//! every `--discover-ms` after.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_elementary::package_version::PackageVersion;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::AllowList;
use iceoryx2_link_tunnel::Tunnel;
use zenoh::sample::SampleKind;
use zenoh::Wait;

mod peers;

use peers::{Hello, PeerCheck, Verdict, HELLO_ALL, ICEORYX2_VERSION_OVERRIDE_ENV};

type ZenohTunnel = Link<ipc::Service, Tunnel<ZenohCarrier>>;

const NAME: &str = "grasp-tunnel";

/// How long a connected peer may stay without a hello before it is refused.
const HELLO_GRACE: Duration = Duration::from_secs(1);

/// Forwards iceoryx2 publish-subscribe and event services between this host and another over
/// Zenoh.
///
/// Start one on each host, one with --listen and the other with --connect to it. Services are
/// found by a discovery on a timer (--discover-fast-ms until something is bridged, then
/// --discover-ms); samples and notifications are moved whenever the peer sends data (Zenoh
/// wakes the tunnel) and whenever one of the --listener event services of this host fires (for
/// example the event a writer notifies after each sample). A service created after start is
/// bridged at the next discovery.
///
/// Each tunnel says which iceoryx2 it was built with (a Zenoh liveliness token, before it
/// offers anything). A peer built with another iceoryx2 version, or one that says nothing
/// within 1 s of connecting (not a grasp-tunnel), is refused: the tunnel prints why, closes
/// the link (nothing is bridged, nothing misread) and opens it again once that peer is gone.
/// Test hook: GRASP_TUNNEL_ICEORYX2_VERSION_OVERRIDE=V makes this tunnel say, and expect, V.
///
/// The iceoryx2 settings of the services the tunnel creates (mirrors of the peer's, and the
/// --listener services when they do not exist yet) are those of iceoryx2's global config: the
/// file config/iceoryx2.toml in the working folder, or --iceoryx2-config.
///
/// Stops on SIGINT or SIGTERM. Log level: IOX2_LOG_LEVEL (default Warn).
#[derive(Debug, Parser)]
#[command(name = NAME, version, verbatim_doc_comment)]
struct Cli {
    /// Zenoh endpoint to listen on, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,

    /// Zenoh endpoint of the other host's tunnel to connect to, e.g. tcp/10.0.0.1:7447
    /// (repeatable); retried every 50 to 100 ms while it is not there.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,

    /// Find peers by Zenoh's multicast scouting as well (off by default: give --listen or
    /// --connect).
    #[arg(long)]
    multicast_scouting: bool,

    /// Bridge only the services whose names match this pattern ('*': any characters, '?': one
    /// character); repeatable. Default: every service.
    #[arg(long, value_name = "PATTERN")]
    allow: Vec<String>,

    /// Also wake up when this local iceoryx2 event service fires (repeatable). Opened, or
    /// created when it does not exist yet.
    #[arg(long, value_name = "EVENT_SERVICE")]
    listener: Vec<String>,

    /// Discovery period once at least one service is bridged, ms.
    #[arg(long, default_value_t = 100, value_name = "MS", value_parser = clap::value_parser!(u64).range(1..))]
    discover_ms: u64,

    /// Discovery period while no service is bridged (at start, after the peer went away), ms.
    #[arg(long, default_value_t = 10, value_name = "MS", value_parser = clap::value_parser!(u64).range(1..))]
    discover_fast_ms: u64,

    /// iceoryx2 config file (default: iceoryx2's own search, config/iceoryx2.toml in the
    /// working folder first).
    #[arg(long, value_name = "PATH")]
    iceoryx2_config: Option<String>,
}

/// What went wrong, named for the message.
#[derive(Debug)]
enum Error {
    Usage(&'static str),
    ZenohConfig(String),
    Iceoryx2Config(String),
    Node(String),
    Carrier(String),
    Wake(String),
    Listener(String, String),
    WaitSet(String),
    Hello(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Usage(m) => write!(f, "{m}"),
            Error::ZenohConfig(m) => write!(f, "zenoh configuration: {m}"),
            Error::Iceoryx2Config(m) => write!(f, "iceoryx2 configuration: {m}"),
            Error::Node(m) => write!(f, "cannot create the tunnel's iceoryx2 node: {m}"),
            Error::Carrier(m) => write!(f, "cannot open the Zenoh session: {m}"),
            Error::Wake(m) => write!(f, "cannot create the tunnel's wake-up listener: {m}"),
            Error::Listener(name, m) => write!(f, "--listener {name}: {m}"),
            Error::WaitSet(m) => write!(f, "wait set: {m}"),
            Error::Hello(m) => write!(f, "hello: {m}"),
        }
    }
}

fn zenoh_config(cli: &Cli) -> Result<zenoh::Config, Error> {
    if cli.listen.is_empty() && cli.connect.is_empty() && !cli.multicast_scouting {
        return Err(Error::Usage(
            "give --listen ENDPOINT or --connect ENDPOINT (or --multicast-scouting): otherwise \
             the two tunnels never meet",
        ));
    }
    let mut config = zenoh::Config::default();
    let json = |v: &[String]| format!("[{}]", quoted(v));
    let mut set = |key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| Error::ZenohConfig(format!("{key} = {value}: {e}")))
    };
    set("mode", "\"peer\"".into())?;
    set("listen/endpoints", json(&cli.listen))?;
    set("connect/endpoints", json(&cli.connect))?;
    set(
        "connect/retry",
        "{ period_init_ms: 50, period_max_ms: 100, period_increase_factor: 1.5 }".into(),
    )?;
    let scouting = cli.multicast_scouting.to_string();
    set("scouting/multicast/enabled", scouting.clone())?;
    set("scouting/gossip/enabled", scouting)?;
    Ok(config)
}

fn quoted(v: &[String]) -> String {
    v.iter()
        .map(|s| format!("{s:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn iceoryx2_config(cli: &Cli) -> Result<Config, Error> {
    match &cli.iceoryx2_config {
        None => Ok(Config::global_config().clone()),
        Some(path) => {
            let file = FilePath::new(path.as_bytes())
                .map_err(|e| Error::Iceoryx2Config(format!("{path}: not a file path ({e:?})")))?;
            Config::from_file(&file)
                .map_err(|e| Error::Iceoryx2Config(format!("{path}: cannot read it ({e:?})")))
        }
    }
}

/// The tunnel on `session` (a clone: the session outlives the link, which is closed while a
/// peer is refused and opened again after).
fn create_tunnel(
    cli: &Cli,
    config: &Config,
    session: zenoh::Session,
) -> Result<ZenohTunnel, Error> {
    let node = NodeBuilder::new()
        .name(&NodeName::new(NAME).map_err(|e| Error::Node(format!("{e:?}")))?)
        .config(config)
        .create::<ipc::Service>()
        .map_err(|e| Error::Node(format!("{e:?}")))?;
    let carrier = ZenohCarrier::open(session).map_err(|e| Error::Carrier(format!("{e:?}")))?;
    let tunnel = Link::new(node, Tunnel::new(carrier, config));
    if cli.allow.is_empty() {
        return Ok(tunnel);
    }
    let allow = AllowList::new(&cli.allow);
    Ok(tunnel.with_filter(move |name: &ServiceName| allow.admits(name.as_str())))
}

fn open_listeners(
    node: &Node<ipc::Service>,
    names: &[String],
) -> Result<Vec<Listener<ipc::Service>>, Error> {
    names
        .iter()
        .map(|name| {
            let fail = |m: String| Error::Listener(name.clone(), m);
            let service_name =
                ServiceName::new(name).map_err(|e| fail(format!("not a service name ({e:?})")))?;
            node.service_builder(&service_name)
                .event()
                .open_or_create()
                .map_err(|e| fail(format!("cannot open or create the event service ({e:?})")))?
                .listener_builder()
                .create()
                .map_err(|e| fail(format!("cannot create a listener ({e:?})")))
        })
        .collect()
}

/// Reads every pending notification so that the wake-up is consumed.
fn drain<S: Service>(listener: &Listener<S>) {
    // A failed read leaves the notification pending: the next wait returns at once and tries
    // again; nothing is lost, so the error is not reported per wake-up.
    let _ = listener.try_wait(|_| {});
}

/// What the loop did, printed on exit.
#[derive(Default)]
struct Counts {
    wakeups: u64,
    propagate_ns: u128,
    discoveries: u64,
    discover_ns: u128,
    discover_max_ns: u128,
    failed_propagations: u64,
    failed_discoveries: u64,
    refusals: u64,
    /// Time spent waiting for peers' hellos, ms.
    wait_ms: f64,
}

impl Counts {
    fn report(&self) {
        let mean_us = |ns: u128, n: u64| ns as f64 / 1e3 / n.max(1) as f64;
        eprintln!(
            "{NAME}: stopped: {} wake-ups (propagation mean {:.1} us), {} discoveries (mean {:.0} \
             us, max {:.0} us); failed: {} propagations, {} discoveries; {} refusals of a peer; \
             {:.1} ms waiting for hellos",
            self.wakeups,
            mean_us(self.propagate_ns, self.wakeups),
            self.discoveries,
            mean_us(self.discover_ns, self.discoveries),
            self.discover_max_ns as f64 / 1e3,
            self.failed_propagations,
            self.failed_discoveries,
            self.refusals,
            self.wait_ms
        );
    }
}

/// How a phase of the loop ended.
#[derive(Debug, PartialEq, Eq)]
enum Exit {
    /// SIGINT or SIGTERM.
    Stop,
    /// The peers allow bridging: open the link.
    Open,
    /// A peer was refused: close the link.
    Refused,
}

/// The peers' hellos as they arrive (a FIFO of liveliness samples filled by Zenoh's thread).
type Hellos = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Everything both phases read: the session, the peer check and the messages it gave.
struct Peers {
    session: zenoh::Session,
    hellos: Hellos,
    check: PeerCheck,
    /// The last verdict, for printing only its changes.
    last: Verdict,
    /// When the last wait for a hello began.
    waiting_since: Option<Instant>,
}

impl Peers {
    /// Reads the hellos that arrived (cheap: a channel's `try_recv`); with `list`, also the
    /// connected peers (a lookup in Zenoh's runtime: done on the discovery timer only).
    fn verdict(&mut self, list: bool, counts: &mut Counts) -> Verdict {
        while let Ok(Some(sample)) = self.hellos.try_recv() {
            let alive = sample.kind() == SampleKind::Put;
            self.check.on_token(sample.key_expr().as_str(), alive);
        }
        let now = Instant::now();
        if list {
            let peers = self.session.info().peers_zid().wait();
            self.check.connected(peers.map(|z| z.to_string()), now);
        }
        let verdict = self.check.verdict(now);
        if verdict != self.last {
            match (&verdict, &self.last) {
                (Verdict::Refuse(r), _) => {
                    counts.refusals += 1;
                    eprintln!("{NAME}: {r}");
                }
                (Verdict::Wait { peer }, _) => {
                    self.waiting_since = Some(now);
                    eprintln!(
                        "{NAME}: peer {peer} connected, no hello from it yet: nothing is \
                         discovered or moved until it says which iceoryx2 it runs"
                    );
                }
                (Verdict::Bridge, Verdict::Refuse(_)) => {
                    eprintln!("{NAME}: no refused peer is connected any more: opening the link");
                }
                (Verdict::Bridge, Verdict::Wait { peer }) => {
                    let ms = self
                        .waiting_since
                        .map_or(0.0, |t| now.duration_since(t).as_secs_f64() * 1e3);
                    counts.wait_ms += ms;
                    eprintln!("{NAME}: waited {ms:.1} ms for peer {peer} (it said hello or left)");
                }
                (Verdict::Bridge, Verdict::Bridge) => {}
            }
            self.last = verdict.clone();
        }
        verdict
    }
}

/// The version this tunnel says and expects: iceoryx2's own, or the test hook's.
fn our_hello() -> Result<Hello, Error> {
    match std::env::var(ICEORYX2_VERSION_OVERRIDE_ENV) {
        Err(std::env::VarError::NotPresent) => Hello::new(&PackageVersion::get().to_string())
            .map_err(|e| Error::Hello(format!("iceoryx2's own version: {e}"))),
        Err(std::env::VarError::NotUnicode(v)) => Err(Error::Hello(format!(
            "{ICEORYX2_VERSION_OVERRIDE_ENV}={v:?}: not UTF-8"
        ))),
        Ok(v) => {
            let hello = Hello::new(&v)
                .map_err(|e| Error::Hello(format!("{ICEORYX2_VERSION_OVERRIDE_ENV}: {e}")))?;
            eprintln!(
                "{NAME}: test hook {ICEORYX2_VERSION_OVERRIDE_ENV}: posing as a tunnel built with \
                 iceoryx2 {} (built with {})",
                hello.iceoryx2,
                PackageVersion::get()
            );
            Ok(hello)
        }
    }
}

fn run(cli: &Cli) -> Result<(), Error> {
    let config = iceoryx2_config(cli)?;
    let ours = our_hello()?;
    let session = zenoh::open(zenoh_config(cli)?)
        .wait()
        .map_err(|e| Error::Carrier(e.to_string()))?;
    let own = session.zid().to_string();
    // Said before anything is offered (the link is opened after): a peer reads this side's
    // version before any of its services.
    let _hello = session
        .liveliness()
        .declare_token(ours.key(&own))
        .wait()
        .map_err(|e| Error::Hello(format!("cannot declare this side's hello: {e}")))?;
    let hellos = session
        .liveliness()
        .declare_subscriber(HELLO_ALL)
        .history(true)
        .wait()
        .map_err(|e| Error::Hello(format!("cannot subscribe to the peers' hellos: {e}")))?;
    let mut peers = Peers {
        check: PeerCheck::new(ours.clone(), &own, HELLO_GRACE),
        session,
        hellos,
        last: Verdict::Bridge,
        waiting_since: None,
    };
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| Error::WaitSet(format!("{e:?}")))?;
    eprintln!(
        "{NAME}: started: iceoryx2 {}, zenoh id {own}, listen {:?}, connect {:?}, allow {:?}, \
         listeners {:?}, discovery every {} ms ({} ms while nothing is bridged)",
        ours.iceoryx2,
        cli.listen,
        cli.connect,
        cli.allow,
        cli.listener,
        cli.discover_ms,
        cli.discover_fast_ms
    );
    let mut counts = Counts::default();
    let fast = Duration::from_millis(cli.discover_fast_ms);
    loop {
        if closed(&waitset, &mut peers, &mut counts, fast)? == Exit::Stop {
            break;
        }
        if bridge(cli, &config, &waitset, &mut peers, &mut counts)? == Exit::Stop {
            break;
        }
    }
    counts.report();
    Ok(())
}

/// The link closed (a peer refused): reads the peers every `period` until they allow bridging.
/// The --listener services are not listened to meanwhile (nothing would be moved).
fn closed(
    waitset: &WaitSet<ipc::Service>,
    peers: &mut Peers,
    counts: &mut Counts,
    period: Duration,
) -> Result<Exit, Error> {
    // The wait set needs an attachment even without --listener.
    let _tick = waitset
        .attach_interval(period)
        .map_err(|e| Error::WaitSet(format!("attach the peer check's interval: {e:?}")))?;
    loop {
        if peers.verdict(true, counts) == Verdict::Bridge {
            return Ok(Exit::Open);
        }
        let result = waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, period)
            .map_err(|e| Error::WaitSet(format!("{e:?}")))?;
        if result == WaitSetRunResult::TerminationRequest {
            return Ok(Exit::Stop);
        }
    }
}

/// The link open: moves samples on every wake-up and discovers on the timer, while the peers
/// allow it (nothing is discovered or moved while a connected peer has not said hello yet).
/// The --listener services are listened to by the link's own node: the services admit one node
/// per process (grasp-ipc's tunnel topology), and the tunnel also mirrors them.
fn bridge(
    cli: &Cli,
    config: &Config,
    waitset: &WaitSet<ipc::Service>,
    peers: &mut Peers,
    counts: &mut Counts,
) -> Result<Exit, Error> {
    let mut tunnel = create_tunnel(cli, config, peers.session.clone())?;
    let wake = tunnel
        .listener()
        .map_err(|e| Error::Wake(format!("{e:?}")))?;
    let listeners = open_listeners(tunnel.node(), &cli.listener)?;
    let _wake_guard = waitset
        .attach_notification(&wake)
        .map_err(|e| Error::WaitSet(format!("attach the tunnel's listener: {e:?}")))?;
    let _guards = listeners
        .iter()
        .map(|l| waitset.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Error::WaitSet(format!("attach a --listener: {e:?}")))?;
    let slow = Duration::from_millis(cli.discover_ms);
    let fast = Duration::from_millis(cli.discover_fast_ms);
    let mut next_discovery = Instant::now();
    let mut bridged = false;
    loop {
        let due = Instant::now() >= next_discovery;
        let verdict = peers.verdict(due, counts);
        if let Verdict::Refuse(_) = verdict {
            // Dropping the link removes its offers, channels and mirrors.
            if bridged {
                eprintln!("{NAME}: nothing bridged");
            }
            return Ok(Exit::Refused);
        }
        let allowed = verdict == Verdict::Bridge;
        if due {
            if allowed {
                let t = Instant::now();
                if let Err(e) = tunnel.discover() {
                    counts.failed_discoveries += 1;
                    eprintln!("{NAME}: discovery failed: {e}");
                }
                let ns = t.elapsed().as_nanos();
                counts.discoveries += 1;
                counts.discover_ns += ns;
                counts.discover_max_ns = counts.discover_max_ns.max(ns);
            }
            let now_bridged = !tunnel.bridges().empty();
            if now_bridged != bridged {
                eprintln!(
                    "{NAME}: {}",
                    if now_bridged {
                        "bridging"
                    } else {
                        "nothing bridged"
                    }
                );
                bridged = now_bridged;
            }
            next_discovery = Instant::now() + if bridged && allowed { slow } else { fast };
        }
        let timeout = next_discovery.saturating_duration_since(Instant::now());
        let result = waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(|e| Error::WaitSet(format!("{e:?}")))?;
        match result {
            WaitSetRunResult::TerminationRequest => return Ok(Exit::Stop),
            // Another signal, or SIGINT/SIGTERM seen by the next wait (it checks first).
            WaitSetRunResult::Interrupt
            | WaitSetRunResult::StopRequest
            | WaitSetRunResult::AllEventsHandled => {}
        }
        drain(&wake);
        listeners.iter().for_each(drain);
        if !allowed {
            continue;
        }
        let t = Instant::now();
        // The link logs a failing bridge itself (once per failure); here it is only counted.
        if tunnel.propagate().is_err() {
            counts.failed_propagations += 1;
        }
        counts.wakeups += 1;
        counts.propagate_ns += t.elapsed().as_nanos();
    }
}

fn main() -> ExitCode {
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Warn);
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{NAME}: error: {e}");
            ExitCode::FAILURE
        }
    }
}
