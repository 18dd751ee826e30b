//! `dac record` and the pictures behind it (docs/ALGORITHM.md section 13).
//!
//! - The camera is Gymnasium's: frames of the same states drawn by
//!   Gymnasium's own renderer (tests/python/render_reference.py, gymnasium
//!   1.4 and gymnasium-robotics 1.4.2 in the test venv over the same MuJoCo
//!   3.17 library and the same EGL) equal dac's pixel for pixel, for hopper, walker2d, halfcheetah (the
//!   point looked at following the body), pen and the kitchen; the antmaze
//!   view from above puts the goal ball where the goal is.
//! - A recording is the run's evaluation: the recorded episodes' returns
//!   are eval.csv's at the checkpoint's step, an episode of L steps has
//!   L + 1 frames, the caption of its last frame prints its return, the
//!   frames change while the body moves; the GIF decodes with that many
//!   frames and delays, the mp4's duration is frames / fps (ffprobe); the
//!   same command gives the same file.
//! - Bad requests are one line each: no checkpoint, a bandit folder, no
//!   renderer, no ffmpeg for an mp4, a bad size or format.

use crate::support;
use crate::support::{small_config, train_args};

use std::path::{Path, PathBuf};
use std::process::Command;

use dac::env::render::{Canvas, View, maze_goal_marker};
use dac::env::{AntMaze, Env, make_sim_envs};
use dac::record::Recording;
use dac::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use dac::task::maze::{AntMazeSpec, Flavour, Maze};
use dac::task::{EnvVersion, SimSpec, Task};
use dac::tensor::Rng;
use serde_json::{Value, json};

/// Pixels (of `w * h`) whose channels differ by more than `tol` somewhere.
fn differing(a: &[u8], b: &[u8], tol: u8) -> usize {
    assert_eq!(a.len(), b.len());
    a.chunks(3)
        .zip(b.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > tol))
        .count()
}

/// One parity case: `env` reset with seed 5, drawn, stepped `steps` times
/// with actions from a fixed generator, its state put in again, drawn
/// again. Returns the JSON case
/// for the reference and dac's two frames.
fn parity_case(
    d: &Path,
    name: &str,
    env_id: &str,
    kwargs: Value,
    mut env: Box<dyn Env>,
    follow: Option<usize>,
    steps: usize,
) -> (Value, Vec<(PathBuf, Vec<u8>)>) {
    let (w, h) = (160u32, 120u32);
    let mut canvas = Canvas::new(w, h).unwrap();
    let mut rng = Rng::new(11);
    env.reset(5);
    let mut frames = Vec::new();
    let mut mine = Vec::new();
    for k in 0..2 {
        if k == 1 {
            for _ in 0..steps {
                let a: Vec<f64> = (0..env.act_dim()).map(|_| rng.uniform(-1.0, 1.0)).collect();
                if env.step(&a).unwrap().done() {
                    break;
                }
            }
            // After a step MuJoCo's body positions are those before its
            // last integration (as in Gymnasium's episodes); the reference
            // puts the state in with set_state, which computes them anew:
            // so does this.
            let (q, v) = (env.qpos().to_vec(), env.qvel().to_vec());
            env.set_state(&q, &v).unwrap();
        }
        let rgb = env.draw(&mut canvas).unwrap().to_vec();
        assert_eq!(rgb.len(), (3 * w * h) as usize);
        let out = d.join(format!("{name}-{k}.gym.rgb"));
        let mut f = json!({"qpos": env.qpos(), "qvel": env.qvel(), "out": out});
        if env.task() == Task::Pen {
            f["target_quat"] = json!(env.snapshot().extra[..4]);
        }
        frames.push(f);
        std::fs::write(d.join(format!("{name}-{k}.dac.rgb")), &rgb).unwrap();
        mine.push((out, rgb));
    }
    let case = json!({"env_id": env_id, "kwargs": kwargs, "width": w, "height": h,
                      "follow": follow, "frames": frames});
    (case, mine)
}

fn locomotion(task: Task) -> Box<dyn Env> {
    let sim = SimSpec::Locomotion {
        task,
        version: EnvVersion::V4,
        max_episode_steps: 1000,
    };
    make_sim_envs(&sim, 1, 0).unwrap().pop().unwrap()
}

