//! `dac report` on hand-made run folders: means and sample standard
//! deviations worked out by hand, columns only for settings that differ
//! within a dataset, unfinished runs listed apart, bad input.

use crate::support;

use std::path::{Path, PathBuf};

use dac::dac::DacConfig;
use dac::dac::config::QTarget;
use dac::data::RewardShaping;
use dac::report::Stats;
use dac::task::Task;
use dac::train::Summary;
use dac::train::protocol::Protocol;
use dac::train::settings::{RunConfig, RunSettings};
use support::*;

struct Fake<'a> {
    dataset: &'a str,
    q_target: QTarget,
    seed: u64,
    /// (final, best) of a finished run.
    scores: Option<(f64, f64)>,
    checkpoint: Option<u64>,
}

fn fake(dir: &Path, f: &Fake) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let preset = f.dataset.strip_suffix("-v2").unwrap();
    let env = Task::parse(preset.split('-').next().unwrap()).unwrap();
    let mut dac = DacConfig::preset(preset).unwrap();
    dac.q_target = f.q_target;
    dac.total_steps = 1000;
    let cfg = RunConfig {
        run: RunSettings {
            dataset: PathBuf::from(format!("/data/{}.hdf5", f.dataset)),
            env,
            antmaze: None,
            pen: None,
            kitchen: None,
            env_version: None,
            max_episode_steps: None,
            ref_scores: None,
            dataset_fingerprint: None,
            dataset_history: Vec::new(),
            preset: preset.into(),
            protocol: Protocol {
                steps: 1000,
                eval_every: 100,
                eval_episodes: 10,
                log_every: 100,
                seed: f.seed,
                finetune_at: None,
                buffer_size: 1_000_000,
            },
            reward_shaping: RewardShaping::IqlLocomotion,
            length_history: Vec::new(),
        },
        dac,
    };
    std::fs::write(dir.join("config.toml"), toml::to_string(&cfg).unwrap()).unwrap();
    if let Some((fin, best)) = f.scores {
        let s = Summary {
            final_score: fin,
            best_score: best,
            steps: 1000,
            wall_s: 10.0,
            updates_per_s: 100.0,
            evaluations: 10,
            env,
            preset: preset.into(),
            online: None,
            datasets: Vec::new(),
        };
        std::fs::write(dir.join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
    }
    if let Some(step) = f.checkpoint {
        std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
        std::fs::write(dir.join("checkpoints/latest"), format!("{step}\n")).unwrap();
    }
    dir.to_path_buf()
}

/// The runs of the test, in two trees `a` and `b/deeper`.
fn make_runs(root: &Path) {
    let (lcb, min) = (QTarget::Lcb, QTarget::Min);
    let runs: Vec<(&str, Fake)> = vec![
        // hopper, lcb: final 10 20 30 -> 20 +- 10; best 40 50 60 -> 50 +- 10.
        (
            "a/h0",
            Fake {
                dataset: "hopper-medium-v2",
                q_target: lcb,
                seed: 0,
                scores: Some((10.0, 40.0)),
                checkpoint: None,
            },
        ),
        (
            "a/h1",
            Fake {
                dataset: "hopper-medium-v2",
                q_target: lcb,
                seed: 1,
                scores: Some((20.0, 50.0)),
                checkpoint: None,
            },
        ),
        (
            "b/deeper/h2",
            Fake {
                dataset: "hopper-medium-v2",
                q_target: lcb,
                seed: 2,
                scores: Some((30.0, 60.0)),
                checkpoint: Some(1000),
            },
        ),
        // hopper, min: final 1 4 -> 2.5 +- sqrt(4.5); best 5 5 -> 5 +- 0.
        (
            "a/hm0",
            Fake {
                dataset: "hopper-medium-v2",
                q_target: min,
                seed: 0,
                scores: Some((1.0, 5.0)),
                checkpoint: None,
            },
        ),
        (
            "a/hm1",
            Fake {
                dataset: "hopper-medium-v2",
                q_target: min,
                seed: 1,
                scores: Some((4.0, 5.0)),
                checkpoint: None,
            },
        ),
        // walker2d, lcb: final 70 72 74 76 -> 73 +- sqrt(20/3);
        // best 80 81 82 83 -> 81.5 +- sqrt(5/3); two unfinished runs.
        (
            "b/w/0",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 0,
                scores: Some((70.0, 80.0)),
                checkpoint: None,
            },
        ),
        (
            "b/w/1",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 1,
                scores: Some((72.0, 81.0)),
                checkpoint: None,
            },
        ),
        (
            "b/w/2",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 2,
                scores: Some((74.0, 82.0)),
                checkpoint: None,
            },
        ),
        (
            "b/w/3",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 3,
                scores: Some((76.0, 83.0)),
                checkpoint: None,
            },
        ),
        (
            "b/w/4",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 4,
                scores: None,
                checkpoint: Some(500),
            },
        ),
        (
            "b/w/5",
            Fake {
                dataset: "walker2d-medium-v2",
                q_target: lcb,
                seed: 5,
                scores: None,
                checkpoint: None,
            },
        ),
        // halfcheetah, one seed: 42 +- undefined.
        (
            "a/c0",
            Fake {
                dataset: "halfcheetah-medium-v2",
                q_target: lcb,
                seed: 0,
                scores: Some((42.0, 45.0)),
                checkpoint: None,
            },
        ),
    ];
    for (p, f) in &runs {
        fake(&root.join(p), f);
    }
}

