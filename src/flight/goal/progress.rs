//! The give-up rule of a flight to a goal: the best distance to the goal not improved by
//! `min_gain_m` within `window_s` makes the vehicle hold and say so. Pure: time is an argument.

/// What the watchdog says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// Still getting closer (or within the window).
    Ok,
    /// No gain of `min_gain_m` on the best distance for `window_s`: hold and say so.
    Stalled { best_m: f64, since_s: f64 },
}

/// "Best distance to the goal not improved by `min_gain_m` within `window_s`".
#[derive(Debug, Clone, PartialEq)]
pub struct ProgressWatchdog {
    pub window_s: f64,
    pub min_gain_m: f64,
    best_m: f64,
    best_since_s: f64,
}

impl ProgressWatchdog {
    /// `window_s` > 0 and `min_gain_m` >= 0 (the command validates its flags).
    pub fn new(window_s: f64, min_gain_m: f64, now_s: f64) -> Self {
        Self {
            window_s,
            min_gain_m,
            best_m: f64::INFINITY,
            best_since_s: now_s,
        }
    }

    /// Start over (a new waypoint, or the flight resumed after a hold).
    pub fn reset(&mut self, now_s: f64) {
        self.best_m = f64::INFINITY;
        self.best_since_s = now_s;
    }

    /// The best distance so far, metres.
    pub fn best_m(&self) -> f64 {
        self.best_m
    }

    /// Feed the current distance to the goal at `now_s`.
    pub fn update(&mut self, now_s: f64, distance_m: f64) -> Progress {
        if !distance_m.is_finite() {
            return self.verdict(now_s);
        }
        if !self.best_m.is_finite() || distance_m <= self.best_m - self.min_gain_m {
            self.best_m = distance_m;
            self.best_since_s = now_s;
        }
        self.verdict(now_s)
    }

    fn verdict(&self, now_s: f64) -> Progress {
        if now_s - self.best_since_s >= self.window_s {
            Progress::Stalled {
                best_m: self.best_m,
                since_s: self.best_since_s,
            }
        } else {
            Progress::Ok
        }
    }
}
