//! `qavoid replay FILE.tlog`: a recorded flight played back through the companion's own
//! telemetry (the same filtering and lidar assembly as in flight), on the monitor page with
//! `--monitor`, summarised on the terminal either way. Any tlog that carries
//! LOCAL_POSITION_NED + ATTITUDE and OBSTACLE_DISTANCE or DISTANCE_SENSOR plays: a qavoid
//! tlog, PX4's or ArduPilot's. With `--qtable` (the paper's table or a design table) the page
//! shows that table's Q-values at every scan and what it would have decided there: its
//! proposal through the mission's own decision step (`qavoid::flight::mission::decide_once`, the ONE
//! decision rule `qavoid::flight::safety::choose`), with the shield and, with `--world`, the fence.
//!
//! A damaged tlog plays up to the damage, then says where it stopped (byte offset, record
//! number); a record whose CRC fails is skipped and counted, as a link would.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;

use qavoid_sitl::contract::tlog::{TlogError, TlogReader};

use crate::commands::common::InputError;
use qavoid::flight::feed::publish::Publisher;
use qavoid::flight::feed::sample::EventView;
use qavoid::flight::mission::{DecisionRecord, MissionStats};
use qavoid::flight::safety::SafetyRules;
use qavoid::monitor::tap::{Tap, WhatIf};
use qavoid::monitor::{self, Decoder, Monitor, Scene, Source, WorldView};

/// Arguments of `qavoid replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The tlog (MAVProxy format: 8-byte big-endian µs timestamp + packet per record).
    pub tlog: PathBuf,
    /// Playback speed: 1 real time, 10 ten times faster (> 0).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Serve the monitor page at this address (default 127.0.0.1:8080 when given alone).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = monitor::DEFAULT_ADDR)]
    pub monitor: Option<String>,
    /// Show what this Q-table (the paper's or a design table) would decide at each scan: its
    /// state, Q-values and the move the decision rule picks (shield and fence applied).
    #[arg(long)]
    pub qtable: Option<PathBuf>,
    /// With --qtable: the shield's threshold, metres (default: the table's collision
    /// distance).
    #[arg(
        long,
        value_name = "M",
        requires = "qtable",
        conflicts_with = "no_shield"
    )]
    pub shield_distance_m: Option<f64>,
    /// With --qtable: the shield's side rule, metres (as `qavoid fly --shield-side-m`).
    #[arg(
        long,
        value_name = "M",
        requires = "qtable",
        conflicts_with = "no_shield"
    )]
    pub shield_side_m: Option<f64>,
    /// With --qtable: decide without the shield.
    #[arg(long, requires = "qtable")]
    pub no_shield: bool,
    /// With --qtable: write what the table would have decided, one JSON line per decision, as
    /// `qavoid fly --log` does.
    #[arg(long, value_name = "FILE", requires = "qtable")]
    pub log: Option<PathBuf>,
    /// The world flown in, to draw its obstacles (and, with --qtable, its bounds as the fence).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Only this autopilot system id (default: the first autopilot heard).
    #[arg(long)]
    pub target_system: Option<u8>,
    /// With --monitor: exit at the end instead of serving the page until Ctrl-C.
    #[arg(long)]
    pub exit_at_end: bool,
    /// The ground rule the flight flew with (`qavoid fly --ground-clearance-m`, the same
    /// default): the scans are rebuilt as the companion saw them. 0 keeps every return.
    #[arg(long, value_name = "M", default_value_t = qavoid::flight::ground::GroundFilter::DEFAULT_CLEARANCE_M)]
    pub ground_clearance_m: f64,
}

