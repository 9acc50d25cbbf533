//! `qavoid fly`: the companion. Connects to PX4 / ArduPilot (or a SITL) over MAVLink, takes
//! off, flies the Q-policy with the safety rules of `mission`, then holds or lands.
//!
//! Raw clap values ([`Args`]) are validated once into a [`FlyPlan`]; [`fly_plan`] is the async
//! body that `qavoid demo` and the tests call too.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::cli::InputError;
use crate::link::address::Address;
use crate::link::connection::{Link, HEARTBEAT_WAIT_TIMEOUT_S};
use crate::link::pilot::{self, FlightReport};
use crate::mission::qpolicy::{FlightSettings, QPolicy};
use crate::mission::{AutopilotKind, Fence, MissionConfig, Outcome, Policy};

/// Arguments of `qavoid fly`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// MAVLink address: udpin:0.0.0.0:14540 (PX4 SITL), udpout:HOST:PORT,
    /// tcpout:127.0.0.1:5760 (ArduPilot SITL), serial:/dev/ttyACM0:921600.
    #[arg(long, default_value = "udpin:0.0.0.0:14540")]
    pub connect: String,
    /// The trained Q-table (from `qavoid train`).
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
    /// Stop after this many decisions.
    #[arg(long, conflicts_with = "duration")]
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
    /// Geofence N_MIN,N_MAX,E_MIN,E_MAX in local NED metres (default: the world's bounds when
    /// --world is given, else none).
    #[arg(long, value_delimiter = ',', num_args = 4)]
    pub fence: Option<Vec<f64>>,
    /// Turn the safety shield off (research runs only).
    #[arg(long)]
    pub no_shield: bool,
    /// The shield's threshold: a return nearer than this within 30° of the way ahead blocks
    /// the move, metres (default: the paper's collision distance, 1.2; must be below the
    /// lidar's range). Eq. 12's collision distance is unchanged.
    #[arg(long, value_name = "M")]
    pub shield_distance_m: Option<f64>,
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
    /// Serve the live monitor page here (default 127.0.0.1:8080 when given alone; read-only).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::monitor::DEFAULT_ADDR)]
    pub monitor: Option<String>,
}

/// A validated flight plan.
#[derive(Debug, Clone)]
pub struct FlyPlan {
    pub address: Address,
    pub qtable: PathBuf,
    pub target_system: Option<u8>,
    pub tlog: Option<PathBuf>,
    pub log: Option<PathBuf>,
    pub picture: Option<PathBuf>,
    pub world: Option<qavoid_sitl::world::World>,
    /// Sign what we send and accept only signed telemetry (`None`: unsigned).
    pub signing_key: Option<qavoid_sitl::signing::SigningKey>,
    /// The mission, with `autopilot` filled in once the HEARTBEAT says which one it is.
    pub mission: MissionConfig,
    /// Serve the monitor page here during the flight.
    pub monitor: Option<std::net::SocketAddr>,
}

