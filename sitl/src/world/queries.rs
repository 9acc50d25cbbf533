//! Queries on a [`World`]: signed distance to the nearest obstacle, contact (the crash ground
//! truth), whether a point is inside the flight area, start sampling for the trainer, and the
//! parry3d reference shapes the analytic fast paths are tested against. Pure; randomness is an
//! argument.

use parry3d::math::{Isometry, Point, Vector};
use parry3d::shape::{Compound, SharedShape};
use rand::Rng;

use super::index::WorldIndex;
use super::map::{World, SAMPLE_START_MAX_TRIES};
use super::shapes::{wall_rect, Footprint, Obstacle, YawedRect};
use crate::contract::geometry::Vec3;

impl World {
    /// Signed distance (metres) from a point (NED) to the nearest obstacle's surface; negative
    /// inside. `f64::INFINITY` when the world has no obstacles, NaN for a non-finite point.
    ///
    /// Exact: the index is searched in growing horizontal radii; an obstacle whose footprint's
    /// bounding circle lies farther than the radius cannot be nearer than the radius.
    pub fn distance_to_obstacles(&self, p_ned: &Vec3) -> f64 {
        if self.obstacles.is_empty() {
            return f64::INFINITY;
        }
        if !(p_ned.x.is_finite() && p_ned.y.is_finite() && p_ned.z.is_finite()) {
            return f64::NAN;
        }
        self.with_index(|idx| self.nearest_distance(idx, p_ned))
    }

    /// Exact nearest distance over the index, for a finite point: candidates within growing
    /// radii until the best one lies within the radius searched.
    fn nearest_distance(&self, idx: &WorldIndex, p_ned: &Vec3) -> f64 {
        let p2 = [p_ned.x, p_ned.y];
        let mut r = idx.cell_m.max(1.0);
        loop {
            let mut best = f64::INFINITY;
            idx.any_near(p2, r, |prim| {
                let d = obstacle_distance(&self.obstacles[prim.obstacle as usize], p_ned);
                best = best.min(d);
                false
            });
            if best <= r {
                return best;
            }
            if r >= idx.farthest_from(p2) {
                // Every obstacle was a candidate: `best` is the minimum over all of them.
                return best;
            }
            r *= 4.0;
        }
    }

    /// The same distance computed by parry3d, except that it reads 0 inside an obstacle:
    /// slower than [`World::distance_to_obstacles`] and used to prove it right in tests.
    pub fn distance_to_obstacles_parry(&self, p_ned: &Vec3) -> f64 {
        use parry3d::query::PointQuery;
        match self.parry_compound() {
            Some(c) => c.distance_to_point(&Isometry::identity(), &Point::from(*p_ned), true),
            None => f64::INFINITY,
        }
    }

    /// Physical contact: does a sphere of `radius_m` at `p_ned` touch any obstacle? This is the
    /// ground truth for "did it crash" (the floor is not an obstacle). Exact, using the index:
    /// only obstacles whose footprint may lie within `radius_m` are measured. A non-finite
    /// position (diverged simulation) counts as contact.
    pub fn contact(&self, p_ned: &Vec3, radius_m: f64) -> bool {
        self.any_obstacle_within(p_ned, radius_m)
    }

    /// The same question asked of parry3d (ball vs the world's compound shape): the reference
    /// that [`World::contact`] is tested against.
    pub fn contact_parry(&self, p_ned: &Vec3, radius_m: f64) -> bool {
        let Some(c) = self.parry_compound() else {
            return false;
        };
        let ball = parry3d::shape::Ball::new(radius_m.max(0.0));
        parry3d::query::intersection_test(
            &Isometry::translation(p_ned.x, p_ned.y, p_ned.z),
            &ball,
            &Isometry::identity(),
            &c,
        )
        .unwrap_or(false)
    }

    /// Is some obstacle's surface within `r_m` of `p_ned` (distance <= r_m)? A non-finite
    /// position counts as yes: a vehicle whose state diverged has left the physical world, and
    /// a start sampler must never accept it.
    fn any_obstacle_within(&self, p_ned: &Vec3, r_m: f64) -> bool {
        if !(p_ned.x.is_finite() && p_ned.y.is_finite() && p_ned.z.is_finite()) {
            return true;
        }
        if self.obstacles.is_empty() {
            return false;
        }
        self.with_index(|idx| {
            idx.any_near([p_ned.x, p_ned.y], r_m.max(0.0), |prim| {
                obstacle_distance(&self.obstacles[prim.obstacle as usize], p_ned) <= r_m
            })
        })
    }

    /// Is `p_ned` inside the flight area (horizontally; altitude is not checked)?
    pub fn contains(&self, p_ned: &Vec3) -> bool {
        self.bounds.contains(p_ned.x, p_ned.y)
    }

