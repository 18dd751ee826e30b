//! Pen and kitchen end to end in release: `dac collect --env pen|kitchen`
//! writes real D4RL-layout episode streams; `dac train` runs on them in
//! both flavours, writes every run file with the success rate (and the
//! kitchen's tasks completed), resumes exactly (offline and during online
//! fine-tuning, whose environment state is checkpointed), and `dac eval`
//! repeats the last evaluation; Minari's `D4RL/pen` and `D4RL/kitchen`
//! folders train from their metadata (the kitchen's Dict observations
//! flattened); bad input fails with one line.

use crate::support;
use crate::support::small_config;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use dac::data::d4rl;
use dac::train::checkpoint;
use support::{dac, fails, ok};

fn dir(name: &str) -> PathBuf {
    support::dir("pen_kitchen_train", name)
}

/// `dac collect --env TASK --rows ROWS [--flavour F]` into `d`.
fn collected(d: &Path, task: &str, rows: usize, flavour: Option<&str>) -> PathBuf {
    let rows = rows.to_string();
    let mut a = vec![
        "collect",
        "--env",
        task,
        "--rows",
        &rows,
        "--seed",
        "4",
        "--out",
        d.to_str().unwrap(),
    ];
    if let Some(f) = flavour {
        a.extend(["--flavour", f]);
    }
    let out = ok(&dac(&a, &[]));
    let name = match (task, flavour) {
        ("pen", None) => "pen-scripted-v1.hdf5",
        ("pen", Some(_)) => "pen-scripted-gym-v1.hdf5",
        (_, None) => "kitchen-scripted-v0.hdf5",
        (_, Some(_)) => "kitchen-scripted-gym-v1.hdf5",
    };
    assert!(out.contains(name), "{out}");
    d.join(name)
}

#[test]
fn collected_files_are_real_episode_streams() {
    let d = dir("collect");
    let pen = collected(&d, "pen", 1500, None);
    let raw = d4rl::load(&pen).unwrap();
    assert_eq!((raw.len, raw.obs_dim, raw.act_dim), (1500, 45, 24));
    let next = raw.next_observations.as_ref().unwrap();
    let (mut start, mut drops) = (0, 0);
    for k in 0..raw.len {
        if raw.terminals[k] {
            // A terminal is a drop: the pen's height (entry 26) under 0.075.
            assert!(next[k * 45 + 26] < 0.075, "row {k}");
            drops += 1;
        }
        if raw.terminals[k] || raw.timeouts[k] {
            assert!(k + 1 - start <= 100, "episodes of at most 100 steps");
            start = k + 1;
        } else {
            assert_eq!(
                &next[k * 45..(k + 1) * 45],
                &raw.observations[(k + 1) * 45..(k + 2) * 45]
            );
        }
    }
    assert!(drops > 0, "the noisy hand drops the pen sometimes");
    assert!(raw.timeouts[raw.len - 1] || raw.terminals[raw.len - 1]);
    let v: serde_json::Value = serde_json::from_str(&ok(&dac(
        &["dataset", "info", pen.to_str().unwrap(), "--json"],
        &[],
    )))
    .unwrap();
    assert_eq!(v["identity"]["task"], "pen", "{v}");
    assert_eq!(v["identity"]["max_episode_steps"], 100, "{v}");

    let kitchen = collected(&d, "kitchen", 600, None);
    let raw = d4rl::load(&kitchen).unwrap();
    assert_eq!((raw.len, raw.obs_dim, raw.act_dim), (600, 60, 9));
    // 280-step episodes (timeouts); the goal vector is constant: the
    // complete tasks' goals at their indices.
    assert!(raw.timeouts[279] && !raw.timeouts[278]);
    let goal = &raw.observations[30..60];
    assert_eq!(goal[22], -0.75f32, "the microwave's goal at qpos 22");
    for k in 0..raw.len {
        assert_eq!(
            &raw.observations[k * 60 + 30..(k + 1) * 60],
            goal,
            "row {k}"
        );
    }
    let gym = collected(&d, "kitchen", 300, Some("gym-v1"));
    assert_eq!(d4rl::load(&gym).unwrap().obs_dim, 81);
}

