//! `[limits]`: the speed and yaw-rate limits every loop of the cascade respects. Its own file so
//! that the loops (position, velocity) read it without importing the cascade built on them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::Vec3;

/// `[limits]`: what the vehicle may be asked to do (PX4 `MPC_XY_VEL_MAX`, `MPC_Z_VEL_MAX_*`,
/// `MPC_YAWRAUTO_MAX`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Horizontal speed limit (norm of north/east velocity), m/s.
    pub max_horizontal_speed_mps: f64,
    /// Vertical speed limit, up and down, m/s.
    pub max_vertical_speed_mps: f64,
    /// Yaw-rate limit, deg/s.
    pub max_yaw_rate_degps: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_horizontal_speed_mps: 2.5,
            max_vertical_speed_mps: 1.5,
            max_yaw_rate_degps: 120.0,
        }
    }
}

impl Limits {
    /// `v` with its horizontal norm and vertical component within the limits.
    pub fn clamp_velocity(&self, v: &Vec3) -> Vec3 {
        let mut out = *v;
        let h = v.xy().norm();
        if h > self.max_horizontal_speed_mps {
            let s = self.max_horizontal_speed_mps / h;
            out.x *= s;
            out.y *= s;
        }
        out.z = out
            .z
            .clamp(-self.max_vertical_speed_mps, self.max_vertical_speed_mps);
        out
    }

    pub fn max_yaw_rate_radps(&self) -> f64 {
        self.max_yaw_rate_degps.to_radians()
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(
            "limits.max_horizontal_speed_mps",
            self.max_horizontal_speed_mps,
            0.1,
            30.0,
        )?;
        c.range(
            "limits.max_vertical_speed_mps",
            self.max_vertical_speed_mps,
            0.1,
            20.0,
        )?;
        c.range(
            "limits.max_yaw_rate_degps",
            self.max_yaw_rate_degps,
            1.0,
            720.0,
        )
    }
}
