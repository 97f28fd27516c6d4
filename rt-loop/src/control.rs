//! The control loop and its set-up.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use grasp_config::{GainSource, GainsError, Scenario, ScenarioError, TimingMode};
use grasp_core::controller::{ConfigError, Controller, ControllerSpec};
use grasp_core::gains::GainTable;
use grasp_core::policy::GripPolicy;
use grasp_ipc::{
    cleanup_dead_nodes, CommandSample, ControllerLink, DecodeError, LinkError, SensorSample,
    WaitMode,
};
use grasp_records::{
    EndReason, EventRecord, GainSourceRecord, KSourceCounts, PlantHealth, Quantiles, RejectCounts,
    RtRecord, RtReport, SequenceCounts, StatusCounts, WatchdogRecord,
};
use grasp_rt as rt;
use hdrhistogram::Histogram;

use crate::events::Event;
use crate::supervisor::{Action, Counters, Reject, Supervisor, SupervisorConfig};

/// How the loop is set up.
#[derive(Clone, Debug)]
pub struct LoopConfig {
    /// Run id shared with the plant.
    pub run_id: String,
    /// How to wait for sensor samples.
    pub wait: WaitMode,
    /// How long to wait for the plant to connect.
    pub peer_timeout: Duration,
    /// CPU to pin to.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority to ask for.
    pub fifo: Option<i32>,
    /// Screening, watchdog and liveness settings (and the plant's timing mode).
    pub supervisor: SupervisorConfig,
    /// End the loop when the plant process is lost instead of waiting for a new one.
    pub exit_on_plant_loss: bool,
    /// How long to wait for a new plant after a loss (`None`: until a signal).
    pub plant_loss_timeout: Option<Duration>,
}

/// Why the controller could not start or stopped with an error.
#[derive(Debug)]
pub enum LoopError {
    /// No gain table for the scenario, or a stale one.
    Gain(GainsError),
    /// The scenario does not make a controller of this many fingers.
    Scenario(ScenarioError),
    /// The controller rejected its configuration.
    Config(ConfigError),
    /// A histogram could not be made.
    Histogram(hdrhistogram::CreationError),
    /// The link failed.
    Link(LinkError),
    /// The plant speaks another protocol version: refused, never misread.
    ProtocolMismatch(DecodeError),
}

impl std::fmt::Display for LoopError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Gain(e) => write!(f, "{e}"),
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Config(e) => write!(f, "controller: {e}"),
            Self::Histogram(e) => write!(f, "histogram: {e:?}"),
            Self::Link(e) => write!(f, "{e}"),
            Self::ProtocolMismatch(e) => write!(f, "refusing the plant's samples: {e}"),
        }
    }
}

impl std::error::Error for LoopError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Gain(e) => Some(e),
            Self::Scenario(e) => Some(e),
            Self::Link(e) => Some(e),
            Self::ProtocolMismatch(e) => Some(e),
            Self::Config(_) | Self::Histogram(_) => None,
        }
    }
}

impl From<LinkError> for LoopError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}

/// Counters and timing of a run, as the loop keeps them (plain integers and preallocated
/// histograms); [`LoopReport::record`] makes the `rt-report.json` record of it.
#[derive(Debug)]
pub struct LoopReport {
    /// Samples answered with a control command.
    pub cycles: u64,
    /// Control commands by grip status.
    pub status: StatusCounts,
    /// Control commands by the source of k.
    pub k_source: KSourceCounts,
    /// Commands whose k hit the force limit.
    pub force_limited: u64,
    /// Sample received to command ready (screening, controller step, command checks), ns.
    pub compute_ns: Histogram<u64>,
    /// Sample received to command sent, ns.
    pub turnaround_ns: Histogram<u64>,
    /// Screening, sequence and watchdog counters.
    pub supervisor: Counters,
    /// Commands the transport failed to send.
    pub send_errors: u64,
    /// The stale threshold in use, periods.
    pub stale_after_periods: u32,
    /// The transitions kept by the event log, in order.
    pub events: Vec<Event>,
    /// Events recorded in all (more than kept when the log overflowed).
    pub events_total: u64,
    /// Peak resident memory of the process (VmHWM), kB, when readable.
    pub peak_rss_kb: Option<u64>,
    /// Why the loop ended.
    pub end: EndReason,
    /// What the OS granted.
    pub grant: rt::RtGrant,
}

