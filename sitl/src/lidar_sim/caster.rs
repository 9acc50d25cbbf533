//! The lidar's side of the bridge, pure: the pose in, the scan and its messages out
//! (randomness from a seed). [`super::link`] holds the loop over a MAVLink connection.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::autopilot::codec;
use crate::contract::geometry::Vec3;
use crate::contract::mav::MavMessage;
use crate::contract::scan::{Beam, Scan};
use crate::contract::Profile;
use crate::lidar::{Lidar, LidarConfig};
use crate::world::World;

use super::pose::VehiclePose;

/// MAV_COMP_ID_PERIPHERAL: the component id the scan is sent with by default (a sensor of the
/// vehicle, not its autopilot: PX4 forwards it unchanged, and the companion's filter takes
/// lidar messages from any component of the autopilot's system).
pub const PERIPHERAL_COMPONENT_ID: u8 = 158;

/// The sensor never sits below the floor: an EKF origin a few decimetres off the ground puts a
/// landed vehicle's local z slightly positive, where a level beam would pass under every
/// obstacle (they stand on z = 0). Heights are clamped to this, metres NED.
const LOWEST_SENSOR_Z_M: f64 = -0.01;

/// What the simulated lidar is and where its world lies.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarSimConfig {
    /// Which autopilot to expect, and so the wire form the scan takes (`None`: the one of the
    /// autopilot that answers).
    pub profile: Option<Profile>,
    /// Send OBSTACLE_DISTANCE (PX4's form, 5° sectors) whatever the autopilot: ArduPilot reads
    /// it as a MAVLink proximity sensor (`AP_Proximity_MAV`) and forwards it to its other
    /// links, so a companion can read a finer lidar than ArduPilot's 8 proximity sectors.
    pub obstacle_distance: bool,
    /// The world position of the autopilot's local origin, metres.
    pub spawn_north_m: f64,
    pub spawn_east_m: f64,
    /// The lidar (beams, range, noise, dropout): the vehicle file's, as `qavoid sitl` uses.
    pub lidar: LidarConfig,
    /// The vehicle's body radius, metres: a spawn closer than this to an obstacle is refused.
    pub body_radius_m: f64,
    /// Scans per wall second (the profile's rate times the autopilot's speed factor).
    pub rate_hz: f64,
    /// Seed of the lidar's noise and dropout.
    pub seed: u64,
    /// Seconds to wait for a pose before giving up, and of silence before scans pause.
    pub pose_timeout_s: f64,
    /// Component id of the messages sent.
    pub component_id: u8,
}

/// Why the lidar cannot run, each naming the input and what to do.
#[derive(Debug, thiserror::Error)]
pub enum LidarSimError {
    #[error("--spawn north {north_m} m, east {east_m} m is outside the world `{world}` (north {north_min_m}..{north_max_m} m, east {east_min_m}..{east_max_m} m): give a spawn inside its bounds")]
    SpawnOutside {
        north_m: f64,
        east_m: f64,
        world: String,
        north_min_m: f64,
        north_max_m: f64,
        east_min_m: f64,
        east_max_m: f64,
    },
    #[error("--spawn north {north_m} m, east {east_m} m is inside or touching an obstacle of the world `{world}` (the nearest surface is {clearance_m:.2} m away, the body radius is {radius_m} m): choose a free spot")]
    SpawnBlocked {
        north_m: f64,
        east_m: f64,
        world: String,
        clearance_m: f64,
        radius_m: f64,
    },
    #[error("no pose from the autopilot at {address} within {waited_s:.1} s: {missing} never arrived ({hint})")]
    NoPose {
        address: String,
        waited_s: f64,
        missing: String,
        hint: String,
    },
    #[error("--profile {given} but the autopilot at {address} is {seen}: give --profile {seen} or leave it out")]
    WrongProfile {
        address: String,
        given: Profile,
        seen: Profile,
    },
    #[error("cannot open the MAVLink link {address}: {source}")]
    Connect {
        address: String,
        #[source]
        source: std::io::Error,
    },
    #[error("sending on {address} failed: {message}")]
    Send { address: String, message: String },
}

/// The vehicle crossed the world's bounds (see [`LidarSim::frame`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Crossing {
    /// It left: from now on the scan reads nothing in range.
    Left { north_m: f64, east_m: f64 },
    /// It came back inside.
    Returned,
}

