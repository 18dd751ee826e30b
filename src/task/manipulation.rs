//! The paper's appendix tasks as descriptions: Adroit pen and Franka
//! Kitchen, each in two flavours ([`ManipFlavour`]): D4RL's rules (the
//! `pen-*-v1` and `kitchen-*-v0` datasets the paper's Table 5 is on) and
//! gymnasium-robotics 1.4.2's `AdroitHandPen-v1` / `FrankaKitchen-v1`
//! (what Minari's `D4RL/pen/*-v2` and `D4RL/kitchen/*-v2` were recorded
//! in). The dynamics are in `env::pen` and `env::kitchen`; the equations
//! are in docs/ALGORITHM.md section 12.
//!
//! A kitchen task is done when its joints are within
//! [`KITCHEN_BONUS_THRESH`] of its goal:
//!
//! ```text
//! done(task) = || qpos[indices(task)] - goal(task) ||_2 < 0.3
//! ```

use serde::{Deserialize, Serialize};

/// Which rules a pen or kitchen environment follows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ManipFlavour {
    /// D4RL's `pen-v0/v1` and `kitchen-*-v0` (pen: 100 steps, ends when
    /// the pen drops; kitchen: the 60-d observation with the goal vector,
    /// completion on the noisy observation).
    #[default]
    #[serde(rename = "d4rl")]
    D4rl,
    /// gymnasium-robotics 1.4.2's `AdroitHandPen-v1` (200 steps, never
    /// terminates) and `FrankaKitchen-v1` (a Dict observation, completion
    /// on the clean state).
    #[serde(rename = "gym-v1")]
    GymV1,
}

impl ManipFlavour {
    /// `d4rl` or `gym-v1`.
    pub fn name(self) -> &'static str {
        match self {
            ManipFlavour::D4rl => "d4rl",
            ManipFlavour::GymV1 => "gym-v1",
        }
    }

    /// Parses `d4rl` / `gym-v1` (also `gym`).
    pub fn parse(s: &str) -> Option<ManipFlavour> {
        match s.to_ascii_lowercase().as_str() {
            "d4rl" => Some(ManipFlavour::D4rl),
            "gym-v1" | "gym" => Some(ManipFlavour::GymV1),
            _ => None,
        }
    }
}

impl std::fmt::Display for ManipFlavour {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The pen task exactly as simulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PenSpec {
    /// D4RL's rules or gymnasium-robotics'.
    pub flavour: ManipFlavour,
    /// The time limit: 100 (D4RL) or 200 (gymnasium-robotics).
    pub max_episode_steps: usize,
}

impl PenSpec {
    /// The flavour's own definition and time limit.
    pub fn new(flavour: ManipFlavour) -> PenSpec {
        PenSpec {
            flavour,
            max_episode_steps: match flavour {
                ManipFlavour::D4rl => 100,
                ManipFlavour::GymV1 => 200,
            },
        }
    }

    /// Whether a dropped pen ends the episode (D4RL) or not.
    pub fn terminates_on_drop(&self) -> bool {
        self.flavour == ManipFlavour::D4rl
    }

    /// One line: `pen d4rl, 100 steps`.
    pub fn describe(&self) -> String {
        format!("pen {}, {} steps", self.flavour, self.max_episode_steps)
    }
}

/// The distance under which a kitchen task counts as done.
pub const KITCHEN_BONUS_THRESH: f64 = 0.3;

/// One of the seven kitchen tasks, with the `qpos` entries it is judged on
/// and their goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum KitchenTask {
    /// Turn the bottom burner's knob.
    BottomBurner,
    /// Turn the top burner's knob.
    TopBurner,
    /// Flip the light switch.
    LightSwitch,
    /// Slide the cabinet open.
    SlideCabinet,
    /// Open the hinged cabinet.
    HingeCabinet,
    /// Open the microwave.
    Microwave,
    /// Move the kettle to the back burner.
    Kettle,
}

