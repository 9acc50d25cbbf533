//! The moving target a cruise decision is flown as: the one setpoint rule of training,
//! evaluation and flight (`design::cruise::CruiseCommand::setpoint_at`: from the vehicle's
//! position at the decision, moving along the heading at the commanded speed, [`LEAD_S`]
//! ahead, the speed as velocity feed-forward, yaw along the travel), streamed at 20 Hz of the
//! vehicle's clock until the next decision; and what the vehicle allows: the commanded speed
//! capped at its limit, and slowed down when it keeps flying far below the command.
//!
//! ArduCopter's GUIDED and PX4's OFFBOARD both fly such a target as position + velocity
//! feed-forward (docs/FLYING.md, "Cruise setpoints"). Pure: no clock, no I/O.

use qavoid_sitl::contract::geometry::Vec3;

use super::cruise::{CruiseSettings, LAG_DECISIONS, LAG_FRACTION, LAG_MIN_MPS};
use crate::flight::policy::cruise::{target_origin, CruiseCommand, CruiseSetpoint, Ramp, LEAD_S};
use crate::flight::pose::Pose;
use crate::flight::sense::sector_map::YawSweep;

/// See the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseTarget {
    command: CruiseCommand,
    /// Where the vehicle was at the decision (at the flight altitude), and when (vehicle s).
    origin_ned_m: Vec3,
    decided_s: f64,
    max_mps: f64,
    /// How the command's speed is reached from the vehicle's at the decision.
    ramp: Ramp,
    ramp_mps2: f64,
    yaw_sweep: YawSweep,
    /// Lagging decisions in a row, and the lag rule's cap now (m/s; infinite: none).
    lagging: u32,
    lag_cap_mps: f64,
}

