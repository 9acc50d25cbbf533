//! Worlds by recipe (issue 11): a world file, or a generator spec plus a seed. Suites name
//! single seeds; training names seed ranges (domain randomization). Same recipe, same world.
//!
//! The generators themselves are the simulator's world geometry, all in one place
//! (`qavoid_sitl::world::generators`); this module says which worlds a suite or a training
//! config names.

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::world::World;

pub use qavoid_sitl::world::Generator;

/// One world of a suite: a file, or a generator with one seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteWorld {
    /// The row's name in reports.
    pub name: String,
    /// The narrowest free gap between obstacles, metres, as designed (the targets apply to
    /// worlds with gaps >= 4 m). In the suites those targets judge (families, foreign) it is
    /// also what the geometry gives, walls included (`World::gaps_below`; a test checks).
    pub min_gap_m: f64,
    /// A world file, relative to the suite file's directory ...
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// ... or a generator ...
    #[serde(default)]
    pub generator: Option<Generator>,
    /// ... and its seed (never a training seed: a test checks).
    #[serde(default)]
    pub seed: Option<u64>,
    /// The generator family the world belongs to (a training entry's `family`): a sweep that
    /// leaves one family out flies a table only on the worlds of the family it never saw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
}

/// Training worlds: a file, or a generator with an inclusive range of seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingWorlds {
    #[serde(default)]
    pub file: Option<PathBuf>,
    #[serde(default)]
    pub generator: Option<Generator>,
    /// `[first, last]`, inclusive.
    #[serde(default)]
    pub seeds: Option<[u64; 2]>,
    /// The generator family these worlds belong to (`forest`, `rooms`, ...): what a sweep with
    /// `leave_one_family_out` leaves out, one at a time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
}

/// The most training worlds one entry may name.
pub const MAX_TRAINING_SEEDS: u64 = 10_000;

/// A file path relative to the directory of the file that names it.
pub fn resolve(base_file: &Path, p: &Path) -> PathBuf {
    match base_file.parent() {
        Some(d) if p.is_relative() && !d.as_os_str().is_empty() => d.join(p),
        _ => p.to_path_buf(),
    }
}

/// The largest seed a config may name: 2^53 - 1, the largest integer every JSON reader (the
/// reports, the tables' metadata, plotting scripts) reads back exactly.
pub const MAX_SEED: u64 = (1 << 53) - 1;

/// [`resolve`], for a file a config must read at load time (a grid's `base` and `suite`):
/// beside `base_file` if there is such a file there, else `p` from the working directory
/// (the project's root, where the documented commands run), so a copy of the file elsewhere
/// still names the project's files. When neither exists, the path beside `base_file` (the
/// read error names it).
pub fn resolve_existing(base_file: &Path, p: &Path) -> PathBuf {
    let beside = resolve(base_file, p);
    if beside.exists() || p.is_absolute() || !p.exists() {
        beside
    } else {
        p.to_path_buf()
    }
}

fn file_or_generator(
    path: &Path,
    field: &str,
    file: &Option<PathBuf>,
    generator: &Option<Generator>,
    has_seed: bool,
    seed_name: &str,
) -> Result<(), ConfigError> {
    let c = Check::new(path);
    c.require(
        file.is_some() != generator.is_some(),
        field,
        0.0,
        "give exactly one of `file` or `generator`",
    )?;
    c.require(
        generator.is_none() || has_seed,
        &format!("{field}.{seed_name}"),
        0.0,
        "a generator needs its seed(s)",
    )?;
    c.require(
        file.is_none() || !has_seed,
        &format!("{field}.{seed_name}"),
        0.0,
        "a world file has no seed: drop it",
    )?;
    if let Some(g) = generator {
        g.validate(path, &format!("{field}.generator"))?;
    }
    Ok(())
}

impl SuiteWorld {
    pub fn validate(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        Check::new(path).range(&format!("{field}.min_gap_m"), self.min_gap_m, 0.0, 1e4)?;
        if let Some(seed) = self.seed {
            Check::new(path).int_range(&format!("{field}.seed"), seed, 0, MAX_SEED)?;
        }
        file_or_generator(
            path,
            field,
            &self.file,
            &self.generator,
            self.seed.is_some(),
            "seed",
        )
    }

