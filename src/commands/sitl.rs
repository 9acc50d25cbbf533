//! `qavoid sitl`: the built-in simulator served as a MAVLink autopilot (PX4 or ArduPilot
//! profile) until Ctrl-C. Behaviour, ports and the speedup rule: docs/SITL.md.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use qavoid_sitl::autopilot::{GeoPoint, Profile, Server, ServerConfig, Spawn, UdpLinkConfig};
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::{Obstacle, Rect, World};

use super::common::{load_signing_key, stop_signal, InputError};

/// The world served without --world (from the repository root, or beside the binary).
const DEFAULT_WORLD: &str = "configs/worlds/paper.toml";

/// Arguments of `qavoid sitl`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// World file (default: configs/worlds/paper.toml, from the working directory or beside
    /// the binary; if neither has it, an empty walled world, with a warning).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Vehicle / simulator file (default: the built-in quadrotor).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Which firmware to imitate on the wire.
    #[arg(long, default_value = "px4")]
    pub profile: Profile,
    /// A profile file replacing the built-in one (configs/autopilot/<profile>.toml).
    #[arg(long)]
    pub profile_file: Option<PathBuf>,
    /// Simulated seconds per wall second (every simulated rate and timeout scales; link checks
    /// stay on the wall clock, see docs/SITL.md).
    #[arg(long, default_value_t = 1.0)]
    pub speedup: f64,
    /// Instance N: ports shift like the real SITLs (px4: +N, ardupilot: +10N).
    #[arg(long, default_value_t = 0)]
    pub instance: u16,
    /// Seed of the simulator's noise and gusts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write every packet sent and received to this MAVProxy-format tlog.
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Start pose on the floor: NORTH,EAST[,YAW_DEG] (default: the free spot nearest the centre
    /// of the world's spawn region).
    #[arg(long, value_name = "N,E[,YAW]", allow_hyphen_values = true,
          value_parser = super::values::spawn)]
    pub spawn: Option<Spawn>,
    /// Geodetic position of the local origin: LAT,LON,ALT_M.
    #[arg(long, value_name = "LAT,LON,ALT", allow_hyphen_values = true,
          value_parser = super::values::lat_lon_alt)]
    pub home: Option<GeoPoint>,
    /// px4: bind address of the offboard link (default 127.0.0.1:14580+N).
    #[arg(long)]
    pub offboard_bind: Option<SocketAddr>,
    /// px4: where the offboard link sends (default 127.0.0.1:14540+N).
    #[arg(long)]
    pub offboard_send: Option<SocketAddr>,
    /// px4: bind address of the GCS link (default 127.0.0.1:18570+N).
    #[arg(long)]
    pub gcs_bind: Option<SocketAddr>,
    /// px4: where the GCS link sends (default 127.0.0.1:14550+N).
    #[arg(long)]
    pub gcs_send: Option<SocketAddr>,
    /// No GCS link.
    #[arg(long)]
    pub no_gcs: bool,
    /// ardupilot: TCP server address (default 127.0.0.1:5760+10N); px4: add one.
    #[arg(long)]
    pub tcp: Option<SocketAddr>,
    /// An extra UDP link sending to this address (like MAVProxy's --out).
    #[arg(long)]
    pub udp_out: Vec<SocketAddr>,
    /// MAVLink 2 signing key file (32 raw bytes, 64 hex characters, or a passphrase hashed
    /// with SHA-256 as MAVProxy's `signing setup` does): sign everything sent and ignore every
    /// frame without a good signature. MAVSDK cannot sign: leave it off for MAVSDK clients.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Serve the monitor page here (default 127.0.0.1:8080 when given alone): the world and
    /// what the SITL streams (pose, scan, mode); it has no Q-values. Read-only.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = qavoid::monitor::DEFAULT_ADDR)]
    pub monitor: Option<String>,
}

