//! The decision log's records: one JSON line per decision (time, pose, scan summary, state_id,
//! action, next pose, shield interventions). Plain data, serde.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::pose::Pose;

/// What the scan looked like at a decision, in a few numbers.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScanSummary {
    pub beams: usize,
    /// Beams with a return (the others are free).
    pub returns: usize,
    /// The nearest return, metres, and its angle (left positive, degrees).
    pub nearest_m: Option<f64>,
    pub nearest_deg: Option<f64>,
    /// The nearest return in the paper's field of view [-75°, 75°], metres.
    pub nearest_fov_m: Option<f64>,
}

impl ScanSummary {
    pub fn of(scan: &Scan) -> Self {
        let mut nearest: Option<(f64, f64)> = None;
        let mut nearest_fov: Option<f64> = None;
        let mut returns = 0;
        for b in &scan.beams {
            if let Some(r) = b.range_m {
                returns += 1;
                if nearest.is_none_or(|(n, _)| r < n) {
                    nearest = Some((r, b.angle_deg));
                }
                if b.angle_deg.abs() <= 75.0 && nearest_fov.is_none_or(|n| r < n) {
                    nearest_fov = Some(r);
                }
            }
        }
        Self {
            beams: scan.beams.len(),
            returns,
            nearest_m: nearest.map(|n| n.0),
            nearest_deg: nearest.map(|n| n.1),
            nearest_fov_m: nearest_fov,
        }
    }
}

/// One decision of the avoidance loop (stop-and-go: `next` is the pose to reach; cruise: the
/// point one decision period ahead along the commanded heading, and `speed_mps`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DecisionRecord {
    /// 1, 2, ...
    pub decision: u32,
    /// Seconds since the companion started.
    pub t_s: f64,
    pub pose: Pose,
    pub scan: ScanSummary,
    /// eq. 6: 1000 x1 + 100 x2 + 10 x3 + x4.
    pub state_id: u32,
    /// What the Q-table chose.
    pub greedy_action: &'static str,
    /// What was flown (differs when the shield or the fence overrode the table).
    pub action: &'static str,
    pub next: Pose,
    pub shield_override: bool,
    pub fence_override: bool,
    /// Shield interventions so far in the flight.
    pub shield_interventions: u32,
    /// Cruise flight: the speed commanded, m/s (after the vehicle's cap); absent in
    /// stop-and-go flight.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
}
