//! Unit tests: marching squares against known fields, and rendered figures
//! decoded back to pixels, checked where known data must (and must not)
//! have been drawn.

use super::bandit::learner_colour;
use super::*;
use image::RgbImage;
use std::path::PathBuf;

/// A temporary output file, removed when dropped.
struct Tmp(PathBuf);

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Tmp {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

fn tmp(name: &str) -> Tmp {
    let dir = std::env::temp_dir();
    Tmp(dir.join(format!("dac-plot-unit-{}-{name}", std::process::id())))
}

fn load(path: &Path) -> RgbImage {
    image::open(path).unwrap().to_rgb8()
}

/// Pixels of exactly colour `c` in the square of half-side `r` around `at`.
fn count(img: &RgbImage, at: (i32, i32), r: i32, c: RGBColor) -> usize {
    let mut n = 0;
    for y in at.1 - r..=at.1 + r {
        for x in at.0 - r..=at.0 + r {
            if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                n += (img.get_pixel(x as u32, y as u32).0 == [c.0, c.1, c.2]) as usize;
            }
        }
    }
    n
}

/// Pixels within `tol` (per channel) of colour `c` around `at`.
fn count_near(img: &RgbImage, at: (i32, i32), r: i32, c: RGBColor, tol: i32) -> usize {
    let mut n = 0;
    for y in at.1 - r..=at.1 + r {
        for x in at.0 - r..=at.0 + r {
            if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                let p = img.get_pixel(x as u32, y as u32).0;
                let d = [c.0, c.1, c.2]
                    .iter()
                    .zip(p)
                    .map(|(a, b)| (*a as i32 - b as i32).abs())
                    .max()
                    .unwrap();
                n += (d <= tol) as usize;
            }
        }
    }
    n
}

// ---------------------------------------------------------------- contours

#[test]
fn circle_contour_points_lie_on_the_level_set() {
    let g = Grid::sample((-1.0, 1.0), (-1.0, 1.0), 81, 81, |x, y| x * x + y * y);
    for level in [0.09, 0.25, 0.64] {
        let segs = contour_segments(&g, level);
        assert!(segs.len() > 40, "level {level}: {} segments", segs.len());
        let mut octants = [0usize; 8];
        for &(a, b) in &segs {
            for p in [a, b] {
                let r = (p.0 * p.0 + p.1 * p.1).sqrt();
                assert!(
                    (r - level.sqrt()).abs() < 1e-3,
                    "level {level}: point {p:?} at radius {r}"
                );
                let ang = p.1.atan2(p.0) + std::f64::consts::PI;
                octants[((ang / (std::f64::consts::PI / 4.0)) as usize).min(7)] += 1;
            }
        }
        assert!(
            octants.iter().all(|&n| n > 0),
            "not all around: {octants:?}"
        );
        // Chained, the circle is one closed polyline through every segment.
        let lines = contour_lines(&g, level);
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0].len(), segs.len() + 1);
        assert_eq!(lines[0].first(), lines[0].last());
    }
    assert!(contour_segments(&g, 3.0).is_empty());
    assert!(contour_segments(&g, -0.1).is_empty());
}

#[test]
fn levels_are_evenly_spaced_inside_the_range() {
    let g = Grid::sample((0.0, 1.0), (0.0, 1.0), 5, 5, |x, y| 2.0 * x + 2.0 * y);
    let lv = contour_levels(&g, 3);
    assert_eq!(lv.len(), 3);
    for (l, want) in lv.iter().zip([1.0, 2.0, 3.0]) {
        assert!((l - want).abs() < 1e-12, "{lv:?}");
    }
    let flat = Grid::sample((0.0, 1.0), (0.0, 1.0), 3, 3, |_, _| 1.0);
    assert!(contour_levels(&flat, 4).is_empty());
}

#[test]
fn saddle_crossings_are_exact_on_the_axes() {
    // f = x y on a grid offset so no vertex lies on an axis: every crossing
    // is on an edge where f is linear, so it lands exactly on x = 0 or y = 0.
    let xs: Vec<f64> = (0..10).map(|k| -0.9 + 0.2 * k as f64).collect();
    let g = Grid {
        xs: xs.clone(),
        ys: xs.clone(),
        values: xs
            .iter()
            .flat_map(|&y| xs.iter().map(move |&x| x * y))
            .collect(),
    };
    let segs = contour_segments(&g, 0.0);
    assert_eq!(
        segs.len(),
        8 + 8 + 2,
        "8 cells on each axis + 2 in the saddle"
    );
    for &(a, b) in &segs {
        for p in [a, b] {
            assert!(p.0.abs() < 1e-12 || p.1.abs() < 1e-12, "{p:?} off the axes");
        }
    }
}

