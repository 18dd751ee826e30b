//! Rollouts of a snapshot policy into a replay buffer, and its D4RL metadata.

use super::{GaussianPolicy, MetaValue, Replay, Rng, Task, Tensor, episode_seed, make_env};
use crate::sac::replay::Transition;
use anyhow::Result;

pub(super) fn row(obs: &[f64]) -> Tensor<f32> {
    Tensor::from_fn(1, obs.len(), |_, j| obs[j] as f32)
}

/// A stochastic action of `policy` in state `obs`.
pub(super) fn sample_action(policy: &GaussianPolicy<f32>, obs: &[f64], rng: &mut Rng) -> Vec<f64> {
    let eps = Tensor::randn(1, policy.act_dim(), rng);
    let (a, _) = policy.sample(&row(obs), &eps);
    a.data().iter().map(|&v| v as f64).collect()
}

/// `rows` steps of `policy` with stochastic actions, episodes seeded from
/// `seed` one after another.
pub fn rollout(task: Task, policy: &GaussianPolicy<f32>, rows: usize, seed: u64) -> Result<Replay> {
    let mut env = make_env(task)?;
    let mut rng = Rng::new(seed);
    let mut out = Replay::new(
        task.obs_dim(),
        task.act_dim(),
        env.qpos().len(),
        env.qvel().len(),
    );
    let mut episode = 0;
    while out.len < rows {
        let mut obs = env.reset(episode_seed(seed, episode));
        episode += 1;
        while out.len < rows {
            let a = sample_action(policy, &obs, &mut rng);
            let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
            let st = env.step(&a)?;
            out.push(&Transition {
                obs: &obs,
                act: &a,
                rew: st.reward,
                next_obs: &st.obs,
                terminated: st.terminated,
                truncated: st.truncated,
                qpos: &qpos,
                qvel: &qvel,
            });
            if st.done() {
                break;
            }
            obs = st.obs;
        }
    }
    Ok(out)
}

/// The D4RL `metadata/policy/*` entries of a policy.
pub fn policy_metadata(policy: &GaussianPolicy<f32>) -> Vec<(String, MetaValue)> {
    let mut out = Vec::new();
    let layers = &policy.net.layers;
    let ad = policy.act_dim();
    let torch = |w: &Tensor<f32>, cols: std::ops::Range<usize>| {
        // (out x in), row-major: row o is column o of our (in x out) W.
        let mut data = Vec::with_capacity(w.rows() * cols.len());
        for o in cols.clone() {
            data.extend_from_slice(w.col(o));
        }
        MetaValue::F32Mat {
            rows: cols.len(),
            cols: w.rows(),
            data,
        }
    };
    for (l, layer) in layers.iter().enumerate() {
        let n = layer.fan_out();
        let heads: Vec<(String, std::ops::Range<usize>)> = if l + 1 < layers.len() {
            vec![(format!("fc{l}"), 0..n)]
        } else {
            vec![
                ("last_fc".into(), 0..ad),
                ("last_fc_log_std".into(), ad..2 * ad),
            ]
        };
        for (name, cols) in heads {
            out.push((
                format!("policy/{name}/weight"),
                torch(&layer.w, cols.clone()),
            ));
            out.push((
                format!("policy/{name}/bias"),
                MetaValue::F32s(layer.b.data()[cols].to_vec()),
            ));
        }
    }
    out.push(("policy/nonlinearity".into(), MetaValue::Str("relu".into())));
    out.push((
        "policy/output_distribution".into(),
        MetaValue::Str("tanh_gaussian".into()),
    ));
    out
}
