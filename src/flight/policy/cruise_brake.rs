//! The cruise brake (issue 19): how far the vehicle travels before it stands still, and
//! whether the corridor along a heading is clear of what the brake can vouch for: the scan
//! (a sector's return lies anywhere across its arc), the lidar's sight while the vehicle leans,
//! and the free space the last looks proved ([`SightMemory`]). [`Motion`] is what the brake
//! knows of the vehicle. `crate::flight::safety::choose_cruise` is the one rule that uses it;
//! `policy::cruise` re-exports these types. Pure code.

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::geometry::{wrap_pi, Vec3};
use qavoid_sitl::contract::scan::Scan;

use crate::flight::ground::{GroundFilter, Tilt};
use crate::flight::policy::cruise_corridor::{arc_in_corridor, sector_width_deg};
use crate::flight::pose::Pose;
use crate::flight::sense::sight_memory::SightMemory;

/// The stopping model of the speed-aware shield: how far the vehicle travels before it stands
/// still once a decision brakes. Its latency includes the decision period: a way judged clear
/// now is flown until the next decision can brake.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Brake {
    /// Deceleration the vehicle is trusted to brake with, m/s² (at or below the autopilot's
    /// acceleration limit: ArduPilot WPNAV_ACCEL 2.5, PX4 MPC_ACC_HOR 3).
    pub decel_mps2: f64,
    /// Time at full speed before braking starts, seconds: the command's latency plus one
    /// decision period.
    pub latency_s: f64,
    /// Room kept beyond the stopping point to the nearest return, metres (body radius included).
    pub margin_m: f64,
    /// Half the width of the corridor the shield keeps clear along a heading, metres.
    pub half_width_m: f64,
    /// A turn is checked along the curve too: every heading between the travel and the new
    /// heading, this many degrees apart, must have its corridor clear (0: only the new heading
    /// and the travel; a turning vehicle sweeps the wedge between them).
    #[serde(default)]
    pub turn_step_deg: f64,
    /// A command faster than the vehicle flies now must also leave this much more travel
    /// clear, seconds at its speed: the next decisions can then slow down a level instead of
    /// braking to a stop (0: no anticipation).
    #[serde(default)]
    pub lookahead_s: f64,
    /// The brake vouches for a corridor past the lidar's sight (a vehicle leaning into its
    /// acceleration sees the ground a few metres ahead) where looks of the last this many
    /// seconds proved it free ([`SightMemory`]; 0: never past the sight).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub sight_memory_s: f64,
    /// The brake trusts this fraction of the vehicle's own horizontal acceleration limit
    /// (read from the autopilot before arming: ArduPilot WPNAV_ACCEL, PX4 MPC_ACC_HOR; in
    /// training the response drawn) when that is more than `decel_mps2`, which stays the
    /// floor and what is trusted while the limit is unknown (0: `decel_mps2` always). A
    /// vehicle allowed 5 m/s² stops from 4 m/s in 1.6 m, not the 3.2 m of the 2.5 m/s² worst
    /// case, and the state, read as room beyond the stopping distance, stays the same row.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub vehicle_decel_fraction: f64,
    /// The vehicle may still be speeding up while the brake's latency runs: asked for more
    /// than it flies, it gains up to this many m/s² for `latency_s` (towards the speed it was
    /// asked for), and the brake counts from that speed (0: from the speed flown now). On the
    /// real ArduCopter, asked for 5 m/s from 3.5, it went on to 4.1 m/s after a brake began,
    /// and stopped 0.47 m from a post the model stopped 1.2 m short of.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub latency_accel_mps2: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// What the brake sees at a decision: the scan, and the free space the last looks proved
/// (`None`: the scan alone).
#[derive(Debug, Clone, Copy)]
pub struct Seen<'a> {
    pub scan: &'a Scan,
    pub memory: Option<&'a SightMemory>,
}

