//! Worlds by recipe (issue 11): a world file, or a generator spec plus a seed. Suites name
//! single seeds; training names seed ranges (domain randomization). Same recipe, same world.
//!
//! Generators: the simulator's `forest` and `corridor`, and two here that the suite needs:
//! `orchard` (a regular grid of trees with seeded jitter) and `field` (cylinders and yawed
//! boxes mixed by `box_fraction`, every two footprints' bounding circles at least `min_gap_m`
//! apart: `box_fraction = 1` is "box buildings", `0.5` a mixed world).

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};

use qavoid_sitl::contract::config::{Check, ConfigError};
use qavoid_sitl::world::{
    CorridorSpec, ForestSpec, Obstacle, Rect, World, GENERATED_WALL_THICKNESS_M,
    MAX_GENERATED_OBSTACLES,
};

/// A world generator and its spec.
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
}

/// The fields of `qavoid_sitl::world::CylinderField` (all numbers), which the forest and the
/// corridor specs flatten in.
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
        const KINDS: &str = "`forest`, `corridor`, `orchard` or `field`";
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
        // The spec read again as TOML text, so an error shows the offending line.
        let text = toml::to_string(spec).map_err(D::Error::custom)?;
        let inner = |e: toml::de::Error| {
            // The forest's and corridor's shared `CylinderField` is flattened into their specs,
            // and serde's flatten loses the failing field's place: name a non-number among
            // them here.
            let bad = CYLINDER_FIELDS.iter().find_map(|k| {
                spec.get(*k)
                    .filter(|v| !matches!(v, toml::Value::Float(_) | toml::Value::Integer(_)))
                    .map(|v| format!("`{k}` = {v}: must be a number; "))
            });
            D::Error::custom(format!(
                "generator `{kind}`: {}{}",
                bad.unwrap_or_default(),
                e.to_string().trim_end()
            ))
        };
        match kind.as_str() {
            "forest" => toml::from_str(&text).map(Generator::Forest).map_err(inner),
            "corridor" => toml::from_str(&text)
                .map(Generator::Corridor)
                .map_err(inner),
            "orchard" => toml::from_str(&text).map(Generator::Orchard).map_err(inner),
            "field" => toml::from_str(&text).map(Generator::Field).map_err(inner),
            other => Err(D::Error::custom(format!(
                "unknown generator `{other}`: one of {KINDS}"
            ))),
        }
    }
}

/// Trees on a grid: `rows` x `cols` with `spacing_m` between centres, each moved by up to
/// `jitter_m` (seeded), inside walls `margin_m` beyond the outer trees. Starts anywhere inside.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrchardSpec {
    pub rows: u32,
    pub cols: u32,
    pub spacing_m: f64,
    pub radius_m: f64,
    pub jitter_m: f64,
    pub margin_m: f64,
    pub altitude_m: f64,
    pub height_m: f64,
}

/// Cylinders and yawed boxes at random: `density_per_100m2` footprints per 100 m² of
/// `bounds`, a share `box_fraction` of them boxes (half sizes uniform in
/// `[box_half_min_m, box_half_max_m]`, yaw uniform), the rest cylinders (radius uniform in
/// `[radius_min_m, radius_max_m]`); every two bounding circles `min_gap_m` apart (so every two
/// surfaces are at least that far apart), also from the walls when `walls`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldSpec {
    pub bounds: Rect,
    pub spawn: Rect,
    pub altitude_m: f64,
    pub density_per_100m2: f64,
    pub box_fraction: f64,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub box_half_min_m: f64,
    pub box_half_max_m: f64,
    pub min_gap_m: f64,
    pub height_m: f64,
    pub walls: bool,
}

