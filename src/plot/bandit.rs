//! The paper's Figure-2 picture for the 2-D bandit (docs/ALGORITHM.md
//! section 8): panels on `[-e, e]^2` (e = [`BanditFigure::extent`]), each
//! showing behaviour actions as dots coloured by reward, one or more sets
//! of sampled actions with their own markers, optional dashed contours of a
//! scalar field (the soft learner's critic) and the target action. The
//! default layout has one panel per learner over shared behaviour data; the
//! paper's has one panel per dataset, each with its own behaviour data and
//! the hard, denoised and soft samples overlaid. A colour bar explains the
//! reward colours and a legend strip under the panels names every mark.
//!
//! Reward colours are scaled between the 2nd and 98th percentiles of the
//! finite rewards, so a few noisy rewards do not wash the map out.

use super::{
    Drawn, Frame, MarkFn, canvas, colormap, contour_levels, contour_lines, font, grid_shape,
    legend_row, tick,
};
use crate::plot::Grid;
use anyhow::{Result, bail};
use plotters::coord::CoordTranslate;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One set of sampled actions drawn with one marker.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SampleSet {
    /// Marker shape and colour index (the learner's index: 0 bc, 1 hard,
    /// 2 denoised, 3 soft).
    pub style: usize,
    /// Legend label, e.g. "soft guidance".
    pub label: String,
    /// The sampled actions.
    pub points: Vec<(f64, f64)>,
}

/// Behaviour actions and their rewards (the dots).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Behaviour {
    /// Behaviour actions.
    pub points: Vec<(f64, f64)>,
    /// Reward of each (same length as `points`).
    pub rewards: Vec<f64>,
}

/// One panel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BanditPanel {
    /// Panel title, e.g. "BC", "hard", "denoised", "soft", "dataset 2".
    pub title: String,
    /// The sample sets, drawn in order.
    pub sets: Vec<SampleSet>,
    /// A scalar field drawn as dashed contours (e.g. the critic's Q on a grid).
    pub contour: Option<Grid>,
    /// This panel's behaviour data, in place of the figure's.
    pub behaviour: Option<Behaviour>,
}

/// The whole bandit figure: shared behaviour data and one panel per learner.
#[derive(Clone, Debug, PartialEq)]
pub struct BanditFigure {
    /// Figure title (none when empty).
    pub title: String,
    /// Behaviour data of panels that have none of their own.
    pub behaviour: Behaviour,
    /// The panels, filled row by row.
    pub panels: Vec<BanditPanel>,
    /// The target action, marked with a star; the paper's is (0.4, -0.4).
    pub target: (f64, f64),
    /// Panels per row.
    pub columns: usize,
    /// Number of contour levels per panel.
    pub contour_levels: usize,
    /// Half-width of every panel's square: axes from -extent to extent.
    pub extent: f64,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

impl Default for BanditFigure {
    fn default() -> Self {
        BanditFigure {
            title: String::new(),
            behaviour: Behaviour::default(),
            panels: Vec::new(),
            target: (0.4, -0.4),
            columns: 4,
            contour_levels: 7,
            extent: 1.0,
            width: 1400,
            height: 440,
        }
    }
}

impl BanditFigure {
    /// Sets `width` and `height` so that each panel's square is about
    /// `panel_px` pixels, leaving room for the title, the colour bar and the
    /// legend.
    pub fn with_square_panels(mut self, panel_px: u32) -> Self {
        let (rows, cols) = grid_shape(self.panels.len(), self.columns);
        let title = if self.title.is_empty() { 0 } else { 34 };
        self.width = cols as u32 * (panel_px + 50) + 110;
        self.height = rows as u32 * (panel_px + 60) + 40 + title;
        self
    }
}

/// Marker colours of the learners (kept apart from the reward colour map).
const LEARNER: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(227, 119, 194),
    RGBColor(140, 86, 75),
];

/// Colour of learner `k`'s samples.
pub(crate) fn learner_colour(k: usize) -> RGBColor {
    LEARNER[k % LEARNER.len()]
}

/// Colour of the dashed contours.
const CONTOUR: RGBColor = RGBColor(50, 50, 50);

/// Writes the bandit figure `fig` to the PNG file `path`.
pub fn bandit_figure(path: impl AsRef<Path>, fig: &BanditFigure) -> Result<()> {
    super::atomic_figure(path.as_ref(), |tmp| render(tmp, fig).map(|_| ()))
}

