//! Offboard / guided setpoints: how SET_POSITION_TARGET_LOCAL_NED is read per profile (frames,
//! `type_mask` bits, rejections) and the stream-rate rule that gates OFFBOARD entry and detects
//! loss. Pure: times are arguments (seconds of the *wall* clock, see the speedup rule in
//! `docs/SITL.md`).

use mavlink::dialects::ardupilotmega::{
    MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use super::codec::GeoPoint;

use crate::contract::geometry::Vec3;
use crate::contract::Profile;
use crate::state::Setpoint;

mod stream;
pub use stream::StreamMonitor;

/// Why a setpoint was dropped (the real firmware drops these silently; we count and report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointReject {
    /// A frame this profile does not honour.
    Frame(u8),
    /// FORCE_SET (type_mask bit 9): force setpoints are not supported.
    Force,
    /// A used field is NaN or infinite.
    NonFinite,
    /// Nothing usable: every position, velocity and acceleration bit says ignore.
    Empty,
    /// A used field is finite but absurd (beyond the `MAX_SETPOINT_*` limits): garbage or a
    /// unit error, never something to fly to.
    OutOfRange,
}

/// Largest |component| of a position setpoint (after offset frames are applied), metres:
/// 100 km, the spawn-pose limit of the server config. A 1e30 m target is garbage, not a goal.
pub const MAX_SETPOINT_POS_M: f64 = 1e5;
/// Largest |component| of a velocity setpoint, m/s (no multirotor here flies faster).
pub const MAX_SETPOINT_VEL_MPS: f64 = 100.0;
/// Largest |component| of an acceleration setpoint, m/s² (about 10 g).
pub const MAX_SETPOINT_ACC_MPS2: f64 = 100.0;
/// Largest |yaw| of a setpoint, radians: 16 turns either way, so both the [-π, π] and the
/// [0, 2π] conventions and an unwrapped heading pass, while 1e30 (whose sine is noise) does not.
pub const MAX_SETPOINT_YAW_RAD: f64 = 100.0;
/// Largest |yaw rate| of a setpoint, rad/s.
pub const MAX_SETPOINT_YAW_RATE_RADPS: f64 = 50.0;

impl std::fmt::Display for SetpointReject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetpointReject::Frame(fr) => write!(f, "frame {fr} not supported"),
            SetpointReject::Force => write!(f, "force setpoints not supported"),
            SetpointReject::NonFinite => write!(f, "non-finite value in a used field"),
            SetpointReject::Empty => write!(f, "type_mask ignores every field"),
            SetpointReject::OutOfRange => write!(f, "a used field is out of range"),
        }
    }
}

/// A setpoint read from the wire, in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParsedSetpoint {
    pub setpoint: Setpoint,
    /// True when only velocity / acceleration are commanded (ArduPilot times these out).
    pub velocity_only: bool,
}

/// Where the vehicle is when a setpoint arrives (for offset and body frames).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub pos_ned_m: Vec3,
    pub yaw_rad: f64,
}

const POS_BITS: u16 = 0b111;
const VEL_BITS: u16 = 0b111 << 3;
const ACC_BITS: u16 = 0b111 << 6;
const FORCE_BIT: u16 = 1 << 9;
const YAW_BIT: u16 = 1 << 10;
const YAW_RATE_BIT: u16 = 1 << 11;

