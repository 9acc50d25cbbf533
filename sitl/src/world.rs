//! The static obstacle world: a bounded flight area, a spawn region, a flight altitude and
//! obstacles that are vertical extrusions standing on the floor (cylinders, yawed boxes, walls).
//!
//! Coordinates are local NED: `north_m`, `east_m`; heights are metres above the floor (z = 0).

use std::path::Path;

use crate::config::{Check, ConfigError};
use crate::math::Vec3;

/// A rectangle in the horizontal plane, metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rect {
    pub north_min_m: f64,
    pub north_max_m: f64,
    pub east_min_m: f64,
    pub east_max_m: f64,
}

impl Rect {
    pub fn contains(&self, north_m: f64, east_m: f64) -> bool {
        north_m >= self.north_min_m
            && north_m <= self.north_max_m
            && east_m >= self.east_min_m
            && east_m <= self.east_max_m
    }
}

/// One obstacle. All stand on the floor and rise to `height_m`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    /// A vertical cylinder (a tree, a pole).
    Cylinder {
        north_m: f64,
        east_m: f64,
        radius_m: f64,
        height_m: f64,
    },
    /// A box, yawed about the vertical (yaw in degrees, NED: clockwise from north).
    Box {
        north_m: f64,
        east_m: f64,
        half_length_m: f64,
        half_width_m: f64,
        #[serde(default)]
        yaw_deg: f64,
        height_m: f64,
    },
    /// A wall: a thick segment from `from` to `to` (each `[north_m, east_m]`).
    Wall {
        from: [f64; 2],
        to: [f64; 2],
        thickness_m: f64,
        height_m: f64,
    },
}

/// The world file (`configs/worlds/*.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// A short name, recorded in Q-table files and logs.
    pub name: String,
    /// The scenario's flight altitude, metres above the floor.
    pub altitude_m: f64,
    /// The flight area.
    pub bounds: Rect,
    /// Where episodes start.
    pub spawn: Rect,
    /// The obstacles (boundary walls included, if the world has them).
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

impl World {
    /// Loads and validates a world file.
    pub fn load(path: &Path) -> Result<World, ConfigError> {
        let w: World = crate::config::load_toml(path)?;
        w.validate(path)?;
        Ok(w)
    }

    /// The world as TOML text (round-trips through [`World::load`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a World always serialises: plain numbers and strings")
    }

    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range("altitude_m", self.altitude_m, 0.1, 1000.0)?;
        for (name, r) in [("bounds", &self.bounds), ("spawn", &self.spawn)] {
            c.require(
                r.north_min_m.is_finite()
                    && r.north_max_m.is_finite()
                    && r.north_min_m < r.north_max_m,
                &format!("{name}.north_min_m"),
                r.north_min_m,
                "must be finite and < north_max_m",
            )?;
            c.require(
                r.east_min_m.is_finite() && r.east_max_m.is_finite() && r.east_min_m < r.east_max_m,
                &format!("{name}.east_min_m"),
                r.east_min_m,
                "must be finite and < east_max_m",
            )?;
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let f = |s: &str| format!("obstacles[{i}].{s}");
            match o {
                Obstacle::Cylinder {
                    north_m,
                    east_m,
                    radius_m,
                    height_m,
                } => {
                    c.range(&f("north_m"), *north_m, -1e5, 1e5)?;
                    c.range(&f("east_m"), *east_m, -1e5, 1e5)?;
                    c.positive(&f("radius_m"), *radius_m)?;
                    c.positive(&f("height_m"), *height_m)?;
                }
                Obstacle::Box {
                    north_m,
                    east_m,
                    half_length_m,
                    half_width_m,
                    yaw_deg,
                    height_m,
                } => {
                    c.range(&f("north_m"), *north_m, -1e5, 1e5)?;
                    c.range(&f("east_m"), *east_m, -1e5, 1e5)?;
                    c.positive(&f("half_length_m"), *half_length_m)?;
                    c.positive(&f("half_width_m"), *half_width_m)?;
                    c.range(&f("yaw_deg"), *yaw_deg, -360.0, 360.0)?;
                    c.positive(&f("height_m"), *height_m)?;
                }
                Obstacle::Wall {
                    from,
                    to,
                    thickness_m,
                    height_m,
                } => {
                    for (k, v) in from.iter().chain(to.iter()).enumerate() {
                        c.range(&f(if k < 2 { "from" } else { "to" }), *v, -1e5, 1e5)?;
                    }
                    c.require(
                        from != to,
                        &f("to"),
                        format!("{to:?}"),
                        "must differ from `from`",
                    )?;
                    c.positive(&f("thickness_m"), *thickness_m)?;
                    c.positive(&f("height_m"), *height_m)?;
                }
            }
        }
        Ok(())
    }

    /// Signed distance (metres) from a point (NED) to the nearest obstacle's surface; negative
    /// inside. `f64::INFINITY` when the world has no obstacles.
    pub fn distance_to_obstacles(&self, p_ned: &Vec3) -> f64 {
        self.obstacles
            .iter()
            .map(|o| obstacle_distance(o, p_ned))
            .fold(f64::INFINITY, f64::min)
    }

    /// Physical contact: does a sphere of `radius_m` at `p_ned` touch any obstacle? This is the
    /// ground truth for "did it crash" (the floor is not an obstacle).
    pub fn contact(&self, p_ned: &Vec3, radius_m: f64) -> bool {
        self.distance_to_obstacles(p_ned) <= radius_m
    }
}

/// Signed distance from a point to one obstacle (exact for these extrusions).
fn obstacle_distance(o: &Obstacle, p: &Vec3) -> f64 {
    let (n, e, up) = (p.x, p.y, -p.z);
    let (d2, h) = match o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            height_m,
        } => (
            ((n - north_m).powi(2) + (e - east_m).powi(2)).sqrt() - radius_m,
            *height_m,
        ),
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m,
            half_width_m,
            yaw_deg,
            height_m,
        } => {
            let (s, c) = yaw_deg.to_radians().sin_cos();
            let (dn, de) = (n - north_m, e - east_m);
            // Into the box frame: x along its length (yaw from north, clockwise).
            let x = c * dn + s * de;
            let y = -s * dn + c * de;
            (box2(x, y, *half_length_m, *half_width_m), *height_m)
        }
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            height_m,
        } => {
            let (an, ae, bn, be) = (from[0], from[1], to[0], to[1]);
            let (vn, ve) = (bn - an, be - ae);
            let len2 = vn * vn + ve * ve;
            let t = (((n - an) * vn + (e - ae) * ve) / len2).clamp(0.0, 1.0);
            let (qn, qe) = (an + t * vn, ae + t * ve);
            (
                ((n - qn).powi(2) + (e - qe).powi(2)).sqrt() - thickness_m / 2.0,
                *height_m,
            )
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
