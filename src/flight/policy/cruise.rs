//! Cruise mode (issue 19): decisions on the move. A cruise table decides at a fixed rate of
//! vehicle time (`decision_hz`) from the latest scan, pose and velocity; a column is a heading
//! change relative to the vehicle's heading and a speed level, and the answer is a
//! [`CruiseCommand`] (a travel heading and a speed) that flight turns into a position target
//! moving along the heading with a velocity feed-forward and the yaw along the travel
//! ([`CruiseCommand::setpoint_at`]). The one decision rule that picks the command flown is
//! [`crate::flight::safety::choose_cruise`], with the speed-aware brake of [`Brake`].
//!
//! The state knows the speed: every return is read as the room left beyond the vehicle's
//! stopping distance at its current speed ([`Brake::stopping_m`]), then binned by the design's
//! sector state, so one row means "this much room to spare" at any speed.
//!
//! `[design.cruise]` is one section because its parts only mean something together: a column
//! is a speed flown for one decision period, the state's scaling is the brake's, and the shield
//! brakes by the same model. Angles are degrees **left positive** relative to the heading (SPEC
//! "Frames"); headings and yaw are NED (from north, clockwise). Pure code.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::flight::policy::actions::ned_yaw_delta;
pub use crate::flight::policy::cruise_brake::{Brake, Motion, Seen};
pub use crate::flight::policy::cruise_corridor::sector_width_deg;
use crate::flight::policy::proposal::ActionId;
#[cfg(doc)]
use crate::flight::sense::sector_map::SectorMap;
use crate::flight::sense::sector_map::SectorMapDesign;

/// `[design.cruise]`: what a cruise table's columns fly and how fast it decides.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CruiseDesign {
    /// Decisions per second of vehicle time (5-10 Hz: a decision per 0.1-0.2 s of travel).
    pub decision_hz: f64,
    /// Heading changes relative to the vehicle's heading, degrees, left positive.
    pub headings_deg: Vec<f64>,
    /// Speed levels, m/s, fastest first (e.g. cruise and slow; the brake is the stop).
    pub speeds_mps: Vec<f64>,
    /// The braking the shield and the state count on.
    pub brake: Brake,
    /// What a column's heading change is relative to: the vehicle's heading (default) or the
    /// bearing to the goal (a goal table: column 0 flies straight at the goal whatever the
    /// heading, so the table only learns the way around what is in the way).
    #[serde(default)]
    pub heading_from: HeadingFrom,
    /// Who picks the speed: the table (a column per heading and speed, default) or the
    /// clearance (a column per heading, flown at the fastest level the brake allows along it).
    #[serde(default)]
    pub speed: SpeedChoice,
    /// Speeding up along a heading follows a ramp at this acceleration, m/s² (0: a step, the
    /// autopilot accelerates at its limit): a vehicle that accelerates gently leans less, so
    /// its lidar sees farther ahead ([`Motion::sight_m`]). Slowing down is never ramped.
    #[serde(default)]
    pub ramp_mps2: f64,
    /// A goal nearer than a level's stopping distance caps the speed at the fastest level
    /// that can stop at the goal (the slowest level always flies), as an autopilot slows into
    /// its waypoint: at full speed a vehicle overshoots a goal it cannot turn onto and circles
    /// it (off: the clearance flies the top level up to the goal).
    #[serde(default)]
    pub slow_to_arrive: bool,
    /// Flying scans coarser than trained (ArduPilot's 8 proximity sectors under a table of
    /// OBSTACLE_DISTANCE's 72): the table reads the free space the sectors proved, remembered
    /// in a map, with the yaw swept to narrow it down ([`SectorMap`]). Absent: a coarser scan
    /// is refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sector_map: Option<SectorMapDesign>,
    /// A column's heading may be bent a little when its own corridor is too short at a level
    /// ([`Bend`]); absent: every column flies its heading exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bend: Option<Bend>,
}

