//! `qavoid lidar-sim`: the simulator's lidar as a sensor on a vehicle flown by a real autopilot
//! (PX4's or ArduPilot's own SITL, which model no obstacles): the world file's obstacles seen
//! from the pose the autopilot reports, sent into the autopilot as its lidar would appear.
//! The work is `qavoid_sitl::lidar_sim`; this validates the arguments and runs it until Ctrl-C.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use qavoid::flight::link::address::Address;
use qavoid_sitl::autopilot::{Profile, ServerConfig};
use qavoid_sitl::lidar_sim::{self, LidarSim, LidarSimConfig, LidarSimError};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

use super::common::{stop_signal, InputError};

/// Arguments of `qavoid lidar-sim`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Beside a real PX4 SITL instance 3 (`run-px4 -i 3`), its GCS link:\n  \
    qavoid lidar-sim --world configs/worlds/paper.toml --spawn -6,6 --connect udpout:127.0.0.1:18573\n\
    PX4 forwards the OBSTACLE_DISTANCE to its offboard link, where `qavoid fly --connect \
    udpin:127.0.0.1:14543` reads it (docs/FLYING.md, \"A simulated lidar on a real autopilot\")."
)]
pub struct Args {
    /// World file whose obstacles the lidar sees.
    #[arg(long)]
    pub world: PathBuf,
    /// Where the autopilot's local origin (its EKF origin, where it booted) lies in the world:
    /// NORTH,EAST metres.
    #[arg(long, value_name = "N,E", allow_hyphen_values = true)]
    pub spawn: String,
    /// The autopilot's link: udpout:127.0.0.1:18570+N for PX4 SITL instance N (its GCS port),
    /// tcpout:127.0.0.1:5762+10N for ArduCopter SITL (a second serial port).
    #[arg(long)]
    pub connect: String,
    /// The wire form: OBSTACLE_DISTANCE (px4) or eight DISTANCE_SENSOR sectors (ardupilot);
    /// default: the autopilot's, from its HEARTBEAT.
    #[arg(long)]
    pub profile: Option<Profile>,
    /// Send OBSTACLE_DISTANCE (72 sectors of 5°) to an ArduPilot too: it reads it as a MAVLink
    /// proximity sensor and forwards it, so `qavoid fly --lidar-from sensor` flies on it beside
    /// ArduPilot's own 8 proximity sectors.
    #[arg(long, conflicts_with = "profile")]
    pub obstacle_distance: bool,
    /// Vehicle / simulator file whose [lidar] (beams, range, noise, dropout) and body radius
    /// apply (default: the built-in quadrotor, as `qavoid sitl`).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// The autopilot's speed factor (PX4 `-s`, ArduPilot `--speedup`): the scan rate, the PX4
    /// profile's OBSTACLE_DISTANCE rate in simulated time, is scaled by it.
    #[arg(long, default_value_t = 1.0)]
    pub speedup: f64,
    /// Seed of the lidar's noise and dropout.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seconds to wait for the pose (LOCAL_POSITION_NED and ATTITUDE) before giving up.
    #[arg(long, default_value_t = 5.0)]
    pub pose_timeout_s: f64,
    /// Component id the scan is sent as (158: MAV_COMP_ID_PERIPHERAL, the one `qavoid fly`
    /// takes lidar messages from besides the autopilot's own).
    #[arg(long, default_value_t = lidar_sim::PERIPHERAL_COMPONENT_ID)]
    pub component_id: u8,
}

/// N,E as two finite numbers.
fn parse_spawn(s: &str) -> Result<(f64, f64), InputError> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| InputError(format!("--spawn `{s}`: expected NORTH,EAST in metres")))?;
    match v.as_slice() {
        [n, e] if n.is_finite() && e.is_finite() => Ok((*n, *e)),
        _ => Err(InputError(format!(
            "--spawn `{s}`: expected NORTH,EAST in metres (two numbers)"
        ))),
    }
}

/// Checks every argument and the files into the lidar, and the address to connect to.
fn resolve(args: &Args) -> anyhow::Result<(LidarSim, String)> {
    let address: Address =
        args.connect
            .parse()
            .map_err(|e: qavoid::flight::link::address::AddressError| {
                InputError(format!("--connect: {e}"))
            })?;
    if !(args.speedup.is_finite() && (0.01..=1000.0).contains(&args.speedup)) {
        return Err(
            InputError(format!("--speedup {}: expected 0.01 to 1000", args.speedup)).into(),
        );
    }
    if !(args.pose_timeout_s.is_finite() && (0.1..=600.0).contains(&args.pose_timeout_s)) {
        return Err(InputError(format!(
            "--pose-timeout-s {}: expected 0.1 to 600 seconds",
            args.pose_timeout_s
        ))
        .into());
    }
    let (spawn_north_m, spawn_east_m) = parse_spawn(&args.spawn)?;
    let world = Arc::new(World::load(&args.world)?);
    let vehicle = match &args.vehicle {
        Some(p) => SimConfig::load(p)?,
        None => SimConfig::default(),
    };
    // The same rate `qavoid sitl --profile px4` streams its scan at (simulated time).
    let px4 = ServerConfig::new(Profile::Px4, 0);
    let rate_hz = px4
        .stream_rates_hz
        .get("OBSTACLE_DISTANCE")
        .copied()
        .filter(|r| *r > 0.0)
        .context("the built-in PX4 profile has no OBSTACLE_DISTANCE rate")?;
    let config = LidarSimConfig {
        profile: args.profile,
        obstacle_distance: args.obstacle_distance,
        spawn_north_m,
        spawn_east_m,
        lidar: vehicle.lidar.clone(),
        body_radius_m: vehicle.body_radius_m,
        rate_hz: rate_hz * args.speedup,
        seed: args.seed,
        pose_timeout_s: args.pose_timeout_s,
        component_id: args.component_id,
    };
    let sim = LidarSim::new(config, world).map_err(|e| match e {
        LidarSimError::SpawnOutside { .. } | LidarSimError::SpawnBlocked { .. } => {
            anyhow::Error::new(InputError(format!("{}: {e}", args.world.display())))
        }
        other => anyhow::Error::new(other),
    })?;
    Ok((sim, address.to_mavlink_string()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (mut sim, address) = resolve(&args)?;
    let c = sim.config();
    println!(
        "qavoid lidar-sim: world {}, local origin at north {} m, east {} m, {} beams to {} m at {:.0} Hz, on {address}",
        args.world.display(),
        c.spawn_north_m,
        c.spawn_east_m,
        c.lidar.beams,
        c.lidar.range_m,
        c.rate_hz
    );
    let stop = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let stats = rt.block_on(async {
        let stopping = stop.clone();
        let mut work = tokio::task::spawn_blocking(move || {
            lidar_sim::link::run(&address, &mut sim, &stopping)
        });
        tokio::select! {
            r = &mut work => r,
            _ = stop_signal() => {
                stop.store(true, Ordering::Relaxed);
                work.await
            }
        }
    });
    let stats = stats.context("the lidar thread stopped unexpectedly")??;
    println!(
        "stopped: {} scans sent, {} messages from the autopilot, left the world {} times, {} pose gaps",
        stats.scans, stats.received, stats.left_world, stats.pose_gaps
    );
    Ok(())
}
