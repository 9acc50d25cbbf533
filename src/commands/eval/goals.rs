//! `qavoid eval --suite FILE --goals N`: N random start/goal pairs per suite world (goals
//! 10-40 m away), flown by every goal pilot (`qavoid::offline::eval::goals::GoalPilot`) on the same
//! pairs, in the environment of the table given (its config and simulator); one Markdown row
//! (or JSON) per world x pilot: reach rate, eq. 12 events, contacts, give-ups, time and path
//! against the straight line, mean ground speed. `--seed` draws the pairs (the same seed, the
//! same pairs). Tables after the first (`--more-qtables`) fly the same pairs: a goal table
//! stop-and-go, a cruise table (issue 19) on the move, with a speed figure per world.

use std::path::Path;
use std::sync::Arc;

use qavoid_sitl::world::World;

use super::super::common::InputError;
use qavoid::flight::policy::cruise_policy::CruisePolicy;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::offline::env::Env;
use qavoid::offline::eval::cruise::{fly_goals_cruise, CruiseRun};
use qavoid::offline::eval::cruise_stats::CruiseStats;
use qavoid::offline::eval::goals::{
    fly_goals, goal_pairs, GoalEvalOptions, GoalPilot, GoalRow, GoalRun, Pilot,
};
use qavoid::offline::record::Trajectory;
use qavoid::offline::suite::Suite;

/// A goal's clearance from every obstacle surface, metres.
pub const GOAL_CLEARANCE_M: f64 = 2.0;

/// A learned pilot of the evaluation: a goal table (stop-and-go) or a cruise table.
enum Learned {
    Goal(Box<DesignPolicy>),
    Cruise(
        Box<CruisePolicy>,
        Option<qavoid_sitl::control::ResponseRanges>,
    ),
}

/// The learned pilot of a table, `None` for a goal-free stop-and-go table (it only lends the
/// first table's environment).
fn learned(t: qavoid::flight::policy::table::DesignTable) -> anyhow::Result<Option<Learned>> {
    if t.design().cruise.is_some() {
        let ranges = qavoid::offline::provenance::design_config(&t.meta)?
            .cruise
            .unwrap_or_default()
            .response;
        let p = CruisePolicy::new(t).map_err(InputError)?;
        return Ok(Some(Learned::Cruise(Box::new(p), Some(ranges))));
    }
    Ok(t.design()
        .goal
        .is_some()
        .then(|| Learned::Goal(Box::new(DesignPolicy::new(t)))))
}

/// The learned pilots of the first table and `more_tables`, in order.
fn learned_pilots(
    first: qavoid::flight::policy::table::DesignTable,
    more_tables: &[std::path::PathBuf],
) -> anyhow::Result<Vec<Learned>> {
    let mut tables = vec![learned(first)?];
    for p in more_tables {
        tables.push(learned(qavoid::offline::provenance::load_design_table(p)?)?);
    }
    Ok(tables.into_iter().flatten().collect())
}

/// One row of the output: a pilot in a world, and for a cruise table what limited it.
#[derive(serde::Serialize)]
struct Row {
    #[serde(flatten)]
    row: GoalRow,
    #[serde(skip_serializing_if = "Option::is_none")]
    cruise: Option<CruiseStats>,
}

/// A world and the name its rows go under.
type NamedWorld = (String, Arc<World>);

/// Where the pairs are flown: every world of a suite file, or one world file.
pub enum Worlds<'a> {
    /// A suite's worlds, or only those of one family (`--family`; each world's pairs are drawn
    /// from the seed and the world alone, so they are the pairs the whole suite flies there).
    Suite(&'a Path, Option<&'a str>),
    One(&'a Path),
}

