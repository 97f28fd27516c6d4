//! Scenario files (TOML): the object, environment, contacts, friction, LQR weights, control rate,
//! initial state, target, duration, grip policy and plant options.
//!
//! Errors name the field: a syntax or type error carries TOML's line and column and the key
//! path; a value out of range names the field and says what is wrong. Unknown keys are refused,
//! so a misspelt key never falls back to a default silently.

use std::path::Path;

use grasp_core::controller::ControllerSpec;
use grasp_core::model::GraspModel;
use grasp_core::policy::GripPolicy;
use serde::Deserialize;

/// A scenario, as read from its file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used in file names and the generated gain table.
    pub name: String,
    /// One line saying what the scenario is.
    #[serde(default)]
    pub description: String,
    /// The object.
    pub object: ObjectSection,
    /// The environment springs.
    pub environment: EnvironmentSection,
    /// Exactly two contacts.
    pub contacts: Vec<ContactSection>,
    /// Friction of both contacts.
    pub friction: FrictionSection,
    /// LQR weights and design.
    pub lqr: LqrSection,
    /// Control rate.
    pub control: ControlSection,
    /// Grip policy.
    pub grip: GripSection,
    /// Initial state, target and duration.
    pub run: RunSection,
    /// Plant simulator options.
    #[serde(default)]
    pub plant: PlantSection,
    /// rt-loop's sensor watchdog and sample screening (all optional).
    #[serde(default)]
    pub watchdog: WatchdogSection,
    /// Fault injection in plant-sim (optional; none by default).
    #[serde(default)]
    pub faults: FaultsSection,
}

/// `[object]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObjectSection {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Inertia about the centre of mass, kg m^2.
    pub inertia_kg_m2: f64,
}

/// `[environment]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSection {
    /// `[kx N/m, ky N/m, kphi N m/rad]`.
    pub stiffness: [f64; 3],
    /// Rest pose `[x m, y m, phi rad]`.
    pub rest_pose: [f64; 3],
}

/// `[[contacts]]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    /// Contact point in the object frame, m.
    pub position_m: [f64; 2],
    /// Inward surface normal in the object frame (normalised when loaded).
    pub normal: [f64; 2],
}

/// `[friction]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FrictionSection {
    /// Coulomb coefficient.
    pub mu: f64,
}

/// How the gain is designed.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum GainDesign {
    /// CARE on the continuous model (the paper's design), applied at the control rate.
    Continuous,
    /// DARE on the zero-order-hold discretisation at the control rate.
    Discrete,
}

/// `[lqr]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LqrSection {
    /// State weight Q (6x6).
    pub q: Vec<Vec<f64>>,
    /// Input weight R (4x4).
    pub r: Vec<Vec<f64>>,
    /// Optional cross weight N (6x4).
    #[serde(default)]
    pub n: Option<Vec<Vec<f64>>>,
    /// Continuous or discrete design.
    pub design: GainDesign,
}

/// `[control]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlSection {
    /// Control rate, Hz.
    pub rate_hz: f64,
}

/// Grip policy names in files.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyName {
    /// No internal force.
    None,
    /// The paper's root rule.
    PaperRule,
    /// The exact min-max.
    MinMax,
    /// Least squeeze within the friction margin.
    LeastSqueeze,
}

impl From<PolicyName> for GripPolicy {
    fn from(p: PolicyName) -> Self {
        match p {
            PolicyName::None => GripPolicy::None,
            PolicyName::PaperRule => GripPolicy::PaperRule,
            PolicyName::MinMax => GripPolicy::MinMax,
            PolicyName::LeastSqueeze => GripPolicy::LeastSqueeze,
        }
    }
}

/// `[grip]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GripSection {
    /// Policy.
    pub policy: PolicyName,
    /// Friction margin of the least squeeze, degrees.
    pub margin_deg: f64,
    /// Largest internal force |k|, N.
    pub max_force_n: f64,
}

/// `[run]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Initial state `[x, x', y, y', phi, phi']`.
    pub initial_state: [f64; 6],
    /// Target state.
    pub target: [f64; 6],
    /// Duration, s.
    pub duration_s: f64,
}

