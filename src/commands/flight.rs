//! One flight over MAVLink, shared by `qavoid fly` and `qavoid demo`: the validated plan
//! ([`FlyPlan`]), the async body that connects and flies it ([`fly_plan`]), the end-of-flight
//! summary and the picture of the flight; with `--monitor`, the live page beside it.

use std::path::{Path, PathBuf};

use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::{Link, HEARTBEAT_WAIT_TIMEOUT_S};
use qavoid::flight::link::limits::{cruise_speed_for, read_limits};
use qavoid::flight::link::pilot::{self, FlightReport};
use qavoid::flight::link::telemetry::AutopilotId;
use qavoid::flight::mission::cruise::CruiseSettings;
use qavoid::flight::mission::{MissionConfig, Outcome};
use qavoid::flight::policy::proposal::Policy;
use qavoid::offline::figures::draw::FONT;
use qavoid_sitl::contract::profile::Profile;

/// A validated flight plan.
#[derive(Debug, Clone)]
pub struct FlyPlan {
    pub address: Address,
    pub target_system: Option<u8>,
    pub tlog: Option<PathBuf>,
    pub log: Option<PathBuf>,
    pub picture: Option<PathBuf>,
    pub world: Option<qavoid_sitl::world::World>,
    /// Sign what we send and accept only signed telemetry (`None`: unsigned).
    pub signing_key: Option<qavoid_sitl::contract::signing::SigningKey>,
    /// The mission, with `autopilot` filled in once the HEARTBEAT says which one it is.
    pub mission: MissionConfig,
    /// Serve the live monitor page during the flight (`None`: no monitor).
    pub monitor: Option<MonitorPlan>,
    /// Leave out ground returns of the tilted lidar (`None`: keep every return).
    pub ground: Option<qavoid::flight::ground::GroundFilter>,
    /// Whose lidar messages count (`--lidar-from`).
    pub lidar_from: qavoid::flight::link::telemetry::LidarFrom,
}

/// Where the monitor listens and the table whose Q-values it shows (the one flown).
#[derive(Debug, Clone)]
pub struct MonitorPlan {
    pub addr: std::net::SocketAddr,
    pub table: qavoid::flight::policy::table::DesignTable,
}

/// Why a flight failed, as the error prints it: the mission's reason, and, when it found no
/// lidar while `--lidar-from` left one of the vehicle's two lidars out, which flag did and what
/// it left out (the mission logic does not know the flag).
pub fn failure_reason(reason: &str, report: &FlightReport, plan: &FlyPlan) -> String {
    use qavoid::flight::link::telemetry::LidarFrom;
    if !reason.contains(qavoid::flight::mission::rules::NO_LIDAR)
        || plan.lidar_from == LidarFrom::Any
    {
        return reason.to_string();
    }
    let other = match plan.lidar_from {
        LidarFrom::Sensor => "the autopilot's own",
        _ => "a MAVLink lidar's (component 158)",
    };
    format!(
        "{reason}; --lidar-from {} reads one lidar only, and {} messages of {other} were left \
         out: check that lidar is sending, or fly with --lidar-from any",
        plan.lidar_from.flag_value(),
        report.lidar_unread
    )
}