/// One scan's worth of output.
#[derive(Debug, Clone)]
pub struct Frame {
    /// What to send, in order.
    pub messages: Vec<MavMessage>,
    /// The sensor's world position the scan was cast from.
    pub pos_world_ned_m: Vec3,
    /// Set when this scan crossed the world's bounds.
    pub crossing: Option<Crossing>,
}

/// The simulated lidar over a world, placed at the spawn.
#[derive(Debug)]
pub struct LidarSim {
    config: LidarSimConfig,
    world: Arc<World>,
    lidar: Lidar,
    rng: ChaCha8Rng,
    scan: Scan,
    outside: bool,
}

impl LidarSim {
    /// Checks that the spawn lies inside `world` and clear of its obstacles.
    pub fn new(config: LidarSimConfig, world: Arc<World>) -> Result<Self, LidarSimError> {
        let (n, e) = (config.spawn_north_m, config.spawn_east_m);
        let b = &world.bounds;
        if !b.contains(n, e) {
            return Err(LidarSimError::SpawnOutside {
                north_m: n,
                east_m: e,
                world: world.name.clone(),
                north_min_m: b.north_min_m,
                north_max_m: b.north_max_m,
                east_min_m: b.east_min_m,
                east_max_m: b.east_max_m,
            });
        }
        let r = config.body_radius_m;
        let body = Vec3::new(n, e, -r);
        if world.contact(&body, r) {
            return Err(LidarSimError::SpawnBlocked {
                north_m: n,
                east_m: e,
                world: world.name.clone(),
                clearance_m: world.distance_to_obstacles(&body).max(0.0),
                radius_m: r,
            });
        }
        // One stream of the seed for the lidar, as the simulator keeps one per consumer.
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(3);
        Ok(Self {
            lidar: Lidar::new(config.lidar.clone()),
            config,
            world,
            rng,
            scan: Scan::default(),
            outside: false,
        })
    }

    pub fn config(&self) -> &LidarSimConfig {
        &self.config
    }

    /// Where the sensor is in the world: the spawn plus the local position, at the height above
    /// the local origin (never below the floor). That is the height the companion's ground rule
    /// judges floor returns by, so a return of the tilted lidar that hits the floor here is one
    /// the companion can recognise as the floor (an EKF's height drifts by decimetres: any other
    /// height would put phantom obstacles in the scan).
    pub fn world_position(&self, pose: &VehiclePose) -> Vec3 {
        let p = pose.pos_local_ned_m;
        Vec3::new(
            self.config.spawn_north_m + p.x,
            self.config.spawn_east_m + p.y,
            p.z.min(LOWEST_SENSOR_Z_M),
        )
    }

    /// The scan from `pose` in `profile`'s wire form, sent as `system_id` (the autopilot's).
    /// Outside the world's bounds the scan reads nothing in range (there is no map there).
    pub fn frame(&mut self, pose: &VehiclePose, profile: Profile) -> Frame {
        let pos = self.world_position(pose);
        let inside = self.world.contains(&pos);
        let crossing = match (self.outside, inside) {
            (false, false) => Some(Crossing::Left {
                north_m: pos.x,
                east_m: pos.y,
            }),
            (true, true) => Some(Crossing::Returned),
            _ => None,
        };
        self.outside = !inside;
        if inside {
            self.lidar
                .scan_into(&self.world, &pos, &pose.att, &mut self.rng, &mut self.scan);
        } else {
            self.scan.max_range_m = self.lidar.config.range_m;
            self.scan.beams.clear();
            self.scan
                .beams
                .extend((0..self.lidar.beams()).map(|i| Beam {
                    angle_deg: self.lidar.beam_angle_deg(i),
                    range_m: None,
                }));
        }
        let messages = match profile {
            Profile::Px4 => vec![MavMessage::OBSTACLE_DISTANCE(codec::obstacle_distance(
                &self.scan,
                u64::from(pose.time_boot_ms) * 1000,
            ))],
            Profile::ArduPilot => codec::distance_sensors(&self.scan, pose.time_boot_ms)
                .into_iter()
                .map(MavMessage::DISTANCE_SENSOR)
                .collect(),
        };
        Frame {
            messages,
            pos_world_ned_m: pos,
            crossing,
        }
    }

    /// The scan of the last [`LidarSim::frame`].
    pub fn last_scan(&self) -> &Scan {
        &self.scan
    }
}
