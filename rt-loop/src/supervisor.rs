//! What the loop does with each sensor sample, and when there is none: screening, sequence
//! tracking, the sensor watchdog and the safe hold. Pure logic on plain values (the caller passes
//! the clock in): no I/O, no allocation, no lock, no panic, so the loop can call it every period
//! and the fuzzer can drive it with anything.
//!
//! # Screening (in this order)
//!
//! 1. **Sequence.** A sample whose `seq` is not above the last one seen is not answered: equal is
//!    a *duplicate*, lower is *reordered* (a late, delayed sample). Exception: a lower `seq` with a
//!    *later* measurement time is a restarted plant process (its numbering starts again at 0):
//!    the tracker restarts (counted, and logged as `seq_restart`). A jump by more than one is a
//!    *gap*: counted with the number of missing samples, and the sample is used.
//! 2. **Finite.** Every state component must be a finite number (the link refuses non-finite
//!    samples already; this is the same rule for callers that bypass it).
//! 3. **Frozen.** A sample that repeats the previous one exactly (same measurement time stamp and
//!    bit-identical state, under a new `seq`) comes from a sensor that stopped measuring.
//! 4. **Range** ([`Limits`], from the scenario's `[watchdog]`): `|x - x_target|`,
//!    `|y - y_target|` up to `max_position_error_m`, `|phi - phi_target|` up to
//!    `max_angle_error_rad`, `|vx|`, `|vy|` up to `max_speed_m_s`, `|omega|` up to
//!    `max_angular_speed_rad_s`.
//! 5. **Step.** The controller step must succeed and the command must pass
//!    `CommandSample::validate` (header, every number finite): the last gate before anything is
//!    sent.
//!
//! A refused sample is counted by [`Reject`] reason and answered with the safe hold (so a
//! lock-step plant is never left waiting); a sample that could not be decoded at all (its `seq`
//! is unreadable) is counted and not answered.
//!
//! # Watchdog
//!
//! The sensor is *stale* when no fresh valid sample has arrived for `stale_after_periods`
//! periods of the watchdog's clock, or when `stale_after_periods` samples in a row were
//! refused, or when the plant process is lost. The watchdog is armed by the first sample after
//! (re)connection. The first fresh valid sample ends a stale spell (*recovered*) and control
//! resumes at once. Transitions are counted and logged in the [`EventLog`] with their time on
//! the watchdog's clock.
//!
//! Every method takes the controller's clock (`now_ns`, CLOCK_MONOTONIC); which clock the
//! watchdog runs on depends on the plant's timing mode ([`SupervisorConfig::mode`]):
//!
//! * **Real time**: the controller's own clock. While stale, the loop publishes the safe hold
//!   once per period on that clock (a *heartbeat*, stamped with the last `seq` seen), or as the
//!   answer to a refused sample.
//! * **Lock-step**: the plant's clock, read from the samples: sample `seq` is at `seq` periods
//!   (the plant sends one sample per period and steps only on the answer, so its time stands
//!   still while it waits). The passed-in clock decides nothing: a plant that is slow to send
//!   its next sample (a loaded machine) is not a stale sensor, and no heartbeat is sent (the
//!   plant would not apply it: its clock waits for the answer). The timeout is judged when a
//!   sample arrives: a sample `stale_after_periods` or more periods after the last fresh one
//!   (the plant dropped or could not deliver the ones in between) makes the sensor stale first,
//!   then, if it is fresh and valid itself, recovers it; a refused sample is judged for its
//!   refusal first, so `stale_after_periods` refusals in a row are a `Refused` spell, as in real
//!   time. Why not the sample's `time_ns`: plant-sim stamps it with CLOCK_MONOTONIC in both
//!   modes, so it would carry the wall clock's stalls; `seq` counts the plant's periods. Event
//!   times are plant times then, and a run's supervisor decisions depend only on its samples.
//!
//! # Safe hold
//!
//! No feedback on stale data, no new motion: the hold is the last command's equilibrating part
//! frozen in the base frame, plus the last *feasible* internal squeeze (the k of the last command
//! whose grip status was `Held`) along the contact line at the last measured angle:
//! `P1 = Fe1 + k u(phi)`, `P2 = Fe2 - k u(phi)`. When the last command was itself held, the hold
//! is exactly the last command. Before any command was computed the hold is zero force (the
//! scenario starts at rest at the springs' rest pose, where no force is needed). The command
//! carries [`SAFE_HOLD_FLAG`] in `flags`, its friction angles and grip status are those of the
//! hold forces at the last measured angle, and `compute_ns` is 0.
//!
//! More than two fingers (`K > 2`): the internal forces `P_i - Fe_i` of the last held command,
//! kept in the object frame and turned to the last measured angle, take the place of `k u`;
//! `k_n` is their norm, and a finger whose hold force is zero (within [`HOLD_UNUSED_N`]) counts
//! neither as pulling nor as slipping.

use grasp_config::{Scenario, TimingMode};
use grasp_core::controller::{ControlOutput, Controller};
use grasp_core::friction::angle_of;
use grasp_core::policy::{GripStatus, KSource};
use grasp_core::real::rotate;
use grasp_ipc::SAFE_HOLD_FLAG;
use grasp_ipc::{CommandSample, DecodeError, SensorSample};

use crate::events::{Event, EventKind, EventLog, StaleCause};

