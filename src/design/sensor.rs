//! Designable sensor (issue 11): the lidar as the vehicle delivers it. A table records the
//! layout it was trained on, and flight checks the vehicle sends that layout. (Training and
//! evaluation see the scan exactly as flight does through
//! [`SensorView`](crate::design::view::SensorView).)
//!
//! - `beams360`: the simulator's 1° beams as they are (no vehicle sends this);
//! - `obstacle_distance72`: PX4-style OBSTACLE_DISTANCE, 72 sectors of 5°, cm;
//! - `distance_sensor8`: ArduPilot-style proximity, 8 DISTANCE_SENSOR sectors of 45°, cm.

use qavoid_sitl::contract::wire::OBSTACLE_DISTANCE_SECTORS;

/// A lidar layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorLayout {
    Beams360,
    ObstacleDistance72,
    DistanceSensor8,
}

impl SensorLayout {
    /// Beams in a delivered full scan.
    pub fn beams(self) -> usize {
        match self {
            SensorLayout::Beams360 => 360,
            SensorLayout::ObstacleDistance72 => OBSTACLE_DISTANCE_SECTORS,
            SensorLayout::DistanceSensor8 => 8,
        }
    }

    /// What a flight scan's beam count says the vehicle sends (`None`: none of these layouts:
    /// a partial scan, or another sensor).
    pub fn of_beam_count(n: usize) -> Option<SensorLayout> {
        [
            SensorLayout::Beams360,
            SensorLayout::ObstacleDistance72,
            SensorLayout::DistanceSensor8,
        ]
        .into_iter()
        .find(|l| l.beams() == n)
    }

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SensorLayout::Beams360 => "beams360",
            SensorLayout::ObstacleDistance72 => "obstacle_distance72",
            SensorLayout::DistanceSensor8 => "distance_sensor8",
        }
    }
}