/// An empty walled 40 m x 40 m world, when there is no world file.
fn walled_world() -> anyhow::Result<World> {
    let bounds = Rect {
        north_min_m: -20.0,
        north_max_m: 20.0,
        east_min_m: -20.0,
        east_max_m: 20.0,
    };
    let spawn = Rect {
        north_min_m: -2.0,
        north_max_m: 2.0,
        east_min_m: -2.0,
        east_max_m: 2.0,
    };
    let walls = Obstacle::boundary_walls(&bounds, 0.5, 10.0);
    let w = World::new("empty-walled", 2.5, bounds, spawn, walls);
    w.validate(Path::new("<built-in empty walled world>"))?;
    Ok(w)
}

/// Validates the arguments once into a server config, world and vehicle config.
pub fn resolve(args: &Args) -> anyhow::Result<(ServerConfig, Arc<World>, SimConfig, String)> {
    let (world, world_name) = match &args.world {
        Some(p) => (World::load(p)?, p.display().to_string()),
        None => match super::common::find_repo_file(Path::new(DEFAULT_WORLD)) {
            Some(p) => (World::load(&p)?, p.display().to_string()),
            None => {
                eprintln!(
                    "warning: {DEFAULT_WORLD} is not in the working directory nor beside the \
                     qavoid binary: serving an EMPTY walled 40 m x 40 m world (no obstacles); \
                     give --world FILE, or run from the repository root"
                );
                (walled_world()?, "built-in EMPTY walled world".to_string())
            }
        },
    };
    let sim = match &args.vehicle {
        Some(p) => SimConfig::load(p)?,
        None => SimConfig::default(),
    };
    let mut cfg = match &args.profile_file {
        Some(p) => {
            let c = ServerConfig::from_file(p, args.instance)?;
            if c.profile != args.profile {
                return Err(InputError(format!(
                    "{}: profile = {} but --profile {}",
                    p.display(),
                    c.profile,
                    args.profile
                ))
                .into());
            }
            c
        }
        None => ServerConfig::new(args.profile, args.instance),
    };
    cfg.speedup = args.speedup;
    cfg.seed = args.seed;
    if let Some(t) = &args.tlog {
        qavoid_sitl::contract::config::check_output_file(t)?;
    }
    if let Some(p) = &args.signing_key {
        cfg.signing_key = Some(load_signing_key(p)?);
    }
    cfg.tlog = args.tlog.clone();
    if let Some(s) = args.spawn {
        cfg.spawn = Some(s);
    }
    if let Some(h) = args.home {
        cfg.home = h;
    }
    let link =
        |cfg: &mut ServerConfig, name: &str| cfg.udp_links.iter().position(|l| l.name == name);
    for (name, bind, send) in [
        ("offboard", args.offboard_bind, args.offboard_send),
        ("gcs", args.gcs_bind, args.gcs_send),
    ] {
        if bind.is_none() && send.is_none() {
            continue;
        }
        let i = match link(&mut cfg, name) {
            Some(i) => i,
            None => {
                cfg.udp_links.push(UdpLinkConfig {
                    name: name.into(),
                    bind: "127.0.0.1:0".parse().expect("a literal socket address"),
                    send_to: None,
                });
                cfg.udp_links.len() - 1
            }
        };
        if let Some(b) = bind {
            cfg.udp_links[i].bind = b;
        }
        if let Some(s) = send {
            cfg.udp_links[i].send_to = Some(s);
        }
    }
    if args.no_gcs {
        cfg.udp_links.retain(|l| l.name != "gcs");
    }
    if let Some(t) = args.tcp {
        cfg.tcp_listen = Some(t);
    }
    for (k, to) in args.udp_out.iter().enumerate() {
        cfg.udp_links.push(UdpLinkConfig {
            name: format!("out{k}"),
            bind: "127.0.0.1:0".parse().expect("a literal socket address"),
            send_to: Some(*to),
        });
    }
    cfg.validate()?;
    Ok((cfg, Arc::new(world), sim, world_name))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (mut cfg, world, sim, world_name) = resolve(&args)?;
    let _monitor = match &args.monitor {
        Some(a) => {
            let addr = qavoid::monitor::parse_addr(a).map_err(|e| InputError(e.to_string()))?;
            Some(watch(addr, &mut cfg, &world, &world_name)?)
        }
        None => None,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(async move {
        // Before anything is printed: a stop signal from then on ends the SITL cleanly.
        let stop = stop_signal();
        let profile = cfg.profile;
        let speedup = cfg.speedup;
        let tlog = cfg.tlog.clone();
        let signing = cfg.signing_key.as_ref().map(|k| k.fingerprint());
        let server = Server::bind(cfg, world, sim).await.map_err(|e| match e {
            qavoid_sitl::autopilot::AutopilotError::Config(c) => anyhow::Error::new(c),
            qavoid_sitl::autopilot::AutopilotError::SpawnBlocked { .. } => {
                anyhow::Error::new(InputError(e.to_string()))
            }
            other => anyhow::Error::new(other),
        })?;
        let s = server.spawn();
        println!(
            "qavoid sitl: {profile} profile, world {world_name}, speedup {speedup}x, spawn N {:.2} E {:.2} yaw {:.0}°",
            s.north_m, s.east_m, s.yaw_deg
        );
        print!("{}", server.endpoints());
        if let Some(t) = &tlog {
            println!("  tlog      {}", t.display());
        }
        if let Some(k) = &signing {
            println!(
                "  signing   MAVLink 2, key fingerprint {k}: unsigned or badly signed frames are ignored"
            );
        }
        println!("Ctrl-C (or SIGTERM, SIGHUP) to stop.");
        let stats = server
            .run(stop)
            .await?;
        println!(
            "stopped: {:.1} s simulated in {:.1} s ({:.1}x), {} packets out, {} in ({} bad), {} collisions",
            stats.sim_time_s,
            stats.wall_time_s,
            stats.achieved_speedup,
            stats.packets_sent,
            stats.packets_received,
            stats.bad_packets,
            stats.collisions
        );
        if signing.is_some() || stats.misaddressed > 0 {
            let c = stats.signing;
            println!(
                "  ignored: {} unsigned, {} bad signature, {} replayed, {} stale, {} malformed, {} addressed to another system/component",
                c.unsigned, c.bad_signature, c.replayed, c.stale, c.malformed, stats.misaddressed
            );
        }
        Ok(())
    })
}

/// The monitor of `qavoid sitl`: one more UDP link whose streams go to a loopback socket read
/// by a thread of its own, through the companion's telemetry ([`qavoid::monitor::tap`]), so the
/// page shows exactly what the SITL puts on the wire. It never sends on that link.
struct Watch {
    _monitor: qavoid::monitor::Monitor,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Watch {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn watch(
    addr: SocketAddr,
    cfg: &mut ServerConfig,
    world: &World,
    world_name: &str,
) -> anyhow::Result<Watch> {
    use qavoid::monitor::tap::Tap;
    use qavoid::monitor::{Decoder, Monitor, Scene, Source, WorldView};
    let socket = std::net::UdpSocket::bind("127.0.0.1:0")
        .context("cannot open the monitor's loopback socket")?;
    socket
        .set_read_timeout(Some(std::time::Duration::from_millis(50)))
        .context("cannot set the monitor socket's timeout")?;
    cfg.udp_links.push(UdpLinkConfig {
        name: "monitor".into(),
        bind: "127.0.0.1:0".parse().expect("a literal socket address"),
        send_to: Some(
            socket
                .local_addr()
                .context("the monitor socket has no address")?,
        ),
    });
    let mut scene = Scene::new(
        Source::Sitl,
        format!("{} profile, world {world_name}", cfg.profile),
    );
    scene.world = Some(WorldView::of(world));
    let (monitor, mut publisher) = Monitor::start(addr, &scene, Decoder::new(None))?;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stopped = stop.clone();
    let thread = std::thread::Builder::new()
        .name("sitl-monitor".into())
        .spawn(move || {
            let mut tap = Tap::new(None);
            let t0 = std::time::Instant::now();
            let mut buf = vec![0u8; 65536];
            while !stopped.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok((n, _)) = socket.recv_from(&mut buf) {
                    tap.on_packet(&buf[..n], t0.elapsed().as_secs_f64());
                }
                let now_s = t0.elapsed().as_secs_f64();
                if publisher.due(now_s) {
                    publisher.publish(tap.sample(now_s, "sitl", None, None));
                }
            }
        })
        .context("cannot start the monitor thread")?;
    Ok(Watch {
        _monitor: monitor,
        stop,
        thread: Some(thread),
    })
}
