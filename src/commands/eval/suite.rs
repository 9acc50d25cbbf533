//! `qavoid eval --suite FILE`: one or more tables (and, with `--baselines`, random, forward
//! and the map-aware lookahead on the first table's moves) flown from the same starts in every
//! world of a suite, on both cores; one row per world x budget x policy, the mean ± std and
//! min over the tables, and the survival curves in one picture.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::SeedableRng;

use qavoid_sitl::world::World;

use qavoid::flight::policy::table::DesignTable;
use qavoid::offline::env::mix_seed;
use qavoid::offline::suite::eval::{
    fly_world, rows, survival, Pilot, SuiteOptions, SuiteRow, WorldFlights,
};
use qavoid::offline::suite::plot::{survival_curves, Curve};
use qavoid::offline::suite::{Suite, SuiteFile};
use qavoid::offline::train::paper::Stats;

/// What `--suite` needs from the command line.
pub struct SuiteArgs<'a> {
    pub suite: &'a Path,
    pub tables: &'a [PathBuf],
    pub baselines: bool,
    /// The map lookahead's depth (`--lookahead-depth`); `None`: by the number of moves.
    pub lookahead_depth: Option<u32>,
    pub starts: Option<u32>,
    pub shield_m: Option<f64>,
    /// The shield's side rule (`--shield-side-m`), with the shield on.
    pub side_m: Option<f64>,
    pub fidelity: Option<qavoid::config::Fidelity>,
    pub json: bool,
    pub figure: Option<PathBuf>,
    pub map_world: Option<String>,
    /// Only the worlds of this family (their starts as in the whole suite).
    pub family: Option<String>,
}

/// Mean ± std and min over the tables, per world and budget.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Aggregate {
    pub world: String,
    pub min_gap_m: f64,
    pub budget: u32,
    pub tables: usize,
    pub success: Stats,
    pub eq12_events: u32,
    pub contacts: u32,
    pub path_per_decision_m: f64,
}

/// The whole report (`--json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SuiteReport {
    pub suite: String,
    pub starts: u32,
    pub seed: u64,
    pub shield_m: Option<f64>,
    pub fidelity: qavoid::config::Fidelity,
    pub tables: Vec<String>,
    pub rows: Vec<SuiteRow>,
    pub aggregate: Vec<Aggregate>,
}

/// What a suite run flies, resolved from the arguments before anything is flown: the suite,
/// the tables and the first one's config, the figure's path (checked writable), the worlds,
/// the options and every pilot (a name, the table whose moves it flies, the pilot).
struct Plan {
    sf: SuiteFile,
    tables: Vec<DesignTable>,
    first_config: qavoid::offline::train::long_flight::LongFlightConfig,
    fig: PathBuf,
    worlds: Vec<Arc<World>>,
    opts: SuiteOptions,
    pilots: Vec<(String, usize, Pilot)>,
    family: Option<String>,
}

/// Every (pilot, world)'s flights, sorted by world then pilot.
type Flown = Vec<(usize, usize, WorldFlights)>;

pub fn run(a: SuiteArgs) -> anyhow::Result<()> {
    let plan = plan(&a)?;
    let done = fly_all(&plan)?;
    let suite = &plan.sf.suite;
    let first = &plan.tables[0];
    let step_m = first.design().actions.step_m;
    let min_m = suite.min_step_share * step_m;
    let mut all_rows = Vec::new();
    for (p, w, f) in &done {
        let sw = &suite.worlds[*w];
        all_rows.extend(rows(
            &sw.name,
            sw.min_gap_m,
            &plan.pilots[*p].0,
            &f.flights,
            &suite.budgets,
            min_m,
        ));
    }
    let aggregate = aggregate(&all_rows, plan.tables.len(), &suite.budgets);
    let report = SuiteReport {
        suite: suite.name.clone(),
        starts: plan.opts.starts,
        seed: suite.seed,
        shield_m: a.shield_m,
        fidelity: a.fidelity.unwrap_or(plan.first_config.sim.fidelity),
        tables: a.tables.iter().map(|p| p.display().to_string()).collect(),
        rows: all_rows,
        aggregate,
    };
    draw_survival(&plan, &done, min_m, a.shield_m)?;
    if let Some(name) = &a.map_world {
        draw_world_map(&plan, &done, name)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", text(&report));
        println!("wrote {}", plan.fig.display());
    }
    Ok(())
}

