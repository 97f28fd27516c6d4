//! The plant process: publishes sensor samples at the control rate, applies the commands it
//! receives, records the trajectory and the figures of the run.
//!
//! Two timing modes:
//! * [`TimingMode::Lockstep`]: the plant advances one period when the command for the current sample
//!   arrives, as fast as possible. Nothing depends on wall time, so two runs give byte-identical
//!   trajectory files.
//! * [`TimingMode::Realtime`]: sensor samples go out on absolute deadlines `t0 + i T`; a command that
//!   has not arrived by the next deadline is late: the previous command is held (zero-order
//!   hold) and the late command is counted. (With the event wait mode the plant polls the link
//!   rather than block past its deadline, see `POLL_SLEEP`.) After `command_timeout_periods` late periods in a row the
//!   actuators hold or release, as the scenario says (`plant.on_command_timeout`).
//!   The clock starts with the controller's answer to sample 0 (a start handshake, waited for
//!   at most the peer timeout): before it the hand has no command to hold, and a controller
//!   that takes a few periods to come up (e.g. one that is still finding out that its previous
//!   plant died) would otherwise leave the object with no grip for those periods.
//!
//! # Bad commands
//!
//! A command the link refuses (a non-finite number, a wrong magic or kind) is never applied: it
//! is counted by reason and the previous command is held. In lock-step it counts as the
//! period's (refused) answer, so the run goes on; in real time the plant keeps waiting for a
//! valid answer until the deadline. A protocol version mismatch ends the run (the peer speaks
//! another protocol). A command flagged [`SAFE_HOLD_FLAG`] (rt-loop's safe hold) answering the
//! current sample is applied like any answer; in real time a safe hold naming an older sample
//! is the controller's heartbeat while its sensor is stale: applied, and it keeps the command
//! timeout from firing (the controller is alive and asks to hold).
//!
//! # Losing the controller
//!
//! In real time, when the command timeout fires and then every
//! `watchdog.liveness_check_periods` periods while commands stay missing, the plant asks whether
//! the controller process is alive (`peer_alive`, which allocates: fault path only). A dead
//! controller's stale iceoryx2 resources are removed (`cleanup_dead_nodes`) and the plant keeps
//! running on its deadlines, holding or releasing as the scenario says, until a new controller
//! connects to the same services and answers: the run resumes, and the run still lasts
//! `run.duration_s` (a lost controller does not stop or extend it). In lock-step the plant waits
//! for the answer, checking the controller's liveness every 100 ms; a dead controller is cleaned
//! up and the plant waits for a new one, sends the current sample again when it connects, and
//! goes on. A controller that left cleanly (SIGTERM, an error) is waited for in the same way.
//! The wait is bounded by `controller_loss_timeout` (default 5 s); after it, or when the run
//! ends with the controller still lost, the run ends with [`RunError::ControllerGone`].
//! `exit_on_controller_loss` ends it at once (the behaviour before crash recovery).
//!
//! # Faults
//!
//! See [`crate::faults`]. In lock-step the plant does not wait for an answer to a sample it
//! dropped, delayed or corrupted (the controller cannot answer a sample it never got or cannot
//! decode): the period passes with the previous command held, as in real time.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use std::collections::VecDeque;

use grasp_config::{FaultKind, FaultSpec, Scenario, TimeoutAction, TimingMode};
use grasp_ipc::SAFE_HOLD_FLAG;
use grasp_ipc::{
    cleanup_dead_nodes, CommandSample, DecodeError, LinkError, PlantLink, SensorSample, WaitMode,
    CONTACT1_SLIPPING, CONTACT1_TOUCHING, CONTACT2_SLIPPING, CONTACT2_TOUCHING, END_OF_RUN,
};
use grasp_rt as rt;
use hdrhistogram::Histogram;

use crate::dynamics::{Plant, PlantParams};
use crate::faults::Injector;
use crate::health::{peak_rss_kb, Event, EventKind, EventLog};
use crate::sensor::{Rng, SensorModel};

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
    pub mode: TimingMode,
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
    /// Injected faults (the scenario's and the command line's).
    pub faults: Vec<FaultSpec>,
    /// Seed of the fault generator.
    pub fault_seed: u64,
    /// Keep the trajectory (off for long soak runs: memory stays flat).
    pub record_trajectory: bool,
    /// End the run when the controller is lost instead of waiting for a new one.
    pub exit_on_controller_loss: bool,
    /// How long to wait for a new controller after a loss before the run ends with
    /// [`RunError::ControllerGone`] (`None`: real time, until the run's end; lock-step, until
    /// a signal).
    pub controller_loss_timeout: Option<Duration>,
}