#[test]
fn frames_are_gymnasiums_pictures_of_the_same_states() {
    let d = support::dir("record", "parity");
    let kitchen = SimSpec::Kitchen(KitchenSpec::new(
        ManipFlavour::GymV1,
        &KITCHEN_COMPLETE_TASKS,
    ));
    let pen = SimSpec::Pen(PenSpec::new(ManipFlavour::GymV1));
    let tasks: Vec<String> = KITCHEN_COMPLETE_TASKS
        .iter()
        .map(|t| t.name().to_string())
        .collect();
    let cases = vec![
        parity_case(
            &d,
            "hopper",
            "Hopper-v4",
            json!({}),
            locomotion(Task::Hopper),
            Some(2),
            40,
        ),
        parity_case(
            &d,
            "walker2d",
            "Walker2d-v4",
            json!({}),
            locomotion(Task::Walker2d),
            Some(2),
            40,
        ),
        parity_case(
            &d,
            "halfcheetah",
            "HalfCheetah-v4",
            json!({}),
            locomotion(Task::Halfcheetah),
            Some(1),
            60,
        ),
        parity_case(
            &d,
            "pen",
            "AdroitHandPen-v1",
            json!({}),
            make_sim_envs(&pen, 1, 0).unwrap().pop().unwrap(),
            None,
            10,
        ),
        parity_case(
            &d,
            "kitchen",
            "FrankaKitchen-v1",
            json!({"tasks_to_complete": tasks}),
            make_sim_envs(&kitchen, 1, 0).unwrap().pop().unwrap(),
            None,
            5,
        ),
    ];
    let spec = d.join("spec.json");
    let list: Vec<&Value> = cases.iter().map(|(c, _)| c).collect();
    std::fs::write(&spec, serde_json::to_vec(&json!({"cases": list})).unwrap()).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = Command::new(root.join(".venv/bin/python"))
        .arg(root.join("tests/python/render_reference.py"))
        .arg(&spec)
        .current_dir(&d) // MuJoCo's Python bindings log warnings to ./MUJOCO_LOG.TXT
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (case, frames) in &cases {
        for (k, (gym_file, mine)) in frames.iter().enumerate() {
            let gym = std::fs::read(gym_file).unwrap();
            let n = mine.len() / 3;
            let off = differing(mine, &gym, 0);
            assert!(
                off == 0,
                "{} frame {k}: {off} of {n} pixels differ from Gymnasium's",
                case["env_id"]
            );
            // The picture is not empty: the scene has many colours.
            let distinct: std::collections::BTreeSet<&[u8]> = mine.chunks(3).collect();
            assert!(
                distinct.len() > 50,
                "{}: {} colours",
                case["env_id"],
                distinct.len()
            );
        }
        // The second state is a different picture (the body moved).
        let moved = differing(&frames[0].1, &frames[1].1, 8);
        assert!(moved > 50, "{}: {moved} pixels changed", case["env_id"]);
    }
}

