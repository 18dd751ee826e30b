//! `dac report DIR...`: the results table from run folders.
//!
//! Every folder below the arguments that holds a `config.toml` of `dac train`
//! is a run. Finished runs (with `summary.json`) are grouped by dataset (the
//! file name without `.hdf5`) and by the settings that differ between runs
//! of the same dataset: any `[dac]` key, the preset or the protocol (`steps`,
//! `eval_every`, `eval_episodes`, `reward_shaping`); the seed, `log_every`
//! and the dataset's path are not settings. Settings that differ only
//! between datasets (the presets' `rho`, say) make no columns. For each
//! group, over its n runs with scores x_1..x_n,
//!
//! ```text
//! mean = (1/n) sum_i x_i
//! std  = sqrt( sum_i (x_i - mean)^2 / (n - 1) )      (sample standard deviation)
//! ```
//!
//! for the final score (mean of a run's last 5 evaluations, the published
//! number; beside it the paper's own number for the run's preset, its
//! Tables 1 and 5) and for the best score (its best evaluation, an optimistic
//! number, labelled as such); with n = 1 the std is undefined and shown as
//! `–` (NaN in the CSV). Unfinished runs are listed apart and never enter a
//! mean.
//!
//! Writes `report.md` (also printed), `report.csv` (one row per dataset and
//! column, full precision) and `report.png` (final scores as bars with
//! ± std whiskers) into `--out` (default: the first DIR).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::atomic::write_atomic;
use crate::plot::{BarChart, bar_chart};
use crate::sweep::{dataset_stem, value_text};
use crate::task::names::paper_score;
use crate::train::Summary;
use crate::train::checkpoint;
use crate::train::settings::read_config;

/// Options of `dac report`.
#[derive(clap::Args, Clone, Debug)]
pub struct ReportCli {
    /// Directories to search for run folders (recursively).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where report.md, report.csv and report.png go [default: the first DIR].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One run folder as the report sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The folder.
    pub dir: PathBuf,
    /// The dataset's row label: its name (file name without `.hdf5`), with
    /// its folder added when another dataset of the report has that name.
    pub dataset: String,
    /// The dataset's identity: its fingerprint as the run recorded it,
    /// else its path. Runs are grouped by this, never by the name alone.
    pub dataset_key: String,
    /// The dataset's path as the run has it.
    pub dataset_path: PathBuf,
    /// The seed.
    pub seed: u64,
    /// Steps the run is set to train.
    pub steps: u64,
    /// Every setting that may make a column, as text.
    pub settings: BTreeMap<String, String>,
    /// The summary of a finished run.
    pub summary: Option<Summary>,
    /// The newest checkpoint's step of an unfinished run.
    pub checkpoint: Option<u64>,
}

/// Mean and sample standard deviation of some scores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    /// Number of values.
    pub n: usize,
    /// Their mean (NaN when n = 0).
    pub mean: f64,
    /// Their sample standard deviation (NaN when n < 2).
    pub std: f64,
}

impl Stats {
    /// The statistics of `xs` (see the module docs).
    pub fn of(xs: &[f64]) -> Stats {
        let n = xs.len();
        let mean = if n == 0 {
            f64::NAN
        } else {
            xs.iter().sum::<f64>() / n as f64
        };
        let std = if n < 2 {
            f64::NAN
        } else {
            (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        };
        Stats { n, mean, std }
    }
}

/// One table entry: a dataset under one combination of settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Final scores.
    pub final_score: Stats,
    /// Best scores.
    pub best_score: Stats,
    /// The seeds of the finished runs, sorted.
    pub seeds: Vec<u64>,
    /// Runs of this entry that have not finished.
    pub unfinished: usize,
}

/// The table.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Settings that differ between runs of one dataset (the column keys).
    pub keys: Vec<String>,
    /// One combination of values of `keys` per column.
    pub columns: Vec<Vec<String>>,
    /// Row names, sorted.
    pub datasets: Vec<String>,
    /// The paper's score of each row's preset ([`paper_score`]).
    pub paper: Vec<Option<f64>>,
    /// `entries[row][column]`; `None` where no run has that combination.
    pub entries: Vec<Vec<Option<Entry>>>,
    /// Runs without `summary.json`, by folder.
    pub unfinished: Vec<Run>,
    /// Run folders that could not be read, with the reason.
    pub unreadable: Vec<(PathBuf, String)>,
}

/// Every run folder (a directory with `config.toml`) at or below `dir`;
/// run folders are not searched further.
pub fn find_runs(dir: &Path, found: &mut Vec<PathBuf>) -> Result<()> {
    if dir.join("config.toml").is_file() {
        found.push(dir.to_path_buf());
        return Ok(());
    }
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| e.path())
        .collect();
    subs.sort();
    for s in subs {
        find_runs(&s, found)?;
    }
    Ok(())
}

