//! # grancool-report
//!
//! Last stage of the pipeline (… → scale → **report**): the figures of physics
//! §7 and a few more, drawn with plotters into PNG files. Inputs are plain
//! vectors (the CLI reads them from the results tables); every function
//! writes one PNG of the size it states. Text uses an embedded DejaVu Sans
//! (assets/, with its licence), so no system font is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;
use thiserror::Error;

/// Font family registered from the embedded TTF, under the font's own
/// name: the SVG copies name it, so a reader with DejaVu Sans (Debian and
/// most Linux desktops ship it) draws them as the PNGs are drawn.
const FONT: &str = "DejaVu Sans";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// What plotters reported underneath a [`DrawError`].
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A figure that could not be drawn, with plotters's error as its source.
#[derive(Debug, Error)]
#[error("{path}: cannot draw the figure")]
pub struct DrawError {
    pub path: String,
    #[source]
    pub source: Cause,
}

fn err<E: Into<Cause>>(path: &Path) -> impl Fn(E) -> DrawError + '_ {
    move |e| DrawError {
        path: path.display().to_string(),
        source: e.into(),
    }
}

/// A temporary name beside `path` with its extension (plotters picks the
/// encoder by it): a figure is drawn there and renamed into place, so a run
/// killed mid-write never leaves a cut figure under the real name.
fn staged(path: &Path) -> PathBuf {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let name = path
        .file_stem()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let ext = path
        .extension()
        .map_or_else(String::new, |e| e.to_string_lossy().into_owned());
    path.with_file_name(format!(
        ".{name}.tmp-{}-{}.{ext}",
        std::process::id(),
        COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ))
}

/// Renames a figure drawn at `tmp` into place at `path` (refusing a
/// device or FIFO there), removing `tmp` on failure.
fn commit(tmp: &Path, path: &Path) -> Result<(), DrawError> {
    let special = std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir());
    let done = if special {
        Err(err(path)(std::io::Error::other(
            "a device, FIFO or socket is there, not a regular file: refusing to replace it",
        )))
    } else {
        std::fs::rename(tmp, path).map_err(err(path))
    };
    if done.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    done
}

/// Draws through `draw` at a staged name and commits it to `path`.
fn atomically(
    path: &Path,
    draw: impl FnOnce(&Path) -> Result<(), DrawError>,
) -> Result<(), DrawError> {
    let tmp = staged(path);
    if let Err(e) = draw(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    commit(&tmp, path)
}

fn font() {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// Size of the single-panel figures (the legend column included).
pub const SIZE: (u32, u32) = (1100, 650);
/// Size of the two-panel figures.
pub const PAIR_SIZE: (u32, u32) = (1100, 960);

const PALETTE: [RGBColor; 14] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    // Past eight series (a study's pipelines): the category-10 palette's
    // last two, then darker shades, so that eleven or more stay apart.
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(31, 60, 110),
    RGBColor(140, 60, 0),
    RGBColor(20, 90, 20),
    RGBColor(110, 20, 20),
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
    /// Draw as a line without markers (a model curve, not data).
    pub line_only: bool,
}

/// A reference line y = a x^p, over `x_range` (or the whole axis).
#[derive(Debug, Clone, Default)]
pub struct PowerLine {
    pub label: String,
    pub prefactor: f64,
    pub exponent: f64,
    pub x_range: Option<(f64, f64)>,
    /// Draw in the colour of series k (default: black, then grey).
    pub colour: Option<usize>,
}

/// A shaded band across the chart: an x range (a fit window) or a y range
/// (an unresolved region).
#[derive(Debug, Clone)]
pub enum Band {
    X(f64, f64, String),
    Y(f64, f64, String),
}

/// One log-log or linear chart: markers with error bars, lines, bands, and
/// a legend beside the data (never over it).
#[derive(Default)]
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub series: &'a [Series],
    pub lines: &'a [PowerLine],
    pub bands: &'a [Band],
    /// Join the markers of each series with a line.
    pub join: bool,
    /// Cut the x axis here (data beyond are not drawn).
    pub x_max: Option<f64>,
    /// A y range the axis covers whatever the data.
    pub y_span: Option<(f64, f64)>,
    /// An x range the axis covers whatever the data (two panels sharing
    /// their x axis).
    pub x_span: Option<(f64, f64)>,
}