impl Worlds<'_> {
    /// The worlds (name, built world) and the name the report goes under.
    fn load(&self) -> anyhow::Result<(String, Vec<NamedWorld>)> {
        match self {
            Worlds::Suite(path, family) => {
                let sf = Suite::load(path)?;
                let mut worlds = Vec::new();
                for w in &sf.suite.worlds {
                    if family.is_none_or(|f| w.family.as_deref() == Some(f)) {
                        worlds.push((w.name.clone(), Arc::new(w.build(&sf.path)?)));
                    }
                }
                if let (Some(f), true) = (family, worlds.is_empty()) {
                    return Err(InputError(format!(
                        "--family {f}: no world of suite `{}` ({}) is of that family",
                        sf.suite.name,
                        path.display()
                    ))
                    .into());
                }
                let only = family.map_or(String::new(), |f| format!(", family `{f}`"));
                Ok((format!("suite `{}`{only}", sf.suite.name), worlds))
            }
            Worlds::One(path) => {
                let w = World::load(path)?;
                Ok((
                    format!("world `{}`", path.display()),
                    vec![(w.name.clone(), Arc::new(w))],
                ))
            }
        }
    }
}

/// `qavoid eval ... --goals N`: what to fly, with what, how many pairs, how it is reported.
pub struct GoalsArgs<'a> {
    pub worlds: Worlds<'a>,
    pub table: &'a Path,
    pub more_tables: &'a [std::path::PathBuf],
    pub pairs: u32,
    pub seed: u64,
    /// Decisions at most per pair (`None`: the evaluation's default, 300).
    pub max_decisions: Option<u32>,
    pub json: bool,
    pub pictures: Option<&'a Path>,
    pub ground_clearance_m: f64,
    pub baselines: bool,
    /// The layout delivered to cruise tables (`None`: the one each was trained on).
    pub sensor: Option<&'a str>,
    /// The shield's side rule for the pilots that fly the shield (`--shield-side-m`).
    pub side_m: Option<f64>,
}

