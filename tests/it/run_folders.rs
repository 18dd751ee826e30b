//! Run folders you can trust (README, "Checkpoints"): one writer per
//! folder, sweeps whose children die with them, data and checkpoints that
//! are what they say, restartable failed starts, fallback to the newest
//! intact checkpoint, reports grouped by dataset identity, limits checked
//! before work, messages that name the real problem. Real processes where
//! it takes two.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use dac::train::checkpoint;

use crate::support::{
    dac, dac_cmd, dir, fails, hopper_dataset, ok, small_config, task_dataset, train_args,
    write_plan,
};

fn spawn(args: &[String]) -> Child {
    dac_cmd(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn kill9(pid: u32) {
    // SAFETY: signals a child this test started.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn two_writers_never_share_a_folder() {
    let d = dir("run_folders", "two-writers");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let out = d.join("run");
    // Started in the same instant with different seeds.
    let a = train_args(&data, &cfg, &out, 400, &["--seed", "1"]);
    let b = train_args(&data, &cfg, &out, 400, &["--seed", "2"]);
    let (ca, cb) = (spawn(&a), spawn(&b));
    let (oa, ob) = (
        ca.wait_with_output().unwrap(),
        cb.wait_with_output().unwrap(),
    );
    assert!(
        oa.status.success() != ob.status.success(),
        "exactly one wins:\n{}\n{}",
        String::from_utf8_lossy(&oa.stderr),
        String::from_utf8_lossy(&ob.stderr)
    );
    let (won, lost) = if oa.status.success() {
        ("1", &ob)
    } else {
        ("2", &oa)
    };
    let e = fails(lost);
    assert!(
        e.contains("is being written by another process (pid") || e.contains("already holds a run"),
        "{e}"
    );
    // The folder is the winner's alone.
    let c = dac::train::settings::read_config(&out).unwrap();
    assert_eq!(c.run.protocol.seed.to_string(), won);
    let eval = read(&out.join("eval.csv"));
    let steps: Vec<u64> = eval
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps, vec![100, 200, 300, 400], "{eval}");

    // --resume against a live run is refused, naming its pid; after a
    // kill -9 the stale lock is taken over and the run resumes.
    let live = d.join("live");
    let mut child = spawn(&train_args(
        &data,
        &cfg,
        &live,
        100_000,
        &["--eval-every", "50"],
    ));
    wait_for("the first checkpoint", Duration::from_secs(60), || {
        checkpoint::latest_step(&live).unwrap().is_some()
    });
    let e = fails(&dac(
        &["train", "--resume", "--out", live.to_str().unwrap()],
        &[],
    ));
    assert!(e.contains(&format!("(pid {})", child.id())), "{e}");
    // The lock is the folder's, not its .lock file's: removing the file
    // lets no second writer in.
    std::fs::remove_file(live.join(".lock")).unwrap();
    let e = fails(&dac(
        &["train", "--resume", "--out", live.to_str().unwrap()],
        &[],
    ));
    assert!(e.contains("is being written by another process"), "{e}");
    assert!(dac::runlock::holder(&live).unwrap().is_some());
    kill9(child.id());
    child.wait().unwrap();
    assert_eq!(dac::runlock::holder(&live).unwrap(), None);
    let mut again = spawn(&[
        "train".into(),
        "--resume".into(),
        "--out".into(),
        live.to_str().unwrap().into(),
        "--threads".into(),
        "1".into(),
    ]);
    wait_for("the resumed run to lock", Duration::from_secs(30), || {
        dac::runlock::holder(&live).unwrap().is_some()
    });
    kill9(again.id());
    again.wait().unwrap();
}

#[test]
fn sweep_children_die_with_the_sweep() {
    let d = dir("run_folders", "sweep-kill");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let small: String = std::fs::read_to_string(small_config(&d)).unwrap();
    let plan = write_plan(
        &d,
        &d.join("runs"),
        &data,
        "seeds = 1\nsteps = 100000\neval_every = 50\neval_episodes = 1\nenv = \"hopper\"\n",
        Some(&small),
    );
    let cell = d.join("runs/hopper-medium-v2__seed=0");
    for signal in [libc::SIGTERM, libc::SIGKILL] {
        let mut sweep = spawn(&[
            "sweep".into(),
            plan.to_str().unwrap().into(),
            "--local".into(),
            "1".into(),
        ]);
        wait_for(
            "the cell's dac train and a checkpoint",
            Duration::from_secs(60),
            || {
                dac::runlock::holder(&cell).unwrap().is_some()
                    && checkpoint::latest_step(&cell).unwrap().is_some()
            },
        );
        let child_pid = dac::runlock::holder(&cell).unwrap().unwrap();
        assert_ne!(child_pid, sweep.id().to_string());
        // SAFETY: signals the sweep this test started.
        unsafe {
            libc::kill(sweep.id() as libc::pid_t, signal);
        }
        sweep.wait().unwrap();
        // The child goes too, and its lock with it.
        wait_for("the child to end", Duration::from_secs(20), || {
            dac::runlock::holder(&cell).unwrap().is_none()
        });
        let pid: libc::pid_t = child_pid.parse().unwrap();
        // SAFETY: signal 0 only asks whether the process exists.
        let alive = unsafe { libc::kill(pid, 0) } == 0
            && std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .is_ok_and(|s| !s.contains(") Z "));
        assert!(
            !alive,
            "signal {signal}: dac train {pid} outlived the sweep"
        );
    }
    // A locked cell is not touched by a sweep: it fails, naming the pid.
    let mut holder = spawn(&[
        "train".into(),
        "--resume".into(),
        "--out".into(),
        cell.to_str().unwrap().into(),
        "--threads".into(),
        "1".into(),
    ]);
    wait_for("the holder and its pid", Duration::from_secs(60), || {
        dac::runlock::holder(&cell)
            .unwrap()
            .is_some_and(|p| p.parse::<u32>().is_ok())
    });
    let o = dac(&["sweep", plan.to_str().unwrap(), "--local", "1"], &[]);
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success());
    assert!(e.contains(&format!("pid {}", holder.id())), "{e}");
    kill9(holder.id());
    holder.wait().unwrap();
}

