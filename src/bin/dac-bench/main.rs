//! `dac-bench`: what this machine does on the official DAC update.
//!
//! Runs `Agent::update` at the official settings (B 256, H 10, N_q 10,
//! N_a 10, T 5, 256 x 3 Mish) on batches drawn from a synthetic
//! 1M-transition dataset held in memory (as a real run holds its dataset),
//! measures the machine's own f32 matrix-product throughput at the update's
//! shapes with the same threads, acting latency for one state and batched
//! acting throughput, and peak memory.
//!
//! FLOPs per update count the matrix products only (2 per multiply-add):
//! target-actor sampling (B N_q rows x T steps), the target ensemble on
//! those rows, critic training (forward + both backward products), q_norm,
//! the guidance gradient (forward + input backward) and actor training.
//! That is the algorithm's nominal work, the figure GFLOP/s is quoted
//! against; the fused paths skip about 3% of it (the per-state and
//! per-step shares of the first layers, `dac::dac::fused`).
//!
//! Acting is timed as an evaluation acts: through one frozen
//! `dac::dac::policy::Acting` made before the timed calls.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use faer::{Accum, Par};
use rayon::prelude::*;
use serde_json::json;

use dac::dac::engine::Paths;
use dac::dac::policy::Acting;
use dac::dac::{Agent, DacConfig};
use dac::data::{self, Batcher, RewardShaping, Sampling, Transitions};
use dac::plot::{LineGrid, Panel, Series, line_plot_grid};
use dac::tensor::{Precision, Rng, Tensor, product_in};

mod envs;
mod peaks;

#[derive(Parser)]
#[command(
    name = "dac-bench",
    version,
    about = "Official DAC update throughput on this machine"
)]
pub(crate) struct Args {
    /// Shapes of a task: hopper (11/3), walker2d, halfcheetah (17/6), antmaze (29/8).
    #[arg(long)]
    preset: Option<String>,
    /// Observation size (default 17).
    #[arg(long)]
    obs: Option<usize>,
    /// Action size (default 6).
    #[arg(long)]
    act: Option<usize>,
    #[command(flatten)]
    threads: dac::runtime::ThreadArgs,
    /// The products' number format: f32 (default) or bf16 (operands rounded
    /// to bf16, f32 accumulation; emulated where the CPU lacks AVX512_BF16).
    #[arg(long, default_value = "f32", value_parser = parse_precision)]
    precision: Precision,
    /// Seconds of updates to time.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// A run of a few seconds (smaller dataset, short windows).
    #[arg(long)]
    quick: bool,
    /// Also write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Transitions in the synthetic dataset (default 1,000,000; 100,000 with --quick).
    #[arg(long)]
    dataset_rows: Option<usize>,
    /// Time the reference paths (repeated rows, tape for the guidance
    /// gradient) instead of the fused ones, for before/after comparisons.
    /// `DAC_PORTABLE_KERNELS=1` likewise turns off the AVX-512 Mish kernels.
    #[arg(long)]
    reference_paths: bool,
    /// Instead: updates/s against batch (64..1024), H (2..20), N_q (1..20)
    /// and T (5..50), one varied at a time around the official settings;
    /// writes DIR/sweep.md and DIR/sweep.png.
    #[arg(long)]
    sweep: bool,
    /// Where --sweep writes its table and plot.
    #[arg(long, default_value = "bench-sweep")]
    sweep_out: PathBuf,
    /// Instead: environment steps/s of every simulated task (the three
    /// locomotion tasks, the three mazes in both AntMaze flavours, pen and
    /// kitchen in both flavours), one thread, uniform random actions,
    /// median of 5 windows with min and max.
    #[arg(long)]
    env_steps: bool,
    /// Instead: frames/s of the offscreen renderer (`dac record`) per
    /// MuJoCo task at --size, one thread: an environment step and a draw
    /// per frame, and the GIF encoder's frames/s on those frames; median of
    /// 5 windows with min and max.
    #[arg(long)]
    render: bool,
    /// The picture size of --render, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x480")]
    size: String,
    /// --render without shadows (`dac record --no-shadows`).
    #[arg(long)]
    no_shadows: bool,
}

