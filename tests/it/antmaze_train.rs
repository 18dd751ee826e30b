//! AntMaze end to end in release: `dac collect --env antmaze-umaze` (the
//! scripted navigator) writes a real D4RL-layout episode stream that
//! reaches the goal; `dac dataset info` reports its success-based score;
//! `dac train` runs on it in both flavours, writes every run file with the
//! success rate, resumes exactly, and `dac eval` repeats the last
//! evaluation; fine-tuning runs in the maze; names are recognised; bad
//! input fails with one line.

use crate::support;
use crate::support::small_config;

use std::path::{Path, PathBuf};

use dac::data::{self, d4rl};
use dac::env::navigator::shortest_path;
use dac::task::names::identify_antmaze;
use dac::task::{AntMazeSpec, Flavour, Maze};
use dac::train::checkpoint;
use support::{dac, fails, ok};

fn dir(name: &str) -> PathBuf {
    support::dir("antmaze_train", name)
}

/// A collected umaze file of 3000 rows (seed 2).
fn collected(d: &Path) -> PathBuf {
    let out = ok(&dac(
        &[
            "collect",
            "--env",
            "antmaze-umaze",
            "--rows",
            "3000",
            "--seed",
            "2",
            "--out",
            d.to_str().unwrap(),
        ],
        &[],
    ));
    assert!(out.contains("reached the goal"), "{out}");
    d.join("antmaze-umaze-v0.hdf5")
}

#[test]
fn the_collected_file_is_a_real_episode_stream_that_reaches_the_goal() {
    let d = dir("collect");
    let file = collected(&d);
    let raw = d4rl::load(&file).unwrap();
    assert_eq!((raw.len, raw.obs_dim, raw.act_dim), (3000, 29, 8));
    // Goal steps have reward 1 and are terminal; nothing else is rewarded.
    let mut successes = 0;
    for k in 0..raw.len {
        assert_eq!(raw.rewards[k] == 1.0, raw.terminals[k], "row {k}");
        assert!(raw.rewards[k] == 0.0 || raw.rewards[k] == 1.0);
        successes += raw.terminals[k] as usize;
    }
    assert!(successes >= 1, "some episodes reach the goal");
    assert!(raw.timeouts[raw.len - 1] || raw.terminals[raw.len - 1]);
    // Inside an episode, s' is the next row's s; qpos/qvel are the
    // observation's two parts.
    let next = raw.next_observations.as_ref().unwrap();
    for k in 0..raw.len - 1 {
        if !raw.terminals[k] && !raw.timeouts[k] {
            assert_eq!(
                &next[k * 29..(k + 1) * 29],
                &raw.observations[(k + 1) * 29..(k + 2) * 29]
            );
        }
    }
    let info = ok(&dac(
        &[
            "dataset",
            "info",
            file.to_str().unwrap(),
            "--env",
            "antmaze",
            "--json",
        ],
        &[],
    ));
    let v: serde_json::Value = serde_json::from_str(&info).unwrap();
    let eps = v["episodes"].as_f64().unwrap();
    let rate = v["success_rate"].as_f64().unwrap();
    assert!((rate * eps - successes as f64).abs() < 1e-9);
    assert!((v["normalized_score"]["mean"].as_f64().unwrap() - 100.0 * rate).abs() < 1e-9);
    assert_eq!(v["antmaze"]["maze"], "umaze");
    assert_eq!(v["antmaze"]["flavour"], "d4rl-v0");
    // The view splits it into the same episodes.
    let view = data::load_transitions(
        &file,
        &data::ViewOptions {
            shaping: data::RewardShaping::IqlLocomotion,
            clip_actions: true,
        },
        Some(dac::task::Task::Antmaze),
    )
    .unwrap();
    assert_eq!(view.num_trajectories() as f64, eps);
}