pub fn run(a: GoalsArgs) -> anyhow::Result<()> {
    let GoalsArgs {
        worlds,
        table,
        more_tables,
        pairs,
        seed,
        max_decisions,
        json,
        pictures,
        ground_clearance_m,
        baselines,
        sensor,
        side_m,
    } = a;
    let sensor = sensor
        .map(qavoid::flight::sense::sensor::SensorLayout::parse)
        .transpose()
        .map_err(|e| InputError(format!("--sensor: {e}")))?;
    if pairs == 0 {
        return Err(InputError("--goals 0: give at least 1 pair per world".into()).into());
    }
    if max_decisions == Some(0) {
        return Err(InputError("--steps 0: give at least 1 decision per pair".into()).into());
    }
    if let Some(d) = pictures {
        qavoid_sitl::contract::config::check_output_dir(d)?;
        std::fs::create_dir_all(d)
            .map_err(|e| InputError(format!("cannot create {}: {e}", d.display())))?;
    }
    let (title, worlds) = worlds.load()?;
    let t = qavoid::offline::provenance::load_table(table)?;
    let mut cfg = qavoid::offline::provenance::design_config(&t.meta)?.paper_config();
    // Goals are flown in physics, as flight flies them, whatever the table trained in.
    cfg.sim.fidelity = qavoid::config::Fidelity::Physics;
    let sim = qavoid::offline::provenance::sim(&t.meta)?;
    // A goal-conditioned or cruise table flies too, on the same pairs; a goal-free one only
    // lends its environment (the baselines are not trained).
    let tables = learned_pilots(t, more_tables)?;
    if let Some(flown) = sensor {
        for l in &tables {
            if let Learned::Cruise(p, _) = l {
                // the same check flight makes of the vehicle's first scan
                p.check_layout(flown)
                    .map_err(|why| InputError(format!("--sensor {}: {why}", flown.name())))?;
            }
        }
    }
    let pilots: Vec<Pilot> = Pilot::BASELINES
        .into_iter()
        .filter(|_| baselines)
        .chain(tables.iter().filter_map(|l| match l {
            Learned::Goal(p) => Some(Pilot::Learned(p.as_ref())),
            Learned::Cruise(..) => None,
        }))
        .collect();
    // (A world flown below the clearance keeps every return: the rule is off below it.)
    let ground = qavoid::flight::ground::GroundFilter::from_flag(
        "--ground-clearance-m",
        ground_clearance_m,
        None,
    )
    .map_err(InputError)?;
    let defaults = GoalEvalOptions::default();
    let opts = GoalEvalOptions {
        pairs,
        seed,
        shield_m: cfg.reward.d_collision_m,
        side_m,
        ground,
        max_decisions: max_decisions.unwrap_or(defaults.max_decisions),
        sensor,
        ..defaults
    };
    let mut rows = Vec::new();
    for (name, world) in &worlds {
        let mut env = Env::new(&cfg, sim.clone(), world.clone(), opts.seed)?;
        // Goals keep the planners' margin (shield + 0.3 m) and a little more from every
        // obstacle surface: a goal 1.3 m from a post can only be reached by grazing it.
        let clearance_m = GOAL_CLEARANCE_M.max(cfg.training.start_clearance_m);
        let pairs = goal_pairs(&mut env, world, clearance_m, &opts)?;
        let drawn = pilots.last().map(Pilot::kind);
        for pilot in &pilots {
            let runs = fly_goals(&cfg, sim.clone(), world.clone(), *pilot, &pairs, &opts)?;
            rows.push(Row {
                row: GoalRow::of(name, pilot.kind(), &runs),
                cruise: None,
            });
            if let (Some(dir), true) = (pictures, Some(pilot.kind()) == drawn) {
                let png = dir.join(format!("goals-{name}.png"));
                draw(&png, name, world, &runs, pilot.kind().name())?;
                eprintln!("picture: {}", png.display());
            }
        }
        for l in &tables {
            if let Learned::Cruise(p, ranges) = l {
                let flown = (name.as_str(), &**p, ranges);
                rows.push(fly_cruise(
                    &cfg, &sim, world, flown, &pairs, &opts, pictures,
                )?);
            }
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    print_rows(&title, &opts, &rows);
    Ok(())
}

/// The Markdown table of `rows` under a line saying what was flown (`title`, the options).
fn print_rows(title: &str, opts: &GoalEvalOptions, rows: &[Row]) {
    println!(
        "goals: {title}, {} pairs per world (seed {:#x}), goals {}-{} m away and {GOAL_CLEARANCE_M} m clear, shield {} m, {} decisions at most",
        opts.pairs, opts.seed, opts.min_distance_m, opts.max_distance_m, opts.shield_m, opts.max_decisions
    );
    println!("| world | pilot | pairs | reached | eq. 12 | contacts | gave up | time (s) | path / straight | speed (m/s) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for Row { row: r, .. } in rows {
        println!(
            "| {} | {} | {} | {:.0}% | {} | {} | {} | {} | {} | {} |",
            r.world,
            r.pilot.name(),
            r.pairs,
            100.0 * r.reach_rate,
            r.eq12_events,
            r.contacts,
            r.gave_up,
            or_dash(r.mean_time_s, 1),
            or_dash(r.mean_path_ratio, 2),
            or_dash(r.mean_speed_mps, 2)
        );
    }
    for r in rows {
        if let Some(c) = &r.cruise {
            println!("\n{} (cruise table): {}", r.row.world, c.summary());
        }
    }
}

/// A cruise table on the world's pairs: its row, and with `pictures` its paths and its speed
/// figure (`cruise-W.png`, `speed-W.png`).
fn fly_cruise(
    cfg: &qavoid::config::PaperConfig,
    sim: &qavoid_sitl::sim::SimConfig,
    world: &Arc<World>,
    (name, p, ranges): (
        &str,
        &CruisePolicy,
        &Option<qavoid_sitl::control::ResponseRanges>,
    ),
    pairs: &[(u64, qavoid::flight::goal::geo::PointNe)],
    opts: &GoalEvalOptions,
    pictures: Option<&Path>,
) -> anyhow::Result<Row> {
    let runs = fly_goals_cruise(
        cfg,
        sim.clone(),
        world.clone(),
        p,
        ranges.clone(),
        pairs,
        opts,
    )?;
    let goal_runs: Vec<GoalRun> = runs.iter().map(|r| r.run.clone()).collect();
    if let Some(dir) = pictures {
        let png = dir.join(format!("cruise-{name}.png"));
        draw(&png, name, world, &goal_runs, GoalPilot::Cruise.name())?;
        let speed = dir.join(format!("speed-{name}.png"));
        draw_speed(&speed, name, &runs)?;
        eprintln!("pictures: {}, {}", png.display(), speed.display());
    }
    let mut stats = CruiseStats::new(p.cruise().speeds_mps.len());
    for r in &runs {
        stats.add(&r.stats);
    }
    Ok(Row {
        row: GoalRow::of(name, GoalPilot::Cruise, &goal_runs),
        cruise: Some(stats),
    })
}

/// A pilot's flights over the world, each with its goal: every flight that ended in a contact
/// or did not arrive first (they are what a reader looks for), then the first others, up to
/// [`PICTURE_FLIGHTS`]; each labelled with its pair's number.
fn draw(
    png: &Path,
    name: &str,
    world: &World,
    runs: &[GoalRun],
    pilot: &str,
) -> anyhow::Result<()> {
    let trajectories: Vec<Trajectory> = shown_flights(runs)
        .into_iter()
        .map(|i| (i, &runs[i]))
        .map(|(i, r)| Trajectory {
            points_ne_m: r.path_ne_m.clone(),
            collision: false,
            contact: r.contact,
            label: format!(
                "pair {}: {}",
                i + 1,
                if r.reached {
                    format!("reached, {:.2} x", r.path_m / r.straight_m.max(1e-9))
                } else if r.gave_up {
                    "gave up".into()
                } else {
                    "not reached".into()
                }
            ),
            goal_ne_m: Some(r.goal_ne_m),
        })
        .collect();
    // The suite's name for the world (its generated world's own name is a seed's).
    let title = if name == world.name {
        format!("goals in {name} ({pilot}, physics, shield on)")
    } else {
        format!(
            "goals in {name} (world {}, {pilot}, physics, shield on)",
            world.name
        )
    };
    qavoid::offline::figures::world_map(png, world, &trajectories, &[], &title)?;
    Ok(())
}

/// Flights drawn per world picture (more hide each other).
const PICTURE_FLIGHTS: usize = 8;

/// Which flights a world's picture draws, by index: those that ended in a contact or did not
/// arrive, then the others, in order, at most [`PICTURE_FLIGHTS`].
fn shown_flights(runs: &[GoalRun]) -> Vec<usize> {
    let failed = |r: &GoalRun| r.contact || !r.reached;
    let (bad, good): (Vec<usize>, Vec<usize>) = (0..runs.len()).partition(|&i| failed(&runs[i]));
    bad.into_iter().chain(good).take(PICTURE_FLIGHTS).collect()
}

/// Speed along the path of the first cruise flights of a world: what a user wants to see of a
/// flight at cruise (where it slowed, where it braked).
fn draw_speed(png: &Path, world: &str, runs: &[CruiseRun]) -> anyhow::Result<()> {
    let series: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .take(SPEED_FLIGHTS)
        .enumerate()
        .map(|(i, r)| {
            let outcome = if r.run.reached {
                format!("reached in {:.1} s", r.run.time_s)
            } else if r.run.contact {
                "contact".into()
            } else {
                "not reached".into()
            };
            (
                format!("pair {}: {outcome}", i + 1),
                r.trace.iter().map(|t| (t[1], t[2])).collect(),
            )
        })
        .collect();
    let title = format!("cruise speed along the path in {world} (physics)");
    qavoid::offline::cruise_plot::speed_along_path(png, &title, &series)?;
    Ok(())
}

/// Flights in a speed figure.
const SPEED_FLIGHTS: usize = 5;

/// A mean with `decimals`, or "-" when there is nothing to average (a pilot that reached no
/// goal has no time or path ratio).
fn or_dash(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_draws_the_failed_flights_first_then_the_first_others() {
        let run = |reached: bool, contact: bool| {
            let mut r = GoalRun::start(
                [0.0, 0.0],
                qavoid::flight::goal::geo::PointNe::new(10.0, 0.0),
                1.0,
            );
            (r.reached, r.contact) = (reached, contact);
            r
        };
        // 12 flights: 10 reached, pair 10 ended in a contact and pair 12 did not arrive
        let mut runs: Vec<GoalRun> = (0..12).map(|_| run(true, false)).collect();
        runs[9] = run(false, true);
        runs[11] = run(false, false);
        assert_eq!(shown_flights(&runs), vec![9, 11, 0, 1, 2, 3, 4, 5]);
        assert_eq!(shown_flights(&runs[..3]), vec![0, 1, 2]);
    }
}
