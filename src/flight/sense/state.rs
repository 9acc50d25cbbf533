//! Designable state (issue 11): how a scan becomes a row of the Q-table, as a config choice.
//!
//! Two kinds, both validated and recorded in the table file:
//! - [`StateDesign::Paper`]: eqs. 4-6, the paper's 144 states ([`crate::flight::sense::perception`] computes
//!   them; the row is [`crate::flight::sense::perception::State::index`]), the default;
//! - [`StateDesign::Sectors`]: `zones` equal zones across a field of view up to 360°, each
//!   binned by its nearest return against `bins_m`; optionally a rear zone for everything
//!   outside the field of view and "which side the nearest return is on".
//!
//! Angles are degrees from the heading, **left positive** (SPEC "Frames"). Pure code.

use std::path::Path;

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::contract::scan::Scan;

use crate::flight::sense::perception::{state_of, PerceptionConfig};

/// The most states a design may have (a dense table of this many rows stays a few MB).
pub const MAX_STATES: usize = 1_000_000;

/// How a scan becomes a state.
///
/// Read by hand ([`serde::Deserialize`] below), not by serde's internally tagged enum: that
/// buffers the table and its errors lose the field's name.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StateDesign {
    /// The paper's eqs. 4-6 (144 states) with its borders.
    Paper(PerceptionConfig),
    /// Equal zones across a field of view, each binned by distance.
    Sectors(SectorState),
}

impl<'de> serde::Deserialize<'de> for StateDesign {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut t = toml::Table::deserialize(d)?;
        let kind = match t.remove("kind") {
            Some(toml::Value::String(k)) => k,
            Some(v) => {
                return Err(D::Error::custom(format!(
                    "`kind` = {v}: must be \"paper\" or \"sectors\""
                )))
            }
            None => {
                return Err(D::Error::custom(
                    "missing field `kind` (\"paper\" or \"sectors\")",
                ))
            }
        };
        // The rest read again as TOML text, so an error shows the offending line (its field).
        let text = toml::to_string(&t).map_err(D::Error::custom)?;
        let inner = |e: toml::de::Error| {
            D::Error::custom(format!(
                "state `kind = \"{kind}\"`: {}",
                e.to_string().trim_end()
            ))
        };
        match kind.as_str() {
            "paper" => toml::from_str(&text).map(StateDesign::Paper).map_err(inner),
            "sectors" => toml::from_str(&text)
                .map(StateDesign::Sectors)
                .map_err(inner),
            other => Err(D::Error::custom(format!(
                "`kind` = \"{other}\": must be \"paper\" or \"sectors\""
            ))),
        }
    }
}

impl Default for StateDesign {
    fn default() -> Self {
        StateDesign::Paper(PerceptionConfig::default())
    }
}

/// [`StateDesign::Sectors`]: zone `k` (0 = the rightmost) covers left-positive angles
/// `[-fov/2 + k*w, -fov/2 + (k+1)*w)` with `w = fov/zones` (the last zone includes its upper
/// edge); its value is the number of `bins_m` edges at or below its nearest return (0 = nearer
/// than the first edge), and `bins_m.len()` when nothing returns within the last edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectorState {
    /// Full width of the field of view, degrees, centred on the heading (up to 360).
    pub fov_deg: f64,
    /// Zones across the field of view (equal widths).
    pub zones: u32,
    /// Distance bin edges, metres, strictly increasing.
    pub bins_m: Vec<f64>,
    /// One more zone for every beam outside the field of view (the rear), binned alike.
    #[serde(default)]
    pub rear: bool,
    /// One more digit: the nearest return in the field of view (within the last edge) is on the
    /// left (angle >= 0) or the right, or there is none. Tells a symmetric scene's way out.
    #[serde(default)]
    pub nearest_side: bool,
    /// One more digit when > 0 (issue 21): which of this many equal sectors all around (sector
    /// 0 centred on the heading, counted to the left) holds the nearest return of every beam
    /// within the last edge, or none: where the danger is, finer than its side.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub nearest_bearing: u32,
    /// One more digit when not empty (issue 21): the nearest return of every beam binned by
    /// these edges, metres, increasing: finer steps near the collision distance than the zones'.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub near_bins_m: Vec<f64>,
}

