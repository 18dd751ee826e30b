//! AntMaze (`dac::env::antmaze`) against its references
//! (tests/python/antmaze_reference.py): the gym flavour against
//! gymnasium-robotics 1.4.2's `AntMaze_{UMaze,Medium,Large}-v4`, the D4RL
//! flavour against D4RL's rules written in Python over the mujoco 3.17.0
//! bindings. Both sides start each case from the same qpos, qvel and goal
//! and apply the same actions (seeded uniform, saturated, a start at the
//! goal, a push against a wall, one episode to the time limit): every
//! observation, goal, reward, flag, qpos and qvel agrees to 1e-9. Also: the
//! compiled models' structure, reset statistics, and the frame map between
//! the flavours.

use std::path::{Path, PathBuf};
use std::process::Command;

use dac::env::Env;
use dac::env::antmaze::AntMaze;
use dac::task::{AntMazeSpec, Flavour, Maze};
use dac::tensor::Rng;
use serde_json::{Value, json};

const TOL: f64 = 1e-9;

fn python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        py.is_file(),
        "{} is missing: run `bash scripts/setup.sh --tests` to create the test venv",
        py.display()
    );
    py
}

fn assets() -> PathBuf {
    dac::env::mujoco_assets_dir()
}

/// One parity case: a start and the actions.
struct Case {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    goal: [f64; 2],
    actions: Vec<Vec<f64>>,
}

fn gym(continuing: bool, reset_target: bool) -> Flavour {
    Flavour::GymV4 {
        continuing,
        reset_target,
    }
}

/// The cases of one maze in one flavour.
fn cases(spec: &AntMazeSpec, env: &AntMaze, rng: &mut Rng) -> Vec<Case> {
    let q0 = env.init_qpos().to_vec();
    let maze = spec.maze;
    // D4RL's start and goal cells, or on a map of its own its first start
    // cell and last goal cell.
    let (goal_cell, start_cell) = if spec.custom_map() {
        (
            *spec.gym_goal_cells().last().unwrap(),
            spec.gym_reset_cells()[0],
        )
    } else {
        (maze.goal_cell(), maze.start_cell())
    };
    let goal_centre = spec.cell_centre(goal_cell);
    let start_centre = spec.cell_centre(start_cell);
    let goal = [goal_centre[0] + 0.7, goal_centre[1] + 0.3];
    let at = |xy: [f64; 2]| {
        let mut q = q0.clone();
        q[0] = xy[0];
        q[1] = xy[1];
        q
    };
    let uniform = |rng: &mut Rng, n: usize, s: f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| (0..8).map(|_| s * rng.uniform(-1.0, 1.0)).collect())
            .collect()
    };
    let saturated = |rng: &mut Rng, n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| {
                (0..8)
                    .map(|_| {
                        if rng.uniform(0.0, 1.0) < 0.5 {
                            -1.0
                        } else {
                            1.0
                        }
                    })
                    .collect()
            })
            .collect()
    };
    let small_qvel = |rng: &mut Rng| -> Vec<f64> { (0..14).map(|_| 0.1 * rng.normal()).collect() };
    // A wall next to the start: the cell left of it (column 0 is wall).
    let wall = spec.cell_centre((start_cell.0, 0));
    let by_wall = [
        0.45 * wall[0] + 0.55 * start_centre[0],
        0.45 * wall[1] + 0.55 * start_centre[1],
    ];
    vec![
        Case {
            qpos: at(start_centre),
            qvel: small_qvel(rng),
            goal,
            actions: uniform(rng, 300, 1.0),
        },
        Case {
            qpos: at(start_centre),
            qvel: vec![0.0; 14],
            goal,
            actions: saturated(rng, 300),
        },
        // At the goal: success at once, and the episodic flavours end.
        Case {
            qpos: at([goal[0] + 0.2, goal[1] - 0.1]),
            qvel: vec![0.0; 14],
            goal,
            actions: uniform(rng, 100, 1.0),
        },
        // Just outside the radius, drifting: success may come later.
        Case {
            qpos: at([goal[0] + 0.6, goal[1]]),
            qvel: small_qvel(rng),
            goal,
            actions: saturated(rng, 200),
        },
        Case {
            qpos: at(by_wall),
            qvel: small_qvel(rng),
            goal,
            actions: saturated(rng, 300),
        },
        // To the time limit, far from the goal.
        Case {
            qpos: at(start_centre),
            qvel: vec![0.0; 14],
            goal,
            actions: uniform(rng, spec.max_episode_steps, 0.3),
        },
    ]
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// gymnasium-robotics' `gym.make` arguments for `spec`: the layout's id
/// and the spec's own map (as Minari writes `maze_map`), flags, reward and
/// time limit, so the reference is built from exactly what the spec holds.
pub fn gym_make_args(spec: &AntMazeSpec) -> Value {
    let (continuing, reset_target) = match spec.flavour {
        Flavour::GymV4 {
            continuing,
            reset_target,
        } => (continuing, reset_target),
        _ => (true, false),
    };
    let id = match spec.maze {
        Maze::Umaze => "AntMaze_UMaze-v4",
        Maze::Medium => "AntMaze_Medium-v4",
        Maze::Large => "AntMaze_Large-v4",
    };
    json!({
        "id": id,
        "max_episode_steps": spec.max_episode_steps,
        "kwargs": {
            "maze_map": maze_map_json(&spec.map),
            "continuing_task": continuing,
            "reset_target": reset_target,
            "reward_type": match spec.reward {
                dac::task::RewardType::Sparse => "sparse",
                dac::task::RewardType::Dense => "dense",
            },
        },
    })
}

