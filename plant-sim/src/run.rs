//! The plant process: publishes sensor samples at the control rate, applies the commands it
//! receives, records the trajectory and the figures of the run.
//!
//! Two timing modes:
//! * [`Mode::Lockstep`]: the plant advances one period when the command for the current sample
//!   arrives, as fast as possible. Nothing depends on wall time, so two runs give byte-identical
//!   trajectory files.
//! * [`Mode::RealTime`]: sensor samples go out on absolute deadlines `t0 + i T`; a command that
//!   has not arrived by the next deadline is late: the previous command is held (zero-order hold)
//!   and the late command is counted. After `command_timeout_periods` late periods in a row the
//!   actuators hold or release, as the scenario says.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use grasp_design::scenario::{Scenario, TimeoutAction};
use grasp_ipc::{
    rt, CommandSample, LinkError, PlantLink, SensorSample, WaitMode, CONTACT1_SLIPPING,
    CONTACT1_TOUCHING, CONTACT2_SLIPPING, CONTACT2_TOUCHING, END_OF_RUN,
};
use hdrhistogram::Histogram;

use crate::dynamics::{Plant, PlantParams};
use crate::sensor::{Rng, SensorModel};

/// Timing mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One period per command, as fast as possible, reproducible.
    Lockstep,
    /// Absolute deadlines at the control rate.
    RealTime,
}

impl Mode {
    /// The name used on command lines and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lockstep => "lockstep",
            Self::RealTime => "realtime",
        }
    }
}

/// How a run is set up.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// The scenario.
    pub scenario: Scenario,
    /// Run id shared with the controller.
    pub run_id: String,
    /// How the plant waits for commands.
    pub wait: WaitMode,
    /// Timing mode.
    pub mode: Mode,
    /// Where trajectory.csv and plant-summary.json go.
    pub out_dir: Option<PathBuf>,
    /// Label of the progress line.
    pub label: String,
    /// Print a progress line on stderr.
    pub progress: bool,
    /// How long to wait for the controller to connect, and for a command in lockstep mode.
    pub peer_timeout: Duration,
    /// CPU to pin to.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority to ask for.
    pub fifo: Option<i32>,
}

/// Why a run failed.
#[derive(Debug)]
pub enum RunError {
    /// The scenario's plant parameters are invalid.
    Params(String),
    /// The link failed (including a refused sample, such as a protocol version mismatch).
    Link(LinkError),
    /// The controller did not answer within the peer timeout (lockstep).
    ControllerSilent {
        /// The sample left unanswered.
        seq: u64,
    },
    /// The controller process died or left.
    ControllerGone {
        /// The sample left unanswered.
        seq: u64,
    },
    /// Writing the output files failed.
    Output(String),
    /// SIGINT or SIGTERM arrived.
    Interrupted {
        /// Cycles completed.
        cycles: u64,
    },
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Params(m) => write!(f, "plant parameters: {m}"),
            Self::Link(e) => write!(f, "{e}"),
            Self::ControllerSilent { seq } => {
                write!(f, "the controller did not answer sensor sample {seq}")
            }
            Self::ControllerGone { seq } => {
                write!(
                    f,
                    "the controller is gone (while waiting for the answer to sample {seq})"
                )
            }
            Self::Output(m) => write!(f, "writing results: {m}"),
            Self::Interrupted { cycles } => write!(f, "interrupted after {cycles} cycles"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<LinkError> for RunError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}

/// One recorded period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Row {
    /// Time at the start of the period, s.
    pub t_s: f64,
    /// True state at the start of the period.
    pub state: [f64; 6],
    /// The command applied over the period (what the controller sent, or the held one).
    pub command: CommandFields,
    /// Forces that acted after the contact model, N.
    pub applied_n: [f64; 4],
    /// Contact touching at the end of the period.
    pub touching: [bool; 2],
    /// Contact slipped during the period.
    pub slipping: [bool; 2],
    /// The command for this period was late (real time) and the previous one was held.
    pub late: bool,
}

/// The fields of a command sample the trajectory keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandFields {
    /// Total fingertip command, N.
    pub forces_n: [f64; 4],
    /// Without internal force, N.
    pub equilibrating_n: [f64; 4],
    /// Internal force, N.
    pub k_n: f64,
    /// Friction angles without internal force, rad.
    pub theta_before_rad: [f64; 2],
    /// Friction angles of the command, rad.
    pub theta_rad: [f64; 2],
    /// Grip status code.
    pub grip_status: u8,
    /// Source of k.
    pub minmax_kind: u8,
    /// k at the force limit.
    pub force_limited: u8,
}

