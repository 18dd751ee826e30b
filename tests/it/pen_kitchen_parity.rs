//! Parity of the pen and kitchen environments with their references
//! (tests/python/hand_reference.py): the gym flavour against
//! gymnasium-robotics 1.4.2's AdroitHandPen-v1 and FrankaKitchen-v1, the
//! d4rl flavour against D4RL's rules written over the mujoco 3.17 bindings.
//! Every case starts from the same state (the pen's target quaternion
//! given, the kitchen's observation noise handed over draw by draw) and
//! compares observation, reward, terminated, truncated, success, qpos and
//! qvel at every step within 1e-9.

use std::path::{Path, PathBuf};
use std::process::Command;

use dac::env::kitchen::{INIT_QPOS, Kitchen};
use dac::env::pen::{Pen, euler2quat};
use dac::env::{Env, Step};
use dac::task::manipulation::{
    KITCHEN_COMPLETE_TASKS, KITCHEN_MIXED_TASKS, KitchenSpec, KitchenTask, ManipFlavour, PenSpec,
};
use dac::tensor::Rng;
use serde_json::{Value, json};

const TOL: f64 = 1e-9;

fn python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python")
}

fn reference(input: &Value, dir: &Path) -> Value {
    let (inp, out) = (dir.join("in.json"), dir.join("out.json"));
    std::fs::write(&inp, serde_json::to_vec(input).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/hand_reference.py");
    let o = Command::new(python())
        .arg(&script)
        .arg(&inp)
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "lengths differ");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn flavour_name(f: ManipFlavour) -> &'static str {
    match f {
        ManipFlavour::D4rl => "d4rl",
        ManipFlavour::GymV1 => "gym",
    }
}

/// Actions: uniform in [-s, s], or saturated at +-1.
fn uniform(rng: &mut Rng, n: usize, dim: usize, s: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| (0..dim).map(|_| s * rng.uniform(-1.0, 1.0)).collect())
        .collect()
}

fn saturated(rng: &mut Rng, n: usize, dim: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            (0..dim)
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
}

/// Compares one step, and the state `(qpos, qvel)` after it, with the
/// reference's row.
fn same_step(st: &Step, qpos: &[f64], qvel: &[f64], r: &Value, at: &str) {
    assert_eq!(
        st.terminated,
        r["terminated"].as_bool().unwrap(),
        "{at}: terminated"
    );
    assert_eq!(
        st.truncated,
        r["truncated"].as_bool().unwrap(),
        "{at}: truncated"
    );
    assert_eq!(st.success, r["success"].as_bool().unwrap(), "{at}: success");
    let want = r["reward"].as_f64().unwrap();
    assert!(
        (st.reward - want).abs() <= TOL,
        "{at}: reward {} vs {want}",
        st.reward
    );
    let d = max_abs_diff(&st.obs, &floats(&r["obs"]));
    assert!(d <= TOL, "{at}: obs differs by {d}");
    assert!(max_abs_diff(qpos, &floats(&r["qpos"])) <= TOL, "{at}: qpos");
    assert!(max_abs_diff(qvel, &floats(&r["qvel"])) <= TOL, "{at}: qvel");
}

/// The model's actuator table in the reference's layout.
fn actuators(m: &mujoco_rs::prelude::MjModel) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let cr = m.actuator_ctrlrange().iter().flatten().copied().collect();
    let gain = m
        .actuator_gainprm()
        .iter()
        .flat_map(|g| g[..3].to_vec())
        .collect();
    let bias = m
        .actuator_biasprm()
        .iter()
        .flat_map(|b| b[..3].to_vec())
        .collect();
    (cr, gain, bias)
}

