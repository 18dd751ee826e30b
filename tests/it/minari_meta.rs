//! The data picks its simulator (docs/ALGORITHM.md section 11): Minari
//! datasets written by Minari 0.5.4's own DataCollector
//! (tests/python/minari_datasets.py) are identified from their
//! `metadata.json`, whatever their folder is called; `dac train` evaluates
//! in exactly the environment the metadata names (version, map, cells,
//! time limit, normalisation); contradicting, garbled and unsimulated
//! metadata is a one-line error; `dac dataset replay` reports how closely
//! the simulator reproduces a file's recorded transitions, per version.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use dac::data::{self, Columns, Extras, RawDataset};
use dac::env::make_sim_envs;
use dac::task::{EnvVersion, SimSpec, Task};
use dac::task::{Flavour, Maze};
use serde_json::Value;

use crate::support::{SMALL_DAC, dac, dir, fails, ok};

fn python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        py.is_file(),
        "{} is missing: run `bash scripts/setup.sh --tests`",
        py.display()
    );
    py
}

/// The datasets of tests/python/minari_datasets.py, written once.
fn minari_root() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let root = dir("minari_meta", "datasets");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/minari_datasets.py");
        let o = Command::new(python())
            .arg(&script)
            .arg(&root)
            .current_dir(&root)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        root
    })
}

/// A copy of dataset `id` under the folder name `name` (as a user copies
/// a dataset somewhere else).
fn copy_as(id: &str, group: &str, name: &str) -> PathBuf {
    let to = dir("minari_meta", group).join(name);
    let from = minari_root().join(id);
    std::fs::create_dir_all(to.join("data")).unwrap();
    for f in ["main_data.hdf5", "metadata.json"] {
        std::fs::copy(from.join("data").join(f), to.join("data").join(f)).unwrap();
    }
    to
}

fn info(path: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["dataset", "info", "--json", path.to_str().unwrap()];
    args.extend_from_slice(extra);
    serde_json::from_str(&ok(&dac(&args, &[]))).unwrap()
}

fn train(data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let cfg = out.with_extension("toml");
    std::fs::write(&cfg, SMALL_DAC).unwrap();
    let mut args = vec![
        "train",
        "--dataset",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--steps",
        "200",
        "--eval-every",
        "100",
        "--eval-episodes",
        "2",
        "--threads",
        "1",
    ];
    args.extend_from_slice(extra);
    dac(&args, &[])
}

#[test]
fn an_antmaze_folder_of_any_name_is_what_its_metadata_says() {
    // Minari's own AntMaze_UMaze-v4 data under a name no path rule knows.
    let d = copy_as("test/antmaze-umaze-random-v0", "anyname", "my-ant-data");
    let m = info(&d, &[]);
    let id = &m["identity"];
    assert_eq!(id["from"], "metadata");
    assert_eq!(id["task"], "antmaze");
    assert_eq!(id["env_id"], "AntMaze_UMaze-v4");
    assert_eq!(id["max_episode_steps"], 700);
    let a = &m["antmaze"];
    assert_eq!(a["maze"], "umaze");
    assert_eq!(a["flavour"], "gym-v4");
    assert_eq!(
        a["map"],
        serde_json::json!(["#####", "#...#", "###.#", "#...#", "#####"])
    );
    assert_eq!(a["goal_cells"].as_array().unwrap().len(), 7);
    // A continuing gym maze without Minari references: a success rate.
    assert!(
        id["normalisation"]
            .as_str()
            .unwrap()
            .contains("success rate"),
        "{id}"
    );
    // --env antmaze is optional, and --maze umaze agrees.
    let out = dir("minari_meta", "anyname-run").join("run");
    ok(&train(&d, &out, &["--maze", "umaze"]));
    let cfg = dac::train::settings::read_config(&out).unwrap();
    let spec = cfg.run.antmaze.as_ref().unwrap();
    assert_eq!((spec.maze, spec.flavour.name()), (Maze::Umaze, "gym-v4"));
    assert_eq!(spec.max_episode_steps, 700);
    // eval.csv names the figure a success percentage.
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    assert!(csv.starts_with("step,mean_return,median_return,std_return,min_return,max_return,success_percent,success_rate\n"), "{csv}");
    assert_eq!(csv.lines().count(), 3);
}

