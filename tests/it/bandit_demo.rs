//! The 2-D bandit demo (docs/ALGORITHM.md section 8), release mode.
//!
//! - End to end on dataset 0, seed 0, the full 20,000 steps (about 1.5
//!   minutes on two cores): soft guidance stays on the behaviour support
//!   and beats behaviour cloning, hard guidance leaves the support and
//!   reaches a higher true reward than soft, every learner's samples are
//!   finite.
//! - The pieces: fresh reward noise per draw, batches of distinct rows
//!   drawn uniformly, the behaviour-cloning learner's loss, the learners'
//!   settings, the moons and circles centres against scikit-learn, the
//!   plain progress lines when stdout is not a terminal, bad arguments.

use std::path::PathBuf;
use std::process::Command;

use dac::bandit::data::{DistinctRows, centres};
use dac::bandit::{BanditData, BanditOpts, FigureLayout, bandit};
use dac::dac::bc::DiffusionBc;
use dac::dac::config::{DacConfig, Guidance};
use dac::env::bandit::true_reward;
use dac::nn::optim::Schedule;
use dac::tensor::{Rng, Tensor};
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bandit_demo");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

#[test]
fn full_demo_shows_figure_2_on_dataset_0() {
    let out = tmp("full");
    bandit(BanditOpts {
        dataset: 0,
        steps: 20_000,
        seed: 0,
        out: out.clone(),
        threads: None,
        learners: vec![],
        figure: FigureLayout::Learners,
        animate: None,
    })
    .unwrap();
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("bandit.json")).unwrap()).unwrap();
    let get = |l: &str, k: &str| {
        report[l][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{l}.{k} in bandit.json"))
    };
    for l in ["bc", "hard", "denoised", "soft"] {
        let samples = report[l]["samples"].as_array().unwrap();
        assert_eq!(samples.len(), 1000, "{l}: 1000 samples");
        assert_eq!(report[l]["non_finite_samples"], 0, "{l}: finite samples");
        assert!(report[l]["diverged_at_step"].is_null(), "{l} diverged");
        assert!(get(l, "mean_true_reward").is_finite());
    }
    let (soft_sup, hard_sup) = (get("soft", "in_support"), get("hard", "in_support"));
    let (soft_r, hard_r, bc_r) = (
        get("soft", "mean_true_reward"),
        get("hard", "mean_true_reward"),
        get("bc", "mean_true_reward"),
    );
    eprintln!(
        "soft {soft_r:.3} / {soft_sup:.3}, hard {hard_r:.3} / {hard_sup:.3}, bc {bc_r:.3}, \
         denoised {:.3} / {:.3}",
        get("denoised", "mean_true_reward"),
        get("denoised", "in_support")
    );
    assert!(soft_sup >= 0.95, "soft in_support {soft_sup}");
    assert!(soft_r > bc_r, "soft reward {soft_r} vs bc {bc_r}");
    assert!(hard_sup <= 0.8, "hard in_support {hard_sup}");
    assert!(hard_r > soft_r, "hard reward {hard_r} vs soft {soft_r}");
    // The picture is a real PNG with four panels side by side.
    let png = std::fs::read(out.join("bandit.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert!(w > 3 * h && h > 300, "four panels side by side: {w}x{h}");
}

#[test]
fn reward_noise_is_fresh_for_every_draw() {
    let data = BanditData::generate(0, &mut Rng::new(0)).unwrap();
    let rows = [3usize, 401, 799];
    let mut rng = Rng::new(5);
    let a = data.noisy_rewards(&rows, &mut rng);
    let b = data.noisy_rewards(&rows, &mut rng);
    for k in 0..rows.len() {
        assert_ne!(a[k], b[k], "row {}: the same noisy label twice", rows[k]);
    }
    // The mean over many draws converges to the true reward (standard
    // error 0.5 / sqrt(20000) = 0.0035).
    let n = 20_000;
    let mut sums = [0.0; 3];
    for _ in 0..n {
        for (s, r) in sums.iter_mut().zip(data.noisy_rewards(&rows, &mut rng)) {
            *s += r;
        }
    }
    for (k, &row) in rows.iter().enumerate() {
        let mean = sums[k] / n as f64;
        let truth = true_reward(data.actions[row]);
        assert!(
            (mean - truth).abs() < 0.02,
            "row {row}: mean {mean} vs true {truth}"
        );
    }
    // Batches carry fresh noise too: the same rows drawn twice differ.
    let mut draw = DistinctRows::new(data.len(), Rng::new(1));
    let (r1, w1) = draw.draw_with_rewards(&data, 800);
    let (r2, w2) = draw.draw_with_rewards(&data, 800);
    let label = |rows: &[usize], w: &[f64], k: usize| w[rows.iter().position(|&r| r == k).unwrap()];
    assert_ne!(label(&r1, &w1, 17), label(&r2, &w2, 17));
}

#[test]
fn batches_are_distinct_rows_drawn_uniformly() {
    let n = 800;
    let mut draw = DistinctRows::new(n, Rng::new(2));
    let mut counts = vec![0usize; n];
    let batches = 5000;
    for _ in 0..batches {
        let rows = draw.draw(128).to_vec();
        let mut seen = vec![false; n];
        for &r in &rows {
            assert!(!seen[r], "row {r} twice in one batch");
            seen[r] = true;
            counts[r] += 1;
        }
    }
    // Each row is in a batch with probability 128 / 800 = 0.16: expected
    // 800 times in 5000 batches, standard deviation sqrt(5000 0.16 0.84) = 26.
    let expect = batches as f64 * 128.0 / n as f64;
    let (lo, hi) = (
        *counts.iter().min().unwrap() as f64,
        *counts.iter().max().unwrap() as f64,
    );
    assert!(
        lo > expect - 6.0 * 26.0 && hi < expect + 6.0 * 26.0,
        "counts {lo}..{hi}, expected {expect}"
    );
    let chi2: f64 = counts
        .iter()
        .map(|&c| (c as f64 - expect).powi(2) / expect)
        .sum();
    // Each count's variance is 0.84 of a Poisson's, so chi2 is about 0.84 x
    // 799 degrees of freedom; 900 is far in the tail.
    assert!(chi2 < 900.0, "chi-square {chi2}");
}

#[test]
fn bc_learner_loss_is_plain_diffusion_bc() {
    let cfg = DacConfig::bandit_bc(20_000);
    assert_eq!(cfg.guidance, Guidance::None);
    assert!(cfg.clip_sample, "BC samples with x0 clipping");
    assert_eq!(cfg.total_steps, 20_000, "cosine over the run");
    assert_eq!((cfg.actor_lr, cfg.batch_size), (1e-3, 128));
    assert_eq!((cfg.diffusion_steps, cfg.hidden, cfg.layers), (50, 64, 3));
    let bc = DiffusionBc::<f64>::new(cfg, 3).unwrap();
    // A hand-made batch of 3 rows at three diffusion steps.
    let s = Tensor::zeros(3, 1);
    let t = [1usize, 17, 50];
    let x_t = Tensor::from_row_major(3, 2, &[0.3, -0.2, 1.5, 0.1, -0.7, 0.9]);
    let eps = Tensor::from_row_major(3, 2, &[1.0, -1.0, 0.5, 0.25, -2.0, 0.0]);
    let (loss, grads) = bc.loss(&s, &t, &x_t, &eps);
    // Definition: mean over rows of the sum over the 2 action dimensions.
    let mut want = 0.0;
    for (i, &ti) in t.iter().enumerate() {
        let p = bc
            .actor
            .forward(&s.rows_range(i, i + 1), &x_t.rows_range(i, i + 1), ti);
        want += (p.get(0, 0) - eps.get(i, 0)).powi(2) + (p.get(0, 1) - eps.get(i, 1)).powi(2);
    }
    want /= 3.0;
    assert!((loss - want).abs() < 1e-12, "loss {loss} vs {want}");
    // Its gradient against a central difference on one weight.
    let (k, idx) = (6, 5);
    let fd = crate::support::central_difference(
        |dx| {
            let mut l = bc.clone();
            dac::nn::ParamSet::params_mut(&mut l.actor)[k].data_mut()[idx] += dx;
            l.loss(&s, &t, &x_t, &eps).0
        },
        1e-6,
    );
    assert!((grads[k].data()[idx] - fd).abs() < 1e-6 * (1.0 + fd.abs()));
}

#[test]
fn dac_learners_keep_the_rate_near_1e3_over_the_demo() {
    for g in [Guidance::Hard, Guidance::Denoised, Guidance::Soft] {
        let cfg = DacConfig::bandit(g);
        assert_eq!(cfg.total_steps, 2_000_000, "{g:?}: cosine over 2M steps");
        assert!(!cfg.clip_sample);
        assert_eq!((cfg.eta, cfg.eta_lr, cfg.bc_threshold), (1.0, 0.01, 1.3));
        let lr = Schedule::Cosine {
            lr: cfg.actor_lr,
            decay_steps: cfg.total_steps,
        }
        .at(20_000);
        assert!(lr > 0.9997e-3, "{g:?}: rate {lr} at step 20k");
    }
}

#[test]
fn moons_and_circles_centres_match_scikit_learn() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let py = root.join(".venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run `bash scripts/setup.sh --tests` to create the test venv",
        py.display()
    );
    let script = "import json, numpy as np\n\
        from sklearn import datasets\n\
        out = []\n\
        for make in (datasets.make_moons, datasets.make_circles):\n\
        \x20   c, _ = make(n_samples=40, shuffle=False)\n\
        \x20   c = (c - c.min(axis=0)) / (c.max(axis=0) - c.min(axis=0)) * 1.1\n\
        \x20   out.append((c + np.array((-0.8, -0.2))).tolist())\n\
        print(json.dumps(out))\n";
    let o = Command::new(&py).arg("-c").arg(script).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want: Vec<Vec<[f64; 2]>> = serde_json::from_slice(&o.stdout).unwrap();
    for (k, which) in [2usize, 3].into_iter().enumerate() {
        let (got, per, spread) = centres(which).unwrap();
        assert_eq!((per, spread), (10, 0.05));
        assert_eq!(got.len(), 40);
        for (i, (g, w)) in got.iter().zip(&want[k]).enumerate() {
            assert!(
                (g[0] - w[0]).abs() < 1e-12 && (g[1] - w[1]).abs() < 1e-12,
                "dataset {which} centre {i}: {g:?} vs scikit-learn {w:?}"
            );
        }
    }
    // Datasets 0 and 1 are the fixed centres.
    assert_eq!(centres(0).unwrap().0, vec![[-0.6, 0.6], [0.4, 0.2]]);
    assert_eq!(centres(1).unwrap().0.len(), 3);
    assert!(centres(4).is_none());
}

#[test]
fn plain_progress_lines_when_stdout_is_not_a_terminal() {
    let out = tmp("progress");
    let o = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args([
            "bandit",
            "--steps",
            "300",
            "--learners",
            "bc,soft",
            "--threads",
            "2",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for l in ["bc", "soft"] {
        let lines: Vec<&str> = text
            .lines()
            .filter(|x| x.starts_with("bandit:") && x.split_whitespace().nth(1) == Some(l))
            .collect();
        // Every 10%: 30, 60, ..., 300.
        assert_eq!(lines.len(), 10, "{l}: {lines:#?}");
        assert!(lines[0].contains("30/300") && lines[0].contains("steps/s"));
        assert!(lines[9].contains("300/300") && lines[9].contains("(100%)"));
        let what = if l == "bc" { "bc loss" } else { "critic loss" };
        assert!(lines.iter().all(|x| x.contains(what)), "{l}: {lines:#?}");
    }
    assert!(text.contains("mean true reward"));
}

#[test]
fn paper_layout_draws_four_datasets() {
    let out = tmp("paper");
    bandit(BanditOpts {
        dataset: 0,
        steps: 30,
        seed: 1,
        out: out.clone(),
        threads: Some(2),
        learners: vec!["hard".into(), "soft".into()],
        figure: FigureLayout::Paper,
        animate: None,
    })
    .unwrap();
    for d in 0..4 {
        let r: Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("dataset-{d}/bandit.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(r["dataset"], d);
        assert!(r.get("soft").is_some() && r.get("bc").is_none());
    }
    let png = std::fs::read(out.join("bandit-paper.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert!(w > 3 * h, "four dataset panels side by side: {w}x{h}");
}

#[test]
fn bad_bandit_arguments_fail_clearly() {
    let out = tmp("bad");
    let mk = |dataset, learners: Vec<String>| BanditOpts {
        dataset,
        steps: 10,
        seed: 0,
        out: out.clone(),
        threads: Some(1),
        learners,
        figure: FigureLayout::Learners,
        animate: None,
    };
    let e = bandit(mk(7, vec![])).unwrap_err().to_string();
    assert!(e.contains("--dataset"), "{e}");
    let e = bandit(mk(0, vec!["greedy".into()]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown learner `greedy`"), "{e}");
    // The binary: an unknown flag or figure is refused with a non-zero exit.
    for args in [
        &["bandit", "--stepz", "3"][..],
        &["bandit", "--figure", "poster"][..],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_dac"))
            .args(args)
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(args[1]) || err.contains(args[2]), "{err}");
    }
}

#[test]
fn animate_writes_a_gif_of_the_learners_training_and_changes_nothing_else() {
    let opts = |out: PathBuf, animate| BanditOpts {
        dataset: 1,
        steps: 200,
        seed: 3,
        out,
        threads: Some(2),
        learners: vec!["bc".into(), "soft".into()],
        figure: FigureLayout::Learners,
        animate,
    };
    let (plain, anim) = (tmp("plain"), tmp("animated"));
    bandit(opts(plain.clone(), None)).unwrap();
    bandit(opts(anim.clone(), Some(50))).unwrap();
    assert!(!plain.join("bandit.gif").exists());
    // The learners train and sample as without the animation.
    for f in ["bandit.json", "bandit.png"] {
        assert_eq!(
            std::fs::read(plain.join(f)).unwrap(),
            std::fs::read(anim.join(f)).unwrap(),
            "{f}"
        );
    }
    // Frames at steps 0, 50, ..., 200: five, all the same size, each
    // different from the one before (the samples move as they learn).
    let file = std::fs::File::open(anim.join("bandit.gif")).unwrap();
    let mut decode = gif::DecodeOptions::new();
    decode.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = decode.read_info(file).unwrap();
    let (w, h) = (dec.width(), dec.height());
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (w, h));
        assert_eq!(f.delay, 25, "4 frames per second");
        frames.push(f.buffer.to_vec());
    }
    assert_eq!(frames.len(), 5);
    for k in 1..frames.len() {
        let changed = frames[k]
            .chunks(4)
            .zip(frames[k - 1].chunks(4))
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            changed > 100,
            "frame {k} differs from frame {} in {changed} pixels",
            k - 1
        );
    }
    // A frame every 0 steps is refused.
    let e = bandit(opts(tmp("zero"), Some(0))).unwrap_err().to_string();
    assert!(e.contains("--frame-every"), "{e}");
}
