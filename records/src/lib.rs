//! One record type per output file, shared by the process that writes it and every reader
//! (grasp-demo, the end-to-end tests, the benchmarks):
//!
//! | file | type | written by |
//! |---|---|---|
//! | `trajectory.csv` | [`TrajectoryRow`], one per control period | plant-sim ([`TrajectoryWriter`], streamed) |
//! | `plant-summary.json` | [`PlantSummary`] | plant-sim |
//! | `rt-report.json` | [`RtReport`] | rt-loop |
//! | `summary.json` | [`Summary`] | grasp-demo |
//!
//! No schema is kept as a header string or read back by string keys: the csv header comes from
//! the field names of [`TrajectoryRow`], the JSON keys from the fields of the summary types.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use grasp_config::{GainSource, TimeoutAction, TimingMode};
use grasp_core::policy::{GripPolicy, GripStatus, KSource};
use grasp_ipc::WaitMode;
use serde::{Deserialize, Serialize};

mod bit {
    //! A `bool` as `0` / `1` in csv files.
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &bool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(u8::from(*v))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
        match u8::deserialize(d)? {
            0 => Ok(false),
            1 => Ok(true),
            n => Err(serde::de::Error::custom(format!(
                "expected 0 or 1, found {n}"
            ))),
        }
    }
}

mod opt_bit {
    //! An optional `bool` as `0` / `1`, or an empty cell when absent, in csv files.
    use serde::{Deserialize, Deserializer, Serializer};

    // serde's `with` hands the field by reference.
    #[allow(clippy::ref_option)]
    pub fn serialize<S: Serializer>(v: &Option<bool>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(b) => s.serialize_u8(u8::from(*b)),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<bool>, D::Error> {
        match Option::<u8>::deserialize(d)? {
            None => Ok(None),
            Some(0) => Ok(Some(false)),
            Some(1) => Ok(Some(true)),
            Some(n) => Err(serde::de::Error::custom(format!(
                "expected 0, 1 or nothing, found {n}"
            ))),
        }
    }
}

/// One finger's columns of a [`TrajectoryRow`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FingerRow {
    /// Commanded fingertip force `[x, y]`, N (with the internal force).
    pub force_n: [f64; 2],
    /// Its equilibrating part `[x, y]`, N.
    pub equilibrating_n: [f64; 2],
    /// Friction angle of the equilibrating force, degrees.
    pub theta_before_deg: f64,
    /// Friction angle of the commanded force, degrees.
    pub theta_deg: f64,
    /// The contact touched during the period.
    pub touching: bool,
    /// The contact slipped during the period.
    pub slipping: bool,
    /// Force actually applied at the contact `[x, y]`, N.
    pub applied_n: [f64; 2],
}

/// The most fingers a trajectory row holds.
pub const MAX_FINGERS: usize = grasp_core::forces::MAX_FINGERS;

