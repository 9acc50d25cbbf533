//! How the vehicle follows a moving setpoint, drawn per training episode (domain
//! randomization), so a table trained in the simulator does not learn one controller's quirks.
//!
//! The ranges span what the two autopilots' position controllers give with their stock and
//! commonly tuned parameters:
//! - position loop gain (the inverse of the position time constant): PX4 `MPC_XY_P` (default
//!   0.95 1/s, `mc_pos_control` multicopter_position_control_params.c), ArduPilot
//!   `PSC_POSXY_P` (default 1.0, AC_PosControl.cpp); the simulator's own default is 1.8;
//! - horizontal acceleration limit: ArduPilot `WPNAV_ACCEL` (default 250 cm/s², AC_WPNav.h
//!   `WPNAV_ACCELERATION_MS` 2.5), PX4 `MPC_ACC_HOR` (default 3 m/s², range 2-15) and
//!   `MPC_ACC_HOR_MAX` (default 5 m/s², multicopter_position_control_limits_params.c);
//! - the command's latency: the companion's link and the autopilot's setpoint handling
//!   (a MAVLink message over a serial or UDP link and the next position-loop run: tens of
//!   milliseconds, up to 0.15 s on a busy link).
//!
//! Pure: the draw takes its random numbers as an argument.

use std::collections::VecDeque;
use std::path::Path;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::position::PositionGains;
use super::velocity::VelocityGains;
use crate::contract::config::{Check, ConfigError};
use crate::state::Setpoint;

/// Ranges `[low, high]` a [`Response`] is drawn from, uniformly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResponseRanges {
    /// Horizontal position gain, (m/s) per m (1 / time constant).
    pub kp_horizontal: [f64; 2],
    /// Horizontal acceleration limit, m/s².
    pub max_horizontal_accel_mps2: [f64; 2],
    /// Latency of a setpoint before the controller tracks it, seconds.
    pub latency_s: [f64; 2],
}

impl Default for ResponseRanges {
    /// PX4's and ArduPilot's stock values and the simulator's own, with their latency.
    fn default() -> Self {
        Self {
            kp_horizontal: [0.9, 1.8],
            max_horizontal_accel_mps2: [2.5, 5.0],
            latency_s: [0.02, 0.15],
        }
    }
}

/// One vehicle's response to setpoints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Response {
    pub kp_horizontal: f64,
    pub max_horizontal_accel_mps2: f64,
    pub latency_s: f64,
}

impl ResponseRanges {
    /// A response drawn uniformly within the ranges.
    pub fn draw(&self, rng: &mut impl Rng) -> Response {
        let mut u = |[lo, hi]: [f64; 2]| lo + (hi - lo) * rng.random::<f64>();
        Response {
            kp_horizontal: u(self.kp_horizontal),
            max_horizontal_accel_mps2: u(self.max_horizontal_accel_mps2),
            latency_s: u(self.latency_s),
        }
    }

    /// Checks each range (low <= high, within what the cascade accepts); `prefix` names the
    /// table holding it.
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        for (name, [lo, hi], min, max) in [
            ("kp_horizontal", self.kp_horizontal, 0.1, 20.0),
            (
                "max_horizontal_accel_mps2",
                self.max_horizontal_accel_mps2,
                0.1,
                30.0,
            ),
            ("latency_s", self.latency_s, 0.0, 2.0),
        ] {
            let field = format!("{prefix}.{name}");
            c.range(&field, lo, min, max)?;
            c.range(&field, hi, lo, max)?;
        }
        Ok(())
    }
}

impl Response {
    /// The cascade's gains and limit set to this response (the latency is the simulator's:
    /// [`crate::sim::Sim::set_response`]).
    pub fn apply(&self, position: &mut PositionGains, velocity: &mut VelocityGains) {
        position.kp_horizontal = self.kp_horizontal;
        velocity.max_horizontal_accel_mps2 = self.max_horizontal_accel_mps2;
    }
}

/// Setpoints waiting out a latency, each with the physics step it takes effect at.
#[derive(Debug, Clone, Default)]
pub struct SetpointDelay {
    latency_steps: u64,
    pending: VecDeque<(u64, Setpoint)>,
}

impl SetpointDelay {
    /// A delay of `latency_s` at physics step `dt_s` (rounded to whole steps).
    pub fn new(latency_s: f64, dt_s: f64) -> Self {
        Self {
            latency_steps: (latency_s.max(0.0) / dt_s).round() as u64,
            pending: VecDeque::new(),
        }
    }

    /// `sp` given at physics step `now`: returned to be tracked at once when there is no
    /// latency, else held until [`Self::due`].
    pub fn hold(&mut self, now: u64, sp: Setpoint) -> Option<Setpoint> {
        if self.latency_steps == 0 {
            return Some(sp);
        }
        self.pending.push_back((now + self.latency_steps, sp));
        None
    }

    /// The next held setpoint whose time has come at physics step `now`, oldest first.
    pub fn due(&mut self, now: u64) -> Option<Setpoint> {
        match self.pending.front() {
            Some(&(at, _)) if at <= now => self.pending.pop_front().map(|(_, sp)| sp),
            _ => None,
        }
    }

    /// Drops what is held (a reset).
    pub fn clear(&mut self) {
        self.pending.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn draws_stay_in_their_ranges_and_bad_ranges_name_the_field() {
        let r = ResponseRanges::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let d = r.draw(&mut rng);
            assert!((0.9..=1.8).contains(&d.kp_horizontal));
            assert!((2.5..=5.0).contains(&d.max_horizontal_accel_mps2));
            assert!((0.02..=0.15).contains(&d.latency_s));
        }
        r.validate(Path::new("c.toml"), "cruise.response").unwrap();
        let bad = ResponseRanges {
            latency_s: [0.2, 0.1],
            ..r
        };
        let e = bad
            .validate(Path::new("c.toml"), "cruise.response")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cruise.response.latency_s"), "{e}");
    }

    #[test]
    fn a_delayed_setpoint_takes_effect_after_its_latency_in_order() {
        let sp = |x: f64| Setpoint {
            yaw_rad: Some(x),
            ..Setpoint::default()
        };
        let mut d = SetpointDelay::new(0.05, 0.01);
        assert_eq!(d.hold(10, sp(1.0)), None);
        assert_eq!(d.hold(12, sp(2.0)), None);
        assert_eq!(d.due(14), None);
        assert_eq!(d.due(15), Some(sp(1.0)));
        assert_eq!(d.due(16), None);
        assert_eq!(d.due(17), Some(sp(2.0)));
        let mut now = SetpointDelay::new(0.0, 0.01);
        assert_eq!(now.hold(3, sp(1.0)), Some(sp(1.0)));
    }
}