/// Width of the legend column beside each chart.
const LEGEND_W: u32 = 270;

/// Tick labels in one format per axis: plain decimals with the digits the
/// spacing needs, or powers of ten on a log axis that spans beyond
/// 1e-3..1e4.
fn tick_format(lo: f64, hi: f64, log: bool) -> impl Fn(&f64) -> String {
    let sci = log && (lo < 1e-3 || hi >= 1e4);
    let digits = if log {
        (-(lo.max(1e-300).log10().floor())).clamp(0.0, 3.0) as usize
    } else {
        let step = (hi - lo).abs() / 6.0;
        (-(step.max(1e-300).log10().floor())).clamp(0.0, 6.0) as usize
    };
    move |v: &f64| {
        if sci {
            let e = v.abs().log10().round();
            let m = v / 10f64.powf(e);
            if (m - 1.0).abs() < 1e-6 {
                format!("1e{}", e as i64)
            } else {
                format!("{m:.0}e{}", e as i64)
            }
        } else {
            let t = format!("{v:.digits$}");
            if t.contains('.') {
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                t
            }
        }
    }
}

fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    c: &Chart,
) -> Result<(), Cause>
where
    DB::ErrorType: 'static,
{
    let keep = |p: &(f64, f64)| c.x_max.is_none_or(|m| p.0 <= m);
    let ((x0, x1), (y0, y1)) = chart_ranges(c);
    let (w, _) = area.dim_in_pixel();
    let (plot, legend) = area.split_horizontally(w.saturating_sub(LEGEND_W));
    let mut b = ChartBuilder::on(&plot);
    b.caption(c.title, (FONT, 24))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80);
    let (fx, fy) = (tick_format(x0, x1, c.log_x), tick_format(y0, y1, c.log_y));
    // Legend entries: (label, colour, marker or line).
    let mut entries: Vec<(String, RGBColor, bool)> = Vec::new();
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart?;
            chart
                .configure_mesh()
                .x_desc(c.x_label)
                .y_desc(c.y_label)
                .x_labels(8)
                .y_labels(8)
                .x_label_formatter(&fx)
                .y_label_formatter(&fy)
                .label_style((FONT, 18))
                .axis_desc_style((FONT, 20))
                .light_line_style(RGBColor(235, 235, 235))
                .bold_line_style(RGBColor(205, 205, 205))
                .draw()?;
            for band in c.bands {
                let (rect, label) = match band {
                    Band::X(a, b, l) => ([(a.max(x0), y0), (b.min(x1), y1)], l),
                    Band::Y(a, b, l) => ([(x0, a.max(y0)), (x1, b.min(y1))], l),
                };
                if rect[0].0 < rect[1].0 && rect[0].1 < rect[1].1 {
                    let col = match band {
                        Band::X(..) => RGBColor(255, 235, 170),
                        Band::Y(..) => RGBColor(215, 215, 215),
                    };
                    chart.draw_series(std::iter::once(Rectangle::new(
                        rect,
                        col.mix(0.55).filled(),
                    )))?;
                    entries.push((label.clone(), col, false));
                }
            }
            for (k, s) in c.series.iter().enumerate() {
                let col = colour(k);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|p| {
                        p.0.is_finite()
                            && p.1.is_finite()
                            && keep(p)
                            && (!c.log_x || p.0 > 0.0)
                            && (!c.log_y || p.1 > 0.0)
                    })
                    .collect();
                if c.join || s.line_only {
                    chart.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?;
                }
                if !s.line_only {
                    chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, col.filled())))?;
                }
                entries.push((s.label.clone(), col, !s.line_only));
                for (p, e) in s.points.iter().zip(&s.errors) {
                    if e.is_finite() && *e > 0.0 && p.1.is_finite() && keep(p) {
                        let lo = if c.log_y {
                            (p.1 - e).max(p.1 * 0.05)
                        } else {
                            p.1 - e
                        };
                        chart.draw_series(std::iter::once(PathElement::new(
                            vec![(p.0, lo), (p.0, p.1 + e)],
                            col.stroke_width(1),
                        )))?;
                    }
                }
            }
            for (k, l) in c.lines.iter().enumerate() {
                let n = 50;
                let (a, b) = l.x_range.map_or((x0, x1), |(a, b)| (a.max(x0), b.min(x1)));
                let pts: Vec<(f64, f64)> = (0..=n)
                    .map(|i| {
                        let x = if c.log_x {
                            a * (b / a).powf(i as f64 / n as f64)
                        } else {
                            a + (b - a) * i as f64 / n as f64
                        };
                        (x, l.prefactor * x.powf(l.exponent))
                    })
                    .filter(|p| p.1 >= y0 && p.1 <= y1)
                    .collect();
                let col = match l.colour {
                    Some(c) => colour(c),
                    None if k == 0 => BLACK,
                    None => RGBColor(110, 110, 110),
                };
                chart.draw_series(LineSeries::new(pts, col.stroke_width(2)))?;
                entries.push((l.label.clone(), col, false));
            }
        }};
    }
    match (c.log_x, c.log_y) {
        (true, true) => body!(b.build_cartesian_2d(log_axis(x0, x1), log_axis(y0, y1))),
        (true, false) => body!(b.build_cartesian_2d(log_axis(x0, x1), y0..y1)),
        (false, true) => body!(b.build_cartesian_2d(x0..x1, log_axis(y0, y1))),
        (false, false) => body!(b.build_cartesian_2d(x0..x1, y0..y1)),
    }
    draw_legend(&legend, entries)
}

