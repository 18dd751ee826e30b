//! Line figures: training curves in stacked panels sharing the step axis
//! ([`curves_figure`]) and a grid of independent x/y panels
//! ([`line_plot_grid`]). Both draw each panel with the same routine.

use super::{
    Drawn, Frame, axis_range, canvas, finite_range, finite_runs, font, grid_shape, palette, tick,
};
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

/// A named line: `(x, y)` points in drawing order. Points with a non-finite
/// coordinate are skipped and break the line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend entry (no entry when empty).
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series from its name and points.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
        }
    }

    /// A series from separate x and y vectors (zipped to the shorter).
    pub fn from_xy(name: impl Into<String>, xs: &[f64], ys: &[f64]) -> Series {
        Series::new(name, xs.iter().copied().zip(ys.iter().copied()).collect())
    }
}

/// One panel: its series, axis labels and scales.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    /// Title above the panel (none when empty).
    pub title: String,
    /// x axis label (in [`curves_figure`] the figure's shared label is used).
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The lines, coloured in order from a fixed palette.
    pub series: Vec<Series>,
    /// Logarithmic x axis (non-positive x skipped); ignored by
    /// [`curves_figure`], which uses the figure's `log_x`.
    pub log_x: bool,
    /// Logarithmic y axis (non-positive y skipped); drawn linear when the
    /// values span less than a factor of 10, where a log axis would show no
    /// tick at all.
    pub log_y: bool,
}