    /// A random start for an episode: a uniform position in `spawn` at the world's altitude
    /// (z = -altitude_m) whose distance to every obstacle exceeds `clearance_m` (the paper's
    /// d_collision = 1.2 m), and a uniform heading `yaw_rad` in [-pi, pi). `None` when
    /// [`SAMPLE_START_MAX_TRIES`] positions all failed (the spawn region is too crowded).
    pub fn sample_start<R: Rng>(&self, rng: &mut R, clearance_m: f64) -> Option<(Vec3, f64)> {
        let s = &self.spawn;
        if !(s.north_min_m <= s.north_max_m && s.east_min_m <= s.east_max_m) {
            return None;
        }
        for _ in 0..SAMPLE_START_MAX_TRIES {
            let n = s.north_min_m + (s.north_max_m - s.north_min_m) * rng.random::<f64>();
            let e = s.east_min_m + (s.east_max_m - s.east_min_m) * rng.random::<f64>();
            let p = Vec3::new(n, e, -self.altitude_m);
            if !self.any_obstacle_within(&p, clearance_m) {
                let yaw_rad = -std::f64::consts::PI + std::f64::consts::TAU * rng.random::<f64>();
                // random::<f64>() is in [0, 1), so yaw < pi except for rounding at the top.
                let yaw_rad = if yaw_rad >= std::f64::consts::PI {
                    -std::f64::consts::PI
                } else {
                    yaw_rad
                };
                return Some((p, yaw_rad));
            }
        }
        None
    }

    /// The obstacles as one parry3d [`Compound`] (cylinders, yawed cuboids, and each wall as a
    /// cuboid plus two end cylinders), in NED. `None` for a world without obstacles. This is
    /// the reference geometry for the lidar's and the contact test's analytic fast paths.
    pub fn parry_compound(&self) -> Option<Compound> {
        let parts: Vec<(Isometry<f64>, SharedShape)> =
            self.obstacles.iter().flat_map(parry_parts).collect();
        if parts.is_empty() {
            None
        } else {
            Some(Compound::new(parts))
        }
    }
}

impl Obstacle {
    /// Signed distance (metres) from a point (NED) to this obstacle's surface; negative inside.
    pub fn distance_to(&self, p_ned: &Vec3) -> f64 {
        obstacle_distance(self, p_ned)
    }
}

/// One obstacle as parry3d shapes in NED (a cylinder, a yawed cuboid, or a wall's cuboid and
/// its two end cylinders), extruded from the floor to the obstacle's top.
pub(crate) fn parry_parts(o: &Obstacle) -> Vec<(Isometry<f64>, SharedShape)> {
    // parry's cylinder axis is its local y; a +90 degree turn about x puts it along z.
    let upright = Vector::x() * std::f64::consts::FRAC_PI_2;
    let height_m = o.height_m();
    let cuboid = |r: YawedRect| {
        (
            Isometry::new(
                Vector::new(r.centre_ne_m[0], r.centre_ne_m[1], -height_m / 2.0),
                Vector::z() * r.yaw_rad,
            ),
            SharedShape::cuboid(r.half_length_m, r.half_width_m, height_m / 2.0),
        )
    };
    match o.footprint() {
        Footprint::Circle {
            centre_ne_m: [north_m, east_m],
            radius_m,
        } => vec![(
            Isometry::new(Vector::new(north_m, east_m, -height_m / 2.0), upright),
            SharedShape::cylinder(height_m / 2.0, radius_m),
        )],
        Footprint::Rect(r) => vec![cuboid(r)],
        Footprint::Stadium {
            from,
            to,
            thickness_m,
        } => {
            let mut v = vec![cuboid(wall_rect(from, to, thickness_m).rect())];
            for end in [from, to] {
                v.push((
                    Isometry::new(Vector::new(end[0], end[1], -height_m / 2.0), upright),
                    SharedShape::cylinder(height_m / 2.0, thickness_m / 2.0),
                ));
            }
            v
        }
    }
}

/// Signed distance from a point to one obstacle (exact for these extrusions).
pub(crate) fn obstacle_distance(o: &Obstacle, p: &Vec3) -> f64 {
    let (n, e, up) = (p.x, p.y, -p.z);
    let h = o.height_m();
    let d2 = match o.footprint() {
        Footprint::Circle {
            centre_ne_m: [north_m, east_m],
            radius_m,
        } => ((n - north_m).powi(2) + (e - east_m).powi(2)).sqrt() - radius_m,
        Footprint::Rect(r) => {
            let (s, c) = r.yaw_rad.sin_cos();
            let (dn, de) = (n - r.centre_ne_m[0], e - r.centre_ne_m[1]);
            // Into the box frame: x along its length (yaw from north, clockwise).
            let x = c * dn + s * de;
            let y = -s * dn + c * de;
            box2(x, y, r.half_length_m, r.half_width_m)
        }
        Footprint::Stadium {
            from,
            to,
            thickness_m,
        } => {
            let (an, ae, bn, be) = (from[0], from[1], to[0], to[1]);
            let (vn, ve) = (bn - an, be - ae);
            let len2 = vn * vn + ve * ve;
            let t = (((n - an) * vn + (e - ae) * ve) / len2).clamp(0.0, 1.0);
            let (qn, qe) = (an + t * vn, ae + t * ve);
            ((n - qn).powi(2) + (e - qe).powi(2)).sqrt() - thickness_m / 2.0
        }
    };
    // Vertical extent [0, h].
    let dz = if up > h {
        up - h
    } else if up < 0.0 {
        -up
    } else {
        0.0
    };
    if d2 <= 0.0 {
        if dz > 0.0 {
            dz
        } else {
            d2.max(-(h - up).min(up))
        }
    } else {
        (d2 * d2 + dz * dz).sqrt()
    }
}

/// Signed distance to an axis-aligned rectangle centred at the origin.
fn box2(x: f64, y: f64, hx: f64, hy: f64) -> f64 {
    let qx = x.abs() - hx;
    let qy = y.abs() - hy;
    let outside = (qx.max(0.0).powi(2) + qy.max(0.0).powi(2)).sqrt();
    outside + qx.max(qy).min(0.0)
}
