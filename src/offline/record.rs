//! What a run leaves behind, as plain data: a training episode's line ([`EpisodeLog`], one row
//! of `training.csv`) and a flown path ([`Trajectory`], for the Fig. 10 picture). Training and
//! evaluation write them, the figures draw them; they live apart from all three so that
//! `eval -> figures -> train -> eval` is no import circle.

/// One line of `training.csv`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EpisodeLog {
    pub episode: u32,
    /// Sum of the episode's rewards.
    pub reward: f64,
    /// Decisions taken.
    pub steps: u32,
    /// ε used in this episode.
    pub epsilon: f64,
    /// Ended by the paper's collision rule.
    pub collided: bool,
    /// Physical contact happened.
    pub contact: bool,
}

/// A flown path over the world map.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Horizontal positions, `[north_m, east_m]`, first = start.
    pub points_ne_m: Vec<[f64; 2]>,
    /// Ended by the paper's collision rule.
    pub collision: bool,
    /// Ended in physical contact.
    pub contact: bool,
    pub label: String,
    /// Where a flight to a goal was going, `[north_m, east_m]` (marked on the map).
    pub goal_ne_m: Option<[f64; 2]>,
}
