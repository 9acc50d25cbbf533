//! Wind: a constant NED velocity plus seeded gusts, each axis a first-order Gauss-Markov
//! process (exponentially correlated noise, the discrete form is exact for any step). The
//! dynamics apply it as drag on the air-relative velocity. Default: no wind.

use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::Vec3;

/// `[wind]`: constant wind plus gusts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind velocity (where the air moves to), NED, m/s.
    pub constant_ned_mps: [f64; 3],
    /// Stationary std of the gust on each horizontal axis, m/s (vertical gets half).
    pub gust_std_mps: f64,
    /// Gust correlation time, s.
    pub gust_time_constant_s: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            constant_ned_mps: [0.0; 3],
            gust_std_mps: 0.0,
            gust_time_constant_s: 2.0,
        }
    }
}

impl WindConfig {
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        for (i, v) in self.constant_ned_mps.iter().enumerate() {
            c.range(&format!("wind.constant_ned_mps[{i}]"), *v, -30.0, 30.0)?;
        }
        c.range("wind.gust_std_mps", self.gust_std_mps, 0.0, 15.0)?;
        c.range(
            "wind.gust_time_constant_s",
            self.gust_time_constant_s,
            0.01,
            600.0,
        )
    }
}

/// The wind state.
#[derive(Debug, Clone)]
pub struct Wind {
    pub config: WindConfig,
    rng: ChaCha8Rng,
    mean: Vec3,
    gust: Vec3,
    velocity: Vec3,
}

impl Wind {
    pub fn new(config: WindConfig, rng: ChaCha8Rng) -> Self {
        let mean = Vec3::new(
            config.constant_ned_mps[0],
            config.constant_ned_mps[1],
            config.constant_ned_mps[2],
        );
        Self {
            config,
            rng,
            mean,
            gust: Vec3::zeros(),
            velocity: mean,
        }
    }

    /// A new configuration; the random stream continues, gusts restart from calm.
    pub fn reconfigure(&mut self, config: WindConfig) {
        self.mean = Vec3::new(
            config.constant_ned_mps[0],
            config.constant_ned_mps[1],
            config.constant_ned_mps[2],
        );
        self.config = config;
        self.reset();
    }

    /// Calms the gusts (the mean wind stays).
    pub fn reset(&mut self) {
        self.gust = Vec3::zeros();
        self.velocity = self.mean;
    }

    /// Advances the gusts by `dt_s`.
    pub fn advance(&mut self, dt_s: f64) {
        let s = self.config.gust_std_mps;
        if s == 0.0 {
            return;
        }
        let a = (-dt_s / self.config.gust_time_constant_s).exp();
        let k = (1.0 - a * a).sqrt();
        for (i, axis_std) in [s, s, 0.5 * s].into_iter().enumerate() {
            let n: f64 = self.rng.sample(StandardNormal);
            self.gust[i] = a * self.gust[i] + k * axis_std * n;
        }
        self.velocity = self.mean + self.gust;
    }

    /// Wind velocity now, NED, m/s.
    pub fn velocity_ned_mps(&self) -> &Vec3 {
        &self.velocity
    }
}