/// A chart's axis ranges: its points' (those up to `x_max`), widened to
/// `y_span`.
fn chart_ranges(c: &Chart) -> ((f64, f64), (f64, f64)) {
    let keep = |p: &(f64, f64)| c.x_max.is_none_or(|m| p.0 <= m);
    let xs = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().filter(|p| keep(p)).map(|p| p.0));
    let ys = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().filter(|p| keep(p)).map(|p| p.1));
    let (mut x0, mut x1) = range(xs, c.log_x);
    if let Some(m) = c.x_max {
        x1 = x1.min(m);
    }
    if let Some((a, b)) = c.x_span {
        (x0, x1) = (x0.min(a), x1.max(b));
    }
    let (mut y0, mut y1) = range(ys, c.log_y);
    if let Some((a, b)) = c.y_span {
        (y0, y1) = (y0.min(a), y1.max(b));
    }
    ((x0, x1), (y0, y1))
}

/// The legend column: one entry a line (label, colour, marker or line),
/// wrapped at about 30 characters.
fn draw_legend<DB: DrawingBackend>(
    legend: &DrawingArea<DB, plotters::coord::Shift>,
    entries: Vec<(String, RGBColor, bool)>,
) -> Result<(), Cause>
where
    DB::ErrorType: 'static,
{
    let mut y = 60i32;
    for (label, col, marker) in entries {
        if marker {
            legend.draw(&Circle::new((16, y + 8), 4, col.filled()))?;
        } else {
            legend.draw(&Rectangle::new([(6, y + 6), (28, y + 10)], col.filled()))?;
        }
        // Each line 20 px below the one before it, from the entry's top.
        let lines = wrap(&label, 26);
        for (i, part) in lines.iter().enumerate() {
            legend.draw(&Text::new(
                part.clone(),
                (36, y + 20 * i as i32),
                (FONT, 16),
            ))?;
        }
        y += 26 + 20 * (lines.len() as i32 - 1);
    }
    Ok(())
}

/// Splits a label into lines of at most about `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = vec![String::new()];
    for word in text.split(' ') {
        let cur = lines.last_mut().unwrap();
        if !cur.is_empty() && cur.chars().count() + 1 + word.chars().count() > width {
            lines.push(word.to_string());
        } else {
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(word);
        }
    }
    lines
}

