//! Lidar scan -> the paper's state (eqs. 4-6): x1, x2 (nearest return left / right, binned) and
//! x3, x4 (which zones on each side hold returns). One implementation for training, evaluation
//! and flight: it works for any beam set (the simulator's 360 1° beams, the 72 OBSTACLE_DISTANCE
//! sector centres in flight), because it classifies each beam by its angle.
//!
//! Angles are degrees from the heading, **left positive**, in (-180, 180] (SPEC "Frames").
//! Areas and zones (SPEC "State", defaults in [`PerceptionConfig`]):
//! - left area `[0, fov]`, right area `[-fov, 0]`: the 0° beam belongs to both;
//! - h1 = `[0, split)`, h2 = `[split, outer]` (left, x4); h3 = `(-split, 0]`, h4 = `[-outer, -split)`
//!   (right, x3);
//! - bins: 0 if d < bins[0], 1 if d < bins[1], 2 otherwise or when nothing returns.
//!
//! Pure code: no I/O, no time, no randomness.

use qavoid_sitl::contract::scan::Scan;

pub use crate::config::PerceptionConfig;

/// The discretised state (eqs. 4-6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct State {
    /// Distance bin of the nearest return in the left area (0, 1, 2).
    pub x1: u8,
    /// Distance bin of the nearest return in the right area (0, 1, 2).
    pub x2: u8,
    /// Right side zones h3/h4: 0 inner only, 1 outer only, 2 both, 3 neither.
    pub x3: u8,
    /// Left side zones h1/h2: 0 inner only, 1 outer only, 2 both, 3 neither.
    pub x4: u8,
}

impl State {
    /// Number of states: 3 * 3 * 4 * 4.
    pub const COUNT: usize = 144;

    /// The dense index 0..144 used by the Q-table: `((x1*3 + x2)*4 + x3)*4 + x4`.
    pub fn index(&self) -> usize {
        ((self.x1 as usize * 3 + self.x2 as usize) * 4 + self.x3 as usize) * 4 + self.x4 as usize
    }

    /// The inverse of [`State::index`]; `None` outside 0..144.
    pub fn from_index(i: usize) -> Option<State> {
        if i >= Self::COUNT {
            return None;
        }
        Some(State {
            x4: (i % 4) as u8,
            x3: (i / 4 % 4) as u8,
            x2: (i / 16 % 3) as u8,
            x1: (i / 48) as u8,
        })
    }

    /// Eq. 6: `state_id = 1000*x1 + 100*x2 + 10*x3 + x4`, what files, logs and plots show.
    pub fn id(&self) -> u32 {
        1000 * self.x1 as u32 + 100 * self.x2 as u32 + 10 * self.x3 as u32 + self.x4 as u32
    }

    /// The inverse of [`State::id`]; `None` if a digit is out of its domain.
    pub fn from_id(id: u32) -> Option<State> {
        let s = State {
            x1: (id / 1000) as u8,
            x2: (id / 100 % 10) as u8,
            x3: (id / 10 % 10) as u8,
            x4: (id % 10) as u8,
        };
        (id < 10_000 && s.x1 < 3 && s.x2 < 3 && s.x3 < 4 && s.x4 < 4).then_some(s)
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:04}", self.id())
    }
}

// Per-beam membership bits.
const LEFT: u8 = 1;
const RIGHT: u8 = 2;
const H1: u8 = 4;
const H2: u8 = 8;
const H3: u8 = 16;
const H4: u8 = 32;

/// Which areas and zones a beam at `g_deg` (left positive) belongs to.
fn classify(g_deg: f64, cfg: &PerceptionConfig) -> u8 {
    let (fov, split, outer) = (cfg.fov_deg, cfg.zone_split_deg, cfg.zone_outer_deg);
    let mut m = 0;
    if (0.0..=fov).contains(&g_deg) {
        m |= LEFT;
    }
    if (-fov..=0.0).contains(&g_deg) {
        m |= RIGHT;
    }
    if (0.0..split).contains(&g_deg) {
        m |= H1;
    }
    if (split..=outer).contains(&g_deg) {
        m |= H2;
    }
    if g_deg > -split && g_deg <= 0.0 {
        m |= H3;
    }
    if g_deg >= -outer && g_deg < -split {
        m |= H4;
    }
    m
}

/// Eq. 4 / SPEC: the distance bin of the nearest return (`None`: nothing in range -> 2).
pub fn bin(d_m: Option<f64>, cfg: &PerceptionConfig) -> u8 {
    match d_m {
        Some(d) if d < cfg.bins_m[0] => 0,
        Some(d) if d < cfg.bins_m[1] => 1,
        _ => 2,
    }
}