/// What the actuators do when commands stop arriving.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TimeoutAction {
    /// Keep applying the last command.
    #[default]
    Hold,
    /// Apply no force.
    Release,
}

/// `[plant]` (all optional).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlantSection {
    /// RK4 sub-steps per control period.
    pub substeps: u32,
    /// Standard deviation of the sensor noise per state component.
    pub sensor_noise_std: [f64; 6],
    /// Quantisation step per state component (0: none).
    pub sensor_quantum: [f64; 6],
    /// Fingertip force magnitude limit of the actuators, N (none when absent).
    pub actuator_limit_n: Option<f64>,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Commands missing for this many periods count as a command timeout.
    pub command_timeout_periods: u32,
    /// What the actuators do on a command timeout.
    pub on_command_timeout: TimeoutAction,
}

impl Default for PlantSection {
    fn default() -> Self {
        Self {
            substeps: 10,
            sensor_noise_std: [0.0; 6],
            sensor_quantum: [0.0; 6],
            actuator_limit_n: None,
            seed: 1,
            command_timeout_periods: 3,
            on_command_timeout: TimeoutAction::Hold,
        }
    }
}

/// `CommandSample::flags` bit that rt-loop sets on its safe-hold commands (sensor stale or
/// sample refused): the command carries no feedback, it freezes the last command's equilibrating
/// part and the last feasible squeeze. plant-sim (real time) accepts such a command, whatever
/// sample it names, as a sign that the controller is alive and asks to hold. Kept here, in the
/// crate both processes share, so that both sides use the same bit.
pub const SAFE_HOLD_FLAG: u8 = 1 << 0;

/// `[watchdog]` (all optional): how rt-loop screens sensor samples and when it calls the sensor
/// stale. The defaults suit the paper scenario with a wide margin (its run stays within 0.45 m
/// of the target, 2.8 m/s, 0.15 rad and 0.9 rad/s).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogSection {
    /// The sensor is stale after this many control periods without a fresh, valid sample, or
    /// after this many refused samples in a row. rt-loop then switches to the safe hold.
    pub stale_after_periods: u32,
    /// A sample with `|x - x_target|` or `|y - y_target|` above this is refused, m.
    pub max_position_error_m: f64,
    /// A sample with `|phi - phi_target|` above this is refused, rad.
    pub max_angle_error_rad: f64,
    /// A sample with `|vx|` or `|vy|` above this is refused, m/s.
    pub max_speed_m_s: f64,
    /// A sample with `|omega|` above this is refused, rad/s.
    pub max_angular_speed_rad_s: f64,
    /// While the sensor is stale, rt-loop asks every this many periods whether the plant
    /// process is still alive (the check reads iceoryx2's node files and allocates).
    pub liveness_check_periods: u32,
}

impl Default for WatchdogSection {
    fn default() -> Self {
        Self {
            stale_after_periods: 3,
            max_position_error_m: 2.0,
            max_angle_error_rad: 1.5,
            max_speed_m_s: 20.0,
            max_angular_speed_rad_s: 50.0,
            liveness_check_periods: 10,
        }
    }
}

/// `[faults]` (all optional): faults plant-sim injects into its own sensor samples and
/// actuators, from a seeded generator of their own (the sensor noise is not disturbed).
///
/// ```toml
/// [faults]
/// seed = 7
/// inject = ["drop:0.01", "nan:0.001", "freeze:1.0-1.2", "stuck:2.0-2.1", "delay:0.001:2"]
/// ```
///
/// See [`FaultSpec`] for the grammar of one entry.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsSection {
    /// Seed of the fault generator (0 is a valid seed).
    pub seed: u64,
    /// The faults, one [`FaultSpec`] each.
    pub inject: Vec<String>,
}

impl FaultsSection {
    /// The parsed faults (validated by [`Scenario::validate`]).
    pub fn specs(&self) -> Result<Vec<FaultSpec>, ScenarioError> {
        self.inject
            .iter()
            .enumerate()
            .map(|(i, t)| FaultSpec::parse(t).map_err(|r| field(&format!("faults.inject[{i}]"), r)))
            .collect()
    }
}