/// Why a sample was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Reject {
    /// A state component is NaN or infinite.
    NonFinite = 0,
    /// The bytes are not a grasp sample (magic number).
    BadMagic = 1,
    /// A command where a sensor sample was expected.
    WrongKind = 2,
    /// `|x - x_target|` or `|y - y_target|` out of range.
    PositionRange = 3,
    /// `|phi - phi_target|` out of range.
    AngleRange = 4,
    /// `|vx|` or `|vy|` out of range.
    SpeedRange = 5,
    /// `|omega|` out of range.
    AngularSpeedRange = 6,
    /// The sample repeats the previous measurement exactly (time stamp and state).
    Frozen = 7,
    /// The controller refused the step, or its command did not validate.
    StepRefused = 8,
}

impl Reject {
    /// Number of reasons.
    pub const COUNT: usize = 9;

    /// Every reason, in code order.
    pub const ALL: [Reject; Self::COUNT] = [
        Self::NonFinite,
        Self::BadMagic,
        Self::WrongKind,
        Self::PositionRange,
        Self::AngleRange,
        Self::SpeedRange,
        Self::AngularSpeedRange,
        Self::Frozen,
        Self::StepRefused,
    ];

    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::NonFinite => "non_finite",
            Self::BadMagic => "bad_magic",
            Self::WrongKind => "wrong_kind",
            Self::PositionRange => "position_range",
            Self::AngleRange => "angle_range",
            Self::SpeedRange => "speed_range",
            Self::AngularSpeedRange => "angular_speed_range",
            Self::Frozen => "frozen",
            Self::StepRefused => "step_refused",
        }
    }

    /// The reason for a sample the link refused; `None` for a version mismatch, which is not a
    /// bad sample but a peer that must be refused altogether.
    pub fn from_decode(e: &DecodeError) -> Option<Self> {
        match e {
            DecodeError::NonFinite { .. } => Some(Self::NonFinite),
            DecodeError::BadMagic { .. } => Some(Self::BadMagic),
            DecodeError::WrongKind { .. } => Some(Self::WrongKind),
            // A plant of another version, another number of contacts, or one that writes where
            // its count says nothing is: refused altogether, never misread.
            DecodeError::VersionMismatch { .. }
            | DecodeError::BadCount { .. }
            | DecodeError::CountMismatch { .. }
            | DecodeError::UnusedNotZero { .. } => None,
        }
    }
}

/// Accepted ranges of a sample (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Target state `[x, x', y, y', phi, phi']`.
    pub target: [f64; 6],
    /// Largest `|x - x_target|`, `|y - y_target|`, m.
    pub max_position_error_m: f64,
    /// Largest `|phi - phi_target|`, rad.
    pub max_angle_error_rad: f64,
    /// Largest `|vx|`, `|vy|`, m/s.
    pub max_speed_m_s: f64,
    /// Largest `|omega|`, rad/s.
    pub max_angular_speed_rad_s: f64,
}

impl Limits {
    /// The first range a state breaks, if any. NaN breaks every range.
    pub fn check(&self, s: &[f64; 6]) -> Option<Reject> {
        let within = |v: f64, bound: f64| v.abs() <= bound;
        let t = &self.target;
        if !(within(s[0] - t[0], self.max_position_error_m)
            && within(s[2] - t[2], self.max_position_error_m))
        {
            return Some(Reject::PositionRange);
        }
        if !within(s[4] - t[4], self.max_angle_error_rad) {
            return Some(Reject::AngleRange);
        }
        if !(within(s[1], self.max_speed_m_s) && within(s[3], self.max_speed_m_s)) {
            return Some(Reject::SpeedRange);
        }
        if !within(s[5], self.max_angular_speed_rad_s) {
            return Some(Reject::AngularSpeedRange);
        }
        None
    }
}

/// Settings of the supervisor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorConfig {
    /// Stale after this many periods without a fresh sample, or this many refusals in a row.
    pub stale_after_periods: u32,
    /// Control period, ns.
    pub period_ns: u64,
    /// Accepted ranges.
    pub limits: Limits,
    /// Friction coefficient (for the grip status of the hold).
    pub mu: f64,
    /// Ask whether a silent plant is alive every this many periods while stale (real time).
    pub liveness_check_periods: u32,
    /// The plant's timing mode: which clock the watchdog runs on (see the module
    /// documentation).
    pub mode: TimingMode,
}

impl SupervisorConfig {
    /// The settings of a scenario's `[watchdog]` section, for a plant in `mode`.
    pub fn from_scenario(s: &Scenario, mode: TimingMode) -> Self {
        let w = &s.watchdog;
        Self {
            stale_after_periods: w.stale_after_periods,
            period_ns: (1e9 / s.control.rate_hz).round().max(1.0) as u64,
            limits: Limits {
                target: s.run.target,
                max_position_error_m: w.max_position_error_m,
                max_angle_error_rad: w.max_angle_error_rad,
                max_speed_m_s: w.max_speed_m_s,
                max_angular_speed_rad_s: w.max_angular_speed_rad_s,
            },
            mu: s.friction.mu,
            liveness_check_periods: w.liveness_check_periods,
            mode,
        }
    }

    fn lockstep(&self) -> bool {
        self.mode == TimingMode::Lockstep
    }

    fn stale_after_ns(&self) -> u64 {
        self.period_ns
            .saturating_mul(u64::from(self.stale_after_periods.max(1)))
    }
}

