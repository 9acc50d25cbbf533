//! The cruise episode in physics (issue 19): the in-process simulator flies each decision's
//! [`CruiseCommand`] for one decision period as flight does, a position target moving along the
//! heading with the velocity feed-forward and the yaw along the travel, streamed at
//! [`SETPOINT_HZ`] and delayed by the vehicle's latency. Each episode draws the vehicle's
//! response (position gain, acceleration limit, latency) from [`ResponseRanges`], so the table
//! does not learn one controller's quirks. Offline only: flight streams the same setpoints over
//! MAVLink.
//!
//! Written as reset/step so it plugs into one episode loop beside the stop-and-go environment.

use crate::flight::sense::sector_map::YawSweep;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::geometry::{yaw_of, Vec3};
use qavoid_sitl::contract::scan::Scan;
use qavoid_sitl::control::{Response, ResponseRanges};
use qavoid_sitl::sim::{Setpoint, Sim, SimConfig};
use qavoid_sitl::world::World;

use crate::flight::goal::geo::PointNe;
use crate::flight::policy::cruise::{target_origin, CruiseCommand, CruiseDesign, Motion, Ramp};
use crate::flight::pose::Pose;
use crate::offline::env::EnvError;

/// Setpoints per second of vehicle time while a command is flown (what flight streams too).
pub const SETPOINT_HZ: f64 = 50.0;
pub use crate::flight::policy::cruise::LEAD_S;
/// Draws of a start before giving up.
const START_ATTEMPTS: u32 = 1_000;

/// What one decision period flew.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CruiseStep {
    /// The body touched an obstacle (the vehicle crashed; ground truth).
    pub contact: bool,
    /// The nearest return at the end, metres (`None`: nothing in range).
    pub min_range_m: Option<f64>,
    /// Horizontal path flown (truth), metres.
    pub path_m: f64,
    /// Vehicle time flown, seconds.
    pub time_s: f64,
    /// The goal given to [`CruiseEnv::step`] came within its radius.
    pub arrived: bool,
}

/// The environment: one world, one simulator, a response drawn per episode.
pub struct CruiseEnv {
    sim: Sim,
    world: Arc<World>,
    design: CruiseDesign,
    ranges: Option<ResponseRanges>,
    nominal: Response,
    response: Response,
    rng: ChaCha8Rng,
    /// The velocity of the last setpoint sent (the next decision's ramp goes on from it).
    last_vel_sp: Vec3,
    /// The last command's speed and where its target started (a stop after a stop keeps
    /// holding there: `policy::cruise::target_origin`).
    last_speed_mps: f64,
    /// The speed of the command flown last (0 at a fresh start), m/s.
    commanded_mps: f64,
    last_origin_ned_m: Vec3,
    /// The yaw's swing about the travel ([`CruiseEnv::sweep`]).
    sweep: YawSweep,
}

impl CruiseEnv {
    /// An environment flying `world` with `sim`, its horizontal speed limit raised to what the
    /// design asks (plus headroom for the position error). `ranges`: the response drawn per
    /// episode; `None` flies `sim`'s own cascade with no latency.
    pub fn new(
        mut sim: SimConfig,
        world: Arc<World>,
        design: &CruiseDesign,
        ranges: Option<ResponseRanges>,
        seed: u64,
    ) -> Result<Self, EnvError> {
        sim.limits.max_horizontal_speed_mps = sim
            .limits
            .max_horizontal_speed_mps
            .max(1.25 * design.top_speed_mps());
        let nominal = Response {
            kp_horizontal: sim.control.position.kp_horizontal,
            max_horizontal_accel_mps2: sim.control.velocity.max_horizontal_accel_mps2,
            latency_s: 0.0,
        };
        Ok(Self {
            sim: Sim::new(sim, world.clone(), seed)?,
            world,
            design: design.clone(),
            ranges,
            nominal,
            response: nominal,
            rng: ChaCha8Rng::seed_from_u64(seed),
            last_vel_sp: Vec3::zeros(),
            last_speed_mps: 0.0,
            commanded_mps: 0.0,
            last_origin_ned_m: Vec3::zeros(),
            sweep: YawSweep::default(),
        })
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The response flown this episode.
    pub fn response(&self) -> Response {
        self.response
    }

    /// Vehicle time, seconds.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// A new episode from a random start (clear of every obstacle by `clearance_m`, its first
    /// scan's nearest return too), hovering, with a response drawn from `seed`.
    pub fn reset(&mut self, seed: u64, clearance_m: f64) -> Result<(), EnvError> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..START_ATTEMPTS {
            let Some((pos, yaw)) = self.world.sample_start(&mut self.rng, clearance_m) else {
                break;
            };
            self.reset_at(pos, yaw);
            let near = self.scan().beams.iter().filter_map(|b| b.range_m);
            if near.fold(f64::INFINITY, f64::min) > clearance_m {
                return Ok(());
            }
        }
        Err(EnvError::NoStart {
            world: self.world.name.clone(),
            clearance_m,
            attempts: START_ATTEMPTS,
        })
    }

