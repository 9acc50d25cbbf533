//! What the vehicle allows: the autopilot's own horizontal speed and acceleration limits, read
//! with PARAM_REQUEST_READ before arming (ArduPilot `WPNAV_SPEED` / `WPNAV_ACCEL`, in cm/s and
//! cm/s², which bound GUIDED's position + velocity targets; PX4 `MPC_XY_VEL_MAX` /
//! `MPC_ACC_HOR`, m/s and m/s², which bound OFFBOARD's), and the cruise speed a table may fly
//! on that vehicle ([`cruise_speed_for`]): never more than the vehicle may fly; a table trained
//! faster flies at the vehicle's limit with a warning, or is refused before arming when the
//! limit is so far below what it was trained for that its speed-scaled states no longer mean
//! what training meant.
//!
//! [`limits_of`] and [`cruise_speed_for`] are pure; [`read_limits`] asks over a link.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, PARAM_REQUEST_READ_DATA};

use super::codec::Target;
use super::connection::{Link, LinkError};
use qavoid_sitl::contract::profile::Profile;

/// Wait this long for the autopilot to answer, seconds.
pub const PARAM_TIMEOUT_S: f64 = 5.0;
/// Ask again after this long without an answer (UDP loses requests), seconds.
const PARAM_RETRY_S: f64 = 1.0;
/// A vehicle limit below this fraction of the table's cruise speed refuses the flight.
pub const MIN_SPEED_FRACTION: f64 = 0.5;

/// The vehicle's horizontal limits, SI units, with the parameter they came from.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleLimits {
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    /// "WPNAV_SPEED 1000 cm/s, WPNAV_ACCEL 250 cm/s²": what the autopilot said.
    pub said: String,
}

/// The parameter names of the speed and the acceleration limit, and their unit's size in SI.
fn names(kind: Profile) -> ([&'static str; 2], f64, [&'static str; 2]) {
    match kind {
        Profile::ArduPilot => (["WPNAV_SPEED", "WPNAV_ACCEL"], 0.01, ["cm/s", "cm/s²"]),
        Profile::Px4 => (["MPC_XY_VEL_MAX", "MPC_ACC_HOR"], 1.0, ["m/s", "m/s²"]),
    }
}

/// The limits from the parameter values the autopilot sent (`get(name)`), or what is missing.
pub fn limits_of(
    kind: Profile,
    get: impl Fn(&str) -> Option<f32>,
) -> Result<VehicleLimits, String> {
    let (n, scale, units) = names(kind);
    let mut v = [0.0f64; 2];
    for i in 0..2 {
        let raw = get(n[i]).ok_or_else(|| format!("no {} from the autopilot", n[i]))?;
        let si = f64::from(raw) * scale;
        if !(si.is_finite() && si > 0.0) {
            return Err(format!(
                "the autopilot's {} is {raw} {}: not a limit to fly by",
                n[i], units[i]
            ));
        }
        v[i] = si;
    }
    Ok(VehicleLimits {
        max_speed_mps: v[0],
        max_accel_mps2: v[1],
        said: format!(
            "{} {} {}, {} {} {}",
            n[0],
            f64::from(get(n[0]).unwrap_or(0.0)),
            units[0],
            n[1],
            f64::from(get(n[1]).unwrap_or(0.0)),
            units[1]
        ),
    })
}

/// The speed a table trained for `trained_mps` may fly on a vehicle with `limits`: the
/// trained speed when the vehicle allows it; the vehicle's limit with a warning when it is
/// lower; `Err` (what to change) when the limit is below [`MIN_SPEED_FRACTION`] of it.
pub fn cruise_speed_for(
    trained_mps: f64,
    limits: &VehicleLimits,
) -> Result<(f64, Option<String>), String> {
    if trained_mps <= limits.max_speed_mps {
        return Ok((trained_mps, None));
    }
    if limits.max_speed_mps < MIN_SPEED_FRACTION * trained_mps {
        return Err(format!(
            "the table cruises at {trained_mps:.1} m/s but the vehicle allows {:.1} m/s \
             ({}): raise the autopilot's speed limit to at least {trained_mps:.1} m/s, or \
             train a table for {:.1} m/s or less (refused before arming)",
            limits.max_speed_mps, limits.said, limits.max_speed_mps
        ));
    }
    Ok((
        limits.max_speed_mps,
        Some(format!(
            "the table cruises at {trained_mps:.1} m/s but the vehicle allows {:.1} m/s ({}): \
             flying at {:.1} m/s",
            limits.max_speed_mps, limits.said, limits.max_speed_mps
        )),
    ))
}