/// Counters of a run (all plain integers, updated in the loop).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Refused samples by [`Reject`] code.
    pub rejected: [u64; Reject::COUNT],
    /// Forward jumps of `seq` by more than one.
    pub gaps: u64,
    /// Samples missing in those gaps.
    pub missing: u64,
    /// Samples with the `seq` of the last one (not answered).
    pub duplicates: u64,
    /// Samples with a lower `seq` (late, out of order; not answered).
    pub reordered: u64,
    /// Sequence restarts (a restarted plant).
    pub seq_restarts: u64,
    /// Safe-hold commands sent as the answer to a refused sample.
    pub hold_answers: u64,
    /// Safe-hold commands sent on the controller's own clock while stale.
    pub heartbeats: u64,
    /// Transitions into the stale state.
    pub stale_transitions: u64,
    /// Transitions back to control.
    pub recoveries: u64,
    /// Time of the first stale transition, on the watchdog's clock, ns (0: none).
    pub first_stale_ns: u64,
    /// Longest ns from the last fresh sample to a timeout stale transition (detection time).
    pub max_detect_ns: u64,
    /// Longest stale spell that ended in a recovery, ns.
    pub max_stale_ns: u64,
    /// Sum of the stale spells that ended in a recovery, ns.
    pub total_stale_ns: u64,
    /// Plant losses (left or died).
    pub plant_losses: u64,
    /// Plant reconnections after a loss.
    pub plant_returns: u64,
}

/// What a control command does, for the loop's counters (the rest of the controller's output
/// is in the command).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outcome {
    /// What the command does at the contacts.
    pub status: GripStatus,
    /// Where its k came from.
    pub source: KSource,
    /// Its k was limited to the grip force limit.
    pub force_limited: bool,
}

/// What to do with a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// A fresh valid sample: send this control command.
    Control(CommandSample, Outcome),
    /// A refused sample: send this safe hold as its answer.
    Hold(CommandSample),
    /// Not answered (duplicate or reordered).
    Ignore,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct HoldState<const R: usize> {
    /// The last command's equilibrating part, base frame.
    equilibrating: [f64; R],
    /// The last held command's k (two fingers) or the norm of its internal forces (more).
    k: f64,
    k_source: u8,
    /// The last measured angle.
    phi: f64,
    /// More than two fingers: the last held command's internal forces `P - Fe`, object frame.
    internal_obj: [f64; R],
}

impl<const R: usize> Default for HoldState<R> {
    fn default() -> Self {
        Self {
            equilibrating: [0.0; R],
            k: 0.0,
            k_source: 0,
            phi: 0.0,
            internal_obj: [0.0; R],
        }
    }
}

/// More than two fingers: a hold force whose components are both within this many newtons of
/// zero leaves its finger unused (it counts neither as pulling nor as slipping, as in
/// `grasp_core::controller`).
pub const HOLD_UNUSED_N: f64 = 1e-9;

/// The per-run state machine (see the module documentation), for a controller of `K` fingers
/// (`R = 2K` force components; two by default).
#[derive(Clone, Debug)]
pub struct Supervisor<'c, const K: usize = 2, const R: usize = 4> {
    ctrl: &'c Controller<f64, K, R>,
    cfg: SupervisorConfig,
    last_seq: Option<u64>,
    last_time_ns: u64,
    last_state: [f64; 6],
    armed: bool,
    last_fresh_ns: u64,
    refused_run: u32,
    stale: bool,
    stale_since_ns: u64,
    next_hold_ns: u64,
    next_liveness_ns: u64,
    plant_ns: u64,
    hold: HoldState<R>,
    /// Counters.
    pub counters: Counters,
    /// Transitions.
    pub events: EventLog,
}

impl<'c, const K: usize, const R: usize> Supervisor<'c, K, R> {
    /// A supervisor for a controller.
    pub fn new(ctrl: &'c Controller<f64, K, R>, cfg: SupervisorConfig) -> Self {
        Self {
            ctrl,
            cfg,
            last_seq: None,
            last_time_ns: 0,
            last_state: [0.0; 6],
            armed: false,
            last_fresh_ns: 0,
            refused_run: 0,
            stale: false,
            stale_since_ns: 0,
            next_hold_ns: 0,
            next_liveness_ns: 0,
            plant_ns: 0,
            hold: HoldState::default(),
            counters: Counters::default(),
            events: EventLog::default(),
        }
    }

    /// Whether the sensor is stale (safe hold).
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// Whether a sample has arrived since the (re)connection.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// The last sequence number seen (0 before any).
    pub fn last_seq(&self) -> u64 {
        self.last_seq.unwrap_or(0)
    }

    /// The settings in force.
    pub fn config(&self) -> &SupervisorConfig {
        &self.cfg
    }

    /// The watchdog's clock when the controller's clock reads `now_ns`: `now_ns` in real time;
    /// in lock-step the plant's time of the last sample (the plant's clock stands still while
    /// it waits for an answer).
    pub fn clock_ns(&self, now_ns: u64) -> u64 {
        if self.cfg.lockstep() {
            self.plant_ns
        } else {
            now_ns
        }
    }

    /// Whether a wait that ended without a sample should ask whether the plant process is
    /// alive: before the first sample since the (re)connection (the watchdog is not armed),
    /// and always in lock-step (where the watchdog never times out on silence: a silent
    /// lock-step plant is stalled or gone).
    pub fn ask_after_silence(&self) -> bool {
        !self.armed || self.cfg.lockstep()
    }

    fn log(&mut self, kind: EventKind, t_ns: u64, span_ns: u64) {
        let seq = self.last_seq();
        self.events.push(Event {
            kind,
            t_ns,
            seq,
            span_ns,
        });
    }

    fn arm(&mut self, now_ns: u64) {
        if !self.armed {
            self.armed = true;
            self.last_fresh_ns = now_ns;
        }
    }

