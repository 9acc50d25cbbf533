//! The one training loop: episodes of ε-greedy Q-learning ([`QLearner`]) in any source of
//! episodes ([`Episodes`]: reset -> first row; step(column) -> [`Transition`]). The paper's
//! protocol and the long flights over generated worlds (with or without goals) are one
//! implementation (`crate::offline::train::design::DecisionEpisodes`: a decision when the last move's
//! pose is reached); another kind of episode (e.g. decisions at a fixed rate while the vehicle
//! moves) is another implementation of the trait, trained by this same loop.
//!
//! Pure: no clock, no simulator. The random stream is the caller's, shared by the explorer and
//! the source's own draws (worlds, goals) in a fixed order, so one seed fixes the table.

use std::sync::atomic::{AtomicBool, Ordering};

use rand_chacha::ChaCha8Rng;

use crate::flight::policy::table::DesignTable;
use crate::offline::record::EpisodeLog;
use crate::offline::train::qlearning::QLearner;

/// What one step of an episode did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The column flown (`None`: no column of the table was flown, e.g. the shield's turn in
    /// place; nothing is learned from the step).
    pub flown: Option<usize>,
    pub reward: f64,
    /// The row eq. 1 bootstraps from.
    pub next_row: usize,
    /// No bootstrap: a collision or contact, or a goal reached.
    pub terminal: bool,
    /// Eq. 12 fired (the paper's collision).
    pub collision: bool,
    /// Physical contact (ground truth).
    pub contact: bool,
    /// The episode ends after this step (a crash, the step limit, no next goal).
    pub over: bool,
    /// The row the next decision starts from (`next_row` unless the source changed what the
    /// row holds, e.g. a new goal after an arrival).
    pub continue_row: usize,
}

/// A source of training episodes flying the table being learned.
pub trait Episodes {
    type Error;
    /// The table the episodes fly (and the learner updates).
    fn table(&self) -> &DesignTable;
    fn table_mut(&mut self) -> &mut DesignTable;
    /// Starts episode `episode`; returns its first row. `rng` is the training stream.
    fn reset(&mut self, episode: u32, rng: &mut ChaCha8Rng) -> Result<usize, Self::Error>;
    /// Flies column `col` (the explorer's pick) from `row`.
    fn step(
        &mut self,
        row: usize,
        col: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Transition, Self::Error>;
}

/// What [`run`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    pub log: Vec<EpisodeLog>,
    /// Decisions taken.
    pub agent_steps: u64,
    /// Stopped early by `stop`.
    pub interrupted: bool,
}

/// Trains `episodes` episodes of `source` with `learner`, stopping early (before an episode)
/// when `stop` is set; `on_episode` sees every finished episode.
pub fn run<E: Episodes>(
    source: &mut E,
    learner: &mut QLearner,
    rng: &mut ChaCha8Rng,
    episodes: u32,
    stop: Option<&AtomicBool>,
    on_episode: &mut dyn FnMut(&EpisodeLog),
) -> Result<Trained, E::Error> {
    let mut log = Vec::with_capacity((episodes as usize).min(1 << 16));
    let mut agent_steps = 0u64;
    let mut interrupted = false;
    for ep in 0..episodes {
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            break;
        }
        let mut s = source.reset(ep, rng)?;
        let mut e = EpisodeLog {
            episode: ep,
            reward: 0.0,
            steps: 0,
            epsilon: learner.epsilon(),
            collided: false,
            contact: false,
        };
        loop {
            let a = learner.select(source.table(), s, rng);
            let t = source.step(s, a, rng)?;
            tracing::debug!(
                episode = ep,
                row = s,
                col = a,
                reward = t.reward,
                next = t.next_row,
                collision = t.collision,
                contact = t.contact,
                "decision"
            );
            if let Some(f) = t.flown {
                learner.update(source.table_mut(), s, f, t.reward, t.next_row, t.terminal);
                if t.collision || t.contact {
                    learner.record_collision(s, f);
                }
            }
            e.reward += t.reward;
            e.steps += 1;
            e.collided |= t.collision;
            e.contact |= t.contact;
            if t.over {
                break;
            }
            s = t.continue_row;
        }
        agent_steps += e.steps as u64;
        learner.end_episode();
        on_episode(&e);
        log.push(e);
    }
    Ok(Trained {
        log,
        agent_steps,
        interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainingConfig;
    use rand::SeedableRng;

    /// A corridor of 6 cells: column 0 walks on (+1), column 1 steps back, column 2 crashes;
    /// the far end is the step limit. Row = cell (of the paper design's 144, enough here).
    struct Corridor {
        table: DesignTable,
        at: usize,
        steps: u32,
    }

    impl Episodes for Corridor {
        type Error = std::convert::Infallible;
        fn table(&self) -> &DesignTable {
            &self.table
        }
        fn table_mut(&mut self) -> &mut DesignTable {
            &mut self.table
        }
        fn reset(&mut self, _ep: u32, _rng: &mut ChaCha8Rng) -> Result<usize, Self::Error> {
            self.at = 0;
            self.steps = 0;
            Ok(0)
        }
        fn step(
            &mut self,
            _row: usize,
            col: usize,
            _: &mut ChaCha8Rng,
        ) -> Result<Transition, Self::Error> {
            self.steps += 1;
            let crash = col == 2;
            self.at = match col {
                0 => (self.at + 1).min(5),
                1 => self.at.saturating_sub(1),
                _ => self.at,
            };
            Ok(Transition {
                flown: Some(col),
                reward: if crash {
                    -100.0
                } else if col == 0 {
                    0.2
                } else {
                    -0.1
                },
                next_row: self.at,
                terminal: crash,
                collision: crash,
                contact: false,
                over: crash || self.steps >= 10,
                continue_row: self.at,
            })
        }
    }

    #[test]
    fn the_loop_learns_to_walk_on_and_is_seeded() {
        let cfg = TrainingConfig::default();
        let train = |seed| {
            let mut c = Corridor {
                table: crate::offline::fixtures::design_table(
                    crate::offline::train::long_flight::LongFlightConfig::paper("w.toml"),
                ),
                at: 0,
                steps: 0,
            };
            let mut l = QLearner::for_table(&cfg, &c.table);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let r = run(&mut c, &mut l, &mut rng, 300, None, &mut |_| {}).unwrap();
            (c.table, r, l.collided_pairs())
        };
        let (t, r, pairs) = train(4);
        assert_eq!(r.log.len(), 300);
        assert!(
            r.log.iter().any(|e| e.collided),
            "exploration crashes early on"
        );
        assert!(pairs > 0);
        // THEN walking on is greedy in every cell reached, and a crash is never preferred
        for cell in 0..5 {
            assert_eq!(t.ranked(cell)[0], 0, "cell {cell}: {:?}", t.row(cell));
        }
        assert_eq!(train(4).0, t, "same seed, same table");
        assert_ne!(train(5).0, t);
        // AND a stop flag set before the start trains nothing
        let stop = AtomicBool::new(true);
        let mut c = Corridor {
            table: t.clone(),
            at: 0,
            steps: 0,
        };
        let mut l = QLearner::for_table(&cfg, &c.table);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = run(&mut c, &mut l, &mut rng, 10, Some(&stop), &mut |_| {}).unwrap();
        assert!(r.interrupted && r.log.is_empty());
    }
}