#[test]
fn the_eval_env_spec_decides_the_evaluation_cells_and_scores() {
    let d = minari_root().join("D4RL/antmaze/medium-play-v1");
    let m = info(&d, &[]);
    let (id, a) = (&m["identity"], &m["antmaze"]);
    assert_eq!(id["dataset_id"], "D4RL/antmaze/medium-play-v1");
    assert_eq!(id["eval_env_id"], "AntMaze_Medium-v4");
    assert_eq!(id["preset"], "antmaze-medium-play");
    assert_eq!(a["goal_cells"], serde_json::json!([[6, 6]]));
    assert_eq!(a["start_cells"], serde_json::json!([[1, 1]]));
    // The eval spec's limit (1000), not the recording one's (150).
    assert_eq!(a["max_episode_steps"], 1000);
    assert!(
        id["normalisation"]
            .as_str()
            .unwrap()
            .contains("ref_max_score 80"),
        "{id}"
    );

    let out = dir("minari_meta", "eval-cells").join("run");
    ok(&train(&d, &out, &[]));
    let cfg = dac::train::settings::read_config(&out).unwrap();
    assert_eq!(cfg.run.preset, "antmaze-medium-play");
    let spec = cfg.run.antmaze.clone().unwrap();
    assert_eq!(spec.gym_goal_cells(), vec![(6, 6)]);
    assert_eq!(spec.gym_reset_cells(), vec![(1, 1)]);
    let refs = cfg.run.ref_scores.unwrap();
    assert_eq!((refs.min, refs.max), (0.0, 80.0));
    // The evaluation environment starts every episode in cell (1, 1) with
    // the goal in cell (6, 6), as gymnasium-robotics does for this spec
    // (tests/it/antmaze_parity.rs pins the resets against it).
    let mut envs = dac::train::settings::make_run_envs(&cfg.run, 2, cfg.run.protocol.seed).unwrap();
    let (g, r) = (spec.cell_centre((6, 6)), spec.cell_centre((1, 1)));
    for (k, env) in envs.iter_mut().enumerate() {
        let obs = env.reset(k as u64);
        assert!((obs[0] - r[0]).abs() <= 1.0 && (obs[1] - r[1]).abs() <= 1.0);
        // The goal is the antmaze snapshot's task state.
        let goal = env.snapshot().extra;
        assert!((goal[0] - g[0]).abs() <= 1.0 && (goal[1] - g[1]).abs() <= 1.0);
        assert_eq!(env.max_episode_steps(), 1000);
    }
    // Scores are Minari's: 100 (R - 0) / 80 of the mean return.
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    assert!(csv.starts_with("step,mean_return,median_return,std_return,min_return,max_return,normalized_score,success_rate\n"), "{csv}");
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert!((v[6] - 100.0 * v[1] / 80.0).abs() < 1e-9, "{line}");
    }
    // What the metadata says cannot be overridden by a contradiction.
    let e = fails(&train(&d, &out.with_file_name("x"), &["--maze", "large"]));
    assert!(
        e.contains("--maze large contradicts the metadata") && e.contains("medium"),
        "{e}"
    );
    let e = fails(&train(
        &d,
        &out.with_file_name("x"),
        &["--antmaze-flavour", "d4rl-v0"],
    ));
    assert!(
        e.contains("--antmaze-flavour d4rl-v0 contradicts") && e.contains("gym-v4"),
        "{e}"
    );
    let e = fails(&train(&d, &out.with_file_name("x"), &["--env", "hopper"]));
    assert!(
        e.contains("--env hopper contradicts the metadata") && e.contains("antmaze"),
        "{e}"
    );
    assert!(!out.with_file_name("x").exists(), "nothing written");
}