/// `[design.cruise.bend]`: headings that follow the free lanes. A straight brake corridor 10 m
/// long among posts a few metres apart is rarely clear along the one heading a column names,
/// but often is a few degrees beside it (a lane between rows of posts). At each speed level,
/// fastest first, the decision rule tries the column's heading, then the headings bent from it
/// by `step_deg`, `2 step_deg`, ... up to `max_deg` either side, nearest to the travel first
/// (so a vehicle in a lane keeps to it), before it tries a slower level. The table still
/// learns the column; the bend is part of the one decision rule, so training, evaluation and
/// flight fly it alike.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bend {
    /// The largest bend either side of a column's heading, degrees.
    pub max_deg: f64,
    /// The bend's step, degrees.
    pub step_deg: f64,
}

impl Bend {
    /// The bends tried after the column's own heading (degrees, left positive), nearest to
    /// `travel_off_deg` (the travel's heading less the column's, left positive; `None` while
    /// hovering: smallest bend first, left before right).
    pub fn offsets_deg(&self, travel_off_deg: Option<f64>) -> Vec<f64> {
        let n = self.steps() as i32;
        let mut out: Vec<f64> = (1..=n)
            .flat_map(|k| [k as f64 * self.step_deg, -(k as f64) * self.step_deg])
            .collect();
        if let Some(t) = travel_off_deg {
            // stable: equal distances keep the smaller bend, left first
            out.sort_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs()));
        }
        out
    }

    /// Bends either side: `max_deg / step_deg`, whole steps.
    fn steps(&self) -> usize {
        (self.max_deg / self.step_deg + 1e-9).floor() as usize
    }

    /// How many bends are tried after the column's heading (both sides).
    pub fn count(&self) -> usize {
        2 * self.steps()
    }

    pub fn validate(&self, c: &Check, prefix: &str) -> Result<(), ConfigError> {
        c.range(&format!("{prefix}.max_deg"), self.max_deg, 0.0, 45.0)?;
        c.range(&format!("{prefix}.step_deg"), self.step_deg, 0.5, 45.0)?;
        c.require(
            self.step_deg <= self.max_deg,
            &format!("{prefix}.step_deg"),
            self.step_deg,
            &format!(
                "larger than max_deg ({}): no bend would be tried; make the step smaller or \
                 leave out [design.cruise.bend]",
                self.max_deg
            ),
        )
    }
}

/// What a cruise column's heading change is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingFrom {
    /// The vehicle's heading (its yaw, which follows the travel).
    #[default]
    Vehicle,
    /// The bearing from the vehicle to the goal (the vehicle's heading while no goal is set).
    Goal,
}

/// Who picks a cruise command's speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedChoice {
    /// Each column is a heading at one speed level.
    #[default]
    Table,
    /// Each column is a heading; the decision rule flies the fastest level whose corridor
    /// the brake finds clear ([`CruiseDesign::commands`] offers them fastest first).
    Clearance,
}

/// Where a command's moving target starts: at the vehicle (`at_ned_m`, its position at the
/// decision), except that a stop following a stop (`last_speed_mps` 0) keeps holding at
/// `last_origin_ned_m`, where braking began. Re-anchored at every decision, the hold point
/// crept along with a braking vehicle, the position error stayed near zero and the real
/// ArduCopter's position controller braked at about 1.5 m/s², not its 2.5 (a 3 m/s brake
/// in its post field ran 3.4 m on, to 0.3 m from a post). Training, evaluation and flight
/// place targets by this one rule.
pub fn target_origin(
    speed_mps: f64,
    last_speed_mps: f64,
    last_origin_ned_m: Vec3,
    at_ned_m: Vec3,
) -> Vec3 {
    if speed_mps <= 0.0 && last_speed_mps <= 0.0 {
        last_origin_ned_m
    } else {
        at_ned_m
    }
}

/// How far ahead of the vehicle's estimate, in time, the moving target is placed: the
/// command's latency flight assumes, seconds (training, evaluation and flight alike).
pub const LEAD_S: f64 = 0.1;

