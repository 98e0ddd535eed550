//! SVG and PNG plots of a closed-loop run: platform angle, PWM command and base vibration
//! against time, one panel each.
//!
//! Text uses the bundled DejaVu Sans font (registered with plotters' `ab_glyph` support), so
//! no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::{OutputDir, ReportError, Result, Staged};
use crate::control::StepRecord;
use crate::plant::{PWM_MAX, PWM_MIN};

/// The bundled font (DejaVu Sans; its licence is `assets/fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Size of the plots, pixels.
pub const PLOT_SIZE: (u32, u32) = (1000, 900);

fn ensure_font() -> std::result::Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the bundled font could not be loaded".to_owned())
    }
}

/// Writes `<stem>.svg` and `<stem>.png` of `trajectory` into `dir` (atomically); returns the two
/// paths.
///
/// # Errors
/// [`ReportError::Plot`] if drawing fails, [`ReportError::Io`] if a file cannot be written.
pub fn write_plots(
    dir: &OutputDir,
    stem: &str,
    title: &str,
    trajectory: &[StepRecord],
) -> Result<(PathBuf, PathBuf)> {
    let mut staged = Staged::default();
    stage_plots(dir, &mut staged, stem, title, trajectory)?;
    let mut paths = dir.commit_all(staged)?.into_iter();
    match (paths.next(), paths.next()) {
        (Some(svg), Some(png)) => Ok((svg, png)),
        _ => Err(ReportError::Plot {
            path: dir.file(stem),
            message: "internal: plot files missing".to_owned(),
        }),
    }
}

/// Draws `<stem>.svg` and `<stem>.png` to temporary files and adds them to `staged` (rename
/// them with [`OutputDir::commit_all`]); on failure every file of `staged` is discarded.
///
/// # Errors
/// As [`write_plots`].
pub fn stage_plots(
    dir: &OutputDir,
    staged: &mut Staged,
    stem: &str,
    title: &str,
    trajectory: &[StepRecord],
) -> Result<()> {
    let svg_name = format!("{stem}.svg");
    let png_name = format!("{stem}.png");
    let plot_error = |path: &Path, message: String| ReportError::Plot {
        path: path.to_owned(),
        message,
    };

    let svg_temp = dir.temp_file(&svg_name);
    let drawn = ensure_font().and_then(|()| {
        let root = SVGBackend::new(&svg_temp, PLOT_SIZE).into_drawing_area();
        draw(&root, title, trajectory)?;
        root.present().map_err(|e| e.to_string())
    });
    if let Err(message) = drawn {
        let _ = std::fs::remove_file(&svg_temp);
        staged.discard();
        return Err(plot_error(&dir.file(&svg_name), message));
    }
    staged.push(svg_temp, &svg_name);

    let png_temp = dir.temp_file(&png_name);
    let drawn = (|| {
        let root = BitMapBackend::new(&png_temp, PLOT_SIZE).into_drawing_area();
        draw(&root, title, trajectory)?;
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(message) = drawn {
        let _ = std::fs::remove_file(&png_temp);
        staged.discard();
        return Err(plot_error(&dir.file(&png_name), message));
    }
    staged.push(png_temp, &png_name);
    Ok(())
}

/// A value range with a margin, never empty.
fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad)..(hi + pad)
}

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    trajectory: &[StepRecord],
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
    let panels = root.split_evenly((3, 1));
    let t_end = trajectory.last().map_or(1.0, |r| r.t_s);
    let points = |f: &dyn Fn(&StepRecord) -> Option<f64>| -> Vec<(f64, f64)> {
        trajectory
            .iter()
            .filter_map(|r| f(r).map(|v| (r.t_s, v)))
            .collect()
    };
    let angle: Vec<Series> = vec![
        ("true angle", RED, points(&|r| r.theta_deg)),
        ("gyro-integrated angle", BLUE, points(&|r| r.gyro_angle_deg)),
    ];
    let pwm: Vec<Series> = vec![("PWM command", BLACK, points(&|r| Some(r.u)))];
    let base: Vec<Series> = vec![(
        "base angle",
        RGBColor(0, 128, 0),
        points(&|r| r.theta_base_deg),
    )];
    let pwm_range = (PWM_MIN - 1.0)..(PWM_MAX + 1.0);
    let specs = [
        ("platform angle (deg)", angle, None),
        ("PWM", pwm, Some(pwm_range)),
        ("base vibration (deg)", base, None),
    ];
    for (panel, (label, series, fixed)) in panels.iter().zip(specs) {
        let range = fixed
            .unwrap_or_else(|| padded_range(series.iter().flat_map(|s| s.2.iter().map(|p| p.1))));
        let mut chart = ChartBuilder::on(panel)
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, range)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        for (name, color, data) in series {
            chart
                .draw_series(LineSeries::new(data, color))
                .map_err(err)?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The legend of the labelled series, boxed on a translucent background.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())
}

