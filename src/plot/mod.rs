//! PNG figures written by `dac`, drawn with plotters' bitmap backend.
//!
//! Videos ([`VideoWriter`]: GIF or mp4, a frame at a time) and the text
//! written on their frames ([`caption`]) live here too.
//!
//! Four figure types, each a plain-data struct and one function
//! `fn(path, &Figure) -> anyhow::Result<()>`:
//!
//! * [`bandit_figure`]: the paper's Figure-2 picture for the 2-D bandit, one
//!   panel per learner on `[-1,1]^2` with the behaviour data coloured by
//!   reward, the learner's samples, optional dashed contours of a scalar field
//!   (the critic) and the target point;
//! * [`curves_figure`]: training curves in vertically stacked panels sharing
//!   the step axis;
//! * [`bar_chart`]: grouped bars with `mean ± std` error bars;
//! * [`line_plot_grid`]: a grid of small x/y panels (benchmark sweeps).
//!
//! Contours come from marching squares ([`contour_segments`],
//! [`contour_lines`]), a pure function of a [`Grid`].
//!
//! Text is drawn with ab_glyph from a TrueType file read at run time (once,
//! see [`ensure_font`]): `$DAC_FONT` if set, else Debian's DejaVu Sans
//! (package fonts-dejavu-core, installed by `scripts/setup.sh`).
//!
//! Non-finite values in any series are skipped (a line is broken at them);
//! empty series draw nothing but keep their legend entry.

mod bandit;
mod bars;
mod contour;
mod curves;
#[cfg(test)]
mod tests;
mod video;

pub use bandit::{BanditFigure, BanditPanel, Behaviour, SampleSet, bandit_figure};
pub use bars::{BarChart, bar_chart};
pub use contour::{Grid, contour_levels, contour_lines, contour_segments};
pub use curves::{CurvesFigure, LineGrid, Panel, Series, curves_figure, line_plot_grid};
pub use video::{NO_FFMPEG_HINT, VideoFormat, VideoWriter, caption};

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The font used when `$DAC_FONT` is not set (Debian's fonts-dejavu-core).
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// The font family name all figures ask plotters for.
const FAMILY: &str = "sans-serif";

/// Font bytes, read and registered with plotters once per process.
static FONT: OnceLock<&'static [u8]> = OnceLock::new();

/// Reads the font file (`$DAC_FONT`, else [`DEFAULT_FONT`]) and registers it
/// with plotters as "sans-serif". Called by every figure function; cheap
/// after the first success. A missing or invalid file is an error naming the
/// file, never a panic.
pub fn ensure_font() -> Result<()> {
    if FONT.get().is_some() {
        return Ok(());
    }
    let path: PathBuf = match std::env::var_os("DAC_FONT") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(DEFAULT_FONT),
    };
    let bytes = std::fs::read(&path).map_err(|e| {
        anyhow!(
            "font file {} is missing or unreadable ({e}); run `bash scripts/setup.sh` \
             (installs fonts-dejavu-core) or set DAC_FONT to a .ttf file",
            path.display()
        )
    })?;
    // plotters keeps a `&'static` reference to the font data; the bytes live
    // for the rest of the process.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font(FAMILY, FontStyle::Normal, bytes).map_err(|_| {
        anyhow!(
            "font file {} is not a TrueType/OpenType font; run `bash scripts/setup.sh` \
             or set DAC_FONT to a .ttf file",
            path.display()
        )
    })?;
    let _ = FONT.set(bytes);
    Ok(())
}

/// A text style of the registered font at `size` pixels.
fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&BLACK)
}

/// Line colours for series and bars (a ten-colour qualitative palette).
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