/// Loads the suite and the tables, checks the figure's path, builds the worlds and the pilots.
fn plan(a: &SuiteArgs) -> anyhow::Result<Plan> {
    let sf = Suite::load(a.suite)?;
    let suite = &sf.suite;
    let tables: Vec<DesignTable> = a
        .tables
        .iter()
        .map(|p| qavoid::offline::provenance::load_table(p))
        .collect::<Result<_, _>>()?;
    let first = &tables[0];
    let first_config = qavoid::offline::provenance::design_config(&first.meta)?;
    let fig = a
        .figure
        .clone()
        .unwrap_or_else(|| a.tables[0].with_file_name(format!("survival-{}.png", suite.name)));
    qavoid_sitl::contract::config::check_output_file(&fig)?;
    let worlds: Vec<Arc<World>> = suite
        .worlds
        .iter()
        .map(|w| w.build(&sf.path).map(Arc::new))
        .collect::<Result<_, _>>()?;
    let opts = SuiteOptions {
        starts: a.starts.unwrap_or(suite.starts),
        max_budget: suite.max_budget(),
        seed: suite.seed,
        shield_m: a.shield_m,
        side_m: a.side_m,
        fidelity: a.fidelity,
        keep: 6,
    };
    let clearance_m = first_config.reward.d_collision_m + 0.05;
    let depth = a
        .lookahead_depth
        .unwrap_or(if first.design().actions.count() <= 3 {
            5
        } else {
            3
        });
    let mut pilots: Vec<(String, usize, Pilot)> = tables
        .iter()
        .enumerate()
        .map(|(i, t)| {
            (
                format!("table {}", a.tables[i].display()),
                i,
                Pilot::Table(Box::new(
                    qavoid::flight::policy::design_policy::DesignPolicy::new(t.clone()),
                )),
            )
        })
        .collect();
    if a.baselines {
        pilots.push((
            "random".into(),
            0,
            Pilot::Random(Box::new(rand_chacha::ChaCha8Rng::seed_from_u64(suite.seed))),
        ));
        pilots.push(("forward".into(), 0, Pilot::Forward));
        pilots.push((
            format!("lookahead (map, depth {depth})"),
            0,
            Pilot::Lookahead { depth, clearance_m },
        ));
    }
    if let Some(f) = &a.family {
        if !suite.worlds.iter().any(|w| w.family.as_ref() == Some(f)) {
            return Err(crate::commands::common::InputError(format!(
                "--family {f}: no world of suite `{}` is of that family",
                suite.name
            ))
            .into());
        }
    }
    Ok(Plan {
        sf,
        tables,
        first_config,
        fig,
        worlds,
        opts,
        pilots,
        family: a.family.clone(),
    })
}

