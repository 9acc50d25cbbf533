//! `qavoid fly`: the companion. Connects to PX4 / ArduPilot (or a SITL) over MAVLink, takes
//! off, flies the Q-policy with the safety rules of `mission`, then holds or lands.
//!
//! Raw clap values ([`Args`]) are validated once into a [`FlyPlan`]; the flight itself
//! ([`fly_plan`]) is shared with `qavoid demo` in `commands::flight`.

use std::path::PathBuf;

use anyhow::Context;

use super::common::{load_signing_key, stop_signal, InputError};
use super::flight::{draw_flight, fly_plan, print_summary, FlyPlan, MonitorPlan};
use super::goal_flight::GoalArgs;
use qavoid::config::PaperConfig;
use qavoid::flight::link::address::Address;
use qavoid::flight::mission::settings::FlightSettings;
use qavoid::flight::mission::{MissionConfig, Outcome};
use qavoid::flight::policy::cruise_flight::CruiseFlyer;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::proposal::Policy;
use qavoid::flight::policy::table::DesignTable;
use qavoid::flight::safety::Fence;
use qavoid_sitl::contract::profile::Profile;

/// Arguments of `qavoid fly`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// MAVLink address: udpin:0.0.0.0:14540 (PX4 SITL), udpout:HOST:PORT,
    /// tcpout:127.0.0.1:5760 (ArduPilot SITL), serial:/dev/ttyACM0:921600.
    #[arg(long, default_value = "udpin:0.0.0.0:14540")]
    pub connect: String,
    /// The trained Q-table (`qavoid train`): the paper's or a design's (e.g.
    /// configs/long-flight.toml, configs/goal.toml). A design table trained on coarser
    /// sectors than the vehicle sends reduces the scan to its own; one trained on finer
    /// sectors is refused before take-off.
    #[arg(long)]
    pub qtable: PathBuf,
    /// Flight settings (collision distance, reach tolerances, move timeout) from this paper
    /// config; default: the config the table was trained with. Perception and action geometry
    /// always come from the table, so flight sees exactly what training saw.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Take-off altitude above the local origin, metres.
    #[arg(long, default_value_t = 2.0)]
    pub altitude: f64,
    /// Stop after this many decisions [default: 50; a flight to goals ends at its route's end
    /// instead] (`demo --steps` is the same option).
    #[arg(long, value_name = "N", conflicts_with = "duration")]
    pub steps: Option<u32>,
    /// Stop after this many seconds in the avoidance loop.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Only listen to this autopilot system id (default: the first autopilot heard).
    #[arg(long)]
    pub target_system: Option<u8>,
    /// Record every MAVLink packet in and out (MAVProxy .tlog format).
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Decision log (JSON lines).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Do not arm: wait for the pilot to arm the vehicle.
    #[arg(long)]
    pub no_arm: bool,
    /// Land at the end (default: hold).
    #[arg(long)]
    pub land_at_end: bool,
    /// Geofence in local NED metres, e.g. -10,10,-10,10 around the take-off point (default:
    /// the world's bounds when --world is given, else none).
    #[arg(long, value_name = "N_MIN,N_MAX,E_MIN,E_MAX", allow_hyphen_values = true,
          value_parser = super::values::fence)]
    pub fence: Option<Fence>,
    /// Turn the safety shield off (research runs only).
    #[arg(long)]
    pub no_shield: bool,
    /// The shield's threshold: a return nearer than this within 30° of the way ahead blocks
    /// the move, metres (default: the paper's collision distance, 1.2; must be below the
    /// lidar's range). Eq. 12's collision distance is unchanged.
    #[arg(long, value_name = "M")]
    pub shield_distance_m: Option<f64>,
    /// The shield's side rule, metres: no move may pass a return nearer than this in any
    /// direction, unless it is that near already (the threshold's cone sees only ahead; an
    /// autopilot that strays from the line between its setpoints passes a post beside the
    /// track nearer than planned). Off by default; stop-and-go tables only (a cruise table's
    /// brake keeps its own corridor).
    #[arg(long, value_name = "M", conflicts_with = "no_shield")]
    pub shield_side_m: Option<f64>,
    /// Ground returns: a return of the tilted lidar whose point lies within this of the
    /// ground (by ATTITUDE's roll and pitch and the height above the local origin) is left
    /// out, metres (ArduPilot's PRX_IGN_GND / PRX_ALT_MIN); 0 keeps every return.
    #[arg(long, value_name = "M", default_value_t = qavoid::flight::ground::GroundFilter::DEFAULT_CLEARANCE_M)]
    pub ground_clearance_m: f64,
    /// Whose lidar to read when the vehicle has two: `autopilot` (its proximity, e.g.
    /// ArduPilot's 8 DISTANCE_SENSOR sectors), `sensor` (a lidar that speaks MAVLink itself as
    /// component 158, e.g. `qavoid lidar-sim`, forwarded by the autopilot), or `any`.
    #[arg(long, value_enum, default_value_t = LidarFromArg::Any)]
    pub lidar_from: LidarFromArg,
    /// The world file, for the geofence and to draw its obstacles in the picture.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Where to draw the flight (PNG). Default: beside --log (same name, .png), else beside
    /// --tlog; with neither, no picture (nothing is written unasked).
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// MAVLink 2 signing key file (32 raw bytes, 64 hex characters, or a passphrase hashed
    /// with SHA-256 as MAVProxy's `signing setup` does): sign everything sent and ignore
    /// telemetry without a good signature. The autopilot must hold the same key.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Where to go: --goal, --goal-geo, --waypoints, --mission (`commands::goal_flight`).
    #[command(flatten)]
    pub goal: GoalArgs,
    /// Serve the live monitor page here (default 127.0.0.1:8080 when given alone; read-only).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = qavoid::monitor::DEFAULT_ADDR)]
    pub monitor: Option<String>,
}

