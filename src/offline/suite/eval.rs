//! Flying a suite: a table's greedy policy ([`DesignPolicy`], through the flight's decision
//! rule [`choose`]) or a baseline ([`Pilot`], the one registry of baselines from random
//! starts, also `qavoid eval --policy`), from the same starts in every world, to the largest budget; then
//! per world and budget the success, eq. 12 events, contacts and path per decision, and the
//! survival curve. Baselines fly the table's own moves: `random` (uniform, seeded), `forward`,
//! and `lookahead`, an upper bound that sees the true map (not learnable from a scan).

use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::world::World;

use crate::config::Fidelity;
use crate::flight::policy::action_design::ActionDesign;
use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::design_policy::{action_names, proposal_of};
use crate::flight::policy::proposal::{Policy, Proposal};
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::{choose, SafetyRules};
use crate::offline::env::{env_sim_config, mix_seed, Env, EnvError};
use crate::offline::fly::{agent_pose, fly};
use crate::offline::record::Trajectory;
use crate::offline::suite::lookahead::lookahead;
use crate::offline::suite::why::{self, classify, Why, WhyCounts};
use crate::offline::view::SensorView;

/// Who decides.
#[derive(Debug, Clone)]
pub enum Pilot {
    /// A table's greedy policy.
    Table(Box<DesignPolicy>),
    /// A uniformly random column, seeded.
    Random(Box<ChaCha8Rng>),
    /// The straight-ahead column (the first column if the design has none).
    Forward,
    /// The map-aware search: `depth` decisions ahead, keeping `clearance_m` from obstacles.
    Lookahead { depth: u32, clearance_m: f64 },
}

impl Pilot {
    /// The name in reports.
    pub fn kind(&self) -> &'static str {
        match self {
            Pilot::Table(_) => "table",
            Pilot::Random(_) => "random",
            Pilot::Forward => "forward",
            Pilot::Lookahead { .. } => "lookahead",
        }
    }

    /// The proposal, best first (a baseline proposes its one column); `names`: the
    /// design's column names for the decision log.
    pub fn propose(
        &mut self,
        scan: &qavoid_sitl::contract::scan::Scan,
        pose: &Pose,
        actions: &ActionDesign,
        names: &[&'static str],
        world: &World,
    ) -> Proposal {
        let one = |col: usize| proposal_of(0, [col], pose, actions, names);
        match self {
            Pilot::Table(p) => p.propose(scan, pose),
            Pilot::Random(rng) => one(rng.random_range(0..actions.count())),
            Pilot::Forward => one(actions.forward().unwrap_or(0)),
            Pilot::Lookahead { depth, clearance_m } => one(lookahead(
                world,
                actions,
                pose.pos_ned_m,
                pose.yaw_rad,
                *depth,
                *clearance_m,
            )
            .0),
        }
    }
}

/// How to fly a suite.
#[derive(Debug, Clone, PartialEq)]
pub struct SuiteOptions {
    pub starts: u32,
    pub max_budget: u32,
    pub seed: u64,
    /// The shield's threshold (`None`: off).
    pub shield_m: Option<f64>,
    /// The shield's side rule while the shield is on (`--shield-side-m`), metres.
    pub side_m: Option<f64>,
    /// Override the table's fidelity.
    pub fidelity: Option<Fidelity>,
    /// Trajectories kept per world for pictures.
    pub keep: usize,
}

/// One flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// Decisions flown (the last one is the failure when `eq12` or `contact`).
    pub decisions: u32,
    pub eq12: bool,
    pub contact: bool,
    /// Horizontal path after each decision, metres (cumulative).
    pub path_m: Vec<f32>,
    pub interventions: u32,
    /// Where the failure came from, on the map ([`crate::offline::suite::why`]).
    pub why: Option<Why>,
}

impl Flight {
    /// Within the first `b` decisions: (failed, eq. 12, contact, path).
    fn within(&self, b: u32) -> (bool, bool, bool, f64) {
        let failed = (self.eq12 || self.contact) && self.decisions <= b;
        let n = self.decisions.min(b) as usize;
        let path = if n == 0 {
            0.0
        } else {
            self.path_m[n - 1] as f64
        };
        (failed, failed && self.eq12, failed && self.contact, path)
    }

    /// Successful over the first `b` decisions: no event, and at least `min_m` per decision.
    pub fn success(&self, b: u32, min_m: f64) -> bool {
        let (failed, _, _, path) = self.within(b);
        !failed && path >= min_m * b as f64 - 1e-9
    }
}

/// Every flight of one pilot in one world, and the first trajectories.
#[derive(Debug, Clone)]
pub struct WorldFlights {
    pub flights: Vec<Flight>,
    pub trajectories: Vec<Trajectory>,
}

