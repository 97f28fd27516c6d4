//! The checks the fuzz targets run, one function per target. Each takes arbitrary bytes, turns
//! them into inputs (a byte chooses how the next number is made: a special value, raw bits, or a
//! scaled small number, so that both physical and pathological values come up often), runs the
//! code under test, and panics when a property fails:
//!
//! * [`minmax`] - the exact min-max and the grip policies never panic; on physical input (finite,
//!   0 or 1e-6 to 1e6 in magnitude) every number they return is finite, an optimum is feasible
//!   and its angle is the larger of the two.
//! * [`controller_step`] - `Controller::step` (f64 and f32, the paper's spec or a fuzzed one)
//!   never panics and never returns a non-finite command: it is `Ok` with every number finite
//!   (and the command sample validates), or refuses a non-finite state naming a non-finite
//!   component, or refuses a finite state whose command overflowed.
//! * [`scenario_parse`] - the scenario parser and the fault-spec parser never panic; a parsed
//!   fault spec prints back to itself.
//! * [`decode`] - sensor and command samples from any bytes: `validate` never panics and accepts
//!   only finite numbers; an accepted sensor sample through rt-loop's supervisor gives a command
//!   that validates.
//! * [`supervisor`] - rt-loop's supervisor (real time or lock-step) driven by any sequence of
//!   samples, undecodable samples, clock ticks, plant losses and returns: every command it asks
//!   to send validates (finite numbers), safe holds carry the safe-hold flag, no heartbeat or
//!   liveness check comes from the clock in lock-step, and recoveries never outnumber stale
//!   transitions.
//! * [`pil_decode`] - the PIL firmware's frame decoder (`pil-proto`, COBS + CRC-16) on any
//!   bytes, whole or byte by byte: it never panics; a frame it accepts re-encodes to exactly
//!   the bytes it was decoded from (so a corrupted frame is never taken for another); after
//!   any garbage the receiver resynchronises at the next delimiter; a valid frame with bytes
//!   flipped, dropped or inserted is never accepted as that frame.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use grasp_config::{FaultSpec, Scenario, TimingMode};
use grasp_core::controller::{Controller, ControllerSpec, StepError};
use grasp_core::gains::PAPER;
use grasp_core::minmax::{lines_from_geometry, solve, MinMax};
use grasp_core::policy::{GripLimits, GripPolicy};
use grasp_ipc::SAFE_HOLD_FLAG;
use grasp_ipc::{CommandSample, Header, SensorSample};
use pil_proto::{CommandFrame, ErrorCounts, Frame, Hello, SensorFrame, Stats, MAX_WIRE};
use rt_loop::supervisor::{Action, Limits, Reject, Supervisor, SupervisorConfig};

/// Reads inputs from the fuzzer's bytes (zeros once they run out).
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

const SPECIAL: [f64; 16] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-300,
    -1e-300,
    1e300,
    -1e300,
    f64::MIN_POSITIVE,
    5e-324,
    f64::MAX,
    f64::MIN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
];

impl<'a> Bytes<'a> {
    /// A reader over `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    /// Whether every byte was read.
    pub fn is_empty(&self) -> bool {
        self.pos >= self.data.len()
    }

    /// The next byte.
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }

    /// The next `N` bytes.
    pub fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0u8; N];
        for v in a.iter_mut() {
            *v = self.u8();
        }
        a
    }

    /// A number: a special value, raw bits, or a small scaled value (physical magnitudes).
    pub fn f64(&mut self) -> f64 {
        let sel = self.u8();
        match sel % 4 {
            0 => SPECIAL[usize::from(sel / 4) % SPECIAL.len()],
            1 => f64::from_le_bytes(self.array()),
            2 => f64::from(i16::from_le_bytes(self.array())) / 1000.0,
            _ => {
                let m = f64::from(i32::from_le_bytes(self.array())) / 2f64.powi(31);
                let e = i32::from(self.u8() % 41) - 20;
                m * 10f64.powi(e)
            }
        }
    }

    /// A finite number (non-finite draws become 0).
    pub fn finite(&mut self) -> f64 {
        let v = self.f64();
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }
}

