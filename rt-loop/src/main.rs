//! `rt-loop`: the real-time controller process.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use grasp_config::Scenario;
use grasp_core::policy::GripPolicy;
use grasp_ipc::WaitMode;
use grasp_rt as rt;
use rt_loop::control::{self, LoopConfig, LoopError};
use rt_loop::supervisor::SupervisorConfig;

/// The real-time grasp controller. Loads and validates the scenario and its gain, precomputed
/// on the host (--gains FILE, or the table compiled in for the scenario; nothing here solves a
/// Riccati equation), locks memory, pins to a CPU and
/// asks for SCHED_FIFO when permitted (saying once when not), then answers each sensor sample
/// from plant-sim with a fingertip command: U = U_ff - K (X - X_target), its equilibrating
/// part, and the internal force of the grip policy. Ends when the plant ends the run, or on
/// SIGINT/SIGTERM, and prints a report.
///
/// Bad input: samples that are non-finite, out of the scenario's [watchdog] ranges or frozen are
/// refused (counted by reason) and answered with the safe hold; duplicates and reordered samples
/// are not answered; gaps are counted. The sensor watchdog declares the sensor stale after
/// --stale-after-periods periods without a fresh sample and publishes the safe hold each period
/// (the last equilibrating force frozen, plus the last feasible squeeze) until fresh samples
/// return. When the plant process dies (kill -9) or leaves, rt-loop removes its stale iceoryx2
/// resources, keeps the safe state and waits for a new plant for --plant-loss-timeout-s; a
/// restarted plant-sim with the same --run-id reconnects and control resumes.
///
/// Start the plant with the same --run-id, in any order:
///   rt-loop scenarios/paper.toml --run-id demo1
///   plant-sim scenarios/paper.toml --run-id demo1 --out out/manual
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
    /// How to wait for sensor samples: busy-poll (lowest latency, burns a core) or event.
    #[arg(long, value_enum, default_value_t = WaitMode::BusyPoll)]
    wait: WaitMode,
    /// Override the scenario's grip policy (none = LQR alone, for comparison).
    #[arg(long, value_enum)]
    policy: Option<GripPolicy>,
    /// Seconds to wait for the plant to connect.
    #[arg(long, default_value_t = 10.0)]
    peer_timeout_s: f64,
    /// Pin the process to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority to ask for (1-99); 0 for none.
    #[arg(long, default_value_t = 80)]
    fifo: i32,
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
    /// gone without ending its run); then end with "PlantGone". 0 waits until a signal.
    #[arg(long, default_value_t = 5.0)]
    plant_loss_timeout_s: f64,
}

fn fail(code: u8, msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("rt-loop: error: {msg}");
    ExitCode::from(code)
}

fn main() -> ExitCode {
    let a = Args::parse();
    grasp_ipc::quiet_transport_logs();
    let scenario = match Scenario::load(&a.scenario) {
        Ok(s) => s,
        Err(e) => return fail(2, e),
    };
    if !(a.peer_timeout_s.is_finite() && a.peer_timeout_s > 0.0) {
        return fail(2, "--peer-timeout-s must be a number > 0");
    }
    if !(a.plant_loss_timeout_s.is_finite() && a.plant_loss_timeout_s >= 0.0) {
        return fail(2, "--plant-loss-timeout-s must be a number >= 0");
    }
    let mut supervisor = SupervisorConfig::from_scenario(&scenario);
    if let Some(n) = a.stale_after_periods {
        if n == 0 || n > 100_000 {
            return fail(2, "--stale-after-periods must be 1 to 100000");
        }
        supervisor.stale_after_periods = n;
    }
    let (spec, gain_source) = match control::build_spec(&scenario, &a.scenario, a.gains.as_deref())
    {
        Ok(s) => s,
        Err(e) => return fail(2, e),
    };
    eprintln!("rt-loop: gain from the {gain_source}");
    let policy = a.policy.unwrap_or(spec.policy);
    let ctrl = match control::build_controller(&spec, policy) {
        Ok(c) => c,
        Err(e) => return fail(2, e),
    };
    let stop = match rt::termination_flag() {
        Ok(f) => f,
        Err(e) => return fail(1, format!("installing signal handlers: {e}")),
    };
    let cfg = LoopConfig {
        run_id: a.run_id,
        wait: a.wait,
        peer_timeout: Duration::from_secs_f64(a.peer_timeout_s),
        cpu: a.cpu,
        fifo: (a.fifo > 0).then_some(a.fifo),
        supervisor,
        exit_on_plant_loss: a.exit_on_plant_loss,
        plant_loss_timeout: (a.plant_loss_timeout_s > 0.0)
            .then(|| Duration::from_secs_f64(a.plant_loss_timeout_s)),
    };
    match control::serve(&ctrl, &cfg, &stop) {
        Ok(rep) => {
            let mut json = control::report_json(&rep, policy);
            json["gain_source"] = gain_source.to_string().into();
            if let Some(p) = &a.report {
                if let Err(e) = std::fs::write(p, format!("{json:#}\n")) {
                    return fail(1, format!("{}: {e}", p.display()));
                }
            }
            let c = &rep.supervisor;
            eprintln!(
                "rt-loop: {} refused, {} gaps, {} duplicates, {} reordered, {} stale spells, {} recoveries, {} plant losses",
                rep.rejected_samples,
                c.gaps,
                c.duplicates,
                c.reordered,
                c.stale_transitions,
                c.recoveries,
                c.plant_losses
            );
            eprintln!(
                "rt-loop: {} cycles ({:?}), compute p50 {} ns, p99 {} ns, max {} ns; {}",
                rep.cycles,
                rep.end,
                rep.compute_ns.value_at_quantile(0.5),
                rep.compute_ns.value_at_quantile(0.99),
                rep.compute_ns.max(),
                rep.grant.summary()
            );
            if rep.end == control::EndReason::Signal {
                ExitCode::from(130)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e @ LoopError::ProtocolMismatch(_)) => fail(4, e),
        Err(e) => fail(3, e),
    }
}