#[test]
fn a_map_of_its_own_with_its_flags_and_time_limit() {
    let d = copy_as("test/antmaze-own-map-v0", "own-map", "data");
    let m = info(&d, &[]);
    let a = &m["antmaze"];
    assert_eq!(
        a["map"],
        serde_json::json!(["#######", "#R.#C.#", "#..#.##", "#....G#", "#######"])
    );
    assert_eq!(a["flavour"], "gym-v4-episodic");
    assert_eq!(a["max_episode_steps"], 120);
    let out = dir("minari_meta", "own-map-run").join("run");
    ok(&train(&d, &out, &[]));
    let cfg = dac::train::settings::read_config(&out).unwrap();
    let spec = cfg.run.antmaze.clone().unwrap();
    assert!(spec.custom_map());
    assert_eq!(spec.max_episode_steps, 120);
    assert_eq!(
        spec.flavour,
        Flavour::GymV4 {
            continuing: false,
            reset_target: false
        }
    );
    // config.toml keeps the map, and reads back to the same spec.
    let text = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        text.contains("#R.#C.#") && text.contains("max_episode_steps = 120"),
        "{text}"
    );
    let envs = dac::train::settings::make_run_envs(&cfg.run, 1, 0).unwrap();
    assert_eq!(envs[0].max_episode_steps(), 120);
}

#[test]
fn minari_locomotion_is_gymnasium_v5() {
    for (id, task) in [
        ("mujoco/hopper/random-v0", Task::Hopper),
        ("mujoco/walker2d/random-v0", Task::Walker2d),
    ] {
        // Under any folder name: the metadata says Hopper-v5.
        let d = copy_as(id, "v5", &format!("{task}-copy"));
        let m = info(&d, &[]);
        assert_eq!(m["identity"]["version"], "v5", "{id}");
        assert_eq!(
            m["identity"]["env_id"],
            format!(
                "{}-v5",
                if task == Task::Hopper {
                    "Hopper"
                } else {
                    "Walker2d"
                }
            )
        );
        let out = dir("minari_meta", &format!("v5-run-{task}")).join("run");
        ok(&train(&d, &out, &[]));
        let cfg = dac::train::settings::read_config(&out).unwrap();
        assert_eq!(cfg.run.env, task);
        assert_eq!(cfg.run.env_version, Some(EnvVersion::V5));
        assert_eq!(
            cfg.run.sim().unwrap(),
            SimSpec::Locomotion {
                task,
                version: EnvVersion::V5,
                max_episode_steps: 1000
            }
        );
        let e = fails(&train(
            &d,
            &out.with_file_name("y"),
            &["--env-version", "v4"],
        ));
        assert!(
            e.contains("--env-version v4 contradicts the metadata") && e.contains("v5"),
            "{e}"
        );
    }
}