#[test]
fn saddle_cell_is_split_by_the_centre_value() {
    // Corners (0,0)=1, (1,0)=-1, (1,1)=1, (0,1)=-1; centre mean 0.
    let g = Grid {
        xs: vec![0.0, 1.0],
        ys: vec![0.0, 1.0],
        values: vec![1.0, -1.0, -1.0, 1.0],
    };
    let nearest = |p: (f64, f64)| -> (i32, i32) { ((p.0 > 0.5) as i32, (p.1 > 0.5) as i32) };
    // Level 0.5 > centre: the high corners (0,0) and (1,1) are cut off.
    let mut cut: Vec<_> = contour_segments(&g, 0.5)
        .iter()
        .map(|&(a, b)| nearest(((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0)))
        .collect();
    cut.sort();
    assert_eq!(cut, vec![(0, 0), (1, 1)]);
    // Level -0.5 < centre: the low corners (1,0) and (0,1) are cut off.
    let mut cut: Vec<_> = contour_segments(&g, -0.5)
        .iter()
        .map(|&(a, b)| nearest(((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0)))
        .collect();
    cut.sort();
    assert_eq!(cut, vec![(0, 1), (1, 0)]);
}

#[test]
fn cells_with_nan_are_skipped_and_bad_grids_give_nothing() {
    let mut g = Grid::sample((0.0, 4.0), (0.0, 4.0), 5, 5, |x, _| x);
    let full = contour_segments(&g, 2.5).len();
    assert_eq!(full, 4);
    g.values[2 * 5 + 3] = f64::NAN; // vertex (3, 2): cells (2..4, 1..3)
    let segs = contour_segments(&g, 2.5);
    assert_eq!(segs.len(), 2, "{segs:?}");
    assert!(
        segs.iter()
            .all(|(a, b)| a.1.max(b.1) <= 1.0 || a.1.min(b.1) >= 3.0)
    );
    g.values.pop();
    assert!(g.check().is_err());
    assert!(contour_segments(&g, 2.5).is_empty());
}

// ------------------------------------------------------------ bandit panels

#[test]
fn bandit_markers_appear_where_the_samples_are_and_nowhere_else() {
    // Field on [-0.5, 0.5]^2 with range [0, 0.5]: one level, 0.25, is the
    // circle of radius 0.5 (clear of the frame, the samples and the target).
    let critic = Grid::sample((-0.5, 0.5), (-0.5, 0.5), 41, 41, |x, y| x * x + y * y);
    let fig = BanditFigure {
        behaviour: Behaviour {
            points: vec![(-0.6, 0.6), (-0.65, 0.55)],
            rewards: vec![-1.0, f64::NAN],
        },
        panels: vec![
            BanditPanel {
                title: "BC".into(),
                sets: vec![set(0, "BC", vec![(0.5, 0.5), (f64::NAN, 0.0)])],
                ..BanditPanel::default()
            },
            BanditPanel {
                title: "soft".into(),
                sets: vec![set(1, "soft", vec![(-0.5, -0.5)])],
                contour: Some(critic),
                behaviour: None,
            },
        ],
        columns: 2,
        contour_levels: 1,
        target: (0.0, 0.0),
        width: 900,
        height: 450,
        ..BanditFigure::default()
    };
    let path = tmp("bandit.png");
    let frames = bandit::render(&path, &fig).unwrap();
    let img = load(&path);
    assert_eq!(img.dimensions(), (900, 450));
    assert_eq!(frames.len(), 2);
    let (bc, soft) = (learner_colour(0), learner_colour(1));
    // BC's triangle at (0.5, 0.5) in panel 0; nothing of it at (-0.5, -0.5).
    assert!(count(&img, frames[0].to_pixel(0.5, 0.5), 3, bc) >= 10);
    assert_eq!(count(&img, frames[0].to_pixel(-0.5, -0.5), 15, bc), 0);
    assert_eq!(count(&img, frames[0].to_pixel(0.0, 0.0), 15, bc), 0);
    // soft's circle at (-0.5, -0.5) in panel 1, not at (0.5, 0.5).
    assert!(count(&img, frames[1].to_pixel(-0.5, -0.5), 3, soft) >= 10);
    assert_eq!(count(&img, frames[1].to_pixel(0.5, 0.5), 15, soft), 0);
    // Panel 1 is to the right of panel 0.
    assert!(frames[1].to_pixel(0.0, 0.0).0 > frames[0].to_pixel(1.0, 0.0).0);
    // The behaviour point with a finite reward is drawn in both panels.
    for f in &frames {
        let at = f.to_pixel(-0.6, 0.6);
        let px = img.get_pixel(at.0 as u32, at.1 as u32).0;
        assert!(px != [255, 255, 255] && px != [0, 0, 0], "{px:?}");
    }
    // Target star: black at the target in both panels.
    for f in &frames {
        assert!(count(&img, f.to_pixel(0.0, 0.0), 2, BLACK) >= 5);
    }
    // Dashed contour on the radius-0.5 circle of panel 1 only: dark pixels near
    // most points of the circle, none near the centre.
    let dark = RGBColor(50, 50, 50);
    let hits = |f: &Frame| {
        (0..100)
            .filter(|k| {
                let a = *k as f64 * std::f64::consts::TAU / 100.0;
                count_near(&img, f.to_pixel(0.5 * a.cos(), 0.5 * a.sin()), 2, dark, 60) > 0
            })
            .count()
    };
    let on_circle = hits(&frames[1]);
    assert!(
        on_circle >= 40,
        "contour near {on_circle}/100 circle points"
    );
    assert_eq!(hits(&frames[0]), 0, "panel 0 has no contour");
    assert_eq!(
        count_near(&img, frames[1].to_pixel(0.0, 0.25), 8, dark, 60),
        0
    );
}

fn set(style: usize, label: &str, points: Vec<(f64, f64)>) -> SampleSet {
    SampleSet {
        style,
        label: label.into(),
        points,
    }
}

#[test]
fn paper_layout_panels_have_their_own_data_and_overlaid_sets() {
    // Two panels on [-1.5, 1.5]^2, each with its own behaviour point; the
    // first overlays two sample sets, one of them beyond [-1, 1].
    let fig = BanditFigure {
        panels: vec![
            BanditPanel {
                title: "dataset 0".into(),
                sets: vec![
                    set(1, "hard", vec![(1.2, -1.2)]),
                    set(3, "soft", vec![(-0.5, 0.5)]),
                ],
                contour: None,
                behaviour: Some(Behaviour {
                    points: vec![(0.5, 0.5)],
                    rewards: vec![-1.0],
                }),
            },
            BanditPanel {
                title: "dataset 1".into(),
                sets: vec![set(3, "soft", vec![(0.0, -1.0)])],
                contour: None,
                behaviour: Some(Behaviour {
                    points: vec![(-0.5, -0.5)],
                    rewards: vec![-1.0],
                }),
            },
        ],
        columns: 2,
        extent: 1.5,
        target: (f64::NAN, f64::NAN),
        width: 900,
        height: 450,
        ..BanditFigure::default()
    };
    let path = tmp("paper.png");
    let frames = bandit::render(&path, &fig).unwrap();
    let img = load(&path);
    let (hard, soft) = (learner_colour(1), learner_colour(3));
    assert!(count(&img, frames[0].to_pixel(1.2, -1.2), 3, hard) >= 10);
    assert!(count(&img, frames[0].to_pixel(-0.5, 0.5), 3, soft) >= 10);
    assert_eq!(count(&img, frames[0].to_pixel(0.0, -1.0), 8, soft), 0);
    assert!(count(&img, frames[1].to_pixel(0.0, -1.0), 3, soft) >= 10);
    assert_eq!(count(&img, frames[1].to_pixel(1.2, -1.2), 8, hard), 0);
    // Each panel's own behaviour point, and not the other's.
    let ink = |f: &Frame, x: f64, y: f64| {
        let at = f.to_pixel(x, y);
        let px = img.get_pixel(at.0 as u32, at.1 as u32).0;
        // Darker than the white background and the light grey mesh.
        px.iter().map(|&c| c as u32).sum::<u32>() < 600
    };
    assert!(ink(&frames[0], 0.5, 0.5) && !ink(&frames[0], -0.5, -0.5));
    assert!(ink(&frames[1], -0.5, -0.5) && !ink(&frames[1], 0.5, 0.5));
    // The axes reach 1.5: the frame maps 1.5 inside the image, right of 1.0.
    assert!(frames[0].to_pixel(1.5, 0.0).0 > frames[0].to_pixel(1.0, 0.0).0);
}

#[test]
fn bandit_rejects_mismatched_rewards_and_bad_grids() {
    let mut fig = BanditFigure {
        behaviour: Behaviour {
            points: vec![(0.0, 0.0)],
            rewards: vec![],
        },
        panels: vec![BanditPanel::default()],
        ..BanditFigure::default()
    };
    let e = bandit_figure(tmp("bad1.png"), &fig)
        .unwrap_err()
        .to_string();
    assert!(e.contains("1 behaviour points but 0 rewards"), "{e}");
    fig.behaviour.rewards = vec![1.0];
    fig.panels[0].title = "soft".into();
    fig.panels[0].contour = Some(Grid {
        xs: vec![0.0, 1.0],
        ys: vec![0.0, 1.0],
        values: vec![0.0; 3],
    });
    let e = bandit_figure(tmp("bad2.png"), &fig)
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"soft\"") && e.contains("3 values"), "{e}");
    fig.panels.clear();
    let e = bandit_figure(tmp("bad3.png"), &fig)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no panels"), "{e}");
}