/// The kind of an injected fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// `drop`: the sensor sample is not sent.
    Drop,
    /// `nan`: one state component of the sensor sample is replaced by NaN.
    Nan,
    /// `dup`: the sensor sample is sent twice.
    Duplicate,
    /// `delay`: the sensor sample is held back and sent after the samples of the next
    /// `periods` periods (so it arrives out of order).
    Delay,
    /// `freeze`: the sensor repeats its last measurement, value and time stamp.
    Freeze,
    /// `stuck`: the actuators keep the force they had when the fault began and ignore commands.
    Stuck,
}

impl FaultKind {
    /// The name in fault specs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Drop => "drop",
            Self::Nan => "nan",
            Self::Duplicate => "dup",
            Self::Delay => "delay",
            Self::Freeze => "freeze",
            Self::Stuck => "stuck",
        }
    }

    /// Every kind, in the order reports list them.
    pub const ALL: [FaultKind; 6] = [
        Self::Drop,
        Self::Nan,
        Self::Duplicate,
        Self::Delay,
        Self::Freeze,
        Self::Stuck,
    ];
}

/// When an injected fault acts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultWhen {
    /// At each period, independently, with this probability (0 to 1).
    Probability(f64),
    /// Over the simulated time window `[from_s, to_s)`, repeated every `every_s` seconds when
    /// given.
    Window {
        /// Start, s of simulated time.
        from_s: f64,
        /// End (exclusive), s.
        to_s: f64,
        /// Repetition period, s (greater than the window's length).
        every_s: Option<f64>,
    },
}

impl FaultWhen {
    /// Whether a window is active at simulated time `t_s` (always false for a probability).
    pub fn window_active(&self, t_s: f64) -> bool {
        match *self {
            Self::Probability(_) => false,
            Self::Window {
                from_s,
                to_s,
                every_s,
            } => {
                if t_s < from_s {
                    return false;
                }
                let len = to_s - from_s;
                let rel = match every_s {
                    Some(e) => (t_s - from_s) % e,
                    None => t_s - from_s,
                };
                rel < len
            }
        }
    }
}

/// One injected fault: `KIND:WHEN[:PERIODS]`.
///
/// * `KIND`: `drop`, `nan`, `dup`, `delay`, `freeze` or `stuck` ([`FaultKind`]).
/// * `WHEN`: a probability per period `P` (0 to 1; `drop`, `nan`, `dup`, `delay` only), or a
///   window of simulated time `T0-T1` in seconds, optionally repeated: `T0-T1/EVERY`.
/// * `PERIODS`: for `delay` only, how many periods the sample is held back (1 to 1000,
///   default 1).
///
/// Examples: `drop:0.01`, `nan:0.001`, `dup:0.001`, `delay:0.001:2`, `drop:1.0-1.05`,
/// `freeze:1.0-1.2`, `stuck:2.0-2.1`, `freeze:5-5.2/30` (0.2 s every 30 s from 5 s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultSpec {
    /// What happens.
    pub kind: FaultKind,
    /// When.
    pub when: FaultWhen,
    /// `delay` only: periods the sample is held back (1 otherwise).
    pub periods: u32,
}

