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
    /// The ways `self` (asked for) differs from `started`, in [`KEYS`]
    /// order.
    pub fn differences(&self, started: &Protocol) -> Vec<Difference> {
        KEYS.iter()
            .map(|k| (k.name, show((k.get)(started)), show((k.get)(self))))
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
        KEYS.iter()
            .filter(|k| !k.needs_finetune || self.finetune_at.is_some())
            .filter_map(|k| Some((Spelling::Flag.name(k.name), (k.get)(self)?.to_string())))
            .collect()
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
        let p = self.over(&Protocol::default());
        let zero: Vec<String> = KEYS
            .iter()
            .filter(|k| k.positive && (k.get)(&p) == Some(0))
            .map(|k| names.name(k.name))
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
        let mut p = started.clone();
        for k in &KEYS {
            if let Some(v) = (k.given)(self) {
                (k.set)(&mut p, v);
            }
        }
        p
    }

    /// Sets the value of key `name` (one of [`KEYS`]); false for a name
    /// that is not a protocol key.
    pub fn give(&mut self, name: &str, value: u64) -> bool {
        match KEYS.iter().find(|k| k.name == name) {
            Some(k) => {
                (k.give)(self, value);
                true
            }
            None => false,
        }
    }
}

/// One protocol key: its name (the field of [`Protocol`] and
/// [`ProtocolArgs`], `dac train`'s flag with dashes, a sweep plan's key,
/// `config.toml`'s `[run]` key) and its value as a count.
pub struct Key {
    /// The field name.
    pub name: &'static str,
    /// Zero is refused.
    pub positive: bool,
    /// Only meaningful with fine-tuning (written as a flag only then).
    needs_finetune: bool,
    /// The resolved value (`None`: off).
    get: fn(&Protocol) -> Option<u64>,
    /// Sets the resolved value.
    set: fn(&mut Protocol, u64),
    /// The given value, if any.
    given: fn(&ProtocolArgs) -> Option<u64>,
    /// Gives a value.
    give: fn(&mut ProtocolArgs, u64),
}

/// Declares [`KEYS`] from one line per field: `name: positive,
/// needs_finetune, kind` with kind `count` (a `u64` or `usize` field) or
/// `switch` (an `Option<u64>` field of [`Protocol`], off when `None`).
macro_rules! keys {
    ($($name:ident: $positive:expr, $ft:expr, $kind:ident;)*) => {
        /// Every protocol key, in [`Protocol`]'s field order: the one list
        /// that the comparison, the flags, the defaults' filling, the
        /// checks, `config.toml`'s `[run]` keys and a sweep plan's keys
        /// come from.
        pub const KEYS: [Key; [$(stringify!($name)),*].len()] = [$(Key {
            name: stringify!($name),
            positive: $positive,
            needs_finetune: $ft,
            get: |p| keys!(@get $kind, p.$name),
            set: |p, v| keys!(@set $kind, p.$name, v),
            given: |a| a.$name.map(|v| v as u64),
            give: |a, v| a.$name = Some(v as _),
        }),*];
    };
    (@get count, $e:expr) => { Some($e as u64) };
    (@get switch, $e:expr) => { $e };
    (@set count, $e:expr, $v:expr) => { $e = $v as _ };
    (@set switch, $e:expr, $v:expr) => { $e = Some($v) };
}

keys! {
    steps: true, false, count;
    eval_every: true, false, count;
    eval_episodes: true, false, count;
    log_every: true, false, count;
    seed: false, false, count;
    finetune_at: false, false, switch;
    buffer_size: true, true, count;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`KEYS`] names exactly [`Protocol`]'s fields, and each key reads and
    /// writes its own field.
    #[test]
    fn the_keys_are_the_fields() {
        let p = Protocol {
            finetune_at: Some(5),
            ..Protocol::default()
        };
        let t = toml::Table::try_from(&p).unwrap();
        let fields: Vec<&str> = t.keys().map(String::as_str).collect();
        let mut names: Vec<&str> = KEYS.iter().map(|k| k.name).collect();
        assert_eq!(names.len(), fields.len());
        names.sort_unstable();
        let mut sorted = fields.clone();
        sorted.sort_unstable();
        assert_eq!(names, sorted);
        for (i, k) in KEYS.iter().enumerate() {
            let mut args = ProtocolArgs::default();
            assert!(args.give(k.name, 100 + i as u64));
            let q = args.over(&p);
            assert_eq!((k.get)(&q), Some(100 + i as u64), "{}", k.name);
            let t = toml::Table::try_from(&q).unwrap();
            assert_eq!(t[k.name].as_integer(), Some(100 + i as i64), "{}", k.name);
            assert_eq!(q.differences(&p).len(), 1, "{}", k.name);
        }
        assert!(!ProtocolArgs::default().give("seeds", 1));
    }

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
