//! Telemetry as pure functions: every message the autopilot streams or answers with, built from
//! a [`Snapshot`] of the flight logic and the vehicle at one instant. No sockets, no clock, no
//! state: the server takes the snapshot and sends what these return, and the unit tests below
//! check the messages without a socket.

use crate::contract::geometry::Vec3;
use crate::contract::mav::{self, MavLandedState, MavMessage, MavModeFlag, MavState};
use crate::contract::scan::Scan;
use crate::contract::Profile;
use crate::state::{Estimate, Setpoint};

use super::codec::{self, GeoPoint};
use super::mission_protocol::MissionStatus;
use super::offboard::type_mask_for;
use super::params::Params;
use super::streams::Stream;

/// What the telemetry reports, read from the flight logic and the vehicle at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    pub profile: Profile,
    /// The geodetic position of the local NED origin.
    pub home_geo: GeoPoint,
    /// Simulated seconds since boot (the time fields of every message).
    pub time_s: f64,
    /// The estimated state: telemetry reports what the controller sees, not the truth.
    pub estimate: Estimate,
    /// The home point, local NED.
    pub home_ned_m: Vec3,
    /// HEARTBEAT custom_mode, base_mode, system_status (from the flight logic).
    pub heartbeat: (u32, MavModeFlag, MavState),
    /// The estimator has an absolute horizontal position (GPS fix, EKF POS_HORIZ_ABS).
    pub ekf_ready: bool,
    /// SYS_STATUS PREARM_CHECK healthy: armable, or armed and not crashed.
    pub prearm_ok: bool,
    pub landed_state: MavLandedState,
    /// What the controller tracks now (POSITION_TARGET_LOCAL_NED).
    pub target: Setpoint,
    /// The mission's current item and state (MISSION_CURRENT).
    pub mission: MissionStatus,
    /// The wall clock as UNIX microseconds (SYSTEM_TIME), read by the server.
    pub unix_time_us: u64,
    /// The motors run (VFR_HUD throttle).
    pub armed: bool,
}

impl Snapshot {
    /// Milliseconds since boot (the `time_boot_ms` fields).
    pub fn time_boot_ms(&self) -> u32 {
        (self.time_s * 1000.0) as u32
    }
}

/// HEARTBEAT for a profile: the vehicle type, the autopilot it imitates, and the flight logic's
/// (custom_mode, base_mode, system_status).
pub fn heartbeat(
    profile: Profile,
    (custom_mode, base_mode, system_status): (u32, MavModeFlag, MavState),
) -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode,
        mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
        autopilot: match profile {
            Profile::Px4 => mav::MavAutopilot::MAV_AUTOPILOT_PX4,
            Profile::ArduPilot => mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        },
        base_mode,
        system_status,
        mavlink_version: 3,
    })
}

/// AUTOPILOT_VERSION: the capabilities and firmware version of the profile, a uid per instance.
// PARAM_FLOAT is deprecated in the spec (for PARAM_ENCODE_C_CAST), but it is what ArduCopter 4.7
// advertises.
#[allow(deprecated)]
pub fn autopilot_version(profile: Profile, instance: u16) -> MavMessage {
    use mav::MavProtocolCapability as C;
    // What both firmwares advertise and this SITL implements (MAVSDK's mission plugin refuses
    // to upload without MISSION_INT). Left out, as not implemented here: FTP,
    // SET_ATTITUDE_TARGET, FLIGHT_TERMINATION, TERRAIN, COMPASS_CALIBRATION.
    let mut caps = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY;
    let version = match profile {
        // `src/modules/mavlink/streams/AUTOPILOT_VERSION.hpp`
        Profile::Px4 => {
            caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE;
            // v1.15.0 release (major << 24 | minor << 16 | patch << 8 | 255 = release)
            0x010F_00FF
        }
        // `GCS_MAVLINK_Copter::capabilities` (ArduCopter/GCS_MAVLink_Copter.cpp) and
        // `GCS_MAVLINK::capabilities` (GCS_Common.cpp): PARAM_FLOAT, and no PARAM_ENCODE_*
        // bit (clients know ArduPilot casts).
        Profile::ArduPilot => {
            caps |= C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT;
            0x0405_00FF
        }
    };
    MavMessage::AUTOPILOT_VERSION(mav::AUTOPILOT_VERSION_DATA {
        capabilities: caps,
        uid: 0x5157_4F49_4400_0000 + instance as u64,
        flight_sw_version: version,
        ..Default::default()
    })
}