/// One control period of a run, as plant-sim recorded it: the state at the start of the
/// period, the command applied over it, and what the contacts did. Angles in degrees (90 where
/// a fingertip force vanishes: `grasp_core::friction`), forces in the base frame.
///
/// Fingers 1 and 2 have their columns first (in the order of the two-finger file), then
/// `late`; after it, for fingers 3 to 6, ten columns each (`f{i}x_n`, `f{i}y_n`, `fe{i}x_n`,
/// `fe{i}y_n`, `theta{i}_before_deg`, `theta{i}_deg`, `touching{i}`, `slipping{i}`,
/// `applied{i}x_n`, `applied{i}y_n`), empty when the run has fewer fingers. Read them through
/// [`Self::finger`] and [`Self::set_finger`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    /// Simulated time, s.
    pub t_s: f64,
    /// x, m.
    pub x_m: f64,
    /// x', m/s.
    pub vx_m_s: f64,
    /// y, m.
    pub y_m: f64,
    /// y', m/s.
    pub vy_m_s: f64,
    /// phi, rad.
    pub phi_rad: f64,
    /// phi', rad/s.
    pub omega_rad_s: f64,
    /// Commanded fingertip force 1, x, N (with the internal force).
    pub f1x_n: f64,
    /// Commanded fingertip force 1, y, N.
    pub f1y_n: f64,
    /// Commanded fingertip force 2, x, N.
    pub f2x_n: f64,
    /// Commanded fingertip force 2, y, N.
    pub f2y_n: f64,
    /// Equilibrating part of force 1, x, N.
    pub fe1x_n: f64,
    /// Equilibrating part of force 1, y, N.
    pub fe1y_n: f64,
    /// Equilibrating part of force 2, x, N.
    pub fe2x_n: f64,
    /// Equilibrating part of force 2, y, N.
    pub fe2y_n: f64,
    /// Internal force k, N (negative squeezes).
    pub k_n: f64,
    /// Friction angle of the equilibrating force 1, degrees.
    pub theta1_before_deg: f64,
    /// Friction angle of the equilibrating force 2, degrees.
    pub theta2_before_deg: f64,
    /// Friction angle of the commanded force 1, degrees.
    pub theta1_deg: f64,
    /// Friction angle of the commanded force 2, degrees.
    pub theta2_deg: f64,
    /// `grasp_core::policy::GripStatus as u8` (0 held, 1 slip risk, 2 pulling).
    pub grip_status: u8,
    /// `grasp_core::policy::KSource as u8`.
    pub k_source: u8,
    /// The policy's k hit the grip force limit.
    #[serde(with = "bit")]
    pub force_limited: bool,
    /// Contact 1 touched during the period.
    #[serde(with = "bit")]
    pub touching1: bool,
    /// Contact 2 touched during the period.
    #[serde(with = "bit")]
    pub touching2: bool,
    /// Contact 1 slipped during the period.
    #[serde(with = "bit")]
    pub slipping1: bool,
    /// Contact 2 slipped during the period.
    #[serde(with = "bit")]
    pub slipping2: bool,
    /// Force actually applied at contact 1, x, N (after actuator limits and contact).
    pub applied1x_n: f64,
    /// Applied force at contact 1, y, N.
    pub applied1y_n: f64,
    /// Applied force at contact 2, x, N.
    pub applied2x_n: f64,
    /// Applied force at contact 2, y, N.
    pub applied2y_n: f64,
    /// The command for this period came late (real time) and the previous one was held.
    #[serde(with = "bit")]
    pub late: bool,
    /// Commanded fingertip force 3, x, N (empty: fewer than 3 fingers).
    pub f3x_n: Option<f64>,
    /// Commanded fingertip force 3, y, N.
    pub f3y_n: Option<f64>,
    /// Equilibrating part of force 3, x, N.
    pub fe3x_n: Option<f64>,
    /// Equilibrating part of force 3, y, N.
    pub fe3y_n: Option<f64>,
    /// Friction angle of the equilibrating force 3, degrees.
    pub theta3_before_deg: Option<f64>,
    /// Friction angle of the commanded force 3, degrees.
    pub theta3_deg: Option<f64>,
    /// Contact 3 touched during the period.
    #[serde(with = "opt_bit")]
    pub touching3: Option<bool>,
    /// Contact 3 slipped during the period.
    #[serde(with = "opt_bit")]
    pub slipping3: Option<bool>,
    /// Force actually applied at contact 3, x, N.
    pub applied3x_n: Option<f64>,
    /// Applied force at contact 3, y, N.
    pub applied3y_n: Option<f64>,
    /// Commanded fingertip force 4, x, N (empty: fewer than 4 fingers).
    pub f4x_n: Option<f64>,
    /// Commanded fingertip force 4, y, N.
    pub f4y_n: Option<f64>,
    /// Equilibrating part of force 4, x, N.
    pub fe4x_n: Option<f64>,
    /// Equilibrating part of force 4, y, N.
    pub fe4y_n: Option<f64>,
    /// Friction angle of the equilibrating force 4, degrees.
    pub theta4_before_deg: Option<f64>,
    /// Friction angle of the commanded force 4, degrees.
    pub theta4_deg: Option<f64>,
    /// Contact 4 touched during the period.
    #[serde(with = "opt_bit")]
    pub touching4: Option<bool>,
    /// Contact 4 slipped during the period.
    #[serde(with = "opt_bit")]
    pub slipping4: Option<bool>,
    /// Force actually applied at contact 4, x, N.
    pub applied4x_n: Option<f64>,
    /// Applied force at contact 4, y, N.
    pub applied4y_n: Option<f64>,
    /// Commanded fingertip force 5, x, N (empty: fewer than 5 fingers).
    pub f5x_n: Option<f64>,
    /// Commanded fingertip force 5, y, N.
    pub f5y_n: Option<f64>,
    /// Equilibrating part of force 5, x, N.
    pub fe5x_n: Option<f64>,
    /// Equilibrating part of force 5, y, N.
    pub fe5y_n: Option<f64>,
    /// Friction angle of the equilibrating force 5, degrees.
    pub theta5_before_deg: Option<f64>,
    /// Friction angle of the commanded force 5, degrees.
    pub theta5_deg: Option<f64>,
    /// Contact 5 touched during the period.
    #[serde(with = "opt_bit")]
    pub touching5: Option<bool>,
    /// Contact 5 slipped during the period.
    #[serde(with = "opt_bit")]
    pub slipping5: Option<bool>,
    /// Force actually applied at contact 5, x, N.
    pub applied5x_n: Option<f64>,
    /// Applied force at contact 5, y, N.
    pub applied5y_n: Option<f64>,
    /// Commanded fingertip force 6, x, N (empty: fewer than 6 fingers).
    pub f6x_n: Option<f64>,
    /// Commanded fingertip force 6, y, N.
    pub f6y_n: Option<f64>,
    /// Equilibrating part of force 6, x, N.
    pub fe6x_n: Option<f64>,
    /// Equilibrating part of force 6, y, N.
    pub fe6y_n: Option<f64>,
    /// Friction angle of the equilibrating force 6, degrees.
    pub theta6_before_deg: Option<f64>,
    /// Friction angle of the commanded force 6, degrees.
    pub theta6_deg: Option<f64>,
    /// Contact 6 touched during the period.
    #[serde(with = "opt_bit")]
    pub touching6: Option<bool>,
    /// Contact 6 slipped during the period.
    #[serde(with = "opt_bit")]
    pub slipping6: Option<bool>,
    /// Force actually applied at contact 6, x, N.
    pub applied6x_n: Option<f64>,
    /// Applied force at contact 6, y, N.
    pub applied6y_n: Option<f64>,
}

impl TrajectoryRow {
    /// `[x, x', y, y', phi, phi']`.
    pub fn state(&self) -> [f64; 6] {
        [
            self.x_m,
            self.vx_m_s,
            self.y_m,
            self.vy_m_s,
            self.phi_rad,
            self.omega_rad_s,
        ]
    }

    /// Commanded fingertip forces `[f1x, f1y, f2x, f2y]`, N.
    pub fn forces_n(&self) -> [f64; 4] {
        [self.f1x_n, self.f1y_n, self.f2x_n, self.f2y_n]
    }

    /// Equilibrating forces `[fe1x, fe1y, fe2x, fe2y]`, N.
    pub fn equilibrating_n(&self) -> [f64; 4] {
        [self.fe1x_n, self.fe1y_n, self.fe2x_n, self.fe2y_n]
    }

    /// Applied forces `[f1x, f1y, f2x, f2y]`, N.
    pub fn applied_n(&self) -> [f64; 4] {
        [
            self.applied1x_n,
            self.applied1y_n,
            self.applied2x_n,
            self.applied2y_n,
        ]
    }

    /// Friction angles of the equilibrating forces, degrees.
    pub fn theta_before_deg(&self) -> [f64; 2] {
        [self.theta1_before_deg, self.theta2_before_deg]
    }

    /// Friction angles of the commanded forces, degrees.
    pub fn theta_deg(&self) -> [f64; 2] {
        [self.theta1_deg, self.theta2_deg]
    }

    /// Whether each contact touched.
    pub fn touching(&self) -> [bool; 2] {
        [self.touching1, self.touching2]
    }

    /// Whether each contact slipped.
    pub fn slipping(&self) -> [bool; 2] {
        [self.slipping1, self.slipping2]
    }

