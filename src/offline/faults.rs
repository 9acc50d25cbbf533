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
mod tests {
    use super::*;
    use crate::flight::sense::perception::{state_of, PerceptionConfig};

    /// 360 one-degree beams, every one a return at `range_m` (or nothing, for `None`).
    fn scan(range_m: Option<f64>) -> Scan {
        Scan {
            beams: (0..360)
                .map(|i| Beam {
                    angle_deg: qavoid_sitl::contract::geometry::wrap_180(i as f64),
                    range_m,
                })
                .collect(),
            max_range_m: 8.0,
        }
    }

    fn faults(f: SensorFaults) -> LidarFaults {
        LidarFaults::new(&f, 42)
    }

    #[test]
    fn noise_spreads_ranges_with_the_given_sigma() {
        // GIVEN every beam at 4 m and 0.3 m of noise
        let mut l = faults(SensorFaults {
            lidar_noise_std_m: 0.3,
            ..SensorFaults::default()
        });
        let truth = scan(Some(4.0));
        // WHEN 100 scans (36 000 beams) are read
        let (mut n, mut sum, mut sum2) = (0.0, 0.0, 0.0);
        for k in 0..100 {
            let s = l.at_decision(&truth, k as f64);
            assert_eq!(s.beams.len(), 360, "noise drops nothing");
            for b in &s.beams {
                let e = b.range_m.expect("4 m +- 0.3 m stays in range") - 4.0;
                n += 1.0;
                sum += e;
                sum2 += e * e;
            }
        }
        // THEN the error has mean 0 and standard deviation 0.3 (5 standard errors)
        let mean = sum / n;
        let sd = (sum2 / n - mean * mean).sqrt();
        assert!(mean.abs() < 5.0 * 0.3 / n.sqrt(), "mean {mean}");
        assert!((sd - 0.3).abs() < 5.0 * 0.3 / (2.0 * n).sqrt(), "sd {sd}");
        // and a miss stays a miss
        let s = l.at_decision(&scan(None), 100.0);
        assert!(s.beams.iter().all(|b| b.range_m.is_none()));
    }

    #[test]
    fn dropout_leaves_beams_out_as_unknown_at_the_given_rate() {
        // GIVEN 30 % dropout and every beam at 2 m
        let mut l = faults(SensorFaults {
            lidar_dropout_prob: 0.3,
            ..SensorFaults::default()
        });
        let truth = scan(Some(2.0));
        // WHEN 100 scans are read
        let mut kept = 0usize;
        for k in 0..100 {
            let s = l.at_decision(&truth, k as f64);
            // THEN the beams that remain are untouched (no noise asked)
            assert!(s.beams.iter().all(|b| b.range_m == Some(2.0)));
            kept += s.beams.len();
        }
        // and 30 % are left out (unknown, as UINT16_MAX on the MAVLink path), within 5 sigma
        let n = 36_000.0;
        let dropped = 1.0 - kept as f64 / n;
        let sigma = (0.3_f64 * 0.7 / n).sqrt();
        assert!((dropped - 0.3).abs() < 5.0 * sigma, "dropped {dropped}");
        // and perception reads an all-unknown scan exactly as an empty one
        let mut all = faults(SensorFaults {
            lidar_dropout_prob: 1.0,
            ..SensorFaults::default()
        });
        let s = all.at_decision(&truth, 0.0);
        assert!(s.beams.is_empty());
        let cfg = PerceptionConfig::default();
        assert_eq!(state_of(s, &cfg), state_of(&scan(None), &cfg));
    }

    /// Decision `k`'s true scan: every beam at `1 + k` metres.
    fn scan_k(k: u32) -> Scan {
        scan(Some(1.0 + k as f64))
    }

    fn range_of(s: &Scan) -> f64 {
        s.beams[0].range_m.unwrap()
    }

    #[test]
    fn a_frozen_lidar_repeats_the_scan_of_its_decision() {
        // GIVEN a lidar that freezes at decision 2
        let mut l = faults(SensorFaults {
            frozen_after: Some(2),
            ..SensorFaults::default()
        });
        // WHEN decisions 0..6 see scans at 1..7 m, with scans during the moves too
        let mut seen = Vec::new();
        for k in 0..6 {
            seen.push(range_of(l.at_decision(&scan_k(k), k as f64)));
            let mid = range_of(l.during_move(&scan(Some(7.5)), k as f64 + 0.5));
            // THEN during a move before the freeze the scan is live, after it frozen
            assert_eq!(mid, if k < 2 { 7.5 } else { 3.0 }, "move after {k}");
        }
        // and from decision 2 on every scan is decision 2's
        assert_eq!(seen, [1.0, 2.0, 3.0, 3.0, 3.0, 3.0]);
        // frozen at 0: the start's scan forever, also after a new start
        let mut l = faults(SensorFaults {
            frozen_after: Some(0),
            ..SensorFaults::default()
        });
        for k in 0..4 {
            assert_eq!(range_of(l.at_decision(&scan_k(k), 0.0)), 1.0);
        }
        l.reset(1);
        assert_eq!(range_of(l.at_decision(&scan_k(5), 0.0)), 6.0);
    }

