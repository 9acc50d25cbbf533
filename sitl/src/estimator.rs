//! The state estimate the controller (and MAVLink telemetry) sees: truth plus configurable white
//! noise and slow drift. The paper's future work asks how positioning error changes the learned
//! behaviour; this is the knob. Default: exact (estimate == truth, no random draws at all).
//!
//! The error is resampled once per control period (`dt` passed in), seeded: the same seed gives
//! the same error sequence. Drift is a random walk (intensity in m/√s) plus a constant rate.

use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::{Quat, Vec3};
use crate::state::{BodyState, Estimate};

/// `[estimator]`: error model of the estimate. All zero by default.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// White position noise, std per axis, m.
    pub pos_noise_std_m: f64,
    /// White velocity noise, std per axis, m/s.
    pub vel_noise_std_mps: f64,
    /// White attitude noise, std per axis of a small rotation, rad.
    pub att_noise_std_rad: f64,
    /// White body-rate noise, std per axis, rad/s.
    pub rate_noise_std_radps: f64,
    /// Position random walk: the drift's std grows as this times sqrt(t), m/√s per axis.
    pub pos_drift_rw_m_per_sqrt_s: f64,
    /// Constant position drift rate, NED, m/s.
    pub pos_drift_rate_ned_mps: [f64; 3],
    /// Constant heading drift rate, rad/s.
    pub yaw_drift_rate_radps: f64,
    /// Horizontal position drift at this constant speed, m/s, in a direction that itself
    /// random-walks ([`DRIFT_HEADING_RW_RAD_PER_SQRT_S`]) from a uniformly drawn start: the
    /// estimate walks away from the truth like a slowly wandering odometry error. Default 0.
    pub pos_drift_speed_mps: f64,
}

/// How fast the direction of [`EstimatorConfig::pos_drift_speed_mps`] wanders: its standard
/// deviation grows as this times sqrt(t), rad/√s. 0.5 rad/√s turns it by about 30° in a second
/// and leaves it roughly straight over one move, so the error grows nearly linearly over a few
/// seconds and wanders over a flight.
pub const DRIFT_HEADING_RW_RAD_PER_SQRT_S: f64 = 0.5;

impl EstimatorConfig {
    /// True when the estimate is exactly the truth.
    pub fn is_exact(&self) -> bool {
        *self == Self::default()
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("estimator.pos_noise_std_m", self.pos_noise_std_m, 0.0, 10.0)?;
        c.range(
            "estimator.vel_noise_std_mps",
            self.vel_noise_std_mps,
            0.0,
            10.0,
        )?;
        c.range(
            "estimator.att_noise_std_rad",
            self.att_noise_std_rad,
            0.0,
            0.5,
        )?;
        c.range(
            "estimator.rate_noise_std_radps",
            self.rate_noise_std_radps,
            0.0,
            5.0,
        )?;
        c.range(
            "estimator.pos_drift_rw_m_per_sqrt_s",
            self.pos_drift_rw_m_per_sqrt_s,
            0.0,
            10.0,
        )?;
        for (i, v) in self.pos_drift_rate_ned_mps.iter().enumerate() {
            c.range(
                &format!("estimator.pos_drift_rate_ned_mps[{i}]"),
                *v,
                -10.0,
                10.0,
            )?;
        }
        c.range(
            "estimator.yaw_drift_rate_radps",
            self.yaw_drift_rate_radps,
            -1.0,
            1.0,
        )?;
        c.range(
            "estimator.pos_drift_speed_mps",
            self.pos_drift_speed_mps,
            0.0,
            10.0,
        )
    }
}

/// The estimator's error state.
#[derive(Debug, Clone)]
pub struct Estimator {
    pub config: EstimatorConfig,
    exact: bool,
    rng: ChaCha8Rng,
    drift_pos_m: Vec3,
    drift_yaw_rad: f64,
    /// Direction of the constant-speed drift (NED, from north), drawn at its first use.
    drift_heading_rad: Option<f64>,
    noise_pos_m: Vec3,
    noise_vel_mps: Vec3,
    noise_att: Quat,
    noise_rate_radps: Vec3,
}

impl Estimator {
    pub fn new(config: EstimatorConfig, rng: ChaCha8Rng) -> Self {
        Self {
            exact: config.is_exact(),
            config,
            rng,
            drift_pos_m: Vec3::zeros(),
            drift_yaw_rad: 0.0,
            drift_heading_rad: None,
            noise_pos_m: Vec3::zeros(),
            noise_vel_mps: Vec3::zeros(),
            noise_att: Quat::identity(),
            noise_rate_radps: Vec3::zeros(),
        }
    }

    /// Zeroes the drift (a fresh start, e.g. a new episode); noise continues its sequence.
    pub fn reset(&mut self) {
        self.drift_pos_m = Vec3::zeros();
        self.drift_yaw_rad = 0.0;
        self.drift_heading_rad = None;
    }

