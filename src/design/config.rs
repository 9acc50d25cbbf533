//! `configs/long-flight.toml`: a [`Design`] plus how to train it for long flights (decisions
//! per episode, the ε schedule, training worlds drawn per episode, the shield during training).
//! Paths inside are relative to the config file's directory. Every default is the paper's.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::config::{EnvSimConfig, PaperConfig, RewardConfig, TrainingConfig};
use crate::design::actions::ActionDesign;
use crate::design::sensor::SensorLayout;
use crate::design::state::StateDesign;
use crate::suite::worlds::TrainingWorlds;

/// What a table's rows, columns and inputs mean.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    #[serde(default)]
    pub state: StateDesign,
    #[serde(default)]
    pub actions: ActionDesign,
    /// The lidar layout trained on (the paper trained on the simulator's 360 beams).
    #[serde(default = "default_sensor")]
    pub sensor: SensorLayout,
}

fn default_sensor() -> SensorLayout {
    SensorLayout::Beams360
}

impl Default for Design {
    fn default() -> Self {
        Self {
            state: StateDesign::default(),
            actions: ActionDesign::default(),
            sensor: default_sensor(),
        }
    }
}

impl Design {
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.state.validate(path, "design.state")?;
        self.actions.validate(path, "design.actions")
    }

    /// Whether a table of this design may fly with scans of `flown`: the same layout, or the
    /// simulator's 360 beams trained and 72 OBSTACLE_DISTANCE sectors flown (what the project
    /// has always done: SPEC puts the paper's borders on sector borders).
    pub fn accepts(&self, flown: SensorLayout) -> bool {
        self.sensor == flown
            || (self.sensor == SensorLayout::Beams360 && flown == SensorLayout::ObstacleDistance72)
    }

    /// `design.name`, short, for tables and plots.
    pub fn summary(&self) -> String {
        let st = match &self.state {
            StateDesign::Paper(_) => "paper 144".to_string(),
            StateDesign::Sectors(s) => format!(
                "{}z/{}°{}{} bins {:?}",
                s.zones,
                s.fov_deg,
                if s.rear { "+rear" } else { "" },
                if s.nearest_side { "+side" } else { "" },
                s.bins_m
            ),
        };
        let a = &self.actions;
        format!(
            "{st}; {} moves {:?}° L {} m{}; {}",
            a.count(),
            a.headings_deg,
            a.step_m,
            if a.turns_in_place_deg.is_empty() {
                String::new()
            } else {
                format!(" turns {:?}", a.turns_in_place_deg)
            },
            self.sensor.name()
        )
    }
}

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
            }],
            reward: RewardConfig::default(),
            sim: EnvSimConfig::default(),
            vehicle: None,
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
        c
    }

    /// The vehicle file, resolved against the config file's directory.
    pub fn vehicle_path(&self, config_path: &Path) -> Option<PathBuf> {
        self.vehicle
            .as_ref()
            .map(|v| crate::suite::worlds::resolve(config_path, v))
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
}
