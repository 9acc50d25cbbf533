//! Ground returns: a planar lidar bolted to the frame tilts with the vehicle, and a beam
//! pitched down while the vehicle brakes or turns returns from the floor 6-12 m away (2 m up,
//! 10-20° of tilt). Nothing real stands there; a map that remembers it closes gaps, and a
//! state that reads it sees an obstacle that is not in the way.
//!
//! The rule is ArduPilot's `PRX_IGN_GND` (libraries/AP_Proximity/AP_Proximity_Utils.cpp,
//! `check_obstacle_near_ground`): rotate the return by the vehicle's roll and pitch; if its
//! point lies within a clearance of the ground, ignore it. ArduPilot measures the height with
//! a downward rangefinder; qavoid takes it from the local position (the height above where the
//! local frame starts: flat ground, as in the simulator's worlds). An ignored return becomes an
//! unknown beam (left out of the scan, as `UINT16_MAX` is), not "nothing in range": the beam
//! says nothing about what lies beyond it. Two departures from ArduPilot, both to keep real
//! returns: only a beam pointing down can meet the ground (ArduPilot also ignores returns up
//! to 0.5 m above the vehicle), and below the clearance the rule is off (ArduPilot then
//! ignores every return, its documented caveat; a vehicle taking off or landing keeps what it
//! sees).
//!
//! One implementation for flight (`link::telemetry`, on the assembled scan, with the tilt the
//! newest lidar message arrived with), replay (the same telemetry) and evaluation in physics
//! (`design::view`, with the simulator's estimate).
//! Pure: no clock, no I/O.

use qavoid_sitl::contract::scan::Scan;

/// The vehicle's tilt and height when the scan was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilt {
    /// Roll, radians, right wing down positive (ATTITUDE's).
    pub roll_rad: f64,
    /// Pitch, radians, nose up positive (ATTITUDE's).
    pub pitch_rad: f64,
    /// Height of the sensor above the ground, metres (up positive).
    pub height_m: f64,
}

/// The ground rule: returns whose point lies within `clearance_m` of the ground are dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundFilter {
    pub clearance_m: f64,
}

impl GroundFilter {
    /// qavoid's default, metres: ArduPilot's `PRX_ALT_MIN` is 1 m for real ground under a
    /// rangefinder; over the simulator's flat floor a floor return's point lies within a few
    /// centimetres of it (range noise) plus the attitude's age (a 30°/s pitch rate for 50 ms
    /// is 0.26 m at 10 m), and the paper flies at 2 m, where 1 m would drop every return
    /// below the bottom half of what is ahead.
    pub const DEFAULT_CLEARANCE_M: f64 = 0.5;

    /// The default rule for a flight at `altitude_m`: none below the clearance (the rule would
    /// be off the whole flight).
    pub fn default_at(altitude_m: f64) -> Option<Self> {
        (altitude_m > Self::DEFAULT_CLEARANCE_M).then(Self::default)
    }

    /// The rule a `flag` asks for: `clearance_m` 0 is off; else it must be finite, positive
    /// and, when the flight's altitude is known, below it (at or above it the rule would be
    /// off the whole flight: refused, so nobody believes it on).
    pub fn from_flag(
        flag: &str,
        clearance_m: f64,
        altitude_m: Option<f64>,
    ) -> Result<Option<Self>, String> {
        if clearance_m == 0.0 {
            return Ok(None);
        }
        let below = altitude_m.is_none_or(|a| clearance_m < a);
        if !(clearance_m.is_finite() && clearance_m > 0.0 && below) {
            let range = match altitude_m {
                Some(a) => format!("in (0, {a}) m, below the flight's altitude (--altitude)"),
                None => "a positive number of metres".to_string(),
            };
            return Err(format!(
                "{flag} {clearance_m}: must be 0 (keep every return) or {range}"
            ));
        }
        Ok(Some(Self { clearance_m }))
    }

    /// How far below the sensor a return at `range_m` along the left-positive body angle
    /// `angle_deg` lies, metres (NED down; negative: above).
    pub fn drop_m(tilt: &Tilt, angle_deg: f64, range_m: f64) -> f64 {
        DownRow::of(tilt).drop_m(angle_deg, range_m)
    }

    /// Leaves out the returns of `scan` that point down and whose point lies within the
    /// clearance of the ground; how many it left out. A tilt that is not finite (no ATTITUDE
    /// yet) or a sensor below the clearance leaves all in.
    pub fn apply(&self, scan: &mut Scan, tilt: &Tilt) -> usize {
        if ![tilt.roll_rad, tilt.pitch_rad, tilt.height_m]
            .iter()
            .all(|v| v.is_finite())
            || tilt.height_m < self.clearance_m
        {
            return 0;
        }
        let row = DownRow::of(tilt);
        let before = scan.beams.len();
        scan.beams.retain(|b| match b.range_m {
            Some(r) => {
                let drop_m = row.drop_m(b.angle_deg, r);
                drop_m <= 0.0 || tilt.height_m - drop_m >= self.clearance_m
            }
            None => true,
        });
        before - scan.beams.len()
    }
}