fn same_structure(m: &mujoco_rs::prelude::MjModel, want: &Value, what: &str) {
    let f = m.ffi();
    for (k, v) in [
        ("nq", f.nq),
        ("nv", f.nv),
        ("nu", f.nu),
        ("nmocap", f.nmocap),
        ("integrator", f.opt.integrator as i64),
        ("iterations", f.opt.iterations as i64),
        ("noslip_iterations", f.opt.noslip_iterations as i64),
    ] {
        assert_eq!(v, want[k].as_i64().unwrap(), "{what}: {k}");
    }
    assert_eq!(f.opt.timestep, want["timestep"].as_f64().unwrap(), "{what}");
    let flat = |k: &str| -> Vec<f64> {
        want[k]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(floats)
            .collect()
    };
    let (cr, gain, bias) = actuators(m);
    assert_eq!(cr, flat("actuator_ctrlrange"), "{what}: ctrlrange");
    // The references' run-time gain overrides equal what the XML compiles to.
    assert_eq!(gain, flat("actuator_gainprm"), "{what}: gainprm");
    assert_eq!(bias, flat("actuator_biasprm"), "{what}: biasprm");
}

struct PenCase {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    quat: [f64; 4],
    actions: Vec<Vec<f64>>,
}

fn pen_cases(env: &Pen, rng: &mut Rng, limit: usize) -> Vec<PenCase> {
    let random_quat =
        |rng: &mut Rng| euler2quat([rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 0.0]);
    let zero = vec![0.0; 30];
    // The pen's own orientation as the target: at rest in the palm it
    // matches (success) until the hand moves it.
    let object = env.model().body("Object").unwrap().id;
    let own = env.model().body_quat()[object];
    let small_qvel = |rng: &mut Rng| -> Vec<f64> { (0..30).map(|_| 0.05 * rng.normal()).collect() };
    vec![
        PenCase {
            qpos: zero.clone(),
            qvel: zero.clone(),
            quat: random_quat(rng),
            actions: uniform(rng, 250, 24, 1.0),
        },
        PenCase {
            qpos: zero.clone(),
            qvel: small_qvel(rng),
            quat: random_quat(rng),
            actions: saturated(rng, 250, 24),
        },
        PenCase {
            qpos: zero.clone(),
            qvel: zero.clone(),
            quat: own,
            actions: uniform(rng, 60, 24, 0.05),
        },
        PenCase {
            qpos: zero.clone(),
            qvel: zero.clone(),
            quat: random_quat(rng),
            actions: uniform(rng, 250, 24, 0.3),
        },
        PenCase {
            qpos: zero.clone(),
            qvel: small_qvel(rng),
            quat: random_quat(rng),
            actions: uniform(rng, 250, 24, 0.15),
        },
        PenCase {
            qpos: zero.clone(),
            qvel: zero.clone(),
            quat: random_quat(rng),
            actions: uniform(rng, 250, 24, 0.05),
        },
        // To the time limit: still actions, the pen stays in the palm.
        PenCase {
            qpos: zero.clone(),
            qvel: zero,
            quat: random_quat(rng),
            actions: vec![vec![0.0; 24]; limit + 5],
        },
    ]
}