#[test]
fn train_resume_and_eval_on_a_collected_antmaze_file() {
    let d = dir("train");
    let file = collected(&d);
    let cfg = small_config(&d);
    let run = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--dataset",
            file.to_str().unwrap(),
            "--env",
            "antmaze",
            "--config",
            cfg.to_str().unwrap(),
            "--steps",
            "300",
            "--eval-every",
            "100",
            "--eval-episodes",
            "2",
            "--seed",
            "1",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        dac(&a, &[])
    };
    let full = d.join("full");
    let o = ok(&run(&full, &[]));
    assert!(
        o.contains("preset antmaze-umaze (from the file name)"),
        "{o}"
    );
    for f in [
        "config.toml",
        "metrics.csv",
        "eval.csv",
        "curve.png",
        "summary.json",
    ] {
        assert!(full.join(f).is_file(), "{f}");
    }
    let cfg_text = std::fs::read_to_string(full.join("config.toml")).unwrap();
    assert!(cfg_text.contains("maze = \"umaze\"") && cfg_text.contains("flavour = \"d4rl-v0\""));
    assert!(
        cfg_text.contains("reward_shaping = \"iql_locomotion\""),
        "{cfg_text}"
    );
    let eval = std::fs::read_to_string(full.join("eval.csv")).unwrap();
    let mut lines = eval.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .ends_with(",normalized_score,success_rate")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    for r in &rows {
        assert!(
            (r[6] - 100.0 * r[7]).abs() < 1e-9,
            "score = 100 x success rate"
        );
    }

    // dac eval repeats the last evaluation.
    let j = ok(&dac(
        &["eval", "--run", full.to_str().unwrap(), "--json"],
        &[],
    ));
    let v: serde_json::Value = serde_json::from_str(&j).unwrap();
    assert_eq!(v["step"], 300);
    assert_eq!(v["eval"]["score"].as_f64().unwrap(), rows[2][6]);
    assert_eq!(v["eval"]["mean"].as_f64().unwrap(), rows[2][1]);

    // Stopped at 150 and resumed: the same as the uninterrupted run.
    let stopped = d.join("stopped");
    assert!(fails(&run(&stopped, &["--halt-at", "150"])).contains("halted at step 150"));
    ok(&dac(
        &[
            "train",
            "--resume",
            "--out",
            stopped.to_str().unwrap(),
            "--threads",
            "1",
        ],
        &[],
    ));
    let (a, b) = (
        checkpoint::load_latest(&full).unwrap(),
        checkpoint::load_latest(&stopped).unwrap(),
    );
    assert_eq!(a.agent, b.agent);
    for f in ["eval.csv", "metrics.csv"] {
        assert_eq!(
            std::fs::read(full.join(f)).unwrap(),
            std::fs::read(stopped.join(f)).unwrap(),
            "{f}"
        );
    }

    // The gym flavour evaluates in gymnasium-robotics' maze instead.
    let gym = d.join("gym");
    ok(&run(&gym, &["--antmaze-flavour", "gym-v4"]));
    let t = std::fs::read_to_string(gym.join("config.toml")).unwrap();
    assert!(t.contains("flavour = \"gym-v4\""), "{t}");
    let s = support::summary(&gym);
    assert_eq!(s.evaluations, 3);

    // Fine-tuning in the maze: one environment step per online update.
    let ft = d.join("finetune");
    ok(&run(
        &ft,
        &["--finetune-at", "200", "--buffer-size", "5000"],
    ));
    let on = support::summary(&ft).online.unwrap();
    assert_eq!(on.env_steps, 100);
    let ck = checkpoint::load_latest(&ft).unwrap();
    let st = ck.state.online.unwrap();
    assert_eq!(
        st.env.extra.len(),
        2,
        "the fine-tuning goal is part of its state"
    );
}

