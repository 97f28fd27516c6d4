//! What the run keeps of each period: the trajectory row, streamed to trajectory.csv as the run
//! goes (so memory does not grow with the run's length, under `mlockall` too), the command
//! latency and, in real time, how late each period began. Histograms have fixed bounds and are
//! allocated before the loop; recording allocates nothing.

use grasp_records::{FingerRow, RecordError, TrajectoryRow, TrajectoryWriter};
use hdrhistogram::{CreationError, Histogram};

use crate::dynamics::{Forces, PerContact, MAX_FINGERS};
use crate::hold::CommandFields;
use crate::pacer::PeriodStart;

/// Largest value the histograms keep, ns (60 s); larger ones are not recorded.
pub const HISTOGRAM_MAX_NS: u64 = 60_000_000_000;

/// One recorded period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Row {
    /// Time at the start of the period, s.
    pub t_s: f64,
    /// True state at the start of the period.
    pub state: [f64; 6],
    /// The command applied over the period (what the controller sent, or the held one).
    pub command: CommandFields,
    /// Number of contacts (fingers) of the run.
    pub n_contacts: usize,
    /// Forces that acted after the contact model, N.
    pub applied_n: Forces,
    /// Contact touching at the end of the period.
    pub touching: PerContact<bool>,
    /// Contact slipped during the period.
    pub slipping: PerContact<bool>,
    /// The command for this period was late (real time) and the previous one was held.
    pub late: bool,
}

impl Row {
    /// The row of trajectory.csv: angles in degrees, flags as booleans.
    pub fn to_record(&self) -> TrajectoryRow {
        let [x_m, vx_m_s, y_m, vy_m_s, phi_rad, omega_rad_s] = self.state;
        let c = &self.command;
        let [f1x_n, f1y_n, f2x_n, f2y_n, ..] = c.forces_n;
        let [fe1x_n, fe1y_n, fe2x_n, fe2y_n, ..] = c.equilibrating_n;
        let [theta1_before_deg, theta2_before_deg, ..] = c.theta_before_rad.map(f64::to_degrees);
        let [theta1_deg, theta2_deg, ..] = c.theta_rad.map(f64::to_degrees);
        let [touching1, touching2, ..] = self.touching;
        let [slipping1, slipping2, ..] = self.slipping;
        let [applied1x_n, applied1y_n, applied2x_n, applied2y_n, ..] = self.applied_n;
        let mut row = TrajectoryRow {
            t_s: self.t_s,
            x_m,
            vx_m_s,
            y_m,
            vy_m_s,
            phi_rad,
            omega_rad_s,
            f1x_n,
            f1y_n,
            f2x_n,
            f2y_n,
            fe1x_n,
            fe1y_n,
            fe2x_n,
            fe2y_n,
            k_n: c.k_n,
            theta1_before_deg,
            theta2_before_deg,
            theta1_deg,
            theta2_deg,
            grip_status: c.grip_status,
            k_source: c.k_source,
            force_limited: c.force_limited != 0,
            touching1,
            touching2,
            slipping1,
            slipping2,
            applied1x_n,
            applied1y_n,
            applied2x_n,
            applied2y_n,
            late: self.late,
            // Fingers 3 to 6: set below (empty columns for the fingers the run does not have).
            ..TrajectoryRow::default()
        };
        for i in 2..self.n_contacts.min(MAX_FINGERS) {
            row.set_finger(i, Some(self.finger(i)));
        }
        row
    }

    /// Finger `i`'s columns (`i < MAX_FINGERS`).
    fn finger(&self, i: usize) -> FingerRow {
        let c = &self.command;
        let pair = |v: &Forces| [v[2 * i], v[2 * i + 1]];
        FingerRow {
            force_n: pair(&c.forces_n),
            equilibrating_n: pair(&c.equilibrating_n),
            theta_before_deg: c.theta_before_rad[i].to_degrees(),
            theta_deg: c.theta_rad[i].to_degrees(),
            touching: self.touching[i],
            slipping: self.slipping[i],
            applied_n: pair(&self.applied_n),
        }
    }
}

