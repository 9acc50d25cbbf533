//! The offboard setpoint-stream monitor: when setpoints arrived (wall seconds), whether
//! OFFBOARD may be entered and whether the stream is lost. Pure: times are arguments.

use std::collections::VecDeque;

/// The offboard stream monitor: remembers when setpoints arrived (wall seconds) and answers
/// "may OFFBOARD be entered?" and "is the stream lost?".
///
/// Entry rule, as PX4's commander has it (`src/modules/commander/HealthAndArmingChecks/checks/
/// offboardCheck.cpp`): offboard is available while the last setpoint is younger than
/// COM_OF_LOSS_T (`now < timestamp + COM_OF_LOSS_T`) and the estimate it needs is valid. There
/// is no priming period: one setpoint is enough, which is what MAVSDK's own offboard example
/// relies on (one `set_position_ned`, then `offboard.start()` at once). The PX4 docs' "stream
/// at > 2 Hz" advice exists because losing the stream for COM_OF_LOSS_T trips the failsafe
/// (COM_OBL_RC_ACT), not because the switch demands it. ArduPilot's GUIDED has no such rule
/// at all (`ArduCopter/mode_guided.cpp`: GUIDED is entered without any target; it holds).
#[derive(Debug, Clone, Default)]
pub struct StreamMonitor {
    arrivals_s: VecDeque<f64>,
}

impl StreamMonitor {
    pub fn new() -> Self {
        Self {
            arrivals_s: VecDeque::with_capacity(64),
        }
    }

    /// A setpoint was accepted at `now_s`.
    pub fn record(&mut self, now_s: f64) {
        self.arrivals_s.push_back(now_s);
        while self.arrivals_s.len() > 64 {
            self.arrivals_s.pop_front();
        }
    }

    pub fn last_s(&self) -> Option<f64> {
        self.arrivals_s.back().copied()
    }

    /// Whether OFFBOARD may be entered at `now_s`: a setpoint arrived less than
    /// `loss_timeout_s` (COM_OF_LOSS_T) ago (PX4 `offboardCheck.cpp`, `data_is_recent`).
    pub fn fresh(&self, now_s: f64, loss_timeout_s: f64) -> bool {
        self.last_s()
            .is_some_and(|last| now_s < last + loss_timeout_s)
    }

    /// Whether the stream counts as lost at `now_s` after `timeout_s` without a setpoint.
    pub fn lost(&self, now_s: f64, timeout_s: f64) -> bool {
        match self.last_s() {
            Some(last) => now_s - last > timeout_s,
            None => true,
        }
    }

    /// Setpoints received in the last second (for diagnostics).
    pub fn rate_hz(&self, now_s: f64) -> f64 {
        self.arrivals_s
            .iter()
            .filter(|t| now_s - **t <= 1.0 && **t <= now_s)
            .count() as f64
    }
}