impl Args {
    /// Validates everything (and loads the table, once) before anything is opened: the flight
    /// plan, the policy, the table's move length and, for a goal-conditioned table, the table
    /// (a goal flight steers with it).
    pub fn plan(&self) -> anyhow::Result<Planned> {
        let address: Address = self
            .connect
            .parse()
            .map_err(|e: qavoid::flight::link::address::AddressError| InputError(e.to_string()))?;
        if !(self.altitude.is_finite() && self.altitude > 0.3 && self.altitude < 120.0) {
            return Err(InputError(format!(
                "--altitude {} m: must be in (0.3, 120) m",
                self.altitude
            ))
            .into());
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(InputError(format!("--duration {d} s: must be > 0")).into());
            }
        }
        if self.steps == Some(0) {
            return Err(InputError("--steps 0: must be at least 1".into()).into());
        }
        let world = match &self.world {
            Some(p) => Some(qavoid_sitl::world::World::load(p)?),
            None => None,
        };
        let fence = match (self.fence, &world) {
            (Some(f), _) => Some(f),
            (None, Some(w)) => Some(qavoid::offline::env::fence_of(&w.bounds)),
            (None, None) => None,
        };
        let signing_key = match &self.signing_key {
            Some(p) => Some(load_signing_key(p)?),
            None => None,
        };
        let (policy, trained) = load_policy(&self.qtable, fence, !self.no_shield)?;
        let monitor = match &self.monitor {
            Some(a) => Some(MonitorPlan {
                addr: qavoid::monitor::parse_addr(a).map_err(|e| InputError(e.to_string()))?,
                // The monitor reads the table as a design table (either version).
                table: DesignTable::load(&self.qtable)?,
            }),
            None => None,
        };
        // Output paths are checked before connecting: a bad one is refused on the ground.
        for p in [&self.tlog, &self.log, &self.picture].into_iter().flatten() {
            qavoid_sitl::contract::config::check_output_file(p)?;
        }
        let mut settings = match &self.config {
            Some(p) => FlightSettings::load(p)?,
            None => FlightSettings::of(&trained.config),
        };
        let flags = [
            ("--shield-distance-m", self.shield_distance_m),
            ("--shield-side-m", self.shield_side_m),
        ];
        if self.shield_side_m.is_some() && trained.cruise {
            return Err(InputError(
                "--shield-side-m: the table is a cruise table, whose brake keeps its own \
                 corridor clear ([design.cruise.brake] half_width_m); the side rule is for \
                 stop-and-go tables: drop the flag"
                    .into(),
            )
            .into());
        }
        if flags.iter().any(|(_, m)| m.is_some()) {
            // The lidar the table was trained with: the only range known before the link is up.
            let range_m = trained.lidar_range_m?;
            for (flag, m) in flags {
                if let Some(m) = m {
                    qavoid::flight::safety::check_shield_distance_m(flag, m, range_m)
                        .map_err(InputError)?;
                }
            }
        }
        if let Some(m) = self.shield_distance_m {
            settings.shield_distance_m = m;
        }
        let ground = qavoid::flight::ground::GroundFilter::from_flag(
            "--ground-clearance-m",
            self.ground_clearance_m,
            Some(self.altitude),
        )
        .map_err(InputError)?;
        let plan = FlyPlan {
            address,
            target_system: self.target_system,
            tlog: self.tlog.clone(),
            log: self.log.clone(),
            picture: self.picture.clone().or_else(|| {
                self.log
                    .as_ref()
                    .or(self.tlog.as_ref())
                    .map(|l| l.with_extension("png"))
            }),
            world,
            signing_key,
            monitor,
            ground,
            lidar_from: self.lidar_from.into(),
            mission: MissionConfig {
                autopilot: Profile::Px4,
                altitude_m: self.altitude,
                // A flight to goals ends at its route's end (or a give-up), not at a budget.
                max_decisions: if self.duration.is_some()
                    || (self.goal.any() && self.steps.is_none())
                {
                    None
                } else {
                    Some(self.steps.unwrap_or(50))
                },
                max_duration_s: self.duration,
                arm: !self.no_arm,
                land_at_end: self.land_at_end,
                shield: !self.no_shield,
                collision_distance_m: settings.collision_distance_m,
                shield_distance_m: settings.shield_distance_m,
                side_clearance_m: self.shield_side_m,
                fence,
                reach_pos_m: settings.reach_pos_m,
                reach_yaw_deg: settings.reach_yaw_deg,
                move_timeout_s: settings.move_timeout_s,
                cruise: None,
            },
        };
        Ok(Planned {
            plan,
            policy,
            step_m: trained.step_m,
            goal_table: trained.goal_table,
        })
    }
}

