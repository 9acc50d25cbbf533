//! THE table: the values and visit counts of a [`Design`]'s states x actions (the paper's
//! 144 x 3 is the default design), and its file, `qtable.json` format version 2
//! (self-describing: the design, the training config, the seed, the worlds, and the world
//! itself when trained on one world file; only visited rows are written). Every trainer writes
//! it and everything that flies or evaluates reads it. Version 1 files (the paper's table as
//! qavoid wrote it before, [`crate::flight::policy::qtable`]) load too, as the paper design with the
//! same decisions and the same record. Loading never panics: every problem is a
//! [`QTableError`] naming the file.

use std::path::Path;

use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::ensemble::EnsembleRecord;
use crate::flight::policy::qtable::QTableError;
use crate::flight::policy::qtable::{V1Table, FORMAT, FORMAT_VERSION};
use crate::flight::policy::spec::Design;
use crate::flight::sense::sensor::SensorLayout;
use crate::flight::sense::state::StateDesign;

/// The format version this module writes.
pub const DESIGN_FORMAT_VERSION: u32 = 2;

/// Where a table came from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignMeta {
    /// What the rows, columns and inputs mean: all that flight reads of the record.
    pub design: Design,
    /// The rest of the training config (no `design`: that is the field above), as the
    /// trainer recorded it; typed by [`crate::offline::provenance::design_config`].
    pub config: serde_json::Value,
    /// The vehicle / simulator config the environment ran, as recorded; typed by
    /// [`crate::offline::provenance::sim`].
    pub sim: serde_json::Value,
    pub seed: u64,
    /// Episodes trained.
    pub episodes: u32,
    pub interrupted: bool,
    /// Names of the training worlds (for provenance; the config names how to rebuild them).
    pub worlds: Vec<String>,
    /// The world itself, when the table was trained on one world file (the paper's protocol:
    /// evaluation then flies that world even if the file has moved or changed); typed by
    /// [`crate::offline::provenance::world`]. `None` for tables trained over generated worlds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<serde_json::Value>,
    /// Set when the table combines tables of several seeds (issue 21,
    /// [`crate::flight::policy::ensemble`]): its rule and members.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<EnsembleRecord>,
}

/// The table.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignTable {
    q: Vec<f64>,
    visits: Vec<u64>,
    actions: usize,
    pub meta: DesignMeta,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRow {
    row: usize,
    /// The row in words ([`crate::flight::sense::state::describe_row`]), for people.
    state: String,
    q: Vec<Option<f64>>,
    visits: Vec<u64>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    format_version: u32,
    states: usize,
    actions: Vec<String>,
    meta: DesignMeta,
    rows: Vec<FileRow>,
}

fn invalid(path: &Path, message: impl Into<String>) -> QTableError {
    QTableError::Invalid {
        path: path.display().to_string(),
        message: message.into(),
    }
}

impl DesignTable {
    /// Zeros for the design in `meta.design`.
    pub fn new(meta: DesignMeta) -> Self {
        let states = meta.design.rows();
        let actions = meta.design.columns();
        Self {
            q: vec![0.0; states * actions],
            visits: vec![0; states * actions],
            actions,
            meta,
        }
    }

    pub fn design(&self) -> &Design {
        &self.meta.design
    }
    pub fn states(&self) -> usize {
        self.q.len() / self.actions.max(1)
    }
    pub fn actions(&self) -> usize {
        self.actions
    }
    pub fn row(&self, s: usize) -> &[f64] {
        &self.q[s * self.actions..(s + 1) * self.actions]
    }
    pub fn visits(&self, s: usize) -> &[u64] {
        &self.visits[s * self.actions..(s + 1) * self.actions]
    }
    pub fn q(&self, s: usize, a: usize) -> f64 {
        self.q[s * self.actions + a]
    }
    pub fn set(&mut self, s: usize, a: usize, v: f64) {
        self.q[s * self.actions + a] = v;
    }
    pub fn visit(&mut self, s: usize, a: usize) {
        self.visits[s * self.actions + a] += 1;
    }
    pub fn add_visits(&mut self, s: usize, a: usize, n: u64) {
        self.visits[s * self.actions + a] += n;
    }
    pub fn max_q(&self, s: usize) -> f64 {
        self.row(s)
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }
    /// Rows visited at least once.
    pub fn visited_states(&self) -> usize {
        (0..self.states())
            .filter(|&s| self.visits(s).iter().any(|&v| v > 0))
            .count()
    }