impl Generator {
    /// Checks the spec; `field` names where it sits in the file.
    pub fn validate(&self, path: &Path, field: &str) -> Result<(), ConfigError> {
        let c = Check::new(path);
        let f = |name: &str| format!("{field}.{name}");
        match self {
            Generator::Forest(s) => s.validate(path).map_err(|e| renamed(e, field)),
            Generator::Corridor(s) => s.validate(path).map_err(|e| renamed(e, field)),
            Generator::Orchard(s) => {
                c.int_range(&f("rows"), s.rows as u64, 1, 1000)?;
                c.int_range(&f("cols"), s.cols as u64, 1, 1000)?;
                c.range(&f("radius_m"), s.radius_m, 0.01, 100.0)?;
                c.range(
                    &f("spacing_m"),
                    s.spacing_m,
                    2.0 * s.radius_m + 0.01,
                    1000.0,
                )?;
                c.range(&f("jitter_m"), s.jitter_m, 0.0, s.spacing_m / 4.0)?;
                c.range(&f("margin_m"), s.margin_m, 0.5, 1000.0)?;
                c.range(&f("altitude_m"), s.altitude_m, 0.1, 1000.0)?;
                c.range(&f("height_m"), s.height_m, 0.1, 1e4)
            }
            Generator::Field(s) => {
                c.range(&f("altitude_m"), s.altitude_m, 0.1, 1000.0)?;
                c.range(&f("density_per_100m2"), s.density_per_100m2, 0.0, 1000.0)?;
                c.range(&f("box_fraction"), s.box_fraction, 0.0, 1.0)?;
                c.range(&f("radius_min_m"), s.radius_min_m, 0.01, 100.0)?;
                c.range(&f("radius_max_m"), s.radius_max_m, s.radius_min_m, 100.0)?;
                c.range(&f("box_half_min_m"), s.box_half_min_m, 0.01, 100.0)?;
                c.range(
                    &f("box_half_max_m"),
                    s.box_half_max_m,
                    s.box_half_min_m,
                    100.0,
                )?;
                c.range(&f("min_gap_m"), s.min_gap_m, 0.0, 1000.0)?;
                c.range(&f("height_m"), s.height_m, 0.1, 1e4)?;
                let probe = World::new("-", s.altitude_m, s.bounds, s.spawn, vec![]);
                probe.validate(path).map_err(|e| renamed(e, field))?;
                let n = (s.density_per_100m2 * s.bounds.area_m2() / 100.0).round();
                c.require(
                    n <= MAX_GENERATED_OBSTACLES as f64,
                    &f("density_per_100m2"),
                    s.density_per_100m2,
                    &format!("gives {n} obstacles; at most {MAX_GENERATED_OBSTACLES}"),
                )
            }
        }
    }

    /// The world of this spec and `seed`, named `<generator>-<seed>`.
    pub fn build(&self, seed: u64) -> World {
        match self {
            Generator::Forest(s) => World::forest(s, seed),
            Generator::Corridor(s) => World::corridor(s, seed),
            Generator::Orchard(s) => orchard(s, seed),
            Generator::Field(s) => field(s, seed),
        }
    }
}