/// HOME_POSITION: the home point both geodetic (offset from the origin `home_geo`) and local NED.
pub fn home_position(home_geo: &GeoPoint, home_ned_m: &Vec3, time_s: f64) -> MavMessage {
    let h = *home_ned_m;
    let (lat, lon, alt) = home_geo.offset(&h);
    MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
        latitude: codec::deg_e7(lat),
        longitude: codec::deg_e7(lon),
        altitude: (alt * 1000.0).round() as i32,
        x: h.x as f32,
        y: h.y as f32,
        z: h.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: f32::NAN,
        approach_y: f32::NAN,
        approach_z: f32::NAN,
        time_usec: (time_s * 1e6) as u64,
    })
}

/// A TIMESYNC request (tc1 = 0, ts1 = our simulated time in ns, to everyone), as ArduPilot sends
/// one about every 10 s of its time (`GCS_MAVLINK::send_timesync`, `GCS_Common.cpp`).
pub fn timesync_request(time_s: f64) -> MavMessage {
    MavMessage::TIMESYNC(mav::TIMESYNC_DATA {
        tc1: 0,
        ts1: (time_s * 1e9) as i64,
        target_system: 0,
        target_component: 0,
    })
}

/// PARAM_VALUE for parameter `i` (callers pass an index below `params.len()`).
pub fn param_value(params: &Params, i: usize) -> MavMessage {
    let p = params
        .by_index(i)
        .expect("callers pass an index below params.len()");
    let mut id = [0u8; 16];
    id[..p.name.len()].copy_from_slice(p.name.as_bytes());
    MavMessage::PARAM_VALUE(mav::PARAM_VALUE_DATA {
        param_value: params.encode(p),
        param_count: params.len() as u16,
        param_index: i as u16,
        param_id: id.into(),
        param_type: p.kind.mav_type(),
    })
}

/// The values several streams share, computed once from a snapshot.
#[derive(Debug, Clone, Copy)]
struct Derived {
    t_ms: u32,
    t_us: u64,
    est: Estimate,
    roll: f64,
    pitch: f64,
    yaw: f64,
    lat: f64,
    lon: f64,
    alt_amsl: f64,
    rel_alt_m: f64,
    v: Vec3,
}

impl Derived {
    fn of(snap: &Snapshot) -> Derived {
        let est = snap.estimate;
        let (roll, pitch, yaw) = est.att.euler_angles();
        let (lat, lon, alt_amsl) = snap.home_geo.offset(&est.pos_ned_m);
        Derived {
            t_ms: snap.time_boot_ms(),
            t_us: (snap.time_s * 1e6) as u64,
            est,
            roll,
            pitch,
            yaw,
            lat,
            lon,
            alt_amsl,
            rel_alt_m: snap.home_ned_m.z - est.pos_ned_m.z,
            v: est.vel_ned_mps,
        }
    }
}

pub fn stream<'s>(s: Stream, snap: &Snapshot, scan: impl FnOnce() -> &'s Scan) -> Vec<MavMessage> {
    let d = Derived::of(snap);
    let Derived {
        t_ms,
        t_us,
        est,
        roll,
        pitch,
        yaw,
        alt_amsl,
        rel_alt_m,
        v,
        ..
    } = d;
    match s {
        Stream::Heartbeat => vec![heartbeat(snap.profile, snap.heartbeat)],
        Stream::SysStatus => vec![sys_status(snap)],
        Stream::ExtendedSysState => vec![MavMessage::EXTENDED_SYS_STATE(
            mav::EXTENDED_SYS_STATE_DATA {
                vtol_state: mav::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: snap.landed_state,
            },
        )],
        Stream::LocalPositionNed => vec![MavMessage::LOCAL_POSITION_NED(
            mav::LOCAL_POSITION_NED_DATA {
                time_boot_ms: t_ms,
                x: est.pos_ned_m.x as f32,
                y: est.pos_ned_m.y as f32,
                z: est.pos_ned_m.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
            },
        )],
        Stream::Attitude => vec![MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
            time_boot_ms: t_ms,
            roll: roll as f32,
            pitch: pitch as f32,
            yaw: yaw as f32,
            rollspeed: est.rate_frd_radps.x as f32,
            pitchspeed: est.rate_frd_radps.y as f32,
            yawspeed: est.rate_frd_radps.z as f32,
        })],
        Stream::AttitudeQuaternion => vec![attitude_quaternion(&d)],
        Stream::GlobalPositionInt => vec![global_position_int(&d)],
        Stream::GpsRawInt => vec![gps_raw_int(snap, &d)],
        Stream::Altitude => vec![MavMessage::ALTITUDE(mav::ALTITUDE_DATA {
            time_usec: t_us,
            altitude_monotonic: alt_amsl as f32,
            altitude_amsl: alt_amsl as f32,
            altitude_local: -est.pos_ned_m.z as f32,
            altitude_relative: rel_alt_m as f32,
            altitude_terrain: f32::NAN,
            // Flat floor at z = 0.
            bottom_clearance: -est.pos_ned_m.z as f32,
        })],
        Stream::HomePosition => vec![home_position(&snap.home_geo, &snap.home_ned_m, snap.time_s)],
        Stream::ObstacleDistance => {
            vec![MavMessage::OBSTACLE_DISTANCE(codec::obstacle_distance(
                scan(),
                t_us,
            ))]
        }
        Stream::DistanceSensor => codec::distance_sensors(scan(), t_ms)
            .into_iter()
            .map(MavMessage::DISTANCE_SENSOR)
            .collect(),
        Stream::EkfStatusReport => vec![ekf_status_report(snap)],
        Stream::MissionCurrent => vec![snap.mission.message()],
        Stream::BatteryStatus => vec![battery_status()],
        Stream::SystemTime => vec![MavMessage::SYSTEM_TIME(mav::SYSTEM_TIME_DATA {
            time_unix_usec: snap.unix_time_us,
            time_boot_ms: t_ms,
        })],
        Stream::VfrHud => vec![vfr_hud(snap, &d)],
        Stream::PositionTargetLocalNed => vec![position_target_local_ned(snap, &d)],
    }
}

