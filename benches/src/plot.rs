//! The latency distribution plot: one percentile curve per IPC transport and mode, spinning
//! receivers on the left, blocking receivers on the right, latency on a log scale against the
//! percentile on a "nines" scale (90 %, 99 %, 99.9 %, ...).
//!
//! Text is drawn with plotters' pure-Rust `ab_glyph` backend from a TrueType file read at run
//! time: [`DEFAULT_FONT_PATH`] (Debian package `fonts-dejavu-core`) or the file named by
//! [`FONT_ENV`].

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::BenchError;

/// The font used when [`FONT_ENV`] is not set.
pub const DEFAULT_FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
/// Environment variable naming another TrueType font file.
pub const FONT_ENV: &str = "GRASP_PLOT_FONT";
/// Plot size, pixels.
pub const SIZE: (u32, u32) = (1400, 640);

/// One curve: a label and `(nines, latency ns)` points.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Legend text, e.g. `grasp-loop busy-poll`.
    pub label: String,
    /// Whether the receiver spins (left panel) or blocks (right panel).
    pub spinning: bool,
    /// `(nines, ns)`: the quantile `1 - 10^-nines` has latency `ns`.
    pub points: Vec<(f64, f64)>,
}

fn register() -> Result<(), BenchError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    let r = DONE.get_or_init(|| {
        let path = std::env::var_os(FONT_ENV)
            .map_or_else(|| PathBuf::from(DEFAULT_FONT_PATH), PathBuf::from);
        let bytes = std::fs::read(&path).map_err(|e| {
            format!(
                "cannot read font {}: {e} (install the Debian package fonts-dejavu-core or set {FONT_ENV})",
                path.display()
            )
        })?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{} is not a usable TrueType font", path.display()))
    });
    r.clone().map_err(BenchError::Plot)
}

fn nines_label(x: &f64) -> String {
    let pct = 100.0 * (1.0 - 10f64.powf(-x));
    let digits = (x.round() as i32 - 2).max(0) as usize;
    format!("{pct:.digits$}%")
}

/// One colour per transport in both panels (the raw floor with notification a lighter green).
fn color_for(label: &str, i: usize) -> RGBAColor {
    let rgb = |r, g, b| RGBColor(r, g, b).to_rgba();
    if label.starts_with("grasp-loop") {
        rgb(214, 39, 40)
    } else if label.starts_with("iceoryx2-raw") && label.contains("notify") {
        rgb(140, 200, 120)
    } else if label.starts_with("iceoryx2-raw") {
        rgb(30, 130, 50)
    } else if label.starts_with("uds") {
        rgb(31, 119, 180)
    } else if label.starts_with("udp") {
        rgb(255, 127, 14)
    } else {
        Palette99::pick(i).to_rgba()
    }
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[&Curve],
) -> Result<(), BenchError>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| BenchError::Plot(format!("{e:?}"));
    let xmax = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let (ymin, ymax) = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1 / 1000.0))
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(ymin.is_finite() && ymax > 0.0) {
        return Ok(());
    }
    let (ylo, yhi) = ((ymin * 0.7).max(1e-3), ymax * 1.5);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 24))
        .margin(14)
        .margin_right(40)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..xmax, (ylo..yhi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("round trip (µs)")
        .x_labels(xmax.floor() as usize + 1)
        .x_label_formatter(&nines_label)
        .y_label_formatter(&|v| {
            if *v >= 10.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.1}")
            }
        })
        .label_style(("sans-serif", 16))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()
        .map_err(err)?;
    for (i, c) in curves.iter().enumerate() {
        let color = color_for(&c.label, i);
        let style = ShapeStyle::from(&color).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                c.points.iter().map(|&(x, ns)| (x, (ns / 1000.0).max(ylo))),
                style,
            ))
            .map_err(err)?
            .label(c.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &[Curve],
    title: &str,
) -> Result<(), BenchError>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| BenchError::Plot(format!("{e:?}"));
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let (left, right) = root.split_horizontally(SIZE.0 / 2);
    let spin: Vec<&Curve> = curves.iter().filter(|c| c.spinning).collect();
    let block: Vec<&Curve> = curves.iter().filter(|c| !c.spinning).collect();
    panel(&left, "spinning receivers (busy-poll)", &spin)?;
    panel(&right, "blocking receivers (event / blocking recv)", &block)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `<stem>.png` and `<stem>.svg`; returns both paths.
pub fn write_latency_plot(
    stem: &Path,
    curves: &[Curve],
    title: &str,
) -> Result<[PathBuf; 2], BenchError> {
    register()?;
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(
        BitMapBackend::new(&png, SIZE).into_drawing_area(),
        curves,
        title,
    )?;
    draw(
        SVGBackend::new(&svg, SIZE).into_drawing_area(),
        curves,
        title,
    )?;
    Ok([png, svg])
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn nines_are_labelled_as_percentiles() {
        assert_eq!(nines_label(&0.0), "0%");
        assert_eq!(nines_label(&1.0), "90%");
        assert_eq!(nines_label(&2.0), "99%");
        assert_eq!(nines_label(&3.0), "99.9%");
        assert_eq!(nines_label(&4.0), "99.99%");
    }

    #[test]
    fn writes_png_and_svg() {
        if !Path::new(DEFAULT_FONT_PATH).is_file() && std::env::var_os(FONT_ENV).is_none() {
            eprintln!("font missing: skipped");
            return;
        }
        let dir = crate::paths::temp_dir("plot-test").unwrap();
        let c = |label: &str, spinning, base: f64| Curve {
            label: label.into(),
            spinning,
            points: (0..=60)
                .map(|i| (i as f64 / 20.0, base * (1.0 + i as f64)))
                .collect(),
        };
        let curves = [c("a", true, 1000.0), c("b", false, 50_000.0)];
        let [png, svg] = write_latency_plot(&dir.join("latency"), &curves, "test").unwrap();
        assert!(std::fs::metadata(png).unwrap().len() > 1000);
        assert!(std::fs::metadata(svg).unwrap().len() > 1000);
        let _ = std::fs::remove_dir_all(dir);
    }
}
