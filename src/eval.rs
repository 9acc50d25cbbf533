//! Evaluation of a trained table: its greedy policy (ties forward first, as in flight) from many
//! random valid starts, for a number of decisions (10, the paper's episode; 100+ for long
//! flights). Success = no paper collision and no physical contact over all decisions.
//!
//! The environment is the one the table was trained in: its recorded config, simulator config
//! and (unless another is given) world.

use std::sync::Arc;

use qavoid_sitl::world::World;

use qavoid_sitl::sim::SimConfig;

use qavoid_sitl::math::Vec3;

use crate::agent::{Action, ActionConfig, QTable};
use crate::config::{Fidelity, PaperConfig};
use crate::env::{mix_seed, Env, EnvError};
use crate::figures::Trajectory;
use crate::perception::State;

/// How to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    /// Random starts (default 1000).
    pub starts: u32,
    /// Decisions per start (default 10).
    pub steps: u32,
    /// Seed of the starts (the same seed gives every table the same starts).
    pub seed: u64,
    /// How many trajectories to keep for the Fig. 10 picture (the first ones).
    pub keep_trajectories: usize,
    /// Override the table's fidelity.
    pub fidelity: Option<Fidelity>,
}

/// The default seed of evaluation starts, apart from training seeds.
pub const EVAL_SEED: u64 = 0x5EED_E7A1;

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            starts: 1000,
            steps: 10,
            seed: EVAL_SEED,
            keep_trajectories: 8,
            fidelity: None,
        }
    }
}

/// Success by part of the spawn region (a 3 x 3 grid, row 0 = south, col 0 = west).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RegionReport {
    pub row: usize,
    pub col: usize,
    pub north_m: [f64; 2],
    pub east_m: [f64; 2],
    pub starts: u32,
    pub successes: u32,
    pub success_rate: f64,
}

/// What an evaluation found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EvalReport {
    pub world: String,
    pub fidelity: Fidelity,
    pub seed: u64,
    pub starts: u32,
    pub steps: u32,
    /// Starts that flew all `steps` decisions without collision or contact.
    pub successes: u32,
    pub success_rate: f64,
    /// Episodes ended by the paper's collision rule (eq. 12).
    pub collisions: u32,
    /// Episodes with physical contact (ground truth).
    pub contacts: u32,
    /// Mean decisions completed before a collision (or all of them).
    pub mean_steps: f64,
    /// Mean horizontal path length flown, metres.
    pub mean_path_m: f64,
    /// Moves that ended by timeout rather than reaching the pose (physics fidelity).
    pub move_timeouts: u64,
    pub regions: Vec<RegionReport>,
    /// The first trajectories, for the picture.
    #[serde(skip)]
    pub trajectories: Vec<Trajectory>,
}

/// Grid size of the per-region breakdown.
const GRID: usize = 3;

/// Evaluates `table`'s greedy policy in `world` (default: the world recorded in the table).
pub fn evaluate(
    table: &QTable,
    world: Option<Arc<World>>,
    opts: &EvalOptions,
) -> Result<EvalReport, EnvError> {
    let world = world.unwrap_or_else(|| Arc::new(table.meta.world.clone()));
    evaluate_policy(
        &table.meta.config,
        table.meta.sim.clone(),
        world,
        opts,
        &mut |s, _| table.greedy(s),
    )
}