/// A small `dac train` line on `file` into `out`, 200 steps, evaluations
/// every 100 of 2 episodes.
fn train_line(file: &Path, cfg: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = support::train_args(file, cfg, out, 200, extra);
    if !extra.contains(&"--env") {
        let i = a.iter().position(|x| x == "--env").unwrap();
        a.drain(i..i + 2);
    }
    a
}

/// Train, stop at 100 and resume, and `dac eval`, for one task and flavour.
fn train_resume_eval(file: &Path, d: &Path, name: &str, flavour: &str, header_end: &str) {
    let cfg = small_config(d);
    let full = d.join(format!("{name}-full"));
    let f = ["--flavour", flavour];
    support::train_ok(&train_line(file, &cfg, &full, &f));
    for x in [
        "config.toml",
        "metrics.csv",
        "eval.csv",
        "curve.png",
        "summary.json",
    ] {
        assert!(full.join(x).is_file(), "{name}: {x}");
    }
    let cfg_text = std::fs::read_to_string(full.join("config.toml")).unwrap();
    assert!(
        cfg_text.contains(&format!("flavour = \"{flavour}\"")),
        "{cfg_text}"
    );
    let eval = std::fs::read_to_string(full.join("eval.csv")).unwrap();
    let mut lines = eval.lines();
    assert!(
        lines.next().unwrap().ends_with(header_end),
        "{name}: {eval}"
    );
    let last: Vec<f64> = lines
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let j = ok(&dac(
        &["eval", "--run", full.to_str().unwrap(), "--json"],
        &[],
    ));
    let v: serde_json::Value = serde_json::from_str(&j).unwrap();
    assert_eq!(v["step"], 200, "{name}");
    assert_eq!(
        v["eval"]["mean"].as_f64().unwrap(),
        last[1],
        "{name}: dac eval repeats"
    );
    assert_eq!(
        v["eval"]["success_rate"].as_f64().unwrap(),
        last[7],
        "{name}"
    );

    let stopped = d.join(format!("{name}-stopped"));
    support::train_halted(&train_line(file, &cfg, &stopped, &f), 100);
    support::train_resumed(&stopped);
    let (a, b) = (
        checkpoint::load_latest(&full).unwrap(),
        checkpoint::load_latest(&stopped).unwrap(),
    );
    assert_eq!(a.agent, b.agent, "{name}: resumed = uninterrupted");
    for x in ["eval.csv", "metrics.csv"] {
        assert_eq!(
            std::fs::read(full.join(x)).unwrap(),
            std::fs::read(stopped.join(x)).unwrap(),
            "{name}: {x}"
        );
    }
}

#[test]
fn pen_trains_resumes_and_evaluates_in_both_flavours() {
    let d = dir("pen");
    let file = collected(&d, "pen", 1500, None);
    train_resume_eval(
        &file,
        &d,
        "pen-d4rl",
        "d4rl",
        ",normalized_score,success_rate",
    );
    // The same data (45-d in both) evaluated in AdroitHandPen-v1.
    train_resume_eval(
        &file,
        &d,
        "pen-gym",
        "gym-v1",
        ",normalized_score,success_rate",
    );
    let s = std::fs::read_to_string(d.join("pen-gym-full/config.toml")).unwrap();
    assert!(s.contains("max_episode_steps = 200"), "{s}");
}

#[test]
fn kitchen_trains_resumes_and_evaluates_in_both_flavours() {
    let d = dir("kitchen");
    let file = collected(&d, "kitchen", 600, None);
    let end = ",normalized_score,success_rate,tasks_completed";
    train_resume_eval(&file, &d, "kitchen-d4rl", "d4rl", end);
    let gym = collected(&d, "kitchen", 600, Some("gym-v1"));
    train_resume_eval(&gym, &d, "kitchen-gym", "gym-v1", end);
}