/// SYS_STATUS: the sensors present, enabled and healthy (per profile) and a full battery.
fn sys_status(snap: &Snapshot) -> MavMessage {
    use mav::MavSysStatusSensor as S;
    let ready = snap.ekf_ready;
    let base = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_PROXIMITY;
    let mut present = base | S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut enabled = present;
    let mut health = base;
    if snap.profile == Profile::ArduPilot {
        // What ArduCopter SITL reports besides (fidelity probe): battery, RC, logging,
        // terrain, propulsion, geofence present and healthy; geofence never enabled (the
        // fence is off), logging enabled while armed (`GCS_MAVLINK::get_sensor_status_flags`
        // in `libraries/GCS_MAVLink/GCS_Common.cpp`, `ArduCopter/GCS_MAVLink_Copter.cpp`).
        let extra = S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            | S::MAV_SYS_STATUS_LOGGING
            | S::MAV_SYS_STATUS_TERRAIN
            | S::MAV_SYS_STATUS_SENSOR_PROPULSION
            | S::MAV_SYS_STATUS_GEOFENCE;
        present |= extra;
        health |= extra;
        enabled |= S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            | S::MAV_SYS_STATUS_TERRAIN
            | S::MAV_SYS_STATUS_SENSOR_PROPULSION;
        if snap.armed {
            enabled |= S::MAV_SYS_STATUS_LOGGING;
        }
    }
    if ready {
        health |= S::MAV_SYS_STATUS_SENSOR_GPS;
    }
    if snap.prearm_ok {
        health |= S::MAV_SYS_STATUS_PREARM_CHECK;
    }
    MavMessage::SYS_STATUS(mav::SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: enabled,
        onboard_control_sensors_health: health,
        load: 100,
        voltage_battery: 16_200,
        current_battery: -1,
        battery_remaining: 100,
        ..Default::default()
    })
}

/// ATTITUDE_QUATERNION of the estimate.
fn attitude_quaternion(d: &Derived) -> MavMessage {
    let Derived { t_ms, est, .. } = *d;
    let q = est.att.quaternion();
    MavMessage::ATTITUDE_QUATERNION(mav::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: t_ms,
        q1: q.w as f32,
        q2: q.i as f32,
        q3: q.j as f32,
        q4: q.k as f32,
        rollspeed: est.rate_frd_radps.x as f32,
        pitchspeed: est.rate_frd_radps.y as f32,
        yawspeed: est.rate_frd_radps.z as f32,
        repr_offset_q: [0.0; 4],
    })
}

/// GLOBAL_POSITION_INT: the estimate, geodetic (offset from the origin).
fn global_position_int(d: &Derived) -> MavMessage {
    let Derived {
        t_ms,
        yaw,
        lat,
        lon,
        alt_amsl,
        rel_alt_m,
        v,
        ..
    } = *d;
    let hdg = (yaw.to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36000;
    MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: t_ms,
        lat: codec::deg_e7(lat),
        lon: codec::deg_e7(lon),
        alt: (alt_amsl * 1000.0).round() as i32,
        relative_alt: (rel_alt_m * 1000.0).round() as i32,
        vx: (v.x * 100.0).round() as i16,
        vy: (v.y * 100.0).round() as i16,
        vz: (v.z * 100.0).round() as i16,
        hdg,
    })
}