/// Physical magnitudes: finite, at most 1e6, and either 0 or at least 1e-6 (forces of 1e-200 N
/// put the optimum within rounding of the edge of the feasible set, where "both fingers push"
/// can no longer be decided in floating point).
fn bounded(v: &[f64]) -> bool {
    v.iter()
        .all(|x| x.is_finite() && x.abs() <= 1e6 && (*x == 0.0 || x.abs() >= 1e-6))
}

fn limits(b: &mut Bytes<'_>) -> GripLimits<f64> {
    let mu = b.finite().abs().clamp(1e-3, 10.0);
    let margin = b.finite().abs().min(1.0);
    let max = b.finite().abs().clamp(1e-3, 1e6);
    GripLimits {
        mu,
        margin_rad: margin,
        max_grip_force_n: max,
    }
}

const POLICIES: [GripPolicy; 4] = [
    GripPolicy::None,
    GripPolicy::PaperRule,
    GripPolicy::MinMax,
    GripPolicy::LeastSqueeze,
];

/// The exact min-max (f64 and f32) and the grip policies on fuzzed geometry.
pub fn minmax(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mut v = || [b.f64(), b.f64()];
    let r = [v(), v()];
    let n = [v(), v()];
    let f = [v(), v()];
    let flat: Vec<f64> = r.iter().chain(&n).chain(&f).flatten().copied().collect();
    let ok = bounded(&flat);
    if let Ok(m) = solve(r, n, f) {
        match m {
            MinMax::Optimal {
                k,
                theta_rad,
                thetas_rad,
            } => {
                if ok {
                    assert!(k.is_finite(), "optimal k = {k}");
                    assert!(thetas_rad
                        .iter()
                        .all(|t| (0.0..=core::f64::consts::PI).contains(t)));
                    assert!((theta_rad - thetas_rad[0].max(thetas_rad[1])).abs() <= 1e-12);
                    let lines = lines_from_geometry(r, n, f).unwrap();
                    for l in &lines {
                        // Both fingers push at an optimum, also where a finger's force would
                        // vanish (fuzz/README.md finding 2, regressions/minmax/zero-force-crossing,
                        // fixed in grasp-core: no tolerance for it here any more).
                        let nk = l.normal(k);
                        assert!(
                            nk > 0.0,
                            "optimum k = {k} outside the feasible set (normal {nk})"
                        );
                    }
                }
            }
            MinMax::Unbounded {
                theta_limit_rad, ..
            } => {
                if ok {
                    assert!((0.0..=core::f64::consts::PI).contains(&theta_limit_rad));
                }
            }
            MinMax::Infeasible => {}
        }
    }
    let c = |a: [[f64; 2]; 2]| a.map(|p| p.map(|x| x as f32));
    let _ = solve(c(r), c(n), c(f));
    let lim = limits(&mut b);
    if let Ok(lines) = lines_from_geometry(r, n, f) {
        for p in POLICIES {
            let d = p.decide(&lines, &lim);
            if ok {
                assert!(d.k_n.is_finite(), "{p:?}: k = {}", d.k_n);
                // Every policy's k is clamped to the force limit exactly (the paper rule too).
                assert!(
                    d.k_n.abs() <= lim.max_grip_force_n,
                    "{p:?}: k = {} over the limit {}",
                    d.k_n,
                    lim.max_grip_force_n
                );
                assert!(d.theta_rad.iter().all(|t| t.is_finite()), "{p:?}: {d:?}");
            }
        }
    }
}

fn paper_f64() -> &'static Controller<f64> {
    static C: OnceLock<Controller<f64>> = OnceLock::new();
    C.get_or_init(|| Controller::new(&PAPER).expect("paper controller"))
}