/// Eq. 5: the zone value from "inner zone has returns" / "outer zone has returns".
pub fn zone_value(inner: bool, outer: bool) -> u8 {
    match (inner, outer) {
        (true, false) => 0,
        (false, true) => 1,
        (true, true) => 2,
        (false, false) => 3,
    }
}

fn state_from(min_left: f64, min_right: f64, zones: u8, cfg: &PerceptionConfig) -> State {
    let opt = |d: f64| d.is_finite().then_some(d);
    State {
        x1: bin(opt(min_left), cfg),
        x2: bin(opt(min_right), cfg),
        x3: zone_value(zones & H3 != 0, zones & H4 != 0),
        x4: zone_value(zones & H1 != 0, zones & H2 != 0),
    }
}

/// The state of a scan (any beam set). A beam's return counts when its range is finite.
pub fn state_of(scan: &Scan, cfg: &PerceptionConfig) -> State {
    let (mut min_l, mut min_r, mut zones) = (f64::INFINITY, f64::INFINITY, 0u8);
    for b in &scan.beams {
        let Some(d) = b.range_m.filter(|d| d.is_finite()) else {
            continue;
        };
        let m = classify(b.angle_deg, cfg);
        if m & LEFT != 0 {
            min_l = min_l.min(d);
        }
        if m & RIGHT != 0 {
            min_r = min_r.min(d);
        }
        zones |= m;
    }
    state_from(min_l, min_r, zones, cfg)
}

/// Per-beam masks and eq. 8 weights, computed once per beam layout so that perception and the
/// reward on a 360-beam scan cost a single pass without trigonometry.
#[derive(Debug, Clone, Default)]
pub struct BeamLayout {
    angles_deg: Vec<f64>,
    masks: Vec<u8>,
    /// `w2(g)` for beams in the field of view, 0 outside.
    pub w2: Vec<f64>,
    /// Indices of the beams in the field of view (the only ones the state and D_t read).
    fov: Vec<u32>,
}

/// Everything the environment needs from one scan, from one pass over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub state: State,
    /// `D_t` of eq. 8 (see [`crate::offline::reward::view_sum`]).
    pub view_sum: f64,
    /// The nearest return over all beams (eq. 12 reads it), metres.
    pub min_range_m: Option<f64>,
}

impl BeamLayout {
    /// The layout of `scan`'s beams under `cfg`, with eq. 8's weight `w2`.
    pub fn new(scan: &Scan, cfg: &PerceptionConfig, w2: crate::config::W2) -> Self {
        let angles_deg: Vec<f64> = scan.beams.iter().map(|b| b.angle_deg).collect();
        let masks = angles_deg.iter().map(|&g| classify(g, cfg)).collect();
        let w2 = angles_deg
            .iter()
            .map(|&g| {
                if g.abs() <= cfg.fov_deg {
                    match w2 {
                        crate::config::W2::Cos => g.to_radians().cos(),
                        crate::config::W2::Uniform => 1.0,
                    }
                } else {
                    0.0
                }
            })
            .collect();
        let fov = angles_deg
            .iter()
            .enumerate()
            .filter(|(_, g)| g.abs() <= cfg.fov_deg)
            .map(|(i, _)| i as u32)
            .collect();
        Self {
            angles_deg,
            masks,
            w2,
            fov,
        }
    }

    /// The state, `D_t` and the nearest return of `scan` (which must match this layout) in one
    /// pass: the hot path of training, written without branches on the data.
    pub fn observe(&self, scan: &Scan, cfg: &PerceptionConfig) -> Observation {
        debug_assert!(self.matches(scan));
        let max = scan.max_range_m;
        let beams = &scan.beams;
        let min_all = beams
            .iter()
            .map(|b| b.range_m.unwrap_or(f64::INFINITY))
            .fold(f64::INFINITY, f64::min);
        let (mut min_l, mut min_r, mut zones, mut sum) = (f64::INFINITY, f64::INFINITY, 0u8, 0.0);
        for &i in &self.fov {
            let i = i as usize;
            let d = beams[i].range_m.unwrap_or(f64::INFINITY);
            let m = self.masks[i];
            sum += self.w2[i] * d.min(max);
            min_l = if m & LEFT != 0 { min_l.min(d) } else { min_l };
            min_r = if m & RIGHT != 0 { min_r.min(d) } else { min_r };
            zones |= m & 0u8.wrapping_sub(d.is_finite() as u8);
        }
        Observation {
            state: state_from(min_l, min_r, zones, cfg),
            view_sum: sum,
            min_range_m: min_all.is_finite().then_some(min_all),
        }
    }

