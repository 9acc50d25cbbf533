//! The goal's reward terms added to the paper's (eqs. 7-11, `crate::offline::reward`), which
//! stay as they are: progress towards the goal, the arrival bonus and a price on time; a
//! collision (eq. 12) keeps the paper's collision reward. Pure functions.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};

use crate::offline::reward::RewardTerms;

/// The goal's reward settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalRewardConfig {
    /// Reward per metre flown closer to the goal (negative when moving away).
    pub progress_per_m: f64,
    /// Once, on arrival (the episode then ends, bootstrap-free like a success).
    pub arrival_bonus: f64,
    /// Arrived within this horizontal distance, metres.
    pub arrival_radius_m: f64,
    /// Taken from every decision that does not arrive. Progress alone telescopes (any path
    /// to the goal earns the same sum), while the paper's r1 pays +0.2 for each step ahead:
    /// without a price on time the longest forward path to the goal would pay best.
    #[serde(default)]
    pub step_cost: f64,
}

impl Default for GoalRewardConfig {
    /// A 1 m step straight at the goal earns +0.5, as much as the paper's best step (r1 + r2 =
    /// 0.4) and so neither drowns the obstacle terms nor is drowned by them; arrival +10, a
    /// tenth of the collision penalty.
    fn default() -> Self {
        Self {
            progress_per_m: 0.5,
            arrival_bonus: 10.0,
            arrival_radius_m: 1.0,
            step_cost: 0.0,
        }
    }
}

impl GoalRewardConfig {
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(
            &format!("{prefix}.progress_per_m"),
            self.progress_per_m,
            0.0,
            100.0,
        )?;
        c.range(
            &format!("{prefix}.arrival_bonus"),
            self.arrival_bonus,
            0.0,
            1000.0,
        )?;
        c.range(&format!("{prefix}.step_cost"), self.step_cost, 0.0, 100.0)?;
        c.positive_max(
            &format!("{prefix}.arrival_radius_m"),
            self.arrival_radius_m,
            100.0,
        )
    }
}

/// The goal's terms of one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct GoalTerms {
    pub progress: f64,
    pub arrival: f64,
    /// `-step_cost`, or 0 on arrival.
    pub time: f64,
    /// Within the arrival radius after this step: the episode ends.
    pub arrived: bool,
    /// The paper's total plus the goal's terms; the collision value alone on a collision.
    pub total: f64,
}

/// The step's goal terms given the distance to the goal before and after, added to the
/// paper's `paper` terms. A collision keeps the paper's collision reward untouched (and
/// arrival does not count: the episode ended in a collision).
pub fn goal_terms(
    paper: &RewardTerms,
    prev_distance_m: f64,
    distance_m: f64,
    cfg: &GoalRewardConfig,
) -> GoalTerms {
    if paper.collision {
        return GoalTerms {
            total: paper.total,
            ..GoalTerms::default()
        };
    }
    let progress = cfg.progress_per_m * (prev_distance_m - distance_m);
    let arrived = distance_m <= cfg.arrival_radius_m;
    let arrival = if arrived { cfg.arrival_bonus } else { 0.0 };
    let time = if arrived { 0.0 } else { -cfg.step_cost };
    GoalTerms {
        progress,
        arrival,
        time,
        arrived,
        total: paper.total + progress + arrival + time,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_validates_with_field_names() {
        let p = Path::new("goal.toml");
        assert!(GoalRewardConfig::default()
            .validate(p, "goal.reward")
            .is_ok());
        let bad = GoalRewardConfig {
            arrival_radius_m: 0.0,
            ..Default::default()
        };
        assert!(bad
            .validate(p, "goal.reward")
            .unwrap_err()
            .to_string()
            .contains("arrival_radius_m"));
    }

    #[test]
    fn progress_and_arrival_add_to_the_paper_terms_and_collision_overrides() {
        let cfg = GoalRewardConfig::default();
        let paper = RewardTerms {
            r1: 0.2,
            r2: -0.2,
            total: 0.0,
            ..Default::default()
        };
        let t = goal_terms(&paper, 10.0, 9.0, &cfg);
        assert!((t.progress - 0.5).abs() < 1e-12 && !t.arrived && (t.total - 0.5).abs() < 1e-12);
        let away = goal_terms(&paper, 9.0, 9.7, &cfg);
        assert!(away.progress < 0.0 && away.total < 0.0);
        let home = goal_terms(&paper, 1.8, 0.8, &cfg);
        assert!(home.arrived && (home.total - 10.5).abs() < 1e-12);
        let crash = RewardTerms {
            collision: true,
            total: -100.0,
            ..Default::default()
        };
        let c = goal_terms(&crash, 1.8, 0.8, &cfg);
        assert_eq!((c.total, c.arrived), (-100.0, false));
        // time has a price on every step but the arriving one
        let priced = GoalRewardConfig {
            step_cost: 0.3,
            ..cfg.clone()
        };
        let t = goal_terms(&paper, 10.0, 9.0, &priced);
        assert!(
            (t.total - 0.2).abs() < 1e-12 && (t.time + 0.3).abs() < 1e-12,
            "{t:?}"
        );
        assert_eq!(goal_terms(&paper, 1.8, 0.8, &priced).time, 0.0);
    }
}
