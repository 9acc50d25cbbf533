//! What the vehicle would deliver, for training and evaluation: the simulator's true scan
//! encoded with the SITL's own encoder and decoded by the companion's [`ScanAssembler`] (the
//! wire path without the socket), so a table sees in training exactly what it sees in flight.
//! Offline only: flight reads the real link.

use qavoid_sitl::autopilot::codec;
use qavoid_sitl::contract::scan::Scan;

use crate::design::sensor::SensorLayout;
use crate::link::lidar::ScanAssembler;

/// Turns true (simulator) scans into delivered ones; keeps its buffers between calls.
#[derive(Debug, Clone)]
pub struct SensorView {
    layout: SensorLayout,
    assembler: ScanAssembler,
    out: Scan,
}

impl SensorView {
    pub fn new(layout: SensorLayout) -> Self {
        Self {
            layout,
            assembler: ScanAssembler::new(),
            out: Scan::default(),
        }
    }

    pub fn layout(&self) -> SensorLayout {
        self.layout
    }

    /// `truth` as the vehicle would send it and the companion would read it.
    pub fn deliver<'a>(&'a mut self, truth: &'a Scan) -> &'a Scan {
        // Each call is a fresh scan at "time 0" of a fresh assembler clock: no ageing.
        match self.layout {
            SensorLayout::Beams360 => return truth,
            SensorLayout::ObstacleDistance72 => {
                self.assembler = ScanAssembler::new();
                let m = codec::obstacle_distance(truth, 1);
                // The SITL's message is always valid: a refusal would leave the scan empty,
                // which perception reads as "nothing seen" (and eq. 12 still judges the truth).
                let _ = self.assembler.add_obstacle_distance(&m, 0.0, 0.0);
            }
            SensorLayout::DistanceSensor8 => {
                self.assembler = ScanAssembler::new();
                for m in codec::distance_sensors(truth, 1) {
                    let _ = self.assembler.add_distance_sensor(&m, 0.0);
                }
            }
        }
        self.assembler.scan(0.0, &mut self.out);
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::perception::tests::sim_scan as truth;

    #[test]
    fn obstacle_distance_gives_72_sector_centres_in_cm_left_positive() {
        let mut v = SensorView::new(SensorLayout::ObstacleDistance72);
        let t = truth(&[(12.0, 2.345)]);
        let s = v.deliver(&t);
        assert_eq!(s.beams.len(), 72);
        // 12° left lies in the sector centred on +12.5° (cw [345, 350))
        let b = s.beams.iter().find(|b| b.range_m.is_some()).unwrap();
        assert_eq!(b.angle_deg, 12.5);
        assert_eq!(b.range_m, Some(2.35));
        assert_eq!(s.beams.iter().filter(|b| b.range_m.is_some()).count(), 1);
        assert_eq!(
            SensorLayout::of_beam_count(s.beams.len()),
            Some(SensorLayout::ObstacleDistance72)
        );
    }

    #[test]
    fn distance_sensors_give_8_beams_the_nearest_of_each_45_degree_sector() {
        let mut v = SensorView::new(SensorLayout::DistanceSensor8);
        // 100° left and 80° left are both in the left sector (centre +90°): nearest wins
        let t = truth(&[(100.0, 3.0), (80.0, 2.0), (-170.0, 5.0)]);
        let s = v.deliver(&t);
        assert_eq!(s.beams.len(), 8);
        let at = |g: f64| s.beams.iter().find(|b| b.angle_deg == g).unwrap().range_m;
        assert_eq!(at(90.0), Some(2.0));
        assert_eq!(at(180.0), Some(5.0));
        assert_eq!(at(0.0), None);
    }

    #[test]
    fn beams360_is_the_truth() {
        let t = truth(&[(3.0, 1.0)]);
        let mut v = SensorView::new(SensorLayout::Beams360);
        assert_eq!(v.deliver(&t), &t);
    }
}