    /// Current position drift (estimate minus truth, without the white noise), m.
    pub fn drift_pos_m(&self) -> Vec3 {
        self.drift_pos_m
    }

    fn gauss3(&mut self, std: f64) -> Vec3 {
        if std == 0.0 {
            return Vec3::zeros();
        }
        let mut v = Vec3::zeros();
        for i in 0..3 {
            let n: f64 = self.rng.sample(StandardNormal);
            v[i] = n * std;
        }
        v
    }

    /// Advances drift by `dt_s` and draws fresh white noise.
    pub fn advance(&mut self, dt_s: f64) {
        if self.exact {
            return;
        }
        let c = self.config.clone();
        let rw = self.gauss3(c.pos_drift_rw_m_per_sqrt_s * dt_s.sqrt());
        let rate = Vec3::new(
            c.pos_drift_rate_ned_mps[0],
            c.pos_drift_rate_ned_mps[1],
            c.pos_drift_rate_ned_mps[2],
        );
        self.drift_pos_m += rw + rate * dt_s;
        self.drift_yaw_rad += c.yaw_drift_rate_radps * dt_s;
        if c.pos_drift_speed_mps > 0.0 {
            let rng = &mut self.rng;
            let h = *self
                .drift_heading_rad
                .get_or_insert_with(|| rng.random::<f64>() * std::f64::consts::TAU);
            let step = c.pos_drift_speed_mps * dt_s;
            self.drift_pos_m += Vec3::new(step * h.cos(), step * h.sin(), 0.0);
            let z: f64 = self.rng.sample(StandardNormal);
            self.drift_heading_rad = Some(h + DRIFT_HEADING_RW_RAD_PER_SQRT_S * dt_s.sqrt() * z);
        }
        self.noise_pos_m = self.gauss3(c.pos_noise_std_m);
        self.noise_vel_mps = self.gauss3(c.vel_noise_std_mps);
        let a = self.gauss3(c.att_noise_std_rad);
        self.noise_att = Quat::from_scaled_axis(a);
        self.noise_rate_radps = self.gauss3(c.rate_noise_std_radps);
    }

    /// The estimate of `truth` under the current error.
    pub fn apply(&self, truth: &BodyState) -> Estimate {
        if self.exact {
            return Estimate {
                pos_ned_m: truth.pos_ned_m,
                vel_ned_mps: truth.vel_ned_mps,
                att: truth.att,
                rate_frd_radps: truth.rate_frd_radps,
            };
        }
        let yaw = Quat::from_euler_angles(0.0, 0.0, self.drift_yaw_rad);
        Estimate {
            pos_ned_m: truth.pos_ned_m + self.drift_pos_m + self.noise_pos_m,
            vel_ned_mps: truth.vel_ned_mps + self.noise_vel_mps,
            att: yaw * truth.att * self.noise_att,
            rate_frd_radps: truth.rate_frd_radps + self.noise_rate_radps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn drifting(speed_mps: f64, seed: u64) -> Estimator {
        Estimator::new(
            EstimatorConfig {
                pos_drift_speed_mps: speed_mps,
                ..EstimatorConfig::default()
            },
            ChaCha8Rng::seed_from_u64(seed),
        )
    }

    #[test]
    fn drift_walks_away_at_the_given_speed_in_a_wandering_direction() {
        // GIVEN a 0.2 m/s drift WHEN 3 s pass in 10 ms periods
        let mut e = drifting(0.2, 5);
        let (mut path_m, mut last) = (0.0, Vec3::zeros());
        let mut headings = Vec::new();
        for _ in 0..300 {
            e.advance(0.01);
            let d = e.drift_pos_m();
            let step = d - last;
            path_m += step.norm();
            headings.push(step.y.atan2(step.x));
            last = d;
        }
        // THEN the estimate moved exactly 0.2 m/s x 3 s along its path, horizontally
        assert!((path_m - 0.6).abs() < 1e-9, "path {path_m}");
        assert_eq!(last.z, 0.0);
        // and got at most that far from the truth, but most of it (the direction wanders
        // slowly)
        let away = last.norm();
        assert!(away <= 0.6 + 1e-12 && away > 0.3, "away {away}");
        // and the direction did wander
        let turned = headings
            .windows(2)
            .map(|w| wrap_pi_(w[1] - w[0]).abs())
            .sum::<f64>();
        assert!(turned > 0.1, "turned {turned}");
    }

    fn wrap_pi_(a: f64) -> f64 {
        crate::contract::geometry::wrap_pi(a)
    }

    #[test]
    fn drift_is_seeded_and_restarts_from_zero_at_reset() {
        let run = |seed| {
            let mut e = drifting(0.5, seed);
            for _ in 0..100 {
                e.advance(0.01);
            }
            e.drift_pos_m()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        let mut e = drifting(0.5, 1);
        e.advance(0.01);
        e.reset();
        assert_eq!(e.drift_pos_m(), Vec3::zeros());
        // zero speed: the estimate stays exact
        assert!(EstimatorConfig::default().is_exact());
    }
}
