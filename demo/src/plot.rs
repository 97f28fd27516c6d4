//! The figures of the main job, after Fig. 5-10 of the paper.
//!
//! [`write_figures`] draws six figures, each as a PNG and an SVG of
//! [`FIGURE_SIZE`] pixels, from two runs of the same scenario: one with contact optimization
//! (the internal force `k` chosen by the grip policy) and one with the LQR alone (`k = 0`, so
//! there the friction angles are the angles before optimization):
//!
//! | file stem | content |
//! | --- | --- |
//! | `fig5_states` | x, y, phi (top) and their rates (bottom); dashed: LQR alone |
//! | `fig6_equilibrating_forces` | fingertip forces without internal force |
//! | `fig7_total_forces` | fingertip forces with internal force (the command) |
//! | `fig8_internal_force` | the internal-force components, command minus equilibrating part |
//! | `fig9_friction_angles` | every finger's friction angle (theta1, theta2, ...) with the LQR alone and with optimization, the 90 degree line, shaded where a contact was lost |
//! | `fig10_k` | the internal-force scalar k (more than two fingers: the norm of the internal forces) |
//!
//! The force figures have two components per finger (f1x, f1y, ..., as many fingers as the run
//! has); a two-finger run draws exactly the paper's four.
//!
//! Text is rendered with plotters' pure-Rust `ab_glyph` font backend from a TrueType file read at
//! run time: [`DEFAULT_FONT_PATH`] (Debian package `fonts-dejavu-core`), or the file named by the
//! environment variable [`FONT_ENV`]. No system library (fontconfig, freetype) is needed. A
//! missing font file is [`PlotError::FontMissing`].

