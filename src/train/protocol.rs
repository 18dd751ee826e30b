//! The run protocol of docs/ALGORITHM.md section 7 (and section 9's
//! fine-tuning switch), declared once: how many updates, how often to
//! log, evaluate and checkpoint, how many episodes an evaluation plays,
//! the seed, and when online fine-tuning starts with which buffer.
//!
//! [`Protocol`] is the resolved protocol a run folder records (the
//! `[run]` keys of `config.toml`); [`ProtocolArgs`] is what a user gave
//! (`dac train`'s flags, a sweep plan's keys, the Python keywords), with
//! `None` for "not given". [`ProtocolArgs::resolve`] fills the defaults
//! and is the one validation; [`Protocol::differences`] is the one
//! comparison with a started run (`--resume`, a sweep cell already on
//! disk); [`Protocol::flags`] turns a protocol back into `dac train`'s
//! flags.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// The spec's protocol: 2M steps.
pub const DEFAULT_STEPS: u64 = 2_000_000;
/// Evaluate every 10k steps.
pub const DEFAULT_EVAL_EVERY: u64 = 10_000;
/// 10 episodes per evaluation.
pub const DEFAULT_EVAL_EPISODES: usize = 10;
/// A metrics row every 1k steps.
pub const DEFAULT_LOG_EVERY: u64 = 1_000;
/// The fine-tuning buffer's capacity C, the authors' (docs/ALGORITHM.md section 9).
pub const DEFAULT_BUFFER_SIZE: usize = 1_000_000;

/// How a run goes, resolved: every value set.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Protocol {
    /// Training steps (gradient updates).
    pub steps: u64,
    /// Evaluate (and checkpoint) every this many steps.
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Write a `metrics.csv` row every this many steps.
    pub log_every: u64,
    /// The run seed.
    pub seed: u64,
    /// Online fine-tuning from this update on; none = offline only
    /// (docs/ALGORITHM.md section 9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finetune_at: Option<u64>,
    /// Capacity of the fine-tuning buffer (runs made before fine-tuning
    /// existed have no key: the default).
    #[serde(default = "default_buffer_size")]
    pub buffer_size: usize,
}

fn default_buffer_size() -> usize {
    DEFAULT_BUFFER_SIZE
}

impl Default for Protocol {
    fn default() -> Protocol {
        Protocol {
            steps: DEFAULT_STEPS,
            eval_every: DEFAULT_EVAL_EVERY,
            eval_episodes: DEFAULT_EVAL_EPISODES,
            log_every: DEFAULT_LOG_EVERY,
            seed: 0,
            finetune_at: None,
            buffer_size: DEFAULT_BUFFER_SIZE,
        }
    }
}

/// How a protocol key is written in a message: as `dac train`'s flag
/// (`--eval-every`) or as a plan key (`` `eval_every` ``).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spelling {
    /// `--eval-every`.
    Flag,
    /// `` `eval_every` ``.
    Key,
}

impl Spelling {
    /// `key` (a field name of [`Protocol`]) spelt this way.
    pub fn name(self, key: &str) -> String {
        match self {
            Spelling::Flag => format!("--{}", key.replace('_', "-")),
            Spelling::Key => format!("`{key}`"),
        }
    }
}

/// One way a started run's protocol differs from the one asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// The [`Protocol`] field.
    pub key: &'static str,
    /// The started run's value.
    pub started: String,
    /// The value asked for.
    pub wanted: String,
}

fn show(v: Option<u64>) -> String {
    v.map_or("off".to_string(), |v| v.to_string())
}

impl Protocol {
    /// The ways `self` (asked for) differs from `started`, in field order.
    pub fn differences(&self, started: &Protocol) -> Vec<Difference> {
        let pairs = [
            ("steps", started.steps.to_string(), self.steps.to_string()),
            (
                "eval_every",
                started.eval_every.to_string(),
                self.eval_every.to_string(),
            ),
            (
                "eval_episodes",
                started.eval_episodes.to_string(),
                self.eval_episodes.to_string(),
            ),
            (
                "log_every",
                started.log_every.to_string(),
                self.log_every.to_string(),
            ),
            ("seed", started.seed.to_string(), self.seed.to_string()),
            (
                "finetune_at",
                show(started.finetune_at),
                show(self.finetune_at),
            ),
            (
                "buffer_size",
                started.buffer_size.to_string(),
                self.buffer_size.to_string(),
            ),
        ];
        pairs
            .into_iter()
            .filter(|(_, s, w)| s != w)
            .map(|(key, started, wanted)| Difference {
                key,
                started,
                wanted,
            })
            .collect()
    }