/// A 300-step run with checkpoints at 100, 200, 300 (or halted).
fn run_to(d: &Path, data: &Path, name: &str, extra: &[&str]) -> (PathBuf, std::process::Output) {
    let cfg = small_config(d);
    let out = d.join(name);
    let o = dac_cmd(&train_args(data, &cfg, &out, 300, extra))
        .output()
        .unwrap();
    (out, o)
}

fn resume(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        "train",
        "--resume",
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "1",
    ];
    a.extend_from_slice(extra);
    dac(&a, &[])
}

#[test]
fn data_and_checkpoints_are_what_they_say() {
    let d = dir("run_folders", "verified");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let (full, o) = run_to(&d, &data, "full", &[]);
    ok(&o);

    // Another file with the same number of rows is refused on resume.
    let (stopped, o) = run_to(&d, &data, "other-data", &["--halt-at", "250"]);
    assert!(!o.status.success());
    let other = d.join("other.hdf5");
    {
        let mut raw = dac::data::load(&data).unwrap();
        for r in raw.rewards.iter_mut() {
            *r += 0.5;
        }
        dac::data::d4rl::write(&other, &raw, &Default::default()).unwrap();
    }
    let original = std::fs::read(&data).unwrap();
    std::fs::copy(&other, &data).unwrap();
    let e = fails(&resume(&stopped, &[]));
    assert!(
        e.contains("is not the data this run trained on") && e.contains("--allow-other-dataset"),
        "{e}"
    );
    ok(&resume(&stopped, &["--allow-other-dataset"]));
    std::fs::write(&data, &original).unwrap();

    // A damaged newest checkpoint falls back to the previous one with a
    // warning, and the run ends byte-identical to the uninterrupted one.
    for damage in ["truncate", "flip", "delete", "garble-latest"] {
        let (run, o) = run_to(
            &d,
            &data,
            &format!("damaged-{damage}"),
            &["--halt-at", "250"],
        );
        assert!(!o.status.success());
        assert_eq!(checkpoint::latest_step(&run).unwrap(), Some(200));
        let t = run.join("checkpoints/step-0000000200.safetensors");
        match damage {
            "truncate" => {
                let b = std::fs::read(&t).unwrap();
                std::fs::write(&t, &b[..b.len() / 2]).unwrap();
            }
            "flip" => {
                let mut b = std::fs::read(&t).unwrap();
                let n = b.len();
                for k in 0..1000 {
                    b[n - 1 - (k * 7) % (n / 2)] ^= 0x5a;
                }
                std::fs::write(&t, &b).unwrap();
            }
            "delete" => std::fs::remove_file(&t).unwrap(),
            _ => std::fs::write(run.join("checkpoints/latest"), "20x\n").unwrap(),
        }
        let o = resume(&run, &[]);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        ok(&o);
        if damage == "garble-latest" {
            assert!(err.contains("latest is missing or garbled"), "{err}");
        } else {
            assert!(
                err.contains("step 200 is not usable") && err.contains("using the one at step 100"),
                "{damage}: {err}"
            );
        }
        if damage == "flip" {
            assert!(err.contains("checksum"), "{err}");
        }
        for f in ["eval.csv", "metrics.csv"] {
            assert_eq!(read(&run.join(f)), read(&full.join(f)), "{damage}: {f}");
        }
        assert_eq!(
            std::fs::read(run.join("checkpoints/step-0000000300.safetensors")).unwrap(),
            std::fs::read(full.join("checkpoints/step-0000000300.safetensors")).unwrap(),
            "{damage}"
        );
    }
    // dac eval falls back the same way; none intact is an error.
    let run = d.join("damaged-flip");
    for s in [200, 300] {
        let t = run.join(format!("checkpoints/step-{s:010}.json"));
        if t.exists() {
            std::fs::write(&t, read(&t).replacen("\"eta\":", "\"eta\":1e-9+", 1)).unwrap();
        }
    }
    let e = fails(&dac(
        &["eval", "--run", run.to_str().unwrap(), "--episodes", "1"],
        &[],
    ));
    assert!(e.contains("no intact checkpoint"), "{e}");

    // A hand-edited config.toml is refused.
    let cfgp = full.join("config.toml");
    std::fs::write(&cfgp, read(&cfgp).replace("steps = 300", "steps = 3000")).unwrap();
    let e = fails(&resume(&full, &[]));
    assert!(e.contains("do not match their checksum"), "{e}");
    // ... and so is one whose checksum line was deleted as well.
    let text = read(&cfgp);
    let cut: String = text
        .lines()
        .filter(|l| !l.starts_with("# dac checksum "))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(cut, text);
    std::fs::write(&cfgp, cut).unwrap();
    let e = fails(&resume(&full, &[]));
    assert!(e.contains("its checksum line is missing"), "{e}");
}