fn pen_parity(flavour: ManipFlavour, seed: u64) {
    let what = format!("pen {}", flavour_name(flavour));
    let dir = crate::support::dir("pen_kitchen_parity", &what.replace(' ', "-"));
    let spec = PenSpec::new(flavour);
    let mut env = Pen::many(spec, 1).unwrap().pop().unwrap();
    let mut rng = Rng::new(seed);
    let cases = pen_cases(&env, &mut rng, spec.max_episode_steps);
    let input = json!({
        "task": "pen", "flavour": flavour_name(flavour),
        "max_episode_steps": spec.max_episode_steps,
        "cases": cases.iter().map(|c| json!({
            "qpos": c.qpos, "qvel": c.qvel, "target_quat": c.quat, "actions": c.actions,
        })).collect::<Vec<_>>(),
    });
    let want = reference(&input, &dir);
    same_structure(env.model(), &want["model"], &what);
    let eps = env.model().site("eps_ball").unwrap().id;
    assert_eq!(
        env.model().site_pos()[eps].to_vec(),
        floats(&want["model"]["eps_ball"]),
        "{what}: eps_ball"
    );
    let (mut steps, mut drops, mut successes, mut truncations) = (0, 0, 0, 0);
    for (k, (case, out)) in cases
        .iter()
        .zip(want["cases"].as_array().unwrap())
        .enumerate()
    {
        env.reset(k as u64);
        env.set_target_quat(case.quat).unwrap();
        let start = env.set_state(&case.qpos, &case.qvel).unwrap();
        let d = max_abs_diff(&start, &floats(&out["start_obs"]));
        assert!(d <= TOL, "{what}, case {k}: start obs differs by {d}");
        let rows = out["rows"].as_array().unwrap();
        let mut n = 0;
        for (t, (a, r)) in case.actions.iter().zip(rows).enumerate() {
            let st = env.step(a).unwrap();
            let at = format!("{what}, case {k}, step {t}");
            same_step(&st, env.qpos(), env.qvel(), r, &at);
            n += 1;
            successes += st.success as usize;
            // The pen's height is observation entry 26.
            drops += (st.obs[26] < 0.075) as usize;
            truncations += st.truncated as usize;
            if st.done() {
                break;
            }
        }
        assert_eq!(n, rows.len(), "{what}, case {k}: the same episode length");
        steps += n;
        if flavour == ManipFlavour::D4rl && rows.last().unwrap()["terminated"] == true {
            // Ended by the drop: the last step paid the penalty.
            assert!(rows.last().unwrap()["reward"].as_f64().unwrap() < -3.0);
        }
    }
    assert!(steps >= 500, "{what}: {steps} steps compared");
    assert!(successes > 0, "{what}: a success");
    assert!(drops > 0, "{what}: a drop");
    assert!(truncations > 0, "{what}: an episode to the time limit");
}

#[test]
fn pen_d4rl_flavour_matches_d4rls_rules_in_python() {
    pen_parity(ManipFlavour::D4rl, 1);
}

#[test]
fn pen_gym_flavour_matches_adroit_hand_pen_v1() {
    pen_parity(ManipFlavour::GymV1, 2);
}

struct KitchenCase {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    actions: Vec<Vec<f64>>,
}

fn kitchen_cases(tasks: &[KitchenTask], rng: &mut Rng) -> Vec<KitchenCase> {
    let init = INIT_QPOS.to_vec();
    let zero = vec![0.0; 29];
    let near = |done: &[KitchenTask], off: f64| -> Vec<f64> {
        let mut q = INIT_QPOS.to_vec();
        for t in done {
            for (i, g) in t.indices().zip(t.goal()) {
                q[i] = g + off;
            }
        }
        q
    };
    vec![
        // To the time limit with random actions.
        KitchenCase {
            qpos: init.clone(),
            qvel: zero.clone(),
            actions: uniform(rng, 290, 9, 1.0),
        },
        KitchenCase {
            qpos: init,
            qvel: zero.clone(),
            actions: saturated(rng, 120, 9),
        },
        // One task done at once (and removed), the others not.
        KitchenCase {
            qpos: near(&tasks[..1], 0.01),
            qvel: zero.clone(),
            actions: uniform(rng, 60, 9, 0.5),
        },
        // Two near their goals: done over the first steps.
        KitchenCase {
            qpos: near(&tasks[1..3], 0.05),
            qvel: zero.clone(),
            actions: uniform(rng, 40, 9, 0.2),
        },
        // All four: reward 4, success, the episode ends.
        KitchenCase {
            qpos: near(tasks, 0.0),
            qvel: zero,
            actions: uniform(rng, 10, 9, 0.2),
        },
    ]
}