/// What a cruise decision flies until the next one: a travel heading and a speed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CruiseCommand {
    /// Travel heading, NED (from north, clockwise), radians; the yaw follows it.
    pub heading_rad: f64,
    /// Ground speed along the heading, m/s (0: brake and hold where the decision was taken).
    pub speed_mps: f64,
}

/// A pos + vel + yaw setpoint (local NED), what flight sends as SET_POSITION_TARGET_LOCAL_NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseSetpoint {
    pub pos_ned_m: Vec3,
    pub vel_ned_mps: Vec3,
    pub yaw_rad: f64,
}

impl CruiseCommand {
    /// The unit travel direction, NED.
    pub fn direction_ned(&self) -> Vec3 {
        Vec3::new(self.heading_rad.cos(), self.heading_rad.sin(), 0.0)
    }

    /// The setpoint `elapsed_s` after the decision taken at `origin_ned_m` (the estimated
    /// position then, at the flight altitude): a target moving along the heading at the speed,
    /// `lead_s` ahead (the command's latency, so the vehicle does not lag its own target), with
    /// the speed as velocity feed-forward and the yaw along the travel. Flight sends it at its
    /// setpoint rate; training and evaluation send the same.
    pub fn setpoint_at(&self, origin_ned_m: Vec3, elapsed_s: f64, lead_s: f64) -> CruiseSetpoint {
        self.setpoint_ramped(origin_ned_m, Ramp::STEP, elapsed_s, lead_s)
    }

    /// [`CruiseCommand::setpoint_at`] with the speed ramped up from `ramp.from_mps` (the
    /// vehicle's speed along the heading at the decision) at `ramp.accel_mps2`; a command
    /// slower than that, or a ramp of 0, steps as `setpoint_at` does.
    pub fn setpoint_ramped(
        &self,
        origin_ned_m: Vec3,
        ramp: Ramp,
        elapsed_s: f64,
        lead_s: f64,
    ) -> CruiseSetpoint {
        let d = self.direction_ned();
        let v = self.speed_mps.max(0.0);
        let (from, a) = (ramp.from_mps.max(0.0), ramp.accel_mps2);
        if a <= 0.0 || from >= v {
            return CruiseSetpoint {
                pos_ned_m: origin_ned_m + d * (v * (elapsed_s + lead_s)),
                vel_ned_mps: d * v,
                yaw_rad: self.heading_rad,
            };
        }
        let ramp_s = (v - from) / a;
        let along_m = |t: f64| {
            let r = t.min(ramp_s);
            from * r + 0.5 * a * r * r + v * (t - r)
        };
        CruiseSetpoint {
            pos_ned_m: origin_ned_m + d * along_m(elapsed_s + lead_s),
            vel_ned_mps: d * (from + a * elapsed_s).min(v),
            yaw_rad: self.heading_rad,
        }
    }
}

/// How a command's speed is reached: from the speed along the heading at the decision, at an
/// acceleration (0: a step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    pub from_mps: f64,
    pub accel_mps2: f64,
}

impl Ramp {
    /// No ramp: the speed steps to the command.
    pub const STEP: Ramp = Ramp {
        from_mps: 0.0,
        accel_mps2: 0.0,
    };

    /// The ramp of `accel_mps2` onto `command` for a vehicle moving at `vel_ned_mps` whose
    /// last setpoint asked `setpoint_vel_ned_mps`: from the faster of the two along the new
    /// heading, so a vehicle lagging its ramp is not held back by it (each decision goes on
    /// where the last one's ramp was).
    pub fn onto(
        command: &CruiseCommand,
        vel_ned_mps: Vec3,
        setpoint_vel_ned_mps: Vec3,
        accel_mps2: f64,
    ) -> Ramp {
        let d = command.direction_ned();
        Ramp {
            from_mps: vel_ned_mps
                .dot(&d)
                .max(setpoint_vel_ned_mps.dot(&d))
                .max(0.0),
            accel_mps2,
        }
    }
}

/// One command the policy proposes: the column and the command it flies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseCandidate {
    pub action: ActionId,
    pub command: CruiseCommand,
}

