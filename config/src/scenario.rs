//! Scenario files (TOML): the object, environment, contacts, friction, LQR weights, control rate,
//! initial state, target, duration, grip policy and plant options.
//!
//! Errors name the field: a syntax or type error carries TOML's line and column and the key
//! path; a value out of range names the field and says what is wrong. Unknown keys are refused,
//! so a misspelt key never falls back to a default silently.

use std::hash::Hasher as _;
use std::path::Path;

use grasp_core::controller::ControllerSpec;
use grasp_core::model::{GraspModel, ModelError, MAX_FINGERS};
use grasp_core::policy::GripPolicy;
use serde::Deserialize;

use crate::faults::FaultsSection;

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
    /// 2 to [`MAX_FINGERS`] contacts.
    pub contacts: Vec<ContactSection>,
    /// Friction of every contact.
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
#[derive(Clone, Copy, Debug, Deserialize, serde::Serialize, PartialEq, Eq)]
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
    /// Input weight R (2k x 2k for k contacts).
    pub r: Vec<Vec<f64>>,
    /// Optional cross weight N (6 x 2k).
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

/// `[grip]`
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GripSection {
    /// Policy.
    pub policy: GripPolicy,
    /// Friction margin of the least squeeze, degrees.
    pub margin_deg: f64,
    /// Two contacts: the largest internal force |k|, N. More: the largest normal force of
    /// each finger, N.
    pub max_force_n: f64,
    /// More than two contacts: the least normal force of each finger, N (default 0: the
    /// distribution may leave a finger without force, and its contact then goes). Two
    /// contacts: must be 0 (k sets both normal forces).
    #[serde(default)]
    pub min_force_n: f64,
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
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TimeoutAction {
    /// Keep applying the last command.
    #[default]
    Hold,
    /// Apply no force.
    Release,
}

/// How the plant keeps time.
#[derive(
    Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum TimingMode {
    /// One period per command, stepped on the controller's answer: reproducible bit for bit.
    #[default]
    Lockstep,
    /// Absolute deadlines at the control rate; a late command is counted and the last one held.
    Realtime,
}

impl TimingMode {
    /// The name on command lines and in records.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lockstep => "lockstep",
            Self::Realtime => "realtime",
        }
    }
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

/// A linear model `X' = A X + B U`: A (6x6, row-major) and the 2k columns of B.
pub type LinearModel = ([[f64; 6]; 6], Vec<[f64; 6]>);

