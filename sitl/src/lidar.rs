//! The simulated 360° planar lidar: a body-fixed fan of rays cast against the [`World`].
//!
//! Beam angles are measured from the vehicle's heading, **positive to the left** (counter-
//! clockwise seen from above), in degrees in (-180, 180] (SPEC "Frames and angles"). A beam that
//! returns nothing within range is `None`, never a magic number.
//!
//! The beams lie in the body x-y plane (body FRD: x forward, y right, z down), so the fan tilts
//! with the vehicle: a pitched-down beam can hit the floor (the z = 0 plane, NED) and a
//! pitched-up beam can pass over a low obstacle. Beam `i` of `n` is at `g = i * 360/n` degrees
//! left of the heading, body direction `(cos g, -sin g, 0)` (y points right, angles count left).
//!
//! Two ray casters give the same answers: the fast one here (analytic ray vs extruded circle /
//! rectangle over the world's grid index; a level scan runs obstacle-major, filling only the
//! beams whose angles an obstacle can cover) and the parry3d reference
//! ([`Lidar::scan_parry_into`], one `cast_ray` per beam against the world's `Compound`). Tests
//! prove them equal over many random poses, tilted ones included. No I/O, no clock; noise and
//! dropout come from the `rng` argument.

use std::cell::RefCell;
use std::path::Path;

use crate::contract::config::{Check, ConfigError};
use crate::contract::geometry::{Quat, Vec3};
use crate::world::{Prim, World, WorldIndex};

use crate::contract::scan::{read_beam, Beam, BeamReading, Scan};

/// Lidar parameters (part of the vehicle / sim config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// Number of beams over 360° (default 360: 1° beams).
    #[serde(default = "default_beams")]
    pub beams: u32,
    /// Maximum range, metres (default 8.0).
    #[serde(default = "default_range")]
    pub range_m: f64,
    /// Standard deviation of Gaussian range noise, metres (default 0).
    #[serde(default)]
    pub noise_std_m: f64,
    /// Probability that a beam returns nothing (default 0).
    #[serde(default)]
    pub dropout_prob: f64,
}

fn default_beams() -> u32 {
    360
}
fn default_range() -> f64 {
    8.0
}

impl LidarConfig {
    /// Checks every field; `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.int_range("beams", self.beams as u64, 1, 3600)?;
        c.range("range_m", self.range_m, 1e-3, 1e4)?;
        c.range("noise_std_m", self.noise_std_m, 0.0, 1e3)?;
        c.range("dropout_prob", self.dropout_prob, 0.0, 1.0)
    }
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            beams: default_beams(),
            range_m: default_range(),
            noise_std_m: 0.0,
            dropout_prob: 0.0,
        }
    }
}

/// Attitudes whose beam plane tilts less than this (the z components of the body x and y axes,
/// in NED) are scanned as level: over an 8 m beam that is a height error below 1e-11 m.
pub const LEVEL_EPS: f64 = 1e-12;

/// Below this area of the beam plane's unit square projected on the horizontal (the cosine of
/// the tilt, ~78 degrees) the obstacle-major scan's bearing-to-beam map is ill-conditioned and
/// the beam-major scan is used.
const MIN_PLANE_PROJECTION: f64 = 0.2;

/// With more pieces in range than this, the obstacle-major scan sorts them by distance and
/// stops early (sorting costs more than it saves in sparse scenes such as the paper world).
const SORT_CANDIDATES_ABOVE: usize = 32;

#[inline]
fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// A sector of horizontal bearings: unit vectors along its lowest and highest bearing.
type Sector = ([f64; 2], [f64; 2]);

/// Best range per beam, and the candidate pieces of a beam-major scan.
type Scratch = (Vec<f64>, Vec<(f64, u32)>);

/// Level, a circle `q` seen from `p2`: the run of beams (nearest possible range, first beam,
/// count) from one atan2 for the centre's beam and a bound on the half-width, tan(asin x) =
/// x / sqrt(1 - x^2) >= asin x (a beam or two more, never fewer). None when the sensor is so
/// close that the bound fails (the sector rule then decides).
#[inline]
fn level_circle_run(
    q: &Prim,
    p2: [f64; 2],
    chir: f64,
    psi: f64,
    step: f64,
    n: usize,
) -> Option<(f64, usize, usize)> {
    let (dn, de) = (q.c[0] - p2[0], q.c[1] - p2[1]);
    let dc = (dn * dn + de * de).sqrt();
    let x = q.hx / dc;
    if x < 0.9 {
        let g_c = chir * (psi - de.atan2(dn));
        let half = x / (1.0 - x * x).sqrt();
        let k0 = (((g_c - half) / step).floor() as i64 - 1).rem_euclid(n as i64);
        Some((
            dc - q.hx,
            k0 as usize,
            ((2.0 * half / step).ceil() as usize + 3).min(n),
        ))
    } else {
        None
    }
}