#[test]
fn the_maze_is_seen_from_above_with_its_goal_marked() {
    for flavour in [Flavour::D4rlV2, Flavour::GymV4DiverseGr] {
        let spec = AntMazeSpec::new(Maze::Medium, flavour);
        let mut env = AntMaze::many(spec.clone(), 3, 1).unwrap().pop().unwrap();
        env.reset(4);
        let goal = env.goal();
        let (w, h) = (200u32, 200u32);
        let mut canvas = Canvas::new(w, h).unwrap();
        let rgb = env.draw(&mut canvas).unwrap().to_vec();
        // Red pixels: the goal ball (nothing else in the scene is red).
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (i, p) in rgb.chunks(3).enumerate() {
            if p[0] > 150 && p[1] < 90 && p[2] < 90 {
                sx += (i % w as usize) as f64;
                sy += (i / w as usize) as f64;
                n += 1.0;
            }
        }
        assert!(n > 20.0, "{flavour}: {n} red pixels");
        // Where the goal projects from straight above: +x right, +y up,
        // the scale of MuJoCo's 45 degree field of view at the ball's top.
        let view = View::maze_from_above(&spec);
        let look = view.lookat.unwrap();
        let ball = maze_goal_marker(goal);
        let depth = view.distance.unwrap() - ball.pos[2];
        let px_per_m = 0.5 * h as f64 / (depth * 22.5f64.to_radians().tan());
        let want_x = 0.5 * w as f64 + (goal[0] - look[0]) * px_per_m;
        let want_y = 0.5 * h as f64 - (goal[1] - look[1]) * px_per_m;
        let (cx, cy) = (sx / n, sy / n);
        assert!(
            (cx - want_x).abs() < 3.0 && (cy - want_y).abs() < 3.0,
            "{flavour}: the ball is drawn at ({cx:.1}, {cy:.1}), the goal {goal:?} is at \
             ({want_x:.1}, {want_y:.1})"
        );
        // The whole map is in the picture: its corner cells are inside.
        let (rows, cols) = spec.map.shape();
        for cell in [(0, 0), (rows - 1, cols - 1)] {
            let c = spec.cell_centre(cell);
            let x = 0.5 * w as f64 + (c[0] - look[0]) * px_per_m;
            let y = 0.5 * h as f64 - (c[1] - look[1]) * px_per_m;
            assert!(
                x > 0.0 && x < w as f64 && y > 0.0 && y < h as f64,
                "{cell:?}"
            );
        }
    }
}

/// A small trained hopper run (100 steps, evaluated at 100 with 2
/// episodes, seed 3), made once per test binary.
fn hopper_run() -> PathBuf {
    static RUN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let d = support::dir("record", "run");
        let data = support::hopper_dataset(&d, "hopper-random-v2.hdf5");
        let cfg = small_config(&d);
        let out = d.join("run");
        support::train_ok(&train_args(&data, &cfg, &out, 100, &[]));
        out
    })
    .clone()
}

fn record(args: &[&str], envs: &[(&str, &str)]) -> std::process::Output {
    let mut a = vec!["record"];
    a.extend_from_slice(args);
    support::dac(&a, envs)
}

/// The frames of a GIF as RGBA, with their delays.
fn gif_frames(path: &Path) -> Vec<(Vec<u8>, u16)> {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let mut out = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        out.push((f.buffer.to_vec(), f.delay));
    }
    out
}

