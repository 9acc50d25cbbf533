//! MAVLink packets -> monitor samples, for what is not the companion deciding: `qavoid replay`
//! (a tlog: ours, PX4's or ArduPilot's) and `qavoid sitl --monitor` (the SITL's own stream);
//! and [`WhatIf`]: what a table would have decided at each scan of a replay, through the same
//! decision rule as flight.
//! The packets go through the companion's own [`Telemetry`]: the same source filtering, the
//! same lidar assembly (OBSTACLE_DISTANCE or DISTANCE_SENSOR) and the same pose as in flight,
//! so the page shows what the companion would have seen.
//!
//! Pure: no I/O, no clock (times are arguments).

use mavlink::MavHeader;
use qavoid_sitl::autopilot::codec::Framer;
use qavoid_sitl::contract::scan::Scan;

use crate::flight::feed::sample::{sample_of, EventView, Sample};
use crate::flight::link::telemetry::Telemetry;
use crate::flight::mission::{decide_once, DecisionRecord, MissionStats};
use crate::flight::policy::design_policy::DesignPolicy;
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::SafetyRules;

/// What a table would have decided (`qavoid replay --qtable`): at each scan, its proposal
/// goes through [`decide_once`], the mission's own step (the ONE decision rule,
/// `safety::choose`, under the same shield and fence rules), and is counted as in flight. A
/// paper table and a design table are both a [`DesignTable`] (the paper's is the paper
/// design's, proposing exactly the paper's moves).
#[derive(Debug, Clone)]
pub struct WhatIf {
    policy: DesignPolicy,
    rules: SafetyRules,
    /// Decisions and the shield's and the fence's interventions so far.
    pub stats: MissionStats,
}

impl WhatIf {
    pub fn new(table: DesignTable, rules: SafetyRules) -> Self {
        Self {
            policy: DesignPolicy::new(table),
            rules,
            stats: MissionStats::default(),
        }
    }

    /// The shield and fence it decides under.
    pub fn rules(&self) -> &SafetyRules {
        &self.rules
    }

    /// The decision at `now_s` on `scan` (as delivered) from `pose`.
    pub fn decide(&mut self, scan: &Scan, pose: &Pose, now_s: f64) -> DecisionRecord {
        decide_once(
            &mut self.policy,
            scan,
            pose,
            &self.rules,
            now_s,
            &mut self.stats,
        )
    }
}

/// Turns packets into the monitor's view.
#[derive(Debug)]
pub struct Tap {
    telemetry: Telemetry,
    framer: Framer,
    /// Packets whose framing or CRC failed (skipped).
    pub bad_packets: u64,
    /// Packets read, lidar messages accepted.
    pub packets: u64,
    pub scans: u64,
    last_mode: Option<(String, bool)>,
    events: Vec<EventView>,
}

impl Tap {
    /// Listens to `want_system`'s autopilot (`None`: the first autopilot heard), as
    /// `qavoid fly --target-system` does.
    pub fn new(want_system: Option<u8>) -> Self {
        Self {
            telemetry: Telemetry::new(want_system),
            framer: Framer::new(),
            bad_packets: 0,
            packets: 0,
            scans: 0,
            last_mode: None,
            events: Vec::new(),
        }
    }

    /// The same tap with flight's ground rule (`qavoid fly --ground-clearance-m`): the scans
    /// it shows and decides on are the ones the flight decided on.
    pub fn with_ground(mut self, ground: Option<crate::flight::ground::GroundFilter>) -> Self {
        self.telemetry.ground = ground;
        self
    }

    /// Takes one whole packet (a tlog record, a UDP datagram) seen at `now_s`. Returns true
    /// when it was a lidar message the companion would have accepted (a fresh scan).
    pub fn on_packet(&mut self, packet: &[u8], now_s: f64) -> bool {
        self.framer.push(packet);
        let mut lidar = false;
        while let Some(inc) = self.framer.next_packet() {
            self.packets += 1;
            let Some(msg) = inc.message else { continue };
            let h = MavHeader {
                system_id: inc.system_id.into(),
                component_id: inc.component_id,
                sequence: 0,
            };
            if self.telemetry.on_message(&h, &msg, now_s) {
                self.scans += 1;
                lidar = true;
            }
        }
        // A datagram or record never continues in the next one.
        self.framer.clear_partial();
        self.bad_packets = self.framer.bad_packets;
        let now = (
            self.telemetry.status.mode_name.clone(),
            self.telemetry.status.armed,
        );
        if self.telemetry.heartbeat_s.is_some() && self.last_mode.as_ref() != Some(&now) {
            self.events.push(EventView {
                t_s: now_s,
                kind: "phase",
                text: format!(
                    "vehicle: mode {}, {}",
                    now.0,
                    if now.1 { "armed" } else { "disarmed" }
                ),
            });
            self.last_mode = Some(now);
        }
        lidar
    }

    /// The telemetry as the companion would hold it (refreshes the merged scan).
    pub fn telemetry(&mut self, now_s: f64) -> &Telemetry {
        self.telemetry.refresh_scan(now_s);
        &self.telemetry
    }

    /// What the page is shown at `now_s`; `decision` is what a table would have decided
    /// (replay `--qtable`), `stats` its running counts.
    pub fn sample(
        &mut self,
        now_s: f64,
        phase: &str,
        decision: Option<DecisionRecord>,
        stats: Option<MissionStats>,
    ) -> Sample {
        let events = std::mem::take(&mut self.events);
        let t = self.telemetry(now_s);
        Sample {
            events,
            ..sample_of(t, now_s, phase, decision, stats)
        }
    }
}