impl Args {
    /// Validates everything (and loads the table) before anything is opened.
    pub fn plan(&self) -> anyhow::Result<(FlyPlan, QPolicy)> {
        let address: Address = self
            .connect
            .parse()
            .map_err(|e: crate::link::address::AddressError| InputError(e.to_string()))?;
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
        let fence = match (&self.fence, &world) {
            (Some(v), _) => {
                let f = Fence {
                    north_min_m: v[0],
                    north_max_m: v[1],
                    east_min_m: v[2],
                    east_max_m: v[3],
                };
                if !(v.iter().all(|x| x.is_finite())
                    && f.north_min_m < f.north_max_m
                    && f.east_min_m < f.east_max_m)
                {
                    return Err(InputError(format!(
                        "--fence {v:?}: expected N_MIN,N_MAX,E_MIN,E_MAX with N_MIN < N_MAX and E_MIN < E_MAX"
                    ))
                    .into());
                }
                Some(f)
            }
            (None, Some(w)) => Some(Fence::of_bounds(&w.bounds)),
            (None, None) => None,
        };
        let signing_key = match &self.signing_key {
            Some(p) => Some(crate::commands::sitl::load_signing_key(p)?),
            None => None,
        };
        let monitor = match &self.monitor {
            Some(a) => Some(crate::monitor::parse_addr(a).map_err(|e| InputError(e.to_string()))?),
            None => None,
        };
        let policy = QPolicy::load(&self.qtable)?;
        // Output paths are checked before connecting: a bad one is refused on the ground.
        for p in [&self.tlog, &self.log, &self.picture].into_iter().flatten() {
            qavoid_sitl::config::check_output_file(p)?;
        }
        let mut settings = match &self.config {
            Some(p) => FlightSettings::load(p)?,
            None => FlightSettings::of(policy.config()),
        };
        if let Some(m) = self.shield_distance_m {
            // The lidar the table was trained with: the only range known before the link is up.
            crate::mission::check_shield_distance_m(
                "--shield-distance-m",
                m,
                policy.table.meta.sim.lidar.range_m,
            )
            .map_err(InputError)?;
            settings.shield_distance_m = m;
        }
        let plan = FlyPlan {
            address,
            qtable: self.qtable.clone(),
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
            mission: MissionConfig {
                autopilot: AutopilotKind::Px4,
                altitude_m: self.altitude,
                max_decisions: if self.duration.is_some() {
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
                fence,
                reach_pos_m: settings.reach_pos_m,
                reach_yaw_deg: settings.reach_yaw_deg,
                move_timeout_s: settings.move_timeout_s,
            },
        };
        Ok((plan, policy))
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (plan, mut policy) = args.plan()?;
    // One thread: receiving, deciding and sending are microseconds of work each; on one thread
    // a scan's wake-up reaches the pilot without crossing threads (benches/latency.rs).
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let report = rt.block_on(async {
        let ctrl_c = async {
            if tokio::signal::ctrl_c().await.is_err() {
                // No signal handler (unusual): never interrupt.
                std::future::pending::<()>().await;
            }
        };
        fly_plan(&plan, &mut policy, ctrl_c).await
    })?;
    print_summary(&report, &plan);
    if let Some(p) = &plan.picture {
        match draw_flight(p, &report, plan.world.as_ref()) {
            Ok(()) => println!("picture: {}", p.display()),
            Err(e) => eprintln!("warning: could not draw {}: {e:#}", p.display()),
        }
    }
    match &report.outcome {
        Outcome::Failed { reason } => anyhow::bail!("flight failed: {reason}"),
        _ => Ok(()),
    }
}

/// Connects, identifies the autopilot, requests streams, and flies the plan.
pub async fn fly_plan(
    plan: &FlyPlan,
    policy: &mut (dyn Policy + Send),
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<FlightReport> {
    // Up before the link: the page can be opened while the autopilot is awaited.
    let mut monitor = match plan.monitor {
        Some(addr) => Some(start_monitor(addr, plan, &plan.address.to_string())?),
        None => None,
    };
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
            AutopilotKind::Px4 => "PX4",
            AutopilotKind::ArduPilot => "ArduPilot",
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
    let mut mission = plan.mission.clone();
    mission.autopilot = id.kind;
    if mission.shield {
        tracing::info!(
            "shield on: a return nearer than {} m within {}° of the way ahead blocks a move \
             (collision distance {} m)",
            mission.shield_distance_m,
            crate::mission::SHIELD_CONE_HALF_DEG,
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

/// The monitor of a flight: the world and fence of the plan, the table's Q-values (the
/// table is read again from `plan.qtable`, the file the policy came from).
fn start_monitor(
    addr: std::net::SocketAddr,
    plan: &FlyPlan,
    title: &str,
) -> anyhow::Result<(crate::monitor::Monitor, crate::monitor::Publisher)> {
    use crate::monitor::{Decoder, Monitor, Scene, Source, WorldView};
    let table = crate::agent::QTable::load(&plan.qtable)?;
    let decoder = Decoder::new(Some(table));
    let mut scene = Scene::new(Source::Fly, title);
    scene.world = plan.world.as_ref().map(WorldView::of);
    let mission = &plan.mission;
    scene.fence = mission.fence;
    scene.shield_distance_m = mission.shield.then_some(mission.shield_distance_m);
    scene.perception = decoder.perception().clone();
    Ok(Monitor::start(addr, &scene, decoder)?)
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
        Outcome::Failed { reason } => format!("failed: {reason}"),
    };
    println!("flight {outcome}");
    println!(
        "  decisions {}, distance flown {:.1} m, shield interventions {}, geofence interventions {}",
        r.stats.decisions, r.stats.distance_m, r.stats.shield_interventions, r.stats.fence_interventions
    );
    println!(
        "  lidar stale {} times, link lost {} times, move timeouts {}, lidar messages rejected {}",
        r.stats.lidar_stale_events, r.stats.link_losses, r.stats.move_timeouts, r.lidar_rejected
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
    qavoid_sitl::config::write_atomic_with(path, |tmp| draw_flight_into(tmp, r, world))?;
    Ok(())
}

fn draw_flight_into(
    path: &Path,
    r: &FlightReport,
    world: Option<&qavoid_sitl::world::World>,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    register_font();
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
    let root = BitMapBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "flight: {} decisions, {:.0} m, {} shield interventions",
                r.stats.decisions, r.stats.distance_m, r.stats.shield_interventions
            ),
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((e0 - pad)..(e1 + pad), (n0 - pad)..(n1 + pad))?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .draw()?;
    if let Some(w) = world {
        // Obstacles as filled dots sampled over their footprint (exact for any shape).
        let step = 0.1;
        let mut pts = Vec::new();
        // One metre past the bounds: boundary walls stand on them.
        let mut n = w.bounds.north_min_m - 1.0;
        while n <= w.bounds.north_max_m + 1.0 {
            let mut e = w.bounds.east_min_m - 1.0;
            while e <= w.bounds.east_max_m + 1.0 {
                let p = qavoid_sitl::math::Vec3::new(n, e, -w.altitude_m);
                if w.distance_to_obstacles(&p) <= 0.0 {
                    pts.push((e, n));
                }
                e += step;
            }
            n += step;
        }
        chart.draw_series(pts.into_iter().map(|p| {
            Rectangle::new(
                [p, (p.0 + step, p.1 + step)],
                RGBColor(120, 120, 120).filled(),
            )
        }))?;
    }
    chart
        .draw_series(
            r.returns_ne_m
                .iter()
                .map(|p| Circle::new((p.y, p.x), 1, RGBColor(220, 90, 40).filled())),
        )?
        .label("lidar returns")
        .legend(|(x, y)| Circle::new((x, y), 3, RGBColor(220, 90, 40).filled()));
    chart
        .draw_series(LineSeries::new(
            r.path_ned_m.iter().map(|p| (p.y, p.x)),
            ShapeStyle::from(&BLUE).stroke_width(2),
        ))?
        .label("path flown")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart.draw_series(
        r.shield_overrides_ne_m
            .iter()
            .map(|p| Cross::new((p.y, p.x), 5, RED)),
    )?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The bundled font, registered once (plotters' ab_glyph text has no system fonts).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}