/// The `i`-th palette colour (cycling).
fn palette(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Sequential colour map (dark purple, blue, teal, green, yellow) at
/// `t` in `[0, 1]`, linear between five anchors.
fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * (STOPS.len() - 1) as f64;
    let k = (s.floor() as usize).min(STOPS.len() - 2);
    let u = s - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |x: f64, y: f64| (x + u * (y - x)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Where a panel with linear axes drew its data: the backend pixels of two
/// opposite corners of its data range. Used by tests to find a data point.
#[derive(Clone, Debug)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) struct Frame {
    /// Data corners `(x0, y0)` and `(x1, y1)`.
    pub x: (f64, f64),
    pub y: (f64, f64),
    /// Their backend pixels.
    pub p0: (i32, i32),
    pub p1: (i32, i32),
}

#[cfg_attr(not(test), allow(dead_code))]
impl Frame {
    fn of<X, Y>(chart: &ChartContext<'_, BitMapBackend<'_>, Cartesian2d<X, Y>>) -> Frame
    where
        X: plotters::coord::ranged1d::Ranged<ValueType = f64>
            + plotters::coord::ranged1d::ValueFormatter<f64>,
        Y: plotters::coord::ranged1d::Ranged<ValueType = f64>
            + plotters::coord::ranged1d::ValueFormatter<f64>,
    {
        let (xr, yr) = (chart.x_range(), chart.y_range());
        Frame {
            x: (xr.start, xr.end),
            y: (yr.start, yr.end),
            p0: chart.backend_coord(&(xr.start, yr.start)),
            p1: chart.backend_coord(&(xr.end, yr.end)),
        }
    }

    /// Backend pixel of data point `(x, y)` (linear axes).
    pub fn to_pixel(&self, x: f64, y: f64) -> (i32, i32) {
        let fx = (x - self.x.0) / (self.x.1 - self.x.0);
        let fy = (y - self.y.0) / (self.y.1 - self.y.0);
        let px = self.p0.0 as f64 + fx * (self.p1.0 - self.p0.0) as f64;
        let py = self.p0.1 as f64 + fy * (self.p1.1 - self.p0.1) as f64;
        (px.round() as i32, py.round() as i32)
    }
}

/// Draws a figure with `draw` into a temporary `.png` beside `path` and
/// renames it over `path` ([`crate::atomic`]): a full disk or a kill leaves
/// the old figure, never a truncated one.
fn atomic_figure(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating directory {} for a figure", dir.display()))?;
    }
    // The temporary name means nothing to the user: name the figure.
    let shown = path.display().to_string();
    let named = |tmp: &Path| {
        draw(tmp).map_err(|e| {
            anyhow!(
                "{}",
                format!("{e:#}").replace(&tmp.display().to_string(), &shown)
            )
        })
    };
    crate::atomic::write_atomic_keeping_extension(path, named).map_err(|e| {
        let text = format!("{e:#}");
        if text.contains(&shown) {
            anyhow!(text)
        } else {
            anyhow!("{shown}: {text}")
        }
    })
}

/// Opens a white canvas of `size` pixels writing to `path` (creating the
/// parent directory), after checking the font and the size.
fn canvas(path: &Path, size: (u32, u32)) -> Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    ensure_font()?;
    if size.0 < 50 || size.1 < 50 || size.0 > 20_000 || size.1 > 20_000 {
        bail!(
            "figure {}: size {}x{} pixels is out of range (50..=20000)",
            path.display(),
            size.0,
            size.1
        );
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating directory {} for a figure", dir.display()))?;
    }
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).at(path)?;
    Ok(root)
}

/// Turns a plotters error into a one-line error naming the figure.
fn draw_err(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    let text = e.to_string();
    // plotters shows a failed write of the PNG as the Debug form of the
    // image crate's I/O error; its message is the quoted text in it.
    if let Some(io) = text.split_once("IoError(").map(|(_, rest)| rest)
        && let Some(msg) = io.split('"').nth(1)
    {
        return anyhow!("writing figure {}: {msg}", path.display());
    }
    anyhow!("drawing figure {}: {text}", path.display())
}