impl Default for GroundFilter {
    fn default() -> Self {
        Self {
            clearance_m: Self::DEFAULT_CLEARANCE_M,
        }
    }
}

/// The z row of R = Rz(yaw) Ry(pitch) Rx(roll) (body FRD -> NED) for a beam in the body x-y
/// plane, taken once per scan: (-sin pitch, sin roll cos pitch).
struct DownRow {
    x: f64,
    y: f64,
}

impl DownRow {
    fn of(tilt: &Tilt) -> Self {
        let (sp, cp) = tilt.pitch_rad.sin_cos();
        Self {
            x: -sp,
            y: tilt.roll_rad.sin() * cp,
        }
    }

    /// [`GroundFilter::drop_m`] for this tilt.
    fn drop_m(&self, angle_deg: f64, range_m: f64) -> f64 {
        // Body FRD direction of a level beam: x forward, y right (left-positive angle).
        let (sa, ca) = angle_deg.to_radians().sin_cos();
        range_m * (self.x * ca - self.y * sa)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    fn scan(beams: &[(f64, Option<f64>)]) -> Scan {
        Scan {
            beams: beams
                .iter()
                .map(|&(angle_deg, range_m)| Beam { angle_deg, range_m })
                .collect(),
            max_range_m: 40.0,
        }
    }

    const F: GroundFilter = GroundFilter { clearance_m: 1.0 };

    #[test]
    fn a_nose_down_beam_reaching_the_floor_is_left_out_and_the_rest_stay() {
        // GIVEN 2 m up, pitched 15° nose down: the forward beam meets the floor at 7.7 m
        let tilt = Tilt {
            roll_rad: 0.0,
            pitch_rad: (-15f64).to_radians(),
            height_m: 2.0,
        };
        let floor_m = 2.0 / 15f64.to_radians().sin();
        let mut s = scan(&[
            (0.0, Some(floor_m)), // the floor, ahead
            (0.0, Some(3.0)),     // a post 3 m ahead: its point 1.22 m up
            (180.0, Some(7.7)),   // behind: the beam points up
            (90.0, Some(7.7)),    // left: level under pitch alone
            (0.0, None),          // nothing in range stays "nothing in range"
        ]);
        // WHEN the rule runs
        let dropped = F.apply(&mut s, &tilt);
        // THEN only the floor return is gone
        assert_eq!(dropped, 1);
        let left: Vec<_> = s.beams.iter().map(|b| (b.angle_deg, b.range_m)).collect();
        assert_eq!(
            left,
            vec![
                (0.0, Some(3.0)),
                (180.0, Some(7.7)),
                (90.0, Some(7.7)),
                (0.0, None)
            ]
        );
    }

    #[test]
    fn roll_tilts_the_side_beams_the_way_attitude_says() {
        // Right wing down 20°, 2 m up: the right beam (-90°, left-positive) meets the floor at
        // 5.8 m, the left one points up.
        let tilt = Tilt {
            roll_rad: 20f64.to_radians(),
            pitch_rad: 0.0,
            height_m: 2.0,
        };
        let down_right = GroundFilter::drop_m(&tilt, -90.0, 5.8);
        assert!((down_right - 5.8 * 20f64.to_radians().sin()).abs() < 1e-9);
        assert!(GroundFilter::drop_m(&tilt, 90.0, 5.8) < 0.0);
        let mut s = scan(&[(-90.0, Some(5.8)), (90.0, Some(5.8))]);
        assert_eq!(F.apply(&mut s, &tilt), 1);
        assert_eq!(s.beams[0].angle_deg, 90.0);
    }

    #[test]
    fn the_flag_is_off_at_zero_and_refuses_what_cannot_work() {
        assert_eq!(GroundFilter::from_flag("--g", 0.0, Some(2.0)), Ok(None));
        assert_eq!(
            GroundFilter::from_flag("--g", 0.5, Some(2.0)),
            Ok(Some(GroundFilter { clearance_m: 0.5 }))
        );
        for (c, alt) in [(2.0, Some(2.0)), (-1.0, None), (f64::NAN, None)] {
            let e = GroundFilter::from_flag("--g", c, alt).unwrap_err();
            assert!(e.starts_with("--g ") && e.contains("must be 0"), "{e}");
        }
        assert!(GroundFilter::from_flag("--g", 3.0, Some(2.0))
            .unwrap_err()
            .contains("--altitude"));
    }

    #[test]
    fn level_flight_or_no_attitude_drops_nothing() {
        let mut s = scan(&[(0.0, Some(30.0)), (45.0, Some(0.3))]);
        let level = Tilt {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            height_m: 2.0,
        };
        assert_eq!(F.apply(&mut s, &level), 0);
        let unknown = Tilt {
            pitch_rad: f64::NAN,
            ..level
        };
        assert_eq!(F.apply(&mut s, &unknown), 0);
        // Below the clearance (taking off, landing) the rule is off, even pitched down.
        let low = Tilt {
            height_m: 0.9,
            pitch_rad: (-20f64).to_radians(),
            ..level
        };
        assert_eq!(F.apply(&mut s, &low), 0);
        assert_eq!(s.beams.len(), 2);
    }
}
