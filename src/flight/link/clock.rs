//! The vehicle's clock, as the companion keeps it: seconds that advance with the
//! `time_boot_ms` of what the autopilot streams (LOCAL_POSITION_NED and ATTITUDE, the two
//! streams a flight cannot do without), so every flight timer (decision rate, setpoint rate,
//! lidar staleness, take-off and landing watchdogs) runs on the vehicle's time. A SITL at
//! `--speedup 10` then sees the same flight as at 1x: ten times as many setpoints per wall
//! second, the same number per simulated second.
//!
//! Link loss stays on the wall clock (`Telemetry::heartbeat_s`): a dead vehicle's clock stops,
//! so only the wall clock can say it is dead.
//!
//! Pure: the wall time is an argument. Rules:
//! - before the first stamp (and for a vehicle whose stamps are all 0) the clock is the wall
//!   clock; from the first stamp on it reads the wall time of that moment plus the vehicle
//!   seconds since, so it never jumps at the switch;
//! - a stamp older than the newest (another stream sampled a little earlier) moves nothing: the
//!   clock never runs backwards;
//! - a stamp more than [`REBOOT_BACKSTEP_S`] older than the newest is a reboot of the
//!   autopilot: the clock carries on from where it stood and counts from the new stamps.

/// A stamp this much older than the newest one is an autopilot reboot, seconds.
pub const REBOOT_BACKSTEP_S: f64 = 2.0;

/// See the module doc.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleClock {
    /// Follow the vehicle's stamps (`false`: the wall clock; a replay's tap keeps it off).
    pub enabled: bool,
    /// The clock's reading at the newest stamp, seconds.
    at_stamp_s: Option<f64>,
    /// The newest stamp, milliseconds since the autopilot booted.
    newest_ms: u32,
    /// Reboots seen (a stamp far older than the newest).
    pub reboots: u32,
}

impl VehicleClock {
    /// A clock that follows the vehicle's stamps.
    pub fn vehicle() -> Self {
        Self {
            enabled: true,
            ..Self::default()
        }
    }

    /// Takes a message's `time_boot_ms`, received at `wall_s`. Returns true when the clock
    /// moved forward.
    pub fn observe(&mut self, time_boot_ms: u32, wall_s: f64) -> bool {
        if !self.enabled || time_boot_ms == 0 {
            return false;
        }
        let Some(at) = self.at_stamp_s else {
            self.at_stamp_s = Some(wall_s);
            self.newest_ms = time_boot_ms;
            return true;
        };
        let step_s = (f64::from(time_boot_ms) - f64::from(self.newest_ms)) / 1000.0;
        if step_s > 0.0 {
            self.at_stamp_s = Some(at + step_s);
            self.newest_ms = time_boot_ms;
            true
        } else if step_s < -REBOOT_BACKSTEP_S {
            self.reboots += 1;
            self.newest_ms = time_boot_ms;
            false
        } else {
            false
        }
    }

    /// The time now, seconds: the vehicle's when it has stamped anything, else `wall_s`.
    pub fn now_s(&self, wall_s: f64) -> f64 {
        self.at_stamp_s.unwrap_or(wall_s)
    }

    /// Whether the clock follows the vehicle's stamps yet (a stamped message has arrived).
    pub fn on_vehicle_time(&self) -> bool {
        self.at_stamp_s.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_follows_the_stamps_whatever_the_wall_clock_does() {
        // GIVEN a vehicle clock, before any stamp it reads the wall clock
        let mut c = VehicleClock::vehicle();
        assert_eq!(c.now_s(3.0), 3.0);
        // WHEN the first stamp comes at wall 4 s, then stamps 1 s of vehicle time apart
        // arrive 0.1 s of wall time apart (a SITL at speed-up 10)
        assert!(c.observe(10_000, 4.0));
        assert_eq!(c.now_s(4.05), 4.0);
        assert!(c.observe(11_000, 4.1));
        assert!(c.observe(12_000, 4.2));
        // THEN it reads the switch time plus the vehicle's seconds, not the wall's
        assert!((c.now_s(4.25) - 6.0).abs() < 1e-9);
        assert!(c.on_vehicle_time());
    }

    #[test]
    fn an_older_stamp_never_moves_the_clock_back_and_a_reboot_carries_on() {
        // GIVEN a clock at the stamp 5.000 s
        let mut c = VehicleClock::vehicle();
        c.observe(5_000, 0.0);
        // WHEN another stream's slightly older sample arrives
        assert!(!c.observe(4_990, 0.01));
        // THEN the clock stays
        assert_eq!(c.now_s(0.02), 0.0);
        // WHEN the autopilot reboots (stamps from 0.5 s again) and runs 1 s
        assert!(!c.observe(500, 1.0));
        assert!(c.observe(1_500, 2.0));
        // THEN the clock went on from where it stood, by the new stamps
        assert!((c.now_s(2.0) - 1.0).abs() < 1e-9);
        assert_eq!(c.reboots, 1);
    }

    #[test]
    fn a_vehicle_that_never_stamps_and_a_disabled_clock_read_the_wall_clock() {
        let mut zero = VehicleClock::vehicle();
        assert!(!zero.observe(0, 1.0));
        assert_eq!(zero.now_s(7.5), 7.5);
        let mut off = VehicleClock::default();
        assert!(!off.observe(1234, 1.0));
        assert_eq!(off.now_s(7.5), 7.5);
        assert!(!off.on_vehicle_time());
    }
}