/// The figures the recorder kept, at the end of a run.
#[derive(Debug)]
pub struct Recorded {
    /// Sensor sample sent to command received, ns.
    pub latency_ns: Histogram<u64>,
    /// Real time: how late each period began after its deadline, ns.
    pub wakeup_lateness_ns: Histogram<u64>,
    /// Real time: periods that began a whole period or more after their deadline.
    pub deadline_misses: u64,
    /// Rows written to trajectory.csv (`None`: not recorded).
    pub trajectory_rows: Option<u64>,
}

/// Keeps what each period did (see the module documentation).
pub struct Recorder {
    trajectory: Option<TrajectoryWriter>,
    latency_ns: Histogram<u64>,
    wakeup_lateness_ns: Histogram<u64>,
    deadline_misses: u64,
}

fn histogram() -> Result<Histogram<u64>, CreationError> {
    Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, 3)
}

impl Recorder {
    /// A recorder streaming the trajectory to `trajectory` (`None`: no trajectory kept).
    ///
    /// # Errors
    /// The histograms could not be made (not with these fixed bounds).
    pub fn new(trajectory: Option<TrajectoryWriter>) -> Result<Self, CreationError> {
        Ok(Self {
            trajectory,
            latency_ns: histogram()?,
            wakeup_lateness_ns: histogram()?,
            deadline_misses: 0,
        })
    }

    /// A period began (real time).
    pub fn period_start(&mut self, start: PeriodStart) {
        let _ = self.wakeup_lateness_ns.record(start.late_ns.max(1));
        self.deadline_misses += u64::from(start.missed);
    }

    /// The answer to a sample came `ns` after the sample went out.
    pub fn latency(&mut self, ns: u64) {
        let _ = self.latency_ns.record(ns.max(1));
    }

    /// The period is over.
    ///
    /// # Errors
    /// Writing the trajectory failed.
    pub fn period(&mut self, row: &Row) -> Result<(), RecordError> {
        match &mut self.trajectory {
            Some(w) => w.write(&row.to_record()),
            None => Ok(()),
        }
    }