#[test]
fn bad_metadata_is_one_line_and_writes_nothing() {
    let base = copy_as("mujoco/hopper/random-v0", "bad", "hopper-data");
    let meta = base.join("data/metadata.json");
    let good = std::fs::read_to_string(&meta).unwrap();
    let cases: Vec<(String, &str)> = vec![
        ("{not json".into(), "not valid JSON"),
        ("[1, 2]".into(), "not a JSON object"),
        (
            good.replace("Hopper-v5", "Humanoid-v5"),
            "does not simulate the environment 'Humanoid-v5'",
        ),
        (
            good.replace("Hopper-v5", "Hopper-v3"),
            "does not simulate the environment 'Hopper-v3'",
        ),
    ];
    for (k, (text, want)) in cases.into_iter().enumerate() {
        std::fs::write(&meta, &text).unwrap();
        let e = fails(&dac(&["dataset", "info", base.to_str().unwrap()], &[]));
        assert!(
            e.contains(want) && e.contains("metadata.json"),
            "case {k}: {e}"
        );
        let out = dir("minari_meta", &format!("bad-run-{k}")).join("run");
        let e = fails(&train(&base, &out, &[]));
        assert!(e.contains(want), "case {k}: {e}");
        assert!(!out.exists(), "case {k}: nothing written");
    }
    // A keyword dac does not simulate is named.
    let v: Value = serde_json::from_str(&good).unwrap();
    let mut spec: Value = serde_json::from_str(v["env_spec"].as_str().unwrap()).unwrap();
    spec["kwargs"]["ctrl_cost_weight"] = serde_json::json!(0.5);
    let mut v2 = v.clone();
    v2["env_spec"] = Value::String(spec.to_string());
    std::fs::write(&meta, v2.to_string()).unwrap();
    let e = fails(&dac(&["dataset", "info", base.to_str().unwrap()], &[]));
    assert!(e.contains("ctrl_cost_weight=0.5"), "{e}");
    // Only one of the two reference scores.
    let mut v3 = v.clone();
    v3["ref_min_score"] = serde_json::json!(1.0);
    v3.as_object_mut().unwrap().remove("ref_max_score");
    std::fs::write(&meta, v3.to_string()).unwrap();
    let e = fails(&dac(&["dataset", "info", base.to_str().unwrap()], &[]));
    assert!(e.contains("ref_min_score without ref_max_score"), "{e}");
    // Inverted references (a random hopper would score 90.9) and ones too
    // far apart to normalise with are refused.
    for (lo, hi, want) in [
        (
            3234.3,
            -20.3,
            "ref_min_score 3234.3 is above ref_max_score -20.3",
        ),
        (-1e308, 1e308, "too far apart to normalise"),
    ] {
        let mut v5 = v.clone();
        v5["ref_min_score"] = serde_json::json!(lo);
        v5["ref_max_score"] = serde_json::json!(hi);
        std::fs::write(&meta, v5.to_string()).unwrap();
        let e = fails(&dac(&["dataset", "info", base.to_str().unwrap()], &[]));
        assert!(e.contains(want), "{e}");
    }
    // A time limit no evaluation could run to (Minari's u64::MAX, 10^12)
    // is refused naming the bound; the bound itself is accepted.
    for (steps, ok) in [
        (u64::MAX, false),
        (1_000_000_000_000, false),
        (dac::task::MAX_EPISODE_STEPS as u64 + 1, false),
        (dac::task::MAX_EPISODE_STEPS as u64, true),
    ] {
        let mut spec: Value = serde_json::from_str(v["env_spec"].as_str().unwrap()).unwrap();
        spec["max_episode_steps"] = serde_json::json!(steps);
        let mut v4 = v.clone();
        v4["env_spec"] = Value::String(spec.to_string());
        std::fs::write(&meta, v4.to_string()).unwrap();
        let o = dac(&["dataset", "info", base.to_str().unwrap()], &[]);
        if ok {
            crate::support::ok(&o);
        } else {
            let e = fails(&o);
            assert!(
                e.contains(&format!(
                    "max_episode_steps is {steps}, more than the 100000 steps"
                )),
                "{e}"
            );
        }
    }
    // --env that contradicts the metadata.
    std::fs::write(&meta, &good).unwrap();
    let e = fails(&dac(
        &[
            "dataset",
            "info",
            base.to_str().unwrap(),
            "--env",
            "walker2d",
        ],
        &[],
    ));
    assert!(
        e.contains("--env walker2d contradicts the metadata") && e.contains("hopper"),
        "{e}"
    );
}