/// SET_POSITION_TARGET_GLOBAL_INT as the SET_POSITION_TARGET_LOCAL_NED it means, so one
/// parser ([`parse_setpoint`]) judges both: latitude / longitude (1e7 degrees) become north /
/// east of the local frame's geodetic `origin`; the altitude is AMSL in MAV_FRAME_GLOBAL_INT and
/// above home (`home_ned_m`) in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (terrain frames: above home,
/// the worlds are flat); velocity, acceleration, yaw, yaw rate and the type mask pass as sent
/// (they are NED already). Both firmwares fly it (ArduCopter `GCS_MAVLink_Copter.cpp`
/// `handle_message_set_position_target_global_int`; PX4 `mavlink_receiver.cpp`). Another frame:
/// [`SetpointReject::Frame`].
#[allow(deprecated)] // The *_INT frame names: deprecated in the spec, still what clients send.
pub fn global_to_local(
    m: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    origin: &GeoPoint,
    home_ned_m: Vec3,
) -> Result<SET_POSITION_TARGET_LOCAL_NED_DATA, SetpointReject> {
    let down_m = match m.coordinate_frame {
        MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => {
            origin.alt_m - f64::from(m.alt)
        }
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
        | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT => home_ned_m.z - f64::from(m.alt),
        other => return Err(SetpointReject::Frame(other as u8)),
    };
    let (north_m, east_m) =
        origin.north_east_of(f64::from(m.lat_int) * 1e-7, f64::from(m.lon_int) * 1e-7);
    Ok(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: m.time_boot_ms,
        x: north_m as f32,
        y: east_m as f32,
        z: down_m as f32,
        vx: m.vx,
        vy: m.vy,
        vz: m.vz,
        afx: m.afx,
        afy: m.afy,
        afz: m.afz,
        yaw: m.yaw,
        yaw_rate: m.yaw_rate,
        type_mask: m.type_mask,
        target_system: m.target_system,
        target_component: m.target_component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// The three components selected by `bits` (one per axis, bit set = ignore), `None` if all three
/// are ignored. An ignored axis among used ones takes `fill`'s value for that axis.
fn pick(mask: u16, bits: u16, v: [f32; 3], fill: Vec3) -> Result<Option<Vec3>, SetpointReject> {
    let shift = bits.trailing_zeros();
    let used: [bool; 3] = std::array::from_fn(|i| mask & (1 << (shift + i as u32)) == 0);
    if !used.iter().any(|u| *u) {
        return Ok(None);
    }
    let mut out = fill;
    for i in 0..3 {
        if used[i] {
            if !v[i].is_finite() {
                return Err(SetpointReject::NonFinite);
            }
            out[i] = v[i] as f64;
        }
    }
    Ok(Some(out))
}

fn rotate_yaw(v: Vec3, yaw_rad: f64) -> Vec3 {
    let (s, c) = yaw_rad.sin_cos();
    Vec3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// Reads a SET_POSITION_TARGET_LOCAL_NED as `profile` would.
///
/// - PX4: frame 1 (LOCAL_NED) with any of position / velocity / acceleration; frame 8
///   (BODY_NED) velocity and acceleration only, rotated by the current yaw (position forced
///   unused); every other frame dropped.
/// - ArduPilot: frames 1 (relative to the EKF origin = home), 7 (LOCAL_OFFSET_NED: position
///   relative to the vehicle), 8 (BODY_NED: velocity rotated by yaw, position relative to the
///   vehicle and rotated) and 9 (BODY_OFFSET_NED: as 8).
///
/// Both: FORCE_SET rejected on PX4 (ignored on ArduPilot), a non-finite used field rejected, a finite but absurd one (beyond
/// the `MAX_SETPOINT_*` limits) rejected; yaw (bit 10) and yaw rate (bit 11) honoured. An
/// ignored position axis among used ones is held at the vehicle's current value. A rejected
/// setpoint is a pure `Err`: the caller's state is untouched.
#[allow(deprecated)] // MAV_FRAME_BODY_NED / BODY_OFFSET_NED: deprecated in the spec, still flown.
pub fn parse_setpoint(
    profile: Profile,
    m: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    pose: &Pose,
) -> Result<ParsedSetpoint, SetpointReject> {
    let mask = m.type_mask.bits();
    let frame = m.coordinate_frame;
    let (body, offset) = match (profile, frame) {
        (_, MavFrame::MAV_FRAME_LOCAL_NED) => (false, false),
        (Profile::Px4, MavFrame::MAV_FRAME_BODY_NED) => (true, false),
        (Profile::ArduPilot, MavFrame::MAV_FRAME_LOCAL_OFFSET_NED) => (false, true),
        (
            Profile::ArduPilot,
            MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED,
        ) => (true, true),
        (_, other) => return Err(SetpointReject::Frame(other as u8)),
    };
    // PX4 drops a force setpoint; ArduCopter ignores the bit and flies the rest (seen on
    // ArduCopter 4.7; `handle_message_set_position_target_local_ned` in
    // `ArduCopter/GCS_MAVLink_Copter.cpp` never reads it).
    if profile == Profile::Px4 && mask & FORCE_BIT != 0 {
        return Err(SetpointReject::Force);
    }
    // PX4 BODY_NED: position is never used.
    let pos_mask = if profile == Profile::Px4 && body {
        mask | POS_BITS
    } else {
        mask
    };
    let pos_fill = if offset {
        Vec3::zeros()
    } else {
        pose.pos_ned_m
    };
    let mut pos = pick(pos_mask, POS_BITS, [m.x, m.y, m.z], pos_fill)?;
    let mut vel = pick(mask, VEL_BITS, [m.vx, m.vy, m.vz], Vec3::zeros())?;
    let mut acc = pick(mask, ACC_BITS, [m.afx, m.afy, m.afz], Vec3::zeros())?;
    if body {
        pos = pos.map(|p| rotate_yaw(p, pose.yaw_rad));
        vel = vel.map(|v| rotate_yaw(v, pose.yaw_rad));
        acc = acc.map(|a| rotate_yaw(a, pose.yaw_rad));
    }
    if offset {
        pos = pos.map(|p| p + pose.pos_ned_m);
    }
    let within = |v: Option<Vec3>, max: f64| v.is_none_or(|v| v.iter().all(|c| c.abs() <= max));
    if !(within(pos, MAX_SETPOINT_POS_M)
        && within(vel, MAX_SETPOINT_VEL_MPS)
        && within(acc, MAX_SETPOINT_ACC_MPS2))
    {
        // Also catches a non-finite vehicle pose leaking in through an offset frame.
        return Err(SetpointReject::OutOfRange);
    }
    let yaw_rad = if mask & YAW_BIT == 0 {
        if !m.yaw.is_finite() {
            return Err(SetpointReject::NonFinite);
        }
        if f64::from(m.yaw).abs() > MAX_SETPOINT_YAW_RAD {
            return Err(SetpointReject::OutOfRange);
        }
        Some(m.yaw as f64)
    } else {
        None
    };
    let yaw_rate_radps = if mask & YAW_RATE_BIT == 0 {
        if !m.yaw_rate.is_finite() {
            return Err(SetpointReject::NonFinite);
        }
        if f64::from(m.yaw_rate).abs() > MAX_SETPOINT_YAW_RATE_RADPS {
            return Err(SetpointReject::OutOfRange);
        }
        Some(m.yaw_rate as f64)
    } else {
        None
    };
    if pos.is_none() && vel.is_none() && acc.is_none() {
        return Err(SetpointReject::Empty);
    }
    Ok(ParsedSetpoint {
        setpoint: Setpoint {
            pos_ned_m: pos,
            vel_ned_mps: vel,
            acc_ned_mps2: acc,
            yaw_rad,
            yaw_rate_radps,
        },
        velocity_only: pos.is_none(),
    })
}

/// Builds the type mask for a setpoint (used by tests and peers that speak our types).
pub fn type_mask_for(sp: &Setpoint) -> PositionTargetTypemask {
    let mut bits = 0u16;
    if sp.pos_ned_m.is_none() {
        bits |= POS_BITS;
    }
    if sp.vel_ned_mps.is_none() {
        bits |= VEL_BITS;
    }
    if sp.acc_ned_mps2.is_none() {
        bits |= ACC_BITS;
    }
    if sp.yaw_rad.is_none() {
        bits |= YAW_BIT;
    }
    if sp.yaw_rate_radps.is_none() {
        bits |= YAW_RATE_BIT;
    }
    PositionTargetTypemask::from_bits_retain(bits)
}

#[cfg(test)]
mod tests;
