//! `grasp-design lqr`: one LQR design request as JSON on stdin, one JSON line on stdout.
//!
//! Input, one JSON object (unknown fields are refused; `n` and `discrete` are optional):
//!
//! ```json
//! {"a":[[0,1],[0,0]],"b":[[0],[1]],"q":[[1,0],[0,1]],"r":[[1]],"n":[[0],[0]],"discrete":false}
//! ```
//!
//! Matrices are arrays of rows. On success the tool writes exactly one line
//! `{"k":[[..]],"s":[[..]],"poles":[[re,im],..]}` and exits 0. On invalid input, or when no
//! verified stabilizing solution exists, it writes one line `error: <reason>` on stderr, nothing
//! on stdout, and exits 2. An I/O failure on stdin or stdout exits 1.

use crate::lqr::{self, LqrError, LqrProblem, LqrSolution};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{Read, Write};

/// Exit status on success.
pub const EXIT_OK: i32 = 0;
/// Exit status when reading stdin or writing stdout failed.
pub const EXIT_IO: i32 = 1;
/// Exit status for invalid input or no stabilizing solution.
pub const EXIT_INVALID: i32 = 2;

/// The request, as read from stdin.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrRequest {
    /// State matrix, rows.
    pub a: Vec<Vec<f64>>,
    /// Input matrix, rows.
    pub b: Vec<Vec<f64>>,
    /// State weight, rows.
    pub q: Vec<Vec<f64>>,
    /// Input weight, rows.
    pub r: Vec<Vec<f64>>,
    /// Optional cross weight, rows (`null` is the same as absent).
    #[serde(default)]
    pub n: Option<Vec<Vec<f64>>>,
    /// Discrete time (DARE) if true; default false (CARE).
    #[serde(default)]
    pub discrete: bool,
}

/// The answer written to stdout: keys `k`, `s`, `poles` in that order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LqrResponse {
    /// Gain rows (`u = -K x`).
    pub k: Vec<Vec<f64>>,
    /// Riccati solution rows.
    pub s: Vec<Vec<f64>>,
    /// Closed-loop poles as `[re, im]` pairs.
    pub poles: Vec<[f64; 2]>,
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum CliError {
    /// The input is not one well-formed JSON object of the expected fields.
    Json(String),
    /// A matrix has rows of different lengths.
    Ragged {
        /// Which matrix.
        matrix: &'static str,
        /// The first row (from 0) whose length differs from row 0.
        row: usize,
        /// Its length.
        len: usize,
        /// The length of row 0.
        expected: usize,
    },
    /// The LQR design refused the data (see [`LqrError`]).
    Lqr(LqrError),
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Json(msg) => write!(f, "input: {msg}"),
            Self::Ragged {
                matrix,
                row,
                len,
                expected,
            } => write!(
                f,
                "{matrix}: ragged rows: row {row} has {len} entries, row 0 has {expected}"
            ),
            Self::Lqr(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CliError {}

impl From<LqrError> for CliError {
    fn from(e: LqrError) -> Self {
        Self::Lqr(e)
    }
}

/// Rows to a matrix; an empty list of rows (or empty rows) gives a matrix with a zero dimension,
/// which the LQR checks refuse by name.
fn to_matrix(matrix: &'static str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, CliError> {
    let ncols = rows.first().map_or(0, Vec::len);
    for (row, r) in rows.iter().enumerate() {
        if r.len() != ncols {
            return Err(CliError::Ragged {
                matrix,
                row,
                len: r.len(),
                expected: ncols,
            });
        }
    }
    Ok(DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

impl LqrRequest {
    /// Parse exactly one JSON object (surrounding whitespace allowed, nothing else).
    pub fn parse(input: &[u8]) -> Result<Self, CliError> {
        let mut de = serde_json::Deserializer::from_slice(input);
        let req = Self::deserialize(&mut de).map_err(|e| CliError::Json(e.to_string()))?;
        de.end()
            .map_err(|e| CliError::Json(format!("trailing characters after the object: {e}")))?;
        Ok(req)
    }

    /// The design problem, after checking that every matrix is rectangular.
    pub fn to_problem(&self) -> Result<LqrProblem, CliError> {
        Ok(LqrProblem {
            a: to_matrix("a", &self.a)?,
            b: to_matrix("b", &self.b)?,
            q: to_matrix("q", &self.q)?,
            r: to_matrix("r", &self.r)?,
            n: match &self.n {
                Some(n) => Some(to_matrix("n", n)?),
                None => None,
            },
            discrete: self.discrete,
        })
    }
}

impl From<&LqrSolution> for LqrResponse {
    fn from(s: &LqrSolution) -> Self {
        Self {
            k: to_rows(&s.k),
            s: to_rows(&s.s),
            poles: s.poles.iter().map(|z| [z.re, z.im]).collect(),
        }
    }
}

/// The whole command without I/O: request bytes to the output line (without newline).
pub fn respond(input: &[u8]) -> Result<String, CliError> {
    let req = LqrRequest::parse(input)?;
    let problem = req.to_problem()?;
    let sol = lqr::solve(&problem)?;
    serde_json::to_string(&LqrResponse::from(&sol)).map_err(|e| CliError::Json(e.to_string()))
}

/// Make a message one line (serde_json messages are, but be sure).
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Run `grasp-design lqr`: read all of `input`, write the answer line to `out` or the reason to
/// `err`, and return the exit status ([`EXIT_OK`], [`EXIT_INVALID`] or [`EXIT_IO`]).
pub fn run<R, W, E>(input: &mut R, out: &mut W, err: &mut E) -> i32
where
    R: Read + ?Sized,
    W: Write + ?Sized,
    E: Write + ?Sized,
{
    let mut buf = Vec::new();
    if let Err(e) = input.read_to_end(&mut buf) {
        // Nothing useful can be done if stderr fails too.
        let _ = writeln!(err, "error: reading stdin: {}", one_line(&e.to_string()));
        return EXIT_IO;
    }
    match respond(&buf) {
        Ok(line) => {
            let written = writeln!(out, "{line}").and_then(|()| out.flush());
            match written {
                Ok(()) => EXIT_OK,
                Err(e) => {
                    let _ = writeln!(err, "error: writing stdout: {}", one_line(&e.to_string()));
                    EXIT_IO
                }
            }
        }
        Err(e) => {
            let _ = writeln!(err, "error: {}", one_line(&e.to_string()));
            EXIT_INVALID
        }
    }
}
