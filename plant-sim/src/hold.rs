//! Which command the actuators apply in each period, and what the plant makes of what the
//! controller sends: pure logic on plain values (the caller passes the clock in, every decision
//! is a returned value), no I/O, no allocation, no panic. The run loop ([`crate::run`]) is the
//! I/O around it: it receives, sleeps, asks the link whether the controller is alive, and
//! feeds the results in here.
//!
//! # While waiting for the answer to sample `seq`
//!
//! [`CommandHold::on_command`] sorts each command received:
//!
//! * its `seq` is the awaited one: the **answer**, applied (a command flagged
//!   [`SAFE_HOLD_FLAG`], rt-loop's safe hold, answering the sample is applied like any
//!   answer, and counted);
//! * a safe hold naming an older sample is the controller's **heartbeat** while its sensor is
//!   stale: in real time it is kept, and applied at the deadline when no answer came; in
//!   lock-step it is ignored (the answer to the sample follows);
//! * anything else answers another sample: **stale**, dropped.
//!
//! A second plain answer to a sample already answered is counted as a repeat (never
//! expected). [`CommandHold::on_refused`] takes a command the link refused: a non-finite
//! number, a wrong magic or kind is counted by [`Refusal`] and never applied; in lock-step it
//! is the period's (refused) answer, so the run goes on; in real time the wait goes on until
//! the deadline. A protocol version mismatch ends the run (the peer speaks another protocol), and
//! so does a command for another number of fingers than the scenario's contacts (the peer runs
//! another scenario): the link refuses it ([`DecodeError::CountMismatch`], naming both counts).
//!
//! # At the end of the period
//!
//! [`CommandHold::decide`] returns the command to apply: the answer, else the heartbeat, else
//! the previous command held (the period is *late*). After `command_timeout_periods` late
//! periods in a row the command times out (counted, logged once): from then on the actuators
//! hold the last command or release (zero force), as the scenario says. In real time the
//! decision asks the caller to check whether the controller process is alive at the timeout
//! and then every `liveness_check_periods` periods while commands stay missing.
//!
//! # Losing the controller
//!
//! [`CommandHold::controller_lost`] (left, or found dead) and
//! [`CommandHold::controller_back`] (a new controller connected) are counted and logged; a
//! loss with `exit_on_controller_loss` ends the run at once, and a loss that lasts
//! `controller_loss_timeout_ns` makes [`CommandHold::gave_up`] true. The first valid command
//! after a timeout or a loss is a recovery, logged with the time since the trouble began.

use grasp_config::{Scenario, TimeoutAction, TimingMode};
use grasp_ipc::{CommandSample, DecodeError, SAFE_HOLD_FLAG};

use crate::dynamics::{Forces, PerContact};
use crate::health::{Event, EventKind, EventLog};

/// Why a command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Refusal {
    /// A number is NaN or infinite.
    NonFinite = 0,
    /// The bytes are not a grasp sample (magic number).
    BadMagic = 1,
    /// A sensor sample where a command was expected.
    WrongKind = 2,
}

impl Refusal {
    /// Number of reasons.
    pub const COUNT: usize = 3;

    /// Every reason, in code order.
    pub const ALL: [Refusal; Self::COUNT] = [Self::NonFinite, Self::BadMagic, Self::WrongKind];

    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::NonFinite => "non_finite",
            Self::BadMagic => "bad_magic",
            Self::WrongKind => "wrong_kind",
        }
    }

    /// The reason for a command the link refused; `None` for a version mismatch, which is not
    /// a bad command but a peer that must be refused altogether.
    pub fn from_decode(e: &DecodeError) -> Option<Self> {
        match e {
            DecodeError::NonFinite { .. } => Some(Self::NonFinite),
            DecodeError::BadMagic { .. } => Some(Self::BadMagic),
            DecodeError::WrongKind { .. } => Some(Self::WrongKind),
            // A peer of another version, another finger count, or one that writes where its
            // count says nothing is: not a bad command but a peer to refuse altogether.
            DecodeError::VersionMismatch { .. }
            | DecodeError::BadCount { .. }
            | DecodeError::CountMismatch { .. }
            | DecodeError::UnusedNotZero { .. } => None,
        }
    }
}