/// Flies `pilot` from `opts.starts` starts in `world` in the environment `table` was trained
/// in (its reward, simulator, start clearance; its design's moves and sensor layout).
pub fn fly_world(
    table: &DesignTable,
    world: Arc<World>,
    pilot: &mut Pilot,
    opts: &SuiteOptions,
) -> Result<WorldFlights, EnvError> {
    let lf = crate::offline::provenance::design_config(&table.meta)?;
    let mut cfg = lf.paper_config();
    if let Some(f) = opts.fidelity {
        cfg.sim.fidelity = f;
    }
    let sim = env_sim_config(&cfg, crate::offline::provenance::sim(&table.meta)?);
    let mut env = Env::new(&cfg, sim, world.clone(), opts.seed)?;
    env.set_max_steps(opts.max_budget);
    let actions = &lf.design.actions;
    let mut view = SensorView::new(lf.design.sensor);
    let names = action_names(actions);
    let rules = SafetyRules {
        shield_distance_m: opts.shield_m,
        fence: None,
        side_clearance_m: opts.side_m.filter(|_| opts.shield_m.is_some()),
    };
    // Measured at the first failure only: a world's gaps cost a pass over its obstacle pairs.
    let narrow = std::cell::OnceCell::new();
    let mut out = WorldFlights {
        flights: Vec::with_capacity(opts.starts as usize),
        trajectories: Vec::new(),
    };
    for i in 0..opts.starts {
        env.reset(mix_seed(opts.seed, i as u64))?;
        if let Pilot::Table(p) = pilot {
            p.forget();
        }
        let keep = out.trajectories.len() < opts.keep;
        let mut pts = vec![[env.pose().0.x, env.pose().0.y]];
        let mut last = env.pose().0;
        let mut f = Flight {
            decisions: 0,
            eq12: false,
            contact: false,
            path_m: Vec::with_capacity(opts.max_budget as usize),
            interventions: 0,
            why: None,
        };
        let mut path = 0.0;
        let mut recent: Vec<Pose> = Vec::with_capacity(4);
        loop {
            let pose = agent_pose(&env);
            if recent.len() == 3 {
                recent.remove(0);
            }
            recent.push(pose);
            let scan = view.deliver(env.scan()).clone();
            let proposal = pilot.propose(&scan, &pose, actions, &names, &world);
            let d = choose(&proposal, &scan, &pose, &rules);
            let flown = fly(&mut env, actions, &d, cfg.sim.fidelity, &rules, &mut view);
            let st = flown.step;
            let p = st.info.pos_ned_m;
            path += (p - last).xy().norm();
            last = p;
            f.decisions += 1;
            f.path_m.push(path as f32);
            f.interventions += flown.interventions;
            if keep {
                pts.push([p.x, p.y]);
            }
            if st.terminated {
                f.eq12 = st.info.collision;
                f.contact = st.info.contact;
                let clearance_m = lf.reward.d_collision_m + 0.05;
                let narrow =
                    narrow.get_or_init(|| why::narrow_gaps(&world, lf.reward.d_collision_m));
                let mut why = classify(&world, actions, clearance_m, &recent, p, narrow);
                why.move_visits = move_visits(pilot, proposal.state_id, d.action);
                f.why = Some(why);
                break;
            }
            if st.truncated {
                break;
            }
        }
        if keep {
            out.trajectories.push(Trajectory {
                points_ne_m: pts,
                collision: f.eq12,
                contact: f.contact,
                label: format!("start {i}"),
                goal_ne_m: None,
            });
        }
        out.flights.push(f);
    }
    Ok(out)
}

/// How often training tried the move a table flew in the row it flew it from (`None`: not a
/// table, or the paper design, whose decision log shows eq. 6's id, not the row).
fn move_visits(
    pilot: &Pilot,
    state_id: u32,
    action: Option<crate::flight::policy::proposal::ActionId>,
) -> Option<u64> {
    let (Pilot::Table(p), Some(a)) = (pilot, action) else {
        return None;
    };
    let t = &p.table;
    let paper = matches!(
        t.design().state,
        crate::flight::sense::state::StateDesign::Paper(_)
    ) && t.design().goal.is_none();
    let row = state_id as usize;
    (!paper && row < t.states()).then(|| t.visits(row)[a.index])
}

