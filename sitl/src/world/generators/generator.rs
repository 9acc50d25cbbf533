//! The generator a config names (`[generator.forest]`, ...): one of the families, or `vary`,
//! which wraps any of them and draws numbers of its spec per seed.
//!
//! The wrapper sits in this file with the enum it wraps (a spec of a spec: apart, each file
//! would import the other).
// Domain randomization over a generator's own parameters: `vary` wraps any other generator
// and, per seed, draws each named number of its spec uniformly in its range before the world
// is built (so every episode's world differs in sizes, densities and gaps, not only in where
// things stand).

use std::collections::BTreeMap;
use std::path::Path;

use rand::{Rng, SeedableRng};

use super::clutter::ClutterSpec;
use super::common::{mm, renamed};
use super::cylinders::{CorridorSpec, ForestSpec};
use super::field::FieldSpec;
use super::orchard::OrchardSpec;
use super::rooms::RoomsSpec;
use super::walls::WallsSpec;
use crate::contract::config::{Check, ConfigError};
use crate::world::map::World;

/// A world generator and its spec, as a config names it: a table with exactly one key, the
/// generator's name (`[generator.forest]`).
///
/// Read by hand ([`serde::Deserialize`] below): serde's externally tagged enum refuses a
/// second key without naming it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Generator {
    Forest(ForestSpec),
    Corridor(CorridorSpec),
    Orchard(OrchardSpec),
    Field(FieldSpec),
    Walls(WallsSpec),
    Rooms(RoomsSpec),
    Clutter(ClutterSpec),
    Vary(VarySpec),
}

/// The generators' names, as a config writes them.
const KINDS: &str =
    "`forest`, `corridor`, `orchard`, `field`, `walls`, `rooms`, `clutter` or `vary`";

/// The fields of [`CylinderField`] (all numbers), which the forest and the corridor specs
/// flatten in.
const CYLINDER_FIELDS: [&str; 6] = [
    "altitude_m",
    "density_per_100m2",
    "radius_min_m",
    "radius_max_m",
    "min_gap_m",
    "height_m",
];

impl<'de> serde::Deserialize<'de> for Generator {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let t = toml::Table::deserialize(d)?;
        let keys: Vec<&str> = t.keys().map(String::as_str).collect();
        let [kind] = keys[..] else {
            return Err(D::Error::custom(format!(
                "a generator is exactly one of {KINDS}; found `{}`",
                keys.join("`, `")
            )));
        };
        let kind = kind.to_string();
        let Some(toml::Value::Table(spec)) = t.get(&kind) else {
            return Err(D::Error::custom(format!(
                "generator `{kind}` must be a table of its settings"
            )));
        };
        Generator::from_table(&kind, spec).map_err(D::Error::custom)
    }
}

impl Generator {
    /// The generator `kind` with the settings `spec`; an error names the generator and the
    /// offending field.
    pub fn from_table(kind: &str, spec: &toml::Table) -> Result<Generator, String> {
        // The spec read again as TOML text, so an error shows the offending line.
        let text = toml::to_string(spec).map_err(|e| e.to_string())?;
        let inner = |e: toml::de::Error| {
            // The forest's and corridor's shared `CylinderField` is flattened into their specs,
            // and serde's flatten loses the failing field's place: name a non-number among
            // them here.
            let bad = CYLINDER_FIELDS.iter().find_map(|k| {
                spec.get(*k)
                    .filter(|v| !matches!(v, toml::Value::Float(_) | toml::Value::Integer(_)))
                    .map(|v| format!("`{k}` = {v}: must be a number; "))
            });
            format!(
                "generator `{kind}`: {}{}",
                bad.unwrap_or_default(),
                e.to_string().trim_end()
            )
        };
        match kind {
            "forest" => toml::from_str(&text).map(Generator::Forest).map_err(inner),
            "corridor" => toml::from_str(&text)
                .map(Generator::Corridor)
                .map_err(inner),
            "orchard" => toml::from_str(&text).map(Generator::Orchard).map_err(inner),
            "field" => toml::from_str(&text).map(Generator::Field).map_err(inner),
            "walls" => toml::from_str(&text).map(Generator::Walls).map_err(inner),
            "rooms" => toml::from_str(&text).map(Generator::Rooms).map_err(inner),
            "clutter" => toml::from_str(&text).map(Generator::Clutter).map_err(inner),
            "vary" => toml::from_str(&text).map(Generator::Vary).map_err(inner),
            other => Err(format!("unknown generator `{other}`: one of {KINDS}")),
        }
    }

    /// Checks the spec; `field` names where it sits in the file.
    pub fn validate(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        let f = |name: &str| format!("{field}.{name}");
        match self {
            Generator::Forest(s) => s.validate(path).map_err(|e| renamed(e, field)),
            Generator::Corridor(s) => s.validate(path).map_err(|e| renamed(e, field)),
            Generator::Orchard(s) => s.validate(path, &f),
            Generator::Field(s) => s.validate(path, field, &f),
            Generator::Walls(s) => s.validate(path, &f),
            Generator::Rooms(s) => s.validate(path, &f),
            Generator::Clutter(s) => s.validate(path, &f),
            Generator::Vary(s) => s.validate(path, &format!("{field}.vary")),
        }
    }