#[test]
fn fine_tuning_runs_and_resumes_in_both_tasks() {
    let d = dir("finetune");
    let cfg = small_config(&d);
    for (task, rows, flavour, extra_len) in [
        ("pen", 1500, "d4rl", 6),
        ("pen", 1500, "gym-v1", 6),
        ("kitchen", 600, "d4rl", 2 * 4 + 9 + 60 + 60),
        ("kitchen", 600, "gym-v1", 2 * 4 + 9 + 81 + 59),
    ] {
        let name = format!("{task}-{flavour}");
        let sub = d.join(&name);
        let fl = (flavour == "gym-v1" && task == "kitchen").then_some("gym-v1");
        let file = collected(&sub, task, rows, fl);
        let ft = [
            "--flavour",
            flavour,
            "--finetune-at",
            "100",
            "--buffer-size",
            "5000",
            "--eval-every",
            "50",
        ];
        let full = sub.join("full");
        support::train_ok(&train_line(&file, &cfg, &full, &ft));
        let on = support::summary(&full).online.unwrap();
        assert_eq!(
            on.env_steps, 100,
            "{name}: one environment step per online update"
        );
        // Stopped in the online phase and resumed: the environment's own
        // state (the pen's target, the kitchen's tasks and noise) is in the
        // checkpoint, so the run ends as the uninterrupted one.
        let stopped = sub.join("stopped");
        support::train_halted(&train_line(&file, &cfg, &stopped, &ft), 150);
        let ck = checkpoint::load_latest(&stopped).unwrap();
        assert_eq!(
            ck.state.online.unwrap().env.extra.len(),
            extra_len,
            "{name}"
        );
        support::train_resumed(&stopped);
        assert_eq!(
            checkpoint::load_latest(&full).unwrap().agent,
            checkpoint::load_latest(&stopped).unwrap().agent,
            "{name}"
        );
        for x in ["eval.csv", "online.csv"] {
            assert_eq!(
                std::fs::read(full.join(x)).unwrap(),
                std::fs::read(stopped.join(x)).unwrap(),
                "{name}: {x}"
            );
        }
    }
}

/// The Minari datasets of tests/python/minari_hand_datasets.py, written
/// once.
fn minari_root() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let root = dir("minari");
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/minari_hand_datasets.py");
        let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
        let o = Command::new(py).arg(script).arg(&root).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        root
    })
}

#[test]
fn minari_pen_and_kitchen_folders_train_from_their_metadata() {
    let root = minari_root();
    let d = dir("minari-runs");
    let cfg = small_config(&d);
    // The kitchen: FrankaKitchen-v1 with the mixed tasks, kept (not
    // removed), no termination, 30 steps; the Dict observation flattened
    // in sorted-key order (12 + 12 + 59).
    let kitchen = root.join("D4RL/kitchen/mixed-v2");
    let info: serde_json::Value = serde_json::from_str(&ok(&dac(
        &["dataset", "info", kitchen.to_str().unwrap(), "--json"],
        &[],
    )))
    .unwrap();
    assert_eq!(info["obs_dim"], 83, "{info}");
    assert_eq!(info["identity"]["preset"], "kitchen-mixed", "{info}");
    let raw = dac::data::load(&kitchen).unwrap();
    // Row 0: achieved_goal (bottom burner, kettle, light switch,
    // microwave: the init state's entries), then the goals.
    let init = dac::env::kitchen::INIT_QPOS;
    let want: Vec<f32> = [11, 12, 23, 24, 25, 26, 27, 28, 29, 17, 18, 22]
        .iter()
        .map(|&i| init[i] as f32)
        .collect();
    assert_eq!(&raw.observations[..12], &want[..]);
    assert_eq!(raw.observations[12..14], [-0.88, -0.01]);
    let out = d.join("kitchen");
    support::train_ok(&train_line(&kitchen, &cfg, &out, &[]));
    let t = std::fs::read_to_string(out.join("config.toml")).unwrap();
    for k in [
        "flavour = \"gym-v1\"",
        "remove_completed = false",
        "terminate_on_completion = false",
        "max_episode_steps = 30",
        "preset = \"kitchen-mixed\"",
        "obs_dim = 83",
    ] {
        assert!(t.contains(k), "{k}: {t}");
    }
    // --flavour d4rl contradicts the metadata.
    let e = fails(&dac(
        &[
            "train",
            "--dataset",
            kitchen.to_str().unwrap(),
            "--flavour",
            "d4rl",
            "--out",
            d.join("x").to_str().unwrap(),
        ],
        &[],
    ));
    assert!(e.contains("--flavour d4rl contradicts the metadata"), "{e}");
    // The pen: AdroitHandPen-v1, Minari's references.
    let pen = root.join("D4RL/pen/human-v2");
    let out = d.join("pen");
    support::train_ok(&train_line(&pen, &cfg, &out, &[]));
    let t = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        t.contains("flavour = \"gym-v1\"") && t.contains("max_episode_steps = 40"),
        "{t}"
    );
    assert!(t.contains("preset = \"pen-human\""), "{t}");
}

