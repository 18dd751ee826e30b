//! Grouped bar chart with error bars, for the results table: one group per
//! dataset, one bar per setting, each bar at its mean with a whisker from
//! `mean - std` to `mean + std`.
//!
//! Group `g` is centred at `x = g`; its bars share the middle 80 % of the
//! unit interval. Group labels too wide for their slot are wrapped at `-`,
//! `_` and spaces.

use super::{
    Drawn, Frame, MarkFn, axis_range, canvas, finite_range, font, legend_row, palette, tick,
};
use anyhow::{Result, bail};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Grouped bars: `means[g][s]` is setting `s` on group `g`.
#[derive(Clone, Debug, PartialEq)]
pub struct BarChart {
    /// Figure title (none when empty).
    pub title: String,
    /// y axis label, e.g. "normalised score".
    pub y_label: String,
    /// Group (dataset) names, one per row of `means`.
    pub groups: Vec<String>,
    /// Setting (column) names, one per bar in a group; the legend.
    pub settings: Vec<String>,
    /// Bar heights; a non-finite mean leaves its bar out.
    pub means: Vec<Vec<f64>>,
    /// Standard deviations, same shape as `means`, or empty for no error
    /// bars; a non-finite std leaves its whisker out.
    pub stds: Vec<Vec<f64>>,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

impl Default for BarChart {
    fn default() -> Self {
        BarChart {
            title: String::new(),
            y_label: String::new(),
            groups: Vec::new(),
            settings: Vec::new(),
            means: Vec::new(),
            stds: Vec::new(),
            width: 1200,
            height: 560,
        }
    }
}

/// Writes the bar chart `fig` to the PNG file `path`.
pub fn bar_chart(path: impl AsRef<Path>, fig: &BarChart) -> Result<()> {
    super::atomic_figure(path.as_ref(), |tmp| render(tmp, fig).map(|_| ()))
}

/// Bar `s` of group `g` spans `[left, right]` in data x.
pub(crate) fn bar_span(g: usize, s: usize, n_settings: usize) -> (f64, f64) {
    let w = 0.8 / n_settings.max(1) as f64;
    let left = g as f64 - 0.4 + s as f64 * w;
    (left + 0.06 * w, left + 0.94 * w)
}

/// Checks the table's shape.
fn check(path: &Path, fig: &BarChart) -> Result<()> {
    let (ng, ns) = (fig.groups.len(), fig.settings.len());
    if ng == 0 || ns == 0 {
        bail!(
            "bar chart {}: needs at least one group and one setting",
            path.display()
        );
    }
    if fig.means.len() != ng {
        bail!(
            "bar chart {}: {} groups but {} rows of means",
            path.display(),
            ng,
            fig.means.len()
        );
    }
    if !fig.stds.is_empty() && fig.stds.len() != ng {
        bail!(
            "bar chart {}: {} groups but {} rows of stds",
            path.display(),
            ng,
            fig.stds.len()
        );
    }
    for (g, row) in fig.means.iter().enumerate() {
        let std_len = fig.stds.get(g).map_or(ns, |r| r.len());
        if row.len() != ns || std_len != ns {
            bail!(
                "bar chart {}: group {:?} has {} means and {} stds for {} settings",
                path.display(),
                fig.groups[g],
                row.len(),
                std_len,
                ns
            );
        }
    }
    Ok(())
}

/// Draws [`bar_chart`]; returns the plot's frame.
pub(crate) fn render(path: &Path, fig: &BarChart) -> Result<Frame> {
    check(path, fig)?;
    let (ng, ns) = (fig.groups.len(), fig.settings.len());
    let root = canvas(path, (fig.width, fig.height))?;
    let area = if fig.title.is_empty() {
        root.clone()
    } else {
        root.titled(&fig.title, font(22)).at(path)?
    };
    let (legend, body) = area.split_vertically(36);

    let std = |g: usize, s: usize| fig.stds.get(g).map_or(f64::NAN, |r| r[s]).abs();
    let ends = (0..ng).flat_map(|g| {
        (0..ns).flat_map(move |s| {
            let (m, d) = (fig.means[g][s], std(g, s));
            let d = if d.is_finite() { d } else { 0.0 };
            [m - d, m + d]
        })
    });
    let (lo, hi) = finite_range(ends.chain([0.0]), false).unwrap_or((0.0, 1.0));
    let (y0, y1) = axis_range(Some((lo, hi)), false, 0.05);
    let (y0, y1) = (
        if lo >= 0.0 { 0.0 } else { y0 },
        if hi <= 0.0 { 0.0 } else { y1 },
    );

    let label_lines: i32 = 3;
    let mut chart = ChartBuilder::on(&body)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(12 + 18 * label_lines)
        .y_label_area_size(if fig.y_label.is_empty() { 50 } else { 72 })
        .build_cartesian_2d(-0.5f64..(ng as f64 - 0.5), y0..y1)
        .at(path)?;
    let fmt = |v: &f64| tick(*v);
    let mut mesh = chart.configure_mesh();
    mesh.disable_x_mesh()
        .x_labels(0)
        .y_labels(8)
        .y_label_formatter(&fmt)
        .label_style(font(13))
        .axis_desc_style(font(15))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215));
    if !fig.y_label.is_empty() {
        mesh.y_desc(&fig.y_label);
    }
    mesh.draw().at(path)?;

    for g in 0..ng {
        for s in 0..ns {
            let m = fig.means[g][s];
            if !m.is_finite() {
                continue;
            }
            let (l, r) = bar_span(g, s, ns);
            chart
                .draw_series([Rectangle::new([(l, 0.0), (r, m)], palette(s).filled())])
                .at(path)?;
            let d = std(g, s);
            if d.is_finite() && d > 0.0 {
                let (c, cap) = (0.5 * (l + r), 0.25 * (r - l));
                let st = BLACK.stroke_width(1);
                for seg in [
                    [(c, m - d), (c, m + d)],
                    [(c - cap, m - d), (c + cap, m - d)],
                    [(c - cap, m + d), (c + cap, m + d)],
                ] {
                    chart
                        .draw_series([PathElement::new(seg.to_vec(), st)])
                        .at(path)?;
                }
            }
        }
    }
    if y0 < 0.0 {
        chart
            .draw_series([PathElement::new(
                vec![(-0.5, 0.0), (ng as f64 - 0.5, 0.0)],
                BLACK.stroke_width(1),
            )])
            .at(path)?;
    }

    // Group labels under the axis, wrapped to the group's width.
    let style = font(14);
    let slot = {
        let a = chart.backend_coord(&(0.0, y0)).0;
        let b = chart.backend_coord(&(1.0, y0)).0;
        (b - a - 6).max(20) as u32
    };
    for (g, name) in fig.groups.iter().enumerate() {
        let (cx, cy) = chart.backend_coord(&(g as f64, y0));
        let lines = wrap(name, slot, |t| {
            root.estimate_text_size(t, &style).map_or(0, |d| d.0)
        });
        for (i, line) in lines.iter().take(label_lines as usize).enumerate() {
            let st = style.pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(line.clone(), (cx, cy + 8 + 18 * i as i32), st))
                .at(path)?;
        }
    }

    let entries: Vec<(MarkFn<'_>, String)> = fig
        .settings
        .iter()
        .enumerate()
        .map(|(s, name)| {
            let mark: MarkFn<'_> = Box::new(move |a, (x, y)| {
                a.draw(&Rectangle::new(
                    [(x - 9, y - 6), (x + 9, y + 6)],
                    palette(s).filled(),
                ))
                .at(path)
            });
            (mark, name.clone())
        })
        .collect();
    legend_row(path, &legend, &entries)?;
    let frame = Frame::of(&chart);
    root.present().at(path)?;
    Ok(frame)
}

/// Splits `text` into lines no wider than `width` (as measured by
/// `measure`), breaking after `-` or `_` or at spaces; a single word wider
/// than `width` stays whole.
fn wrap(text: &str, width: u32, measure: impl Fn(&str) -> u32) -> Vec<String> {
    // Pieces keep their trailing separator ('-', '_'; spaces are dropped).
    let mut pieces: Vec<String> = Vec::new();
    let mut cur = String::new();
    for c in text.chars() {
        if c == ' ' {
            if !cur.is_empty() {
                pieces.push(std::mem::take(&mut cur));
            }
            continue;
        }
        cur.push(c);
        if c == '-' || c == '_' {
            pieces.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        pieces.push(cur);
    }
    let mut lines: Vec<String> = Vec::new();
    for p in pieces {
        match lines.last_mut() {
            Some(last) => {
                let sep = if last.ends_with(['-', '_']) { "" } else { " " };
                let joined = format!("{last}{sep}{p}");
                if measure(&joined) <= width {
                    *last = joined;
                } else {
                    lines.push(p);
                }
            }
            None => lines.push(p),
        }
    }
    lines
}