// ------------------------------------------------------------------- bars

#[test]
fn bar_tops_sit_at_the_means_in_order() {
    let means = [1.0, 3.0, 2.0];
    let fig = BarChart {
        groups: vec!["hopper-medium".into(), "walker2d-medium".into()],
        settings: vec!["a".into(), "b".into(), "c".into()],
        means: vec![means.to_vec(), vec![0.5, f64::NAN, 0.5]],
        stds: vec![vec![0.0; 3], vec![0.1; 3]],
        width: 700,
        height: 400,
        ..BarChart::default()
    };
    let path = tmp("bars.png");
    let frame = bars::render(&path, &fig).unwrap();
    let img = load(&path);
    assert_eq!(img.dimensions(), (700, 400));
    // Topmost pixel row of bar colour s inside bar s's columns of group g.
    let top = |g: usize, s: usize| -> Option<i32> {
        let (l, r) = bars::bar_span(g, s, 3);
        let (x0, x1) = (frame.to_pixel(l, 0.0).0 + 2, frame.to_pixel(r, 0.0).0 - 2);
        let c = palette(s);
        (0..img.height() as i32)
            .find(|&y| (x0..=x1).any(|x| img.get_pixel(x as u32, y as u32).0 == [c.0, c.1, c.2]))
    };
    let tops: Vec<i32> = (0..3).map(|s| top(0, s).unwrap()).collect();
    for (s, &m) in means.iter().enumerate() {
        let want = frame.to_pixel(0.0, m).1;
        assert!(
            (tops[s] - want).abs() <= 2,
            "bar {s}: top {} want {want}",
            tops[s]
        );
    }
    // Higher mean, higher bar (smaller row): b above c above a.
    assert!(tops[1] < tops[2] && tops[2] < tops[0], "{tops:?}");
    // The NaN bar is left out.
    assert_eq!(top(1, 1), None);
    assert!(top(1, 0).is_some() && top(1, 2).is_some());
}