#[test]
fn a_recording_is_the_runs_evaluation() {
    let run = hopper_run();
    let s = run.display().to_string();
    // Two episodes at 96x80, 25 frames/s, with `extra` flags.
    let two = |extra: &[&str]| {
        let mut args = vec!["--run", &s];
        args.extend("--episodes 2 --size 96x80 --fps 25 --threads 1".split(' '));
        args.extend_from_slice(extra);
        support::ok(&record(&args, &[]))
    };
    let o = two(&[]);
    let video = run.join("videos/step-100.gif");
    assert!(o.contains(&video.display().to_string()), "{o}");
    let rec: Recording =
        serde_json::from_slice(&std::fs::read(run.join("videos/step-100.json")).unwrap()).unwrap();
    assert_eq!(
        (rec.step, rec.width, rec.height, rec.fps),
        (100, 96, 80, 25)
    );
    assert_eq!(rec.played_fps, 25.0);
    // eval.csv's row at step 100 is these two episodes.
    let csv = std::fs::read_to_string(run.join("eval.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<f64> = csv
        .lines()
        .find(|l| l.starts_with("100,"))
        .unwrap()
        .split(',')
        .map(|c| c.parse().unwrap())
        .collect();
    let col = |name: &str| row[head.iter().position(|h| *h == name).unwrap()];
    let r: Vec<f64> = rec.episodes.iter().map(|e| e.ret).collect();
    assert_eq!(col("min_return"), r[0].min(r[1]));
    assert_eq!(col("max_return"), r[0].max(r[1]));
    assert!((col("mean_return") - 0.5 * (r[0] + r[1])).abs() < 1e-9);
    // ... and `dac eval --json`'s episodes, seed for seed.
    let ev: Value = serde_json::from_str(&support::ok(&support::dac(
        &["eval", "--run", &s, "--json", "--threads", "1"],
        &[],
    )))
    .unwrap();
    for (k, e) in rec.episodes.iter().enumerate() {
        assert_eq!(ev["eval"]["episodes"][k]["seed"].as_u64().unwrap(), e.seed);
        assert_eq!(ev["eval"]["episodes"][k]["ret"].as_f64().unwrap(), e.ret);
    }
    // L + 1 frames per episode, back to back; the last caption's return.
    let mut first = 0;
    for e in &rec.episodes {
        assert_eq!(e.frames, e.length + 1);
        assert_eq!(e.first_frame, first);
        first += e.frames;
        let text = e.last_caption.join(" | ");
        assert!(text.contains(&format!("step {}", e.length)), "{text}");
        assert!(text.contains(&format!("return {:.2}", e.ret)), "{text}");
    }
    assert_eq!(rec.frames, first);
    let frames = gif_frames(&video);
    assert_eq!(frames.len(), rec.frames);
    assert!(
        frames
            .iter()
            .all(|(f, delay)| f.len() == 4 * 96 * 80 && *delay == 4)
    );
    // Below the caption the picture changes from frame to frame while the
    // hopper moves (within an episode).
    for e in &rec.episodes {
        for k in e.first_frame + 1..e.first_frame + e.frames {
            let lower = |f: &[u8]| f[4 * 96 * 40..].to_vec();
            let changed = lower(&frames[k].0)
                .chunks(4)
                .zip(lower(&frames[k - 1].0).chunks(4))
                .filter(|(a, b)| a != b)
                .count();
            assert!(changed > 0, "frame {k} equals the one before");
        }
    }
    // Same command, same file.
    let again = run.join("again.gif");
    two(&["--out", again.to_str().unwrap()]);
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(&video).unwrap()
    );
    // Without shadows: the same episodes, other pictures (into a folder
    // that did not exist).
    let plain = run.join("new/folder/plain.gif");
    two(&["--no-shadows", "--out", plain.to_str().unwrap()]);
    let rec2: Recording =
        serde_json::from_slice(&std::fs::read(run.join("new/folder/plain.json")).unwrap()).unwrap();
    assert_eq!(rec2.episodes, rec.episodes);
    let plain = gif_frames(&plain);
    assert_eq!(plain.len(), frames.len());
    assert_ne!(plain[0].0, frames[0].0);
}

#[test]
fn an_mp4_lasts_frames_over_fps() {
    let run = hopper_run();
    let out = run.join("clip.mp4");
    let seed = "17";
    support::ok(&record(
        &[
            "--run",
            run.to_str().unwrap(),
            "--seed",
            seed,
            "--size",
            "64x48",
            "--fps",
            "20",
            "--threads",
            "1",
            "--no-caption",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    ));
    let rec: Recording =
        serde_json::from_slice(&std::fs::read(run.join("clip.json")).unwrap()).unwrap();
    assert_eq!(rec.episodes[0].seed, 17);
    assert!(rec.episodes[0].last_caption.is_empty());
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=nb_read_frames,width,height,duration",
        ])
        .args(["-of", "json"])
        .arg(&out)
        .output()
        .expect("ffprobe (scripts/setup.sh --tests installs ffmpeg)");
    assert!(
        probe.status.success(),
        "{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let v: Value = serde_json::from_slice(&probe.stdout).unwrap();
    let st = &v["streams"][0];
    let frames: usize = st["nb_read_frames"].as_str().unwrap().parse().unwrap();
    let duration: f64 = st["duration"].as_str().unwrap().parse().unwrap();
    assert_eq!(
        (st["width"].as_u64(), st["height"].as_u64()),
        (Some(64), Some(48))
    );
    assert_eq!(frames, rec.frames);
    assert!(
        (duration - rec.frames as f64 / 20.0).abs() < 1e-6,
        "{duration} s for {} frames",
        rec.frames
    );
}

#[test]
fn bad_requests_are_one_line_each() {
    let run = hopper_run();
    let s = run.to_str().unwrap();
    let d = support::dir("record", "bad");
    let line = |args: &[&str], envs: &[(&str, &str)], want: &str| {
        let e = support::fails(&record(args, envs));
        assert!(e.contains(want), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    };
    // A run folder without a checkpoint.
    let bare = d.join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(run.join("config.toml"), bare.join("config.toml")).unwrap();
    line(&["--run", bare.to_str().unwrap()], &[], "no checkpoint");
    // A bandit folder.
    let bandit = d.join("bandit");
    support::ok(&support::dac(
        &[
            "bandit",
            "--steps",
            "20",
            "--learners",
            "bc",
            "--threads",
            "1",
            "--out",
            bandit.to_str().unwrap(),
        ],
        &[],
    ));
    line(&["--run", bandit.to_str().unwrap()], &[], "dac bandit");
    // No EGL vendor: no renderer; no ffmpeg for an mp4. Neither leaves a file.
    for (file, env, want) in [
        (
            "x.gif",
            ("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/egl.json"),
            "no offscreen OpenGL renderer",
        ),
        ("x.mp4", ("PATH", "/nonexistent"), "ffmpeg"),
    ] {
        let out = d.join(file);
        let args = [
            "--run",
            s,
            "--size",
            "32x32",
            "--out",
            out.to_str().unwrap(),
        ];
        line(&args, &[env], want);
        assert!(!out.exists());
    }
    let mp4 = d.join("x.mp4");
    let stray: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
    line(&["--run", s, "--size", "480"], &[], "WIDTHxHEIGHT");
    line(
        &["--run", s, "--format", "avi"],
        &[],
        "unknown video format",
    );
    line(
        &[
            "--run",
            s,
            "--format",
            "gif",
            "--out",
            mp4.to_str().unwrap(),
        ],
        &[],
        "has the extension .mp4",
    );
    line(
        &["--run", s, "--format", "mp4", "--size", "33x32"],
        &[],
        "even width",
    );
    line(&["--run", s, "--episodes", "0"], &[], "--episodes");
    line(
        &["--run", d.join("none").to_str().unwrap()],
        &[],
        "no such run directory",
    );
}

/// The files in `d` whose names start with a dot and hold `.tmp`.
fn temporaries(d: &Path) -> Vec<String> {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.contains(".tmp"))
        .collect()
}

#[test]
fn record_writes_only_new_files_or_its_own() {
    let run = hopper_run();
    let s = run.to_str().unwrap();
    let d = support::dir("record", "own-files");
    let small = |out: &Path, extra: &[&str]| {
        let mut a = vec!["--run", s, "--size", "32x32", "--threads", "1"];
        a.extend(["--no-shadows", "--out", out.to_str().unwrap()]);
        a.extend_from_slice(extra);
        record(&a, &[])
    };
    let refused = |out: &Path, extra: &[&str], want: &str| {
        let e = support::fails(&small(out, extra));
        assert!(e.contains(want), "{}: {e}", out.display());
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    };
    // A run's own files and a checkpoint (through the sidecar), a dataset
    // and any file dac record did not write stay as they were.
    let guarded = [
        run.join("config.toml"),
        run.join("eval.csv"),
        run.join("checkpoints/step-0000000100.json"),
        run.join("checkpoints/step-0000000100.safetensors"),
    ];
    let before: Vec<Vec<u8>> = guarded.iter().map(|p| std::fs::read(p).unwrap()).collect();
    refused(&run.join("config.toml"), &[], "ends in .gif or .mp4");
    refused(&run.join("eval.csv"), &["--force"], "ends in .gif or .mp4");
    refused(
        &run.join("checkpoints/step-0000000100.gif"),
        &["--force"],
        "never writes into a checkpoints/ folder",
    );
    refused(
        &run.join("summary.gif"),
        &[],
        "the name of a run's own file",
    );
    let data = d.join("mine.gif");
    std::fs::write(&data, b"not a recording").unwrap();
    refused(&data, &["--force"], "is not a recording of dac record");
    let json = d.join("notes.json");
    std::fs::write(&json, b"{\"mine\": 1}").unwrap();
    refused(
        &d.join("notes.mp4"),
        &["--force"],
        "is not a recording of dac record",
    );
    refused(&d.join("x.webm"), &[], "ends in .gif or .mp4");
    // A directory, refused before rendering.
    let folder = d.join("folder.gif");
    std::fs::create_dir_all(&folder).unwrap();
    refused(&folder, &[], "is a directory");
    for (p, b) in guarded.iter().zip(&before) {
        assert_eq!(&std::fs::read(p).unwrap(), b, "{}", p.display());
    }
    assert_eq!(std::fs::read(&data).unwrap(), b"not a recording");
    assert_eq!(std::fs::read(&json).unwrap(), b"{\"mine\": 1}");

    // Its own earlier video: only with --force. A leftover temporary file
    // of a killed recording (a pid that no longer runs) is cleaned up.
    let video = d.join("clip.gif");
    let stale = d.join(format!(".clip.gif.tmp{}.gif", u32::MAX - 1));
    std::fs::write(&stale, b"half a gif").unwrap();
    let out = support::ok(&small(&video, &[]));
    assert!(
        out.contains("recording up to 1001 frames of 32x32"),
        "{out}"
    );
    assert!(!stale.exists());
    let first = std::fs::read(&video).unwrap();
    refused(&video, &[], "holds an earlier recording");
    // An mp4 of the same name would take the GIF's sidecar.
    refused(
        &d.join("clip.mp4"),
        &["--force"],
        "is the sidecar of another recording",
    );
    support::ok(&small(&video, &["--force", "--seed", "5"]));
    assert_ne!(std::fs::read(&video).unwrap(), first);
    let rec: Recording =
        serde_json::from_slice(&std::fs::read(d.join("clip.json")).unwrap()).unwrap();
    assert_eq!(rec.episodes[0].seed, 5);
    assert!(temporaries(&d).is_empty(), "{:?}", temporaries(&d));
}

#[test]
fn record_bounds_its_work_and_stops_cleanly_on_sigterm() {
    let run = hopper_run();
    let s = run.to_str().unwrap();
    let d = support::dir("record", "bounds");
    let out = d.join("v.gif");
    let o = out.to_str().unwrap();
    for (args, want) in [
        (
            vec!["--episodes", "18446744073709551615"],
            "--episodes 18446744073709551615: must be in 1..=1000",
        ),
        (vec!["--episodes", "4294967296"], "must be in 1..=1000"),
        (vec!["--episodes", "100000000"], "must be in 1..=1000"),
        (
            vec!["--episodes", "500"],
            "500 episodes of up to 1000 steps are up to 500500 frames, more than the 200000",
        ),
        (
            vec!["--episodes", "20", "--size", "4096x4096"],
            "fewer --episodes or a smaller --size",
        ),
        (
            vec!["--fps", "60"],
            "--fps 60: a GIF plays at most 50 frames per second",
        ),
    ] {
        let mut a = vec!["--run", s, "--out", o];
        a.extend_from_slice(&args);
        let t = std::time::Instant::now();
        let e = support::fails(&record(&a, &[]));
        assert!(e.contains(want), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(
            t.elapsed().as_secs() < 30,
            "{args:?} took {:?}",
            t.elapsed()
        );
    }
    assert!(!out.exists());
    // SIGTERM while frames are drawn: a non-zero exit, no video, no
    // temporary file.
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["record", "--run", s, "--out", o, "--episodes", "50"])
        .args(["--size", "64x64", "--threads", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while temporaries(&d).is_empty() {
        assert!(t.elapsed().as_secs() < 60, "no temporary file appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: signals the child this test started.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    let res = child.wait_with_output().unwrap();
    assert!(!res.status.success());
    let e = support::text(&res.stderr);
    assert!(e.contains("stopped by SIGTERM"), "{e}");
    assert!(!out.exists());
    assert!(!d.join("v.json").exists());
    assert!(temporaries(&d).is_empty(), "{:?}", temporaries(&d));
}

/// A GIF asked for a rate its hundredths of a second cannot hold says the
/// rate it plays at, and records that rate in its sidecar.
#[test]
fn a_gif_says_the_rate_it_plays_at() {
    let run = hopper_run();
    let out = support::dir("record", "rate").join("v.gif");
    let stdout = support::ok(&record(
        &[
            "--run",
            run.to_str().unwrap(),
            "--size",
            "64x48",
            "--episodes",
            "1",
            "--fps",
            "30",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    ));
    assert!(
        stdout.contains("--fps 30 plays at 33.33 frames per second"),
        "{stdout}"
    );
    let rec: Recording =
        serde_json::from_slice(&std::fs::read(out.with_extension("json")).unwrap()).unwrap();
    assert_eq!((rec.fps, rec.played_fps), (30, 100.0 / 3.0));
}