/// Seen from the horizontal point `p`: the nearest horizontal distance to the piece's
/// footprint, and the sector of bearings it covers as two unit vectors (lowest bearing, highest
/// bearing), or `None` when `p` is inside the footprint (every bearing).
#[inline]
fn footprint_sector(q: &Prim, p: [f64; 2]) -> (f64, Option<Sector>) {
    let w = [q.c[0] - p[0], q.c[1] - p[1]];
    let dc = (w[0] * w[0] + w[1] * w[1]).sqrt();
    if q.is_circle {
        let r = q.hx;
        if dc <= r {
            return (0.0, None);
        }
        let u = [w[0] / dc, w[1] / dc];
        let sh = r / dc;
        let ch = (1.0 - sh * sh).max(0.0).sqrt();
        let lo = [ch * u[0] + sh * u[1], -sh * u[0] + ch * u[1]];
        let hi = [ch * u[0] - sh * u[1], sh * u[0] + ch * u[1]];
        (dc - r, Some((lo, hi)))
    } else {
        // p in the rectangle's frame.
        let (px, py) = (
            -(q.cos * w[0] + q.sin * w[1]),
            -(-q.sin * w[0] + q.cos * w[1]),
        );
        let (ox, oy) = (px.abs() - q.hx, py.abs() - q.hy);
        if ox <= 0.0 && oy <= 0.0 {
            return (0.0, None);
        }
        let near = (ox.max(0.0).powi(2) + oy.max(0.0).powi(2)).sqrt();
        // The extreme corners, by angle from the direction to the centre (the sensor is outside
        // the convex footprint, so the sector holds that direction and is under 180 degrees).
        let u = [w[0] / dc, w[1] / dc];
        let ax = [q.cos * q.hx, q.sin * q.hx];
        let ay = [-q.sin * q.hy, q.cos * q.hy];
        let (mut lo, mut hi) = ((f64::INFINITY, [0.0; 2]), (f64::NEG_INFINITY, [0.0; 2]));
        for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let v = [
                w[0] + sx * ax[0] + sy * ay[0],
                w[1] + sx * ax[1] + sy * ay[1],
            ];
            let a = cross2(u, v).atan2(dot2(u, v));
            if a < lo.0 {
                lo = (a, v);
            }
            if a > hi.0 {
                hi = (a, v);
            }
        }
        let unit = |v: [f64; 2]| {
            let l = (v[0] * v[0] + v[1] * v[1]).sqrt();
            [v[0] / l, v[1] / l]
        };
        (near, Some((unit(lo.1), unit(hi.1))))
    }
}

