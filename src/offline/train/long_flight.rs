//! `configs/long-flight.toml`: a [`Design`] plus how to train it for long flights (decisions
//! per episode, the ε schedule, training worlds drawn per episode, the shield during training);
//! `configs/goal.toml` is the same file with a `[goal]` section ([`GoalTraining`]: random
//! start/goal pairs, the progress and arrival reward) and `[design.goal]` in the state.
//! Paths inside are relative to the config file's directory. Every default is the paper's.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::config::{EnvSimConfig, PaperConfig, RewardConfig, TrainingConfig};
pub use crate::flight::policy::spec::Design;
use crate::flight::sense::state::StateDesign;
use crate::offline::cruise_reward::CruiseTraining;
use crate::offline::suite::worlds::TrainingWorlds;
use crate::offline::train::goal_reward::GoalRewardConfig;

/// The long-flight training file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LongFlightConfig {
    #[serde(default)]
    pub design: Design,
    /// Table I's values; `max_steps` is the decisions per episode.
    #[serde(default)]
    pub training: TrainingConfig,
    /// The shield's threshold while training, metres (`None`: off, the paper). With it on,
    /// the agent learns from the moves the shield lets through.
    #[serde(default)]
    pub training_shield_m: Option<f64>,
    /// Training worlds, one drawn per episode (uniformly over all seeds of all entries).
    pub worlds: Vec<TrainingWorlds>,
    #[serde(default)]
    pub reward: RewardConfig,
    #[serde(default)]
    pub sim: EnvSimConfig,
    /// The vehicle file; `None` = the simulator's defaults.
    #[serde(default)]
    pub vehicle: Option<PathBuf>,
    /// Goal-conditioned training (issue 12); needs `[design.goal]`. `None`: goal-free.
    #[serde(default)]
    pub goal: Option<GoalTraining>,
    /// Cruise training (issue 19): the reward of a decision on the move and the vehicle
    /// responses drawn per episode; for a `[design.cruise]` table (defaults when left out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cruise: Option<CruiseTraining>,
}

/// `[goal]`: how goals are drawn in training and what reaching them is worth.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalTraining {
    /// Goals are drawn this far from the vehicle (horizontal), metres.
    #[serde(default = "default_min_goal_m")]
    pub min_distance_m: f64,
    #[serde(default = "default_max_goal_m")]
    pub max_distance_m: f64,
    /// A goal is at least this far from every obstacle surface, metres (never inside one).
    #[serde(default = "default_goal_clearance_m")]
    pub clearance_m: f64,
    /// Progress and arrival, added to the paper's terms.
    #[serde(default)]
    pub reward: GoalRewardConfig,
}

fn default_min_goal_m() -> f64 {
    10.0
}
fn default_max_goal_m() -> f64 {
    40.0
}
fn default_goal_clearance_m() -> f64 {
    2.0
}

impl Default for GoalTraining {
    /// The pairs: goals 10-40 m away, 2 m clear of every surface.
    fn default() -> Self {
        Self {
            min_distance_m: default_min_goal_m(),
            max_distance_m: default_max_goal_m(),
            clearance_m: default_goal_clearance_m(),
            reward: GoalRewardConfig::default(),
        }
    }
}

impl LongFlightConfig {
    /// The paper's setup on one world file.
    pub fn paper(world: impl Into<PathBuf>) -> Self {
        Self {
            design: Design::default(),
            training: TrainingConfig::default(),
            training_shield_m: None,
            worlds: vec![TrainingWorlds {
                file: Some(world.into()),
                generator: None,
                seeds: None,
                family: None,
            }],
            reward: RewardConfig::default(),
            sim: EnvSimConfig::default(),
            vehicle: None,
            goal: None,
            cruise: None,
        }
    }

    /// The paper's config (`configs/paper.toml`) as the preset it is: the paper design (its
    /// perception and action geometry) trained on its one world file `world`, with its Table I,
    /// reward and environment settings. What a paper-trained table records.
    pub fn of_paper(c: &PaperConfig, world: impl Into<PathBuf>) -> Self {
        Self {
            design: Design {
                state: StateDesign::Paper(c.perception.clone()),
                actions: crate::flight::policy::action_design::ActionDesign::paper(&c.actions),
                ..Design::default()
            },
            training: c.training.clone(),
            reward: c.reward.clone(),
            sim: c.sim.clone(),
            ..Self::paper(world)
        }
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let c: Self = qavoid_sitl::contract::config::load_toml(path)?;
        c.validate(path)?;
        Ok(c)
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.design.validate(path)?;
        // Table I, the reward and the simulator are checked as in a paper config.
        self.paper_config().validate(path)?;
        let c = Check::new(path);
        c.require(
            !self.worlds.is_empty(),
            "worlds",
            0.0,
            "name at least one training world ([[worlds]] with `file`, or `generator` and `seeds`)",
        )?;
        for (i, w) in self.worlds.iter().enumerate() {
            w.validate(path, &format!("worlds[{i}]"))?;
        }
        if let Some(m) = self.training_shield_m {
            c.range("training_shield_m", m, 0.01, 100.0)?;
        }
        if self.training.mirror {
            self.design.mirror_check(path, "training.mirror")?;
        }
        if let Some(t) = &self.cruise {
            t.validate(path, "cruise")?;
            c.require(
                self.design.cruise.is_some(),
                "cruise",
                0.0,
                "[cruise] trains a cruise table, so the design needs [design.cruise] (its \
                 decision rate, headings, speeds and brake): add it, or drop [cruise]",
            )?;
        }
        match (&self.goal, &self.design.goal) {
            (Some(g), Some(_)) => {
                c.range("goal.min_distance_m", g.min_distance_m, 0.5, 10_000.0)?;
                c.range(
                    "goal.max_distance_m",
                    g.max_distance_m,
                    g.min_distance_m,
                    10_000.0,
                )?;
                c.range("goal.clearance_m", g.clearance_m, 0.0, 100.0)?;
                g.reward.validate(path, "goal.reward")?;
            }
            (None, None) => {}
            (Some(_), None) => c.require(
                false,
                "design.goal",
                0.0,
                "[goal] trains towards goals, so the table's state needs them: add \
                 [design.goal] (e.g. sectors = 8, distance_bins_m = [3.0, 10.0])",
            )?,
            (None, Some(_)) => c.require(
                false,
                "goal",
                0.0,
                "[design.goal] puts the goal in the state, so training needs goals: add a \
                 [goal] section (defaults: goals 10-40 m away, 2 m clear)",
            )?,
        }
        Ok(())
    }