/// What a chart draws, as CSV: a `#` line with the axes' labels (their
/// units), then `panel,series,x,y,error` rows of every series point and
/// `panel,line,x,y,` rows of each reference line at its ends; `panel` is
/// 0 (or 1 for the lower chart of a pair). The data of a figure, to
/// restyle it in another tool.
fn chart_csv(charts: &[&Chart]) -> String {
    let q = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut out = String::new();
    for (k, c) in charts.iter().enumerate() {
        out.push_str(&format!(
            "# panel {k}: {}; x = {}; y = {}\n",
            c.title, c.x_label, c.y_label
        ));
    }
    out.push_str("panel,series,x,y,error\n");
    for (k, c) in charts.iter().enumerate() {
        for s in c.series {
            for (i, &(x, y)) in s.points.iter().enumerate() {
                let e = s.errors.get(i).copied().unwrap_or(f64::NAN);
                out.push_str(&format!("{k},{},{x},{y},{e}\n", q(&s.label)));
            }
        }
        for l in c.lines {
            if let Some((a, b)) = l.x_range {
                for x in [a, b].into_iter().filter(|x| x.is_finite()) {
                    let y = l.prefactor * x.powf(l.exponent);
                    out.push_str(&format!("{k},{},{x},{y},\n", q(&l.label)));
                }
            } else {
                out.push_str(&format!(
                    "{k},{},,{} x^{},\n",
                    q(&l.label),
                    l.prefactor,
                    l.exponent
                ));
            }
        }
    }
    out
}

/// Writes [`chart_csv`] beside the figure (`path` with the extension csv).
fn write_csv(path: &Path, charts: &[&Chart]) -> Result<(), DrawError> {
    write_text(&path.with_extension("csv"), &chart_csv(charts))
}

/// A log axis over [lo, hi] labelled at [`log_ticks`]' values (1-2-5, or
/// denser, within two decades; the decades beyond), with light grid lines
/// at every 1..9.
fn log_axis(lo: f64, hi: f64) -> plotters::coord::combinators::WithKeyPoints<LogCoord<f64>> {
    let (bold, light) = log_ticks(lo, hi);
    (lo..hi)
        .log_scale()
        .with_key_points(bold)
        .with_light_points(light)
}

