//! A table's training record, read back typed: the world it was trained in (when it was one
//! world file), the simulator config the trainer ran and the whole training config (for a
//! paper table, the paper's config as the preset design it is).
//!
//! The table keeps these as the trainer wrote them, JSON objects inside `qtable.json`
//! ([`crate::flight::policy::table::DesignMeta`]), so flying a table needs no simulator type and a
//! table still flies when the simulator's config schema has moved on. Evaluation, `inspect`
//! and the demo rebuild the training environment from here; [`load_table`] loads a table of
//! either file version for them and checks its record whole.

use std::path::Path;

use qavoid_sitl::contract::config::ConfigError;
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use crate::config::PaperConfig;
use crate::flight::policy::qtable::QTableError;
use crate::flight::policy::table::{DesignMeta, DesignTable};
use crate::offline::train::long_flight::LongFlightConfig;

/// What to do about a record that cannot be used.
const REMEDY: &str = "train a new table, or restore this one from a copy";

/// A table's training record cannot be read back.
#[derive(Debug, thiserror::Error)]
#[error("the table's recorded {what} (`{field}`) cannot be used: {message}; {REMEDY}")]
pub struct ProvenanceError {
    /// The field of the table file, e.g. `meta.world`.
    pub field: &'static str,
    /// What it records, in words.
    pub what: &'static str,
    /// What is wrong with it.
    pub message: String,
}

/// A value as a table records it.
pub fn record<T: serde::Serialize>(value: &T) -> serde_json::Value {
    serde_json::to_value(value)
        .expect("worlds and configs serialise: numbers, strings, arrays and string-keyed maps")
}

/// A long-flight training config as a design table records it: without its `design`, which
/// the table keeps typed beside it ([`DesignMeta::design`]).
pub fn record_training(config: &LongFlightConfig) -> serde_json::Value {
    let mut v = record(config);
    if let Some(o) = v.as_object_mut() {
        o.remove("design");
    }
    v
}

/// The one world a table was trained in, checked as a world file would be; `Ok(None)` for a
/// table trained over generated worlds (it records their names only).
pub fn world(meta: &DesignMeta) -> Result<Option<World>, ProvenanceError> {
    meta.world
        .as_ref()
        .map(|w| decode(w, "meta.world", "world", World::validate))
        .transpose()
}

/// The simulator config a table was trained with, checked.
pub fn sim(meta: &DesignMeta) -> Result<SimConfig, ProvenanceError> {
    decode(&meta.sim, "meta.sim", "simulator", SimConfig::validate)
}

/// [`sim`] under the name it had while two table types existed (kept so that code written
/// then still builds).
pub use self::sim as design_sim;

/// The environment's config of a table's training: [`design_config`] as the environment
/// reads it ([`LongFlightConfig::paper_config`]).
pub fn paper_config(meta: &DesignMeta) -> Result<PaperConfig, ProvenanceError> {
    Ok(design_config(meta)?.paper_config())
}

/// The long-flight training config a design table was trained with, checked (its design is
/// the table's own, [`DesignMeta::design`]).
pub fn design_config(meta: &DesignMeta) -> Result<LongFlightConfig, ProvenanceError> {
    // The design is recorded once, beside the config: put back before the config is checked
    // (a goal config's [goal] needs its design's goal digit).
    let mut v = meta.config.clone();
    if let Some(o) = v.as_object_mut() {
        o.insert("design".into(), record(&meta.design));
    }
    decode(
        &v,
        "meta.config",
        "training config",
        LongFlightConfig::validate,
    )
}

/// [`DesignTable::load`] (either file version), then the training record checked too: what
/// evaluation, `inspect` and replay load.
pub fn load_table(path: &Path) -> Result<DesignTable, QTableError> {
    let t = DesignTable::load(path)?;
    design_config(&t.meta).map_err(|e| at(path, e))?;
    sim(&t.meta).map_err(|e| at(path, e))?;
    world(&t.meta).map_err(|e| at(path, e))?;
    Ok(t)
}

/// [`load_table`] under the name it had while two table types existed.
pub use self::load_table as load_design_table;

fn at(path: &Path, e: ProvenanceError) -> QTableError {
    QTableError::Invalid {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn decode<T: serde::de::DeserializeOwned>(
    value: &serde_json::Value,
    field: &'static str,
    what: &'static str,
    check: impl Fn(&T, &Path) -> Result<(), ConfigError>,
) -> Result<T, ProvenanceError> {
    let err = |message: String| ProvenanceError {
        field,
        what,
        message,
    };
    // Read in place: `&Value` is a deserializer, no copy of the record.
    let t = T::deserialize(value).map_err(|e| err(e.to_string()))?;
    check(&t, Path::new(field)).map_err(|e| err(e.to_string()))?;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::policy::qtable::V1Table;

    fn saved(edit: impl FnOnce(&mut serde_json::Value)) -> (tempfile::TempDir, std::path::PathBuf) {
        let t = V1Table::new(crate::flight::policy::qtable::tests::meta());
        let mut j: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
        edit(&mut j);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.json");
        std::fs::write(&p, j.to_string()).unwrap();
        (d, p)
    }

    #[test]
    fn a_good_record_reads_back_as_it_was_written() {
        let (_d, p) = saved(|_| {});
        let t = load_table(&p).unwrap();
        assert_eq!(world(&t.meta).unwrap().unwrap().name, "test");
        assert_eq!(sim(&t.meta).unwrap(), SimConfig::default());
        // saved as version 2 and read back: the same record
        let d = tempfile::tempdir().unwrap();
        t.save(&d.path().join("v2.json")).unwrap();
        assert_eq!(load_table(&d.path().join("v2.json")).unwrap(), t);
    }

    #[test]
    fn a_recorded_world_or_simulator_out_of_range_is_refused_naming_the_field() {
        let (_d, p) = saved(|j| j["meta"]["world"]["altitude_m"] = (-2.0).into());
        let e = load_table(&p).unwrap_err().to_string();
        assert!(e.contains("t.json") && e.contains("`meta.world`"), "{e}");
        assert!(e.contains("altitude"), "{e}");
        let (_d, p) = saved(|j| j["meta"]["sim"]["physics_dt_s"] = 0.5.into());
        let e = load_table(&p).unwrap_err().to_string();
        assert!(
            e.contains("`meta.sim`") && e.contains("physics_dt_s"),
            "{e}"
        );
        let (_d, p) = saved(|j| j["meta"]["sim"]["no_such_field"] = 1.into());
        let e = load_table(&p).unwrap_err().to_string();
        assert!(
            e.contains("`meta.sim`") && e.contains("no_such_field"),
            "{e}"
        );
        // the table alone still loads it: flight never reads the record
        assert!(DesignTable::load(&p).is_ok());
    }

    #[test]
    fn a_paper_table_read_as_a_design_keeps_its_record_readable() {
        let t = V1Table::new(crate::flight::policy::qtable::tests::meta());
        let d = DesignTable::from_v1(&t);
        let c = design_config(&d.meta).unwrap();
        assert_eq!(c.training, t.meta.config.training);
        assert_eq!(c.reward, t.meta.config.reward);
        assert_eq!(c.design, d.meta.design);
        let p = paper_config(&d.meta).unwrap();
        assert_eq!(
            (&p.perception, &p.actions, &p.sim),
            (
                &t.meta.config.perception,
                &t.meta.config.actions,
                &t.meta.config.sim
            )
        );
        assert_eq!(sim(&d.meta).unwrap(), SimConfig::default());
        assert_eq!(world(&d.meta).unwrap().unwrap().name, "test");
    }
}