    /// (row, column) pairs visited at least once.
    pub fn visited_pairs(&self) -> usize {
        self.visits.iter().filter(|&&v| v > 0).count()
    }

    /// Columns best first: the greedy one, ties in column order (the paper's "forward first
    /// when flying" for the default design); with [`Design::untried_last`], the columns never
    /// visited in the row after the visited ones. The one ranking flight and evaluation use.
    pub fn ranked(&self, s: usize) -> Vec<usize> {
        let r = self.row(s);
        let v = self.visits(s);
        let last = self.meta.design.untried_last;
        let mut cols: Vec<usize> = (0..self.actions).collect();
        cols.sort_by(|&a, &b| {
            let untried = |c: usize| last && v[c] == 0;
            untried(a)
                .cmp(&untried(b))
                .then(r[b].total_cmp(&r[a]))
                .then(a.cmp(&b))
        });
        cols
    }

    /// A version-1 table as the paper design (same rows, same columns, same decisions). Its
    /// training record is the version-1 table's, in the long-flight config's layout (the
    /// paper's training, reward and environment settings on its one world file, and that world).
    pub fn from_v1(t: &V1Table) -> Self {
        let c = &t.meta.config;
        let design = Design {
            state: StateDesign::Paper(c.perception.clone()),
            actions: ActionDesign::paper(&c.actions),
            sensor: SensorLayout::Beams360,
            goal: None,
            cruise: None,
            memory: Default::default(),
            untried_last: false,
        };
        let config = serde_json::json!({
            "training": c.training,
            "reward": c.reward,
            "sim": c.sim,
            "worlds": [{ "file": t.meta.world_path }],
        });
        let mut d = DesignTable::new(DesignMeta {
            design,
            config,
            sim: t.meta.sim.clone(),
            seed: t.meta.seed,
            episodes: t.meta.episodes,
            interrupted: t.meta.interrupted,
            worlds: vec![t.meta.world_name.clone()],
            world: Some(t.meta.world.clone()),
            ensemble: None,
        });
        for i in 0..crate::flight::sense::perception::State::COUNT {
            let s =
                crate::flight::sense::perception::State::from_index(i).expect("i < State::COUNT");
            for a in crate::flight::policy::actions::Action::ALL {
                d.set(i, a.index(), t.q(s, a));
                d.visits[i * d.actions + a.index()] = t.visits(s)[a.index()];
            }
        }
        d
    }

    /// The file text (pretty JSON, deterministic; rows never visited and all zero left out).
    pub fn to_json(&self) -> String {
        let design = self.design();
        let rows = (0..self.states())
            .filter(|&s| {
                self.visits(s).iter().any(|&v| v > 0) || self.row(s).iter().any(|&v| v != 0.0)
            })
            .map(|s| FileRow {
                row: s,
                state: design.describe_row(s),
                q: self.row(s).iter().map(|v| Some(*v)).collect(),
                visits: self.visits(s).to_vec(),
            })
            .collect();
        let f = File {
            format: FORMAT.into(),
            format_version: DESIGN_FORMAT_VERSION,
            states: self.states(),
            actions: (0..self.actions).map(|a| design.column_name(a)).collect(),
            meta: self.meta.clone(),
            rows,
        };
        serde_json::to_string_pretty(&f).expect("a table serialises: plain numbers and strings")
            + "\n"
    }

    /// Writes the file atomically (temp file, synced, renamed): never half-written.
    pub fn save(&self, path: &Path) -> Result<(), QTableError> {
        Ok(qavoid_sitl::contract::config::write_atomic(
            path,
            self.to_json().as_bytes(),
        )?)
    }

    /// Reads a table file of either version.
    pub fn load(path: &Path) -> Result<Self, QTableError> {
        let text = qavoid_sitl::contract::config::read_text(path)?;
        Self::from_json(&text, path)
    }

