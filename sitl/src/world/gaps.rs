//! The free gaps between obstacles: what a world's "narrowest gap" claim is checked against.
//!
//! A suite world states the narrowest gap it was laid out with (`min_gap_m`), and the issue's
//! targets apply only to worlds whose gaps are at least 4 m. A stated number can be wrong (a
//! plan that measured gaps between obstacles but not between an obstacle and a wall), and a
//! gap between 2 x the collision distance and the stated one is a slot a vehicle can enter but
//! perhaps not turn in: so the gaps are measured here, on the shapes the lidar sees.
//!
//! A gap is a pair of obstacles and the shortest segment between their surfaces, when no third
//! obstacle stands on that segment (otherwise the pair is not neighbours across it: something
//! stands between them). A corner pocket counts: a box 1 m off one wall whose end lies 3.7 m
//! from the other wall leaves a 3.7 m gap, open on one side, that a vehicle flying along the
//! wall must turn around in.

use parry3d::math::{Isometry, Point};
use parry3d::query::{closest_points, distance, ClosestPoints};
use parry3d::shape::{Segment, SharedShape};

use super::map::World;
use super::queries::parry_parts;
use super::shapes::Footprint;

/// One free gap between two obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// The two obstacles' indices in [`World::obstacles`], lower first.
    pub between: [usize; 2],
    /// The free width, metres (surface to surface, horizontal).
    pub width_m: f64,
    /// The middle of the gap, local NED metres.
    pub mid_ne_m: [f64; 2],
}

impl World {
    /// Every free gap narrower than `below_m`, narrowest first. Obstacles that touch or overlap
    /// (a wall's corner, a box against a wall) have no gap between them.
    pub fn gaps_below(&self, below_m: f64) -> Vec<Gap> {
        let circles: Vec<([f64; 2], f64)> = self
            .obstacles
            .iter()
            .map(|o| bounding_circle(&o.footprint()))
            .collect();
        let parts: Vec<_> = self.obstacles.iter().map(parry_parts).collect();
        let mut out = Vec::new();
        for i in 0..self.obstacles.len() {
            for j in i + 1..self.obstacles.len() {
                let ((ci, ri), (cj, rj)) = (circles[i], circles[j]);
                let centres_m = (ci[0] - cj[0]).hypot(ci[1] - cj[1]);
                if centres_m - ri - rj >= below_m {
                    continue;
                }
                let Some((a, b)) = nearest_points(&parts[i], &parts[j], below_m) else {
                    continue;
                };
                let width_m = (a[0] - b[0]).hypot(a[1] - b[1]);
                if width_m <= 1e-6 || width_m >= below_m {
                    continue;
                }
                let mid_ne_m = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
                if crossed(&parts, &circles, [i, j], (a, b), (mid_ne_m, width_m / 2.0)) {
                    continue;
                }
                out.push(Gap {
                    between: [i, j],
                    width_m,
                    mid_ne_m,
                });
            }
        }
        out.sort_by(|x, y| x.width_m.total_cmp(&y.width_m));
        out
    }
}

/// Does an obstacle other than `skip`'s stand on the segment `(a, b)` (north, east), whose
/// middle and half-length are `(mid, half_m)`?
fn crossed(
    parts: &[Vec<(Isometry<f64>, SharedShape)>],
    circles: &[([f64; 2], f64)],
    skip: [usize; 2],
    (a, b): ([f64; 2], [f64; 2]),
    (mid, half_m): ([f64; 2], f64),
) -> bool {
    // Just above the floor, where every obstacle stands.
    let seg = Segment::new(Point::new(a[0], a[1], -0.01), Point::new(b[0], b[1], -0.01));
    (0..parts.len()).filter(|k| !skip.contains(k)).any(|k| {
        let (c, r) = circles[k];
        (c[0] - mid[0]).hypot(c[1] - mid[1]) <= r + half_m
            && parts[k].iter().any(|(iso, s)| {
                distance(&Isometry::identity(), &seg, iso, s.as_ref()).is_ok_and(|d| d <= 1e-9)
            })
    })
}

/// The nearest pair of surface points (north, east) of two obstacles' parts, if they lie
/// within `max_m` of each other and do not touch.
fn nearest_points(
    a: &[(Isometry<f64>, SharedShape)],
    b: &[(Isometry<f64>, SharedShape)],
    max_m: f64,
) -> Option<([f64; 2], [f64; 2])> {
    let mut best: Option<(f64, [f64; 2], [f64; 2])> = None;
    for (ia, sa) in a {
        for (ib, sb) in b {
            match closest_points(ia, sa.as_ref(), ib, sb.as_ref(), max_m) {
                Ok(ClosestPoints::WithinMargin(p, q)) => {
                    let d = (p - q).xy().norm();
                    if best.is_none_or(|(bd, _, _)| d < bd) {
                        best = Some((d, [p.x, p.y], [q.x, q.y]));
                    }
                }
                Ok(ClosestPoints::Intersecting) => return None,
                // Disjoint (farther than `max_m`), or a pair parry cannot measure: no gap.
                Ok(ClosestPoints::Disjoint) | Err(_) => {}
            }
        }
    }
    best.map(|(_, p, q)| (p, q))
}