fn kitchen_parity(flavour: ManipFlavour, tasks: &[KitchenTask], seed: u64) {
    let what = format!("kitchen {} {}", flavour_name(flavour), tasks[2].name());
    let dir = crate::support::dir("pen_kitchen_parity", &what.replace(' ', "-"));
    let spec = KitchenSpec::new(flavour, tasks);
    let mut env = Kitchen::many(spec.clone(), 1).unwrap().pop().unwrap();
    let mut rng = Rng::new(seed);
    let cases = kitchen_cases(tasks, &mut rng);
    // Our side first: the noise of every observation, the steps taken.
    /// A step with the state after it and the tasks left.
    type OurStep = (Step, Vec<f64>, Vec<f64>, Vec<KitchenTask>);
    struct Ours {
        reset_obs: Vec<f64>,
        start_obs: Vec<f64>,
        noise: Vec<Vec<f64>>,
        steps: Vec<OurStep>,
    }
    let ours: Vec<Ours> = cases
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let reset_obs = env.reset(100 + k as u64);
            let mut noise = vec![env.noise().to_vec()];
            let start_obs = env.set_state(&c.qpos, &c.qvel).unwrap();
            noise.push(env.noise().to_vec());
            let mut steps = Vec::new();
            for a in &c.actions {
                let st = env.step(a).unwrap();
                noise.push(env.noise().to_vec());
                let done = st.done();
                steps.push((
                    st,
                    env.qpos().to_vec(),
                    env.qvel().to_vec(),
                    env.remaining(),
                ));
                if done {
                    break;
                }
            }
            Ours {
                reset_obs,
                start_obs,
                noise,
                steps,
            }
        })
        .collect();
    let input = json!({
        "task": "kitchen", "flavour": flavour_name(flavour),
        "max_episode_steps": spec.max_episode_steps,
        "tasks": tasks.iter().map(|t| t.name()).collect::<Vec<_>>(),
        "cases": cases.iter().zip(&ours).map(|(c, o)| json!({
            "qpos": c.qpos, "qvel": c.qvel, "noise": o.noise,
            "actions": c.actions[..o.steps.len()].to_vec(),
        })).collect::<Vec<_>>(),
    });
    let want = reference(&input, &dir);
    same_structure(env.model(), &want["model"], &what);
    assert_eq!(
        floats(&want["model"]["init_qpos"]),
        INIT_QPOS.to_vec(),
        "{what}: init qpos"
    );
    let pedestal = &want["model"]["pedestal"];
    let collides = flavour == ManipFlavour::GymV1;
    assert_eq!(
        pedestal["contype"].as_i64().unwrap() != 0,
        collides,
        "{what}: pedestal"
    );
    assert_eq!(
        pedestal["conaffinity"].as_i64().unwrap() != 0,
        collides,
        "{what}: pedestal"
    );
    let (mut removed, mut successes, mut truncations, mut total) = (0, 0, 0, 0);
    for (k, (o, out)) in ours
        .iter()
        .zip(want["cases"].as_array().unwrap())
        .enumerate()
    {
        for (mine, theirs) in [(&o.reset_obs, "reset_obs"), (&o.start_obs, "start_obs")] {
            let d = max_abs_diff(mine, &floats(&out[theirs]));
            assert!(d <= TOL, "{what}, case {k}: {theirs} differs by {d}");
        }
        let rows = out["rows"].as_array().unwrap();
        assert_eq!(
            rows.len(),
            o.steps.len(),
            "{what}, case {k}: episode length"
        );
        for (t, ((st, qpos, qvel, remaining), r)) in o.steps.iter().zip(rows).enumerate() {
            let at = format!("{what}, case {k}, step {t}");
            same_step(st, qpos, qvel, r, &at);
            // Task counts: exact.
            assert_eq!(st.reward, r["reward"].as_f64().unwrap(), "{at}: reward");
            let mut mine: Vec<&str> = remaining.iter().map(|t| t.name()).collect();
            mine.sort();
            let theirs: Vec<&str> = r["remaining"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap())
                .collect();
            assert_eq!(mine, theirs, "{at}: remaining tasks");
            removed += r["completed"].as_array().unwrap().len();
            successes += st.success as usize;
            truncations += st.truncated as usize;
        }
        total += rows.len();
    }
    assert!(total >= 500, "{what}: {total} steps compared");
    assert!(removed >= 4, "{what}: tasks completed and removed");
    assert!(successes > 0, "{what}: all four done");
    assert!(truncations > 0, "{what}: an episode to the time limit");
}

