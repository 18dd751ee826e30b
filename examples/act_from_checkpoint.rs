//! Loads the newest checkpoint of a `dac train` run folder and acts on the
//! first states of the run's dataset with the acting rule of
//! docs/ALGORITHM.md section 5 (N_a candidates, argmax of the target
//! ensemble's mean Q), printing each state's action.
//!
//! ```text
//! cargo run --release --example act_from_checkpoint -- RUN_DIR [N]
//! ```
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use dac::tensor::{Rng, Tensor};
use dac::train::checkpoint;
use dac::train::settings::{load_data, read_config};

fn act(run: &Path, n: usize) -> Result<()> {
    let cfg = read_config(run)?;
    let ck = checkpoint::load_latest(run)?;
    let data = load_data(&cfg.run)?;
    let n = n.min(data.len);
    let d = data.obs_dim;
    let states = Tensor::from_row_major(n, d, &data.obs[..n * d]);
    let mut rng = Rng::new(cfg.run.protocol.seed);
    let actions = ck.agent.act(&states, &mut rng);
    println!(
        "{}: step {} of {}, {} states",
        run.display(),
        ck.agent.step,
        cfg.run.env,
        n
    );
    for i in 0..n {
        let a: Vec<String> = (0..actions.cols())
            .map(|j| format!("{:+.3}", actions.get(i, j).clamp(-1.0, 1.0)))
            .collect();
        println!("state {i}: action [{}]", a.join(", "));
    }
    Ok(())
}

fn main() -> ExitCode {
    let mut argv = std::env::args().skip(1);
    let Some(run) = argv.next().map(PathBuf::from) else {
        eprintln!("usage: act_from_checkpoint RUN_DIR [N]");
        return ExitCode::FAILURE;
    };
    let n = argv
        .next()
        .map(|s| s.parse::<usize>().context("N must be a whole number"))
        .transpose();
    match n.and_then(|n| act(&run, n.unwrap_or(5))) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
