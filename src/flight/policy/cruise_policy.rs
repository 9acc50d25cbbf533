//! A cruise table as a policy: scan (as delivered) and motion -> row (the room beyond the
//! stopping distance per zone, and for a goal-conditioned table where the goal lies) ->
//! columns best first -> [`CruiseCommand`]s. Which command is flown is decided by the one
//! cruise decision rule, [`crate::flight::safety::choose_cruise`], in flight, evaluation and training.
//!
//! Flight calls, at each decision tick (every `1 / decision_hz` s of vehicle time):
//! `policy.propose(&scan, &motion)` then `safety::choose_cruise(&proposal, &scan, &motion,
//! &rules)`, and streams `decision.command.setpoint_at(origin, elapsed_s, lead_s)` until the
//! next tick.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::goal::geo::PointNe;
use crate::flight::policy::cruise::{
    CruiseCandidate, CruiseDesign, CruiseProposal, HeadingFrom, Motion, Seen,
};
use crate::flight::policy::design_policy::interned;
use crate::flight::policy::proposal::ActionId;
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::sense::sector_map::{SectorMap, YawSweep};
use crate::flight::sense::sensor::{reduce, ScanFit, SensorLayout};
use crate::flight::sense::sight_memory::SightMemory;
use crate::flight::sense::state::StateEncoder;

/// A cruise table's greedy policy (and, with `first`, the explorer's in training).
#[derive(Debug, Clone)]
pub struct CruisePolicy {
    pub table: DesignTable,
    cruise: CruiseDesign,
    encoder: StateEncoder,
    names: Vec<&'static str>,
    /// The flown scan reduced to the table's sectors, and read as room (buffers reused).
    reduced: Scan,
    room: Scan,
    goal: Option<PointNe>,
    /// Scans coarser than trained, read through the design's sector map (`None`: refused).
    sight: Option<CoarseSight>,
    /// The looks the brake remembers past a tilted lidar's sight (`None`: the design's brake
    /// has no `sight_memory_s`).
    memory: Option<SightMemory>,
}

/// A sector map in use: the map, its synthetic scan (buffer reused), and the heading last
/// flown (NED, radians), the frame the synthetic scan is read in while the yaw sweeps.
#[derive(Debug, Clone)]
struct CoarseSight {
    map: SectorMap,
    synthetic: Scan,
    travel_rad: Option<f64>,
}

impl CruisePolicy {
    /// The policy of a cruise table; `Err` (what to do) for a stop-and-go table.
    pub fn new(table: DesignTable) -> Result<Self, String> {
        let design = table.design().clone();
        let Some(cruise) = design.cruise.clone() else {
            return Err(
                "not a cruise table (its design has no [design.cruise]): train one with \
                 `qavoid train --config configs/cruise.toml`, or fly this table stop-and-go"
                    .into(),
            );
        };
        let names = (0..design.columns())
            .map(|i| interned(design.column_name(i)))
            .collect();
        Ok(Self {
            encoder: StateEncoder::new(&design.state),
            table,
            cruise: cruise.clone(),
            names,
            reduced: Scan::default(),
            room: Scan::default(),
            goal: None,
            sight: cruise.sector_map.map(|d| CoarseSight {
                map: SectorMap::new(d),
                synthetic: Scan::default(),
                travel_rad: None,
            }),
            memory: (cruise.brake.sight_memory_s > 0.0)
                .then(|| SightMemory::new(cruise.brake.sight_memory_s)),
        })
    }

    pub fn cruise(&self) -> &CruiseDesign {
        &self.cruise
    }

    /// Fits the brake to the vehicle flown, whose horizontal acceleration limit is
    /// `accel_limit_mps2` (`None`: unknown; [`crate::flight::policy::cruise::Brake::for_vehicle`]):
    /// the state, the arrival cap and the decision rule all count on it from now on. Training
    /// and evaluation fit it to the response drawn, flight to the limit the autopilot reports.
    pub fn fit_vehicle(&mut self, accel_limit_mps2: Option<f64>) {
        if let Some(c) = &self.table.design().cruise {
            self.cruise.brake = c.brake.for_vehicle(accel_limit_mps2);
        }
    }

    /// Aims a goal-conditioned table (a goal-free one ignores it).
    pub fn set_goal(&mut self, goal: Option<PointNe>) {
        self.goal = goal;
    }

    pub fn goal(&self) -> Option<PointNe> {
        self.goal
    }

