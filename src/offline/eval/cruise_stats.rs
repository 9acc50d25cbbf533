//! What limits a cruise flight, counted (issue 19): how the decisions went (the table's pick
//! flown, a slower level, a brake), where the time went (hovering, slow, at cruise), and where
//! the path went (the straight line, the detour around obstacles, the weaving about the
//! detour), and for a contact what the brake saw at the last decision. Summed over flights by
//! [`CruiseStats::add`]; `qavoid eval --goals` prints it beside each cruise row. Offline only.

/// Speed bins of [`CruiseStats::time_at_speed_s`], m/s: below 0.5 (hovering), 0.5-1.5,
/// 1.5-2.5, 2.5-3.5, 3.5 and more.
pub const SPEED_BINS_MPS: [f64; 4] = [0.5, 1.5, 2.5, 3.5];

/// The weave of a path is measured against the path resampled every this many seconds: what
/// a 1 s average of the position flies (a turning circle or a zigzag shorter than that is
/// weave; a way around a post is detour).
pub const SMOOTH_S: f64 = 1.0;

/// The counts of one or more cruise flights.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct CruiseStats {
    pub flights: u32,
    pub decisions: u32,
    /// Decisions where the way the vehicle was moving was blocked at its speed (full brake).
    pub braking: u32,
    /// Decisions where every candidate was refused (the brake command flown, not braking).
    pub all_refused: u32,
    /// Decisions where the rules flew something other than the table's pick.
    pub overridden: u32,
    /// Decisions where the table's pick at the top speed was refused because the lidar could
    /// not see its corridor's length (a tilted vehicle), and because a return lay in it.
    pub top_refused_sight: u32,
    pub top_refused_return: u32,
    /// Decisions flying each speed level (fastest first; the brake not counted).
    pub level_flown: Vec<u32>,
    /// Decisions where the table's pick was each speed level.
    pub level_picked: Vec<u32>,
    /// Seconds of vehicle time with the true ground speed in each of the bins of
    /// [`SPEED_BINS_MPS`] (one more bin than bounds).
    pub time_at_speed_s: [f64; 5],
    /// Horizontal path flown, its 1 s-resampled length, and the straight lines, metres
    /// (over every flight): `path - smooth` is weave, `smooth - straight` detour.
    pub path_m: f64,
    pub smooth_m: f64,
    pub straight_m: f64,
    /// Sum of the commanded heading changes, degrees (how much the flights turn).
    pub turned_deg: f64,
    /// What each contact looked like at the last decisions before it (oldest first).
    pub contacts: Vec<Vec<ContactNote>>,
}

/// A decision before a contact, as it saw the way (`speed_mps`: at the contact, on the last).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactNote {
    /// True ground speed at the contact, m/s.
    pub speed_mps: f64,
    /// Speed at the decision, m/s.
    pub decision_speed_mps: f64,
    /// The direction of travel then, body frame degrees left positive (`None`: hovering).
    pub travel_deg: Option<f64>,
    /// The vehicle's tilt then (roll and pitch together), degrees: a tilted lidar sees less.
    pub tilt_deg: f64,
    /// Beams of the delivered scan with a return.
    pub returns: u32,
    /// The last decision braked (the way ahead blocked).
    pub braking: bool,
    /// The command's heading change from the travel, degrees left positive.
    pub turn_deg: f64,
    /// The commanded speed, m/s.
    pub command_mps: f64,
    /// The nearest return of that decision's scan, `(range_m, angle_deg)` body frame.
    pub nearest: Option<(f64, f64)>,
    /// The true distance from the body's centre to the nearest obstacle surface at the
    /// decision, metres.
    pub clearance_m: f64,
}

impl CruiseStats {
    /// Empty counts for a design with `levels` speed levels.
    pub fn new(levels: usize) -> Self {
        Self {
            level_flown: vec![0; levels],
            level_picked: vec![0; levels],
            ..Self::default()
        }
    }

    /// One true-speed sample lasting `dt_s`.
    pub fn sample(&mut self, speed_mps: f64, dt_s: f64) {
        let bin = SPEED_BINS_MPS
            .iter()
            .position(|&b| speed_mps < b)
            .unwrap_or(SPEED_BINS_MPS.len());
        self.time_at_speed_s[bin] += dt_s;
    }

    /// The path of one flight (positions every `dt_s`) and its straight line.
    pub fn path(&mut self, ne_m: &[[f64; 2]], dt_s: f64, straight_m: f64) {
        self.path_m += length(ne_m.iter());
        let every = ((SMOOTH_S / dt_s).round() as usize).max(1);
        let mut smooth: Vec<&[f64; 2]> = ne_m.iter().step_by(every).collect();
        if let Some(last) = ne_m.last() {
            smooth.push(last);
        }
        self.smooth_m += length(smooth.into_iter());
        self.straight_m += straight_m;
    }