/// A D4RL-layout file of episodes in `sim` with random actions and its
/// states stored as float64 (`f64_states`) or float32.
fn recorded_file(path: &Path, sim: &SimSpec, rows: usize, f64_states: bool) {
    let mut env = make_sim_envs(sim, 1, 0).unwrap().pop().unwrap();
    let mut rng = dac::tensor::Rng::new(11);
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut raw = RawDataset {
        obs_dim: od,
        act_dim: ad,
        next_observations: Some(Vec::new()),
        ..Default::default()
    };
    let (mut qpos, mut qvel) = (Vec::new(), Vec::new());
    let mut ep = 0;
    while raw.len < rows {
        let mut obs = env.reset(ep);
        ep += 1;
        loop {
            qpos.extend_from_slice(env.qpos());
            qvel.extend_from_slice(env.qvel());
            let a: Vec<f64> = (0..ad).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let st = env.step(&a).unwrap();
            raw.observations.extend(obs.iter().map(|&v| v as f32));
            raw.actions.extend(a.iter().map(|&v| v as f32));
            raw.rewards.push(st.reward as f32);
            raw.terminals.push(st.terminated);
            raw.timeouts.push(st.truncated);
            raw.next_observations
                .as_mut()
                .unwrap()
                .extend(st.obs.iter().map(|&v| v as f32));
            raw.len += 1;
            obs = st.obs.clone();
            if st.done() {
                break;
            }
        }
    }
    let (nq, nv) = (env.qpos().len(), env.qvel().len());
    let extras = Extras {
        qpos: Some(Columns {
            cols: nq,
            data: qpos.iter().map(|&v| v as f32).collect(),
        }),
        qvel: Some(Columns {
            cols: nv,
            data: qvel.iter().map(|&v| v as f32).collect(),
        }),
        metadata: Vec::new(),
    };
    data::d4rl::write(path, &raw, &extras).unwrap();
    if f64_states {
        // A `dac` child another test spawns while this file was open
        // inherits its descriptor and HDF5 lock until it exits: wait.
        let mut tries = 0;
        let f = loop {
            match hdf5::File::open_rw(path) {
                Ok(f) => break f,
                Err(e) if tries < 100 => {
                    tries += 1;
                    let _ = e;
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                Err(e) => panic!("{}: {e}", path.display()),
            }
        };
        let infos = f.group("infos").unwrap();
        for (name, v, c) in [("qpos", &qpos, nq), ("qvel", &qvel, nv)] {
            infos.unlink(name).unwrap();
            infos
                .new_dataset::<f64>()
                .shape((raw.len, c))
                .create(name)
                .unwrap()
                .write_raw(v)
                .unwrap();
        }
    }
}

fn replay_json(path: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "dataset",
        "replay",
        "--json",
        "--rows",
        "400",
        path.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&ok(&dac(&args, &[]))).unwrap()
}

fn version<'a>(r: &'a Value, name: &str) -> &'a Value {
    r["versions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["env"].as_str().unwrap().starts_with(name))
        .unwrap_or_else(|| panic!("no {name} in {r}"))
}

