//! The shapes a world is made of: rectangles in the horizontal plane and the obstacles (vertical
//! extrusions standing on the floor), with their file form and the limits every world file is
//! checked against.

use crate::contract::config::{Check, ConfigError};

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
    /// Is the point inside or on the edge?
    pub fn contains(&self, north_m: f64, east_m: f64) -> bool {
        north_m >= self.north_min_m
            && north_m <= self.north_max_m
            && east_m >= self.east_min_m
            && east_m <= self.east_max_m
    }

    /// Area, square metres.
    pub fn area_m2(&self) -> f64 {
        (self.north_max_m - self.north_min_m) * (self.east_max_m - self.east_min_m)
    }

    /// The rectangle shrunk by `margin_m` on every side (it may become empty: min > max).
    pub fn inset(&self, margin_m: f64) -> Rect {
        Rect {
            north_min_m: self.north_min_m + margin_m,
            north_max_m: self.north_max_m - margin_m,
            east_min_m: self.east_min_m + margin_m,
            east_max_m: self.east_max_m - margin_m,
        }
    }

    /// Is `other` entirely inside this rectangle?
    pub fn contains_rect(&self, other: &Rect) -> bool {
        self.contains(other.north_min_m, other.east_min_m)
            && self.contains(other.north_max_m, other.east_max_m)
    }
}

/// One obstacle. All stand on the floor and rise to `height_m`.
///
/// Read through [`ObstacleFile`] so that an error names the field (an internally tagged enum
/// buffers its table, and serde's error would then only point at `[[obstacles]]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(
    tag = "type",
    rename_all = "snake_case",
    deny_unknown_fields,
    try_from = "ObstacleFile"
)]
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
    /// A wall: a thick segment from `from` to `to` (each `[north_m, east_m]`). Its footprint is
    /// every point within `thickness_m / 2` of the segment (a stadium: rounded ends), so walls
    /// that share an end point close the corner without a gap.
    Wall {
        from: [f64; 2],
        to: [f64; 2],
        thickness_m: f64,
        height_m: f64,
    },
}

/// The `type` of an obstacle in a world file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum ObstacleKind {
    Cylinder,
    Box,
    Wall,
}

/// An obstacle as written in a file: every field optional, so that a mistyped value is
/// reported on its own line, and the fields a `type` needs are checked by name when the
/// [`Obstacle`] is built from it.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleFile {
    #[serde(rename = "type")]
    kind: ObstacleKind,
    north_m: Option<f64>,
    east_m: Option<f64>,
    radius_m: Option<f64>,
    half_length_m: Option<f64>,
    half_width_m: Option<f64>,
    yaw_deg: Option<f64>,
    from: Option<[f64; 2]>,
    to: Option<[f64; 2]>,
    thickness_m: Option<f64>,
    height_m: Option<f64>,
}

impl TryFrom<ObstacleFile> for Obstacle {
    type Error = String;

    fn try_from(f: ObstacleFile) -> Result<Obstacle, String> {
        let (name, fields): (&str, &[&str]) = match f.kind {
            ObstacleKind::Cylinder => ("cylinder", &["north_m", "east_m", "radius_m", "height_m"]),
            ObstacleKind::Box => (
                "box",
                &[
                    "north_m",
                    "east_m",
                    "half_length_m",
                    "half_width_m",
                    "yaw_deg",
                    "height_m",
                ],
            ),
            ObstacleKind::Wall => ("wall", &["from", "to", "thickness_m", "height_m"]),
        };
        let given = [
            ("north_m", f.north_m.is_some()),
            ("east_m", f.east_m.is_some()),
            ("radius_m", f.radius_m.is_some()),
            ("half_length_m", f.half_length_m.is_some()),
            ("half_width_m", f.half_width_m.is_some()),
            ("yaw_deg", f.yaw_deg.is_some()),
            ("from", f.from.is_some()),
            ("to", f.to.is_some()),
            ("thickness_m", f.thickness_m.is_some()),
            ("height_m", f.height_m.is_some()),
        ];
        if let Some((extra, _)) = given.iter().find(|(k, g)| *g && !fields.contains(k)) {
            return Err(format!(
                "unknown field `{extra}` for a {name} obstacle; its fields are {}",
                fields.join(", ")
            ));
        }
        fn need<T>(v: Option<T>, field: &str, name: &str) -> Result<T, String> {
            v.ok_or_else(|| format!("missing field `{field}`: a {name} obstacle needs it"))
        }
        Ok(match f.kind {
            ObstacleKind::Cylinder => Obstacle::Cylinder {
                north_m: need(f.north_m, "north_m", name)?,
                east_m: need(f.east_m, "east_m", name)?,
                radius_m: need(f.radius_m, "radius_m", name)?,
                height_m: need(f.height_m, "height_m", name)?,
            },
            ObstacleKind::Box => Obstacle::Box {
                north_m: need(f.north_m, "north_m", name)?,
                east_m: need(f.east_m, "east_m", name)?,
                half_length_m: need(f.half_length_m, "half_length_m", name)?,
                half_width_m: need(f.half_width_m, "half_width_m", name)?,
                yaw_deg: f.yaw_deg.unwrap_or(0.0),
                height_m: need(f.height_m, "height_m", name)?,
            },
            ObstacleKind::Wall => Obstacle::Wall {
                from: need(f.from, "from", name)?,
                to: need(f.to, "to", name)?,
                thickness_m: need(f.thickness_m, "thickness_m", name)?,
                height_m: need(f.height_m, "height_m", name)?,
            },
        })
    }
}

