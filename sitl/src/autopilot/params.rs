//! The parameter protocol's data: a small, real subset of PX4 / ArduPilot parameters that the
//! autopilot logic actually reads, with their wire encoding. Pure (no I/O, no time).
//!
//! PX4 encodes integer parameters *bytewise* in PARAM_VALUE's float field (the int's bits), as
//! MAVSDK and QGroundControl expect from a PX4 (AUTOPILOT_VERSION advertises
//! PARAM_ENCODE_BYTEWISE); ArduPilot casts them (C cast, PARAM_ENCODE_C_CAST).

pub(crate) mod table;
pub use table::{names, Param, ParamKind};

use super::profiles::{rules, Quantity, Source};
use crate::contract::Profile;

/// Why a PARAM_SET was not applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter `{0}`")]
    Unknown(String),
    #[error("parameter `{name}` = {value} is outside [{min}, {max}]")]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// The session's parameter table (PARAM_SET persists until the server stops).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    profile: Profile,
    list: Vec<Param>,
}

impl Params {
    /// The defaults for a profile (the values of the real firmware unless the doc says why not).
    pub fn defaults(profile: Profile) -> Params {
        let list = super::profiles::rules(profile).default_params();
        Params { profile, list }
    }

    pub fn profile(&self) -> Profile {
        self.profile
    }

    pub fn len(&self) -> usize {
        self.list.len()
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Param> {
        self.list.iter()
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.list.iter().position(|p| p.name == name)
    }

    pub fn by_index(&self, i: usize) -> Option<&Param> {
        self.list.get(i)
    }

    /// The value of a parameter by name (`None` if this profile has no such parameter).
    pub fn get(&self, name: &str) -> Option<f64> {
        self.list.iter().find(|p| p.name == name).map(|p| p.value)
    }

    /// A parameter the logic needs; `default` guards a table that lacks it (never for built-in
    /// tables, which the unit tests check).
    fn need(&self, name: &str, default: f64) -> f64 {
        self.get(name).unwrap_or(default)
    }

    /// Sets a parameter (range-checked; ints are rounded). Returns its index.
    pub fn set(&mut self, name: &str, value: f64) -> Result<usize, ParamError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &mut self.list[i];
        let v = if p.kind.is_int() {
            value.round()
        } else {
            value
        };
        if !(v.is_finite() && v >= p.min && v <= p.max) {
            return Err(ParamError::OutOfRange {
                name: name.to_string(),
                value,
                min: p.min,
                max: p.max,
            });
        }
        p.value = v;
        Ok(i)
    }

    /// The float that goes into PARAM_VALUE.param_value for parameter `p`.
    pub fn encode(&self, p: &Param) -> f32 {
        match p.kind {
            ParamKind::Float => p.value as f32,
            _ if rules(self.profile).params_bytewise() => f32::from_bits((p.value as i32) as u32),
            _ => p.value as f32,
        }
    }

    /// The value a PARAM_SET carries, decoded by the parameter's own kind.
    pub fn decode(&self, name: &str, wire: f32) -> Option<f64> {
        let p = self.list.iter().find(|p| p.name == name)?;
        Some(match p.kind {
            ParamKind::Float => wire as f64,
            _ if rules(self.profile).params_bytewise() => wire.to_bits() as i32 as f64,
            _ => wire as f64,
        })
    }

    // --- What the logic reads, in SI units, whatever the profile. ---

    /// A quantity from where this profile keeps it ([`ProfileRules::source`]).
    fn read(&self, q: Quantity) -> f64 {
        match rules(self.profile).source(q) {
            Source::Param {
                name,
                default,
                per_si,
            } => self.need(name, default) / per_si,
            Source::Fixed(v) => v,
        }
    }

