//! Flying to goals (issue 12), shared by `qavoid fly` (and the demo): the goal options
//! ([`GoalArgs`]), the route they make (a goal, a waypoint file, or the autopilot's mission
//! downloaded over the link), the checks before take-off, the flight (a
//! `goal::follow::RouteFollower` steering a goal-conditioned table, or without one the
//! `goal::mapping::SeenMap` planner, through the one decision rule) and the goal summary.

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::common::InputError;
use super::flight::{
    connect, draw_flight_to_goals, fly_connected, print_summary, Connected, FlyPlan,
};
use qavoid::flight::goal::baselines::VfhConfig;
use qavoid::flight::goal::follow::{FollowConfig, RouteFollower, SeekerSend};
use qavoid::flight::goal::geo::{LatLon, MapProjection, PointNe};
use qavoid::flight::goal::items::route_of_items;
use qavoid::flight::goal::mapping::SeenMap;
use qavoid::flight::goal::plan::load_plan;
use qavoid::flight::goal::route::{EndAction, Route, Waypoint, WaypointFile};
use qavoid::flight::link::mission_download::raw_items;
use qavoid::flight::link::mission_fetch;
use qavoid::flight::link::pilot::FlightReport;
use qavoid::flight::link::telemetry::HomeFix;
use qavoid::flight::mission::Outcome;
use qavoid::flight::policy::cruise_flight::CruiseFlyer;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::flight::policy::table::DesignTable;
use qavoid::flight::safety::Fence;
use qavoid::offline::eval::goals::around;
use qavoid::offline::goal_check::check_route;

/// Wait this long for HOME_POSITION when a goal or waypoint is geodetic, seconds.
const HOME_TIMEOUT_S: f64 = 10.0;

/// Where to go (at most one of `--goal`, `--goal-geo`, `--waypoints`, `--mission`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct GoalArgs {
    /// Fly to this point, N,E metres (local NED from the arming point; negatives as they
    /// are: -5,3), around what is in the way; then the flight's end (`fly`: hold, or land
    /// with --land-at-end; `demo`: land).
    #[arg(long, value_name = "N,E", allow_hyphen_values = true,
          value_parser = super::values::north_east,
          conflicts_with_all = ["goal_geo", "waypoints", "mission"])]
    pub goal: Option<PointNe>,
    /// Fly to this point, LAT,LON degrees (placed about the vehicle's HOME_POSITION).
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true,
          value_parser = super::values::lat_lon,
          conflicts_with_all = ["waypoints", "mission"])]
    pub goal_geo: Option<LatLon>,
    /// Fly these waypoints in order: a TOML waypoint file or a QGroundControl `.plan`.
    #[arg(long, value_name = "FILE", conflicts_with = "mission")]
    pub waypoints: Option<PathBuf>,
    /// Download the autopilot's mission (MAVLink mission protocol) and fly its NAV_WAYPOINT
    /// items in order, then its end (RTL, LAND, or hold).
    #[arg(long)]
    pub mission: bool,
    /// A waypoint without its own acceptance radius is reached within this, metres.
    #[arg(long, value_name = "M", default_value_t = 1.0)]
    pub acceptance_radius_m: f64,
    /// A waypoint that is not 0.5 m nearer after this long is unreachable: hold and say so,
    /// seconds.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub unreachable_after_s: f64,
}

impl GoalArgs {
    /// Whether any goal option was given.
    pub fn any(&self) -> bool {
        self.goal.is_some() || self.goal_geo.is_some() || self.waypoints.is_some() || self.mission
    }

    fn check(&self) -> Result<(), InputError> {
        if !(self.acceptance_radius_m.is_finite() && self.acceptance_radius_m > 0.0) {
            return Err(InputError(format!(
                "--acceptance-radius-m {}: must be a distance above 0 m",
                self.acceptance_radius_m
            )));
        }
        if !(self.unreachable_after_s.is_finite() && self.unreachable_after_s > 0.0) {
            return Err(InputError(format!(
                "--unreachable-after-s {}: must be a time above 0 s",
                self.unreachable_after_s
            )));
        }
        Ok(())
    }
}

/// What the route is made of, read before connecting (so that a bad file or goal is refused
/// on the ground before any link is opened).
enum Source {
    Local(Route),
    Geo(LatLon),
    File(PathBuf, Route),
    Mission,
}