/// What [`Args::plan`] makes ready.
pub struct Planned {
    pub plan: FlyPlan,
    pub policy: Box<dyn Policy + Send>,
    /// The table's move length, metres.
    pub step_m: f64,
    /// The table when it is goal-conditioned: a goal flight steers with it.
    pub goal_table: Option<DesignTable>,
}

/// What flight takes from a table besides its policy.
struct Trained {
    /// The training config (flight settings: collision distance, tolerances, move timeout).
    config: PaperConfig,
    /// The lidar range trained with, from the training record; its error counts only when
    /// the range is needed (--shield-distance-m): flight itself never reads the record.
    lidar_range_m: Result<f64, qavoid::offline::provenance::ProvenanceError>,
    /// The table's move length, metres.
    step_m: f64,
    /// The table itself when it is goal-conditioned: a goal flight steers with it.
    goal_table: Option<DesignTable>,
    /// A cruise table (its brake, not the stop-and-go shield, decides what is safe).
    cruise: bool,
}

/// The table at `path` (either file version: the paper's or any design's) as the policy to
/// fly: [`DesignPolicy`], or a cruise table as [`CruiseFlyer`] (inside `fence`, its brake on
/// with `shield`).
fn load_policy(
    path: &std::path::Path,
    fence: Option<Fence>,
    shield: bool,
) -> anyhow::Result<(Box<dyn Policy + Send>, Trained)> {
    // The design loader reads both versions and words the problem of either.
    let t = DesignTable::load(path)?;
    let config = qavoid::offline::provenance::design_config(&t.meta)?.paper_config();
    let step_m = t.design().actions.step_m;
    let lidar_range_m = qavoid::offline::provenance::sim(&t.meta).map(|s| s.lidar.range_m);
    let goal_table = t.design().goal.is_some().then(|| t.clone());
    let cruise = t.design().cruise.is_some();
    let policy: Box<dyn Policy + Send> = if t.design().cruise.is_some() {
        Box::new(CruiseFlyer::new(t, fence, shield).map_err(InputError)?)
    } else {
        Box::new(DesignPolicy::new(t))
    };
    Ok((
        policy,
        Trained {
            config,
            lidar_range_m,
            step_m,
            goal_table,
            cruise,
        },
    ))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let Planned {
        plan,
        mut policy,
        step_m,
        goal_table,
    } = args.plan()?;
    if args.goal.any() {
        // A goal-conditioned table steers; a goal-free one lends its move length to the
        // seen-map planner. Either proposes, the safety rule decides.
        return super::goal_flight::run(plan, &args.goal, step_m, goal_table);
    }
    // One thread: receiving, deciding and sending are microseconds of work each; on one thread
    // a scan's wake-up reaches the pilot without crossing threads (benches/latency.rs).
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let report = rt.block_on(async { fly_plan(&plan, policy.as_mut(), stop_signal()).await })?;
    print_summary(&report, &plan);
    if let Some(p) = &plan.picture {
        match draw_flight(p, &report, plan.world.as_ref()) {
            Ok(()) => println!("picture: {}", p.display()),
            Err(e) => eprintln!("warning: could not draw {}: {e:#}", p.display()),
        }
    }
    match &report.outcome {
        Outcome::Failed { reason } => anyhow::bail!(
            "flight failed: {}",
            super::flight::failure_reason(reason, &report, &plan)
        ),
        _ => Ok(()),
    }
}

/// `--lidar-from` (the flight's [`qavoid::flight::link::telemetry::LidarFrom`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LidarFromArg {
    Any,
    Autopilot,
    Sensor,
}

impl From<LidarFromArg> for qavoid::flight::link::telemetry::LidarFrom {
    fn from(a: LidarFromArg) -> Self {
        match a {
            LidarFromArg::Any => Self::Any,
            LidarFromArg::Autopilot => Self::Autopilot,
            LidarFromArg::Sensor => Self::Sensor,
        }
    }
}