    /// Take-off altitude above home when the command gives none, metres.
    pub fn takeoff_alt_m(&self) -> f64 {
        match self.profile {
            Profile::Px4 => self.need(names::PX4_TAKEOFF_ALT, 2.5),
            Profile::ArduPilot => {
                let a = self.need(names::AP_PILOT_TKOFF_ALT, 0.0) / 100.0;
                if a > 0.0 {
                    a
                } else {
                    1.0
                }
            }
        }
    }
    /// Offboard / guided stream loss timeout (PX4 COM_OF_LOSS_T), seconds.
    pub fn offboard_loss_s(&self) -> f64 {
        self.need(names::PX4_OF_LOSS_T, 1.0)
    }
    /// PX4 COM_OBL_RC_ACT: what to do when the offboard stream is lost.
    pub fn offboard_loss_action(&self) -> i64 {
        self.need(names::PX4_OBL_ACT, 0.0) as i64
    }
    /// ArduPilot GUIDED velocity / acceleration target timeout, seconds.
    pub fn guided_timeout_s(&self) -> f64 {
        self.need(names::AP_GUID_TIMEOUT, 3.0)
    }
    /// Maximum horizontal speed accepted in a velocity setpoint, m/s.
    pub fn xy_vel_max_mps(&self) -> f64 {
        self.read(Quantity::XyVelMax)
    }
    /// Horizontal cruise speed of autonomous legs (RTL), m/s.
    pub fn cruise_mps(&self) -> f64 {
        self.read(Quantity::Cruise)
    }
    /// Climb speed of a take-off, m/s.
    pub fn takeoff_speed_mps(&self) -> f64 {
        self.read(Quantity::TakeoffSpeed)
    }
    /// Climb speed of autonomous legs, m/s.
    pub fn climb_speed_mps(&self) -> f64 {
        self.read(Quantity::ClimbSpeed)
    }
    /// Final descent speed of a landing, m/s.
    pub fn land_speed_mps(&self) -> f64 {
        self.read(Quantity::LandSpeed)
    }
    /// RTL return altitude above home, metres.
    pub fn rtl_alt_m(&self) -> f64 {
        self.read(Quantity::RtlAlt)
    }
    /// Disarm when armed but not taken off for this long, seconds (`None` = never).
    pub fn disarm_preflight_s(&self) -> Option<f64> {
        let v = self.read(Quantity::DisarmPreflight);
        (v > 0.0).then_some(v)
    }
    /// Disarm this long after touching down, seconds (`None` = never).
    pub fn disarm_land_s(&self) -> Option<f64> {
        let v = self.read(Quantity::DisarmLand);
        (v > 0.0).then_some(v)
    }
    /// How long the estimator takes to have an absolute horizontal position, simulated seconds.
    pub fn ekf_ready_s(&self, px4_default_s: f64) -> f64 {
        match self.profile {
            Profile::Px4 => px4_default_s,
            Profile::ArduPilot => self.need(names::AP_SIM_EKF_READY, 5.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_int_params_are_bytewise_and_round_trip() {
        // GIVEN the PX4 table
        let mut ps = Params::defaults(Profile::Px4);
        // WHEN COM_OBL_RC_ACT is set to 4 from its wire form
        let wire = f32::from_bits(4u32);
        let v = ps.decode(names::PX4_OBL_ACT, wire).unwrap();
        ps.set(names::PX4_OBL_ACT, v).unwrap();
        // THEN it reads back 4 and encodes as the same bits
        assert_eq!(ps.offboard_loss_action(), 4);
        let i = ps.index_of(names::PX4_OBL_ACT).unwrap();
        assert_eq!(ps.encode(ps.by_index(i).unwrap()).to_bits(), 4);
    }

    #[test]
    fn ardupilot_ints_are_cast_and_units_converted() {
        let ps = Params::defaults(Profile::ArduPilot);
        let i = ps.index_of(names::AP_DISARM_DELAY).unwrap();
        assert_eq!(ps.encode(ps.by_index(i).unwrap()), 10.0);
        assert!((ps.land_speed_mps() - 0.5).abs() < 1e-12);
        assert!((ps.rtl_alt_m() - 15.0).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_and_unknown_are_refused() {
        let mut ps = Params::defaults(Profile::Px4);
        assert!(matches!(
            ps.set(names::PX4_TAKEOFF_ALT, -3.0),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            ps.set(names::PX4_TAKEOFF_ALT, f64::NAN),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(ps.set("NOPE", 1.0), Err(ParamError::Unknown(_))));
        assert_eq!(ps.takeoff_alt_m(), 2.5);
    }

    #[test]
    fn every_name_fits_the_16_char_field() {
        for prof in [Profile::Px4, Profile::ArduPilot] {
            for p in Params::defaults(prof).iter() {
                assert!(p.name.len() <= 16, "{}", p.name);
                assert!(p.value >= p.min && p.value <= p.max, "{}", p.name);
            }
        }
    }
}