/// Reads one run folder.
pub fn load_run(dir: &Path) -> Result<Run> {
    let cfg = read_config(dir)?;
    let mut settings = BTreeMap::new();
    let dac = toml::Table::try_from(&cfg.dac).context("settings as TOML")?;
    for (k, v) in &dac {
        if !["obs_dim", "act_dim", "total_steps"].contains(&k.as_str()) {
            settings.insert(k.clone(), value_text(v));
        }
    }
    let r = &cfg.run;
    settings.insert("preset".into(), r.preset.clone());
    settings.insert("steps".into(), r.protocol.steps.to_string());
    settings.insert("eval_every".into(), r.protocol.eval_every.to_string());
    settings.insert("eval_episodes".into(), r.protocol.eval_episodes.to_string());
    settings.insert("reward_shaping".into(), r.reward_shaping.to_string());
    let sp = dir.join("summary.json");
    let summary = if sp.exists() {
        let text =
            std::fs::read_to_string(&sp).with_context(|| format!("reading {}", sp.display()))?;
        Some(
            serde_json::from_str::<Summary>(&text)
                .map_err(|e| anyhow::anyhow!("{}: not a run summary: {e}", sp.display()))?,
        )
    } else {
        None
    };
    let checkpoint = if summary.is_none() {
        checkpoint::latest_step(dir)?
    } else {
        None
    };
    Ok(Run {
        dir: dir.to_path_buf(),
        dataset: dataset_stem(&r.dataset),
        dataset_key: r.dataset_fingerprint.clone().unwrap_or_else(|| {
            r.dataset
                .canonicalize()
                .unwrap_or_else(|_| r.dataset.clone())
                .display()
                .to_string()
        }),
        dataset_path: r.dataset.clone(),
        seed: r.protocol.seed,
        steps: r.protocol.steps,
        settings,
        summary,
        checkpoint,
    })
}

/// Row labels: a dataset's name, or where two datasets of the report share
/// a name, the name with its folder (and, for one folder, its
/// fingerprint), so that different data are never one row.
fn label_datasets(mut runs: Vec<Run>) -> Vec<Run> {
    let mut keys_of: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for r in &runs {
        keys_of
            .entry(r.dataset.clone())
            .or_default()
            .insert(r.dataset_key.clone());
    }
    // The first run's dataset path per key, for the folder in the label.
    let mut folder_of: BTreeMap<String, String> = BTreeMap::new();
    for r in &runs {
        folder_of.entry(r.dataset_key.clone()).or_insert_with(|| {
            r.dataset_path
                .parent()
                .map(|d| d.display().to_string())
                .unwrap_or_default()
        });
    }
    let folders_of: BTreeMap<String, BTreeSet<String>> = keys_of
        .iter()
        .map(|(name, keys)| {
            (
                name.clone(),
                keys.iter().map(|k| folder_of[k].clone()).collect(),
            )
        })
        .collect();
    for r in &mut runs {
        if keys_of[&r.dataset].len() > 1 {
            let folder = &folder_of[&r.dataset_key];
            r.dataset = if folders_of[&r.dataset].len() == keys_of[&r.dataset].len() {
                format!("{} ({folder})", r.dataset)
            } else {
                let short: String = r.dataset_key.chars().rev().take(8).collect();
                let short: String = short.chars().rev().collect();
                format!("{} ({folder}, data {short})", r.dataset)
            };
        }
    }
    runs
}

/// Orders setting values as numbers when both are numbers, else as text.
fn value_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y),
        _ => a.cmp(b),
    }
}