    /// The world (`suite_path`: the suite file, for relative world files).
    pub fn build(&self, suite_path: &Path) -> Result<World, ConfigError> {
        match (&self.file, &self.generator, self.seed) {
            (Some(f), _, _) => World::load(&resolve(suite_path, f)),
            (None, Some(g), Some(seed)) => Ok(g.build(seed)),
            _ => Err(ConfigError::Invalid {
                path: suite_path.to_path_buf(),
                field: self.name.clone(),
                value: "-".into(),
                allowed: "give `file`, or `generator` and `seed`".into(),
            }),
        }
    }
}

impl TrainingWorlds {
    pub fn validate(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        file_or_generator(
            path,
            field,
            &self.file,
            &self.generator,
            self.seeds.is_some(),
            "seeds",
        )?;
        if let Some([a, b]) = self.seeds {
            let c = Check::new(path);
            c.require(
                b >= a,
                &format!("{field}.seeds"),
                b as f64,
                "must be [first, last] with last >= first",
            )?;
            c.require(
                b - a < MAX_TRAINING_SEEDS,
                &format!("{field}.seeds"),
                (b - a) as f64,
                &format!("at most {MAX_TRAINING_SEEDS} seeds per entry"),
            )?;
        }
        Ok(())
    }

    /// How many worlds this entry names.
    pub fn len(&self) -> usize {
        match self.seeds {
            Some([a, b]) if self.generator.is_some() => (b - a + 1) as usize,
            _ => 1,
        }
    }

    /// Always names at least one world.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The `k`-th world of this entry (`config_path`: the file naming it).
    pub fn build(&self, k: usize, config_path: &Path) -> Result<World, ConfigError> {
        match (&self.file, &self.generator, self.seeds) {
            (Some(f), _, _) => World::load(&resolve(config_path, f)),
            (None, Some(g), Some([a, _])) => Ok(g.build(a + k as u64)),
            _ => Err(ConfigError::Invalid {
                path: config_path.to_path_buf(),
                field: "worlds".into(),
                value: "-".into(),
                allowed: "give `file`, or `generator` and `seeds`".into(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::world::FieldSpec;

    /// A field spec from a shipped suite (its `paper-like` world), `box_fraction` set.
    fn field_spec(box_fraction: f64) -> FieldSpec {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/suites/unseen.toml");
        let suite = crate::offline::suite::Suite::load(&p).unwrap().suite;
        let Some(Generator::Field(mut s)) = suite.worlds[1].generator.clone() else {
            panic!("unseen.toml's world[1] is a field");
        };
        s.box_fraction = box_fraction;
        s
    }

    #[test]
    fn a_source_needs_exactly_a_file_or_a_generator_with_seeds() {
        let p = Path::new("suite.toml");
        let w = SuiteWorld {
            name: "x".into(),
            min_gap_m: 4.0,
            file: None,
            generator: Some(Generator::Field(field_spec(0.5))),
            seed: None,
            family: None,
        };
        let e = w.validate(p, "world[0]").unwrap_err().to_string();
        assert!(e.contains("world[0].seed"), "{e}");
        let t = TrainingWorlds {
            file: None,
            generator: Some(Generator::Field(field_spec(0.5))),
            seeds: Some([10, 5]),
            family: None,
        };
        let e = t.validate(p, "worlds[1]").unwrap_err().to_string();
        assert!(e.contains("worlds[1].seeds"), "{e}");
        let mut bad = field_spec(1.5);
        bad.box_fraction = 1.5;
        let t = TrainingWorlds {
            generator: Some(Generator::Field(bad)),
            seeds: Some([1, 2]),
            file: None,
            family: None,
        };
        let e = t.validate(p, "worlds[0]").unwrap_err().to_string();
        assert!(e.contains("worlds[0].generator.box_fraction"), "{e}");
    }
}