thread_local! {
    /// Per-thread scratch (best range per beam, candidate pieces) so a scan never allocates
    /// after the first on a thread, while `scan_into` stays `&self` and thread-safe.
    static SCRATCH: RefCell<Scratch> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// The lidar: configuration plus precomputed beam directions.
#[derive(Debug, Clone)]
pub struct Lidar {
    pub config: LidarConfig,
    /// `(cos g, sin g)` of each beam's left-positive angle `g`.
    trig: Vec<[f64; 2]>,
    /// Each beam's angle, degrees, wrapped to (-180, 180].
    angles_deg: Vec<f64>,
}

impl Lidar {
    /// A lidar with `config` (validate it first with [`LidarConfig::validate`]; a config with
    /// zero beams scans nothing, one with a non-positive range returns only misses).
    pub fn new(config: LidarConfig) -> Self {
        let n = config.beams as usize;
        let (mut trig, mut angles_deg) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            let g_deg = i as f64 * 360.0 / n as f64;
            let (s, c) = g_deg.to_radians().sin_cos();
            trig.push([c, s]);
            angles_deg.push(crate::contract::geometry::wrap_180(g_deg));
        }
        Self {
            config,
            trig,
            angles_deg,
        }
    }

    /// Number of beams.
    pub fn beams(&self) -> usize {
        self.trig.len()
    }

    /// Beam `i`'s angle, degrees left of the heading, in (-180, 180]. Panics if
    /// `i >= self.beams()` (an indexing bug in the caller).
    pub fn beam_angle_deg(&self, i: usize) -> f64 {
        self.angles_deg[i]
    }

    /// Beam `i`'s direction in NED for attitude `att` (body FRD -> NED), a unit vector. Panics
    /// if `i >= self.beams()`.
    pub fn beam_dir_ned(&self, i: usize, att: &Quat) -> Vec3 {
        let [c, s] = self.trig[i];
        att * Vec3::new(c, -s, 0.0)
    }

    /// Scans `world` from a sensor at `pos_ned` with attitude `att` (body FRD -> NED), writing
    /// into `out` (reused to avoid allocation). `rng` drives noise and dropout.
    ///
    /// Noise and dropout, applied to the exact geometric ranges: each beam first drops out with
    /// probability `dropout_prob` (one uniform draw per beam when `dropout_prob > 0`); then each
    /// remaining return gets Gaussian noise of `noise_std_m` (one normal draw per return when
    /// `noise_std_m > 0`). A noisy range below 0 reads 0; one at or beyond `range_m` reads
    /// `None`, as a real sensor reports nothing past its maximum range. Noise never turns a miss
    /// into a return.
    pub fn scan_into<R: rand::Rng>(
        &self,
        world: &World,
        pos_ned: &Vec3,
        att: &Quat,
        rng: &mut R,
        out: &mut Scan,
    ) {
        SCRATCH.with(|cell| {
            let mut guard = cell.borrow_mut();
            let (best, cand) = &mut *guard;
            self.geometric_ranges(world, pos_ned, att, best, cand);
            self.write_scan(best, rng, out);
        });
    }

    /// The reference scan: parry3d `cast_ray` per beam against [`World::parry_compound`], and
    /// the floor as a parry `HalfSpace`; no noise, no dropout. Slow (it builds the compound);
    /// it exists to prove [`Lidar::scan_into`] right.
    pub fn scan_parry_into(&self, world: &World, pos_ned: &Vec3, att: &Quat, out: &mut Scan) {
        use parry3d::math::{Isometry, Point};
        use parry3d::query::{Ray, RayCast};
        let compound = world.parry_compound();
        let floor = parry3d::shape::HalfSpace::new(-Vec3::z_axis());
        let range = self.config.range_m;
        out.max_range_m = range;
        out.beams.clear();
        for i in 0..self.beams() {
            let d = self.beam_dir_ned(i, att);
            let ray = Ray::new(Point::from(*pos_ned), d);
            let mut t = compound
                .as_ref()
                .and_then(|c| c.cast_ray(&Isometry::identity(), &ray, range, true));
            if d.z > 0.0 {
                if let Some(tf) = floor.cast_ray(&Isometry::identity(), &ray, range, true) {
                    t = Some(t.map_or(tf, |t| t.min(tf)));
                }
            }
            out.beams.push(Beam {
                angle_deg: self.angles_deg[i],
                range_m: t.filter(|t| *t < range),
            });
        }
    }

    /// Exact ranges per beam into `best` (`range_m` where nothing is hit).
    fn geometric_ranges(
        &self,
        world: &World,
        pos: &Vec3,
        att: &Quat,
        best: &mut Vec<f64>,
        cand: &mut Vec<(f64, u32)>,
    ) {
        let n = self.beams();
        let range = self.config.range_m;
        best.clear();
        best.resize(n, range);
        // `range > 0` is false for NaN too: such a config returns only misses.
        if n == 0 || range.is_nan() || range <= 0.0 {
            return;
        }
        let r = att.to_rotation_matrix();
        let (bx, by) = (
            r.matrix().column(0).into_owned(),
            r.matrix().column(1).into_owned(),
        );
        let level = bx.z.abs() < LEVEL_EPS && by.z.abs() < LEVEL_EPS;
        world.with_index(|index| {
            if level || cross2([bx.x, bx.y], [by.x, by.y]).abs() >= MIN_PLANE_PROJECTION {
                self.obstacle_major(index, pos, [&bx, &by], level, best, cand);
            } else {
                // Tilted past ~78 degrees the fan's projection degenerates: cast beam by beam.
                self.beam_major(index, pos, &bx, &by, best, cand);
            }
        });
    }

    /// Obstacle-major scan: each piece near the sensor fills only the beams inside the angular
    /// sector its footprint subtends, seen from the sensor. The beam plane's horizontal
    /// projection is an ellipse around the sensor (a circle when level), so a horizontal
    /// bearing maps to exactly one beam angle and a sector of bearings to one run of beams;
    /// a level scan then needs only the 2D cast, a tilted one the 3D cast per beam.
    fn obstacle_major(
        &self,
        index: &WorldIndex,
        pos: &Vec3,
        [bx, by]: [&Vec3; 2],
        level: bool,
        best: &mut [f64],
        cand: &mut Vec<(f64, u32)>,
    ) {
        let n = best.len();
        let range = self.config.range_m;
        let h0 = -pos.z;
        let p2 = [pos.x, pos.y];
        let (x2, y2) = ([bx.x, bx.y], [by.x, by.y]);
        // +1 when the fan turns like an upright vehicle's seen from above, -1 mirrored.
        let chir = cross2(x2, y2).signum();
        let step = std::f64::consts::TAU / n as f64;
        if !level {
            // The floor (z = 0): only a beam pointing down reaches it.
            for (b, [c, s]) in best.iter_mut().zip(&self.trig) {
                let dz = c * bx.z - s * by.z;
                if dz > 0.0 {
                    *b = b.min((h0 / dz).max(0.0));
                }
            }
        }
        // The beam angle g whose horizontal projection points along the unit vector w.
        let g_of = |w: [f64; 2]| {
            let (cx, cy) = (cross2(x2, w), cross2(y2, w));
            let lam = cy * dot2(x2, w) - cx * dot2(y2, w);
            let sg = if lam < 0.0 { -1.0 } else { 1.0 };
            (sg * cx).atan2(sg * cy)
        };
        // The run of beams (first index, count) that a sector of bearings covers.
        let sector_run = |sector: Option<Sector>| match sector {
            None => (0, n),
            Some((w_lo, w_hi)) => {
                // Increasing bearing turns the upright fan towards negative g.
                let (ga, gb) = if chir > 0.0 {
                    (g_of(w_hi), g_of(w_lo))
                } else {
                    (g_of(w_lo), g_of(w_hi))
                };
                let len = (gb - ga).rem_euclid(std::f64::consts::TAU);
                // One beam of margin on each side absorbs rounding at the sector's edges.
                let k0 = ((ga / step).floor() as i64 - 1).rem_euclid(n as i64) as usize;
                (k0, ((len / step).ceil() as usize + 3).min(n))
            }
        };
        let psi = x2[1].atan2(x2[0]);
        // Gather the pieces in range; in a crowded scene visit them nearest first, so that once
        // every beam has a return nearer than the next piece can be, the rest are skipped.
        cand.clear();
        index.any_near_indexed(p2, range, |k, q: &Prim| {
            if !level || (h0 >= 0.0 && h0 <= q.height_m) {
                let (dn, de) = (q.c[0] - p2[0], q.c[1] - p2[1]);
                cand.push((((dn * dn + de * de).sqrt() - q.bound_m).max(0.0), k));
            }
            false
        });
        let sorted = cand.len() > SORT_CANDIDATES_ABOVE;
        if sorted {
            cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        }
        let mut farthest_best = range;
        for (j, &(bound_near, k)) in cand.iter().enumerate() {
            let q = index.prim(k);
            if sorted {
                if j % 16 == 0 {
                    farthest_best = best.iter().copied().fold(0.0, f64::max);
                }
                if bound_near >= farthest_best {
                    break; // sorted: no later piece can be nearer than any beam's return
                }
            }
            let circle_run = if level && q.is_circle {
                level_circle_run(q, p2, chir, psi, step, n)
            } else {
                None
            };
            let (near, k0, count) = if let Some(run) = circle_run {
                run
            } else {
                let (near, sector) = footprint_sector(q, p2);
                let (k0, count) = sector_run(sector);
                (near, k0, count)
            };
            if near >= range {
                continue;
            }
            self.cast_run(q, pos, [bx, by], level, (k0, count, near), best);
        }
    }

    /// Casts the beams of one run (`k0`, `count`, wrapping round the fan) against piece `q`,
    /// keeping each beam's nearest return in `best`; beams whose return is already nearer
    /// than `near` (the piece's nearest possible) are skipped.
    #[inline]
    fn cast_run(
        &self,
        q: &Prim,
        pos: &Vec3,
        [bx, by]: [&Vec3; 2],
        level: bool,
        (k0, count, near): (usize, usize, f64),
        best: &mut [f64],
    ) {
        let n = best.len();
        let p2 = [pos.x, pos.y];
        let (x2, y2) = ([bx.x, bx.y], [by.x, by.y]);
        let mut i = k0;
        for _ in 0..count {
            if best[i] > near {
                let [c, s] = self.trig[i];
                if level {
                    let u = [c * x2[0] - s * y2[0], c * x2[1] - s * y2[1]];
                    if let Some((a, b)) = q.interval2(p2, u) {
                        let t = a.max(0.0);
                        if b >= t && t < best[i] {
                            best[i] = t;
                        }
                    }
                } else {
                    let d = Vec3::new(
                        c * bx.x - s * by.x,
                        c * bx.y - s * by.y,
                        c * bx.z - s * by.z,
                    );
                    if let Some(t) = q.ray_hit(pos, &d, best[i]) {
                        if t < best[i] {
                            best[i] = t;
                        }
                    }
                }
            }
            i += 1;
            if i == n {
                i = 0;
            }
        }
    }

    /// Beam-major scan for any attitude: the pieces near the sensor are gathered once, sorted
    /// by how near they can be, and each beam stops at the first piece that cannot beat its
    /// best.
    fn beam_major(
        &self,
        index: &WorldIndex,
        pos: &Vec3,
        bx: &Vec3,
        by: &Vec3,
        best: &mut [f64],
        cand: &mut Vec<(f64, u32)>,
    ) {
        let range = self.config.range_m;
        let h0 = -pos.z;
        let p2 = [pos.x, pos.y];
        cand.clear();
        index.any_near_indexed(p2, range, |k, q: &Prim| {
            let (dn, de) = (q.c[0] - p2[0], q.c[1] - p2[1]);
            let near = ((dn * dn + de * de).sqrt() - q.bound_m).max(0.0);
            cand.push((near, k));
            false
        });
        // Stable: equal `near` keep the index's (deterministic) order.
        cand.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (i, b) in best.iter_mut().enumerate() {
            let [c, s] = self.trig[i];
            let d = bx * c - by * s;
            let mut t_best = range;
            // The floor (z = 0): only a beam pointing down reaches it.
            if d.z > 0.0 {
                let tf = (h0 / d.z).max(0.0);
                if tf < t_best {
                    t_best = tf;
                }
            }
            let sh = (d.x * d.x + d.y * d.y).sqrt();
            for &(near, k) in cand.iter() {
                let q = index.prim(k);
                // A piece whose footprint starts farther (horizontally) than the best hit's
                // horizontal reach cannot be hit first; the list is sorted by `near`.
                if near > t_best * sh + 1e-9 {
                    break;
                }
                if let Some(t) = q.ray_hit(pos, &d, t_best) {
                    if t < t_best {
                        t_best = t;
                    }
                }
            }
            *b = t_best;
        }
    }

    /// Exact ranges -> `Beam`s, with dropout and noise from `rng`.
    fn write_scan<R: rand::Rng>(&self, best: &[f64], rng: &mut R, out: &mut Scan) {
        let range = self.config.range_m;
        let (p_drop, sigma) = (self.config.dropout_prob, self.config.noise_std_m);
        out.max_range_m = range;
        out.beams.clear();
        if p_drop <= 0.0 && sigma <= 0.0 {
            // The training case: exact ranges; `extend` over zipped slices skips per-push checks.
            out.beams.extend(
                best.iter()
                    .zip(&self.angles_deg)
                    .map(|(&t, &angle_deg)| Beam {
                        angle_deg,
                        range_m: (t < range).then_some(t),
                    }),
            );
            return;
        }
        out.beams.reserve(best.len());
        for (i, &t) in best.iter().enumerate() {
            let exact = (t < range).then_some(t);
            let r = match read_beam(exact, range, p_drop, sigma, rng) {
                BeamReading::Return(x) => Some(x),
                // The simulator's own dropout has always read as "nothing in range" (training
                // tables were made that way); perception treats both alike (no return).
                BeamReading::Nothing | BeamReading::Dropped => None,
            };
            out.beams.push(Beam {
                angle_deg: self.angles_deg[i],
                range_m: r,
            });
        }
    }
}
