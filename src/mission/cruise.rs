//! Cruise flight: decisions at a fixed rate of the vehicle's time while the vehicle keeps
//! moving, each a heading and a speed ([`CruiseCommand`], from the one decision rule), flown as
//! a position target that moves along the heading at the commanded speed plus the same
//! velocity as feed-forward, yaw along the travel ([`CruiseSetpoint`]; why this and not bare
//! velocity setpoints: docs/FLYING.md, "Cruise setpoints").
//!
//! The moving target ([`Carrot`]) is what both autopilots do themselves with a position +
//! velocity target: ArduCopter's GUIDED advances its position target by the velocity target
//! every cycle (`mode_guided.cpp`, `posvel_control_run`), PX4's position controller adds the
//! position error times MPC_XY_P to the velocity feed-forward (`PositionControl.cpp`,
//! `_positionControl`). Sent at 20 Hz, the target stays a lag's distance ahead of the
//! vehicle, so the position term only corrects drift and the vehicle flies the feed-forward.
//!
//! What the vehicle allows ([`CruiseSettings::vehicle_max_mps`], from its own parameters):
//! the commanded speed is capped there. A vehicle that falls behind its target (wind, a slow
//! controller) slows the flight down: above [`LAG_SLOW_M`] of lag the speed is scaled down,
//! and the target is never more than [`LEASH_M`] ahead of the vehicle, so the shield does not
//! have to brake at every decision for a target the vehicle cannot follow.
//!
//! Pure: no clock, no I/O.

use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::pose::Pose;

/// Decide every this long in cruise flight by default, seconds of vehicle time (10 Hz).
pub const CRUISE_DECISION_PERIOD_S: f64 = 0.1;
/// Above this lag (target ahead of the vehicle along the travel), the speed is scaled down
/// by `LAG_SLOW_M / lag`, metres.
pub const LAG_SLOW_M: f64 = 1.5;
/// The target is never further than this from the vehicle, metres.
pub const LEASH_M: f64 = 3.0;
/// The slowest the lag rule scales the speed to, as a fraction of the command.
pub const LAG_MIN_FRACTION: f64 = 0.25;

/// One cruise decision: where to head and how fast.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CruiseCommand {
    /// The heading to travel along, NED (clockwise from north), radians.
    pub heading_rad: f64,
    /// The ground speed to travel at, m/s (0: brake and hold).
    pub speed_mps: f64,
}

/// What a cruise rule answers at a decision: the command and what the decision log says.
#[derive(Debug, Clone, PartialEq)]
pub struct CruiseDecision {
    pub command: CruiseCommand,
    /// The state the table saw (its own numbering).
    pub state_id: u32,
    /// The table's choice and what was flown (they differ when the shield overrode it).
    pub greedy_action: &'static str,
    pub action: &'static str,
    pub shield_override: bool,
    pub fence_override: bool,
}

/// What a cruise table was trained for (from the table: `Policy::cruise_spec`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSpec {
    /// The decision period it was trained at, seconds.
    pub decision_period_s: f64,
    /// The fastest it commands, m/s.
    pub cruise_speed_mps: f64,
}

/// How a mission cruises (`None` in [`super::MissionConfig::cruise`]: stop-and-go).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSettings {
    /// Decide every this long, seconds of vehicle time.
    pub decision_period_s: f64,
    /// The fastest the vehicle may be asked to fly, m/s: its own limit (ArduPilot
    /// WPNAV_SPEED, PX4 MPC_XY_VEL_MAX), read before arming (`link::limits`).
    pub vehicle_max_mps: f64,
    /// How fast the target may speed up, m/s²: the vehicle's own limit (ArduPilot
    /// WPNAV_ACCEL, PX4 MPC_ACC_HOR), so the target never runs ahead of a vehicle that
    /// accelerates as fast as it may.
    pub vehicle_accel_mps2: f64,
}

/// A position + velocity + yaw target (local NED) for SET_POSITION_TARGET_LOCAL_NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSetpoint {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    pub yaw_rad: f64,
}

/// The moving target of cruise flight (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carrot {
    pos_ned_m: Vec3,
    heading_rad: f64,
    /// The speed asked for (capped at the vehicle's limit), m/s.
    speed_mps: f64,
    /// The vehicle's limits (see [`CruiseSettings`]).
    max_mps: f64,
    accel_mps2: f64,
    /// The vehicle time of the last [`Carrot::advance`], seconds.
    last_s: f64,
    /// The speed flown after the lag rule, m/s.
    pub flown_mps: f64,
    /// The lag behind the target at the last advance, metres.
    pub lag_m: f64,
}

