//! The paper's settings (`configs/paper.toml`): Table I and every default that SPEC fixes, typed,
//! `deny_unknown_fields`, validated once.
//!
//! Paths inside the file (`world`, `vehicle`) are relative to **the config file's directory**, so
//! a config and the worlds beside it can be moved together and work from any working directory
//! (`configs/paper.toml` names `worlds/paper.toml`, i.e. `configs/worlds/paper.toml`).
//!
//! Every section has SPEC defaults, so a config may leave out whatever it does not change; the
//! full set is written (and commented) in `configs/paper.toml`.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

/// The whole configuration of a training / evaluation run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperConfig {
    /// The world file, relative to the config file's directory (or absolute).
    pub world: PathBuf,
    /// The vehicle/simulator file (`configs/vehicle/quad.toml` format), relative to the config
    /// file's directory; `None` = the simulator's built-in defaults.
    #[serde(default)]
    pub vehicle: Option<PathBuf>,
    #[serde(default)]
    pub training: TrainingConfig,
    #[serde(default)]
    pub perception: PerceptionConfig,
    #[serde(default)]
    pub actions: ActionConfig,
    #[serde(default)]
    pub reward: RewardConfig,
    #[serde(default)]
    pub sim: EnvSimConfig,
}

/// Table I and the Section V option.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    /// Table I: max. number of episodes (600).
    pub episodes: u32,
    /// Table I: max. time steps (agent decisions) per episode (10).
    pub max_steps: u32,
    /// Table I / eq. 1: learning rate α (0.5).
    pub alpha: f64,
    /// Table I / eq. 1: discount factor γ (0.95).
    pub gamma: f64,
    /// Table I / eq. 3: initial ε (1.0).
    pub epsilon0: f64,
    /// Table I / eq. 3: ε decay per episode (0.02).
    pub epsilon_decay: f64,
    /// Table I / eq. 3: minimum ε (0.01).
    pub epsilon_min: f64,
    /// Section V: never explore again an action that crashed from a state (unless all are).
    pub forbid_collided_actions: bool,
    /// SPEC: starts are collision-free with clearance > this (default d_collision, 1.2 m).
    pub start_clearance_m: f64,
    /// Issue 21: learn every transition twice, as flown and as its left-right mirror image
    /// (the mirrored row, the mirrored move, the same reward): a scene and its mirror image
    /// are the same problem, so each flight fills two rows. Training only; the table flies as
    /// any other. Off (the paper's learner) by default, and then not written.
    #[serde(skip_serializing_if = "is_false")]
    pub mirror: bool,
}

fn is_false(v: &bool) -> bool {
    !*v
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            episodes: 600,
            max_steps: 10,
            alpha: 0.5,
            gamma: 0.95,
            epsilon0: 1.0,
            epsilon_decay: 0.02,
            epsilon_min: 0.01,
            forbid_collided_actions: false,
            start_clearance_m: 1.2,
            mirror: false,
        }
    }
}

/// Eqs. 4-6 and Fig. 3: how a scan becomes x1..x4. Angles are degrees, left positive.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// Fig. 3: half field of view; left area [0, fov], right area [-fov, 0] (75°).
    pub fov_deg: f64,
    /// Eq. 4 / SPEC: distance bin borders, metres: x = 0 below the first, 1 below the second,
    /// 2 otherwise or when nothing returns ([3.0, 5.5]).
    pub bins_m: [f64; 2],
    /// Eq. 5: inner/outer zone border (h1 = [0, 25), h3 = (-25, 0]) (25°).
    pub zone_split_deg: f64,
    /// Eq. 5: outer zone end (h2 = [25, 50], h4 = [-50, -25)) (50°).
    pub zone_outer_deg: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            fov_deg: 75.0,
            bins_m: [3.0, 5.5],
            zone_split_deg: 25.0,
            zone_outer_deg: 50.0,
        }
    }
}

/// Fig. 1 / SPEC "Actions": an action is a next pose.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionConfig {
    /// Length L of a move, metres (1.0; the paper also flew 2.0).
    pub step_m: f64,
    /// Yaw change of a diagonal move, degrees (45).
    pub turn_deg: f64,
}

impl Default for ActionConfig {
    fn default() -> Self {
        Self {
            step_m: 1.0,
            turn_deg: 45.0,
        }
    }
}

/// The weight `w2(g)` of eq. 8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum W2 {
    /// `cos g`: emphasises obstacles near the centre of the view (SPEC default).
    Cos,
    /// 1 for every beam.
    Uniform,
}