fn read_source(g: &GoalArgs, land_at_end: bool) -> anyhow::Result<Source> {
    g.check()?;
    let end = if land_at_end {
        EndAction::Land
    } else {
        EndAction::Hold
    };
    if let Some(at) = g.goal {
        return Ok(Source::Local(Route::to_goal(at, end)));
    }
    if let Some(ll) = g.goal_geo {
        return Ok(Source::Geo(ll));
    }
    if let Some(p) = &g.waypoints {
        return Ok(Source::File(p.clone(), load_route_file(p, None)?));
    }
    Ok(Source::Mission)
}

/// A TOML waypoint file or a `.plan`, by its extension.
fn load_route_file(path: &Path, origin: Option<LatLon>) -> anyhow::Result<Route> {
    if path.extension().is_some_and(|e| e == "plan") {
        Ok(load_plan(path, origin)?)
    } else {
        Ok(WaypointFile::load(path)?.route(path, origin)?)
    }
}

/// The geodetic position of the local NED origin, from the home (which sits at its own local
/// north/east).
fn local_origin(h: &HomeFix) -> LatLon {
    MapProjection::new(LatLon {
        lat_deg: h.lat_deg,
        lon_deg: h.lon_deg,
    })
    .reproject(&PointNe::new(-h.north_m, -h.east_m))
}