impl From<&CommandSample> for CommandFields {
    fn from(c: &CommandSample) -> Self {
        Self {
            forces_n: c.forces_n,
            equilibrating_n: c.equilibrating_n,
            k_n: c.k_n,
            theta_before_rad: c.theta_before_rad,
            theta_rad: c.theta_rad,
            grip_status: c.grip_status,
            minmax_kind: c.minmax_kind,
            force_limited: c.force_limited,
        }
    }
}

/// The figures of a run.
#[derive(Debug)]
pub struct Outcome {
    /// Periods simulated.
    pub cycles: u64,
    /// Commands that missed their period (real time).
    pub late_commands: u64,
    /// Command timeouts (late periods in a row reaching the limit).
    pub command_timeouts: u64,
    /// Commands answering an older sample, dropped.
    pub stale_commands: u64,
    /// Slip events over both contacts.
    pub slip_events: u64,
    /// Contact losses over both contacts.
    pub contact_losses: u64,
    /// Actuator saturations.
    pub saturations: u64,
    /// Sensor sample sent to command received, ns.
    pub latency_ns: Histogram<u64>,
    /// Real time: how late each period's sensor sample went out after its deadline, ns.
    pub wakeup_lateness_ns: Histogram<u64>,
    /// Real time: periods whose sample went out a whole period or more after its deadline.
    pub deadline_misses: u64,
    /// The trajectory.
    pub rows: Vec<Row>,
    /// What the OS granted.
    pub grant: rt::RtGrant,
}

fn params(s: &Scenario) -> PlantParams {
    let c = |i: usize| s.contacts.get(i).cloned();
    let pos = |i| c(i).map_or([0.0; 2], |c| c.position_m);
    let nrm = |i| {
        c(i).map_or([0.0; 2], |c| {
            let l = c.normal[0].hypot(c.normal[1]);
            [c.normal[0] / l, c.normal[1] / l]
        })
    };
    PlantParams {
        mass_kg: s.object.mass_kg,
        inertia_kg_m2: s.object.inertia_kg_m2,
        stiffness: s.environment.stiffness,
        rest_pose: s.environment.rest_pose,
        contacts_m: [pos(0), pos(1)],
        normals: [nrm(0), nrm(1)],
        mu: s.friction.mu,
        actuator_limit_n: s.plant.actuator_limit_n,
    }
}

fn flags(touching: [bool; 2], slipping: [bool; 2]) -> u32 {
    let mut f = 0;
    if touching[0] {
        f |= CONTACT1_TOUCHING;
    }
    if touching[1] {
        f |= CONTACT2_TOUCHING;
    }
    if slipping[0] {
        f |= CONTACT1_SLIPPING;
    }
    if slipping[1] {
        f |= CONTACT2_SLIPPING;
    }
    f
}

struct Progress {
    on: bool,
    label: String,
    total: u64,
    last: Instant,
}

impl Progress {
    fn tick(&mut self, i: u64, t_s: f64) {
        if self.on && i % 64 == 0 && self.last.elapsed() >= Duration::from_millis(200) {
            self.last = Instant::now();
            eprint!(
                "\r{}: cycle {i}/{} (t = {t_s:.3} s, {:.0}%)   ",
                self.label,
                self.total,
                100.0 * i as f64 / self.total.max(1) as f64
            );
        }
    }
    fn done(&self, cycles: u64) {
        if self.on {
            eprintln!(
                "\r{}: cycle {cycles}/{} done              ",
                self.label, self.total
            );
        }
    }
}

fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        let left = deadline - now;
        if left > Duration::from_micros(200) {
            std::thread::sleep(left - Duration::from_micros(150));
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
    }
}

