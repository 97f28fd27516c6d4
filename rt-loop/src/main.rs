//! `rt-loop`: the real-time controller process.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use grasp_config::{Scenario, ScenarioError, TimingMode};
use grasp_core::gains::{self, GainTable};
use grasp_core::policy::GripPolicy;
use grasp_ipc::WaitMode;
use grasp_records::{EndReason, RecordError};
use grasp_rt as rt;
use rt_loop::cli::{self, ArgError, MAX_SECONDS};
use rt_loop::control::{self, LoopConfig, LoopError, RunInfo};
use rt_loop::supervisor::SupervisorConfig;

/// The real-time grasp controller. Loads and validates the scenario and its gain, precomputed
/// on the host (--gains FILE, or the table compiled in for the scenario; nothing here solves a
/// Riccati equation), locks memory, pins to a CPU and asks for SCHED_FIFO when permitted
/// (saying once when not), then answers each sensor sample from plant-sim with a fingertip
/// command: U = U_ff - K (X - X_target), its equilibrating part, and the internal force of the
/// grip policy. Ends when the plant ends the run, or on SIGINT/SIGTERM, and writes a report.
///
/// Fingers: as many as the scenario has contacts (2 to 6). A plant whose samples name another
/// number of contacts is refused, as one of another protocol version is (exit 4).
///
/// Bad input: samples that are non-finite, out of the scenario's [watchdog] ranges or frozen are
/// refused (counted by reason) and answered with the safe hold; duplicates and reordered samples
/// are not answered; gaps are counted. The sensor watchdog declares the sensor stale after
/// --stale-after-periods periods without a fresh sample. In real time (--mode realtime) it runs
/// on this process's clock and publishes the safe hold each period (the last equilibrating
/// force frozen, plus the last feasible squeeze) until fresh samples return. In lock-step
/// (--mode lockstep, give it with plant-sim --mode lockstep) it runs on the plant's clock, read
/// from the samples: a plant that is slow to send is never a stale sensor, and no heartbeat is
/// sent. When the plant process dies (kill -9) or leaves, rt-loop removes its stale iceoryx2
/// resources, keeps the safe state and waits for a new plant for --plant-loss-timeout-s; a
/// restarted plant-sim with the same --run-id reconnects and control resumes.
///
/// SCHED_FIFO and busy-poll: a real-time thread that spins never yields its CPU, so
/// --wait busy-poll asks for SCHED_FIFO only when pinned (--cpu N; pin the plant to another
/// CPU). Unpinned, it runs at normal priority and says so; --fifo with it is refused.
///
/// Allocation: the loop's counters, histograms and event log are allocated before it starts;
/// in the loop, iceoryx2 0.10 allocates one small object inside every send (its loan), and the
/// fault path (plant lost, liveness checks) allocates.
///
/// Start the plant with the same --run-id and --mode, in any order:
///   rt-loop scenarios/paper.toml --run-id demo1 --mode lockstep
///   plant-sim scenarios/paper.toml --run-id demo1 --mode lockstep --out out/manual
#[derive(Parser, Debug)]
#[command(version, verbatim_doc_comment)]
struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Gains file made on the host by `grasp-design gains SCENARIO --out FILE`. Without it, the
    /// table grasp-core compiles in for the scenario's name is used. Either is refused when it
    /// was designed from other scenario values (its digest says so).
    #[arg(long, value_name = "FILE")]
    gains: Option<PathBuf>,
    /// Run id shared with plant-sim; separates the iceoryx2 services of concurrent runs.
    #[arg(long)]
    run_id: String,
    /// The plant's timing mode (the same as plant-sim's --mode): realtime, the watchdog runs on
    /// this process's clock and sends heartbeat holds; lockstep, it runs on the plant's clock
    /// (sample n at n periods) and sends none.
    #[arg(long, value_enum, default_value_t = TimingMode::Realtime)]
    mode: TimingMode,
    /// How to wait for sensor samples: busy-poll (lowest latency, burns a core) or event.
    #[arg(long, value_enum, default_value_t = WaitMode::BusyPoll)]
    wait: WaitMode,
    /// Override the scenario's grip policy (none = LQR alone, for comparison).
    #[arg(long, value_enum)]
    policy: Option<GripPolicy>,
    /// Seconds to wait for the plant to connect (0.001 to 86400).
    #[arg(long, default_value_t = 10.0)]
    peer_timeout_s: f64,
    /// Pin the process to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority to ask for (1-99); 0 for none. Default 80, but none for a busy-poll
    /// without --cpu (which refuses --fifo: see above).
    #[arg(long)]
    fifo: Option<i32>,
    /// Write the report (JSON) to this file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Sensor watchdog: stale after this many periods without a fresh sample (or this many
    /// refused samples in a row). Overrides the scenario's watchdog.stale_after_periods
    /// (default 3).
    #[arg(long)]
    stale_after_periods: Option<u32>,
    /// End with "PlantGone" as soon as the plant process is lost, instead of waiting for a new
    /// one (the behaviour before crash recovery).
    #[arg(long)]
    exit_on_plant_loss: bool,
    /// Seconds to wait for a new plant after the plant process was lost (killed, crashed or
    /// gone without ending its run); then end with "PlantGone". 0 waits until a signal
    /// (0 to 86400).
    #[arg(long, default_value_t = 5.0)]
    plant_loss_timeout_s: f64,
}