/// The fields of a command the actuators apply and the trajectory keeps, for up to
/// [`MAX_FINGERS`](crate::dynamics::MAX_FINGERS) fingers (the entries of the unused fingers zero).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandFields {
    /// Total fingertip command `[f1x, f1y, ..., f6x, f6y]`, N.
    pub forces_n: Forces,
    /// Without internal force, N.
    pub equilibrating_n: Forces,
    /// Internal force, N.
    pub k_n: f64,
    /// Friction angles without internal force, rad.
    pub theta_before_rad: PerContact<f64>,
    /// Friction angles of the command, rad.
    pub theta_rad: PerContact<f64>,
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

/// Settings of the command hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HoldConfig {
    /// Timing mode.
    pub mode: TimingMode,
    /// Late periods in a row that make a command timeout (`plant.command_timeout_periods`).
    pub command_timeout_periods: u32,
    /// What the actuators do on a command timeout (`plant.on_command_timeout`).
    pub on_command_timeout: TimeoutAction,
    /// Real time: while commands stay missing after a timeout, ask whether the controller is
    /// alive every this many periods (`watchdog.liveness_check_periods`, at least 1).
    pub liveness_check_periods: u32,
    /// A controller loss ends the run at once.
    pub exit_on_controller_loss: bool,
    /// A loss that lasts this long ends the run, ns (`None`: no limit).
    pub controller_loss_timeout_ns: Option<u64>,
}

impl HoldConfig {
    /// The scenario's settings, in `mode`, with the command line's loss handling.
    pub fn from_scenario(
        s: &Scenario,
        mode: TimingMode,
        exit_on_controller_loss: bool,
        controller_loss_timeout_ns: Option<u64>,
    ) -> Self {
        Self {
            mode,
            command_timeout_periods: s.plant.command_timeout_periods,
            on_command_timeout: s.plant.on_command_timeout,
            liveness_check_periods: s.watchdog.liveness_check_periods,
            exit_on_controller_loss,
            controller_loss_timeout_ns,
        }
    }
}

/// Counters of a run (plain integers, updated in the loop).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HoldCounters {
    /// Periods without a valid answer (or heartbeat): the previous command was held.
    pub late_commands: u64,
    /// Command timeouts (late periods in a row reaching the limit).
    pub command_timeouts: u64,
    /// Commands answering another sample than the awaited one (not safe holds), dropped.
    pub stale_commands: u64,
    /// Refused commands by [`Refusal`] code.
    pub refused: [u64; Refusal::COUNT],
    /// Safe-hold commands applied as the answer to their sample.
    pub hold_commands: u64,
    /// Real time: safe-hold heartbeats received (the last one is applied when no answer
    /// comes by the deadline).
    pub heartbeat_holds: u64,
    /// Lock-step: safe-hold heartbeats not applied (the answer to the sample follows).
    pub ignored_heartbeats: u64,
    /// Commands answering a sample that was already answered.
    pub repeat_answers: u64,
    /// Controller losses (left or found dead).
    pub controller_losses: u64,
    /// Controller reconnections after a loss.
    pub controller_returns: u64,
    /// Command timeouts and controller losses that ended with a valid command.
    pub recoveries: u64,
    /// Longest time from a command timeout or controller loss to the next valid command, ns.
    pub max_recover_ns: u64,
}

impl HoldCounters {
    /// Commands refused for `reason`.
    pub fn refused(&self, reason: Refusal) -> u64 {
        self.refused.get(reason as usize).copied().unwrap_or(0)
    }

    /// Commands refused, all reasons.
    pub fn refused_total(&self) -> u64 {
        self.refused.iter().sum()
    }
}

/// What came of the wait for one sample's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "a command (328 B) moved by value: boxing it would allocate in the loop"
)]
pub enum Reply {
    /// A command answering it (control or safe hold).
    Answer(CommandSample),
    /// Lock-step: the answer was refused (not applied); the period goes on with the held
    /// command.
    Refused,
    /// Nothing by the deadline (or nothing waited for).
    Nothing,
}

