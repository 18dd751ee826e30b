//! What the run-folder guarantees cost (BENCHMARKS.md, "Run files"): the
//! dataset fingerprint against loading the dataset it fingerprints (2M
//! hopper-sized rows), and the checkpoint checksum against writing the
//! checkpoint (the hopper preset's networks). Plain timings, medians with
//! min and max over repeats, printed as a table.
//!
//! cargo bench --bench run_files

use std::path::PathBuf;
use std::time::Instant;

use dac::dac::{Agent, DacConfig};
use dac::data::{self, Batcher, RawDataset, RewardShaping, Sampling, ViewOptions};
use dac::tensor::Rng;
use dac::train::checkpoint::{self, LoopState};

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

fn time(n: usize, mut f: impl FnMut()) -> (f64, f64, f64) {
    stats(
        (0..n)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn main() {
    // `cargo test --all-targets` runs benches once as tests: skip there.
    if !std::env::args().any(|a| a == "--bench") {
        println!("run_files: a benchmark; run it with `cargo bench --bench run_files`");
        return;
    }
    let rows = 2_000_000;
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-run-files");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("hopper-2m.hdf5");
    if !file.exists() {
        let mut rng = Rng::new(0);
        let mut raw = RawDataset {
            obs_dim: 11,
            act_dim: 3,
            len: rows,
            ..Default::default()
        };
        raw.observations = (0..rows * 11).map(|_| rng.normal() as f32).collect();
        raw.actions = (0..rows * 3)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        raw.rewards = (0..rows).map(|_| rng.normal() as f32).collect();
        raw.terminals = (0..rows).map(|i| i % 997 == 996).collect();
        raw.timeouts = (0..rows).map(|i| i % 1000 == 999).collect();
        data::d4rl::write(&file, &raw, &Default::default()).unwrap();
    }
    let opts = ViewOptions {
        shaping: RewardShaping::default_for(dac::task::Task::Hopper),
        clip_actions: true,
    };
    let mut view = None;
    let load = time(3, || {
        view = Some(data::load_transitions(&file, &opts, None).unwrap())
    });
    let view = view.unwrap();
    let fp = time(5, || {
        std::hint::black_box(view.fingerprint());
    });

    let cfg = DacConfig::preset("hopper-medium").unwrap();
    let agent = Agent::<f32>::new(cfg, 0).unwrap();
    let batcher = Batcher::new(1000, Sampling::Shuffled, 0).unwrap();
    let state = LoopState::default();
    let run = dir.join("ckpt");
    let save = time(5, || {
        checkpoint::save(&run, &agent, &batcher, &state, None).unwrap()
    });
    let (bytes, _) = checkpoint::tensors_to_bytes(&agent, None).unwrap();
    let sum = time(10, || {
        std::hint::black_box(dac::checksum::hash(&bytes));
    });
    println!("| what | median s | min s | max s |");
    println!("|---|---:|---:|---:|");
    let row =
        |w: &str, (m, lo, hi): (f64, f64, f64)| println!("| {w} | {m:.4} | {lo:.4} | {hi:.4} |");
    row(&format!("load 2M-row hopper file ({rows} rows)"), load);
    row(
        &format!(
            "fingerprint of its view ({} MB)",
            view.len * (11 + 3 + 1 + 11 + 1) * 4 / 1_000_000
        ),
        fp,
    );
    row("save one hopper-preset checkpoint", save);
    row(
        &format!("checksum of its tensors ({} MB)", bytes.len() / 1_000_000),
        sum,
    );
    println!(
        "fingerprint / load: {:.3}; checksum / save: {:.3}",
        fp.0 / load.0,
        sum.0 / save.0
    );
}
