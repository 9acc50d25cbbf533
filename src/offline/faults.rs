//! Sensor faults for `qavoid eval`: what the agent (and the shield) see when the lidar or the
//! position estimate misbehaves, while the world judges collisions on the truth.
//!
//! - **noise** and **dropout** go through the simulator's own beam model
//!   ([`qavoid_sitl::contract::scan::read_beam`], the one training's `lidar_noise_std_m` /
//!   `lidar_dropout_prob` use), applied to the true scan once per capture. A dropped beam is
//!   *unknown*: it is left out of the scan, exactly as the MAVLink path does with a UINT16_MAX
//!   sector (`link::lidar`), and perception ([`crate::flight::sense::perception::state_of`]) and the shield
//!   then see no return there (the paper's state cannot tell unknown from free).
//! - **stale**: the scan in use is `N` decisions old (`stale_decisions`), or the newest one
//!   captured at least `S` seconds of simulated time ago (`stale_s`, physics fidelity: the
//!   lidar is then also captured during moves at [`LIDAR_PERIOD_S`]); before enough history
//!   exists, the oldest scan of the start.
//! - **frozen**: from decision `N` on (`frozen_after`), every scan repeats the one captured at
//!   decision `N` (0 = the start's scan forever), as a stuck driver that keeps publishing.
//! - **drift** (`drift_mps`) is not here: it is the simulator's estimator
//!   ([`qavoid_sitl::estimator::EstimatorConfig::pos_drift_speed_mps`]), so the controller
//!   tracks the drifting estimate as a real one would.
//!
//! Pure and seeded: the same seed and the same true scans give the same faulty scans.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use qavoid_sitl::contract::scan::{read_beam, Beam, BeamReading, Scan};

use crate::config::Fidelity;

/// How often the companion gets a scan during a move (the SITL's OBSTACLE_DISTANCE rate as
/// PX4 streams it, `configs/autopilot/px4.toml`: 10 Hz), seconds.
pub const LIDAR_PERIOD_S: f64 = 0.1;

/// Salt of the draws for scans during moves (apart from the decisions' draws).
const MOVE_SEED_SALT: u64 = 0x4D0F_E5CA_0000_0001;

/// The faults of one evaluation. All off by default.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SensorFaults {
    /// Gaussian range noise on every return, standard deviation, metres.
    pub lidar_noise_std_m: f64,
    /// Probability that a beam is unknown (left out of the scan), per beam and scan.
    pub lidar_dropout_prob: f64,
    /// The scan used at decision `k` is the one captured at decision `k - N`.
    pub stale_decisions: u32,
    /// The scan in use is the newest captured at least this long ago, seconds.
    pub stale_s: f64,
    /// From this decision on, the scan stops updating (`None`: never).
    pub frozen_after: Option<u32>,
    /// The position estimate walks away from the truth at this speed, m/s.
    pub drift_mps: f64,
}

/// The command-line flag of each fault, for errors.
pub mod flag {
    pub const NOISE: &str = "--lidar-noise-m";
    pub const DROPOUT: &str = "--lidar-dropout";
    pub const STALE_DECISIONS: &str = "--stale-decisions";
    pub const STALE_S: &str = "--stale-s";
    pub const FROZEN_AFTER: &str = "--frozen-after";
    pub const DRIFT: &str = "--drift-mps";
}

/// A fault setting out of its range, or one the fidelity cannot model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{flag} {value}: {problem}")]
pub struct FaultError {
    /// The command-line flag.
    pub flag: &'static str,
    pub value: String,
    pub problem: String,
}

/// Largest stale delay in decisions (more than any flight's history is meaningless).
pub const MAX_STALE_DECISIONS: u32 = 1000;
/// Largest stale delay, seconds.
pub const MAX_STALE_S: f64 = 60.0;
/// Largest range noise, metres (the lidar's whole range is 8 m).
pub const MAX_NOISE_M: f64 = 10.0;
/// Largest drift speed, m/s (the estimator's own limit).
pub const MAX_DRIFT_MPS: f64 = 10.0;