fn fuzzed_spec(b: &mut Bytes<'_>) -> ControllerSpec {
    let mut s = PAPER;
    let pick = |b: &mut Bytes<'_>, v: &mut f64| {
        if b.u8().is_multiple_of(4) {
            *v = b.f64();
        }
    };
    pick(b, &mut s.mass_kg);
    pick(b, &mut s.inertia_kg_m2);
    for v in s.stiffness.iter_mut().chain(s.rest_pose.iter_mut()) {
        pick(b, v);
    }
    for v in s
        .contacts_m
        .iter_mut()
        .chain(s.normals.iter_mut())
        .flatten()
    {
        pick(b, v);
    }
    pick(b, &mut s.mu);
    for v in s.gain.iter_mut().flatten() {
        pick(b, v);
    }
    for v in s.target.iter_mut() {
        pick(b, v);
    }
    pick(b, &mut s.margin_rad);
    pick(b, &mut s.max_grip_force_n);
    s
}

/// `Controller::step` in f64 and f32 on a fuzzed state, for the paper's spec or a fuzzed one.
pub fn controller_step(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mode = b.u8();
    let policy = POLICIES[usize::from(mode >> 1) % POLICIES.len()];
    let spec = if mode & 1 == 0 {
        PAPER
    } else {
        fuzzed_spec(&mut b)
    };
    let state: [f64; 6] = core::array::from_fn(|_| b.f64());
    let own;
    let c64 = if mode & 1 == 0 && policy == PAPER.policy {
        Some(paper_f64())
    } else {
        own = Controller::<f64>::with_policy(&spec, policy).ok();
        own.as_ref()
    };
    if let Some(c) = c64 {
        match c.step(&state) {
            Ok(o) => {
                let all = o
                    .forces_n
                    .iter()
                    .chain(&o.equilibrating_n)
                    .chain(&o.theta_rad)
                    .chain(&o.theta_before_rad);
                assert!(
                    all.into_iter().all(|v| v.is_finite()) && o.k_n.is_finite(),
                    "{o:?}"
                );
                assert!(CommandSample::from_output(0, &o).validate().is_ok());
            }
            Err(StepError::NonFiniteState { index }) => {
                assert!(!state[index].is_finite(), "refused finite state[{index}]");
            }
            Err(StepError::NonFiniteOutput) => {
                assert!(state.iter().all(|v| v.is_finite()), "wrong refusal reason");
            }
            Err(e @ StepError::Distribution(_)) => panic!("two fingers never distribute: {e}"),
        }
    }
    if let Ok(c) = Controller::<f32>::with_policy(&spec, policy) {
        let s32 = state.map(|v| v as f32);
        match c.step(&s32) {
            Ok(o) => assert!(o.forces_n.iter().all(|v| v.is_finite()) && o.k_n.is_finite()),
            Err(StepError::NonFiniteState { index }) => assert!(!s32[index].is_finite()),
            Err(StepError::NonFiniteOutput) => assert!(s32.iter().all(|v| v.is_finite())),
            Err(e @ StepError::Distribution(_)) => panic!("two fingers never distribute: {e}"),
        }
    }
}

/// The scenario parser, and the fault-spec parser on every line.
pub fn scenario_parse(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(s) = Scenario::parse(&text) {
        let _ = s.model();
        let _ = s.cycles();
        let _ = s.period_s();
        let specs = s.faults.specs().expect("validated faults");
        assert_eq!(specs.len(), s.faults.inject.len());
        for mode in [TimingMode::Realtime, TimingMode::Lockstep] {
            let cfg = SupervisorConfig::from_scenario(&s, mode);
            assert!(cfg.period_ns > 0 && cfg.stale_after_periods > 0);
        }
    }
    for line in text.lines().take(32) {
        if let Ok(f) = FaultSpec::parse(line) {
            let again = FaultSpec::parse(&f.to_string());
            assert_eq!(again, Ok(f), "{line:?} printed as {f}");
        }
    }
}