/// A copy of the Minari mixed kitchen whose metadata lists `tasks`.
fn kitchen_with_tasks(d: &Path, name: &str, tasks: &[&str]) -> PathBuf {
    let to = d.join(name);
    std::fs::create_dir_all(to.join("data")).unwrap();
    let from = minari_root().join("D4RL/kitchen/mixed-v2/data");
    std::fs::copy(from.join("main_data.hdf5"), to.join("data/main_data.hdf5")).unwrap();
    let text = std::fs::read_to_string(from.join("metadata.json")).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let spec = m["env_spec"].as_str().unwrap();
    let mut spec: serde_json::Value = serde_json::from_str(spec).unwrap();
    spec["kwargs"]["tasks_to_complete"] = serde_json::json!(tasks);
    m["env_spec"] = serde_json::Value::String(spec.to_string());
    std::fs::write(to.join("data/metadata.json"), m.to_string()).unwrap();
    to
}

/// `dataset info` and `train` judge a kitchen's task list with one check:
/// a list whose observation size is not the file's is refused by both
/// with the same words (info once said "sizes match" for it), and a task
/// named twice is one task in both (gymnasium-robotics keeps a set).
#[test]
fn dataset_info_and_train_agree_on_a_kitchen_task_list() {
    let d = dir("kitchen-tasks");
    let cfg = small_config(&d);
    let all = [
        "microwave",
        "kettle",
        "bottom burner",
        "top burner",
        "light switch",
        "slide cabinet",
        "hinge cabinet",
    ];
    let seven = kitchen_with_tasks(&d, "seven", &all);
    let info = fails(&dac(&["dataset", "info", seven.to_str().unwrap()], &[]));
    let train = support::fails(&support::train_output(
        &train_line(&seven, &cfg, &d.join("run-seven"), &[]),
        &[],
    ));
    let words = "the dataset's observations have 83 entries, the run's environment";
    assert!(info.contains(words) && info.contains("gives 93"), "{info}");
    assert!(
        train.contains(words) && train.contains("gives 93"),
        "{train}"
    );
    assert!(!d.join("run-seven/config.toml").exists());

    let twice = kitchen_with_tasks(
        &d,
        "twice",
        &[
            "microwave",
            "kettle",
            "kettle",
            "bottom burner",
            "light switch",
        ],
    );
    let info = ok(&dac(&["dataset", "info", twice.to_str().unwrap()], &[]));
    assert!(info.contains("sizes match"), "{info}");
    let out = d.join("run-twice");
    support::train_ok(&train_line(&twice, &cfg, &out, &[]));
    let t = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        t.contains(r#"tasks = ["microwave", "kettle", "bottom burner", "light switch"]"#),
        "{t}"
    );

    let none = kitchen_with_tasks(&d, "none", &[]);
    let info = fails(&dac(&["dataset", "info", none.to_str().unwrap()], &[]));
    assert!(info.contains("tasks_to_complete is empty"), "{info}");
}

#[test]
fn bad_pen_and_kitchen_input_fails_with_one_line() {
    let d = dir("bad");
    let cfg = small_config(&d);
    let pen = collected(&d, "pen", 200, None);
    let kitchen = collected(&d, "kitchen", 100, None);
    let try_train = |file: &Path, extra: &[&str]| -> String {
        let a = train_line(file, &cfg, &d.join("out"), extra);
        let a: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
        fails(&dac(&a, &[]))
    };
    let one_line = |e: &str, want: &[&str]| {
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        for w in want {
            assert!(e.contains(w), "{w}: {e}");
        }
    };
    one_line(
        &try_train(&pen, &["--env", "kitchen"]),
        &["pen", "--env is kitchen"],
    );
    one_line(
        &try_train(&kitchen, &["--flavour", "gym-v1"]),
        &["60 entries", "gives 81", "--flavour d4rl"],
    );
    one_line(
        &try_train(&kitchen, &["--flavour", "gym-v9"]),
        &["unknown --flavour 'gym-v9'"],
    );
    let hop = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    one_line(
        &try_train(&hop, &["--env", "hopper", "--flavour", "d4rl"]),
        &["--flavour is for --env pen and kitchen"],
    );
    // A pen file given a kitchen task by --env with the wrong sizes.
    one_line(
        &try_train(&kitchen, &["--env", "pen"]),
        &["kitchen", "--env is pen"],
    );
    let e = fails(&dac(
        &[
            "collect",
            "--env",
            "hopper",
            "--flavour",
            "d4rl",
            "--out",
            d.join("c").to_str().unwrap(),
        ],
        &[],
    ));
    one_line(&e, &["--flavour is for --env pen and kitchen"]);
}