/// Draws [`bandit_figure`]; returns each panel's frame.
pub(crate) fn render(path: &Path, fig: &BanditFigure) -> Result<Vec<Frame>> {
    if fig.panels.is_empty() {
        bail!("bandit figure {}: no panels", path.display());
    }
    let behaviours: Vec<&Behaviour> = fig
        .panels
        .iter()
        .map(|p| p.behaviour.as_ref().unwrap_or(&fig.behaviour))
        .collect();
    for (p, b) in fig.panels.iter().zip(&behaviours) {
        if b.points.len() != b.rewards.len() {
            bail!(
                "bandit figure {}: panel {:?} has {} behaviour points but {} rewards",
                path.display(),
                p.title,
                b.points.len(),
                b.rewards.len()
            );
        }
    }
    if !(fig.extent.is_finite() && fig.extent > 0.0) {
        bail!(
            "bandit figure {}: extent must be positive, got {}",
            path.display(),
            fig.extent
        );
    }
    for p in &fig.panels {
        if let Some(g) = &p.contour {
            g.check()
                .map_err(|e| anyhow::anyhow!("bandit panel {:?}: {e}", p.title))?;
        }
    }
    let root = canvas(path, (fig.width, fig.height))?;
    let area = if fig.title.is_empty() {
        root.clone()
    } else {
        root.titled(&fig.title, font(22)).at(path)?
    };
    let (w, h) = area.dim_in_pixel();
    let (body, legend) = area.split_vertically(h.saturating_sub(40));
    let (panels_area, bar_area) = body.split_horizontally(w.saturating_sub(110));

    let finite_dots = |b: &Behaviour| -> Vec<((f64, f64), f64)> {
        b.points
            .iter()
            .zip(&b.rewards)
            .filter(|(p, r)| p.0.is_finite() && p.1.is_finite() && r.is_finite())
            .map(|(p, r)| (*p, *r))
            .collect()
    };
    let dots: Vec<Vec<((f64, f64), f64)>> = behaviours.iter().map(|b| finite_dots(b)).collect();
    // One colour scale for the whole figure.
    let (lo, hi) = reward_scale(dots.iter().flatten().map(|d| d.1).collect());

    let (rows, cols) = grid_shape(fig.panels.len(), fig.columns);
    let mut frames = Vec::new();
    for (k, (panel, sub)) in fig
        .panels
        .iter()
        .zip(&panels_area.split_evenly((rows, cols)))
        .enumerate()
    {
        frames.push(draw_panel(path, sub, fig, panel, &dots[k], (lo, hi))?);
    }
    colour_bar(path, &bar_area, (lo, hi))?;
    legend_strip(path, &legend, fig)?;
    root.present().at(path)?;
    Ok(frames)
}

/// The reward range of the colour map: 2nd to 98th percentile.
fn reward_scale(mut r: Vec<f64>) -> (f64, f64) {
    if r.is_empty() {
        return (0.0, 1.0);
    }
    r.sort_by(f64::total_cmp);
    let q = |f: f64| r[((r.len() - 1) as f64 * f).round() as usize];
    let (lo, hi) = (q(0.02), q(0.98));
    if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    }
}

/// Draws one learner's panel.
fn draw_panel(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    fig: &BanditFigure,
    panel: &BanditPanel,
    dots: &[((f64, f64), f64)],
    (lo, hi): (f64, f64),
) -> Result<Frame> {
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, font(18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(42)
        .build_cartesian_2d(-fig.extent..fig.extent, -fig.extent..fig.extent)
        .at(path)?;
    let fmt = |v: &f64| tick(*v);
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style(font(12))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(220, 220, 220))
        .draw()
        .at(path)?;
    chart
        .draw_series(
            dots.iter()
                .map(|&(p, r)| Circle::new(p, 2, colormap((r - lo) / (hi - lo)).filled())),
        )
        .at(path)?;
    if let Some(grid) = &panel.contour {
        for level in contour_levels(grid, fig.contour_levels) {
            for line in contour_lines(grid, level) {
                chart
                    .draw_series(DashedLineSeries::new(line, 6, 4, CONTOUR.stroke_width(1)))
                    .at(path)?;
            }
        }
    }
    let plot = chart.plotting_area();
    for set in &panel.sets {
        for &p in set
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
        {
            marker(plot, set.style, p, learner_colour(set.style)).at(path)?;
        }
    }
    let t = fig.target;
    if t.0.is_finite() && t.1.is_finite() {
        plot.draw(&(EmptyElement::at(t) + star(9.0))).at(path)?;
    }
    Ok(Frame::of(&chart))
}