impl Carrot {
    /// A target holding at `pose` (at `altitude_m` above the local origin), at `now_s`, for a
    /// vehicle with the limits of `settings`.
    pub fn hold_at(pose: &Pose, altitude_m: f64, now_s: f64, settings: &CruiseSettings) -> Self {
        Self {
            pos_ned_m: Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, -altitude_m),
            heading_rad: pose.yaw_rad,
            speed_mps: 0.0,
            max_mps: settings.vehicle_max_mps.max(0.0),
            accel_mps2: settings.vehicle_accel_mps2.max(0.0),
            last_s: now_s,
            flown_mps: 0.0,
            lag_m: 0.0,
        }
    }

    /// Steers to `cmd`, its speed capped at the vehicle's limit. A stop (speed 0) puts the
    /// target where the vehicle is, so it brakes there.
    pub fn steer(&mut self, cmd: &CruiseCommand, pose: &Pose) {
        self.heading_rad = wrap_pi(cmd.heading_rad);
        self.speed_mps = cmd.speed_mps.clamp(0.0, self.max_mps);
        if self.speed_mps == 0.0 {
            self.flown_mps = 0.0;
            self.pos_ned_m.x = pose.pos_ned_m.x;
            self.pos_ned_m.y = pose.pos_ned_m.y;
        }
    }

    /// The speed asked for (after the vehicle's cap), m/s.
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Moves the target along the heading to `now_s` at the speed the lag rule allows for a
    /// vehicle at `pose` (speeding up no faster than the vehicle may), keeps it on the leash,
    /// and returns the setpoint to send.
    pub fn advance(&mut self, pose: &Pose, now_s: f64) -> CruiseSetpoint {
        let dt = (now_s - self.last_s).clamp(0.0, 0.5);
        self.last_s = now_s;
        let dir = Vec3::new(self.heading_rad.cos(), self.heading_rad.sin(), 0.0);
        let ahead = self.pos_ned_m - pose.pos_ned_m;
        self.lag_m = ahead.xy().norm();
        let fraction = if self.lag_m > LAG_SLOW_M {
            (LAG_SLOW_M / self.lag_m).max(LAG_MIN_FRACTION)
        } else {
            1.0
        };
        let want_mps = self.speed_mps * fraction;
        self.flown_mps = want_mps.min(self.flown_mps + self.accel_mps2 * dt);
        self.pos_ned_m += dir * (self.flown_mps * dt);
        let off = Vec3::new(
            self.pos_ned_m.x - pose.pos_ned_m.x,
            self.pos_ned_m.y - pose.pos_ned_m.y,
            0.0,
        );
        if off.norm() > LEASH_M {
            let pulled = off * (LEASH_M / off.norm());
            self.pos_ned_m.x = pose.pos_ned_m.x + pulled.x;
            self.pos_ned_m.y = pose.pos_ned_m.y + pulled.y;
        }
        CruiseSetpoint {
            pos_ned_m: self.pos_ned_m,
            vel_ned_mps: dir * self.flown_mps,
            yaw_rad: self.heading_rad,
        }
    }

    /// Where the target is, as a pose (the shield's "way ahead" and the decision log's next).
    pub fn pose(&self) -> Pose {
        Pose {
            pos_ned_m: self.pos_ned_m,
            yaw_rad: self.heading_rad,
        }
    }

    /// The target moved to `clamped` (its nearest point inside the geofence) and stopped.
    pub fn clamp_to(&mut self, clamped: Vec3) {
        self.pos_ned_m = clamped;
        self.speed_mps = 0.0;
        self.flown_mps = 0.0;
    }
}

/// The point `lead_m` ahead of `pose` along `heading_rad` (the shield's way ahead of a
/// cruise command: it looks along the travel, not at the target a lag ahead).
pub fn ahead_of(pose: &Pose, heading_rad: f64, lead_m: f64) -> Pose {
    Pose {
        pos_ned_m: pose.pos_ned_m + Vec3::new(heading_rad.cos(), heading_rad.sin(), 0.0) * lead_m,
        yaw_rad: heading_rad,
    }
}