#[test]
fn the_five_appendix_presets_train_and_evaluate() {
    let d = dir("presets");
    // The small test network on top of each preset: its other keys (T,
    // eta, learning rates) stay the preset's.
    let cfg = small_config(&d);
    let pen = collected(&d, "pen", 600, None);
    let kitchen = collected(&d, "kitchen", 300, None);
    for (preset, file, t, eta) in [
        ("pen-human", &pen, 5, 6.7),
        ("pen-cloned", &pen, 5, 10.0),
        ("kitchen-complete", &kitchen, 50, 100.0),
        ("kitchen-partial", &kitchen, 5, 100.0),
        ("kitchen-mixed", &kitchen, 5, 100.0),
    ] {
        let out = d.join(preset);
        let a = train_line(
            file,
            &cfg,
            &out,
            &["--preset", preset, "--steps", "100", "--eval-episodes", "1"],
        );
        support::train_ok(&a);
        let c = dac::train::settings::read_config(&out).unwrap();
        assert_eq!(c.run.preset, preset);
        assert_eq!(
            (c.dac.diffusion_steps, c.dac.eta, c.dac.eta_lr),
            (t, eta, 0.0),
            "{preset}"
        );
        let s = support::summary(&out);
        assert_eq!(s.evaluations, 1, "{preset}");
        assert!(s.final_score.is_finite(), "{preset}");
        if preset == "kitchen-mixed" {
            // The mixed tasks' goal vector, whatever the file was made with.
            let k = c.run.kitchen.unwrap();
            assert_eq!(
                k.tasks,
                dac::task::manipulation::KITCHEN_MIXED_TASKS.to_vec()
            );
        }
    }
}

#[test]
fn a_kitchen_file_without_timeouts_ends_episodes_at_its_terminals() {
    // D4RL's kitchen files have no `timeouts` (and no next_observations):
    // a demonstration ends at its terminal row.
    let d = dir("no-timeouts");
    let src = collected(&d, "kitchen", 600, None);
    let file = d.join("kitchen-complete-v0.hdf5");
    std::fs::copy(&src, &file).unwrap();
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let script = "import sys, h5py, numpy as np\n\
                  f = h5py.File(sys.argv[1], 'r+')\n\
                  del f['timeouts']; del f['next_observations']\n\
                  t = np.zeros(600, bool); t[[199, 399, 599]] = True\n\
                  del f['terminals']; f['terminals'] = t\n";
    let o = Command::new(py)
        .args(["-c", script])
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&ok(&dac(
        &["dataset", "info", file.to_str().unwrap(), "--json"],
        &[],
    )))
    .unwrap();
    assert_eq!(v["timeouts"], 0, "{v}");
    assert_eq!(v["terminals"], 3, "{v}");
    assert_eq!(v["episodes"], 3, "{v}");
    // Terminal rows stay (mask 0); only the file's last row goes (with no
    // next_observations it has no next state), as for every D4RL file.
    assert_eq!(v["transitions"], 599, "{v}");
    assert_eq!(v["identity"]["preset"], "kitchen-complete", "{v}");
    let cfg = small_config(&d);
    let out = d.join("run");
    support::train_ok(&train_line(
        &file,
        &cfg,
        &out,
        &["--steps", "100", "--eval-episodes", "1"],
    ));
    let c = dac::train::settings::read_config(&out).unwrap();
    assert_eq!(c.dac.diffusion_steps, 50, "the kitchen-complete preset");
}
