//! The plant process's loop: publishes sensor samples at the control rate, applies the commands
//! it receives, records the trajectory and the figures of the run. A thin shell of I/O around
//! the parts, one concern each:
//!
//! | concern | module |
//! |---|---|
//! | when a period begins, how long an answer is waited for | [`crate::pacer`] |
//! | injected faults between the sensor and the controller | [`crate::faulty_link`], [`crate::faults`] |
//! | waiting for the answer (receive, poll, liveness) | [`crate::reply`] |
//! | which command to apply (answer, late, timeout, heartbeat, refusal, loss) | [`crate::hold`] |
//! | the plant itself | [`crate::dynamics`], [`crate::sensor`] |
//! | what each period leaves behind | [`crate::recorder`] |
//! | trajectory.csv and plant-summary.json | [`crate::output`] |
//!
//! One period `i`: wait for its start ([`Pacer::wait_for_period`]), draw its faults, measure the
//! state, publish the sample, wait for the answer ([`Pacer::answer_wait`]), let the
//! [`CommandHold`] decide the command, apply it (through stuck actuators if so injected), step
//! the plant, record the row.
//!
//! Two timing modes:
//! * [`TimingMode::Lockstep`]: the plant advances one period when the command for the current
//!   sample arrives, as fast as possible. Nothing depends on wall time, so two runs give
//!   byte-identical trajectory files. A sample the controller cannot answer (dropped, delayed
//!   or corrupted by an injected fault) is not waited for: the period passes with the previous
//!   command held, as in real time.
//! * [`TimingMode::Realtime`]: sensor samples go out on absolute deadlines `t0 + i T`; a command
//!   that has not arrived by the next deadline is late: the previous command is held
//!   (zero-order hold) and the late command is counted. The clock starts with the controller's
//!   answer to sample 0 (a start handshake, waited for at most the peer timeout).
//!
//! # Losing the controller
//!
//! In real time the plant asks whether the controller process is alive when the command times
//! out and then every `watchdog.liveness_check_periods` periods while commands stay missing. A
//! dead controller's stale iceoryx2 resources are removed (`cleanup_dead_nodes`) and the plant
//! keeps running on its deadlines, holding or releasing as the scenario says, until a new
//! controller connects to the same services and answers: the run resumes, and the run still
//! lasts `run.duration_s`. In lock-step the plant waits for the answer, checking the
//! controller's liveness every 100 ms; a dead controller is cleaned up and the plant waits for
//! a new one, sends the current sample again when it connects, and goes on. A controller that
//! left cleanly (SIGTERM, an error) is waited for in the same way. The wait is bounded by
//! `controller_loss_timeout` (default 5 s); after it, or when the run ends with the controller
//! still lost, the run ends with [`RunError::ControllerGone`]. `exit_on_controller_loss` ends it
//! at once.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use grasp_config::{FaultSpec, Scenario, TimingMode};
use grasp_ipc::{
    slipping_bit, touching_bit, LinkError, PlantLink, SensorSample, WaitMode, END_OF_RUN,
};
use grasp_records::RecordError;
use grasp_rt as rt;
use hdrhistogram::CreationError;

use crate::dynamics::{EventCounters, PerContact, Plant, PlantError, PlantParams, MAX_FINGERS};
use crate::faults::{Actuators, Injector};
use crate::faulty_link::{FaultyLink, LinkCounters, Published};
use crate::health::{peak_rss_kb, Event};
use crate::hold::{CommandHold, HoldConfig, HoldCounters, HoldError, Reply};
use crate::output;
use crate::pacer::{AnswerWait, Lockstep, Monotonic, Pacer, RealTime};
use crate::progress::Progress;
use crate::recorder::{Recorded, Recorder, Row};
use crate::reply::{lose, Waiting};
use crate::sensor::{Rng, SensorError, SensorModel};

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
    /// Write trajectory.csv (off for long soak runs; it is streamed either way, memory stays
    /// flat).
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
    Plant(PlantError),
    /// The scenario's sensor model is invalid.
    Sensor(SensorError),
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
    /// Writing an output file failed.
    Record(RecordError),
    /// The latency histograms could not be made.
    Histogram(CreationError),
    /// SIGINT or SIGTERM arrived.
    Interrupted {
        /// Cycles completed.
        cycles: u64,
    },
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Plant(e) => write!(f, "plant parameters: {e}"),
            Self::Sensor(e) => write!(f, "sensor model: {e}"),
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
            Self::Record(e) => write!(f, "writing results: {e}"),
            Self::Histogram(e) => write!(f, "latency histogram: {e}"),
            Self::Interrupted { cycles } => write!(f, "interrupted after {cycles} cycles"),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Plant(e) => Some(e),
            Self::Sensor(e) => Some(e),
            Self::Link(e) => Some(e),
            Self::Record(e) => Some(e),
            Self::Histogram(e) => Some(e),
            Self::ControllerSilent { .. }
            | Self::ControllerGone { .. }
            | Self::Interrupted { .. } => None,
        }
    }
}

