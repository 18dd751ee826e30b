//! The 2-D bandit demo end to end (release mode; about half a minute on
//! two cores): with a reduced step count that still shows the effect, on
//! dataset 0 with seed 0, soft guidance keeps its samples on the behaviour
//! support while improving on behaviour cloning, and hard guidance leaves
//! the support more often than soft guidance does.

use dac::cli::{BanditOpts, bandit};
use serde_json::Value;

#[test]
fn soft_guidance_stays_on_support_and_beats_bc() {
    let out = std::env::temp_dir().join(format!("dac-bandit-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    bandit(BanditOpts {
        dataset: 0,
        steps: 8000,
        seed: 0,
        out: out.clone(),
        threads: None,
        learners: vec!["bc".into(), "hard".into(), "soft".into()],
    })
    .unwrap();
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("bandit.json")).unwrap()).unwrap();
    let get = |l: &str, k: &str| {
        report[l][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{l}.{k} in bandit.json"))
    };
    for l in ["bc", "hard", "soft"] {
        assert_eq!(
            report[l]["samples"].as_array().unwrap().len(),
            1000,
            "{l}: 1000 samples"
        );
    }
    assert!(
        report.get("denoised").is_none(),
        "only the chosen learners are reported"
    );
    let (soft_sup, hard_sup) = (get("soft", "in_support"), get("hard", "in_support"));
    let (soft_r, bc_r) = (
        get("soft", "mean_true_reward"),
        get("bc", "mean_true_reward"),
    );
    eprintln!(
        "soft: support {soft_sup}, reward {soft_r}; hard: support {hard_sup}; bc: reward {bc_r}"
    );
    assert!(soft_sup >= 0.9, "soft in_support {soft_sup}");
    assert!(soft_r > bc_r, "soft reward {soft_r} vs bc {bc_r}");
    assert!(
        soft_sup > hard_sup,
        "soft in_support {soft_sup} vs hard {hard_sup}"
    );
    // The picture is written and is a real PNG of the expected shape.
    let png = std::fs::read(out.join("bandit.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert!(
        w > 3 * h / 2 && h > 300,
        "three panels side by side: {w}x{h}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn bad_bandit_arguments_fail_clearly() {
    let out = std::env::temp_dir().join(format!("dac-bandit-bad-{}", std::process::id()));
    let mk = |dataset, learners: Vec<String>| BanditOpts {
        dataset,
        steps: 10,
        seed: 0,
        out: out.clone(),
        threads: Some(1),
        learners,
    };
    let e = bandit(mk(7, vec![])).unwrap_err().to_string();
    assert!(e.contains("--dataset"), "{e}");
    let e = bandit(mk(0, vec!["greedy".into()]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown learner `greedy`"), "{e}");
    // The binary: an unknown flag is refused with a non-zero exit.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["bandit", "--stepz", "3"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--stepz"));
    let _ = std::fs::remove_dir_all(&out);
}
