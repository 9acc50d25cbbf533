//! What a sweep task leaves behind (`result.json`), and how a left-out family is named: read
//! by the sweep that writes them and by the report that pools them.

use crate::offline::suite::eval::SuiteRow;
use crate::offline::suite::why::WhyCounts;

/// The separator of a left-out family in a cell's name: `long-flight.without-rooms`.
pub const WITHOUT: &str = ".without-";

/// What a task left behind (`result.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskResult {
    pub cell: String,
    pub design: String,
    pub seed: u64,
    pub train_wall_s: f64,
    pub agent_steps: u64,
    pub rows: Vec<ResultRow>,
}

/// One suite row of a task.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultRow {
    pub world: String,
    pub min_gap_m: f64,
    pub budget: u32,
    pub success_rate: f64,
    pub eq12_events: u32,
    pub contacts: u32,
    pub path_per_decision_m: f64,
    /// The failures classified ([`crate::offline::suite::why`]; absent in older results).
    #[serde(default)]
    pub why: WhyCounts,
}

impl From<&SuiteRow> for ResultRow {
    fn from(r: &SuiteRow) -> Self {
        Self {
            world: r.world.clone(),
            min_gap_m: r.min_gap_m,
            budget: r.budget,
            success_rate: r.success_rate,
            eq12_events: r.eq12_events,
            contacts: r.contacts,
            path_per_decision_m: r.path_per_decision_m,
            why: r.why,
        }
    }
}