    /// The environment's view of this config: a [`PaperConfig`] with the reward, the
    /// simulator and Table I (the world path is not used by the environment).
    pub fn paper_config(&self) -> PaperConfig {
        let mut c = PaperConfig::with_world("-");
        c.training = self.training.clone();
        c.reward = self.reward.clone();
        c.sim = self.sim.clone();
        if let StateDesign::Paper(p) = &self.design.state {
            c.perception = p.clone();
        }
        if let Some(a) = self.design.actions.paper_geometry() {
            c.actions = a;
        }
        c
    }

    /// The vehicle file, resolved against the config file's directory.
    pub fn vehicle_path(&self, config_path: &Path) -> Option<PathBuf> {
        self.vehicle
            .as_ref()
            .map(|v| crate::offline::suite::worlds::resolve(config_path, v))
    }

    /// Every generator seed training may draw, for the check that suites never share them.
    pub fn training_seeds(&self) -> Vec<[u64; 2]> {
        self.worlds.iter().filter_map(|w| w.seeds).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_with_only_a_world_is_the_paper_design() {
        let p = Path::new("lf.toml");
        let c: LongFlightConfig =
            qavoid_sitl::contract::config::parse_toml("[[worlds]]\nfile = \"w.toml\"\n", p)
                .unwrap();
        c.validate(p).unwrap();
        assert_eq!(c, LongFlightConfig::paper("w.toml"));
        assert_eq!(c.design.state.count(), 144);
        assert_eq!(c.design.actions.count(), 3);
    }

    #[test]
    fn a_sector_design_parses_and_bad_values_name_their_field() {
        let p = Path::new("lf.toml");
        let text = "[design.state]\nkind = \"sectors\"\nfov_deg = 360.0\nzones = 8\nbins_m = [2.0, 3.5]\n\
                    [design.actions]\nheadings_deg = [0.0, 45.0, -45.0, 90.0, -90.0]\nstep_m = 1.0\n\
                    [[worlds]]\nfile = \"w.toml\"\n";
        let c: LongFlightConfig = qavoid_sitl::contract::config::parse_toml(text, p).unwrap();
        c.validate(p).unwrap();
        assert_eq!(c.design.state.count(), 3usize.pow(8));
        let bad = text.replace("zones = 8", "zones = 0");
        let c: LongFlightConfig = qavoid_sitl::contract::config::parse_toml(&bad, p).unwrap();
        let e = c.validate(p).unwrap_err().to_string();
        assert!(e.contains("design.state.zones"), "{e}");
        let e = qavoid_sitl::contract::config::parse_toml::<LongFlightConfig>(
            &text.replace("zones = 8", "zones = 8\nzonez = 1"),
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("zonez"), "{e}");
        let c: LongFlightConfig =
            qavoid_sitl::contract::config::parse_toml("worlds = []", p).unwrap();
        assert!(c.validate(p).unwrap_err().to_string().contains("worlds"));
    }

    #[test]
    fn a_goal_section_needs_the_goal_in_the_state_and_the_other_way_round() {
        let p = Path::new("goal.toml");
        let base = "[[worlds]]\nfile = \"w.toml\"\n";
        let parse = |t: &str| -> LongFlightConfig {
            qavoid_sitl::contract::config::parse_toml(t, p).unwrap()
        };
        let both = parse(&format!(
            "[design.goal]\nsectors = 8\ndistance_bins_m = [3.0]\n[goal]\n{base}"
        ));
        both.validate(p).unwrap();
        assert_eq!(both.goal, Some(GoalTraining::default()));
        assert_eq!(both.design.rows(), 144 * 16);
        let e = parse(&format!("[goal]\n{base}"))
            .validate(p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("design.goal") && e.contains("goal.toml"), "{e}");
        let e = parse(&format!(
            "[design.goal]\nsectors = 8\ndistance_bins_m = []\n{base}"
        ))
        .validate(p)
        .unwrap_err()
        .to_string();
        assert!(e.contains("add a [goal] section"), "{e}");
        let e = parse(&format!(
            "[design.goal]\nsectors = 8\ndistance_bins_m = [3.0]\n[goal]\nmax_distance_m = 5.0\n{base}"
        ))
        .validate(p)
        .unwrap_err()
        .to_string();
        assert!(e.contains("goal.max_distance_m"), "{e}");
        let e = parse(&format!(
            "[design.goal]\nsectors = 8\ndistance_bins_m = [3.0]\n[goal.reward]\nprogress_per_m = 1.0\narrival_bonus = 1.0\narrival_radius_m = 1.0\nstep_cost = -1.0\n{base}"
        ))
        .validate(p)
        .unwrap_err()
        .to_string();
        assert!(e.contains("goal.reward.step_cost"), "{e}");
    }
}