/// Whether the wait for the answer is over.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "a command (328 B) moved by value: boxing it would allocate in the loop"
)]
pub enum WaitStep {
    /// It is: this is the period's reply.
    Done(Reply),
    /// Keep waiting (until the deadline).
    Continue,
}

/// The command of one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// What the actuators apply over the period.
    pub command: CommandFields,
    /// No valid answer or heartbeat came: the previous command is held (or released).
    pub late: bool,
    /// Ask now whether the controller process is alive (real time, commands missing).
    pub check_liveness: bool,
}

/// Why the run must end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoldError {
    /// The controller speaks another protocol version.
    Protocol(DecodeError),
    /// The controller is gone and the run does not wait for another
    /// (`exit_on_controller_loss`).
    ControllerGone {
        /// The sample left unanswered.
        seq: u64,
    },
}

impl core::fmt::Display for HoldError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Protocol(e) => write!(f, "rejected sample from peer: {e}"),
            Self::ControllerGone { seq } => write!(
                f,
                "the controller is gone (while waiting for the answer to sample {seq})"
            ),
        }
    }
}

impl core::error::Error for HoldError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Protocol(e) => Some(e),
            Self::ControllerGone { .. } => None,
        }
    }
}

/// The per-run state machine (see the module documentation).
#[derive(Clone, Debug)]
pub struct CommandHold {
    cfg: HoldConfig,
    held: CommandFields,
    late_run: u32,
    /// Since when the controller is lost, ns (`None`: not lost).
    lost_since_ns: Option<u64>,
    /// Since when a timeout or loss is not recovered from, ns.
    trouble_since_ns: Option<u64>,
    answered: Option<u64>,
    heartbeat: Option<CommandSample>,
    /// Counters.
    pub counters: HoldCounters,
    /// Transitions, and the fault windows the loop logs here.
    pub events: EventLog,
}