    /// The world of this spec and `seed`, named `<generator>-<seed>`.
    pub fn build(&self, seed: u64) -> World {
        match self {
            Generator::Forest(s) => World::forest(s, seed),
            Generator::Corridor(s) => World::corridor(s, seed),
            Generator::Orchard(s) => World::orchard(s, seed),
            Generator::Field(s) => World::field(s, seed),
            Generator::Walls(s) => World::walls(s, seed),
            Generator::Rooms(s) => World::rooms(s, seed),
            Generator::Clutter(s) => World::clutter(s, seed),
            Generator::Vary(s) => s.build(seed),
        }
    }
}

/// The most ranges one `vary` may draw (its spec is checked at every corner of the ranges:
/// 2^8 checks).
pub const MAX_VARIED: usize = 8;

/// Mixed into the seed for the parameter draws, so they are not the geometry's random stream.
const PARAMS_STREAM: u64 = 0x7661_7279_5041_524D;

/// `base` (any generator but `vary`) with the numbers at the dotted paths of `ranges`
/// (`"density_per_100m2"`, `"bounds.north_max_m"`) drawn per seed, each uniform in its
/// `[low, high]` (a whole number where the base has one). Every draw is a valid spec: the spec
/// is checked at every corner of the ranges, and every check of a spec is monotone in each
/// number, so what holds at the corners holds between them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VarySpec {
    pub base: Box<Generator>,
    pub ranges: BTreeMap<String, [f64; 2]>,
}

/// The number at the dotted `path` of `t`, if there is one.
fn number_at<'a>(t: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Value> {
    let mut parts = path.split('.').peekable();
    let mut cur = t;
    while let Some(p) = parts.next() {
        let v = cur.get_mut(p)?;
        if parts.peek().is_none() {
            return matches!(v, toml::Value::Float(_) | toml::Value::Integer(_)).then_some(v);
        }
        cur = v.as_table_mut()?;
    }
    None
}

impl VarySpec {
    /// The base's kind and its spec as a table.
    fn base_table(&self) -> (String, toml::Table) {
        let v = toml::Value::try_from(&*self.base).expect("a spec always serialises: numbers");
        let (kind, spec) = v
            .as_table()
            .and_then(|t| t.iter().next())
            .map(|(k, v)| (k.clone(), v.as_table().cloned().unwrap_or_default()))
            .unwrap_or_default();
        (kind, spec)
    }

    /// The base with the value `pick(i, range)` put at the i-th range's path.
    fn with(&self, pick: &mut dyn FnMut(usize, [f64; 2]) -> f64) -> Result<Generator, String> {
        let (kind, mut spec) = self.base_table();
        for (i, (path, r)) in self.ranges.iter().enumerate() {
            let slot = number_at(&mut spec, path)
                .ok_or_else(|| format!("`{path}` is not a number of the `{kind}` spec"))?;
            let x = pick(i, *r);
            *slot = match slot {
                toml::Value::Integer(_) => toml::Value::Integer(x.round() as i64),
                _ => toml::Value::Float(mm(x)),
            };
        }
        Generator::from_table(&kind, &spec)
    }

    /// Checks the base, every range and the spec at every corner of the ranges; `field`
    /// names the `vary` table in the file.
    pub fn validate(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.require(
            !matches!(*self.base, Generator::Vary(_)),
            &format!("{field}.base"),
            "vary",
            "a `vary` inside a `vary`: put every range in one",
        )?;
        c.int_range(
            &format!("{field}.ranges"),
            self.ranges.len() as u64,
            1,
            MAX_VARIED as u64,
        )?;
        for (p, r) in &self.ranges {
            let f = format!("{field}.ranges.\"{p}\"");
            c.require(
                r[0].is_finite() && r[1].is_finite(),
                &f,
                r[0],
                "must be finite numbers",
            )?;
            c.range(&f, r[1], r[0], f64::MAX)?;
        }
        self.base.validate(path, &format!("{field}.base"))?;
        for corner in 0..1usize << self.ranges.len() {
            let g =
                self.with(&mut |i, r| r[(corner >> i) & 1])
                    .map_err(|m| ConfigError::Invalid {
                        path: path.to_path_buf(),
                        field: format!("{field}.ranges"),
                        value: format!("{:?}", self.ranges.keys().collect::<Vec<_>>()),
                        allowed: m,
                    })?;
            g.validate(path, &format!("{field}.base (at a corner of the ranges)"))?;
        }
        Ok(())
    }

    /// The spec drawn for `seed`.
    pub fn draw(&self, seed: u64) -> Generator {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ PARAMS_STREAM);
        // A validated spec always yields a valid draw (see the type's doc); the base stands in
        // for a spec that was never validated.
        self.with(&mut |_, r| r[0] + (r[1] - r[0]) * rng.random::<f64>())
            .unwrap_or_else(|_| (*self.base).clone())
    }

    /// The world of `seed`: the spec drawn for it, built with the same seed.
    pub fn build(&self, seed: u64) -> World {
        self.draw(seed).build(seed)
    }
}