impl<'a> Seen<'a> {
    /// The scan alone.
    pub fn now(scan: &'a Scan) -> Self {
        Self { scan, memory: None }
    }
}

impl Brake {
    /// This brake on a vehicle whose horizontal acceleration limit is `accel_limit_mps2`
    /// (`None`: unknown): the deceleration trusted is the larger of `decel_mps2` and
    /// `vehicle_decel_fraction` of the limit.
    pub fn for_vehicle(&self, accel_limit_mps2: Option<f64>) -> Brake {
        let fitted = accel_limit_mps2
            .filter(|a| a.is_finite() && *a > 0.0)
            .map_or(0.0, |a| self.vehicle_decel_fraction * a);
        Brake {
            decel_mps2: self.decel_mps2.max(fitted),
            ..*self
        }
    }

    /// The speed the brake counts from for a vehicle flying `now_mps` and asked for
    /// `commanded_mps`: `now_mps`, or with [`Brake::latency_accel_mps2`] what it can gain
    /// towards the command during the latency. m/s.
    pub fn onset_mps(&self, now_mps: f64, commanded_mps: f64) -> f64 {
        if self.latency_accel_mps2 > 0.0 && commanded_mps > now_mps {
            commanded_mps.min(now_mps + self.latency_accel_mps2 * self.latency_s)
        } else {
            now_mps
        }
    }

    /// Distance flown from speed `speed_mps` until standing still: the latency's travel plus
    /// v²/2a. Metres.
    pub fn stopping_m(&self, speed_mps: f64) -> f64 {
        let v = speed_mps.max(0.0);
        v * self.latency_s + v * v / (2.0 * self.decel_mps2)
    }

    /// The corridor needed ahead, metres, to fly `command_mps` from `now_mps`: the stopping
    /// distance from the faster of the two plus the margin, and for a command at or above
    /// the speed flown the anticipation's travel beyond its own stopping distance.
    pub fn need_m(&self, command_mps: f64, now_mps: f64) -> f64 {
        let stop_now = self.stopping_m(now_mps.max(command_mps)) + self.margin_m;
        let ahead = self.stopping_m(command_mps) + self.margin_m + command_mps * self.lookahead_s;
        if command_mps + 0.25 >= now_mps {
            stop_now.max(ahead)
        } else {
            stop_now
        }
    }

    /// The nearest return `(range_m, angle_deg)` inside the corridor along `travel_left_deg`
    /// (body frame, left positive) that lies nearer ahead than the stopping distance at
    /// `speed_mps` plus the margin, or `None` when the way is clear. Beams without a return
    /// never block (the shield trusts only what the lidar saw).
    pub fn blocking(
        &self,
        scan: &Scan,
        travel_left_deg: f64,
        speed_mps: f64,
    ) -> Option<(f64, f64)> {
        self.blocking_within(
            scan,
            travel_left_deg,
            self.stopping_m(speed_mps) + self.margin_m,
        )
    }

    /// Where the corridor of `need_m` along `travel_left_deg` runs past what the brake can
    /// vouch for: the lidar's sight along it (a tilted lidar, [`Motion::sight_m`], and never
    /// past the scan's range: a beam with nothing in range proves nothing beyond it) when the
    /// corridor is longer and the remembered looks do not prove the rest free; `None` when it
    /// is all seen. Without the range, a brake needing 8.8 m (ArduCopter's, at 4 m/s) flew
    /// an 8 m lidar's empty beams as clear, met the post that came into range next, and
    /// stopped 0.4 m from it on the real ArduCopter.
    pub fn unseen_at(
        &self,
        seen: Seen,
        motion: &Motion,
        travel_left_deg: f64,
        need_m: f64,
    ) -> Option<f64> {
        let range_m = if seen.scan.max_range_m > 0.0 {
            seen.scan.max_range_m
        } else {
            f64::INFINITY
        };
        let sight_m = motion.sight_m(travel_left_deg).min(range_m);
        let remembered = || {
            self.sight_memory_s > 0.0
                && seen.memory.is_some_and(|m| {
                    m.proves_corridor(
                        &motion.pose,
                        travel_left_deg,
                        sight_m,
                        need_m,
                        self.half_width_m,
                    )
                })
        };
        (need_m > sight_m && !remembered()).then_some(sight_m)
    }