    /// `dac train`'s flags for this protocol (the buffer's only with
    /// fine-tuning, where `dac train` accepts it).
    pub fn flags(&self) -> Vec<(String, String)> {
        let mut f = vec![
            ("--steps", self.steps.to_string()),
            ("--eval-every", self.eval_every.to_string()),
            ("--eval-episodes", self.eval_episodes.to_string()),
            ("--log-every", self.log_every.to_string()),
            ("--seed", self.seed.to_string()),
        ];
        if let Some(k) = self.finetune_at {
            f.push(("--finetune-at", k.to_string()));
            f.push(("--buffer-size", self.buffer_size.to_string()));
        }
        f.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// The check that needs the learner's settings: the fine-tuning buffer
    /// holds at least one batch.
    pub fn check_batch(&self, batch_size: usize, names: Spelling) -> Result<()> {
        if self.finetune_at.is_some() && self.buffer_size < batch_size {
            bail!(
                "{} {} is smaller than a batch ({batch_size} rows)",
                names.name("buffer_size"),
                self.buffer_size
            );
        }
        Ok(())
    }
}

/// The protocol as given: `dac train`'s flags (and a plan's keys, the
/// Python keywords); `None` = not given.
#[derive(clap::Args, Clone, Debug, Default, PartialEq, Eq)]
pub struct ProtocolArgs {
    /// Training steps [default: 2000000].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Evaluate and checkpoint every K steps [default: 10000].
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Episodes per evaluation [default: 10].
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// A metrics.csv row every K steps [default: 1000].
    #[arg(long)]
    pub log_every: Option<u64>,
    /// Random seed [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Fine-tune online from update K on: one environment step before each
    /// update, batches from a ring buffer holding the offline data and the
    /// online transitions [default: off]; 0 = online from the start.
    #[arg(long, value_name = "K")]
    pub finetune_at: Option<u64>,
    /// Capacity of the fine-tuning buffer (with --finetune-at) [default: 1000000].
    #[arg(long, value_name = "C")]
    pub buffer_size: Option<usize>,
}

impl ProtocolArgs {
    /// The protocol these options give: the defaults for what is not given,
    /// then checked (every count at least 1, fine-tuning starting before the
    /// last step, a buffer size only with fine-tuning). Messages name the
    /// keys as `names` spells them.
    pub fn resolve(&self, names: Spelling) -> Result<Protocol> {
        let d = Protocol::default();
        let p = Protocol {
            steps: self.steps.unwrap_or(d.steps),
            eval_every: self.eval_every.unwrap_or(d.eval_every),
            eval_episodes: self.eval_episodes.unwrap_or(d.eval_episodes),
            log_every: self.log_every.unwrap_or(d.log_every),
            seed: self.seed.unwrap_or(d.seed),
            finetune_at: self.finetune_at,
            buffer_size: self.buffer_size.unwrap_or(d.buffer_size),
        };
        let zero: Vec<String> = [
            ("steps", p.steps == 0),
            ("eval_every", p.eval_every == 0),
            ("eval_episodes", p.eval_episodes == 0),
            ("log_every", p.log_every == 0),
            ("buffer_size", p.buffer_size == 0),
        ]
        .into_iter()
        .filter(|(_, z)| *z)
        .map(|(k, _)| names.name(k))
        .collect();
        if !zero.is_empty() {
            bail!("{} must be at least 1", zero.join(", "));
        }
        if self.buffer_size.is_some() && self.finetune_at.is_none() {
            bail!(
                "{} is the fine-tuning buffer's: it needs {}",
                names.name("buffer_size"),
                names.name("finetune_at")
            );
        }
        if let Some(k) = p.finetune_at
            && k >= p.steps
        {
            bail!(
                "{} {k} must be below {} {}: online fine-tuning would never start",
                names.name("finetune_at"),
                names.name("steps"),
                p.steps
            );
        }
        Ok(p)
    }