/// Connects, identifies the autopilot, requests streams, and flies the plan.
pub async fn fly_plan(
    plan: &FlyPlan,
    policy: &mut (dyn Policy + Send),
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<FlightReport> {
    let c = connect(plan).await?;
    fly_connected(c, plan, policy, shutdown).await
}

/// An open link to an identified autopilot with its streams requested, sending HEARTBEATs:
/// what a goal flight needs to fetch the home and the mission before it flies.
pub struct Connected {
    pub link: std::sync::Arc<Link>,
    pub id: AutopilotId,
    heartbeat: tokio::task::JoinHandle<()>,
}

/// Connects, identifies the autopilot and requests its streams.
pub async fn connect(plan: &FlyPlan) -> anyhow::Result<Connected> {
    let link = Link::open_signed(
        &plan.address,
        plan.target_system.unwrap_or(1),
        plan.target_system,
        plan.tlog.as_deref(),
        plan.signing_key.as_ref(),
    )
    .await?;
    if let Some(k) = &plan.signing_key {
        tracing::info!(
            "MAVLink 2 signing on (key fingerprint {}): unsigned or badly signed telemetry is ignored",
            k.fingerprint()
        );
    }
    link.shared.telemetry().ground = plan.ground;
    link.shared.telemetry().lidar_from = plan.lidar_from;
    match plan.lidar_from {
        qavoid::flight::link::telemetry::LidarFrom::Any => {}
        qavoid::flight::link::telemetry::LidarFrom::Autopilot => {
            tracing::info!("lidar: only the autopilot's own is read (--lidar-from autopilot)")
        }
        qavoid::flight::link::telemetry::LidarFrom::Sensor => tracing::info!(
            "lidar: only the vehicle's MAVLink lidar (component 158) is read (--lidar-from sensor)"
        ),
    }
    match plan.ground {
        Some(g) => tracing::info!(
            "ground returns: a return whose point lies within {} m of the ground (ATTITUDE's \
             roll and pitch, the height above the local origin) is left out",
            g.clearance_m
        ),
        None => tracing::info!("ground returns: kept (--ground-clearance-m 0)"),
    }
    let hb = link.start_heartbeat();
    tracing::info!(
        "waiting for an autopilot HEARTBEAT on {} ...",
        link.address()
    );
    let id = link.wait_autopilot(HEARTBEAT_WAIT_TIMEOUT_S).await?;
    let (mode, armed) = {
        let t = link.shared.telemetry();
        (t.status.mode_name.clone(), t.status.armed)
    };
    tracing::info!(
        "connected to {} (system {}, component {}) on {}: mode {mode}, {}",
        match id.kind {
            Profile::Px4 => "PX4",
            Profile::ArduPilot => "ArduPilot",
        },
        id.system,
        id.component,
        link.address(),
        if armed { "armed" } else { "disarmed" }
    );
    let missing = link.request_streams(Link::target_of(&id)).await?;
    if !missing.is_empty() {
        tracing::warn!(
            "these streams did not arrive within 5 s: {} (the pre-flight check waits for them)",
            missing.join(", ")
        );
    }
    Ok(Connected {
        link,
        id,
        heartbeat: hb,
    })
}

/// Flies the plan over a connection from [`connect`].
pub async fn fly_connected(
    c: Connected,
    plan: &FlyPlan,
    policy: &mut (dyn Policy + Send),
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<FlightReport> {
    let Connected {
        link,
        id,
        heartbeat: hb,
    } = c;
    let mut monitor = match &plan.monitor {
        Some(m) => Some(start_monitor(m, plan)?),
        None => None,
    };
    let mut mission = plan.mission.clone();
    mission.autopilot = id.kind;
    mission.cruise = cruise_settings(&link, id.kind, policy).await?;
    if mission.shield {
        tracing::info!(
            "shield on: a return nearer than {} m within {}° of the way ahead blocks a move \
             (collision distance {} m)",
            mission.shield_distance_m,
            qavoid::flight::safety::SHIELD_CONE_HALF_DEG,
            mission.collision_distance_m
        );
    } else {
        tracing::warn!("shield off (--no-shield)");
    }
    let report = pilot::fly_monitored(
        link.clone(),
        id,
        mission,
        policy,
        plan.log.as_deref(),
        monitor.as_mut().map(|(_, p)| p),
        shutdown,
    )
    .await?;
    hb.abort();
    if let Some((m, _)) = monitor {
        m.stop();
    }
    Ok(report)
}

/// A cruise table's settings on this vehicle: its decision period, and its speed under the
/// autopilot's own limit (read now, before arming; refused with what to change when the
/// vehicle allows far less than the table was trained for). `None`: a stop-and-go policy.
async fn cruise_settings(
    link: &Link,
    kind: Profile,
    policy: &(dyn Policy + Send),
) -> anyhow::Result<Option<CruiseSettings>> {
    let Some(spec) = policy.cruise_spec() else {
        return Ok(None);
    };
    let limits = read_limits(link, kind).await?;
    let (speed_mps, warning) =
        cruise_speed_for(spec.cruise_speed_mps, &limits).map_err(|why| anyhow::anyhow!("{why}"))?;
    if spec.brake_decel_mps2 > limits.max_accel_mps2 + 1e-9 {
        anyhow::bail!(
            "the table's brake trusts the vehicle to decelerate at {:.1} m/s² but the vehicle \
             allows {:.1} m/s² ({}): raise the autopilot's acceleration limit, or train a table \
             whose [design.cruise.brake] decel_mps2 is at most {:.1} (refused before arming)",
            spec.brake_decel_mps2,
            limits.max_accel_mps2,
            limits.said,
            limits.max_accel_mps2
        );
    }
    if let Some(w) = warning {
        tracing::warn!("{w}");
    }
    tracing::info!(
        "cruise: a decision every {:.2} s of the vehicle's clock, at most {speed_mps:.1} m/s (the vehicle allows {:.1} m/s: {}; acceleration limit {:.1} m/s²)",
        spec.decision_period_s,
        limits.max_speed_mps,
        limits.said,
        limits.max_accel_mps2
    );
    Ok(Some(CruiseSettings {
        decision_period_s: spec.decision_period_s,
        vehicle_max_mps: speed_mps,
        vehicle_accel_mps2: limits.max_accel_mps2,
        ramp_mps2: spec.ramp_mps2,
    }))
}

/// The monitor of a flight: the plan's world and fence, the shield's threshold, the table's
/// Q-values.
fn start_monitor(
    m: &MonitorPlan,
    plan: &FlyPlan,
) -> anyhow::Result<(
    qavoid::monitor::Monitor,
    qavoid::flight::feed::publish::Publisher,
)> {
    use qavoid::monitor::{Decoder, Monitor, Scene, Source, WorldView};
    let mut scene = Scene::new(Source::Fly, plan.address.to_string());
    scene.world = plan.world.as_ref().map(WorldView::of);
    scene.fence = plan.mission.fence;
    scene.shield_distance_m = plan
        .mission
        .shield
        .then_some(plan.mission.shield_distance_m);
    Ok(Monitor::start(
        m.addr,
        &scene,
        Decoder::new(Some(m.table.clone())),
    )?)
}

/// The end-of-flight summary on stdout.
pub fn print_summary(r: &FlightReport, plan: &FlyPlan) {
    let outcome = match &r.outcome {
        Outcome::Completed {
            interrupted,
            landed,
        } => format!(
            "completed{}, {}",
            if *interrupted { " (interrupted)" } else { "" },
            if *landed { "landed" } else { "holding" }
        ),
        Outcome::Yielded { reason } => format!("yielded: {reason}"),
        // The reason is the command's error, printed once after the summary.
        Outcome::Failed { .. } => "failed (why: the error below)".to_string(),
    };
    println!("flight {outcome}");
    println!(
        "  decisions {}, distance flown {:.1} m, shield interventions {}, geofence interventions {}",
        r.stats.decisions, r.stats.distance_m, r.stats.shield_interventions, r.stats.fence_interventions
    );
    if let Some(v) = r.stats.mean_speed_mps() {
        println!(
            "  mean speed {v:.2} m/s ({:.1} m in {:.1} s of the vehicle's clock){}",
            r.stats.distance_m,
            r.stats.avoid_time_s,
            if r.recent_decisions.iter().any(|d| d.speed_mps.is_some()) {
                format!(
                    ", cruise; slowed for a lagging vehicle at {} decisions",
                    r.stats.lag_slowdowns
                )
            } else {
                String::new()
            }
        );
    }
    println!(
        "  lidar stale {} times, link lost {} times, move timeouts {}, lidar messages rejected {}, \
         ground returns left out {}",
        r.stats.lidar_stale_events,
        r.stats.link_losses,
        r.stats.move_timeouts,
        r.lidar_rejected,
        r.ground_dropped
    );
    println!(
        "  closest return {} (collision distance {} m)",
        r.closest_return_m
            .map_or("none within the lidar's range".to_string(), |m| format!(
                "{m:.2} m"
            )),
        plan.mission.collision_distance_m
    );
    match &r.signing {
        Some(c) => println!(
            "  signed link: {} frames verified; ignored {} unsigned, {} bad signature, {} replayed, {} stale, {} malformed; {} from other systems/components",
            c.accepted_signed, c.unsigned, c.bad_signature, c.replayed, c.stale, c.malformed, r.ignored_foreign
        ),
        None => println!(
            "  unsigned link: {} messages from other systems/components ignored",
            r.ignored_foreign
        ),
    }
    if plan.lidar_from != Default::default() {
        println!(
            "  lidar: {} messages of the vehicle's other lidar left out (--lidar-from {})",
            r.lidar_unread,
            plan.lidar_from.flag_value()
        );
    }
    if let (Some(p50), Some(p99), Some(max)) = (
        r.sense_to_act_quantile_us(0.5),
        r.sense_to_act_quantile_us(0.99),
        r.sense_to_act_quantile_us(1.0),
    ) {
        println!(
            "  sense-to-act (lidar read -> setpoint sent, {} decisions): p50 {p50:.0} µs, p99 {p99:.0} µs, max {max:.0} µs",
            r.sense_to_act_us.count
        );
    }
    if let Some(w) = &plan.world {
        let contacts = r.path_ned_m.iter().filter(|p| w.contact(p, 0.25)).count();
        println!("  collisions (path samples touching the world's obstacles): {contacts}");
    }
    if let Some(p) = &plan.log {
        println!("  decision log: {}", p.display());
    }
    if let (Some(p), Some(n)) = (&plan.tlog, r.tlog_records) {
        println!("  tlog: {} ({n} packets)", p.display());
    }
}

/// Draws the path flown, the lidar returns seen at the decisions and (with a world) its
/// obstacles, north up; atomically (a temporary file renamed over `path`).
pub fn draw_flight(
    path: &Path,
    r: &FlightReport,
    world: Option<&qavoid_sitl::world::World>,
) -> anyhow::Result<()> {
    draw_flight_to_goals(path, r, world, &[])
}

/// As [`draw_flight`], with the waypoints (north, east metres; the last one is the goal)
/// numbered on the picture.
pub fn draw_flight_to_goals(
    path: &Path,
    r: &FlightReport,
    world: Option<&qavoid_sitl::world::World>,
    waypoints_ne_m: &[(f64, f64)],
) -> anyhow::Result<()> {
    qavoid_sitl::contract::config::write_atomic_with(path, |tmp| {
        draw_flight_into(tmp, r, world, waypoints_ne_m)
    })?;
    Ok(())
}

fn draw_flight_into(
    path: &Path,
    r: &FlightReport,
    world: Option<&qavoid_sitl::world::World>,
    waypoints_ne_m: &[(f64, f64)],
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    qavoid::offline::figures::draw::register_font();
    // Extent: the world's bounds, else what was seen, with a margin.
    let (mut n0, mut n1, mut e0, mut e1) = match world {
        Some(w) => (
            w.bounds.north_min_m,
            w.bounds.north_max_m,
            w.bounds.east_min_m,
            w.bounds.east_max_m,
        ),
        None => (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
    };
    for (n, e) in r
        .path_ned_m
        .iter()
        .map(|p| (p.x, p.y))
        .chain(r.returns_ne_m.iter().map(|p| (p.x, p.y)))
        .chain(waypoints_ne_m.iter().copied())
    {
        n0 = n0.min(n);
        n1 = n1.max(n);
        e0 = e0.min(e);
        e1 = e1.max(e);
    }
    if !n0.is_finite() {
        (n0, n1, e0, e1) = (-5.0, 5.0, -5.0, 5.0);
    }
    let pad = 1.0;
    // The map on the left, the legend in a column of its own right of it: never over the
    // path, an obstacle or a waypoint.
    let root = BitMapBackend::new(path, (900 + LEGEND_W as u32, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "flight: {} decisions, {:.0} m, {} shield interventions",
                r.stats.decisions, r.stats.distance_m, r.stats.shield_interventions
            ),
            (FONT, 22),
        )
        .margin(15)
        .margin_right(LEGEND_W + 15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((e0 - pad)..(e1 + pad), (n0 - pad)..(n1 + pad))?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .draw()?;
    let grey = RGBColor(120, 120, 120);
    let orange = RGBColor(220, 90, 40);
    let green = RGBColor(20, 150, 60);
    if let Some(w) = world {
        chart.draw_series(
            obstacle_cells(w, 0.1)
                .into_iter()
                .map(|p| Rectangle::new([p, (p.0 + 0.1, p.1 + 0.1)], grey.filled())),
        )?;
    }
    chart.draw_series(
        r.returns_ne_m
            .iter()
            .map(|p| Circle::new((p.y, p.x), 1, orange.filled())),
    )?;
    chart.draw_series(LineSeries::new(
        r.path_ned_m.iter().map(|p| (p.y, p.x)),
        ShapeStyle::from(&BLUE).stroke_width(2),
    ))?;
    chart.draw_series(
        r.shield_overrides_ne_m
            .iter()
            .map(|p| Cross::new((p.y, p.x), 5, RED)),
    )?;
    if !waypoints_ne_m.is_empty() {
        chart.draw_series(LineSeries::new(
            waypoints_ne_m.iter().map(|&(n, e)| (e, n)),
            ShapeStyle::from(&green.mix(0.5)).stroke_width(1),
        ))?;
        // Each number beside its marker (up and right), on white, so it reads over anything.
        let font = (FONT, 17).into_font().color(&BLACK);
        for (i, &(n, e)) in waypoints_ne_m.iter().enumerate() {
            let mark = EmptyElement::at((e, n))
                + Circle::new((0, 0), 7, green.filled())
                + Rectangle::new([(9, -27), (31, -7)], WHITE.mix(0.85).filled())
                + Text::new(format!("{}", i + 1), (12, -25), font.clone());
            chart.draw_series(std::iter::once(mark))?;
        }
    }
    // Start and end of the path flown.
    let (first, last) = (r.path_ned_m.iter().next(), r.path_ned_m.iter().last());
    if let (Some(a), Some(b)) = (first, last) {
        chart.draw_series(std::iter::once(
            EmptyElement::at((a.y, a.x)) + Circle::new((0, 0), 7, BLUE.filled()),
        ))?;
        chart.draw_series(std::iter::once(
            EmptyElement::at((b.y, b.x))
                + Rectangle::new([(-6, -6), (6, 6)], WHITE.filled())
                + Rectangle::new([(-6, -6), (6, 6)], BLUE.stroke_width(3)),
        ))?;
    }
    draw_flight_legend(&root, 900, world.is_some(), !waypoints_ne_m.is_empty())?;
    root.present()?;
    Ok(())
}

/// The world's obstacles as the (east, north) corners of `step_m` cells inside them, sampled
/// over their footprint at flight height (exact for any shape), one metre past the bounds
/// (boundary walls stand on them).
fn obstacle_cells(w: &qavoid_sitl::world::World, step_m: f64) -> Vec<(f64, f64)> {
    let mut cells = Vec::new();
    let mut n = w.bounds.north_min_m - 1.0;
    while n <= w.bounds.north_max_m + 1.0 {
        let mut e = w.bounds.east_min_m - 1.0;
        while e <= w.bounds.east_max_m + 1.0 {
            let p = qavoid_sitl::contract::geometry::Vec3::new(n, e, -w.altitude_m);
            if w.distance_to_obstacles(&p) <= 0.0 {
                cells.push((e, n));
            }
            e += step_m;
        }
        n += step_m;
    }
    cells
}

/// Width of the legend column right of the flight's map, pixels.
const LEGEND_W: i32 = 250;

/// The flight picture's legend, in its own column starting at `x0` pixels: one row per mark
/// drawn, in the map's own colours and shapes.
fn draw_flight_legend(
    root: &plotters::prelude::DrawingArea<
        plotters::prelude::BitMapBackend<'_>,
        plotters::coord::Shift,
    >,
    x0: i32,
    obstacles: bool,
    waypoints: bool,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let font = (FONT, 15).into_font().color(&BLACK);
    let x = x0 + 20;
    let mut y = 70;
    let label = |y: &mut i32, text: &str| -> anyhow::Result<()> {
        root.draw(&Text::new(text.to_string(), (x + 20, *y - 8), font.clone()))?;
        *y += 24;
        Ok(())
    };
    root.draw(&PathElement::new(
        vec![(x - 10, y), (x + 10, y)],
        BLUE.stroke_width(2),
    ))?;
    label(&mut y, "path flown")?;
    root.draw(&Circle::new((x, y), 7, BLUE.filled()))?;
    label(&mut y, "start")?;
    root.draw(&Rectangle::new(
        [(x - 6, y - 6), (x + 6, y + 6)],
        BLUE.stroke_width(3),
    ))?;
    label(&mut y, "end")?;
    root.draw(&Circle::new((x, y), 3, RGBColor(220, 90, 40).filled()))?;
    label(&mut y, "lidar returns")?;
    root.draw(&Cross::new((x, y), 5, RED))?;
    label(&mut y, "shield override")?;
    if obstacles {
        root.draw(&Rectangle::new(
            [(x - 8, y - 6), (x + 8, y + 6)],
            RGBColor(120, 120, 120).filled(),
        ))?;
        label(&mut y, "obstacle")?;
    }
    if waypoints {
        root.draw(&Circle::new((x, y), 7, RGBColor(20, 150, 60).filled()))?;
        label(&mut y, "waypoint N (goal last)")?;
    }
    Ok(())
}