/// Eqs. 7-12.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Eq. 7: r1 for forward (+0.2).
    pub r1_forward: f64,
    /// Eq. 7: r1 for a diagonal (-0.1).
    pub r1_diagonal: f64,
    /// Eq. 8: r2 when the weighted view opened (Δd < 0) (+0.2).
    pub r2_opening: f64,
    /// Eq. 8: r2 when it closed in or stayed (Δd >= 0) (-0.2).
    pub r2_closing: f64,
    /// Eq. 8: the weight w2(g) (cos).
    pub w2: W2,
    /// Eq. 9: r3 for a diagonal right after the opposite diagonal (-0.8).
    pub r3_zigzag: f64,
    /// Eq. 10: r4 when the last four actions are all left or all right (-0.8).
    pub r4_circle: f64,
    /// Eq. 11: reward of a collision (-100).
    pub collision: f64,
    /// Eq. 12 / Table I: collision when min(w_t * d) < this, metres (1.2).
    pub d_collision_m: f64,
    /// Eq. 12: w_t, the same for every beam (1.0).
    pub w_t: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            r1_forward: 0.2,
            r1_diagonal: -0.1,
            r2_opening: 0.2,
            r2_closing: -0.2,
            w2: W2::Cos,
            r3_zigzag: -0.8,
            r4_circle: -0.8,
            collision: -100.0,
            d_collision_m: 1.2,
            w_t: 1.0,
        }
    }
}

/// How each next pose is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// The 6-DOF vehicle and its cascade fly each pose, event-based (Section IV).
    Physics,
    /// The vehicle is placed at the next pose: an ideal low-level controller.
    Kinematic,
}

/// The simulator side of the environment (Section IV).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvSimConfig {
    /// `physics` or `kinematic`.
    pub fidelity: Fidelity,
    /// Section IV: physics step while training, seconds (0.01).
    pub physics_dt_s: f64,
    /// SPEC: a pose is reached within this distance, metres (0.15).
    pub tolerance_pos_m: f64,
    /// SPEC: ... and within this yaw error, degrees (5).
    pub tolerance_yaw_deg: f64,
    /// SPEC: the agent decides anyway after this long, seconds (5).
    pub move_timeout_s: f64,
    /// Robustness: Gaussian lidar range noise, metres (0: the paper's ideal lidar).
    pub lidar_noise_std_m: f64,
    /// Robustness: probability a beam returns nothing (0).
    pub lidar_dropout_prob: f64,
}

impl Default for EnvSimConfig {
    fn default() -> Self {
        Self {
            fidelity: Fidelity::Physics,
            physics_dt_s: 0.01,
            tolerance_pos_m: 0.15,
            tolerance_yaw_deg: 5.0,
            move_timeout_s: 5.0,
            lidar_noise_std_m: 0.0,
            lidar_dropout_prob: 0.0,
        }
    }
}

impl PaperConfig {
    /// The defaults of SPEC with a world path.
    pub fn with_world(world: impl Into<PathBuf>) -> Self {
        Self {
            world: world.into(),
            vehicle: None,
            training: TrainingConfig::default(),
            perception: PerceptionConfig::default(),
            actions: ActionConfig::default(),
            reward: RewardConfig::default(),
            sim: EnvSimConfig::default(),
        }
    }

    /// Loads and validates a config file.
    pub fn load(path: &Path) -> Result<PaperConfig, ConfigError> {
        let c: PaperConfig = qavoid_sitl::contract::config::load_toml(path)?;
        c.validate(path)?;
        Ok(c)
    }

    /// The world file, resolved against the config file's directory.
    pub fn world_path(&self, config_path: &Path) -> PathBuf {
        resolve(config_path, &self.world)
    }

    /// The vehicle file, resolved against the config file's directory.
    pub fn vehicle_path(&self, config_path: &Path) -> Option<PathBuf> {
        self.vehicle.as_ref().map(|v| resolve(config_path, v))
    }

    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let t = &self.training;
        c.int_range("training.episodes", t.episodes as u64, 1, 10_000_000)?;
        c.int_range("training.max_steps", t.max_steps as u64, 1, 1_000_000)?;
        c.range("training.alpha", t.alpha, 0.0, 1.0)?;
        c.range("training.gamma", t.gamma, 0.0, 1.0)?;
        c.range("training.epsilon0", t.epsilon0, 0.0, 1.0)?;
        c.range("training.epsilon_decay", t.epsilon_decay, 0.0, 1.0)?;
        c.range("training.epsilon_min", t.epsilon_min, 0.0, 1.0)?;
        c.require(
            t.epsilon_min <= t.epsilon0,
            "training.epsilon_min",
            t.epsilon_min,
            &format!("must be <= training.epsilon0 ({})", t.epsilon0),
        )?;
        c.range(
            "training.start_clearance_m",
            t.start_clearance_m,
            0.0,
            100.0,
        )?;