impl CommandHold {
    /// A hold with no command yet (zero force until the first answer).
    pub fn new(cfg: HoldConfig) -> Self {
        Self {
            cfg,
            held: CommandFields::default(),
            late_run: 0,
            lost_since_ns: None,
            trouble_since_ns: None,
            answered: None,
            heartbeat: None,
            counters: HoldCounters::default(),
            events: EventLog::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &HoldConfig {
        &self.cfg
    }

    /// Whether the controller is lost.
    pub fn is_lost(&self) -> bool {
        self.lost_since_ns.is_some()
    }

    /// Records an event at `t_ns` in period `seq`.
    pub fn log(&mut self, kind: EventKind, seq: u64, t_ns: u64, span_ns: u64) {
        self.events.push(Event {
            kind,
            t_ns,
            seq,
            span_ns,
        });
    }

    fn trouble(&mut self, now_ns: u64) {
        if self.trouble_since_ns.is_none() {
            self.trouble_since_ns = Some(now_ns);
        }
    }

    fn recovered(&mut self, seq: u64, now_ns: u64) {
        if let Some(since) = self.trouble_since_ns.take() {
            let span = now_ns.saturating_sub(since);
            self.counters.recoveries += 1;
            self.counters.max_recover_ns = self.counters.max_recover_ns.max(span);
            self.log(EventKind::Recovered, seq, now_ns, span);
        }
    }

    /// The wait for the answer to a new sample begins: a heartbeat of an earlier wait is
    /// forgotten.
    pub fn start_wait(&mut self) {
        self.heartbeat = None;
    }

    /// A valid command arrived while waiting for the answer to sample `seq`.
    pub fn on_command(&mut self, c: &CommandSample, seq: u64) -> WaitStep {
        let hold = c.flags & SAFE_HOLD_FLAG != 0;
        let k = &mut self.counters;
        if !hold && self.answered == Some(c.seq) {
            k.repeat_answers += 1;
        }
        if c.seq == seq {
            k.hold_commands += u64::from(hold);
            self.answered = Some(seq);
            return WaitStep::Done(Reply::Answer(*c));
        }
        if hold && c.seq < seq {
            match self.cfg.mode {
                TimingMode::Realtime => {
                    k.heartbeat_holds += 1;
                    self.heartbeat = Some(*c);
                }
                TimingMode::Lockstep => k.ignored_heartbeats += 1,
            }
        } else {
            k.stale_commands += 1;
        }
        WaitStep::Continue
    }

    /// The link refused a command while waiting: counted by reason, never applied.
    ///
    /// # Errors
    /// [`HoldError::Protocol`] for a protocol version or finger count mismatch.
    pub fn on_refused(&mut self, e: &DecodeError) -> Result<WaitStep, HoldError> {
        let reason = Refusal::from_decode(e).ok_or(HoldError::Protocol(*e))?;
        if let Some(n) = self.counters.refused.get_mut(reason as usize) {
            *n += 1;
        }
        Ok(match self.cfg.mode {
            TimingMode::Lockstep => WaitStep::Done(Reply::Refused),
            TimingMode::Realtime => WaitStep::Continue,
        })
    }

    /// The controller left (`dead == false`) or was found dead, in period `seq` (nothing
    /// changes when it is lost already).
    ///
    /// # Errors
    /// [`HoldError::ControllerGone`] with `exit_on_controller_loss`.
    pub fn controller_lost(&mut self, seq: u64, now_ns: u64, dead: bool) -> Result<(), HoldError> {
        if self.is_lost() {
            return Ok(());
        }
        self.lost_since_ns = Some(now_ns);
        self.counters.controller_losses += 1;
        self.trouble(now_ns);
        self.log(EventKind::ControllerLost { dead }, seq, now_ns, 0);
        if self.cfg.exit_on_controller_loss {
            return Err(HoldError::ControllerGone { seq });
        }
        Ok(())
    }

    /// A controller connected while the controller was lost: the loss is over (its
    /// recovery comes with its first valid command). Returns whether it was lost.
    pub fn controller_back(&mut self, seq: u64, now_ns: u64) -> bool {
        if self.lost_since_ns.take().is_none() {
            return false;
        }
        self.counters.controller_returns += 1;
        self.log(EventKind::ControllerBack, seq, now_ns, 0);
        true
    }

    /// The controller has been lost for longer than the loss timeout: the run ends.
    pub fn gave_up(&self, now_ns: u64) -> bool {
        match (self.lost_since_ns, self.cfg.controller_loss_timeout_ns) {
            (Some(since), Some(limit)) => now_ns.saturating_sub(since) >= limit,
            _ => false,
        }
    }

    /// The command of period `seq`, given what the wait for its answer brought.
    pub fn decide(&mut self, seq: u64, reply: Reply, now_ns: u64) -> Decision {
        let valid = match reply {
            Reply::Answer(c) => Some(c),
            Reply::Nothing => self.heartbeat.take(),
            Reply::Refused => None,
        };
        if let Some(c) = valid {
            self.held = CommandFields::from(&c);
            self.late_run = 0;
            self.recovered(seq, now_ns);
            return Decision {
                command: self.held,
                late: false,
                check_liveness: false,
            };
        }
        let limit = self.cfg.command_timeout_periods;
        self.counters.late_commands += 1;
        self.late_run = self.late_run.saturating_add(1);
        if self.late_run == limit {
            self.counters.command_timeouts += 1;
            self.trouble(now_ns);
            self.log(EventKind::CommandTimeout, seq, now_ns, 0);
        }
        let timed_out = self.late_run >= limit;
        let since = u64::from(self.late_run.saturating_sub(limit));
        let every = u64::from(self.cfg.liveness_check_periods.max(1));
        let check_liveness = self.cfg.mode == TimingMode::Realtime
            && timed_out
            && !self.is_lost()
            && since.is_multiple_of(every);
        if timed_out && self.cfg.on_command_timeout == TimeoutAction::Release {
            self.held = CommandFields::default();
        }
        Decision {
            command: self.held,
            late: true,
            check_liveness,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    const T: u64 = 1_000_000;

    fn cfg(mode: TimingMode) -> HoldConfig {
        HoldConfig {
            mode,
            command_timeout_periods: 3,
            on_command_timeout: TimeoutAction::Hold,
            liveness_check_periods: 10,
            exit_on_controller_loss: false,
            controller_loss_timeout_ns: Some(50 * T),
        }
    }

    fn command(seq: u64, f: f64) -> CommandSample {
        let mut c = CommandSample::new(seq, 2);
        c.forces_n[..4].copy_from_slice(&[f, -f, f, -f]);
        c.k_n = -f;
        c
    }

    fn safe_hold(seq: u64, f: f64) -> CommandSample {
        let mut c = command(seq, f);
        c.flags = SAFE_HOLD_FLAG;
        c
    }

    /// One period: the wait brings `got` (in order), then the decision at `seq * T`.
    fn period(sut: &mut CommandHold, seq: u64, got: &[CommandSample]) -> Decision {
        sut.start_wait();
        let mut reply = Reply::Nothing;
        for c in got {
            if let WaitStep::Done(r) = sut.on_command(c, seq) {
                reply = r;
                break;
            }
        }
        sut.decide(seq, reply, seq * T)
    }

    fn answered(sut: &mut CommandHold, seq: u64, f: f64) -> Decision {
        period(sut, seq, &[command(seq, f)])
    }

    fn kinds(sut: &CommandHold) -> Vec<EventKind> {
        sut.events.to_vec().iter().map(|e| e.kind).collect()
    }

    #[test]
    fn a_fresh_answer_is_applied_at_once() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        let d = answered(&mut sut, 0, 2.0);
        assert_eq!(d.command, CommandFields::from(&command(0, 2.0)));
        assert!(!d.late && !d.check_liveness);
        assert_eq!(sut.counters, HoldCounters::default());
        assert!(kinds(&sut).is_empty());
    }

    #[test]
    fn before_the_first_answer_the_hold_is_zero_force() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        let d = period(&mut sut, 0, &[]);
        assert_eq!(d.command, CommandFields::default());
        assert!(d.late);
    }

    #[test]
    fn a_late_answer_holds_the_previous_command_and_counts_it() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        let first = answered(&mut sut, 0, 2.0).command;
        let d = period(&mut sut, 1, &[]);
        assert_eq!(d.command, first);
        assert!(d.late);
        // The late answer arrives in the next period: stale, not applied.
        let d = period(&mut sut, 2, &[command(1, 9.0), command(2, 3.0)]);
        assert_eq!(d.command.forces_n[0], 3.0);
        assert_eq!(
            (sut.counters.late_commands, sut.counters.stale_commands),
            (1, 1)
        );
    }

    #[test]
    fn command_timeout_fires_once_after_the_configured_late_periods() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        answered(&mut sut, 0, 2.0);
        for seq in 1..=10 {
            period(&mut sut, seq, &[]);
            let want = u64::from(seq >= 3);
            assert_eq!(sut.counters.command_timeouts, want, "period {seq}");
        }
        let timeouts: Vec<_> = sut.events.to_vec().iter().map(|e| e.seq).collect();
        assert_eq!(timeouts, vec![3]);
        assert_eq!(kinds(&sut), vec![EventKind::CommandTimeout]);
        assert_eq!(sut.counters.late_commands, 10);
    }