fn parse_precision(s: &str) -> Result<Precision, String> {
    Precision::parse(s).ok_or_else(|| format!("unknown precision '{s}' (choose f32 or bf16)"))
}

/// The sweep's axes: name, values, and how a value changes the settings.
type Axis = (&'static str, Vec<usize>, fn(&mut DacConfig, usize));

fn sweep(args: &Args, o: usize, d: usize, pool: &rayon::ThreadPool) -> Result<()> {
    let q = args.quick;
    let axes: Vec<Axis> = vec![
        (
            "batch",
            if q {
                vec![64, 256]
            } else {
                vec![64, 128, 256, 512, 1024]
            },
            |c, v| c.batch_size = v,
        ),
        (
            "H (critics)",
            if q { vec![2, 10] } else { vec![2, 5, 10, 20] },
            |c, v| c.ensemble = v,
        ),
        (
            "N_q (target samples)",
            if q { vec![1, 10] } else { vec![1, 5, 10, 20] },
            |c, v| c.n_q = v,
        ),
        (
            "T (diffusion steps)",
            if q { vec![5, 10] } else { vec![5, 10, 20, 50] },
            |c, v| c.diffusion_steps = v,
        ),
    ];
    let (windows, per) = if q { (1, 1) } else { (3, 2) };
    let n = args
        .dataset_rows
        .unwrap_or(if q { 20_000 } else { 200_000 });
    let mut rng = Rng::new(0);
    let data = synthetic(n, o, d, &mut rng);
    let mut batcher = Batcher::new(n, Sampling::Shuffled, 2)?;
    let mut batch = data::Batch::zeros(0, o, d);
    let mut table = String::from(
        "| setting | value | updates/s median | min | max | GFLOP/update |\n|---|---|---|---|---|---|\n",
    );
    let mut panels = Vec::new();
    for (name, values, set) in &axes {
        let mut pts = Vec::new();
        for &v in values {
            let mut cfg = DacConfig {
                obs_dim: o,
                act_dim: d,
                ..DacConfig::default()
            };
            set(&mut cfg, v);
            if cfg.batch_size > n {
                bail!(
                    "--dataset-rows must be at least the largest batch ({})",
                    cfg.batch_size
                );
            }
            let mut agent = Agent::<f32>::new(cfg.clone(), 1).context("sweep settings")?;
            let mut rates = Vec::new();
            pool.install(|| {
                for w in 0..=windows {
                    let t = Instant::now();
                    for _ in 0..per {
                        data.gather(batcher.next_indices(cfg.batch_size), &mut batch);
                        agent.update(&batch);
                    }
                    if w > 0 {
                        rates.push(per as f64 / t.elapsed().as_secs_f64());
                    }
                }
            });
            rates.sort_by(f64::total_cmp);
            let med = quantile(&rates, 0.5);
            table.push_str(&format!(
                "| {name} | {v} | {med:.2} | {:.2} | {:.2} | {:.2} |\n",
                rates[0],
                rates[rates.len() - 1],
                flops_per_update(&cfg) / 1e9
            ));
            pts.push((v as f64, med));
        }
        panels.push(Panel {
            title: format!("updates/s against {name}"),
            x_label: name.to_string(),
            y_label: "updates/s".into(),
            series: vec![Series::new("dac-bench", pts)],
            log_x: true,
            log_y: false,
        });
    }
    print!("{table}");
    std::fs::create_dir_all(&args.sweep_out)
        .with_context(|| format!("creating {}", args.sweep_out.display()))?;
    let md = args.sweep_out.join("sweep.md");
    dac::atomic::write_atomic(&md, table.as_bytes())?;
    let png = args.sweep_out.join("sweep.png");
    let fig = LineGrid {
        title: format!(
            "dac-bench --sweep: obs {o}, act {d}, {} threads, others at the official settings",
            pool.current_num_threads()
        ),
        panels,
        columns: 2,
        ..LineGrid::default()
    };
    line_plot_grid(&png, &fig)?;
    println!("wrote {} and {}", md.display(), png.display());
    Ok(())
}

/// Multiply-adds of one MLP forward pass per row.
fn mlp_macs(sizes: &[usize]) -> f64 {
    sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum()
}

/// FLOPs of the matrix products of one update (see the module docs).
fn flops_per_update(c: &DacConfig) -> f64 {
    let (o, d, h, l) = (c.obs_dim, c.act_dim, c.hidden, c.layers);
    let mut actor = vec![o + d + 32];
    actor.extend(std::iter::repeat_n(h, l));
    actor.push(d);
    let mut critic = vec![o + d];
    critic.extend(std::iter::repeat_n(h, l));
    critic.push(1);
    let (a, q) = (mlp_macs(&actor), mlp_macs(&critic));
    let time = mlp_macs(&[16, 32, 32]);
    let (b, hh, nq, t) = (
        c.batch_size as f64,
        c.ensemble as f64,
        c.n_q as f64,
        c.diffusion_steps as f64,
    );
    let macs = b * nq * t * a // target-actor sampling
        + b * nq * hh * q // target ensemble
        + 3.0 * b * hh * q // critic training
        + b * hh * q // q_norm
        + 2.0 * b * hh * q // guidance gradient
        + 3.0 * b * (a + time); // actor training
    2.0 * macs
}

/// Aggregate product throughput in `precision` at the update's biggest
/// shape (2560 x 256 by 256 x 256), one sequential product per thread at a
/// time.
fn gemm_gflops(
    pool: &rayon::ThreadPool,
    precision: Precision,
    rows: usize,
    hidden: usize,
    seconds: f64,
) -> f64 {
    let threads = pool.current_num_threads();
    let mut rng = Rng::new(3);
    let a = Tensor::<f32>::randn(rows, hidden, &mut rng);
    let b = Tensor::<f32>::randn(hidden, hidden, &mut rng);
    let per = 2.0 * (rows * hidden * hidden) as f64;
    let start = Instant::now();
    let mut done = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        pool.install(|| {
            (0..threads).into_par_iter().for_each(|_| {
                let mut c = Tensor::<f32>::zeros(rows, hidden);
                for _ in 0..4 {
                    product_in(
                        precision,
                        c.as_mat_mut(),
                        Accum::Replace,
                        a.as_mat(),
                        b.as_mat(),
                        Par::Seq,
                    );
                }
            })
        });
        done += 4 * threads;
    }
    per * done as f64 / start.elapsed().as_secs_f64() / 1e9
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn cpu_model() -> (String, Vec<String>) {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or("unknown".into(), |s| s.trim().to_string());
    let flags: Vec<String> = info
        .lines()
        .find(|l| l.starts_with("flags"))
        .and_then(|l| l.split(':').nth(1))
        .map(|f| {
            f.split_whitespace()
                .filter(|x| x.starts_with("avx") || x.starts_with("amx") || *x == "fma")
                .map(String::from)
                .collect()
        })
        .unwrap_or_default();
    (model, flags)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// A synthetic Q-learning view of `n` transitions (uniform values), held
/// in memory like a loaded dataset and batched by the same code as a run.
fn synthetic(n: usize, o: usize, d: usize, rng: &mut Rng) -> Transitions {
    let mut fill = |len: usize| {
        (0..len)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect::<Vec<_>>()
    };
    Transitions {
        obs_dim: o,
        act_dim: d,
        len: n,
        obs: fill(n * o),
        actions: fill(n * d),
        rewards: fill(n),
        next_obs: fill(n * o),
        masks: vec![1.0; n],
        trajectory_ends: vec![false; n],
        trajectory_returns: Vec::new(),
        rows: (0..n).collect(),
        shaping: RewardShaping::None,
    }
}

/// Bytes of the view's buffers.
fn view_bytes(t: &Transitions) -> usize {
    4 * (t.obs.len() + t.actions.len() + t.rewards.len() + t.next_obs.len() + t.masks.len())
        + t.trajectory_ends.len()
        + std::mem::size_of::<usize>() * t.rows.len()
}

/// The observation and action sizes asked for: `--preset`'s, then
/// `--obs` / `--act`.
fn sizes(args: &Args) -> Result<(usize, usize)> {
    let (mut o, mut d) = (17, 6);
    if let Some(p) = &args.preset {
        (o, d) = match p.as_str() {
            "hopper" => (11, 3),
            "walker2d" | "halfcheetah" => (17, 6),
            "antmaze" => (29, 8),
            other => bail!("unknown --preset `{other}` (hopper, walker2d, halfcheetah, antmaze)"),
        };
    }
    o = args.obs.unwrap_or(o);
    d = args.act.unwrap_or(d);
    if o == 0 || d == 0 {
        bail!("--obs and --act must be at least 1");
    }
    Ok((o, d))
}

/// Updates per second over windows of `window` updates until `seconds`
/// have passed (at least one timed window after the untimed warm-up one).
fn time_updates(
    agent: &mut Agent<f32>,
    data: &Transitions,
    pool: &rayon::ThreadPool,
    window: usize,
    seconds: f64,
) -> Result<Vec<f64>> {
    let (o, d) = (data.obs_dim, data.act_dim);
    let bsz = agent.cfg.batch_size;
    let mut batcher = Batcher::new(data.len, Sampling::Shuffled, 2)?;
    let mut batch = data::Batch::zeros(0, o, d);
    let mut rates = Vec::new();
    pool.install(|| {
        let start = Instant::now();
        let mut first = true;
        while first || rates.is_empty() || start.elapsed().as_secs_f64() < seconds {
            let t = Instant::now();
            for _ in 0..window {
                data.gather(batcher.next_indices(bsz), &mut batch);
                agent.update(&batch);
            }
            let r = window as f64 / t.elapsed().as_secs_f64();
            if first {
                first = false; // the first window warms caches and allocations
            } else {
                rates.push(r);
            }
        }
    });
    rates.sort_by(f64::total_cmp);
    Ok(rates)
}

/// Acting as an evaluation does (one frozen policy, then many calls): the
/// sorted latencies of `calls` one-state calls in ms, and states/s of
/// `reps` 256-state calls.
fn time_acting(
    acting: &Acting<'_, f32>,
    o: usize,
    pool: &rayon::ThreadPool,
    calls: usize,
    reps: usize,
    rng: &mut Rng,
) -> (Vec<f64>, f64) {
    let one = Tensor::<f32>::randn(1, o, rng);
    let mut act_rng = Rng::new(5);
    let mut lat = Vec::new();
    pool.install(|| {
        for _ in 0..calls {
            let t = Instant::now();
            std::hint::black_box(acting.act(&one, &mut act_rng));
            lat.push(t.elapsed().as_secs_f64() * 1e3);
        }
    });
    lat.sort_by(f64::total_cmp);
    let many = Tensor::<f32>::randn(256, o, rng);
    let states_per_s = pool.install(|| {
        // One untimed call fills the workspaces, as the first window of
        // updates does.
        std::hint::black_box(acting.act(&many, &mut act_rng));
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(acting.act(&many, &mut act_rng));
        }
        256.0 * reps as f64 / t.elapsed().as_secs_f64()
    });
    (lat, states_per_s)
}

/// What one timing run measured.
struct Measured {
    cfg: DacConfig,
    threads: usize,
    rows: usize,
    data_mib: f64,
    reference: bool,
    /// Sorted updates/s of the timed windows.
    rates: Vec<f64>,
    flops: f64,
    /// f32 product GFLOP/s at the update's shape.
    gemm: f64,
    /// bf16 product GFLOP/s at the same shape (the kernel or the emulation).
    gemm_bf16: f64,
    /// Register-resident f32 FMA peak, GFLOP/s, and its instruction.
    fma_peak: (f64, &'static str),
    /// Register-resident bf16 dot peak, GFLOP/s, with AVX512_BF16.
    bf16_peak: Option<f64>,
    /// Sorted one-state acting latencies, ms.
    lat: Vec<f64>,
    states_per_s: f64,
    rss: f64,
    model: String,
    feats: Vec<String>,
}

impl Measured {
    fn median(&self) -> f64 {
        quantile(&self.rates, 0.5)
    }

    fn gflops(&self) -> f64 {
        self.median() * self.flops / 1e9
    }

    /// The product throughput of the run's own precision.
    fn product_rate(&self) -> f64 {
        match self.cfg.precision {
            Precision::F32 => self.gemm,
            Precision::Bf16 => self.gemm_bf16,
        }
    }

    fn paths(&self) -> &'static str {
        if self.reference { "reference" } else { "fused" }
    }

    fn print(&self) {
        let c = &self.cfg;
        let (min, max) = (self.rates[0], self.rates[self.rates.len() - 1]);
        println!(
            "dac-bench: obs {}, act {}, B {}, H {}, N_q {}, N_a {}, T {}, {}x{} Mish, {} threads",
            c.obs_dim,
            c.act_dim,
            c.batch_size,
            c.ensemble,
            c.n_q,
            c.n_a,
            c.diffusion_steps,
            c.hidden,
            c.layers,
            self.threads
        );
        println!("cpu: {} [{}]", self.model, self.feats.join(" "));
        println!(
            "paths: {}, Mish kernels: {}, precision: {} (bf16 products: {})",
            self.paths(),
            dac::tensor::mish_kernels(),
            c.precision,
            dac::tensor::bf16::bf16_path()
        );
        println!(
            "dataset: {} synthetic transitions, {:.1} MiB",
            self.rows, self.data_mib
        );
        println!("{:<34} {:>12} {:>10} {:>10}", "", "median", "min", "max");
        println!(
            "{:<34} {:>12.2} {:>10.2} {:>10.2}",
            "updates/s",
            self.median(),
            min,
            max
        );
        println!(
            "{:<34} {:>12.2}",
            "GFLOP per update (products)",
            self.flops / 1e9
        );
        println!("{:<34} {:>12.1}", "GFLOP/s achieved", self.gflops());
        let (peak, instr) = self.fma_peak;
        println!(
            "{:<34} {:>12.1}   ({instr}, registers only)",
            "f32 FMA peak GFLOP/s", peak
        );
        match self.bf16_peak {
            Some(p) => println!(
                "{:<34} {:>12.1}   (vdpbf16ps zmm, registers only)",
                "bf16 dot peak GFLOP/s", p
            ),
            None => println!("{:<34} {:>12}", "bf16 dot peak GFLOP/s", "absent"),
        }
        println!(
            "{:<34} {:>12.1}",
            "GFLOP/s of f32 products (same threads)", self.gemm
        );
        println!(
            "{:<34} {:>12.1}   ({})",
            "GFLOP/s of bf16 products",
            self.gemm_bf16,
            dac::tensor::bf16::bf16_path()
        );
        println!(
            "{:<34} {:>12.3}",
            "fraction of product throughput",
            self.gflops() / self.product_rate()
        );
        println!(
            "{:<34} {:>12.3}",
            "fraction of f32 FMA peak",
            self.gflops() / peak
        );
        if let (Precision::Bf16, Some(p)) = (self.cfg.precision, self.bf16_peak) {
            println!(
                "{:<34} {:>12.3}",
                "fraction of bf16 dot peak",
                self.gflops() / p
            );
        }
        println!(
            "{:<34} {:>12.3} {:>10} {:>10}",
            "act one state, ms (median p10 p90)",
            quantile(&self.lat, 0.5),
            format!("{:.3}", quantile(&self.lat, 0.1)),
            format!("{:.3}", quantile(&self.lat, 0.9))
        );
        println!(
            "{:<34} {:>12.0}",
            "act 256 states at once, states/s", self.states_per_s
        );
        println!("{:<34} {:>12.1}", "peak RSS, MiB", self.rss);
    }

    fn json(&self) -> serde_json::Value {
        let (min, max) = (self.rates[0], self.rates[self.rates.len() - 1]);
        json!({
            "obs": self.cfg.obs_dim, "act": self.cfg.act_dim, "threads": self.threads,
            "cpu": self.model, "cpu_features": self.feats,
            "dataset_rows": self.rows, "dataset_mib": self.data_mib,
            "updates_per_s": {"median": self.median(), "min": min, "max": max},
            "flops_per_update": self.flops,
            "gflops": self.gflops(),
            "precision": self.cfg.precision.name(),
            "bf16_path": dac::tensor::bf16::bf16_path(),
            "gemm_gflops": self.gemm,
            "gemm_bf16_gflops": self.gemm_bf16,
            "fma_peak_gflops": self.fma_peak.0,
            "fma_peak_instruction": self.fma_peak.1,
            "bf16_peak_gflops": self.bf16_peak,
            "fraction_of_gemm": self.gflops() / self.product_rate(),
            "fraction_of_fma_peak": self.gflops() / self.fma_peak.0,
            "fraction_of_bf16_peak": self.bf16_peak.map(|p| self.gflops() / p),
            "paths": self.paths(),
            "mish_kernels": dac::tensor::mish_kernels(),
            "act_ms": {"median": quantile(&self.lat, 0.5), "p10": quantile(&self.lat, 0.1), "p90": quantile(&self.lat, 0.9)},
            "act_batch_states_per_s": self.states_per_s,
            "peak_rss_mib": self.rss,
        })
    }
}

/// The default timing: updates/s at the official settings on synthetic
/// data, the machine's f32 product speed, acting latency and throughput.
fn measure(args: &Args, o: usize, d: usize, pool: &rayon::ThreadPool) -> Result<Measured> {
    let seconds = if args.quick {
        args.seconds.min(3.0)
    } else {
        args.seconds
    };
    let rows = args
        .dataset_rows
        .unwrap_or(if args.quick { 100_000 } else { 1_000_000 });
    if rows < 256 {
        bail!("--dataset-rows must be at least the batch size (256)");
    }
    let cfg = DacConfig {
        obs_dim: o,
        act_dim: d,
        precision: args.precision,
        ..DacConfig::default()
    };
    let mut rng = Rng::new(0);
    let data = synthetic(rows, o, d, &mut rng);
    let mut agent = Agent::<f32>::new(cfg.clone(), 1).context("the official settings")?;
    if args.reference_paths {
        agent.engine.paths = Paths::Reference;
    }
    let window = if args.quick { 2 } else { 5 };
    let rates = time_updates(&mut agent, &data, pool, window, seconds)?;
    let gemm_seconds = if args.quick { 1.0 } else { 3.0 };
    let gemm_at = |p| gemm_gflops(pool, p, cfg.batch_size * cfg.n_q, cfg.hidden, gemm_seconds);
    let (gemm, gemm_bf16) = (gemm_at(Precision::F32), gemm_at(Precision::Bf16));
    let (fma_peak, bf16_peak) = (peaks::fma_peak(pool), peaks::bf16_peak(pool));
    let acting = if args.reference_paths {
        Acting::agent_only(&agent)
    } else {
        Acting::of(&agent)
    };
    let (calls, reps) = if args.quick { (30, 3) } else { (200, 10) };
    let (lat, states_per_s) = time_acting(&acting, o, pool, calls, reps, &mut rng);
    let (model, feats) = cpu_model();
    Ok(Measured {
        flops: flops_per_update(&cfg),
        cfg,
        threads: pool.current_num_threads(),
        rows,
        data_mib: view_bytes(&data) as f64 / 1048576.0,
        reference: args.reference_paths,
        rates,
        gemm,
        gemm_bf16,
        fma_peak,
        bf16_peak,
        lat,
        states_per_s,
        rss: peak_rss_mib(),
        model,
        feats,
    })
}

fn run(args: Args) -> Result<()> {
    let (o, d) = sizes(&args)?;
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be a positive number");
    }
    if args.env_steps {
        return envs::env_steps(&args);
    }
    if args.render {
        return envs::render(&args);
    }
    let pool = args.threads.pool()?;
    if args.sweep {
        return sweep(&args, o, d, &pool);
    }
    let m = measure(&args, o, d, &pool)?;
    m.print();
    if let Some(path) = &args.json {
        dac::atomic::write_atomic(path, serde_json::to_string_pretty(&m.json())?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    dac::runtime::keep_freed_memory();
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
