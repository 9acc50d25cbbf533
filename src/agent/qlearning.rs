//! Tabular Q-learning (Section II): ε-greedy selection (eq. 2) with seeded random tie-breaking,
//! the ε schedule (eq. 3), the update (eq. 1) with terminal vs time-limit handling, and the
//! Section V option `forbid_collided_actions`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::agent::actions::Action;
use crate::agent::qtable::QTable;
use crate::config::TrainingConfig;
use crate::perception::State;

/// Eq. 3: ε for the next episode.
pub fn next_epsilon(epsilon: f64, cfg: &TrainingConfig) -> f64 {
    if epsilon > cfg.epsilon_min {
        epsilon * (1.0 - cfg.epsilon_decay)
    } else {
        cfg.epsilon_min
    }
}

/// Eq. 1: the new value of `Q(s, a)` given its old value `q`, the reward `r` and
/// `max_a' Q(s', a')`. A terminal transition (collision) does not bootstrap; a time limit does.
pub fn updated_q(q: f64, r: f64, max_next: f64, terminal: bool, alpha: f64, gamma: f64) -> f64 {
    let target = if terminal { r } else { r + gamma * max_next };
    (1.0 - alpha) * q + alpha * target
}

/// The learning agent: its table, ε, its own seeded random stream, and the Section V memory.
pub struct QLearner {
    pub table: QTable,
    epsilon: f64,
    rng: ChaCha8Rng,
    cfg: TrainingConfig,
    /// `forbidden[s][a]`: `a` led to a collision from `s` (kept even when the option is off, so
    /// reports can count it).
    forbidden: Vec<[bool; 3]>,
}

impl QLearner {
    /// A learner starting from `table` with ε0, seeded.
    pub fn new(table: QTable, cfg: &TrainingConfig, seed: u64) -> Self {
        Self {
            table,
            epsilon: cfg.epsilon0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            cfg: cfg.clone(),
            forbidden: vec![[false; 3]; State::COUNT],
        }
    }

    /// ε for the current episode.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// The actions exploration may pick in `s`: all, or (with `forbid_collided_actions`) those
    /// that never crashed from `s` unless every action there has.
    fn allowed(&self, s: State) -> [bool; 3] {
        let f = self.forbidden[s.index()];
        if self.cfg.forbid_collided_actions && !f.iter().all(|x| *x) {
            [!f[0], !f[1], !f[2]]
        } else {
            [true; 3]
        }
    }

    fn pick<F: Fn(usize) -> bool>(&mut self, ok: F) -> Action {
        let n = (0..3).filter(|&i| ok(i)).count();
        debug_assert!(n > 0);
        let mut k = self.rng.random_range(0..n.max(1));
        for a in Action::ALL {
            if ok(a.index()) {
                if k == 0 {
                    return a;
                }
                k -= 1;
            }
        }
        Action::Forward
    }

    /// Eq. 2: with probability ε a random (allowed) action, otherwise a greedy one; ties among
    /// the best are broken at random (seeded), as SPEC asks for training.
    pub fn select(&mut self, s: State) -> Action {
        let allowed = self.allowed(s);
        if self.rng.random::<f64>() < self.epsilon {
            return self.pick(|i| allowed[i]);
        }
        let row = *self.table.row(s);
        let best = (0..3)
            .filter(|&i| allowed[i])
            .map(|i| row[i])
            .fold(f64::NEG_INFINITY, f64::max);
        self.pick(|i| allowed[i] && row[i] == best)
    }

    /// Eq. 1 for one transition; counts the visit; remembers a collision for Section V.
    pub fn update(&mut self, s: State, a: Action, r: f64, s_next: State, terminal: bool) {
        let max_next = self.table.max_q(s_next);
        let q = updated_q(
            self.table.q(s, a),
            r,
            max_next,
            terminal,
            self.cfg.alpha,
            self.cfg.gamma,
        );
        self.table.set(s, a, q);
        self.table.visit(s, a);
    }

    /// Marks `a` as having crashed from `s` (Section V).
    pub fn record_collision(&mut self, s: State, a: Action) {
        self.forbidden[s.index()][a.index()] = true;
    }

    /// Number of (state, action) pairs that crashed at least once.
    pub fn collided_pairs(&self) -> usize {
        self.forbidden.iter().flatten().filter(|x| **x).count()
    }

