//! The record of an ensemble table (issue 21, `meta.ensemble` of `qtable.json`): tables of one
//! design trained on different seeds, combined row by row into ONE table
//! (`crate::offline::ensemble::combine`), which then flies like any other (the same ranking,
//! `DesignTable::ranked`, and the same decision rule, `safety::choose`): flight reads nothing
//! of this record, `qavoid inspect` shows it.

/// How an ensemble combines its members' rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnsembleRule {
    Mean,
    Vote,
}

impl EnsembleRule {
    pub fn name(self) -> &'static str {
        match self {
            EnsembleRule::Mean => "mean",
            EnsembleRule::Vote => "vote",
        }
    }
}

/// One member as recorded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleMember {
    /// Its training seed.
    pub seed: u64,
    /// The file it was read from, as given.
    pub file: String,
    /// Rows it visited.
    pub visited_states: usize,
}

/// `meta.ensemble` of a combined table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleRecord {
    pub rule: EnsembleRule,
    pub members: Vec<EnsembleMember>,
}
