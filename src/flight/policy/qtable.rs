//! The version-1 table file (`qtable.json` of the paper's 144 x 3, as qavoid wrote it before
//! the one table, [`crate::flight::policy::table::DesignTable`], took over): its reader, which the
//! table's loader calls for a version-1 file ([`DesignTable::from_json`]), and its writer, which
//! keeps old files reproducible for the reader's tests and tools. Nothing flies or trains a
//! [`V1Table`]: it becomes the paper design's table on load ([`DesignTable::from_v1`]).
//!
//! The file is versioned and self-describing: it carries the state-space definition it was
//! trained for (bins, areas, zones, actions), the whole config, the seed, the world (its name,
//! the path it was loaded from, and the world itself, so evaluation reproduces the training
//! world even if the file moved), and the episodes trained. Loading checks all of it and never
//! panics: every problem is a [`QTableError`] naming the file and what is wrong. The error
//! type is every table file's.
//!
//! [`DesignTable::from_json`]: crate::flight::policy::table::DesignTable::from_json
//! [`DesignTable::from_v1`]: crate::flight::policy::table::DesignTable::from_v1

use std::path::Path;

use crate::config::PaperConfig;
use crate::flight::policy::actions::{Action, ActionConfig};
use crate::flight::sense::perception::{PerceptionConfig, State};

/// The `format` field of a Q-table file.
pub const FORMAT: &str = "qavoid-qtable";
/// The version this module reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// A Q-table file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum QTableError {
    /// The file was read but is not a usable table: `message` says what is wrong and what to do.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    /// The file could not be read or written (the error names the path and says what to do).
    #[error(transparent)]
    Io(#[from] qavoid_sitl::contract::config::ConfigError),
}

/// What to do about a file that is not a table we can use.
pub(crate) const REMEDY: &str =
    "train a new table with `qavoid train`, or restore this one from a copy";

