//! `plant-sim`: the plant process (object, contacts, environment) for `rt-loop`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use grasp_design::scenario::Scenario;
use grasp_ipc::{rt, WaitMode};
use plant_sim::run::{self, Mode, RunConfig, RunError};

/// Simulates the grasped object for the controller process `rt-loop`: rigid-body dynamics with
/// environment springs (RK4 sub-steps, zero-order hold of each command), Coulomb contacts that
/// slip or lose contact, optional sensor noise, quantisation and actuator limits. Publishes a
/// sensor sample each control period over iceoryx2 and applies the command that answers it.
///
/// Start the controller with the same --run-id, in any order:
///   rt-loop scenarios/paper.toml --run-id demo1
///   plant-sim scenarios/paper.toml --run-id demo1 --out out/manual
#[derive(Parser, Debug)]
#[command(version, verbatim_doc_comment)]
struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Run id shared with rt-loop; separates the iceoryx2 services of concurrent runs.
    #[arg(long)]
    run_id: String,
    /// Timing: lockstep (one period per command, reproducible) or realtime (deadlines at the
    /// control rate; late commands are counted and the previous one held).
    #[arg(long, value_enum, default_value_t = ModeArg::Lockstep)]
    mode: ModeArg,
    /// How to wait for commands: busy-poll (lowest latency, burns a core) or event (blocking).
    #[arg(long, value_enum, default_value_t = WaitArg::BusyPoll)]
    wait: WaitArg,
    /// Directory for trajectory.csv and plant-summary.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds to wait for the controller to connect (and, in lockstep, for each command).
    #[arg(long, default_value_t = 10.0)]
    peer_timeout_s: f64,
    /// Pin the process to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority to ask for (1-99); 0 for none.
    #[arg(long, default_value_t = 80)]
    fifo: i32,
    /// Show a progress line on stderr.
    #[arg(long)]
    progress: bool,
    /// Label of the progress line.
    #[arg(long, default_value = "plant-sim")]
    label: String,
}

/// Timing mode on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ModeArg {
    Lockstep,
    Realtime,
}

/// Wait mode on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum WaitArg {
    BusyPoll,
    Event,
}

fn main() -> ExitCode {
    let a = Args::parse();
    rt::quiet_transport_logs();
    let scenario = match Scenario::load(&a.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("plant-sim: error: {e}");
            return ExitCode::from(2);
        }
    };
    if !(a.peer_timeout_s.is_finite() && a.peer_timeout_s > 0.0) {
        eprintln!("plant-sim: error: --peer-timeout-s must be a number > 0");
        return ExitCode::from(2);
    }
    let stop = match rt::termination_flag() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("plant-sim: error: installing signal handlers: {e}");
            return ExitCode::from(1);
        }
    };
    let cfg = RunConfig {
        scenario,
        run_id: a.run_id,
        wait: match a.wait {
            WaitArg::BusyPoll => WaitMode::BusyPoll,
            WaitArg::Event => WaitMode::Event,
        },
        mode: match a.mode {
            ModeArg::Lockstep => Mode::Lockstep,
            ModeArg::Realtime => Mode::RealTime,
        },
        out_dir: a.out,
        label: a.label,
        progress: a.progress,
        peer_timeout: Duration::from_secs_f64(a.peer_timeout_s),
        cpu: a.cpu,
        fifo: (a.fifo > 0).then_some(a.fifo),
    };
    match run::run(&cfg, &stop) {
        Ok(outcome) => {
            if let Some(dir) = &cfg.out_dir {
                if let Err(e) = run::write_outputs(dir, &cfg, &outcome) {
                    eprintln!("plant-sim: error: {e}");
                    return ExitCode::from(1);
                }
            }
            eprintln!(
                "plant-sim: {} cycles, {} late commands, {} slip events, {} contact losses",
                outcome.cycles, outcome.late_commands, outcome.slip_events, outcome.contact_losses
            );
            ExitCode::SUCCESS
        }
        Err(RunError::Interrupted { cycles }) => {
            eprintln!("plant-sim: stopped by signal after {cycles} cycles");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("plant-sim: error: {e}");
            ExitCode::from(3)
        }
    }
}