    fn enter_stale(&mut self, now_ns: u64, cause: StaleCause) {
        if self.stale {
            return;
        }
        self.stale = true;
        self.stale_since_ns = now_ns;
        self.next_hold_ns = now_ns;
        self.next_liveness_ns = now_ns;
        let c = &mut self.counters;
        c.stale_transitions += 1;
        if c.first_stale_ns == 0 {
            c.first_stale_ns = now_ns.max(1);
        }
        let span = if cause == StaleCause::Timeout {
            let d = now_ns.saturating_sub(self.last_fresh_ns);
            c.max_detect_ns = c.max_detect_ns.max(d);
            d
        } else {
            0
        };
        self.log(EventKind::Stale(cause), now_ns, span);
    }

    fn recover(&mut self, now_ns: u64) {
        if !self.stale {
            return;
        }
        self.stale = false;
        let d = now_ns.saturating_sub(self.stale_since_ns);
        let c = &mut self.counters;
        c.recoveries += 1;
        c.max_stale_ns = c.max_stale_ns.max(d);
        c.total_stale_ns = c.total_stale_ns.saturating_add(d);
        self.log(EventKind::Recovered, now_ns, d);
    }

    fn refuse(&mut self, reason: Reject, now_ns: u64) {
        if let Some(c) = self.counters.rejected.get_mut(reason as usize) {
            *c += 1;
        }
        self.refused_run = self.refused_run.saturating_add(1);
        if self.refused_run >= self.cfg.stale_after_periods {
            self.enter_stale(now_ns, StaleCause::Refused);
        }
    }

    /// A sample the link could not decode (its `seq` is unreadable): counted, not answered.
    pub fn on_undecodable(&mut self, reason: Reject, now_ns: u64) {
        let now_ns = self.clock_ns(now_ns);
        self.arm(now_ns);
        self.refuse(reason, now_ns);
    }

