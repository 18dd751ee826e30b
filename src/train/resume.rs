//! What a start or `--resume` checks and repairs in a run folder before
//! training (see [`crate::train`] for the files): no directory where the
//! run writes a file, the data against the fingerprint it trained on (with
//! moves and changes recorded in `config.toml`'s dataset history), and the
//! TensorBoard event file, rebuilt from the CSV files when it is gone or
//! damaged.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::checkpoint::{self, LoopState};
use super::protocol::Spelling;
use super::run::START_FILES;
use super::settings::{RunConfig, TrainArgs, config_text, given_task, read_config};
use super::sim::parse_flavour;
use crate::atomic::write_atomic;
use crate::data::Transitions;
use crate::task::{EnvVersion, Task};
use crate::tboard::EventFile;

/// Fails if a directory stands where the run writes one of its files (its
/// start files, event files, `checkpoints/latest` and the checkpoint
/// pairs), naming it: a checkpoint could never be written there, so the
/// run would retrain from an older one and fail again at every save.
pub(super) fn refuse_directories_at_file_paths(out: &Path) -> Result<()> {
    let mut paths: Vec<PathBuf> = START_FILES.iter().map(|f| out.join(f)).collect();
    let entries = |dir: &Path| -> Result<Vec<PathBuf>> {
        match std::fs::read_dir(dir) {
            Ok(rd) => Ok(rd.flatten().map(|e| e.path()).collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(e).with_context(|| format!("reading {}", dir.display())),
        }
    };
    let named =
        |p: &Path, f: &dyn Fn(&str) -> bool| p.file_name().and_then(|n| n.to_str()).is_some_and(f);
    paths.extend(
        entries(out)?
            .into_iter()
            .filter(|p| named(p, &|n| n.starts_with(crate::tboard::FILE_PREFIX))),
    );
    let ck = checkpoint::checkpoint_dir(out);
    if ck.exists() && !ck.is_dir() {
        bail!(
            "{}: a file stands where the run keeps its checkpoints folder: move it away and run \
             again",
            ck.display()
        );
    }
    paths.push(ck.join("latest"));
    paths.extend(
        entries(&ck)?
            .into_iter()
            .filter(|p| named(p, &|n| n.starts_with("step-"))),
    );
    if let Some(p) = paths.iter().find(|p| p.is_dir()) {
        bail!(
            "{}: is a directory, where the run writes a file; remove it (rm -r '{}') and run again",
            p.display(),
            p.display()
        );
    }
    Ok(())
}

/// On `--resume`: the data loaded (`cfg.run.dataset`, the recorded file or
/// `--dataset`) checked against the fingerprint the run trained on. The
/// same data at a new path (a moved file) is accepted; other data only with
/// `--allow-other-dataset`. Either change is recorded in `config.toml`'s
/// dataset history from `step` on ([`RunSettings::use_dataset`]).
pub(super) fn resume_dataset(
    args: &TrainArgs,
    out: &Path,
    cfg: &mut RunConfig,
    data: &Transitions,
    step: u64,
) -> Result<()> {
    let got = data.fingerprint();
    let path = args
        .dataset
        .clone()
        .unwrap_or_else(|| cfg.run.dataset.clone());
    let run = &cfg.run;
    if let Some(want) = &run.dataset_fingerprint
        && got != *want
        && !args.allow_other_dataset
    {
        bail!(
            "{}: {} is not the data this run trained on (fingerprint {got}, the run's {want}): \
             pass --dataset with the file it trained on (wherever it is now), or add \
             --allow-other-dataset to go on with this one (recorded in config.toml)",
            out.display(),
            path.display()
        );
    }
    let before = cfg.run.clone();
    cfg.run.use_dataset(step, &path, &got);
    if cfg.run != before {
        write_atomic(&out.join("config.toml"), config_text(cfg)?.as_bytes())?;
        if !args.quiet {
            println!(
                "{}: trains on {} from step {step} on (recorded in config.toml)",
                out.display(),
                cfg.run.dataset.display()
            );
        }
    }
    Ok(())
}

/// The event file a resumed run appends to: its own, cut to the
/// checkpoint's length, when that part is intact (every record's CRCs);
/// otherwise (gone, damaged, or a run started with `--no-tensorboard`) a
/// new one rebuilt from the CSV files, which are the run's record, up to
/// the checkpoint, so TensorBoard still shows the whole curve. A damaged
/// file is kept aside as `damaged-events.*` (a name TensorBoard does not
/// read), and a warning says what happened.
pub(super) fn resume_events(out: &Path, state: &mut LoopState, quiet: bool) -> Result<EventFile> {
    let old = state.events_file.as_ref().map(|n| out.join(n));
    // A file that cannot be resumed is kept aside under `<kind>-events.*`
    // (a name TensorBoard does not read).
    let set_aside = |p: &Path, kind: &str| -> Result<PathBuf> {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        match name
            .as_deref()
            .and_then(|n| n.strip_prefix(crate::tboard::FILE_PREFIX))
        {
            Some(rest) => {
                let aside = out.join(format!("{kind}-events.{rest}"));
                std::fs::rename(p, &aside)
                    .with_context(|| format!("moving {} aside", p.display()))?;
                Ok(aside)
            }
            None => Ok(p.to_path_buf()),
        }
    };
    let problem = match &old {
        None => None,
        Some(p) if !p.exists() => Some(format!("{} is gone", p.display())),
        Some(p) => match crate::tboard::check_records(p, state.events_len) {
            Ok(hash) if state.events_hash.as_ref().is_none_or(|h| *h == hash) => {
                return EventFile::resume(p.clone(), state.events_len);
            }
            Ok(_) => {
                let aside = set_aside(p, "foreign")?;
                Some(format!(
                    "{} is not the event file this run wrote (its first {} bytes differ from \
                     the checkpoint's record of them; kept as {})",
                    p.display(),
                    state.events_len,
                    aside.display()
                ))
            }
            Err(e) => {
                let aside = set_aside(p, "damaged")?;
                Some(format!("{e:#} (kept as {})", aside.display()))
            }
        },
    };
    let mut ev = EventFile::create(out)?;
    rebuild_events(out, state, &mut ev)?;
    if let Some(why) = problem
        && !quiet
    {
        eprintln!(
            "warning: {why}; {} rebuilt from metrics.csv, eval.csv and online.csv up to the \
             checkpoint (resume with --no-tensorboard to write none)",
            ev.name()
        );
    }
    state.events_file = Some(ev.name());
    Ok(ev)
}

/// Writes the scalars of the CSV rows a checkpoint holds (the first
/// `metrics_len`, `eval_len` and `online_len` bytes of the files) to `ev`,
/// under the tags the run writes them with: `train/<column>`,
/// `eval/<column>`, `online/<column>` (the episode number and empty cells
/// left out).
fn rebuild_events(out: &Path, state: &LoopState, ev: &mut EventFile) -> Result<()> {
    for (file, len, prefix) in [
        ("metrics.csv", state.metrics_len, "train"),
        ("eval.csv", state.eval_len, "eval"),
        ("online.csv", state.online_len, "online"),
    ] {
        if len == 0 {
            continue;
        }
        let p = out.join(file);
        let bytes = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
        let text = String::from_utf8_lossy(&bytes[..(len as usize).min(bytes.len())]).into_owned();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        for l in lines {
            let cells: Vec<&str> = l.split(',').collect();
            let Some(step) = cells.first().and_then(|c| c.parse::<u64>().ok()) else {
                continue;
            };
            let scalars: Vec<(String, f64)> = head
                .iter()
                .zip(&cells)
                .skip(1)
                .filter(|(h, c)| **h != "episode" && !c.is_empty())
                .filter_map(|(h, c)| c.parse::<f64>().ok().map(|v| (format!("{prefix}/{h}"), v)))
                .collect();
            ev.scalars(step, &scalars)?;
        }
    }
    Ok(())
}

/// With `--resume`: the saved settings, checked against any option given.
pub(crate) fn resolve_resume(args: &TrainArgs, out: &Path) -> Result<RunConfig> {
    let cfg = read_config(out)?;
    let r = &cfg.run;
    let differs = |name: &str| {
        anyhow::anyhow!(
            "--resume: {name} differs from the run's {} (leave it out to use the saved value)",
            out.join("config.toml").display()
        )
    };
    if let Some(e) = &args.env
        && given_task(e)? != r.env
    {
        return Err(differs("--env"));
    }
    if let Some(m) = &args.maze
        && r.antmaze
            .as_ref()
            .is_none_or(|a| a.maze.name() != m.as_str())
    {
        return Err(differs("--maze"));
    }
    if let Some(f) = &args.antmaze_flavour
        && r.antmaze
            .as_ref()
            .is_none_or(|a| a.flavour.name() != f.as_str())
    {
        return Err(differs("--antmaze-flavour"));
    }
    if let Some(f) = &args.flavour {
        let saved = r
            .pen
            .map(|p| p.flavour)
            .or(r.kitchen.as_ref().map(|k| k.flavour));
        if saved != Some(parse_flavour(f)?) {
            return Err(differs("--flavour"));
        }
    }
    if let Some(v) = &args.env_version
        && (r.env == Task::Antmaze
            || EnvVersion::parse(v) != Some(r.env_version.unwrap_or_default()))
    {
        return Err(differs("--env-version"));
    }
    // A longer (or shorter) `--steps` changes the run's length: checked
    // against the checkpoint's step and recorded when it is loaded.
    if let Some(d) = args
        .protocol
        .over(&r.protocol)
        .differences(&r.protocol)
        .iter()
        .find(|d| d.key != "steps")
    {
        return Err(differs(&Spelling::Flag.name(d.key)));
    }
    if args.reward_shaping.is_some_and(|s| s != r.reward_shaping) {
        return Err(differs("--reward-shaping"));
    }
    if args.preset.is_some() || args.config.is_some() || args.overrides.is_some() {
        bail!(
            "--resume takes the settings from the run's config.toml: leave out --preset and --config"
        );
    }
    Ok(cfg)
}
