//! The cruise loop of the state machine (a cruise table): a decision every
//! `CruiseSettings::decision_period_s` of the vehicle's clock from the latest scan, pose and
//! velocity, while the vehicle keeps moving; between decisions the moving target
//! ([`CruiseTarget`]) streams at 20 Hz and the shield watches the way ahead. The rules the
//! stop-and-go loop keeps hold here too: stale lidar holds, the fence clamps every setpoint,
//! the asked decisions / duration / route end the flight.

use super::cruise::CruiseView;
use super::machine::Mission;
use super::record::{DecisionRecord, ScanSummary};
use super::target::CruiseTarget;
use super::types::{Event, Inputs, Outcome, Output};
use crate::flight::policy::cruise::CruiseSetpoint;
use crate::flight::policy::proposal::Policy;
use crate::flight::pose::Pose;
use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::contract::scan::Scan;

/// The shield between cruise decisions looks this far along the travel, metres (a direction,
/// not a distance: `safety::shield_blocked` judges the returns in the cone by its threshold).
const SHIELD_LOOK_M: f64 = 1.0;

impl Mission {
    pub(super) fn cruise(&mut self, inp: &Inputs, policy: &mut dyn Policy, out: &mut Vec<Output>) {
        let now = inp.now_s;
        let Some(settings) = self.cfg.cruise else {
            return;
        };
        let Some((pose, _)) = inp.pose else {
            return;
        };
        if !Self::lidar_fresh(inp) {
            self.hold_for_lidar(inp, pose, out);
            return;
        }
        let (scan, _) = inp.scan.expect("lidar_fresh checked it is Some");
        let mut carrot = self
            .carrot
            .unwrap_or_else(|| CruiseTarget::hold_at(&pose, self.cfg.altitude_m, now, &settings));
        if carrot.command().speed_mps > 0.0 {
            self.shield_between_decisions(scan, &pose, now, &mut carrot, out);
        }
        if now >= self.next_decision_s {
            // A fixed rate of the vehicle's clock; after a pause (lidar wait) it starts anew.
            self.next_decision_s = if now - self.next_decision_s < settings.decision_period_s {
                self.next_decision_s + settings.decision_period_s
            } else {
                now + settings.decision_period_s
            };
            if self.ends_before_deciding(inp, &pose, policy, out) {
                self.carrot = None;
                return;
            }
            let view = CruiseView {
                scan,
                pose: &pose,
                vel_ned_mps: inp.vel_ned_mps.unwrap_or_else(Vec3::zeros),
                tilt: inp.tilt,
                now_s: now,
                vehicle_accel_mps2: Some(settings.vehicle_accel_mps2),
            };
            let Some(d) = policy.cruise(&view) else {
                self.in_control = false;
                self.finish(
                    Outcome::Failed {
                        reason: "cruise flight asked of a policy that only flies stop-and-go \
                                 (fly a cruise table, trained with configs/cruise.toml)"
                            .into(),
                    },
                    out,
                );
                return;
            };
            carrot.sweep(d.yaw_sweep);
            if carrot.steer(d.heading_rad, d.speed_mps, &pose, inp.vel_ned_mps, now) {
                self.stats.lag_slowdowns += 1;
            }
            self.stats.decisions += 1;
            self.stats.shield_interventions += u32::from(d.shield_override);
            self.stats.fence_interventions += u32::from(d.fence_override);
            let rec = DecisionRecord {
                decision: self.stats.decisions,
                t_s: now,
                pose,
                scan: ScanSummary::of(scan),
                state_id: d.state_id,
                greedy_action: d.greedy_action,
                action: d.action,
                next: carrot.ahead_of(
                    &pose,
                    carrot.command().speed_mps * settings.decision_period_s,
                ),
                shield_override: d.shield_override,
                fence_override: d.fence_override,
                shield_interventions: self.stats.shield_interventions,
                speed_mps: Some(carrot.command().speed_mps),
            };
            out.push(Output::Event(Event::Decision(Box::new(rec))));
            self.next_setpoint_s = f64::NEG_INFINITY; // the new command goes out at once
        }
        self.stream_cruise(&pose, now, &mut carrot, out);
        self.carrot = Some(carrot);
    }

    /// Between decisions: a return nearer than the shield's threshold in the cone of the
    /// travel brakes at once (the target stops where the vehicle is) instead of waiting for
    /// the next decision.
    fn shield_between_decisions(
        &mut self,
        scan: &Scan,
        pose: &Pose,
        now: f64,
        carrot: &mut CruiseTarget,
        out: &mut Vec<Output>,
    ) {
        let way = carrot.ahead_of(pose, SHIELD_LOOK_M);
        if let Some((nearest_m, angle_deg)) =
            self.cfg.safety_rules().stop_during_move(scan, pose, &way)
        {
            self.stats.shield_interventions += 1;
            out.push(Output::Event(Event::ShieldStop {
                nearest_m,
                angle_deg,
            }));
            carrot.brake(pose, now);
            self.next_setpoint_s = f64::NEG_INFINITY;
        }
    }

    /// Streams the moving target at `SETPOINT_PERIOD_S`; never outside the fence (a target
    /// that would leave it stops at its edge).
    fn stream_cruise(
        &mut self,
        pose: &Pose,
        now: f64,
        carrot: &mut CruiseTarget,
        out: &mut Vec<Output>,
    ) {
        if !self.setpoint_due(now) {
            return;
        }
        let mut sp = carrot.setpoint(now);
        if let Some(f) = self.cfg.fence {
            if !f.contains(&sp.pos_ned_m) {
                // Stop at the vehicle: the decision rule keeps stopping points inside the
                // fence, so only a vehicle already at its edge gets here.
                carrot.brake(pose, now);
                sp = CruiseSetpoint {
                    pos_ned_m: f.clamp(&carrot.setpoint(now).pos_ned_m),
                    vel_ned_mps: Vec3::zeros(),
                    yaw_rad: sp.yaw_rad,
                };
                self.stats.fence_interventions += 1;
                out.push(Output::Event(Event::FenceStop));
            }
        }
        out.push(Output::Cruise(sp));
    }
}