/// Training curves: panels stacked vertically, sharing the x axis (steps).
#[derive(Clone, Debug, PartialEq)]
pub struct CurvesFigure {
    /// Figure title (none when empty).
    pub title: String,
    /// Label of the shared x axis, drawn under the bottom panel.
    pub x_label: String,
    /// Logarithmic shared x axis.
    pub log_x: bool,
    /// Panels from top to bottom.
    pub panels: Vec<Panel>,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

impl Default for CurvesFigure {
    fn default() -> Self {
        CurvesFigure {
            title: String::new(),
            x_label: "steps".into(),
            log_x: false,
            panels: Vec::new(),
            width: 900,
            height: 700,
        }
    }
}

/// A grid of independent x/y panels, filled row by row; each point is also
/// marked (sweeps have few points).
#[derive(Clone, Debug, PartialEq)]
pub struct LineGrid {
    /// Figure title (none when empty).
    pub title: String,
    /// The panels.
    pub panels: Vec<Panel>,
    /// Panels per row (at least 1).
    pub columns: usize,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

impl Default for LineGrid {
    fn default() -> Self {
        LineGrid {
            title: String::new(),
            panels: Vec::new(),
            columns: 2,
            width: 1000,
            height: 750,
        }
    }
}

/// Writes the training-curve figure `fig` to the PNG file `path`.
pub fn curves_figure(path: impl AsRef<Path>, fig: &CurvesFigure) -> Result<()> {
    super::atomic_figure(path.as_ref(), |tmp| render_curves(tmp, fig).map(|_| ()))
}

/// Draws [`curves_figure`]; returns each panel's frame.
pub(crate) fn render_curves(path: &Path, fig: &CurvesFigure) -> Result<Vec<Frame>> {
    if fig.panels.is_empty() {
        bail!("curves figure {}: no panels", path.display());
    }
    let root = canvas(path, (fig.width, fig.height))?;
    let area = if fig.title.is_empty() {
        root.clone()
    } else {
        root.titled(&fig.title, font(22)).at(path)?
    };
    let xs = fig
        .panels
        .iter()
        .flat_map(|p| p.series.iter())
        .flat_map(|s| s.points.iter().filter(|p| p.1.is_finite()).map(|p| p.0));
    let x_range = axis_range(finite_range(xs, fig.log_x), fig.log_x, 0.0);
    let n = fig.panels.len();
    let areas = area.split_evenly((n, 1));
    let mut frames = Vec::new();
    for (k, (panel, sub)) in fig.panels.iter().zip(&areas).enumerate() {
        let last = k + 1 == n;
        let opts = Opts {
            x_range: Some(x_range),
            x_label: if last { fig.x_label.as_str() } else { "" },
            log_x: fig.log_x,
            markers: false,
            x_label_area: if last { 48 } else { 28 },
            y_label_area: y_label_area(&fig.panels),
        };
        frames.push(draw_panel(path, sub, panel, &opts)?);
    }
    root.present().at(path)?;
    Ok(frames)
}

/// Writes the panel grid `fig` to the PNG file `path`.
pub fn line_plot_grid(path: impl AsRef<Path>, fig: &LineGrid) -> Result<()> {
    super::atomic_figure(path.as_ref(), |tmp| render_grid(tmp, fig).map(|_| ()))
}

/// Draws [`line_plot_grid`]; returns each panel's frame.
pub(crate) fn render_grid(path: &Path, fig: &LineGrid) -> Result<Vec<Frame>> {
    if fig.panels.is_empty() {
        bail!("line plot grid {}: no panels", path.display());
    }
    let root = canvas(path, (fig.width, fig.height))?;
    let area = if fig.title.is_empty() {
        root.clone()
    } else {
        root.titled(&fig.title, font(22)).at(path)?
    };
    let (rows, cols) = grid_shape(fig.panels.len(), fig.columns);
    let areas = area.split_evenly((rows, cols));
    let mut frames = Vec::new();
    for (panel, sub) in fig.panels.iter().zip(&areas) {
        let opts = Opts {
            x_range: None,
            x_label: &panel.x_label,
            log_x: panel.log_x,
            markers: true,
            x_label_area: 48,
            y_label_area: y_label_area(&fig.panels),
        };
        frames.push(draw_panel(path, sub, panel, &opts)?);
    }
    root.present().at(path)?;
    Ok(frames)
}

/// How a panel is drawn.
struct Opts<'a> {
    /// Fixed x range (shared axis), else from the data.
    x_range: Option<(f64, f64)>,
    /// x axis label (none when empty).
    x_label: &'a str,
    log_x: bool,
    /// Mark each point with a dot.
    markers: bool,
    /// Pixels below the plot for tick labels and the x label.
    x_label_area: u32,
    /// Pixels left of the plot for tick labels and the y label (the same
    /// for all panels of a figure, so their plots line up).
    y_label_area: u32,
}

/// Width of the y label area: room for a y label if any panel has one.
fn y_label_area(panels: &[Panel]) -> u32 {
    if panels.iter().any(|p| !p.y_label.is_empty()) {
        70
    } else {
        50
    }
}

/// Draws one panel into `area`, choosing linear or log coordinates.
fn draw_panel(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel,
    opts: &Opts<'_>,
) -> Result<Frame> {
    let (log_x, log_y) = (opts.log_x, panel.log_y);
    let pts = || panel.series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = opts.x_range.unwrap_or_else(|| {
        let xs = pts().filter(|p| p.1.is_finite()).map(|p| p.0);
        axis_range(finite_range(xs, log_x), log_x, 0.03)
    });
    let ys: Vec<f64> = pts()
        .filter(|p| p.0.is_finite() && (!log_x || p.0 > 0.0))
        .map(|p| p.1)
        .collect();
    let (mut y0, mut y1) = axis_range(finite_range(ys.iter().copied(), log_y), log_y, 0.05);
    // A log axis spanning less than a factor of 10 has no power of its base
    // inside it, so no tick labels: such a panel is drawn linear instead.
    let log_y = log_y && y1 / y0 >= 10.0;
    if panel.log_y && !log_y {
        let positive = ys.iter().copied().filter(|y| *y > 0.0);
        (y0, y1) = axis_range(finite_range(positive, false), false, 0.05);
    }
    let (bx, by) = (log_base(x0, x1), log_base(y0, y1));
    let (lx, ly) = ((x0..x1).log_scale().base(bx), (y0..y1).log_scale().base(by));
    match (log_x, log_y) {
        (false, false) => draw_in(path, area, panel, opts, x0..x1, y0..y1),
        (true, false) => draw_in(path, area, panel, opts, lx, y0..y1),
        (false, true) => draw_in(path, area, panel, opts, x0..x1, ly),
        (true, true) => draw_in(path, area, panel, opts, lx, ly),
    }
}

/// Tick base of a log axis over `[lo, hi]`: powers of 2 for a short range of
/// values at least 1 (sweeps over batch sizes, step counts), so the axis has
/// several integer ticks; powers of 10 otherwise.
fn log_base(lo: f64, hi: f64) -> f64 {
    if lo >= 0.9 && hi / lo < 200.0 {
        2.0
    } else {
        10.0
    }
}

/// Draws one panel on the given coordinate ranges.
fn draw_in<X, Y>(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel,
    opts: &Opts<'_>,
    xr: X,
    yr: Y,
) -> Result<Frame>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(16)
        .x_label_area_size(opts.x_label_area)
        .y_label_area_size(opts.y_label_area);
    if !panel.title.is_empty() {
        builder.caption(&panel.title, font(17));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).at(path)?;
    let fmt = |v: &f64| tick(*v);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(7)
        .y_labels(6)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style(font(13))
        .axis_desc_style(font(15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215));
    if !opts.x_label.is_empty() {
        mesh.x_desc(opts.x_label);
    }
    if !panel.y_label.is_empty() {
        mesh.y_desc(&panel.y_label);
    }
    mesh.draw().at(path)?;

