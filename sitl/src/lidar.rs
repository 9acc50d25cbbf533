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

use rand_distr::{Distribution, StandardNormal};

use crate::config::{Check, ConfigError};
use crate::math::{Quat, Vec3};
use crate::world::{Prim, World, WorldIndex};

/// One beam of a scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Angle from the heading, degrees, left positive, in (-180, 180].
    pub angle_deg: f64,
    /// Range to the first return, metres; `None` when nothing is within range (or dropped out).
    pub range_m: Option<f64>,
}

/// A planar scan: beams in increasing index order (for the simulator: beam `i` at `i * 360/n`
/// degrees left of the heading, wrapped to (-180, 180]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    pub beams: Vec<Beam>,
    /// Maximum range of the sensor, metres (a return is always < this).
    pub max_range_m: f64,
}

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

thread_local! {
    /// Per-thread scratch (best range per beam, candidate pieces) so a scan never allocates
    /// after the first on a thread, while `scan_into` stays `&self` and thread-safe.
    static SCRATCH: RefCell<(Vec<f64>, Vec<(f64, Prim)>)> = const { RefCell::new((Vec::new(), Vec::new())) };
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
            angles_deg.push(crate::math::wrap_180(g_deg));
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

    /// Beam `i`'s angle, degrees left of the heading, in (-180, 180].
    pub fn beam_angle_deg(&self, i: usize) -> f64 {
        self.angles_deg[i]
    }

    /// Beam `i`'s direction in NED for attitude `att` (body FRD -> NED), a unit vector.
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
        cand: &mut Vec<(f64, Prim)>,
    ) {
        let n = self.beams();
        let range = self.config.range_m;
        best.clear();
        best.resize(n, range);
        if n == 0 || !(range > 0.0) {
            return;
        }
        let r = att.to_rotation_matrix();
        let (bx, by) = (r.matrix().column(0).into_owned(), r.matrix().column(1).into_owned());
        let index = world.index();
        if bx.z.abs() < LEVEL_EPS && by.z.abs() < LEVEL_EPS {
            self.level(&index, pos, [bx.x, bx.y], [by.x, by.y], best);
        } else {
            self.tilted(&index, pos, &bx, &by, best, cand);
        }
    }

    /// A level scan, obstacle-major: each piece near the sensor (and at the beam height) fills
    /// only the beams inside the angular interval its bounding circle subtends.
    fn level(&self, index: &WorldIndex, pos: &Vec3, x2: [f64; 2], y2: [f64; 2], best: &mut [f64]) {
        let n = best.len();
        let range = self.config.range_m;
        let h0 = -pos.z;
        let p2 = [pos.x, pos.y];
        // +1 for an upright vehicle, -1 upside down (the fan is mirrored).
        let chir = (x2[0] * y2[1] - x2[1] * y2[0]).signum();
        let psi = x2[1].atan2(x2[0]);
        let step = std::f64::consts::TAU / n as f64;
        index.any_near(p2, range, |q: &Prim| {
            if !(h0 >= 0.0 && h0 <= q.height_m) {
                return false;
            }
            let (dn, de) = (q.c[0] - p2[0], q.c[1] - p2[1]);
            let dc = (dn * dn + de * de).sqrt();
            let near = dc - q.bound_m;
            let (k0, k1) = if near <= 0.0 {
                (0_i64, n as i64 - 1)
            } else {
                let g_c = chir * (psi - de.atan2(dn));
                let half = (q.bound_m / dc).asin();
                let k0 = ((g_c - half) / step).floor() as i64;
                let k1 = ((g_c + half) / step).ceil() as i64;
                if k1 - k0 + 1 >= n as i64 {
                    (0, n as i64 - 1)
                } else {
                    (k0, k1)
                }
            };
            for k in k0..=k1 {
                let i = k.rem_euclid(n as i64) as usize;
                if best[i] <= near {
                    continue; // something nearer already answers this beam
                }
                let [c, s] = self.trig[i];
                let u = [c * x2[0] - s * y2[0], c * x2[1] - s * y2[1]];
                if let Some((a, b)) = q.interval2(p2, u) {
                    let t = a.max(0.0);
                    if b >= t && t < best[i] {
                        best[i] = t;
                    }
                }
            }
            false
        });
    }

    /// A tilted scan, beam-major: the pieces near the sensor are gathered once, sorted by how
    /// near they can be, and each beam stops at the first piece that cannot beat its best.
    fn tilted(
        &self,
        index: &WorldIndex,
        pos: &Vec3,
        bx: &Vec3,
        by: &Vec3,
        best: &mut [f64],
        cand: &mut Vec<(f64, Prim)>,
    ) {
        let range = self.config.range_m;
        let h0 = -pos.z;
        let p2 = [pos.x, pos.y];
        cand.clear();
        index.any_near(p2, range, |q: &Prim| {
            let (dn, de) = (q.c[0] - p2[0], q.c[1] - p2[1]);
            let near = ((dn * dn + de * de).sqrt() - q.bound_m).max(0.0);
            cand.push((near, *q));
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
            for (near, q) in cand.iter() {
                // A piece whose footprint starts farther (horizontally) than the best hit's
                // horizontal reach cannot be hit first; the list is sorted by `near`.
                if *near > t_best * sh + 1e-9 {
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
        out.beams.reserve(best.len());
        for (i, &t) in best.iter().enumerate() {
            let mut r = if t < range { Some(t) } else { None };
            if p_drop > 0.0 && rng.random::<f64>() < p_drop {
                r = None;
            }
            if sigma > 0.0 {
                if let Some(x) = r {
                    let z: f64 = StandardNormal.sample(rng);
                    let x = x + sigma * z;
                    r = if x >= range { None } else { Some(x.max(0.0)) };
                }
            }
            out.beams.push(Beam {
                angle_deg: self.angles_deg[i],
                range_m: r,
            });
        }
    }
}