    /// Whether `scan` has exactly this layout's beam angles.
    pub fn matches(&self, scan: &Scan) -> bool {
        scan.beams.len() == self.angles_deg.len()
            && scan
                .beams
                .iter()
                .zip(&self.angles_deg)
                .all(|(b, &g)| b.angle_deg == g)
    }

    /// [`state_of`] with the precomputed masks (`scan` must match this layout).
    pub fn state(&self, scan: &Scan, cfg: &PerceptionConfig) -> State {
        debug_assert!(self.matches(scan));
        let (mut min_l, mut min_r, mut zones) = (f64::INFINITY, f64::INFINITY, 0u8);
        for (b, &m) in scan.beams.iter().zip(&self.masks) {
            if let Some(d) = b.range_m {
                if m & LEFT != 0 && d < min_l {
                    min_l = d;
                }
                if m & RIGHT != 0 && d < min_r {
                    min_r = d;
                }
                if d.is_finite() {
                    zones |= m;
                }
            }
        }
        state_from(min_l, min_r, zones, cfg)
    }
}

/// The nearest return of a scan, metres (`None`: nothing in range).
pub fn min_range(scan: &Scan) -> Option<f64> {
    scan.beams
        .iter()
        .filter_map(|b| b.range_m)
        .fold(None, |m, d| Some(m.map_or(d, |m: f64| m.min(d))))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use qavoid_sitl::contract::scan::Beam;

    /// The simulator's layout: 360 beams at i degrees, wrapped to (-180, 180].
    pub(crate) fn sim_scan(returns: &[(f64, f64)]) -> Scan {
        let mut beams: Vec<Beam> = (0..360)
            .map(|i| Beam {
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                range_m: None,
            })
            .collect();
        for &(g, d) in returns {
            let i = (g.rem_euclid(360.0)).round() as usize % 360;
            beams[i].range_m = Some(d);
        }
        Scan {
            beams,
            max_range_m: 8.0,
        }
    }

    /// The flight layout: 72 sectors of 5°, each a beam at its centre (-2.5, +2.5, ...).
    fn sector_scan(returns: &[(f64, f64)]) -> Scan {
        let mut beams: Vec<Beam> = (0..72)
            .map(|i| Beam {
                angle_deg: qavoid_sitl::contract::geometry::wrap_180(2.5 + 5.0 * i as f64),
                range_m: None,
            })
            .collect();
        for &(g, d) in returns {
            let b = beams
                .iter_mut()
                .find(|b| b.angle_deg == g)
                .expect("a sector centre");
            b.range_m = Some(d);
        }
        Scan {
            beams,
            max_range_m: 8.0,
        }
    }

    fn st(scan: &Scan) -> State {
        let cfg = PerceptionConfig::default();
        let s = state_of(scan, &cfg);
        // The precomputed path must agree with the direct one on every scan tested here.
        let layout = BeamLayout::new(scan, &cfg, crate::config::W2::Cos);
        assert_eq!(layout.state(scan, &cfg), s);
        let o = layout.observe(scan, &cfg);
        assert_eq!(o.state, s);
        assert!((o.view_sum - crate::offline::reward::view_sum(scan, &layout)).abs() < 1e-9);
        assert_eq!(
            o.min_range_m,
            crate::flight::sense::perception::min_range(scan)
        );
        s
    }

    #[test]
    fn index_and_id_round_trip_over_all_144_states() {
        let mut ids = std::collections::HashSet::new();
        for i in 0..State::COUNT {
            let s = State::from_index(i).unwrap();
            assert_eq!(s.index(), i);
            assert_eq!(State::from_id(s.id()), Some(s));
            ids.insert(s.id());
        }
        assert_eq!(ids.len(), 144);
        assert_eq!(State::from_index(144), None);
        assert_eq!(State::from_id(3000), None);
        assert_eq!(State::from_id(2233).unwrap().index(), 143);
    }

    #[test]
    fn empty_scan_is_all_clear_2233() {
        // GIVEN nothing in range WHEN perceived THEN x1 = x2 = 2 (far/nothing), x3 = x4 = 3
        assert_eq!(st(&sim_scan(&[])).id(), 2233);
    }

    #[test]
    fn distance_bins_follow_eq4_borders() {
        // GIVEN one return on the left at the bin borders THEN [0,3) -> 0, [3,5.5) -> 1, >= 5.5 -> 2
        for (d, x) in [
            (1.0, 0),
            (2.999, 0),
            (3.0, 1),
            (5.499, 1),
            (5.5, 2),
            (7.9, 2),
        ] {
            let s = st(&sim_scan(&[(10.0, d)]));
            assert_eq!((s.x1, s.x2), (x, 2), "d = {d}");
        }
    }

    #[test]
    fn the_zero_beam_belongs_to_both_areas_and_to_h1_and_h3() {
        let s = st(&sim_scan(&[(0.0, 2.0)]));
        assert_eq!((s.x1, s.x2, s.x3, s.x4), (0, 0, 0, 0));
    }

    #[test]
    fn area_borders_at_75_degrees_are_inside_and_76_outside() {
        let s = st(&sim_scan(&[(75.0, 2.0), (-75.0, 4.0)]));
        assert_eq!((s.x1, s.x2), (0, 1));
        // 75° is beyond the outer zones (50°): no zone holds a return.
        assert_eq!((s.x3, s.x4), (3, 3));
        let s = st(&sim_scan(&[(76.0, 2.0), (-76.0, 2.0), (180.0, 1.5)]));
        assert_eq!(s.id(), 2233);
    }

    #[test]
    fn zone_borders_follow_eq5() {
        // left: h1 = [0, 25), h2 = [25, 50]
        assert_eq!(st(&sim_scan(&[(24.0, 7.0)])).x4, 0);
        assert_eq!(st(&sim_scan(&[(25.0, 7.0)])).x4, 1);
        assert_eq!(st(&sim_scan(&[(50.0, 7.0)])).x4, 1);
        assert_eq!(st(&sim_scan(&[(51.0, 7.0)])).x4, 3);
        assert_eq!(st(&sim_scan(&[(10.0, 7.0), (40.0, 7.0)])).x4, 2);
        // right: h3 = (-25, 0], h4 = [-50, -25)
        assert_eq!(st(&sim_scan(&[(-24.0, 7.0)])).x3, 0);
        // -25° itself is in neither h3 nor h4 (the paper's and SPEC's half-open borders leave
        // that one beam out on the right; on the left 25° belongs to h2)
        assert_eq!(st(&sim_scan(&[(-25.0, 7.0)])).x3, 3);
        assert_eq!(st(&sim_scan(&[(-26.0, 7.0)])).x3, 1);
        assert_eq!(st(&sim_scan(&[(-50.0, 7.0)])).x3, 1);
        assert_eq!(st(&sim_scan(&[(-51.0, 7.0)])).x3, 3);
        assert_eq!(st(&sim_scan(&[(-5.0, 7.0), (-30.0, 7.0)])).x3, 2);
        // left returns never touch x3, right returns never touch x4
        let s = st(&sim_scan(&[(30.0, 7.0)]));
        assert_eq!((s.x3, s.x4), (3, 1));
    }

    #[test]
    fn nearest_return_decides_each_side_separately() {
        let s = st(&sim_scan(&[
            (5.0, 6.0),
            (60.0, 2.5),
            (-40.0, 4.0),
            (-10.0, 7.0),
        ]));
        assert_eq!((s.x1, s.x2), (0, 1));
        // x3: -40° in h4 and -10° in h3 -> both (2); x4: 5° in h1, 60° in no zone -> inner (0)
        assert_eq!(s.id(), 120);
    }

    #[test]
    fn an_obstacle_on_the_left_shows_in_x1_and_x4_with_flight_sectors() {
        // GIVEN the 72-sector flight layout and returns only at +22.5° and +27.5° (left)
        let s = st(&sector_scan(&[(22.5, 2.0), (27.5, 2.2)]));
        // THEN the left side sees it (x1 = 0, x4 = both zones), the right side nothing
        assert_eq!((s.x1, s.x2, s.x3, s.x4), (0, 2, 3, 2));
        // and the sector beside 0° on the right (-2.5°) is in h3 and the right area only
        let s = st(&sector_scan(&[(-2.5, 4.0)]));
        assert_eq!((s.x1, s.x2, s.x3, s.x4), (2, 1, 0, 3));
    }

    #[test]
    fn thresholds_are_config_values() {
        let cfg = PerceptionConfig {
            bins_m: [1.5, 2.0],
            fov_deg: 30.0,
            zone_split_deg: 10.0,
            zone_outer_deg: 20.0,
        };
        let s = state_of(&sim_scan(&[(15.0, 1.8), (-40.0, 1.0)]), &cfg);
        assert_eq!((s.x1, s.x2, s.x3, s.x4), (1, 2, 3, 1));
    }

    #[test]
    fn layout_matches_only_the_same_angles() {
        let a = sim_scan(&[]);
        let l = BeamLayout::new(&a, &PerceptionConfig::default(), crate::config::W2::Cos);
        assert!(l.matches(&a));
        assert!(!l.matches(&sector_scan(&[])));
        assert!((l.w2[0] - 1.0).abs() < 1e-12);
        assert!((l.w2[60] - 0.5).abs() < 1e-12);
        assert_eq!(l.w2[76], 0.0);
    }
}
