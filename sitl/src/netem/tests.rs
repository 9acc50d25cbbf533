//! Unit tests of `netem`.

use std::time::Duration;

use tokio::time::Instant;

use super::proxy::{DelayLine, Shared};
use super::*;

fn fates(imp: Impairment, seed: u64, n: usize) -> Vec<Fate> {
    let mut m = LinkModel::new(imp, seed);
    (0..n).map(|_| m.decide()).collect()
}

#[test]
fn the_same_seed_gives_the_same_decisions() {
    // GIVEN a model with every impairment on
    let imp = Impairment {
        loss: 0.2,
        delay_ms: 50.0,
        jitter_ms: 30.0,
        jitter_dist: JitterDist::Normal,
        duplicate: 0.1,
        reorder: 0.1,
        reorder_hold_ms: 40.0,
        in_order: true,
    };
    // WHEN run twice with one seed, once with another
    // THEN the first two agree and the third differs
    assert_eq!(fates(imp, 7, 500), fates(imp, 7, 500));
    assert_ne!(fates(imp, 7, 500), fates(imp, 8, 500));
}

#[test]
fn loss_rate_is_within_statistical_bounds() {
    // GIVEN 30% loss WHEN 100 000 datagrams are decided
    let imp = Impairment {
        loss: 0.3,
        ..Impairment::default()
    };
    let lost = fates(imp, 1, 100_000)
        .iter()
        .filter(|f| **f == Fate::Lost)
        .count();
    // THEN 30% ± 5 sigma (sigma = sqrt(n p (1-p)) ≈ 145)
    assert!((29_275..=30_725).contains(&lost), "lost {lost}");
}

#[test]
fn delays_stay_in_the_uniform_band_and_never_go_negative() {
    // GIVEN 10 ms ± 30 ms uniform (so some draws would be negative)
    let imp = Impairment {
        delay_ms: 10.0,
        jitter_ms: 30.0,
        ..Impairment::default()
    };
    let delays: Vec<f64> = fates(imp, 3, 10_000)
        .iter()
        .flat_map(|f| match f {
            Fate::Send(c) => c.iter().map(|c| c.delay.as_secs_f64() * 1e3).collect(),
            Fate::Lost => vec![],
        })
        .collect();
    // THEN all are within 0..=40 ms, about 1/3 clamp to zero, and the top is reached
    assert!(delays.iter().all(|d| (0.0..=40.0 + 1e-9).contains(d)));
    let zeros = delays.iter().filter(|d| **d == 0.0).count();
    assert!((3_000..=3_700).contains(&zeros), "zeros {zeros}");
    assert!(delays.iter().any(|d| *d > 39.0));
}

#[test]
fn normal_jitter_has_the_configured_spread() {
    // GIVEN 100 ms base, sigma 10 ms
    let imp = Impairment {
        delay_ms: 100.0,
        jitter_ms: 10.0,
        jitter_dist: JitterDist::Normal,
        ..Impairment::default()
    };
    let d: Vec<f64> = fates(imp, 4, 20_000)
        .iter()
        .filter_map(|f| match f {
            Fate::Send(c) => Some(c[0].delay.as_secs_f64() * 1e3),
            Fate::Lost => None,
        })
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
    // THEN mean ≈ 100 and sd ≈ 10 (within a few percent for 20 000 draws)
    assert!((mean - 100.0).abs() < 0.5, "mean {mean}");
    assert!((sd - 10.0).abs() < 0.5, "sd {sd}");
}

#[test]
fn duplication_and_reordering_rates() {
    // GIVEN 10% duplication and 5% reordering
    let imp = Impairment {
        duplicate: 0.1,
        reorder: 0.05,
        ..Impairment::default()
    };
    let f = fates(imp, 5, 20_000);
    let dups = f
        .iter()
        .filter(|f| matches!(f, Fate::Send(c) if c.len() == 2))
        .count();
    let reordered = f
        .iter()
        .filter(|f| matches!(f, Fate::Send(c) if c[0].reordered))
        .count();
    // THEN about 2000 and 1000 (± 5 sigma)
    assert!((1_790..=2_210).contains(&dups), "dups {dups}");
    assert!((846..=1_154).contains(&reordered), "reordered {reordered}");
}

/// Sequence numbers in the order a delay line releases them, all admitted at one instant.
fn release_order(imp: Impairment, n: u64) -> Vec<u64> {
    let shared = Shared::default();
    let mut line = DelayLine::new(Direction::AToB, imp, 9, 10_000);
    let t0 = Instant::now();
    for i in 0..n {
        // One datagram per millisecond of arrival time.
        line.admit(&i.to_le_bytes(), t0 + Duration::from_millis(i), &shared);
    }
    line.pop_due(t0 + Duration::from_secs(60))
        .iter()
        .map(|b| u64::from_le_bytes(b[..8].try_into().unwrap()))
        .collect()
}

#[test]
fn jitter_keeps_order_unless_told_otherwise() {
    // GIVEN 50 ± 50 ms jitter on datagrams 1 ms apart
    let imp = Impairment {
        delay_ms: 50.0,
        jitter_ms: 50.0,
        ..Impairment::default()
    };
    // WHEN released in order (the default) THEN they leave as they came
    let kept = release_order(imp, 200);
    assert_eq!(kept, (0..200).collect::<Vec<_>>());
    // WHEN delays are independent THEN jitter reorders them, and none is lost
    let free = release_order(
        Impairment {
            in_order: false,
            ..imp
        },
        200,
    );
    assert_ne!(free, kept);
    let mut sorted = free.clone();
    sorted.sort();
    assert_eq!(sorted, kept);
}

#[test]
fn out_of_range_values_are_rejected_with_the_field() {
    // GIVEN loss 1.5, NaN jitter, queue 0 THEN each names its field
    let mut imp = Impairment {
        loss: 1.5,
        ..Impairment::default()
    };
    let e = imp.validate("a_to_b").unwrap_err().to_string();
    assert!(e.contains("a_to_b.loss") && e.contains("0..=1"), "{e}");
    imp.loss = 0.0;
    imp.jitter_ms = f64::NAN;
    let e = imp.validate("b_to_a").unwrap_err().to_string();
    assert!(e.contains("b_to_a.jitter_ms"), "{e}");
    let mut cfg = ProxyConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        "127.0.0.1:9".parse().unwrap(),
    );
    cfg.queue_cap = 0;
    assert!(cfg
        .validate()
        .unwrap_err()
        .to_string()
        .contains("queue_cap"));
}