/// Evaluates any policy (a table's greedy one, a random baseline...) in the environment of
/// `cfg` and `sim`.
pub fn evaluate_policy(
    cfg: &PaperConfig,
    sim: SimConfig,
    world: Arc<World>,
    opts: &EvalOptions,
    policy: &mut dyn FnMut(State, &Env) -> Action,
) -> Result<EvalReport, EnvError> {
    let mut cfg = cfg.clone();
    if let Some(f) = opts.fidelity {
        cfg.sim.fidelity = f;
    }
    let mut env = Env::new(&cfg, sim, world.clone(), opts.seed)?;
    env.set_max_steps(opts.steps);
    let sp = world.spawn;
    let cell = |n: f64, e: f64| {
        let r = ((n - sp.north_min_m) / (sp.north_max_m - sp.north_min_m) * GRID as f64) as usize;
        let c = ((e - sp.east_min_m) / (sp.east_max_m - sp.east_min_m) * GRID as f64) as usize;
        (r.min(GRID - 1), c.min(GRID - 1))
    };
    let mut region_counts = [[(0u32, 0u32); GRID]; GRID];
    let (mut successes, mut collisions, mut contacts, mut timeouts) = (0, 0, 0, 0u64);
    let (mut sum_steps, mut sum_path) = (0u64, 0.0);
    let mut trajectories = Vec::new();
    for i in 0..opts.starts {
        let mut s = env.reset(mix_seed(opts.seed, i as u64))?;
        let (start, _) = env.pose();
        let mut pts = vec![[start.x, start.y]];
        let (mut survived, mut path) = (0u32, 0.0);
        let (mut collided, mut touched) = (false, false);
        loop {
            let (before, _) = env.pose();
            let a = policy(s, &env);
            let st = env.step(a);
            tracing::debug!(start = i, state = %s, action = %a, next = %st.state, "decision");
            let p = st.info.pos_ned_m;
            path += ((p.x - before.x).powi(2) + (p.y - before.y).powi(2)).sqrt();
            pts.push([p.x, p.y]);
            if st.info.move_result == Some(qavoid_sitl::sim::MoveResult::TimedOut) {
                timeouts += 1;
            }
            if st.terminated {
                collided = st.info.collision;
                touched = st.info.contact;
                break;
            }
            survived += 1;
            if st.truncated {
                break;
            }
            s = st.state;
        }
        let ok = !collided && !touched;
        successes += ok as u32;
        collisions += collided as u32;
        contacts += touched as u32;
        sum_steps += survived as u64;
        sum_path += path;
        let (r, c) = cell(start.x, start.y);
        region_counts[r][c].0 += 1;
        region_counts[r][c].1 += ok as u32;
        if trajectories.len() < opts.keep_trajectories {
            trajectories.push(Trajectory {
                points_ne_m: pts,
                collision: collided,
                contact: touched,
                label: format!("start {i}"),
            });
        }
    }
    let n = opts.starts.max(1) as f64;
    let mut regions = Vec::new();
    for (r, row) in region_counts.iter().enumerate() {
        for (c, &(k, ok)) in row.iter().enumerate() {
            let nr = (sp.north_max_m - sp.north_min_m) / GRID as f64;
            let ec = (sp.east_max_m - sp.east_min_m) / GRID as f64;
            regions.push(RegionReport {
                row: r,
                col: c,
                north_m: [
                    sp.north_min_m + nr * r as f64,
                    sp.north_min_m + nr * (r + 1) as f64,
                ],
                east_m: [
                    sp.east_min_m + ec * c as f64,
                    sp.east_min_m + ec * (c + 1) as f64,
                ],
                starts: k,
                successes: ok,
                success_rate: if k > 0 { ok as f64 / k as f64 } else { 0.0 },
            });
        }
    }
    Ok(EvalReport {
        world: world.name.clone(),
        fidelity: cfg.sim.fidelity,
        seed: opts.seed,
        starts: opts.starts,
        steps: opts.steps,
        successes,
        success_rate: successes as f64 / n,
        collisions,
        contacts,
        mean_steps: sum_steps as f64 / n,
        mean_path_m: sum_path / n,
        move_timeouts: timeouts,
        regions,
        trajectories,
    })
}

/// An upper-bound baseline, not a learnable policy: it sees the true map. From the pose, it
/// searches `depth` decisions ahead with the same next-pose geometry and takes the first action
/// of the longest run of poses that all keep more than `clearance_m` from every obstacle
/// (the map distance standing in for eq. 12's nearest lidar return); ties forward first.
pub fn lookahead_action(
    world: &World,
    cfg: &ActionConfig,
    pos_ned_m: Vec3,
    yaw_rad: f64,
    depth: u32,
    clearance_m: f64,
) -> Action {
    fn survive(w: &World, c: &ActionConfig, p: Vec3, yaw: f64, depth: u32, clear: f64) -> u32 {
        if depth == 0 {
            return 0;
        }
        let mut best = 0;
        for a in Action::ALL {
            let (q, y) = a.next_pose(p, yaw, c);
            if w.distance_to_obstacles(&q) > clear {
                best = best.max(1 + survive(w, c, q, y, depth - 1, clear));
                if best == depth {
                    break;
                }
            }
        }
        best
    }
    let p = Vec3::new(pos_ned_m.x, pos_ned_m.y, -world.altitude_m);
    let mut pick = (Action::Forward, 0);
    for a in Action::ALL {
        let (q, y) = a.next_pose(p, yaw_rad, cfg);
        let n = if world.distance_to_obstacles(&q) > clearance_m {
            1 + survive(world, cfg, q, y, depth.saturating_sub(1), clearance_m)
        } else {
            0
        };
        if n > pick.1 {
            pick = (a, n);
        }
    }
    pick.0
}

impl EvalReport {
    /// A human-readable summary (several lines).
    pub fn text(&self) -> String {
        let mut s = format!(
            "world {} ({:?}), {} starts x {} decisions (seed {}):\n  success {:.1}% ({}/{}), \
             paper collisions {}, physical contacts {}, mean decisions survived {:.2}, mean \
             path {:.2} m, move timeouts {}\n  by spawn region (rows south -> north, columns \
             west -> east):\n",
            self.world,
            self.fidelity,
            self.starts,
            self.steps,
            self.seed,
            100.0 * self.success_rate,
            self.successes,
            self.starts,
            self.collisions,
            self.contacts,
            self.mean_steps,
            self.mean_path_m,
            self.move_timeouts
        );
        for r in (0..GRID).rev() {
            s.push_str("   ");
            for c in 0..GRID {
                let g = &self.regions[r * GRID + c];
                if g.starts == 0 {
                    s.push_str("      -     ");
                } else {
                    s.push_str(&format!(
                        " {:5.1}% ({:3})",
                        100.0 * g.success_rate,
                        g.starts
                    ));
                }
            }
            s.push('\n');
        }
        s
    }
}