#[test]
fn bar_chart_rejects_ragged_tables() {
    let fig = BarChart {
        groups: vec!["a".into(), "b".into()],
        settings: vec!["x".into()],
        means: vec![vec![1.0], vec![1.0, 2.0]],
        ..BarChart::default()
    };
    let e = bar_chart(tmp("ragged.png"), &fig).unwrap_err().to_string();
    assert!(e.contains("group \"b\" has 2 means"), "{e}");
}

// ----------------------------------------------------------------- curves

#[test]
fn curves_skip_nan_points_and_share_the_x_axis() {
    let fig = CurvesFigure {
        panels: vec![
            Panel {
                y_label: "score".into(),
                series: vec![Series::new(
                    "a",
                    vec![
                        (0.0, 0.0),
                        (1.0, 1.0),
                        (2.0, f64::NAN),
                        (3.0, 3.0),
                        (4.0, 4.0),
                    ],
                )],
                ..Panel::default()
            },
            Panel {
                series: vec![
                    Series::new("empty", vec![]),
                    Series::new("all nan", vec![(1.0, f64::NAN), (f64::NAN, 2.0)]),
                    Series::new("loss", vec![(0.0, 10.0), (8.0, 0.1)]),
                ],
                log_y: true,
                ..Panel::default()
            },
        ],
        width: 600,
        height: 500,
        ..CurvesFigure::default()
    };
    let path = tmp("curves.png");
    let frames = curves::render_curves(&path, &fig).unwrap();
    let img = load(&path);
    assert_eq!(img.dimensions(), (600, 500));
    // The shared x axis spans both panels' data, 0..8.
    assert_eq!(frames[0].x, (0.0, 8.0));
    assert_eq!(frames[1].x, (0.0, 8.0));
    // Stacked plots line up although only the top one has a y label.
    assert_eq!(frames[0].p0.0, frames[1].p0.0);
    assert_eq!(frames[0].p1.0, frames[1].p1.0);
    assert!(frames[1].p0.1 > frames[0].p0.1 + 150, "second panel below");
    let c = palette(0);
    let f = &frames[0];
    assert!(count(&img, f.to_pixel(0.5, 0.5), 2, c) > 0);
    assert!(count(&img, f.to_pixel(3.5, 3.5), 2, c) > 0);
    // No segment bridges the missing point at x = 2.
    assert_eq!(count(&img, f.to_pixel(2.0, 2.0), 3, c), 0);
}