impl From<LinkError> for RunError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}

impl From<PlantError> for RunError {
    fn from(e: PlantError) -> Self {
        Self::Plant(e)
    }
}

impl From<SensorError> for RunError {
    fn from(e: SensorError) -> Self {
        Self::Sensor(e)
    }
}

impl From<RecordError> for RunError {
    fn from(e: RecordError) -> Self {
        Self::Record(e)
    }
}

impl From<CreationError> for RunError {
    fn from(e: CreationError) -> Self {
        Self::Histogram(e)
    }
}

impl From<HoldError> for RunError {
    fn from(e: HoldError) -> Self {
        match e {
            HoldError::Protocol(d) => Self::Link(LinkError::Decode(d)),
            HoldError::ControllerGone { seq } => Self::ControllerGone { seq },
        }
    }
}

/// The figures of a run.
#[derive(Debug)]
pub struct Outcome {
    /// Periods simulated.
    pub cycles: u64,
    /// Slip events, contact losses and saturations of the plant.
    pub plant: EventCounters,
    /// Late, refused and held commands, timeouts, controller losses and recoveries.
    pub hold: HoldCounters,
    /// Injected faults and send errors.
    pub link: LinkCounters,
    /// Latency, wake-up lateness, deadline misses, trajectory rows.
    pub recorded: Recorded,
    /// The events kept by the log, in order.
    pub events: Vec<Event>,
    /// Events recorded in all.
    pub events_total: u64,
    /// Peak resident memory (VmHWM), kB.
    pub peak_rss_kb: Option<u64>,
    /// What the OS granted.
    pub grant: rt::RtGrant,
}

/// The plant's parameters from the scenario: its k contacts (normals made unit), the entries
/// after them zero. A scenario with more than [`MAX_FINGERS`] contacts (which the scenario's
/// validation refuses) keeps its contact count, which [`Plant::new`] then refuses.
pub fn plant_params(s: &Scenario) -> PlantParams {
    let mut contacts_m = [[0.0; 2]; MAX_FINGERS];
    let mut normals = [[0.0; 2]; MAX_FINGERS];
    for (c, (r, n)) in s
        .contacts
        .iter()
        .zip(contacts_m.iter_mut().zip(normals.iter_mut()))
    {
        let l = c.normal[0].hypot(c.normal[1]);
        *r = c.position_m;
        *n = [c.normal[0] / l, c.normal[1] / l];
    }
    PlantParams {
        mass_kg: s.object.mass_kg,
        inertia_kg_m2: s.object.inertia_kg_m2,
        stiffness: s.environment.stiffness,
        rest_pose: s.environment.rest_pose,
        n_contacts: s.contacts.len(),
        contacts_m,
        normals,
        mu: s.friction.mu,
        actuator_limit_n: s.plant.actuator_limit_n,
    }
}

/// The contact flags of a sensor sample: bit `i` for contact `i + 1` touching, bit `8 + i`
/// for it slipping (the unused contacts' flags are false, their bits zero).
pub fn contact_flags(touching: PerContact<bool>, slipping: PerContact<bool>) -> u32 {
    let bit = |on: bool, flag: u32| if on { flag } else { 0 };
    touching
        .iter()
        .zip(slipping.iter())
        .enumerate()
        .fold(0, |flags, (i, (&t, &s))| {
            flags | bit(t, touching_bit(i)) | bit(s, slipping_bit(i))
        })
}

/// A duration in ns, saturated at `u64::MAX` (584 years).
fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The parts of the loop and the state it carries from one period to the next.
struct Shell<'a> {
    stop: &'a AtomicBool,
    plant: Plant,
    sensor: SensorModel,
    rng: Rng,
    link: FaultyLink<PlantLink>,
    hold: CommandHold,
    recorder: Recorder,
    actuators: Actuators,
    touching: PerContact<bool>,
    slipping: PerContact<bool>,
    period_s: f64,
    substeps: u32,
    peer_timeout_ns: u64,
}