/// A map as Minari's `maze_map`: 1, 0, "r", "g", "c".
pub fn maze_map_json(map: &dac::task::MazeMap) -> Value {
    Value::Array(
        map.rows()
            .iter()
            .map(|r| {
                Value::Array(
                    r.chars()
                        .map(|c| match c {
                            '#' => json!(1),
                            '.' => json!(0),
                            'R' => json!("r"),
                            'G' => json!("g"),
                            _ => json!("c"),
                        })
                        .collect(),
                )
            })
            .collect(),
    )
}

/// Runs the reference on `cases`; returns its JSON.
fn reference(spec: &AntMazeSpec, cases: &[Case], dir: &Path) -> Value {
    let flavour = if spec.flavour.is_d4rl() {
        "d4rl"
    } else {
        "gym"
    };
    let input = json!({
        "flavour": flavour,
        "maze": spec.maze.name(),
        "make": gym_make_args(spec),
        "cases": cases.iter().map(|c| json!({
            "qpos": c.qpos, "qvel": c.qvel, "goal": c.goal, "actions": c.actions,
        })).collect::<Vec<_>>(),
    });
    let (inp, out) = (dir.join("in.json"), dir.join("out.json"));
    std::fs::write(&inp, serde_json::to_vec(&input).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/antmaze_reference.py");
    let o = Command::new(python())
        .arg(&script)
        .arg(&inp)
        .arg(&out)
        .env("DAC_MUJOCO_ASSETS", assets())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

/// Compares the model structure with the reference's.
fn same_structure(env: &AntMaze, want: &Value, what: &str) {
    let m = env.model();
    let f = m.ffi();
    assert_eq!(f.nq, want["nq"].as_i64().unwrap(), "{what}: nq");
    assert_eq!(f.nv, want["nv"].as_i64().unwrap(), "{what}: nv");
    assert_eq!(f.nu, want["nu"].as_i64().unwrap(), "{what}: nu");
    assert_eq!(f.ngeom, want["ngeom"].as_i64().unwrap(), "{what}: ngeom");
    assert_eq!(f.opt.timestep, want["timestep"].as_f64().unwrap(), "{what}");
    assert_eq!(
        f.opt.integrator as i64,
        want["integrator"].as_i64().unwrap(),
        "{what}: integrator"
    );
    let gear: Vec<f64> = m.actuator_gear().iter().map(|g| g[0]).collect();
    assert_eq!(gear, floats(&want["gear"]), "{what}: gear");
    let cr: Vec<f64> = m.actuator_ctrlrange().iter().flatten().copied().collect();
    let want_cr: Vec<f64> = want["ctrlrange"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(floats)
        .collect();
    assert_eq!(cr, want_cr, "{what}: ctrlrange");
    let blocks = want["blocks"].as_array().unwrap();
    assert_eq!(blocks.len(), env.spec().map.walls().len(), "{what}: blocks");
    for b in blocks {
        let name = b["name"].as_str().unwrap();
        let id = m
            .geom(name)
            .unwrap_or_else(|| panic!("{what}: no {name}"))
            .id;
        assert_eq!(
            m.geom_pos()[id].to_vec(),
            floats(&b["pos"]),
            "{what}: {name}"
        );
        assert_eq!(
            m.geom_size()[id].to_vec(),
            floats(&b["size"]),
            "{what}: {name}"
        );
    }
}

fn parity(spec: AntMazeSpec, seed: u64) {
    let what = format!("{} {}", spec.maze, spec.flavour);
    let what = if spec.custom_map() {
        format!("{what} custom-{seed}")
    } else {
        what
    };
    let dir = crate::support::dir("antmaze_parity", &what.replace(' ', "-"));
    let mut env = AntMaze::many(spec.clone(), 0, 1).unwrap().pop().unwrap();
    let mut rng = Rng::new(seed);
    let cs = cases(&spec, &env, &mut rng);
    let want = reference(&spec, &cs, &dir);
    same_structure(&env, &want["model"], &what);
    if !spec.flavour.is_d4rl() {
        // The goal and start cells, in gymnasium-robotics' order.
        let centres = |cells: Vec<(usize, usize)>| -> Vec<Vec<f64>> {
            cells
                .into_iter()
                .map(|c| spec.cell_centre(c).to_vec())
                .collect()
        };
        let theirs = |k: &str| -> Vec<Vec<f64>> {
            want["model"][k]
                .as_array()
                .unwrap()
                .iter()
                .map(floats)
                .collect()
        };
        assert_eq!(
            centres(spec.gym_goal_cells()),
            theirs("goal_cells"),
            "{what}: goal cells"
        );
        assert_eq!(
            centres(spec.gym_reset_cells()),
            theirs("reset_cells"),
            "{what}: start cells"
        );
    }
    let radius = spec.flavour.goal_radius();
    let mut successes = 0;
    let mut terminations = 0;
    let mut truncations = 0;
    for (k, (case, rows)) in cs.iter().zip(want["cases"].as_array().unwrap()).enumerate() {
        env.reset(k as u64);
        env.set_goal(case.goal);
        env.set_state(&case.qpos, &case.qvel).unwrap();
        let rows = rows.as_array().unwrap();
        let mut n = 0;
        for (t, (a, r)) in case.actions.iter().zip(rows).enumerate() {
            let before = env.goal();
            let st = env.step(a).unwrap();
            let at = format!("{what}, case {k}, step {t}");
            assert_eq!(st.terminated, r["terminated"].as_bool().unwrap(), "{at}");
            assert_eq!(st.truncated, r["truncated"].as_bool().unwrap(), "{at}");
            assert_eq!(st.success, r["success"].as_bool().unwrap(), "{at}");
            // Exact for the sparse reward; the dense one's exp may differ
            // in the last bit between libm and numpy.
            assert!(
                (st.reward - r["reward"].as_f64().unwrap()).abs() <= TOL,
                "{at}: reward {} vs {}",
                st.reward,
                r["reward"]
            );
            assert!(
                max_abs_diff(&st.obs, &floats(&r["obs"])) <= TOL,
                "{at}: obs"
            );
            assert!(
                max_abs_diff(env.qpos(), &floats(&r["qpos"])) <= TOL,
                "{at}: qpos"
            );
            assert!(
                max_abs_diff(env.qvel(), &floats(&r["qvel"])) <= TOL,
                "{at}: qvel"
            );
            assert!(
                max_abs_diff(&env.xy(), &floats(&r["achieved_goal"])) <= TOL,
                "{at}: achieved goal"
            );
            successes += st.success as usize;
            terminations += st.terminated as usize;
            truncations += st.truncated as usize;
            n += 1;
            let redrawn = env.goal() != before;
            if redrawn {
                // reset_target: both sides redraw the reached goal (from
                // different generators); ours is a valid new goal.
                assert_ne!(floats(&r["desired_goal"]), before.to_vec(), "{at}");
                let g = env.goal();
                let xy = env.xy();
                assert!(((g[0] - xy[0]).powi(2) + (g[1] - xy[1]).powi(2)).sqrt() > radius);
                break;
            }
            assert!(
                max_abs_diff(&env.goal(), &floats(&r["desired_goal"])) <= TOL,
                "{at}: goal"
            );
            if st.done() {
                break;
            }
        }
        if env.goal() == case.goal {
            assert_eq!(n, rows.len(), "{what}, case {k}: same episode length");
        }
    }
    assert!(successes > 0, "{what}: the goal case succeeds");
    assert!(truncations > 0, "{what}: an episode reaches the time limit");
    let episodic = !matches!(
        spec.flavour,
        Flavour::GymV4 {
            continuing: true,
            ..
        } | Flavour::GymV4DiverseGr
    );
    assert_eq!(terminations > 0, episodic, "{what}: terminations");
}

#[test]
fn d4rl_flavour_matches_d4rls_rules_in_python() {
    for (k, maze) in Maze::ALL.into_iter().enumerate() {
        parity(AntMazeSpec::new(maze, Flavour::D4rlV0), k as u64);
    }
}

#[test]
fn gym_flavour_matches_gymnasium_robotics_antmaze_v4() {
    for (k, maze) in Maze::ALL.into_iter().enumerate() {
        for flavour in [gym(true, false), gym(false, false), gym(true, true)] {
            parity(AntMazeSpec::new(maze, flavour), 10 + k as u64);
        }
        if maze != Maze::Umaze {
            parity(
                AntMazeSpec::new(maze, Flavour::GymV4DiverseGr),
                20 + k as u64,
            );
        }
    }
}

/// The Diverse_GR mazes draw goals and starts from their marked cells
/// only, every one of them; the plain gym maze from every free cell.
#[test]
fn diverse_gr_resets_use_the_marked_cells() {
    for maze in [Maze::Medium, Maze::Large] {
        let spec = AntMazeSpec::new(maze, Flavour::GymV4DiverseGr);
        let marked: Vec<[f64; 2]> = maze
            .diverse_gr_cells()
            .unwrap()
            .iter()
            .map(|&c| spec.cell_centre(c))
            .collect();
        let mut env = AntMaze::many(spec, 0, 1).unwrap().pop().unwrap();
        let which = |p: [f64; 2]| {
            marked
                .iter()
                .position(|c| (p[0] - c[0]).abs() <= 1.0 && (p[1] - c[1]).abs() <= 1.0)
        };
        let (mut goals, mut starts) = (vec![0usize; marked.len()], vec![0usize; marked.len()]);
        for s in 0..4000u64 {
            let obs = env.reset(s);
            goals[which(env.goal()).expect("goal in a marked cell")] += 1;
            starts[which([obs[0], obs[1]]).expect("start in a marked cell")] += 1;
        }
        assert!(
            goals.iter().all(|&n| n > 0) && starts.iter().all(|&n| n > 0),
            "{maze}"
        );
    }
    assert!(AntMaze::many(AntMazeSpec::new(Maze::Umaze, Flavour::GymV4DiverseGr), 0, 1).is_err());
}

#[test]
fn d4rl_models_have_the_known_geometry() {
    for (maze, blocks, ngeom) in [
        (Maze::Umaze, 18, 32),
        (Maze::Medium, 38, 52),
        (Maze::Large, 62, 76),
    ] {
        assert_eq!(maze.walls().len(), blocks);
        let env = AntMaze::many(AntMazeSpec::new(maze, Flavour::D4rlV2), 0, 1)
            .unwrap()
            .pop()
            .unwrap();
        let f = env.model().ffi();
        assert_eq!((f.nq, f.nv, f.nu, f.ngeom), (15, 14, 8, ngeom), "{maze}");
        assert_eq!(f.opt.timestep, 0.02);
        assert_eq!(env.init_qpos()[..3], [0.0, 0.0, 0.75]);
    }
}

/// Every wall's centre maps between the frames by a y mirror and a shift:
/// gym = (x + 4 sj + 2 - 2 cols, 2 rows - 2 - (y + 4 si)).
#[test]
fn the_two_frames_map_onto_each_other() {
    for maze in Maze::ALL {
        let d = AntMaze::many(AntMazeSpec::new(maze, Flavour::D4rlV0), 0, 1)
            .unwrap()
            .pop()
            .unwrap();
        let g = AntMaze::many(AntMazeSpec::new(maze, gym(true, false)), 0, 1)
            .unwrap()
            .pop()
            .unwrap();
        let (rows, cols) = maze.shape();
        let (si, sj) = maze.start_cell();
        for (i, j) in maze.walls() {
            let name = format!("block_{i}_{j}");
            let pd = d.model().geom_pos()[d.model().geom(&name).unwrap().id];
            let pg = g.model().geom_pos()[g.model().geom(&name).unwrap().id];
            let x = pd[0] + 4.0 * sj as f64 + 2.0 - 2.0 * cols as f64;
            let y = 2.0 * rows as f64 - 2.0 - (pd[1] + 4.0 * si as f64);
            assert_eq!([x, y, pd[2]], pg, "{maze} {name}");
        }
    }
}

#[test]
fn reset_statistics_follow_the_start_and_goal_boxes() {
    // D4RL: goal in the goal box (one-sided noise), start at the origin
    // within 0.1; v0's goal fixed per environment, v2's per reset.
    for (maze, lo) in [
        (Maze::Umaze, [0.0, 8.0]),
        (Maze::Medium, [20.0, 20.0]),
        (Maze::Large, [32.0, 24.0]),
    ] {
        for flavour in [Flavour::D4rlV0, Flavour::D4rlV2] {
            let mut env = AntMaze::many(AntMazeSpec::new(maze, flavour), 5, 1)
                .unwrap()
                .pop()
                .unwrap();
            let mut goals = Vec::new();
            let (mut gmin, mut gmax) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for s in 0..10_000u64 {
                let obs = env.reset(s);
                assert!(obs[0].abs() <= 0.1 && obs[1].abs() <= 0.1);
                assert!((obs[2] - 0.75).abs() <= 0.1);
                let g = env.goal();
                for a in 0..2 {
                    assert!(
                        g[a] >= lo[a] && g[a] <= lo[a] + 1.5,
                        "{maze} {flavour} {g:?}"
                    );
                    gmin[a] = gmin[a].min(g[a]);
                    gmax[a] = gmax[a].max(g[a]);
                }
                goals.push(g);
            }
            if flavour == Flavour::D4rlV0 {
                assert!(goals.iter().all(|g| *g == goals[0]), "v0: one goal");
            } else {
                for a in 0..2 {
                    assert!(
                        gmin[a] < lo[a] + 0.2 && gmax[a] > lo[a] + 1.3,
                        "{maze} v2 spread"
                    );
                }
            }
        }
        // Gym: goal within 1 of a free cell's centre, start within 1 of a
        // free cell's centre more than 2 from the goal, qvel 0.
        let spec = AntMazeSpec::new(maze, gym(true, false));
        let mut env = AntMaze::many(spec.clone(), 5, 1).unwrap().pop().unwrap();
        let centres: Vec<[f64; 2]> = maze
            .free_cells()
            .into_iter()
            .map(|c| spec.cell_centre(c))
            .collect();
        let near = |p: [f64; 2]| {
            centres
                .iter()
                .filter(|c| (p[0] - c[0]).abs() <= 1.0 && (p[1] - c[1]).abs() <= 1.0)
                .count()
        };
        let mut goal_cells = std::collections::HashSet::new();
        for s in 0..10_000u64 {
            let obs = env.reset(s);
            let g = env.goal();
            assert_eq!(near(g), 1, "{maze}: goal {g:?}");
            assert_eq!(near([obs[0], obs[1]]), 1, "{maze}: start");
            assert!(obs[15..].iter().all(|&v| v == 0.0));
            assert_eq!(obs[2..15], env.init_qpos()[2..15]);
            goal_cells.insert(
                centres
                    .iter()
                    .position(|c| (g[0] - c[0]).abs() <= 1.0 && (g[1] - c[1]).abs() <= 1.0)
                    .unwrap(),
            );
        }
        assert_eq!(
            goal_cells.len(),
            centres.len(),
            "{maze}: every free cell is a goal cell"
        );
    }
}

/// A Minari `env_spec` as JSON, read the way `dac` reads metadata.
fn spec_from_metadata(id: &str, kwargs: Value, max_episode_steps: Option<usize>) -> AntMazeSpec {
    let v = json!({"id": id, "kwargs": kwargs, "max_episode_steps": max_episode_steps});
    // Minari stores the EnvSpec as a JSON string.
    let g = dac::task::GymSpec::from_value(&Value::String(v.to_string()), "test").unwrap();
    match g.sim("test").unwrap() {
        dac::task::SimSpec::AntMaze(a) => a,
        other => panic!("not antmaze: {other:?}"),
    }
}

/// Mazes built from metadata: Minari's evaluation maps (one start, one
/// goal cell), a map of its own with walls, start, goal and combined
/// cells, episodic with the dense reward and its own time limit, and
/// reset_target with a single goal cell (never redrawn): each against
/// gymnasium-robotics made from the same arguments.
#[test]
fn metadata_built_mazes_match_gymnasium_robotics() {
    let medium_eval = json!([
        [1, 1, 1, 1, 1, 1, 1, 1],
        [1, "r", 0, 1, 1, 0, 0, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 1, 0, 0, 0, 1, 1, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 0, 0, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, "g", 1],
        [1, 1, 1, 1, 1, 1, 1, 1]
    ]);
    let spec = spec_from_metadata(
        "AntMaze_Medium-v4",
        json!({"maze_map": medium_eval, "continuing_task": true, "reset_target": false}),
        Some(1000),
    );
    assert!(spec.custom_map());
    assert_eq!(spec.gym_goal_cells(), vec![(6, 6)]);
    assert_eq!(spec.gym_reset_cells(), vec![(1, 1)]);
    parity(spec, 31);

    let own = json!([
        [1, 1, 1, 1, 1, 1, 1],
        [1, "r", 0, 1, "c", 0, 1],
        [1, 0, 0, 1, 0, 1, 1],
        [1, 0, 0, 0, 0, "g", 1],
        [1, 1, 1, 1, 1, 1, 1]
    ]);
    let spec = spec_from_metadata(
        "AntMaze_UMaze-v4",
        json!({"maze_map": own, "continuing_task": false, "reward_type": "dense"}),
        Some(300),
    );
    assert_eq!(spec.max_episode_steps, 300);
    assert_eq!(spec.map.shape(), (5, 7));
    assert_eq!(spec.gym_goal_cells(), vec![(3, 5), (1, 4)]);
    assert_eq!(spec.gym_reset_cells(), vec![(1, 1), (1, 4)]);
    parity(spec, 32);

    let single = json!([
        [1, 1, 1, 1, 1],
        [1, "r", 0, 0, 1],
        [1, 1, 1, 0, 1],
        [1, "g", 0, 0, 1],
        [1, 1, 1, 1, 1]
    ]);
    let spec = spec_from_metadata(
        "AntMaze_UMaze-v4",
        json!({"maze_map": single, "continuing_task": true, "reset_target": true}),
        None,
    );
    assert_eq!(spec.max_episode_steps, 700);
    parity(spec, 33);
}

/// Resets of a metadata-built maze against gymnasium-robotics': the same
/// joint positions and zero velocities, the goal and the start in the same
/// (single) cells.
#[test]
fn fixed_cell_resets_match_gymnasium_robotics() {
    let map = json!([
        [1, 1, 1, 1, 1, 1, 1, 1],
        [1, "r", 0, 1, 1, 0, 0, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 1, 0, 0, 0, 1, 1, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 0, 0, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, "g", 1],
        [1, 1, 1, 1, 1, 1, 1, 1]
    ]);
    let spec = spec_from_metadata(
        "AntMaze_Medium-v4",
        json!({"maze_map": map, "continuing_task": true}),
        Some(1000),
    );
    let dir = crate::support::dir("antmaze_parity", "fixed-resets");
    let input = json!({"flavour": "gym", "maze": "medium", "make": gym_make_args(&spec),
                       "cases": [], "resets": 50});
    let (inp, out) = (dir.join("in.json"), dir.join("out.json"));
    std::fs::write(&inp, serde_json::to_vec(&input).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/antmaze_reference.py");
    let o = Command::new(python())
        .arg(&script)
        .arg(&inp)
        .arg(&out)
        .env("DAC_MUJOCO_ASSETS", assets())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let mut env = AntMaze::many(spec.clone(), 0, 1).unwrap().pop().unwrap();
    let (g, r) = (spec.cell_centre((6, 6)), spec.cell_centre((1, 1)));
    let inside = |p: &[f64], c: [f64; 2]| (p[0] - c[0]).abs() <= 1.0 && (p[1] - c[1]).abs() <= 1.0;
    for (s, theirs) in want["resets"].as_array().unwrap().iter().enumerate() {
        let obs = env.reset(s as u64);
        let (tobs, tgoal) = (floats(&theirs["obs"]), floats(&theirs["goal"]));
        assert_eq!(obs[2..], tobs[2..], "reset {s}: joints and velocities");
        assert!(inside(&obs, r) && inside(&tobs, r), "reset {s}: start cell");
        assert!(
            inside(&env.goal(), g) && inside(&tgoal, g),
            "reset {s}: goal cell"
        );
    }
}