    /// A decoded sensor sample (not the end-of-run marker): what to send.
    pub fn on_sample(&mut self, s: &SensorSample, now_ns: u64) -> Action {
        let seq = s.seq;
        let now_ns = if self.cfg.lockstep() {
            seq.saturating_mul(self.cfg.period_ns)
        } else {
            now_ns
        };
        if let Some(last) = self.last_seq {
            if seq == last && s.time_ns <= self.last_time_ns {
                self.counters.duplicates += 1;
                return Action::Ignore;
            }
            if seq <= last {
                if s.time_ns > self.last_time_ns {
                    // Numbered lower (or the same) but measured later: a restarted plant.
                    self.counters.seq_restarts += 1;
                    self.last_seq = None;
                    self.log(EventKind::SeqRestart, now_ns, 0);
                } else {
                    self.counters.reordered += 1;
                    return Action::Ignore;
                }
            } else if seq - last > 1 {
                self.counters.gaps += 1;
                self.counters.missing = self.counters.missing.saturating_add(seq - last - 1);
            }
        }
        if self.cfg.lockstep() {
            // The plant's clock moved to this sample's time.
            self.plant_ns = now_ns;
        }
        let frozen = self.last_seq.is_some()
            && s.time_ns == self.last_time_ns
            && s.state
                .iter()
                .zip(self.last_state.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        self.last_seq = Some(seq);
        self.last_time_ns = s.time_ns;
        self.last_state = s.state;
        self.arm(now_ns);

        let screened = if s.state.iter().any(|v| !v.is_finite()) {
            Some(Reject::NonFinite)
        } else if frozen {
            Some(Reject::Frozen)
        } else {
            self.cfg.limits.check(&s.state)
        };
        let reason = match screened {
            Some(r) => r,
            None => match self.ctrl.step(&s.state) {
                Ok(out) => {
                    let cmd = CommandSample::from_output(seq, &out);
                    // The last gate before anything is sent.
                    if cmd.validate().is_ok() {
                        return self.controlled(cmd, &out, s.state[4], now_ns);
                    }
                    Reject::StepRefused
                }
                Err(_) => Reject::StepRefused,
            },
        };
        self.refused(reason, seq, now_ns)
    }

    /// A fresh valid sample and its command. In lock-step the timeout is judged here first, on
    /// the plant's time of the sample, so that the sample then recovers the spell.
    fn controlled(
        &mut self,
        cmd: CommandSample,
        out: &ControlOutput<f64, K, R>,
        phi: f64,
        now_ns: u64,
    ) -> Action {
        if self.cfg.lockstep() {
            self.check_timeout(now_ns);
        }
        self.last_fresh_ns = now_ns;
        self.refused_run = 0;
        self.recover(now_ns);
        self.hold.equilibrating = out.equilibrating_n;
        self.hold.phi = phi;
        if out.status == GripStatus::Held {
            self.hold.k = out.k_n;
            self.hold.k_source = out.source as u8;
            if K != 2 {
                // Into the object frame, where the internal forces keep their shape.
                let (sin, cos) = phi.sin_cos();
                for ((q, p), e) in self
                    .hold
                    .internal_obj
                    .chunks_exact_mut(2)
                    .zip(out.forces_n.chunks_exact(2))
                    .zip(out.equilibrating_n.chunks_exact(2))
                {
                    let r = rotate([p[0] - e[0], p[1] - e[1]], -sin, cos);
                    q.copy_from_slice(&r);
                }
            }
        }
        Action::Control(
            cmd,
            Outcome {
                status: out.status,
                source: out.source,
                force_limited: out.force_limited,
            },
        )
    }

    /// A refused sample: counted, answered with the safe hold. In lock-step the timeout is
    /// judged after the refusal, which names the cause when both hold.
    fn refused(&mut self, reason: Reject, seq: u64, now_ns: u64) -> Action {
        self.refuse(reason, now_ns);
        if self.cfg.lockstep() {
            self.check_timeout(now_ns);
        }
        self.counters.hold_answers += 1;
        if self.stale {
            self.next_hold_ns = now_ns.saturating_add(self.cfg.period_ns);
        }
        Action::Hold(self.hold_command(seq))
    }

    /// The safe-hold command, answering sample `seq` (see the module documentation).
    pub fn hold_command(&self, seq: u64) -> CommandSample {
        let h = &self.hold;
        let g = self.ctrl.grasp();
        let (sin, cos) = h.phi.sin_cos();
        let e = h.equilibrating;
        let mut p = e;
        if K == 2 {
            let u = rotate(g.u, sin, cos);
            p[0] = e[0] + h.k * u[0];
            p[1] = e[1] + h.k * u[1];
            p[2] = e[2] - h.k * u[0];
            p[3] = e[3] - h.k * u[1];
        } else {
            for ((pc, ec), q) in p
                .chunks_exact_mut(2)
                .zip(e.chunks_exact(2))
                .zip(h.internal_obj.chunks_exact(2))
            {
                let r = rotate([q[0], q[1]], sin, cos);
                pc[0] = ec[0] + r[0];
                pc[1] = ec[1] + r[1];
            }
        }
        let mut theta = [0.0; K];
        let mut before = [0.0; K];
        let cone = self.cfg.mu.atan();
        let (mut pushing, mut inside, mut used) = (true, true, 0usize);
        for (i, ((n_obj, pc), ec)) in g
            .normals
            .iter()
            .zip(p.chunks_exact(2))
            .zip(e.chunks_exact(2))
            .enumerate()
        {
            let n = rotate(*n_obj, sin, cos);
            let (f, fe) = ([pc[0], pc[1]], [ec[0], ec[1]]);
            let t = angle_of(n, f);
            if let (Some(dst), Some(b)) = (theta.get_mut(i), before.get_mut(i)) {
                *dst = t;
                *b = angle_of(n, fe);
            }
            // Two fingers: both must push; more: the fingers that carry a force.
            if K > 2 && f[0].abs() <= HOLD_UNUSED_N && f[1].abs() <= HOLD_UNUSED_N {
                continue;
            }
            used += 1;
            pushing &= n[0] * f[0] + n[1] * f[1] > 0.0;
            inside &= t <= cone;
        }
        let status = if !(pushing && used > 0) {
            GripStatus::Pulling
        } else if !inside {
            GripStatus::SlipRisk
        } else {
            GripStatus::Held
        };
        // K <= MAX_FINGERS (the controller's), well within u8.
        let fingers = u8::try_from(K).unwrap_or(u8::MAX);
        let mut cmd = CommandSample::new(seq, fingers);
        if let (Some(f), Some(fe), Some(tb), Some(t)) = (
            cmd.forces_n.get_mut(..R),
            cmd.equilibrating_n.get_mut(..R),
            cmd.theta_before_rad.get_mut(..K),
            cmd.theta_rad.get_mut(..K),
        ) {
            f.copy_from_slice(&p);
            fe.copy_from_slice(&e);
            tb.copy_from_slice(&before);
            t.copy_from_slice(&theta);
        }
        cmd.k_n = h.k;
        cmd.grip_status = status as u8;
        cmd.k_source = if h.k == 0.0 {
            KSource::Zero as u8
        } else {
            h.k_source
        };
        cmd.flags = SAFE_HOLD_FLAG;
        if cmd.validate().is_err() {
            // Unreachable with finite inputs (every number above comes from a validated
            // command); never send a non-finite hold: zero force instead.
            let mut z = CommandSample::new(seq, fingers);
            z.grip_status = GripStatus::Pulling as u8;
            z.flags = SAFE_HOLD_FLAG;
            return z;
        }
        cmd
    }

    /// Called every time round the loop: declares the sensor stale on timeout and returns the
    /// heartbeat hold when one is due.
    /// In lock-step it does nothing: the timeout is judged on each sample's plant time, and no
    /// heartbeat is sent.
    pub fn on_tick(&mut self, now_ns: u64) -> Option<CommandSample> {
        if !self.armed || self.cfg.lockstep() {
            return None;
        }
        self.check_timeout(now_ns);
        if self.stale && now_ns >= self.next_hold_ns {
            self.counters.heartbeats += 1;
            self.next_hold_ns = now_ns.saturating_add(self.cfg.period_ns);
            return Some(self.hold_command(self.last_seq()));
        }
        None
    }

    /// Declares the sensor stale when the last fresh sample is `stale_after_periods` periods
    /// old. In real time at `now_ns`, when the loop looked; in lock-step at the plant time the
    /// timeout was reached (the plant's clock jumped past it with this sample).
    fn check_timeout(&mut self, now_ns: u64) {
        let limit = self.cfg.stale_after_ns();
        if self.armed && !self.stale && now_ns.saturating_sub(self.last_fresh_ns) >= limit {
            let at = if self.cfg.lockstep() {
                self.last_fresh_ns.saturating_add(limit)
            } else {
                now_ns
            };
            self.enter_stale(at, StaleCause::Timeout);
        }
    }

    /// Whether the loop should ask now whether the plant process is alive (real time: while
    /// stale, every `liveness_check_periods` periods; never in lock-step, see
    /// [`Self::ask_after_silence`]).
    pub fn liveness_due(&mut self, now_ns: u64) -> bool {
        if self.cfg.lockstep() {
            return false;
        }
        if self.stale && self.armed && now_ns >= self.next_liveness_ns {
            let every = self
                .cfg
                .period_ns
                .saturating_mul(u64::from(self.cfg.liveness_check_periods.max(1)));
            self.next_liveness_ns = now_ns.saturating_add(every);
            true
        } else {
            false
        }
    }

    /// How long the loop may wait for the next sample before it must call [`Self::on_tick`]
    /// again, ns, at most `cap_ns` (always `cap_ns` in lock-step).
    pub fn wait_ns(&self, now_ns: u64, cap_ns: u64) -> u64 {
        let until = if !self.armed || self.cfg.lockstep() {
            return cap_ns;
        } else if self.stale {
            self.next_hold_ns
        } else {
            self.last_fresh_ns.saturating_add(self.cfg.stale_after_ns())
        };
        until.saturating_sub(now_ns).min(cap_ns)
    }

    /// The plant process left (`dead == false`) or was found dead and cleaned up.
    pub fn plant_lost(&mut self, now_ns: u64, dead: bool) {
        let now_ns = self.clock_ns(now_ns);
        self.counters.plant_losses += 1;
        self.log(EventKind::PlantLost { dead }, now_ns, 0);
        self.enter_stale(now_ns, StaleCause::PlantLost);
        self.armed = false;
    }

    /// A plant process connected again: sequence tracking starts afresh, the safe hold stays
    /// until its first fresh sample.
    pub fn plant_back(&mut self, now_ns: u64) {
        let now_ns = self.clock_ns(now_ns);
        self.counters.plant_returns += 1;
        self.log(EventKind::PlantBack, now_ns, 0);
        self.last_seq = None;
        self.last_time_ns = 0;
        // A new plant's clock starts again (its first sample is at 0 periods).
        self.plant_ns = 0;
        self.refused_run = 0;
        self.armed = false;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use grasp_core::gains::PAPER;

    const T: u64 = 1_000_000;

    fn cfg() -> SupervisorConfig {
        SupervisorConfig {
            stale_after_periods: 3,
            period_ns: T,
            limits: Limits {
                target: PAPER.target,
                max_position_error_m: 2.0,
                max_angle_error_rad: 1.5,
                max_speed_m_s: 20.0,
                max_angular_speed_rad_s: 50.0,
            },
            mu: PAPER.mu,
            liveness_check_periods: 10,
            mode: TimingMode::Realtime,
        }
    }

    fn lockstep() -> SupervisorConfig {
        SupervisorConfig {
            mode: TimingMode::Lockstep,
            ..cfg()
        }
    }

    fn sample(seq: u64, state: [f64; 6]) -> SensorSample {
        SensorSample::new(seq, 1000 + seq * T, state, 0, 2)
    }

    fn near_target(i: u64) -> [f64; 6] {
        let mut s = PAPER.target;
        s[0] -= 0.01 + 1e-4 * i as f64;
        s
    }

    fn controlled(a: Action) -> CommandSample {
        match a {
            Action::Control(c, _) => c,
            other => panic!("expected control, got {other:?}"),
        }
    }

    fn held(a: Action) -> CommandSample {
        match a {
            Action::Hold(c) => c,
            other => panic!("expected hold, got {other:?}"),
        }
    }

    #[test]
    fn fresh_samples_are_controlled() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        for i in 0..5 {
            let c = controlled(sut.on_sample(&sample(i, near_target(i)), i * T));
            assert_eq!(c.seq, i);
            assert_eq!(c.flags, 0);
            assert!(sut.on_tick(i * T + T / 2).is_none());
        }
        assert_eq!(sut.counters, Counters::default());
    }

    #[test]
    fn duplicates_and_reordered_samples_are_not_answered_and_gaps_are_counted() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        controlled(sut.on_sample(&sample(0, near_target(0)), 0));
        controlled(sut.on_sample(&sample(1, near_target(1)), T));
        assert_eq!(sut.on_sample(&sample(1, near_target(1)), T), Action::Ignore);
        controlled(sut.on_sample(&sample(4, near_target(4)), 2 * T));
        assert_eq!(
            sut.on_sample(&sample(3, near_target(3)), 2 * T),
            Action::Ignore
        );
        let c = sut.counters;
        assert_eq!((c.duplicates, c.reordered, c.gaps, c.missing), (1, 1, 1, 2));
    }