    let mut named = false;
    for (k, s) in panel.series.iter().enumerate() {
        let style = palette(k).stroke_width(2);
        let runs = finite_runs(&s.points, opts.log_x, panel.log_y);
        for run in &runs {
            chart
                .draw_series(LineSeries::new(run.iter().copied(), style))
                .at(path)?;
        }
        // Dots for marked panels and for isolated points a line cannot show.
        let dots = runs
            .iter()
            .filter(|r| opts.markers || r.len() == 1)
            .flat_map(|r| r.iter().copied());
        let drawn = chart
            .draw_series(dots.map(|p| Circle::new(p, 3, palette(k).filled())))
            .at(path)?;
        if !s.name.is_empty() {
            named = true;
            let markers = opts.markers;
            drawn.label(&s.name).legend(move |(x, y)| {
                let line = PathElement::new(vec![(x, y), (x + 22, y)], style);
                let dot = Circle::new((x + 11, y), if markers { 3 } else { 0 }, style.filled());
                EmptyElement::at((0, 0)) + line + dot
            });
        }
    }
    if named {
        let corner = legend_corner(panel, opts, &chart);
        chart
            .configure_series_labels()
            .position(corner)
            .label_font(font(13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .margin(8)
            .draw()
            .at(path)?;
    }
    Ok(Frame::of(&chart))
}

/// The corner of the plot holding the fewest data points, for the legend.
fn legend_corner<X, Y>(
    panel: &Panel,
    opts: &Opts<'_>,
    chart: &ChartContext<'_, BitMapBackend<'_>, Cartesian2d<X, Y>>,
) -> SeriesLabelPosition
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (px, py) = chart.plotting_area().get_pixel_range();
    let (w, h) = ((px.end - px.start) as f64, (py.end - py.start) as f64);
    let mut counts = [0usize; 4]; // UR, UL, LR, LL
    for s in &panel.series {
        for run in finite_runs(&s.points, opts.log_x, panel.log_y) {
            for p in run {
                let (x, y) = chart.backend_coord(&p);
                let fx = (x - px.start) as f64 / w;
                let fy = (y - py.start) as f64 / h;
                let (right, left) = (fx > 0.55, fx < 0.45);
                let (top, bottom) = (fy < 0.4, fy > 0.6);
                counts[0] += (right && top) as usize;
                counts[1] += (left && top) as usize;
                counts[2] += (right && bottom) as usize;
                counts[3] += (left && bottom) as usize;
            }
        }
    }
    let best = (0..4).min_by_key(|&k| counts[k]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}