        let p = &self.perception;
        c.range("perception.fov_deg", p.fov_deg, 1.0, 180.0)?;
        c.positive("perception.bins_m[0]", p.bins_m[0])?;
        c.require(
            p.bins_m[1].is_finite() && p.bins_m[1] > p.bins_m[0],
            "perception.bins_m[1]",
            p.bins_m[1],
            &format!(
                "bins must be increasing: must be > bins_m[0] ({})",
                p.bins_m[0]
            ),
        )?;
        c.range("perception.zone_split_deg", p.zone_split_deg, 0.0, 180.0)?;
        c.require(
            p.zone_split_deg > 0.0 && p.zone_outer_deg > p.zone_split_deg,
            "perception.zone_outer_deg",
            p.zone_outer_deg,
            &format!(
                "zones must be increasing: must be > perception.zone_split_deg ({})",
                p.zone_split_deg
            ),
        )?;
        c.range("perception.zone_outer_deg", p.zone_outer_deg, 0.0, 180.0)?;

        let a = &self.actions;
        c.range("actions.step_m", a.step_m, 0.01, 100.0)?;
        c.range("actions.turn_deg", a.turn_deg, 0.0, 180.0)?;

        let r = &self.reward;
        for (f, v) in [
            ("reward.r1_forward", r.r1_forward),
            ("reward.r1_diagonal", r.r1_diagonal),
            ("reward.r2_opening", r.r2_opening),
            ("reward.r2_closing", r.r2_closing),
            ("reward.r3_zigzag", r.r3_zigzag),
            ("reward.r4_circle", r.r4_circle),
            ("reward.collision", r.collision),
        ] {
            c.range(f, v, -1e6, 1e6)?;
        }
        c.range("reward.d_collision_m", r.d_collision_m, 0.0, 100.0)?;
        c.positive_max("reward.w_t", r.w_t, 1e3)?;

        let s = &self.sim;
        c.range("sim.physics_dt_s", s.physics_dt_s, 1e-5, 0.1)?;
        c.positive_max("sim.tolerance_pos_m", s.tolerance_pos_m, 100.0)?;
        c.range("sim.tolerance_yaw_deg", s.tolerance_yaw_deg, 0.0, 180.0)?;
        c.positive_max("sim.move_timeout_s", s.move_timeout_s, 3600.0)?;
        c.range("sim.lidar_noise_std_m", s.lidar_noise_std_m, 0.0, 10.0)?;
        c.range("sim.lidar_dropout_prob", s.lidar_dropout_prob, 0.0, 1.0)?;
        Ok(())
    }
}

fn resolve(config_path: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        return p.to_path_buf();
    }
    match config_path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.join(p),
        _ => p.to_path_buf(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<PaperConfig, ConfigError> {
        let p = Path::new("cfg.toml");
        let c: PaperConfig = qavoid_sitl::contract::config::parse_toml(text, p)?;
        c.validate(p)?;
        Ok(c)
    }

    #[test]
    fn minimal_config_gets_spec_defaults() {
        // GIVEN only a world WHEN parsed THEN every section holds Table I / SPEC defaults
        let c = parse("world = \"w.toml\"").unwrap();
        assert_eq!(c, PaperConfig::with_world("w.toml"));
        assert_eq!(c.training.episodes, 600);
        assert_eq!(c.reward.d_collision_m, 1.2);
        assert_eq!(c.sim.fidelity, Fidelity::Physics);
    }

    #[test]
    fn out_of_range_values_name_file_field_and_range() {
        for (text, field) in [
            ("[training]\nalpha = 1.5", "training.alpha"),
            (
                "[training]\nepsilon_min = 0.5\nepsilon0 = 0.1",
                "training.epsilon_min",
            ),
            ("[reward]\nd_collision_m = -1.0", "reward.d_collision_m"),
            ("[perception]\nbins_m = [5.5, 3.0]", "perception.bins_m[1]"),
            (
                "[perception]\nzone_outer_deg = 20.0",
                "perception.zone_outer_deg",
            ),
            ("[sim]\nphysics_dt_s = 0.5", "sim.physics_dt_s"),
        ] {
            let e = parse(&format!("world = \"w.toml\"\n{text}"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("cfg.toml") && e.contains(field), "{text}: {e}");
        }
    }

    #[test]
    fn unknown_field_is_refused() {
        let e = parse("world = \"w\"\n[training]\nalfa = 0.5")
            .unwrap_err()
            .to_string();
        assert!(e.contains("alfa"), "{e}");
    }

    #[test]
    fn world_path_is_relative_to_the_config_file() {
        let c = PaperConfig::with_world("worlds/paper.toml");
        assert_eq!(
            c.world_path(Path::new("configs/paper.toml")),
            PathBuf::from("configs/worlds/paper.toml")
        );
        assert_eq!(
            c.world_path(Path::new("paper.toml")),
            PathBuf::from("worlds/paper.toml")
        );
    }
}

#[cfg(test)]
mod file_tests {
    use super::*;

    #[test]
    fn configs_paper_toml_is_exactly_the_spec_defaults() {
        // GIVEN the shipped config WHEN loaded THEN it equals the built-in defaults, so the
        // comments in it and the code cannot drift apart
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml");
        let c = PaperConfig::load(&p).unwrap();
        assert_eq!(c, PaperConfig::with_world("worlds/paper.toml"));
    }
}