/// Compact tick label: `0`, `0.25`, `1500`, `20k`, `1.5M`, `1e-4`.
fn tick(v: f64) -> String {
    if v.is_nan() {
        return "nan".into();
    }
    let a = v.abs();
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { format!("{v}") };
    }
    let trim = |s: String| -> String {
        let t = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        if t == "-0" { "0".into() } else { t.into() }
    };
    if !(1e-3..1e9).contains(&a) {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{e}", trim(m.to_string()));
    }
    if a >= 1e6 {
        return format!("{}M", trim(format!("{:.2}", v / 1e6)));
    }
    if a >= 1e4 {
        return format!("{}k", trim(format!("{:.2}", v / 1e3)));
    }
    trim(format!("{v:.4}"))
}

/// `(min, max)` of the finite values (and, if `positive`, only those > 0);
/// `None` if there are none.
fn finite_range(values: impl Iterator<Item = f64>, positive: bool) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite() && (!positive || *v > 0.0))
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// An axis range around `r` that plotters can draw: a default when there
/// is no data, widened when it is a single value, padded by `pad` of its
/// width (multiplicatively for log axes).
fn axis_range(r: Option<(f64, f64)>, log: bool, pad: f64) -> (f64, f64) {
    match (r, log) {
        (None, false) => (0.0, 1.0),
        (None, true) => (1.0, 10.0),
        (Some((lo, hi)), false) => {
            if hi - lo <= 1e-12 * lo.abs().max(1.0) {
                let d = 0.5 * lo.abs().max(1.0);
                (lo - d, hi + d)
            } else {
                let d = pad * (hi - lo);
                (lo - d, hi + d)
            }
        }
        (Some((lo, hi)), true) => {
            let (l, h) = (lo.log10(), hi.log10());
            let (l, h) = if h - l < 1e-9 {
                (l - 0.5, h + 0.5)
            } else {
                (l - pad * (h - l), h + pad * (h - l))
            };
            (10f64.powf(l), 10f64.powf(h))
        }
    }
}

/// Runs of consecutive points with finite coordinates (and positive ones on
/// log axes): a line is broken wherever a value is missing.
fn finite_runs(points: &[(f64, f64)], log_x: bool, log_y: bool) -> Vec<Vec<(f64, f64)>> {
    let ok = |&(x, y): &(f64, f64)| {
        x.is_finite() && y.is_finite() && (!log_x || x > 0.0) && (!log_y || y > 0.0)
    };
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for p in points {
        if ok(p) {
            cur.push(*p);
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Rows and columns of a grid of `n` panels with at most `columns` per row.
fn grid_shape(n: usize, columns: usize) -> (usize, usize) {
    let cols = columns.clamp(1, n.max(1));
    (n.div_ceil(cols), cols)
}

/// Attaches the figure path to a plotters error.
trait Drawn<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T, E: std::fmt::Display> Drawn<T> for std::result::Result<T, E> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| draw_err(path, e))
    }
}

/// Draws a legend mark with its centre at a pixel of the legend area.
type MarkFn<'a> =
    Box<dyn Fn(&DrawingArea<BitMapBackend<'_>, Shift>, (i32, i32)) -> Result<()> + 'a>;

/// A one-row legend centred in `area`: each entry is a mark and its text.
fn legend_row(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    entries: &[(MarkFn<'_>, String)],
) -> Result<()> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let style = font(14);
    let (w, h) = area.dim_in_pixel();
    let widths: Vec<i32> = entries
        .iter()
        .map(|(_, s)| area.estimate_text_size(s, &style).map(|d| d.0 as i32 + 52))
        .collect::<std::result::Result<_, _>>()
        .at(path)?;
    let total: i32 = widths.iter().sum::<i32>() - 20;
    let mut x = ((w as i32 - total) / 2).max(8);
    let y = h as i32 / 2;
    for ((mark, text), dx) in entries.iter().zip(widths) {
        mark(area, (x + 11, y))?;
        let st = style.pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(text.clone(), (x + 28, y), st))
            .at(path)?;
        x += dx;
    }
    Ok(())
}
