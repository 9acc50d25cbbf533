//! The simulated lidar on a MAVLink link to a real autopilot: one thread, a blocking
//! rust-mavlink connection read without blocking between scans. It announces itself with a
//! 1 Hz HEARTBEAT (a `udpout` link must speak first for PX4 to answer, and PX4 streams its GCS
//! link's pose to whoever talks to it), waits for the autopilot's pose, then sends a scan at
//! the configured rate while the pose keeps coming. For ArduPilot, which streams nothing
//! unasked, it asks for LOCAL_POSITION_NED and ATTITUDE with SET_MESSAGE_INTERVAL. No scan is sent before a pose arrived.

use std::io::ErrorKind;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mavlink::error::MessageReadError;
use mavlink::{MavConnection, MavHeader, MavlinkVersion};

use super::caster::{Crossing, LidarSim, LidarSimError};
use super::pose::PoseTracker;
use crate::contract::mav::{self, MavMessage};
use crate::contract::Profile;

/// Until the autopilot's system id is known, the HEARTBEAT goes out as system 1 (PX4
/// instance 0, ArduPilot's default): it only opens the path, nobody reads it as a vehicle.
const PROVISIONAL_SYSTEM_ID: u32 = 1;

/// The pose streams asked of ArduPilot, Hz (its SITL sends nothing until asked).
const ARDUPILOT_POSE_HZ: f64 = 50.0;

/// What a run did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunStats {
    /// Scans sent (a DISTANCE_SENSOR set counts once).
    pub scans: u64,
    /// Messages taken from the autopilot.
    pub received: u64,
    /// Times the vehicle left the world's bounds.
    pub left_world: u64,
    /// Times the pose went silent for longer than the timeout (scans paused).
    pub pose_gaps: u64,
}

/// Sends one message as `system_id`, our component.
fn send<C: MavConnection<MavMessage>>(
    conn: &C,
    address: &str,
    system_id: u32,
    component_id: u8,
    msg: &MavMessage,
) -> Result<(), LidarSimError> {
    let header = MavHeader {
        system_id,
        component_id,
        sequence: 0,
    };
    conn.send(&header, msg)
        .map(|_| ())
        .map_err(|e| LidarSimError::Send {
            address: address.to_string(),
            message: e.to_string(),
        })
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_GENERIC,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mav::MavModeFlag::empty(),
        system_status: mav::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn set_interval(target_system: u32, msg_id: u32, hz: f64) -> MavMessage {
    MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        target_system: target_system as u8,
        target_component: 1,
        command: mav::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        confirmation: 0,
        param1: msg_id as f32,
        param2: (1e6 / hz) as f32,
        ..Default::default()
    })
}

