//! Flight modes and their wire encodings: PX4's `main << 16 | sub << 24` custom mode and
//! ArduCopter's mode numbers. Pure: no I/O, no time.

use super::profile::Profile;

/// The modes this autopilot flies. One set for both profiles; each profile names (encodes) only
/// the ones it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// PX4 MANUAL / ArduPilot STABILIZE: needs a pilot; the boot mode of ArduCopter. Without RC
    /// the vehicle just sits (armed: idle on the ground).
    Manual,
    /// PX4 ALTCTL / ArduPilot ALT_HOLD: without sticks, holds its height (and here, with no
    /// wind and no pilot, where it is).
    Altitude,
    /// PX4 STABILIZED (no ArduCopter mode: its STABILIZE is [`Mode::Manual`]): like MANUAL,
    /// needs a pilot; without RC the vehicle just sits.
    Stabilized,
    /// PX4 POSCTL / ArduPilot POSHOLD: without sticks, holds position.
    Position,
    /// PX4 AUTO.LOITER ("Hold") / ArduPilot LOITER: holds the position where it was entered.
    Hold,
    /// ArduPilot BRAKE: stops and holds.
    Brake,
    /// PX4 AUTO.TAKEOFF: climbs to the take-off altitude, then Hold.
    Takeoff,
    /// PX4 AUTO.LAND / ArduPilot LAND.
    Land,
    /// PX4 AUTO.RTL / ArduPilot RTL: climb, return to home, land.
    Rtl,
    /// PX4 OFFBOARD: follows SET_POSITION_TARGET_LOCAL_NED.
    Offboard,
    /// ArduPilot GUIDED: follows SET_POSITION_TARGET_LOCAL_NED and NAV_TAKEOFF.
    Guided,
    /// PX4 AUTO.MISSION / ArduPilot AUTO: flies the uploaded mission (`mission_exec.rs`).
    Mission,
}

/// PX4 main modes (`px4_custom_mode.h`).
pub mod px4 {
    pub const MAIN_MANUAL: u32 = 1;
    pub const MAIN_ALTCTL: u32 = 2;
    pub const MAIN_POSCTL: u32 = 3;
    pub const MAIN_AUTO: u32 = 4;
    pub const MAIN_ACRO: u32 = 5;
    pub const MAIN_OFFBOARD: u32 = 6;
    pub const MAIN_STABILIZED: u32 = 7;
    pub const SUB_AUTO_READY: u32 = 1;
    pub const SUB_AUTO_TAKEOFF: u32 = 2;
    pub const SUB_AUTO_LOITER: u32 = 3;
    pub const SUB_AUTO_MISSION: u32 = 4;
    pub const SUB_AUTO_RTL: u32 = 5;
    pub const SUB_AUTO_LAND: u32 = 6;

    /// `custom_mode` as PX4 packs it in HEARTBEAT.
    pub const fn custom_mode(main: u32, sub: u32) -> u32 {
        (main << 16) | (sub << 24)
    }
    /// The main mode of a HEARTBEAT `custom_mode`.
    pub const fn main_of(custom_mode: u32) -> u32 {
        (custom_mode >> 16) & 0xFF
    }
    /// The AUTO sub-mode of a HEARTBEAT `custom_mode`.
    pub const fn sub_of(custom_mode: u32) -> u32 {
        (custom_mode >> 24) & 0xFF
    }
}

/// ArduCopter mode numbers (`mode.h`).
pub mod copter {
    pub const STABILIZE: u32 = 0;
    pub const ALT_HOLD: u32 = 2;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    pub const POSHOLD: u32 = 16;
    pub const BRAKE: u32 = 17;
}

/// Why a requested mode cannot be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeDecodeError {
    /// The firmware has this mode but it cannot fly here (no RC, no mission).
    NotAvailable,
    /// No such mode.
    Unknown,
}

