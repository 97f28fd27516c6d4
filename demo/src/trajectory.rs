//! Reading plant-sim's trajectory.csv and computing the figures of a run.

use std::collections::HashMap;
use std::path::Path;

use crate::plot::TrajRow;

/// One row with the extra columns the summary needs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Record {
    /// What the plots draw.
    pub row: TrajRow,
    /// Grip status code (0 held, 1 slip risk, 2 pulling).
    pub grip_status: u8,
    /// The command for this period was late.
    pub late: bool,
}

/// Why a trajectory file could not be read.
#[derive(Debug)]
pub struct ReadError(pub String);

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReadError {}

/// Reads a trajectory.csv written by plant-sim.
pub fn read(path: &Path) -> Result<Vec<Record>, ReadError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| ReadError(format!("{}: {e}", path.display())))?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| ReadError(format!("{}: empty file", path.display())))?;
    let col: HashMap<&str, usize> = header.split(',').enumerate().map(|(i, h)| (h, i)).collect();
    let idx = |name: &str| {
        col.get(name)
            .copied()
            .ok_or_else(|| ReadError(format!("{}: no column '{name}'", path.display())))
    };
    let names_state = ["x_m", "vx_m_s", "y_m", "vy_m_s", "phi_rad", "omega_rad_s"];
    let names_f = ["f1x_n", "f1y_n", "f2x_n", "f2y_n"];
    let names_fe = ["fe1x_n", "fe1y_n", "fe2x_n", "fe2y_n"];
    let i_t = idx("t_s")?;
    let i_state: Vec<usize> = names_state
        .iter()
        .map(|n| idx(n))
        .collect::<Result<_, _>>()?;
    let i_f: Vec<usize> = names_f.iter().map(|n| idx(n)).collect::<Result<_, _>>()?;
    let i_fe: Vec<usize> = names_fe.iter().map(|n| idx(n)).collect::<Result<_, _>>()?;
    let i_k = idx("k_n")?;
    let i_tb = [idx("theta1_before_deg")?, idx("theta2_before_deg")?];
    let i_th = [idx("theta1_deg")?, idx("theta2_deg")?];
    let i_touch = [idx("touching1")?, idx("touching2")?];
    let i_slip = [idx("slipping1")?, idx("slipping2")?];
    let i_status = idx("grip_status")?;
    let i_late = idx("late")?;
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> Result<f64, ReadError> {
            cells
                .get(i)
                .and_then(|c| c.parse::<f64>().ok())
                .ok_or_else(|| ReadError(format!("{}: line {}: column {i}", path.display(), n + 2)))
        };
        let mut r = Record::default();
        r.row.t_s = num(i_t)?;
        for (d, &i) in r.row.state.iter_mut().zip(&i_state) {
            *d = num(i)?;
        }
        for (d, &i) in r.row.forces_n.iter_mut().zip(&i_f) {
            *d = num(i)?;
        }
        for (d, &i) in r.row.equilibrating_n.iter_mut().zip(&i_fe) {
            *d = num(i)?;
        }
        r.row.k_n = num(i_k)?;
        for j in 0..2 {
            r.row.theta_before_deg[j] = num(i_tb[j])?;
            r.row.theta_deg[j] = num(i_th[j])?;
            r.row.touching[j] = num(i_touch[j])? != 0.0;
            r.row.slipping[j] = num(i_slip[j])? != 0.0;
        }
        r.grip_status = num(i_status)? as u8;
        r.late = num(i_late)? != 0.0;
        out.push(r);
    }
    Ok(out)
}

/// Settling time: the first time after which x and y stay within 2% of their step
/// (|target - initial|; 1 mm where the step is zero) to the end of the run. `None` when the run
/// ends outside the band.
pub fn settling_time_s(rows: &[Record], initial: [f64; 6], target: [f64; 6]) -> Option<f64> {
    let tol = |i: usize| {
        (0.02 * (target[i] - initial[i]).abs()).max(if target[i] == initial[i] {
            1e-3
        } else {
            0.0
        })
    };
    let inside = |r: &Record| {
        [0usize, 2]
            .iter()
            .all(|&i| (r.row.state[i] - target[i]).abs() <= tol(i))
    };
    let last_out = rows.iter().rposition(|r| !inside(r));
    match last_out {
        None => rows.first().map(|r| r.row.t_s),
        Some(i) if i + 1 < rows.len() => rows.get(i + 1).map(|r| r.row.t_s),
        Some(_) => None,
    }
}

/// The largest friction angle commanded over the run, degrees.
pub fn max_friction_angle_deg(rows: &[Record]) -> f64 {
    rows.iter()
        .flat_map(|r| r.row.theta_deg)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

/// Periods in which the command would make a finger pull (angle of 90 degrees or more).
pub fn pulling_periods(rows: &[Record]) -> usize {
    rows.iter().filter(|r| r.grip_status == 2).count()
}
