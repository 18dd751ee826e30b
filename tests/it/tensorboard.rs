//! TensorBoard event files read back with TensorBoard's own reader
//! (tests/python/read_events.py, tensorboard 2.20 in the test venv): every
//! scalar equals its metrics.csv / eval.csv / online.csv row; a run stopped
//! and resumed reads as one curve (steps strictly increasing, none
//! repeated, the same values as the uninterrupted run); a truncated or
//! damaged file is read up to the damage (the reader checks the CRCs);
//! `--no-tensorboard` writes none and changes no other file.

use crate::support;
use crate::support::{small_config, train_args};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// `tag -> [(step, value)]` as TensorBoard reads `file`.
pub(crate) type Scalars = BTreeMap<String, Vec<(u64, f64)>>;

/// Reads `file` with TensorBoard's loader (scratch files in `d`).
pub(crate) fn read(file: &Path, d: &Path) -> Scalars {
    let out = d.join("events.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_events.py");
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let o = Command::new(py)
        .arg(script)
        .arg(file)
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["version"], "brain.Event:2");
    v["scalars"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, rows)| {
            let rows = rows
                .as_array()
                .unwrap()
                .iter()
                .map(|r| (r[0].as_u64().unwrap(), r[1].as_f64().unwrap()))
                .collect();
            (k.clone(), rows)
        })
        .collect()
}

/// The one event file of a run folder.
pub(crate) fn event_file(run: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(run)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        })
        .collect();
    assert_eq!(files.len(), 1, "{}: {files:?}", run.display());
    files[0].clone()
}

/// A CSV file's columns by name: `name -> [(step, value)]` (empty cells
/// skipped).
fn csv_columns(path: &Path, step_col: &str) -> Scalars {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let s = head.iter().position(|h| *h == step_col).unwrap();
    let mut cols: Scalars = BTreeMap::new();
    for l in lines {
        let cells: Vec<&str> = l.split(',').collect();
        let step: u64 = cells[s].parse().unwrap();
        for (h, c) in head.iter().zip(&cells) {
            if *h != step_col && !c.is_empty() {
                cols.entry(h.to_string())
                    .or_default()
                    .push((step, c.parse().unwrap()));
            }
        }
    }
    cols
}

/// Every CSV column's rows equal the event file's scalars under `prefix/`
/// (as float32, TensorBoard's scalar type).
fn same_as_csv(ev: &Scalars, csv: &Scalars, prefix: &str, what: &str) {
    for (col, rows) in csv {
        let tag = format!("{prefix}/{col}");
        let got = ev.get(&tag).unwrap_or_else(|| panic!("{what}: no {tag}"));
        let want: Vec<(u64, f64)> = rows.iter().map(|&(s, v)| (s, v as f32 as f64)).collect();
        assert_eq!(got, &want, "{what}: {tag}");
    }
}

#[test]
fn event_files_hold_the_csv_scalars_and_resume_as_one_curve() {
    let d = support::dir("tensorboard", "resume");
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let extra = ["--finetune-at", "200", "--buffer-size", "5000"];
    let full = d.join("full");
    support::train_ok(&train_args(&data, &cfg, &full, 300, &extra));
    let stopped = d.join("stopped");
    support::train_halted(&train_args(&data, &cfg, &stopped, 300, &extra), 250);
    support::train_resumed(&stopped);
    let ev_full = read(&event_file(&full), &d);
    let ev = read(&event_file(&stopped), &d);
    for (tag, rows) in &ev {
        assert!(
            rows.windows(2).all(|w| w[0].0 < w[1].0),
            "{tag}: steps strictly increasing after the resume: {rows:?}"
        );
    }
    // One curve: the same steps and values as the uninterrupted run.
    assert_eq!(ev, ev_full);
    same_as_csv(
        &ev,
        &csv_columns(&stopped.join("metrics.csv"), "step"),
        "train",
        "metrics",
    );
    same_as_csv(
        &ev,
        &csv_columns(&stopped.join("eval.csv"), "step"),
        "eval",
        "eval",
    );
    let online = csv_columns(&stopped.join("online.csv"), "step");
    assert!(
        !online["return"].is_empty(),
        "the online phase ended episodes"
    );
    for (col, tag) in [
        ("return", "online/return"),
        ("normalized_score", "online/normalized_score"),
        ("length", "online/length"),
        ("terminated", "online/terminated"),
    ] {
        let want: Vec<(u64, f64)> = online[col]
            .iter()
            .map(|&(s, v)| (s, v as f32 as f64))
            .collect();
        assert_eq!(ev[tag], want, "{tag}");
    }
    assert_eq!(
        ev["train/critic_loss"].len(),
        6,
        "log every 50 of 300 steps"
    );
    assert_eq!(ev["eval/normalized_score"].len(), 3);
}

