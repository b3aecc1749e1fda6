//! # grancool-report
//!
//! Last stage of the pipeline (… → scale → **report**): the figures of SPEC
//! §7 and a few more, drawn with plotters into PNG files. Inputs are plain
//! vectors (the CLI reads them from the results tables); every function
//! writes one PNG of the size it states. Text uses an embedded DejaVu Sans
//! Mono, so no system font is needed.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;
use thiserror::Error;

/// Font family registered from the embedded TTF.
const FONT: &str = "grancool";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");
static REGISTER: Once = Once::new();

/// A figure that could not be drawn.
#[derive(Debug, Error)]
#[error("{path}: {problem}")]
pub struct DrawError {
    pub path: String,
    pub problem: String,
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> DrawError + '_ {
    move |e| DrawError {
        path: path.display().to_string(),
        problem: e.to_string(),
    }
}

fn font() {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// Size of the single-panel figures.
pub const SIZE: (u32, u32) = (900, 650);

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// The colour of the k-th series.
pub fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

fn range(v: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && (!log || *x > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        (lo / 1.3, hi * 1.3)
    } else {
        let pad = 0.05 * (hi - lo).max(1e-12);
        (lo - pad, hi + pad)
    }
}

/// A named series of points with optional vertical errors.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub errors: Vec<f64>,
}

/// A reference line y = a x^p drawn dashed-grey over the x range.
#[derive(Debug, Clone)]
pub struct PowerLine {
    pub label: String,
    pub prefactor: f64,
    pub exponent: f64,
}

/// One log-log or linear chart: markers with error bars, lines, legends.
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub series: &'a [Series],
    pub lines: &'a [PowerLine],
    /// Join the markers of each series with a line.
    pub join: bool,
}

fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    c: &Chart,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let xs = c.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let ys = c.series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
    let (x0, x1) = range(xs, c.log_x);
    let (y0, y1) = range(ys, c.log_y);
    let mut b = ChartBuilder::on(area);
    b.caption(c.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(c.x_label)
                .y_desc(c.y_label)
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()
                .map_err(|e| e.to_string())?;
            for (k, s) in c.series.iter().enumerate() {
                let col = colour(k);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|p| {
                        p.0.is_finite()
                            && p.1.is_finite()
                            && (!c.log_x || p.0 > 0.0)
                            && (!c.log_y || p.1 > 0.0)
                    })
                    .collect();
                if c.join {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))
                        .map_err(|e| e.to_string())?;
                }
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 3, col.filled())))
                    .map_err(|e| e.to_string())?
                    .label(s.label.clone())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, col.filled()));
                for (p, e) in s.points.iter().zip(&s.errors) {
                    if e.is_finite() && *e > 0.0 && p.1.is_finite() {
                        let lo = if c.log_y {
                            (p.1 - e).max(p.1 * 0.05)
                        } else {
                            p.1 - e
                        };
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                vec![(p.0, lo), (p.0, p.1 + e)],
                                col.stroke_width(1),
                            )))
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
            for (k, l) in c.lines.iter().enumerate() {
                let n = 50;
                let pts: Vec<(f64, f64)> = (0..=n)
                    .map(|i| {
                        let x = if c.log_x {
                            x0 * (x1 / x0).powf(i as f64 / n as f64)
                        } else {
                            x0 + (x1 - x0) * i as f64 / n as f64
                        };
                        (x, l.prefactor * x.powf(l.exponent))
                    })
                    .filter(|p| p.1 >= y0 && p.1 <= y1)
                    .collect();
                let style = if k == 0 {
                    BLACK.stroke_width(2)
                } else {
                    RGBColor(110, 110, 110).stroke_width(2)
                };
                chart
                    .draw_series(LineSeries::new(pts, style))
                    .map_err(|e| e.to_string())?
                    .label(l.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }};
    }
    match (c.log_x, c.log_y) {
        (true, true) => body!(b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())),
        (true, false) => body!(b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)),
        (false, true) => body!(b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())),
        (false, false) => body!(b.build_cartesian_2d(x0..x1, y0..y1)),
    }
    Ok(())
}

