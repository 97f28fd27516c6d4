//! The fault grammar: faults plant-sim injects into its own sensor samples and actuators,
//! from the scenario's `[faults]` section or `plant-sim --fault SPEC`.

use serde::Deserialize;

use crate::scenario::ScenarioError;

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
            .map(|(i, t)| {
                FaultSpec::parse(t).map_err(|r| ScenarioError::Field {
                    field: format!("faults.inject[{i}]"),
                    reason: r,
                })
            })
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