/// Tick values of a log axis over [lo, hi]: the labelled ones (the
/// decades, or 1-2-5 of each decade when the axis spans two decades or
/// less, or 1-1.5-2-3-...-9 when that leaves fewer than three) and the
/// light ones (1..9 of each decade).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return (vec![], vec![]);
    }
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let within = |m: &[f64]| -> Vec<f64> {
        (d0..=d1)
            .flat_map(|d| m.iter().map(move |&a| a * 10f64.powi(d)))
            .filter(|&v| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9))
            .collect()
    };
    let light = within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    let bold = if hi / lo > 100.0 {
        within(&[1.0])
    } else {
        let b = within(&[1.0, 2.0, 5.0]);
        if b.len() >= 3 {
            b
        } else {
            within(&[1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
        }
    };
    (bold, light)
}

/// One chart as a PNG of [`SIZE`], and the same chart as SVG beside it
/// (`path` with the extension `svg`), to restyle or put in a paper, and its
/// data as CSV ([`chart_csv`]).
pub fn chart(path: &Path, c: &Chart) -> Result<(), DrawError> {
    font();
    write_csv(path, &[c])?;
    atomically(path, |tmp| {
        let root = BitMapBackend::new(tmp, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(path))?;
        draw_chart(&root, c).map_err(err(path))?;
        root.present().map_err(err(path))
    })?;
    let svg = path.with_extension("svg");
    atomically(&svg, |tmp| {
        let root = SVGBackend::new(tmp, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(&svg))?;
        draw_chart(&root, c).map_err(err(&svg))?;
        root.present().map_err(err(&svg))
    })
}

/// Two charts stacked (the upper taller), as a PNG of [`PAIR_SIZE`] and an
/// SVG beside it.
pub fn chart_pair(path: &Path, top: &Chart, bottom: &Chart) -> Result<(), DrawError> {
    font();
    write_csv(path, &[top, bottom])?;
    // Both panels on one x range where they share the quantity (a log
    // or a linear axis alike): their times line up.
    let span = shared_x(top, bottom);
    let (top, bottom) = (
        Chart {
            x_span: span.or(top.x_span),
            ..*top
        },
        Chart {
            x_span: span.or(bottom.x_span),
            ..*bottom
        },
    );
    let (top, bottom) = (&top, &bottom);
    atomically(path, |tmp| {
        let root = BitMapBackend::new(tmp, PAIR_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(path))?;
        let (a, b) = root.split_vertically(560);
        draw_chart(&a, top).map_err(err(path))?;
        draw_chart(&b, bottom).map_err(err(path))?;
        root.present().map_err(err(path))
    })?;
    let svg = path.with_extension("svg");
    atomically(&svg, |tmp| {
        let root = SVGBackend::new(tmp, PAIR_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(&svg))?;
        let (a, b) = root.split_vertically(560);
        draw_chart(&a, top).map_err(err(&svg))?;
        draw_chart(&b, bottom).map_err(err(&svg))?;
        root.present().map_err(err(&svg))
    })
}

/// The x range two stacked panels share: the union of theirs, where both
/// axes are of one kind (log or linear).
fn shared_x(top: &Chart, bottom: &Chart) -> Option<(f64, f64)> {
    (top.log_x == bottom.log_x).then(|| {
        let ((a0, a1), _) = chart_ranges(top);
        let ((b0, b1), _) = chart_ranges(bottom);
        (a0.min(b0), a1.max(b1))
    })
}

type XyChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// An x-y panel of a box of side `l` (axes in R1, `labels` ticks a side).
fn xy_panel<'a, DB: DrawingBackend + 'a>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    l: f64,
    labels: usize,
) -> Result<XyChart<'a, DB>, Cause>
where
    DB::ErrorType: 'static,
{
    let f = tick_format(0.0, l, false);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 17))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..l, 0.0..l)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x / R1")
        .y_desc("y / R1")
        .x_labels(labels)
        .y_labels(labels)
        .x_label_formatter(&f)
        .y_label_formatter(&f)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()?;
    Ok(chart)
}

/// Fig. 1: particles of a slab, x-y plane, one panel per time; a PNG of
/// 420 n x 470 and an SVG beside it.
pub fn density_slices(
    path: &Path,
    l: f64,
    panels: &[(String, Vec<(f64, f64)>)],
) -> Result<(), DrawError> {
    font();
    let n = panels.len().max(1) as u32;
    let size = (420 * n, 470);
    atomically(path, |tmp| {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(err(path))?;
        for (area, (title, pts)) in root.split_evenly((1, n as usize)).iter().zip(panels) {
            let mut chart = xy_panel(area, title, l, 5).map_err(err(path))?;
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 1, BLACK.filled())))
                .map_err(err(path))?;
        }
        root.present().map_err(err(path))
    })?;
    let svg = path.with_extension("svg");
    atomically(&svg, |tmp| density_svg(tmp, &svg, size, l, panels))?;
    // The data drawn: each panel's particle centres.
    let q = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut text = format!(
        "# Fig. 1: particle centres of a slab; box side {l} R1; x, y in R1\npanel,title,x,y\n"
    );
    for (k, (title, pts)) in panels.iter().enumerate() {
        for (x, y) in pts {
            text.push_str(&format!("{k},{},{x},{y}\n", q(title)));
        }
    }
    write_text(&path.with_extension("csv"), &text)
}

/// Writes a text file beside a figure, at a temporary name renamed into
/// place.
fn write_text(path: &Path, text: &str) -> Result<(), DrawError> {
    atomically(path, |tmp| {
        std::fs::write(tmp, text.as_bytes()).map_err(err(path))
    })
}