fn csv_rows(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let t = std::fs::read_to_string(p).unwrap();
    let mut l = t.lines();
    let head = l.next().unwrap().split(',').map(str::to_string).collect();
    (
        head,
        l.map(|r| r.split(',').map(str::to_string).collect())
            .collect(),
    )
}

fn close(s: &str, want: f64) {
    let v: f64 = s.parse().unwrap();
    assert!((v - want).abs() < 1e-12, "{v} vs {want}");
}

#[test]
fn sample_std_by_hand() {
    let s = Stats::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
    assert_eq!((s.n, s.mean), (8, 5.0));
    assert!((s.std - (32.0f64 / 7.0).sqrt()).abs() < 1e-15);
    let one = Stats::of(&[3.0]);
    assert_eq!(one.mean, 3.0);
    assert!(one.std.is_nan());
    assert!(Stats::of(&[]).mean.is_nan());
}

#[test]
fn report_table_matches_hand_computed_means_and_deviations() {
    let d = dir("report", "table");
    make_runs(&d);
    let out_dir = d.join("out");
    let stdout = ok(&dac(
        &[
            "report",
            d.join("a").to_str().unwrap(),
            d.join("b").to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ],
        &[],
    ));
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(stdout.starts_with(&md), "{stdout}");
    assert!(md.contains("sample standard deviation (n − 1 in the denominator)"));
    // Only q_target differs within a dataset: rho differs between the
    // hopper and walker2d presets but makes no column.
    let lines: Vec<&str> = md.lines().collect();
    let head = lines
        .iter()
        .position(|l| l.starts_with("| dataset |"))
        .unwrap();
    assert_eq!(
        lines[head],
        "| dataset | paper | final (q_target=lcb) | best (q_target=lcb) | seeds (q_target=lcb) \
         | final (q_target=min) | best (q_target=min) | seeds (q_target=min) |"
    );
    assert_eq!(
        &lines[head + 2..head + 5],
        &[
            // The paper's Table 1 beside each preset's row.
            "| halfcheetah-medium-v2 | 59.1 | 42.0 ± – | 45.0 ± – | 1 | – | – | 0 |",
            "| hopper-medium-v2 | 101.2 | 20.0 ± 10.0 | 50.0 ± 10.0 | 3 | 2.5 ± 2.1 | 5.0 ± 0.0 | 2 |",
            "| walker2d-medium-v2 | 96.8 | 73.0 ± 2.6 | 81.5 ± 1.3 | 4 | – | – | 0 |",
        ]
    );
    // The unfinished walker2d runs are listed, not averaged.
    let unf = lines
        .iter()
        .position(|l| l.starts_with("## Unfinished runs"))
        .unwrap();
    let rest = lines[unf..].join("\n");
    let w4 = d.join("b/w/4");
    let w5 = d.join("b/w/5");
    assert!(
        rest.contains(&format!(
            "| {} | walker2d-medium-v2 | q_target=lcb | 4 | checkpoint at step 500 of 1000 |",
            w4.display()
        )),
        "{rest}"
    );
    assert!(
        rest.contains(&format!(
            "| {} | walker2d-medium-v2 | q_target=lcb | 5 | no checkpoint yet (of 1000 steps) |",
            w5.display()
        )),
        "{rest}"
    );
    assert_eq!(rest.matches("walker2d-medium-v2").count(), 2);

    let (head, rows) = csv_rows(&out_dir.join("report.csv"));
    assert_eq!(
        head,
        [
            "dataset",
            "q_target",
            "seeds",
            "final_mean",
            "final_std",
            "best_mean",
            "best_std",
            "unfinished",
            "paper"
        ]
    );
    assert_eq!(rows.len(), 4);
    // dataset, q_target, seeds, final mean and std, best mean and std, unfinished.
    type Row = (
        &'static str,
        &'static str,
        &'static str,
        f64,
        f64,
        f64,
        f64,
        &'static str,
    );
    let want: [Row; 4] = [
        (
            "halfcheetah-medium-v2",
            "lcb",
            "1",
            42.0,
            f64::NAN,
            45.0,
            f64::NAN,
            "0",
        ),
        ("hopper-medium-v2", "lcb", "3", 20.0, 10.0, 50.0, 10.0, "0"),
        (
            "hopper-medium-v2",
            "min",
            "2",
            2.5,
            4.5f64.sqrt(),
            5.0,
            0.0,
            "0",
        ),
        (
            "walker2d-medium-v2",
            "lcb",
            "4",
            73.0,
            (20.0f64 / 3.0).sqrt(),
            81.5,
            (5.0f64 / 3.0).sqrt(),
            "2",
        ),
    ];
    for (r, w) in rows.iter().zip(&want) {
        assert_eq!(
            (r[0].as_str(), r[1].as_str(), r[2].as_str(), r[7].as_str()),
            (w.0, w.1, w.2, w.7)
        );
        let paper = match w.0 {
            "halfcheetah-medium-v2" => "59.1",
            "hopper-medium-v2" => "101.2",
            _ => "96.8",
        };
        assert_eq!(r[8], paper, "{}", w.0);
        close(&r[3], w.3);
        close(&r[5], w.5);
        for (s, v) in [(&r[4], w.4), (&r[6], w.6)] {
            if v.is_nan() {
                assert_eq!(s, "NaN");
            } else {
                close(s, v);
            }
        }
    }
    let img = image::open(out_dir.join("report.png")).unwrap();
    assert_eq!((img.width(), img.height()), (1200, 560));

    // One dataset, one setting: a single column group; the default --out is
    // the first DIR.
    let w = d.join("b/w");
    ok(&dac(&["report", w.to_str().unwrap()], &[]));
    let md = std::fs::read_to_string(w.join("report.md")).unwrap();
    assert!(
        md.contains("| dataset | paper | final score | best score | seeds |"),
        "{md}"
    );
    assert!(
        md.contains("| walker2d-medium-v2 | 96.8 | 73.0 ± 2.6 | 81.5 ± 1.3 | 4 |"),
        "{md}"
    );
}

#[test]
fn report_rejects_bad_input_in_one_line() {
    let d = dir("report", "bad");
    let e = fails(&dac(&["report", d.join("nope").to_str().unwrap()], &[]));
    assert!(e.contains("nope: no such directory"), "{e}");
    let e = fails(&dac(&["report", d.to_str().unwrap()], &[]));
    assert!(e.contains("no run folders"), "{e}");
    let r = fake(
        &d.join("r"),
        &Fake {
            dataset: "hopper-medium-v2",
            q_target: QTarget::Lcb,
            seed: 0,
            scores: Some((1.0, 2.0)),
            checkpoint: None,
        },
    );
    std::fs::write(r.join("summary.json"), "{\"final_score\": 1").unwrap();
    let e = fails(&dac(&["report", d.to_str().unwrap()], &[]));
    assert!(e.contains("summary.json: not a run summary"), "{e}");
    std::fs::write(r.join("config.toml"), "[run]\nseed = 0\n").unwrap();
    let e = fails(&dac(&["report", d.to_str().unwrap()], &[]));
    assert!(e.contains("config.toml"), "{e}");
}
