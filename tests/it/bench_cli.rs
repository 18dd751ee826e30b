//! `dac-bench` end to end: a quick run writes the JSON report with every key
//! the issue names, and the FLOP count is the hand-derived one.

use std::process::Command;

#[test]
fn quick_run_reports_every_key() {
    let out = std::env::temp_dir().join(format!("dac-bench-{}.json", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_dac-bench"))
        .args([
            "--quick",
            "--seconds",
            "1",
            "--dataset-rows",
            "5000",
            "--json",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    for k in ["median", "min", "max"] {
        assert!(
            v["updates_per_s"][k].as_f64().unwrap() > 0.0,
            "updates_per_s.{k}"
        );
    }
    for k in ["median", "p10", "p90"] {
        assert!(v["act_ms"][k].as_f64().unwrap() > 0.0, "act_ms.{k}");
    }
    let m = &v["updates_per_s"];
    assert!(m["min"].as_f64() <= m["median"].as_f64() && m["median"].as_f64() <= m["max"].as_f64());
    for k in [
        "gflops",
        "gemm_gflops",
        "fraction_of_gemm",
        "act_batch_states_per_s",
        "peak_rss_mib",
    ] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
    // Products of one official update (obs 17, act 6), in multiply-adds:
    // actor row 55*256 + 2*256*256 + 256*6 = 146,688; critic row 23*256 + 2*256*256 + 256 = 137,216
    //   target sampling   2560 rows * 5 steps * 146,688  = 1,877,606,400
    //   target ensemble   2560 rows * 10 * 137,216       = 3,512,729,600
    //   critic training   3 * 256 * 10 * 137,216         = 1,053,818,880
    //   q_norm            256 * 10 * 137,216             =   351,272,960
    //   guidance          2 * 256 * 10 * 137,216         =   702,545,920
    //   actor training    3 * 256 * (146,688 + 1,536)    =   113,836,032
    // total 7,611,809,792 multiply-adds = 15,223,619,584 FLOP.
    assert_eq!(v["flops_per_update"].as_f64().unwrap(), 15_223_619_584.0);
    let g = v["gflops"].as_f64().unwrap();
    let want = m["median"].as_f64().unwrap() * 15.223619584;
    assert!((g - want).abs() < 1e-9 * want.max(1.0));
    let _ = std::fs::remove_file(&out);
}

#[test]
fn bad_arguments_fail_clearly() {
    let o = Command::new(env!("CARGO_BIN_EXE_dac-bench"))
        .args(["--preset", "ant"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown --preset `ant`"));
    let o = Command::new(env!("CARGO_BIN_EXE_dac-bench"))
        .args(["--seconds", "0"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seconds"));
}

#[test]
fn quick_sweep_writes_table_and_plot() {
    let dir = std::env::temp_dir().join(format!("dac-sweep-{}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_dac-bench"))
        .args(["--sweep", "--quick", "--sweep-out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.join("sweep.md")).unwrap();
    // One row per (axis, value) of the quick sweep, each with a positive rate.
    let rows: Vec<&str> = md.lines().skip(2).collect();
    assert_eq!(rows.len(), 8, "{md}");
    for (axis, value) in [
        ("batch", "64"),
        ("H (critics)", "2"),
        ("N_q (target samples)", "1"),
        ("T (diffusion steps)", "10"),
    ] {
        let row = rows
            .iter()
            .find(|r| r.starts_with(&format!("| {axis} | {value} |")))
            .unwrap_or_else(|| panic!("no row for {axis} = {value}: {md}"));
        let rate: f64 = row.split('|').nth(3).unwrap().trim().parse().unwrap();
        assert!(rate > 0.0);
    }
    // The FLOP column follows the settings: batch 64 is a quarter of batch 256.
    let gflop = |axis: &str, v: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r.starts_with(&format!("| {axis} | {v} |")))
            .unwrap();
        r.split('|').nth(6).unwrap().trim().parse().unwrap()
    };
    assert!((gflop("batch", "64") * 4.0 - gflop("batch", "256")).abs() < 0.02);
    let png = std::fs::read(dir.join("sweep.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn env_steps_reports_every_environment() {
    let out = std::env::temp_dir().join(format!("dac-bench-env-{}.json", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_dac-bench"))
        .args(["--env-steps", "--quick", "--json"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let rows = v["env_steps"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["env"].as_str().unwrap()).collect();
    assert_eq!(names.len(), 13, "{names:?}");
    for t in ["pen", "kitchen"] {
        for f in ["d4rl", "gym-v1"] {
            assert!(names.contains(&format!("{t} ({f})").as_str()), "{names:?}");
        }
    }
    for m in ["umaze", "medium", "large"] {
        for f in ["d4rl-v0", "gym-v4"] {
            assert!(
                names.contains(&format!("antmaze-{m} ({f})").as_str()),
                "{names:?}"
            );
        }
    }
    for r in rows {
        let (lo, med, hi) = (
            r["min"].as_f64().unwrap(),
            r["median"].as_f64().unwrap(),
            r["max"].as_f64().unwrap(),
        );
        assert!(0.0 < lo && lo <= med && med <= hi, "{r}");
    }
    let _ = std::fs::remove_file(&out);
}