impl FaultSpec {
    /// Parses one spec; the error says what is wrong.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut parts = text.trim().split(':');
        let kind_txt = parts.next().unwrap_or_default();
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.name() == kind_txt)
            .ok_or_else(|| {
                format!(
                    "{text:?}: unknown fault kind {kind_txt:?} (expected drop, nan, dup, delay, freeze or stuck)"
                )
            })?;
        let when_txt = parts.next().ok_or_else(|| {
            format!("{text:?}: expected KIND:WHEN, e.g. drop:0.01 or freeze:1.0-1.2")
        })?;
        let periods_txt = parts.next();
        if parts.next().is_some() {
            return Err(format!("{text:?}: too many ':' fields"));
        }
        let num = |t: &str, what: &str| -> Result<f64, String> {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{text:?}: {what} {t:?} is not a finite number"))
        };
        let when = if let Some((range, every)) = split_window(when_txt) {
            let (a, b) = range;
            let from_s = num(a, "window start")?;
            let to_s = num(b, "window end")?;
            if !(from_s >= 0.0 && to_s > from_s) {
                return Err(format!(
                    "{text:?}: the window must satisfy 0 <= T0 < T1 (found {from_s}-{to_s})"
                ));
            }
            let every_s = match every {
                Some(e) => {
                    let e = num(e, "repetition period")?;
                    if e <= to_s - from_s {
                        return Err(format!(
                            "{text:?}: the repetition period {e} s must be longer than the window ({} s)",
                            to_s - from_s
                        ));
                    }
                    Some(e)
                }
                None => None,
            };
            FaultWhen::Window {
                from_s,
                to_s,
                every_s,
            }
        } else {
            let p = num(when_txt, "probability")?;
            if !(0.0..=1.0).contains(&p) {
                return Err(format!(
                    "{text:?}: the probability must be 0 to 1 (found {p})"
                ));
            }
            if matches!(kind, FaultKind::Freeze | FaultKind::Stuck) {
                return Err(format!(
                    "{text:?}: {} takes a time window T0-T1, not a probability",
                    kind.name()
                ));
            }
            FaultWhen::Probability(p)
        };
        let periods = match periods_txt {
            None => 1,
            Some(t) if kind == FaultKind::Delay => match t.trim().parse::<u32>() {
                Ok(n) if (1..=1000).contains(&n) => n,
                _ => {
                    return Err(format!(
                        "{text:?}: the delay must be 1 to 1000 periods (found {t:?})"
                    ))
                }
            },
            Some(_) => {
                return Err(format!(
                    "{text:?}: only delay takes a third field (periods)"
                ))
            }
        };
        Ok(Self {
            kind,
            when,
            periods,
        })
    }
}

/// Splits `T0-T1[/EVERY]` into its parts; `None` when the text is not a window.
fn split_window(t: &str) -> Option<((&str, &str), Option<&str>)> {
    let (range, every) = match t.split_once('/') {
        Some((r, e)) => (r, Some(e)),
        None => (t, None),
    };
    // A leading '-' would be a negative number, not a range.
    let dash = range.get(1..)?.find('-')? + 1;
    Some(((range.get(..dash)?, range.get(dash + 1..)?), every))
}

impl std::fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:", self.kind.name())?;
        match self.when {
            FaultWhen::Probability(p) => write!(f, "{p}")?,
            FaultWhen::Window {
                from_s,
                to_s,
                every_s,
            } => {
                write!(f, "{from_s}-{to_s}")?;
                if let Some(e) = every_s {
                    write!(f, "/{e}")?;
                }
            }
        }
        if self.kind == FaultKind::Delay && self.periods != 1 {
            write!(f, ":{}", self.periods)?;
        }
        Ok(())
    }
}

/// What is wrong with a scenario file.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// The file could not be read.
    Io {
        /// The path.
        path: String,
        /// The OS error text.
        reason: String,
    },
    /// TOML syntax or types (the message has line, column and key).
    Syntax(String),
    /// A field's value is out of range.
    Field {
        /// Dotted key path, for example `object.mass_kg`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, reason } => write!(f, "{path}: {reason}"),
            Self::Syntax(m) => write!(f, "{}", m.trim_end()),
            Self::Field { field, reason } => write!(f, "{field}: {reason}"),
        }
    }
}

impl std::error::Error for ScenarioError {}

fn field(field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Field {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn finite_all(name: &str, v: &[f64]) -> Result<(), ScenarioError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(field(&format!("{name}[{i}]"), "must be a finite number"));
        }
    }
    Ok(())
}

fn positive(name: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(field(
            name,
            format!("must be a finite number > 0 (found {v})"),
        ))
    }
}

