//! The spatial grid index over a world's obstacles: each obstacle's footprint cut into convex
//! pieces ([`Prim`]: circles and yawed rectangles, extruded from the floor), bucketed on a
//! horizontal grid (big pieces kept apart), so that the lidar and the contact test look only at
//! what is near.

use super::shapes::{wall_rect, Obstacle};
use crate::contract::geometry::Vec3;

/// One convex piece of an obstacle's footprint, extruded from the floor to `height_m`: a circle
/// or a yawed rectangle. A cylinder is one circle, a box one rectangle, a wall a rectangle and
/// two end circles. The lidar casts rays against these; contact measures the whole obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prim {
    /// Footprint centre `[north_m, east_m]`.
    pub c: [f64; 2],
    /// Circle: `hx` is the radius. Rectangle: half extents along its own x (`(cos, sin)` in NED)
    /// and y axes.
    pub is_circle: bool,
    pub cos: f64,
    pub sin: f64,
    pub hx: f64,
    pub hy: f64,
    /// Top above the floor, metres.
    pub height_m: f64,
    /// Radius of a circle about `c` that holds the footprint, metres.
    pub bound_m: f64,
    /// Index of the obstacle this piece belongs to.
    pub obstacle: u32,
}

impl Prim {
    /// The horizontal-distance interval `[tau_in, tau_out]` over which the 2D ray `o + tau u`
    /// (`u` a unit vector) is inside the footprint, or `None` if it misses.
    #[inline]
    pub fn interval2(&self, o: [f64; 2], u: [f64; 2]) -> Option<(f64, f64)> {
        let w = [o[0] - self.c[0], o[1] - self.c[1]];
        if self.is_circle {
            let b = w[0] * u[0] + w[1] * u[1];
            let cc = w[0] * w[0] + w[1] * w[1] - self.hx * self.hx;
            let disc = b * b - cc;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            Some((-b - sq, -b + sq))
        } else {
            // Into the rectangle's frame, then the slab method.
            let ox = self.cos * w[0] + self.sin * w[1];
            let oy = -self.sin * w[0] + self.cos * w[1];
            let ux = self.cos * u[0] + self.sin * u[1];
            let uy = -self.sin * u[0] + self.cos * u[1];
            let (lo_x, hi_x) = slab(ox, ux, self.hx)?;
            let (lo_y, hi_y) = slab(oy, uy, self.hy)?;
            let (lo, hi) = (lo_x.max(lo_y), hi_x.min(hi_y));
            if lo <= hi {
                Some((lo, hi))
            } else {
                None
            }
        }
    }

    /// Is the horizontal point inside (or on) the footprint?
    #[inline]
    pub fn contains2(&self, p: [f64; 2]) -> bool {
        let w = [p[0] - self.c[0], p[1] - self.c[1]];
        if self.is_circle {
            w[0] * w[0] + w[1] * w[1] <= self.hx * self.hx
        } else {
            let x = self.cos * w[0] + self.sin * w[1];
            let y = -self.sin * w[0] + self.cos * w[1];
            x.abs() <= self.hx && y.abs() <= self.hy
        }
    }

    /// First hit (metres along the ray, 0 if the origin is inside) of the 3D ray `o + t d`
    /// (`d` a unit vector, NED) with this extruded piece, if at most `max_t`.
    #[inline]
    pub fn ray_hit(&self, o: &Vec3, d: &Vec3, max_t: f64) -> Option<f64> {
        // Vertical slab: the height above the floor, up(t) = -o.z - d.z t, within [0, H].
        let (h0, v) = (-o.z, -d.z);
        let (mut lo, mut hi) = (0.0_f64, max_t);
        if v == 0.0 {
            if !(h0 >= 0.0 && h0 <= self.height_m) {
                return None;
            }
        } else {
            let (a, b) = ((0.0 - h0) / v, (self.height_m - h0) / v);
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            lo = lo.max(a);
            hi = hi.min(b);
        }
        if lo > hi {
            return None;
        }
        // Horizontal footprint.
        let s = (d.x * d.x + d.y * d.y).sqrt();
        if s <= 1e-12 {
            if !self.contains2([o.x, o.y]) {
                return None;
            }
        } else {
            let u = [d.x / s, d.y / s];
            let (a, b) = self.interval2([o.x, o.y], u)?;
            lo = lo.max(a / s);
            hi = hi.min(b / s);
        }
        if lo <= hi {
            Some(lo)
        } else {
            None
        }
    }
}

