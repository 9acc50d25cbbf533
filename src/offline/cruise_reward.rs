//! `[cruise]` of a cruise training config (`configs/cruise.toml`): what a decision on the move
//! is worth, and the range of vehicle responses each episode draws from. Offline only.
//!
//! The reward per decision period:
//! - progress: `progress_per_m` per metre flown closer to the goal (a goal-free, wander cruise:
//!   per metre flown at all), so a faster way there earns the same sum sooner;
//! - time: `time_cost_per_s` for every second flown, the price that makes speed pay;
//! - arrival: `arrival_bonus` once, within `arrival_radius_m` (the next goal is drawn from
//!   there, as a mission flies its legs);
//! - the rules: `override_cost` when the speed-aware shield or the fence changed the command
//!   (the table should not lean on the brake), `eq12_cost` when a return is nearer than the
//!   paper's collision distance (eq. 12; the flight goes on);
//! - contact: the paper's collision reward (`[reward] collision`), and the episode ends.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::control::ResponseRanges;

/// `[cruise]`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CruiseTraining {
    pub reward: CruiseReward,
    /// The vehicle responses drawn per episode (`[cruise.response]`).
    pub response: ResponseRanges,
}

/// `[cruise.reward]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CruiseReward {
    pub progress_per_m: f64,
    pub time_cost_per_s: f64,
    pub arrival_bonus: f64,
    pub arrival_radius_m: f64,
    pub override_cost: f64,
    pub eq12_cost: f64,
    /// A price per metre flown, whatever its direction: a detour costs its length even when
    /// it is fast (0: only time and progress count).
    #[serde(default)]
    pub path_cost_per_m: f64,
}

impl Default for CruiseReward {
    /// A metre closer is worth 1; a second costs 1, so only flights faster than 1 m/s towards
    /// the goal gain; arrival 10; a refused pick 0.2; eq. 12 left to the brake (0: at 5 it
    /// swamped progress on the development suite, docs/RESULTS.md "Cruise").
    fn default() -> Self {
        Self {
            progress_per_m: 1.0,
            time_cost_per_s: 1.0,
            arrival_bonus: 10.0,
            arrival_radius_m: 1.0,
            override_cost: 0.2,
            eq12_cost: 0.0,
            path_cost_per_m: 0.0,
        }
    }
}

/// What happened in one decision period, as the reward sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodOutcome {
    /// Metres flown closer to the goal (goal-free: metres flown).
    pub progress_m: f64,
    /// Metres flown (any direction).
    pub path_m: f64,
    pub time_s: f64,
    pub arrived: bool,
    pub overridden: bool,
    pub eq12: bool,
}

impl CruiseReward {
    /// The reward of a period without contact.
    pub fn of(&self, o: &PeriodOutcome) -> f64 {
        self.progress_per_m * o.progress_m
            - self.time_cost_per_s * o.time_s
            - self.path_cost_per_m * o.path_m
            + if o.arrived { self.arrival_bonus } else { 0.0 }
            - if o.overridden {
                self.override_cost
            } else {
                0.0
            }
            - if o.eq12 { self.eq12_cost } else { 0.0 }
    }
}

impl CruiseTraining {
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let r = &self.reward;
        for (name, v, lo, hi) in [
            ("progress_per_m", r.progress_per_m, 0.0, 1000.0),
            ("time_cost_per_s", r.time_cost_per_s, 0.0, 1000.0),
            ("arrival_bonus", r.arrival_bonus, 0.0, 10_000.0),
            ("arrival_radius_m", r.arrival_radius_m, 0.05, 100.0),
            ("override_cost", r.override_cost, 0.0, 1000.0),
            ("eq12_cost", r.eq12_cost, 0.0, 1000.0),
            ("path_cost_per_m", r.path_cost_per_m, 0.0, 1000.0),
        ] {
            c.range(&format!("{prefix}.reward.{name}"), v, lo, hi)?;
        }
        self.response.validate(path, &format!("{prefix}.response"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_pays_and_the_rules_cost() {
        let r = CruiseReward::default();
        let o = |progress_m: f64| PeriodOutcome {
            progress_m,
            path_m: progress_m,
            time_s: 0.2,
            arrived: false,
            overridden: false,
            eq12: false,
        };
        // 4 m/s straight at the goal beats 1.5 m/s, which beats hovering
        assert!(r.of(&o(0.8)) > r.of(&o(0.3)) && r.of(&o(0.3)) > r.of(&o(0.0)));
        let braked = PeriodOutcome {
            overridden: true,
            ..o(0.8)
        };
        assert!(r.of(&braked) < r.of(&o(0.8)));
        let bad = CruiseTraining {
            reward: CruiseReward {
                arrival_radius_m: 0.0,
                ..r
            },
            ..CruiseTraining::default()
        };
        let e = bad
            .validate(Path::new("c.toml"), "cruise")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cruise.reward.arrival_radius_m"), "{e}");
    }
}