    /// Sums another flight's (or world's) counts into these.
    pub fn add(&mut self, o: &CruiseStats) {
        self.flights += o.flights;
        self.decisions += o.decisions;
        self.braking += o.braking;
        self.all_refused += o.all_refused;
        self.overridden += o.overridden;
        self.top_refused_sight += o.top_refused_sight;
        self.top_refused_return += o.top_refused_return;
        add_counts(&mut self.level_flown, &o.level_flown);
        add_counts(&mut self.level_picked, &o.level_picked);
        for (a, b) in self.time_at_speed_s.iter_mut().zip(o.time_at_speed_s) {
            *a += b;
        }
        self.path_m += o.path_m;
        self.smooth_m += o.smooth_m;
        self.straight_m += o.straight_m;
        self.turned_deg += o.turned_deg;
        self.contacts.extend_from_slice(&o.contacts);
    }

    /// One line for the goal table's text output.
    pub fn summary(&self) -> String {
        let d = self.decisions.max(1) as f64;
        let t: f64 = self.time_at_speed_s.iter().sum::<f64>().max(1e-9);
        let share = |v: f64, of: f64| format!("{:.0}%", 100.0 * v / of.max(1e-9));
        let levels = |c: &[u32]| {
            c.iter()
                .map(|&n| share(n as f64, d))
                .collect::<Vec<_>>()
                .join("/")
        };
        format!(
            "{} decisions: braking {}, all refused {}, overridden {}; top speed refused: unseen {}, \
             a return {}; levels picked {}, flown {}; \
             time <0.5|<1.5|<2.5|<3.5|more m/s: {}; path {:.2} x straight = detour {:.2} + weave \
             {:.2}; turned {:.0} deg/m; contacts {}",
            self.decisions,
            share(self.braking as f64, d),
            share(self.all_refused as f64, d),
            share(self.overridden as f64, d),
            share(self.top_refused_sight as f64, d),
            share(self.top_refused_return as f64, d),
            levels(&self.level_picked),
            levels(&self.level_flown),
            self.time_at_speed_s
                .iter()
                .map(|&s| share(s, t))
                .collect::<Vec<_>>()
                .join("|"),
            self.path_m / self.straight_m.max(1e-9),
            (self.smooth_m - self.straight_m) / self.straight_m.max(1e-9),
            (self.path_m - self.smooth_m) / self.straight_m.max(1e-9),
            self.turned_deg / self.path_m.max(1e-9),
            self.contacts.len(),
        )
    }
}

fn add_counts(a: &mut Vec<u32>, b: &[u32]) {
    if a.len() < b.len() {
        a.resize(b.len(), 0);
    }
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

fn length<'a>(mut it: impl Iterator<Item = &'a [f64; 2]>) -> f64 {
    let Some(mut last) = it.next() else {
        return 0.0;
    };
    let mut s = 0.0;
    for p in it {
        s += (p[0] - last[0]).hypot(p[1] - last[1]);
        last = p;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zigzag_is_weave_and_a_dogleg_is_detour() {
        // 10 m north in 0.1 s steps, weaving 0.2 m east and back every 0.2 s
        let zig: Vec<[f64; 2]> = (0..=100)
            .map(|i| [0.1 * i as f64, if i % 2 == 1 { 0.2 } else { 0.0 }])
            .collect();
        let mut s = CruiseStats::new(2);
        s.path(&zig, 0.1, 10.0);
        assert!(s.path_m > 20.0 && (s.smooth_m - 10.0).abs() < 1e-9, "{s:?}");
        // a dogleg: 5 m east then 5 m north, sampled at 0.1 s: detour, no weave
        let dog: Vec<[f64; 2]> = (0..=50)
            .map(|i| [0.0, 0.1 * i as f64])
            .chain((1..=50).map(|i| [0.1 * i as f64, 5.0]))
            .collect();
        let mut d = CruiseStats::new(2);
        d.path(&dog, 0.1, 50f64.sqrt());
        assert!((d.path_m - 10.0).abs() < 1e-9 && (d.smooth_m - 10.0).abs() < 1e-9);
        s.add(&d);
        assert_eq!(s.level_flown.len(), 2);
        s.sample(0.2, 1.0);
        s.sample(4.0, 2.0);
        assert_eq!(s.time_at_speed_s, [1.0, 0.0, 0.0, 0.0, 2.0]);
        assert!(s.summary().contains("33%|0%|0%|0%|67%"), "{}", s.summary());
    }
}