#[test]
fn antmaze_dataset_names_say_the_preset_maze_and_flavour() {
    let d4rl_v0 = Flavour::D4rlV0;
    let gym = Flavour::GymV4 {
        continuing: true,
        reset_target: false,
    };
    for (path, preset, maze, flavour) in [
        (
            "x/Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse.hdf5",
            "antmaze-umaze",
            Maze::Umaze,
            d4rl_v0,
        ),
        (
            "Ant_maze_u-maze_noisy_multistart_True_multigoal_True_sparse_fixed.hdf5",
            "antmaze-umaze-diverse",
            Maze::Umaze,
            Flavour::D4rlV2,
        ),
        (
            "Ant_maze_big-maze_noisy_multistart_True_multigoal_False_sparse.hdf5",
            "antmaze-medium-play",
            Maze::Medium,
            d4rl_v0,
        ),
        (
            "Ant_maze_big-maze_noisy_multistart_True_multigoal_True_sparse.hdf5",
            "antmaze-medium-diverse",
            Maze::Medium,
            d4rl_v0,
        ),
        (
            "Ant_maze_hardest-maze_noisy_multistart_True_multigoal_False_sparse.hdf5",
            "antmaze-large-play",
            Maze::Large,
            d4rl_v0,
        ),
        (
            "Ant_maze_hardest-maze_noisy_multistart_True_multigoal_True_sparse_fixed.hdf5",
            "antmaze-large-diverse",
            Maze::Large,
            Flavour::D4rlV2,
        ),
        (
            "antmaze-medium-play-v2.hdf5",
            "antmaze-medium-play",
            Maze::Medium,
            Flavour::D4rlV2,
        ),
        (
            "data/antmaze-umaze-v0.hdf5",
            "antmaze-umaze",
            Maze::Umaze,
            d4rl_v0,
        ),
        (
            "~/.minari/datasets/D4RL/antmaze/large-diverse-v1",
            "antmaze-large-diverse",
            Maze::Large,
            Flavour::GymV4DiverseGr,
        ),
        (
            "D4RL/antmaze/medium-play-v1",
            "antmaze-medium-play",
            Maze::Medium,
            gym,
        ),
        (
            "D4RL/antmaze/umaze-diverse-v1",
            "antmaze-umaze-diverse",
            Maze::Umaze,
            gym,
        ),
        (
            "D4RL/antmaze/umaze-v1/data/main_data.hdf5",
            "antmaze-umaze",
            Maze::Umaze,
            gym,
        ),
    ] {
        let a = identify_antmaze(Path::new(path)).unwrap_or_else(|| panic!("{path}"));
        assert_eq!(
            (a.preset, a.maze, a.flavour),
            (preset, maze, flavour),
            "{path}"
        );
        assert_eq!(
            dac::task::names::preset_task(preset),
            Some(dac::task::Task::Antmaze)
        );
    }
    for path in [
        "hopper-medium-v2.hdf5",
        "antmaze-huge-v0.hdf5",
        "D4RL/antmaze/umaze-play-v1",
    ] {
        assert!(identify_antmaze(Path::new(path)).is_none(), "{path}");
    }
}

#[test]
fn the_navigator_plans_through_free_cells() {
    for maze in Maze::ALL {
        let p = shortest_path(maze, maze.start_cell(), maze.goal_cell()).unwrap();
        assert_eq!(p[0], maze.start_cell());
        assert_eq!(*p.last().unwrap(), maze.goal_cell());
        for w in p.windows(2) {
            let d = w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1);
            assert_eq!(d, 1, "{maze}: 4-connected steps");
            assert!(!maze.is_wall(w[1].0, w[1].1));
        }
    }
    // umaze: around the wall, 3 + 2 + 2 moves.
    let p = shortest_path(Maze::Umaze, (1, 1), (3, 1)).unwrap();
    assert_eq!(p.len(), 7);
    let _ = AntMazeSpec::new(Maze::Umaze, Flavour::D4rlV0);
}