fn header(b: &[u8; 8]) -> Header {
    Header {
        magic: u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        version: u16::from_le_bytes([b[4], b[5]]),
        kind: u16::from_le_bytes([b[6], b[7]]),
    }
}

fn f64s<const N: usize>(b: &mut Bytes<'_>) -> [f64; N] {
    core::array::from_fn(|_| f64::from_le_bytes(b.array()))
}

/// Sensor and command samples built from raw bytes, field by field (the wire layout).
pub fn decode(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mut s = SensorSample::new(0, 0, [0.0; 6], 0, 2);
    s.header = header(&b.array());
    s.seq = u64::from_le_bytes(b.array());
    s.time_ns = u64::from_le_bytes(b.array());
    s.state = f64s(&mut b);
    s.contact_flags = u32::from_le_bytes(b.array());
    // Mostly a valid count (2..=6), sometimes any byte.
    let count = b.u8();
    s.n_contacts = if count < 200 { 2 + count % 5 } else { count };
    s._pad = if b.u8() < 250 { [0; 3] } else { b.array() };
    match s.validate() {
        Ok(()) => {
            assert!(s.state.iter().all(|v| v.is_finite()));
            assert!((2..=6).contains(&s.n_contacts));
            assert_eq!(
                s.contact_flags & !grasp_ipc::contact_flags_mask(usize::from(s.n_contacts)),
                0
            );
            assert_eq!(s._pad, [0; 3]);
            let mut sup = Supervisor::new(paper_f64(), config(&mut b));
            match sup.on_sample(&s, 1) {
                Action::Control(c, _) => assert!(c.validate().is_ok() && c.flags == 0),
                Action::Hold(c) => assert!(c.validate().is_ok() && c.flags == SAFE_HOLD_FLAG),
                Action::Ignore => panic!("the first sample is never ignored"),
            }
        }
        Err(e) => {
            let _ = e.to_string();
            let _ = Reject::from_decode(&e);
        }
    }
    let mut c = CommandSample::new(0, 2);
    c.header = header(&b.array());
    c.seq = u64::from_le_bytes(b.array());
    c.forces_n = f64s(&mut b);
    c.equilibrating_n = f64s(&mut b);
    c.k_n = f64::from_le_bytes(b.array());
    c.theta_before_rad = f64s(&mut b);
    c.theta_rad = f64s(&mut b);
    [c.grip_status, c.k_source, c.force_limited, c.flags] = b.array();
    c.compute_ns = u32::from_le_bytes(b.array());
    let count = b.u8();
    c.n_fingers = if count < 200 { 2 + count % 5 } else { count };
    c._pad = if b.u8() < 250 { [0; 7] } else { b.array() };
    // Often a command whose unused entries are zero, as a real controller sends them.
    if b.u8() < 128 {
        let n = usize::from(c.n_fingers).min(6);
        c.forces_n[2 * n..].fill(0.0);
        c.equilibrating_n[2 * n..].fill(0.0);
        c.theta_before_rad[n..].fill(0.0);
        c.theta_rad[n..].fill(0.0);
    }
    if c.validate().is_ok() {
        let n = usize::from(c.n_fingers);
        assert!((2..=6).contains(&n));
        let used = c.forces_n[..2 * n]
            .iter()
            .chain(&c.equilibrating_n[..2 * n])
            .chain(&c.theta_before_rad[..n])
            .chain(&c.theta_rad[..n]);
        assert!(used.into_iter().all(|v| v.is_finite()) && c.k_n.is_finite());
        let unused = c.forces_n[2 * n..]
            .iter()
            .chain(&c.equilibrating_n[2 * n..])
            .chain(&c.theta_before_rad[n..])
            .chain(&c.theta_rad[n..]);
        assert!(unused.into_iter().all(|v| *v == 0.0));
        assert_eq!(c._pad, [0; 7]);
    }
}