/// What the report says about the run besides the loop's own figures.
#[derive(Clone, Copy, Debug)]
pub struct RunInfo<'a> {
    /// The grip policy run.
    pub policy: GripPolicy,
    /// The plant's timing mode (`--mode`).
    pub mode: TimingMode,
    /// How the loop waited for samples.
    pub wait: WaitMode,
    /// Where the gain came from.
    pub gain_source: &'a GainSource,
}

impl LoopReport {
    /// Samples refused, all reasons.
    pub fn rejected_samples(&self) -> u64 {
        self.supervisor.rejected.iter().sum()
    }

    /// Steps the controller refused (non-finite output) or whose command did not validate.
    pub fn step_errors(&self) -> u64 {
        self.supervisor.rejected[Reject::StepRefused as usize]
    }

    /// The `rt-report.json` record of the run.
    pub fn record(&self, run: &RunInfo<'_>) -> RtReport {
        let c = &self.supervisor;
        RtReport {
            policy: run.policy,
            mode: run.mode,
            wait: run.wait,
            gain_source: GainSourceRecord::from(run.gain_source),
            cycles: self.cycles,
            rejected_samples: self.rejected_samples(),
            step_errors: self.step_errors(),
            status: self.status,
            k_source: self.k_source,
            force_limited: self.force_limited,
            rejected: reject_counts(&c.rejected),
            sequence: SequenceCounts {
                gaps: c.gaps,
                missing: c.missing,
                duplicates: c.duplicates,
                reordered: c.reordered,
                restarts: c.seq_restarts,
            },
            watchdog: WatchdogRecord {
                stale_after_periods: self.stale_after_periods,
                stale_transitions: c.stale_transitions,
                recoveries: c.recoveries,
                first_stale_ns: c.first_stale_ns,
                max_detect_us: c.max_detect_ns as f64 / 1e3,
                max_stale_ms: c.max_stale_ns as f64 / 1e6,
                total_stale_ms: c.total_stale_ns as f64 / 1e6,
                heartbeats: c.heartbeats,
                hold_answers: c.hold_answers,
            },
            plant: PlantHealth {
                losses: c.plant_losses,
                returns: c.plant_returns,
            },
            send_errors: self.send_errors,
            events: self
                .events
                .iter()
                .map(|e| EventRecord {
                    kind: e.kind.name().to_string(),
                    t_ns: e.t_ns,
                    seq: e.seq,
                    span_ns: e.span_ns,
                })
                .collect(),
            events_total: self.events_total,
            peak_rss_kb: self.peak_rss_kb,
            compute_ns: quantiles(&self.compute_ns),
            turnaround_ns: quantiles(&self.turnaround_ns),
            end: self.end,
            rt: RtRecord {
                memory_locked: self.grant.memory_locked,
                pinned_cpu: self.grant.pinned_cpu,
                fifo_priority: self.grant.fifo_priority,
            },
        }
    }
}

/// Refusals by reason, one field per [`Reject`] (a new reason does not compile until it has
/// its field).
fn reject_counts(r: &[u64; Reject::COUNT]) -> RejectCounts {
    let mut out = RejectCounts::default();
    for reason in Reject::ALL {
        let field = match reason {
            Reject::NonFinite => &mut out.non_finite,
            Reject::BadMagic => &mut out.bad_magic,
            Reject::WrongKind => &mut out.wrong_kind,
            Reject::PositionRange => &mut out.position_range,
            Reject::AngleRange => &mut out.angle_range,
            Reject::SpeedRange => &mut out.speed_range,
            Reject::AngularSpeedRange => &mut out.angular_speed_range,
            Reject::Frozen => &mut out.frozen,
            Reject::StepRefused => &mut out.step_refused,
        };
        *field = r[reason as usize];
    }
    out
}

