//! Telemetry streams and their rates, on *simulated* time (at `--speedup 10` a 50 Hz stream
//! arrives at 500 Hz of wall time, each sample 20 ms of simulated time apart). Pure.

/// The messages the autopilot streams (or sends on request).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stream {
    Heartbeat,
    SysStatus,
    ExtendedSysState,
    LocalPositionNed,
    Attitude,
    AttitudeQuaternion,
    GlobalPositionInt,
    GpsRawInt,
    Altitude,
    HomePosition,
    ObstacleDistance,
    DistanceSensor,
    EkfStatusReport,
    PositionTargetLocalNed,
    /// The current mission item (the snapshot carries the mission's state).
    MissionCurrent,
    /// Ground stations ask for these three (MAVProxy, QGC); both firmwares send them.
    BatteryStatus,
    SystemTime,
    VfrHud,
}

impl Stream {
    pub const ALL: [Stream; 18] = [
        Stream::Heartbeat,
        Stream::SysStatus,
        Stream::ExtendedSysState,
        Stream::LocalPositionNed,
        Stream::Attitude,
        Stream::AttitudeQuaternion,
        Stream::GlobalPositionInt,
        Stream::GpsRawInt,
        Stream::Altitude,
        Stream::HomePosition,
        Stream::ObstacleDistance,
        Stream::DistanceSensor,
        Stream::EkfStatusReport,
        Stream::PositionTargetLocalNed,
        Stream::MissionCurrent,
        Stream::BatteryStatus,
        Stream::SystemTime,
        Stream::VfrHud,
    ];

    /// The MAVLink message id.
    pub fn msg_id(self) -> u32 {
        match self {
            Stream::Heartbeat => 0,
            Stream::SysStatus => 1,
            Stream::ExtendedSysState => 245,
            Stream::LocalPositionNed => 32,
            Stream::Attitude => 30,
            Stream::AttitudeQuaternion => 31,
            Stream::GlobalPositionInt => 33,
            Stream::GpsRawInt => 24,
            Stream::Altitude => 141,
            Stream::HomePosition => 242,
            Stream::ObstacleDistance => 330,
            Stream::DistanceSensor => 132,
            Stream::EkfStatusReport => 193,
            Stream::PositionTargetLocalNed => 85,
            Stream::MissionCurrent => 42,
            Stream::BatteryStatus => 147,
            Stream::SystemTime => 2,
            Stream::VfrHud => 74,
        }
    }

    pub fn from_msg_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.msg_id() == id)
    }

    /// The MAVLink message name (the key in the profile files' `[streams]` table).
    pub fn name(self) -> &'static str {
        match self {
            Stream::Heartbeat => "HEARTBEAT",
            Stream::SysStatus => "SYS_STATUS",
            Stream::ExtendedSysState => "EXTENDED_SYS_STATE",
            Stream::LocalPositionNed => "LOCAL_POSITION_NED",
            Stream::Attitude => "ATTITUDE",
            Stream::AttitudeQuaternion => "ATTITUDE_QUATERNION",
            Stream::GlobalPositionInt => "GLOBAL_POSITION_INT",
            Stream::GpsRawInt => "GPS_RAW_INT",
            Stream::Altitude => "ALTITUDE",
            Stream::HomePosition => "HOME_POSITION",
            Stream::ObstacleDistance => "OBSTACLE_DISTANCE",
            Stream::DistanceSensor => "DISTANCE_SENSOR",
            Stream::EkfStatusReport => "EKF_STATUS_REPORT",
            Stream::PositionTargetLocalNed => "POSITION_TARGET_LOCAL_NED",
            Stream::MissionCurrent => "MISSION_CURRENT",
            Stream::BatteryStatus => "BATTERY_STATUS",
            Stream::SystemTime => "SYSTEM_TIME",
            Stream::VfrHud => "VFR_HUD",
        }
    }

    pub fn from_name(name: &str) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.name() == name)
    }

    fn index(self) -> usize {
        Stream::ALL
            .iter()
            .position(|s| *s == self)
            .expect("every Stream is listed in Stream::ALL")
    }
}

/// The schedule: per stream an interval (None = off) and the next simulated time it is due.
#[derive(Debug, Clone)]
pub struct StreamTable {
    default_interval_s: [Option<f64>; Stream::ALL.len()],
    interval_s: [Option<f64>; Stream::ALL.len()],
    next_due_s: [f64; Stream::ALL.len()],
    /// Streams this profile can never send (ArduPilot: OBSTACLE_DISTANCE).
    unavailable: [bool; Stream::ALL.len()],
}

/// Why SET_MESSAGE_INTERVAL was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalError {
    /// Not a message this autopilot streams.
    NotStreamable,
}