impl Report {
    /// Groups `runs` into the table.
    pub fn build(runs: Vec<Run>) -> Report {
        let runs = label_datasets(runs);
        let mut by_dataset: BTreeMap<String, Vec<&Run>> = BTreeMap::new();
        for r in &runs {
            by_dataset.entry(r.dataset.clone()).or_default().push(r);
        }
        let mut keys = BTreeSet::new();
        for rs in by_dataset.values() {
            for k in rs[0].settings.keys() {
                let vals: BTreeSet<&String> = rs.iter().filter_map(|r| r.settings.get(k)).collect();
                if vals.len() > 1 {
                    keys.insert(k.clone());
                }
            }
        }
        let keys: Vec<String> = keys.into_iter().collect();
        let combo = |r: &Run| -> Vec<String> {
            keys.iter()
                .map(|k| r.settings.get(k).cloned().unwrap_or_default())
                .collect()
        };
        let mut columns: Vec<Vec<String>> = runs.iter().map(&combo).collect();
        columns.sort_by(|a, b| {
            a.iter()
                .zip(b)
                .map(|(x, y)| value_cmp(x, y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        columns.dedup();
        let datasets: Vec<String> = by_dataset.keys().cloned().collect();
        let paper = datasets
            .iter()
            .map(|d| {
                by_dataset[d]
                    .iter()
                    .find_map(|r| r.settings.get("preset").and_then(|p| paper_score(p)))
            })
            .collect();
        let entries = datasets
            .iter()
            .map(|d| {
                columns
                    .iter()
                    .map(|col| {
                        let rs: Vec<&&Run> =
                            by_dataset[d].iter().filter(|r| combo(r) == *col).collect();
                        if rs.is_empty() {
                            return None;
                        }
                        let done: Vec<&Summary> =
                            rs.iter().filter_map(|r| r.summary.as_ref()).collect();
                        let mut seeds: Vec<u64> = rs
                            .iter()
                            .filter(|r| r.summary.is_some())
                            .map(|r| r.seed)
                            .collect();
                        seeds.sort_unstable();
                        Some(Entry {
                            final_score: Stats::of(
                                &done.iter().map(|s| s.final_score).collect::<Vec<_>>(),
                            ),
                            best_score: Stats::of(
                                &done.iter().map(|s| s.best_score).collect::<Vec<_>>(),
                            ),
                            seeds,
                            unfinished: rs.len() - done.len(),
                        })
                    })
                    .collect()
            })
            .collect();
        let mut unfinished: Vec<Run> = runs
            .iter()
            .filter(|r| r.summary.is_none())
            .cloned()
            .collect();
        unfinished.sort_by(|a, b| a.dir.cmp(&b.dir));
        Report {
            keys,
            columns,
            datasets,
            paper,
            entries,
            unfinished,
            unreadable: Vec::new(),
        }
    }

    /// A column's name: `key=value, ...`, or `all runs` with one column.
    pub fn column_label(&self, c: usize) -> String {
        if self.keys.is_empty() {
            return "all runs".into();
        }
        self.keys
            .iter()
            .zip(&self.columns[c])
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The Markdown report.
    pub fn markdown(&self) -> String {
        let pm = |s: &Stats| {
            if s.n == 0 {
                "–".to_string()
            } else if s.std.is_nan() {
                format!("{:.1} ± –", s.mean)
            } else {
                format!("{:.1} ± {:.1}", s.mean, s.std)
            }
        };
        let mut md = String::from("# Results\n\n");
        md.push_str(
            "Normalised D4RL scores, mean ± sample standard deviation (n − 1 in the \
             denominator) over seeds. *final*: mean of a run's last 5 evaluations (the \
             published number); *best*: its best evaluation (optimistic). *seeds*: finished \
             runs averaged. *paper*: the paper's number for the run's preset (its Tables 1 and \
             5, D4RL's datasets and environments).\n\n",
        );
        let one = self.keys.is_empty();
        let with_paper = self.paper.iter().any(Option::is_some);
        let mut head = String::from("| dataset |");
        let mut rule = String::from("|---|");
        if with_paper {
            head.push_str(" paper |");
            rule.push_str("---:|");
        }
        for c in 0..self.columns.len() {
            let l = self.column_label(c);
            if one {
                head.push_str(" final score | best score | seeds |");
            } else {
                write!(head, " final ({l}) | best ({l}) | seeds ({l}) |").unwrap();
            }
            rule.push_str("---:|---:|---:|");
        }
        md.push_str(&head);
        md.push('\n');
        md.push_str(&rule);
        md.push('\n');
        for ((d, row), paper) in self.datasets.iter().zip(&self.entries).zip(&self.paper) {
            write!(md, "| {d} |").unwrap();
            if with_paper {
                match paper {
                    Some(p) => write!(md, " {p:.1} |").unwrap(),
                    None => md.push_str(" – |"),
                }
            }
            for e in row {
                match e {
                    None => md.push_str(" – | – | 0 |"),
                    Some(e) => write!(
                        md,
                        " {} | {} | {} |",
                        pm(&e.final_score),
                        pm(&e.best_score),
                        e.seeds.len()
                    )
                    .unwrap(),
                }
            }
            md.push('\n');
        }
        if !self.unreadable.is_empty() {
            md.push_str(
                "\n## Unreadable runs (not in the table)\n\n| run | problem |\n|---|---|\n",
            );
            for (d, e) in &self.unreadable {
                writeln!(md, "| {} | {} |", d.display(), e.replace('|', "/")).unwrap();
            }
        }
        if !self.unfinished.is_empty() {
            md.push_str("\n## Unfinished runs (not in the table)\n\n");
            md.push_str("| run | dataset | settings | seed | progress |\n|---|---|---|---:|---|\n");
            for r in &self.unfinished {
                let settings: Vec<String> = self
                    .keys
                    .iter()
                    .map(|k| format!("{k}={}", r.settings.get(k).map_or("", |v| v.as_str())))
                    .collect();
                let progress = match r.checkpoint {
                    Some(s) => format!("checkpoint at step {s} of {}", r.steps),
                    None => format!("no checkpoint yet (of {} steps)", r.steps),
                };
                writeln!(
                    md,
                    "| {} | {} | {} | {} | {progress} |",
                    r.dir.display(),
                    r.dataset,
                    if settings.is_empty() {
                        "–".to_string()
                    } else {
                        settings.join(", ")
                    },
                    r.seed
                )
                .unwrap();
            }
        }
        md
    }

    /// The CSV report: one row per dataset and column that has runs.
    pub fn csv(&self) -> String {
        let mut s = String::from("dataset");
        for k in &self.keys {
            write!(s, ",{k}").unwrap();
        }
        s.push_str(",seeds,final_mean,final_std,best_mean,best_std,unfinished,paper\n");
        for ((d, row), paper) in self.datasets.iter().zip(&self.entries).zip(&self.paper) {
            for (c, e) in row.iter().enumerate() {
                let Some(e) = e else { continue };
                s.push_str(&csv_field(d));
                for v in &self.columns[c] {
                    write!(s, ",{}", csv_field(v)).unwrap();
                }
                writeln!(
                    s,
                    ",{},{},{},{},{},{},{}",
                    e.seeds.len(),
                    e.final_score.mean,
                    e.final_score.std,
                    e.best_score.mean,
                    e.best_score.std,
                    e.unfinished,
                    paper.map_or(String::new(), |p| p.to_string())
                )
                .unwrap();
            }
        }
        s
    }

    /// The bar chart of the final scores, or `None` with no finished run.
    pub fn chart(&self) -> Option<BarChart> {
        let any = self
            .entries
            .iter()
            .flatten()
            .flatten()
            .any(|e| e.final_score.n > 0);
        if !any {
            return None;
        }
        let pick = |f: fn(&Stats) -> f64| -> Vec<Vec<f64>> {
            self.entries
                .iter()
                .map(|row| {
                    row.iter()
                        .map(|e| e.as_ref().map_or(f64::NAN, |e| f(&e.final_score)))
                        .collect()
                })
                .collect()
        };
        Some(BarChart {
            title: "final normalised score, mean ± sample std over seeds".into(),
            y_label: "normalised score".into(),
            groups: self.datasets.clone(),
            settings: (0..self.columns.len())
                .map(|c| self.column_label(c))
                .collect(),
            means: pick(|s| s.mean),
            stds: pick(|s| s.std),
            ..BarChart::default()
        })
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `dac report`.
pub fn run(cli: &ReportCli) -> Result<()> {
    let mut dirs = Vec::new();
    for d in &cli.dirs {
        if !d.is_dir() {
            bail!("{}: no such directory", d.display());
        }
        find_runs(d, &mut dirs)?;
    }
    let mut seen = BTreeSet::new();
    dirs.retain(|d| seen.insert(d.canonicalize().unwrap_or_else(|_| d.clone())));
    if dirs.is_empty() {
        bail!(
            "no run folders (directories with a config.toml of dac train) under {}",
            cli.dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let mut runs = Vec::new();
    let mut unreadable = Vec::new();
    for d in &dirs {
        match load_run(d) {
            Ok(r) => runs.push(r),
            Err(e) => {
                eprintln!("warning: {}: not readable, left out: {e:#}", d.display());
                unreadable.push((d.clone(), format!("{e:#}")));
            }
        }
    }
    if runs.is_empty() {
        bail!(
            "none of the {} run folders could be read (the first: {})",
            dirs.len(),
            unreadable[0].1
        );
    }
    let mut report = Report::build(runs);
    report.unreadable = unreadable;
    for (d, row) in report.datasets.iter().zip(&report.entries) {
        for (c, e) in row.iter().enumerate() {
            if let Some(e) = e
                && e.seeds.windows(2).any(|w| w[0] == w[1])
            {
                eprintln!(
                    "warning: {d} ({}) averages several runs with the same seed: {:?}",
                    report.column_label(c),
                    e.seeds
                );
            }
        }
    }
    let out = cli.out.clone().unwrap_or_else(|| cli.dirs[0].clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let md = report.markdown();
    print!("{md}");
    write_atomic(&out.join("report.md"), md.as_bytes())?;
    write_atomic(&out.join("report.csv"), report.csv().as_bytes())?;
    let png = out.join("report.png");
    let drew = match report.chart() {
        Some(fig) => {
            bar_chart(&png, &fig)?;
            true
        }
        None => {
            eprintln!("no finished run: no report.png");
            false
        }
    };
    println!(
        "\nwrote {}, {}{}",
        out.join("report.md").display(),
        out.join("report.csv").display(),
        if drew {
            format!(", {}", png.display())
        } else {
            String::new()
        }
    );
    Ok(())
}
