//! A missing model file is a clear error naming the file and the fix. (Its
//! own test binary: it sets DAC_MUJOCO_ASSETS for the whole process.)

use dac::env::{MUJOCO_ASSETS_VAR, make_env, mujoco_assets_dir};

use dac::task::Task;

#[test]
fn missing_model_file_says_what_and_how() {
    let empty = std::env::temp_dir().join(format!("dac-env-no-assets-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    // SAFETY: the only test in this binary; no other thread reads the environment.
    unsafe { std::env::set_var(MUJOCO_ASSETS_VAR, &empty) };
    assert_eq!(mujoco_assets_dir(), empty);
    let err = make_env(Task::Walker2d)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&empty.join("walker2d.xml").display().to_string()),
        "{err}"
    );
    assert!(err.contains("bash scripts/setup.sh"), "{err}");
    assert!(err.contains(MUJOCO_ASSETS_VAR), "{err}");
    // A file that is not a MuJoCo model is a load error naming the file.
    std::fs::write(empty.join("hopper.xml"), "<not mujoco").unwrap();
    let err = make_env(Task::Hopper).map(|_| ()).unwrap_err().to_string();
    assert!(
        err.contains("hopper.xml") && err.contains("cannot load"),
        "{err}"
    );
    // The bandit needs no files.
    assert!(make_env(Task::Bandit).is_ok());
    std::fs::remove_dir_all(&empty).ok();
}