fn matrix(name: &str, m: &[Vec<f64>], rows: usize, cols: usize) -> Result<(), ScenarioError> {
    if m.len() != rows {
        return Err(field(
            name,
            format!("expected {rows} rows, found {}", m.len()),
        ));
    }
    for (i, row) in m.iter().enumerate() {
        if row.len() != cols {
            return Err(field(
                &format!("{name}[{i}]"),
                format!("expected {cols} columns, found {}", row.len()),
            ));
        }
        finite_all(&format!("{name}[{i}]"), row)?;
    }
    Ok(())
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::parse(&text).map_err(|e| match e {
            ScenarioError::Syntax(m) => ScenarioError::Syntax(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// Parses and validates scenario text.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every value; the first problem is returned, naming its field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(field(
                "name",
                "must be non-empty, letters, digits, '-' or '_'",
            ));
        }
        positive("object.mass_kg", self.object.mass_kg)?;
        positive("object.inertia_kg_m2", self.object.inertia_kg_m2)?;
        finite_all("environment.stiffness", &self.environment.stiffness)?;
        finite_all("environment.rest_pose", &self.environment.rest_pose)?;
        if self.contacts.len() != 2 {
            return Err(field(
                "contacts",
                format!("expected exactly 2 contacts, found {}", self.contacts.len()),
            ));
        }
        for (i, c) in self.contacts.iter().enumerate() {
            finite_all(&format!("contacts[{i}].position_m"), &c.position_m)?;
            finite_all(&format!("contacts[{i}].normal"), &c.normal)?;
            if c.normal[0].hypot(c.normal[1]) == 0.0 {
                return Err(field(&format!("contacts[{i}].normal"), "must not be zero"));
            }
        }
        if let [a, b] = self.contacts.as_slice() {
            if a.position_m == b.position_m {
                return Err(field(
                    "contacts",
                    "the two contact points coincide: no contact line for the internal force",
                ));
            }
        }
        positive("friction.mu", self.friction.mu)?;
        matrix("lqr.q", &self.lqr.q, 6, 6)?;
        matrix("lqr.r", &self.lqr.r, 4, 4)?;
        if let Some(n) = &self.lqr.n {
            matrix("lqr.n", n, 6, 4)?;
        }
        positive("control.rate_hz", self.control.rate_hz)?;
        let g = &self.grip;
        if !(g.margin_deg.is_finite() && g.margin_deg >= 0.0) {
            return Err(field("grip.margin_deg", "must be a finite number >= 0"));
        }
        let cone = self.friction.mu.atan().to_degrees();
        if g.policy == PolicyName::LeastSqueeze && g.margin_deg >= cone {
            return Err(field(
                "grip.margin_deg",
                format!("must be below the friction-cone angle atan(mu) = {cone:.3} degrees"),
            ));
        }
        positive("grip.max_force_n", g.max_force_n)?;
        finite_all("run.initial_state", &self.run.initial_state)?;
        finite_all("run.target", &self.run.target)?;
        positive("run.duration_s", self.run.duration_s)?;
        let cycles = self.run.duration_s * self.control.rate_hz;
        if cycles > 1e8 {
            return Err(field(
                "run.duration_s",
                format!("{cycles:.0} control periods: at most 1e8"),
            ));
        }
        let p = &self.plant;
        if p.substeps == 0 || p.substeps > 10_000 {
            return Err(field("plant.substeps", "must be 1 to 10000"));
        }
        for (name, v) in [
            ("plant.sensor_noise_std", &p.sensor_noise_std),
            ("plant.sensor_quantum", &p.sensor_quantum),
        ] {
            for (i, x) in v.iter().enumerate() {
                if !(x.is_finite() && *x >= 0.0) {
                    return Err(field(
                        &format!("{name}[{i}]"),
                        "must be a finite number >= 0",
                    ));
                }
            }
        }
        if let Some(l) = p.actuator_limit_n {
            positive("plant.actuator_limit_n", l)?;
        }
        if p.command_timeout_periods == 0 {
            return Err(field("plant.command_timeout_periods", "must be at least 1"));
        }
        let w = &self.watchdog;
        if w.stale_after_periods == 0 || w.stale_after_periods > 100_000 {
            return Err(field("watchdog.stale_after_periods", "must be 1 to 100000"));
        }
        if w.liveness_check_periods == 0 || w.liveness_check_periods > 1_000_000 {
            return Err(field(
                "watchdog.liveness_check_periods",
                "must be 1 to 1000000",
            ));
        }
        positive("watchdog.max_position_error_m", w.max_position_error_m)?;
        positive("watchdog.max_angle_error_rad", w.max_angle_error_rad)?;
        positive("watchdog.max_speed_m_s", w.max_speed_m_s)?;
        positive(
            "watchdog.max_angular_speed_rad_s",
            w.max_angular_speed_rad_s,
        )?;
        for (name, bound, value) in [
            (
                "watchdog.max_position_error_m",
                w.max_position_error_m,
                (self.run.initial_state[0] - self.run.target[0])
                    .abs()
                    .max((self.run.initial_state[2] - self.run.target[2]).abs()),
            ),
            (
                "watchdog.max_angle_error_rad",
                w.max_angle_error_rad,
                (self.run.initial_state[4] - self.run.target[4]).abs(),
            ),
            (
                "watchdog.max_speed_m_s",
                w.max_speed_m_s,
                self.run.initial_state[1]
                    .abs()
                    .max(self.run.initial_state[3].abs()),
            ),
            (
                "watchdog.max_angular_speed_rad_s",
                w.max_angular_speed_rad_s,
                self.run.initial_state[5].abs(),
            ),
        ] {
            if value >= bound {
                return Err(field(
                    name,
                    format!("{bound} would refuse the run's own initial state ({value})"),
                ));
            }
        }
        self.faults.specs()?;
        self.model().map_err(|e| field("contacts", e.to_string()))?;
        Ok(())
    }

    /// The validated grasp model. Leaks nothing (it needs no name): `validate` calls it on
    /// every parse, and the fuzzer parses millions of scenarios.
    pub fn model(&self) -> Result<GraspModel<f64>, grasp_core::model::ModelError> {
        self.spec_named([[0.0; 6]; 4], "").model::<f64>()
    }

    /// Number of control periods of the run.
    pub fn cycles(&self) -> u64 {
        (self.run.duration_s * self.control.rate_hz).round() as u64
    }

    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.control.rate_hz
    }

    /// The controller spec for a given gain. The name is leaked once to give it a `'static`
    /// lifetime (a handful of bytes per scenario loaded, at start-up).
    pub fn spec(&self, gain: [[f64; 6]; 4]) -> ControllerSpec {
        self.spec_named(gain, Box::leak(self.name.clone().into_boxed_str()))
    }

    fn spec_named(&self, gain: [[f64; 6]; 4], name: &'static str) -> ControllerSpec {
        let c = |i: usize| self.contacts.get(i).cloned();
        let (c1, c2) = (c(0), c(1));
        let pos = |c: &Option<ContactSection>| c.as_ref().map_or([0.0; 2], |c| c.position_m);
        let nrm = |c: &Option<ContactSection>| c.as_ref().map_or([0.0; 2], |c| c.normal);
        ControllerSpec {
            name,
            mass_kg: self.object.mass_kg,
            inertia_kg_m2: self.object.inertia_kg_m2,
            stiffness: self.environment.stiffness,
            rest_pose: self.environment.rest_pose,
            contacts_m: [pos(&c1), pos(&c2)],
            normals: [nrm(&c1), nrm(&c2)],
            mu: self.friction.mu,
            gain,
            target: self.run.target,
            initial_state: self.run.initial_state,
            policy: self.grip.policy.into(),
            margin_rad: self.grip.margin_deg.to_radians(),
            max_grip_force_n: self.grip.max_force_n,
            rate_hz: self.control.rate_hz,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn paper_text() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/paper.toml"
        ))
        .unwrap()
    }

    #[test]
    fn paper_scenario_loads() {
        let s = Scenario::parse(&paper_text()).unwrap();
        assert_eq!(s.name, "paper");
        assert_eq!(s.cycles(), (s.run.duration_s * 1000.0) as u64);
    }

    #[test]
    fn out_of_range_value_names_the_field() {
        let t = paper_text().replace("mass_kg = 0.05", "mass_kg = -1.0");
        let e = Scenario::parse(&t).unwrap_err();
        assert!(e.to_string().starts_with("object.mass_kg: "), "{e}");
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let t = paper_text().replace("\nmu = 1.3\n", "\nmu = = 1.3\n");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("column"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused_by_name() {
        let t = paper_text().replace("\nmu = 1.3\n", "\nmuu = 1.0\nmu = 1.3\n");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.contains("muu"), "{e}");
    }

    #[test]
    fn wrong_matrix_shape_names_the_row() {
        let t = paper_text().replacen("[1.0, 0.0, 0.0, 0.0]", "[1.0, 0.0, 0.0]", 1);
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.starts_with("lqr.r[0]: expected 4 columns"), "{e}");
    }

    #[test]
    fn watchdog_and_faults_default_when_absent() {
        let s = Scenario::parse(&paper_text()).unwrap();
        assert_eq!(s.watchdog, WatchdogSection::default());
        assert_eq!(s.watchdog.stale_after_periods, 3);
        assert!(s.faults.inject.is_empty());
        assert!(s.faults.specs().unwrap().is_empty());
    }

    #[test]
    fn watchdog_fields_are_read_and_bad_ones_named() {
        let t = paper_text() + "\n[watchdog]\nstale_after_periods = 5\nmax_speed_m_s = 3.0\n";
        let s = Scenario::parse(&t).unwrap();
        assert_eq!(s.watchdog.stale_after_periods, 5);
        assert_eq!(s.watchdog.max_speed_m_s, 3.0);
        assert_eq!(s.watchdog.max_position_error_m, 2.0);
        let t = paper_text() + "\n[watchdog]\nstale_after_periods = 0\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.starts_with("watchdog.stale_after_periods: "), "{e}");
        let t = paper_text() + "\n[watchdog]\nmax_angle_error_rad = -1.0\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.starts_with("watchdog.max_angle_error_rad: "), "{e}");
        // A bound that refuses the run's own start is refused by name.
        let t = paper_text() + "\n[watchdog]\nmax_position_error_m = 0.1\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.starts_with("watchdog.max_position_error_m: "), "{e}");
        let t = paper_text() + "\n[watchdog]\nstale_periods = 3\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.contains("stale_periods"), "{e}");
    }

    #[test]
    fn faults_are_parsed_and_bad_ones_named_by_index() {
        let t = paper_text()
            + "\n[faults]\nseed = 9\ninject = [\"drop:0.01\", \"freeze:1.0-1.2\", \"delay:0.5:3\", \"stuck:2-2.1/10\"]\n";
        let s = Scenario::parse(&t).unwrap();
        assert_eq!(s.faults.seed, 9);
        let f = s.faults.specs().unwrap();
        assert_eq!(f[0].kind, FaultKind::Drop);
        assert_eq!(f[0].when, FaultWhen::Probability(0.01));
        assert_eq!(
            f[1].when,
            FaultWhen::Window {
                from_s: 1.0,
                to_s: 1.2,
                every_s: None
            }
        );
        assert_eq!((f[2].kind, f[2].periods), (FaultKind::Delay, 3));
        assert!(f[3].when.window_active(12.05));
        assert!(!f[3].when.window_active(12.15));
        assert!(!f[3].when.window_active(1.99));
        let t = paper_text() + "\n[faults]\ninject = [\"drop:0.01\", \"freeze:0.5\"]\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.starts_with("faults.inject[1]: "), "{e}");
        assert!(e.contains("time window"), "{e}");
    }

    #[test]
    fn fault_specs_refuse_bad_text_and_round_trip() {
        for bad in [
            "",
            "drop",
            "drip:0.1",
            "drop:1.5",
            "drop:-0.1",
            "drop:nan",
            "freeze:1.2-1.0",
            "freeze:1-2/0.5",
            "dup:0.1:2",
            "delay:0.1:0",
            "delay:0.1:x",
            "drop:0.1:1:1",
            "stuck:-1-2",
        ] {
            assert!(FaultSpec::parse(bad).is_err(), "{bad:?} was accepted");
        }
        for good in [
            "drop:0.01",
            "nan:0.001",
            "dup:1",
            "delay:0.25:4",
            "freeze:1-1.2",
            "stuck:2-2.5/30",
            "drop:0-0.05",
        ] {
            let f = FaultSpec::parse(good).unwrap();
            assert_eq!(FaultSpec::parse(&f.to_string()).unwrap(), f, "{good}");
        }
    }

    #[test]
    fn three_contacts_are_refused() {
        let t = paper_text() + "\n[[contacts]]\nposition_m = [0.0, 0.0]\nnormal = [1.0, 0.0]\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert_eq!(e, "contacts: expected exactly 2 contacts, found 3");
    }
}