#[test]
fn kitchen_d4rl_flavour_matches_d4rls_rules_in_python() {
    kitchen_parity(ManipFlavour::D4rl, &KITCHEN_COMPLETE_TASKS, 3);
    kitchen_parity(ManipFlavour::D4rl, &KITCHEN_MIXED_TASKS, 4);
}

#[test]
fn kitchen_gym_flavour_matches_franka_kitchen_v1() {
    kitchen_parity(ManipFlavour::GymV1, &KITCHEN_COMPLETE_TASKS, 5);
    kitchen_parity(ManipFlavour::GymV1, &KITCHEN_MIXED_TASKS, 6);
}

/// Mean and standard deviation of each column.
fn moments(rows: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = rows.len() as f64;
    (0..rows[0].len())
        .map(|j| {
            let m = rows.iter().map(|r| r[j]).sum::<f64>() / n;
            let v = rows.iter().map(|r| (r[j] - m).powi(2)).sum::<f64>() / n;
            (m, v.sqrt())
        })
        .collect()
}

#[test]
fn reset_statistics_match_the_real_environments() {
    let dir = crate::support::dir("pen_kitchen_parity", "reset-statistics");
    let n = 1500;
    // Pen: the target orientation g (observation 36..39) has the same
    // distribution as AdroitHandPen-v1's; every target quaternion has
    // zero yaw as euler2quat(U, U, 0) gives.
    let want = reference(&json!({"task": "pen", "reset_statistics": n}), &dir);
    let theirs: Vec<Vec<f64>> = want["desired_orien"]
        .as_array()
        .unwrap()
        .iter()
        .map(floats)
        .collect();
    let mut env = Pen::many(PenSpec::new(ManipFlavour::GymV1), 1)
        .unwrap()
        .pop()
        .unwrap();
    let ours: Vec<Vec<f64>> = (0..n as u64)
        .map(|s| env.reset(s)[36..39].to_vec())
        .collect();
    for (j, ((m1, s1), (m2, s2))) in moments(&ours).into_iter().zip(moments(&theirs)).enumerate() {
        // Five standard errors of the difference of two means.
        let se = ((s1 * s1 + s2 * s2) / n as f64).sqrt();
        assert!(
            (m1 - m2).abs() < 5.0 * se,
            "pen g[{j}]: mean {m1} vs {m2} (se {se})"
        );
        assert!(
            (s1 - s2).abs() < 0.1 * s2.max(1e-3),
            "pen g[{j}]: std {s1} vs {s2}"
        );
    }
    for g in ours.iter().chain(&theirs) {
        let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-9, "|g| = {len}");
    }
    // Kitchen: every reset is the fixed state, velocities zero.
    let want = reference(
        &json!({"task": "kitchen", "reset_statistics": 3,
                "tasks": KITCHEN_COMPLETE_TASKS.map(|t| t.name())}),
        &dir,
    );
    let mut k = Kitchen::many(
        KitchenSpec::new(ManipFlavour::GymV1, &KITCHEN_COMPLETE_TASKS),
        1,
    )
    .unwrap()
    .pop()
    .unwrap();
    for s in 0..3 {
        k.reset(s);
        assert_eq!(
            k.qpos(),
            &floats(&want["qpos"][s as usize])[..],
            "kitchen qpos, seed {s}"
        );
        assert_eq!(
            k.qvel(),
            &floats(&want["qvel"][s as usize])[..],
            "kitchen qvel, seed {s}"
        );
    }
}