/// Every (pilot, world) on both cores; each task owns its pilot copy and its environment. The
/// first failure stops the rest and is returned.
fn fly_all(plan: &Plan) -> anyhow::Result<Flown> {
    let Plan {
        sf,
        tables,
        worlds,
        opts,
        pilots,
        ..
    } = plan;
    let suite = &sf.suite;
    let only = plan.family.as_ref();
    let flown: Vec<usize> = (0..worlds.len())
        .filter(|&w| only.is_none_or(|f| suite.worlds[w].family.as_ref() == Some(f)))
        .collect();
    let tasks: Vec<(usize, usize)> = (0..pilots.len())
        .flat_map(|p| flown.iter().map(move |&w| (p, w)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::Mutex::new(Vec::<(usize, usize, WorldFlights)>::new());
    let failure = std::sync::Mutex::new(None::<qavoid::offline::env::EnvError>);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(2);
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(p, w)) = tasks.get(i) else { break };
                let (_, t, pilot) = &pilots[p];
                let mut pilot = pilot.clone();
                let o = SuiteOptions {
                    seed: mix_seed(opts.seed, w as u64),
                    ..opts.clone()
                };
                match fly_world(&tables[*t], worlds[w].clone(), &mut pilot, &o) {
                    Ok(f) => {
                        eprintln!("  {} in {}: done", pilots[p].0, suite.worlds[w].name);
                        done.lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .push((p, w, f))
                    }
                    Err(e) => {
                        *failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                        next.store(tasks.len(), std::sync::atomic::Ordering::Relaxed);
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(crate::commands::common::classify_env_error(e));
    }
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(p, w, _)| (*w, *p));
    Ok(done)
}

/// Survival: every flight in every world, per pilot (tables pooled into one curve).
fn draw_survival(
    plan: &Plan,
    done: &Flown,
    min_m: f64,
    shield_m: Option<f64>,
) -> anyhow::Result<()> {
    let (suite, tables, pilots, opts) = (&plan.sf.suite, &plan.tables, &plan.pilots, &plan.opts);
    let first = &tables[0];
    let mut curves: Vec<Curve> = Vec::new();
    let label_of = |p: usize| {
        if p < tables.len() {
            format!("{} ({} table(s))", first.design().summary(), tables.len())
        } else {
            pilots[p].0.clone()
        }
    };
    for p in 0..pilots.len() {
        if p > 0 && p < tables.len() {
            continue;
        }
        let flights: Vec<_> = done
            .iter()
            .filter(|(q, _, _)| if p == 0 { *q < tables.len() } else { *q == p })
            .flat_map(|(_, _, f)| f.flights.iter().cloned())
            .collect();
        curves.push(Curve {
            label: label_of(p),
            survival: survival(&flights, opts.max_budget, min_m),
        });
    }
    survival_curves(
        &plan.fig,
        &curves,
        &format!(
            "suite {}: share of flights still successful ({} starts per world, {} worlds{})",
            suite.name,
            opts.starts,
            plan.worlds.len(),
            shield_m.map_or(String::new(), |m| format!(", shield {m} m"))
        ),
    )?;
    Ok(())
}

/// `--map-world NAME`: the first table's flights drawn over that world's map.
fn draw_world_map(plan: &Plan, done: &Flown, name: &str) -> anyhow::Result<()> {
    let suite = &plan.sf.suite;
    let Some(w) = suite.worlds.iter().position(|w| w.name == name) else {
        return Err(crate::commands::common::InputError(format!(
            "--map-world {name}: the suite has no such world (it has: {})",
            suite
                .worlds
                .iter()
                .map(|w| w.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
        .into());
    };
    let (_, _, f) = done
        .iter()
        .find(|(p, q, _)| *p == 0 && *q == w)
        .expect("flown");
    let png = plan.fig.with_file_name(format!("flights-{name}.png"));
    qavoid::offline::figures::world_map(
        &png,
        &plan.worlds[w],
        &f.trajectories,
        &[],
        &format!(
            "{} decisions in unseen `{name}`: {}",
            plan.opts.max_budget,
            plan.tables[0].design().summary()
        ),
    )?;
    eprintln!("wrote {}", png.display());
    Ok(())
}

fn aggregate(rows: &[SuiteRow], tables: usize, budgets: &[u32]) -> Vec<Aggregate> {
    let mut out = Vec::new();
    let mut worlds: Vec<(&str, f64)> = Vec::new();
    for r in rows {
        if !worlds.iter().any(|w| w.0 == r.world) {
            worlds.push((&r.world, r.min_gap_m));
        }
    }
    for (w, gap) in worlds {
        for &b in budgets {
            let rs: Vec<&SuiteRow> = rows
                .iter()
                .filter(|r| r.world == w && r.budget == b && r.policy.starts_with("table "))
                .take(tables)
                .collect();
            if rs.is_empty() {
                continue;
            }
            let sr: Vec<f64> = rs.iter().map(|r| r.success_rate).collect();
            out.push(Aggregate {
                world: w.to_string(),
                min_gap_m: gap,
                budget: b,
                tables: rs.len(),
                success: Stats::of(&sr),
                eq12_events: rs.iter().map(|r| r.eq12_events).sum(),
                contacts: rs.iter().map(|r| r.contacts).sum(),
                path_per_decision_m: rs.iter().map(|r| r.path_per_decision_m).sum::<f64>()
                    / rs.len() as f64,
            });
        }
    }
    out
}

fn text(r: &SuiteReport) -> String {
    let mut s = format!(
        "suite {} ({} starts per world, seed {:#x}, {:?}{}):\n",
        r.suite,
        r.starts,
        r.seed,
        r.fidelity,
        r.shield_m
            .map_or(", shield off".into(), |m| format!(", shield on at {m} m"))
    );
    s.push_str("| world | gap m | budget | policy | success | eq. 12 | contacts | too short | m / decision |\n|---|---|---|---|---|---|---|---|---|\n");
    for x in &r.rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.1}% ({}/{}) | {} | {} | {} | {:.2} |\n",
            x.world,
            x.min_gap_m,
            x.budget,
            x.policy,
            100.0 * x.success_rate,
            x.successes,
            x.starts,
            x.eq12_events,
            x.contacts,
            x.too_short,
            x.path_per_decision_m
        ));
    }
    if r.tables.len() > 1 {
        s.push_str(&format!(
            "\nover the {} tables: success mean ± std (min)\n| world | budget | success | eq. 12 | contacts |\n|---|---|---|---|---|\n",
            r.tables.len()
        ));
        for a in &r.aggregate {
            s.push_str(&format!(
                "| {} | {} | {:.1}% ± {:.1} (min {:.1}%) | {} | {} |\n",
                a.world,
                a.budget,
                100.0 * a.success.mean,
                100.0 * a.success.std,
                100.0 * a.success.min,
                a.eq12_events,
                a.contacts
            ));
        }
    }
    s
}