/// Runs the lidar on `address` (a rust-mavlink address string: `udpout:127.0.0.1:18573`,
/// `tcpout:127.0.0.1:5762`, ...) until `stop` is set. Errors before the first scan: the link
/// cannot open, no pose within the timeout (naming the missing message), the autopilot is
/// not the `--profile` given.
pub fn run(
    address: &str,
    sim: &mut LidarSim,
    stop: &AtomicBool,
) -> Result<RunStats, LidarSimError> {
    let mut conn =
        mavlink::connect::<MavMessage>(address).map_err(|source| LidarSimError::Connect {
            address: address.to_string(),
            source,
        })?;
    conn.set_protocol_version(MavlinkVersion::V2);
    let conn = &conn;
    let cfg = sim.config().clone();
    let period_s = 1.0 / cfg.rate_hz;
    let t0 = Instant::now();
    let (mut tracker, mut stats) = (PoseTracker::new(), RunStats::default());
    let (mut next_heartbeat_s, mut next_scan_s) = (0.0, 0.0);
    let mut profile: Option<Profile> = None;
    let mut paused = false;
    while !stop.load(Ordering::Relaxed) {
        drain(conn, &mut tracker, t0);
        let now_s = t0.elapsed().as_secs_f64();
        let system = tracker.system().unwrap_or(PROVISIONAL_SYSTEM_ID);
        if now_s >= next_heartbeat_s {
            send(conn, address, system, cfg.component_id, &heartbeat())?;
            next_heartbeat_s += 1.0;
        }
        if profile.is_none() {
            if let Some(seen) = tracker.autopilot() {
                let form = identified(address, cfg.profile, seen, system)?;
                // `--obstacle-distance`: PX4's wire form to any autopilot.
                profile = Some(if cfg.obstacle_distance {
                    Profile::Px4
                } else {
                    form
                });
                if seen == Profile::ArduPilot {
                    for id in [32, 30] {
                        let m = set_interval(system, id, ARDUPILOT_POSE_HZ);
                        send(conn, address, system, cfg.component_id, &m)?;
                    }
                }
            }
        }
        match (tracker.pose(), tracker.age_s(now_s), profile) {
            (Some(pose), Some(age_s), Some(p)) if age_s <= cfg.pose_timeout_s => {
                if paused {
                    tracing::info!("lidar-sim: the pose is back: scanning again");
                    paused = false;
                }
                if now_s >= next_scan_s {
                    let frame = sim.frame(&pose, p);
                    if stats.scans == 0 {
                        let w = frame.pos_world_ned_m;
                        tracing::info!(
                            "lidar-sim: pose received, the vehicle is at world north {:.2} m, east {:.2} m: scanning",
                            w.x,
                            w.y
                        );
                    }
                    report(frame.crossing, &mut stats);
                    for m in &frame.messages {
                        send(conn, address, system, cfg.component_id, m)?;
                    }
                    stats.scans += 1;
                    // Keep the rate, but never burst to catch up after a stall.
                    next_scan_s = (next_scan_s + period_s).max(now_s);
                }
            }
            (Some(_), Some(age_s), _) if !paused => {
                tracing::warn!(
                    "lidar-sim: no pose from the autopilot for {age_s:.1} s: no scans until it comes back"
                );
                paused = true;
                stats.pose_gaps += 1;
            }
            (Some(_), Some(_), _) => {}
            _ if now_s > cfg.pose_timeout_s => {
                return Err(no_pose(address, now_s, &tracker));
            }
            _ => {}
        }
        let due_s = next_scan_s.min(next_heartbeat_s);
        let wait_s = (due_s - t0.elapsed().as_secs_f64()).clamp(0.0, 0.002);
        std::thread::sleep(Duration::from_secs_f64(wait_s));
    }
    stats.received = tracker.messages;
    Ok(stats)
}

/// Everything waiting on the link, without blocking.
fn drain<C: MavConnection<MavMessage>>(conn: &C, tracker: &mut PoseTracker, t0: Instant) {
    loop {
        match conn.try_recv() {
            Ok((h, m)) => tracker.on_message(&h, &m, t0.elapsed().as_secs_f64()),
            Err(MessageReadError::Io(e)) if e.kind() == ErrorKind::WouldBlock => return,
            Err(MessageReadError::Io(e)) if e.kind() == ErrorKind::Interrupted => {}
            // A closed TCP link, a refused UDP port (nobody there yet): nothing to read now;
            // the pose timeout reports a silent autopilot.
            Err(MessageReadError::Io(_)) => return,
            // A frame we cannot decode (another dialect's message, a bad CRC): skip it.
            Err(_) => {}
        }
    }
}

/// The profile to send in, once the autopilot named itself.
fn identified(
    address: &str,
    given: Option<Profile>,
    seen: Profile,
    system: u32,
) -> Result<Profile, LidarSimError> {
    if let Some(g) = given {
        if g != seen {
            return Err(LidarSimError::WrongProfile {
                address: address.to_string(),
                given: g,
                seen,
            });
        }
    }
    tracing::info!("lidar-sim: {seen} autopilot, system {system}: waiting for its pose");
    Ok(seen)
}

fn report(crossing: Option<Crossing>, stats: &mut RunStats) {
    match crossing {
        Some(Crossing::Left { north_m, east_m }) => {
            stats.left_world += 1;
            tracing::warn!(
                "lidar-sim: the vehicle left the world at north {north_m:.1} m, east {east_m:.1} m: the world file maps nothing there, so the scan reads nothing in range until it comes back"
            );
        }
        Some(Crossing::Returned) => {
            tracing::info!("lidar-sim: the vehicle is back inside the world")
        }
        None => {}
    }
}

fn no_pose(address: &str, waited_s: f64, tracker: &PoseTracker) -> LidarSimError {
    let missing = tracker.missing();
    let hint = if tracker.system().is_none() {
        "is the autopilot running, and is this its address? PX4 SITL instance N: udpout:127.0.0.1:18570+N; ArduCopter SITL instance N: tcpout:127.0.0.1:5762+10N"
    } else {
        "the autopilot answers but does not stream its pose on this link: ask for it (SET_MESSAGE_INTERVAL) or use its GCS link"
    };
    LidarSimError::NoPose {
        address: address.to_string(),
        waited_s,
        missing: missing.join(", "),
        hint: hint.to_string(),
    }
}
