//! Renders one realistic figure of each kind through the public API and
//! checks the written PNGs (size, that something other than background was
//! drawn) and the input checks. Set `PLOT_EXAMPLES_DIR` to keep the files.

use dac::plot::*;
use std::path::PathBuf;

/// Output directory: `$PLOT_EXAMPLES_DIR` (kept), else a fresh temporary
/// one removed when the guard drops.
struct OutDir(PathBuf, bool);

impl Drop for OutDir {
    fn drop(&mut self) {
        if self.1 {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl std::ops::Deref for OutDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

fn out_dir(name: &str) -> OutDir {
    let dir = match std::env::var_os("PLOT_EXAMPLES_DIR") {
        Some(d) => OutDir(PathBuf::from(d), false),
        None => OutDir(
            std::env::temp_dir().join(format!("dac-plot-{}-{name}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&dir.0).unwrap();
    dir
}

/// Small deterministic generator of normal deviates (LCG + Box-Muller).
struct Normal(u64);
impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
    /// `n` points from N(centre, sd^2 I) clipped to [-1, 1]^2.
    fn cluster(&mut self, c: (f64, f64), sd: f64, n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|_| {
                let x = (c.0 + sd * self.next()).clamp(-1.0, 1.0);
                let y = (c.1 + sd * self.next()).clamp(-1.0, 1.0);
                (x, y)
            })
            .collect()
    }
}

/// Decodes a PNG and returns its size and the number of non-white pixels.
fn inspect(path: &std::path::Path) -> ((u32, u32), usize) {
    let img = image::open(path).unwrap().to_rgb8();
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    (img.dimensions(), inked)
}

fn bandit_example() -> BanditFigure {
    let mut rng = Normal(7);
    let target = (0.4, -0.4);
    let mut behaviour = Vec::new();
    for c in [(-0.6, 0.6), (0.4, 0.4), (-0.4, -0.4)] {
        behaviour.extend(rng.cluster(c, 0.1, 400));
    }
    let dist = |p: &(f64, f64)| ((p.0 - target.0).powi(2) + (p.1 - target.1).powi(2)).sqrt();
    let rewards: Vec<f64> = behaviour
        .iter()
        .map(|p| -dist(p) + 0.5 * rng.next())
        .collect();
    let bc: Vec<_> = [(-0.6, 0.6), (0.4, 0.4), (-0.4, -0.4)]
        .iter()
        .flat_map(|&c| rng.cluster(c, 0.1, 40))
        .collect();
    let hard = rng.cluster((0.3, -0.3), 0.12, 120);
    let denoised = rng.cluster((0.25, -0.2), 0.15, 120);
    let mut soft = rng.cluster((0.4, 0.3), 0.08, 60);
    soft.extend(rng.cluster((-0.3, -0.4), 0.08, 60));
    let critic = Grid::sample((-1.0, 1.0), (-1.0, 1.0), 41, 41, |x, y| {
        -((x - 0.4f64).powi(2) + (y + 0.4f64).powi(2)).sqrt()
    });
    BanditFigure {
        title: "2-D bandit, dataset 1".into(),
        behaviour: Behaviour {
            points: behaviour,
            rewards,
        },
        panels: vec![
            BanditPanel {
                title: "BC".into(),
                sets: vec![SampleSet {
                    style: 0,
                    label: "BC".into(),
                    points: bc,
                }],
                ..BanditPanel::default()
            },
            BanditPanel {
                title: "hard".into(),
                sets: vec![SampleSet {
                    style: 1,
                    label: "hard".into(),
                    points: hard,
                }],
                ..BanditPanel::default()
            },
            BanditPanel {
                title: "denoised".into(),
                sets: vec![SampleSet {
                    style: 2,
                    label: "denoised".into(),
                    points: denoised,
                }],
                ..BanditPanel::default()
            },
            BanditPanel {
                title: "soft".into(),
                sets: vec![SampleSet {
                    style: 3,
                    label: "soft".into(),
                    points: soft,
                }],
                contour: Some(critic),
                behaviour: None,
            },
        ],
        ..BanditFigure::default()
    }
    .with_square_panels(300)
}

#[test]
fn bandit_example_has_requested_size_and_ink() {
    let dir = out_dir("bandit");
    let path = dir.join("bandit.png");
    let fig = bandit_example();
    bandit_figure(&path, &fig).unwrap();
    let (size, inked) = inspect(&path);
    assert_eq!(size, (fig.width, fig.height));
    // 1200 behaviour dots, 4 panels of axes and text: far more than 5 % ink.
    assert!(
        inked > (size.0 * size.1 / 20) as usize,
        "only {inked} inked pixels"
    );
}

fn curves_example() -> CurvesFigure {
    let steps: Vec<f64> = (0..=100).map(|k| k as f64 * 1000.0).collect();
    let score = |rate: f64, top: f64| -> Vec<f64> {
        steps
            .iter()
            .map(|s| top * (1.0 - (-s / rate).exp()) + 2.0 * (s / 7000.0).sin())
            .collect()
    };
    let mut with_gap = score(20_000.0, 85.0);
    with_gap[40] = f64::NAN; // a missing evaluation
    let loss = |scale: f64| -> Vec<f64> {
        steps
            .iter()
            .map(|s| scale * (1.0 + 50.0 * (-s / 8000.0).exp()))
            .collect()
    };
    CurvesFigure {
        title: "hopper-medium-v2".into(),
        panels: vec![
            Panel {
                y_label: "normalised score".into(),
                series: vec![
                    Series::from_xy("DAC", &steps, &with_gap),
                    Series::from_xy("BC", &steps, &score(10_000.0, 55.0)),
                ],
                ..Panel::default()
            },
            Panel {
                y_label: "critic loss".into(),
                series: vec![
                    Series::from_xy("Q loss", &steps, &loss(0.02)),
                    Series::from_xy("actor loss", &steps, &loss(0.5)),
                ],
                log_y: true,
                ..Panel::default()
            },
        ],
        ..CurvesFigure::default()
    }
}

#[test]
fn curves_example_has_requested_size_and_ink() {
    let dir = out_dir("curves");
    let path = dir.join("curves.png");
    let fig = curves_example();
    curves_figure(&path, &fig).unwrap();
    let (size, inked) = inspect(&path);
    assert_eq!(size, (fig.width, fig.height));
    assert!(inked > 5000, "only {inked} inked pixels");
}

fn bars_example() -> BarChart {
    let groups = [
        "hopper-medium",
        "hopper-medium-replay",
        "hopper-medium-expert",
        "walker2d-medium",
        "walker2d-medium-replay",
        "halfcheetah-medium-expert",
        "antmaze-umaze-diverse",
    ];
    let means = vec![
        vec![101.2, 96.4, 58.5],
        vec![103.1, 101.0, 30.1],
        vec![111.7, 110.2, 52.5],
        vec![96.8, 95.5, 77.3],
        vec![96.8, 93.2, 23.0],
        vec![99.1, 97.0, 55.2],
        vec![85.8, 80.0, 45.6],
    ];
    let stds = means
        .iter()
        .map(|r: &Vec<f64>| r.iter().map(|m| 0.03 * m + 1.0).collect())
        .collect();
    BarChart {
        title: "D4RL normalised scores".into(),
        y_label: "normalised score".into(),
        groups: groups.iter().map(|s| s.to_string()).collect(),
        settings: vec!["DAC (paper)".into(), "DAC (ours)".into(), "BC".into()],
        means,
        stds,
        ..BarChart::default()
    }
}

#[test]
fn bar_example_has_requested_size_and_ink() {
    let dir = out_dir("bars");
    let path = dir.join("bars.png");
    let fig = bars_example();
    bar_chart(&path, &fig).unwrap();
    let (size, inked) = inspect(&path);
    assert_eq!(size, (fig.width, fig.height));
    assert!(
        inked > (size.0 * size.1 / 10) as usize,
        "only {inked} inked pixels"
    );
}

fn sweep_example() -> LineGrid {
    let sweep = |name: &str, xs: &[f64], f: &dyn Fn(f64) -> f64, log_x: bool| Panel {
        title: format!("updates/s against {name}"),
        x_label: name.into(),
        y_label: "updates/s".into(),
        series: vec![
            Series::new("1 thread", xs.iter().map(|&x| (x, f(x))).collect()),
            Series::new("2 threads", xs.iter().map(|&x| (x, 1.7 * f(x))).collect()),
        ],
        log_x,
        ..Panel::default()
    };
    LineGrid {
        title: "benchmark sweep".into(),
        panels: vec![
            sweep(
                "batch",
                &[64.0, 128.0, 256.0, 512.0, 1024.0],
                &|b| 4.0e4 / b,
                true,
            ),
            sweep(
                "H",
                &[1.0, 2.0, 5.0, 10.0],
                &|h| 300.0 / (1.0 + 0.2 * h),
                false,
            ),
            sweep("N_q", &[2.0, 4.0, 6.0, 10.0], &|n| 400.0 / n, false),
            sweep("T", &[5.0, 10.0, 20.0, 50.0, 100.0], &|t| 5000.0 / t, true),
        ],
        ..LineGrid::default()
    }
}

#[test]
fn sweep_example_has_requested_size_and_ink() {
    let dir = out_dir("sweep");
    let path = dir.join("sweep.png");
    let fig = sweep_example();
    line_plot_grid(&path, &fig).unwrap();
    let (size, inked) = inspect(&path);
    assert_eq!(size, (fig.width, fig.height));
    assert!(inked > 5000, "only {inked} inked pixels");
}

#[test]
fn degenerate_inputs_render_without_panicking() {
    let dir = out_dir("degenerate");
    let empty = Panel {
        y_label: "nothing".into(),
        series: vec![
            Series::new("empty", vec![]),
            Series::new("nan", vec![(f64::NAN, f64::NAN), (1.0, f64::INFINITY)]),
        ],
        log_y: true,
        ..Panel::default()
    };
    let single = Panel {
        series: vec![Series::new("one point", vec![(5.0, 5.0)])],
        log_x: true,
        ..Panel::default()
    };
    let curves = CurvesFigure {
        panels: vec![empty.clone(), single.clone(), Panel::default()],
        width: 400,
        height: 500,
        ..CurvesFigure::default()
    };
    curves_figure(dir.join("degenerate-curves.png"), &curves).unwrap();
    let grid = LineGrid {
        panels: vec![empty, single, Panel::default()],
        columns: 5,
        width: 600,
        height: 300,
        ..LineGrid::default()
    };
    line_plot_grid(dir.join("degenerate-grid.png"), &grid).unwrap();
    let bars = BarChart {
        groups: vec!["a".into(), "b".into()],
        settings: vec!["x".into(), "y".into()],
        means: vec![vec![f64::NAN, -2.0], vec![f64::NAN, f64::NAN]],
        stds: vec![vec![1.0, f64::NAN], vec![0.0, 0.0]],
        width: 400,
        height: 300,
        ..BarChart::default()
    };
    bar_chart(dir.join("degenerate-bars.png"), &bars).unwrap();
    let bandit = BanditFigure {
        panels: vec![BanditPanel {
            title: "empty".into(),
            contour: Some(Grid::sample((-1.0, 1.0), (-1.0, 1.0), 3, 3, |_, _| 0.0)),
            ..BanditPanel::default()
        }],
        width: 500,
        height: 450,
        ..BanditFigure::default()
    };
    bandit_figure(dir.join("degenerate-bandit.png"), &bandit).unwrap();
    for (name, size) in [
        ("degenerate-curves.png", (400, 500)),
        ("degenerate-grid.png", (600, 300)),
        ("degenerate-bars.png", (400, 300)),
        ("degenerate-bandit.png", (500, 450)),
    ] {
        assert_eq!(inspect(&dir.join(name)).0, size, "{name}");
    }
    // A size plotters cannot draw is an error, not a panic.
    let tiny = BarChart { width: 10, ..bars };
    let e = bar_chart(dir.join("degenerate-tiny.png"), &tiny)
        .unwrap_err()
        .to_string();
    assert!(e.contains("10x300"), "{e}");
}