/// How a replay ended.
#[derive(Debug)]
pub struct Played {
    pub records: u64,
    pub duration_s: f64,
    pub scans: u64,
    pub bad_packets: u64,
    /// Where the tlog was damaged: the error (it names the byte offset) and the record number.
    pub damage: Option<(TlogError, u64)>,
    pub distance_m: f64,
    /// With a table: what it would have decided (decisions, shield and fence interventions).
    pub what_if: Option<MissionStats>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(InputError(format!(
            "--speed {}: must be a finite number > 0 (1 = real time)",
            args.speed
        ))
        .into());
    }
    let world = match &args.world {
        Some(p) => Some(qavoid_sitl::world::World::load(p)?),
        None => None,
    };
    let fence = world
        .as_ref()
        .map(|w| qavoid::offline::env::fence_of(&w.bounds));
    let table = match &args.qtable {
        // The training record checked too (as evaluation loads a table): the shield reads it.
        Some(p) => Some(qavoid::offline::provenance::load_table(p)?),
        None => None,
    };
    let what_if = what_if_of(&args, table.as_ref(), fence)?;
    let addr = match &args.monitor {
        Some(a) => Some(monitor::parse_addr(a).map_err(|e| InputError(e.to_string()))?),
        None => None,
    };
    let mut log = match &args.log {
        Some(p) => {
            qavoid_sitl::contract::config::check_output_file(p)?;
            let f = std::fs::File::create(p)
                .with_context(|| format!("--log {}: cannot create the file", p.display()))?;
            Some(std::io::BufWriter::new(f))
        }
        None => None,
    };
    let ground = qavoid::flight::ground::GroundFilter::from_flag(
        "--ground-clearance-m",
        args.ground_clearance_m,
        None,
    )
    .map_err(InputError)?;
    let reader = TlogReader::open(&args.tlog).map_err(|e| InputError(e.to_string()))?;
    let mut scene = Scene::new(Source::Replay, args.tlog.display().to_string());
    scene.world = world.as_ref().map(WorldView::of);
    scene.fence = fence;
    scene.shield_distance_m = what_if.as_ref().and_then(|w| w.rules().shield_distance_m);
    let decoder = Decoder::new(table);
    let mut what_if = what_if;
    let mut served = match addr {
        Some(a) => {
            let (m, p) = Monitor::start(a, &scene, decoder)?;
            println!("monitor: http://{}/", m.addr());
            Some((m, p))
        }
        None => None,
    };
    let played = play(
        reader,
        args.speed,
        args.target_system,
        ground,
        what_if.as_mut(),
        log.as_mut().map(|w| w as &mut dyn std::io::Write),
        served.as_mut().map(|(_, p)| p),
    );
    if let (Some(mut w), Some(p)) = (log, &args.log) {
        w.flush()
            .with_context(|| format!("--log {}: cannot write the file", p.display()))?;
    }
    if played.records == 0 {
        return Err(not_a_tlog(&args.tlog, played.bad_packets));
    }
    print_played(&played, &args);
    if let Some((m, _)) = served {
        if args.exit_at_end {
            m.stop();
        } else {
            println!("the page stays up at http://{}/ until Ctrl-C", m.addr());
            loop {
                std::thread::sleep(Duration::from_secs(3600));
            }
        }
    }
    Ok(())
}

/// With `--qtable`: the what-if decider (the table, its shield distance and the fence). A
/// goal-conditioned table is refused: the tlog does not say where the goal lay.
fn what_if_of(
    args: &Args,
    table: Option<&qavoid::flight::policy::table::DesignTable>,
    fence: Option<qavoid::flight::safety::Fence>,
) -> anyhow::Result<Option<WhatIf>> {
    if let (Some(t), Some(p)) = (table, &args.qtable) {
        if t.design().goal.is_some() {
            // Its decisions depend on where the goal lay, which a tlog does not say.
            return Err(super::common::InputError(format!(
                "{}: a goal-conditioned table decides from where the goal lies, which the tlog \
                 does not record: replay without --qtable (the flight as flown), or with a \
                 goal-free table",
                p.display()
            ))
            .into());
        }
    }
    Ok(match table {
        Some(t) => {
            let shield_distance_m = match (args.no_shield, args.shield_distance_m) {
                (true, _) => None,
                (false, Some(m)) => {
                    qavoid::flight::safety::check_shield_distance_m(
                        "--shield-distance-m",
                        m,
                        qavoid::offline::provenance::sim(&t.meta)?.lidar.range_m,
                    )
                    .map_err(InputError)?;
                    Some(m)
                }
                (false, None) => Some(
                    qavoid::offline::provenance::design_config(&t.meta)?
                        .reward
                        .d_collision_m,
                ),
            };
            if let Some(m) = args.shield_side_m {
                qavoid::flight::safety::check_shield_distance_m(
                    "--shield-side-m",
                    m,
                    qavoid::offline::provenance::sim(&t.meta)?.lidar.range_m,
                )
                .map_err(InputError)?;
            }
            let rules = SafetyRules {
                shield_distance_m,
                fence,
                side_clearance_m: args.shield_side_m,
            };
            Some(WhatIf::new(t.clone(), rules))
        }
        None => None,
    })
}

/// What was replayed, what the table would have done, and where a damaged tlog stopped.
fn print_played(played: &Played, args: &Args) {
    println!(
        "replayed {} records ({:.1} s of flight, {} scans, {:.1} m flown){}",
        played.records,
        played.duration_s,
        played.scans,
        played.distance_m,
        if played.bad_packets > 0 {
            format!(
                ", {} packets skipped (bad CRC or framing)",
                played.bad_packets
            )
        } else {
            String::new()
        }
    );
    if let (Some(w), Some(path)) = (&played.what_if, &args.qtable) {
        println!(
            "{}: would have decided {} times (at each scan with a pose, armed); the shield overrode it \
             {} times, the fence {} times",
            path.display(),
            w.decisions,
            w.shield_interventions,
            w.fence_interventions
        );
    }
    if let Some((e, n)) = &played.damage {
        eprintln!(
            "warning: stopped at record {n}: {e}; the {} records before it were played",
            played.records
        );
    }
}