/// A JSON error in words: where, and whether the file looks cut short or damaged.
pub(crate) fn json_problem(e: &serde_json::Error) -> String {
    use serde_json::error::Category;
    match e.classify() {
        Category::Eof => {
            format!("the file ends early ({e}): it is truncated (an interrupted copy?); {REMEDY}")
        }
        Category::Syntax => format!("not valid JSON ({e}): the file is corrupted; {REMEDY}"),
        Category::Data | Category::Io => {
            format!("not a valid Q-table ({e}): the file is corrupted or edited; {REMEDY}")
        }
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> QTableError {
    QTableError::Invalid {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// What a table's rows and columns mean. Two tables are interchangeable only if these match.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpace {
    /// Number of states (144).
    pub states: usize,
    /// How a row's `state_id` is formed (eq. 6).
    pub state_id: String,
    /// Column order.
    pub actions: Vec<String>,
    /// Areas, zones and bins (eqs. 4-5), degrees left positive and metres.
    pub perception: PerceptionConfig,
    /// What an action moves (L, turn).
    pub action_geometry: ActionConfig,
}

impl StateSpace {
    /// The state space defined by a perception and action config.
    pub fn new(perception: &PerceptionConfig, actions: &ActionConfig) -> Self {
        Self {
            states: State::COUNT,
            state_id: "1000*x1 + 100*x2 + 10*x3 + x4".into(),
            actions: Action::ALL.iter().map(|a| a.name().to_string()).collect(),
            perception: perception.clone(),
            action_geometry: actions.clone(),
        }
    }
}

/// Where a table came from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableMeta {
    /// The config it was trained with.
    pub config: PaperConfig,
    /// The training seed.
    pub seed: u64,
    /// The world's name.
    pub world_name: String,
    /// The world file as it was given to the trainer.
    pub world_path: String,
    /// The world itself, as trained on (a world file's fields, as JSON; typed by
    /// [`crate::offline::provenance::world`]).
    pub world: serde_json::Value,
    /// The simulator config the environment ran (physics step and lidar noise applied; typed
    /// by [`crate::offline::provenance::sim`]).
    pub sim: serde_json::Value,
    /// Episodes actually trained (fewer than configured if interrupted).
    pub episodes: u32,
    /// Training was stopped early (Ctrl-C).
    pub interrupted: bool,
}

/// The Q-table: 144 x 3 values and visit counts, plus where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct V1Table {
    q: Vec<[f64; 3]>,
    visits: Vec<[u64; 3]>,
    /// Provenance, written into the file.
    pub meta: TableMeta,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRow {
    state_id: u32,
    /// x1..x4, for people reading the file.
    x: [u8; 4],
    /// `null` would be a non-finite value: refused on load.
    q: Vec<Option<f64>>,
    visits: Vec<u64>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    format_version: u32,
    state_space: StateSpace,
    meta: TableMeta,
    rows: Vec<FileRow>,
}

impl V1Table {
    /// A table of zeros (eq. 1: Q starts at 0).
    pub fn new(meta: TableMeta) -> Self {
        Self {
            q: vec![[0.0; 3]; State::COUNT],
            visits: vec![[0; 3]; State::COUNT],
            meta,
        }
    }

    /// The state space this table was trained for.
    pub fn state_space(&self) -> StateSpace {
        StateSpace::new(&self.meta.config.perception, &self.meta.config.actions)
    }

    pub fn q(&self, s: State, a: Action) -> f64 {
        self.q[s.index()][a.index()]
    }
    pub fn row(&self, s: State) -> &[f64; 3] {
        &self.q[s.index()]
    }
    pub fn set(&mut self, s: State, a: Action, v: f64) {
        self.q[s.index()][a.index()] = v;
    }
    pub fn visits(&self, s: State) -> &[u64; 3] {
        &self.visits[s.index()]
    }
    pub fn visit(&mut self, s: State, a: Action) {
        self.visits[s.index()][a.index()] += 1;
    }
    /// `max_a Q(s, a)`.
    pub fn max_q(&self, s: State) -> f64 {
        let r = self.row(s);
        r[0].max(r[1]).max(r[2])
    }

    /// The greedy action for flight: the best value, ties broken forward first, then left,
    /// then right (SPEC: "forward first when flying").
    pub fn greedy(&self, s: State) -> Action {
        let r = self.row(s);
        let mut best = Action::Forward;
        for a in [Action::Left, Action::Right] {
            if r[a.index()] > r[best.index()] {
                best = a;
            }
        }
        best
    }

    /// The file text (pretty JSON, deterministic).
    pub fn to_json(&self) -> String {
        let rows = (0..State::COUNT)
            .map(|i| {
                let s = State::from_index(i).expect("i < State::COUNT");
                FileRow {
                    state_id: s.id(),
                    x: [s.x1, s.x2, s.x3, s.x4],
                    q: self.q[i].iter().map(|v| Some(*v)).collect(),
                    visits: self.visits[i].to_vec(),
                }
            })
            .collect();
        let f = File {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            state_space: self.state_space(),
            meta: self.meta.clone(),
            rows,
        };
        serde_json::to_string_pretty(&f).expect("a Q-table serialises: plain numbers and strings")
            + "\n"
    }

    /// Writes the file atomically (temp file, synced, then renamed): an existing table at
    /// `path` is replaced whole or not at all, never left half-written.
    pub fn save(&self, path: &Path) -> Result<(), QTableError> {
        Ok(qavoid_sitl::contract::config::write_atomic(
            path,
            self.to_json().as_bytes(),
        )?)
    }

    /// Reads and checks a file: format, version, state space (against the config it records),
    /// shape 144 x 3, finite values.
    pub fn load(path: &Path) -> Result<V1Table, QTableError> {
        let text = qavoid_sitl::contract::config::read_text(path)?;
        Self::from_json(&text, path)
    }

    /// [`V1Table::load`], then also checks the table's state space is `expected` (the one the
    /// caller perceives with).
    pub fn load_expecting(path: &Path, expected: &StateSpace) -> Result<V1Table, QTableError> {
        let t = Self::load(path)?;
        let got = t.state_space();
        if &got != expected {
            return Err(invalid(
                path,
                format!(
                    "trained for a different state space: file has {}, in use is {}",
                    serde_json::to_string(&got).unwrap_or_default(),
                    serde_json::to_string(expected).unwrap_or_default()
                ),
            ));
        }
        Ok(t)
    }

    /// Parses file text; `path` names the file in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<V1Table, QTableError> {
        check_header(text, path)?;
        let f: File = serde_json::from_str(text).map_err(|e| invalid(path, json_problem(&e)))?;
        check_record(&f, path)?;
        let (q, visits) = read_rows(&f.rows, path)?;
        Ok(V1Table {
            q,
            visits,
            meta: f.meta,
        })
    }
}

/// The header first, so that a file of another version gets a version error rather than a
/// field error: a JSON object of this format and version.
fn check_header(text: &str, path: &Path) -> Result<(), QTableError> {
    let h: serde_json::Value =
        serde_json::from_str(text).map_err(|e| invalid(path, json_problem(&e)))?;
    let Some(h) = h.as_object() else {
        return Err(invalid(
            path,
            format!("not a Q-table: the file is JSON but not an object; {REMEDY}"),
        ));
    };
    let format = h.get("format");
    if format.and_then(|v| v.as_str()) != Some(FORMAT) {
        return Err(invalid(
            path,
            format!(
                "`format` is {}, expected {FORMAT:?}: not a qavoid Q-table file",
                format.map_or("missing".to_string(), |v| v.to_string())
            ),
        ));
    }
    let version = h.get("format_version");
    if version.and_then(|v| v.as_u64()) != Some(FORMAT_VERSION as u64) {
        return Err(invalid(
            path,
            format!(
                "`format_version` is {}; this qavoid reads version {FORMAT_VERSION} \
                 (a table written by another qavoid version: train it again with this one)",
                version.map_or("missing".to_string(), |v| v.to_string())
            ),
        ));
    }
    Ok(())
}

/// The recorded training config is valid and defines the file's state space; the world and
/// simulator records are objects.
fn check_record(f: &File, path: &Path) -> Result<(), QTableError> {
    f.meta
        .config
        .validate(path)
        .map_err(|e| invalid(path, format!("recorded config (`meta.config`): {e}")))?;
    let expected = StateSpace::new(&f.meta.config.perception, &f.meta.config.actions);
    if let Some(field) = state_space_difference(&f.state_space, &expected) {
        return Err(invalid(
            path,
            format!(
                "`state_space.{field}` does not match the config recorded in `meta.config` \
                 (this qavoid defines {} states x {} actions from it; edited by hand?); \
                 {REMEDY}",
                expected.states,
                expected.actions.len()
            ),
        ));
    }
    for (field, v) in [("meta.world", &f.meta.world), ("meta.sim", &f.meta.sim)] {
        if !v.is_object() {
            return Err(invalid(
                path,
                format!("`{field}` is {v}, expected an object (the training record); {REMEDY}"),
            ));
        }
    }
    Ok(())
}

/// One state's q values and visit counts, one per action.
type QRow = [f64; 3];
type VisitRow = [u64; 3];

/// The 144 rows in index order, each 3 finite q values and 3 visit counts.
fn read_rows(rows: &[FileRow], path: &Path) -> Result<(Vec<QRow>, Vec<VisitRow>), QTableError> {
    if rows.len() != State::COUNT {
        return Err(invalid(
            path,
            format!(
                "has {} rows, expected {} (a table is 144 states x 3 actions); {REMEDY}",
                rows.len(),
                State::COUNT
            ),
        ));
    }
    let mut q = vec![[0.0; 3]; State::COUNT];
    let mut visits = vec![[0; 3]; State::COUNT];
    for (i, r) in rows.iter().enumerate() {
        let s = State::from_index(i).expect("i < State::COUNT");
        if r.state_id != s.id() || r.x != [s.x1, s.x2, s.x3, s.x4] {
            return Err(invalid(
                path,
                format!(
                    "row {i}: state_id {} / x {:?}, expected {} (rows are in index order)",
                    r.state_id,
                    r.x,
                    s.id()
                ),
            ));
        }
        if r.q.len() != 3 || r.visits.len() != 3 {
            return Err(invalid(
                path,
                format!(
                    "row {i} (state {s}): {} q values and {} visit counts, expected 3 each \
                     (a table is 144 states x 3 actions)",
                    r.q.len(),
                    r.visits.len()
                ),
            ));
        }
        for (k, v) in r.q.iter().enumerate() {
            match v {
                Some(v) if v.is_finite() => q[i][k] = *v,
                _ => {
                    return Err(invalid(
                        path,
                        format!(
                            "row {i} (state {s}): q[{k}] is not a finite number \
                             (NaN or infinite); {REMEDY}"
                        ),
                    ))
                }
            }
            visits[i][k] = r.visits[k];
        }
    }
    Ok((q, visits))
}

/// The first field in which two state spaces differ (`None`: equal).
fn state_space_difference(got: &StateSpace, want: &StateSpace) -> Option<&'static str> {
    if got.states != want.states {
        Some("states")
    } else if got.state_id != want.state_id {
        Some("state_id")
    } else if got.actions != want.actions {
        Some("actions")
    } else if got.perception != want.perception {
        Some("perception")
    } else if got.action_geometry != want.action_geometry {
        Some("action_geometry")
    } else {
        None
    }
}

#[cfg(test)]
pub(crate) mod tests;