    /// A new episode hovering at a given start (evaluation's pairs), with a response drawn
    /// from the environment's random stream.
    pub fn reset_at(&mut self, pos_ned_m: Vec3, yaw_rad: f64) {
        self.sim.reset_hover(pos_ned_m, yaw_rad);
        self.last_vel_sp = Vec3::zeros();
        // a fresh start holds where it is
        self.last_speed_mps = 1.0;
        self.commanded_mps = 0.0;
        self.response = match &self.ranges {
            Some(r) => r.draw(&mut self.rng),
            None => self.nominal,
        };
        self.sim.set_response(&self.response);
    }

    /// What the companion knows: the estimated pose at the flight altitude and velocity.
    pub fn motion(&self) -> Motion {
        let e = self.sim.estimate();
        Motion {
            pose: Pose {
                pos_ned_m: Vec3::new(e.pos_ned_m.x, e.pos_ned_m.y, -self.world.altitude_m),
                yaw_rad: yaw_of(&e.att),
            },
            vel_ned_mps: e.vel_ned_mps,
            tilt: Some(self.tilt()),
            commanded_mps: self.commanded_mps,
        }
    }

    /// The lidar's tilt as flight knows it (the estimate's roll and pitch, its height): at
    /// cruise the vehicle leans into its acceleration, and a tilted lidar sees the ground.
    pub fn tilt(&self) -> crate::flight::ground::Tilt {
        crate::offline::env::estimate_tilt(&self.sim)
    }

    /// The true scan now (deliver it through a `SensorView` as the vehicle would).
    pub fn scan(&mut self) -> &Scan {
        self.sim.scan()
    }

    /// The true horizontal position, metres.
    pub fn truth_ne_m(&self) -> [f64; 2] {
        let p = self.sim.truth().pos_ned_m;
        [p.x, p.y]
    }