/// Why rt-loop stopped with an error; each has its exit code.
#[derive(Debug)]
enum Failure {
    /// The scenario could not be loaded (exit 2).
    Scenario(ScenarioError),
    /// The command line was refused (exit 2).
    Args(ArgError),
    /// The gain or the controller was refused (exit 2).
    Setup(LoopError),
    /// The signal handlers could not be installed (exit 1).
    Signals(std::io::Error),
    /// The loop failed (exit 3; 4 for a plant of another protocol version).
    Loop(LoopError),
    /// The report could not be written (exit 1).
    Report(RecordError),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Args(e) => write!(f, "{e}"),
            Self::Setup(e) | Self::Loop(e) => write!(f, "{e}"),
            Self::Signals(e) => write!(f, "installing signal handlers: {e}"),
            Self::Report(e) => write!(f, "writing the report: {e}"),
        }
    }
}

impl Failure {
    fn exit_code(&self) -> u8 {
        match self {
            Self::Scenario(_) | Self::Args(_) | Self::Setup(_) => 2,
            Self::Signals(_) | Self::Report(_) => 1,
            Self::Loop(LoopError::ProtocolMismatch(_)) => 4,
            Self::Loop(_) => 3,
        }
    }
}

fn main() -> ExitCode {
    let a = Args::parse();
    grasp_ipc::quiet_transport_logs();
    match run(a) {
        Ok(EndReason::Signal) => ExitCode::from(130),
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rt-loop: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn run(a: Args) -> Result<EndReason, Failure> {
    let scenario = Scenario::load(&a.scenario).map_err(Failure::Scenario)?;
    let peer_timeout = cli::seconds("--peer-timeout-s", a.peer_timeout_s, 0.001, MAX_SECONDS)
        .map_err(Failure::Args)?;
    let plant_loss_timeout = cli::seconds(
        "--plant-loss-timeout-s",
        a.plant_loss_timeout_s,
        0.0,
        MAX_SECONDS,
    )
    .map_err(Failure::Args)?;
    let (fifo, unpinned_spin) = cli::fifo_priority(a.fifo, a.wait, a.cpu).map_err(Failure::Args)?;
    let mut supervisor = SupervisorConfig::from_scenario(&scenario, a.mode);
    if let Some(n) = a.stale_after_periods {
        if n == 0 || n > 100_000 {
            return Err(Failure::Args(ArgError::StaleAfterPeriods(n)));
        }
        supervisor.stale_after_periods = n;
    }
    let cfg = LoopConfig {
        run_id: a.run_id.clone(),
        wait: a.wait,
        peer_timeout,
        cpu: a.cpu,
        fifo,
        supervisor,
        exit_on_plant_loss: a.exit_on_plant_loss,
        plant_loss_timeout: (!plant_loss_timeout.is_zero()).then_some(plant_loss_timeout),
    };
    // One monomorphised controller and loop per number of fingers, chosen here once.
    match scenario.fingers() {
        3 => run_k::<3, 6>(&a, &scenario, &cfg, unpinned_spin, gains::ALL_3),
        4 => run_k::<4, 8>(&a, &scenario, &cfg, unpinned_spin, &[]),
        5 => run_k::<5, 10>(&a, &scenario, &cfg, unpinned_spin, &[]),
        6 => run_k::<6, 12>(&a, &scenario, &cfg, unpinned_spin, &[]),
        // Two, and any other count (which the scenario's validation refuses already, and the
        // gain lookup would refuse naming it).
        _ => run_k::<2, 4>(&a, &scenario, &cfg, unpinned_spin, gains::ALL),
    }
}

/// The run with a controller of `K` fingers (`R = 2K`), on the gain tables of that many
/// fingers compiled in (`compiled`).
fn run_k<const K: usize, const R: usize>(
    a: &Args,
    scenario: &Scenario,
    cfg: &LoopConfig,
    unpinned_spin: bool,
    compiled: &[GainTable<K, R>],
) -> Result<EndReason, Failure> {
    let (spec, gain_source) =
        control::build_spec::<K, R>(scenario, &a.scenario, a.gains.as_deref(), compiled)
            .map_err(Failure::Setup)?;
    let policy = a.policy.unwrap_or(spec.policy);
    let ctrl = control::build_controller(&spec, policy).map_err(Failure::Setup)?;
    eprintln!("rt-loop: gain from the {gain_source}");
    if unpinned_spin {
        eprintln!(
            "rt-loop: busy-poll without --cpu: running at normal priority, not SCHED_FIFO (a \
             real-time thread that spins unpinned can take the plant's CPU); --cpu N for SCHED_FIFO"
        );
    }
    let stop = rt::termination_flag().map_err(Failure::Signals)?;
    let rep = control::serve(&ctrl, cfg, &stop).map_err(Failure::Loop)?;
    let record = rep.record(&RunInfo {
        policy,
        mode: a.mode,
        wait: a.wait,
        gain_source: &gain_source,
    });
    if let Some(p) = &a.report {
        grasp_records::write_json(p, &record).map_err(Failure::Report)?;
    }
    let (c, w) = (&record.sequence, &record.watchdog);
    eprintln!(
        "rt-loop: {} refused, {} gaps, {} duplicates, {} reordered, {} stale spells, {} recoveries, {} plant losses",
        record.rejected_samples,
        c.gaps,
        c.duplicates,
        c.reordered,
        w.stale_transitions,
        w.recoveries,
        record.plant.losses
    );
    eprintln!(
        "rt-loop: {} cycles ({:?}), compute p50 {} ns, p99 {} ns, max {} ns; {}",
        record.cycles,
        record.end,
        record.compute_ns.p50,
        record.compute_ns.p99,
        record.compute_ns.max,
        rep.grant.summary()
    );
    Ok(record.end)
}