fn config(b: &mut Bytes<'_>) -> SupervisorConfig {
    let bound = |b: &mut Bytes<'_>, d: f64| {
        let v = b.finite().abs();
        if v > 0.0 {
            v
        } else {
            d
        }
    };
    SupervisorConfig {
        stale_after_periods: 1 + u32::from(b.u8() % 8),
        period_ns: 1_000_000,
        limits: Limits {
            target: PAPER.target,
            max_position_error_m: bound(b, 2.0),
            max_angle_error_rad: bound(b, 1.5),
            max_speed_m_s: bound(b, 20.0),
            max_angular_speed_rad_s: bound(b, 50.0),
        },
        mu: PAPER.mu,
        liveness_check_periods: 1 + u32::from(b.u8() % 16),
        mode: if b.u8().is_multiple_of(2) {
            TimingMode::Realtime
        } else {
            TimingMode::Lockstep
        },
    }
}

fn check_command(c: &CommandSample, hold: bool) {
    assert!(
        c.validate().is_ok(),
        "a command that does not validate: {c:?}"
    );
    assert_eq!(c.flags == SAFE_HOLD_FLAG, hold, "{c:?}");
}

/// rt-loop's supervisor under any sequence of events.
pub fn supervisor(data: &[u8]) {
    let mut b = Bytes::new(data);
    let cfg = config(&mut b);
    let mut sup = Supervisor::new(paper_f64(), cfg);
    let (mut now, mut seq, mut t) = (0u64, 0u64, 0u64);
    while !b.is_empty() {
        match b.u8() % 8 {
            0..=3 => {
                let ds = i64::from(b.u8() as i8);
                seq = seq.saturating_add_signed(ds);
                let dt = i64::from(i16::from_le_bytes(b.array())) * 10_000;
                t = t.saturating_add_signed(dt);
                let near = b.u8().is_multiple_of(2);
                let state: [f64; 6] = core::array::from_fn(|i| {
                    let v = b.f64();
                    if near {
                        PAPER.target[i] + if v.is_finite() { v * 1e-3 } else { v }
                    } else {
                        v
                    }
                });
                let s = SensorSample::new(seq, t, state, 0, 2);
                match sup.on_sample(&s, now) {
                    Action::Control(c, _) => check_command(&c, false),
                    Action::Hold(c) => check_command(&c, true),
                    Action::Ignore => {}
                }
            }
            4 => {
                let r = Reject::ALL[usize::from(b.u8()) % Reject::COUNT];
                sup.on_undecodable(r, now);
            }
            5 => {
                now = now.saturating_add(u64::from(u16::from_le_bytes(b.array())) * 1000);
                if let Some(c) = sup.on_tick(now) {
                    check_command(&c, true);
                    assert!(sup.is_stale());
                    assert_eq!(cfg.mode, TimingMode::Realtime, "a heartbeat in lock-step");
                }
                let due = sup.liveness_due(now);
                assert!(!(due && cfg.mode == TimingMode::Lockstep));
                assert!(sup.wait_ns(now, 50_000_000) <= 50_000_000);
            }
            6 => sup.plant_lost(now, b.u8().is_multiple_of(2)),
            _ => sup.plant_back(now),
        }
        let c = &sup.counters;
        assert!(c.recoveries <= c.stale_transitions, "{c:?}");
        check_command(&sup.hold_command(sup.last_seq()), true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_check_accepts_the_empty_input_and_a_few_bytes() {
        for data in [&[][..], &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10], &[0xff; 64]] {
            minmax(data);
            controller_step(data);
            scenario_parse(data);
            decode(data);
            supervisor(data);
        }
    }

    #[test]
    fn the_saved_regressions_pass_their_checks() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/regressions");
        type Check = fn(&[u8]);
        let checks: [(&str, Check); 5] = [
            ("minmax", minmax),
            ("controller_step", controller_step),
            ("scenario_parse", scenario_parse),
            ("decode", decode),
            ("supervisor", supervisor),
        ];
        let mut n = 0;
        for (target, check) in checks {
            if let Ok(rd) = std::fs::read_dir(format!("{dir}/{target}")) {
                for e in rd.flatten() {
                    check(&std::fs::read(e.path()).unwrap());
                    n += 1;
                }
            }
        }
        assert!(n >= 1, "no regression inputs found in {dir}");
    }

    #[test]
    fn the_zero_force_crossing_is_not_taken_any_more() {
        // r on the x axis, n1 along it, F2 along it: P2 = F2 - k u vanishes at k = 19.158,
        // which the solver used to return as the optimum (finding 2 of fuzz/README.md).
        let d = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/regressions/minmax/zero-force-crossing"
        ))
        .unwrap();
        let mut b = Bytes::new(&d);
        let mut v = || [b.f64(), b.f64()];
        let (r, n, f) = ([v(), v()], [v(), v()], [v(), v()]);
        let lines = lines_from_geometry(r, n, f).unwrap();
        if let Ok(MinMax::Optimal { k, .. }) = solve(r, n, f) {
            for l in &lines {
                assert!(l.normal(k) > 0.0, "k = {k}: normal {}", l.normal(k));
            }
        }
    }

    #[test]
    fn the_paper_scenario_parses() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/paper.toml"
        ))
        .unwrap();
        assert!(Scenario::parse(&text).is_ok());
        scenario_parse(text.as_bytes());
    }
}

