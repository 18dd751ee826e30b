//! The files a run writes besides its checkpoints: `metrics.csv`,
//! `eval.csv` and `online.csv` (append-only, cut back to a checkpoint's
//! lengths on resume), `summary.json` and `curve.png` (see the table in
//! [`crate::train`]).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::checkpoint::{EvalRow, LoopState};
use super::eval::has_success;
use super::online::{Online, OnlineEpisode};
use super::settings::{FINAL_EVALS, RunConfig, RunSettings};
use crate::atomic::reopen_cut;
use crate::dac::StepStats;
use crate::plot::{CurvesFigure, Panel, Series, curves_figure};
use crate::task::Task;

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean normalised score of the last 5 evaluations (fewer if fewer);
    /// NaN (JSON `null`) for a task without scores.
    #[serde(deserialize_with = "super::checkpoint::nan_if_null")]
    pub final_score: f64,
    /// Best normalised score of any evaluation; NaN (JSON `null`) for a
    /// task without scores or a run without evaluations.
    #[serde(deserialize_with = "super::checkpoint::nan_if_null")]
    pub best_score: f64,
    /// Training steps done.
    pub steps: u64,
    /// Wall time of the whole run (over resumes), seconds.
    pub wall_s: f64,
    /// steps / wall_s.
    pub updates_per_s: f64,
    /// Number of evaluations.
    pub evaluations: usize,
    /// The task.
    pub env: Task,
    /// The preset used.
    pub preset: String,
    /// The online phase, for runs with `--finetune-at`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineSummary>,
    /// The datasets trained on, each from its step, when there was more
    /// than one file or fingerprint (config.toml's dataset history).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub datasets: Vec<super::settings::DatasetUse>,
}

/// The online phase's figures in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineSummary {
    /// The update online fine-tuning started at.
    pub finetune_at: u64,
    /// Environment steps taken (one per online update).
    pub env_steps: u64,
    /// Online episodes finished.
    pub episodes: usize,
    /// Mean raw return of the last 10 finished episodes (NaN-free: absent
    /// when none finished).
    pub last10_return: Option<f64>,
    /// Mean normalised score of the last 10 finished episodes.
    pub last10_score: Option<f64>,
    /// Online iterations (environment step + update) per second,
    /// evaluations excluded.
    pub online_steps_per_s: f64,
    /// Offline iterations (batch + update) per second in the same run,
    /// evaluations excluded (absent with `--finetune-at 0`).
    pub offline_updates_per_s: Option<f64>,
}

/// `metrics.csv`'s header: the step, then [`StepStats::named`]'s names.
pub(crate) fn metrics_header() -> String {
    let mut h = String::from("step");
    for (name, _) in StepStats::default().named() {
        h.push(',');
        h.push_str(name);
    }
    h.push('\n');
    h
}
pub(crate) const EVAL_HEADER: &str =
    "step,mean_return,median_return,std_return,min_return,max_return,normalized_score\n";
/// The goal tasks' `eval.csv` header (antmaze, pen): the success rate added.
pub(crate) const EVAL_HEADER_SUCCESS: &str = "step,mean_return,median_return,std_return,min_return,max_return,normalized_score,success_rate\n";
/// The gym flavours' header without Minari references: the figure is 100 x
/// the success rate, not a D4RL normalised score, and is named so.
pub(crate) const EVAL_HEADER_GYM_SUCCESS: &str = "step,mean_return,median_return,std_return,min_return,max_return,success_percent,success_rate\n";
/// The kitchen's header: the all-tasks success rate and the mean number of
/// tasks done.
pub(crate) const EVAL_HEADER_KITCHEN: &str = "step,mean_return,median_return,std_return,min_return,max_return,normalized_score,success_rate,tasks_completed\n";

/// Whether the run's score figure is a success rate in percent rather than
/// a D4RL normalised score: the gym mazes without Minari references.
fn scores_success_percent(run: &RunSettings) -> bool {
    run.antmaze.as_ref().is_some_and(|a| !a.flavour.is_d4rl()) && run.scores_success()
}

pub(crate) fn eval_header(run: &RunSettings) -> &'static str {
    if scores_success_percent(run) {
        EVAL_HEADER_GYM_SUCCESS
    } else if run.env == Task::Kitchen {
        EVAL_HEADER_KITCHEN
    } else if has_success(run.env) {
        EVAL_HEADER_SUCCESS
    } else {
        EVAL_HEADER
    }
}

