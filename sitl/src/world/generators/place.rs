//! Placement shared by the generators whose pieces are not all circles (walls, rooms,
//! clutter): every candidate is checked against the exact surface of everything placed before
//! it, so a gap a spec asks for is a gap between real surfaces, walls included.

use rand::Rng;

use super::common::mm;
use crate::contract::geometry::Vec3;
use crate::world::queries::obstacle_distance;
use crate::world::shapes::{Obstacle, Rect};

/// Height above the floor at which footprints are compared, metres (below every generated
/// obstacle's top, so the distance is the horizontal one).
const PROBE_UP_M: f64 = 0.05;

/// Spacing of the points a wall candidate is checked at, metres.
const WALL_PROBE_STEP_M: f64 = 0.25;

/// A uniform draw in `[lo, hi]`, rounded to a millimetre.
pub(crate) fn uniform<R: Rng>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    mm(lo + (hi - lo) * rng.random::<f64>())
}

/// Obstacles placed so far, each with the free gap it keeps from whatever comes after it
/// (two pieces keep the smaller of their two gaps: a world of mixed gap widths).
#[derive(Debug, Default)]
pub(crate) struct Placed {
    items: Vec<(Obstacle, f64)>,
}

impl Placed {
    pub fn push(&mut self, o: Obstacle, gap_m: f64) {
        self.items.push((o, gap_m));
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// The placed obstacle `k`.
    pub fn get(&self, k: usize) -> &Obstacle {
        &self.items[k].0
    }

    /// Does a footprint inside the circle at (`north_m`, `east_m`) of radius `r_m`, keeping
    /// `gap_m`, keep every placed piece's gap (the smaller of the two)? `skip` is left out of
    /// the check (the wall a piece is placed against on purpose).
    pub fn fits(
        &self,
        north_m: f64,
        east_m: f64,
        r_m: f64,
        gap_m: f64,
        skip: Option<usize>,
    ) -> bool {
        let p = Vec3::new(north_m, east_m, -PROBE_UP_M);
        self.items
            .iter()
            .enumerate()
            .all(|(k, (o, g))| Some(k) == skip || obstacle_distance(o, &p) - r_m >= gap_m.min(*g))
    }

    /// Does a wall from `from` to `to` (`thickness_m` thick) keep `gap_m` from every placed
    /// piece? Checked at points every [`WALL_PROBE_STEP_M`] along it, with the half step added
    /// to the gap (no surface can come nearer between two checked points than that).
    pub fn wall_fits(&self, from: [f64; 2], to: [f64; 2], thickness_m: f64, gap_m: f64) -> bool {
        let len = (to[0] - from[0]).hypot(to[1] - from[1]);
        let n = (len / WALL_PROBE_STEP_M).ceil().max(1.0) as usize;
        let r = thickness_m / 2.0 + len / n as f64 / 2.0;
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let p = [
                from[0] + t * (to[0] - from[0]),
                from[1] + t * (to[1] - from[1]),
            ];
            self.fits(p[0], p[1], r, gap_m, None)
        })
    }

    pub fn into_obstacles(self) -> Vec<Obstacle> {
        self.items.into_iter().map(|(o, _)| o).collect()
    }
}

/// The shapes a generator places as "clutter": what it is and how big.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum PieceKind {
    Cylinder,
    Box,
    /// A random convex polygon.
    Polygon,
}

/// One piece of clutter of `size_m` across (a cylinder's diameter, a box's length, a polygon's
/// circumscribed diameter) centred at (`n`, `e`), and the radius of a circle about the centre
/// holding it. A box's width is drawn in [0.2, 1] x its length; `yaw_deg` turns a box (`None`:
/// drawn). A polygon is its outline (thin walls, whose rounded ends close the corners) around
/// its inscribed cylinder, so no start fits inside it.
pub(crate) fn piece<R: Rng>(
    rng: &mut R,
    kind: PieceKind,
    n: f64,
    e: f64,
    size_m: f64,
    yaw_deg: Option<f64>,
    height_m: f64,
) -> (Vec<Obstacle>, f64) {
    let r = size_m / 2.0;
    match kind {
        PieceKind::Cylinder => (
            vec![Obstacle::Cylinder {
                north_m: n,
                east_m: e,
                radius_m: mm(r.max(0.01)),
                height_m,
            }],
            r,
        ),
        PieceKind::Box => {
            let hl = mm(r.max(0.01));
            let hw = mm((hl * uniform(rng, 0.2, 1.0)).max(0.01));
            let yaw = yaw_deg.unwrap_or_else(|| uniform(rng, 0.0, 180.0));
            let ob = Obstacle::Box {
                north_m: n,
                east_m: e,
                half_length_m: hl,
                half_width_m: hw,
                yaw_deg: mm(yaw),
                height_m,
            };
            (vec![ob], hl.hypot(hw))
        }
        PieceKind::Polygon => {
            let r = r.max(0.05);
            (polygon(rng, n, e, r, height_m), r + POLYGON_EDGE_M / 2.0)
        }
    }
}