/// One row of a suite report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SuiteRow {
    pub world: String,
    pub min_gap_m: f64,
    pub policy: String,
    pub budget: u32,
    pub starts: u32,
    pub successes: u32,
    pub success_rate: f64,
    /// Flights ended by eq. 12 on the true scan within the budget.
    pub eq12_events: u32,
    /// Flights with physical contact within the budget.
    pub contacts: u32,
    /// Flights without an event that flew less than the required path.
    pub too_short: u32,
    /// Mean horizontal path per decision flown, metres.
    pub path_per_decision_m: f64,
    pub shield_interventions: u64,
    /// The failures within the budget, classified ([`crate::offline::suite::why`]).
    pub why: WhyCounts,
}

/// The rows of one pilot in one world, one per budget (`min_m`: the path per decision success
/// needs).
pub fn rows(
    world: &str,
    min_gap_m: f64,
    policy: &str,
    flights: &[Flight],
    budgets: &[u32],
    min_m: f64,
) -> Vec<SuiteRow> {
    budgets
        .iter()
        .map(|&b| {
            let (mut ok, mut eq12, mut contacts, mut short, mut per) = (0, 0, 0, 0, 0.0);
            let mut why = WhyCounts::default();
            for f in flights {
                let (failed, e, c, path) = f.within(b);
                if let Some(w) = f.why.as_ref().filter(|_| failed) {
                    why.add(w);
                }
                let s = f.success(b, min_m);
                ok += s as u32;
                eq12 += e as u32;
                contacts += c as u32;
                short += (!failed && !s) as u32;
                per += path / f.decisions.min(b).max(1) as f64;
            }
            let n = flights.len().max(1) as f64;
            SuiteRow {
                world: world.to_string(),
                min_gap_m,
                policy: policy.to_string(),
                budget: b,
                starts: flights.len() as u32,
                successes: ok,
                success_rate: ok as f64 / n,
                eq12_events: eq12,
                contacts,
                too_short: short,
                path_per_decision_m: per / n,
                shield_interventions: flights.iter().map(|f| f.interventions as u64).sum(),
                why,
            }
        })
        .collect()
}

/// The share of flights still successful after each decision `1..=max`.
pub fn survival(flights: &[Flight], max: u32, min_m: f64) -> Vec<f64> {
    let n = flights.len().max(1) as f64;
    (1..=max)
        .map(|k| flights.iter().filter(|f| f.success(k, min_m)).count() as f64 / n)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use qavoid_sitl::contract::geometry::Vec3;

    fn flight(decisions: u32, eq12: bool, per_m: f32) -> Flight {
        Flight {
            decisions,
            eq12,
            contact: false,
            path_m: (1..=decisions).map(|k| k as f32 * per_m).collect(),
            interventions: 0,
            why: None,
        }
    }

    #[test]
    fn success_needs_no_event_and_enough_path_within_the_budget() {
        let fs = vec![
            flight(100, false, 1.0), // flew everything
            flight(50, true, 1.0),   // eq. 12 at decision 50
            flight(100, false, 0.5), // safe but hovering
        ];
        let r = rows("w", 4.0, "t", &fs, &[10, 50, 100], 0.7);
        assert_eq!(r[0].successes, 2, "the failure at 50 is not within 10");
        assert_eq!(r[1].successes, 1);
        assert_eq!((r[1].eq12_events, r[1].too_short), (1, 1));
        assert_eq!(r[2].successes, 1);
        assert!((r[2].path_per_decision_m - (1.0 + 1.0 + 0.5) / 3.0).abs() < 1e-6);
        let s = survival(&fs, 100, 0.7);
        assert_eq!(s[0], 2.0 / 3.0);
        assert_eq!(s[49], 1.0 / 3.0);
    }

    #[test]
    fn lookahead_turns_away_from_a_wall_ahead() {
        use qavoid_sitl::world::{Obstacle, Rect};
        let r = Rect {
            north_min_m: -20.0,
            north_max_m: 20.0,
            east_min_m: -20.0,
            east_max_m: 20.0,
        };
        let w = World::new(
            "wall",
            2.0,
            r,
            r,
            vec![Obstacle::Wall {
                from: [1.8, -20.0],
                to: [1.8, 20.0],
                thickness_m: 0.2,
                height_m: 4.0,
            }],
        );
        let a = ActionDesign {
            headings_deg: vec![0.0, 90.0, -90.0],
            ..ActionDesign::default()
        };
        // heading north at the origin, a wall 1.8 m ahead: forward ends 0.7 m from it; left
        // and right are both open, and ties go in column order (left first)
        let (col, _) = lookahead(&w, &a, Vec3::new(0.0, 0.0, -2.0), 0.0, 4, 1.25);
        assert_eq!(col, 1);
        // facing south (away from the wall) forward is the first of the best
        let (col, _) = lookahead(
            &w,
            &a,
            Vec3::new(0.0, 0.0, -2.0),
            std::f64::consts::PI,
            4,
            1.25,
        );
        assert_eq!(col, 0);
    }
}
