//! The data module against an independent Python reference
//! (tests/python/data_reference.py, h5py + numpy from the test venv):
//! files written here are read by h5py with D4RL's dtypes, files h5py
//! writes are read here, and the Q-learning view matches a Python
//! re-implementation of D4RL's `qlearning_dataset` plus IQL's
//! post-processing; `dac dataset info --json` matches the reference's
//! counts and episode returns on each of these files.

use std::path::{Path, PathBuf};
use std::process::Command;

use dac::data::{
    self, Columns, Extras, MetaValue, RawDataset, RewardShaping, Transitions, ViewOptions,
};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("data_parity");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs the reference script, returning its stdout; the venv is required,
/// not optional.
fn python(args: &[&str]) -> String {
    let py = root().join(".venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run `bash scripts/setup.sh --tests` to create the test venv",
        py.display()
    );
    // Test threads write files while others spawn children, which inherit
    // the open descriptors and their HDF5 locks; h5py in the child must not
    // wait on those, so it reads and writes without file locks.
    let out = Command::new(&py)
        .arg(root().join("tests/python/data_reference.py"))
        .args(args)
        .env("HDF5_USE_FILE_LOCKING", "FALSE")
        .output()
        .expect("cannot run the venv python");
    assert!(
        out.status.success(),
        "data_reference.py {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `dac dataset info --json FILE` equals the Python reference's summary:
/// the same keys, equal counts, returns within rounding.
fn assert_info_matches_python(file: &Path) {
    let want: serde_json::Value =
        serde_json::from_str(&python(&["info", file.to_str().unwrap()])).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["dataset", "info", "--json"])
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (g, w) = (got.as_object().unwrap(), want.as_object().unwrap());
    // `identity` says what the file is (tests/it/minari_meta.rs pins it);
    // the rest is what the arrays hold, computed on both sides.
    let mut gk: Vec<_> = g.keys().filter(|k| *k != "identity").collect();
    let mut wk: Vec<_> = w.keys().collect();
    gk.sort();
    wk.sort();
    assert_eq!(gk, wk, "keys");
    for (k, wv) in w {
        if k == "return" {
            for s in ["min", "mean", "max"] {
                let (a, b) = (g[k][s].as_f64().unwrap(), wv[s].as_f64().unwrap());
                assert!(
                    (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                    "return.{s}: {a} vs {b}"
                );
            }
        } else {
            assert_eq!(&g[k], wv, "{k}");
        }
    }
    assert!(w["episodes"].as_u64().unwrap() > 0 && w["transitions"].as_u64().unwrap() > 0);
}

/// A small dataset with every kind of episode end: terminal, timeout, an
/// unflagged cut, actions slightly beyond +-1 (within the 1e-3 the view
/// accepts, so they get clipped), and a final row that is not a timeout.
fn synthetic(seed: u64) -> RawDataset {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (od, ad) = (4, 3);
    let mut raw = RawDataset {
        obs_dim: od,
        act_dim: ad,
        ..Default::default()
    };
    for e in 0..10 {
        let t = rng.random_range(2..9);
        for s in 0..t {
            raw.observations
                .extend((0..od).map(|_| rng.random_range(-2.0f32..2.0)));
            raw.actions
                .extend((0..ad).map(|_| rng.random_range(-1.2f32..1.2).clamp(-1.0008, 1.0008)));
            raw.rewards.push(rng.random_range(-1.0f32..1.0) + e as f32);
            let last = s + 1 == t;
            raw.terminals.push(last && e % 3 == 0);
            raw.timeouts.push(last && e % 3 == 1);
        }
        raw.len += t;
    }
    raw
}

fn read_f32(f: &hdf5::File, key: &str) -> Vec<f32> {
    f.dataset(key).unwrap().read_raw::<f32>().unwrap()
}

fn assert_close(what: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{what}: lengths differ");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * (1.0 + w.abs()),
            "{what}[{i}]: {g} vs {w}"
        );
    }
}

/// Compares a view with the reference file `reference` wrote.
fn assert_matches_reference(t: &Transitions, reference: &Path) {
    let f = hdf5::File::open(reference).unwrap();
    assert_eq!(read_f32(&f, "observations"), t.obs, "observations");
    assert_eq!(
        read_f32(&f, "next_observations"),
        t.next_obs,
        "next_observations"
    );
    assert_eq!(read_f32(&f, "actions"), t.actions, "actions (clipped)");
    assert_eq!(read_f32(&f, "masks"), t.masks, "masks");
    assert_close("rewards", &t.rewards, &read_f32(&f, "rewards"), 1e-6);
    let ends = f.dataset("ends").unwrap().read_raw::<bool>().unwrap();
    assert_eq!(ends, t.trajectory_ends, "trajectory ends");
    let returns = f.dataset("returns").unwrap().read_raw::<f64>().unwrap();
    assert_eq!(
        returns.len(),
        t.trajectory_returns.len(),
        "number of trajectories"
    );
    for (g, w) in t.trajectory_returns.iter().zip(&returns) {
        assert!((g - w).abs() < 1e-9, "trajectory return {g} vs {w}");
    }
}