#[test]
fn bad_antmaze_input_fails_with_one_line() {
    let d = dir("bad");
    let file = collected(&d);
    let hopper = support::task_dataset(&d, dac::task::Task::Hopper, "hopper-medium-v2.hdf5", 300);
    // A file whose name says nothing, holding 11-d hopper observations.
    let unnamed = d.join("maze-run.hdf5");
    std::fs::copy(&hopper, &unnamed).unwrap();
    let cfg = small_config(&d);
    let train = |data: &Path, out: &str, extra: &[&str]| {
        let o = d.join(out);
        let mut a = vec![
            "train",
            "--dataset",
            data.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--steps",
            "50",
            "--out",
            o.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        fails(&dac(&a, &[]))
    };
    let e = train(&unnamed, "a", &["--env", "antmaze", "--maze", "umaze"]);
    assert!(e.contains("11") && e.contains("29"), "{e}");
    let e = train(&unnamed, "a2", &["--env", "antmaze"]);
    assert!(
        e.contains("does not say which maze") && e.contains("--maze"),
        "{e}"
    );
    let e = train(&file, "b", &["--env", "antmaze", "--maze", "large"]);
    assert!(
        e.contains("--maze large does not fit") && e.contains("umaze"),
        "{e}"
    );
    let e = train(
        &file,
        "c",
        &["--env", "antmaze", "--antmaze-flavour", "d4rl-v9"],
    );
    assert!(e.contains("unknown --antmaze-flavour 'd4rl-v9'"), "{e}");
    let e = train(&hopper, "d", &["--env", "hopper", "--maze", "umaze"]);
    assert!(
        e.contains("--maze and --antmaze-flavour are for --env antmaze"),
        "{e}"
    );
    let e = fails(&dac(&["collect", "--env", "antmaze"], &[]));
    assert!(e.contains("antmaze-umaze"), "{e}");
    let e = fails(&dac(
        &["collect", "--env", "antmaze-umaze", "--train-steps", "10"],
        &[],
    ));
    assert!(e.contains("--train-steps is for SAC collection"), "{e}");
}

/// A Minari-layout antmaze dataset recorded in the gym flavour (umaze):
/// dictionary observations, continuing episodes cut at 60 steps; every
/// other episode starts at the goal, so returns differ.
fn minari_umaze(root: &Path) -> PathBuf {
    use dac::env::Env;
    let folder = root.join("D4RL").join("antmaze").join("umaze-v1");
    std::fs::create_dir_all(folder.join("data")).unwrap();
    let f = hdf5::File::create(folder.join("data").join("main_data.hdf5")).unwrap();
    let spec = AntMazeSpec::new(
        Maze::Umaze,
        Flavour::GymV4 {
            continuing: true,
            reset_target: false,
        },
    );
    let mut env = dac::env::AntMaze::many(spec, 0, 1).unwrap().remove(0);
    let mut rng = dac::tensor::Rng::new(3);
    for e in 0..8usize {
        let mut obs = env.reset(e as u64);
        if e % 2 == 0 {
            let g = env.goal();
            let mut q = env.qpos().to_vec();
            q[0] = g[0] + 0.1;
            q[1] = g[1];
            let v = env.qvel().to_vec();
            obs = env.set_state(&q, &v).unwrap();
        }
        let t = 60;
        let (mut ag, mut ob, mut dg) = (Vec::new(), Vec::new(), Vec::new());
        let (mut acts, mut rew) = (Vec::new(), Vec::new());
        let mut push_obs = |o: &[f64], goal: [f64; 2]| {
            ag.extend(o[..2].iter().map(|&x| x as f32));
            ob.extend(o[2..].iter().map(|&x| x as f32));
            dg.extend(goal.iter().map(|&x| x as f32));
        };
        push_obs(&obs, env.goal());
        for _ in 0..t {
            let a: Vec<f64> = (0..8).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let st = env.step(&a).unwrap();
            acts.extend(a.iter().map(|&x| x as f32));
            rew.push(st.reward);
            push_obs(&st.obs, env.goal());
        }
        let g = f.create_group(&format!("episode_{e}")).unwrap();
        let o = g.create_group("observations").unwrap();
        for (name, cols, v) in [
            ("achieved_goal", 2, ag),
            ("observation", 27, ob),
            ("desired_goal", 2, dg),
        ] {
            o.new_dataset::<f32>()
                .shape((t + 1, cols))
                .create(name)
                .unwrap()
                .write_raw(&v)
                .unwrap();
        }
        g.new_dataset::<f32>()
            .shape((t, 8))
            .create("actions")
            .unwrap()
            .write_raw(&acts)
            .unwrap();
        g.new_dataset::<f64>()
            .shape(t)
            .create("rewards")
            .unwrap()
            .write_raw(&rew)
            .unwrap();
        let trunc: Vec<bool> = (0..t).map(|s| s + 1 == t).collect();
        for (name, v) in [("terminations", vec![false; t]), ("truncations", trunc)] {
            g.new_dataset::<bool>()
                .shape(t)
                .create(name)
                .unwrap()
                .write_raw(&v)
                .unwrap();
        }
    }
    folder
}

#[test]
fn a_minari_antmaze_folder_trains_in_the_gym_flavour() {
    let d = dir("minari");
    let folder = minari_umaze(&d);
    let cfg = small_config(&d);
    let info = ok(&dac(
        &[
            "dataset",
            "info",
            folder.to_str().unwrap(),
            "--env",
            "antmaze",
            "--json",
        ],
        &[],
    ));
    let v: serde_json::Value = serde_json::from_str(&info).unwrap();
    assert_eq!(
        (v["obs_dim"].as_u64(), v["episodes"].as_u64()),
        (Some(29), Some(8))
    );
    assert_eq!(
        v["antmaze"]["flavour"], "gym-v4",
        "Minari's folder: the gym flavour"
    );
    assert!(v["success_rate"].as_f64().unwrap() > 0.0);
    let out = d.join("run");
    let o = ok(&dac(
        &[
            "train",
            "--dataset",
            folder.to_str().unwrap(),
            "--env",
            "antmaze",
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
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    ));
    assert!(o.contains("preset antmaze-umaze"), "{o}");
    let t = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        t.contains("maze = \"umaze\"") && t.contains("flavour = \"gym-v4\""),
        "{t}"
    );
    assert_eq!(support::summary(&out).evaluations, 2);
}
