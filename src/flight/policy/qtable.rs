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
        // The header first, so that a file of another version gets a version error rather than
        // a field error.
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
        let f: File = serde_json::from_str(text).map_err(|e| invalid(path, json_problem(&e)))?;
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
        if f.rows.len() != State::COUNT {
            return Err(invalid(
                path,
                format!(
                    "has {} rows, expected {} (a table is 144 states x 3 actions); {REMEDY}",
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
        Ok(V1Table {
            q,
            visits,
            meta: f.meta,
        })
    }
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
pub(crate) mod tests {
    use super::*;
    use qavoid_sitl::world::{Rect, World};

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
            world: crate::offline::provenance::record(&World::new("test", 2.0, r, r, vec![])),
            sim: crate::offline::provenance::record(&qavoid_sitl::sim::SimConfig::default()),
            episodes: 3,
            interrupted: false,
        }
    }

    fn table() -> V1Table {
        let mut t = V1Table::new(meta());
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
        let u = V1Table::load(&p).unwrap();
        assert_eq!(t, u);
        assert_eq!(u.visits(State::from_id(1023).unwrap()), &[0, 1, 0]);
    }

    #[test]
    fn greedy_breaks_ties_forward_first() {
        let mut t = V1Table::new(meta());
        let s = State::from_index(0).unwrap();
        assert_eq!(t.greedy(s), Action::Forward);
        t.set(s, Action::Left, 1.0);
        t.set(s, Action::Right, 1.0);
        assert_eq!(t.greedy(s), Action::Left);
        t.set(s, Action::Forward, 1.0);
        assert_eq!(t.greedy(s), Action::Forward);
    }

    fn err_of(text: &str) -> String {
        V1Table::from_json(text, Path::new("bad.json"))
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
        let e = V1Table::load_expecting(&p, &StateSpace::new(&other, &ActionConfig::default()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("different state space"), "{e}");
        let same = StateSpace::new(&PerceptionConfig::default(), &ActionConfig::default());
        assert!(V1Table::load_expecting(&p, &same).is_ok());
        let e = V1Table::load(&d.path().join("missing.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing.json") && e.contains("cannot read"),
            "{e}"
        );
    }

    /// Every problem a bad table file has must come back as an error naming the file.
    fn assert_refused(text: &str, what: &str, needle: &str) {
        match V1Table::from_json(text, Path::new("bad.json")) {
            Ok(_) => panic!("{what}: accepted"),
            Err(e) => {
                let e = e.to_string();
                assert!(e.starts_with("bad.json: "), "{what}: {e}");
                assert!(e.contains(needle), "{what}: expected {needle:?} in: {e}");
            }
        }
    }

    fn edited(good: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut j: serde_json::Value = serde_json::from_str(good).unwrap();
        edit(&mut j);
        j.to_string()
    }

    #[test]
    fn a_truncated_table_is_refused_at_every_length() {
        // GIVEN a good table cut short anywhere before its closing brace
        let good = table().to_json();
        let end = good.rfind('}').unwrap();
        let mut cuts: Vec<usize> = (0..end).step_by(97).collect();
        cuts.extend([1, end - 1, end]);
        for cut in cuts {
            if !good.is_char_boundary(cut) {
                continue;
            }
            // THEN it is refused as truncated (or not JSON at all when nothing is left)
            let needle = if good[..cut].trim().is_empty() {
                "ends early"
            } else {
                "truncated"
            };
            assert_refused(&good[..cut], &format!("cut at {cut}"), needle);
        }
    }

    #[test]
    fn a_corrupted_table_never_panics_and_never_loads_bad_values() {
        // GIVEN a good table with one byte changed at 400 seeded positions, to 4 kinds of
        // garbage
        use rand::{Rng, SeedableRng};
        let good = table().to_json().into_bytes();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut refused = 0;
        for n in 0..400 {
            let mut b = good.clone();
            let at = rng.random_range(0..b.len());
            b[at] = [b'x', b'9', b'"', b'{'][n % 4];
            let text = String::from_utf8(b).unwrap();
            // THEN it is refused naming the file, or (a digit changed into a digit) loads as a
            // valid table: finite values, the state space its config defines
            match V1Table::from_json(&text, Path::new("bad.json")) {
                Err(e) => {
                    refused += 1;
                    assert!(e.to_string().starts_with("bad.json: "), "{e}");
                }
                Ok(t) => {
                    for i in 0..State::COUNT {
                        let s = State::from_index(i).unwrap();
                        assert!(t.row(s).iter().all(|v| v.is_finite()));
                    }
                    assert!(t.meta.config.validate(Path::new("x")).is_ok());
                    assert!(t.meta.world.is_object() && t.meta.sim.is_object());
                }
            }
        }
        assert!(refused > 200, "only {refused} of 400 refused");
    }

    #[test]
    fn a_table_of_another_format_or_version_is_refused_naming_the_field() {
        let good = table().to_json();
        for (what, edit, needle) in [
            ("version 2", serde_json::json!(2), "`format_version` is 2"),
            ("version 0", serde_json::json!(0), "`format_version` is 0"),
            ("version \"1\"", serde_json::json!("1"), "reads version 1"),
            (
                "version -1",
                serde_json::json!(-1),
                "`format_version` is -1",
            ),
        ] {
            let t = edited(&good, |j| j["format_version"] = edit);
            assert_refused(&t, what, needle);
        }
        let t = edited(&good, |j| {
            j.as_object_mut().unwrap().remove("format_version");
        });
        assert_refused(&t, "no version", "`format_version` is missing");
        let t = edited(&good, |j| j["format"] = "qavoid-world".into());
        assert_refused(&t, "another format", "not a qavoid Q-table");
        assert_refused("[1, 2, 3]", "an array", "not an object");
        assert_refused("name = \"paper\"\n", "a TOML file", "not valid JSON");
        let t = edited(&good, |j| j["colour"] = "blue".into());
        assert_refused(&t, "an unknown field", "colour");
    }

    #[test]
    fn a_table_of_another_shape_is_refused() {
        let good = table().to_json();
        // 143 x 3 and 145 x 3
        let t = edited(&good, |j| {
            j["rows"].as_array_mut().unwrap().pop();
        });
        assert_refused(&t, "143 x 3", "has 143 rows, expected 144");
        let t = edited(&good, |j| {
            let r = j["rows"][0].clone();
            j["rows"].as_array_mut().unwrap().push(r);
        });
        assert_refused(&t, "145 x 3", "has 145 rows");
        // 144 x 4 and 144 x 2: every row, or just one
        let t = edited(&good, |j| {
            for r in j["rows"].as_array_mut().unwrap() {
                r["q"].as_array_mut().unwrap().push(0.0.into());
                r["visits"].as_array_mut().unwrap().push(0.into());
            }
        });
        assert_refused(&t, "144 x 4", "row 0 (state 0000): 4 q values");
        let t = edited(&good, |j| {
            j["rows"][77]["q"].as_array_mut().unwrap().pop();
        });
        assert_refused(&t, "one row of 2", "row 77");
        let t = edited(&good, |j| {
            j["rows"][5]["visits"]
                .as_array_mut()
                .unwrap()
                .push(1.into());
        });
        assert_refused(&t, "4 visit counts", "4 visit counts");
        // rows swapped, a state id changed, no rows at all
        let t = edited(&good, |j| j["rows"].as_array_mut().unwrap().swap(3, 4));
        assert_refused(&t, "rows swapped", "row 3");
        let t = edited(&good, |j| j["rows"][9]["state_id"] = 9999.into());
        assert_refused(&t, "state id", "state_id 9999");
        let t = edited(&good, |j| j["rows"] = serde_json::json!([]));
        assert_refused(&t, "no rows", "has 0 rows");
        // a state space that claims 143 states or 4 actions
        let t = edited(&good, |j| j["state_space"]["states"] = 143.into());
        assert_refused(&t, "states = 143", "`state_space.states`");
        let t = edited(&good, |j| {
            j["state_space"]["actions"]
                .as_array_mut()
                .unwrap()
                .push("up".into())
        });
        assert_refused(&t, "4 actions", "`state_space.actions`");
    }

    #[test]
    fn non_finite_and_mistyped_values_are_refused() {
        let good = table().to_json();
        // NaN is written by JSON libraries as null, infinity as an overflowing literal or a
        // bare word
        let row = good.find("0.30000000000000004").unwrap();
        for (bad, needle) in [
            ("null", "not a finite number"),
            ("1e999", "number out of range"),
            ("-1e999", "number out of range"),
            ("NaN", "not valid JSON"),
            ("Infinity", "not valid JSON"),
            ("\"0.3\"", "not a valid Q-table"),
        ] {
            let t = format!("{}{bad}{}", &good[..row], &good[row + 19..]);
            assert_refused(&t, bad, needle);
        }
        // a negative or fractional visit count
        let t = edited(&good, |j| j["rows"][2]["visits"][0] = (-1).into());
        assert_refused(&t, "visits -1", "not a valid Q-table");
        let t = edited(&good, |j| j["rows"][2]["visits"][0] = 0.5.into());
        assert_refused(&t, "visits 0.5", "not a valid Q-table");
    }

    #[test]
    fn a_recorded_config_world_or_simulator_out_of_range_is_refused() {
        let good = table().to_json();
        let t = edited(&good, |j| {
            j["meta"]["config"]["training"]["alpha"] = 7.into()
        });
        assert_refused(&t, "alpha", "training.alpha");
        // the training record must be one (its values are `provenance`'s to check)
        let t = edited(&good, |j| j["meta"]["world"] = 3.into());
        assert_refused(&t, "world not an object", "`meta.world`");
        let t = edited(&good, |j| j["meta"]["sim"] = "x".into());
        assert_refused(&t, "sim not an object", "`meta.sim`");
        // bins changed in both places alike are a valid other state space, caught only by
        // `load_expecting` (tested above); changed in one place they are refused
        let t = edited(&good, |j| {
            j["state_space"]["perception"]["bins_m"][0] = 2.0.into()
        });
        assert_refused(&t, "bins", "`state_space.perception`");
    }

    #[test]
    fn unreadable_table_paths_name_the_file() {
        let d = tempfile::tempdir().unwrap();
        let e = V1Table::load(d.path()).unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        let p = d.path().join("bin.json");
        std::fs::write(&p, [0x7b, 0xff, 0x00, 0x7d]).unwrap();
        let e = V1Table::load(&p).unwrap_err().to_string();
        assert!(e.contains("bin.json") && e.contains("not UTF-8"), "{e}");
    }

    #[test]
    fn a_failing_save_keeps_the_good_table() {
        // GIVEN a good table on disk
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("q.json");
        table().save(&p).unwrap();
        let before = std::fs::read(&p).unwrap();
        // WHEN a save to a path under that file fails (a file is in the way of the directory)
        let e = V1Table::new(meta())
            .save(&p.join("nested.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nested.json"), "{e}");
        // AND a save is interrupted half-way (the writer fails after writing part)
        let r = qavoid_sitl::contract::config::write_atomic_with(&p, |tmp| {
            std::fs::write(tmp, &before[..before.len() / 2])?;
            Err::<(), _>(std::io::Error::other("interrupted"))
        });
        assert!(r.is_err());
        // THEN the good table is still there, whole, and nothing else is left beside it
        assert_eq!(std::fs::read(&p).unwrap(), before);
        assert!(V1Table::load(&p).is_ok());
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }
}