/// Outline wall thickness of a polygon, metres.
const POLYGON_EDGE_M: f64 = 0.1;

/// A random convex polygon of 5-8 vertices on the circle of radius `r` about (`n`, `e`), each
/// vertex's angle jittered by up to a quarter of the even spacing (so the widest corner angle
/// stays below 108°, and the inscribed circle above 0.58 `r`).
fn polygon<R: Rng>(rng: &mut R, n: f64, e: f64, r: f64, height_m: f64) -> Vec<Obstacle> {
    let k = rng.random_range(5..=8usize);
    let step = std::f64::consts::TAU / k as f64;
    let turn = std::f64::consts::TAU * rng.random::<f64>();
    let v: Vec<[f64; 2]> = (0..k)
        .map(|i| {
            let a = turn + step * (i as f64 + 0.5 * (rng.random::<f64>() - 0.5));
            [mm(n + r * a.cos()), mm(e + r * a.sin())]
        })
        .collect();
    // The inscribed radius: the nearest edge line to the centre.
    let r_in = (0..k)
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % k]);
            let (dn, de) = (b[0] - a[0], b[1] - a[1]);
            ((n - a[0]) * de - (e - a[1]) * dn).abs() / dn.hypot(de)
        })
        .fold(f64::INFINITY, f64::min);
    let mut out: Vec<Obstacle> = (0..k)
        .map(|i| Obstacle::Wall {
            from: v[i],
            to: v[(i + 1) % k],
            thickness_m: POLYGON_EDGE_M,
            height_m,
        })
        .collect();
    out.push(Obstacle::Cylinder {
        north_m: mm(n),
        east_m: mm(e),
        radius_m: mm((r_in - 0.01).max(0.01)),
        height_m,
    });
    out
}

/// A point at `t` (0-1) along the wall `from`-`to`, moved `offset_m` off it to one side
/// (`side` = 1) or the other (-1), and the wall's direction as a yaw (degrees clockwise from
/// north, as [`Obstacle::Box`] turns).
pub(crate) fn beside_wall(
    from: [f64; 2],
    to: [f64; 2],
    t: f64,
    offset_m: f64,
    side: f64,
) -> (f64, f64, f64) {
    let (dn, de) = (to[0] - from[0], to[1] - from[1]);
    let len = dn.hypot(de).max(1e-9);
    let (un, ue) = (dn / len, de / len);
    // Perpendicular to the wall.
    let (ln, le) = (-ue, un);
    let n = from[0] + t * dn + side * offset_m * ln;
    let e = from[1] + t * de + side * offset_m * le;
    (mm(n), mm(e), de.atan2(dn).to_degrees())
}

/// What [`beside`] places: obstacles `size_m` across (a share `box_fraction` boxes lying
/// along the wall, the rest cylinders), `slot_m` off the wall, `gap_m` from everything else,
/// inside `area`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Beside {
    pub area: Rect,
    pub size_m: [f64; 2],
    pub box_fraction: f64,
    pub slot_m: [f64; 2],
    pub gap_m: f64,
    pub height_m: f64,
}

/// Candidates drawn for one obstacle beside a wall before it is given up.
pub(crate) const BESIDE_TRIES: usize = 30;

/// One obstacle beside the placed wall `k` (a slot of `slot_m` between them), if it fits:
/// inside `area`, `gap_m` from everything but that wall. Whether it was placed.
pub(crate) fn beside<R: Rng>(rng: &mut R, placed: &mut Placed, k: usize, s: &Beside) -> bool {
    let Obstacle::Wall {
        from,
        to,
        thickness_m,
        ..
    } = *placed.get(k)
    else {
        return false;
    };
    let size = uniform(rng, s.size_m[0], s.size_m[1]);
    let is_box = rng.random::<f64>() < s.box_fraction;
    let slot = uniform(rng, s.slot_m[0], s.slot_m[1]);
    let (at, side) = (
        rng.random::<f64>(),
        if rng.random::<bool>() { 1.0 } else { -1.0 },
    );
    let half = mm((size / 2.0).max(0.01));
    // A box lies along the wall, its width across it.
    let half_across = if is_box {
        mm((half * uniform(rng, 0.2, 1.0)).max(0.01))
    } else {
        half
    };
    let (n, e, yaw) = beside_wall(from, to, at, thickness_m / 2.0 + slot + half_across, side);
    let (ob, r) = if is_box {
        let ob = Obstacle::Box {
            north_m: n,
            east_m: e,
            half_length_m: half,
            half_width_m: half_across,
            yaw_deg: mm(yaw),
            height_m: s.height_m,
        };
        (ob, half.hypot(half_across))
    } else {
        let ob = Obstacle::Cylinder {
            north_m: n,
            east_m: e,
            radius_m: half,
            height_m: s.height_m,
        };
        (ob, half)
    };
    let inside = s.area.inset(r).contains(n, e);
    let ok = inside && placed.fits(n, e, r, s.gap_m, Some(k));
    if ok {
        placed.push(ob, s.gap_m);
    }
    ok
}
