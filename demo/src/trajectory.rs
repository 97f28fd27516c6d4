//! The figures of a run, computed from plant-sim's trajectory (read with
//! [`grasp_records::read_trajectory`]).

use grasp_records::TrajectoryRow;

/// `grasp_core::policy::GripStatus::Pulling as u8`.
const PULLING: u8 = grasp_core::policy::GripStatus::Pulling as u8;

/// Settling time: the first time after which x and y stay within 2% of their step
/// (|target - initial|; 1 mm where the step is zero) to the end of the run. `None` when the run
/// ends outside the band.
pub fn settling_time_s(rows: &[TrajectoryRow], initial: [f64; 6], target: [f64; 6]) -> Option<f64> {
    let tol = |i: usize| {
        (0.02 * (target[i] - initial[i]).abs()).max(if target[i] == initial[i] {
            1e-3
        } else {
            0.0
        })
    };
    let inside = |r: &TrajectoryRow| {
        let s = r.state();
        [0usize, 2]
            .iter()
            .all(|&i| (s[i] - target[i]).abs() <= tol(i))
    };
    let last_out = rows.iter().rposition(|r| !inside(r));
    match last_out {
        None => rows.first().map(|r| r.t_s),
        Some(i) if i + 1 < rows.len() => rows.get(i + 1).map(|r| r.t_s),
        Some(_) => None,
    }
}

/// The largest friction angle commanded over the run, every finger, degrees (non-finite
/// values, which the controller never sends, are skipped).
pub fn max_friction_angle_deg(rows: &[TrajectoryRow]) -> f64 {
    rows.iter()
        .flat_map(|r| r.fingers().map(|f| f.theta_deg))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

/// The largest friction angle commanded over the run for each finger, degrees (as
/// [`max_friction_angle_deg`]; as many as the first row has fingers).
pub fn max_friction_angles_deg(rows: &[TrajectoryRow]) -> Vec<f64> {
    let n = rows.first().map_or(0, TrajectoryRow::n_fingers);
    (0..n)
        .map(|i| {
            rows.iter()
                .filter_map(|r| r.finger(i).map(|f| f.theta_deg))
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max)
        })
        .collect()
}

/// The friction angle of each finger in a row, degrees.
pub fn friction_angles_deg(row: &TrajectoryRow) -> Vec<f64> {
    row.fingers().map(|f| f.theta_deg).collect()
}

/// Periods in which the command would make a finger pull (grip status pulling).
pub fn pulling_periods(rows: &[TrajectoryRow]) -> u64 {
    rows.iter().filter(|r| r.grip_status == PULLING).count() as u64
}