/// Off features are left out of files, so a design without them reads and writes as before.
fn is_zero(v: &u32) -> bool {
    *v == 0
}

impl StateDesign {
    /// Number of states (rows of the table).
    pub fn count(&self) -> usize {
        match self {
            StateDesign::Paper(_) => crate::flight::sense::perception::State::COUNT,
            StateDesign::Sectors(s) => s.count(),
        }
    }

    /// Checks every field; `path` names the file, `prefix` the table holding the design.
    pub fn validate(&self, path: &Path, prefix: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        match self {
            StateDesign::Paper(p) => {
                // The paper's borders are validated where they live: as a PaperConfig section.
                let mut cfg = crate::config::PaperConfig::with_world("-");
                cfg.perception = p.clone();
                cfg.validate(path).map_err(|e| prefixed(e, prefix))
            }
            StateDesign::Sectors(s) => {
                c.range(&format!("{prefix}.fov_deg"), s.fov_deg, 1.0, 360.0)?;
                c.int_range(&format!("{prefix}.zones"), s.zones as u64, 1, 36)?;
                check_edges(&c, &format!("{prefix}.bins_m"), &s.bins_m, 1)?;
                c.require(
                    !(s.rear && s.fov_deg >= 360.0),
                    &format!("{prefix}.rear"),
                    1.0,
                    "a 360° field of view has no rear: set rear = false or narrow fov_deg",
                )?;
                c.int_range(
                    &format!("{prefix}.nearest_bearing"),
                    s.nearest_bearing as u64,
                    0,
                    36,
                )?;
                check_edges(&c, &format!("{prefix}.near_bins_m"), &s.near_bins_m, 0)?;
                let n = s.count_wide();
                c.require(
                    n <= MAX_STATES as u128,
                    &format!("{prefix}.zones"),
                    s.zones as f64,
                    &format!("gives {n} states; at most {MAX_STATES} (fewer zones or bin edges)"),
                )
            }
        }
    }
}

/// Bin edges: `min_len`-9 of them, each 0.01-1000 m, strictly increasing.
fn check_edges(c: &Check, field: &str, edges: &[f64], min_len: u64) -> Result<(), ConfigError> {
    c.int_range(field, edges.len() as u64, min_len, 9)?;
    for (i, w) in edges.windows(2).enumerate() {
        c.require(
            w[1] > w[0],
            &format!("{field}[{}]", i + 1),
            w[1],
            &format!("bin edges must be increasing: must be > {}", w[0]),
        )?;
    }
    for (i, &e) in edges.iter().enumerate() {
        c.range(&format!("{field}[{i}]"), e, 0.01, 1000.0)?;
    }
    Ok(())
}

/// A ConfigError from a PaperConfig check, its field renamed into the design's table.
fn prefixed(e: ConfigError, prefix: &str) -> ConfigError {
    match e {
        ConfigError::Invalid {
            path,
            field,
            value,
            allowed,
        } => ConfigError::Invalid {
            path,
            field: field.replacen("perception", prefix, 1),
            value,
            allowed,
        },
        other => other,
    }
}

impl SectorState {
    fn values(&self) -> u128 {
        self.bins_m.len() as u128 + 1
    }
    fn digits(&self) -> u32 {
        self.zones + self.rear as u32
    }
    fn count_wide(&self) -> u128 {
        let mut n: u128 = 1;
        for _ in 0..self.digits() {
            n = n.saturating_mul(self.values());
        }
        n.saturating_mul(if self.nearest_side { 3 } else { 1 })
            .saturating_mul(self.nearest_bearing as u128 + 1)
            .saturating_mul(self.near_bins_m.len() as u128 + 1)
    }
    /// Number of states: `(bins + 1)^(zones + rear) * (3 if nearest_side) * (bearing sectors
    /// + 1) * (near bins + 1)`.
    pub fn count(&self) -> usize {
        self.count_wide().min(usize::MAX as u128) as usize
    }

