//! The four D4RL files and `collect.json`.

use super::{
    Chosen, CollectSettings, DatasetSummary, Instant, MetaValue, Path, REPORT_FILE, ROLLOUT_SALT,
    RunState, Snapshot, Task, choose, d4rl, policy_metadata, rollout, summarize, write_atomic,
    write_atomic_with,
};
use anyhow::{Context, Result};
use serde::Serialize;

/// One written file in `collect.json`.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetEntry {
    /// File name inside the output directory.
    pub file: String,
    /// Its `dac dataset info --env ENV` summary.
    pub info: DatasetSummary,
}

/// `collect.json`.
#[derive(Clone, Debug, Serialize)]
pub struct CollectReport {
    /// The run's settings.
    pub settings: CollectSettings,
    /// Every snapshot.
    pub snapshots: Vec<Snapshot>,
    /// Which were chosen (indices into `snapshots`).
    pub chosen: Chosen,
    /// Step of the medium snapshot.
    pub medium_step: u64,
    /// Step of the expert snapshot.
    pub expert_step: u64,
    /// The written files.
    pub datasets: Vec<DatasetEntry>,
    /// SAC training wall-clock seconds (summed over resumes).
    pub train_seconds: f64,
    /// Seconds spent writing the datasets in the final session.
    pub dataset_seconds: f64,
}

/// Rolls out the chosen snapshots and writes the four files and
/// `collect.json`.
pub(super) fn write_datasets(run: &RunState, out: &Path) -> Result<CollectReport> {
    let t0 = Instant::now();
    let s = &run.settings;
    let task = s.env;
    let snaps = &run.state.snapshots;
    let chosen = choose(snaps, s.warmup).context("no snapshot was taken")?;
    let (med, exp) = (&snaps[chosen.medium], &snaps[chosen.expert]);
    println!(
        "expert: step {} return {:.1} (score {:.1}); medium: step {} return {:.1} (score {:.1}), target {:.1}",
        exp.step,
        exp.mean_return,
        exp.normalized_score,
        med.step,
        med.mean_return,
        med.normalized_score,
        chosen.medium_target_return
    );
    let (pm, pe) = (&run.policies[chosen.medium], &run.policies[chosen.expert]);
    let base = |name: &str, snap: Option<&Snapshot>| {
        let mut m = vec![
            ("algorithm".to_string(), MetaValue::Str("SAC".into())),
            (
                "environment".into(),
                MetaValue::Str(format!("{}-v4", gym_name(task))),
            ),
            ("dataset".into(), MetaValue::Str(format!("{task}-{name}"))),
            ("seed".into(), MetaValue::I64(s.seed as i64)),
        ];
        if let Some(sn) = snap {
            m.push(("iteration".into(), MetaValue::I64(sn.step as i64)));
            m.push(("eval_return".into(), MetaValue::F64(sn.mean_return)));
            m.push((
                "normalized_score".into(),
                MetaValue::F64(sn.normalized_score),
            ));
        }
        m
    };
    let mut entries = Vec::new();
    let mut write = |name: &str, raw: d4rl::RawDataset, ex: d4rl::Extras| -> Result<()> {
        let file = format!("{task}-{name}.hdf5");
        let path = out.join(&file);
        write_atomic_with(&path, |tmp| d4rl::write(tmp, &raw, &ex))?;
        let (info, _, _) = summarize(&path, Some(task))?;
        println!(
            "wrote {} ({} rows, {} episodes, mean normalised return {})",
            path.display(),
            info.rows,
            info.episodes,
            info.normalized_score
                .map_or("-".to_string(), |x| format!("{:.1}", x.mean))
        );
        entries.push(DatasetEntry { file, info });
        Ok(())
    };
    let with_meta = |(raw, mut ex): (d4rl::RawDataset, d4rl::Extras),
                     meta: Vec<(String, MetaValue)>| {
        ex.metadata = meta;
        (raw, ex)
    };
    // The replay file first: it needs no rollout.
    let mut meta_r = base("medium-replay", Some(med));
    meta_r.extend(policy_metadata(pm));
    let (raw_r, ex_r) = with_meta(run.replay.to_d4rl(med.step as usize), meta_r);
    write("medium-replay", raw_r, ex_r)?;
    let (medium, expert) = rayon::join(
        || rollout(task, pm, s.rows, s.seed ^ ROLLOUT_SALT ^ 1),
        || rollout(task, pe, s.rows, s.seed ^ ROLLOUT_SALT ^ 2),
    );
    let (medium, expert) = (medium?, expert?);
    let mut meta_m = base("medium", Some(med));
    meta_m.extend(policy_metadata(pm));
    let (raw_m, ex_m) = with_meta(medium.to_d4rl(medium.len), meta_m.clone());
    write("medium", raw_m.clone(), ex_m.clone())?;
    let mut meta_e = base("expert", Some(exp));
    meta_e.extend(policy_metadata(pe));
    let (raw_e, ex_e) = with_meta(expert.to_d4rl(expert.len), meta_e);
    write("expert", raw_e.clone(), ex_e.clone())?;
    let mut meta_me = base("medium-expert", None);
    meta_me.push(("medium_iteration".into(), MetaValue::I64(med.step as i64)));
    meta_me.push(("expert_iteration".into(), MetaValue::I64(exp.step as i64)));
    let (raw_me, ex_me) = concat(&raw_m, &ex_m, &raw_e, &ex_e);
    write(
        "medium-expert",
        raw_me,
        d4rl::Extras {
            metadata: meta_me,
            ..ex_me
        },
    )?;

    let report = CollectReport {
        settings: s.clone(),
        snapshots: snaps.clone(),
        medium_step: med.step,
        expert_step: exp.step,
        chosen,
        datasets: entries,
        train_seconds: run.state.wall_s,
        dataset_seconds: t0.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&report).context("writing collect.json")?;
    write_atomic(&out.join(REPORT_FILE), json.as_bytes())?;
    println!("wrote {}", out.join(REPORT_FILE).display());
    Ok(report)
}

