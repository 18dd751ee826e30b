//! `dac dataset info` end to end: the report on a good file, and one-line
//! errors with a non-zero exit on bad input (missing, not HDF5, truncated,
//! missing key, wrong row count, NaN, sizes that do not fit the task).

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
            raw.actions.extend([0.5, -2.0, 1.0]);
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

/// Runs `dac dataset info ARGS`, returning (success, stdout, stderr).
fn info(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["dataset", "info"])
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts a failure with one line on stderr holding every `needle`.
fn assert_fails(args: &[&str], needles: &[&str]) {
    let (ok, _, err) = info(args);
    assert!(!ok, "{args:?} should fail");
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

#[test]
fn info_reports_the_view() {
    let p = write("hopper-medium-v2.hdf5", &hopper_like());
    let (ok, out, err) = info(&[p.to_str().unwrap()]);
    assert!(ok, "{err}");
    // 12 rows - 1 timeout - the last row = 10 transitions; trajectories
    // end at the terminal and at the row before the dropped timeout.
    assert!(
        out.contains(
            "steps         12 (observation size 11, action size 3); 1 terminals, 1 timeouts"
        ),
        "{out}"
    );
    assert!(
        out.contains("task          hopper (guessed from the path): sizes match"),
        "{out}"
    );
    assert!(
        out.contains("view          10 transitions, 3 trajectories, 1 terminal"),
        "{out}"
    );
    // returns: 0+1+2+3 = 6; 1+2+3 = 6 (timeout row dropped); the third
    // episode loses its last row: 2+3+4 = 9. iql: 1000 / (9 - 6) per unit.
    assert!(
        out.contains("returns       min 6.000, mean 7.000, max 9.000"),
        "{out}"
    );
    assert!(
        out.contains("shaped        min 0.0000, max 1333.3334 (iql_locomotion)"),
        "{out}"
    );
    assert!(out.contains("terminals: bool [12]"), "{out}");
    let (ok, out, _) = info(&[p.to_str().unwrap(), "--reward-shaping", "antmaze_scaled"]);
    assert!(ok);
    assert!(
        out.contains("shaped        min -2.0000, max 14.0000 (antmaze_scaled)"),
        "{out}"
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