    /// The zone of a beam at `g_deg`: `Some(k)` in the field of view, `Some(zones)` for the
    /// rear zone, `None` when the beam is outside and there is no rear zone.
    pub fn zone_of(&self, g_deg: f64) -> Option<u32> {
        let half = self.fov_deg / 2.0;
        if g_deg.abs() <= half {
            let w = self.fov_deg / self.zones as f64;
            let k = ((g_deg + half) / w).floor().max(0.0) as u32;
            Some(k.min(self.zones - 1))
        } else if self.rear {
            Some(self.zones)
        } else {
            None
        }
    }

    /// The bin value of a nearest return (`None`: nothing in range).
    pub fn bin(&self, d_m: Option<f64>) -> u32 {
        match d_m {
            Some(d) => self.bins_m.iter().take_while(|&&e| e <= d).count() as u32,
            None => self.bins_m.len() as u32,
        }
    }
}

impl StateDesign {
    /// The row a left-right mirror image of the scene behind `row` would be read as (issue
    /// 21: training learns each transition and its mirror image, `training.mirror`). The
    /// paper's state swaps its left and right digits; a sector state reverses its zones
    /// (the rear stays), swaps the nearest return's side and mirrors its bearing sector. Exact
    /// up to a beam on a zone edge, which mirrors into the neighbouring zone's edge.
    pub fn mirror_row(&self, row: usize) -> usize {
        match self {
            StateDesign::Paper(_) => {
                let Some(s) = crate::flight::sense::perception::State::from_index(row) else {
                    return row;
                };
                crate::flight::sense::perception::State {
                    x1: s.x2,
                    x2: s.x1,
                    x3: s.x4,
                    x4: s.x3,
                }
                .index()
            }
            StateDesign::Sectors(s) => s.mirror_row(row),
        }
    }
}

impl SectorState {
    /// [`StateDesign::mirror_row`] of a sector state (the layout of [`StateEncoder::encode`]).
    fn mirror_row(&self, row: usize) -> usize {
        let mut r = row;
        let near_n = self.near_bins_m.len() + 1;
        let near = r % near_n;
        r /= near_n;
        let bearing_n = self.nearest_bearing as usize + 1;
        let mut bearing = r % bearing_n;
        r /= bearing_n;
        if bearing > 0 {
            let n = self.nearest_bearing as usize;
            bearing = 1 + (n - (bearing - 1)) % n;
        }
        let mut side = 0;
        if self.nearest_side {
            side = [0, 2, 1][r % 3];
            r /= 3;
        }
        let values = self.bins_m.len() + 1;
        // digits most significant first: zones 0..zones (0 = the rightmost), then the rear
        let mut digits: Vec<usize> = (0..self.digits())
            .map(|_| {
                let v = r % values;
                r /= values;
                v
            })
            .collect();
        digits.reverse();
        digits[..self.zones as usize].reverse();
        let mut out = digits.iter().fold(0, |acc, d| acc * values + d);
        if self.nearest_side {
            out = out * 3 + side;
        }
        out = out * bearing_n + bearing;
        out * near_n + near
    }
}

/// Turns scans into rows for one design, caching the zone of each beam of the last layout
/// seen (the simulator's 360 beams, 72 OBSTACLE_DISTANCE sectors, 8 DISTANCE_SENSOR ones).
#[derive(Debug, Clone)]
pub struct StateEncoder {
    design: StateDesign,
    angles_deg: Vec<f64>,
    zone_of_beam: Vec<Option<u32>>,
}

impl StateEncoder {
    pub fn new(design: &StateDesign) -> Self {
        Self {
            design: design.clone(),
            angles_deg: Vec::new(),
            zone_of_beam: Vec::new(),
        }
    }

    pub fn design(&self) -> &StateDesign {
        &self.design
    }