impl CruiseTarget {
    /// A target holding at `pose` (at `altitude_m` above the local origin) from `now_s`.
    pub fn hold_at(pose: &Pose, altitude_m: f64, now_s: f64, settings: &CruiseSettings) -> Self {
        Self {
            command: CruiseCommand {
                heading_rad: pose.yaw_rad,
                speed_mps: 0.0,
            },
            origin_ned_m: Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, -altitude_m),
            decided_s: now_s,
            max_mps: settings.vehicle_max_mps.max(0.0),
            ramp: Ramp::STEP,
            ramp_mps2: settings.ramp_mps2,
            yaw_sweep: YawSweep::default(),
            lagging: 0,
            lag_cap_mps: f64::INFINITY,
        }
    }

    /// A new decision at `now_s`, the vehicle at `pose` moving at `vel_ned_mps` (`None`: it
    /// sent no velocity, so the lag rule cannot judge): flies `heading_rad` at `speed_mps`,
    /// capped at the vehicle's limit and by the lag rule. Returns whether the lag rule capped it.
    pub fn steer(
        &mut self,
        heading_rad: f64,
        speed_mps: f64,
        pose: &Pose,
        vel_ned_mps: Option<Vec3>,
        now_s: f64,
    ) -> bool {
        // The lag rule: how the vehicle kept up with the command it flew until now.
        let asked = self.command.speed_mps;
        let achieved = vel_ned_mps.map(|v| v.dot(&self.command.direction_ned()).max(0.0));
        let achieved_mps = achieved.unwrap_or(asked);
        if asked > LAG_MIN_MPS && achieved_mps < LAG_FRACTION * asked {
            self.lagging += 1;
        } else {
            self.lagging = 0;
            self.lag_cap_mps = f64::INFINITY;
        }
        if self.lagging >= LAG_DECISIONS {
            self.lag_cap_mps = (achieved_mps / LAG_FRACTION).max(LAG_MIN_MPS);
        }
        let last_sp = self.setpoint(now_s);
        let capped = speed_mps.clamp(0.0, self.max_mps);
        let flown = capped.min(self.lag_cap_mps);
        let last_speed_mps = self.command.speed_mps;
        self.command = CruiseCommand {
            heading_rad,
            speed_mps: flown,
        };
        self.origin_ned_m = target_origin(
            flown,
            last_speed_mps,
            self.origin_ned_m,
            Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, self.origin_ned_m.z),
        );
        self.decided_s = now_s;
        self.ramp = vel_ned_mps.map_or(Ramp::STEP, |v| {
            Ramp::onto(&self.command, v, last_sp.vel_ned_mps, self.ramp_mps2)
        });
        flown < capped
    }

    /// How the yaw swings about the travel from now on.
    pub fn sweep(&mut self, yaw_sweep: YawSweep) {
        self.yaw_sweep = yaw_sweep;
    }

    /// The command flown now (after the caps).
    pub fn command(&self) -> CruiseCommand {
        self.command
    }

    /// The setpoint to send at `now_s`.
    pub fn setpoint(&self, now_s: f64) -> CruiseSetpoint {
        let elapsed_s = (now_s - self.decided_s).max(0.0);
        let mut sp = self
            .command
            .setpoint_ramped(self.origin_ned_m, self.ramp, elapsed_s, LEAD_S);
        sp.yaw_rad += self.yaw_sweep.offset_rad(now_s);
        sp
    }

    /// Brake now: speed 0 from where the vehicle is (the rules' brake between decisions).
    pub fn brake(&mut self, pose: &Pose, now_s: f64) {
        let last_speed_mps = self.command.speed_mps;
        self.command.speed_mps = 0.0;
        self.ramp = Ramp::STEP;
        self.origin_ned_m = target_origin(
            0.0,
            last_speed_mps,
            self.origin_ned_m,
            Vec3::new(pose.pos_ned_m.x, pose.pos_ned_m.y, self.origin_ned_m.z),
        );
        self.decided_s = now_s;
    }

    /// The point `lead_m` ahead of `pose` along the flown heading (the decision log's `next`,
    /// the shield's way ahead).
    pub fn ahead_of(&self, pose: &Pose, lead_m: f64) -> Pose {
        Pose {
            pos_ned_m: pose.pos_ned_m + self.command.direction_ned() * lead_m,
            yaw_rad: self.command.heading_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(max_mps: f64) -> CruiseSettings {
        CruiseSettings {
            decision_period_s: 0.1,
            vehicle_max_mps: max_mps,
            vehicle_accel_mps2: 3.0,
            ramp_mps2: 0.0,
        }
    }

    fn at(n: f64) -> Pose {
        Pose {
            pos_ned_m: Vec3::new(n, 0.0, -2.0),
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn the_target_is_the_training_setpoint_capped_at_the_vehicles_speed() {
        // GIVEN a 5 m/s vehicle, a decision east at 8 m/s from the origin at t = 1 s
        let mut t = CruiseTarget::hold_at(&at(0.0), 2.0, 0.0, &settings(5.0));
        let east = std::f64::consts::FRAC_PI_2;
        assert!(!t.steer(east, 8.0, &at(0.0), Some(Vec3::zeros()), 1.0));
        // WHEN 0.1 s passes
        let sp = t.setpoint(1.1);
        // THEN it is the training rule's setpoint at 5 m/s: (0.1 + LEAD_S) s along, 2 m up
        let want = CruiseCommand {
            heading_rad: east,
            speed_mps: 5.0,
        }
        .setpoint_at(Vec3::new(0.0, 0.0, -2.0), 0.1, LEAD_S);
        assert!(
            (sp.pos_ned_m - want.pos_ned_m).norm() < 1e-9,
            "{sp:?} vs {want:?}"
        );
        assert_eq!(sp.vel_ned_mps, want.vel_ned_mps);
        assert!((sp.vel_ned_mps.y - 5.0).abs() < 1e-9 && sp.yaw_rad == east);
    }

    #[test]
    fn a_swept_yaw_swings_about_the_travel_and_leaves_the_path_alone() {
        let mut t = CruiseTarget::hold_at(&at(0.0), 2.0, 0.0, &settings(5.0));
        let east = std::f64::consts::FRAC_PI_2;
        t.steer(east, 4.0, &at(0.0), Some(Vec3::zeros()), 0.0);
        let straight = t.setpoint(0.3);
        t.sweep(YawSweep {
            amplitude_deg: 20.0,
            period_s: 1.2,
        });
        // a quarter period on: the full swing to one side; three quarters: the other
        let a = t.setpoint(0.3);
        assert!(
            (a.yaw_rad - east - 20f64.to_radians()).abs() < 1e-9,
            "{a:?}"
        );
        assert!((t.setpoint(0.9).yaw_rad - east + 20f64.to_radians()).abs() < 1e-9);
        assert_eq!(
            (a.pos_ned_m, a.vel_ned_mps),
            (straight.pos_ned_m, straight.vel_ned_mps)
        );
    }

    #[test]
    fn a_vehicle_that_keeps_lagging_slows_the_flight_and_catching_up_lifts_it() {
        // GIVEN a 10 m/s vehicle flying north at 4 m/s
        let mut t = CruiseTarget::hold_at(&at(0.0), 2.0, 0.0, &settings(10.0));
        t.steer(0.0, 4.0, &at(0.0), Some(Vec3::zeros()), 0.0);
        // WHEN it achieves 1 m/s for LAG_DECISIONS decisions
        let slow = Vec3::new(1.0, 0.0, 0.0);
        let mut capped = vec![];
        for k in 1..=LAG_DECISIONS {
            capped.push(t.steer(0.0, 4.0, &at(0.1 * k as f64), Some(slow), 0.1 * k as f64));
        }
        // THEN only the last is capped, at 1 m/s / LAG_FRACTION
        assert_eq!(capped.iter().filter(|c| **c).count(), 1, "{capped:?}");
        assert!((t.command().speed_mps - 1.0 / LAG_FRACTION).abs() < 1e-9);
        // WHEN it catches up THEN the full speed comes back
        t.steer(0.0, 4.0, &at(2.0), Some(Vec3::new(2.0, 0.0, 0.0)), 2.0);
        assert!(!t.steer(0.0, 4.0, &at(2.1), Some(Vec3::new(4.0, 0.0, 0.0)), 2.1));
        assert_eq!(t.command().speed_mps, 4.0);
    }

    #[test]
    fn a_brake_holds_where_the_vehicle_is() {
        let mut t = CruiseTarget::hold_at(&at(0.0), 2.0, 0.0, &settings(10.0));
        t.steer(0.0, 3.0, &at(0.0), None, 0.0);
        t.brake(&at(1.0), 0.4);
        let sp = t.setpoint(0.6);
        assert_eq!((sp.pos_ned_m.x, sp.vel_ned_mps), (1.0, Vec3::zeros()));
        // AND braking on (a stop decision, another brake) keeps holding there while the
        // vehicle runs on, so the autopilot pulls it back instead of following it
        t.steer(0.5, 0.0, &at(1.8), None, 0.6);
        t.brake(&at(2.2), 0.7);
        assert_eq!(t.setpoint(0.8).pos_ned_m.x, 1.0);
        // AND a move re-anchors at the vehicle
        t.steer(0.0, 1.0, &at(2.3), None, 0.8);
        assert!(t.setpoint(0.8).pos_ned_m.x > 2.3);
    }
}
