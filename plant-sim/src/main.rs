//! `plant-sim`: the plant process (object, contacts, environment) for `rt-loop`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use grasp_config::{FaultSpec, Scenario, TimingMode};
use grasp_ipc::WaitMode;
use grasp_rt as rt;
use plant_sim::cli::{seconds, Zero};
use plant_sim::output;
use plant_sim::run::{self, RunConfig, RunError};

/// Simulates the grasped object for the controller process `rt-loop`: rigid-body dynamics with
/// environment springs (RK4 sub-steps, zero-order hold of each command), Coulomb contacts that
/// slip or lose contact, optional sensor noise, quantisation and actuator limits. Publishes a
/// sensor sample each control period over iceoryx2 and applies the command that answers it.
///
/// Faults: the command timeout holds or releases the actuators as the scenario says
/// ([plant] on_command_timeout); commands with non-finite numbers are refused and counted, the
/// previous one held. Injected faults (scenario [faults] and --fault): drop, nan, dup, delay,
/// freeze, stuck; counted in plant-summary.json. When the controller dies (kill -9) the plant
/// removes its stale iceoryx2 resources, holds or releases, keeps publishing, and resumes when a
/// restarted rt-loop answers (see --controller-loss-timeout-s, --exit-on-controller-loss).
///
/// Fault specs: KIND:P (probability per period) or KIND:T0-T1[/EVERY] (a window of simulated
/// seconds, optionally repeated), and for delay a third field, the periods held back:
///   --fault drop:0.01 --fault nan:0.001 --fault dup:0.001 --fault delay:0.001:2
///   --fault freeze:1.0-1.2 --fault stuck:2.0-2.1 --fault drop:5-5.05/30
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
    #[arg(long, value_enum, default_value_t = TimingMode::Lockstep)]
    mode: TimingMode,
    /// How to wait for commands: busy-poll (lowest latency, burns a core) or event (blocking
    /// in lockstep; in realtime it spins 200 us after each send, then polls every 50 us, because
    /// the event wait's timeout is only as fine as the kernel tick).
    #[arg(long, value_enum, default_value_t = WaitMode::BusyPoll)]
    wait: WaitMode,
    /// Directory for trajectory.csv and plant-summary.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds to wait for the controller to connect (and, in lockstep, for each command);
    /// at most 1e6.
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
    /// Inject a fault (repeatable), added to the scenario's [faults] inject list.
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<String>,
    /// Seed of the fault generator (default: the scenario's faults.seed).
    #[arg(long)]
    fault_seed: Option<u64>,
    /// Run for this many seconds of simulated time instead of the scenario's run.duration_s
    /// (at most 1e6, and 1e8 control periods).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Do not write the trajectory (no trajectory.csv): for long soak runs.
    #[arg(long)]
    no_trajectory: bool,
    /// End with an error when the controller is lost, instead of waiting for a new one.
    #[arg(long)]
    exit_on_controller_loss: bool,
    /// Seconds to wait for a new controller after the controller was lost (killed, crashed or
    /// gone); then end with an error. 0: no limit (real time: until the run's end, lock-step:
    /// until a signal); at most 1e6. A real-time run that ends with its controller lost ends
    /// with an error.
    #[arg(long, default_value_t = 5.0)]
    controller_loss_timeout_s: f64,
}

/// Ends the process for a command-line or scenario error.
fn refuse(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("plant-sim: error: {message}");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let a = Args::parse();
    grasp_ipc::quiet_transport_logs();
    let peer_timeout = match seconds("--peer-timeout-s", a.peer_timeout_s, Zero::Refused) {
        Ok(d) => d,
        Err(e) => return refuse(e),
    };
    let loss_timeout = match seconds(
        "--controller-loss-timeout-s",
        a.controller_loss_timeout_s,
        Zero::Accepted,
    ) {
        Ok(d) => d,
        Err(e) => return refuse(e),
    };
    let mut scenario = match Scenario::load(&a.scenario) {
        Ok(s) => s,
        Err(e) => return refuse(e),
    };
    if let Some(d) = a.duration_s {
        if let Err(e) = seconds("--duration-s", d, Zero::Refused) {
            return refuse(e);
        }
        scenario.run.duration_s = d;
        if let Err(e) = scenario.validate() {
            return refuse(format_args!("--duration-s: {e}"));
        }
    }
    let mut faults = match scenario.faults.specs() {
        Ok(f) => f,
        Err(e) => return refuse(e),
    };
    for text in &a.faults {
        match FaultSpec::parse(text) {
            Ok(f) => faults.push(f),
            Err(e) => return refuse(format_args!("--fault {e}")),
        }
    }
    let fault_seed = a.fault_seed.unwrap_or(scenario.faults.seed);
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
        wait: a.wait,
        mode: a.mode,
        out_dir: a.out,
        label: a.label,
        progress: a.progress,
        peer_timeout,
        cpu: a.cpu,
        fifo: (a.fifo > 0).then_some(a.fifo),
        faults,
        fault_seed,
        record_trajectory: !a.no_trajectory,
        exit_on_controller_loss: a.exit_on_controller_loss,
        controller_loss_timeout: (!loss_timeout.is_zero()).then_some(loss_timeout),
    };
    match run::run(&cfg, &stop) {
        Ok(outcome) => {
            if let Some(dir) = &cfg.out_dir {
                if let Err(e) = output::write_summary(dir, &cfg, &outcome) {
                    eprintln!("plant-sim: error: writing results: {e}");
                    return ExitCode::from(1);
                }
            }
            let h = &outcome.hold;
            eprintln!(
                "plant-sim: {} cycles, {} late commands, {} slip events, {} contact losses",
                outcome.cycles,
                h.late_commands,
                outcome.plant.total_slip_events(),
                outcome.plant.total_contact_losses()
            );
            let refused = h.refused_total();
            let injected = outcome.link.injected.total();
            if injected + refused + h.command_timeouts + h.controller_losses > 0 {
                eprintln!(
                    "plant-sim: {injected} fault periods injected, {refused} commands refused, {} command timeouts, {} controller losses, {} returns",
                    h.command_timeouts, h.controller_losses, h.controller_returns
                );
            }
            ExitCode::SUCCESS
        }
        Err(RunError::Interrupted { cycles }) => {
            eprintln!("plant-sim: stopped by signal after {cycles} cycles");
            ExitCode::from(130)
        }
        Err(e @ RunError::Record(_)) => {
            eprintln!("plant-sim: error: {e}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("plant-sim: error: {e}");
            ExitCode::from(3)
        }
    }
}