    /// Parses either version; `path` names the file in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, QTableError> {
        let header = serde_json::from_str::<serde_json::Value>(text).ok();
        let version = header.as_ref().and_then(|v| v.get("format_version"));
        match version.and_then(|v| v.as_u64()) {
            Some(v) if v == FORMAT_VERSION as u64 => {
                return Ok(Self::from_v1(&V1Table::from_json(text, path)?))
            }
            Some(v) if v == DESIGN_FORMAT_VERSION as u64 => {}
            Some(v) if header.as_ref().and_then(|h| h.get("format")) == Some(&FORMAT.into()) => {
                return Err(invalid(
                    path,
                    format!(
                        "`format_version` is {v}; this qavoid reads versions {FORMAT_VERSION} \
                         and {DESIGN_FORMAT_VERSION} (a table written by another qavoid \
                         version: train it again with this one, `qavoid train`)"
                    ),
                ))
            }
            _ => {
                // The version-1 reader words every other problem (not JSON, truncated, wrong
                // format, no or a mistyped version).
                V1Table::from_json(text, path)?;
                return Err(invalid(path, "not a Q-table of a known version"));
            }
        }
        let f: File = serde_json::from_str(text).map_err(|e| {
            invalid(
                path,
                format!(
                    "`format_version` is 2 but this is not a valid version-2 Q-table ({e}): \
                     the file is corrupted or edited; train a new table with `qavoid \
                     train`"
                ),
            )
        })?;
        if f.format != FORMAT {
            return Err(invalid(
                path,
                format!("`format` is {:?}, expected {FORMAT:?}", f.format),
            ));
        }
        f.meta
            .design
            .validate(path)
            .map_err(|e| invalid(path, format!("recorded design (`meta.design`): {e}")))?;
        for (field, v) in [("meta.config", &f.meta.config), ("meta.sim", &f.meta.sim)] {
            if !v.is_object() {
                return Err(invalid(
                    path,
                    format!(
                        "`{field}` is {v}, expected an object (the training record): the file \
                         is corrupted or edited; train a new table with `qavoid train`"
                    ),
                ));
            }
        }
        let mut t = DesignTable::new(f.meta);
        if f.states != t.states() || f.actions.len() != t.actions {
            return Err(invalid(
                path,
                format!(
                    "`states` {} x `actions` {} does not match the recorded design ({} x {})",
                    f.states,
                    f.actions.len(),
                    t.states(),
                    t.actions
                ),
            ));
        }
        for r in f.rows {
            if r.row >= t.states() || r.q.len() != t.actions || r.visits.len() != t.actions {
                return Err(invalid(
                    path,
                    format!(
                        "row {}: out of range or not {} values and visits",
                        r.row, t.actions
                    ),
                ));
            }
            for (a, (q, v)) in r.q.iter().zip(&r.visits).enumerate() {
                let Some(q) = q.filter(|q| q.is_finite()) else {
                    return Err(invalid(
                        path,
                        format!("row {}: q[{a}] is not a finite number", r.row),
                    ));
                };
                t.set(r.row, a, q);
                t.visits[r.row * t.actions + a] = *v;
            }
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::sense::state::SectorState;

    fn meta(design: Design) -> DesignMeta {
        DesignMeta {
            design,
            config: crate::offline::provenance::record_training(
                &crate::offline::train::long_flight::LongFlightConfig::paper("w.toml"),
            ),
            sim: crate::offline::provenance::record(&qavoid_sitl::sim::SimConfig::default()),
            seed: 3,
            episodes: 10,
            interrupted: false,
            worlds: vec!["forest-1".into()],
            world: None,
            ensemble: None,
        }
    }

    fn sector_design() -> Design {
        Design {
            state: StateDesign::Sectors(SectorState {
                fov_deg: 360.0,
                zones: 6,
                bins_m: vec![2.0, 3.5],
                rear: false,
                nearest_side: true,
                nearest_bearing: 0,
                near_bins_m: vec![],
            }),
            actions: ActionDesign {
                headings_deg: vec![0.0, 45.0, -45.0, 90.0, -90.0],
                ..ActionDesign::default()
            },
            sensor: SensorLayout::ObstacleDistance72,
            goal: None,
            cruise: None,
            memory: Default::default(),
            untried_last: false,
        }
    }

    #[test]
    fn a_design_table_round_trips_and_ranks_ties_in_column_order() {
        let mut t = DesignTable::new(meta(sector_design()));
        assert_eq!((t.states(), t.actions()), (729 * 3, 5));
        assert_eq!(t.ranked(7), vec![0, 1, 2, 3, 4]);
        t.set(7, 3, 1.5);
        t.set(7, 4, 1.5);
        t.visit(7, 3);
        assert_eq!(t.ranked(7), vec![3, 4, 0, 1, 2]);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("q.json");
        t.save(&p).unwrap();
        assert_eq!(DesignTable::load(&p).unwrap(), t);
        assert!(std::fs::read_to_string(&p).unwrap().contains("\"h+90\""));
        // untried moves last: 4 (1.5, never tried) drops behind every tried move, even one of
        // negative value (0: -2); the untried ones keep their order among themselves
        t.set(7, 0, -2.0);
        t.visit(7, 0);
        t.meta.design.untried_last = true;
        assert_eq!(t.ranked(7), vec![3, 0, 4, 1, 2]);
        assert!(t.design().summary().contains("untried moves last"));
        let back = DesignTable::from_json(&t.to_json(), &p).unwrap();
        assert_eq!(back.ranked(7), vec![3, 0, 4, 1, 2]);
    }

    #[test]
    fn a_version_1_table_loads_as_the_paper_design_with_the_same_decisions() {
        let mut old = V1Table::new(crate::flight::policy::qtable::tests::meta());
        for i in 0..144 {
            let s = crate::flight::sense::perception::State::from_index(i).unwrap();
            old.set(
                s,
                crate::flight::policy::actions::Action::ALL[i % 3],
                (i % 7) as f64 - 3.0,
            );
            old.set(
                s,
                crate::flight::policy::actions::Action::ALL[(i + 1) % 3],
                (i % 5) as f64 - 2.0,
            );
        }
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("old.json");
        old.save(&p).unwrap();
        let t = DesignTable::load(&p).unwrap();
        assert_eq!(t.design(), &Design::default());
        assert_eq!(t.meta.world.as_ref(), Some(&old.meta.world));
        for i in 0..144 {
            let s = crate::flight::sense::perception::State::from_index(i).unwrap();
            assert_eq!(t.ranked(i)[0], old.greedy(s).index(), "row {i}");
        }
    }

    #[test]
    fn bad_version_2_files_are_errors_naming_the_file() {
        let mut t = DesignTable::new(meta(sector_design()));
        t.set(2, 1, 0.123456);
        let good = t.to_json();
        let err = |text: &str| {
            DesignTable::from_json(text, Path::new("bad.json"))
                .unwrap_err()
                .to_string()
        };
        assert!(err(&good[..good.len() / 2]).contains("bad.json"));
        assert!(err(&good.replace("0.123456", "null")).contains("not a finite number"));
        assert!(err(&good.replace("\"row\": 2", "\"row\": 99999")).contains("row 99999"));
        let e = err(&good.replace("\"zones\": 6", "\"zones\": 0"));
        assert!(e.contains("design.state.zones"), "{e}");
        let e = err(&good.replace("\"format_version\": 2", "\"format_version\": 7"));
        assert!(
            e.contains("`format_version` is 7") && e.contains("versions 1 and 2"),
            "{e}"
        );
    }

    #[test]
    fn a_one_world_table_keeps_its_world_and_a_pool_table_writes_none() {
        let mut m = meta(Design::default());
        let pool = DesignTable::new(m.clone()).to_json();
        assert!(!pool.contains("\"world\""), "no field for generated worlds");
        m.world = Some(serde_json::json!({ "name": "w" }));
        let t = DesignTable::new(m);
        let back = DesignTable::from_json(&t.to_json(), Path::new("q.json")).unwrap();
        assert_eq!(back, t);
    }
}
