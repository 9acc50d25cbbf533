//! Seeds in parallel and what every training run writes per seed, for every trainer (the
//! paper's run directories, `crate::offline::train::paper`; the long flights', `crate::offline::train::design`):
//! [`for_each_seed`], `dir/seed-N` ([`seed_dir`]), `training.csv` ([`training_csv`]) and the
//! spread over seeds ([`Stats`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::offline::record::EpisodeLog;

/// Runs `f` for every seed on `threads` threads (the seeds' own order in the result); after the
/// first failure no further seed starts, and the failure of the earliest seed is returned.
/// Each seed's work depends on its seed only, so the thread count never changes a result.
pub fn for_each_seed<T: Send, E: Send>(
    seeds: &[u64],
    threads: usize,
    f: impl Fn(u64) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<T, E>)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, seeds.len().max(1)) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&seed) = seeds.get(k) else { break };
                let r = f(seed);
                let failed = r.is_err();
                results
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push((k, r));
                if failed {
                    next.store(seeds.len(), Ordering::Relaxed);
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|(k, _)| *k);
    results.into_iter().map(|(_, r)| r).collect()
}

/// `training.csv`: episode,reward,steps,epsilon,collided,contact.
pub fn training_csv(log: &[EpisodeLog]) -> String {
    let mut s = String::from("episode,reward,steps,epsilon,collided,contact\n");
    for e in log {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            e.episode, e.reward, e.steps, e.epsilon, e.collided as u8, e.contact as u8
        ));
    }
    s
}

/// Mean, standard deviation (sample, n - 1), min and max.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(xs: &[f64]) -> Stats {
        let n = xs.len().max(1) as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = if xs.len() > 1 {
            xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Stats {
            mean,
            std: var.sqrt(),
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// `dir/seed-N`.
pub fn seed_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed-{seed}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_known_sample() {
        let s = Stats::of(&[0.9, 1.0, 0.95]);
        assert!((s.mean - 0.95).abs() < 1e-12);
        assert!((s.std - 0.05).abs() < 1e-12);
        assert_eq!((s.min, s.max), (0.9, 1.0));
        assert_eq!(Stats::of(&[0.5]).std, 0.0);
    }

    #[test]
    fn csv_has_the_issue_columns() {
        let e = EpisodeLog {
            episode: 3,
            reward: -1.5,
            steps: 10,
            epsilon: 0.5,
            collided: true,
            contact: false,
        };
        assert_eq!(
            training_csv(&[e]),
            "episode,reward,steps,epsilon,collided,contact\n3,-1.5,10,0.5,1,0\n"
        );
    }

    #[test]
    fn seeds_come_back_in_their_order_and_the_earliest_failure_wins() {
        let seeds: Vec<u64> = (1..=9).collect();
        let r: Result<Vec<u64>, u64> = for_each_seed(&seeds, 3, |s| Ok(s * 10));
        assert_eq!(r.unwrap(), seeds.iter().map(|s| s * 10).collect::<Vec<_>>());
        let r: Result<Vec<u64>, u64> =
            for_each_seed(&seeds, 1, |s| if s >= 4 { Err(s) } else { Ok(s) });
        assert_eq!(r.unwrap_err(), 4);
    }
}