#[test]
fn line_grid_places_panels_row_by_row() {
    let panel = |name: &str| Panel {
        title: name.into(),
        x_label: "batch".into(),
        y_label: "updates/s".into(),
        series: vec![Series::new("x", vec![(64.0, 10.0), (256.0, 5.0)])],
        log_x: true,
        ..Panel::default()
    };
    let fig = LineGrid {
        panels: vec![panel("a"), panel("b"), panel("c")],
        columns: 2,
        width: 640,
        height: 480,
        ..LineGrid::default()
    };
    let path = tmp("grid.png");
    let frames = curves::render_grid(&path, &fig).unwrap();
    assert_eq!(load(&path).dimensions(), (640, 480));
    let (a, b, c) = (frames[0].p0, frames[1].p0, frames[2].p0);
    assert!(b.0 > a.0 + 200 && (b.1 - a.1).abs() < 5, "{a:?} {b:?}");
    assert!(c.1 > a.1 + 150 && (c.0 - a.0).abs() < 5, "{a:?} {c:?}");
    let e = line_plot_grid(tmp("none.png"), &LineGrid::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no panels"), "{e}");
}

// ------------------------------------------------------------------ misc

#[test]
fn tick_labels_are_compact() {
    let cases = [
        (0.0, "0"),
        (0.25, "0.25"),
        (1500.0, "1500"),
        (20000.0, "20k"),
        (1.5e6, "1.5M"),
        (-3.0, "-3"),
        (1e-4, "1e-4"),
    ];
    for (v, s) in cases {
        assert_eq!(tick(v), s);
    }
}

#[test]
fn colormap_runs_from_dark_to_bright() {
    let lum = |c: RGBColor| 0.3 * c.0 as f64 + 0.59 * c.1 as f64 + 0.11 * c.2 as f64;
    let l: Vec<f64> = (0..=10).map(|k| lum(colormap(k as f64 / 10.0))).collect();
    assert!(l.windows(2).all(|w| w[1] > w[0]), "{l:?}");
    assert_eq!(colormap(-1.0), colormap(0.0));
    assert_eq!(colormap(f64::NAN), colormap(0.0));
}

#[test]
fn a_log_panel_spanning_less_than_a_decade_is_drawn_linear() {
    // Critic losses between 5 and 7 on a log axis would show no tick (no
    // power of the base inside): the panel is the linear one, pixel for
    // pixel; a wide range stays logarithmic.
    let mk = |log_y, lo, hi| CurvesFigure {
        panels: vec![Panel {
            series: vec![Series::new("loss", vec![(0.0, lo), (8.0, hi)])],
            log_y,
            ..Panel::default()
        }],
        width: 500,
        height: 300,
        ..CurvesFigure::default()
    };
    let draw = |name: &str, f: &CurvesFigure| {
        let path = tmp(name);
        let frames = curves::render_curves(&path, f).unwrap();
        (frames[0].y, load(&path))
    };
    let (log_frame, log_img) = draw("narrow-log.png", &mk(true, 5.0, 7.0));
    let (lin_frame, lin_img) = draw("narrow-lin.png", &mk(false, 5.0, 7.0));
    assert_eq!(log_frame, lin_frame);
    assert!(log_img == lin_img, "the narrow log panel is the linear one");
    let (wide_log, _) = draw("wide-log.png", &mk(true, 0.1, 100.0));
    let (wide_lin, _) = draw("wide-lin.png", &mk(false, 0.1, 100.0));
    assert_ne!(wide_log, wide_lin, "a wide range stays logarithmic");
}