/// Flies `plan` to the goals of `g`: refused before take-off when a waypoint is inside an
/// obstacle or outside the geofence; ends at the route's end, or holds when unreachable.
/// `table`: a goal-conditioned table steers (`configs/goal.toml`); `None`: the seen-map
/// planner does.
pub async fn fly_to_goals(
    plan: &mut FlyPlan,
    g: &GoalArgs,
    step_m: f64,
    table: Option<DesignTable>,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<GoalFlight> {
    let source = read_source(g, plan.mission.land_at_end)?;
    let clearance_m = plan.mission.collision_distance_m;
    let world = plan.world.clone();
    let fence = plan.mission.fence;
    // Local goals are checked before a link is even opened.
    if let Source::Local(r) | Source::File(_, r) = &source {
        check_route(r, world.as_ref(), fence.as_ref(), clearance_m)
            .map_err(|e| InputError(format!("{e} (refused before take-off)")))?;
    }
    let c = connect(plan).await?;
    let home = fetch_home(&source, &c).await?;
    let origin = home.as_ref().map(local_origin);
    let mut route = route_of_source(source, origin, &c, plan.mission.land_at_end).await?;
    finish_route(&mut route, home.as_ref(), plan)?;
    for (i, w) in route.waypoints.iter().enumerate() {
        tracing::info!(
            "waypoint {}/{}: north {:.1} m, east {:.1} m ({}), within {:.1} m",
            i + 1,
            route.waypoints.len(),
            w.at.north_m,
            w.at.east_m,
            w.label,
            route.acceptance_m(i, g.acceptance_radius_m)
        );
    }
    let vfh = VfhConfig {
        // A margin over the shield's threshold: the planner turns before the shield stops.
        safety_radius_m: plan.mission.shield_distance_m + 0.3,
        step_m,
        ..VfhConfig::default()
    };
    let (north_m, east_m) = map_box(fence.as_ref(), &route);
    let seeker = seeker_of(table, fence, plan, &route, north_m, east_m, vfh)?;
    let cfg = FollowConfig {
        default_acceptance_m: g.acceptance_radius_m,
        unreachable_after_s: g.unreachable_after_s,
        ..FollowConfig::default()
    };
    let mut follower = RouteFollower::new(route.clone(), cfg, seeker);
    let report = fly_connected(c, plan, &mut follower, shutdown).await?;
    let summary = goal_summary(&report, &route, &follower.reached_at_s, follower.reached);
    Ok(GoalFlight {
        reached: follower.reached,
        unreachable: follower.unreachable.clone(),
        summary,
        report,
        route,
    })
}

/// The vehicle's home when the source needs it (geodetic goals, the autopilot's mission) or can
/// use it (a route file's geodetic waypoints, placed about the file's home without it).
async fn fetch_home(source: &Source, c: &Connected) -> anyhow::Result<Option<HomeFix>> {
    Ok(match source {
        Source::Local(_) => None,
        Source::Geo(_) | Source::Mission => {
            Some(mission_fetch::home(&c.link, &c.id, HOME_TIMEOUT_S).await?)
        }
        Source::File(..) => match mission_fetch::home(&c.link, &c.id, HOME_TIMEOUT_S).await {
            Ok(h) => Some(h),
            Err(e) => {
                tracing::warn!("{e}; geodetic waypoints stay placed about the file's own home");
                None
            }
        },
    })
}

/// The route the source names, placed about `origin` (the vehicle's home) when it has one.
async fn route_of_source(
    source: Source,
    origin: Option<LatLon>,
    c: &Connected,
    land_at_end: bool,
) -> anyhow::Result<Route> {
    Ok(match source {
        Source::Local(r) => r,
        Source::Geo(ll) => {
            let o = origin.expect("fetched above");
            let end = if land_at_end {
                EndAction::Land
            } else {
                EndAction::Hold
            };
            Route::to_goal(MapProjection::new(o).project(&ll), end)
        }
        Source::File(p, r) => match origin {
            Some(o) => load_route_file(&p, Some(o))?,
            None => r,
        },
        Source::Mission => {
            let items = mission_fetch::mission(&c.link, &c.id).await?;
            let raw = raw_items(&items, c.id.kind);
            tracing::info!("downloaded the autopilot's mission: {} items", items.len());
            let o = origin.expect("fetched above");
            route_of_items(
                &raw,
                &MapProjection::new(o),
                "the autopilot's mission",
                None,
            )?
        }
    })
}

/// The route made flyable: its warnings said, a waypoint at least, the mission's RTL flown home
/// by the companion, checked against the world and fence before take-off, its take-off
/// altitude taken.
fn finish_route(
    route: &mut Route,
    home: Option<&HomeFix>,
    plan: &mut FlyPlan,
) -> anyhow::Result<()> {
    for w in &route.warnings {
        tracing::warn!("{w}");
    }
    if route.waypoints.is_empty() {
        return Err(InputError(
            "the route has no waypoint to fly (a mission needs at least one NAV_WAYPOINT): \
         upload one, or give --goal N,E"
                .into(),
        )
        .into());
    }
    if route.end == EndAction::Rtl {
        // The autopilot's own RTL flies straight home without avoidance: the companion flies
        // the way home itself, then lands.
        let (n, e) = home.map_or((0.0, 0.0), |h| (h.north_m, h.east_m));
        route.waypoints.push(Waypoint {
            at: PointNe::new(n, e),
            acceptance_radius_m: None,
            hold_s: 0.0,
            label: "home (the mission's RTL)".into(),
        });
    }
    check_route(
        route,
        plan.world.as_ref(),
        plan.mission.fence.as_ref(),
        plan.mission.collision_distance_m,
    )
    .map_err(|e| InputError(format!("{e} (refused before take-off)")))?;
    if let Some(alt) = route.takeoff_altitude_m {
        if alt.is_finite() && alt > 0.3 && alt < 120.0 {
            plan.mission.altitude_m = alt;
        }
    }
    Ok(())
}

/// What steers between waypoints: the table given (cruise or stop-and-go) or the seen-map
/// planner.
fn seeker_of(
    table: Option<DesignTable>,
    fence: Option<Fence>,
    plan: &FlyPlan,
    route: &Route,
    north_m: (f64, f64),
    east_m: (f64, f64),
    vfh: VfhConfig,
) -> anyhow::Result<Box<dyn SeekerSend>> {
    Ok(match table {
        Some(t) if t.design().cruise.is_some() => {
            tracing::info!(
                "steering: the goal-conditioned cruise table ({})",
                t.design().summary()
            );
            Box::new(CruiseFlyer::new(t, fence, plan.mission.shield).map_err(InputError)?)
        }
        Some(t) => {
            tracing::info!(
                "steering: the goal-conditioned table ({})",
                t.design().summary()
            );
            Box::new(DesignPolicy::new(t))
        }
        None => {
            tracing::info!("steering: the seen-map planner (remembered returns, A*, VFH)");
            Box::new(SeenMap::new(
                north_m,
                east_m,
                route.waypoints[0].at,
                plan.mission.collision_distance_m,
                vfh,
            ))
        }
    })
}

/// A flight to goals, as flown.
pub struct GoalFlight {
    pub report: FlightReport,
    pub route: Route,
    /// Waypoints reached, in order.
    pub reached: usize,
    /// Why the route was given up, when it was.
    pub unreachable: Option<String>,
    /// Waypoints reached, time, path against the straight line.
    pub summary: String,
}

impl GoalFlight {
    pub fn complete(&self) -> bool {
        self.reached == self.route.waypoints.len()
    }

    /// The waypoints as (north, east) metres, for the picture.
    pub fn marks(&self) -> Vec<(f64, f64)> {
        self.route
            .waypoints
            .iter()
            .map(|w| (w.at.north_m, w.at.east_m))
            .collect()
    }
}

/// The box the flight's map covers: the origin and the route with
/// `goal::eval::MAP_MARGIN_M` round, inside the fence when there is one.
fn map_box(fence: Option<&Fence>, route: &Route) -> ((f64, f64), (f64, f64)) {
    let inf = f64::INFINITY;
    let (n_lim, e_lim) = fence.map_or(((-inf, inf), (-inf, inf)), |f| {
        ((f.north_min_m, f.north_max_m), (f.east_min_m, f.east_max_m))
    });
    let (mut n, mut e) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64));
    for w in &route.waypoints {
        n = (n.0.min(w.at.north_m), n.1.max(w.at.north_m));
        e = (e.0.min(w.at.east_m), e.1.max(w.at.east_m));
    }
    (
        around(n_lim.0, n_lim.1, n.0, n.1),
        around(e_lim.0, e_lim.1, e.0, e.1),
    )
}