    /// Fingers 3 to 6's optional columns (`i` = 2..=5), or `None` for fingers 1, 2 and beyond 6.
    fn slots(&self, i: usize) -> Option<FingerSlots<'_>> {
        Some(match i {
            2 => FingerSlots {
                f: [
                    &self.f3x_n,
                    &self.f3y_n,
                    &self.fe3x_n,
                    &self.fe3y_n,
                    &self.theta3_before_deg,
                    &self.theta3_deg,
                    &self.applied3x_n,
                    &self.applied3y_n,
                ],
                bits: [&self.touching3, &self.slipping3],
            },
            3 => FingerSlots {
                f: [
                    &self.f4x_n,
                    &self.f4y_n,
                    &self.fe4x_n,
                    &self.fe4y_n,
                    &self.theta4_before_deg,
                    &self.theta4_deg,
                    &self.applied4x_n,
                    &self.applied4y_n,
                ],
                bits: [&self.touching4, &self.slipping4],
            },
            4 => FingerSlots {
                f: [
                    &self.f5x_n,
                    &self.f5y_n,
                    &self.fe5x_n,
                    &self.fe5y_n,
                    &self.theta5_before_deg,
                    &self.theta5_deg,
                    &self.applied5x_n,
                    &self.applied5y_n,
                ],
                bits: [&self.touching5, &self.slipping5],
            },
            5 => FingerSlots {
                f: [
                    &self.f6x_n,
                    &self.f6y_n,
                    &self.fe6x_n,
                    &self.fe6y_n,
                    &self.theta6_before_deg,
                    &self.theta6_deg,
                    &self.applied6x_n,
                    &self.applied6y_n,
                ],
                bits: [&self.touching6, &self.slipping6],
            },
            _ => return None,
        })
    }

    fn slots_mut(&mut self, i: usize) -> Option<FingerSlotsMut<'_>> {
        Some(match i {
            2 => FingerSlotsMut {
                f: [
                    &mut self.f3x_n,
                    &mut self.f3y_n,
                    &mut self.fe3x_n,
                    &mut self.fe3y_n,
                    &mut self.theta3_before_deg,
                    &mut self.theta3_deg,
                    &mut self.applied3x_n,
                    &mut self.applied3y_n,
                ],
                bits: [&mut self.touching3, &mut self.slipping3],
            },
            3 => FingerSlotsMut {
                f: [
                    &mut self.f4x_n,
                    &mut self.f4y_n,
                    &mut self.fe4x_n,
                    &mut self.fe4y_n,
                    &mut self.theta4_before_deg,
                    &mut self.theta4_deg,
                    &mut self.applied4x_n,
                    &mut self.applied4y_n,
                ],
                bits: [&mut self.touching4, &mut self.slipping4],
            },
            4 => FingerSlotsMut {
                f: [
                    &mut self.f5x_n,
                    &mut self.f5y_n,
                    &mut self.fe5x_n,
                    &mut self.fe5y_n,
                    &mut self.theta5_before_deg,
                    &mut self.theta5_deg,
                    &mut self.applied5x_n,
                    &mut self.applied5y_n,
                ],
                bits: [&mut self.touching5, &mut self.slipping5],
            },
            5 => FingerSlotsMut {
                f: [
                    &mut self.f6x_n,
                    &mut self.f6y_n,
                    &mut self.fe6x_n,
                    &mut self.fe6y_n,
                    &mut self.theta6_before_deg,
                    &mut self.theta6_deg,
                    &mut self.applied6x_n,
                    &mut self.applied6y_n,
                ],
                bits: [&mut self.touching6, &mut self.slipping6],
            },
            _ => return None,
        })
    }

    /// Finger `i + 1`'s columns (`i` from 0): fingers 1 and 2 always; fingers 3 to 6 when the
    /// run has them (their columns filled), else `None`.
    pub fn finger(&self, i: usize) -> Option<FingerRow> {
        match i {
            0 => Some(FingerRow {
                force_n: [self.f1x_n, self.f1y_n],
                equilibrating_n: [self.fe1x_n, self.fe1y_n],
                theta_before_deg: self.theta1_before_deg,
                theta_deg: self.theta1_deg,
                touching: self.touching1,
                slipping: self.slipping1,
                applied_n: [self.applied1x_n, self.applied1y_n],
            }),
            1 => Some(FingerRow {
                force_n: [self.f2x_n, self.f2y_n],
                equilibrating_n: [self.fe2x_n, self.fe2y_n],
                theta_before_deg: self.theta2_before_deg,
                theta_deg: self.theta2_deg,
                touching: self.touching2,
                slipping: self.slipping2,
                applied_n: [self.applied2x_n, self.applied2y_n],
            }),
            _ => {
                let s = self.slots(i)?;
                let [fx, fy, ex, ey, tb, t, ax, ay] = s.f.map(|v| *v);
                let [touching, slipping] = s.bits.map(|v| *v);
                Some(FingerRow {
                    force_n: [fx?, fy?],
                    equilibrating_n: [ex?, ey?],
                    theta_before_deg: tb?,
                    theta_deg: t?,
                    touching: touching?,
                    slipping: slipping?,
                    applied_n: [ax?, ay?],
                })
            }
        }
    }

    /// Sets finger `i + 1`'s columns (`i` from 0); `None` empties the columns of fingers 3 to
    /// 6 (fingers 1 and 2 always have theirs: `None` leaves them as they are). Beyond finger 6
    /// nothing happens.
    pub fn set_finger(&mut self, i: usize, f: Option<FingerRow>) {
        match (i, f) {
            (0, Some(f)) => {
                [self.f1x_n, self.f1y_n] = f.force_n;
                [self.fe1x_n, self.fe1y_n] = f.equilibrating_n;
                self.theta1_before_deg = f.theta_before_deg;
                self.theta1_deg = f.theta_deg;
                self.touching1 = f.touching;
                self.slipping1 = f.slipping;
                [self.applied1x_n, self.applied1y_n] = f.applied_n;
            }
            (1, Some(f)) => {
                [self.f2x_n, self.f2y_n] = f.force_n;
                [self.fe2x_n, self.fe2y_n] = f.equilibrating_n;
                self.theta2_before_deg = f.theta_before_deg;
                self.theta2_deg = f.theta_deg;
                self.touching2 = f.touching;
                self.slipping2 = f.slipping;
                [self.applied2x_n, self.applied2y_n] = f.applied_n;
            }
            (0 | 1, None) => {}
            (_, f) => {
                let Some(s) = self.slots_mut(i) else { return };
                let values = f.map(|f| {
                    [
                        f.force_n[0],
                        f.force_n[1],
                        f.equilibrating_n[0],
                        f.equilibrating_n[1],
                        f.theta_before_deg,
                        f.theta_deg,
                        f.applied_n[0],
                        f.applied_n[1],
                    ]
                });
                for (k, slot) in s.f.into_iter().enumerate() {
                    *slot = values.map(|v| v[k]);
                }
                let [touching, slipping] = s.bits;
                *touching = f.map(|f| f.touching);
                *slipping = f.map(|f| f.slipping);
            }
        }
    }

    /// The number of fingers of the row: 2, plus fingers 3, 4, ... while their columns are
    /// filled.
    pub fn n_fingers(&self) -> usize {
        (2..MAX_FINGERS)
            .find(|&i| self.finger(i).is_none())
            .unwrap_or(MAX_FINGERS)
    }

    /// The row's fingers in order (see [`Self::n_fingers`]).
    pub fn fingers(&self) -> impl Iterator<Item = FingerRow> + '_ {
        (0..self.n_fingers()).filter_map(|i| self.finger(i))
    }

    /// The first finger (`i` from 0) whose optional columns are filled in part only, or
    /// filled after an empty finger: the row is malformed.
    pub fn inconsistent_finger(&self) -> Option<usize> {
        let n = self.n_fingers();
        (2..MAX_FINGERS).find(|&i| {
            self.slots(i).is_some_and(|s| {
                let filled = s.f.iter().filter(|v| v.is_some()).count()
                    + s.bits.iter().filter(|v| v.is_some()).count();
                if i < n {
                    filled != 10
                } else {
                    filled != 0
                }
            })
        })
    }
}