impl Mode {
    /// PX4's base_mode flags besides CUSTOM_MODE_ENABLED and SAFETY_ARMED, per mode, as the real
    /// PX4 SITL sends them (tests/peers/px4_fidelity_probe.py: Hold disarmed and armed, OFFBOARD):
    /// the AUTO modes say auto + guided + stabilize, OFFBOARD only stabilize; the manual modes
    /// manual input + stabilize (a multicopter), POSCTL guided too.
    pub fn px4_base_mode(self) -> crate::wire::mav::MavModeFlag {
        use crate::wire::mav::MavModeFlag as F;
        match self {
            Mode::Offboard => F::MAV_MODE_FLAG_STABILIZE_ENABLED,
            Mode::Manual | Mode::Altitude | Mode::Stabilized => {
                F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | F::MAV_MODE_FLAG_STABILIZE_ENABLED
            }
            Mode::Position => {
                F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                    | F::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | F::MAV_MODE_FLAG_GUIDED_ENABLED
            }
            Mode::Hold
            | Mode::Brake
            | Mode::Takeoff
            | Mode::Land
            | Mode::Rtl
            | Mode::Guided
            | Mode::Mission => {
                F::MAV_MODE_FLAG_AUTO_ENABLED
                    | F::MAV_MODE_FLAG_GUIDED_ENABLED
                    | F::MAV_MODE_FLAG_STABILIZE_ENABLED
            }
        }
    }

    /// HEARTBEAT.custom_mode for this mode under `profile`.
    pub fn custom_mode(self, profile: Profile) -> u32 {
        use px4::*;
        match profile {
            Profile::Px4 => match self {
                Mode::Manual => custom_mode(MAIN_MANUAL, 0),
                Mode::Altitude => custom_mode(MAIN_ALTCTL, 0),
                Mode::Stabilized => custom_mode(MAIN_STABILIZED, 0),
                Mode::Position => custom_mode(MAIN_POSCTL, 0),
                Mode::Hold | Mode::Brake | Mode::Guided => custom_mode(MAIN_AUTO, SUB_AUTO_LOITER),
                Mode::Takeoff => custom_mode(MAIN_AUTO, SUB_AUTO_TAKEOFF),
                Mode::Land => custom_mode(MAIN_AUTO, SUB_AUTO_LAND),
                Mode::Rtl => custom_mode(MAIN_AUTO, SUB_AUTO_RTL),
                Mode::Offboard => custom_mode(MAIN_OFFBOARD, 0),
                Mode::Mission => custom_mode(MAIN_AUTO, SUB_AUTO_MISSION),
            },
            Profile::ArduPilot => match self {
                Mode::Manual | Mode::Stabilized => copter::STABILIZE,
                Mode::Altitude => copter::ALT_HOLD,
                Mode::Position => copter::POSHOLD,
                Mode::Hold => copter::LOITER,
                Mode::Brake => copter::BRAKE,
                Mode::Takeoff | Mode::Guided | Mode::Offboard => copter::GUIDED,
                Mode::Land => copter::LAND,
                Mode::Rtl => copter::RTL,
                Mode::Mission => copter::AUTO,
            },
        }
    }

    /// The mode a PX4 DO_SET_MODE (p2 = main, p3 = sub) or SET_MODE asks for.
    pub fn from_px4(main: u32, sub: u32) -> Result<Mode, ModeDecodeError> {
        use px4::*;
        match (main, sub) {
            (MAIN_POSCTL, _) => Ok(Mode::Position),
            (MAIN_OFFBOARD, _) => Ok(Mode::Offboard),
            (MAIN_AUTO, SUB_AUTO_TAKEOFF) => Ok(Mode::Takeoff),
            (MAIN_AUTO, SUB_AUTO_LOITER) => Ok(Mode::Hold),
            (MAIN_AUTO, SUB_AUTO_LAND) => Ok(Mode::Land),
            (MAIN_AUTO, SUB_AUTO_RTL) => Ok(Mode::Rtl),
            (MAIN_AUTO, SUB_AUTO_MISSION) => Ok(Mode::Mission),
            (MAIN_AUTO, SUB_AUTO_READY) => Err(ModeDecodeError::NotAvailable),
            // Selectable on the ground without RC (COM_RC_IN_MODE 1 in PX4's SITL rcS), as the
            // real PX4 SITL accepts them (tests/peers/px4_fidelity_probe.py); ACRO needs sticks.
            (MAIN_MANUAL, _) => Ok(Mode::Manual),
            (MAIN_ALTCTL, _) => Ok(Mode::Altitude),
            (MAIN_STABILIZED, _) => Ok(Mode::Stabilized),
            (MAIN_ACRO, _) => Err(ModeDecodeError::NotAvailable),
            _ => Err(ModeDecodeError::Unknown),
        }
    }