/// Runs the plant side of one run.
pub fn run(cfg: &RunConfig, stop: &AtomicBool) -> Result<Outcome, RunError> {
    let s = &cfg.scenario;
    let mut plant =
        Plant::new(params(s), s.run.initial_state).map_err(|e| RunError::Params(e.to_string()))?;
    let sensor = SensorModel {
        noise_std: s.plant.sensor_noise_std,
        quantum: s.plant.sensor_quantum,
    };
    sensor
        .validate()
        .map_err(|e| RunError::Params(e.to_string()))?;
    let mut rng = Rng::new(s.plant.seed);
    let cycles = s.cycles();
    let period = s.period_s();
    let substeps = s.plant.substeps;
    let mut link = PlantLink::open(&cfg.run_id, cfg.wait)?;
    let grant = rt::setup(cfg.cpu, cfg.fifo);
    for r in &grant.refusals {
        eprintln!("plant-sim: {r}");
    }
    link.wait_for_peer(cfg.peer_timeout)?;

    let mut rows: Vec<Row> = Vec::with_capacity(cycles as usize + 1);
    let mut latency = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|e| RunError::Output(format!("histogram: {e}")))?;
    let mut lateness = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|e| RunError::Output(format!("histogram: {e}")))?;
    let mut misses = 0u64;
    let mut progress = Progress {
        on: cfg.progress,
        label: cfg.label.clone(),
        total: cycles,
        last: Instant::now(),
    };
    let (mut late, mut timeouts, mut stale, mut late_run) = (0u64, 0u64, 0u64, 0u32);
    let mut held = CommandFields::default();
    let mut touching = [true; 2];
    let mut slipping = [false; 2];
    let period_d = Duration::from_secs_f64(period);
    let t0 = Instant::now() + Duration::from_millis(5);
    for seq in 0..cycles {
        if rt::terminated(stop) {
            return Err(RunError::Interrupted { cycles: seq });
        }
        let deadline = t0 + period_d.mul_f64(seq as f64);
        if cfg.mode == Mode::RealTime {
            sleep_until(deadline);
            let late_by = Instant::now().saturating_duration_since(deadline);
            let _ = lateness.record((late_by.as_nanos() as u64).max(1));
            if late_by >= period_d {
                misses += 1;
            }
        }
        let state = plant.state();
        let measured = sensor.measure(&state, &mut rng);
        let sample =
            SensorSample::new(seq, rt::monotonic_ns(), measured, flags(touching, slipping));
        let sent = Instant::now();
        link.send(sample)?;
        // Wait for the answer to this sample.
        let wait_until = match cfg.mode {
            Mode::Lockstep => sent + cfg.peer_timeout,
            Mode::RealTime => deadline + period_d,
        };
        let mut answer = None;
        loop {
            let now = Instant::now();
            if now >= wait_until {
                break;
            }
            match link.recv_timeout(wait_until - now) {
                Ok(Some(c)) if c.seq == seq => {
                    let dt = sent.elapsed().as_nanos() as u64;
                    let _ = latency.record(dt.max(1));
                    answer = Some(c);
                    break;
                }
                Ok(Some(_)) => stale += 1,
                Ok(None) => {
                    if !link.peer_alive() {
                        return Err(RunError::ControllerGone { seq });
                    }
                }
                Err(LinkError::PeerGone) => return Err(RunError::ControllerGone { seq }),
                Err(e) => return Err(e.into()),
            }
        }
        let is_late = answer.is_none();
        match answer {
            Some(c) => {
                held = CommandFields::from(&c);
                late_run = 0;
            }
            None if cfg.mode == Mode::Lockstep => {
                return Err(if link.peer_alive() {
                    RunError::ControllerSilent { seq }
                } else {
                    RunError::ControllerGone { seq }
                });
            }
            None => {
                late += 1;
                late_run += 1;
                if late_run == s.plant.command_timeout_periods {
                    timeouts += 1;
                }
                if late_run >= s.plant.command_timeout_periods
                    && s.plant.on_command_timeout == TimeoutAction::Release
                {
                    held.forces_n = [0.0; 4];
                }
            }
        }
        let rep = plant.step(held.forces_n, period, substeps);
        touching = rep.touching;
        slipping = rep.slipping;
        rows.push(Row {
            t_s: seq as f64 * period,
            state,
            command: held,
            applied_n: rep.applied_n,
            touching,
            slipping,
            late: is_late,
        });
        progress.tick(seq, seq as f64 * period);
    }
    // Tell the controller the run is over.
    let end = SensorSample::new(cycles, rt::monotonic_ns(), plant.state(), END_OF_RUN);
    let _ = link.send(end);
    progress.done(cycles);
    let c = plant.counters();
    Ok(Outcome {
        cycles,
        late_commands: late,
        command_timeouts: timeouts,
        stale_commands: stale,
        slip_events: c.total_slip_events(),
        contact_losses: c.total_contact_losses(),
        saturations: c.total_saturations(),
        latency_ns: latency,
        wakeup_lateness_ns: lateness,
        deadline_misses: misses,
        rows,
        grant,
    })
}