/// The SVG copy of [`density_slices`].
fn density_svg(
    tmp: &Path,
    svg: &Path,
    size: (u32, u32),
    l: f64,
    panels: &[(String, Vec<(f64, f64)>)],
) -> Result<(), DrawError> {
    let root = SVGBackend::new(tmp, size).into_drawing_area();
    root.fill(&WHITE).map_err(err(svg))?;
    for (area, (title, pts)) in root
        .split_evenly((1, panels.len().max(1)))
        .iter()
        .zip(panels)
    {
        let mut chart = xy_panel(area, title, l, 5).map_err(err(svg))?;
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 1, BLACK.filled())))
            .map_err(err(svg))?;
    }
    root.present().map_err(err(svg))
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

/// One panel of Fig. 2: a title and the cells of one grid layer.
pub struct Layer {
    pub title: String,
    pub cells: Vec<Cell>,
}

/// Fig. 2: grid layers (one panel each, all M² cells, axes in units of R1
/// with `cell` the cell side), arrows along (ux, uy), grey for log10 |u|
/// relative to the figure's fastest cell over three decades (one scale for
/// every panel; darker is slower), voids white, and a grey key; a PNG of
/// (640 n + 130) x 700 and an SVG beside it.
pub fn velocity_field(path: &Path, layers: &[Layer], m: usize, cell: f64) -> Result<(), DrawError> {
    font();
    let n = layers.len().max(1) as u32;
    let size = (640 * n + 130, 700);
    atomically(path, |tmp| {
        draw_velocity(
            BitMapBackend::new(tmp, size).into_drawing_area(),
            path,
            layers,
            m,
            cell,
        )
    })?;
    let svg = path.with_extension("svg");
    atomically(&svg, |tmp| {
        draw_velocity(
            SVGBackend::new(tmp, size).into_drawing_area(),
            &svg,
            layers,
            m,
            cell,
        )
    })?;
    // The data drawn: every cell of each layer (empty: a void, drawn white).
    let q = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut text = format!(
        "# Fig. 2: coarse-grained velocity of one grid layer; {m}^2 cells of side {cell} R1; \
         ix, iy cell indices (x = ix * cell); ux, uy the cell's mean velocity (x, y), speed its \
         full magnitude, in sqrt(T0 / m)\npanel,title,ix,iy,ux,uy,speed,empty\n"
    );
    for (k, layer) in layers.iter().enumerate() {
        for c in &layer.cells {
            text.push_str(&format!(
                "{k},{},{},{},{},{},{},{}\n",
                q(&layer.title),
                c.ix,
                c.iy,
                c.ux,
                c.uy,
                c.speed,
                c.empty
            ));
        }
    }
    write_text(&path.with_extension("csv"), &text)
}