impl Shell<'_> {
    /// Period `seq`, from its start to its row.
    fn period(&mut self, seq: u64, pacer: &mut dyn Pacer) -> Result<(), RunError> {
        if let Some(start) = pacer.wait_for_period(seq) {
            self.recorder.period_start(start);
        }
        let t_s = seq as f64 * self.period_s;
        let (faults, windows) = self.link.begin_period(t_s);
        for kind in windows.events() {
            self.hold.log(kind, seq, rt::monotonic_ns(), 0);
        }
        let state = self.plant.state();
        // Always measure (the noise generator advances as without faults).
        let measured = self.sensor.measure(&state, &mut self.rng);
        let measured_ns = rt::monotonic_ns();
        if self.hold.is_lost() && self.link.link().peer_connected() {
            self.hold.controller_back(seq, rt::monotonic_ns());
        }
        let sent_ns = rt::monotonic_ns();
        let flags = contact_flags(self.touching, self.slipping);
        let published = self
            .link
            .publish(seq, &faults, measured, measured_ns, flags);
        let reply = self.reply(seq, &published, sent_ns, pacer)?;
        let decision = self.hold.decide(seq, reply, rt::monotonic_ns());
        if decision.check_liveness && !self.link.link().peer_alive() {
            let dead = self.link.link().peer_connected();
            lose(&mut self.hold, seq, dead)?;
        }
        let applied = self
            .actuators
            .apply(faults.stuck, decision.command.forces_n);
        let step = self.plant.step(applied, self.period_s, self.substeps);
        self.touching = step.touching;
        self.slipping = step.slipping;
        self.recorder.period(&Row {
            t_s,
            n_contacts: self.plant.n_contacts(),
            state,
            command: decision.command,
            applied_n: step.applied_n,
            touching: step.touching,
            slipping: step.slipping,
            late: decision.late,
        })?;
        Ok(())
    }

    /// The reply to period `seq`'s sample, waited for as the pacer says.
    fn reply(
        &mut self,
        seq: u64,
        published: &Published,
        sent_ns: u64,
        pacer: &mut dyn Pacer,
    ) -> Result<Reply, RunError> {
        let handshake = match pacer.answer_wait(seq, published.answerable) {
            AnswerWait::Skip => return Ok(Reply::Nothing),
            AnswerWait::Until(deadline_ns) => {
                return self.wait(seq, published, deadline_ns, sent_ns);
            }
            AnswerWait::Required { handshake } => handshake,
        };
        let until_ns = sent_ns.saturating_add(self.peer_timeout_ns);
        let r = self.wait(seq, published, until_ns, sent_ns)?;
        let answered = match r {
            Reply::Answer(_) => true,
            Reply::Refused => !handshake,
            Reply::Nothing => false,
        };
        if !answered {
            return Err(if self.link.link().peer_alive() {
                RunError::ControllerSilent { seq }
            } else {
                RunError::ControllerGone { seq }
            });
        }
        if handshake {
            pacer.restart(rt::monotonic_ns());
        }
        Ok(r)
    }

    fn wait(
        &mut self,
        seq: u64,
        published: &Published,
        until_ns: u64,
        sent_ns: u64,
    ) -> Result<Reply, RunError> {
        Waiting {
            link: self.link.link_mut(),
            hold: &mut self.hold,
            recorder: &mut self.recorder,
            stop: self.stop,
            peer_timeout_ns: self.peer_timeout_ns,
        }
        .answer(seq, &published.sample, until_ns, sent_ns)
    }
}

