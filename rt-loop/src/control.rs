//! The control loop and its set-up.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use std::path::Path;

use grasp_config::Scenario;
use grasp_config::{GainSource, GainsError};
use grasp_core::controller::{ConfigError, Controller, ControllerSpec};
use grasp_core::gains;
use grasp_core::policy::GripPolicy;
use grasp_ipc::{cleanup_dead_nodes, ControllerLink, DecodeError, LinkError, WaitMode};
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
    /// Screening, watchdog and liveness settings.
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
            Self::Config(e) => write!(f, "controller: {e}"),
            Self::Histogram(e) => write!(f, "histogram: {e:?}"),
            Self::Link(e) => write!(f, "{e}"),
            Self::ProtocolMismatch(e) => write!(f, "refusing the plant's samples: {e}"),
        }
    }
}

impl std::error::Error for LoopError {}

impl From<LinkError> for LoopError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}

/// How the loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndReason {
    /// The plant sent its end-of-run sample.
    EndOfRun,
    /// The plant left or died (and no new plant came, or `--exit-on-plant-loss`).
    PlantGone,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Counters and timing of a run.
#[derive(Debug)]
pub struct LoopReport {
    /// Samples answered with a control command.
    pub cycles: u64,
    /// Samples refused, all reasons (see `supervisor.rejected` for each).
    pub rejected_samples: u64,
    /// Steps the controller refused (non-finite output).
    pub step_errors: u64,
    /// Commands by grip status: held, slip risk, pulling.
    pub status_counts: [u64; 3],
    /// Commands by k source (see `grasp_core::policy::KSource`).
    pub source_counts: [u64; 7],
    /// Commands whose k hit the force limit.
    pub force_limited: u64,
    /// Controller step compute time, ns.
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

/// Peak resident set size of this process (`VmHWM` in /proc/self/status), kB.
pub fn peak_rss_kb() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The controller spec of a scenario, with the gain precomputed on the host (a gains file, or
/// the table grasp-core compiles in for the scenario's name). Nothing here solves a Riccati
/// equation; a missing or stale table is refused with the command that makes a fresh one.
pub fn build_spec(
    s: &Scenario,
    scenario_path: &Path,
    gains_file: Option<&Path>,
) -> Result<(ControllerSpec, GainSource), LoopError> {
    let (gain, source) = grasp_config::gains::resolve(s, scenario_path, gains_file, gains::ALL)
        .map_err(LoopError::Gain)?;
    Ok((s.spec(gain), source))
}

/// Builds the controller for a spec and a policy.
pub fn build_controller(
    spec: &ControllerSpec,
    policy: GripPolicy,
) -> Result<Controller<f64>, LoopError> {
    Controller::with_policy(spec, policy).map_err(LoopError::Config)
}

fn histogram(max: u64) -> Result<Histogram<u64>, LoopError> {
    Histogram::new_with_bounds(1, max, 3).map_err(LoopError::Histogram)
}

/// Sends a command. A transport failure (the plant is going away) is counted, not fatal: the
/// next receive or liveness check tells what happened to the plant.
fn send(
    link: &mut ControllerLink,
    cmd: grasp_ipc::CommandSample,
    errors: &mut u64,
) -> Result<(), LoopError> {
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
const POLL_SLEEP: Duration = Duration::from_micros(100);

/// Waits at most `wait` for a sample. With `precise` and the event wait mode, polls
/// (`try_recv`, then a 100 us sleep) instead of blocking on the event: iceoryx2's event wait
/// times out through the socket receive timeout, which the kernel rounds up to its tick (4 ms
/// at HZ=250: a 1 ms timeout takes about 8 ms), too coarse for the stale-mode heartbeat.
fn recv(
    link: &mut ControllerLink,
    wait: Duration,
    precise: bool,
) -> Result<Option<grasp_ipc::SensorSample>, LinkError> {
    if !(precise && link.wait_mode() == WaitMode::Event) {
        return link.recv_timeout(wait);
    }
    let until = Instant::now() + wait;
    loop {
        if let Some(s) = link.try_recv()? {
            return Ok(Some(s));
        }
        let now = Instant::now();
        if now >= until {
            // A peer that left shows up here as in `recv_timeout`.
            return link.recv_timeout(Duration::ZERO);
        }
        std::thread::sleep((until - now).min(POLL_SLEEP));
    }
}

/// After the plant was lost: clean up a dead node, then (unless told to exit) wait for a new
/// plant. `Some(reason)` ends the loop.
fn lose_plant(
    link: &ControllerLink,
    sup: &mut Supervisor<'_>,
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
    let since = Instant::now();
    loop {
        if rt::terminated(stop) {
            return Some(EndReason::Signal);
        }
        if link.peer_connected() {
            // A crashed plant's ports stay on the services until cleaned up: make sure this
            // is a live one.
            if link.peer_alive() {
                sup.plant_back(rt::monotonic_ns());
                return None;
            }
            cleanup_dead_nodes();
            std::thread::sleep(Duration::from_millis(10));
        }
        if cfg.plant_loss_timeout.is_some_and(|t| since.elapsed() >= t) {
            return Some(EndReason::PlantGone);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Runs the loop until the plant ends the run, a signal arrives, or the plant is lost and no
/// new one comes (see [`LoopConfig::plant_loss_timeout`]).
///
/// Each time round: the watchdog may declare the sensor stale and ask for a heartbeat hold;
/// while stale, the plant's liveness is checked every `liveness_check_periods` periods; then
/// the loop waits for a sample at most until the next watchdog deadline, so it never blocks past
/// a period while stale (in the event wait mode it polls while stale: see `recv`; outside the
/// stale state an event wait may overrun its timeout by up to two kernel ticks, which delays the
/// stale detection, not the answers). Nothing here allocates, locks or logs except on the
/// fault path: the liveness check (iceoryx2 reads node files), the dead-node clean-up, and the
/// wait for a new plant.
pub fn serve(
    ctrl: &Controller<f64>,
    cfg: &LoopConfig,
    stop: &AtomicBool,
) -> Result<LoopReport, LoopError> {
    let mut link = ControllerLink::open(&cfg.run_id, cfg.wait)?;
    let grant = rt::setup(cfg.cpu, cfg.fifo);
    for r in &grant.refusals {
        eprintln!("rt-loop: {r}");
    }
    link.wait_for_peer(cfg.peer_timeout)?;
    let mut rep = LoopReport {
        cycles: 0,
        rejected_samples: 0,
        step_errors: 0,
        status_counts: [0; 3],
        source_counts: [0; 7],
        force_limited: 0,
        compute_ns: histogram(1_000_000_000)?,
        turnaround_ns: histogram(1_000_000_000)?,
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
    let cap_ns: u64 = 50_000_000;
    // ---- the loop: no allocation, no lock, no log from here to its end (but see above) ----
    loop {
        if rt::terminated(stop) {
            rep.end = EndReason::Signal;
            break;
        }
        let now = rt::monotonic_ns();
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
                None => continue,
            }
        }
        let wait = Duration::from_nanos(sup.wait_ns(now, cap_ns));
        let sample = match recv(&mut link, wait, sup.is_stale()) {
            Ok(Some(s)) => s,
            Ok(None) => {
                // Not yet armed (no sample since the plant connected): ask now and then
                // whether the plant is still there.
                if !sup.is_armed() && !link.peer_alive() {
                    let dead = link.peer_connected();
                    if let Some(end) = lose_plant(&link, &mut sup, cfg, stop, dead) {
                        rep.end = end;
                        break;
                    }
                }
                continue;
            }
            Err(LinkError::PeerGone) => match lose_plant(&link, &mut sup, cfg, stop, false) {
                Some(end) => {
                    rep.end = end;
                    break;
                }
                None => continue,
            },
            Err(LinkError::Decode(e)) => match Reject::from_decode(&e) {
                Some(reason) => {
                    sup.on_undecodable(reason, rt::monotonic_ns());
                    continue;
                }
                None => return Err(LoopError::ProtocolMismatch(e)),
            },
            Err(e) => return Err(e.into()),
        };
        let received = Instant::now();
        if sample.is_end_of_run() {
            rep.end = EndReason::EndOfRun;
            break;
        }
        match sup.on_sample(&sample, rt::monotonic_ns()) {
            Action::Control(mut cmd, out) => {
                let compute = received.elapsed().as_nanos() as u64;
                cmd.compute_ns = compute.min(u64::from(u32::MAX)) as u32;
                send(&mut link, cmd, &mut rep.send_errors)?;
                let _ = rep.compute_ns.record(compute.max(1));
                let _ = rep
                    .turnaround_ns
                    .record((received.elapsed().as_nanos() as u64).max(1));
                rep.cycles += 1;
                if let Some(c) = rep.status_counts.get_mut(out.status as usize) {
                    *c += 1;
                }
                if let Some(c) = rep.source_counts.get_mut(out.source as usize) {
                    *c += 1;
                }
                rep.force_limited += u64::from(out.force_limited);
            }
            Action::Hold(cmd) => send(&mut link, cmd, &mut rep.send_errors)?,
            Action::Ignore => {}
        }
    }
    // ---- end of the loop ----
    rep.supervisor = sup.counters;
    rep.rejected_samples = sup.counters.rejected.iter().sum();
    rep.step_errors = sup.counters.rejected[Reject::StepRefused as usize];
    rep.events = sup.events.to_vec();
    rep.events_total = sup.events.total();
    rep.peak_rss_kb = peak_rss_kb();
    Ok(rep)
}

/// The report as JSON.
pub fn report_json(rep: &LoopReport, policy: GripPolicy) -> serde_json::Value {
    let q = |h: &Histogram<u64>| {
        serde_json::json!({
            "p50": h.value_at_quantile(0.5), "p99": h.value_at_quantile(0.99),
            "p999": h.value_at_quantile(0.999), "max": h.max(), "samples": h.len(),
        })
    };
    let c = &rep.supervisor;
    let mut rejected = serde_json::Map::new();
    for r in Reject::ALL {
        rejected.insert(r.name().into(), c.rejected[r as usize].into());
    }
    let events: Vec<serde_json::Value> = rep
        .events
        .iter()
        .map(|e| {
            serde_json::json!({
                "kind": e.kind.name(), "t_ns": e.t_ns, "seq": e.seq, "span_ns": e.span_ns,
            })
        })
        .collect();
    serde_json::json!({
        "policy": policy,
        "cycles": rep.cycles,
        "rejected_samples": rep.rejected_samples,
        "step_errors": rep.step_errors,
        "status": {"held": rep.status_counts[0], "slip_risk": rep.status_counts[1], "pulling": rep.status_counts[2]},
        "k_source": {
            "zero": rep.source_counts[0], "crossing": rep.source_counts[1], "limit": rep.source_counts[2],
            "no_root": rep.source_counts[3], "least_squeeze": rep.source_counts[4],
            "best_effort": rep.source_counts[5], "infeasible": rep.source_counts[6],
        },
        "force_limited": rep.force_limited,
        "rejected": rejected,
        "sequence": {
            "gaps": c.gaps, "missing": c.missing, "duplicates": c.duplicates,
            "reordered": c.reordered, "restarts": c.seq_restarts,
        },
        "watchdog": {
            "stale_after_periods": rep.stale_after_periods,
            "stale_transitions": c.stale_transitions,
            "recoveries": c.recoveries,
            "first_stale_ns": c.first_stale_ns,
            "max_detect_us": c.max_detect_ns as f64 / 1e3,
            "max_stale_ms": c.max_stale_ns as f64 / 1e6,
            "total_stale_ms": c.total_stale_ns as f64 / 1e6,
            "heartbeats": c.heartbeats,
            "hold_answers": c.hold_answers,
        },
        "plant": {"losses": c.plant_losses, "returns": c.plant_returns},
        "send_errors": rep.send_errors,
        "events": events,
        "events_total": rep.events_total,
        "peak_rss_kb": rep.peak_rss_kb,
        "compute_ns": q(&rep.compute_ns),
        "turnaround_ns": q(&rep.turnaround_ns),
        "end": format!("{:?}", rep.end),
        "rt": {
            "memory_locked": rep.grant.memory_locked,
            "pinned_cpu": rep.grant.pinned_cpu,
            "fifo_priority": rep.grant.fifo_priority,
        },
    })
}