    /// The obstacle row of a delivered scan at ground speed `speed_mps`: reduced to the
    /// trained layout when finer, each return less the stopping distance, then binned.
    pub fn obstacle_row(&mut self, scan: &Scan, speed_mps: f64) -> usize {
        let trained = self.table.design().sensor;
        let fit = SensorLayout::of_scan(scan).map(|flown| trained.fit(flown));
        if fit == Some(ScanFit::Reduce) {
            reduce(scan, trained, &mut self.reduced);
            self.cruise
                .room_scan(&self.reduced, speed_mps, &mut self.room);
        } else {
            self.cruise.room_scan(scan, speed_mps, &mut self.room);
        }
        self.encoder.encode(&self.room)
    }

    /// The table row of an obstacle row seen from `pose` (the goal's digit added for a
    /// goal-conditioned table; digit 0 while no goal is set, which flight refuses).
    pub fn row_at(&self, obstacle_row: usize, pose: &Pose) -> usize {
        match &self.table.design().goal {
            None => obstacle_row,
            Some(g) => g.row(obstacle_row, self.goal.map_or(0, |at| g.encode(pose, &at))),
        }
    }

    /// The row of a delivered scan for the vehicle in `motion`.
    pub fn row(&mut self, scan: &Scan, motion: &Motion) -> usize {
        let o = self.obstacle_row(scan, motion.ground_speed_mps());
        self.row_at(o, &motion.pose)
    }

    /// The commands of row `row` for the vehicle in `motion`, best first (a column that lets
    /// the clearance pick its speed offers its heading at every level, fastest first); `first`
    /// (the explorer's pick in training) goes first when given.
    pub fn proposal(&self, row: usize, motion: &Motion, first: Option<usize>) -> CruiseProposal {
        let mut cols = self.table.ranked(row);
        if let Some(i) = first.and_then(|a| cols.iter().position(|c| *c == a)) {
            let c = cols.remove(i);
            cols.insert(0, c);
        }
        let base_rad = self.base_heading_rad(&motion.pose);
        let cap_mps = self.goal.map_or(f64::INFINITY, |g| {
            let p = motion.pose.pos_ned_m;
            self.cruise
                .arrival_cap_mps((g.north_m - p.x).hypot(g.east_m - p.y))
        });
        let travel_rad = motion.travel_rad();
        let per_level = self.cruise.headings_per_level();
        let mut candidates: Vec<CruiseCandidate> = Vec::with_capacity(cols.len() * 4);
        for col in cols {
            let action = ActionId {
                index: col,
                name: self.names[col],
            };
            // levels capped to the same speed are one level: every level offers the same
            // headings (`per_level` of them), so a level is skipped whole
            let mut level_mps = f64::NAN;
            let mut skip = false;
            for (k, mut command) in self
                .cruise
                .commands(col, base_rad, travel_rad)
                .into_iter()
                .enumerate()
            {
                command.speed_mps = command.speed_mps.min(cap_mps);
                if k % per_level == 0 {
                    skip = command.speed_mps == level_mps;
                    level_mps = command.speed_mps;
                }
                if !skip {
                    candidates.push(CruiseCandidate { action, command });
                }
            }
        }
        CruiseProposal {
            state_id: row as u32,
            candidates,
        }
    }

    /// What the columns' heading changes start from at `pose` (NED, radians): the vehicle's
    /// yaw, or the bearing to the goal when the design says so and a goal is set.
    pub fn base_heading_rad(&self, pose: &Pose) -> f64 {
        match (self.cruise.heading_from, self.goal) {
            (HeadingFrom::Goal, Some(g)) => {
                let (dn, de) = (g.north_m - pose.pos_ned_m.x, g.east_m - pose.pos_ned_m.y);
                if dn.hypot(de) > 1e-6 {
                    de.atan2(dn)
                } else {
                    pose.yaw_rad
                }
            }
            _ => pose.yaw_rad,
        }
    }

    /// The greedy proposal for a delivered scan.
    pub fn propose(&mut self, scan: &Scan, motion: &Motion) -> CruiseProposal {
        let row = self.row(scan, motion);
        self.proposal(row, motion, None)
    }

    /// Whether `scan` is coarser than the layout the table was trained on.
    pub fn coarser(&self, scan: &Scan) -> bool {
        let trained = self.table.design().sensor;
        SensorLayout::of_scan(scan).is_some_and(|flown| trained.fit(flown) == ScanFit::Refuse)
    }