#[test]
fn written_file_has_d4rl_dtypes_and_view_matches_python() {
    let raw = synthetic(7);
    let n = raw.len;
    let extras = Extras {
        qpos: Some(Columns {
            cols: 2,
            data: (0..2 * n).map(|i| i as f32 * 0.5).collect(),
        }),
        qvel: Some(Columns {
            cols: 1,
            data: (0..n).map(|i| -(i as f32)).collect(),
        }),
        metadata: vec![
            (
                "algorithm".into(),
                MetaValue::Str("behaviour policy".into()),
            ),
            ("seed".into(), MetaValue::I64(7)),
        ],
    };
    let file = tmp("rust_written.hdf5");
    data::d4rl::write(&file, &raw, &extras).unwrap();

    for shaping in RewardShaping::ALL {
        let reference = tmp(&format!("rust_written_ref_{shaping}.hdf5"));
        python(&[
            "reference",
            file.to_str().unwrap(),
            reference.to_str().unwrap(),
            shaping.name(),
        ]);
        let t = data::load_transitions(
            &file,
            &ViewOptions {
                shaping,
                clip_actions: true,
            },
            None,
        )
        .unwrap();
        assert_matches_reference(&t, &reference);
        if shaping == RewardShaping::None {
            let f = hdf5::File::open(&reference).unwrap();
            assert_eq!(
                read_f32(&f, "infos_qpos"),
                extras.qpos.as_ref().unwrap().data
            );
            assert_eq!(
                read_f32(&f, "infos_qvel"),
                extras.qvel.as_ref().unwrap().data
            );
            let alg: hdf5::types::VarLenUnicode = f
                .dataset("metadata_algorithm")
                .unwrap()
                .read_scalar()
                .unwrap();
            assert_eq!(alg.as_str(), "behaviour policy");
            assert_eq!(
                f.dataset("metadata_seed")
                    .unwrap()
                    .read_scalar::<i64>()
                    .unwrap(),
                7
            );
        }
    }
    // The synthetic data exercises what it is meant to.
    let t = data::load_transitions(&file, &ViewOptions::default(), None).unwrap();
    assert!(t.masks.contains(&0.0), "no terminal kept");
    assert!(t.len < n - 1, "no timeout dropped");
    assert!(raw.actions.iter().any(|a| a.abs() > 1.0));
    assert_info_matches_python(&file);
}

#[test]
fn h5py_written_file_reads_back_and_round_trips() {
    let file = tmp("h5py_written.hdf5");
    python(&["write-d4rl", file.to_str().unwrap(), "3"]);
    let raw = data::load(&file).unwrap();
    assert_eq!((raw.obs_dim, raw.act_dim), (5, 2));
    assert!(raw.next_observations.is_some());

    let reference = tmp("h5py_written_ref.hdf5");
    python(&[
        "reference",
        file.to_str().unwrap(),
        reference.to_str().unwrap(),
        "iql_locomotion",
    ]);
    let t = Transitions::from_raw(&raw, &ViewOptions::default()).unwrap();
    assert_matches_reference(&t, &reference);

    // Written back by us, h5py sees the same arrays with the same dtypes.
    let copy = tmp("h5py_written_copy.hdf5");
    data::d4rl::write(&copy, &raw, &Extras::default()).unwrap();
    python(&["compare", file.to_str().unwrap(), copy.to_str().unwrap()]);
    assert_info_matches_python(&file);
    assert_info_matches_python(&copy);
}

#[test]
fn minari_file_matches_python() {
    let file = tmp("minari_main_data.hdf5");
    python(&["write-minari", file.to_str().unwrap(), "5"]);
    assert_eq!(data::detect_format(&file).unwrap(), data::Format::Minari);
    let reference = tmp("minari_ref.hdf5");
    python(&[
        "reference-minari",
        file.to_str().unwrap(),
        reference.to_str().unwrap(),
        "iql_locomotion",
    ]);
    let t = data::load_transitions(&file, &ViewOptions::default(), None).unwrap();
    assert_matches_reference(&t, &reference);
    assert_eq!(t.num_trajectories(), 11, "one trajectory per episode");
    assert_info_matches_python(&file);
}
