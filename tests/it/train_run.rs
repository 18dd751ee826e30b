//! `dac train` and `dac eval` end to end on a small generated hopper
//! dataset with tiny networks (`--config`): the files of a run and their
//! contents; `--resume` after a stop equals the uninterrupted run; a kill
//! in the middle of writing a checkpoint leaves the previous one readable;
//! the divergence guard; bad arguments fail with one clear line.

use crate::support;
use crate::support::small_config;

use std::path::{Path, PathBuf};
use std::process::Output;

use dac::task::Task;
use dac::train::checkpoint;
use dac::train::files::Summary;
use dac::train::settings::RunConfig;
use support::{dac, ok, text};

fn dir(name: &str) -> PathBuf {
    support::dir("train_run", name)
}

/// 1500 transitions of a random policy in the real hopper.
fn hopper_dataset(d: &Path, file: &str) -> PathBuf {
    task_dataset(d, Task::Hopper, file)
}

/// 1500 transitions of a random policy in `task`.
fn task_dataset(d: &Path, task: Task, file: &str) -> PathBuf {
    support::task_dataset(d, task, file, 1500)
}

/// `dac train` on `data` into `out` with the small settings
/// ([`support::train_args`] with 3 evaluation episodes, a metrics row every
/// 40 steps), `extra` replacing or adding flags.
fn train(
    data: &Path,
    cfg: &Path,
    out: &Path,
    steps: u64,
    extra: &[&str],
    envs: &[(&str, &str)],
) -> Output {
    let mut flags = vec!["--eval-episodes", "3", "--log-every", "40"];
    flags.extend_from_slice(extra);
    support::train_output(&support::train_args(data, cfg, out, steps, &flags), envs)
}

fn csv(path: &Path) -> (String, Vec<Vec<f64>>) {
    let t = std::fs::read_to_string(path).unwrap();
    let mut lines = t.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn train_writes_every_file_and_eval_repeats_the_logged_evaluation() {
    let d = dir("e2e");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let cfg = small_config(&d);
    let out = d.join("run");
    let stdout = ok(&train(&data, &cfg, &out, 200, &[], &[]));
    assert!(
        stdout.contains("preset hopper-medium-replay (from the file name)"),
        "{stdout}"
    );

    let rc: RunConfig =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(rc.run.preset, "hopper-medium-replay");
    assert_eq!(
        (
            rc.run.protocol.steps,
            rc.run.protocol.eval_every,
            rc.run.protocol.eval_episodes
        ),
        (200, 100, 3)
    );
    assert_eq!(
        (rc.dac.hidden, rc.dac.layers, rc.dac.obs_dim, rc.dac.act_dim),
        (32, 2, 11, 3)
    );
    assert_eq!(rc.dac.rho, 1.5, "the hopper preset's rho");
    assert_eq!(rc.dac.total_steps, 200);

    let (h, m) = csv(&out.join("metrics.csv"));
    assert!(
        h.starts_with("step,critic_loss,q_mean,q_std,target_mean,bc_loss"),
        "{h}"
    );
    let steps: Vec<f64> = m.iter().map(|r| r[0]).collect();
    assert_eq!(steps, [40.0, 80.0, 100.0, 120.0, 160.0, 200.0]);
    assert!(
        m.iter()
            .all(|r| r.len() == 12 && r.iter().all(|v| v.is_finite()))
    );
    assert!(m.iter().all(|r| r[1] > 0.0), "critic losses are positive");

    let (h, e) = csv(&out.join("eval.csv"));
    assert_eq!(
        h,
        "step,mean_return,median_return,std_return,min_return,max_return,normalized_score"
    );
    assert_eq!(e.len(), 2);
    for r in &e {
        assert!(r[4] <= r[1] && r[1] <= r[5] && r[4] <= r[2] && r[2] <= r[5] && r[3] >= 0.0);
        assert!((Task::Hopper.normalized_score(r[1]).unwrap() - r[6]).abs() < 1e-9);
    }

    let png = std::fs::read(out.join("curve.png")).unwrap();
    let img = image::load_from_memory(&png).unwrap();
    assert_eq!((img.width(), img.height()), (900, 700));

    let s: Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s.steps, 200);
    assert_eq!(s.evaluations, 2);
    assert!((s.final_score - 0.5 * (e[0][6] + e[1][6])).abs() < 1e-9);
    assert_eq!(s.best_score, e[0][6].max(e[1][6]));
    assert!(s.wall_s > 0.0 && s.updates_per_s > 0.0);

    assert_eq!(checkpoint::latest_step(&out).unwrap(), Some(200));
    let ck = checkpoint::load_latest(&out).unwrap();
    assert_eq!(ck.agent.step, 200);
    assert_eq!(ck.state.evals.len(), 2);
    let bytes = std::fs::read(out.join("checkpoints/step-0000000200.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(
        st.tensor("actor.net.0.w").unwrap().shape(),
        &[11 + 3 + 32, 32]
    );
    // The previous checkpoint is kept too.
    assert!(out.join("checkpoints/step-0000000100.json").exists());

    // dac eval repeats the evaluation logged at step 200.
    let j = ok(&dac(
        &["eval", "--run", out.to_str().unwrap(), "--json"],
        &[],
    ));
    let v: serde_json::Value = serde_json::from_str(&j).unwrap();
    assert_eq!(v["step"], 200);
    assert_eq!(v["eval"]["mean"].as_f64().unwrap(), e[1][1]);
    assert_eq!(v["eval"]["episodes"].as_array().unwrap().len(), 3);
    let two = ok(&dac(
        &["eval", "--run", out.to_str().unwrap(), "--episodes", "2"],
        &[],
    ));
    assert!(two.contains("2 episodes on hopper"), "{two}");

    // A second run into the same directory is refused.
    let o = train(&data, &cfg, &out, 200, &[], &[]);
    assert_fails(&o, &["already holds a run", "--resume"]);
}

fn assert_fails(o: &Output, needles: &[&str]) {
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "should fail: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one line expected:\n{err}"
    );
    for n in needles {
        assert!(err.contains(n), "'{n}' not in: {err}");
    }
}