/// References to the optional columns of one finger (3 to 6): the eight numbers in the order
/// f x, f y, fe x, fe y, theta before, theta, applied x, applied y; touching, slipping.
struct FingerSlots<'a> {
    f: [&'a Option<f64>; 8],
    bits: [&'a Option<bool>; 2],
}

struct FingerSlotsMut<'a> {
    f: [&'a mut Option<f64>; 8],
    bits: [&'a mut Option<bool>; 2],
}

/// Why a record file could not be written or read.
#[derive(Debug)]
pub enum RecordError {
    /// The file could not be opened, written or read.
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A csv row is malformed (the message has the line and the field).
    Csv {
        /// The file.
        path: PathBuf,
        /// The csv crate's error.
        source: csv::Error,
    },
    /// A trajectory row has the columns of a finger beyond the second filled in part, or
    /// after an absent finger.
    Fingers {
        /// The file.
        path: PathBuf,
        /// The row (1 for the first after the header).
        row: usize,
        /// The finger (1 to 6).
        finger: usize,
    },
    /// A JSON record is malformed or lacks a key (the message names it, with line and column).
    Json {
        /// The file.
        path: PathBuf,
        /// serde_json's error.
        source: serde_json::Error,
    },
}

impl std::fmt::Display for RecordError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Csv { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Fingers { path, row, finger } => write!(
                f,
                "{}: row {row}: the columns of finger {finger} are filled in part, or after an \
                 absent finger",
                path.display()
            ),
            Self::Json { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for RecordError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Csv { source, .. } => Some(source),
            Self::Json { source, .. } => Some(source),
            Self::Fingers { .. } => None,
        }
    }
}

/// Streams trajectory rows to a csv file as the run goes (buffered; memory does not grow with
/// the run's length).
pub struct TrajectoryWriter {
    path: PathBuf,
    w: csv::Writer<BufWriter<File>>,
    rows: u64,
}

impl TrajectoryWriter {
    /// Creates (truncates) the file; the header is written with the first row (or by
    /// [`Self::finish`] when there is none).
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let f = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            w: csv::Writer::from_writer(BufWriter::with_capacity(1 << 16, f)),
            rows: 0,
        })
    }

    /// Appends one row.
    pub fn write(&mut self, row: &TrajectoryRow) -> Result<(), RecordError> {
        self.w.serialize(row).map_err(|source| RecordError::Csv {
            path: self.path.clone(),
            source,
        })?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes everything to the file. A file without rows still gets its header line, so
    /// that every reader finds the columns.
    pub fn finish(mut self) -> Result<(), RecordError> {
        if self.rows == 0 {
            trajectory_header()
                .and_then(|header| self.w.write_record(&header))
                .map_err(|source| RecordError::Csv {
                    path: self.path.clone(),
                    source,
                })?;
        }
        self.w.flush().map_err(|source| RecordError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

/// The column names of trajectory.csv, from the fields of [`TrajectoryRow`] (as the csv crate
/// writes them with the first row).
pub fn trajectory_header() -> Result<csv::StringRecord, csv::Error> {
    let mut probe = csv::Writer::from_writer(Vec::new());
    probe.serialize(TrajectoryRow::default())?;
    let bytes = probe
        .into_inner()
        .map_err(|e| csv::Error::from(e.into_error()))?;
    csv::Reader::from_reader(bytes.as_slice())
        .headers()
        .cloned()
}

/// Reads a whole trajectory.csv.
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryRow>, RecordError> {
    let mut r = csv::Reader::from_path(path).map_err(|source| RecordError::Csv {
        path: path.to_path_buf(),
        source,
    })?;
    let rows = r
        .deserialize()
        .collect::<Result<Vec<TrajectoryRow>, _>>()
        .map_err(|source| RecordError::Csv {
            path: path.to_path_buf(),
            source,
        })?;
    for (i, row) in rows.iter().enumerate() {
        if let Some(f) = row.inconsistent_finger() {
            return Err(RecordError::Fingers {
                path: path.to_path_buf(),
                row: i + 1,
                finger: f + 1,
            });
        }
    }
    Ok(rows)
}

/// Writes a JSON record (pretty, with a final newline).
pub fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), RecordError> {
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = BufWriter::new(File::create(path).map_err(io)?);
    serde_json::to_writer_pretty(&mut f, v).map_err(|source| RecordError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    f.write_all(b"\n").map_err(io)?;
    f.flush().map_err(io)
}

/// Reads a JSON record.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| RecordError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Percentiles of a histogram, in the unit its field name says.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
    /// Number of values.
    pub samples: u64,
}

/// One event of a process's event log.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EventRecord {
    /// What happened (the process's event names).
    pub kind: String,
    /// When, CLOCK_MONOTONIC ns (comparable between the processes of one machine).
    pub t_ns: u64,
    /// The last sequence number seen.
    pub seq: u64,
    /// A span the event measures, ns (0 when none).
    pub span_ns: u64,
}

/// What the operating system granted a process.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtRecord {
    /// `mlockall` succeeded.
    pub memory_locked: bool,
    /// The CPU the process is pinned to.
    pub pinned_cpu: Option<usize>,
    /// The SCHED_FIFO priority granted.
    pub fifo_priority: Option<i32>,
}

/// Injected faults by kind (plant-sim).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultCounts {
    /// Sensor samples not sent.
    pub drop: u64,
    /// Sensor samples with a NaN component.
    pub nan: u64,
    /// Sensor samples sent twice.
    pub dup: u64,
    /// Sensor samples held back.
    pub delay: u64,
    /// Periods with a frozen sensor.
    pub freeze: u64,
    /// Periods with stuck actuators.
    pub stuck: u64,
}

