//! A cruise table in flight: its policy ([`CruisePolicy`]) and the one decision rule
//! ([`choose_cruise`], the speed-aware brake and the fence) behind the mission's [`Policy`]
//! trait, so `qavoid fly` (wander, `--goal`, `--waypoints`, `--mission`) flies exactly what
//! evaluation flies. The mission calls [`Policy::cruise`] at the table's decision rate and
//! flies the answer as `mission::target::CruiseTarget`.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::goal::geo::PointNe;
use crate::flight::mission::cruise::{CruiseDecision, CruiseSpec, CruiseView};
use crate::flight::policy::cruise::Motion;
use crate::flight::policy::cruise_policy::CruisePolicy;
use crate::flight::policy::proposal::{Policy, Proposal};
use crate::flight::policy::table::DesignTable;
use crate::flight::pose::Pose;
use crate::flight::safety::{choose_cruise, CruiseRules, Fence};

/// See the module doc.
#[derive(Debug, Clone)]
pub struct CruiseFlyer {
    policy: CruisePolicy,
    rules: CruiseRules,
    /// The speed of the last decision (what the vehicle was asked for, or more: the mission
    /// may cap it), m/s.
    last_speed_mps: f64,
}

impl CruiseFlyer {
    /// A cruise table flown inside `fence`, with its brake (`shield` false: research runs
    /// without it, as `--no-shield`). `Err` (what to do) for a stop-and-go table.
    pub fn new(table: DesignTable, fence: Option<Fence>, shield: bool) -> Result<Self, String> {
        let policy = CruisePolicy::new(table)?;
        let rules = CruiseRules {
            brake: shield.then(|| policy.cruise().brake),
            fence,
        };
        Ok(Self {
            policy,
            rules,
            last_speed_mps: 0.0,
        })
    }

    /// Aims a goal-conditioned table at `goal`.
    pub fn aim(&mut self, goal: PointNe) {
        self.policy.set_goal(Some(goal));
    }
}

impl Policy for CruiseFlyer {
    /// Never asked: a cruise table decides through [`Policy::cruise`].
    fn propose(&mut self, _scan: &Scan, _pose: &Pose) -> Proposal {
        Proposal {
            state_id: 0,
            candidates: vec![],
        }
    }

    fn check_scan(&self, scan: &Scan) -> Result<(), String> {
        self.policy.check_scan(scan)
    }

    fn scan_warning(&self, scan: &Scan) -> Option<String> {
        self.policy.sight_note(scan)
    }

    fn cruise_spec(&self) -> Option<CruiseSpec> {
        let c = self.policy.cruise();
        Some(CruiseSpec {
            decision_period_s: c.period_s(),
            cruise_speed_mps: c.top_speed_mps(),
            brake_decel_mps2: c.brake.decel_mps2,
            ramp_mps2: c.ramp_mps2,
        })
    }

    fn cruise(&mut self, view: &CruiseView) -> Option<CruiseDecision> {
        let mut motion = Motion {
            pose: *view.pose,
            vel_ned_mps: view.vel_ned_mps,
            tilt: view.tilt,
            commanded_mps: self.last_speed_mps,
        };
        self.policy.fit_vehicle(view.vehicle_accel_mps2);
        let rules = self.rules.braking_as(self.policy.cruise().brake);
        let yaw_sweep = self.policy.sweep_for(view.scan);
        let synthetic = self
            .policy
            .perceive(view.scan, &mut motion, view.now_s)
            .cloned();
        let scan = synthetic.as_ref().unwrap_or(view.scan);
        let proposal = self.policy.propose(scan, &motion);
        let d = choose_cruise(&proposal, self.policy.seen(scan), &motion, &rules);
        self.policy.flew(d.command.heading_rad);
        self.last_speed_mps = d.command.speed_mps;
        Some(CruiseDecision {
            heading_rad: d.command.heading_rad,
            speed_mps: d.command.speed_mps,
            state_id: proposal.state_id,
            greedy_action: d.greedy.map_or("none", |a| a.name),
            action: d.action_name(),
            shield_override: d.shield_skipped > 0 || d.braking,
            fence_override: d.fence_skipped > 0,
            yaw_sweep,
        })
    }
}
