//! The simulator's configuration (`configs/vehicle/quad.toml`): every section with its
//! defaults, its TOML form and its checks.

use std::path::Path;

use crate::contract::config::{Check, ConfigError};
use crate::control::{ControlConfig, Limits};
use crate::dynamics::VehicleConfig;
use crate::estimator::EstimatorConfig;
use crate::lidar::LidarConfig;
use crate::wind::WindConfig;

/// Smallest and largest physics step accepted, seconds.
pub const PHYSICS_DT_RANGE_S: (f64, f64) = (1e-4, 0.02);

/// Full simulator configuration (`configs/vehicle/quad.toml`). Every section and field has a
/// default (the values of that file), so a file only needs what it changes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics integration step, seconds (default 0.001; the paper's trainer used 0.01).
    pub physics_dt_s: f64,
    /// Radius of the vehicle's body sphere for contact, metres (default 0.25).
    pub body_radius_m: f64,
    /// The lidar.
    pub lidar: LidarConfig,
    /// The airframe.
    pub vehicle: VehicleConfig,
    /// Gains and rates of the control cascade.
    pub control: ControlConfig,
    /// Speed and yaw-rate limits.
    pub limits: Limits,
    /// Estimate error model (default exact).
    pub estimator: EstimatorConfig,
    /// Wind (default none).
    pub wind: WindConfig,
}

impl SimConfig {
    /// Loads and validates a vehicle/sim config file.
    pub fn load(path: &Path) -> Result<SimConfig, ConfigError> {
        let c: SimConfig = crate::contract::config::load_toml(path)?;
        c.validate(path)?;
        Ok(c)
    }

    /// The config as TOML text (round-trips through [`SimConfig::load`]); recorded next to
    /// training results so a run can be repeated.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a SimConfig always serialises: plain numbers and arrays")
    }

    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let (lo, hi) = PHYSICS_DT_RANGE_S;
        c.require(
            self.physics_dt_s.is_finite() && self.physics_dt_s >= lo && self.physics_dt_s <= hi,
            "physics_dt_s",
            self.physics_dt_s,
            &format!(
                "must be in [{lo}, {hi}] s. The paper (Section IV) flew its low-level control at \
                 0.001 s (recommended) and 0.01 s (still accurate); at 0.1 s the vehicle missed \
                 its poses, lost stability and fell, so coarser steps are refused rather than \
                 flown. Use 0.001 for fidelity or 0.01 for fast training"
            ),
        )?;
        c.range("body_radius_m", self.body_radius_m, 0.01, 5.0)?;
        // The lidar's own ranges, named with their section so the message points at the line.
        c.int_range("lidar.beams", self.lidar.beams as u64, 1, 3600)?;
        c.range("lidar.range_m", self.lidar.range_m, 1e-3, 1e4)?;
        c.range("lidar.noise_std_m", self.lidar.noise_std_m, 0.0, 1e3)?;
        c.range("lidar.dropout_prob", self.lidar.dropout_prob, 0.0, 1.0)?;
        self.vehicle.validate(path)?;
        self.control.validate(path, self.physics_dt_s)?;
        self.limits.validate(path)?;
        self.estimator.validate(path)?;
        self.wind.validate(path)
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            physics_dt_s: 0.001,
            body_radius_m: 0.25,
            lidar: LidarConfig::default(),
            vehicle: VehicleConfig::default(),
            control: ControlConfig::default(),
            limits: Limits::default(),
            estimator: EstimatorConfig::default(),
            wind: WindConfig::default(),
        }
    }
}