    /// Eq. 3, after each episode.
    pub fn end_episode(&mut self) {
        self.epsilon = next_epsilon(self.epsilon, &self.cfg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::qtable::tests::meta;

    #[test]
    fn update_matches_a_hand_computed_example() {
        // GIVEN Q(s,a) = 2, r = 0.4, max Q(s') = 10, α = 0.5, γ = 0.95
        // THEN (1-0.5)*2 + 0.5*(0.4 + 0.95*10) = 1 + 0.5*9.9 = 5.95
        assert!((updated_q(2.0, 0.4, 10.0, false, 0.5, 0.95) - 5.95).abs() < 1e-12);
        // and a terminal transition ignores s': 1 + 0.5*(-100) = -49
        assert!((updated_q(2.0, -100.0, 10.0, true, 0.5, 0.95) + 49.0).abs() < 1e-12);
    }

    #[test]
    fn learner_update_reads_the_next_state_row() {
        let cfg = TrainingConfig::default();
        let mut l = QLearner::new(QTable::new(meta()), &cfg, 1);
        let (s, s2) = (State::from_index(5).unwrap(), State::from_index(9).unwrap());
        l.table.set(s2, Action::Right, 4.0);
        l.update(s, Action::Left, 0.2, s2, false);
        // 0.5 * (0.2 + 0.95 * 4) = 2.0
        assert!((l.table.q(s, Action::Left) - 2.0).abs() < 1e-12);
        assert_eq!(l.table.visits(s), &[0, 1, 0]);
        l.update(s, Action::Forward, -100.0, s2, true);
        assert_eq!(l.table.q(s, Action::Forward), -50.0);
    }

    #[test]
    fn epsilon_schedule_follows_eq3() {
        let cfg = TrainingConfig::default();
        let mut e = cfg.epsilon0;
        let mut seq = vec![];
        for _ in 0..600 {
            seq.push(e);
            e = next_epsilon(e, &cfg);
        }
        assert_eq!(seq[0], 1.0);
        assert!((seq[1] - 0.98).abs() < 1e-15);
        assert!((seq[2] - 0.98 * 0.98).abs() < 1e-15);
        // 0.98^n first drops to <= 0.01 at n = 228; the literal rule then goes once below ε_min
        let n = seq.iter().position(|&x| x <= 0.01).unwrap();
        assert_eq!(n, 228);
        assert!(seq[n] < 0.01);
        assert_eq!(seq[n + 1], 0.01);
        assert!(seq[n + 1..].iter().all(|&x| x == 0.01));
    }

    #[test]
    fn greedy_selection_breaks_ties_at_random_but_seeded() {
        let cfg = TrainingConfig {
            epsilon0: 0.0,
            epsilon_min: 0.0,
            ..TrainingConfig::default()
        };
        let s = State::from_index(0).unwrap();
        let picks = |seed| {
            let mut l = QLearner::new(QTable::new(meta()), &cfg, seed);
            (0..60).map(|_| l.select(s)).collect::<Vec<_>>()
        };
        let a = picks(3);
        assert_eq!(a, picks(3), "same seed, same choices");
        for act in Action::ALL {
            assert!(a.contains(&act), "ties reach every action");
        }
        // a strict best is always taken with ε = 0
        let mut l = QLearner::new(QTable::new(meta()), &cfg, 3);
        l.table.set(s, Action::Right, 0.1);
        assert!((0..50).all(|_| l.select(s) == Action::Right));
    }

    #[test]
    fn forbidden_actions_are_not_explored_unless_all_are() {
        let cfg = TrainingConfig {
            forbid_collided_actions: true,
            ..TrainingConfig::default()
        };
        let s = State::from_index(7).unwrap();
        let mut l = QLearner::new(QTable::new(meta()), &cfg, 9);
        l.record_collision(s, Action::Forward);
        l.record_collision(s, Action::Left);
        assert!((0..100).all(|_| l.select(s) == Action::Right));
        l.record_collision(s, Action::Right);
        let picks: Vec<_> = (0..100).map(|_| l.select(s)).collect();
        assert!(Action::ALL.iter().all(|a| picks.contains(a)));
        assert_eq!(l.collided_pairs(), 3);
    }
}