/// The `faults` part of [`PlantSummary`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultsRecord {
    /// Seed of the fault generator.
    pub seed: u64,
    /// The fault specs in force, in the grammar of `plant-sim --fault`.
    pub specs: Vec<String>,
    /// What was injected.
    pub injected: FaultCounts,
    /// Delays not injected because the queue of held-back samples was full (those samples
    /// went out at once).
    pub delay_skipped: u64,
}

/// Commands plant-sim refused, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefusedCommands {
    /// A non-finite number.
    pub non_finite: u64,
    /// Not a grasp sample.
    pub bad_magic: u64,
    /// A sensor sample where a command was expected.
    pub wrong_kind: u64,
    /// All of them.
    pub total: u64,
}

/// The controller as plant-sim saw it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerHealth {
    /// Times the controller was lost (left or died).
    pub losses: u64,
    /// Times a controller came back.
    pub returns: u64,
    /// Command timeouts and controller losses that ended with a valid command.
    pub recoveries: u64,
    /// Longest time from a command timeout or controller loss to the next valid command, ms.
    pub max_recover_ms: f64,
}

/// `plant-summary.json`: plant-sim's account of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantSummary {
    /// Scenario name.
    pub scenario: String,
    /// Timing mode.
    pub mode: TimingMode,
    /// How the plant waited for commands.
    pub wait: WaitMode,
    /// Control periods simulated.
    pub cycles: u64,
    /// Real time: periods whose command came after the deadline (the previous one was held).
    pub late_commands: u64,
    /// Command timeouts (no command for `command_timeout_periods`).
    pub command_timeouts: u64,
    /// Commands that answered another sample than the one waited for (not safe holds),
    /// dropped.
    pub stale_commands: u64,
    /// Periods in which a contact slipped at some sub-step, both contacts.
    pub slip_events: u64,
    /// Transitions of a contact from touching to not touching.
    pub contact_losses: u64,
    /// Periods with a force clipped by the actuator limit.
    pub saturations: u64,
    /// Sensor sample sent to command received, measured by the plant, us.
    pub latency_us: Quantiles,
    /// Real time: periods whose sensor sample went out a whole period or more after its
    /// deadline.
    pub deadline_misses: u64,
    /// Injected faults.
    pub faults: FaultsRecord,
    /// Refused commands.
    pub refused_commands: RefusedCommands,
    /// Safe-hold commands applied as the answer to their sample.
    pub hold_commands: u64,
    /// Real time: safe-hold heartbeats (naming an older sample) received; applied when no
    /// answer came by the deadline.
    pub heartbeat_holds: u64,
    /// Lock-step: safe-hold heartbeats not applied (the answer to the sample follows).
    pub ignored_heartbeats: u64,
    /// Answers to a sample already answered.
    pub repeat_answers: u64,
    /// The controller's losses and returns.
    pub controller: ControllerHealth,
    /// Samples the transport failed to send.
    pub send_errors: u64,
    /// The event log (first and last events).
    pub events: Vec<EventRecord>,
    /// Events recorded in all.
    pub events_total: u64,
    /// Peak resident memory, kB.
    pub peak_rss_kb: Option<u64>,
    /// What the actuators do on a command timeout.
    pub on_command_timeout: TimeoutAction,
    /// Periods without a command that make a timeout.
    pub command_timeout_periods: u32,
    /// Real time: wake-up lateness after each deadline, us.
    pub wakeup_lateness_us: Quantiles,
    /// What the OS granted.
    pub rt: RtRecord,
}

/// Commands by grip status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusCounts {
    /// Both fingers push inside their cones.
    pub held: u64,
    /// A force outside its cone.
    pub slip_risk: u64,
    /// A finger would pull.
    pub pulling: u64,
}

impl StatusCounts {
    /// Counts one command of status `s` (one counter per variant: a new variant does not
    /// compile until it has its field).
    #[inline]
    pub fn count(&mut self, s: GripStatus) {
        let c = match s {
            GripStatus::Held => &mut self.held,
            GripStatus::SlipRisk => &mut self.slip_risk,
            GripStatus::Pulling => &mut self.pulling,
        };
        *c += 1;
    }
}

/// Commands by the source of k.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KSourceCounts {
    /// No internal force.
    pub zero: u64,
    /// A crossing of eq 12.
    pub crossing: u64,
    /// The min-max limit, held at the force limit.
    pub limit: u64,
    /// Paper rule without a real root.
    pub no_root: u64,
    /// The least squeeze.
    pub least_squeeze: u64,
    /// Best effort within the force limit.
    pub best_effort: u64,
    /// No k makes both fingers push.
    pub infeasible: u64,
}

impl KSourceCounts {
    /// Counts one command whose k came from `s` (one counter per variant).
    #[inline]
    pub fn count(&mut self, s: KSource) {
        let c = match s {
            KSource::Zero => &mut self.zero,
            KSource::Crossing => &mut self.crossing,
            KSource::Limit => &mut self.limit,
            KSource::NoRoot => &mut self.no_root,
            KSource::LeastSqueeze => &mut self.least_squeeze,
            KSource::BestEffort => &mut self.best_effort,
            KSource::Infeasible => &mut self.infeasible,
        };
        *c += 1;
    }
}

/// Samples rt-loop refused, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RejectCounts {
    /// A non-finite state component.
    pub non_finite: u64,
    /// Not a grasp sample.
    pub bad_magic: u64,
    /// A command where a sensor sample was expected.
    pub wrong_kind: u64,
    /// Position error out of range.
    pub position_range: u64,
    /// Angle error out of range.
    pub angle_range: u64,
    /// Speed out of range.
    pub speed_range: u64,
    /// Angular speed out of range.
    pub angular_speed_range: u64,
    /// An exact repeat of the last measurement.
    pub frozen: u64,
    /// The controller refused the step.
    pub step_refused: u64,
}

/// Sequence tracking of rt-loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SequenceCounts {
    /// Forward jumps by more than one.
    pub gaps: u64,
    /// Samples missing in those gaps.
    pub missing: u64,
    /// Repeated sequence numbers.
    pub duplicates: u64,
    /// Lower sequence numbers (late).
    pub reordered: u64,
    /// Restarts (a restarted plant).
    pub restarts: u64,
}

