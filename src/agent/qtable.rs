//! The Q-table (144 states x 3 actions, with visit counts) and its file format, `qtable.json`.
//!
//! The file is versioned and self-describing: it carries the state-space definition it was
//! trained for (bins, areas, zones, actions), the whole config, the seed, the world (its name,
//! the path it was loaded from, and the world itself, so evaluation reproduces the training
//! world even if the file moved), and the episodes trained. Loading checks all of it and never
//! panics: every problem is a [`QTableError`] naming the file and what is wrong.

use std::path::Path;

use qavoid_sitl::world::World;

use crate::agent::{Action, ActionConfig};
use crate::config::PaperConfig;
use crate::perception::{PerceptionConfig, State};

/// The `format` field of a Q-table file.
pub const FORMAT: &str = "qavoid-qtable";
/// The current (and only) format version.
pub const FORMAT_VERSION: u32 = 1;

/// A Q-table file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum QTableError {
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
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
    /// The world itself, as trained on.
    pub world: World,
    /// The simulator config the environment ran (physics step and lidar noise applied).
    pub sim: qavoid_sitl::sim::SimConfig,
    /// Episodes actually trained (fewer than configured if interrupted).
    pub episodes: u32,
    /// Training was stopped early (Ctrl-C).
    pub interrupted: bool,
}

/// The Q-table: 144 x 3 values and visit counts, plus where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct QTable {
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

impl QTable {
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

    /// Writes the file atomically (temp file + rename).
    pub fn save(&self, path: &Path) -> Result<(), QTableError> {
        qavoid_sitl::config::write_atomic(path, self.to_json().as_bytes())
            .map_err(|e| invalid(path, e.to_string()))
    }