    #[test]
    fn a_restarted_plant_is_recognised_by_its_later_time_stamp() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        controlled(sut.on_sample(&sample(500, near_target(0)), 0));
        let s = SensorSample::new(0, 1000 + 900 * T, near_target(1), 0, 2);
        controlled(sut.on_sample(&s, T));
        assert_eq!(sut.counters.seq_restarts, 1);
        assert_eq!(sut.events.to_vec()[0].kind, EventKind::SeqRestart);
    }

    #[test]
    fn out_of_range_and_frozen_samples_are_refused_by_reason_and_held() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        let first = controlled(sut.on_sample(&sample(0, near_target(0)), 0));
        let mut far = near_target(1);
        far[0] += 5.0;
        let h = held(sut.on_sample(&sample(1, far), T));
        assert_eq!(h.seq, 1);
        assert_eq!(h.flags, SAFE_HOLD_FLAG);
        // The last command was held, so the hold repeats it.
        for (a, b) in h.forces_n.iter().zip(first.forces_n.iter()) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        let mut fast = near_target(2);
        fast[3] = 100.0;
        held(sut.on_sample(&sample(2, fast), 2 * T));
        let mut spin = near_target(3);
        spin[5] = -100.0;
        held(sut.on_sample(&sample(3, spin), 3 * T));
        let mut tilt = near_target(4);
        tilt[4] = 2.0;
        held(sut.on_sample(&sample(4, tilt), 4 * T));
        // A frozen sensor: same time stamp and values under a new seq.
        let ok = sample(5, near_target(5));
        controlled(sut.on_sample(&ok, 5 * T));
        let mut again = ok;
        again.seq = 6;
        held(sut.on_sample(&again, 6 * T));
        let r = sut.counters.rejected;
        assert_eq!(r[Reject::PositionRange as usize], 1);
        assert_eq!(r[Reject::SpeedRange as usize], 1);
        assert_eq!(r[Reject::AngularSpeedRange as usize], 1);
        assert_eq!(r[Reject::AngleRange as usize], 1);
        assert_eq!(r[Reject::Frozen as usize], 1);
        // Four refusals in a row made the sensor stale; the fresh sample 5 recovered it.
        assert_eq!(sut.counters.stale_transitions, 1);
        assert_eq!(sut.counters.recoveries, 1);
    }

    #[test]
    fn silence_makes_the_sensor_stale_then_heartbeats_then_recovery() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        // Not armed before the first sample: no heartbeat, however long the silence.
        assert!(sut.on_tick(100 * T).is_none());
        let c0 = controlled(sut.on_sample(&sample(0, near_target(0)), 100 * T));
        assert_eq!(sut.wait_ns(100 * T, u64::MAX), 3 * T);
        assert!(sut.on_tick(102 * T).is_none());
        let hb = sut
            .on_tick(103 * T)
            .expect("heartbeat at the stale transition");
        assert!(sut.is_stale());
        assert_eq!(hb.flags, SAFE_HOLD_FLAG);
        assert_eq!(hb.seq, 0);
        assert_eq!(hb.forces_n, c0.forces_n);
        assert!(sut.on_tick(103 * T + T / 2).is_none());
        assert!(sut.on_tick(104 * T).is_some());
        assert!(sut.liveness_due(104 * T));
        assert!(!sut.liveness_due(105 * T));
        controlled(sut.on_sample(&sample(1, near_target(1)), 110 * T));
        assert!(!sut.is_stale());
        let c = sut.counters;
        assert_eq!((c.stale_transitions, c.recoveries, c.heartbeats), (1, 1, 2));
        assert_eq!(c.max_detect_ns, 3 * T);
        assert_eq!(c.max_stale_ns, 7 * T);
        let kinds: Vec<_> = sut.events.to_vec().iter().map(|e| e.kind).collect();
        assert_eq!(
            kinds,
            vec![EventKind::Stale(StaleCause::Timeout), EventKind::Recovered]
        );
    }

    #[test]
    fn the_hold_keeps_the_last_feasible_squeeze() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        let (a, outcome) = match sut.on_sample(&sample(0, near_target(0)), 0) {
            Action::Control(c, o) => (c, o),
            other => panic!("{other:?}"),
        };
        assert_eq!(outcome.status, GripStatus::Held);
        // Pretend a later command pulled: its k is not kept, its equilibrating part is.
        sut.hold.equilibrating = [0.5, 1.0, 0.5, 1.0];
        let h = sut.hold_command(7);
        assert_eq!(h.k_n, a.k_n);
        assert_eq!(h.equilibrating(), [0.5, 1.0, 0.5, 1.0]);
        let u = ctrl.grasp().u;
        assert!((h.forces_n[0] - (0.5 + a.k_n * u[0])).abs() < 1e-12);
        assert!((h.forces_n[3] - (1.0 - a.k_n * u[1])).abs() < 1e-12);
    }

    #[test]
    fn a_three_finger_hold_keeps_the_internal_forces_and_turns_them_with_the_part() {
        use grasp_core::gains::TRIPOD;
        let ctrl = Controller::new(&TRIPOD).unwrap();
        let mut c = cfg();
        c.limits.target = TRIPOD.target;
        c.mu = TRIPOD.mu;
        let mut sut = Supervisor::new(&ctrl, c);
        let mut x = TRIPOD.target;
        x[2] -= 0.005;
        let (cmd, outcome) = match sut.on_sample(&sample(0, x), 0) {
            Action::Control(c, o) => (c, o),
            other => panic!("{other:?}"),
        };
        assert_eq!(outcome.status, GripStatus::Held);
        assert_eq!(cmd.n_fingers, 3);
        // At the same angle the hold is the last (held) command.
        let h = sut.hold_command(7);
        assert_eq!((h.seq, h.n_fingers, h.flags), (7, 3, SAFE_HOLD_FLAG));
        assert_eq!(h.equilibrating(), cmd.equilibrating());
        assert_eq!(h.k_n, cmd.k_n);
        for (a, b) in h.forces().iter().zip(cmd.forces()) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        for (a, b) in h.theta_rad[..3].iter().zip(&cmd.theta_rad[..3]) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        assert_eq!(h.grip_status, GripStatus::Held as u8);
        assert!(h.forces_n[6..].iter().all(|f| *f == 0.0));
        // The part turned by 0.1 rad: each internal force P - Fe turns with it, its size kept;
        // the equilibrating part stays frozen in the base frame.
        sut.hold.phi += 0.1;
        let turned = sut.hold_command(8);
        assert_eq!(turned.equilibrating(), cmd.equilibrating());
        let (sin, cos) = 0.1f64.sin_cos();
        for i in 0..3 {
            let q = [
                cmd.forces_n[2 * i] - cmd.equilibrating_n[2 * i],
                cmd.forces_n[2 * i + 1] - cmd.equilibrating_n[2 * i + 1],
            ];
            let want = [cos * q[0] - sin * q[1], sin * q[0] + cos * q[1]];
            let got = [
                turned.forces_n[2 * i] - turned.equilibrating_n[2 * i],
                turned.forces_n[2 * i + 1] - turned.equilibrating_n[2 * i + 1],
            ];
            for (a, b) in got.iter().zip(want) {
                assert!(
                    (a - b).abs() < 1e-12,
                    "finger {}: {got:?} vs {want:?}",
                    i + 1
                );
            }
        }
    }

    #[test]
    fn before_any_command_the_hold_is_zero_force() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        let mut bad = near_target(0);
        bad[1] = 1e6;
        let h = held(sut.on_sample(&sample(0, bad), 0));
        assert_eq!(h.forces_n, [0.0; 12]);
        assert!(h.validate().is_ok());
    }

    #[test]
    fn undecodable_samples_count_towards_stale() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        for i in 0..3 {
            sut.on_undecodable(Reject::NonFinite, i * 10);
        }
        assert!(sut.is_stale());
        assert_eq!(sut.counters.rejected[Reject::NonFinite as usize], 3);
        assert_eq!(
            sut.events.to_vec()[0].kind,
            EventKind::Stale(StaleCause::Refused)
        );
    }

    #[test]
    fn lockstep_watchdog_ignores_the_wall_clock() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, lockstep());
        // A loaded machine: 50 periods of wall time between consecutive samples.
        for i in 0..20 {
            let wall = i * 50 * T;
            assert!(sut.on_tick(wall).is_none(), "no heartbeat in lock-step");
            assert!(!sut.liveness_due(wall));
            assert_eq!(sut.wait_ns(wall, 50_000_000), 50_000_000);
            controlled(sut.on_sample(&sample(i, near_target(i)), wall));
            assert!(sut.on_tick(wall + 49 * T).is_none());
        }
        assert!(!sut.is_stale());
        assert_eq!(sut.counters, Counters::default());
        assert!(sut.ask_after_silence());
    }

    #[test]
    fn lockstep_samples_missing_for_stale_after_periods_make_a_stale_spell_in_plant_time() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, lockstep());
        let wall = 777 * T; // never read in lock-step
        controlled(sut.on_sample(&sample(0, near_target(0)), wall));
        controlled(sut.on_sample(&sample(1, near_target(1)), wall));
        // Two dropped (2, 3): sample 4 comes 3 periods after the last fresh one.
        controlled(sut.on_sample(&sample(4, near_target(4)), wall));
        assert!(!sut.is_stale(), "the fresh sample 4 recovered at once");
        // One dropped (7): 2 periods, below the threshold.
        controlled(sut.on_sample(&sample(5, near_target(5)), wall));
        controlled(sut.on_sample(&sample(6, near_target(6)), wall));
        controlled(sut.on_sample(&sample(8, near_target(8)), wall));
        let c = sut.counters;
        assert_eq!((c.stale_transitions, c.recoveries), (1, 1));
        assert_eq!((c.gaps, c.missing), (2, 3));
        assert_eq!(c.max_detect_ns, 3 * T);
        assert_eq!(c.first_stale_ns, 4 * T);
        assert_eq!(c.max_stale_ns, 0);
        let ev = sut.events.to_vec();
        assert_eq!(ev.len(), 2);
        assert_eq!(ev[0].kind, EventKind::Stale(StaleCause::Timeout));
        // Stale from the plant time the timeout was reached, logged with the sample that showed it.
        assert_eq!((ev[0].t_ns, ev[0].seq, ev[0].span_ns), (4 * T, 4, 3 * T));
        assert_eq!(ev[1].kind, EventKind::Recovered);
        assert_eq!((ev[1].t_ns, ev[1].seq), (4 * T, 4));
    }

    #[test]
    fn lockstep_refusals_in_a_row_still_make_the_sensor_stale() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, lockstep());
        controlled(sut.on_sample(&sample(0, near_target(0)), 0));
        let mut far = near_target(1);
        far[0] += 5.0;
        for i in 1..4 {
            held(sut.on_sample(&sample(i, far), 0));
        }
        assert!(sut.is_stale());
        assert!(sut.on_tick(u64::MAX).is_none(), "no heartbeat in lock-step");
        controlled(sut.on_sample(&sample(4, near_target(4)), 0));
        let kinds: Vec<_> = sut.events.iter().map(|e| (e.kind, e.t_ns)).collect();
        assert_eq!(
            kinds,
            vec![
                (EventKind::Stale(StaleCause::Refused), 3 * T),
                (EventKind::Recovered, 4 * T)
            ]
        );
    }

    #[test]
    fn plant_loss_and_return_reset_the_sequence() {
        let ctrl = Controller::new(&PAPER).unwrap();
        let mut sut = Supervisor::new(&ctrl, cfg());
        controlled(sut.on_sample(&sample(900, near_target(0)), 0));
        sut.plant_lost(T, true);
        assert!(sut.is_stale() && !sut.is_armed());
        assert!(sut.on_tick(50 * T).is_none(), "no heartbeat to nobody");
        sut.plant_back(60 * T);
        // Numbered from 0 again, with an earlier time stamp than before: still accepted.
        let s = SensorSample::new(0, 10, near_target(1), 0, 2);
        controlled(sut.on_sample(&s, 61 * T));
        assert!(!sut.is_stale());
        let c = sut.counters;
        assert_eq!((c.plant_losses, c.plant_returns, c.reordered), (1, 1, 0));
    }
}