use grasp_records::{FingerRow, TrajectoryRow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

/// Font used when [`FONT_ENV`] is not set: DejaVu Sans from the Debian package
/// `fonts-dejavu-core`.
pub const DEFAULT_FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Environment variable naming a TrueType font file to use instead of [`DEFAULT_FONT_PATH`].
pub const FONT_ENV: &str = "GRASP_PLOT_FONT";

/// Size of every figure, pixels (width, height).
pub const FIGURE_SIZE: (u32, u32) = (1000, 700);

/// The family name under which the font is registered with plotters; plotters' own defaults
/// (legend, mesh labels) use it too.
const FAMILY: &str = "sans-serif";

/// Errors of [`write_figures`].
#[derive(Debug)]
#[non_exhaustive]
pub enum PlotError {
    /// The font file could not be read (not installed?).
    FontMissing {
        /// The path that was tried.
        path: PathBuf,
        /// Why reading it failed.
        source: std::io::Error,
    },
    /// The font file was read but is not a font that `ab_glyph` can parse.
    FontInvalid {
        /// The path of the file.
        path: PathBuf,
    },
    /// The run with contact optimization has no rows: there is nothing to draw.
    EmptyTrajectory,
    /// The output folder could not be created.
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// Why creating it failed.
        source: std::io::Error,
    },
    /// plotters failed to draw or write a figure.
    Draw {
        /// The file being written.
        path: PathBuf,
        /// plotters' error, as text (its error types differ per backend).
        message: String,
    },
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::FontMissing { path, source } => write!(
                f,
                "cannot read font file {}: {source} (install the Debian package \
                 fonts-dejavu-core, or set {FONT_ENV} to a TrueType font file)",
                path.display()
            ),
            Self::FontInvalid { path } => {
                write!(f, "{} is not a usable TrueType font", path.display())
            }
            Self::EmptyTrajectory => write!(f, "the optimized trajectory has no rows"),
            Self::CreateDir { path, source } => {
                write!(f, "cannot create folder {}: {source}", path.display())
            }
            Self::Draw { path, message } => {
                write!(f, "cannot draw {}: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::FontMissing { source, .. } | Self::CreateDir { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The font file [`write_figures`] uses: the value of [`FONT_ENV`] if set and not empty, else
/// [`DEFAULT_FONT_PATH`].
#[must_use]
pub fn font_path() -> PathBuf {
    match std::env::var_os(FONT_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(DEFAULT_FONT_PATH),
    }
}

/// The font file registered last, so that a second call with the same file reads nothing.
static REGISTERED_FONT: Mutex<Option<PathBuf>> = Mutex::new(None);

/// Reads the TrueType file at `path` and registers it with plotters as the `sans-serif`
/// family. Registering the same file again does nothing; each new file is read once and kept
/// for the life of the process (plotters needs `'static` font data).
///
/// # Errors
/// [`PlotError::FontMissing`] if the file cannot be read, [`PlotError::FontInvalid`] if it is
/// not a font.
pub fn use_font_file(path: &Path) -> Result<(), PlotError> {
    let mut registered = REGISTERED_FONT
        .lock()
        .unwrap_or_else(PoisonError::into_inner);
    if registered.as_deref() == Some(path) {
        return Ok(());
    }
    let bytes = std::fs::read(path).map_err(|source| PlotError::FontMissing {
        path: path.to_path_buf(),
        source,
    })?;
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    register_font(FAMILY, FontStyle::Normal, bytes).map_err(|_| PlotError::FontInvalid {
        path: path.to_path_buf(),
    })?;
    *registered = Some(path.to_path_buf());
    Ok(())
}

/// Writes the six figures (Fig. 5-10 of the paper) as PNG and SVG into `dir` (created if
/// needed), with the font from [`font_path`]. `title` heads every figure (e.g. the scenario
/// name). `unoptimized` may be empty; its series are then left out, and Fig. 9 takes the
/// angles without optimization from `optimized`'s `theta_before_deg`.
///
/// Returns the paths written, PNG then SVG for each figure in order.
///
/// # Errors
/// [`PlotError`]: font missing or invalid, `optimized` empty, folder not creatable, or a
/// drawing/writing failure.
pub fn write_figures(
    dir: &Path,
    optimized: &[TrajectoryRow],
    unoptimized: &[TrajectoryRow],
    title: &str,
) -> Result<Vec<PathBuf>, PlotError> {
    write_figures_with_font(dir, optimized, unoptimized, title, &font_path())
}

/// [`write_figures`] with an explicit font file.
///
/// # Errors
/// As [`write_figures`].
pub fn write_figures_with_font(
    dir: &Path,
    optimized: &[TrajectoryRow],
    unoptimized: &[TrajectoryRow],
    title: &str,
    font: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    use_font_file(font)?;
    if optimized.is_empty() {
        return Err(PlotError::EmptyTrajectory);
    }
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;

    let x_range = time_range(optimized, unoptimized);
    let figures = [
        fig5_states(optimized, unoptimized, title),
        fig6_equilibrating(optimized, title),
        fig7_total(optimized, title),
        fig8_internal(optimized, title),
        fig9_angles(optimized, unoptimized, title),
        fig10_k(optimized, title),
    ];

    let mut written = Vec::with_capacity(2 * figures.len());
    for fig in &figures {
        let png = dir.join(format!("{}.png", fig.stem));
        {
            let root = BitMapBackend::new(&png, FIGURE_SIZE).into_drawing_area();
            draw_figure(&root, fig, &x_range).map_err(|e| PlotError::Draw {
                path: png.clone(),
                message: e.to_string(),
            })?;
        }
        written.push(png);

        let svg = dir.join(format!("{}.svg", fig.stem));
        {
            let root = SVGBackend::new(&svg, FIGURE_SIZE).into_drawing_area();
            draw_figure(&root, fig, &x_range).map_err(|e| PlotError::Draw {
                path: svg.clone(),
                message: e.to_string(),
            })?;
        }
        written.push(svg);
    }
    Ok(written)
}

/// Writes one figure, `STEM.png` and `STEM.svg` in `dir`, with two runs of the same scenario
/// drawn over each other: positions, friction angles and k, run `a` solid, run `b` dashed
/// (e.g. the host f64 controller and the firmware's f32 one). Returns the two paths.
///
/// # Errors
/// As [`write_figures`].
pub fn write_comparison(
    dir: &Path,
    stem: &'static str,
    a: (&[TrajectoryRow], &str),
    b: (&[TrajectoryRow], &str),
    title: &str,
) -> Result<Vec<PathBuf>, PlotError> {
    use_font_file(&font_path())?;
    if a.0.is_empty() || b.0.is_empty() {
        return Err(PlotError::EmptyTrajectory);
    }
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut pos = panel("object position", "position [m], angle [rad]");
    let mut ang = panel("friction angles", "angle [deg]");
    let mut k = panel("internal-force scalar", "k [N]");
    for ((rows, who), pattern) in [(a, Pattern::Solid), (b, Pattern::Dashed)] {
        for (j, name, color) in [(0, "x", BLUE), (2, "y", ORANGE), (4, "φ", GREEN_)] {
            pos.series.push(series(
                rows,
                &format!("{name}, {who}"),
                color,
                pattern,
                |r| r.state()[j],
            ));
        }
        ang.series
            .push(series(rows, &format!("θ1, {who}"), RED_, pattern, |r| {
                r.theta1_deg
            }));
        ang.series
            .push(series(rows, &format!("θ2, {who}"), PURPLE, pattern, |r| {
                r.theta2_deg
            }));
        k.series
            .push(series(rows, &format!("k, {who}"), BROWN, pattern, |r| {
                r.k_n
            }));
    }
    for p in [&mut pos, &mut ang, &mut k] {
        p.headroom = 0.6;
        thin_dashes(p);
    }
    let fig = Figure {
        stem,
        title: title.to_owned(),
        panels: vec![pos, ang, k],
    };
    let x_range = time_range(a.0, b.0);
    let size = (FIGURE_SIZE.0, FIGURE_SIZE.1 * 3 / 2);
    let png = dir.join(format!("{stem}.png"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_figure(&root, &fig, &x_range).map_err(|e| PlotError::Draw {
            path: png.clone(),
            message: e.to_string(),
        })?;
    }
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_figure(&root, &fig, &x_range).map_err(|e| PlotError::Draw {
            path: svg.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(vec![png, svg])
}

/// The dashed series of a comparison panel drawn thinner, so the solid one shows under it.
fn thin_dashes(p: &mut Panel) {
    for s in &mut p.series {
        if s.pattern == Pattern::Dashed {
            s.width = 1;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Figure descriptions: plain data, drawn by one generic routine for both backends.

/// Colours (the "tab10" palette), line widths and dash pattern.
const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREEN_: RGBColor = RGBColor(44, 160, 44);
const RED_: RGBColor = RGBColor(214, 39, 40);
const PURPLE: RGBColor = RGBColor(148, 103, 189);
const BROWN: RGBColor = RGBColor(140, 86, 75);
const GREY: RGBColor = RGBColor(110, 110, 110);
const PINK: RGBColor = RGBColor(227, 119, 194);
const OLIVE: RGBColor = RGBColor(188, 189, 34);
const CYAN: RGBColor = RGBColor(23, 190, 207);
const NAVY: RGBColor = RGBColor(20, 40, 120);
const TEAL: RGBColor = RGBColor(0, 128, 128);
const WIDTH: u32 = 2;
const DASH: u32 = 9;
const GAP: u32 = 6;

/// Line pattern of a series.
#[derive(Clone, Copy, PartialEq)]
enum Pattern {
    Solid,
    Dashed,
}

/// One line: its legend text, look and points (non-finite values break the line).
struct Series {
    label: String,
    color: RGBColor,
    width: u32,
    pattern: Pattern,
    points: Vec<(f64, f64)>,
}

/// A horizontal reference line.
struct HLine {
    y: f64,
    label: Option<String>,
    color: RGBColor,
    pattern: Pattern,
}

/// Shaded time intervals (e.g. where a contact was lost).
struct Bands {
    label: String,
    color: RGBColor,
    opacity: f64,
    intervals: Vec<(f64, f64)>,
}

/// One chart.
struct Panel {
    caption: String,
    y_label: String,
    series: Vec<Series>,
    hlines: Vec<HLine>,
    bands: Vec<Bands>,
    /// Fixed y range; `None`: from the data.
    y_range: Option<Range<f64>>,
    legend: SeriesLabelPosition,
    /// Fraction of the data span added above the data for the legend.
    headroom: f64,
}

/// One figure: file stem, title, panels stacked vertically.
struct Figure {
    stem: &'static str,
    title: String,
    panels: Vec<Panel>,
}

fn panel(caption: &str, y_label: &str) -> Panel {
    Panel {
        caption: caption.to_owned(),
        y_label: y_label.to_owned(),
        series: Vec::new(),
        hlines: Vec::new(),
        bands: Vec::new(),
        y_range: None,
        legend: SeriesLabelPosition::UpperRight,
        headroom: 0.35,
    }
}

fn series<F: Fn(&TrajectoryRow) -> f64>(
    rows: &[TrajectoryRow],
    label: &str,
    color: RGBColor,
    pattern: Pattern,
    value: F,
) -> Series {
    Series {
        label: label.to_owned(),
        color,
        width: WIDTH,
        pattern,
        points: rows.iter().map(|r| (r.t_s, value(r))).collect(),
    }
}

fn time_range(a: &[TrajectoryRow], b: &[TrajectoryRow]) -> Range<f64> {
    let (lo, hi) = a
        .iter()
        .chain(b.iter())
        .map(|r| r.t_s)
        .filter(|t| t.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        0.0..1.0
    } else if hi > lo {
        lo..hi
    } else {
        lo..lo + 1.0
    }
}

/// Intervals of time in which `lost(row)` holds; a row covers the time up to the next row.
fn lost_intervals<F: Fn(&TrajectoryRow) -> bool>(
    rows: &[TrajectoryRow],
    lost: F,
) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        if !lost(row) || !row.t_s.is_finite() {
            continue;
        }
        let end = match rows.get(i + 1) {
            Some(next) if next.t_s.is_finite() => next.t_s,
            _ => match i.checked_sub(1).and_then(|j| rows.get(j)) {
                Some(prev) if prev.t_s.is_finite() => row.t_s + (row.t_s - prev.t_s),
                _ => row.t_s,
            },
        };
        match out.last_mut() {
            Some(last) if (last.1 - row.t_s).abs() <= f64::EPSILON * row.t_s.abs().max(1.0) => {
                last.1 = end;
            }
            _ => out.push((row.t_s, end)),
        }
    }
    out
}

/// One colour per force component, f1x, f1y, f2x, f2y, ..., f6y (tab10, then two more).
const FORCE_COLORS: [RGBColor; 12] = [
    BLUE, ORANGE, GREEN_, RED_, PURPLE, BROWN, PINK, OLIVE, CYAN, GREY, NAVY, TEAL,
];

/// Odd fingers (1, 3, 5) solid, even ones dashed: the y components of two fingers often
/// coincide.
fn finger_pattern(finger: usize) -> Pattern {
    if finger.is_multiple_of(2) {
        Pattern::Solid
    } else {
        Pattern::Dashed
    }
}

/// The number of fingers of a run (its first row's), 2 for an empty one.
fn fingers_of(rows: &[TrajectoryRow]) -> usize {
    rows.first().map_or(2, TrajectoryRow::n_fingers)
}

/// Finger `i`'s columns of a row, NaN (a gap in the line) where the row has no such finger.
fn finger_value(r: &TrajectoryRow, i: usize, value: impl Fn(&FingerRow) -> f64) -> f64 {
    r.finger(i).as_ref().map_or(f64::NAN, value)
}

/// A force panel: component `c` (`2 i + j`, finger `i`, axis `j`) of every finger.
fn force_panel<F: Fn(&TrajectoryRow, usize) -> f64>(
    rows: &[TrajectoryRow],
    caption: &str,
    y_label: &str,
    value: F,
) -> Panel {
    let mut p = panel(caption, y_label);
    for c in 0..2 * fingers_of(rows) {
        let label = format!("f{}{} [N]", c / 2 + 1, if c % 2 == 0 { "x" } else { "y" });
        let color = FORCE_COLORS.get(c).copied().unwrap_or(GREY);
        p.series
            .push(series(rows, &label, color, finger_pattern(c / 2), |r| {
                value(r, c)
            }));
    }
    p.hlines.push(HLine {
        y: 0.0,
        label: None,
        color: GREY,
        pattern: Pattern::Solid,
    });
    p
}

fn fig5_states(opt: &[TrajectoryRow], unopt: &[TrajectoryRow], title: &str) -> Figure {
    let mut top = panel("positions", "position [m], angle [rad]");
    let mut bottom = panel("velocities", "velocity [m/s], rate [rad/s]");
    let pos = [
        (0, "x [m]", BLUE),
        (2, "y [m]", ORANGE),
        (4, "φ [rad]", GREEN_),
    ];
    let vel = [
        (1, "vx [m/s]", BLUE),
        (3, "vy [m/s]", ORANGE),
        (5, "ω [rad/s]", GREEN_),
    ];
    for (p, list) in [(&mut top, pos), (&mut bottom, vel)] {
        for (j, label, color) in list {
            p.series
                .push(series(opt, label, color, Pattern::Solid, |r| r.state()[j]));
        }
        if !unopt.is_empty() {
            for (j, label, color) in list {
                let name = label.split(' ').next().unwrap_or(label);
                let mut s = series(
                    unopt,
                    &format!("{name}, LQR alone"),
                    color,
                    Pattern::Dashed,
                    |r| r.state()[j],
                );
                s.width = 1;
                p.series.push(s);
            }
        }
        p.headroom = 0.5;
        p.legend = SeriesLabelPosition::UpperRight;
    }
    Figure {
        stem: "fig5_states",
        title: format!("{title} · Fig. 5: object states"),
        panels: vec![top, bottom],
    }
}

fn fig6_equilibrating(opt: &[TrajectoryRow], title: &str) -> Figure {
    Figure {
        stem: "fig6_equilibrating_forces",
        title: format!("{title} · Fig. 6: fingertip forces without internal force"),
        panels: vec![force_panel(
            opt,
            "equilibrating part of the command (base frame)",
            "fingertip force [N]",
            |r, c| finger_value(r, c / 2, |f| f.equilibrating_n[c % 2]),
        )],
    }
}

fn fig7_total(opt: &[TrajectoryRow], title: &str) -> Figure {
    Figure {
        stem: "fig7_total_forces",
        title: format!("{title} · Fig. 7: total fingertip forces with internal force"),
        panels: vec![force_panel(
            opt,
            "commanded fingertip forces (base frame)",
            "fingertip force [N]",
            |r, c| finger_value(r, c / 2, |f| f.force_n[c % 2]),
        )],
    }
}

fn fig8_internal(opt: &[TrajectoryRow], title: &str) -> Figure {
    let caption = if fingers_of(opt) == 2 {
        "internal force: command minus equilibrating part (±k u12)"
    } else {
        "internal forces: command minus equilibrating part"
    };
    Figure {
        stem: "fig8_internal_force",
        title: format!("{title} · Fig. 8: internal force"),
        panels: vec![force_panel(opt, caption, "internal force [N]", |r, c| {
            finger_value(r, c / 2, |f| f.force_n[c % 2] - f.equilibrating_n[c % 2])
        })],
    }
}

/// Reads friction angle `i` of a row.
type AngleOf = fn(&TrajectoryRow, usize) -> f64;

fn fig9_angles(opt: &[TrajectoryRow], unopt: &[TrajectoryRow], title: &str) -> Figure {
    let mut p = panel(
        "friction angle between fingertip force and inward normal",
        "friction angle [deg]",
    );
    p.y_range = Some(0.0..180.0);
    p.headroom = 0.0;
    let before_of: AngleOf = if unopt.is_empty() {
        |r, i| finger_value(r, i, |f| f.theta_before_deg)
    } else {
        |r, i| finger_value(r, i, |f| f.theta_deg)
    };
    let (before_rows, before_note) = if unopt.is_empty() {
        (opt, "before optimization")
    } else {
        (unopt, "LQR alone")
    };
    // Two fingers: blue and red, as the paper's figure; more: further colours.
    let colors = &[BLUE, RED_, GREEN_, ORANGE, PINK, CYAN][..fingers_of(opt).clamp(2, 6)];
    for (i, &color) in colors.iter().enumerate() {
        p.series.push(series(
            before_rows,
            &format!("θ{}, {before_note}", i + 1),
            color,
            Pattern::Dashed,
            |r| before_of(r, i),
        ));
    }
    for (i, &color) in colors.iter().enumerate() {
        let mut s = series(
            opt,
            &format!("θ{}, with contact optimization", i + 1),
            color,
            Pattern::Solid,
            |r| finger_value(r, i, |f| f.theta_deg),
        );
        // θ1 wider, so that equal angles still show both lines.
        s.width = if i == 0 { 4 } else { 2 };
        p.series.push(s);
    }
    p.hlines.push(HLine {
        y: 90.0,
        label: Some("90°: the finger would pull".to_owned()),
        color: RGBColor(0, 0, 0),
        pattern: Pattern::Dashed,
    });
    let optimized_colors = [PURPLE, BROWN, OLIVE, NAVY, TEAL, GREY];
    for (i, (&color, &opt_color)) in colors.iter().zip(optimized_colors.iter()).enumerate() {
        if !unopt.is_empty() {
            p.bands.push(Bands {
                label: format!("contact {} lost, LQR alone", i + 1),
                color,
                opacity: 0.15,
                intervals: lost_intervals(unopt, |r| r.finger(i).is_some_and(|f| !f.touching)),
            });
        }
        p.bands.push(Bands {
            label: format!("contact {} lost, optimized", i + 1),
            color: opt_color,
            opacity: 0.3,
            intervals: lost_intervals(opt, |r| r.finger(i).is_some_and(|f| !f.touching)),
        });
    }
    Figure {
        stem: "fig9_friction_angles",
        title: format!("{title} · Fig. 9: friction angles without and with contact optimization"),
        panels: vec![p],
    }
}

fn fig10_k(opt: &[TrajectoryRow], title: &str) -> Figure {
    let caption = if fingers_of(opt) == 2 {
        "internal-force scalar (P1 = Fe1 + k u12, P2 = Fe2 − k u12; k < 0 squeezes)"
    } else {
        "size of the internal forces, k = |P − Fe| over all fingers"
    };
    let mut p = panel(caption, "k [N]");
    p.series
        .push(series(opt, "k [N]", BLUE, Pattern::Solid, |r| r.k_n));
    p.hlines.push(HLine {
        y: 0.0,
        label: None,
        color: GREY,
        pattern: Pattern::Solid,
    });
    p.headroom = 0.2;
    Figure {
        stem: "fig10_k",
        title: format!("{title} · Fig. 10: scalar parameter k"),
        panels: vec![p],
    }
}

// ---------------------------------------------------------------------------------------------
// Drawing.

/// Splits points into runs of finite values.
fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn y_range_of(p: &Panel) -> Range<f64> {
    if let Some(r) = &p.y_range {
        return r.clone();
    }
    let values = p
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|&(_, y)| y))
        .chain(p.hlines.iter().map(|h| h.y))
        .filter(|y| y.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return -1.0..1.0;
    }
    let span = if hi > lo {
        hi - lo
    } else {
        (hi.abs() * 0.1).max(1e-3)
    };
    (lo - 0.05 * span)..(hi + (0.05 + p.headroom) * span)
}

fn style(color: RGBColor, width: u32) -> ShapeStyle {
    ShapeStyle {
        color: color.to_rgba(),
        filled: false,
        stroke_width: width,
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    x_range: &Range<f64>,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = root.titled(&fig.title, (FAMILY, 26).into_font())?;
    let areas = body.split_evenly((fig.panels.len().max(1), 1));
    for (area, p) in areas.iter().zip(fig.panels.iter()) {
        draw_panel(area, p, x_range, fig.panels.len() > 1)?;
    }
    root.present()?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    x_range: &Range<f64>,
    compact: bool,
) -> DrawResult<DB> {
    let y_range = y_range_of(p);
    let (label_size, legend_size) = if compact { (15, 14) } else { (17, 16) };
    // As many decimals as the tick step needs (about eight ticks over the range).
    let step = (y_range.end - y_range.start) / 8.0;
    let decimals = if step.is_finite() && step > 0.0 {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        2
    };
    let half_unit = 0.5 * 10f64.powi(-(decimals as i32));
    let y_fmt = move |v: &f64| {
        // No "-0.00" for a tick that rounds to zero.
        let v = if v.abs() < half_unit { 0.0 } else { *v };
        format!("{v:.decimals$}")
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, (FAMILY, if compact { 18 } else { 20 }))
        .margin(14)
        .x_label_area_size(if compact { 48 } else { 54 })
        .y_label_area_size(86)
        .build_cartesian_2d(x_range.clone(), y_range.clone())?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(p.y_label.as_str())
        .axis_desc_style((FAMILY, 19))
        .label_style((FAMILY, label_size))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(242, 242, 242))
        .max_light_lines(4)
        .x_labels(10)
        .y_labels(8)
        .y_label_formatter(&y_fmt)
        .draw()?;

    for b in &p.bands {
        if b.intervals.is_empty() {
            continue;
        }
        let fill = b.color.mix(b.opacity).filled();
        let (y0, y1) = (y_range.start, y_range.end);
        chart
            .draw_series(
                b.intervals
                    .iter()
                    .map(move |&(a, e)| Rectangle::new([(a, y0), (e, y1)], fill)),
            )?
            .label(b.label.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 22, y + 7)], fill));
    }

    for h in &p.hlines {
        let st = style(h.color, if h.label.is_some() { 2 } else { 1 });
        let pts = vec![(x_range.start, h.y), (x_range.end, h.y)];
        let anno = match h.pattern {
            Pattern::Solid => chart.draw_series(LineSeries::new(pts, st))?,
            Pattern::Dashed => chart.draw_series(DashedLineSeries::new(pts, DASH, GAP, st))?,
        };
        if let Some(label) = &h.label {
            let (end1, start2) = legend_split(h.pattern);
            anno.label(label.as_str()).legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (end1, 0)], st)
                    + PathElement::new(vec![(start2, 0), (24, 0)], st)
            });
        }
    }

    for s in &p.series {
        let st = style(s.color, s.width);
        let mut segs = segments(&s.points);
        if segs.is_empty() {
            // Still draw (nothing) once, so that the legend lists the series.
            segs.push(Vec::new());
        }
        let mut first = true;
        for seg in &segs {
            let anno = match s.pattern {
                Pattern::Solid => chart.draw_series(LineSeries::new(seg.iter().copied(), st))?,
                Pattern::Dashed => {
                    chart.draw_series(DashedLineSeries::new(seg.iter().copied(), DASH, GAP, st))?
                }
            };
            if first {
                let (end1, start2) = legend_split(s.pattern);
                anno.label(s.label.as_str()).legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (end1, 0)], st)
                        + PathElement::new(vec![(start2, 0), (24, 0)], st)
                });
                first = false;
            }
        }
    }

    chart
        .configure_series_labels()
        .position(p.legend.clone())
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FAMILY, legend_size))
        .margin(10)
        .draw()?;
    Ok(())
}

/// Where the legend's 24 px sample line is split in two strokes: they meet (solid) or leave a
/// gap (dashed).
fn legend_split(pattern: Pattern) -> (i32, i32) {
    match pattern {
        Pattern::Solid => (12, 12),
        Pattern::Dashed => (9, 15),
    }
}