impl KitchenTask {
    /// Every task, in gymnasium-robotics' order.
    pub const ALL: [KitchenTask; 7] = [
        KitchenTask::BottomBurner,
        KitchenTask::TopBurner,
        KitchenTask::LightSwitch,
        KitchenTask::SlideCabinet,
        KitchenTask::HingeCabinet,
        KitchenTask::Microwave,
        KitchenTask::Kettle,
    ];

    /// The name both implementations use (`"light switch"`).
    pub fn name(self) -> &'static str {
        match self {
            KitchenTask::BottomBurner => "bottom burner",
            KitchenTask::TopBurner => "top burner",
            KitchenTask::LightSwitch => "light switch",
            KitchenTask::SlideCabinet => "slide cabinet",
            KitchenTask::HingeCabinet => "hinge cabinet",
            KitchenTask::Microwave => "microwave",
            KitchenTask::Kettle => "kettle",
        }
    }

    /// Parses a [`KitchenTask::name`].
    pub fn parse(s: &str) -> Option<KitchenTask> {
        KitchenTask::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The `qpos` entries the task is judged on.
    pub fn indices(self) -> std::ops::Range<usize> {
        match self {
            KitchenTask::BottomBurner => 11..13,
            KitchenTask::TopBurner => 15..17,
            KitchenTask::LightSwitch => 17..19,
            KitchenTask::SlideCabinet => 19..20,
            KitchenTask::HingeCabinet => 20..22,
            KitchenTask::Microwave => 22..23,
            KitchenTask::Kettle => 23..30,
        }
    }

    /// Their goal values.
    pub fn goal(self) -> &'static [f64] {
        match self {
            KitchenTask::BottomBurner => &[-0.88, -0.01],
            KitchenTask::TopBurner => &[-0.92, -0.01],
            KitchenTask::LightSwitch => &[-0.69, -0.05],
            KitchenTask::SlideCabinet => &[0.37],
            KitchenTask::HingeCabinet => &[0.0, 1.45],
            KitchenTask::Microwave => &[-0.75],
            KitchenTask::Kettle => &[-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
        }
    }

    /// Whether the task is done in the positions `qpos` (30 entries).
    pub fn done_in(self, qpos: &[f64]) -> bool {
        let d2: f64 = qpos[self.indices()]
            .iter()
            .zip(self.goal())
            .map(|(q, g)| (q - g) * (q - g))
            .sum();
        d2.sqrt() < KITCHEN_BONUS_THRESH
    }
}

/// The four tasks of `kitchen-complete` and `kitchen-partial`.
pub const KITCHEN_COMPLETE_TASKS: [KitchenTask; 4] = [
    KitchenTask::Microwave,
    KitchenTask::Kettle,
    KitchenTask::LightSwitch,
    KitchenTask::SlideCabinet,
];

/// The four tasks of `kitchen-mixed`.
pub const KITCHEN_MIXED_TASKS: [KitchenTask; 4] = [
    KitchenTask::Microwave,
    KitchenTask::Kettle,
    KitchenTask::BottomBurner,
    KitchenTask::LightSwitch,
];

/// The kitchen task exactly as simulated.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KitchenSpec {
    /// D4RL's rules or gymnasium-robotics'.
    pub flavour: ManipFlavour,
    /// The tasks of an episode (by name in config.toml).
    #[serde(with = "task_names")]
    pub tasks: Vec<KitchenTask>,
    /// The time limit (280 in both flavours).
    pub max_episode_steps: usize,
    /// Whether a completed task leaves the list (and pays no more).
    #[serde(default = "yes")]
    pub remove_completed: bool,
    /// Whether the episode ends when every task has been completed.
    #[serde(default = "yes")]
    pub terminate_on_completion: bool,
}

fn yes() -> bool {
    true
}

impl KitchenSpec {
    /// The flavour's definition with `tasks`: completed tasks removed, the
    /// episode ended when none remain, 280 steps.
    pub fn new(flavour: ManipFlavour, tasks: &[KitchenTask]) -> KitchenSpec {
        KitchenSpec {
            flavour,
            tasks: tasks.to_vec(),
            max_episode_steps: 280,
            remove_completed: true,
            terminate_on_completion: true,
        }
    }

