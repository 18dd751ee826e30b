//! `dac dataset info` end to end: the summary (text and `--json`) on
//! hand-made D4RL and Minari files, and one-line errors naming the file
//! with a non-zero exit on every bad input of the issue: missing, not
//! HDF5, truncated, missing key, row counts that differ, NaN or infinite
//! values, sizes that do not fit `--env`, empty data (no rows, or no
//! transitions), actions far outside [-1, 1].

use std::path::PathBuf;
use std::process::Command;

use dac::data::{self, Extras, RawDataset};

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("data_cli");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Hopper-sized data: 3 episodes of 4 steps, the first terminal, the second
/// cut by a timeout; rewards equal the step index within the episode.
fn hopper_like() -> RawDataset {
    let (od, ad) = (11, 3);
    let mut raw = RawDataset {
        obs_dim: od,
        act_dim: ad,
        ..Default::default()
    };
    for e in 0..3 {
        for s in 0..4 {
            raw.observations
                .extend((0..od).map(|j| (100 * e + 10 * s + j) as f32));
            raw.actions.extend([0.5, -1.0, 1.0]);
            raw.rewards.push(s as f32 + e as f32);
            raw.terminals.push(e == 0 && s == 3);
            raw.timeouts.push(e == 1 && s == 3);
        }
    }
    raw.len = 12;
    raw
}

fn write(name: &str, raw: &RawDataset) -> PathBuf {
    let p = tmp(name);
    data::d4rl::write(&p, raw, &Extras::default()).unwrap();
    p
}

/// Runs `dac dataset info ARGS`. (Tests run in parallel threads, and a
/// child spawned while another test has a file open for writing inherits
/// that descriptor and its HDF5 lock; `dac` reads without taking a lock,
/// so such a lock does not stop it.)
fn dac_info(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["dataset", "info"])
        .args(args)
        .output()
        .unwrap()
}