/// One chart as a PNG of [`SIZE`].
pub fn chart(path: &Path, c: &Chart) -> Result<(), DrawError> {
    font();
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    draw_chart(&root, c).map_err(err(path))?;
    root.present().map_err(err(path))
}

/// Two charts stacked (the upper taller), as a PNG of 900 x 900.
pub fn chart_pair(path: &Path, top: &Chart, bottom: &Chart) -> Result<(), DrawError> {
    font();
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let (a, b) = root.split_vertically(560);
    draw_chart(&a, top).map_err(err(path))?;
    draw_chart(&b, bottom).map_err(err(path))?;
    root.present().map_err(err(path))
}

/// Fig. 1: particles of a slab, x-y plane, one panel per time; a PNG of
/// 400 n x 430.
pub fn density_slices(
    path: &Path,
    l: f64,
    panels: &[(String, Vec<(f64, f64)>)],
) -> Result<(), DrawError> {
    font();
    let n = panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (400 * n, 430)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    for (area, (title, pts)) in root.split_evenly((1, n as usize)).iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT, 16))
            .margin(8)
            .x_label_area_size(25)
            .y_label_area_size(35)
            .build_cartesian_2d(0.0..l, 0.0..l)
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .label_style((FONT, 11))
            .draw()
            .map_err(err(path))?;
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 2, BLACK.filled())))
            .map_err(err(path))?;
    }
    root.present().map_err(err(path))
}

/// One cell of a velocity-field layer.
#[derive(Debug, Clone, Copy)]
pub struct Cell {
    pub ix: usize,
    pub iy: usize,
    /// Mean velocity (x, y components) and its full magnitude.
    pub ux: f64,
    pub uy: f64,
    pub speed: f64,
    pub empty: bool,
}

/// Fig. 2: a grid layer, arrows along (ux, uy), grey shade for |u| (darker
/// is slower), voids blank; a PNG of 800 x 800.
pub fn velocity_field(
    path: &Path,
    title: &str,
    cells: &[Cell],
    shown: usize,
) -> Result<(), DrawError> {
    font();
    let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let s = shown as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..s, 0.0..s)
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style((FONT, 12))
        .draw()
        .map_err(err(path))?;
    let vmax = cells
        .iter()
        .filter(|c| !c.empty)
        .map(|c| c.speed)
        .fold(0.0, f64::max)
        .max(1e-300);
    let inside: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.ix < shown && c.iy < shown)
        .collect();
    chart
        .draw_series(inside.iter().filter(|c| !c.empty).map(|c| {
            // Light grey for the fastest cell, dark for the slowest.
            let g = (60.0 + 180.0 * (c.speed / vmax)) as u8;
            let (x, y) = (c.ix as f64, c.iy as f64);
            Rectangle::new([(x, y), (x + 1.0, y + 1.0)], RGBColor(g, g, g).filled())
        }))
        .map_err(err(path))?;
    chart
        .draw_series(inside.iter().filter(|c| !c.empty).map(|c| {
            let h = (c.ux * c.ux + c.uy * c.uy).sqrt().max(1e-300);
            let (cx, cy) = (c.ix as f64 + 0.5, c.iy as f64 + 0.5);
            let (dx, dy) = (0.45 * c.ux / h, 0.45 * c.uy / h);
            PathElement::new(
                vec![
                    (cx - dx, cy - dy),
                    (cx + dx, cy + dy),
                    (
                        cx + dx - 0.35 * (dx - 0.6 * dy),
                        cy + dy - 0.35 * (dy + 0.6 * dx),
                    ),
                    (cx + dx, cy + dy),
                    (
                        cx + dx - 0.35 * (dx + 0.6 * dy),
                        cy + dy - 0.35 * (dy - 0.6 * dx),
                    ),
                ],
                BLUE.stroke_width(1),
            )
        }))
        .map_err(err(path))?;
    root.present().map_err(err(path))
}