    #[test]
    fn a_stale_lidar_hands_out_the_scan_of_n_decisions_ago() {
        // GIVEN a lidar 3 decisions stale
        let mut l = faults(SensorFaults {
            stale_decisions: 3,
            ..SensorFaults::default()
        });
        // WHEN decisions 0..8 are taken, with scans during the moves
        let mut seen = Vec::new();
        for k in 0..8 {
            seen.push(range_of(l.at_decision(&scan_k(k), k as f64)));
            // THEN during a move the shield sees the same stale scan
            let mid = range_of(l.during_move(&scan(Some(7.5)), k as f64 + 0.5));
            assert_eq!(mid, *seen.last().unwrap());
        }
        // THEN decision k uses decision k - 3's scan (the start's before that)
        assert_eq!(seen, [1.0, 1.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn a_delayed_lidar_hands_out_the_newest_scan_at_least_s_seconds_old() {
        // GIVEN a lidar 0.25 s late, scans every 0.1 s (decisions at whole seconds)
        let mut l = faults(SensorFaults {
            stale_s: 0.25,
            ..SensorFaults::default()
        });
        assert_eq!(range_of(l.at_decision(&scan(Some(1.0)), 0.0)), 1.0);
        let mut seen = Vec::new();
        for i in 1..=6 {
            let t = i as f64 * 0.1;
            seen.push(range_of(l.during_move(&scan(Some(1.0 + i as f64)), t)));
        }
        // THEN at t the scan in use is the one of t - 0.3 (the newest not newer than t - 0.25),
        // the first one until then
        assert_eq!(seen, [1.0, 1.0, 1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn the_same_seed_gives_the_same_faulty_scans() {
        let f = SensorFaults {
            lidar_noise_std_m: 0.2,
            lidar_dropout_prob: 0.2,
            ..SensorFaults::default()
        };
        let truth = scan(Some(3.0));
        let run = |seed: u64| {
            let mut l = LidarFaults::new(&f, seed);
            (0..5)
                .map(|k| l.at_decision(&truth, k as f64).clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        // a reset with a seed restarts that seed's sequence
        let mut l = LidarFaults::new(&f, 9);
        let first = l.at_decision(&truth, 0.0).clone();
        l.reset(9);
        assert_eq!(*l.at_decision(&truth, 0.0), first);
    }

    #[test]
    fn out_of_range_values_name_their_flag() {
        let bad = [
            (
                SensorFaults {
                    lidar_noise_std_m: -0.1,
                    ..SensorFaults::default()
                },
                flag::NOISE,
            ),
            (
                SensorFaults {
                    lidar_dropout_prob: f64::NAN,
                    ..SensorFaults::default()
                },
                flag::DROPOUT,
            ),
            (
                SensorFaults {
                    stale_decisions: MAX_STALE_DECISIONS + 1,
                    ..SensorFaults::default()
                },
                flag::STALE_DECISIONS,
            ),
            (
                SensorFaults {
                    stale_s: 1e9,
                    ..SensorFaults::default()
                },
                flag::STALE_S,
            ),
            (
                SensorFaults {
                    drift_mps: f64::INFINITY,
                    ..SensorFaults::default()
                },
                flag::DRIFT,
            ),
            (
                SensorFaults {
                    stale_decisions: 1,
                    stale_s: 1.0,
                    ..SensorFaults::default()
                },
                flag::STALE_S,
            ),
        ];
        for (f, name) in bad {
            let e = f.validate(Fidelity::Physics).unwrap_err();
            assert_eq!(e.flag, name);
            assert!(e.to_string().starts_with(name), "{e}");
        }
        let drift = SensorFaults {
            drift_mps: 0.1,
            ..SensorFaults::default()
        };
        assert!(drift.validate(Fidelity::Physics).is_ok());
        assert_eq!(
            drift.validate(Fidelity::Kinematic).unwrap_err().flag,
            flag::DRIFT
        );
        assert!(SensorFaults::default()
            .validate(Fidelity::Kinematic)
            .is_ok());
    }
}
