//! dac's side of the step-by-step comparison with the authors' learner
//! (scripts/authors/step_compare.py, docs/ALGORITHM.md section 4): starts
//! dac's learner from the parameters in a trace file and steps it with
//! [`Agent::update_drawn`] on the trace's batches and random draws.
//!
//! ```text
//! cargo run --release --example authors_replay -- TRACE.safetensors OUT_DIR
//! ```
//!
//! The trace (safetensors, f32) holds the initial `actor.*`, `actor_tar.*`,
//! `critic.*` and `critic_tar.*` tensors under the checkpoint's names
//! (`dac::train::checkpoint::visit_tensors`), and per step `k` (from 1) the
//! batch `stepK.{s,a,r,s2,mask}` and the draws `stepK.target_start`
//! (`B N_q x d`, row `n B + i` is sample `n` of next state `i`),
//! `stepK.target_z0 .. z{T-2}` (the chain's noise at t = T .. 2), `stepK.t`
//! (B x 1, 1..=T) and `stepK.eps` (B x d). Its metadata names the preset,
//! `obs_dim`, `act_dim`, `batch`, `steps`, `total_steps` (the cosine
//! horizon), optionally `actor_ema_start`, and `params_at` (steps after which the parameters are written
//! to `OUT_DIR/params-K.safetensors`). Prints one JSON line per step:
//! the step's statistics (`StepStats::named`).
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use dac::codec::{TensorReader, TensorWriter, read_metadata};
use dac::dac::agent::{StepDraws, actor_inputs};
use dac::dac::sampler::ChainNoise;
use dac::dac::{Agent, DacConfig};
use dac::data::Batch;
use dac::tensor::Rng;
use dac::train::checkpoint::visit_tensors;

fn meta<T: std::str::FromStr>(m: &HashMap<String, String>, key: &str) -> Result<T> {
    m.get(key)
        .with_context(|| format!("the trace's metadata has no `{key}`"))?
        .parse()
        .map_err(|_| anyhow::anyhow!("the trace's `{key}` is not a number"))
}

/// Whether `name` is a network tensor (not an optimiser moment).
fn is_network(name: &str) -> bool {
    !name.contains("_opt.")
}

fn replay(trace: &Path, out: &Path) -> Result<()> {
    let bytes = std::fs::read(trace).with_context(|| format!("reading {}", trace.display()))?;
    let m = read_metadata(&bytes, trace)?;
    let r = TensorReader::new(&bytes, trace)?;
    let preset = m.get("preset").context("the trace names no preset")?;
    let mut cfg = DacConfig::preset(preset).with_context(|| format!("unknown preset {preset}"))?;
    cfg.obs_dim = meta(&m, "obs_dim")?;
    cfg.act_dim = meta(&m, "act_dim")?;
    cfg.batch_size = meta(&m, "batch")?;
    cfg.total_steps = meta(&m, "total_steps")?;
    if m.contains_key("actor_ema_start") {
        cfg.actor_ema_start = meta(&m, "actor_ema_start")?;
    }
    let steps: u64 = meta(&m, "steps")?;
    let params_at: Vec<u64> = m
        .get("params_at")
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_default();
    let mut agent = Agent::<f32>::new(cfg.clone(), 0).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut missing = None;
    visit_tensors(&mut agent, &mut |name, t| {
        if !is_network(&name) || missing.is_some() {
            return;
        }
        match r.f32_tensor(&name) {
            Ok(x) if x.shape() == t.shape() => *t = x,
            Ok(x) => missing = Some(format!("{name}: {:?}, dac has {:?}", x.shape(), t.shape())),
            Err(e) => missing = Some(format!("{e:#}")),
        }
    });
    if let Some(e) = missing {
        bail!("{e}");
    }
    let sched = agent.schedule();
    for k in 1..=steps {
        let get = |n: &str| r.f32_tensor(&format!("step{k}.{n}"));
        let batch = Batch {
            s: get("s")?,
            a: get("a")?,
            r: get("r")?,
            s2: get("s2")?,
            mask: get("mask")?,
        };
        let z = (0..sched.steps - 1)
            .map(|j| get(&format!("target_z{j}")))
            .collect::<Result<Vec<_>>>()?;
        let t: Vec<usize> = get("t")?.data().iter().map(|&x| x as usize).collect();
        if t.iter().any(|&x| !(1..=sched.steps).contains(&x)) {
            bail!("step {k}: a t outside 1..={}", sched.steps);
        }
        let eps = get("eps")?;
        let all_terminal = batch.mask.data().iter().all(|&x| x == 0.0);
        let start = get("target_start")?;
        let draws = StepDraws {
            target: (!all_terminal).then_some(ChainNoise { start, z }),
            convex_weights: Vec::new(),
            actor: actor_inputs(&sched, &batch.a, t, eps),
            chain_rng: Rng::new(0),
        };
        let st = agent.update_drawn(&batch, &draws);
        let mut line = serde_json::Map::new();
        line.insert("step".into(), k.into());
        for (name, v) in st.named() {
            line.insert(name.into(), v.into());
        }
        println!("{}", serde_json::Value::Object(line));
        if params_at.contains(&k) {
            let mut w = TensorWriter::new();
            let mut copy = agent.clone();
            let mut take = w.take();
            visit_tensors(&mut copy, &mut |name, t| {
                if is_network(&name) {
                    take(name, t)
                }
            });
            drop(take);
            let p = out.join(format!("params-{k}.safetensors"));
            std::fs::write(&p, w.encode(HashMap::new())?)
                .with_context(|| format!("writing {}", p.display()))?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [trace, out] = args.as_slice() else {
        eprintln!("usage: authors_replay TRACE.safetensors OUT_DIR");
        return ExitCode::from(2);
    };
    match replay(trace, out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