/// PARAM_REQUEST_READ of one parameter by name.
pub fn param_request(target: Target, name: &str) -> MavMessage {
    let mut id = [0u8; 16];
    let n = name.len().min(16);
    id[..n].copy_from_slice(&name.as_bytes()[..n]);
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: target.system,
        target_component: target.component,
        param_id: id.into(),
    })
}

/// Asks the autopilot for its limits and waits for the answers ([`PARAM_TIMEOUT_S`]).
pub async fn read_limits(link: &Link, kind: Profile) -> Result<VehicleLimits, LinkError> {
    let target = Target {
        system: link.shared.telemetry().autopilot.map_or(1, |a| a.system),
        component: super::codec::AUTOPILOT_COMPONENT_ID,
    };
    let (wanted, _, _) = names(kind);
    let start = link.shared.now_s();
    let mut asked_s = f64::NEG_INFINITY;
    loop {
        let now = link.shared.now_s();
        let answer = {
            let t = link.shared.telemetry();
            limits_of(kind, |n| t.params.get(n).copied())
        };
        match answer {
            Ok(l) => return Ok(l),
            Err(why) if now - start > PARAM_TIMEOUT_S => {
                return Err(LinkError::Limits {
                    message: format!(
                        "{why} within {PARAM_TIMEOUT_S} s of asking (PARAM_REQUEST_READ {}): \
                         cannot know how fast the vehicle may fly",
                        wanted.join(", ")
                    ),
                })
            }
            Err(_) => {}
        }
        if now - asked_s >= PARAM_RETRY_S {
            for name in wanted {
                link.send(&param_request(target, name)).await?;
            }
            asked_s = now;
        }
        let _ = tokio::time::timeout(
            Duration::from_millis(100),
            link.shared.any_notify.notified(),
        )
        .await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ardupilot(speed_cms: f32) -> VehicleLimits {
        limits_of(Profile::ArduPilot, |n| match n {
            "WPNAV_SPEED" => Some(speed_cms),
            "WPNAV_ACCEL" => Some(250.0),
            _ => None,
        })
        .unwrap()
    }

    #[test]
    fn limits_come_in_si_units_and_name_what_the_autopilot_said() {
        let l = ardupilot(1000.0);
        assert_eq!((l.max_speed_mps, l.max_accel_mps2), (10.0, 2.5));
        assert!(l.said.contains("WPNAV_SPEED 1000 cm/s"), "{}", l.said);
        let px4 = limits_of(Profile::Px4, |n| match n {
            "MPC_XY_VEL_MAX" => Some(12.0),
            "MPC_ACC_HOR" => Some(3.0),
            _ => None,
        })
        .unwrap();
        assert_eq!((px4.max_speed_mps, px4.max_accel_mps2), (12.0, 3.0));
    }

    #[test]
    fn a_missing_or_absurd_limit_is_named() {
        let e = limits_of(Profile::Px4, |n| (n == "MPC_XY_VEL_MAX").then_some(5.0));
        assert!(e.unwrap_err().contains("MPC_ACC_HOR"));
        let e = limits_of(Profile::ArduPilot, |_| Some(-1.0));
        assert!(e.unwrap_err().contains("WPNAV_SPEED is -1"));
    }

    #[test]
    fn a_table_never_flies_faster_than_the_vehicle_allows() {
        // GIVEN a table trained for 4 m/s
        // WHEN the vehicle allows 10 m/s THEN it flies 4 m/s, no warning
        assert_eq!(
            cruise_speed_for(4.0, &ardupilot(1000.0)).unwrap(),
            (4.0, None)
        );
        // WHEN it allows 3 m/s THEN it flies 3 m/s with a warning that says so
        let (v, w) = cruise_speed_for(4.0, &ardupilot(300.0)).unwrap();
        assert_eq!(v, 3.0);
        assert!(w.unwrap().contains("flying at 3.0 m/s"));
        // WHEN it allows 1.5 m/s THEN the flight is refused with what to change
        let e = cruise_speed_for(4.0, &ardupilot(150.0)).unwrap_err();
        assert!(e.contains("raise the autopilot's speed limit") && e.contains("WPNAV_SPEED 150"));
    }
}
