//! What the vehicle would deliver, for training and evaluation: the simulator's true scan
//! encoded with the SITL's own encoder and decoded by the companion's [`ScanAssembler`] (the
//! wire path without the socket), so a table sees in training exactly what it sees in flight.
//! Offline only: flight reads the real link.

use qavoid_sitl::autopilot::codec;
use qavoid_sitl::contract::scan::Scan;

use crate::flight::ground::{GroundFilter, Tilt};
use crate::flight::link::lidar::ScanAssembler;
use crate::flight::sense::sensor::SensorLayout;

/// Turns true (simulator) scans into delivered ones; keeps its buffers between calls.
#[derive(Debug, Clone)]
pub struct SensorView {
    layout: SensorLayout,
    assembler: ScanAssembler,
    out: Scan,
    /// Flight's ground rule, applied by [`Self::deliver_tilted`] (`None`: keep every return).
    ground: Option<GroundFilter>,
    /// Returns [`Self::ground`] left out since the start.
    pub ground_dropped: u64,
}

impl SensorView {
    pub fn new(layout: SensorLayout) -> Self {
        Self {
            layout,
            assembler: ScanAssembler::new(),
            out: Scan::default(),
            ground: None,
            ground_dropped: 0,
        }
    }

    /// The same view with flight's ground rule (`qavoid fly --ground-clearance-m`).
    pub fn with_ground(mut self, ground: Option<GroundFilter>) -> Self {
        self.ground = ground;
        self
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

    /// [`Self::deliver`], then the ground rule for the vehicle's `tilt`, as flight applies it
    /// to the assembled scan (`link::telemetry`).
    pub fn deliver_tilted<'a>(&'a mut self, truth: &'a Scan, tilt: &Tilt) -> &'a Scan {
        let Some(g) = self.ground else {
            return self.deliver(truth);
        };
        if self.layout == SensorLayout::Beams360 {
            self.out.clone_from(truth);
        } else {
            self.deliver(truth);
        }
        self.ground_dropped += g.apply(&mut self.out, tilt) as u64;
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::flight::sense::perception::tests::sim_scan as truth;
    use crate::flight::sense::sensor::reduce;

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
    fn with_the_ground_rule_a_floor_return_of_the_pitched_fan_is_left_out_in_every_layout() {
        // GIVEN 2 m up, pitched 20° nose down: 5.85 m ahead is the floor, 3 m ahead a post
        let tilt = crate::flight::ground::Tilt {
            roll_rad: 0.0,
            pitch_rad: (-20f64).to_radians(),
            height_m: 2.0,
        };
        let t = truth(&[(0.0, 5.85), (90.0, 3.0)]);
        let rule = Some(GroundFilter { clearance_m: 0.5 });
        for layout in [
            SensorLayout::Beams360,
            SensorLayout::ObstacleDistance72,
            SensorLayout::DistanceSensor8,
        ] {
            // WHEN the view delivers it with and without the rule
            let mut v = SensorView::new(layout).with_ground(rule);
            let s = v.deliver_tilted(&t, &tilt).clone();
            let plain = SensorView::new(layout).deliver(&t).clone();
            // THEN the floor return is an unknown beam (one fewer), the post is still seen
            let returns = |s: &Scan| s.beams.iter().filter(|b| b.range_m.is_some()).count();
            assert_eq!(s.beams.len() + 1, plain.beams.len(), "{layout:?}");
            assert_eq!((returns(&s), returns(&plain)), (1, 2), "{layout:?}");
            assert_eq!(v.ground_dropped, 1);
            // AND without the rule deliver_tilted is deliver
            let mut off = SensorView::new(layout);
            assert_eq!(off.deliver_tilted(&t, &tilt), &plain);
        }
    }

    #[test]
    fn beams360_is_the_truth() {
        let t = truth(&[(3.0, 1.0)]);
        let mut v = SensorView::new(SensorLayout::Beams360);
        assert_eq!(v.deliver(&t), &t);
    }

    /// Seeded truth scans: a few returns at whole degrees, away from the 8 sectors' borders
    /// (22.5° + 45k) by more than one 5° sector, where 72 sectors cannot be split exactly.
    fn truths() -> Vec<Scan> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        (0..200)
            .map(|_| {
                let returns: Vec<(f64, f64)> = (0..rng.random_range(0..12))
                    .map(|_| {
                        (
                            rng.random_range(-179..=180) as f64,
                            rng.random_range(0.3..7.9),
                        )
                    })
                    .filter(|(g, _)| {
                        let cw = (-g).rem_euclid(360.0);
                        let off = (cw - 22.5).rem_euclid(45.0);
                        off > 5.0 && off < 40.0
                    })
                    .collect();
                truth(&returns)
            })
            .collect()
    }

    #[test]
    fn each_delivered_layout_is_recognised_from_where_its_beams_point() {
        for t in truths() {
            for l in [
                SensorLayout::Beams360,
                SensorLayout::ObstacleDistance72,
                SensorLayout::DistanceSensor8,
            ] {
                let s = SensorView::new(l).deliver(&t).clone();
                assert_eq!(SensorLayout::of_scan(&s), Some(l));
                // a partial scan (sectors not yet heard) is still its layout
                let part = Scan {
                    beams: s.beams.iter().step_by(3).copied().collect(),
                    ..s.clone()
                };
                if l != SensorLayout::Beams360 {
                    assert_eq!(SensorLayout::of_scan(&part), Some(l));
                }
            }
        }
        assert_eq!(SensorLayout::of_scan(&Scan::default()), None);
    }

    #[test]
    fn a_finer_scan_reduced_to_the_tables_sectors_is_what_the_vehicle_would_send() {
        let mut out = Scan::default();
        for t in truths() {
            // 72 OBSTACLE_DISTANCE sectors -> 8: ArduPilot's proximity sectors of the same scene
            let s72 = SensorView::new(SensorLayout::ObstacleDistance72)
                .deliver(&t)
                .clone();
            let s8 = SensorView::new(SensorLayout::DistanceSensor8)
                .deliver(&t)
                .clone();
            reduce(&s72, SensorLayout::DistanceSensor8, &mut out);
            assert_eq!(out, s8);
            // 360 beams -> 72 sectors: the SITL's OBSTACLE_DISTANCE (to its cm)
            reduce(&t, SensorLayout::ObstacleDistance72, &mut out);
            assert_eq!(out.beams.len(), 72);
            for (a, b) in out.beams.iter().zip(&s72.beams) {
                assert_eq!(a.angle_deg, b.angle_deg);
                match (a.range_m, b.range_m) {
                    (Some(x), Some(y)) => assert!((x - y).abs() <= 0.005 + 1e-9, "{x} {y}"),
                    (x, y) => assert_eq!(x, y),
                }
            }
        }
    }

    #[test]
    fn a_table_reads_its_own_layout_or_a_finer_one_never_a_coarser_one() {
        use crate::flight::sense::sensor::ScanFit::*;
        use SensorLayout::*;
        let fit = |a: SensorLayout, b| a.fit(b);
        assert_eq!(fit(Beams360, Beams360), AsIs);
        assert_eq!(fit(Beams360, ObstacleDistance72), AsIs);
        assert_eq!(fit(Beams360, DistanceSensor8), Refuse);
        assert_eq!(fit(ObstacleDistance72, Beams360), Reduce);
        assert_eq!(fit(ObstacleDistance72, DistanceSensor8), Refuse);
        assert_eq!(fit(DistanceSensor8, ObstacleDistance72), Reduce);
        assert_eq!(fit(DistanceSensor8, Beams360), Reduce);
    }
}