/// Gymnasium's name of a task (`Hopper`, `Walker2d`, `HalfCheetah`).
pub(super) fn gym_name(task: Task) -> &'static str {
    match task {
        Task::Hopper => "Hopper",
        Task::Walker2d => "Walker2d",
        Task::Halfcheetah => "HalfCheetah",
        Task::Antmaze => "AntMaze",
        Task::Bandit => "Bandit",
        Task::Pen => "AdroitHandPen",
        Task::Kitchen => "FrankaKitchen",
        Task::Custom => "Custom",
    }
}

/// Two datasets one after the other (with their `infos`).
pub(super) fn concat(
    a: &d4rl::RawDataset,
    ea: &d4rl::Extras,
    b: &d4rl::RawDataset,
    eb: &d4rl::Extras,
) -> (d4rl::RawDataset, d4rl::Extras) {
    let cat = |x: &[f32], y: &[f32]| [x, y].concat();
    let catb = |x: &[bool], y: &[bool]| [x, y].concat();
    let next = match (&a.next_observations, &b.next_observations) {
        (Some(x), Some(y)) => Some(cat(x, y)),
        _ => None,
    };
    let raw = d4rl::RawDataset {
        obs_dim: a.obs_dim,
        act_dim: a.act_dim,
        len: a.len + b.len,
        observations: cat(&a.observations, &b.observations),
        actions: cat(&a.actions, &b.actions),
        rewards: cat(&a.rewards, &b.rewards),
        terminals: catb(&a.terminals, &b.terminals),
        timeouts: catb(&a.timeouts, &b.timeouts),
        next_observations: next,
        next_obs_source: a.next_obs_source,
    };
    let cols = |x: &Option<d4rl::Columns>, y: &Option<d4rl::Columns>| match (x, y) {
        (Some(x), Some(y)) => Some(d4rl::Columns {
            cols: x.cols,
            data: cat(&x.data, &y.data),
        }),
        _ => None,
    };
    let ex = d4rl::Extras {
        qpos: cols(&ea.qpos, &eb.qpos),
        qvel: cols(&ea.qvel, &eb.qvel),
        metadata: Vec::new(),
    };
    (raw, ex)
}