/// What a cruise rule needs each decision: the latest scan, pose and velocity, the time.
#[derive(Debug, Clone, Copy)]
pub struct CruiseView<'a> {
    pub scan: &'a Scan,
    pub pose: &'a Pose,
    /// The vehicle's velocity (LOCAL_POSITION_NED), m/s; zero when the vehicle sent none.
    pub vel_ned_mps: Vec3,
    /// The vehicle's clock, seconds.
    pub now_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(max_mps: f64) -> CruiseSettings {
        CruiseSettings {
            decision_period_s: 0.1,
            vehicle_max_mps: max_mps,
            vehicle_accel_mps2: 100.0,
        }
    }

    fn pose(n: f64, e: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(n, e, -2.0),
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn the_target_moves_along_the_heading_at_the_capped_speed_with_the_same_feed_forward() {
        // GIVEN a target holding at the origin, steered east at 8 m/s on a 5 m/s vehicle
        let mut c = Carrot::hold_at(&pose(0.0, 0.0), 2.0, 0.0, &limits(5.0));
        let east = std::f64::consts::FRAC_PI_2;
        c.steer(
            &CruiseCommand {
                heading_rad: east,
                speed_mps: 8.0,
            },
            &pose(0.0, 0.0),
        );
        // WHEN 0.1 s passes with the vehicle keeping up (at the target)
        let sp = c.advance(&pose(0.0, 0.0), 0.1);
        // THEN the target went 0.5 m east, the feed-forward is 5 m/s east, yaw east, 2 m up
        assert!((sp.pos_ned_m.y - 0.5).abs() < 1e-9 && sp.pos_ned_m.x.abs() < 1e-9);
        assert!((sp.vel_ned_mps.y - 5.0).abs() < 1e-9 && sp.vel_ned_mps.x.abs() < 1e-9);
        assert_eq!(sp.yaw_rad, east);
        assert_eq!(sp.pos_ned_m.z, -2.0);
    }

    #[test]
    fn a_vehicle_that_lags_slows_the_target_down_and_the_leash_holds_it() {
        // GIVEN a target flying north at 4 m/s
        let mut c = Carrot::hold_at(&pose(0.0, 0.0), 2.0, 0.0, &limits(10.0));
        let cmd = CruiseCommand {
            heading_rad: 0.0,
            speed_mps: 4.0,
        };
        c.steer(&cmd, &pose(0.0, 0.0));
        // WHEN the vehicle does not move for 2 s (advanced at 20 Hz)
        let mut last = None;
        for k in 1..=40 {
            last = Some(c.advance(&pose(0.0, 0.0), 0.05 * k as f64));
        }
        let sp = last.unwrap();
        // THEN the target is on the leash and the speed was scaled down by the lag
        assert!(sp.pos_ned_m.x <= LEASH_M + 1e-9, "{sp:?}");
        assert!(c.lag_m > LAG_SLOW_M);
        assert!(c.flown_mps < 4.0 * LAG_SLOW_M / 2.9, "{}", c.flown_mps);
        assert!(c.flown_mps >= 4.0 * LAG_MIN_FRACTION - 1e-9);
        // WHEN the vehicle catches up
        let sp = c.advance(&pose(sp.pos_ned_m.x, 0.0), 2.05);
        // THEN the full speed is flown again
        assert!((sp.vel_ned_mps.x - 4.0).abs() < 1e-9, "{sp:?}");
    }

    #[test]
    fn the_target_speeds_up_no_faster_than_the_vehicle_may() {
        // GIVEN a vehicle that may accelerate at 2 m/s², a target steered to 4 m/s
        let mut c = Carrot::hold_at(
            &pose(0.0, 0.0),
            2.0,
            0.0,
            &CruiseSettings {
                vehicle_accel_mps2: 2.0,
                ..limits(10.0)
            },
        );
        let cmd = CruiseCommand {
            heading_rad: 0.0,
            speed_mps: 4.0,
        };
        c.steer(&cmd, &pose(0.0, 0.0));
        // WHEN it advances at 20 Hz with the vehicle on it
        let mut speeds = vec![];
        for k in 1..=50 {
            let sp = c.advance(&pose(c.pose().pos_ned_m.x, 0.0), 0.05 * k as f64);
            speeds.push(sp.vel_ned_mps.x);
        }
        // THEN its speed ramps at 2 m/s² (0.1 m/s per setpoint) to 4 m/s and stays there
        assert!((speeds[0] - 0.1).abs() < 1e-9 && (speeds[9] - 1.0).abs() < 1e-9);
        assert!((speeds[49] - 4.0).abs() < 1e-9, "{speeds:?}");
    }

    #[test]
    fn a_stop_puts_the_target_at_the_vehicle() {
        let mut c = Carrot::hold_at(&pose(0.0, 0.0), 2.0, 0.0, &limits(10.0));
        c.steer(
            &CruiseCommand {
                heading_rad: 0.0,
                speed_mps: 3.0,
            },
            &pose(0.0, 0.0),
        );
        c.advance(&pose(0.0, 0.0), 0.5);
        c.steer(
            &CruiseCommand {
                heading_rad: 0.0,
                speed_mps: 0.0,
            },
            &pose(1.0, 0.2),
        );
        let sp = c.advance(&pose(1.0, 0.2), 0.55);
        assert_eq!((sp.pos_ned_m.x, sp.pos_ned_m.y), (1.0, 0.2));
        assert_eq!(sp.vel_ned_mps, Vec3::zeros());
    }
}
