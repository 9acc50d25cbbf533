//! The policy step of the data flow (scan -> state -> **policy** -> safety -> setpoint): the
//! [`Policy`] trait flight and evaluation decide through and its answer ([`Proposal`]: moves
//! best first, each a [`Candidate`]). The table as a policy is
//! [`crate::flight::policy::design_policy::DesignPolicy`] (every table, the paper's 144 x 3 included: its perception
//! and action geometry come from the table's own record, the SAME as training, whatever
//! `configs/paper.toml` says today). Which candidate is flown is the safety rule's choice
//! (`safety::choose`), not the policy's.

use qavoid_sitl::contract::scan::Scan;

use crate::flight::mission::cruise::{CruiseDecision, CruiseSpec, CruiseView};
use crate::flight::policy::actions::Action;
use crate::flight::pose::Pose;

/// Which action a candidate is: its column in the policy's table and its name in the decision
/// log. The paper's three actions are columns 0..3 with their own names ([`From<Action>`]); a
/// design of the study (`crate::flight::policy::spec`) has its own columns and names, and flies through the
/// same decision rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ActionId {
    /// The column of the table (for the paper: [`Action::index`]).
    pub index: usize,
    /// The name the decision log writes.
    pub name: &'static str,
}

impl From<Action> for ActionId {
    fn from(a: Action) -> Self {
        ActionId {
            index: a.index(),
            name: a.name(),
        }
    }
}

impl ActionId {
    /// The paper's action of this column, if it is one of the paper's (by index and name).
    pub fn paper(self) -> Option<Action> {
        Action::from_index(self.index).filter(|a| a.name() == self.name)
    }
}

/// One move the policy proposes: an action and the pose it leads to.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub action: ActionId,
    pub next: Pose,
}

/// The policy's answer for one decision: the state it saw and its moves, best first.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// eq. 6 state_id.
    pub state_id: u32,
    /// Best first; the mission takes the first one the shield and the fence allow.
    pub candidates: Vec<Candidate>,
}

/// What a policy with somewhere to go (`crate::flight::goal::follow`) tells the mission before a
/// decision: lines for the ground station, and whether the flight is over. The paper's
/// goal-free policy has nothing to say and never ends a flight ([`Policy::report`]'s default).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolicyReport {
    /// Progress worth telling the ground station (STATUSTEXT) and the log.
    pub messages: Vec<String>,
    /// The flight is over: why, and whether to land (`false`: hold).
    pub end: Option<PolicyEnd>,
}

/// See [`PolicyReport::end`].
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEnd {
    pub reason: String,
    pub land: bool,
}

/// Decides a move from a scan and a pose (the Q-table, in flight).
pub trait Policy {
    fn propose(&mut self, scan: &Scan, pose: &Pose) -> Proposal;

    /// Whether this policy can read scans like `scan` (the sensor layout the vehicle sends),
    /// asked before take-off; `Err` says why not and what to do. Default: any scan.
    fn check_scan(&self, _scan: &Scan) -> Result<(), String> {
        Ok(())
    }

    /// What this policy loses reading scans like `scan` although it can ([`Policy::check_scan`]
    /// passed), said before arming; `None`: nothing. Default: nothing.
    fn scan_warning(&self, _scan: &Scan) -> Option<String> {
        None
    }

    /// Called by the mission at each decision point, before [`Policy::propose`], with the time
    /// (the mission's clock, seconds): a goal-following policy reports arrivals and ends the
    /// flight at the last waypoint or when the goal stays unreachable. Default: nothing.
    fn report(&mut self, _pose: &Pose, _now_s: f64) -> PolicyReport {
        PolicyReport::default()
    }

    /// A cruise table's training (decision period, cruise speed); `None`: a stop-and-go
    /// policy (the paper's, the goal tables), which [`Policy::cruise`] never asks.
    fn cruise_spec(&self) -> Option<CruiseSpec> {
        None
    }

    /// Cruise flight: the heading and speed to fly from `view`, through the one decision rule
    /// (`safety::choose`, with its speed-aware shield, under the rules the policy was built
    /// with). Called at the fixed decision rate only for a policy with a
    /// [`Policy::cruise_spec`]. Default: `None`.
    fn cruise(&mut self, _view: &CruiseView) -> Option<CruiseDecision> {
        None
    }
}
