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
        self.model().map_err(|e| field("contacts", e.to_string()))?;
        Ok(())
    }

    /// The validated grasp model.
    pub fn model(&self) -> Result<GraspModel<f64>, grasp_core::model::ModelError> {
        self.spec([[0.0; 6]; 4]).model::<f64>()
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
        let c = |i: usize| self.contacts.get(i).cloned();
        let (c1, c2) = (c(0), c(1));
        let pos = |c: &Option<ContactSection>| c.as_ref().map_or([0.0; 2], |c| c.position_m);
        let nrm = |c: &Option<ContactSection>| c.as_ref().map_or([0.0; 2], |c| c.normal);
        ControllerSpec {
            name: Box::leak(self.name.clone().into_boxed_str()),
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
        let t = paper_text().replace("mu = ", "mu = = ");
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("column"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused_by_name() {
        let t = paper_text().replace("mu = ", "muu = 1.0\nmu = ");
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
    fn three_contacts_are_refused() {
        let t = paper_text() + "\n[[contacts]]\nposition_m = [0.0, 0.0]\nnormal = [1.0, 0.0]\n";
        let e = Scenario::parse(&t).unwrap_err().to_string();
        assert_eq!(e, "contacts: expected exactly 2 contacts, found 3");
    }
}