/// Draws learner `k`'s marker shape at `at`: triangle, circle, square or
/// diamond.
fn marker<CT: CoordTranslate>(
    area: &DrawingArea<BitMapBackend<'_>, CT>,
    k: usize,
    at: CT::From,
    colour: RGBColor,
) -> std::result::Result<(), impl std::fmt::Display>
where
    CT::From: Clone,
{
    let st = colour.filled();
    match k % 4 {
        0 => area.draw(&TriangleMarker::new(at, 6, st)),
        1 => area.draw(&Circle::new(at, 4, st)),
        2 => area.draw(&(EmptyElement::at(at) + Rectangle::new([(-4, -4), (4, 4)], st))),
        _ => area.draw(
            &(EmptyElement::at(at) + Polygon::new(vec![(0, -6), (5, 0), (0, 6), (-5, 0)], st)),
        ),
    }
}

/// A filled black five-pointed star of outer radius `r` pixels, centred on
/// the origin.
fn star(r: f64) -> Polygon<(i32, i32)> {
    let pts: Vec<(i32, i32)> = (0..10)
        .map(|i| {
            let rad = if i % 2 == 0 { r } else { 0.42 * r };
            let a = std::f64::consts::PI * (i as f64 / 5.0 - 0.5);
            (
                (rad * a.cos()).round() as i32,
                (rad * a.sin()).round() as i32,
            )
        })
        .collect();
    Polygon::new(pts, BLACK.filled())
}

/// The vertical colour bar of the reward scale.
fn colour_bar(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    (lo, hi): (f64, f64),
) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .caption("reward", font(14))
        .margin_top(20)
        .margin_bottom(38)
        .margin_left(14)
        .margin_right(4)
        .right_y_label_area_size(50)
        .build_cartesian_2d(0f64..1f64, lo..hi)
        .at(path)?;
    let fmt = |v: &f64| tick(*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&fmt)
        .label_style(font(12))
        .draw()
        .at(path)?;
    let n = 100;
    chart
        .draw_series((0..n).map(|i| {
            let a = lo + (hi - lo) * i as f64 / n as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
            let c = colormap((i as f64 + 0.5) / n as f64);
            Rectangle::new([(0.0, a), (1.0, b)], c.filled())
        }))
        .at(path)?;
    Ok(())
}

/// The legend under the panels: behaviour dots, target, contours (if any
/// panel has them) and each learner's marker.
fn legend_strip(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    fig: &BanditFigure,
) -> Result<()> {
    let mut entries: Vec<(MarkFn<'_>, String)> = vec![
        (
            Box::new(|a, at| a.draw(&Circle::new(at, 3, colormap(0.5).filled())).at(path)),
            "behaviour data (colour = reward)".into(),
        ),
        (
            Box::new(|a, at| a.draw(&(EmptyElement::at(at) + star(8.0))).at(path)),
            format!("target ({}, {})", tick(fig.target.0), tick(fig.target.1)),
        ),
    ];
    if fig.panels.iter().any(|p| p.contour.is_some()) {
        entries.push((
            Box::new(|a, (x, y)| {
                for s in [-11, -2, 7] {
                    a.draw(&PathElement::new(
                        vec![(x + s, y), (x + s + 5, y)],
                        CONTOUR.stroke_width(1),
                    ))
                    .at(path)?;
                }
                Ok(())
            }),
            "critic contours".into(),
        ));
    }
    let mut seen: Vec<(usize, &str)> = Vec::new();
    for set in fig.panels.iter().flat_map(|p| &p.sets) {
        if !seen.contains(&(set.style, set.label.as_str())) {
            seen.push((set.style, set.label.as_str()));
        }
    }
    for (k, label) in seen {
        entries.push((
            Box::new(move |a, at| marker(a, k, at, learner_colour(k)).at(path)),
            format!("{label} samples"),
        ));
    }
    legend_row(path, area, &entries)
}