/// The interval of `tau` where `|o + tau u| <= h` (one axis of the slab method).
#[inline(always)]
fn slab(o: f64, u: f64, h: f64) -> Option<(f64, f64)> {
    if u == 0.0 {
        if o.abs() > h {
            None
        } else {
            Some((f64::NEG_INFINITY, f64::INFINITY))
        }
    } else {
        let inv = 1.0 / u;
        let (a, b) = ((-h - o) * inv, (h - o) * inv);
        Some((a.min(b), a.max(b)))
    }
}

/// Footprint pieces larger than this (bounding radius, metres) are kept in a separate list
/// that every query checks, instead of in grid cells (long walls, large buildings).
const BIG_PRIM_M: f64 = 4.0;

/// A uniform grid over the footprint pieces of a world: each small piece sits in the one cell
/// that holds its centre, pieces stored cell by cell so that a query reads contiguous memory.
/// A query for "everything within r of p" visits the cells within r + (largest small piece) of
/// p, so its cost depends on the obstacles *near* p, not on how many the world has.
#[derive(Debug, Clone)]
pub struct WorldIndex {
    pub(crate) n_obstacles: usize,
    /// Small pieces in cell order, then the big ones.
    pub(crate) prims: Vec<Prim>,
    pub(crate) n_small: usize,
    pub(crate) cell_m: f64,
    origin: [f64; 2],
    nx: usize,
    ny: usize,
    /// `prims[cell_start[k]..cell_start[k + 1]]` are the pieces of cell `k = i * ny + j`.
    cell_start: Vec<u32>,
    /// Largest bounding radius of a small piece, metres.
    small_reach_m: f64,
    /// Bounding box of every piece (centre +- bound), `[n_min, n_max, e_min, e_max]`.
    bbox: [f64; 4],
}

impl WorldIndex {
    /// Builds the index (O(n log n)); [`World::index`] caches it.
    pub fn build(obstacles: &[Obstacle]) -> WorldIndex {
        let mut prims = Vec::with_capacity(obstacles.len());
        for (k, o) in obstacles.iter().enumerate() {
            push_prims(o, k as u32, &mut prims);
        }
        let mut bbox = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &prims {
            bbox[0] = bbox[0].min(p.c[0] - p.bound_m);
            bbox[1] = bbox[1].max(p.c[0] + p.bound_m);
            bbox[2] = bbox[2].min(p.c[1] - p.bound_m);
            bbox[3] = bbox[3].max(p.c[1] + p.bound_m);
        }
        let (mut small, big): (Vec<Prim>, Vec<Prim>) =
            prims.into_iter().partition(|p| p.bound_m <= BIG_PRIM_M);
        let small_reach_m = small.iter().map(|p| p.bound_m).fold(0.0, f64::max);
        let (mut cn, mut ce) = (
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
        );
        for p in &small {
            cn = [cn[0].min(p.c[0]), cn[1].max(p.c[0])];
            ce = [ce[0].min(p.c[1]), ce[1].max(p.c[1])];
        }
        let (origin, cell_m, nx, ny) = if small.is_empty() {
            ([0.0, 0.0], 1.0, 1, 1)
        } else {
            let (w, h) = ((cn[1] - cn[0]).max(1e-6), (ce[1] - ce[0]).max(1e-6));
            // About one piece per cell, but no finer than 1 m and no coarser than 8 m.
            let cell = (w * h / small.len() as f64).sqrt().clamp(1.0, 8.0);
            let nx = ((w / cell) as usize + 1).min(1 << 12);
            let ny = ((h / cell) as usize + 1).min(1 << 12);
            (
                [cn[0], ce[0]],
                cell.max(w / nx as f64).max(h / ny as f64),
                nx,
                ny,
            )
        };
        let cell_of = |p: &Prim| -> usize {
            let i = (((p.c[0] - origin[0]) / cell_m) as usize).min(nx - 1);
            let j = (((p.c[1] - origin[1]) / cell_m) as usize).min(ny - 1);
            i * ny + j
        };
        // Stable sort keeps obstacle order within a cell: scans are deterministic.
        small.sort_by_key(|p| cell_of(p));
        let mut cell_start = vec![0u32; nx * ny + 1];
        for p in &small {
            cell_start[cell_of(p) + 1] += 1;
        }
        for k in 0..nx * ny {
            cell_start[k + 1] += cell_start[k];
        }
        let n_small = small.len();
        small.extend(big);
        WorldIndex {
            n_obstacles: obstacles.len(),
            prims: small,
            n_small,
            cell_m,
            origin,
            nx,
            ny,
            cell_start,
            small_reach_m,
            bbox,
        }
    }

    /// Number of footprint pieces.
    pub fn len(&self) -> usize {
        self.prims.len()
    }