/// The trajectory file's header line.
pub const CSV_HEADER: &str = "t_s,x_m,vx_m_s,y_m,vy_m_s,phi_rad,omega_rad_s,\
f1x_n,f1y_n,f2x_n,f2y_n,fe1x_n,fe1y_n,fe2x_n,fe2y_n,k_n,\
theta1_before_deg,theta2_before_deg,theta1_deg,theta2_deg,grip_status,k_source,force_limited,\
touching1,touching2,slipping1,slipping2,applied1x_n,applied1y_n,applied2x_n,applied2y_n,late";

/// Writes trajectory.csv (no wall-clock column: lockstep runs are byte-identical).
pub fn write_trajectory(path: &Path, rows: &[Row]) -> Result<(), RunError> {
    let mut s = String::with_capacity(rows.len() * 400 + 400);
    s.push_str(CSV_HEADER);
    s.push('\n');
    for r in rows {
        let c = &r.command;
        let _ = write!(s, "{}", r.t_s);
        for v in r.state.iter().chain(&c.forces_n).chain(&c.equilibrating_n) {
            let _ = write!(s, ",{v}");
        }
        let _ = write!(s, ",{}", c.k_n);
        for v in c.theta_before_rad.iter().chain(&c.theta_rad) {
            let _ = write!(s, ",{}", v.to_degrees());
        }
        let _ = write!(
            s,
            ",{},{},{}",
            c.grip_status, c.minmax_kind, c.force_limited
        );
        for b in r.touching.iter().chain(&r.slipping) {
            let _ = write!(s, ",{}", u8::from(*b));
        }
        for v in &r.applied_n {
            let _ = write!(s, ",{v}");
        }
        let _ = writeln!(s, ",{}", u8::from(r.late));
    }
    std::fs::write(path, s).map_err(|e| RunError::Output(format!("{}: {e}", path.display())))
}

/// The plant's summary as JSON.
pub fn summary_json(cfg: &RunConfig, o: &Outcome) -> serde_json::Value {
    let h = &o.latency_ns;
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    serde_json::json!({
        "scenario": cfg.scenario.name,
        "mode": cfg.mode.name(),
        "wait": match cfg.wait { WaitMode::BusyPoll => "busy-poll", WaitMode::Event => "event" },
        "cycles": o.cycles,
        "late_commands": o.late_commands,
        "command_timeouts": o.command_timeouts,
        "stale_commands": o.stale_commands,
        "slip_events": o.slip_events,
        "contact_losses": o.contact_losses,
        "saturations": o.saturations,
        "latency_us": {
            "p50": us(0.5), "p99": us(0.99), "p999": us(0.999),
            "max": h.max() as f64 / 1000.0, "samples": h.len(),
        },
        "deadline_misses": o.deadline_misses,
        "wakeup_lateness_us": {
            "p50": o.wakeup_lateness_ns.value_at_quantile(0.5) as f64 / 1000.0,
            "p99": o.wakeup_lateness_ns.value_at_quantile(0.99) as f64 / 1000.0,
            "p999": o.wakeup_lateness_ns.value_at_quantile(0.999) as f64 / 1000.0,
            "max": o.wakeup_lateness_ns.max() as f64 / 1000.0,
            "samples": o.wakeup_lateness_ns.len(),
        },
        "rt": {
            "memory_locked": o.grant.memory_locked,
            "pinned_cpu": o.grant.pinned_cpu,
            "fifo_priority": o.grant.fifo_priority,
        },
    })
}

/// Writes trajectory.csv and plant-summary.json into `dir`.
pub fn write_outputs(dir: &Path, cfg: &RunConfig, o: &Outcome) -> Result<(), RunError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Output(format!("{}: {e}", dir.display())))?;
    write_trajectory(&dir.join("trajectory.csv"), &o.rows)?;
    let p = dir.join("plant-summary.json");
    let mut f =
        std::fs::File::create(&p).map_err(|e| RunError::Output(format!("{}: {e}", p.display())))?;
    writeln!(f, "{:#}", summary_json(cfg, o))
        .map_err(|e| RunError::Output(format!("{}: {e}", p.display())))
}