    /// Reads and checks a file: format, version, state space (against the config it records),
    /// shape 144 x 3, finite values.
    pub fn load(path: &Path) -> Result<QTable, QTableError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| invalid(path, format!("cannot read: {e}")))?;
        Self::from_json(&text, path)
    }

    /// [`QTable::load`], then also checks the table's state space is `expected` (the one the
    /// caller perceives with).
    pub fn load_expecting(path: &Path, expected: &StateSpace) -> Result<QTable, QTableError> {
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
    pub fn from_json(text: &str, path: &Path) -> Result<QTable, QTableError> {
        // The header first, so that a file of another version gets a version error rather than
        // a field error.
        #[derive(serde::Deserialize)]
        struct Header {
            format: Option<String>,
            format_version: Option<u32>,
        }
        let h: Header = serde_json::from_str(text)
            .map_err(|e| invalid(path, format!("not a Q-table JSON file: {e}")))?;
        if h.format.as_deref() != Some(FORMAT) {
            return Err(invalid(
                path,
                format!("`format` is {:?}, expected {FORMAT:?}", h.format),
            ));
        }
        if h.format_version != Some(FORMAT_VERSION) {
            return Err(invalid(
                path,
                format!(
                    "`format_version` is {:?}; this qavoid reads version {FORMAT_VERSION}",
                    h.format_version
                ),
            ));
        }
        let f: File = serde_json::from_str(text)
            .map_err(|e| invalid(path, format!("malformed Q-table: {e}")))?;
        let expected = StateSpace::new(&f.meta.config.perception, &f.meta.config.actions);
        if f.state_space != expected {
            return Err(invalid(
                path,
                "`state_space` does not match the config recorded in `meta.config` \
                 (edited by hand?)",
            ));
        }
        f.meta
            .config
            .validate(path)
            .map_err(|e| invalid(path, format!("recorded config: {e}")))?;
        if f.rows.len() != State::COUNT {
            return Err(invalid(
                path,
                format!(
                    "has {} rows, expected {} (144 x 3)",
                    f.rows.len(),
                    State::COUNT
                ),
            ));
        }
        let mut q = vec![[0.0; 3]; State::COUNT];
        let mut visits = vec![[0; 3]; State::COUNT];
        for (i, r) in f.rows.iter().enumerate() {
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
                        "row {i} (state {s}): {} q values and {} visit counts, expected 3 each",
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
                            format!("row {i} (state {s}): q[{k}] is not a finite number"),
                        ))
                    }
                }
                visits[i][k] = r.visits[k];
            }
        }
        Ok(QTable {
            q,
            visits,
            meta: f.meta,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use qavoid_sitl::world::Rect;

    pub(crate) fn meta() -> TableMeta {
        let r = Rect {
            north_min_m: -5.0,
            north_max_m: 5.0,
            east_min_m: -5.0,
            east_max_m: 5.0,
        };
        TableMeta {
            config: PaperConfig::with_world("w.toml"),
            seed: 7,
            world_name: "test".into(),
            world_path: "w.toml".into(),
            world: World::new("test", 2.0, r, r, vec![]),
            sim: qavoid_sitl::sim::SimConfig::default(),
            episodes: 3,
            interrupted: false,
        }
    }

    fn table() -> QTable {
        let mut t = QTable::new(meta());
        let s = State::from_id(1023).unwrap();
        t.set(s, Action::Left, 0.1 + 0.2);
        t.set(s, Action::Right, -1e-300);
        t.visit(s, Action::Left);
        t
    }

    #[test]
    fn save_load_round_trips_bit_for_bit() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("q.json");
        let t = table();
        t.save(&p).unwrap();
        let u = QTable::load(&p).unwrap();
        assert_eq!(t, u);
        assert_eq!(u.visits(State::from_id(1023).unwrap()), &[0, 1, 0]);
    }

    #[test]
    fn greedy_breaks_ties_forward_first() {
        let mut t = QTable::new(meta());
        let s = State::from_index(0).unwrap();
        assert_eq!(t.greedy(s), Action::Forward);
        t.set(s, Action::Left, 1.0);
        t.set(s, Action::Right, 1.0);
        assert_eq!(t.greedy(s), Action::Left);
        t.set(s, Action::Forward, 1.0);
        assert_eq!(t.greedy(s), Action::Forward);
    }

    fn err_of(text: &str) -> String {
        QTable::from_json(text, Path::new("bad.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_files_are_errors_naming_the_file_and_the_problem() {
        let good = table().to_json();
        assert!(err_of("{").contains("bad.json"));
        assert!(
            err_of(&good.replace("\"format_version\": 1", "\"format_version\": 9"))
                .contains("format_version")
        );
        // a non-finite value (serde_json writes NaN as null)
        let v = good.replacen("0.30000000000000004", "null", 1);
        assert!(err_of(&v).contains("not a finite number"), "{}", err_of(&v));
        // a missing row
        let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
        j["rows"].as_array_mut().unwrap().pop();
        assert!(err_of(&j.to_string()).contains("143 rows"));
        // a short row
        let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
        j["rows"][3]["q"].as_array_mut().unwrap().pop();
        assert!(err_of(&j.to_string()).contains("expected 3"));
        // a state space that does not match its config
        let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
        j["state_space"]["perception"]["bins_m"][0] = 2.0.into();
        assert!(err_of(&j.to_string()).contains("state_space"));
    }

    #[test]
    fn load_expecting_refuses_another_state_space() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("q.json");
        table().save(&p).unwrap();
        let other = PerceptionConfig {
            bins_m: [2.0, 4.0],
            ..PerceptionConfig::default()
        };
        let e = QTable::load_expecting(&p, &StateSpace::new(&other, &ActionConfig::default()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("different state space"), "{e}");
        let same = StateSpace::new(&PerceptionConfig::default(), &ActionConfig::default());
        assert!(QTable::load_expecting(&p, &same).is_ok());
        let e = QTable::load(&d.path().join("missing.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing.json") && e.contains("cannot read"),
            "{e}"
        );
    }
}