    /// True when the world has no obstacles.
    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// An upper bound on the horizontal distance from `p` to any point of any piece.
    pub(crate) fn farthest_from(&self, p: [f64; 2]) -> f64 {
        let dn = (p[0] - self.bbox[0]).abs().max((p[0] - self.bbox[1]).abs());
        let de = (p[1] - self.bbox[2]).abs().max((p[1] - self.bbox[3]).abs());
        (dn * dn + de * de).sqrt()
    }

    /// Calls `f` on every piece whose bounding circle comes within `r` (horizontally) of `p`,
    /// each once, until `f` returns true; returns whether it did.
    #[inline]
    pub fn any_near(&self, p: [f64; 2], r: f64, mut f: impl FnMut(&Prim) -> bool) -> bool {
        self.any_near_indexed(p, r, |_, q| f(q))
    }

    /// The piece at position `k` (as passed by [`WorldIndex::any_near_indexed`]); panics for a
    /// `k` that did not come from there (a caller bug).
    #[inline]
    pub fn prim(&self, k: u32) -> &Prim {
        &self.prims[k as usize]
    }

    /// [`WorldIndex::any_near`], also passing each piece's position in the index.
    #[inline]
    pub fn any_near_indexed(
        &self,
        p: [f64; 2],
        r: f64,
        mut f: impl FnMut(u32, &Prim) -> bool,
    ) -> bool {
        let near = |q: &Prim| {
            let (dn, de) = (q.c[0] - p[0], q.c[1] - p[1]);
            let lim = r + q.bound_m;
            dn * dn + de * de <= lim * lim
        };
        if self.n_small > 0 {
            let reach = r + self.small_reach_m;
            let lo = |v: f64, o: f64, n: usize| -> Option<usize> {
                let c = ((v - o) / self.cell_m).floor();
                if c >= n as f64 {
                    None
                } else {
                    Some(c.max(0.0) as usize)
                }
            };
            let hi = |v: f64, o: f64, n: usize| -> Option<usize> {
                let c = ((v - o) / self.cell_m).floor();
                if c < 0.0 {
                    None
                } else {
                    Some((c as usize).min(n - 1))
                }
            };
            if let (Some(i0), Some(i1), Some(j0), Some(j1)) = (
                lo(p[0] - reach, self.origin[0], self.nx),
                hi(p[0] + reach, self.origin[0], self.nx),
                lo(p[1] - reach, self.origin[1], self.ny),
                hi(p[1] + reach, self.origin[1], self.ny),
            ) {
                for i in i0..=i1 {
                    let a = self.cell_start[i * self.ny + j0] as usize;
                    let b = self.cell_start[i * self.ny + j1 + 1] as usize;
                    for (k, q) in self.prims[a..b].iter().enumerate() {
                        if near(q) && f((a + k) as u32, q) {
                            return true;
                        }
                    }
                }
            }
        }
        for (k, q) in self.prims[self.n_small..].iter().enumerate() {
            if near(q) && f((self.n_small + k) as u32, q) {
                return true;
            }
        }
        false
    }
}

/// The convex footprint pieces of one obstacle.
fn push_prims(o: &Obstacle, k: u32, out: &mut Vec<Prim>) {
    let circle = |c: [f64; 2], r: f64, h: f64| Prim {
        c,
        is_circle: true,
        cos: 1.0,
        sin: 0.0,
        hx: r,
        hy: r,
        height_m: h,
        bound_m: r,
        obstacle: k,
    };
    let rect = |c: [f64; 2], yaw_rad: f64, hx: f64, hy: f64, h: f64| {
        let (sin, cos) = yaw_rad.sin_cos();
        Prim {
            c,
            is_circle: false,
            cos,
            sin,
            hx,
            hy,
            height_m: h,
            bound_m: (hx * hx + hy * hy).sqrt(),
            obstacle: k,
        }
    };
    match o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            height_m,
        } => out.push(circle([*north_m, *east_m], *radius_m, *height_m)),
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m,
            half_width_m,
            yaw_deg,
            height_m,
        } => out.push(rect(
            [*north_m, *east_m],
            yaw_deg.to_radians(),
            *half_length_m,
            *half_width_m,
            *height_m,
        )),
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            height_m,
        } => {
            let w = wall_rect(*from, *to, *thickness_m);
            out.push(rect(
                w.centre_ne_m,
                w.yaw_rad,
                w.half_length_m,
                w.half_width_m,
                *height_m,
            ));
            out.push(circle(*from, thickness_m / 2.0, *height_m));
            out.push(circle(*to, thickness_m / 2.0, *height_m));
        }
    }
}
