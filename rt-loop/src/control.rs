//! The control loop and its set-up.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use grasp_core::controller::{Controller, ControllerSpec};
use grasp_core::gains;
use grasp_core::policy::GripPolicy;
use grasp_design::scenario::Scenario;
use grasp_ipc::{rt, CommandSample, ControllerLink, DecodeError, LinkError, WaitMode};
use hdrhistogram::Histogram;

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
}

/// Why the controller could not start or stopped with an error.
#[derive(Debug)]
pub enum LoopError {
    /// The gain could not be designed, or the committed table disagrees with the scenario.
    Gain(String),
    /// The controller rejected its configuration.
    Config(String),
    /// The link failed.
    Link(LinkError),
    /// The plant speaks another protocol version: refused, never misread.
    ProtocolMismatch(DecodeError),
}

impl std::fmt::Display for LoopError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Gain(m) => write!(f, "gain: {m}"),
            Self::Config(m) => write!(f, "controller: {m}"),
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
    /// The plant left or died.
    PlantGone,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Counters and timing of a run.
#[derive(Debug)]
pub struct LoopReport {
    /// Samples answered.
    pub cycles: u64,
    /// Samples refused (non-finite, bad magic, wrong kind).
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
    /// Why the loop ended.
    pub end: EndReason,
    /// What the OS granted.
    pub grant: rt::RtGrant,
}

/// Designs the scenario's gain, and when `grasp-core` embeds a table of the same name, checks
/// that the two agree (the committed table must not drift from its scenario file).
pub fn build_spec(s: &Scenario) -> Result<ControllerSpec, LoopError> {
    let d = grasp_design::gains::design(s).map_err(|e| LoopError::Gain(e.to_string()))?;
    let spec = s.spec(d.gain);
    for table in [&gains::PAPER] {
        if table.name == spec.name {
            let drift = table
                .gain
                .iter()
                .flatten()
                .zip(spec.gain.iter().flatten())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if drift > 1e-9 {
                return Err(LoopError::Gain(format!(
                    "the gain table embedded for '{}' differs from the scenario's design by {drift:e}: run scripts/regen-gains",
                    spec.name
                )));
            }
        }
    }
    Ok(spec)
}

/// Builds the controller for a spec and a policy.
pub fn build_controller(
    spec: &ControllerSpec,
    policy: GripPolicy,
) -> Result<Controller<f64>, LoopError> {
    Controller::with_policy(spec, policy).map_err(|e| LoopError::Config(e.to_string()))
}

fn histogram(max: u64) -> Result<Histogram<u64>, LoopError> {
    Histogram::new_with_bounds(1, max, 3).map_err(|e| LoopError::Config(e.to_string()))
}

/// Runs the loop until the plant ends the run, leaves, or a signal arrives.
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
        end: EndReason::EndOfRun,
        grant,
    };
    let poll = Duration::from_millis(50);
    // ---- the loop: no allocation, no lock, no log from here to its end ----
    loop {
        if rt::terminated(stop) {
            rep.end = EndReason::Signal;
            break;
        }
        let sample = match link.recv_timeout(poll) {
            Ok(Some(s)) => s,
            Ok(None) => {
                if !link.peer_alive() {
                    rep.end = EndReason::PlantGone;
                    break;
                }
                continue;
            }
            Err(LinkError::PeerGone) => {
                rep.end = EndReason::PlantGone;
                break;
            }
            Err(LinkError::Decode(e @ DecodeError::VersionMismatch { .. })) => {
                return Err(LoopError::ProtocolMismatch(e));
            }
            Err(LinkError::Decode(_)) => {
                rep.rejected_samples += 1;
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let received = Instant::now();
        if sample.is_end_of_run() {
            rep.end = EndReason::EndOfRun;
            break;
        }
        let out = match ctrl.step(&sample.state) {
            Ok(o) => o,
            Err(_) => {
                rep.step_errors += 1;
                continue;
            }
        };
        let computed = Instant::now();
        let mut cmd = CommandSample::new(sample.seq);
        cmd.forces_n = out.forces_n;
        cmd.equilibrating_n = out.equilibrating_n;
        cmd.k_n = out.k_n;
        cmd.theta_before_rad = out.theta_before_rad;
        cmd.theta_rad = out.theta_rad;
        cmd.grip_status = out.status as u8;
        cmd.minmax_kind = out.source as u8;
        cmd.force_limited = u8::from(out.force_limited);
        let compute = (computed - received).as_nanos() as u64;
        cmd.compute_ns = compute.min(u64::from(u32::MAX)) as u32;
        link.send(cmd)?;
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
    // ---- end of the loop ----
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
    serde_json::json!({
        "policy": format!("{policy:?}"),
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