fn quantiles(h: &Histogram<u64>) -> Quantiles {
    Quantiles {
        p50: h.value_at_quantile(0.5) as f64,
        p99: h.value_at_quantile(0.99) as f64,
        p999: h.value_at_quantile(0.999) as f64,
        max: h.max() as f64,
        samples: h.len(),
    }
}

/// Peak resident set size of this process (`VmHWM` in /proc/self/status), kB.
pub fn peak_rss_kb() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The controller spec of a scenario, with the gain precomputed on the host (a gains file, or
/// the table grasp-core compiles in for the scenario's name). Nothing here solves a Riccati
/// equation; a missing or stale table is refused with the command that makes a fresh one.
///
/// `K` fingers (`R = 2K`): `compiled` are the tables of that many fingers compiled into
/// grasp-core (`gains::ALL`, `gains::ALL_3`, none for more); a scenario with another number of
/// contacts is refused.
pub fn build_spec<const K: usize, const R: usize>(
    s: &Scenario,
    scenario_path: &Path,
    gains_file: Option<&Path>,
    compiled: &[GainTable<K, R>],
) -> Result<(ControllerSpec<K, R>, GainSource), LoopError> {
    let (gain, source) = grasp_config::gains::resolve(s, scenario_path, gains_file, compiled)
        .map_err(LoopError::Gain)?;
    let spec = s.spec_k::<K, R>(gain).map_err(LoopError::Scenario)?;
    Ok((spec, source))
}

/// Builds the controller for a spec and a policy.
pub fn build_controller<const K: usize, const R: usize>(
    spec: &ControllerSpec<K, R>,
    policy: GripPolicy,
) -> Result<Controller<f64, K, R>, LoopError> {
    Controller::with_policy(spec, policy).map_err(LoopError::Config)
}

/// Histograms of the loop: 1 ns to 1 s, 3 significant digits (preallocated: recording never
/// allocates; a value over 1 s is recorded as 1 s).
fn histogram() -> Result<Histogram<u64>, LoopError> {
    Histogram::new_with_bounds(1, 1_000_000_000, 3).map_err(LoopError::Histogram)
}

/// Sends a command. A transport failure (the plant is going away) is counted, not fatal: the
/// next receive or liveness check tells what happened to the plant.
fn send(link: &mut ControllerLink, cmd: CommandSample, errors: &mut u64) -> Result<(), LoopError> {
    match link.send(cmd) {
        Ok(()) => Ok(()),
        Err(LinkError::Transport(_)) => {
            *errors += 1;
            Ok(())
        }
        Err(e) => Err(e.into()),
    }
}

/// How long a poll sleeps between two looks at the link while the loop needs precise timing.
const POLL_SLEEP_NS: u64 = 100_000;

/// The longest wait for a sample before the loop looks at its termination flag (and, when the
/// supervisor asks for it, at the plant's liveness) again.
const WAIT_CAP_NS: u64 = 50_000_000;

/// How often the wait for a new plant looks for one.
const PLANT_POLL_NS: u64 = 1_000_000;

/// Waits for a sample until CLOCK_MONOTONIC reads `deadline_ns`. With `precise` and the event
/// wait mode, polls (`try_recv`, then a sleep to an absolute deadline at most 100 us ahead)
/// instead of blocking on the event: iceoryx2's event wait times out through the socket receive
/// timeout, which the kernel rounds up to its tick (4 ms at HZ=250: a 1 ms timeout takes about
/// 8 ms), too coarse for the stale-mode heartbeat.
fn recv(
    link: &mut ControllerLink,
    deadline_ns: u64,
    precise: bool,
) -> Result<Option<SensorSample>, LinkError> {
    if !(precise && link.wait_mode() == WaitMode::Event) {
        return link.recv_until_ns(deadline_ns);
    }
    loop {
        if let Some(s) = link.try_recv()? {
            return Ok(Some(s));
        }
        let now = rt::monotonic_ns();
        if now >= deadline_ns {
            // A peer that left shows up here as in `recv_until_ns`.
            return link.recv_until_ns(now);
        }
        rt::clock::sleep_until_ns_or_signal(deadline_ns.min(now.saturating_add(POLL_SLEEP_NS)));
    }
}

/// After the plant was lost: clean up a dead node, then (unless told to exit) wait for a new
/// plant. `Some(reason)` ends the loop.
fn lose_plant<const K: usize, const R: usize>(
    link: &ControllerLink,
    sup: &mut Supervisor<'_, K, R>,
    cfg: &LoopConfig,
    stop: &AtomicBool,
    dead: bool,
) -> Option<EndReason> {
    if dead {
        cleanup_dead_nodes();
    }
    sup.plant_lost(rt::monotonic_ns(), dead);
    if cfg.exit_on_plant_loss {
        return Some(EndReason::PlantGone);
    }
    let since = rt::monotonic_ns();
    let give_up = cfg
        .plant_loss_timeout
        .map(|t| since.saturating_add(u64::try_from(t.as_nanos()).unwrap_or(u64::MAX)));
    loop {
        if rt::terminated(stop) {
            return Some(EndReason::Signal);
        }
        let mut pause = PLANT_POLL_NS;
        if link.peer_connected() {
            // A crashed plant's ports stay on the services until cleaned up: make sure this
            // is a live one.
            if link.peer_alive() {
                sup.plant_back(rt::monotonic_ns());
                return None;
            }
            cleanup_dead_nodes();
            pause = 10 * PLANT_POLL_NS;
        }
        let now = rt::monotonic_ns();
        if give_up.is_some_and(|t| now >= t) {
            return Some(EndReason::PlantGone);
        }
        rt::clock::sleep_until_ns_or_signal(now.saturating_add(pause));
    }
}

/// Runs the loop until the plant ends the run, a signal arrives, or the plant is lost and no
/// new one comes (see [`LoopConfig::plant_loss_timeout`]).
///
/// Each time round: the watchdog may declare the sensor stale and ask for a heartbeat hold
/// (real time); while stale, the plant's liveness is checked every `liveness_check_periods`
/// periods; then the loop waits for a sample at most until the next watchdog deadline (an
/// absolute deadline on CLOCK_MONOTONIC), so it never blocks past a period while stale (in
/// the event wait mode it polls while stale: see `recv`; outside the stale state an event
/// wait may overrun its deadline by up to two kernel ticks, which delays the stale detection,
/// not the answers). In lock-step the watchdog runs on the plant's clock (see
/// [`crate::supervisor`]); a wait of 50 ms without a sample asks whether the plant is alive.
///
/// The clock is read three times per answered sample: when it arrives, when its command is
/// ready (`compute_ns`, sent in the command) and after the send (the turnaround, and the
/// watchdog's "now" for the next time round).
///
/// Nothing here locks or logs, and the loop's own state (counters, histograms, the event log)
/// is allocated before it starts. Two things allocate in the loop: iceoryx2 0.10 allocates one
/// small object inside every send (`Publisher::loan_uninit`, see grasp-ipc), and the fault
/// path (the liveness check reads node files, the dead-node clean-up, the wait for a new
/// plant).
pub fn serve<const K: usize, const R: usize>(
    ctrl: &Controller<f64, K, R>,
    cfg: &LoopConfig,
    stop: &AtomicBool,
) -> Result<LoopReport, LoopError> {
    let mut link = ControllerLink::open(&cfg.run_id, cfg.wait)?;
    // A plant of another number of contacts is refused like one of another version.
    link.expect_count(K);
    let grant = rt::setup(cfg.cpu, cfg.fifo);
    for r in &grant.refusals {
        eprintln!("rt-loop: {r}");
    }
    link.wait_for_peer(cfg.peer_timeout)?;
    let mut rep = LoopReport {
        cycles: 0,
        status: StatusCounts::default(),
        k_source: KSourceCounts::default(),
        force_limited: 0,
        compute_ns: histogram()?,
        turnaround_ns: histogram()?,
        supervisor: Counters::default(),
        send_errors: 0,
        stale_after_periods: cfg.supervisor.stale_after_periods,
        events: Vec::new(),
        events_total: 0,
        peak_rss_kb: None,
        end: EndReason::EndOfRun,
        grant,
    };
    let mut sup = Supervisor::new(ctrl, cfg.supervisor);
    let mut now = rt::monotonic_ns();
    // ---- the loop: no lock, no log from here to its end (but see above) ----
    loop {
        if rt::terminated(stop) {
            rep.end = EndReason::Signal;
            break;
        }
        if let Some(hold) = sup.on_tick(now) {
            send(&mut link, hold, &mut rep.send_errors)?;
        }
        if sup.liveness_due(now) && !link.peer_alive() {
            // Ports still there: a dead node; ports gone: it left (or was cleaned up already).
            let dead = link.peer_connected();
            match lose_plant(&link, &mut sup, cfg, stop, dead) {
                Some(end) => {
                    rep.end = end;
                    break;
                }
                None => {
                    now = rt::monotonic_ns();
                    continue;
                }
            }
        }
        let deadline = now.saturating_add(sup.wait_ns(now, WAIT_CAP_NS));
        let sample = match recv(&mut link, deadline, sup.is_stale()) {
            Ok(Some(s)) => s,
            Ok(None) => {
                // Not armed yet (no sample since the plant connected), or lock-step: ask now
                // and then whether the plant is still there.
                if sup.ask_after_silence() && !link.peer_alive() {
                    let dead = link.peer_connected();
                    if let Some(end) = lose_plant(&link, &mut sup, cfg, stop, dead) {
                        rep.end = end;
                        break;
                    }
                }
                now = rt::monotonic_ns();
                continue;
            }
            Err(LinkError::PeerGone) => match lose_plant(&link, &mut sup, cfg, stop, false) {
                Some(end) => {
                    rep.end = end;
                    break;
                }
                None => {
                    now = rt::monotonic_ns();
                    continue;
                }
            },
            Err(LinkError::Decode(e)) => match Reject::from_decode(&e) {
                Some(reason) => {
                    now = rt::monotonic_ns();
                    sup.on_undecodable(reason, now);
                    continue;
                }
                None => return Err(LoopError::ProtocolMismatch(e)),
            },
            Err(e) => return Err(e.into()),
        };
        let received = rt::monotonic_ns();
        if sample.is_end_of_run() {
            rep.end = EndReason::EndOfRun;
            break;
        }
        match sup.on_sample(&sample, received) {
            Action::Control(mut cmd, out) => {
                let compute = rt::monotonic_ns().saturating_sub(received);
                cmd.compute_ns = u32::try_from(compute).unwrap_or(u32::MAX);
                send(&mut link, cmd, &mut rep.send_errors)?;
                now = rt::monotonic_ns();
                // After the send: the plant is already on its way with the answer.
                rep.compute_ns.saturating_record(compute);
                rep.turnaround_ns
                    .saturating_record(now.saturating_sub(received));
                rep.cycles += 1;
                rep.status.count(out.status);
                rep.k_source.count(out.source);
                rep.force_limited += u64::from(out.force_limited);
            }
            Action::Hold(cmd) => {
                send(&mut link, cmd, &mut rep.send_errors)?;
                now = rt::monotonic_ns();
            }
            Action::Ignore => now = received,
        }
    }
    // ---- end of the loop ----
    rep.supervisor = sup.counters;
    rep.events = sup.events.to_vec();
    rep.events_total = sup.events.total();
    rep.peak_rss_kb = peak_rss_kb();
    Ok(rep)
}