/// Plays `reader` at `speed` into `publisher` (if any): the tlog's own timestamps pace it.
/// With `what_if`, the table decides at every fresh scan that has a pose while the vehicle is
/// armed (each decision a line of `log`, if given).
pub fn play(
    mut reader: TlogReader,
    speed: f64,
    target_system: Option<u8>,
    ground: Option<qavoid::flight::ground::GroundFilter>,
    mut what_if: Option<&mut WhatIf>,
    mut log: Option<&mut dyn std::io::Write>,
    mut publisher: Option<&mut Publisher>,
) -> Played {
    let mut tap = Tap::new(target_system).with_ground(ground);
    let start = Instant::now();
    let mut t0_us: Option<u64> = None;
    let mut t_s = 0.0f64;
    let mut records = 0u64;
    let mut last_pos: Option<qavoid_sitl::contract::geometry::Vec3> = None;
    let mut distance_m = 0.0;
    let mut decision: Option<DecisionRecord> = None;
    let damage = loop {
        let r = match reader.next_record() {
            Ok(Some(r)) => r,
            Ok(None) => break None,
            Err(e) => break Some((e, records + 1)),
        };
        records += 1;
        let t0 = *t0_us.get_or_insert(r.timestamp_us);
        // The tlog's clock, never backwards (a stamp before the first counts as the first).
        t_s = t_s.max(r.timestamp_us.saturating_sub(t0) as f64 / 1e6);
        if publisher.is_some() {
            let due = Duration::from_secs_f64(t_s / speed);
            let elapsed = start.elapsed();
            if due > elapsed {
                // A long gap in the log plays as at most a second.
                std::thread::sleep((due - elapsed).min(Duration::from_secs(1)));
            }
        }
        let fresh_scan = tap.on_packet(&r.packet, t_s);
        if let (true, Some(w)) = (fresh_scan, what_if.as_deref_mut()) {
            let t = tap.telemetry(t_s);
            // Armed only: the table decides in the air (and on the way up), not on the ground.
            if let (true, Some((pose, _))) = (t.status.armed, t.pose(t_s)) {
                let d = w.decide(&t.scan, &pose, t_s);
                if let (true, Some(p)) = (d.shield_override, publisher.as_deref_mut()) {
                    p.event(EventView {
                        t_s,
                        kind: "shield",
                        text: format!(
                            "shield: decision {} would fly {} instead of the table's {}",
                            d.decision, d.action, d.greedy_action
                        ),
                    });
                }
                if let Some(w) = log.as_deref_mut() {
                    let e = qavoid::flight::mission::Event::Decision(Box::new(d.clone()));
                    qavoid::flight::link::pilot::write_event(w, t_s, &e);
                }
                decision = Some(d);
            }
        }
        if let Some(p) = publisher.as_deref_mut() {
            if p.due(t_s) {
                // The what-if never flies: the distance is the tlog's own.
                let stats = what_if.as_ref().map(|w| flown_stats(w, distance_m));
                p.publish(tap.sample(t_s, "replay", decision.clone(), stats));
            }
        }
        if let Some((pose, _)) = tap.telemetry(t_s).pose(t_s) {
            if let Some(l) = last_pos {
                distance_m += (pose.pos_ned_m - l).xy().norm();
            }
            last_pos = Some(pose.pos_ned_m);
        }
    };
    if let Some(p) = publisher {
        p.event(EventView {
            t_s,
            kind: "replay",
            text: match &damage {
                None => format!("end of the tlog: {records} records"),
                Some((e, n)) => format!("stopped at record {n}: {e}"),
            },
        });
        let stats = what_if.as_ref().map(|w| flown_stats(w, distance_m));
        p.publish(tap.sample(t_s, "replay done", decision, stats));
    }
    Played {
        records,
        duration_s: t_s,
        scans: tap.scans,
        bad_packets: tap.bad_packets,
        damage,
        distance_m,
        what_if: what_if.map(|w| flown_stats(w, distance_m)),
    }
}

/// The what-if's counts with the distance the recorded flight flew (the what-if never moves
/// the vehicle, so its own distance stays 0), for the page's header and the summary.
fn flown_stats(w: &WhatIf, distance_m: f64) -> MissionStats {
    MissionStats {
        distance_m,
        ..w.stats.clone()
    }
}

/// The error for a file with no MAVLink record in it: what it is not, and what is.
fn not_a_tlog(path: &std::path::Path, bad_packets: u64) -> anyhow::Error {
    let bytes = std::fs::metadata(path).map_or(0, |m| m.len());
    InputError(format!(
        "{}: no MAVLink record in its {bytes} bytes{}: not a tlog. `qavoid replay` plays a \
         MAVProxy-format .tlog (an 8-byte timestamp before each MAVLink frame), as `qavoid \
         fly --tlog FILE`, `qavoid sitl --tlog FILE`, `qavoid demo` (OUT/flight.tlog) and \
         MAVProxy write; a PX4 .ulg log is not one",
        path.display(),
        if bad_packets > 0 {
            format!(" ({bad_packets} bad packets)")
        } else {
            String::new()
        }
    ))
    .into()
}