    /// The scan the table reads of the delivered `scan` at `now_s` (vehicle seconds): `None`,
    /// read it as delivered; for a scan coarser than trained and a design with a sector map,
    /// the map's 72 sectors, read in the frame of the travel (the heading last flown,
    /// [`CruisePolicy::flew`]), with `motion.pose.yaw_rad` set to that frame. One rule for
    /// flight and evaluation. The delivered scan is also what the brake's sight memory keeps
    /// ([`CruisePolicy::seen`]).
    pub fn perceive(&mut self, scan: &Scan, motion: &mut Motion, now_s: f64) -> Option<&Scan> {
        if let Some(m) = self.memory.as_mut() {
            let at = *motion;
            m.record(scan, &motion.pose, |a| at.proof_sight_m(a), now_s);
        }
        if !self.coarser(scan) {
            return None;
        }
        let sight = self.sight.as_mut()?;
        sight.map.observe(scan, &motion.pose, now_s);
        motion.pose.yaw_rad = sight.travel_rad.unwrap_or(motion.pose.yaw_rad);
        sight
            .map
            .scan_into(&motion.pose, now_s, &mut sight.synthetic);
        Some(&sight.synthetic)
    }

    /// The heading flown after a decision, NED radians (the frame of the next synthetic scan).
    pub fn flew(&mut self, heading_rad: f64) {
        if let Some(s) = self.sight.as_mut() {
            s.travel_rad = Some(heading_rad);
        }
    }

    /// How the yaw swings about the travel while flying scans like `scan`: the sector map's
    /// sweep for a coarser scan read through it, else none.
    pub fn sweep_for(&self, scan: &Scan) -> YawSweep {
        match &self.sight {
            Some(s) if self.coarser(scan) => s.map.design().sweep(),
            _ => YawSweep::default(),
        }
    }

    /// What the brake sees of `scan` (the scan the table read at this decision): it, and the
    /// looks remembered since [`CruisePolicy::perceive`] kept them.
    pub fn seen<'a>(&'a self, scan: &'a Scan) -> Seen<'a> {
        Seen {
            scan,
            memory: self.memory.as_ref(),
        }
    }

    /// Forgets what the sector map and the sight memory remember (a new start).
    pub fn forget_sight(&mut self) {
        if let Some(m) = self.memory.as_mut() {
            m.forget();
        }
        if let Some(s) = self.sight.as_mut() {
            s.map.forget();
            s.travel_rad = None;
        }
    }

    /// What flying scans like `scan` through the sector map means, said before arming; `None`
    /// when the map is not used.
    pub fn sight_note(&self, scan: &Scan) -> Option<String> {
        let m = self
            .sight
            .as_ref()
            .filter(|_| self.coarser(scan))?
            .map
            .design();
        Some(format!(
            "the vehicle sends {} and the table was trained on {}: it reads them through its \
             sector map (free space remembered {:.1} s, cells of {:.2} m), the yaw swept {:.0}° \
             either side of the travel every {:.1} s",
            SensorLayout::of_scan(scan).map_or("its own sectors", SensorLayout::describe),
            self.table.design().sensor.describe(),
            m.forget_s,
            m.cell_m,
            m.sweep_deg,
            m.sweep_period_s
        ))
    }

    /// Whether this table can fly scans like `scan` and has what its state needs; `Err` says
    /// what to change (asked before take-off). A coarser scan is read through the sector map
    /// when the design has one.
    pub fn check_scan(&self, scan: &Scan) -> Result<(), String> {
        if self.table.design().goal.is_some() && self.goal.is_none() {
            return Err(
                "the cruise table was trained to fly to goals: give --goal N,E, --goal-geo \
                 LAT,LON, --waypoints FILE or --mission, or fly a goal-free cruise table"
                    .into(),
            );
        }
        match SensorLayout::of_scan(scan) {
            Some(flown) => self
                .check_layout(flown)
                .map_err(|why| format!("{why} (the vehicle sends {} beams)", scan.beams.len())),
            None => Ok(()),
        }
    }

    /// Whether this table can fly scans of the `flown` layout: a finer one is reduced, a
    /// coarser one is read through the sector map when the design has one; `Err` says what
    /// to change. Flight asks it of the first scan ([`CruisePolicy::check_scan`]), evaluation
    /// of `--sensor`.
    pub fn check_layout(&self, flown: SensorLayout) -> Result<(), String> {
        let trained = self.table.design().sensor;
        if self.sight.is_some() || trained.fit(flown) != ScanFit::Refuse {
            return Ok(());
        }
        Err(format!(
            "the cruise table was trained on {} scans but is given {}, which is coarser: train \
             it with `--sensor {}`, or give its design a [design.cruise.sector_map] \
             (configs/cruise-arducopter.toml)",
            trained.name(),
            flown.name(),
            flown.name()
        ))
    }
}