#[test]
fn resume_after_a_stop_or_a_kill_mid_checkpoint_equals_the_uninterrupted_run() {
    let d = dir("resume");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let full = d.join("full");
    ok(&train(&data, &cfg, &full, 300, &[], &[]));
    let want = checkpoint::load_latest(&full).unwrap();
    let want_sum: Summary =
        serde_json::from_str(&std::fs::read_to_string(full.join("summary.json")).unwrap()).unwrap();

    let same_as_full = |run: &Path| {
        let got = checkpoint::load_latest(run).unwrap();
        assert_eq!(got.agent, want.agent);
        assert_eq!(got.batcher, want.batcher);
        assert_eq!(got.state.evals, want.state.evals);
        assert_eq!(got.state.critic_loss, want.state.critic_loss);
        for f in [
            "metrics.csv",
            "eval.csv",
            "checkpoints/step-0000000300.safetensors",
        ] {
            assert_eq!(
                std::fs::read(run.join(f)).unwrap(),
                std::fs::read(full.join(f)).unwrap(),
                "{f}"
            );
        }
        let s: Summary =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            (s.final_score, s.best_score, s.steps),
            (want_sum.final_score, want_sum.best_score, want_sum.steps)
        );
    };

    // Stopped at 150: rows logged after the step-100 checkpoint are redone.
    let stopped = d.join("stopped");
    let o = train(&data, &cfg, &stopped, 300, &["--halt-at", "150"], &[]);
    assert_fails(&o, &["halted at step 150"]);
    assert_eq!(checkpoint::latest_step(&stopped).unwrap(), Some(100));
    assert!(!stopped.join("summary.json").exists());
    let o = dac(
        &[
            "train",
            "--resume",
            "--out",
            stopped.to_str().unwrap(),
            "--threads",
            "1",
        ],
        &[],
    );
    assert!(ok(&o).contains("resuming"));
    same_as_full(&stopped);

    // Killed half-way through writing each file of the step-200 checkpoint.
    for stage in ["tensors", "json", "latest"] {
        let run = d.join(format!("killed-{stage}"));
        let fault = format!("200:{stage}");
        let o = train(
            &data,
            &cfg,
            &run,
            300,
            &[],
            &[(checkpoint::FAULT_VAR, &fault)],
        );
        assert!(
            !o.status.success(),
            "{stage}: the run should have been aborted"
        );
        // A half-written temporary file is there, the old checkpoint is intact.
        let tmp = std::fs::read_dir(run.join("checkpoints"))
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains(".tmp")
            })
            .count();
        assert_eq!(tmp, 1, "{stage}");
        assert_eq!(checkpoint::latest_step(&run).unwrap(), Some(100), "{stage}");
        let j = ok(&dac(
            &[
                "eval",
                "--run",
                run.to_str().unwrap(),
                "--json",
                "--episodes",
                "1",
            ],
            &[],
        ));
        let v: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(v["step"], 100, "{stage}");
        ok(&dac(
            &[
                "train",
                "--resume",
                "--out",
                run.to_str().unwrap(),
                "--threads",
                "1",
            ],
            &[],
        ));
        same_as_full(&run);
    }
}