impl RunConfig {
    /// A configuration with the scenario's faults, trajectory recording on, and the given
    /// essentials; the rest at their defaults (no pinning, no SCHED_FIFO, 10 s peer timeout).
    pub fn new(scenario: Scenario, run_id: &str, wait: WaitMode, mode: TimingMode) -> Self {
        let faults = scenario.faults.specs().unwrap_or_default();
        let fault_seed = scenario.faults.seed;
        Self {
            scenario,
            run_id: run_id.to_owned(),
            wait,
            mode,
            out_dir: None,
            label: "plant-sim".into(),
            progress: false,
            peer_timeout: Duration::from_secs(10),
            cpu: None,
            fifo: None,
            faults,
            fault_seed,
            record_trajectory: true,
            exit_on_controller_loss: false,
            controller_loss_timeout: Some(Duration::from_secs(5)),
        }
    }
}

/// Why a run failed.
#[derive(Debug)]
pub enum RunError {
    /// The scenario's plant parameters are invalid.
    Params(String),
    /// The link failed (including a refused sample, such as a protocol version mismatch).
    Link(LinkError),
    /// The controller did not answer within the peer timeout (lock-step, or the first sample
    /// in real time).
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
    pub k_source: u8,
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
            k_source: c.k_source,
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
    /// Commands answering another sample than the current one (not safe holds), dropped.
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
    /// Periods in which each fault acted, indexed like `FaultKind::ALL`.
    pub faults_injected: [u64; 6],
    /// Delays not injected because the queue of held-back samples was full.
    pub delay_skipped: u64,
    /// Commands refused by reason: non-finite, bad magic, wrong kind.
    pub refused_commands: [u64; 3],
    /// Safe-hold commands applied as the answer to their sample.
    pub hold_commands: u64,
    /// Safe-hold heartbeats applied (real time, controller's sensor stale).
    pub heartbeat_holds: u64,
    /// Lock-step: safe-hold heartbeats not applied (the answer to the sample follows).
    pub ignored_heartbeats: u64,
    /// Commands answering a sample that was already answered (a duplicate answered twice).
    pub repeat_answers: u64,
    /// Controller losses (left or found dead).
    pub controller_losses: u64,
    /// Controller reconnections after a loss.
    pub controller_returns: u64,
    /// Sensor samples the transport failed to send.
    pub send_errors: u64,
    /// Command timeouts and controller losses that ended with a valid command.
    pub recoveries: u64,
    /// Longest time from a command timeout or controller loss to the next valid command, ns.
    pub max_recover_ns: u64,
    /// The events kept by the log, in order.
    pub events: Vec<Event>,
    /// Events recorded in all.
    pub events_total: u64,
    /// Peak resident memory (VmHWM), kB.
    pub peak_rss_kb: Option<u64>,
    /// The trajectory (empty when not recorded).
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
        if self.on && i.is_multiple_of(64) && self.last.elapsed() >= Duration::from_millis(200) {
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

/// Most samples held back at once by the `delay` fault (preallocated; more are not delayed).
const DELAY_QUEUE: usize = 64;

/// Slice of the lock-step wait between two liveness checks of the controller.
const LOCKSTEP_SLICE: Duration = Duration::from_millis(100);

/// Real time, event wait mode: the plant polls for the answer (spinning for `POLL_SPIN` after
/// the send, when the answer usually comes, then `try_recv` and a sleep of `POLL_SLEEP`) instead
/// of blocking on the event. iceoryx2's event wait times out through the socket
/// receive timeout, which the kernel rounds up to its tick (4 ms at HZ=250: a 1 ms timeout takes
/// about 8 ms), so a blocking wait for a command that does not come would overrun the next
/// deadline by several periods.
const POLL_SLEEP: Duration = Duration::from_micros(50);
const POLL_SPIN: Duration = Duration::from_micros(200);

/// What came back for one sample.
enum Reply {
    /// A command answering it (control or safe hold).
    Answer(CommandSample),
    /// Lock-step: the answer was refused (not applied); the period goes on with the held
    /// command.
    Refused,
    /// Nothing by the deadline.
    Nothing,
}

/// The plant's side of the controller connection: counters, events and the lost state.
struct Peer {
    mode: TimingMode,
    exit_on_loss: bool,
    loss_timeout: Option<Duration>,
    peer_timeout: Duration,
    lost: bool,
    lost_since: Instant,
    /// CLOCK_MONOTONIC ns of the timeout or loss not yet recovered from (0: none).
    trouble_since_ns: u64,
    stale: u64,
    refused: [u64; 3],
    hold_commands: u64,
    heartbeat_holds: u64,
    ignored_heartbeats: u64,
    answered: Option<u64>,
    repeat_answers: u64,
    heartbeat: Option<CommandSample>,
    losses: u64,
    returns: u64,
    recoveries: u64,
    max_recover_ns: u64,
    events: EventLog,
}

impl Peer {
    fn log(&mut self, kind: EventKind, seq: u64, span_ns: u64) {
        self.events.push(Event {
            kind,
            t_ns: rt::monotonic_ns(),
            seq,
            span_ns,
        });
    }

    fn trouble(&mut self) {
        if self.trouble_since_ns == 0 {
            self.trouble_since_ns = rt::monotonic_ns().max(1);
        }
    }

    /// The controller is gone: clean up a dead one, and either end the run or carry on.
    fn lose(&mut self, seq: u64, dead: bool) -> Result<(), RunError> {
        if self.lost {
            return Ok(());
        }
        if dead {
            cleanup_dead_nodes();
        }
        self.lost = true;
        self.lost_since = Instant::now();
        self.losses += 1;
        self.trouble();
        self.log(EventKind::ControllerLost { dead }, seq, 0);
        if self.exit_on_loss {
            return Err(RunError::ControllerGone { seq });
        }
        Ok(())
    }

    /// While lost: has a new controller connected?
    fn check_back(&mut self, link: &PlantLink, seq: u64) -> bool {
        if self.lost && link.peer_connected() {
            self.lost = false;
            self.returns += 1;
            self.log(EventKind::ControllerBack, seq, 0);
            return true;
        }
        false
    }

    fn recovered(&mut self, seq: u64) {
        if self.trouble_since_ns != 0 {
            let span = rt::monotonic_ns().saturating_sub(self.trouble_since_ns);
            self.recoveries += 1;
            self.max_recover_ns = self.max_recover_ns.max(span);
            self.trouble_since_ns = 0;
            self.log(EventKind::Recovered, seq, span);
        }
    }

    fn refuse(&mut self, e: &DecodeError) -> Result<(), RunError> {
        let i = match e {
            DecodeError::NonFinite { .. } => 0,
            DecodeError::BadMagic { .. } => 1,
            DecodeError::WrongKind { .. } => 2,
            DecodeError::VersionMismatch { .. } => {
                return Err(RunError::Link(LinkError::Decode(*e)));
            }
        };
        if let Some(c) = self.refused.get_mut(i) {
            *c += 1;
        }
        Ok(())
    }

    /// The loss has lasted longer than the loss timeout.
    fn gave_up(&self) -> bool {
        self.lost
            && self
                .loss_timeout
                .is_some_and(|t| self.lost_since.elapsed() >= t)
    }

    /// Waits until `until` for the answer to sample `seq`. In lock-step, `until` is extended
    /// while the controller is lost (the loss timeout bounds the wait then).
    #[allow(clippy::too_many_arguments)]
    fn wait(
        &mut self,
        link: &mut PlantLink,
        seq: u64,
        sample: &SensorSample,
        mut until: Instant,
        latency: &mut Histogram<u64>,
        sent: Instant,
        stop: &AtomicBool,
    ) -> Result<Reply, RunError> {
        self.heartbeat = None;
        loop {
            if self.gave_up() {
                return Err(RunError::ControllerGone { seq });
            }
            let now = Instant::now();
            if self.lost && self.mode == TimingMode::Lockstep {
                if rt::terminated(stop) {
                    return Err(RunError::Interrupted { cycles: seq });
                }
                until = now + LOCKSTEP_SLICE;
            }
            if now >= until {
                return Ok(Reply::Nothing);
            }
            if self.lost {
                if self.check_back(link, seq) {
                    if self.mode == TimingMode::Lockstep {
                        // Our history reaches the new controller with this send.
                        let _ = link.send(*sample);
                        until = Instant::now() + self.peer_timeout;
                    }
                    continue;
                }
                std::thread::sleep((until - now).min(Duration::from_micros(500)));
                continue;
            }
            let got = match self.mode {
                TimingMode::Lockstep => link.recv_timeout((until - now).min(LOCKSTEP_SLICE)),
                TimingMode::Realtime if link.wait_mode() == WaitMode::Event => {
                    match link.try_recv() {
                        // Its ports left the services: gone cleanly (a dead peer keeps them until
                        // it is cleaned up). Two atomic loads.
                        Ok(None) if !link.peer_connected() => Err(LinkError::PeerGone),
                        Ok(None) => {
                            if sent.elapsed() < POLL_SPIN {
                                std::hint::spin_loop();
                            } else {
                                std::thread::sleep((until - now).min(POLL_SLEEP));
                            }
                            continue;
                        }
                        other => other,
                    }
                }
                TimingMode::Realtime => link.recv_timeout(until - now),
            };
            match got {
                Ok(Some(c)) => {
                    let hold = c.flags & SAFE_HOLD_FLAG != 0;
                    if !hold && self.answered.is_some_and(|a| a == c.seq) {
                        // A second answer to a sample already answered (never expected).
                        self.repeat_answers += 1;
                    }
                    if c.seq == seq {
                        let _ = latency.record((sent.elapsed().as_nanos() as u64).max(1));
                        self.hold_commands += u64::from(hold);
                        self.answered = Some(seq);
                        return Ok(Reply::Answer(c));
                    }
                    if hold && c.seq < seq && self.mode == TimingMode::Realtime {
                        self.heartbeat_holds += 1;
                        self.heartbeat = Some(c);
                    } else if hold && c.seq < seq {
                        // Lock-step: a heartbeat of a controller that found us slow; the
                        // answer to this sample follows.
                        self.ignored_heartbeats += 1;
                    } else {
                        self.stale += 1;
                    }
                }
                Ok(None) => {
                    if self.mode == TimingMode::Lockstep && !link.peer_alive() {
                        let dead = link.peer_connected();
                        self.lose(seq, dead)?;
                    }
                }
                Err(LinkError::PeerGone) => self.lose(seq, false)?,
                Err(LinkError::Decode(e)) => {
                    self.refuse(&e)?;
                    if self.mode == TimingMode::Lockstep {
                        return Ok(Reply::Refused);
                    }
                }
                Err(e) => return Err(e.into()),
            }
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
    let mut faults = Injector::new(cfg.faults.clone(), cfg.fault_seed);
    let cycles = s.cycles();
    let period = s.period_s();
    let substeps = s.plant.substeps;
    let timeout_periods = s.plant.command_timeout_periods;
    let liveness_periods = u64::from(s.watchdog.liveness_check_periods.max(1));
    let mut link = PlantLink::open(&cfg.run_id, cfg.wait)?;
    let grant = rt::setup(cfg.cpu, cfg.fifo);
    for r in &grant.refusals {
        eprintln!("plant-sim: {r}");
    }
    link.wait_for_peer(cfg.peer_timeout)?;

    let mut rows: Vec<Row> = if cfg.record_trajectory {
        Vec::with_capacity(cycles as usize + 1)
    } else {
        Vec::new()
    };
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
    let mut peer = Peer {
        mode: cfg.mode,
        exit_on_loss: cfg.exit_on_controller_loss,
        loss_timeout: cfg.controller_loss_timeout,
        peer_timeout: cfg.peer_timeout,
        lost: false,
        lost_since: Instant::now(),
        trouble_since_ns: 0,
        stale: 0,
        refused: [0; 3],
        hold_commands: 0,
        heartbeat_holds: 0,
        ignored_heartbeats: 0,
        answered: None,
        repeat_answers: 0,
        heartbeat: None,
        losses: 0,
        returns: 0,
        recoveries: 0,
        max_recover_ns: 0,
        events: EventLog::default(),
    };
    let (mut late, mut timeouts, mut late_run) = (0u64, 0u64, 0u32);
    let mut send_errors = 0u64;
    let mut held = CommandFields::default();
    let mut touching = [true; 2];
    let mut slipping = [false; 2];
    let mut delayed: VecDeque<(u64, SensorSample)> = VecDeque::with_capacity(DELAY_QUEUE);
    let mut delay_skipped = 0u64;
    let mut frozen: Option<([f64; 6], u64)> = None;
    let mut last_faults = crate::faults::PeriodFaults::default();
    let mut last_windows = [false; 6];
    let mut stuck_forces = [0.0; 4];
    let mut last_applied = [0.0; 4];
    let period_d = Duration::from_secs_f64(period);
    let mut t0 = Instant::now() + Duration::from_millis(5);
    for seq in 0..cycles {
        if rt::terminated(stop) {
            return Err(RunError::Interrupted { cycles: seq });
        }
        let deadline = t0 + period_d.mul_f64(seq as f64);
        if cfg.mode == TimingMode::Realtime {
            sleep_until(deadline);
            let late_by = Instant::now().saturating_duration_since(deadline);
            let _ = lateness.record((late_by.as_nanos() as u64).max(1));
            if late_by >= period_d {
                misses += 1;
            }
        }
        let t_s = seq as f64 * period;
        let pf = if faults.is_empty() {
            crate::faults::PeriodFaults::default()
        } else {
            faults.decide(t_s)
        };
        let windows = faults.windows_at(t_s);
        for ((kind, was), now) in FaultKind::ALL.into_iter().zip(last_windows).zip(windows) {
            match (was, now) {
                (false, true) => peer.log(EventKind::FaultStart(kind), seq, 0),
                (true, false) => peer.log(EventKind::FaultEnd(kind), seq, 0),
                _ => {}
            }
        }
        last_windows = windows;
        let state = plant.state();
        // Always measure (the noise generator advances as without faults).
        let fresh = (sensor.measure(&state, &mut rng), rt::monotonic_ns());
        let (measured, time_ns) = match (pf.freeze, frozen) {
            (true, Some(f)) => f,
            _ => {
                frozen = Some(fresh);
                fresh
            }
        };
        let mut sample = SensorSample::new(seq, time_ns, measured, flags(touching, slipping));
        if let Some(i) = pf.nan {
            if let Some(v) = sample.state.get_mut(i) {
                *v = f64::NAN;
            }
        }
        if peer.lost {
            peer.check_back(&link, seq);
        }
        let sent = Instant::now();
        let mut sent_now = false;
        if pf.drop {
        } else if let Some(k) = pf.delay.filter(|_| delayed.len() < DELAY_QUEUE) {
            delayed.push_back((seq + u64::from(k), sample));
        } else {
            if pf.delay.is_some() {
                delay_skipped += 1;
            }
            send_errors += u64::from(link.send(sample).is_err());
            if pf.duplicate {
                send_errors += u64::from(link.send(sample).is_err());
            }
            sent_now = true;
        }
        while delayed.front().is_some_and(|(due, _)| *due <= seq) {
            if let Some((_, d)) = delayed.pop_front() {
                send_errors += u64::from(link.send(d).is_err());
            }
        }
        // Wait for the answer to this sample.
        let expect = sent_now && pf.nan.is_none();
        // In real time, sample 0 is a start handshake: its answer is waited for (at most the
        // peer timeout), then the clock starts.
        let handshake = cfg.mode == TimingMode::Realtime && seq == 0 && expect;
        let reply = match cfg.mode {
            TimingMode::Lockstep if !expect => Reply::Nothing,
            TimingMode::Realtime if !handshake => peer.wait(
                &mut link,
                seq,
                &sample,
                deadline + period_d,
                &mut latency,
                sent,
                stop,
            )?,
            _ => {
                let r = peer.wait(
                    &mut link,
                    seq,
                    &sample,
                    sent + cfg.peer_timeout,
                    &mut latency,
                    sent,
                    stop,
                )?;
                let answered = match r {
                    Reply::Answer(_) => true,
                    Reply::Refused => !handshake,
                    Reply::Nothing => false,
                };
                if !answered {
                    return Err(if link.peer_alive() {
                        RunError::ControllerSilent { seq }
                    } else {
                        RunError::ControllerGone { seq }
                    });
                }
                if handshake {
                    t0 = Instant::now();
                }
                r
            }
        };
        let mut is_late = false;
        match reply {
            Reply::Answer(c) => {
                held = CommandFields::from(&c);
                late_run = 0;
                peer.recovered(seq);
            }
            Reply::Nothing if peer.heartbeat.is_some() => {
                if let Some(c) = peer.heartbeat.take() {
                    held = CommandFields::from(&c);
                }
                late_run = 0;
                peer.recovered(seq);
            }
            Reply::Refused | Reply::Nothing => {
                is_late = true;
                late += 1;
                late_run = late_run.saturating_add(1);
                if late_run == timeout_periods {
                    timeouts += 1;
                    peer.trouble();
                    peer.log(EventKind::CommandTimeout, seq, 0);
                }
                let since = u64::from(late_run.saturating_sub(timeout_periods));
                if cfg.mode == TimingMode::Realtime
                    && late_run >= timeout_periods
                    && !peer.lost
                    && since.is_multiple_of(liveness_periods)
                    && !link.peer_alive()
                {
                    let dead = link.peer_connected();
                    peer.lose(seq, dead)?;
                }
                if late_run >= timeout_periods
                    && s.plant.on_command_timeout == TimeoutAction::Release
                {
                    held = CommandFields::default();
                }
            }
        }
        if pf.stuck && !last_faults.stuck {
            stuck_forces = last_applied;
        }
        let apply = if pf.stuck {
            stuck_forces
        } else {
            held.forces_n
        };
        last_applied = apply;
        last_faults = pf;
        let rep = plant.step(apply, period, substeps);
        touching = rep.touching;
        slipping = rep.slipping;
        if cfg.record_trajectory {
            rows.push(Row {
                t_s,
                state,
                command: held,
                applied_n: rep.applied_n,
                touching,
                slipping,
                late: is_late,
            });
        }
        progress.tick(seq, t_s);
    }
    if peer.lost {
        // The run ended without its controller.
        return Err(RunError::ControllerGone { seq: cycles });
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
        stale_commands: peer.stale,
        slip_events: c.total_slip_events(),
        contact_losses: c.total_contact_losses(),
        saturations: c.total_saturations(),
        latency_ns: latency,
        wakeup_lateness_ns: lateness,
        deadline_misses: misses,
        faults_injected: faults.injected,
        delay_skipped,
        refused_commands: peer.refused,
        hold_commands: peer.hold_commands,
        heartbeat_holds: peer.heartbeat_holds,
        ignored_heartbeats: peer.ignored_heartbeats,
        repeat_answers: peer.repeat_answers,
        controller_losses: peer.losses,
        controller_returns: peer.returns,
        send_errors,
        recoveries: peer.recoveries,
        max_recover_ns: peer.max_recover_ns,
        events: peer.events.to_vec(),
        events_total: peer.events.total(),
        peak_rss_kb: peak_rss_kb(),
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
        let _ = write!(s, ",{},{},{}", c.grip_status, c.k_source, c.force_limited);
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
    let mut injected = serde_json::Map::new();
    for (k, n) in FaultKind::ALL.iter().zip(o.faults_injected) {
        injected.insert(k.name().into(), n.into());
    }
    let events: Vec<serde_json::Value> = o
        .events
        .iter()
        .map(|e| {
            serde_json::json!({
                "kind": e.kind.name(), "t_ns": e.t_ns, "seq": e.seq, "span_ns": e.span_ns,
            })
        })
        .collect();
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
        "faults": {
            "seed": cfg.fault_seed,
            "specs": cfg.faults.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
            "injected": injected,
            "delay_skipped": o.delay_skipped,
        },
        "refused_commands": {
            "non_finite": o.refused_commands[0], "bad_magic": o.refused_commands[1],
            "wrong_kind": o.refused_commands[2],
            "total": o.refused_commands.iter().sum::<u64>(),
        },
        "hold_commands": o.hold_commands,
        "heartbeat_holds": o.heartbeat_holds,
        "ignored_heartbeats": o.ignored_heartbeats,
        "repeat_answers": o.repeat_answers,
        "controller": {
            "losses": o.controller_losses, "returns": o.controller_returns,
            "recoveries": o.recoveries,
            "max_recover_ms": o.max_recover_ns as f64 / 1e6,
        },
        "send_errors": o.send_errors,
        "events": events,
        "events_total": o.events_total,
        "peak_rss_kb": o.peak_rss_kb,
        "on_command_timeout": match cfg.scenario.plant.on_command_timeout {
            TimeoutAction::Hold => "hold", TimeoutAction::Release => "release",
        },
        "command_timeout_periods": cfg.scenario.plant.command_timeout_periods,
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
    if cfg.record_trajectory {
        write_trajectory(&dir.join("trajectory.csv"), &o.rows)?;
    }
    let p = dir.join("plant-summary.json");
    let mut f =
        std::fs::File::create(&p).map_err(|e| RunError::Output(format!("{}: {e}", p.display())))?;
    writeln!(f, "{:#}", summary_json(cfg, o))
        .map_err(|e| RunError::Output(format!("{}: {e}", p.display())))
}