    /// The true ground speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.sim.truth().vel_ned_mps.xy().norm()
    }

    /// How the yaw swings about the travel from the next step on (a table reading coarse
    /// sectors through its sector map sweeps them, as in flight).
    pub fn sweep(&mut self, sweep: YawSweep) {
        self.sweep = sweep;
    }

    /// Flies `cmd` for one decision period (ends early at a contact, or when `goal` comes
    /// within its radius `(goal, radius_m)` by the estimate, as the follower judges arrival);
    /// `on_slice(truth_ne_m, speed_mps)` sees every setpoint period.
    pub fn step(
        &mut self,
        cmd: &CruiseCommand,
        goal: Option<(PointNe, f64)>,
        on_slice: &mut dyn FnMut([f64; 2], f64),
    ) -> CruiseStep {
        let motion = self.motion();
        let origin = target_origin(
            cmd.speed_mps,
            self.last_speed_mps,
            self.last_origin_ned_m,
            motion.pose.pos_ned_m,
        );
        (self.last_speed_mps, self.last_origin_ned_m) = (cmd.speed_mps, origin);
        self.commanded_mps = cmd.speed_mps;
        let ramp = Ramp::onto(
            cmd,
            motion.vel_ned_mps,
            self.last_vel_sp,
            self.design.ramp_mps2,
        );
        let slices = (self.design.period_s() * SETPOINT_HZ).round().max(1.0) as u32;
        let slice_s = 1.0 / SETPOINT_HZ;
        let t0 = self.sim.time_s();
        let mut last = self.truth_ne_m();
        let mut out = CruiseStep {
            contact: false,
            min_range_m: None,
            path_m: 0.0,
            time_s: 0.0,
            arrived: false,
        };
        for k in 0..slices {
            let sp = cmd.setpoint_ramped(origin, ramp, k as f64 * slice_s, LEAD_S);
            self.last_vel_sp = sp.vel_ned_mps;
            self.sim.command(Setpoint {
                pos_ned_m: Some(sp.pos_ned_m),
                vel_ned_mps: Some(sp.vel_ned_mps),
                yaw_rad: Some(sp.yaw_rad + self.sweep.offset_rad(self.sim.time_s())),
                ..Setpoint::default()
            });
            self.sim.run_for(slice_s);
            let now = self.truth_ne_m();
            out.path_m += (now[0] - last[0]).hypot(now[1] - last[1]);
            last = now;
            on_slice(now, self.speed_mps());
            if self.sim.crashed() {
                out.contact = true;
                break;
            }
            if let Some((g, radius_m)) = goal {
                let e = self.sim.estimate().pos_ned_m;
                if (e.x - g.north_m).hypot(e.y - g.east_m) <= radius_m {
                    out.arrived = true;
                    break;
                }
            }
        }
        out.time_s = self.sim.time_s() - t0;
        out.min_range_m = self
            .sim
            .scan()
            .beams
            .iter()
            .filter_map(|b| b.range_m)
            .min_by(f64::total_cmp);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::policy::cruise::Brake;
    use crate::flight::policy::cruise_policy::CruisePolicy;
    use crate::flight::safety::{choose_cruise, CruiseRules};
    use crate::flight::sense::sector_map::SectorMapDesign;
    use crate::flight::sense::sensor::SensorLayout;
    use crate::flight::sense::state::{SectorState, StateDesign};
    use crate::offline::train::cruise::{cruise_rules, observe};
    use crate::offline::train::long_flight::LongFlightConfig;
    use crate::offline::view::SensorView;
    use qavoid_sitl::contract::scan::{Beam, Scan};

    /// A cruise table of zeros: every row flies column 0, straight ahead at 4 m/s.
    fn straight_ahead() -> CruisePolicy {
        let mut c = LongFlightConfig::paper("w.toml");
        c.design.state = StateDesign::Sectors(SectorState {
            fov_deg: 180.0,
            zones: 3,
            bins_m: vec![1.0, 2.5],
            rear: false,
            nearest_side: false,
            nearest_bearing: 0,
            near_bins_m: vec![],
        });
        c.design.cruise = Some(CruiseDesign {
            decision_hz: 5.0,
            headings_deg: vec![0.0, 40.0, -40.0],
            speeds_mps: vec![4.0, 2.0],
            brake: Brake {
                decel_mps2: 2.5,
                latency_s: 0.45,
                margin_m: 0.8,
                half_width_m: 0.8,
                turn_step_deg: 0.0,
                lookahead_s: 0.0,
                sight_memory_s: 0.0,
                vehicle_decel_fraction: 0.0,
                latency_accel_mps2: 0.0,
            },
            heading_from: Default::default(),
            speed: Default::default(),
            ramp_mps2: 0.0,
            slow_to_arrive: false,
            sector_map: None,
            bend: None,
        });
        CruisePolicy::new(crate::offline::fixtures::design_table(c)).unwrap()
    }

    /// A wall across the way 20 m north of the start.
    fn walled() -> Arc<World> {
        Arc::new(crate::offline::fixtures::wall_world(
            "wall ahead",
            [-10.0, 40.0],
            [-20.0, 20.0],
            20.0,
            [-15.0, 15.0],
            0.2,
            5.0,
        ))
    }

    /// Flies `policy` from the origin heading north for 60 decisions: (contact, nearest north
    /// reached, top speed).
    fn fly(policy: &mut CruisePolicy, rules: &CruiseRules, seed: u64) -> (bool, f64, f64) {
        let trained = policy.table.design().sensor;
        fly_on(policy, rules, seed, trained, 60)
    }

    /// [`fly`] with the scans delivered in the `flown` layout, for `decisions` decisions.
    fn fly_on(
        policy: &mut CruisePolicy,
        rules: &CruiseRules,
        seed: u64,
        flown: SensorLayout,
        decisions: u32,
    ) -> (bool, f64, f64) {
        let sim = SimConfig {
            physics_dt_s: 0.01,
            ..SimConfig::default()
        };
        let ranges = ResponseRanges::default();
        let mut env = CruiseEnv::new(sim, walled(), policy.cruise(), Some(ranges), seed).unwrap();
        env.reset_at(Vec3::new(0.0, 0.0, -2.0), 0.0);
        let mut view = SensorView::new(flown)
            .with_ground(Some(crate::flight::ground::GroundFilter::default()));
        let (mut north, mut top) = (0.0f64, 0.0f64);
        for _ in 0..decisions {
            let now = observe(&mut env, policy, &mut view);
            let p = policy.proposal(now.row, &now.motion, None);
            let rules = rules.braking_as(policy.cruise().brake);
            let d = choose_cruise(&p, policy.seen(&now.scan), &now.motion, &rules);
            policy.flew(d.command.heading_rad);
            let st = env.step(&d.command, None, &mut |ne, v| {
                north = north.max(ne[0]);
                top = top.max(v);
            });
            if st.contact {
                return (true, north, top);
            }
        }
        (false, north, top)
    }

    #[test]
    fn the_speed_aware_shield_stops_a_cruise_at_a_wall_for_every_vehicle_response() {
        // GIVEN a table that only flies straight ahead at 4 m/s, at a wall 20 m away, and
        // vehicles drawn over PX4's and ArduPilot's responses
        let mut policy = straight_ahead();
        let rules = cruise_rules(&policy);
        for seed in 0..6 {
            // WHEN it flies with the shield THEN it cruises, then stops short of the wall
            let (contact, north, top) = fly(&mut policy, &rules, seed);
            assert!(!contact, "seed {seed}: contact at north {north}");
            assert!(north < 20.0 - 0.1 - 0.25, "seed {seed}: {north}");
            assert!(
                north > 12.0 && top > 3.5,
                "seed {seed}: {north} m, {top} m/s"
            );
        }
        // and without it, the same flight hits the wall
        let off = CruiseRules {
            brake: None,
            fence: None,
        };
        assert!(fly(&mut policy, &off, 0).0);
    }

    #[test]
    fn a_sight_memory_flies_the_top_level_through_the_lean_and_still_stops_at_the_wall() {
        // GIVEN the straight-ahead table, and the same with the brake's sight memory: the
        // vehicle leans into its acceleration and its lidar sees the ground a few metres ahead
        // (72 sectors: the memory keeps sector scans, not rays)
        let mut c = straight_ahead().table.design().clone();
        c.sensor = SensorLayout::ObstacleDistance72;
        let table = |c: &crate::flight::policy::spec::Design| {
            CruisePolicy::new(crate::offline::fixtures::design_table(LongFlightConfig {
                design: c.clone(),
                ..LongFlightConfig::paper("w.toml")
            }))
            .unwrap()
        };
        let plain = table(&c);
        if let Some(cruise) = c.cruise.as_mut() {
            cruise.brake.sight_memory_s = 1.0;
        }
        let mut remembers = table(&c);
        let mut plain = plain;
        let rules = cruise_rules(&plain);
        let (mut gained, mut ahead_m) = (0, 0.0);
        for seed in 0..6 {
            // WHEN both fly from a hover for 2 s, then on to the wall
            let early = |p: &mut CruisePolicy| {
                p.forget_sight();
                fly_for(p, &rules, seed, 10)
            };
            let (a, b) = (early(&mut plain), early(&mut remembers));
            // THEN the one that remembers what it saw level is as far or further on ...
            assert!(
                b >= a - 0.05,
                "seed {seed}: {b} m with the memory, {a} m without"
            );
            gained += u32::from(b > a + 0.2);
            ahead_m += b - a;
            // ... and still stops short of the wall
            remembers.forget_sight();
            let (contact, north, _) = fly(&mut remembers, &rules, seed);
            assert!(!contact && north < 20.0 - 0.35, "seed {seed}: {north}");
        }
        assert!(
            gained >= 3,
            "further on in {gained} of 6 starts ({ahead_m:.2} m in all)"
        );
    }

    /// The farthest north reached in the first `decisions` decisions of [`fly`]'s flight.
    fn fly_for(policy: &mut CruisePolicy, rules: &CruiseRules, seed: u64, decisions: u32) -> f64 {
        let trained = policy.table.design().sensor;
        fly_on(policy, rules, seed, trained, decisions).1
    }

    #[test]
    fn a_72_sector_table_flies_8_sectors_through_its_sector_map_and_is_refused_them_without() {
        // GIVEN the straight-ahead table trained on 72 sectors, and ArduPilot's 8 sectors
        let mut policy = straight_ahead();
        let mut c = policy.table.design().clone();
        c.sensor = SensorLayout::ObstacleDistance72;
        let eight = Scan {
            beams: (0..8)
                .map(|k| Beam {
                    angle_deg: if k <= 4 {
                        45.0 * k as f64
                    } else {
                        45.0 * k as f64 - 360.0
                    },
                    range_m: Some(10.0),
                })
                .collect(),
            max_range_m: 16.0,
        };
        let without = {
            let mut cfg = crate::offline::train::long_flight::LongFlightConfig::paper("w.toml");
            cfg.design = c.clone();
            CruisePolicy::new(crate::offline::fixtures::design_table(cfg)).unwrap()
        };
        // THEN without a sector map they are refused before take-off, saying what to add
        let why = without.check_scan(&eight).unwrap_err();
        assert!(why.contains("[design.cruise.sector_map]"), "{why}");
        // AND with one they are read through it, the yaw swept
        let map = SectorMapDesign {
            cell_m: 0.25,
            forget_s: 4.0,
            window_m: 60.0,
            sweep_deg: 20.0,
            sweep_period_s: 1.2,
        };
        c.cruise.as_mut().unwrap().sector_map = Some(map);
        let mut cfg = crate::offline::train::long_flight::LongFlightConfig::paper("w.toml");
        cfg.design = c;
        policy = CruisePolicy::new(crate::offline::fixtures::design_table(cfg)).unwrap();
        assert!(policy.check_scan(&eight).is_ok());
        assert!(policy.sight_note(&eight).unwrap().contains("sector map"));
        assert_eq!(policy.sweep_for(&eight).amplitude_deg, 20.0);
        // AND WHEN it cruises at the wall on 8-sector scans, over vehicles drawn as in training
        let rules = cruise_rules(&policy);
        for seed in 0..3 {
            policy.forget_sight();
            let (contact, north, top) =
                fly_on(&mut policy, &rules, seed, SensorLayout::DistanceSensor8, 60);
            // THEN it cruises, then stops short of the wall
            assert!(!contact, "seed {seed}: contact at north {north}");
            assert!(north < 20.0 - 0.1 - 0.25, "seed {seed}: {north}");
            assert!(top > 2.0, "seed {seed}: top speed {top}");
        }
    }

    #[test]
    fn a_drawn_response_is_what_the_cascade_flies_and_a_reset_redraws_it() {
        let policy = straight_ahead();
        let mut env = CruiseEnv::new(
            SimConfig::default(),
            walled(),
            policy.cruise(),
            Some(ResponseRanges::default()),
            3,
        )
        .unwrap();
        env.reset(1, 1.2).unwrap();
        let a = env.response();
        env.reset(2, 1.2).unwrap();
        assert_ne!(a, env.response());
        env.reset(1, 1.2).unwrap();
        assert_eq!(a, env.response());
        assert!((0.02..=0.15).contains(&a.latency_s));
    }
}