impl SensorFaults {
    /// Checks every value's range (naming its flag), and that the fidelity can model it: a
    /// kinematic move takes no time, so a delay in seconds or a drift in m/s means nothing there.
    pub fn validate(&self, fidelity: Fidelity) -> Result<(), FaultError> {
        let range = |flag: &'static str, v: f64, hi: f64, what: &str| {
            if v.is_finite() && (0.0..=hi).contains(&v) {
                Ok(())
            } else {
                Err(FaultError {
                    flag,
                    value: v.to_string(),
                    problem: format!("must be in 0..={hi} ({what})"),
                })
            }
        };
        range(
            flag::NOISE,
            self.lidar_noise_std_m,
            MAX_NOISE_M,
            "metres, the standard deviation of range noise",
        )?;
        range(
            flag::DROPOUT,
            self.lidar_dropout_prob,
            1.0,
            "a probability per beam",
        )?;
        range(flag::STALE_S, self.stale_s, MAX_STALE_S, "seconds")?;
        range(flag::DRIFT, self.drift_mps, MAX_DRIFT_MPS, "m/s")?;
        if self.stale_decisions > MAX_STALE_DECISIONS {
            return Err(FaultError {
                flag: flag::STALE_DECISIONS,
                value: self.stale_decisions.to_string(),
                problem: format!("must be in 0..={MAX_STALE_DECISIONS} (decisions)"),
            });
        }
        if self.stale_decisions > 0 && self.stale_s > 0.0 {
            return Err(FaultError {
                flag: flag::STALE_S,
                value: self.stale_s.to_string(),
                problem: format!(
                    "give one of {} and {}, not both",
                    flag::STALE_DECISIONS,
                    flag::STALE_S
                ),
            });
        }
        if fidelity == Fidelity::Kinematic {
            let needs_time = |flag: &'static str, v: f64| {
                if v > 0.0 {
                    Err(FaultError {
                        flag,
                        value: v.to_string(),
                        problem: "needs physics fidelity (a kinematic move takes no time); \
                                  use --fidelity physics"
                            .into(),
                    })
                } else {
                    Ok(())
                }
            };
            needs_time(flag::STALE_S, self.stale_s)?;
            needs_time(flag::DRIFT, self.drift_mps)?;
        }
        Ok(())
    }

    /// Any fault at all?
    pub fn any(&self) -> bool {
        *self != Self::default()
    }

    /// Does the lidar need captures during moves (a delay in seconds)?
    pub fn needs_move_captures(&self) -> bool {
        self.stale_s > 0.0
    }

    /// A short human-readable summary ("none" when all off).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if self.lidar_noise_std_m > 0.0 {
            parts.push(format!("noise {} m", self.lidar_noise_std_m));
        }
        if self.lidar_dropout_prob > 0.0 {
            parts.push(format!("dropout {}%", 100.0 * self.lidar_dropout_prob));
        }
        if self.stale_decisions > 0 {
            parts.push(format!("stale {} decisions", self.stale_decisions));
        }
        if self.stale_s > 0.0 {
            parts.push(format!("stale {} s", self.stale_s));
        }
        if let Some(n) = self.frozen_after {
            parts.push(format!("frozen after decision {n}"));
        }
        if self.drift_mps > 0.0 {
            parts.push(format!("drift {} m/s", self.drift_mps));
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// One scan as the sensor delivered it.
#[derive(Debug, Clone)]
struct Capture {
    t_s: f64,
    /// The decision it was captured at, or the latest decision before it (a move capture).
    decision: u32,
    at_decision: bool,
    scan: Scan,
}

/// The faulty lidar of one evaluation: feed it the true scans, read what the agent sees.
#[derive(Debug, Clone)]
pub struct LidarFaults {
    cfg: SensorFaults,
    /// Draws for the scans at decisions.
    rng: ChaCha8Rng,
    /// Draws for the scans during moves, apart, so that looking during moves (the shield)
    /// leaves the decisions' noise as it is: shield off and on are compared on the same draws.
    move_rng: ChaCha8Rng,
    /// Oldest first; only what a stale view can still need is kept.
    captures: VecDeque<Capture>,
    /// Decisions captured so far in this start.
    decisions: u32,
    frozen: Option<Scan>,
}

impl LidarFaults {
    pub fn new(cfg: &SensorFaults, seed: u64) -> Self {
        Self {
            cfg: cfg.clone(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            move_rng: ChaCha8Rng::seed_from_u64(seed ^ MOVE_SEED_SALT),
            captures: VecDeque::new(),
            decisions: 0,
            frozen: None,
        }
    }

    /// A new start: forgets every scan; `seed` draws this start's noise and dropouts (so each
    /// start's faults do not depend on the ones before it).
    pub fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.move_rng = ChaCha8Rng::seed_from_u64(seed ^ MOVE_SEED_SALT);
        self.captures.clear();
        self.decisions = 0;
        self.frozen = None;
    }

    /// The true scan at a decision (the start's is decision 0) at `t_s`: returns the scan the
    /// agent decides on.
    pub fn at_decision(&mut self, truth: &Scan, t_s: f64) -> &Scan {
        let k = self.decisions;
        self.decisions += 1;
        self.capture(truth, t_s, k, true);
        self.view(t_s)
    }

    /// Whether the scans during a move must be captured even with the shield off (a view
    /// stale by seconds needs them).
    pub fn needs_move_captures(&self) -> bool {
        self.cfg.needs_move_captures()
    }

    /// A true scan during the move after the latest decision, at `t_s`: returns what the
    /// companion (its shield) sees now.
    pub fn during_move(&mut self, truth: &Scan, t_s: f64) -> &Scan {
        let k = self.decisions.saturating_sub(1);
        if self.cfg.needs_move_captures() || self.cfg.stale_decisions == 0 {
            self.capture(truth, t_s, k, false);
        }
        self.view(t_s)
    }

    /// The noise and dropout of one capture: one [`read_beam`] per beam; a dropped beam is
    /// left out (unknown).
    pub fn corrupt(&mut self, truth: &Scan) -> Scan {
        Self::corrupt_with(&self.cfg, &mut self.rng, truth)
    }

    fn corrupt_with(cfg: &SensorFaults, rng: &mut ChaCha8Rng, truth: &Scan) -> Scan {
        let (p, sigma) = (cfg.lidar_dropout_prob, cfg.lidar_noise_std_m);
        if p <= 0.0 && sigma <= 0.0 {
            return truth.clone();
        }
        let max = truth.max_range_m;
        let beams = truth
            .beams
            .iter()
            .filter_map(|b| {
                let exact = b.range_m.filter(|r| r.is_finite() && *r < max);
                match read_beam(exact, max, p, sigma, rng) {
                    BeamReading::Return(x) => Some(Beam {
                        angle_deg: b.angle_deg,
                        range_m: Some(x),
                    }),
                    BeamReading::Nothing => Some(Beam {
                        angle_deg: b.angle_deg,
                        range_m: None,
                    }),
                    BeamReading::Dropped => None,
                }
            })
            .collect();
        Scan {
            beams,
            max_range_m: max,
        }
    }

    fn capture(&mut self, truth: &Scan, t_s: f64, decision: u32, at_decision: bool) {
        let scan = match (&self.frozen, self.cfg.frozen_after) {
            (Some(f), _) => f.clone(),
            (None, Some(n)) if at_decision && decision >= n => {
                let s = self.corrupt(truth);
                self.frozen = Some(s.clone());
                s
            }
            _ if at_decision => self.corrupt(truth),
            _ => Self::corrupt_with(&self.cfg, &mut self.move_rng, truth),
        };
        self.captures.push_back(Capture {
            t_s,
            decision,
            at_decision,
            scan,
        });
        self.prune(t_s);
    }

    /// Drops captures no view can need any more (always keeps at least one).
    fn prune(&mut self, now_s: f64) {
        if self.cfg.stale_s > 0.0 {
            // Keep the newest capture old enough, and everything after it.
            let cut = now_s - self.cfg.stale_s;
            while self.captures.len() > 1 && self.captures[1].t_s <= cut {
                self.captures.pop_front();
            }
        } else if self.cfg.stale_decisions > 0 {
            let k = self.decisions.saturating_sub(1);
            let oldest = k.saturating_sub(self.cfg.stale_decisions);
            self.captures
                .retain(|c| c.at_decision && c.decision >= oldest);
        } else {
            while self.captures.len() > 1 {
                self.captures.pop_front();
            }
        }
    }

    /// The scan in use at `now_s`.
    fn view(&self, now_s: f64) -> &Scan {
        let oldest = &self.captures.front().expect("capture() ran first").scan;
        if self.cfg.stale_s > 0.0 {
            let cut = now_s - self.cfg.stale_s;
            self.captures
                .iter()
                .rev()
                .find(|c| c.t_s <= cut)
                .map_or(oldest, |c| &c.scan)
        } else if self.cfg.stale_decisions > 0 {
            let k = self.decisions.saturating_sub(1);
            let want = k.saturating_sub(self.cfg.stale_decisions);
            self.captures
                .iter()
                .find(|c| c.at_decision && c.decision == want)
                .map_or(oldest, |c| &c.scan)
        } else {
            &self.captures.back().expect("capture() ran first").scan
        }
    }
}

#[cfg(test)]
mod tests;