    /// The row of `scan`.
    pub fn encode(&mut self, scan: &Scan) -> usize {
        let s = match &self.design {
            StateDesign::Paper(p) => return state_of(scan, p).index(),
            StateDesign::Sectors(s) => s,
        };
        let same = scan.beams.len() == self.angles_deg.len()
            && scan
                .beams
                .iter()
                .zip(&self.angles_deg)
                .all(|(b, &g)| b.angle_deg == g);
        if !same {
            self.angles_deg = scan.beams.iter().map(|b| b.angle_deg).collect();
            self.zone_of_beam = self.angles_deg.iter().map(|&g| s.zone_of(g)).collect();
        }
        let mut nearest = [f64::INFINITY; 37];
        let mut side = (f64::INFINITY, 0u32);
        // the nearest return of every beam, and its angle
        let mut all = (f64::INFINITY, 0.0);
        for (b, z) in scan.beams.iter().zip(&self.zone_of_beam) {
            let Some(d) = b.range_m.filter(|d| d.is_finite()) else {
                continue;
            };
            if d < all.0 {
                all = (d, b.angle_deg);
            }
            let Some(z) = *z else {
                continue;
            };
            let z = z as usize;
            nearest[z] = nearest[z].min(d);
            if z < s.zones as usize && d < side.0 {
                side = (d, if b.angle_deg >= 0.0 { 1 } else { 2 });
            }
        }
        let values = s.bins_m.len() + 1;
        let mut row = 0usize;
        for &d in nearest.iter().take(s.digits() as usize) {
            row = row * values + s.bin(d.is_finite().then_some(d)) as usize;
        }
        if s.nearest_side {
            let last = s.bins_m.last().copied().unwrap_or(0.0);
            row = row * 3 + if side.0 < last { side.1 as usize } else { 0 };
        }
        if s.nearest_bearing > 0 {
            let last = s.bins_m.last().copied().unwrap_or(0.0);
            row = row * (s.nearest_bearing as usize + 1)
                + if all.0 < last {
                    1 + s.bearing_sector(all.1) as usize
                } else {
                    0
                };
        }
        if !s.near_bins_m.is_empty() {
            let v = s.near_bins_m.iter().take_while(|&&e| e <= all.0).count();
            row = row * (s.near_bins_m.len() + 1) + v;
        }
        row
    }
}

impl SectorState {
    /// The sector (of [`SectorState::nearest_bearing`]) of a left-positive angle: sector 0
    /// centred on the heading, counted to the left.
    pub fn bearing_sector(&self, g_deg: f64) -> u32 {
        let n = self.nearest_bearing.max(1);
        let w = 360.0 / n as f64;
        let a = (g_deg + w / 2.0).rem_euclid(360.0);
        ((a / w).floor() as u32).min(n - 1)
    }
}