    /// [`Brake::blocking_within`] for a vehicle in `motion`: a corridor longer than what the
    /// brake can vouch for ([`Brake::unseen_at`]) blocks at the sight, since what lies beyond
    /// was not seen.
    pub fn blocking_seen(
        &self,
        seen: Seen,
        motion: &Motion,
        travel_left_deg: f64,
        need_m: f64,
    ) -> Option<(f64, f64)> {
        if let Some(sight_m) = self.unseen_at(seen, motion, travel_left_deg, need_m) {
            return Some((sight_m, travel_left_deg));
        }
        self.blocking_within(seen.scan, travel_left_deg, need_m)
    }

    /// The nearest return inside the corridor along `travel_left_deg` nearer ahead than
    /// `need_m`. A beam of a sector scan (ArduPilot's 8 sectors of 45°, OBSTACLE_DISTANCE's
    /// 72 of 5°) is the nearest return anywhere in its sector, so it blocks when any point of
    /// its arc lies in the corridor ([`sector_width_deg`]); a ray (the simulator's 1° beams)
    /// is its own point. Read at the sector's centre, a post 25° off the travel in ArduPilot's
    /// front-left sector sat 45° off, outside the corridor it was in (0.45 m from a post on
    /// the north-east leg through ArduPilot's post field).
    pub fn blocking_within(
        &self,
        scan: &Scan,
        travel_left_deg: f64,
        need_m: f64,
    ) -> Option<(f64, f64)> {
        let t = travel_left_deg.to_radians();
        let half_rad = sector_width_deg(scan).to_radians() / 2.0;
        scan.beams
            .iter()
            .filter_map(|b| b.range_m.map(|r| (r, b.angle_deg)))
            .filter(|&(r, g)| {
                let centre_rad = wrap_pi(g.to_radians() - t);
                arc_in_corridor(r, centre_rad, half_rad, need_m, self.half_width_m)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// Like [`Brake::blocking_within`] along `to_left_deg`, and (with `turn_step_deg`) along
    /// every heading between `from_left_deg` (the travel) and it: the curve a turning vehicle
    /// flies.
    pub fn blocking_turn(
        &self,
        seen: Seen,
        motion: &Motion,
        to_left_deg: f64,
        need_m: f64,
    ) -> Option<(f64, f64)> {
        let end = self.blocking_seen(seen, motion, to_left_deg, need_m);
        let from_left_deg = motion.travel_left_deg();
        let (Some(from), true, None) = (from_left_deg, self.turn_step_deg > 0.0, end) else {
            return end;
        };
        let turn = qavoid_sitl::contract::geometry::wrap_180(to_left_deg - from);
        let steps = (turn.abs() / self.turn_step_deg).ceil() as u32;
        (1..steps)
            .map(|k| from + turn * k as f64 / steps as f64)
            .find_map(|h| self.blocking_seen(seen, motion, h, need_m))
    }

    pub(crate) fn validate(&self, c: &Check, prefix: &str) -> Result<(), ConfigError> {
        c.range(&format!("{prefix}.decel_mps2"), self.decel_mps2, 0.2, 20.0)?;
        c.range(&format!("{prefix}.lookahead_s"), self.lookahead_s, 0.0, 5.0)?;
        c.range(
            &format!("{prefix}.turn_step_deg"),
            self.turn_step_deg,
            0.0,
            90.0,
        )?;
        c.range(&format!("{prefix}.latency_s"), self.latency_s, 0.0, 5.0)?;
        c.range(
            &format!("{prefix}.vehicle_decel_fraction"),
            self.vehicle_decel_fraction,
            0.0,
            1.0,
        )?;
        c.range(
            &format!("{prefix}.sight_memory_s"),
            self.sight_memory_s,
            0.0,
            5.0,
        )?;
        c.range(
            &format!("{prefix}.latency_accel_mps2"),
            self.latency_accel_mps2,
            0.0,
            20.0,
        )?;
        c.range(&format!("{prefix}.margin_m"), self.margin_m, 0.0, 20.0)?;
        c.range(
            &format!("{prefix}.half_width_m"),
            self.half_width_m,
            0.05,
            10.0,
        )
    }
}

/// What the vehicle is doing at a decision: the pose (estimate, at the flight altitude) and
/// the estimated velocity (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub pose: Pose,
    pub vel_ned_mps: Vec3,
    /// The lidar's tilt, when known: a vehicle leaning into its acceleration sees the ground
    /// (whose returns flight leaves out) nearer ahead than the lidar's range, so the brake
    /// vouches for no more than [`Motion::sight_m`].
    pub tilt: Option<Tilt>,
    /// The speed the vehicle was last asked for, m/s (0: none, or a stop): a vehicle asked
    /// for more than it flies is still speeding up ([`Brake::onset_mps`]).
    pub commanded_mps: f64,
}

impl Motion {
    pub fn ground_speed_mps(&self) -> f64 {
        self.vel_ned_mps.xy().norm()
    }

    /// How far along the body angle `left_deg` the lidar sees before its beam comes within
    /// the ground rule's clearance of the ground, metres (infinite when level, tilted up, or
    /// the tilt is unknown): beyond it a missing return proves nothing.
    pub fn sight_m(&self, left_deg: f64) -> f64 {
        self.tilt.map_or(f64::INFINITY, |t| {
            let drop_per_m = GroundFilter::drop_m(&t, left_deg, 1.0);
            let above_m = t.height_m - GroundFilter::DEFAULT_CLEARANCE_M;
            if drop_per_m > 1e-9 && above_m.is_finite() {
                (above_m / drop_per_m).max(0.0)
            } else {
                f64::INFINITY
            }
        })
    }
    /// How far along the body angle `left_deg` a beam proves free space to remember
    /// ([`SightMemory`]), metres: its sight ([`Motion::sight_m`]), and never past where a beam
    /// pointing up has risen [`Motion::PROOF_RISE_M`] above the lidar. Braking leans the lidar
    /// back, and a beam tilted up 25° passes over a 4 m post 5 m ahead of a vehicle 2 m up:
    /// "nothing in range" then says nothing about the height the vehicle flies at.
    pub fn proof_sight_m(&self, left_deg: f64) -> f64 {
        let rise_limit_m = self.tilt.map_or(f64::INFINITY, |t| {
            let rise_per_m = -GroundFilter::drop_m(&t, left_deg, 1.0);
            if rise_per_m > 1e-9 {
                Self::PROOF_RISE_M / rise_per_m
            } else {
                f64::INFINITY
            }
        });
        self.sight_m(left_deg).min(rise_limit_m)
    }

    /// How far above the lidar a rising beam still proves what the vehicle would fly into,
    /// metres (the worlds' posts and boxes stand 2 m above a vehicle flying 2 m up).
    pub const PROOF_RISE_M: f64 = 1.0;

    /// The direction of travel in the body frame (left positive, degrees), `None` when
    /// hovering (below 0.3 m/s the velocity's direction is noise).
    pub fn travel_left_deg(&self) -> Option<f64> {
        self.travel_rad().map(|bearing| {
            qavoid_sitl::contract::geometry::wrap_180(-(bearing - self.pose.yaw_rad).to_degrees())
        })
    }

    /// The direction of travel, NED heading (radians), `None` when hovering (as
    /// [`Motion::travel_left_deg`]).
    pub fn travel_rad(&self) -> Option<f64> {
        (self.ground_speed_mps() >= 0.3).then(|| self.vel_ned_mps.y.atan2(self.vel_ned_mps.x))
    }
}