/// Lowest control rate a scenario may ask for, Hz.
pub const MIN_RATE_HZ: f64 = 1.0;
/// Highest control rate a scenario may ask for, Hz.
pub const MAX_RATE_HZ: f64 = 100_000.0;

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
        let k = self.contacts.len();
        if !(2..=MAX_FINGERS).contains(&k) {
            return Err(field(
                "contacts",
                format!("expected 2 to {MAX_FINGERS} contacts, found {k}"),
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
        for (j, b) in self.contacts.iter().enumerate().skip(1) {
            if let Some(i) = self.contacts[..j]
                .iter()
                .position(|a| a.position_m == b.position_m)
            {
                return Err(field(
                    &format!("contacts[{j}].position_m"),
                    format!("coincides with contacts[{i}]: two fingers at one point"),
                ));
            }
        }
        positive("friction.mu", self.friction.mu)?;
        matrix("lqr.q", &self.lqr.q, 6, 6)?;
        matrix("lqr.r", &self.lqr.r, 2 * k, 2 * k)?;
        if let Some(n) = &self.lqr.n {
            matrix("lqr.n", n, 6, 2 * k)?;
        }
        if k > 2 && self.grip.policy == GripPolicy::PaperRule {
            return Err(field(
                "grip.policy",
                format!("paper-rule is a two-finger rule; with {k} contacts use min-max, least-squeeze or none"),
            ));
        }
        let rate = self.control.rate_hz;
        if !(rate.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate)) {
            return Err(field(
                "control.rate_hz",
                format!("must be {MIN_RATE_HZ} to {MAX_RATE_HZ} Hz (found {rate})"),
            ));
        }
        let g = &self.grip;
        if !(g.margin_deg.is_finite() && g.margin_deg >= 0.0) {
            return Err(field("grip.margin_deg", "must be a finite number >= 0"));
        }
        let cone = self.friction.mu.atan().to_degrees();
        if g.policy == GripPolicy::LeastSqueeze && g.margin_deg >= cone {
            return Err(field(
                "grip.margin_deg",
                format!("must be below the friction-cone angle atan(mu) = {cone:.3} degrees"),
            ));
        }
        positive("grip.max_force_n", g.max_force_n)?;
        let k = self.contacts.len();
        if k == 2 && g.min_force_n != 0.0 {
            return Err(field(
                "grip.min_force_n",
                format!(
                    "applies to more than two contacts only (found {} with 2 contacts: the internal force k sets both normal forces)",
                    g.min_force_n
                ),
            ));
        }
        if !(g.min_force_n.is_finite() && g.min_force_n >= 0.0 && g.min_force_n < g.max_force_n) {
            return Err(field(
                "grip.min_force_n",
                format!(
                    "must be a finite number >= 0 and below grip.max_force_n = {} N (found {})",
                    g.max_force_n, g.min_force_n
                ),
            ));
        }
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
        if p.command_timeout_periods == 0 || p.command_timeout_periods > 100_000 {
            return Err(field(
                "plant.command_timeout_periods",
                "must be 1 to 100000",
            ));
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
        self.linear_model()
            .map_err(|e| field("contacts", e.to_string()))?;
        Ok(())
    }

    /// The number of fingers (contacts).
    pub fn fingers(&self) -> usize {
        self.contacts.len()
    }

    /// The validated grasp model of a two-contact scenario; another number of contacts is
    /// refused ([`ModelError::FingerCount`]).
    pub fn model(&self) -> Result<GraspModel<f64>, ModelError> {
        if self.fingers() != 2 {
            return Err(ModelError::FingerCount {
                found: self.fingers(),
                expected: 2,
            });
        }
        self.spec([[0.0; 6]; 4]).model::<f64>()
    }

    /// The validated grasp model of a scenario with exactly `K` contacts.
    pub fn model_k<const K: usize, const R: usize>(
        &self,
    ) -> Result<GraspModel<f64, K>, ScenarioError> {
        self.spec_k::<K, R>([[0.0; 6]; R])?
            .model::<f64>()
            .map_err(|e| field("contacts", e.to_string()))
    }

    /// The linear model `X' = A X + B U` of the scenario's grasp with its k contacts: A (6x6,
    /// row-major) and the 2k columns of B (`columns[2i]` multiplies `f_ix`, `columns[2i + 1]`
    /// `f_iy`).
    pub fn linear_model(&self) -> Result<LinearModel, ModelError> {
        fn build<const K: usize, const R: usize>(s: &Scenario) -> Result<LinearModel, ModelError> {
            let m = s.spec_filled::<K, R>([[0.0; 6]; R]).model::<f64>()?;
            let cols = m.input_columns().iter().flatten().copied().collect();
            Ok((m.state_matrix(), cols))
        }
        match self.contacts.len() {
            2 => build::<2, 4>(self),
            3 => build::<3, 6>(self),
            4 => build::<4, 8>(self),
            5 => build::<5, 10>(self),
            6 => build::<6, 12>(self),
            found => Err(ModelError::FingerCount {
                found,
                expected: if found < 2 { 2 } else { MAX_FINGERS },
            }),
        }
    }

    /// Number of control periods of the run.
    pub fn cycles(&self) -> u64 {
        (self.run.duration_s * self.control.rate_hz).round() as u64
    }

    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.control.rate_hz
    }

    /// Control period, integer nanoseconds (the rate is bounded by validation, so this is 10 us
    /// to 1 s).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.control.rate_hz).round() as u64
    }

    /// FNV-1a 64 digest of exactly the values the LQR gain is designed from: mass, inertia,
    /// environment stiffness and contact points (they make A and B; the normals, the rest pose,
    /// friction, grip, target and run do not enter the gain), Q, R, N, the design and, for a
    /// discrete design only, the control rate. A gain table that carries another digest was
    /// designed from other values: it is stale for this scenario.
    pub fn design_digest(&self) -> u64 {
        let mut h = fnv::FnvHasher::default();
        let mut put = |tag: &[u8], v: &[f64]| {
            h.write(tag);
            h.write(&(v.len() as u64).to_le_bytes());
            for x in v {
                h.write(&x.to_bits().to_le_bytes());
            }
        };
        put(b"mass", &[self.object.mass_kg]);
        put(b"inertia", &[self.object.inertia_kg_m2]);
        put(b"stiffness", &self.environment.stiffness);
        for c in &self.contacts {
            put(b"contact", &c.position_m);
        }
        for row in &self.lqr.q {
            put(b"q", row);
        }
        for row in &self.lqr.r {
            put(b"r", row);
        }
        for row in self.lqr.n.iter().flatten() {
            put(b"n", row);
        }
        match self.lqr.design {
            GainDesign::Continuous => put(b"continuous", &[]),
            GainDesign::Discrete => put(b"discrete", &[self.control.rate_hz]),
        }
        h.finish()
    }

    /// The controller spec of this scenario with a given gain. `ControllerSpec::name` is a
    /// `&'static str` naming a compiled-in table; a spec made from a file at run time has the
    /// empty name (the scenario is named by [`Scenario::name`]), so nothing is leaked.
    pub fn spec(&self, gain: [[f64; 6]; 4]) -> ControllerSpec {
        self.spec_filled(gain)
    }

    /// The controller spec of a scenario with exactly `K` contacts (`R = 2K` gain rows);
    /// another number of contacts is refused, naming `contacts`.
    pub fn spec_k<const K: usize, const R: usize>(
        &self,
        gain: [[f64; 6]; R],
    ) -> Result<ControllerSpec<K, R>, ScenarioError> {
        if self.contacts.len() != K {
            return Err(field(
                "contacts",
                format!(
                    "{} contacts, this controller has {K} fingers",
                    self.contacts.len()
                ),
            ));
        }
        Ok(self.spec_filled(gain))
    }

    /// The spec with the first `K` contacts, zero-filled when there are fewer.
    fn spec_filled<const K: usize, const R: usize>(
        &self,
        gain: [[f64; 6]; R],
    ) -> ControllerSpec<K, R> {
        let c = |i: usize| self.contacts.get(i).cloned();
        let pos = |c: Option<ContactSection>| c.map_or([0.0; 2], |c| c.position_m);
        let nrm = |c: Option<ContactSection>| c.map_or([0.0; 2], |c| c.normal);
        ControllerSpec {
            name: "",
            mass_kg: self.object.mass_kg,
            inertia_kg_m2: self.object.inertia_kg_m2,
            stiffness: self.environment.stiffness,
            rest_pose: self.environment.rest_pose,
            contacts_m: core::array::from_fn(|i| pos(c(i))),
            normals: core::array::from_fn(|i| nrm(c(i))),
            mu: self.friction.mu,
            gain,
            target: self.run.target,
            initial_state: self.run.initial_state,
            policy: self.grip.policy,
            margin_rad: self.grip.margin_deg.to_radians(),
            max_grip_force_n: self.grip.max_force_n,
            min_finger_force_n: self.grip.min_force_n,
            rate_hz: self.control.rate_hz,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::faults::{FaultKind, FaultSpec, FaultWhen};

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

    /// The paper scenario with `extra` contacts appended at distinct points and R, N sized
    /// `r_size`.
    fn with_contacts(extra: usize, r_size: usize) -> String {
        let mut t = paper_text();
        let rows: Vec<String> = (0..r_size)
            .map(|i| {
                let row: Vec<&str> = (0..r_size)
                    .map(|j| if i == j { "1.0" } else { "0.0" })
                    .collect();
                format!("[{}]", row.join(", "))
            })
            .collect();
        let start = t.find("r = [").unwrap();
        let end = start + t[start..].find("] # paper eq 24").unwrap() + 1;
        t.replace_range(start..end, &format!("r = [{}]", rows.join(", ")));
        for i in 0..extra {
            t.push_str(&format!(
                "\n[[contacts]]\nposition_m = [-0.05, {:.3}]\nnormal = [1.0, 0.0]\n",
                0.01 * i as f64
            ));
        }
        t
    }

    #[test]
    fn two_to_six_contacts_are_read_and_more_refused() {
        for k in 2..=6 {
            let s = Scenario::parse(&with_contacts(k - 2, 2 * k)).unwrap();
            assert_eq!(s.fingers(), k);
            let (_, b) = s.linear_model().unwrap();
            assert_eq!(b.len(), 2 * k);
        }
        let e = Scenario::parse(&with_contacts(5, 14))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "contacts: expected 2 to 6 contacts, found 7");
        let t = paper_text().replacen(
            "[[contacts]]\nposition_m = [0.05, 0.0289]\nnormal = [0.8660254037844386, 0.5]\n",
            "",
            1,
        );
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert_eq!(e, "contacts: expected 2 to 6 contacts, found 1");
    }

    #[test]
    fn k_contacts_need_r_of_2k_and_distinct_points() {
        // Three contacts with the two-finger R: the shape names the field.
        let e = Scenario::parse(&with_contacts(1, 4))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "lqr.r: expected 6 rows, found 4");
        let t =
            with_contacts(1, 6).replace("position_m = [-0.05, 0.000]", "position_m = [0.05, 0.07]");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert_eq!(
            e,
            "contacts[2].position_m: coincides with contacts[0]: two fingers at one point"
        );
        let t = with_contacts(1, 6).replace("normal = [1.0, 0.0]", "normal = [0.0, 0.0]");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert_eq!(e, "contacts[2].normal: must not be zero");
        let t = with_contacts(1, 6).replace("policy = \"min-max\"", "policy = \"paper-rule\"");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(
            e.starts_with("grip.policy: paper-rule is a two-finger rule"),
            "{e}"
        );
        // A three-contact scenario gives a three-finger spec, not a two-finger one.
        let s = Scenario::parse(&with_contacts(1, 6)).unwrap();
        assert!(s.spec_k::<3, 6>([[0.0; 6]; 6]).is_ok());
        assert!(s.model_k::<3, 6>().is_ok());
        assert_eq!(
            s.model().unwrap_err().to_string(),
            "contacts: 3 contacts, expected 2"
        );
        let e = s.spec_k::<2, 4>([[0.0; 6]; 4]).unwrap_err().to_string();
        assert_eq!(e, "contacts: 3 contacts, this controller has 2 fingers");
    }
}