#[test]
fn failed_starts_can_start_again() {
    let d = dir("run_folders", "failed-start");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    // Rejected before anything is written.
    let out = d.join("bad");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "gamma = 1.5\n").unwrap();
    let e = fails(
        &dac_cmd(&train_args(&data, &bad, &out, 300, &[]))
            .output()
            .unwrap(),
    );
    assert!(e.contains("`gamma` must be in [0, 1]"), "{e}");
    let e = fails(
        &dac_cmd(&train_args(&data, &cfg, &out, 300, &["--threads", "0"]))
            .output()
            .unwrap(),
    );
    assert!(e.contains("--threads must be at least 1"), "{e}");
    assert!(!out.exists(), "nothing written");
    // Killed before its first checkpoint: config.toml and the CSV headers.
    let run = d.join("killed");
    let mut c = spawn(&train_args(
        &data,
        &cfg,
        &run,
        300,
        &["--eval-every", "300"],
    ));
    wait_for("config.toml", Duration::from_secs(30), || {
        run.join("config.toml").exists()
    });
    kill9(c.id());
    c.wait().unwrap();
    assert_eq!(checkpoint::latest_step(&run).unwrap(), None);
    let e = fails(&resume(&run, &[]));
    assert!(
        e.contains("stopped before its first checkpoint") && e.contains("without --resume"),
        "{e}"
    );
    let o = ok(&dac_cmd(&train_args(&data, &cfg, &run, 300, &[]))
        .output()
        .unwrap());
    assert!(o.contains("starting again"), "{o}");
    let full = d.join("full");
    ok(&dac_cmd(&train_args(&data, &cfg, &full, 300, &[]))
        .output()
        .unwrap());
    assert_eq!(read(&run.join("eval.csv")), read(&full.join("eval.csv")));
}