    #[test]
    fn command_timeout_holds_the_last_command_by_default() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        let last = answered(&mut sut, 0, 2.0).command;
        for seq in 1..20 {
            assert_eq!(period(&mut sut, seq, &[]).command, last, "period {seq}");
        }
    }

    #[test]
    fn command_timeout_releases_when_configured() {
        let mut sut = CommandHold::new(HoldConfig {
            on_command_timeout: TimeoutAction::Release,
            ..cfg(TimingMode::Realtime)
        });
        let last = answered(&mut sut, 0, 2.0).command;
        // Held while merely late, released from the timeout on.
        assert_eq!(period(&mut sut, 1, &[]).command, last);
        assert_eq!(period(&mut sut, 2, &[]).command, last);
        for seq in 3..10 {
            assert_eq!(
                period(&mut sut, seq, &[]).command,
                CommandFields::default(),
                "period {seq}"
            );
        }
        // The next answer grips again.
        assert_eq!(answered(&mut sut, 10, 4.0).command.forces_n[0], 4.0);
    }

    #[test]
    fn the_first_valid_command_after_a_timeout_is_a_recovery_with_its_span() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        for seq in 1..=5 {
            period(&mut sut, seq, &[]);
        }
        answered(&mut sut, 6, 2.0);
        answered(&mut sut, 7, 2.0);
        assert_eq!(
            kinds(&sut),
            vec![EventKind::CommandTimeout, EventKind::Recovered]
        );
        let rec = sut.events.to_vec()[1];
        assert_eq!((rec.seq, rec.span_ns), (6, 3 * T));
        assert_eq!(
            (sut.counters.recoveries, sut.counters.max_recover_ns),
            (1, 3 * T)
        );
    }

    #[test]
    fn a_safe_hold_heartbeat_is_applied_and_keeps_the_timeout_from_firing_in_real_time() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        for seq in 1..20 {
            // The controller's sensor is stale: it sends its hold naming the last sample it saw.
            let d = period(&mut sut, seq, &[safe_hold(0, 1.5)]);
            assert!(!d.late, "period {seq}");
            assert_eq!(d.command.forces_n[0], 1.5);
        }
        let k = sut.counters;
        assert_eq!(
            (k.heartbeat_holds, k.command_timeouts, k.late_commands),
            (19, 0, 0)
        );
        assert_eq!(k.stale_commands, 0);
    }

    #[test]
    fn a_heartbeat_is_forgotten_with_its_period() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        period(&mut sut, 1, &[safe_hold(0, 1.5)]);
        let d = period(&mut sut, 2, &[]);
        assert!(d.late);
        assert_eq!(d.command.forces_n[0], 1.5);
    }

    #[test]
    fn a_fresh_answer_wins_over_a_heartbeat_of_the_same_period() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        let d = period(&mut sut, 1, &[safe_hold(0, 1.5), command(1, 3.0)]);
        assert_eq!(d.command.forces_n[0], 3.0);
        assert_eq!(sut.counters.heartbeat_holds, 1);
    }

    #[test]
    fn a_safe_hold_answering_the_sample_is_applied_and_counted() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        let d = period(&mut sut, 0, &[safe_hold(0, 1.0)]);
        assert!(!d.late);
        assert_eq!(d.command.forces_n[0], 1.0);
        assert_eq!(sut.counters.hold_commands, 1);
    }

    #[test]
    fn lockstep_ignores_heartbeats_and_waits_for_the_answer() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        answered(&mut sut, 0, 2.0);
        sut.start_wait();
        assert_eq!(sut.on_command(&safe_hold(0, 1.5), 1), WaitStep::Continue);
        // Nothing else came: the heartbeat is not applied.
        let d = sut.decide(1, Reply::Nothing, T);
        assert!(d.late);
        assert_eq!(d.command.forces_n[0], 2.0);
        assert_eq!(
            (
                sut.counters.ignored_heartbeats,
                sut.counters.heartbeat_holds
            ),
            (1, 0)
        );
    }

    #[test]
    fn answers_to_other_samples_are_stale_and_never_applied() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        answered(&mut sut, 0, 2.0);
        sut.start_wait();
        // From the future, and a plain command for an old sample.
        assert_eq!(sut.on_command(&command(7, 9.0), 1), WaitStep::Continue);
        assert_eq!(sut.on_command(&command(0, 9.0), 1), WaitStep::Continue);
        assert_eq!(sut.on_command(&safe_hold(8, 9.0), 1), WaitStep::Continue);
        assert_eq!(sut.counters.stale_commands, 3);
        assert_eq!(sut.decide(1, Reply::Nothing, T).command.forces_n[0], 2.0);
    }

    #[test]
    fn a_second_answer_to_the_same_sample_is_counted_as_a_repeat() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        period(&mut sut, 1, &[command(0, 2.0), command(1, 2.0)]);
        assert_eq!(sut.counters.repeat_answers, 1);
        // A heartbeat naming an answered sample is no repeat.
        period(&mut sut, 2, &[safe_hold(1, 2.0), command(2, 2.0)]);
        assert_eq!(sut.counters.repeat_answers, 1);
    }

    #[test]
    fn refused_commands_are_counted_by_reason_and_never_applied() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        let first = answered(&mut sut, 0, 2.0).command;
        sut.start_wait();
        let nan = DecodeError::NonFinite {
            field: "forces_n",
            index: 1,
        };
        // Lock-step: the refusal is the period's answer; the run goes on with the held command.
        let step = sut.on_refused(&nan).unwrap();
        assert_eq!(step, WaitStep::Done(Reply::Refused));
        let d = sut.decide(1, Reply::Refused, T);
        assert_eq!(d.command, first);
        assert!(d.late);
        sut.on_refused(&DecodeError::BadMagic { found: 7 }).unwrap();
        sut.on_refused(&DecodeError::WrongKind {
            expected: 2,
            found: 1,
        })
        .unwrap();
        let k = sut.counters;
        assert_eq!(
            Refusal::ALL.map(|r| k.refused(r)),
            [1, 1, 1],
            "{:?}",
            Refusal::ALL.map(Refusal::name)
        );
        assert_eq!(k.refused_total(), 3);
    }

    #[test]
    fn real_time_keeps_waiting_after_a_refused_command() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        sut.start_wait();
        let nan = DecodeError::NonFinite {
            field: "k_n",
            index: 0,
        };
        assert_eq!(sut.on_refused(&nan).unwrap(), WaitStep::Continue);
        assert_eq!(sut.counters.refused(Refusal::NonFinite), 1);
    }

    #[test]
    fn a_protocol_version_mismatch_ends_the_run() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        let e = DecodeError::VersionMismatch {
            expected: 1,
            found: 7,
        };
        assert_eq!(sut.on_refused(&e), Err(HoldError::Protocol(e)));
        assert_eq!(sut.counters.refused_total(), 0);
        assert!(HoldError::Protocol(e)
            .to_string()
            .contains("protocol version mismatch: this build speaks 1, peer sent 7"));
    }

    #[test]
    fn a_command_for_another_finger_count_ends_the_run_naming_both_counts() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        // What the link reports for a two-finger command to a three-contact plant.
        let mut c = CommandSample::new(0, 2);
        c.forces_n[..4].copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        let e = c.check_count(3).unwrap_err();
        assert_eq!(sut.on_refused(&e), Err(HoldError::Protocol(e)));
        assert_eq!(sut.counters.refused_total(), 0);
        let text = HoldError::Protocol(e).to_string();
        assert!(
            text.contains("this side's scenario has 3 contacts, peer sent n_fingers = 2"),
            "{text}"
        );
    }

    #[test]
    fn a_three_finger_command_reaches_the_actuators_with_every_finger() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        let mut c = CommandSample::new(0, 3);
        c.forces_n[..6].copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        c.equilibrating_n[..6].copy_from_slice(&[0.5, 1.0, 1.5, 2.0, 2.5, 3.0]);
        c.theta_rad[..3].copy_from_slice(&[0.1, 0.2, 0.3]);
        c.validate().unwrap();
        let d = period(&mut sut, 0, &[c]);
        assert!(!d.late);
        assert_eq!(d.command.forces_n, c.forces_n);
        assert_eq!(d.command.equilibrating_n[4..6], [2.5, 3.0]);
        assert_eq!(d.command.theta_rad, [0.1, 0.2, 0.3, 0.0, 0.0, 0.0]);
        // A release on timeout lets go of every finger.
        let mut sut = CommandHold::new(HoldConfig {
            on_command_timeout: TimeoutAction::Release,
            ..cfg(TimingMode::Lockstep)
        });
        period(&mut sut, 0, &[c]);
        let held: Vec<_> = (1..=3)
            .map(|seq| period(&mut sut, seq, &[]).command)
            .collect();
        assert_eq!(held[0].forces_n, c.forces_n);
        assert_eq!(held[2].forces_n, [0.0; 12]);
    }

    #[test]
    fn liveness_is_checked_at_the_timeout_then_every_liveness_period_in_real_time() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        let checks: Vec<u64> = (1..40)
            .filter(|&seq| period(&mut sut, seq, &[]).check_liveness)
            .collect();
        // Late periods 3, 13, 23, 33 (the timeout at the third).
        assert_eq!(checks, vec![3, 13, 23, 33]);
    }

    #[test]
    fn lockstep_never_asks_for_a_liveness_check() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        answered(&mut sut, 0, 2.0);
        assert!((1..40).all(|seq| !period(&mut sut, seq, &[]).check_liveness));
    }

    #[test]
    fn no_liveness_check_while_the_controller_is_known_lost() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        sut.controller_lost(1, T, true).unwrap();
        assert!((1..40).all(|seq| !period(&mut sut, seq, &[]).check_liveness));
    }

    #[test]
    fn a_lost_controller_is_counted_once_and_its_return_ends_the_loss() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        sut.controller_lost(5, 5 * T, true).unwrap();
        sut.controller_lost(6, 6 * T, false).unwrap();
        assert!(sut.is_lost());
        assert!(sut.controller_back(7, 7 * T));
        assert!(!sut.is_lost());
        assert!(!sut.controller_back(8, 8 * T), "already back");
        answered(&mut sut, 9, 2.0);
        let k = sut.counters;
        assert_eq!((k.controller_losses, k.controller_returns), (1, 1));
        assert_eq!(
            kinds(&sut),
            vec![
                EventKind::ControllerLost { dead: true },
                EventKind::ControllerBack,
                EventKind::Recovered
            ]
        );
        // Recovered with the first command after the loss, measured from the loss.
        assert_eq!(sut.events.to_vec()[2].span_ns, 4 * T);
    }

    #[test]
    fn a_timeout_then_a_loss_is_one_recovery_from_the_timeout() {
        let mut sut = CommandHold::new(cfg(TimingMode::Realtime));
        answered(&mut sut, 0, 2.0);
        for seq in 1..=3 {
            period(&mut sut, seq, &[]);
        }
        sut.controller_lost(4, 4 * T, true).unwrap();
        sut.controller_back(6, 6 * T);
        answered(&mut sut, 8, 2.0);
        assert_eq!(sut.counters.recoveries, 1);
        assert_eq!(sut.counters.max_recover_ns, 5 * T);
    }

    #[test]
    fn exit_on_controller_loss_ends_the_run_at_once() {
        let mut sut = CommandHold::new(HoldConfig {
            exit_on_controller_loss: true,
            ..cfg(TimingMode::Realtime)
        });
        assert_eq!(
            sut.controller_lost(4, T, false),
            Err(HoldError::ControllerGone { seq: 4 })
        );
        assert_eq!(sut.counters.controller_losses, 1);
    }

    #[test]
    fn the_loss_timeout_gives_up_only_after_its_span() {
        let mut sut = CommandHold::new(cfg(TimingMode::Lockstep));
        assert!(!sut.gave_up(u64::MAX), "not lost");
        sut.controller_lost(0, 10 * T, true).unwrap();
        assert!(!sut.gave_up(59 * T));
        assert!(sut.gave_up(60 * T));
        sut.controller_back(0, 61 * T);
        assert!(!sut.gave_up(u64::MAX));
    }

    #[test]
    fn without_a_loss_timeout_the_wait_for_a_new_controller_has_no_limit() {
        let mut sut = CommandHold::new(HoldConfig {
            controller_loss_timeout_ns: None,
            ..cfg(TimingMode::Lockstep)
        });
        sut.controller_lost(0, 0, true).unwrap();
        assert!(!sut.gave_up(u64::MAX));
    }

    #[test]
    fn refusal_codes_follow_their_order() {
        for (i, r) in Refusal::ALL.into_iter().enumerate() {
            assert_eq!(r as usize, i, "{}", r.name());
        }
    }
}