#[test]
fn non_finite_losses_stop_the_run_and_keep_the_last_good_checkpoint() {
    let d = dir("diverge");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = d.join("explode.toml");
    std::fs::write(
        &cfg,
        "hidden = 32\nlayers = 2\nensemble = 2\nn_q = 2\nn_a = 2\nbatch_size = 32\ncritic_lr = 1e3\ncosine_decay = false\n",
    )
    .unwrap();
    let out = d.join("run");
    let o = dac(
        &[
            "train",
            "--dataset",
            data.to_str().unwrap(),
            "--env",
            "hopper",
            "--config",
            cfg.to_str().unwrap(),
            "--steps",
            "100",
            "--eval-every",
            "1",
            "--eval-episodes",
            "1",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_fails(
        &o,
        &[
            "training diverged at step",
            "non-finite",
            "last good checkpoint",
        ],
    );
    let err = text(&o.stderr);
    let at: u64 = err
        .split("diverged at step ")
        .nth(1)
        .unwrap()
        .split(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let kept = checkpoint::latest_step(&out).unwrap().unwrap();
    assert_eq!(kept + 1, at, "{err}");
    assert!(err.contains(&format!("(step {kept})")), "{err}");
    let ck = checkpoint::load_latest(&out).unwrap();
    assert!(ck.agent.critic.ens.members[0].layers[0].w.all_finite());
    assert!(!out.join("summary.json").exists());
}

#[test]
fn bad_arguments_fail_with_one_clear_line() {
    let d = dir("bad");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let neutral = d.join("data.hdf5");
    std::fs::copy(&data, &neutral).unwrap();
    let cfg = small_config(&d);
    let out = d.join("run");
    let (ds, o) = (data.to_str().unwrap(), out.to_str().unwrap());
    let base = |env: &str, file: &str| {
        dac(
            &[
                "train",
                "--dataset",
                file,
                "--env",
                env,
                "--steps",
                "10",
                "--out",
                o,
            ],
            &[],
        )
    };
    assert_fails(
        &base("ant", ds),
        &[
            "unknown --env 'ant'",
            "hopper, walker2d, halfcheetah, antmaze, pen or kitchen",
        ],
    );
    assert_fails(
        &base("antmaze", ds),
        &[
            "hopper-medium-v2.hdf5",
            "hopper dataset",
            "--env is antmaze",
        ],
    );
    assert_fails(
        &base("walker2d", ds),
        &[
            "hopper-medium-v2.hdf5",
            "hopper dataset",
            "--env is walker2d",
        ],
    );
    assert_fails(
        &base("walker2d", neutral.to_str().unwrap()),
        &["data.hdf5", "observations of size 11", "walker2d needs 17"],
    );
    assert_fails(
        &base("hopper", d.join("missing.hdf5").to_str().unwrap()),
        &["missing.hdf5"],
    );
    let o2 = dac(
        &[
            "train",
            "--dataset",
            ds,
            "--env",
            "hopper",
            "--preset",
            "hopper-hard",
            "--out",
            o,
        ],
        &[],
    );
    assert_fails(&o2, &["unknown --preset 'hopper-hard'"]);
    let o2 = dac(
        &[
            "train",
            "--dataset",
            ds,
            "--env",
            "hopper",
            "--preset",
            "walker2d-medium",
            "--out",
            o,
        ],
        &[],
    );
    assert_fails(&o2, &["--preset walker2d-medium", "--env hopper"]);
    let badcfg = d.join("bad.toml");
    std::fs::write(&badcfg, "hiden = 3\n").unwrap();
    let o2 = dac(
        &[
            "train",
            "--dataset",
            ds,
            "--env",
            "hopper",
            "--config",
            badcfg.to_str().unwrap(),
            "--out",
            o,
        ],
        &[],
    );
    assert_fails(&o2, &["bad.toml", "hiden"]);
    // Nothing was created by the failures above.
    assert!(!out.exists());

    // Missing checkpoints.
    let empty = dir("bad-empty");
    let e = empty.to_str().unwrap();
    assert_fails(
        &dac(&["eval", "--run", e], &[]),
        &["bad-empty", "config.toml"],
    );
    assert_fails(
        &dac(&["train", "--resume", "--out", e], &[]),
        &["no checkpoint found"],
    );
    // A run directory whose checkpoints are gone.
    ok(&train(&data, &cfg, &out, 100, &[], &[]));
    std::fs::remove_dir_all(out.join("checkpoints")).unwrap();
    assert_fails(&dac(&["eval", "--run", o], &[]), &["no checkpoint found"]);
    let _ = cfg;
}

#[test]
fn walker2d_and_halfcheetah_train_end_to_end() {
    for (task, name, file, dims) in [
        (
            Task::Walker2d,
            "walker2d",
            "walker2d-medium-replay-v2.hdf5",
            (17, 6),
        ),
        (
            Task::Halfcheetah,
            "halfcheetah",
            "halfcheetah-medium-v2.hdf5",
            (17, 6),
        ),
    ] {
        let d = dir(&format!("e2e-{name}"));
        let data = task_dataset(&d, task, file);
        let cfg = small_config(&d);
        let out = d.join("run");
        let o = dac(
            &[
                "train",
                "--dataset",
                data.to_str().unwrap(),
                "--env",
                name,
                "--config",
                cfg.to_str().unwrap(),
                "--steps",
                "100",
                "--eval-every",
                "50",
                "--eval-episodes",
                "2",
                "--threads",
                "1",
                "--out",
                out.to_str().unwrap(),
            ],
            &[],
        );
        let stdout = ok(&o);
        let preset = file.trim_end_matches("-v2.hdf5");
        assert!(
            stdout.contains(&format!("preset {preset} (from the file name)")),
            "{stdout}"
        );
        let rc: RunConfig =
            toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
        assert_eq!(rc.run.preset, preset);
        assert_eq!((rc.dac.obs_dim, rc.dac.act_dim), dims);
        let (_, e) = csv(&out.join("eval.csv"));
        assert_eq!(e.len(), 2, "{name}: two evaluations");
        for r in &e {
            assert!((task.normalized_score(r[1]).unwrap() - r[6]).abs() < 1e-9);
        }
        let s: Summary =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s.steps, 100);
        assert!((s.final_score - 0.5 * (e[0][6] + e[1][6])).abs() < 1e-9);

        // And fine-tuned online for the last 40 steps.
        let ft = d.join("finetune");
        ok(&dac(
            &[
                "train",
                "--dataset",
                data.to_str().unwrap(),
                "--env",
                name,
                "--config",
                cfg.to_str().unwrap(),
                "--steps",
                "100",
                "--eval-every",
                "50",
                "--eval-episodes",
                "1",
                "--threads",
                "1",
                "--finetune-at",
                "60",
                "--buffer-size",
                "4000",
                "--out",
                ft.to_str().unwrap(),
            ],
            &[],
        ));
        let on = support::summary(&ft).online.unwrap();
        assert_eq!((on.finetune_at, on.env_steps), (60, 40), "{name}");
        let rows = checkpoint::load_latest(&ft).unwrap().online_rows.unwrap();
        assert_eq!(rows.rewards.len(), 40, "{name}");
    }
}

/// `--resume --steps N` changes a run's length: a finished run goes on to
/// N (evaluations continue, config.toml records the change, summary.json
/// returns at the end), its cosine horizon N from there. With a constant
/// learning rate the extended run is the run started with N steps, byte
/// for byte; a length at or before the checkpoint is refused.
#[test]
fn resume_with_more_steps_extends_a_run() {
    let d = support::dir("train_run", "extend");
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let mut text_cfg = std::fs::read_to_string(&cfg).unwrap();
    text_cfg.push_str("cosine_decay = false\n");
    let flat = d.join("flat.toml");
    std::fs::write(&flat, text_cfg).unwrap();
    let resume = |out: &Path, steps: &str| {
        dac(
            &[
                "train",
                "--resume",
                "--out",
                out.to_str().unwrap(),
                "--steps",
                steps,
                "--threads",
                "1",
            ],
            &[],
        )
    };
    for (name, c) in [("cosine", &cfg), ("flat", &flat)] {
        let short = d.join(format!("{name}-short"));
        support::train_ok(&support::train_args(&data, c, &short, 200, &[]));
        assert!(short.join("summary.json").exists());
        // Its own length: nothing to do.
        assert!(ok(&resume(&short, "200")).contains("already trained for 200 steps"));
        let e = support::fails(&resume(&short, "150"));
        assert!(
            e.contains("--resume --steps 150: the run") && e.contains("at step 200"),
            "{e}"
        );
        ok(&resume(&short, "300"));
        let s: Summary = support::summary(&short);
        assert_eq!(s.steps, 300);
        let cfg_text = std::fs::read_to_string(short.join("config.toml")).unwrap();
        assert!(
            cfg_text.contains("[[run.length_history]]")
                && cfg_text.contains("at_step = 200")
                && cfg_text.contains("to_steps = 300"),
            "{cfg_text}"
        );
        let evals = std::fs::read_to_string(short.join("eval.csv")).unwrap();
        let steps: Vec<&str> = evals
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        assert_eq!(steps, ["100", "200", "300"]);
        if name == "flat" {
            let long = d.join("flat-long");
            support::train_ok(&support::train_args(&data, c, &long, 300, &[]));
            for f in ["metrics.csv", "eval.csv"] {
                assert_eq!(
                    std::fs::read(short.join(f)).unwrap(),
                    std::fs::read(long.join(f)).unwrap(),
                    "{f}"
                );
            }
            let ck = |r: &Path| checkpoint::load_latest(r).unwrap().agent;
            let (a, b) = (ck(&short), ck(&long));
            assert_eq!(a.actor, b.actor);
            assert_eq!(a.critic, b.critic);
        }
    }
}