/// [`velocity_field`] on any backend.
fn draw_velocity<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    layers: &[Layer],
    m: usize,
    cell: f64,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let n = layers.len().max(1) as u32;
    root.fill(&WHITE).map_err(err(path))?;
    let (panels, key) = root.split_horizontally(640 * n);
    let side = m as f64 * cell;
    let grey = |frac: f64| {
        let g = (40.0 + 160.0 * frac.clamp(0.0, 1.0)) as u8;
        RGBColor(g, g, g)
    };
    // One grey scale for the whole figure, so that times compare: log10 of
    // |u| over the figure's fastest cell, from DECADES decades below it.
    const DECADES: f64 = 3.0;
    let vmax = layers
        .iter()
        .flat_map(|l| l.cells.iter())
        .filter(|c| !c.empty)
        .map(|c| c.speed)
        .fold(0.0, f64::max)
        .max(1e-300);
    let shade = |speed: f64| grey(1.0 + (speed.max(1e-300) / vmax).log10() / DECADES);
    for (area, layer) in panels.split_evenly((1, n as usize)).iter().zip(layers) {
        let mut chart = xy_panel(area, &layer.title, side, 6).map_err(err(path))?;
        let full: Vec<&Cell> = layer.cells.iter().filter(|c| !c.empty).collect();
        chart
            .draw_series(full.iter().map(|c| {
                let (x, y) = (c.ix as f64 * cell, c.iy as f64 * cell);
                Rectangle::new([(x, y), (x + cell, y + cell)], shade(c.speed).filled())
            }))
            .map_err(err(path))?;
        chart
            .draw_series(full.iter().map(|c| {
                let h = (c.ux * c.ux + c.uy * c.uy).sqrt().max(1e-300);
                let (cx, cy) = ((c.ix as f64 + 0.5) * cell, (c.iy as f64 + 0.5) * cell);
                let (dx, dy) = (0.45 * cell * c.ux / h, 0.45 * cell * c.uy / h);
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
                    RGBColor(20, 60, 200).stroke_width(1),
                )
            }))
            .map_err(err(path))?;
    }
    // The grey key: |u| / max |u| of the layer, 0 at the bottom.
    let (x0, y0, y1) = (20, 120, 580);
    for i in 0..(y1 - y0) {
        let frac = 1.0 - i as f64 / (y1 - y0) as f64;
        key.draw(&Rectangle::new(
            [(x0, y0 + i), (x0 + 30, y0 + i + 1)],
            grey(frac).filled(),
        ))
        .map_err(err(path))?;
    }
    key.draw(&Rectangle::new(
        [(x0, y0), (x0 + 30, y1)],
        BLACK.stroke_width(1),
    ))
    .map_err(err(path))?;
    for (frac, label) in [
        (1.0, "1"),
        (2.0 / 3.0, "0.1"),
        (1.0 / 3.0, "0.01"),
        (0.0, "0.001"),
    ] {
        let y = y1 - ((y1 - y0) as f64 * frac) as i32;
        key.draw(&Text::new(label, (x0 + 36, y - 7), (FONT, 14)))
            .map_err(err(path))?;
    }
    key.draw(&Text::new(
        "|u| / max of the",
        (x0 - 10, y0 - 56),
        (FONT, 14),
    ))
    .map_err(err(path))?;
    key.draw(&Text::new(
        "figure (log scale)",
        (x0 - 10, y0 - 38),
        (FONT, 14),
    ))
    .map_err(err(path))?;
    key.draw(&Text::new("white: void", (x0 - 10, y1 + 20), (FONT, 13)))
        .map_err(err(path))?;
    root.present().map_err(err(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stacked_panels_share_their_x_range() {
        let a = [Series {
            label: "a".into(),
            points: vec![(0.1, 1.0), (200.0, 3.0)],
            ..Default::default()
        }];
        let b = [Series {
            label: "b".into(),
            points: vec![(0.13, 0.0), (160.0, 0.5)],
            ..Default::default()
        }];
        let top = Chart {
            log_x: true,
            log_y: true,
            series: &a,
            ..Default::default()
        };
        let bottom = Chart {
            log_x: true,
            series: &b,
            ..Default::default()
        };
        assert_ne!(chart_ranges(&top).0, chart_ranges(&bottom).0);
        let span = shared_x(&top, &bottom);
        let (t2, b2) = (
            Chart {
                x_span: span,
                ..top
            },
            Chart {
                x_span: span,
                ..bottom
            },
        );
        assert_eq!(chart_ranges(&t2).0, chart_ranges(&b2).0);
        // A log axis over a linear one: nothing shared.
        let lin = Chart {
            log_x: false,
            ..bottom
        };
        assert_eq!(shared_x(&top, &lin), None);
    }

    /// One series of two points with errors.
    fn one_series() -> [Series; 1] {
        [Series {
            label: "a".into(),
            points: vec![(1.0, 1.0), (2.0, 4.0)],
            errors: vec![0.1, 0.2],
            line_only: false,
        }]
    }

    /// A linear chart of `series`, titled "t", axes "x" and "y".
    fn chart_of(series: &[Series]) -> Chart<'_> {
        Chart {
            title: "t",
            x_label: "x",
            y_label: "y",
            series,
            join: true,
            ..Default::default()
        }
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn log_axes_are_labelled_at_1_2_5_within_two_decades() {
        let (b, l) = log_ticks(0.8, 30.0);
        assert_eq!(b, [1.0, 2.0, 5.0, 10.0, 20.0]);
        assert_eq!(l.len(), 2 + 9 + 3);
        // Wider: the decades only.
        assert_eq!(log_ticks(0.1, 3000.0).0, [0.1, 1.0, 10.0, 100.0, 1000.0]);
        // Narrow: denser mantissas.
        assert_eq!(log_ticks(2.5, 9.5).0, [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert!(log_ticks(0.0, 1.0).0.is_empty());
    }

    #[test]
    fn svg_copies_name_a_real_font_family() {
        let dir = std::env::temp_dir().join(format!("grancool-font-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let series = one_series();
        let c = chart_of(&series);
        chart(&dir.join("f.png"), &c).unwrap();
        let svg = std::fs::read_to_string(dir.join("f.svg")).unwrap();
        assert!(
            svg.contains("font-family=\"DejaVu Sans\""),
            "{}",
            &svg[..svg.len().min(600)]
        );
        assert!(!svg.contains("font-family=\"grancool\""));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn figures_are_renamed_into_place_whole() {
        let dir = std::env::temp_dir().join(format!("grancool-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let series = one_series();
        let c = chart_of(&series);
        let png = dir.join("f.png");
        std::fs::write(&png, b"old").unwrap();
        chart(&png, &c).unwrap();
        // Only the two figures and the data: no temporary left, none cut.
        assert_eq!(names(&dir), ["f.csv", "f.png", "f.svg"]);
        // The data as drawn: the axes, then each point with its error.
        let csv = std::fs::read_to_string(dir.join("f.csv")).unwrap();
        assert!(
            csv.starts_with("# panel 0: t; x = x; y = y\npanel,series,x,y,error\n"),
            "{csv}"
        );
        assert!(csv.contains("0,\"a\",2,4,0.2\n"), "{csv}");
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(
            std::fs::read_to_string(dir.join("f.svg"))
                .unwrap()
                .contains("</svg>")
        );
        // A draw that fails leaves the old figure and no temporary.
        let e = atomically(&png, |tmp| {
            std::fs::write(tmp, b"half").unwrap();
            Err(err(&png)(std::io::Error::other("boom")))
        });
        assert!(e.is_err());
        assert_eq!(names(&dir), ["f.csv", "f.png", "f.svg"]);
        assert_eq!(std::fs::read(&png).unwrap(), bytes);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Fig. 1 and 2 keep what they draw beside them, value for value.
    #[test]
    fn maps_keep_their_data_beside_them() {
        let dir = std::env::temp_dir().join(format!("grancool-maps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pts = vec![(1.25, 2.5), (3.0, 0.125)];
        density_slices(&dir.join("d.png"), 4.0, &[("t = 1".into(), pts.clone())]).unwrap();
        let csv = std::fs::read_to_string(dir.join("d.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().skip(2).collect();
        assert_eq!(
            rows,
            ["0,\"t = 1\",1.25,2.5", "0,\"t = 1\",3,0.125"],
            "{csv}"
        );
        let cell = |ix, iy, ux: f64, empty| Cell {
            ix,
            iy,
            ux,
            uy: -0.5,
            speed: ux.hypot(0.5),
            empty,
        };
        let layer = Layer {
            title: "t = 2".into(),
            cells: vec![cell(0, 0, 0.25, false), cell(1, 0, 0.0, true)],
        };
        velocity_field(&dir.join("v.png"), &[layer], 2, 1.5).unwrap();
        let csv = std::fs::read_to_string(dir.join("v.csv")).unwrap();
        assert!(
            csv.contains("\npanel,title,ix,iy,ux,uy,speed,empty\n"),
            "{csv}"
        );
        let first: Vec<&str> = csv.lines().nth(2).unwrap().split(',').collect();
        assert_eq!(first[2..6], ["0", "0", "0.25", "-0.5"]);
        assert_eq!(first[6].parse::<f64>().unwrap(), 0.25f64.hypot(0.5));
        assert!(csv.lines().nth(3).unwrap().ends_with(",true"));
        assert_eq!(
            names(&dir),
            ["d.csv", "d.png", "d.svg", "v.csv", "v.png", "v.svg"]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