    /// The run is over: the trajectory is flushed to its file.
    ///
    /// # Errors
    /// Writing the trajectory failed.
    pub fn finish(self) -> Result<Recorded, RecordError> {
        let trajectory_rows = match self.trajectory {
            Some(w) => {
                let n = w.rows();
                w.finish()?;
                Some(n)
            }
            None => None,
        };
        Ok(Recorded {
            latency_ns: self.latency_ns,
            wakeup_lateness_ns: self.wakeup_lateness_ns,
            deadline_misses: self.deadline_misses,
            trajectory_rows,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn row() -> Row {
        Row {
            t_s: 0.25,
            state: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            command: CommandFields {
                forces_n: [7.0, 8.0, 9.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                equilibrating_n: [
                    11.0, 12.0, 13.0, 14.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                ],
                k_n: -15.0,
                theta_before_rad: [core::f64::consts::FRAC_PI_2, f64::NAN, 0.0, 0.0, 0.0, 0.0],
                theta_rad: [core::f64::consts::PI, 0.0, 0.0, 0.0, 0.0, 0.0],
                grip_status: 2,
                k_source: 4,
                force_limited: 1,
            },
            n_contacts: 2,
            applied_n: [
                16.0, 17.0, 18.0, 19.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            ],
            touching: [true, false, false, false, false, false],
            slipping: [false, true, false, false, false, false],
            late: true,
        }
    }

    #[test]
    fn a_row_keeps_every_field_in_its_column_with_angles_in_degrees() {
        let r = row().to_record();
        assert_eq!(r.t_s, 0.25);
        assert_eq!(r.state(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(r.forces_n(), [7.0, 8.0, 9.0, 10.0]);
        assert_eq!(r.equilibrating_n(), [11.0, 12.0, 13.0, 14.0]);
        assert_eq!(r.applied_n(), [16.0, 17.0, 18.0, 19.0]);
        assert_eq!(r.k_n, -15.0);
        assert_eq!(r.theta1_before_deg, 90.0);
        assert!(r.theta2_before_deg.is_nan());
        assert_eq!(r.theta_deg(), [180.0, 0.0]);
        assert_eq!((r.grip_status, r.k_source), (2, 4));
        assert!(r.force_limited && r.late);
        assert_eq!(r.touching(), [true, false]);
        assert_eq!(r.slipping(), [false, true]);
    }

    #[test]
    fn a_two_finger_row_leaves_the_columns_of_fingers_three_to_six_empty() {
        let r = row().to_record();
        assert_eq!(r.n_fingers(), 2);
        assert!((2..MAX_FINGERS).all(|i| r.finger(i).is_none()));
        assert_eq!(r.inconsistent_finger(), None);
    }

    #[test]
    fn a_three_finger_row_fills_finger_three_and_leaves_four_to_six_empty() {
        let mut three = row();
        three.n_contacts = 3;
        three.command.forces_n[4..6].copy_from_slice(&[20.0, 21.0]);
        three.command.equilibrating_n[4..6].copy_from_slice(&[22.0, 23.0]);
        three.command.theta_before_rad[2] = core::f64::consts::FRAC_PI_4;
        three.command.theta_rad[2] = -core::f64::consts::FRAC_PI_2;
        three.applied_n[4..6].copy_from_slice(&[24.0, 25.0]);
        three.touching[2] = true;
        three.slipping[2] = true;
        let r = three.to_record();
        assert_eq!(r.n_fingers(), 3);
        assert_eq!(r.inconsistent_finger(), None);
        assert_eq!(
            r.finger(2),
            Some(FingerRow {
                force_n: [20.0, 21.0],
                equilibrating_n: [22.0, 23.0],
                theta_before_deg: 45.0,
                theta_deg: -90.0,
                touching: true,
                slipping: true,
                applied_n: [24.0, 25.0],
            })
        );
        assert!((3..MAX_FINGERS).all(|i| r.finger(i).is_none()));
        // Fingers 1 and 2 keep their columns.
        assert_eq!(r.forces_n(), [7.0, 8.0, 9.0, 10.0]);
        assert_eq!(r.touching(), [true, false]);
    }

    #[test]
    fn a_six_finger_row_fills_every_column_and_reads_back_from_the_file() {
        let mut six = row();
        six.n_contacts = MAX_FINGERS;
        // No NaN, so that the row read back compares equal.
        six.command.theta_before_rad[1] = 0.5;
        for (i, v) in six.applied_n.iter_mut().enumerate() {
            *v = 100.0 + i as f64;
        }
        let p = std::env::temp_dir().join(format!("plant-sim-six-{}.csv", std::process::id()));
        let mut sut = Recorder::new(Some(TrajectoryWriter::create(&p).unwrap())).unwrap();
        sut.period(&six).unwrap();
        sut.finish().unwrap();
        let back = grasp_records::read_trajectory(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].n_fingers(), MAX_FINGERS);
        assert_eq!(back[0].finger(5).unwrap().applied_n, [110.0, 111.0]);
        assert_eq!(back[0], six.to_record());
    }

    #[test]
    fn without_a_trajectory_nothing_is_written_and_no_rows_are_reported() {
        let mut sut = Recorder::new(None).unwrap();
        sut.period(&row()).unwrap();
        assert_eq!(sut.finish().unwrap().trajectory_rows, None);
    }

    #[test]
    fn rows_are_streamed_to_the_file() {
        let p = std::env::temp_dir().join(format!("plant-sim-recorder-{}.csv", std::process::id()));
        let mut sut = Recorder::new(Some(TrajectoryWriter::create(&p).unwrap())).unwrap();
        for _ in 0..3 {
            sut.period(&row()).unwrap();
        }
        let done = sut.finish().unwrap();
        let back = grasp_records::read_trajectory(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(done.trajectory_rows, Some(3));
        assert_eq!(back.len(), 3);
        assert_eq!(back[2].forces_n(), [7.0, 8.0, 9.0, 10.0]);
    }

    #[test]
    fn wake_ups_and_latencies_are_counted_and_misses_kept_apart() {
        let mut sut = Recorder::new(None).unwrap();
        sut.period_start(PeriodStart {
            late_ns: 0,
            missed: false,
        });
        sut.period_start(PeriodStart {
            late_ns: 2_000_000,
            missed: true,
        });
        sut.latency(3_000);
        sut.latency(HISTOGRAM_MAX_NS * 2);
        let done = sut.finish().unwrap();
        assert_eq!(done.deadline_misses, 1);
        assert_eq!(done.wakeup_lateness_ns.len(), 2);
        // A zero lateness is kept as 1 ns (the histogram's lowest value).
        assert_eq!(done.wakeup_lateness_ns.min(), 1);
        // Beyond the bound: not recorded.
        assert_eq!(done.latency_ns.len(), 1);
    }
}