    /// The mode an ArduCopter mode number asks for.
    pub fn from_copter(number: u32) -> Result<Mode, ModeDecodeError> {
        match number {
            copter::GUIDED => Ok(Mode::Guided),
            copter::LOITER => Ok(Mode::Hold),
            copter::POSHOLD => Ok(Mode::Position),
            copter::BRAKE => Ok(Mode::Brake),
            copter::LAND => Ok(Mode::Land),
            copter::RTL => Ok(Mode::Rtl),
            copter::STABILIZE => Ok(Mode::Manual),
            copter::AUTO => Ok(Mode::Mission),
            copter::ALT_HOLD => Err(ModeDecodeError::NotAvailable),
            1 | 7 | 8 | 10..=15 | 18..=28 => Err(ModeDecodeError::NotAvailable),
            _ => Err(ModeDecodeError::Unknown),
        }
    }

    /// Decodes a DO_SET_MODE command (p1 base mode, p2 custom / main, p3 sub) for `profile`.
    pub fn from_set_mode(
        profile: Profile,
        base_mode: f32,
        custom: f32,
        sub: f32,
    ) -> Result<Mode, ModeDecodeError> {
        // Without CUSTOM_MODE_ENABLED in the base mode the request is a standard MAV_MODE, which
        // neither firmware flies from a companion: refuse it.
        if base_mode as u32 & 1 == 0 {
            return Err(ModeDecodeError::NotAvailable);
        }
        if !(custom.is_finite() && custom >= 0.0) {
            return Err(ModeDecodeError::Unknown);
        }
        match profile {
            Profile::Px4 => {
                let sub = if sub.is_finite() && sub >= 0.0 {
                    sub as u32
                } else {
                    0
                };
                Mode::from_px4(custom as u32, sub)
            }
            Profile::ArduPilot => Mode::from_copter(custom as u32),
        }
    }

    /// Decodes a HEARTBEAT-style packed custom mode (SET_MODE message) for `profile`.
    pub fn from_custom_mode(profile: Profile, custom_mode: u32) -> Result<Mode, ModeDecodeError> {
        match profile {
            Profile::Px4 => Mode::from_px4((custom_mode >> 16) & 0xff, custom_mode >> 24),
            Profile::ArduPilot => Mode::from_copter(custom_mode),
        }
    }

