//! dac's learner against the authors' (github.com/Fang-Lin93/DAC), step by
//! step: `scripts/authors/step_compare.py` starts both from the same
//! parameters and steps them on the same batches with the same random
//! draws (docs/ALGORITHM.md section 4). Needs the authors' checkout
//! (`DAC_AUTHORS_CHECKOUT`, or `.deps/authors-DAC`) and their venv
//! (`.venv-authors`, made by scripts/authors/side_by_side.sh); without
//! either the test says so on stderr and checks nothing else.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The authors' checkout and their venv's Python, or `None` (said on
/// stderr) when either is missing.
fn authors() -> Option<(PathBuf, PathBuf)> {
    let checkout = std::env::var_os("DAC_AUTHORS_CHECKOUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".deps/authors-DAC"));
    let python = repo().join(".venv-authors/bin/python");
    if !checkout.join("agents/dac.py").is_file() || !python.is_file() {
        eprintln!(
            "authors_parity skipped: needs a checkout of github.com/Fang-Lin93/DAC (at {} or \
             DAC_AUTHORS_CHECKOUT) and .venv-authors (scripts/authors/side_by_side.sh makes it)",
            checkout.display()
        );
        return None;
    }
    Some((checkout, python))
}

#[test]
fn the_data_pipelines_agree_array_by_array() {
    let Some((checkout, python)) = authors() else {
        return;
    };
    let d = crate::support::dir("authors_parity", "data");
    let file = crate::support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let o = Command::new(&python)
        .arg(repo().join("scripts/authors/data_compare.py"))
        .arg(&checkout)
        .arg(&file)
        .arg("--json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let r: Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}")).unwrap();
    // The same rows, the same arrays; rewards within f32 rounding of the
    // scale (their trajectory returns are float32 sums, dac's float64).
    assert_eq!(r["rows"]["authors"], r["rows"]["dac"], "{stdout}");
    assert!(r["rows"]["dac"].as_u64().unwrap() >= 1000);
    for k in ["observations", "actions", "next_observations", "masks"] {
        assert_eq!(
            r["arrays"][k]["max_abs"].as_f64(),
            Some(0.0),
            "{k}: {stdout}"
        );
    }
    assert!(
        r["arrays"]["rewards"]["max_rel"].as_f64().unwrap() < 1e-6,
        "{stdout}"
    );
    assert_eq!(r["trajectories"]["authors"], r["trajectories"]["dac"]);
    assert_eq!(r["agree"], true, "{stdout}");
    assert!(o.status.success());
}

#[test]
fn twenty_steps_agree_with_the_authors_learner() {
    let Some((checkout, python)) = authors() else {
        return;
    };
    let out = repo().join("target/tmp/authors_parity");
    let o = Command::new(&python)
        .arg(repo().join("scripts/authors/step_compare.py"))
        .arg(&checkout)
        // The target actor moving from step 6 and the cosine reaching 0 at
        // step 20 put those paths in the comparison too (at the spec's
        // 1000-step start they are untouched in 20 steps).
        .args(["--steps", "20", "--ema-start", "5", "--horizon", "20"])
        .args(["--params-at", "1,10,20", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last: Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}")).unwrap();
    // f32 on both sides, products summed in other orders: after 20 steps
    // every logged quantity, gradient norm and parameter group agrees to
    // about 1e-5 (measured; BENCHMARKS.md); 1e-3 leaves room for other
    // CPUs' kernels while any changed term (a mask, a reduction, a clip, an
    // EMA rate, Adam's epsilon) moves them by far more from step 1.
    let rtol = 1e-3;
    for (name, r) in last["max_rel"].as_object().expect("a summary line") {
        assert!(r.as_f64().unwrap() < rtol, "{name}: {r}\n{stdout}");
    }
    for (name, r) in last["params_max_rel"].as_object().unwrap() {
        assert!(r.as_f64().unwrap() < rtol, "{name}: {r}\n{stdout}");
    }
    assert_eq!(last["max_rel"].as_object().unwrap().len(), 10);
    assert_eq!(last["params_max_rel"].as_object().unwrap().len(), 12);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