/// The policy's answer for one cruise decision: the row it saw and its commands, best first.
#[derive(Debug, Clone, PartialEq)]
pub struct CruiseProposal {
    pub state_id: u32,
    pub candidates: Vec<CruiseCandidate>,
}

impl CruiseDesign {
    /// The decision period, seconds of vehicle time.
    pub fn period_s(&self) -> f64 {
        1.0 / self.decision_hz
    }

    /// Columns: every heading at every speed, speed-major (`speed * headings + heading`); a
    /// heading each when the clearance picks the speed.
    pub fn count(&self) -> usize {
        match self.speed {
            SpeedChoice::Table => self.headings_deg.len() * self.speeds_mps.len(),
            SpeedChoice::Clearance => self.headings_deg.len(),
        }
    }

    /// The column a left-right mirror image of column `i` flies: the heading change the other
    /// way at the same speed; `None` when the design has no such heading.
    pub fn mirror_column(&self, i: usize) -> Option<usize> {
        let h = self.headings_deg.len();
        if i >= self.count() || h == 0 {
            return None;
        }
        let want = -self.headings_deg[i % h];
        let j = self
            .headings_deg
            .iter()
            .position(|&g| (g - want).abs() < 1e-9)?;
        Some(i - i % h + j)
    }

    /// `(heading change left-positive degrees, speed m/s)` of column `i` (out of range: the
    /// first heading at the slowest speed; the clearance's columns: at the top speed).
    pub fn column(&self, i: usize) -> (f64, f64) {
        let h = self.headings_deg.len().max(1);
        let s = match self.speed {
            SpeedChoice::Table => (i / h).min(self.speeds_mps.len().saturating_sub(1)),
            SpeedChoice::Clearance => 0,
        };
        let v = match self.speed {
            SpeedChoice::Table => self.speeds_mps.get(s).copied().unwrap_or(0.0),
            SpeedChoice::Clearance => self.top_speed_mps(),
        };
        (self.headings_deg.get(i % h).copied().unwrap_or(0.0), v)
    }

    /// Column `i`'s command from a base heading `base_rad` (NED: the vehicle's yaw, or the
    /// bearing to the goal, [`HeadingFrom`]).
    pub fn command(&self, i: usize, base_rad: f64) -> CruiseCommand {
        let (h, v) = self.column(i);
        CruiseCommand {
            heading_rad: wrap_pi(base_rad + ned_yaw_delta(h.to_radians())),
            speed_mps: v,
        }
    }

    /// What column `i` may fly, in the order the decision rule tries them: its one command,
    /// or (the clearance picks the speed) its heading at every level, fastest first; with a
    /// [`Bend`], each level's heading is followed by its bends, nearest to `travel_rad` (the
    /// vehicle's travel heading, NED; `None` while hovering) first.
    pub fn commands(&self, i: usize, base_rad: f64, travel_rad: Option<f64>) -> Vec<CruiseCommand> {
        let c = self.command(i, base_rad);
        let levels = match self.speed {
            SpeedChoice::Table => vec![c.speed_mps],
            SpeedChoice::Clearance => {
                let mut v = self.speeds_mps.clone();
                v.sort_by(|a, b| b.total_cmp(a));
                v
            }
        };
        // bends are left positive, NED headings clockwise
        let headings: Vec<f64> = std::iter::once(c.heading_rad)
            .chain(self.bend.iter().flat_map(|b| {
                let off = travel_rad.map(|t| -wrap_pi(t - c.heading_rad).to_degrees());
                b.offsets_deg(off)
                    .into_iter()
                    .map(|d| wrap_pi(c.heading_rad + ned_yaw_delta(d.to_radians())))
            }))
            .collect();
        levels
            .into_iter()
            .flat_map(|speed_mps| {
                headings.iter().map(move |&heading_rad| CruiseCommand {
                    heading_rad,
                    speed_mps,
                })
            })
            .collect()
    }

    /// How many commands [`CruiseDesign::commands`] offers per speed level: the column's
    /// heading and its bends.
    pub fn headings_per_level(&self) -> usize {
        1 + self.bend.map_or(0, |b| b.count())
    }