    /// A short name for STATUSTEXT, in the firmware's words.
    pub fn name(self, profile: Profile) -> &'static str {
        match profile {
            Profile::Px4 => match self {
                Mode::Manual => "Manual",
                Mode::Altitude => "Altitude",
                Mode::Stabilized => "Stabilized",
                Mode::Position => "Position",
                Mode::Hold | Mode::Brake | Mode::Guided => "Hold",
                Mode::Takeoff => "Takeoff",
                Mode::Land => "Land",
                Mode::Rtl => "Return",
                Mode::Offboard => "Offboard",
                Mode::Mission => "Mission",
            },
            Profile::ArduPilot => match self {
                Mode::Manual | Mode::Stabilized => "STABILIZE",
                Mode::Altitude => "ALT_HOLD",
                Mode::Position => "POSHOLD",
                Mode::Hold => "LOITER",
                Mode::Brake => "BRAKE",
                Mode::Takeoff | Mode::Guided | Mode::Offboard => "GUIDED",
                Mode::Land => "LAND",
                Mode::Rtl => "RTL",
                Mode::Mission => "AUTO",
            },
        }
    }

    /// Whether the profile has this mode at all (PX4 has no GUIDED/BRAKE, ArduPilot no OFFBOARD
    /// and no separate TAKEOFF mode).
    pub fn exists_in(self, profile: Profile) -> bool {
        match profile {
            Profile::Px4 => !matches!(self, Mode::Guided | Mode::Brake),
            Profile::ArduPilot => {
                !matches!(self, Mode::Offboard | Mode::Takeoff | Mode::Stabilized)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_encodings_match_the_firmware() {
        assert_eq!(Mode::Offboard.custom_mode(Profile::Px4), 0x0006_0000);
        assert_eq!(Mode::Hold.custom_mode(Profile::Px4), 0x0304_0000);
        assert_eq!(Mode::Land.custom_mode(Profile::Px4), 0x0604_0000);
        assert_eq!(Mode::Takeoff.custom_mode(Profile::Px4), 0x0204_0000);
        assert_eq!(Mode::Rtl.custom_mode(Profile::Px4), 0x0504_0000);
        assert_eq!(Mode::Position.custom_mode(Profile::Px4), 0x0003_0000);
        assert_eq!(Mode::Altitude.custom_mode(Profile::Px4), 0x0002_0000);
        assert_eq!(Mode::Stabilized.custom_mode(Profile::Px4), 0x0007_0000);
        assert_eq!(Mode::from_px4(1, 0), Ok(Mode::Manual));
        assert_eq!(Mode::from_px4(2, 0), Ok(Mode::Altitude));
        assert_eq!(Mode::from_px4(7, 0), Ok(Mode::Stabilized));
        assert_eq!(Mode::from_px4(5, 0), Err(ModeDecodeError::NotAvailable));
        assert!(!Mode::Stabilized.exists_in(Profile::ArduPilot));
    }

    #[test]
    fn px4_round_trips_through_custom_mode() {
        for m in [
            Mode::Position,
            Mode::Hold,
            Mode::Takeoff,
            Mode::Land,
            Mode::Rtl,
            Mode::Offboard,
        ] {
            let c = m.custom_mode(Profile::Px4);
            assert_eq!(Mode::from_custom_mode(Profile::Px4, c), Ok(m));
        }
    }

    #[test]
    fn copter_numbers_match_the_firmware() {
        assert_eq!(Mode::Guided.custom_mode(Profile::ArduPilot), 4);
        assert_eq!(Mode::Hold.custom_mode(Profile::ArduPilot), 5);
        assert_eq!(Mode::Land.custom_mode(Profile::ArduPilot), 9);
        assert_eq!(Mode::Brake.custom_mode(Profile::ArduPilot), 17);
        assert_eq!(Mode::from_copter(6), Ok(Mode::Rtl));
        // AUTO flies the stored mission; ALT_HOLD is not flown here.
        assert_eq!(Mode::from_copter(3), Ok(Mode::Mission));
        assert_eq!(Mode::from_copter(2), Err(ModeDecodeError::NotAvailable));
        assert_eq!(Mode::from_copter(99), Err(ModeDecodeError::Unknown));
    }

    #[test]
    fn set_mode_needs_custom_mode_flag() {
        // GIVEN DO_SET_MODE as MAVSDK sends it for OFFBOARD (p1 = 1, p2 = 6)
        assert_eq!(
            Mode::from_set_mode(Profile::Px4, 1.0, 6.0, 0.0),
            Ok(Mode::Offboard)
        );
        // armed flag added (p1 = 129) still decodes
        assert_eq!(
            Mode::from_set_mode(Profile::Px4, 129.0, 4.0, 3.0),
            Ok(Mode::Hold)
        );
        // without the custom-mode flag: refused
        assert!(Mode::from_set_mode(Profile::Px4, 0.0, 6.0, 0.0).is_err());
        assert!(Mode::from_set_mode(Profile::Px4, 1.0, f32::NAN, 0.0).is_err());
    }
}