#[test]
fn reports_keep_two_datasets_of_one_name_apart() {
    let d = dir("run_folders", "report");
    let cfg = small_config(&d);
    for (sub, task_seed) in [("a", 0), ("b", 1)] {
        let folder = d.join(sub);
        std::fs::create_dir_all(&folder).unwrap();
        let data = if task_seed == 0 {
            hopper_dataset(&folder, "hopper.hdf5")
        } else {
            task_dataset(&folder, dac::task::Task::Hopper, "hopper.hdf5", 1200)
        };
        let out = d.join("runs").join(sub);
        ok(&dac_cmd(&train_args(
            &data,
            &cfg,
            &out,
            100,
            &["--eval-every", "100"],
        ))
        .output()
        .unwrap());
    }
    // One unreadable run is listed, the report goes on.
    let broken = d.join("runs/broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("config.toml"), "not = [toml").unwrap();
    let o = dac(&["report", d.join("runs").to_str().unwrap()], &[]);
    let text = ok(&o);
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| hopper")).collect();
    assert_eq!(rows.len(), 2, "two datasets, two rows:\n{text}");
    assert!(rows[0] != rows[1]);
    assert!(
        text.contains("Unreadable runs") && text.contains("broken"),
        "{text}"
    );
}

#[test]
fn limits_and_messages_say_what_is_wrong() {
    let d = dir("run_folders", "limits");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let out = d.join("run");
    for (cfg, want) in [
        ("eta_max = inf\n", "`eta_max` must be finite"),
        ("hidden = 100000000\n", "more than this machine's"),
        ("batch_size = 100000000\n", "more than this machine's"),
    ] {
        let p = d.join("c.toml");
        std::fs::write(&p, cfg).unwrap();
        let e = fails(
            &dac_cmd(&train_args(&data, &p, &out, 300, &[]))
                .output()
                .unwrap(),
        );
        assert!(e.contains(want), "{cfg}: {e}");
    }
    let cfg = small_config(&d);
    let e = fails(
        &dac_cmd(&train_args(
            &data,
            &cfg,
            &out,
            300,
            &["--eval-episodes", "100000000"],
        ))
        .output()
        .unwrap(),
    );
    assert!(e.contains("100000000 evaluation environments"), "{e}");
    let e = fails(&dac(
        &[
            "collect",
            "--env",
            "hopper",
            "--rows",
            "100000000000",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    ));
    assert!(e.contains("more than this machine's"), "{e}");
    assert!(!out.exists());
    // More threads than cores: a warning, and the run goes on.
    let o = dac_cmd(&train_args(&data, &cfg, &out, 100, &["--threads", "64"]))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    ok(&o);
    assert!(err.contains("warning: --threads 64 is more than"), "{err}");
    // A plan of absurdly many seeds.
    let plan = write_plan(&d, &d.join("s"), &data, "seeds = 100000000\n", None);
    let e = fails(&dac(&["sweep", plan.to_str().unwrap(), "--dry-run"], &[]));
    assert!(e.contains("more than 10000 seeds"), "{e}");

    // Equal returns: the message names an option dac train has.
    let flat = d.join("flat.hdf5");
    let mut raw = dac::data::load(&data).unwrap();
    for r in raw.rewards.iter_mut() {
        *r = 0.0;
    }
    dac::data::d4rl::write(&flat, &raw, &Default::default()).unwrap();
    let flat_run = d.join("flat-run");
    let e = fails(
        &dac_cmd(&train_args(&flat, &cfg, &flat_run, 100, &[]))
            .output()
            .unwrap(),
    );
    assert!(e.contains("--reward-shaping"), "{e}");
    ok(&dac_cmd(&train_args(
        &flat,
        &cfg,
        &flat_run,
        100,
        &["--reward-shaping", "none"],
    ))
    .output()
    .unwrap());

    // A FIFO is not "an empty file".
    let fifo = d.join("pipe.hdf5");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: creates a FIFO at a path this test owns.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let e = fails(&dac(&["dataset", "info", fifo.to_str().unwrap()], &[]));
    assert!(e.contains("not a regular file"), "{e}");
    // Permission denied (meaningless for root, who reads everything).
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let locked = d.join("locked.hdf5");
        std::fs::copy(&data, &locked).unwrap();
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
        let e = fails(&dac(&["dataset", "info", locked.to_str().unwrap()], &[]));
        assert!(e.contains("permission denied"), "{e}");
    }
}

/// One bad file does not stop the others: a garbled `latest` in a sweep
/// cell (the cell resumes from its newest pair), a garbled summary.json in
/// a report (listed, left out).
#[test]
fn one_bad_file_does_not_stop_a_sweep_or_a_report() {
    let d = dir("run_folders", "one-bad");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let small: String = std::fs::read_to_string(small_config(&d)).unwrap();
    let plan = write_plan(
        &d,
        &d.join("runs"),
        &data,
        "seeds = 2\nsteps = 200\neval_every = 100\neval_episodes = 1\nenv = \"hopper\"\n",
        Some(&small),
    );
    // Seed 0 stopped after its step-100 checkpoint, its `latest` garbled.
    let cell0 = d.join("runs/hopper-medium-v2__seed=0");
    let o = dac(
        &["sweep", plan.to_str().unwrap(), "--local", "1"],
        &[(checkpoint::FAULT_VAR, "200:tensors")],
    );
    assert!(!o.status.success());
    std::fs::write(cell0.join("checkpoints/latest"), "garbage\n").unwrap();
    let dry = ok(&dac(&["sweep", plan.to_str().unwrap(), "--dry-run"], &[]));
    assert!(dry.contains("resume"), "{dry}");
    ok(&dac(
        &["sweep", plan.to_str().unwrap(), "--local", "1"],
        &[],
    ));
    for s in 0..2 {
        assert!(
            d.join(format!("runs/hopper-medium-v2__seed={s}/summary.json"))
                .exists()
        );
    }
    // A garbled summary.json: that run is listed, the other is reported.
    std::fs::write(cell0.join("summary.json"), "{not json").unwrap();
    let text = ok(&dac(&["report", d.join("runs").to_str().unwrap()], &[]));
    assert!(
        text.contains("Unreadable runs") && text.contains("seed=0"),
        "{text}"
    );
    assert!(
        text.lines().any(|l| l.starts_with("| hopper-medium-v2")),
        "{text}"
    );
}

#[test]
fn a_folder_holds_one_tools_run_and_its_files_stay_files() {
    let d = dir("run_folders", "one-tool");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let run = d.join("run");
    let args = train_args(&data, &cfg, &run, 100, &["--eval-every", "50"]);
    crate::support::train_halted(&args, 50);
    // `dac collect` (SAC or scripted) into a train run folder, and `dac
    // train` into a collect folder, are refused before any work.
    let before = read(&run.join("config.toml"));
    for env in ["hopper", "pen"] {
        let e = fails(&dac(
            &["collect", "--env", env, "--out", run.to_str().unwrap()],
            &[],
        ));
        assert!(
            e.contains("holds a dac train run (config.toml is there)"),
            "{e}"
        );
    }
    assert_eq!(read(&run.join("config.toml")), before);
    let collected = d.join("collected");
    std::fs::create_dir_all(&collected).unwrap();
    std::fs::write(collected.join("collect.json"), "{}").unwrap();
    let e = fails(&crate::support::train_output(
        &train_args(&data, &cfg, &collected, 100, &[]),
        &[],
    ));
    assert!(
        e.contains("holds a dac collect run (collect.json is there)"),
        "{e}"
    );
    assert!(!collected.join("config.toml").exists());

    // A directory where the newest checkpoint's JSON goes: named before any
    // training, with the command that clears it.
    let eval_before = read(&run.join("eval.csv"));
    let json = run.join("checkpoints/step-0000000050.json");
    std::fs::remove_file(&json).unwrap();
    std::fs::create_dir_all(json.join("x")).unwrap();
    let e = fails(&dac(
        &["train", "--resume", "--out", run.to_str().unwrap()],
        &[],
    ));
    assert!(
        e.contains("is a directory, where the run writes a file")
            && e.contains(&format!("rm -r '{}'", json.display())),
        "{e}"
    );
    assert_eq!(read(&run.join("eval.csv")), eval_before);
}

#[test]
fn every_dataset_a_run_trained_on_is_recorded() {
    let d = dir("run_folders", "dataset-history");
    let data = hopper_dataset(&d, "hopper-medium-v2.hdf5");
    // Other data of the same size: one reward changed.
    let other = d.join("other.hdf5");
    std::fs::copy(&data, &other).unwrap();
    {
        let f = hdf5::File::append(&other).unwrap();
        let ds = f.dataset("rewards").unwrap();
        let mut r: Vec<f32> = ds.read_raw().unwrap();
        r[0] += 1.0;
        ds.write_raw(&r).unwrap();
    }
    let cfg = small_config(&d);
    let settings = |out: &Path| dac::train::settings::read_config(out).unwrap().run;
    // A moved file (same fingerprint) resumes with --resume --dataset NEW.
    let moved_run = d.join("moved");
    crate::support::train_halted(
        &train_args(&data, &cfg, &moved_run, 100, &["--eval-every", "50"]),
        50,
    );
    let fp = settings(&moved_run).dataset_fingerprint.unwrap();
    let moved = d.join("elsewhere/hopper-medium-v2.hdf5");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&data, &moved).unwrap();
    let resume_with = |out: &Path, file: &Path, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--resume",
            "--out",
            out.to_str().unwrap(),
            "--dataset",
            file.to_str().unwrap(),
            "--threads",
            "1",
        ];
        a.extend_from_slice(extra);
        dac(&a, &[])
    };
    ok(&resume_with(&moved_run, &moved, &[]));
    let r = settings(&moved_run);
    assert_eq!(r.dataset, moved);
    let h: Vec<(u64, PathBuf, String)> = r
        .dataset_history
        .iter()
        .map(|u| (u.from_step, u.path.clone(), u.fingerprint.clone()))
        .collect();
    assert_eq!(
        h,
        vec![
            (0, data.clone(), fp.clone()),
            (50, moved.clone(), fp.clone())
        ]
    );
    let s = crate::support::summary(&moved_run);
    assert_eq!(s.datasets, r.dataset_history);
    std::fs::rename(&moved, &data).unwrap();

    // Other data: refused with advice that works, then recorded with
    // --allow-other-dataset.
    let mixed = d.join("mixed");
    crate::support::train_halted(
        &train_args(&data, &cfg, &mixed, 100, &["--eval-every", "50"]),
        50,
    );
    let e = fails(&resume_with(&mixed, &other, &[]));
    assert!(
        e.contains("is not the data this run trained on")
            && e.contains("pass --dataset with the file it trained on")
            && e.contains("--allow-other-dataset"),
        "{e}"
    );
    assert!(settings(&mixed).dataset_history.is_empty());
    ok(&resume_with(&mixed, &other, &["--allow-other-dataset"]));
    let r = settings(&mixed);
    assert_eq!(r.dataset_history.len(), 2);
    assert_eq!(r.dataset_history[1].from_step, 50);
    assert_eq!(r.dataset_history[1].path, other);
    assert_ne!(r.dataset_history[1].fingerprint, fp);
    assert_eq!(
        r.dataset_fingerprint.as_ref(),
        Some(&r.dataset_history[1].fingerprint)
    );
    assert_eq!(crate::support::summary(&mixed).datasets.len(), 2);
}
