//! Writes dac's Q-learning view of a dataset file (docs/ALGORITHM.md
//! section 6) as safetensors, for comparing array by array with another
//! code's loading path (scripts/authors/data_compare.py).
//!
//! ```text
//! cargo run --release --example qlearning_view -- FILE OUT.safetensors [SHAPING]
//! ```
//!
//! SHAPING is a `--reward-shaping` rule (default `iql-locomotion`). The
//! file holds `observations`, `actions` (clipped), `rewards` (shaped),
//! `next_observations`, `masks` and `rows` (the dataset row of each
//! transition), one row per transition, and `trajectory_returns` (the raw
//! return of each trajectory the shaping saw), all f32 except the returns
//! (f64, as dac sums them).
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use dac::codec::TensorWriter;
use dac::data::{RewardShaping, ViewOptions, load_transitions};

fn write(file: &Path, out: &Path, shaping: RewardShaping) -> Result<()> {
    let opts = ViewOptions {
        shaping,
        clip_actions: true,
    };
    let t = load_transitions(file, &opts, None)?;
    let mut w = TensorWriter::new();
    let n = t.len;
    w.f32_matrix("observations".into(), n, t.obs_dim, &t.obs);
    w.f32_matrix("actions".into(), n, t.act_dim, &t.actions);
    w.f32_matrix("rewards".into(), n, 1, &t.rewards);
    w.f32_matrix("next_observations".into(), n, t.obs_dim, &t.next_obs);
    w.f32_matrix("masks".into(), n, 1, &t.masks);
    let rows: Vec<f32> = t.rows.iter().map(|&r| r as f32).collect();
    w.f32_matrix("rows".into(), n, 1, &rows);
    let mut meta = HashMap::new();
    meta.insert(
        "trajectory_returns".to_string(),
        serde_json::to_string(&t.trajectory_returns)?,
    );
    meta.insert("shaping".to_string(), shaping.to_string());
    std::fs::write(out, w.encode(meta)?).with_context(|| format!("writing {}", out.display()))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (file, out, shaping) = match args.as_slice() {
        [f, o] => (f, o, "iql-locomotion"),
        [f, o, s] => (f, o, s.as_str()),
        _ => {
            eprintln!("usage: qlearning_view FILE OUT.safetensors [SHAPING]");
            return ExitCode::from(2);
        }
    };
    let shaping = match shaping.parse::<RewardShaping>() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    match write(&PathBuf::from(file), &PathBuf::from(out), shaping) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