/// One line of a [`Figure`] panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// The legend entry.
    pub name: String,
    /// The points `(x, y)`; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
}

/// One panel of a [`Figure`]: lines on shared axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// The x-axis label.
    pub x_label: String,
    /// The y-axis label.
    pub y_label: String,
    /// The lines, drawn in the palette's order.
    pub lines: Vec<Line>,
    /// The x range; `None` spans the points.
    pub x_range: Option<(f64, f64)>,
    /// The y range; `None` spans the points (within `x_range`) with a margin.
    pub y_range: Option<(f64, f64)>,
}

/// A figure of panels stacked vertically, drawn as SVG and PNG by [`stage_figure`].
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The title above the panels.
    pub title: String,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Size in pixels (width, height).
    pub size: (u32, u32),
}

/// The line colours, in order (distinguishable, colour-blind safe first four).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

/// Draws `figure` as `stem.svg` and `stem.png` in `dir` (staged: renamed into place with the
/// other staged files) and returns the SVG text, for inlining in an HTML page.
///
/// # Errors
/// [`ReportError::Plot`] if drawing fails, [`ReportError::Io`] if writing does.
pub fn stage_figure(
    dir: &OutputDir,
    staged: &mut Staged,
    stem: &str,
    figure: &Figure,
) -> Result<String> {
    let svg_name = format!("{stem}.svg");
    let png_name = format!("{stem}.png");
    let plot_error = |name: &str, message: String| ReportError::Plot {
        path: dir.file(name),
        message,
    };
    let mut svg = String::new();
    ensure_font()
        .and_then(|()| {
            let root = SVGBackend::with_string(&mut svg, figure.size).into_drawing_area();
            draw_figure(&root, figure)?;
            root.present().map_err(|e| e.to_string())
        })
        .map_err(|message| plot_error(&svg_name, message))?;
    let svg_temp = dir.write_temp(&svg_name, |w| w.write_all(svg.as_bytes()))?;
    staged.push(svg_temp, &svg_name);
    let png_temp = dir.temp_file(&png_name);
    let drawn = (|| {
        let root = BitMapBackend::new(&png_temp, figure.size).into_drawing_area();
        draw_figure(&root, figure)?;
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(message) = drawn {
        let _ = std::fs::remove_file(&png_temp);
        staged.discard();
        return Err(plot_error(&png_name, message));
    }
    staged.push(png_temp, &png_name);
    Ok(svg)
}

fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    lo.is_finite().then_some((lo, hi))
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(&figure.title, ("sans-serif", 22))
        .map_err(err)?;
    let areas = root.split_evenly((figure.panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(&figure.panels) {
        let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
        let points = || {
            panel
                .lines
                .iter()
                .flat_map(|l| l.points.iter().filter(finite))
        };
        let (x0, x1) = panel
            .x_range
            .or_else(|| span(points().map(|p| p.0)))
            .unwrap_or((0.0, 1.0));
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        let in_x = |p: &&(f64, f64)| p.0 >= x0 && p.0 <= x1;
        let y = panel
            .y_range
            .or_else(|| span(points().filter(in_x).map(|p| p.1)))
            .map_or(-1.0..1.0, |(lo, hi)| {
                let pad = ((hi - lo) * 0.05)
                    .max(1e-6 * lo.abs().max(hi.abs()))
                    .max(1e-9);
                (lo - pad)..(hi + pad)
            });
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        for (i, line) in panel.lines.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let data: Vec<(f64, f64)> = line
                .points
                .iter()
                .filter(finite)
                .filter(in_x)
                .copied()
                .collect();
            chart
                .draw_series(LineSeries::new(data, color.stroke_width(2)))
                .map_err(err)?
                .label(line.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        if !panel.lines.is_empty() {
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
    }
    Ok(())
}