    /// `started` with the given values in place of its own: what a
    /// `--resume` with these options asks for.
    pub fn over(&self, started: &Protocol) -> Protocol {
        Protocol {
            steps: self.steps.unwrap_or(started.steps),
            eval_every: self.eval_every.unwrap_or(started.eval_every),
            eval_episodes: self.eval_episodes.unwrap_or(started.eval_episodes),
            log_every: self.log_every.unwrap_or(started.log_every),
            seed: self.seed.unwrap_or(started.seed),
            finetune_at: self.finetune_at.or(started.finetune_at),
            buffer_size: self.buffer_size.unwrap_or(started.buffer_size),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_specs_protocol() {
        let p = ProtocolArgs::default().resolve(Spelling::Flag).unwrap();
        assert_eq!(p, Protocol::default());
        assert_eq!(
            (p.steps, p.eval_every, p.eval_episodes, p.log_every),
            (2_000_000, 10_000, 10, 1_000)
        );
        assert_eq!((p.seed, p.finetune_at, p.buffer_size), (0, None, 1_000_000));
    }

    #[test]
    fn one_validation_two_spellings() {
        let bad = ProtocolArgs {
            steps: Some(100),
            finetune_at: Some(100),
            ..Default::default()
        };
        let e = bad.resolve(Spelling::Flag).unwrap_err().to_string();
        assert_eq!(
            e,
            "--finetune-at 100 must be below --steps 100: online fine-tuning would never start"
        );
        let e = bad.resolve(Spelling::Key).unwrap_err().to_string();
        assert!(
            e.starts_with("`finetune_at` 100 must be below `steps` 100"),
            "{e}"
        );
        let lone = ProtocolArgs {
            buffer_size: Some(10),
            ..Default::default()
        };
        let e = lone.resolve(Spelling::Key).unwrap_err().to_string();
        assert!(e.contains("`buffer_size` is the fine-tuning buffer's: it needs `finetune_at`"));
        let zero = ProtocolArgs {
            eval_every: Some(0),
            log_every: Some(0),
            ..Default::default()
        };
        let e = zero.resolve(Spelling::Flag).unwrap_err().to_string();
        assert_eq!(e, "--eval-every, --log-every must be at least 1");
        let ok = ProtocolArgs {
            steps: Some(300),
            finetune_at: Some(0),
            buffer_size: Some(64),
            ..Default::default()
        }
        .resolve(Spelling::Flag)
        .unwrap();
        assert!(ok.check_batch(64, Spelling::Flag).is_ok());
        let e = ok.check_batch(65, Spelling::Flag).unwrap_err().to_string();
        assert_eq!(e, "--buffer-size 64 is smaller than a batch (65 rows)");
    }

    #[test]
    fn differences_and_overrides() {
        let started = Protocol {
            steps: 200,
            seed: 3,
            ..Protocol::default()
        };
        assert!(started.differences(&started).is_empty());
        let asked = ProtocolArgs {
            steps: Some(300),
            finetune_at: Some(100),
            ..Default::default()
        }
        .over(&started);
        assert_eq!(asked.seed, 3);
        let d = asked.differences(&started);
        let keys: Vec<_> = d.iter().map(|d| d.key).collect();
        assert_eq!(keys, ["steps", "finetune_at"]);
        assert_eq!(
            (d[0].started.as_str(), d[0].wanted.as_str()),
            ("200", "300")
        );
        assert_eq!(
            (d[1].started.as_str(), d[1].wanted.as_str()),
            ("off", "100")
        );
    }

    #[test]
    fn flags_resolve_to_the_same_protocol() {
        let p = Protocol {
            steps: 500,
            eval_every: 50,
            eval_episodes: 3,
            log_every: 7,
            seed: 9,
            finetune_at: Some(200),
            buffer_size: 4096,
        };
        let f = p.flags();
        let get = |k: &str| {
            f.iter()
                .find(|(n, _)| n == k)
                .map(|(_, v)| v.parse::<u64>().unwrap())
        };
        let back = ProtocolArgs {
            steps: get("--steps"),
            eval_every: get("--eval-every"),
            eval_episodes: get("--eval-episodes").map(|v| v as usize),
            log_every: get("--log-every"),
            seed: get("--seed"),
            finetune_at: get("--finetune-at"),
            buffer_size: get("--buffer-size").map(|v| v as usize),
        }
        .resolve(Spelling::Flag)
        .unwrap();
        assert_eq!(back, p);
        let off = Protocol::default().flags();
        assert!(
            !off.iter()
                .any(|(k, _)| k == "--buffer-size" || k == "--finetune-at")
        );
    }
}