impl StreamTable {
    /// `rates_hz`: the default rate of each stream (absent or 0 = off until requested);
    /// `unavailable`: streams this profile never sends.
    pub fn new(rates_hz: &[(Stream, f64)], unavailable: &[Stream]) -> Self {
        let mut t = StreamTable {
            default_interval_s: [None; Stream::ALL.len()],
            interval_s: [None; Stream::ALL.len()],
            next_due_s: [0.0; Stream::ALL.len()],
            unavailable: [false; Stream::ALL.len()],
        };
        for (s, hz) in rates_hz {
            if *hz > 0.0 && hz.is_finite() {
                t.default_interval_s[s.index()] = Some(1.0 / hz);
            }
        }
        for s in unavailable {
            t.unavailable[s.index()] = true;
            t.default_interval_s[s.index()] = None;
        }
        t.interval_s = t.default_interval_s;
        t
    }

    pub fn interval_s(&self, s: Stream) -> Option<f64> {
        self.interval_s[s.index()]
    }

    pub fn available(&self, s: Stream) -> bool {
        !self.unavailable[s.index()]
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` > 0 sets it, 0 restores the default, -1 disables.
    /// `now_s` (simulated) makes a newly enabled stream due at once.
    pub fn set_interval(
        &mut self,
        msg_id: u32,
        interval_us: f32,
        now_s: f64,
    ) -> Result<Stream, IntervalError> {
        let s = Stream::from_msg_id(msg_id).ok_or(IntervalError::NotStreamable)?;
        if self.unavailable[s.index()] || !interval_us.is_finite() {
            return Err(IntervalError::NotStreamable);
        }
        let i = s.index();
        self.interval_s[i] = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            self.default_interval_s[i]
        } else {
            // At most 1 kHz of simulated time.
            Some((interval_us as f64 / 1e6).max(1e-3))
        };
        self.next_due_s[i] = now_s;
        Ok(s)
    }

    /// The streams due at simulated time `now_s`, rescheduling each (no burst after a stall).
    pub fn due(&mut self, now_s: f64, out: &mut Vec<Stream>) {
        out.clear();
        for (i, s) in Stream::ALL.iter().enumerate() {
            if let Some(iv) = self.interval_s[i] {
                if now_s + 1e-9 >= self.next_due_s[i] {
                    out.push(*s);
                    let next = self.next_due_s[i] + iv;
                    self.next_due_s[i] = if next <= now_s { now_s + iv } else { next };
                }
            }
        }
    }

    /// The earliest simulated time any stream is due (INFINITY if none).
    pub fn next_due_s(&self) -> f64 {
        (0..Stream::ALL.len())
            .filter(|i| self.interval_s[*i].is_some())
            .map(|i| self.next_due_s[i])
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_50hz_stream_fires_50_times_per_simulated_second() {
        let mut t = StreamTable::new(&[(Stream::LocalPositionNed, 50.0)], &[]);
        let mut out = Vec::new();
        let mut n = 0;
        for k in 0..1000 {
            t.due(k as f64 * 0.001, &mut out);
            n += out.len();
        }
        assert_eq!(n, 50);
    }

    #[test]
    fn set_message_interval_enables_disables_and_restores() {
        // GIVEN ArduPilot-like defaults: nothing but what is asked
        let mut t = StreamTable::new(&[(Stream::Attitude, 10.0)], &[Stream::ObstacleDistance]);
        // WHEN GLOBAL_POSITION_INT is asked at 5 Hz
        assert_eq!(
            t.set_interval(33, 200_000.0, 1.0),
            Ok(Stream::GlobalPositionInt)
        );
        assert_eq!(t.interval_s(Stream::GlobalPositionInt), Some(0.2));
        // THEN -1 disables, 0 restores the default
        t.set_interval(30, -1.0, 1.0).unwrap();
        assert_eq!(t.interval_s(Stream::Attitude), None);
        t.set_interval(30, 0.0, 1.0).unwrap();
        assert_eq!(t.interval_s(Stream::Attitude), Some(0.1));
        // AND unknown or unavailable messages are refused
        assert_eq!(
            t.set_interval(9999, 1e5, 1.0),
            Err(IntervalError::NotStreamable)
        );
        assert_eq!(
            t.set_interval(330, 1e5, 1.0),
            Err(IntervalError::NotStreamable)
        );
    }

    #[test]
    fn names_and_ids_round_trip() {
        for s in Stream::ALL {
            assert_eq!(Stream::from_msg_id(s.msg_id()), Some(s));
            assert_eq!(Stream::from_name(s.name()), Some(s));
        }
    }
}