/// A frame of any kind with fields from the fuzzer's bytes (raw bits, NaNs included).
fn pil_frame(b: &mut Bytes<'_>) -> Frame {
    let f32s = |b: &mut Bytes<'_>| f32::from_bits(u32::from_le_bytes(b.array()));
    let errors = |b: &mut Bytes<'_>| ErrorCounts {
        too_long: u16::from_le_bytes(b.array()),
        cobs: u16::from_le_bytes(b.array()),
        crc: u16::from_le_bytes(b.array()),
        length: u16::from_le_bytes(b.array()),
        kind: u16::from_le_bytes(b.array()),
        version: u16::from_le_bytes(b.array()),
        overrun: u16::from_le_bytes(b.array()),
    };
    match b.u8() % 6 {
        0 => Frame::Sensor(SensorFrame {
            seq: u32::from_le_bytes(b.array()),
            time_ns: u64::from_le_bytes(b.array()),
            state: core::array::from_fn(|_| f32s(b)),
            contact_flags: u32::from_le_bytes(b.array()),
        }),
        1 => Frame::Command(CommandFrame {
            seq: u32::from_le_bytes(b.array()),
            time_ns: u64::from_le_bytes(b.array()),
            forces_n: core::array::from_fn(|_| f32s(b)),
            equilibrating_n: core::array::from_fn(|_| f32s(b)),
            k_n: f32s(b),
            theta_before_rad: core::array::from_fn(|_| f32s(b)),
            theta_rad: core::array::from_fn(|_| f32s(b)),
            grip_status: b.u8(),
            k_source: b.u8(),
            force_limited: b.u8(),
            flags: b.u8(),
            errors: errors(b),
        }),
        2 => Frame::Hello(Hello {
            design_digest: u64::from_le_bytes(b.array()),
            boot: u32::from_le_bytes(b.array()),
        }),
        3 => Frame::Refuse { found: b.u8() },
        4 => Frame::StatsRequest,
        _ => Frame::Stats(Stats {
            answered: u32::from_le_bytes(b.array()),
            stack_bytes: u32::from_le_bytes(b.array()),
            errors: errors(b),
        }),
    }
}

/// The wire bytes of `f` (delimiter included).
fn pil_wire(f: &Frame) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE];
    let n = pil_proto::encode(f, &mut out);
    out.get(..n).unwrap_or(&[]).to_vec()
}