/// The name of the score figure in curves and messages.
pub(crate) fn score_label(run: &RunSettings) -> &'static str {
    if scores_success_percent(run) {
        "success (%)"
    } else {
        "normalised score"
    }
}
pub(crate) const ONLINE_HEADER: &str = "step,episode,return,normalized_score,length,terminated\n";

pub(crate) fn online_line(e: &OnlineEpisode) -> String {
    format!(
        "{},{},{},{},{},{}\n",
        e.step,
        e.episode,
        e.ret,
        e.score.map_or("".into(), |s| s.to_string()),
        e.length,
        e.terminated as u8
    )
}

/// The TensorBoard scalars of a `metrics.csv` row: `train/<column>`.
pub(crate) fn metrics_scalars(s: &StepStats) -> Vec<(String, f64)> {
    s.named()
        .iter()
        .map(|(k, v)| (format!("train/{k}"), *v))
        .collect()
}

/// The TensorBoard scalars of an `eval.csv` row: `eval/<column>` (the
/// score under the column's name, `normalized_score` or `success_percent`).
pub(crate) fn eval_scalars(e: &EvalRow, score_column: &str) -> Vec<(String, f64)> {
    let mut v = vec![
        ("eval/mean_return".to_string(), e.mean),
        ("eval/median_return".to_string(), e.median),
        ("eval/std_return".to_string(), e.std),
        ("eval/min_return".to_string(), e.min),
        ("eval/max_return".to_string(), e.max),
        (format!("eval/{score_column}"), e.score),
    ];
    if let Some(s) = e.success_rate {
        v.push(("eval/success_rate".into(), s));
    }
    if let Some(t) = e.tasks_completed {
        v.push(("eval/tasks_completed".into(), t));
    }
    v
}

/// The TensorBoard scalars of an `online.csv` row, at its update count.
pub(crate) fn online_scalars(e: &OnlineEpisode) -> Vec<(String, f64)> {
    let mut v = vec![
        ("online/return".to_string(), e.ret),
        ("online/length".to_string(), e.length as f64),
        ("online/terminated".to_string(), e.terminated as u8 as f64),
    ];
    if let Some(s) = e.score {
        v.push(("online/normalized_score".into(), s));
    }
    v
}

/// The name of the score column of `eval.csv` (its seventh).
pub(crate) fn score_column(run: &RunSettings) -> &'static str {
    if scores_success_percent(run) {
        "success_percent"
    } else {
        "normalized_score"
    }
}

pub(crate) fn metrics_line(step: u64, s: &StepStats) -> String {
    let mut line = step.to_string();
    for (_, x) in s.named() {
        write!(line, ",{x}").unwrap();
    }
    line.push('\n');
    line
}

pub(crate) fn eval_line(e: &EvalRow) -> String {
    let mut l = format!(
        "{},{},{},{},{},{},{}",
        e.step, e.mean, e.median, e.std, e.min, e.max, e.score
    );
    if let Some(s) = e.success_rate {
        write!(l, ",{s}").unwrap();
    }
    if let Some(t) = e.tasks_completed {
        write!(l, ",{t}").unwrap();
    }
    l.push('\n');
    l
}

/// An append-only CSV file that can be cut back to a saved length.
pub(crate) struct Csv {
    file: std::fs::File,
    path: PathBuf,
}

impl Csv {
    pub(crate) fn create(path: PathBuf, header: &str) -> Result<Csv> {
        let mut file =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        file.write_all(header.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Csv { file, path })
    }

    /// Opens for appending after cutting to `len` bytes (rows written
    /// after the checkpoint a resumed run starts from are dropped).
    pub(crate) fn resume(path: PathBuf, len: u64) -> Result<Csv> {
        let file = reopen_cut(&path, len)?;
        Ok(Csv { file, path })
    }

    pub(crate) fn append(&mut self, line: &str) -> Result<()> {
        self.file
            .write_all(line.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))
    }

    /// Flushes to disk and returns the length.
    pub(crate) fn sync(&mut self) -> Result<u64> {
        let what = || format!("writing {}", self.path.display());
        self.file.sync_data().with_context(what)?;
        Ok(self.file.metadata().with_context(what)?.len())
    }
}

/// The final score: mean of the last [`FINAL_EVALS`] evaluations' scores.
pub fn final_score(evals: &[EvalRow]) -> f64 {
    let k = evals.len().clamp(1, FINAL_EVALS);
    let tail = &evals[evals.len().saturating_sub(FINAL_EVALS)..];
    tail.iter().map(|e| e.score).sum::<f64>() / k as f64
}