    /// The tasks of a dataset name's part after `kitchen-` (`complete`,
    /// `partial`, `mixed`).
    pub fn tasks_of(name: &str) -> Option<&'static [KitchenTask]> {
        match name {
            "complete" | "partial" => Some(&KITCHEN_COMPLETE_TASKS),
            "mixed" => Some(&KITCHEN_MIXED_TASKS),
            _ => None,
        }
    }

    /// The tasks in gymnasium's sorted-key order (the order of the
    /// flattened `achieved_goal` and `desired_goal`).
    pub fn sorted_tasks(&self) -> Vec<KitchenTask> {
        let mut t = self.tasks.clone();
        t.sort_by_key(|k| k.name());
        t
    }

    /// Observation size: 60 (D4RL) or, flattened as Minari does, the
    /// tasks' goal entries twice and the 59-d observation (81 for the
    /// complete/partial tasks, 83 for mixed).
    pub fn obs_dim(&self) -> usize {
        match self.flavour {
            ManipFlavour::D4rl => 60,
            ManipFlavour::GymV1 => {
                59 + 2 * self.tasks.iter().map(|t| t.indices().len()).sum::<usize>()
            }
        }
    }

    /// One line: `kitchen d4rl [microwave, kettle, light switch, slide
    /// cabinet], 280 steps`.
    pub fn describe(&self) -> String {
        let names: Vec<&str> = self.tasks.iter().map(|t| t.name()).collect();
        let mut s = format!(
            "kitchen {} [{}], {} steps",
            self.flavour,
            names.join(", "),
            self.max_episode_steps
        );
        if !self.remove_completed {
            s.push_str(", tasks not removed");
        }
        if !self.terminate_on_completion {
            s.push_str(", no termination");
        }
        s
    }
}

/// Kitchen tasks as their names in config.toml.
mod task_names {
    use super::KitchenTask;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer>(tasks: &[KitchenTask], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(tasks.iter().map(|t| t.name()))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<KitchenTask>, D::Error> {
        let names = Vec::<String>::deserialize(d)?;
        names
            .iter()
            .map(|n| {
                KitchenTask::parse(n)
                    .ok_or_else(|| D::Error::custom(format!("unknown kitchen task '{n}'")))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitchen_sizes_and_orders() {
        let c = KitchenSpec::new(ManipFlavour::GymV1, &KITCHEN_COMPLETE_TASKS);
        assert_eq!(c.obs_dim(), 81);
        let m = KitchenSpec::new(ManipFlavour::GymV1, &KITCHEN_MIXED_TASKS);
        assert_eq!(m.obs_dim(), 83);
        assert_eq!(
            KitchenSpec::new(ManipFlavour::D4rl, &KITCHEN_MIXED_TASKS).obs_dim(),
            60
        );
        let names: Vec<&str> = c.sorted_tasks().iter().map(|t| t.name()).collect();
        assert_eq!(
            names,
            ["kettle", "light switch", "microwave", "slide cabinet"]
        );
        for t in KitchenTask::ALL {
            assert_eq!(t.indices().len(), t.goal().len(), "{}", t.name());
            assert_eq!(KitchenTask::parse(t.name()), Some(t));
        }
    }

    #[test]
    fn a_task_is_done_within_the_threshold() {
        let mut q = vec![0.0; 30];
        assert!(!KitchenTask::Microwave.done_in(&q));
        q[22] = -0.75 + 0.299;
        assert!(KitchenTask::Microwave.done_in(&q));
        q[22] = -0.75 + 0.301;
        assert!(!KitchenTask::Microwave.done_in(&q));
    }

    #[test]
    fn kitchen_specs_round_trip_through_toml() {
        let s = KitchenSpec::new(ManipFlavour::GymV1, &KITCHEN_MIXED_TASKS);
        let text = toml::to_string(&s).unwrap();
        assert!(text.contains("\"bottom burner\""), "{text}");
        let back: KitchenSpec = toml::from_str(&text).unwrap();
        assert_eq!(back, s);
        let p = PenSpec::new(ManipFlavour::GymV1);
        let back: PenSpec = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }
}