/// rt-loop's sensor watchdog.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WatchdogRecord {
    /// The stale threshold, periods.
    pub stale_after_periods: u32,
    /// Transitions into the stale state.
    pub stale_transitions: u64,
    /// Transitions back to control.
    pub recoveries: u64,
    /// Time of the first stale transition, ns on the watchdog's clock (CLOCK_MONOTONIC in real
    /// time, the plant's in lock-step; 0: none).
    pub first_stale_ns: u64,
    /// Longest detection time, us.
    pub max_detect_us: f64,
    /// Longest stale spell that ended in a recovery, ms.
    pub max_stale_ms: f64,
    /// Sum of the stale spells that ended in a recovery, ms.
    pub total_stale_ms: f64,
    /// Safe-hold heartbeats sent.
    pub heartbeats: u64,
    /// Safe-hold answers to refused samples.
    pub hold_answers: u64,
}

/// The plant as rt-loop saw it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlantHealth {
    /// Plant losses.
    pub losses: u64,
    /// Plant reconnections.
    pub returns: u64,
}

/// How rt-loop's loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EndReason {
    /// The plant sent its end-of-run sample.
    EndOfRun,
    /// The plant left or died (and no new plant came, or `--exit-on-plant-loss`).
    PlantGone,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Where the controller's gain came from. In JSON: `{"kind": "file", "path": ...}`,
/// `{"kind": "compiled", "table": ...}` or `{"kind": "firmware", "table": ...}`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum GainSourceRecord {
    /// A gains file made on the host (`grasp-design gains`).
    File {
        /// The gains file, as given on the command line.
        path: PathBuf,
    },
    /// The table of this name compiled into grasp-core.
    Compiled {
        /// The table's (scenario's) name.
        table: String,
    },
    /// The f32 table built into the processor-in-the-loop firmware (grasp-bridge's report).
    Firmware {
        /// The scenario the firmware was built for.
        table: String,
    },
}

impl From<&GainSource> for GainSourceRecord {
    fn from(g: &GainSource) -> Self {
        match g {
            GainSource::File(path) => Self::File { path: path.clone() },
            GainSource::Compiled(name) => Self::Compiled {
                table: (*name).to_string(),
            },
        }
    }
}

/// `rt-report.json`: rt-loop's account of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RtReport {
    /// The grip policy run.
    pub policy: GripPolicy,
    /// The plant's timing mode rt-loop was told (`--mode`): which clock its watchdog ran on.
    pub mode: TimingMode,
    /// How rt-loop waited for samples.
    pub wait: WaitMode,
    /// Where the gain came from.
    pub gain_source: GainSourceRecord,
    /// Samples answered with a control command.
    pub cycles: u64,
    /// Samples refused, all reasons.
    pub rejected_samples: u64,
    /// Steps the controller refused.
    pub step_errors: u64,
    /// Commands by grip status.
    pub status: StatusCounts,
    /// Commands by source of k.
    pub k_source: KSourceCounts,
    /// Commands whose k hit the force limit.
    pub force_limited: u64,
    /// Refused samples by reason.
    pub rejected: RejectCounts,
    /// Sequence tracking.
    pub sequence: SequenceCounts,
    /// The sensor watchdog.
    pub watchdog: WatchdogRecord,
    /// The plant's losses and returns.
    pub plant: PlantHealth,
    /// Commands the transport failed to send.
    pub send_errors: u64,
    /// The event log (first and last events; times on the watchdog's clock).
    pub events: Vec<EventRecord>,
    /// Events recorded in all.
    pub events_total: u64,
    /// Peak resident memory, kB.
    pub peak_rss_kb: Option<u64>,
    /// Controller step compute time, ns.
    pub compute_ns: Quantiles,
    /// Sample received to command sent, ns.
    pub turnaround_ns: Quantiles,
    /// Why the loop ended.
    pub end: EndReason,
    /// What the OS granted.
    pub rt: RtRecord,
}

/// The internal force over a run, N.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KRange {
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
    /// At the end.
    pub r#final: f64,
}

/// Both processes' OS grants.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RtPair {
    /// plant-sim's.
    pub plant: RtRecord,
    /// rt-loop's.
    pub controller: RtRecord,
}

/// The figures of one run of grasp-demo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFigures {
    /// Control periods.
    pub cycles: u64,
    /// First time after which x and y stay within 2% of their step; `None`: never.
    pub settling_time_s: Option<f64>,
    /// Largest commanded friction angle, degrees.
    pub max_friction_angle_deg: f64,
    /// Periods in which a finger would pull.
    pub pulling_periods: u64,
    /// Largest commanded friction angle of each finger, degrees.
    pub max_friction_angles_deg: Vec<f64>,
    /// Friction angles at the end, one per finger, degrees.
    pub final_friction_angles_deg: Vec<f64>,
    /// The internal force.
    pub k_n: KRange,
    /// The state at the end.
    pub final_state: [f64; 6],
    /// Slip events.
    pub slip_events: u64,
    /// Contact losses.
    pub contact_losses: u64,
    /// Late commands (real time).
    pub late_commands: u64,
    /// Latency measured by the plant, us.
    pub latency_us: Quantiles,
    /// rt-loop's compute time, ns.
    pub compute_ns: Quantiles,
    /// Timing mode.
    pub mode: TimingMode,
    /// Wait mode.
    pub wait: WaitMode,
    /// Grip policy.
    pub policy: GripPolicy,
    /// OS grants.
    pub rt: RtPair,
    /// The run's trajectory file.
    pub trajectory: PathBuf,
}

/// Which controller closed the loop. In records `host` and `mcu-qemu`; on command lines
/// (feature `clap`) `host` and `mcu`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// rt-loop on the host, f64.
    #[default]
    Host,
    /// The PIL firmware (f32) on QEMU's mps2-an386 through grasp-bridge.
    #[cfg_attr(feature = "clap", value(name = "mcu"))]
    McuQemu,
}

/// Which plant closed the loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// plant-sim: our rigid-body and Coulomb contact model (Rust).
    #[default]
    Sim,
    /// plant-mujoco: MuJoCo's contact solver (Python), speaking the same protocol.
    Mujoco,
}