pub(crate) fn summary(
    cfg: &RunConfig,
    state: &LoopState,
    online: Option<&Online>,
    steps: u64,
) -> Summary {
    let online = cfg.run.protocol.finetune_at.map(|k| {
        let st = online.map(|o| &o.state);
        let eps = st.map_or(&[][..], |s| &s.episodes[..]);
        let tail = &eps[eps.len().saturating_sub(10)..];
        let mean = |f: &dyn Fn(&OnlineEpisode) -> Option<f64>| {
            let v: Option<Vec<f64>> = tail.iter().map(f).collect();
            v.filter(|v| !v.is_empty())
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
        };
        let env_steps = st.map_or(0, |s| s.env_steps);
        OnlineSummary {
            finetune_at: k,
            env_steps,
            episodes: eps.len(),
            last10_return: mean(&|e| Some(e.ret)),
            last10_score: mean(&|e| e.score),
            online_steps_per_s: env_steps as f64 / st.map_or(0.0, |s| s.wall_s).max(1e-9),
            offline_updates_per_s: (k > 0 && state.offline_s > 0.0)
                .then(|| k.min(steps) as f64 / state.offline_s),
        }
    });
    Summary {
        final_score: final_score(&state.evals),
        best_score: state
            .evals
            .iter()
            .map(|e| e.score)
            .filter(|s| !s.is_nan())
            .reduce(f64::max)
            .unwrap_or(f64::NAN),
        steps,
        wall_s: state.wall_s,
        updates_per_s: steps as f64 / state.wall_s.max(1e-9),
        evaluations: state.evals.len(),
        env: cfg.run.env,
        preset: cfg.run.preset.clone(),
        online,
        datasets: cfg.run.dataset_history.clone(),
    }
}

pub(crate) fn write_curve(
    path: &Path,
    cfg: &RunConfig,
    state: &LoopState,
    online: Option<&Online>,
) -> Result<()> {
    let score = Series::new(
        "evaluation",
        state
            .evals
            .iter()
            .map(|e| (e.step as f64, e.score))
            .collect(),
    );
    let mut score_series = vec![score];
    if let Some(k) = cfg.run.protocol.finetune_at {
        let eps: &[OnlineEpisode] = online.map_or(&[], |o| &o.state.episodes);
        let online_pts: Vec<(f64, f64)> = eps
            .iter()
            .filter_map(|e| Some((e.step as f64, e.score?)))
            .collect();
        let ys = state
            .evals
            .iter()
            .map(|e| e.score)
            .chain(online_pts.iter().map(|p| p.1))
            .filter(|y| y.is_finite());
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), y| {
            (l.min(y), h.max(y))
        });
        score_series.push(Series::new("online episodes", online_pts));
        if lo.is_finite() {
            score_series.push(Series::new(
                format!("online from step {k}"),
                vec![(k as f64, lo), (k as f64, hi)],
            ));
        }
    }
    let loss = Series::new(
        "critic loss",
        state
            .critic_loss
            .iter()
            .map(|&(s, l)| (s as f64, l))
            .collect(),
    );
    let fig = CurvesFigure {
        title: format!(
            "{} ({}), seed {}",
            cfg.run
                .dataset
                .file_name()
                .map_or("".into(), |s| s.to_string_lossy()),
            cfg.run.preset,
            cfg.run.protocol.seed
        ),
        panels: vec![
            Panel {
                y_label: score_label(&cfg.run).into(),
                series: score_series,
                ..Panel::default()
            },
            Panel {
                y_label: "critic loss".into(),
                series: vec![loss],
                log_y: true,
                ..Panel::default()
            },
        ],
        ..CurvesFigure::default()
    };
    curves_figure(path, &fig)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run without scores (NaN, which JSON writes as `null`) reads its
    /// own `summary.json` back, as NaN.
    #[test]
    fn a_summary_without_scores_reads_back() {
        let s = Summary {
            final_score: f64::NAN,
            best_score: f64::NAN,
            steps: 10,
            wall_s: 1.0,
            updates_per_s: 10.0,
            evaluations: 0,
            env: Task::Bandit,
            preset: "bandit".into(),
            online: None,
            datasets: vec![],
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(
            text.contains(r#""final_score":null,"best_score":null"#),
            "{text}"
        );
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert!(back.final_score.is_nan() && back.best_score.is_nan());
        assert_eq!(back.steps, 10);
    }
}