#[test]
fn replay_reproduces_its_own_files_and_shows_the_other_version() {
    let d = dir("minari_meta", "replay");
    // Hopper recorded in v4 with float64 states: v4 reproduces every row
    // to float32 output precision (not bit for bit: a state put back
    // starts MuJoCo's solver from a cold warm start, which the recording
    // had warm); v5 misses the healthy reward on the falling rows.
    let sim = |task, version| SimSpec::Locomotion {
        task,
        version,
        max_episode_steps: 1000,
    };
    let h = d.join("hopper-v4-states.hdf5");
    recorded_file(&h, &sim(Task::Hopper, EnvVersion::V4), 1500, true);
    let r = replay_json(&h, &[]);
    assert_eq!(r["f32_states"], false);
    let v4 = version(&r, "hopper v4");
    assert_eq!(v4["obs_at_state"]["max"], 0.0);
    for k in ["next_obs", "reward"] {
        assert!(v4[k]["max"].as_f64().unwrap() <= 1e-5, "v4 {k}: {v4}");
    }
    assert!(v4["within_1e6"].as_f64().unwrap() >= 0.95, "{v4}");
    assert_eq!(v4["within_1e3"], 1.0);
    let v5 = version(&r, "hopper v5");
    assert!(
        (v5["reward"]["max"].as_f64().unwrap() - 1.0).abs() < 1e-6,
        "{v5}"
    );
    assert!(v5["within_1e6"].as_f64().unwrap() < 1.0);
    // Walker2d recorded in v5: v4's right foot slides differently.
    let w = d.join("walker2d-v5-states.hdf5");
    recorded_file(&w, &sim(Task::Walker2d, EnvVersion::V5), 3000, true);
    let r = replay_json(&w, &["--env", "walker2d"]);
    let (w4, w5) = (version(&r, "walker2d v4"), version(&r, "walker2d v5"));
    assert!(w5["within_1e6"].as_f64().unwrap() >= 0.95, "{w5}");
    assert_eq!(w5["within_1e3"], 1.0, "{w5}");
    assert!(w4["next_obs"]["max"].as_f64().unwrap() > 1e-3, "{w4}");
    // Float32 states (D4RL's dtype, and dac collect's): the simulator's
    // own version agrees to float32 precision.
    let h32 = d.join("hopper-v4-f32.hdf5");
    recorded_file(&h32, &sim(Task::Hopper, EnvVersion::V4), 1500, false);
    let r = replay_json(&h32, &["--env-version", "v4"]);
    assert_eq!(r["f32_states"], true);
    assert_eq!(r["versions"].as_array().unwrap().len(), 1);
    let v4 = version(&r, "hopper v4");
    assert_eq!(v4["obs_at_state"]["max"], 0.0);
    assert!(v4["next_obs"]["median"].as_f64().unwrap() < 1e-5, "{v4}");
    assert!(v4["within_1e3"].as_f64().unwrap() >= 0.99, "{v4}");
    // Bad input: no states, a Minari folder, zero rows.
    let plain = crate::support::hopper_dataset(&d, "hopper-plain.hdf5");
    let e = fails(&dac(&["dataset", "replay", plain.to_str().unwrap()], &[]));
    assert!(e.contains("no simulator states"), "{e}");
    let m = minari_root().join("mujoco/hopper/random-v0");
    let e = fails(&dac(&["dataset", "replay", m.to_str().unwrap()], &[]));
    assert!(
        e.contains("Minari dataset stores no simulator states"),
        "{e}"
    );
    let e = fails(&dac(
        &["dataset", "replay", "--rows", "0", h.to_str().unwrap()],
        &[],
    ));
    assert!(e.contains("--rows must be at least 1"), "{e}");
}