    /// A column's name for files and logs: `h+20@4` (heading change from the vehicle's
    /// heading, speed), `g+20` (from the goal's bearing) and `@fit` when the clearance picks
    /// the speed.
    pub fn name(&self, i: usize) -> String {
        let (h, v) = self.column(i);
        let from = match self.heading_from {
            HeadingFrom::Vehicle => "h",
            HeadingFrom::Goal => "g",
        };
        match self.speed {
            SpeedChoice::Table => format!("{from}{h:+}@{v}"),
            SpeedChoice::Clearance => format!("{from}{h:+}@fit"),
        }
    }

    /// The fastest speed level that stops within `goal_m` of the goal (the slowest level when
    /// none does), m/s; infinite without [`CruiseDesign::slow_to_arrive`].
    pub fn arrival_cap_mps(&self, goal_m: f64) -> f64 {
        if !self.slow_to_arrive {
            return f64::INFINITY;
        }
        let slowest = self
            .speeds_mps
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        self.speeds_mps
            .iter()
            .copied()
            .filter(|&v| self.brake.stopping_m(v) <= goal_m)
            .fold(slowest, f64::max)
    }

    /// The fastest speed a column asks for, m/s (what the vehicle must allow).
    pub fn top_speed_mps(&self) -> f64 {
        self.speeds_mps.iter().copied().fold(0.0, f64::max)
    }

    /// `scan` as the state reads it at ground speed `speed_mps`: every range less the stopping
    /// distance (at least 0), into `out` (reused between decisions).
    pub fn room_scan(&self, scan: &Scan, speed_mps: f64, out: &mut Scan) {
        let stop_m = self.brake.stopping_m(speed_mps);
        out.max_range_m = scan.max_range_m;
        out.beams.clear();
        out.beams.extend(scan.beams.iter().map(|b| {
            let mut b = *b;
            b.range_m = b.range_m.map(|r| (r - stop_m).max(0.0));
            b
        }));
    }

    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(
            &format!("{prefix}.decision_hz"),
            self.decision_hz,
            1.0,
            50.0,
        )?;
        c.int_range(
            &format!("{prefix}.headings_deg"),
            self.headings_deg.len() as u64,
            1,
            crate::flight::policy::action_design::MAX_ACTIONS as u64,
        )?;
        c.int_range(
            &format!("{prefix}.speeds_mps"),
            self.speeds_mps.len() as u64,
            1,
            4,
        )?;
        c.require(
            self.count() <= crate::flight::policy::action_design::MAX_ACTIONS,
            &format!("{prefix}.speeds_mps"),
            self.count() as f64,
            &format!(
                "headings x speeds = {} columns; at most {}",
                self.count(),
                crate::flight::policy::action_design::MAX_ACTIONS
            ),
        )?;
        for (i, &h) in self.headings_deg.iter().enumerate() {
            c.range(&format!("{prefix}.headings_deg[{i}]"), h, -180.0, 180.0)?;
            c.require(
                !self.headings_deg[..i].contains(&h),
                &format!("{prefix}.headings_deg[{i}]"),
                h,
                "appears twice: each heading is one column",
            )?;
        }
        for (i, &v) in self.speeds_mps.iter().enumerate() {
            c.range(&format!("{prefix}.speeds_mps[{i}]"), v, 0.1, 30.0)?;
            c.require(
                !self.speeds_mps[..i].contains(&v),
                &format!("{prefix}.speeds_mps[{i}]"),
                v,
                "appears twice: each speed is one level",
            )?;
        }
        if let Some(m) = &self.sector_map {
            m.validate(&c, &format!("{prefix}.sector_map"))?;
        }
        if let Some(b) = &self.bend {
            b.validate(&c, &format!("{prefix}.bend"))?;
        }
        self.brake.validate(&c, &format!("{prefix}.brake"))
    }
}

#[cfg(test)]
#[path = "cruise_tests.rs"]
mod tests;