/// `summary.json`: grasp-demo's figures of a scenario, with and without contact optimization.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Which controller ran.
    pub controller: ControllerKind,
    /// Which plant ran.
    pub plant: PlantKind,
    /// The gains file the runs used.
    pub gains: PathBuf,
    /// The run with the scenario's grip policy.
    pub optimized: RunFigures,
    /// The run with LQR alone.
    pub unoptimized: RunFigures,
    /// The figure files written.
    pub figures: Vec<PathBuf>,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// A scratch file path, unique to this process and test.
    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("grasp-records-{}-{name}", std::process::id()))
    }

    /// The columns grasp-demo's and the fault tests' readers look up by name (the two-finger
    /// file's, in its order).
    const READERS_COLUMNS: [&str; 32] = [
        "t_s",
        "x_m",
        "vx_m_s",
        "y_m",
        "vy_m_s",
        "phi_rad",
        "omega_rad_s",
        "f1x_n",
        "f1y_n",
        "f2x_n",
        "f2y_n",
        "fe1x_n",
        "fe1y_n",
        "fe2x_n",
        "fe2y_n",
        "k_n",
        "theta1_before_deg",
        "theta2_before_deg",
        "theta1_deg",
        "theta2_deg",
        "grip_status",
        "k_source",
        "force_limited",
        "touching1",
        "touching2",
        "slipping1",
        "slipping2",
        "applied1x_n",
        "applied1y_n",
        "applied2x_n",
        "applied2y_n",
        "late",
    ];

    /// Every column: the two-finger ones, then ten per finger 3 to 6 (protocol-v2 spec).
    fn all_columns() -> Vec<String> {
        let mut c: Vec<String> = READERS_COLUMNS.iter().map(|s| s.to_string()).collect();
        for i in 3..=6 {
            for name in [
                format!("f{i}x_n"),
                format!("f{i}y_n"),
                format!("fe{i}x_n"),
                format!("fe{i}y_n"),
                format!("theta{i}_before_deg"),
                format!("theta{i}_deg"),
                format!("touching{i}"),
                format!("slipping{i}"),
                format!("applied{i}x_n"),
                format!("applied{i}y_n"),
            ] {
                c.push(name);
            }
        }
        c
    }

    fn row(i: u32) -> TrajectoryRow {
        TrajectoryRow {
            t_s: f64::from(i) * 1e-3,
            x_m: 0.1 + f64::from(i),
            omega_rad_s: -1e-300,
            f1y_n: 1.0 / 3.0,
            k_n: -2.5,
            theta1_deg: f64::NAN,
            grip_status: 2,
            k_source: 5,
            force_limited: i.is_multiple_of(2),
            touching1: true,
            slipping2: true,
            applied2y_n: f64::INFINITY,
            late: i == 1,
            ..TrajectoryRow::default()
        }
    }

    #[test]
    fn trajectory_columns_are_the_ones_the_readers_know() {
        let header = trajectory_header().unwrap();
        assert_eq!(header.iter().collect::<Vec<_>>(), all_columns());
        assert_eq!(header.len(), 72);
    }

    fn finger(i: usize) -> FingerRow {
        let x = i as f64;
        FingerRow {
            force_n: [x, -x],
            equilibrating_n: [0.5 * x, 1.0 / 3.0],
            theta_before_deg: 10.0 + x,
            theta_deg: 20.0 + x,
            touching: i.is_multiple_of(2),
            slipping: i == 3,
            applied_n: [x + 0.25, -1e-300],
        }
    }

    #[test]
    fn a_two_finger_row_leaves_the_columns_of_fingers_3_to_6_empty() {
        let p = scratch("two-fingers.csv");
        let mut w = TrajectoryWriter::create(&p).unwrap();
        w.write(&row(0)).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let line = text.lines().nth(1).unwrap();
        // The two-finger cells, then 40 empty ones.
        assert!(line.ends_with(&",".repeat(40)), "{line}");
        let back = read_trajectory(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(back[0].n_fingers(), 2);
        assert_eq!(back[0].finger(2), None);
        assert_eq!(back[0].fingers().count(), 2);
    }

    #[test]
    fn fingers_3_to_6_round_trip_through_their_columns() {
        for n in 3..=6 {
            let p = scratch(&format!("fingers-{n}.csv"));
            let mut r = row(1);
            for i in 0..n {
                r.set_finger(i, Some(finger(i)));
            }
            assert_eq!(r.n_fingers(), n);
            let mut w = TrajectoryWriter::create(&p).unwrap();
            w.write(&r).unwrap();
            w.finish().unwrap();
            let text = std::fs::read_to_string(&p).unwrap();
            let cells: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
            assert_eq!(cells.len(), 72);
            let empty = cells.iter().filter(|c| c.is_empty()).count();
            assert_eq!(empty, 10 * (6 - n), "{n} fingers");
            let at = |name: &str| cells[all_columns().iter().position(|c| c == name).unwrap()];
            assert_eq!((at("touching3"), at("slipping3")), ("1", "0"));
            let back = read_trajectory(&p).unwrap();
            let _ = std::fs::remove_file(&p);
            assert_eq!(back[0], r);
            let fingers: Vec<FingerRow> = back[0].fingers().collect();
            assert_eq!(fingers, (0..n).map(finger).collect::<Vec<_>>());
            // Emptying a finger again.
            let mut r = back[0];
            r.set_finger(n - 1, None);
            assert_eq!(r.n_fingers(), n - 1);
        }
    }

    #[test]
    fn a_finger_filled_in_part_or_after_a_gap_is_refused_naming_row_and_finger() {
        let mut part = row(0);
        part.set_finger(2, Some(finger(2)));
        part.theta3_deg = None;
        let mut gap = row(0);
        gap.set_finger(3, Some(finger(3)));
        for (name, bad, f) in [("part", part, 3), ("gap", gap, 4)] {
            assert_eq!(bad.inconsistent_finger(), Some(f - 1));
            let p = scratch(&format!("fingers-{name}.csv"));
            let mut w = TrajectoryWriter::create(&p).unwrap();
            w.write(&row(0)).unwrap();
            w.write(&bad).unwrap();
            w.finish().unwrap();
            let e = read_trajectory(&p).unwrap_err();
            let _ = std::fs::remove_file(&p);
            assert!(matches!(e, RecordError::Fingers { row: 2, finger, .. } if finger == f));
            assert!(e
                .to_string()
                .contains(&format!("row 2: the columns of finger {f}")));
        }
    }

    #[test]
    fn trajectory_round_trips_bit_for_bit_with_booleans_as_0_and_1() {
        let p = scratch("round-trip.csv");
        let mut w = TrajectoryWriter::create(&p).unwrap();
        for i in 0..3 {
            w.write(&row(i)).unwrap();
        }
        assert_eq!(w.rows(), 3);
        w.finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[0], all_columns().join(","));
        // Booleans are 0/1 and every cell parses as an f64 (the by-name readers parse all).
        let cells: Vec<&str> = lines[2].split(',').collect();
        let at = |name: &str| cells[READERS_COLUMNS.iter().position(|c| *c == name).unwrap()];
        assert_eq!(
            (
                at("force_limited"),
                at("touching1"),
                at("slipping1"),
                at("late")
            ),
            ("0", "1", "0", "1")
        );
        assert!(
            cells[..READERS_COLUMNS.len()]
                .iter()
                .all(|c| c.parse::<f64>().is_ok()),
            "{cells:?}"
        );
        let back = read_trajectory(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(back.len(), 3);
        for (i, r) in back.iter().enumerate() {
            let want = row(i as u32);
            assert!(r.theta1_deg.is_nan());
            let bits = |r: &TrajectoryRow| {
                let mut v: Vec<u64> = r.state().map(f64::to_bits).to_vec();
                v.extend(r.forces_n().map(f64::to_bits));
                v.extend(r.applied_n().map(f64::to_bits));
                v.push(r.k_n.to_bits());
                v.push(r.t_s.to_bits());
                v
            };
            assert_eq!(bits(r), bits(&want), "row {i}");
            assert_eq!(
                (r.grip_status, r.k_source, r.force_limited, r.late),
                (
                    want.grip_status,
                    want.k_source,
                    want.force_limited,
                    want.late
                )
            );
            assert_eq!(r.touching(), want.touching());
            assert_eq!(r.slipping(), want.slipping());
        }
    }

    #[test]
    fn an_empty_trajectory_still_has_its_header() {
        let p = scratch("empty.csv");
        TrajectoryWriter::create(&p).unwrap().finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let back = read_trajectory(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(text, format!("{}\n", all_columns().join(",")));
        assert!(back.is_empty());
    }

    #[test]
    fn a_boolean_other_than_0_or_1_is_refused_naming_the_file() {
        let p = scratch("bad-bit.csv");
        let mut w = TrajectoryWriter::create(&p).unwrap();
        w.write(&row(0)).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let (header, line) = text.split_once('\n').unwrap();
        let late = READERS_COLUMNS.len() - 1;
        let mut cells: Vec<&str> = line.trim_end_matches(['\r', '\n']).split(',').collect();
        cells[late] = "2";
        std::fs::write(&p, format!("{header}\n{}\n", cells.join(","))).unwrap();
        let e = read_trajectory(&p).unwrap_err();
        let _ = std::fs::remove_file(&p);
        assert!(matches!(e, RecordError::Csv { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains("bad-bit.csv") && msg.contains("expected 0 or 1"),
            "{msg}"
        );
    }

    fn summary() -> PlantSummary {
        PlantSummary {
            scenario: "paper".into(),
            mode: TimingMode::Realtime,
            wait: WaitMode::BusyPoll,
            cycles: 3000,
            late_commands: 1,
            command_timeouts: 2,
            stale_commands: 3,
            slip_events: 4,
            contact_losses: 5,
            saturations: 6,
            latency_us: Quantiles {
                p50: 2.5,
                p99: 4.0,
                p999: 9.0,
                max: 20.0,
                samples: 2999,
            },
            deadline_misses: 7,
            faults: FaultsRecord {
                seed: 11,
                specs: vec!["drop:0.01".into()],
                injected: FaultCounts {
                    dup: 8,
                    ..FaultCounts::default()
                },
                delay_skipped: 0,
            },
            refused_commands: RefusedCommands {
                non_finite: 9,
                total: 9,
                ..RefusedCommands::default()
            },
            hold_commands: 0,
            heartbeat_holds: 0,
            ignored_heartbeats: 0,
            repeat_answers: 0,
            controller: ControllerHealth {
                losses: 1,
                returns: 1,
                recoveries: 1,
                max_recover_ms: 12.5,
            },
            send_errors: 0,
            events: vec![EventRecord {
                kind: "controller_dead".into(),
                t_ns: 10,
                seq: 20,
                span_ns: 0,
            }],
            events_total: 1,
            peak_rss_kb: None,
            on_command_timeout: TimeoutAction::Release,
            command_timeout_periods: 3,
            wakeup_lateness_us: Quantiles::default(),
            rt: RtRecord::default(),
        }
    }

    #[test]
    fn plant_summary_has_the_keys_and_names_its_readers_use() {
        let p = scratch("plant-summary.json");
        let s = summary();
        write_json(&p, &s).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let back: PlantSummary = read_json(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert!(text.ends_with("}\n"));
        assert_eq!(back, s);
        assert_eq!(v["mode"], "realtime");
        assert_eq!(v["wait"], "busy-poll");
        assert_eq!(v["on_command_timeout"], "release");
        assert_eq!(v.pointer("/faults/injected/dup"), Some(&8.into()));
        assert_eq!(v.pointer("/refused_commands/non_finite"), Some(&9.into()));
        assert_eq!(v.pointer("/controller/losses"), Some(&1.into()));
        assert_eq!(v.pointer("/latency_us/samples"), Some(&2999.into()));
        assert_eq!(v.pointer("/events/0/kind"), Some(&"controller_dead".into()));
        assert_eq!(v["peak_rss_kb"], serde_json::Value::Null);
    }

    #[test]
    fn a_summary_missing_a_key_is_refused_naming_it() {
        let p = scratch("short-summary.json");
        let mut v = serde_json::to_value(summary()).unwrap();
        v.as_object_mut().unwrap().remove("late_commands");
        std::fs::write(&p, v.to_string()).unwrap();
        let e = read_json::<PlantSummary>(&p).unwrap_err();
        let _ = std::fs::remove_file(&p);
        assert!(matches!(e, RecordError::Json { .. }), "{e:?}");
        assert!(e.to_string().contains("late_commands"), "{e}");
    }

    #[test]
    fn gain_sources_are_tagged_by_kind() {
        let f = GainSourceRecord::from(&GainSource::File(PathBuf::from("out/gains.json")));
        let c = GainSourceRecord::from(&GainSource::Compiled("paper"));
        assert_eq!(
            serde_json::to_string(&f).unwrap(),
            r#"{"kind":"file","path":"out/gains.json"}"#
        );
        assert_eq!(
            serde_json::to_string(&c).unwrap(),
            r#"{"kind":"compiled","table":"paper"}"#
        );
        let back: GainSourceRecord =
            serde_json::from_str(r#"{"kind":"compiled","table":"paper"}"#).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn each_status_and_source_has_its_own_counter() {
        let mut st = StatusCounts::default();
        for s in [GripStatus::Held, GripStatus::Held, GripStatus::Pulling] {
            st.count(s);
        }
        assert_eq!((st.held, st.slip_risk, st.pulling), (2, 0, 1));
        let mut k = KSourceCounts::default();
        k.count(KSource::BestEffort);
        k.count(KSource::Infeasible);
        assert_eq!(
            k,
            KSourceCounts {
                best_effort: 1,
                infeasible: 1,
                ..KSourceCounts::default()
            }
        );
    }
}