#[test]
fn replay_of_a_dac_collect_file() {
    let d = dir("minari_meta", "collect");
    let out = d.join("c");
    ok(&dac(
        &[
            "collect",
            "--env",
            "hopper",
            "--train-steps",
            "1500",
            "--rows",
            "1500",
            "--warmup",
            "500",
            "--snapshot-every",
            "500",
            "--eval-episodes",
            "1",
            "--hidden",
            "16",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    ));
    let r = replay_json(&out.join("hopper-medium.hdf5"), &[]);
    let v4 = version(&r, "hopper v4");
    assert_eq!(v4["obs_at_state"]["max"], 0.0);
    assert!(v4["reward"]["max"].as_f64().unwrap() < 1e-5, "{v4}");
    assert!(v4["within_1e3"].as_f64().unwrap() >= 0.99, "{v4}");
    let v5 = version(&r, "hopper v5");
    assert!(
        (v5["reward"]["max"].as_f64().unwrap() - 1.0).abs() < 1e-5,
        "{v5}"
    );
}

/// A sweep plan lists Minari folders without `env`: each cell trains in
/// the environment its metadata names; `dac eval` names the figure.
#[test]
fn sweep_plans_take_the_task_from_the_metadata() {
    let d = dir("minari_meta", "sweep");
    let ant = copy_as(
        "D4RL/antmaze/medium-play-v1",
        "sweep-data",
        "medium-play-v1",
    );
    let hop = copy_as("mujoco/hopper/random-v0", "sweep-data2", "random-v0");
    let plan = d.join("plan.toml");
    let small: String = SMALL_DAC.lines().map(|l| format!("{l}\n")).collect();
    std::fs::write(
        &plan,
        format!(
            "out = \"{}\"\ndatasets = [\"{}\", \"{}\"]\nseeds = 1\nsteps = 100\neval_every = 100\n\
             eval_episodes = 1\nlog_every = 50\n[dac]\n{small}",
            d.join("runs").display(),
            ant.display(),
            hop.display()
        ),
    )
    .unwrap();
    let out = ok(&dac(
        &["sweep", plan.to_str().unwrap(), "--local", "2"],
        &[],
    ));
    assert!(
        out.contains("2 finished") || out.contains("finished"),
        "{out}"
    );
    let run = |name: &str| {
        dac::train::settings::read_config(&d.join("runs").join(format!("{name}__seed=0"))).unwrap()
    };
    let a = run("medium-play-v1");
    assert_eq!(
        (a.run.env, a.run.preset.as_str()),
        (Task::Antmaze, "antmaze-medium-play")
    );
    assert_eq!(a.run.antmaze.unwrap().gym_goal_cells(), vec![(6, 6)]);
    let h = run("random-v0");
    assert_eq!(
        (h.run.env, h.run.env_version),
        (Task::Hopper, Some(EnvVersion::V5))
    );
    let e = ok(&dac(
        &[
            "eval",
            "--run",
            d.join("runs/medium-play-v1__seed=0").to_str().unwrap(),
        ],
        &[],
    ));
    // Minari's references: a normalised score; the success rate beside it.
    assert!(
        e.contains("normalised score") && e.contains("success rate"),
        "{e}"
    );
    let own = copy_as("test/antmaze-own-map-v0", "sweep-own", "own");
    let out2 = dir("minari_meta", "sweep-own-run").join("run");
    ok(&train(&own, &out2, &[]));
    let e = ok(&dac(&["eval", "--run", out2.to_str().unwrap()], &[]));
    assert!(e.contains("success (%)"), "{e}");
}

/// A copy of Minari's umaze test data whose metadata `edit` changes (the
/// env_spec as a JSON value, and the whole metadata).
fn edited_antmaze(name: &str, edit: impl Fn(&mut Value, &mut Value)) -> PathBuf {
    let d = copy_as(
        "test/antmaze-umaze-random-v0",
        &format!("contradictions-{name}"),
        "data",
    );
    let p = d.join("data/metadata.json");
    let mut m: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let mut spec: Value = serde_json::from_str(m["env_spec"].as_str().unwrap()).unwrap();
    edit(&mut spec, &mut m);
    m["env_spec"] = Value::String(spec.to_string());
    std::fs::write(&p, m.to_string()).unwrap();
    d
}

/// AntMaze metadata that contradicts itself is refused by `dataset info`
/// and `train` in one line naming both sides: an id naming one maze with
/// another maze's layout, a recording maze other than the evaluation
/// maze, a map whose only start cell is its goal, a map with an open
/// border. A layout of its own under an id is accepted (the id's maze
/// gives the preset and the time limit).
#[test]
fn self_contradicting_antmaze_metadata_is_refused() {
    let umaze_map = |spec: &Value| spec["kwargs"]["maze_map"].clone();
    let cases: Vec<(&str, PathBuf, &str)> = vec![
        (
            "medium-id",
            edited_antmaze("medium-id", |s, _| s["id"] = "AntMaze_Medium-v4".into()),
            "maze_map is the umaze maze's layout but AntMaze_Medium-v4 names the medium maze",
        ),
        (
            "large-eval",
            edited_antmaze("large-eval", |s, m| {
                let mut e = s.clone();
                e["id"] = "AntMaze_Large-v4".into();
                e["kwargs"] = serde_json::json!({"reward_type": "sparse"});
                m["eval_env_spec"] = Value::String(e.to_string());
                assert!(umaze_map(s).is_array());
            }),
            "env_spec is the umaze maze (AntMaze_UMaze-v4) but eval_env_spec the large maze (AntMaze_Large-v4)",
        ),
        (
            "one-cell",
            edited_antmaze("one-cell", |s, _| {
                s["kwargs"]["maze_map"] = serde_json::json!([[1, 1, 1], [1, 0, 1], [1, 1, 1]])
            }),
            "goal cell (1,1) is its only start cell",
        ),
        (
            "open-border",
            edited_antmaze("open-border", |s, _| {
                s["kwargs"]["maze_map"] =
                    serde_json::json!([[1, 1, 1, 1], [1, 0, 0, 0], [1, 1, 1, 1]])
            }),
            "border is open at row 1, column 3",
        ),
    ];
    for (name, d, words) in &cases {
        let e = fails(&dac(&["dataset", "info", d.to_str().unwrap()], &[]));
        assert!(e.contains(words), "{name}: {e}");
        let out = dir("minari_meta", "contradictions-runs").join(name);
        let e = fails(&train(d, &out, &[]));
        assert!(e.contains(words), "{name}: {e}");
    }
    // A layout of its own: accepted, the id's maze named.
    let own = edited_antmaze("own-layout", |s, _| {
        s["kwargs"]["maze_map"] =
            serde_json::json!([[1, 1, 1, 1, 1, 1], [1, 0, 0, 0, 0, 1], [1, 1, 1, 1, 1, 1]])
    });
    let m = info(&own, &[]);
    assert_eq!(m["antmaze"]["maze"], "umaze", "{m}");
    assert_eq!(
        m["antmaze"]["map"],
        serde_json::json!(["######", "#....#", "######"])
    );
}

/// Metadata a hand or another tool wrote: a UTF-8 byte-order mark is
/// read past; Python's bare `NaN` / `-Infinity` and an id that is not a
/// string are one line each saying so.
#[test]
fn hand_written_metadata_gets_plain_answers() {
    let write = |name: &str, text: &dyn Fn(&str) -> String| {
        let d = copy_as(
            "test/antmaze-umaze-random-v0",
            &format!("hand-{name}"),
            "data",
        );
        let p = d.join("data/metadata.json");
        let t = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, text(&t)).unwrap();
        d
    };
    let bom = write("bom", &|t| format!("\u{feff}{t}"));
    assert_eq!(info(&bom, &[])["identity"]["env_id"], "AntMaze_UMaze-v4");
    for (name, key, word) in [
        ("nan", "ref_min_score", "NaN"),
        ("inf", "ref_max_score", "-Infinity"),
    ] {
        let d = write(name, &|t: &str| {
            let mut m: Value = serde_json::from_str(t).unwrap();
            m[key] = Value::from(0.5);
            serde_json::to_string_pretty(&m)
                .unwrap()
                .replace("0.5", word)
        });
        let e = fails(&dac(&["dataset", "info", d.to_str().unwrap()], &[]));
        let bare = word.trim_start_matches('-');
        assert!(
            e.contains(&format!("{bare} is not JSON")) && e.contains("line "),
            "{name}: {e}"
        );
    }
    let id7 = write("id7", &|t| {
        let mut m: Value = serde_json::from_str(t).unwrap();
        let mut s: Value = serde_json::from_str(m["env_spec"].as_str().unwrap()).unwrap();
        s["id"] = Value::from(7);
        m["env_spec"] = Value::String(s.to_string());
        m.to_string()
    });
    let e = fails(&dac(&["dataset", "info", id7.to_str().unwrap()], &[]));
    assert!(
        e.contains("env_spec's id is 7, not an environment id"),
        "{e}"
    );
}