/// "waypoints reached 2/3, 41.2 s (vehicle clock), path 37.0 m vs straight line 30.0 m (1.23 x),
/// mean speed 0.90 m/s".
fn goal_summary(r: &FlightReport, route: &Route, reached_at_s: &[f64], reached: usize) -> String {
    let start = r.first_decision.as_ref();
    let start_ne = start.map_or(PointNe::new(0.0, 0.0), |d| {
        PointNe::new(d.pose.pos_ned_m.x, d.pose.pos_ned_m.y)
    });
    let straight = route.straight_line_m(start_ne);
    let time = match (start, reached_at_s.last(), r.recent_decisions.back()) {
        (Some(s), Some(t), _) if reached == route.waypoints.len() => t - s.t_s,
        (Some(s), _, Some(l)) => l.t_s - s.t_s,
        _ => 0.0,
    };
    let speed = r
        .stats
        .mean_speed_mps()
        .map_or("-".to_string(), |v| format!("{v:.2} m/s"));
    format!(
        "waypoints reached {reached}/{}, {time:.1} s (vehicle clock), path {:.1} m vs straight line {straight:.1} m ({:.2} x), mean speed {speed}",
        route.waypoints.len(),
        r.stats.distance_m,
        if straight > 0.0 { r.stats.distance_m / straight } else { f64::NAN }
    )
}

/// `qavoid fly` with a goal option: fly, print both summaries, draw the route, and fail
/// (exit 1) when the route was not flown to its end.
pub fn run(
    mut plan: FlyPlan,
    g: &GoalArgs,
    step_m: f64,
    table: Option<DesignTable>,
) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let f = rt.block_on(async {
        fly_to_goals(&mut plan, g, step_m, table, super::common::stop_signal()).await
    })?;
    print_summary(&f.report, &plan);
    println!("  goal: {}", f.summary);
    if let Some(why) = &f.unreachable {
        println!("  goal: {why}");
    }
    if let Some(p) = &plan.picture {
        match draw_flight_to_goals(p, &f.report, plan.world.as_ref(), &f.marks()) {
            Ok(()) => println!("picture: {}", p.display()),
            Err(e) => eprintln!("warning: could not draw {}: {e:#}", p.display()),
        }
    }
    match &f.report.outcome {
        Outcome::Failed { reason } => anyhow::bail!(
            "flight failed: {}",
            super::flight::failure_reason(reason, &f.report, &plan)
        ),
        _ if !f.complete() => anyhow::bail!(
            "the route was not flown to its end: {}",
            f.unreachable.as_deref().unwrap_or(&f.summary)
        ),
        _ => Ok(()),
    }
}