/// Frames are compared by their bytes: a NaN field is not equal to itself.
fn same_frame(a: &Frame, b: &Frame) -> bool {
    pil_wire(a) == pil_wire(b)
}

/// Whole-frame decode of `wire` (without its delimiter): no panic, and an accepted frame
/// re-encodes to exactly these bytes.
fn pil_check_whole(wire: &[u8]) -> Option<Frame> {
    match pil_proto::decode(wire) {
        Ok(f) => {
            let again = pil_wire(&f);
            assert_eq!(
                again.split_last().map(|(_, body)| body),
                Some(wire),
                "{f:?} was decoded from bytes it does not encode to"
            );
            Some(f)
        }
        Err(e) => {
            let _ = e.to_string();
            None
        }
    }
}

/// Byte-by-byte receive of `bytes`: no panic, every accepted frame re-encodes to the bytes
/// since the previous delimiter, and a valid frame after them is received intact.
fn pil_check_stream(bytes: &[u8], then: &Frame) {
    let mut d = pil_proto::Decoder::new();
    let mut since = Vec::new();
    for &byte in bytes {
        let got = d.push(byte);
        if byte != 0 {
            since.push(byte);
            assert!(got.is_none(), "a result before a delimiter");
            continue;
        }
        if let Some(Ok(f)) = &got {
            let again = pil_wire(f);
            assert_eq!(
                again.split_last().map(|(_, b)| b),
                Some(&since[..]),
                "{f:?}"
            );
        }
        if since.is_empty() {
            assert!(got.is_none(), "an empty frame gave {got:?}");
        } else {
            assert!(got.is_some(), "a delimited frame gave nothing");
        }
        since.clear();
    }
    // Resynchronisation: one delimiter ends whatever came before; the next frame is intact.
    let _ = d.push(0);
    let wire = pil_wire(then);
    let got: Vec<_> = wire.iter().filter_map(|&b| d.push(b)).collect();
    match got.as_slice() {
        [Ok(f)] => assert!(same_frame(f, then), "{f:?} != {then:?}"),
        other => panic!("after resynchronising, {then:?} was received as {other:?}"),
    }
}

/// The PIL frame decoder on any bytes (see the crate documentation).
pub fn pil_decode(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mode = b.u8();
    let frame = pil_frame(&mut b);
    let rest = data.get(b.pos.min(data.len())..).unwrap_or(&[]);
    if mode.is_multiple_of(2) {
        // Arbitrary bytes as one frame and as a stream.
        let _ = pil_check_whole(rest);
        let _ = pil_check_whole(data);
        pil_check_stream(data, &frame);
        return;
    }
    // A valid frame, then corrupted by the remaining bytes: (position, action) pairs.
    let wire = pil_wire(&frame);
    let body = wire.split_last().map_or(&[][..], |(_, body)| body);
    let decoded = pil_check_whole(body);
    assert!(
        decoded.as_ref().is_some_and(|f| same_frame(f, &frame)),
        "{frame:?} did not survive its own encoding"
    );
    let mut bad = body.to_vec();
    let edits = 1 + usize::from(mode / 2 % 4);
    for _ in 0..edits {
        let at = usize::from(u16::from_le_bytes(b.array())) % bad.len().max(1);
        let op = b.u8();
        match op % 3 {
            0 => {
                if let Some(x) = bad.get_mut(at) {
                    *x ^= 1 << (op / 3 % 8);
                }
            }
            1 => {
                if at < bad.len() {
                    bad.remove(at);
                }
            }
            _ => bad.insert(at.min(bad.len()), b.u8()),
        }
    }
    if bad != body {
        if let Some(f) = pil_check_whole(&bad) {
            assert!(
                !same_frame(&f, &frame),
                "a corrupted {frame:?} was accepted as itself"
            );
        }
    }
    let mut stream = bad;
    stream.push(0);
    stream.extend_from_slice(rest);
    pil_check_stream(&stream, &frame);
}