#[test]
fn a_truncated_or_damaged_event_file_is_read_up_to_the_damage() {
    let d = support::dir("tensorboard", "damage");
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let out = d.join("run");
    support::train_ok(&train_args(&data, &cfg, &out, 200, &[]));
    let file = event_file(&out);
    let all = read(&file, &d);
    let count = |s: &Scalars| s.values().map(Vec::len).sum::<usize>();
    let bytes = std::fs::read(&file).unwrap();
    // Cut inside the last record: every scalar but that one.
    let cut = d.join("cut.tfevents");
    std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
    assert_eq!(count(&read(&cut, &d)), count(&all) - 1);
    // A flipped payload byte in the middle: the reader's CRC check stops
    // it there, with the scalars before it intact.
    let bad = d.join("bad.tfevents");
    let mut b = bytes.clone();
    let mid = b.len() / 2;
    b[mid] ^= 0xff;
    std::fs::write(&bad, &b).unwrap();
    let before = read(&bad, &d);
    let n = count(&before);
    assert!(n > 0 && n < count(&all), "{n} of {}", count(&all));
    for (tag, rows) in &before {
        assert_eq!(&all[tag][..rows.len()], &rows[..], "{tag}");
    }
}

#[test]
fn no_tensorboard_writes_none_and_changes_nothing_else() {
    let d = support::dir("tensorboard", "off");
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let on = d.join("on");
    let off = d.join("off");
    support::train_ok(&train_args(&data, &cfg, &on, 200, &[]));
    support::train_ok(&train_args(&data, &cfg, &off, 200, &["--no-tensorboard"]));
    let names = |r: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(r)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let with: Vec<String> = names(&on)
        .into_iter()
        .filter(|n| !n.starts_with("events.out.tfevents."))
        .collect();
    assert_eq!(names(&off), with, "the same files but the event file");
    for f in ["metrics.csv", "eval.csv", "curve.png", "config.toml"] {
        assert_eq!(
            std::fs::read(on.join(f)).unwrap(),
            std::fs::read(off.join(f)).unwrap(),
            "{f}"
        );
    }
    let ck = |r: &Path| dac::train::checkpoint::load_latest(r).unwrap();
    assert_eq!(ck(&on).agent, ck(&off).agent);
    for f in std::fs::read_dir(on.join("checkpoints")).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "safetensors") {
            let q = off.join("checkpoints").join(p.file_name().unwrap());
            assert_eq!(
                std::fs::read(&p).unwrap(),
                std::fs::read(&q).unwrap(),
                "{}",
                p.display()
            );
        }
    }
}

#[test]
fn a_resume_without_its_event_file_rebuilds_it_from_the_csvs() {
    let d = support::dir("tensorboard", "lost");
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    // Gone, damaged in the middle, replaced by another run's intact file
    // of the same length, or never written (--no-tensorboard at the
    // start): the resumed run's one event file holds the whole curve,
    // every scalar equal to its CSV row, and says why on stderr.
    for case in ["gone", "damaged", "foreign", "never"] {
        let out = d.join(case);
        let mut args = train_args(&data, &cfg, &out, 200, &[]);
        if case == "never" {
            args.push("--no-tensorboard".into());
        }
        support::train_halted(&args, 150);
        match case {
            "gone" => std::fs::remove_file(event_file(&out)).unwrap(),
            "damaged" => {
                let f = event_file(&out);
                let mut b = std::fs::read(&f).unwrap();
                let mid = b.len() / 2;
                b[mid] ^= 0xff;
                std::fs::write(&f, b).unwrap();
            }
            "foreign" => {
                let other = d.join("other");
                support::train_halted(&train_args(&data, &cfg, &other, 200, &["--seed", "1"]), 150);
                let theirs = std::fs::read(event_file(&other)).unwrap();
                let f = event_file(&out);
                assert_eq!(theirs.len(), std::fs::read(&f).unwrap().len());
                std::fs::write(&f, theirs).unwrap();
            }
            _ => {}
        }
        let o = support::dac(
            &[
                "train",
                "--resume",
                "--out",
                out.to_str().unwrap(),
                "--threads",
                "1",
            ],
            &[],
        );
        let err = support::text(&o.stderr);
        assert!(o.status.success(), "{case}: {err}");
        match case {
            "gone" => assert!(
                err.contains("is gone") && err.contains("rebuilt from"),
                "{err}"
            ),
            "damaged" => {
                assert!(
                    err.contains("is damaged") && err.contains("damaged-events."),
                    "{err}"
                )
            }
            "foreign" => assert!(
                err.contains("is not the event file this run wrote")
                    && err.contains("foreign-events."),
                "{err}"
            ),
            _ => assert!(!err.contains("warning"), "{err}"),
        }
        let ev = read(&event_file(&out), &d);
        assert_eq!(
            ev["train/critic_loss"]
                .iter()
                .map(|r| r.0)
                .collect::<Vec<_>>(),
            [50, 100, 150, 200],
            "{case}"
        );
        same_as_csv(
            &ev,
            &csv_columns(&out.join("metrics.csv"), "step"),
            "train",
            case,
        );
        same_as_csv(
            &ev,
            &csv_columns(&out.join("eval.csv"), "step"),
            "eval",
            case,
        );
    }
}
