//! The sensor faults: each does what it says, seeded, and bad settings are refused.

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