/// Runs the plant side of one run.
///
/// # Errors
/// See [`RunError`].
pub fn run(cfg: &RunConfig, stop: &AtomicBool) -> Result<Outcome, RunError> {
    let s = &cfg.scenario;
    let plant = Plant::new(plant_params(s), s.run.initial_state)?;
    let sensor = SensorModel {
        noise_std: s.plant.sensor_noise_std,
        quantum: s.plant.sensor_quantum,
    };
    sensor.validate()?;
    let trajectory = match &cfg.out_dir {
        Some(dir) if cfg.record_trajectory => {
            output::create_dir(dir)?;
            Some(output::create_trajectory(dir)?)
        }
        _ => None,
    };
    let recorder = Recorder::new(trajectory)?;
    let mut link = PlantLink::open(&cfg.run_id, cfg.wait)?;
    // The plant's number of contacts, sent in every sensor sample (`n_contacts`); a controller
    // of another finger count is refused like one of another version.
    let n_contacts = plant.n_contacts();
    link.expect_count(n_contacts);
    let grant = rt::setup(cfg.cpu, cfg.fifo);
    for r in &grant.refusals {
        eprintln!("plant-sim: {r}");
    }
    let injector = Injector::new(cfg.faults.clone(), cfg.fault_seed);
    // Plant::new checked the count: 2 to 6.
    let stamp = u8::try_from(n_contacts).unwrap_or(u8::MAX);
    let mut link = FaultyLink::new(link, injector, stamp);
    link.link_mut().wait_for_peer(cfg.peer_timeout)?;

    let hold = CommandHold::new(HoldConfig::from_scenario(
        s,
        cfg.mode,
        cfg.exit_on_controller_loss,
        cfg.controller_loss_timeout.map(ns),
    ));
    let touching = plant.touching();
    let mut shell = Shell {
        stop,
        plant,
        sensor,
        rng: Rng::new(s.plant.seed),
        link,
        hold,
        recorder,
        actuators: Actuators::default(),
        touching,
        slipping: [false; MAX_FINGERS],
        period_s: s.period_s(),
        substeps: s.plant.substeps,
        peer_timeout_ns: ns(cfg.peer_timeout),
    };
    let cycles = s.cycles();
    let mut progress = Progress::new(cfg.progress, &cfg.label, cycles);
    let mut lockstep = Lockstep;
    let mut realtime;
    let pacer: &mut dyn Pacer = match cfg.mode {
        TimingMode::Lockstep => &mut lockstep,
        TimingMode::Realtime => {
            realtime = RealTime::new(Monotonic, s.period_ns());
            &mut realtime
        }
    };
    for seq in 0..cycles {
        if rt::terminated(stop) {
            return Err(RunError::Interrupted { cycles: seq });
        }
        shell.period(seq, pacer)?;
        progress.tick(seq, seq as f64 * shell.period_s);
    }
    if shell.hold.is_lost() {
        // The run ended without its controller.
        return Err(RunError::ControllerGone { seq: cycles });
    }
    // Tell the controller the run is over.
    let end = SensorSample::new(
        cycles,
        rt::monotonic_ns(),
        shell.plant.state(),
        END_OF_RUN,
        stamp,
    );
    let _ = shell.link.link_mut().send(end);
    progress.done(cycles);
    Ok(Outcome {
        cycles,
        plant: shell.plant.counters(),
        hold: shell.hold.counters,
        link: shell.link.counters(),
        recorded: shell.recorder.finish()?,
        events: shell.hold.events.to_vec(),
        events_total: shell.hold.events.total(),
        peak_rss_kb: peak_rss_kb(),
        grant,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_flags_carry_each_contact_in_its_bit() {
        let flags = |t: [bool; MAX_FINGERS], s: [bool; MAX_FINGERS]| contact_flags(t, s);
        let none = [false; MAX_FINGERS];
        assert_eq!(flags(none, none), 0);
        let two = [true, true, false, false, false, false];
        assert_eq!(
            flags(
                [true, false, false, false, false, false],
                [false, true, false, false, false, false]
            ),
            grasp_ipc::CONTACT1_TOUCHING | grasp_ipc::CONTACT2_SLIPPING
        );
        assert_eq!(flags(two, two), 0b11 | 0b11 << 8);
        // Three contacts: bits 0..2 touching, 8..10 slipping (the protocol's layout).
        let three = [true, true, true, false, false, false];
        assert_eq!(flags(three, none), 0b111);
        assert_eq!(
            flags(three, [false, false, true, false, false, false]),
            0b111 | 1 << 10
        );
        // Six: every bit of the two bytes, and nothing else (END_OF_RUN stays clear).
        let six = [true; MAX_FINGERS];
        assert_eq!(flags(six, six), 0x3f | 0x3f << 8);
        assert_eq!(flags(six, six) & END_OF_RUN, 0);
        // Each contact flag is the protocol's bit for it.
        for i in 0..MAX_FINGERS {
            let mut one = none;
            one[i] = true;
            assert_eq!(flags(one, none), touching_bit(i));
            assert_eq!(flags(none, one), slipping_bit(i));
        }
    }

    #[test]
    fn hold_errors_keep_their_meaning_as_run_errors() {
        let e = grasp_ipc::DecodeError::VersionMismatch {
            expected: 1,
            found: 7,
        };
        let r = RunError::from(HoldError::Protocol(e));
        assert!(matches!(r, RunError::Link(LinkError::Decode(d)) if d == e));
        assert!(r
            .to_string()
            .contains("protocol version mismatch: this build speaks 1, peer sent 7"));
        let r = RunError::from(HoldError::ControllerGone { seq: 4 });
        assert!(matches!(r, RunError::ControllerGone { seq: 4 }));
    }

    #[test]
    fn durations_saturate_in_nanoseconds() {
        assert_eq!(ns(Duration::from_millis(3)), 3_000_000);
        assert_eq!(ns(Duration::MAX), u64::MAX);
    }
}