impl Obstacle {
    /// Four walls enclosing `bounds`: their inner faces lie on the rectangle's edges (the
    /// flight area stays the whole of `bounds`), and their rounded ends close the corners.
    pub fn boundary_walls(bounds: &Rect, thickness_m: f64, height_m: f64) -> Vec<Obstacle> {
        let h = thickness_m / 2.0;
        let (n0, n1) = (bounds.north_min_m - h, bounds.north_max_m + h);
        let (e0, e1) = (bounds.east_min_m - h, bounds.east_max_m + h);
        let corners = [[n0, e0], [n0, e1], [n1, e1], [n1, e0]];
        (0..4)
            .map(|k| Obstacle::Wall {
                from: corners[k],
                to: corners[(k + 1) % 4],
                thickness_m,
                height_m,
            })
            .collect()
    }

    /// Height of the obstacle's top above the floor, metres.
    pub fn height_m(&self) -> f64 {
        match self {
            Obstacle::Cylinder { height_m, .. }
            | Obstacle::Box { height_m, .. }
            | Obstacle::Wall { height_m, .. } => *height_m,
        }
    }
}

/// A wall's straight part as a yawed rectangle in the horizontal plane (its rounded ends are
/// circles of radius `half_width_m` at `from` and `to`). Every user of a wall's footprint (the
/// world index, the collision shape, the figures) reads it from here: [`wall_rect`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallRect {
    /// The segment's midpoint, `[north_m, east_m]`.
    pub centre_ne_m: [f64; 2],
    /// Direction from `from` to `to`, radians clockwise from north (NED yaw).
    pub yaw_rad: f64,
    /// Half the segment's length, metres.
    pub half_length_m: f64,
    /// Half the thickness, metres.
    pub half_width_m: f64,
    /// The four corners, `[north_m, east_m]`, in order around the rectangle: `from` and `to`
    /// on one side, then `to` and `from` on the other.
    pub corners_ne_m: [[f64; 2]; 4],
}

/// The rectangle of a wall from `from` to `to` (each `[north_m, east_m]`), `thickness_m` thick.
pub fn wall_rect(from: [f64; 2], to: [f64; 2], thickness_m: f64) -> WallRect {
    let (vn, ve) = (to[0] - from[0], to[1] - from[1]);
    let len = (vn * vn + ve * ve).sqrt();
    // The side offset: a unit normal to the segment times the half thickness (a zero-length
    // wall, refused by validation, still gives finite corners).
    let unit = len.max(1e-9);
    let (pn, pe) = (
        -ve / unit * thickness_m / 2.0,
        vn / unit * thickness_m / 2.0,
    );
    WallRect {
        centre_ne_m: [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0],
        yaw_rad: ve.atan2(vn),
        half_length_m: len / 2.0,
        half_width_m: thickness_m / 2.0,
        corners_ne_m: [
            [from[0] + pn, from[1] + pe],
            [to[0] + pn, to[1] + pe],
            [to[0] - pn, to[1] - pe],
            [from[0] - pn, from[1] - pe],
        ],
    }
}

/// The most obstacles a generator places (keeps a typo in a density from eating the machine).
pub const MAX_GENERATED_OBSTACLES: usize = 1_000_000;

/// The largest coordinate (and extent) a world may use, metres: 100 km, far beyond any flight
/// area, small enough that a typo (`1e30`) is refused rather than flown.
pub const MAX_COORD_M: f64 = 1e5;

/// The tallest obstacle, metres.
pub const MAX_HEIGHT_M: f64 = 1e4;

pub(crate) fn check_rect(c: &Check, name: &str, r: &Rect) -> Result<(), ConfigError> {
    for (f, v) in [
        ("north_min_m", r.north_min_m),
        ("north_max_m", r.north_max_m),
        ("east_min_m", r.east_min_m),
        ("east_max_m", r.east_max_m),
    ] {
        c.range(&format!("{name}.{f}"), v, -MAX_COORD_M, MAX_COORD_M)?;
    }
    c.require(
        r.north_min_m.is_finite() && r.north_max_m.is_finite() && r.north_min_m < r.north_max_m,
        &format!("{name}.north_min_m"),
        r.north_min_m,
        "must be finite and < north_max_m",
    )?;
    c.require(
        r.east_min_m.is_finite() && r.east_max_m.is_finite() && r.east_min_m < r.east_max_m,
        &format!("{name}.east_min_m"),
        r.east_min_m,
        "must be finite and < east_max_m",
    )
}
