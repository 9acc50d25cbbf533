//! The generalization suite (issue 11): `configs/suites/*.toml` names worlds (world files, or
//! a generator spec and a seed never trained on) and decision budgets; [`eval`] flies a table
//! or a baseline from the same starts in every world and reports, per world and budget,
//! success (no eq. 12 event on the true scan and no contact at every decision, **and** at least
//! `min_step_share` x the step length flown per decision on average), eq. 12 events, contacts
//! and path per decision, and the survival curve.

pub mod eval;
pub mod lookahead;
pub mod plot;
pub mod why;
pub mod worlds;

use std::path::{Path, PathBuf};

use qavoid_sitl::contract::config::{Check, ConfigError};

pub use worlds::{Generator, SuiteWorld, TrainingWorlds, MAX_SEED};

/// A suite file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    pub name: String,
    /// Decision budgets, increasing (e.g. 10, 100, 1000); flights fly the largest.
    pub budgets: Vec<u32>,
    /// Starts per world.
    pub starts: u32,
    /// Seed of the starts (every table and baseline gets the same starts).
    pub seed: u64,
    /// Success needs at least this share of the step length flown per decision (0.7).
    #[serde(default = "default_step_share")]
    pub min_step_share: f64,
    #[serde(rename = "world")]
    pub worlds: Vec<SuiteWorld>,
}

fn default_step_share() -> f64 {
    0.7
}

/// A loaded suite and where it came from (relative world files resolve against it).
#[derive(Debug, Clone)]
pub struct SuiteFile {
    pub suite: Suite,
    pub path: PathBuf,
}

impl Suite {
    pub fn load(path: &Path) -> Result<SuiteFile, ConfigError> {
        let suite: Suite = qavoid_sitl::contract::config::load_toml(path)?;
        suite.validate(path)?;
        Ok(SuiteFile {
            suite,
            path: path.to_path_buf(),
        })
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.int_range("budgets", self.budgets.len() as u64, 1, 16)?;
        for (i, w) in self.budgets.windows(2).enumerate() {
            c.require(
                w[1] > w[0],
                &format!("budgets[{}]", i + 1),
                w[1] as f64,
                "budgets must be increasing",
            )?;
        }
        for (i, &b) in self.budgets.iter().enumerate() {
            c.int_range(&format!("budgets[{i}]"), b as u64, 1, 1_000_000)?;
        }
        c.int_range("starts", self.starts as u64, 1, 1_000_000)?;
        c.int_range("seed", self.seed, 0, MAX_SEED)?;
        c.range("min_step_share", self.min_step_share, 0.0, 1.0)?;
        c.int_range("world", self.worlds.len() as u64, 1, 1000)?;
        for (i, w) in self.worlds.iter().enumerate() {
            w.validate(path, &format!("world[{i}]"))?;
        }
        Ok(())
    }

    /// The generator seeds this suite flies.
    pub fn seeds(&self) -> Vec<u64> {
        self.worlds.iter().filter_map(|w| w.seed).collect()
    }