/// Runs `dac dataset info ARGS`, returning (success, stdout, stderr).
fn info(args: &[&str]) -> (bool, String, String) {
    let out = dac_info(args);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts a failure (exit status 1) with one line on stderr holding every
/// `needle`, and nothing on stdout.
fn assert_fails(args: &[&str], needles: &[&str]) {
    let out = dac_info(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail: {err}");
    assert!(out.stdout.is_empty(), "stdout not empty on error");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "expected one line, got:\n{err}"
    );
    assert!(
        !err.contains("HDF5-DIAG") && !err.contains("panicked"),
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
}

/// Runs `dac dataset info ARGS --json` on a good file; the parsed object.
fn info_json(args: &[&str]) -> serde_json::Map<String, serde_json::Value> {
    let mut all = args.to_vec();
    all.push("--json");
    let (ok, out, err) = info(&all);
    assert!(ok, "{err}");
    assert_eq!(out.trim_end().lines().count(), 1, "one JSON line:\n{out}");
    match serde_json::from_str(&out).unwrap() {
        serde_json::Value::Object(m) => m,
        v => panic!("not an object: {v}"),
    }
}

fn keys(m: &serde_json::Map<String, serde_json::Value>) -> Vec<&str> {
    let mut k: Vec<&str> = m.keys().map(|s| s.as_str()).collect();
    k.sort();
    k
}

fn assert_stats(v: &serde_json::Value, want: [f64; 3]) {
    let m = v
        .as_object()
        .unwrap_or_else(|| panic!("not an object: {v}"));
    assert_eq!(keys(m), ["max", "mean", "min"]);
    for (k, w) in ["min", "mean", "max"].into_iter().zip(want) {
        let g = m[k].as_f64().unwrap();
        assert!((g - w).abs() < 1e-9 * (1.0 + w.abs()), "{k}: {g} vs {w}");
    }
}

/// hopper's D4RL score by the spec's formula, with the spec's references.
fn hopper_score(r: f64) -> f64 {
    100.0 * (r - -20.272305) / (3234.3 - -20.272305)
}

const SUMMARY_KEYS: [&str; 10] = [
    "act_dim",
    "episodes",
    "format",
    "identity",
    "obs_dim",
    "return",
    "rows",
    "terminals",
    "timeouts",
    "transitions",
];

#[test]
fn info_json_has_exactly_the_fields() {
    let p = write("hopper-medium-v2.hdf5", &hopper_like());
    let f = p.to_str().unwrap();
    // Episodes ending in a flag: episode 0 (terminal, return 0+1+2+3 = 6)
    // and episode 1 (timeout, 1+2+3+4 = 10); episode 2 is unfinished.
    // View: 12 rows - 1 timeout - the last row = 10 transitions.
    let m = info_json(&[f]);
    assert_eq!(keys(&m), SUMMARY_KEYS);
    assert_eq!(m["format"], "d4rl");
    for (k, v) in [
        ("rows", 12),
        ("transitions", 10),
        ("episodes", 2),
        ("obs_dim", 11),
        ("act_dim", 3),
        ("terminals", 1),
        ("timeouts", 1),
    ] {
        assert_eq!(m[k].as_u64(), Some(v), "{k}");
    }
    assert_stats(&m["return"], [6.0, 8.0, 10.0]);

    // --env adds the normalised score, and only that.
    let m = info_json(&[f, "--env", "hopper"]);
    let mut want: Vec<&str> = SUMMARY_KEYS.to_vec();
    want.push("normalized_score");
    want.sort();
    assert_eq!(keys(&m), want);
    assert_stats(&m["return"], [6.0, 8.0, 10.0]);
    assert_stats(
        &m["normalized_score"],
        [hopper_score(6.0), hopper_score(8.0), hopper_score(10.0)],
    );
    assert!((hopper_score(8.0) - 0.86870).abs() < 1e-4);
}

#[test]
fn info_text_has_the_fields_and_more() {
    let p = write("hopper-medium-expert-v2.hdf5", &hopper_like());
    let (ok, out, err) = info(&[p.to_str().unwrap(), "--env", "hopper"]);
    assert!(ok, "{err}");
    for line in [
        "format        d4rl",
        "rows          12",
        "transitions   10",
        "episodes      2",
        "obs_dim       11",
        "act_dim       3",
        "terminals     1",
        "timeouts      1",
        "return        min 6.000, mean 8.000, max 10.000",
        &format!(
            "normalized_score min {:.1}, mean {:.1}, max {:.1} (D4RL's hopper reference returns)",
            hopper_score(6.0),
            hopper_score(8.0),
            hopper_score(10.0)
        ),
        "task          hopper (--env): sizes match",
        "  terminals: bool [12]",
    ] {
        assert!(
            out.lines().any(|l| l == line),
            "no line {line:?} in:\n{out}"
        );
    }
    // The view's trajectories: 0+1+2+3 = 6; 1+2+3 = 6 (timeout row dropped);
    // the third episode loses its last row: 2+3+4 = 9. iql: 1000 / (9 - 6).
    assert!(
        out.contains("trajectory returns min 6.000, mean 7.000, max 9.000"),
        "{out}"
    );
    assert!(
        out.contains("shaped        min 0.0000, max 1333.3334 (iql_locomotion)"),
        "{out}"
    );
    let (ok, out, _) = info(&[p.to_str().unwrap(), "--reward-shaping", "antmaze_scaled"]);
    assert!(ok);
    assert!(
        out.contains("shaped        min -2.0000, max 14.0000 (antmaze_scaled)"),
        "{out}"
    );
    // Without --env there is no normalised score, even with a guessable name.
    assert!(!out.contains("normalized_score"), "{out}");
}

/// A Minari file with dictionary observations, as the antmaze datasets
/// store them: `achieved_goal` (2), `observation` (3), `desired_goal` (2).
/// Episode e has T = 3, 2, 2 steps; episode 0 ends terminal, 1 truncated,
/// 2 neither. Rewards 10 e + t.
fn write_minari_dict(p: &std::path::Path) {
    let f = hdf5::File::create(p).unwrap();
    for (e, t) in [(0usize, 3usize), (1, 2), (2, 2)] {
        let g = f.create_group(&format!("episode_{e}")).unwrap();
        let o = g.create_group("observations").unwrap();
        let rows = t + 1;
        let ag: Vec<f32> = (0..rows)
            .flat_map(|r| [(100 * e + r) as f32, -((100 * e + r) as f32)])
            .collect();
        let ob: Vec<f32> = (0..rows)
            .flat_map(|r| {
                let b = (100 * e + r) as f32;
                [b + 0.25, b + 0.5, b + 0.75]
            })
            .collect();
        for (name, cols, v) in [
            ("achieved_goal", 2, ag),
            ("observation", 3, ob),
            ("desired_goal", 2, vec![7777.0; rows * 2]),
        ] {
            o.new_dataset::<f32>()
                .shape((rows, cols))
                .create(name)
                .unwrap()
                .write_raw(&v)
                .unwrap();
        }
        let acts: Vec<f32> = (0..2 * t).map(|i| i as f32 * 0.1 - 0.5).collect();
        g.new_dataset::<f32>()
            .shape((t, 2))
            .create("actions")
            .unwrap()
            .write_raw(&acts)
            .unwrap();
        let rew: Vec<f64> = (0..t).map(|s| (10 * e + s) as f64).collect();
        g.new_dataset::<f64>()
            .shape(t)
            .create("rewards")
            .unwrap()
            .write_raw(&rew)
            .unwrap();
        let term: Vec<bool> = (0..t).map(|s| e == 0 && s + 1 == t).collect();
        let trunc: Vec<bool> = (0..t).map(|s| e == 1 && s + 1 == t).collect();
        for (name, v) in [("terminations", term), ("truncations", trunc)] {
            g.new_dataset::<bool>()
                .shape(t)
                .create(name)
                .unwrap()
                .write_raw(&v)
                .unwrap();
        }
    }
}

#[test]
fn minari_dictionary_observations_and_info() {
    let dir = tmp("minari_dict");
    std::fs::create_dir_all(dir.join("data")).unwrap();
    let p = dir.join("data").join("main_data.hdf5");
    write_minari_dict(&p);

    // Flattened as [achieved_goal, observation]; desired_goal left out.
    let raw = data::load(&dir).unwrap();
    assert_eq!((raw.obs_dim, raw.act_dim, raw.len), (5, 2, 7));
    assert_eq!(&raw.observations[..5], &[0.0, -0.0, 0.25, 0.5, 0.75]);
    // Row 3 is episode 1, step 0.
    assert_eq!(
        &raw.observations[15..20],
        &[100.0, -100.0, 100.25, 100.5, 100.75]
    );
    // The last step of episode 0 keeps its stored final state (row 3 of it).
    let next = raw.next_observations.as_ref().unwrap();
    assert_eq!(&next[10..15], &[3.0, -3.0, 3.25, 3.5, 3.75]);
    assert!(!raw.observations.contains(&7777.0) && !next.contains(&7777.0));

    // Rows 7; the view drops only the truncated step: 6. Episodes 0 (return
    // 0+1+2 = 3) and 1 (10+11 = 21); episode 2 ends with no flag.
    let m = info_json(&[dir.to_str().unwrap()]);
    assert_eq!(keys(&m), SUMMARY_KEYS);
    assert_eq!(m["format"], "minari");
    for (k, v) in [
        ("rows", 7),
        ("transitions", 6),
        ("episodes", 2),
        ("obs_dim", 5),
        ("act_dim", 2),
        ("terminals", 1),
        ("timeouts", 1),
    ] {
        assert_eq!(m[k].as_u64(), Some(v), "{k}");
    }
    assert_stats(&m["return"], [3.0, 12.0, 21.0]);
    let t = data::load_transitions(&p, &Default::default(), None).unwrap();
    assert_eq!(t.rows, vec![0, 1, 2, 3, 5, 6]);
    assert_eq!(t.masks, vec![1., 1., 0., 1., 1., 1.]);

    assert_fails(
        &[dir.to_str().unwrap(), "--env", "antmaze", "--json"],
        &["minari_dict", "antmaze needs 29 and 8"],
    );
}

#[test]
fn missing_file() {
    assert_fails(
        &["/nonexistent/hopper.hdf5"],
        &["/nonexistent/hopper.hdf5", "cannot read file"],
    );
}

#[test]
fn not_hdf5() {
    let p = tmp("text.hdf5");
    std::fs::write(&p, "this is not HDF5 at all").unwrap();
    assert_fails(&[p.to_str().unwrap()], &["text.hdf5", "not an HDF5 file"]);
}

#[test]
fn truncated_file_says_incomplete_download() {
    let p = write("full.hdf5", &hopper_like());
    let bytes = std::fs::read(&p).unwrap();
    for keep in [4, 100, bytes.len() / 2, bytes.len() - 1] {
        let t = tmp(&format!("cut_{keep}.hdf5"));
        std::fs::write(&t, &bytes[..keep]).unwrap();
        assert_fails(
            &[t.to_str().unwrap()],
            &[&format!("cut_{keep}.hdf5"), "may be an incomplete download"],
        );
        let err = data::load(&t).unwrap_err().to_string();
        assert!(err.contains("may be an incomplete download"), "{err}");
    }
}

#[test]
fn missing_key() {
    let p = tmp("no_actions.hdf5");
    let f = hdf5::File::create(&p).unwrap();
    f.new_dataset::<f32>()
        .shape((3, 2))
        .create("observations")
        .unwrap()
        .write_raw(&[0f32; 6])
        .unwrap();
    drop(f);
    assert_fails(
        &[p.to_str().unwrap()],
        &["no_actions.hdf5", "key 'actions'", "missing"],
    );
}

#[test]
fn wrong_row_count() {
    let mut raw = hopper_like();
    raw.rewards.pop();
    // The writer refuses inconsistent arrays ...
    let err = data::d4rl::write(&tmp("x.hdf5"), &raw, &Extras::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("'rewards': 11 values, expected 12"), "{err}");
    // ... so build the bad file by hand.
    let p = tmp("short_rewards.hdf5");
    let good = write("good.hdf5", &hopper_like());
    std::fs::copy(&good, &p).unwrap();
    let f = hdf5::File::append(&p).unwrap();
    f.unlink("rewards").unwrap();
    f.new_dataset::<f32>()
        .shape(11)
        .create("rewards")
        .unwrap()
        .write_raw(&raw.rewards)
        .unwrap();
    drop(f);
    assert_fails(
        &[p.to_str().unwrap()],
        &["key 'rewards'", "11 rows, but observations have 12"],
    );
}

#[test]
fn nan_is_named_by_key_and_row() {
    let mut raw = hopper_like();
    raw.observations[5 * 11 + 2] = f32::NAN;
    let p = write("nan.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap()],
        &["key 'observations'", "row 5 column 2 is NaN"],
    );
}

#[test]
fn sizes_must_fit_the_task() {
    let p = write("data.hdf5", &hopper_like());
    assert_fails(
        &[p.to_str().unwrap(), "--env", "walker2d"],
        &["data.hdf5", "walker2d needs 17 and 6"],
    );
    let (ok, _, err) = info(&[p.to_str().unwrap(), "--env", "hopper"]);
    assert!(ok, "{err}");
    let t = data::load_transitions(&p, &Default::default(), Some(dac::task::Task::Halfcheetah))
        .unwrap_err();
    assert!(t.to_string().contains("halfcheetah needs 17 and 6"), "{t}");
}

#[test]
fn bad_option_values_are_rejected() {
    let p = write("opt.hdf5", &hopper_like());
    let (ok, _, err) = info(&[p.to_str().unwrap(), "--reward-shaping", "double"]);
    assert!(
        !ok && err.contains("unknown reward shaping 'double'"),
        "{err}"
    );
    let (ok, _, err) = info(&[p.to_str().unwrap(), "--env", "ant"]);
    assert!(!ok && err.contains("unknown task 'ant'"), "{err}");
}

#[test]
fn observations_and_actions_of_different_lengths() {
    let p = tmp("short_actions.hdf5");
    std::fs::copy(write("good2.hdf5", &hopper_like()), &p).unwrap();
    let f = hdf5::File::append(&p).unwrap();
    f.unlink("actions").unwrap();
    f.new_dataset::<f32>()
        .shape((11, 3))
        .create("actions")
        .unwrap()
        .write_raw(&[0f32; 33])
        .unwrap();
    drop(f);
    assert_fails(
        &[p.to_str().unwrap()],
        &[
            "short_actions.hdf5",
            "key 'actions'",
            "11 rows, but observations have 12",
        ],
    );
}

#[test]
fn infinite_values_are_named_by_key_and_row() {
    let mut raw = hopper_like();
    raw.rewards[7] = f32::INFINITY;
    raw.rewards[9] = f32::NAN;
    let p = write("inf.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap()],
        &["inf.hdf5", "key 'rewards'", "row 7", "is inf"],
    );
    let mut raw = hopper_like();
    raw.actions[4 * 3 + 2] = f32::NEG_INFINITY;
    let p = write("neginf.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap(), "--json"],
        &["neginf.hdf5", "key 'actions'", "row 4 column 2 is -inf"],
    );
}

#[test]
fn empty_dataset_with_no_rows() {
    let raw = RawDataset {
        obs_dim: 11,
        act_dim: 3,
        ..Default::default()
    };
    let p = write("empty.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap()],
        &[
            "empty.hdf5",
            "the dataset is empty",
            "'observations' has 0 rows",
        ],
    );
}

#[test]
fn empty_view_from_a_single_row() {
    let mut raw = hopper_like();
    raw.len = 1;
    raw.observations.truncate(11);
    raw.actions.truncate(3);
    raw.rewards.truncate(1);
    raw.terminals.truncate(1);
    raw.timeouts.truncate(1);
    let p = write("one_row.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap(), "--json"],
        &[
            "one_row.hdf5",
            "the Q-learning view is empty",
            "none of the 1 rows",
        ],
    );
    let err = data::load_transitions(&p, &Default::default(), None).unwrap_err();
    assert!(err.to_string().contains("one_row.hdf5"), "{err}");
}

#[test]
fn actions_far_outside_the_unit_box() {
    let mut raw = hopper_like();
    raw.actions[4 * 3 + 1] = -1.5;
    let p = write("big_actions.hdf5", &raw);
    assert_fails(
        &[p.to_str().unwrap()],
        &[
            "big_actions.hdf5",
            "key 'actions': row 4 column 1 is -1.5",
            "more than 1e-3 outside [-1, 1]",
        ],
    );
    let err = data::load_transitions(&p, &Default::default(), None).unwrap_err();
    assert!(
        err.to_string().contains("big_actions.hdf5: key 'actions'"),
        "{err}"
    );
    // Within 1e-3 of the box: accepted (and clipped in the training view).
    let mut raw = hopper_like();
    raw.actions[4 * 3 + 1] = -1.0009;
    let p = write("near_actions.hdf5", &raw);
    let (ok, _, err) = info(&[p.to_str().unwrap()]);
    assert!(ok, "{err}");
}

#[test]
fn a_declared_shape_beyond_memory_is_refused_before_reading() {
    // A file of a few kilobytes declaring 10^12 x 11 observations (chunked,
    // no chunk written): reading it would allocate 44 TB.
    let p = tmp("huge_declared.hdf5");
    let good = write("huge_good.hdf5", &hopper_like());
    std::fs::copy(&good, &p).unwrap();
    let f = hdf5::File::append(&p).unwrap();
    f.unlink("observations").unwrap();
    f.new_dataset::<f32>()
        .chunk((1024, 11))
        .shape((1_000_000_000_000usize, 11))
        .create("observations")
        .unwrap();
    drop(f);
    assert!(std::fs::metadata(&p).unwrap().len() < 1 << 20);
    assert_fails(
        &[p.to_str().unwrap()],
        &["key 'observations'", "[1000000000000, 11]", "memory"],
    );
    // `dac train` says the same before anything is written.
    let out = tmp("huge_declared_run");
    let o = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["train", "--dataset", p.to_str().unwrap(), "--env", "hopper"])
        .args(["--steps", "10", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("[1000000000000, 11]"), "{err}");
    assert!(!out.exists());
}

#[test]
fn flags_are_zero_or_one_in_every_reader() {
    // terminals stored as floats: 0.5 (or 2) is no flag, in the D4RL
    // reader as in Python's from_arrays.
    for bad in [0.5f32, 2.0] {
        let p = tmp(&format!("half_terminal_{bad}.hdf5"));
        let good = write(&format!("half_terminal_good_{bad}.hdf5"), &hopper_like());
        std::fs::copy(&good, &p).unwrap();
        let f = hdf5::File::append(&p).unwrap();
        f.unlink("terminals").unwrap();
        let mut t = vec![0.0f32; 12];
        t[3] = bad;
        f.new_dataset::<f32>()
            .shape(12)
            .create("terminals")
            .unwrap()
            .write_raw(&t)
            .unwrap();
        drop(f);
        assert_fails(
            &[p.to_str().unwrap()],
            &[
                "key 'terminals'",
                &format!("row 3 is {bad}, expected a 0/1 flag"),
            ],
        );
    }
}

/// float16 observations (numpy's half floats, as h5py stores them) are
/// read as the f32 values they hold, and `dataset info` names the dtype
/// (they were "Invalid size of float datatype").
#[test]
fn float16_observations_are_read() {
    let mut raw = hopper_like();
    raw.observations
        .iter_mut()
        .for_each(|x| *x = *x * 0.013 + 0.001);
    let p = write("f32.hdf5", &raw);
    let half = tmp("f16.hdf5");
    let py = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let script = "import h5py, numpy as np, sys\n\
        src = h5py.File(sys.argv[1], 'r')\n\
        with h5py.File(sys.argv[2], 'w') as f:\n\
        \x20   for k in src:\n\
        \x20       v = src[k][...]\n\
        \x20       f[k] = v.astype(np.float16) if k == 'observations' else v\n";
    let o = Command::new(py)
        .args(["-c", script, p.to_str().unwrap(), half.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (ok, out, err) = info(&[half.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("observations: float16 [12, 11]"), "{out}");
    let a = data::load(&p).unwrap();
    let b = data::load(&half).unwrap();
    assert_eq!(a.observations.len(), b.observations.len());
    for (x, y) in a.observations.iter().zip(&b.observations) {
        // float16 holds 11 significant bits.
        assert!((x - y).abs() <= x.abs() * 1e-3, "{x} {y}");
    }
    assert_ne!(a.observations, b.observations, "float16 rounds some value");
}