/// A row in words, for `qavoid inspect` and logs: the paper's eq. 6 `state_id` (`0120`), or the
/// zone bins right to left, the rear bin and the side (`z:0123 r:2 s:L`).
pub fn describe_row(design: &StateDesign, row: usize) -> String {
    match design {
        StateDesign::Paper(_) => crate::flight::sense::perception::State::from_index(row)
            .map_or_else(|| format!("row {row}?"), |s| s.to_string()),
        StateDesign::Sectors(s) => {
            let values = s.bins_m.len() + 1;
            let mut r = row;
            let near = (!s.near_bins_m.is_empty()).then(|| {
                let v = r % (s.near_bins_m.len() + 1);
                r /= s.near_bins_m.len() + 1;
                v
            });
            let bearing = (s.nearest_bearing > 0).then(|| {
                let v = r % (s.nearest_bearing as usize + 1);
                r /= s.nearest_bearing as usize + 1;
                v
            });
            let side = if s.nearest_side {
                let v = r % 3;
                r /= 3;
                Some(["-", "L", "R"][v])
            } else {
                None
            };
            let mut digits: Vec<usize> = (0..s.digits())
                .map(|_| {
                    let v = r % values;
                    r /= values;
                    v
                })
                .collect();
            digits.reverse();
            let zones: String = digits[..s.zones as usize]
                .iter()
                .map(|d| char::from_digit(*d as u32, 10).unwrap_or('?'))
                .collect();
            let mut out = format!("z:{zones}");
            if s.rear {
                out.push_str(&format!(" r:{}", digits[s.zones as usize]));
            }
            if let Some(side) = side {
                out.push_str(&format!(" s:{side}"));
            }
            match bearing {
                Some(0) => out.push_str(" b:-"),
                Some(v) => out.push_str(&format!(" b:{}", v - 1)),
                None => {}
            }
            if let Some(v) = near {
                out.push_str(&format!(" n:{v}"));
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    use crate::flight::sense::perception::tests::sim_scan as scan;

    fn sectors(zones: u32, fov: f64, rear: bool, side: bool) -> StateDesign {
        StateDesign::Sectors(SectorState {
            fov_deg: fov,
            zones,
            bins_m: vec![2.0, 4.0],
            rear,
            nearest_side: side,
            nearest_bearing: 0,
            near_bins_m: vec![],
        })
    }

    #[test]
    fn the_paper_design_is_the_paper_state_index() {
        let d = StateDesign::default();
        assert_eq!(d.count(), 144);
        let mut e = StateEncoder::new(&d);
        for returns in [vec![], vec![(10.0, 2.0)], vec![(-30.0, 4.0), (5.0, 6.0)]] {
            let s = scan(&returns);
            let want = state_of(&s, &PerceptionConfig::default()).index();
            assert_eq!(e.encode(&s), want);
            assert_eq!(
                describe_row(&d, want),
                state_of(&s, &PerceptionConfig::default()).to_string()
            );
        }
    }

    #[test]
    fn zones_are_counted_from_the_right_and_binned_by_edges() {
        // GIVEN 4 zones over 180° (45° each, zone 0 = [-90, -45)), edges 2 and 4 m
        let d = sectors(4, 180.0, false, false);
        assert_eq!(d.count(), 81);
        let mut e = StateEncoder::new(&d);
        // nothing: every zone is "beyond the last edge" (2): 2222 in base 3
        assert_eq!(describe_row(&d, e.encode(&scan(&[]))), "z:2222");
        // a return at 1.0 m, 80° left -> zone 3 value 0; 3.0 m at -50° -> zone 0 value 1
        let r = e.encode(&scan(&[(80.0, 1.0), (-50.0, 3.0)]));
        assert_eq!(describe_row(&d, r), "z:1220");
        // an edge itself belongs to the upper bin; behind is outside the field of view
        assert_eq!(
            describe_row(&d, e.encode(&scan(&[(-10.0, 2.0), (180.0, 0.5)]))),
            "z:2122"
        );
    }

    #[test]
    fn rear_zone_and_nearest_side_are_extra_digits() {
        let d = sectors(2, 150.0, true, true);
        assert_eq!(d.count(), 27 * 3);
        let mut e = StateEncoder::new(&d);
        let r = e.encode(&scan(&[(170.0, 1.0), (20.0, 3.0)]));
        assert_eq!(describe_row(&d, r), "z:21 r:0 s:L");
        let r = e.encode(&scan(&[(-20.0, 1.5), (20.0, 3.0)]));
        assert_eq!(describe_row(&d, r), "z:01 r:2 s:R");
        assert_eq!(describe_row(&d, e.encode(&scan(&[]))), "z:22 r:2 s:-");
    }

    #[test]
    fn nearest_bearing_and_near_bins_are_two_more_digits() {
        // GIVEN 2 zones over the front 180°, the nearest return's bearing in 4 sectors (0 ahead,
        // 1 left, 2 behind, 3 right) and the nearest return binned at 1.4 / 1.6 m
        let mut s = SectorState {
            fov_deg: 180.0,
            zones: 2,
            bins_m: vec![2.0, 4.0],
            rear: false,
            nearest_side: false,
            nearest_bearing: 4,
            near_bins_m: vec![1.4, 1.6],
        };
        let d = StateDesign::Sectors(s.clone());
        assert_eq!(d.count(), 9 * 5 * 3);
        let mut e = StateEncoder::new(&d);
        // the nearest return behind (outside the zones) still sets both digits
        let r = e.encode(&scan(&[(175.0, 1.5), (30.0, 3.0)]));
        assert_eq!(describe_row(&d, r), "z:21 b:2 n:1");
        let r = e.encode(&scan(&[(-80.0, 1.3)]));
        assert_eq!(describe_row(&d, r), "z:02 b:3 n:0");
        // nothing within the last zone edge: no bearing; the near bin is the far one
        assert_eq!(
            describe_row(&d, e.encode(&scan(&[(0.0, 5.0)]))),
            "z:22 b:- n:2"
        );
        assert_eq!(s.bearing_sector(44.0), 0);
        assert_eq!(s.bearing_sector(46.0), 1);
        assert_eq!(s.bearing_sector(-180.0), 2);
        s.near_bins_m = vec![1.6, 1.4];
        let e = StateDesign::Sectors(s).validate(Path::new("x.toml"), "state");
        assert!(e.unwrap_err().to_string().contains("state.near_bins_m[1]"));
    }

    #[test]
    fn a_360_field_of_view_sees_behind_and_the_layout_cache_follows_the_scan() {
        let d = sectors(8, 360.0, false, false);
        let mut e = StateEncoder::new(&d);
        let a = e.encode(&scan(&[(180.0, 1.0)]));
        assert_eq!(describe_row(&d, a), "z:22222220");
        // an 8-beam layout (ArduPilot's sectors) right after: the cache is rebuilt
        let eight = Scan {
            beams: (0..8)
                .map(|k| Beam {
                    angle_deg: qavoid_sitl::contract::geometry::wrap_180(-45.0 * k as f64),
                    range_m: (k == 4).then_some(1.0),
                })
                .collect(),
            max_range_m: 8.0,
        };
        assert_eq!(e.encode(&eight), a);
    }

    #[test]
    fn a_mirrored_row_is_the_row_of_the_mirrored_scan() {
        // GIVEN scans with returns off every zone edge, and their left-right mirror images
        let mirrored = |r: &[(f64, f64)]| r.iter().map(|&(g, d)| (-g, d)).collect::<Vec<_>>();
        let scenes: [&[(f64, f64)]; 5] = [
            &[],
            &[(80.0, 1.0), (-50.0, 3.5)],
            &[(12.0, 1.5), (170.0, 2.5)],
            &[(-100.0, 0.8), (33.0, 2.9), (-7.0, 4.5)],
            &[(-160.0, 1.3), (62.0, 1.9)],
        ];
        let mut full = SectorState {
            fov_deg: 180.0,
            zones: 6,
            bins_m: vec![1.8, 3.0],
            rear: true,
            nearest_side: true,
            nearest_bearing: 8,
            near_bins_m: vec![1.4],
        };
        for d in [
            StateDesign::default(),
            sectors(6, 180.0, true, true),
            StateDesign::Sectors(full.clone()),
            {
                full.nearest_bearing = 0;
                full.rear = false;
                StateDesign::Sectors(full.clone())
            },
        ] {
            let mut e = StateEncoder::new(&d);
            for r in scenes {
                let (a, b) = (e.encode(&scan(r)), e.encode(&scan(&mirrored(r))));
                // THEN each is the other's mirror, and mirroring twice is the row itself
                assert_eq!(d.mirror_row(a), b, "{d:?} {r:?}");
                assert_eq!(d.mirror_row(b), a);
                assert_eq!(d.mirror_row(d.mirror_row(a)), a);
            }
            assert!((0..d.count()).all(|r| d.mirror_row(r) < d.count()));
        }
    }

    #[test]
    fn bad_designs_name_the_field() {
        let p = Path::new("lf.toml");
        for (d, field) in [
            (sectors(0, 180.0, false, false), "state.zones"),
            (sectors(2, 400.0, false, false), "state.fov_deg"),
            (sectors(2, 360.0, true, false), "state.rear"),
            (sectors(36, 360.0, false, false), "state.zones"),
            (
                StateDesign::Sectors(SectorState {
                    fov_deg: 90.0,
                    zones: 2,
                    bins_m: vec![3.0, 2.0],
                    rear: false,
                    nearest_side: false,
                    nearest_bearing: 0,
                    near_bins_m: vec![],
                }),
                "state.bins_m[1]",
            ),
            (
                StateDesign::Paper(PerceptionConfig {
                    fov_deg: 0.0,
                    ..PerceptionConfig::default()
                }),
                "state.fov_deg",
            ),
        ] {
            let e = d.validate(p, "state").unwrap_err().to_string();
            assert!(e.contains(field) && e.contains("lf.toml"), "{field}: {e}");
        }
    }
}