    /// The largest budget.
    pub fn max_budget(&self) -> u32 {
        self.budgets.iter().copied().max().unwrap_or(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo(p: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
    }

    fn files(dir: &str) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(repo(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn shipped_suites_load_and_build_every_world() {
        let suites = files("configs/suites");
        assert!(!suites.is_empty());
        for p in suites {
            let s = Suite::load(&p).unwrap_or_else(|e| panic!("{e}"));
            for w in &s.suite.worlds {
                let world = w.build(&p).unwrap_or_else(|e| panic!("{}: {e}", w.name));
                world
                    .validate(&p)
                    .unwrap_or_else(|e| panic!("{}: {e}", w.name));
                assert!(!world.obstacles.is_empty(), "{}", w.name);
            }
        }
    }

    #[test]
    fn generalization_suites_state_their_narrowest_gap_as_measured() {
        // The targets of issue 21 apply to worlds whose gaps are at least 4 m, so the two suites
        // judged by them (the families' held-out worlds and the foreign ones) must not claim
        // more than their geometry gives. A gap narrower than twice the 1.2 m collision distance
        // cannot be entered (a slot the table must keep out of) and does not count; walls are
        // obstacles like any other (a corner pocket is a gap). The other suites state their
        // generator's gap parameter (an orchard's aisles, not the spacing along a row).
        let enterable_m = 2.0 * 1.2;
        for name in [
            "configs/suites/foreign.toml",
            "configs/suites/families.toml",
        ] {
            let p = repo(name);
            let s = Suite::load(&p).unwrap_or_else(|e| panic!("{e}"));
            for w in &s.suite.worlds {
                let world = w.build(&p).unwrap_or_else(|e| panic!("{}: {e}", w.name));
                let too_narrow: Vec<_> = world
                    .gaps_below(w.min_gap_m - 0.005)
                    .into_iter()
                    .filter(|g| g.width_m >= enterable_m)
                    .collect();
                assert!(
                    too_narrow.is_empty(),
                    "{name}: world `{}` states min_gap_m = {} but has {} narrower gaps, the first {:.3} m at {:?}",
                    w.name,
                    w.min_gap_m,
                    too_narrow.len(),
                    too_narrow[0].width_m,
                    too_narrow[0].mid_ne_m
                );
            }
        }
    }

    #[test]
    fn training_families_keep_4_m_gaps_with_the_walls_counted() {
        // The same measure on the training worlds of configs/broad.toml (the eight families):
        // only `narrow` (gaps down to 2.5 m by design) may have an enterable gap under 4 m, so
        // no other family ever shows a corner pocket like the foreign garage's. A few worlds
        // per family, spread over each seed range.
        let p = repo("configs/broad.toml");
        let c = crate::offline::train::long_flight::LongFlightConfig::load(&p)
            .unwrap_or_else(|e| panic!("{e}"));
        for tw in &c.worlds {
            let narrow_family = tw.family.as_deref() == Some("narrow");
            let n = tw.len();
            for k in [0, n / 3, 2 * n / 3, n - 1] {
                let w = tw.build(k, &p).unwrap_or_else(|e| panic!("{e}"));
                let g = crate::offline::suite::why::narrow_gaps(&w, 1.2);
                assert!(
                    narrow_family || g.is_empty(),
                    "{:?} world {k}: {} enterable gaps under 4 m, the first {:.2} m at {:?}",
                    tw.family,
                    g.len(),
                    g[0].width_m,
                    g[0].mid_ne_m
                );
            }
        }
    }

    #[test]
    fn suite_seeds_never_overlap_training_seeds() {
        // GIVEN every shipped long-flight training config (and grid) and every suite
        let mut ranges: Vec<(PathBuf, [u64; 2])> = Vec::new();
        for p in files("configs") {
            let text = std::fs::read_to_string(&p).unwrap();
            if !text.contains("[[worlds]]") {
                continue;
            }
            let c = crate::offline::train::long_flight::LongFlightConfig::load(&p)
                .unwrap_or_else(|e| panic!("{e}"));
            ranges.extend(c.training_seeds().into_iter().map(|r| (p.clone(), r)));
        }
        for p in files("configs/grids") {
            let g = crate::offline::sweep::Grid::load(&p).unwrap_or_else(|e| panic!("{e}"));
            ranges.extend(g.training_seeds().into_iter().map(|r| (p.clone(), r)));
        }
        assert!(!ranges.is_empty(), "no training config found");
        for s in files("configs/suites") {
            let suite = Suite::load(&s).unwrap().suite;
            for seed in suite.seeds() {
                for (p, [a, b]) in &ranges {
                    assert!(
                        !(*a..=*b).contains(&seed),
                        "{} seed {seed} is a training seed of {}",
                        s.display(),
                        p.display()
                    );
                }
            }
        }
    }

    #[test]
    fn bad_suites_name_the_field() {
        let p = Path::new("s.toml");
        for (text, field) in [
            ("budgets = [100, 10]", "budgets[1]"),
            ("budgets = []", "budgets"),
            ("starts = 0", "starts"),
        ] {
            let base = format!(
                "name = \"x\"\nseed = 1\n{}\n{}\n[[world]]\nname = \"w\"\nmin_gap_m = 4.0\nfile = \"w.toml\"\n",
                if text.starts_with("budgets") { text } else { "budgets = [10]" },
                if text.starts_with("starts") { text } else { "starts = 5" },
            );
            let s: Suite = qavoid_sitl::contract::config::parse_toml(&base, p).unwrap();
            let e = s.validate(p).unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }
}