/// GPS_RAW_INT: the estimate as a fix (3D once the estimator is ready).
fn gps_raw_int(snap: &Snapshot, d: &Derived) -> MavMessage {
    let Derived {
        t_us,
        lat,
        lon,
        alt_amsl,
        v,
        ..
    } = *d;
    let ground_speed = (v.x * v.x + v.y * v.y).sqrt();
    let cog = if ground_speed > 0.1 {
        (v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0) as u16
    } else {
        u16::MAX
    };
    let ready = snap.ekf_ready;
    MavMessage::GPS_RAW_INT(mav::GPS_RAW_INT_DATA {
        time_usec: t_us,
        lat: codec::deg_e7(lat),
        lon: codec::deg_e7(lon),
        alt: (alt_amsl * 1000.0).round() as i32,
        eph: 90,
        epv: 120,
        vel: (ground_speed * 100.0) as u16,
        cog,
        fix_type: if ready {
            mav::GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            mav::GpsFixType::GPS_FIX_TYPE_NO_FIX
        },
        satellites_visible: if ready { 12 } else { 3 },
        alt_ellipsoid: (alt_amsl * 1000.0).round() as i32,
        h_acc: 500,
        v_acc: 800,
        vel_acc: 200,
        hdg_acc: 0,
        yaw: 0,
    })
}

/// EKF_STATUS_REPORT: absolute horizontal position once ready, constant-position mode before.
fn ekf_status_report(snap: &Snapshot) -> MavMessage {
    use mav::EkfStatusFlags as F;
    let mut flags = F::EKF_ATTITUDE
        | F::EKF_VELOCITY_HORIZ
        | F::EKF_VELOCITY_VERT
        | F::EKF_POS_HORIZ_REL
        | F::EKF_POS_VERT_ABS
        | F::EKF_PRED_POS_HORIZ_REL;
    if snap.ekf_ready {
        flags |= F::EKF_POS_HORIZ_ABS | F::EKF_PRED_POS_HORIZ_ABS;
    } else {
        flags |= F::EKF_CONST_POS_MODE;
    }
    MavMessage::EKF_STATUS_REPORT(mav::EKF_STATUS_REPORT_DATA {
        velocity_variance: 0.05,
        pos_horiz_variance: 0.05,
        pos_vert_variance: 0.05,
        compass_variance: 0.05,
        terrain_alt_variance: 0.0,
        flags,
        airspeed_variance: 0.0,
    })
}

/// BATTERY_STATUS: a full, healthy 4S pack that never drains (the sim models no battery).
fn battery_status() -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    voltages[0] = 16_200;
    MavMessage::BATTERY_STATUS(mav::BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: mav::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: mav::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: 100,
        ..Default::default()
    })
}

/// VFR_HUD of the estimate.
fn vfr_hud(snap: &Snapshot, d: &Derived) -> MavMessage {
    let Derived {
        yaw, alt_amsl, v, ..
    } = *d;
    let speed = (v.x * v.x + v.y * v.y).sqrt() as f32;
    MavMessage::VFR_HUD(mav::VFR_HUD_DATA {
        airspeed: speed,
        groundspeed: speed,
        alt: alt_amsl as f32,
        climb: -v.z as f32,
        heading: (yaw.to_degrees().rem_euclid(360.0).round() as i16) % 360,
        throttle: if snap.armed { 50 } else { 0 },
    })
}

/// POSITION_TARGET_LOCAL_NED: what the controller tracks now.
fn position_target_local_ned(snap: &Snapshot, d: &Derived) -> MavMessage {
    let Derived { t_ms, .. } = *d;
    let sp = snap.target;
    let f = |v: Option<Vec3>, i: usize| v.map_or(f32::NAN, |v| v[i] as f32);
    MavMessage::POSITION_TARGET_LOCAL_NED(mav::POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: t_ms,
        x: f(sp.pos_ned_m, 0),
        y: f(sp.pos_ned_m, 1),
        z: f(sp.pos_ned_m, 2),
        vx: f(sp.vel_ned_mps, 0),
        vy: f(sp.vel_ned_mps, 1),
        vz: f(sp.vel_ned_mps, 2),
        afx: f(sp.acc_ned_mps2, 0),
        afy: f(sp.acc_ned_mps2, 1),
        afz: f(sp.acc_ned_mps2, 2),
        yaw: sp.yaw_rad.map_or(f32::NAN, |y| y as f32),
        yaw_rate: sp.yaw_rate_radps.map_or(f32::NAN, |y| y as f32),
        type_mask: type_mask_for(&sp),
        coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

#[cfg(test)]
mod tests;