fn renamed(e: ConfigError, field: &str) -> ConfigError {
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

fn orchard(s: &OrchardSpec, seed: u64) -> World {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut obstacles = Vec::with_capacity((s.rows * s.cols) as usize + 4);
    for i in 0..s.rows {
        for j in 0..s.cols {
            let jn = s.jitter_m * (2.0 * rng.random::<f64>() - 1.0);
            let je = s.jitter_m * (2.0 * rng.random::<f64>() - 1.0);
            obstacles.push(Obstacle::Cylinder {
                north_m: mm(i as f64 * s.spacing_m + jn),
                east_m: mm(j as f64 * s.spacing_m + je),
                radius_m: s.radius_m,
                height_m: s.height_m,
            });
        }
    }
    let bounds = Rect {
        north_min_m: -s.margin_m,
        north_max_m: (s.rows - 1) as f64 * s.spacing_m + s.margin_m,
        east_min_m: -s.margin_m,
        east_max_m: (s.cols - 1) as f64 * s.spacing_m + s.margin_m,
    };
    obstacles.extend(Obstacle::boundary_walls(
        &bounds,
        GENERATED_WALL_THICKNESS_M,
        s.height_m,
    ));
    let spawn = bounds.inset(0.5);
    World::new(
        format!("orchard-{seed}"),
        s.altitude_m,
        bounds,
        spawn,
        obstacles,
    )
}

fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn field(s: &FieldSpec, seed: u64) -> World {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let count = ((s.density_per_100m2 * s.bounds.area_m2() / 100.0).round() as usize)
        .min(MAX_GENERATED_OBSTACLES);
    let r_max = s
        .radius_max_m
        .max(s.box_half_max_m * std::f64::consts::SQRT_2);
    let wall_margin = if s.walls { s.min_gap_m } else { 0.0 };
    let area = s.bounds.inset(r_max + wall_margin);
    // A hash grid of placed bounding circles, cell = the largest possible centre distance
    // that can still conflict, so only the 3 x 3 neighbouring cells are looked at.
    let cell = (2.0 * r_max + s.min_gap_m).max(1e-3);
    let key = |n: f64, e: f64| ((n / cell).floor() as i64, (e / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<[f64; 3]>> = Default::default();
    let mut obstacles = Vec::with_capacity(count);
    let mut tries = 0usize;
    let max_tries = count.saturating_mul(60).max(1000);
    while obstacles.len() < count && tries < max_tries && area.area_m2() > 0.0 {
        tries += 1;
        let n = mm(area.north_min_m + (area.north_max_m - area.north_min_m) * rng.random::<f64>());
        let e = mm(area.east_min_m + (area.east_max_m - area.east_min_m) * rng.random::<f64>());
        let is_box = rng.random::<f64>() < s.box_fraction;
        let u = |rng: &mut rand_chacha::ChaCha8Rng, lo: f64, hi: f64| {
            mm(lo + (hi - lo) * rng.random::<f64>())
        };
        let (ob, r) = if is_box {
            let hl = u(&mut rng, s.box_half_min_m, s.box_half_max_m);
            let hw = u(&mut rng, s.box_half_min_m, s.box_half_max_m);
            let yaw = mm(180.0 * rng.random::<f64>());
            let ob = Obstacle::Box {
                north_m: n,
                east_m: e,
                half_length_m: hl,
                half_width_m: hw,
                yaw_deg: yaw,
                height_m: s.height_m,
            };
            (ob, (hl * hl + hw * hw).sqrt())
        } else {
            let r = u(&mut rng, s.radius_min_m, s.radius_max_m);
            let ob = Obstacle::Cylinder {
                north_m: n,
                east_m: e,
                radius_m: r,
                height_m: s.height_m,
            };
            (ob, r)
        };
        let (ki, kj) = key(n, e);
        let clash = (ki - 1..=ki + 1).any(|i| {
            (kj - 1..=kj + 1).any(|j| {
                grid.get(&(i, j)).is_some_and(|v| {
                    v.iter().any(|&[n2, e2, r2]| {
                        ((n - n2).powi(2) + (e - e2).powi(2)).sqrt() - r - r2 < s.min_gap_m
                    })
                })
            })
        });
        if !clash {
            grid.entry((ki, kj)).or_default().push([n, e, r]);
            obstacles.push(ob);
        }
    }
    if s.walls {
        obstacles.extend(Obstacle::boundary_walls(
            &s.bounds,
            GENERATED_WALL_THICKNESS_M,
            s.height_m,
        ));
    }
    World::new(
        format!("field-{seed}"),
        s.altitude_m,
        s.bounds,
        s.spawn,
        obstacles,
    )
}

/// One world of a suite: a file, or a generator with one seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteWorld {
    /// The row's name in reports.
    pub name: String,
    /// The narrowest free gap between obstacles, metres, as designed (the targets apply to
    /// worlds with gaps >= 4 m).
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

    fn field_spec(box_fraction: f64) -> FieldSpec {
        FieldSpec {
            bounds: Rect {
                north_min_m: 0.0,
                north_max_m: 40.0,
                east_min_m: 0.0,
                east_max_m: 40.0,
            },
            spawn: Rect {
                north_min_m: 5.0,
                north_max_m: 35.0,
                east_min_m: 5.0,
                east_max_m: 35.0,
            },
            altitude_m: 2.0,
            density_per_100m2: 3.0,
            box_fraction,
            radius_min_m: 0.2,
            radius_max_m: 0.5,
            box_half_min_m: 0.5,
            box_half_max_m: 1.5,
            min_gap_m: 4.0,
            height_m: 4.0,
            walls: true,
        }
    }

    /// The surface gap between every two non-wall obstacles, from the world's own geometry:
    /// the distance from a point on one footprint's boundary... approximated from below by
    /// the map distance at each obstacle centre minus its bounding radius.
    #[test]
    fn field_keeps_its_minimum_gap_and_is_seeded() {
        for bf in [0.0, 0.5, 1.0] {
            let s = field_spec(bf);
            let w = Generator::Field(s.clone()).build(7);
            assert_eq!(w, Generator::Field(s.clone()).build(7));
            assert_ne!(w.obstacles, Generator::Field(s.clone()).build(8).obstacles);
            let inner: Vec<_> = w
                .obstacles
                .iter()
                .filter(|o| !matches!(o, Obstacle::Wall { .. }))
                .collect();
            assert!(inner.len() > 10, "{bf}: {}", inner.len());
            let boxes = inner
                .iter()
                .filter(|o| matches!(o, Obstacle::Box { .. }))
                .count();
            assert_eq!(boxes == 0, bf == 0.0);
            assert_eq!(boxes == inner.len(), bf == 1.0);
            // every obstacle's centre is at least its bounding radius + gap from the others
            for o in &inner {
                let (n, e, r) = match o {
                    Obstacle::Cylinder {
                        north_m,
                        east_m,
                        radius_m,
                        ..
                    } => (*north_m, *east_m, *radius_m),
                    Obstacle::Box {
                        north_m,
                        east_m,
                        half_length_m,
                        half_width_m,
                        ..
                    } => (*north_m, *east_m, half_length_m.hypot(*half_width_m)),
                    Obstacle::Wall { .. } => unreachable!(),
                };
                let alone = World::new(
                    "x",
                    2.0,
                    w.bounds,
                    w.spawn,
                    inner
                        .iter()
                        .filter(|p| **p != *o)
                        .map(|p| (*p).clone())
                        .collect(),
                );
                let d = alone
                    .distance_to_obstacles(&qavoid_sitl::contract::geometry::Vec3::new(n, e, -2.0));
                assert!(d >= r + s.min_gap_m - 1e-6, "{bf}: {d} < {r} + gap");
            }
            w.validate(Path::new("gen")).unwrap();
        }
    }

    #[test]
    fn orchard_is_a_grid_inside_walls() {
        let s = OrchardSpec {
            rows: 5,
            cols: 6,
            spacing_m: 5.0,
            radius_m: 0.3,
            jitter_m: 0.5,
            margin_m: 3.0,
            altitude_m: 2.0,
            height_m: 4.0,
        };
        let w = Generator::Orchard(s).build(3);
        assert_eq!(w.obstacles.len(), 30 + 4);
        assert_eq!(w.bounds.north_max_m, 23.0);
        w.validate(Path::new("gen")).unwrap();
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
        };
        let e = w.validate(p, "world[0]").unwrap_err().to_string();
        assert!(e.contains("world[0].seed"), "{e}");
        let t = TrainingWorlds {
            file: None,
            generator: Some(Generator::Field(field_spec(0.5))),
            seeds: Some([10, 5]),
        };
        let e = t.validate(p, "worlds[1]").unwrap_err().to_string();
        assert!(e.contains("worlds[1].seeds"), "{e}");
        let mut bad = field_spec(1.5);
        bad.box_fraction = 1.5;
        let t = TrainingWorlds {
            generator: Some(Generator::Field(bad)),
            seeds: Some([1, 2]),
            file: None,
        };
        let e = t.validate(p, "worlds[0]").unwrap_err().to_string();
        assert!(e.contains("worlds[0].generator.box_fraction"), "{e}");
    }
}
