//! A full disk, for real: a 256 kB tmpfs (mounted here, which needs root;
//! the test says so and passes without checking anything when it cannot
//! mount) filled to levels from full to nearly empty, then `dac train` and `dac record`
//! writing into it. Whatever the level, a failure is one line that names
//! the file being written (never a temporary name), says "No space left on
//! device" once, and holds no Debug dump of an error value; a recording
//! that fails leaves no video, sidecar or temporary behind.

use std::path::PathBuf;
use std::process::Command;

use crate::support::{self, dac, small_config, text, train_args};

/// A mounted tmpfs of `kb` kilobytes, unmounted when dropped.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    fn mount(dir: PathBuf, kb: u32) -> Option<Tmpfs> {
        std::fs::create_dir_all(&dir).unwrap();
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kb}k"), "tmpfs"])
            .arg(&dir)
            .output()
            .ok()?;
        o.status.success().then_some(Tmpfs { dir })
    }

    /// Empties the file system, then fills all but `free_kb` of it.
    fn fill_to(&self, total_kb: u32, free_kb: u32) {
        for e in std::fs::read_dir(&self.dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                std::fs::remove_dir_all(&p).unwrap();
            } else {
                std::fs::remove_file(&p).unwrap();
            }
        }
        let fill = vec![0u8; 1024 * (total_kb - free_kb) as usize];
        // A full disk may refuse the last pages: what fits is enough.
        let _ = std::fs::write(self.dir.join("fill"), &fill);
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

/// The checks on a failure's stderr.
fn one_plain_line(err: &str, what: &str) {
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{what}: {err}");
    let l = lines[0];
    assert_eq!(
        l.matches("No space left on device").count(),
        1,
        "{what}: {l}"
    );
    for bad in ["Custom {", "IoError(", "kind:", ".tmp"] {
        assert!(!l.contains(bad), "{what}: {l}");
    }
}

#[test]
fn a_full_disk_is_one_plain_line_naming_the_file() {
    const KB: u32 = 256;
    let d = support::dir("disk_full", "runs");
    let Some(fs) = Tmpfs::mount(d.join("mnt"), KB) else {
        eprintln!("disk_full: cannot mount a tmpfs (needs root); nothing checked");
        return;
    };
    let data = support::hopper_dataset(&d, "hopper-medium-v2.hdf5");
    let cfg = small_config(&d);
    let run = d.join("run");
    support::train_ok(&train_args(&data, &cfg, &run, 100, &[]));

    let mut failures = 0;
    // Levels from a full disk to room for a run's first files.
    for free in [0, 8, 24, 48, 96, 160] {
        fs.fill_to(KB, free);
        let out = fs.dir.join("run");
        let o = support::train_output(&train_args(&data, &cfg, &out, 100, &[]), &[]);
        if !o.status.success() {
            failures += 1;
            let err = text(&o.stderr);
            one_plain_line(&err, &format!("train, {free} kB free"));
            assert!(err.contains(&out.display().to_string()), "{err}");
        }
        for ext in ["gif", "mp4"] {
            fs.fill_to(KB, free);
            let video = fs.dir.join(format!("v.{ext}"));
            let o = dac(
                &[
                    "record",
                    "--run",
                    run.to_str().unwrap(),
                    "--out",
                    video.to_str().unwrap(),
                    "--episodes",
                    "1",
                    "--size",
                    "160x120",
                ],
                &[],
            );
            if !o.status.success() {
                failures += 1;
                let err = text(&o.stderr);
                one_plain_line(&err, &format!("record {ext}, {free} kB free"));
                assert!(err.contains(&fs.dir.display().to_string()), "{err}");
                let left: Vec<String> = std::fs::read_dir(&fs.dir)
                    .unwrap()
                    .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .filter(|n| n != "fill")
                    .collect();
                assert!(
                    left.is_empty(),
                    "record {ext}, {free} kB free: left {left:?}"
                );
            }
        }
    }
    // The levels cover both outcomes: full enough to fail, and free enough.
    assert!(failures > 0, "no level made a write fail");
}