/// A circle holding the footprint: its centre (north, east) and radius, metres.
fn bounding_circle(f: &Footprint) -> ([f64; 2], f64) {
    match *f {
        Footprint::Circle {
            centre_ne_m,
            radius_m,
        } => (centre_ne_m, radius_m),
        Footprint::Rect(r) => (r.centre_ne_m, r.half_length_m.hypot(r.half_width_m)),
        Footprint::Stadium {
            from,
            to,
            thickness_m,
        } => {
            let half_m = (from[0] - to[0]).hypot(from[1] - to[1]) / 2.0;
            (
                [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0],
                half_m + thickness_m / 2.0,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Obstacle, Rect};

    fn world(obstacles: Vec<Obstacle>) -> World {
        let bounds = Rect {
            north_min_m: -20.0,
            north_max_m: 20.0,
            east_min_m: -20.0,
            east_max_m: 20.0,
        };
        World::new("gaps", 2.0, bounds, bounds, obstacles)
    }

    #[test]
    fn two_posts_have_the_gap_between_their_surfaces() {
        let w = world(vec![
            Obstacle::Cylinder {
                north_m: 0.0,
                east_m: 0.0,
                radius_m: 0.5,
                height_m: 4.0,
            },
            Obstacle::Cylinder {
                north_m: 0.0,
                east_m: 4.0,
                radius_m: 0.5,
                height_m: 4.0,
            },
        ]);
        let g = w.gaps_below(10.0);
        assert_eq!(g.len(), 1);
        assert!((g[0].width_m - 3.0).abs() < 1e-6, "{g:?}");
        assert!((g[0].mid_ne_m[1] - 2.0).abs() < 1e-6);
        assert!(w.gaps_below(3.0).is_empty(), "a 3 m gap is not below 3 m");
    }

    #[test]
    fn a_box_end_and_a_wall_make_a_gap_and_a_post_between_hides_the_pair() {
        let wall = Obstacle::Wall {
            from: [5.0, -10.0],
            to: [5.0, 10.0],
            thickness_m: 0.2,
            height_m: 4.0,
        };
        let car = Obstacle::Box {
            north_m: 0.0,
            east_m: 0.0,
            half_length_m: 1.8,
            half_width_m: 0.9,
            yaw_deg: 0.0,
            height_m: 4.0,
        };
        // The box's north end at 1.8, the wall's south face at 4.9: a 3.1 m slot.
        let g = world(vec![wall.clone(), car.clone()]).gaps_below(10.0);
        assert_eq!(g.len(), 1, "{g:?}");
        assert!((g[0].width_m - 3.1).abs() < 1e-6, "{g:?}");
        // A post in the slot's middle: the box and the wall are no longer neighbours there.
        let post = Obstacle::Cylinder {
            north_m: 3.35,
            east_m: 0.0,
            radius_m: 0.3,
            height_m: 4.0,
        };
        let g = world(vec![wall, car, post]).gaps_below(10.0);
        assert!(g.iter().all(|x| x.between != [0, 1]), "{g:?}");
        assert_eq!(g.len(), 2, "post-wall and box-post: {g:?}");
    }

    #[test]
    fn a_corner_pocket_is_a_gap() {
        // A box 1 m off the north wall whose east end lies 3.7 m from the east wall: the pocket
        // between that end and the east wall is open to the south, and the north wall beside
        // the segment does not stand on it.
        let north = Obstacle::Wall {
            from: [10.1, -10.0],
            to: [10.1, 10.1],
            thickness_m: 0.2,
            height_m: 4.0,
        };
        let east = Obstacle::Wall {
            from: [10.1, 10.1],
            to: [-10.0, 10.1],
            thickness_m: 0.2,
            height_m: 4.0,
        };
        let desk = Obstacle::Box {
            north_m: 8.6,
            east_m: 5.5,
            half_length_m: 0.4,
            half_width_m: 0.8,
            yaw_deg: 0.0,
            height_m: 4.0,
        };
        let g = world(vec![north, east, desk]).gaps_below(5.0);
        let pocket: Vec<_> = g.iter().filter(|x| x.between == [1, 2]).collect();
        assert_eq!(pocket.len(), 1, "{g:?}");
        assert!((pocket[0].width_m - 3.7).abs() < 1e-6, "{g:?}");
        assert!(
            g.iter()
                .any(|x| x.between == [0, 2] && (x.width_m - 1.0).abs() < 1e-6),
            "the 1 m slot: {g:?}"
        );
    }

    #[test]
    fn touching_obstacles_have_no_gap() {
        let w = world(vec![
            Obstacle::Wall {
                from: [0.0, 0.0],
                to: [10.0, 0.0],
                thickness_m: 0.2,
                height_m: 4.0,
            },
            Obstacle::Wall {
                from: [10.0, 0.0],
                to: [10.0, 10.0],
                thickness_m: 0.2,
                height_m: 4.0,
            },
        ]);
        assert!(w.gaps_below(10.0).is_empty());
    }
}
