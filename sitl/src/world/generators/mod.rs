//! Every seeded world generator, in one place: world geometry is the simulator's. A
//! [`Generator`] is one of them with its spec; [`Generator::build`] gives the world of a seed.
//! Same spec and seed, same world; randomness comes from the seed only.
//!
//! - [`cylinders`]: the forest and the corridor, both a [`CylinderField`] in an area;
//! - [`orchard`]: trees on a jittered grid (long straight lanes);
//! - [`field`]: cylinders and yawed boxes at random (trees, box buildings, mixed);
//! - [`walls`]: long and L-shaped walls, obstacles against and near them (slots);
//! - [`rooms`]: a floor plan of rooms and doors, with furniture by the walls;
//! - [`clutter`]: pieces 0.1-3 m across (cylinders, boxes, convex polygons), mixed gaps;
//! - [`vary`]: any of these with numbers of its spec drawn per seed (domain randomization).
//!
//! [`place`] holds the placement they share (every gap checked against real surfaces).

pub mod clutter;
pub mod cylinders;
pub mod field;
pub mod orchard;
mod place;
pub mod rooms;
pub mod vary;
pub mod walls;

use std::path::Path;

use crate::contract::config::ConfigError;
use crate::world::map::World;

pub use clutter::ClutterSpec;
pub use cylinders::{CorridorSpec, CylinderField, ForestSpec};
pub use field::FieldSpec;
pub use orchard::OrchardSpec;
pub use rooms::RoomsSpec;
pub use vary::VarySpec;
pub use walls::WallsSpec;

/// Thickness of generated boundary walls, metres.
pub const GENERATED_WALL_THICKNESS_M: f64 = 0.2;

/// Rounds to a millimetre so generated files read well (and round-trip exactly).
pub(crate) fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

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

/// `e` with its field put under `field` (the spec's place in the file).
pub(crate) fn renamed(e: ConfigError, field: &str) -> ConfigError {
    match e {
        ConfigError::Invalid {
            path,
            field: f,
            value,
            allowed,
        } => ConfigError::Invalid {
            path,
            field: format!("{field}.{f}"),
            value,
            allowed,
        },
        other => other,
    }
}
