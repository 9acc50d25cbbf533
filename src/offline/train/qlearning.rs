//! Tabular Q-learning (Section II) over any table ([`DesignTable`]: the paper's 144 x 3 is its
//! default design): ε-greedy selection (eq. 2) with seeded random tie-breaking, the ε schedule
//! (eq. 3), the update (eq. 1) with terminal vs time-limit handling, and the Section V option
//! `forbid_collided_actions`. The one learner of every trainer; the random stream is an
//! argument (the episode loop, [`crate::offline::train::episode`], owns it and shares it with the
//! environment's own draws, so one seed fixes everything).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::TrainingConfig;
use crate::flight::policy::table::DesignTable;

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

/// The `k`-th (0-based, uniform) column of `row` among those `ok` accepts.
fn pick(cols: usize, ok: impl Fn(usize) -> bool, rng: &mut ChaCha8Rng) -> usize {
    let n = (0..cols).filter(|&i| ok(i)).count();
    debug_assert!(n > 0);
    let mut k = rng.random_range(0..n.max(1));
    for a in 0..cols {
        if ok(a) {
            if k == 0 {
                return a;
            }
            k -= 1;
        }
    }
    0
}

/// Eq. 2, THE ε-greedy of every trainer: with probability `epsilon` a random column that
/// `allowed` accepts, otherwise a greedy one among them; ties among the best are broken at
/// random (seeded), as SPEC asks for training.
pub fn epsilon_greedy(
    row: &[f64],
    epsilon: f64,
    allowed: impl Fn(usize) -> bool,
    rng: &mut ChaCha8Rng,
) -> usize {
    let cols = row.len();
    if rng.random::<f64>() < epsilon {
        return pick(cols, &allowed, rng);
    }
    let best = (0..cols)
        .filter(|&i| allowed(i))
        .map(|i| row[i])
        .fold(f64::NEG_INFINITY, f64::max);
    pick(cols, |i| allowed(i) && row[i] == best, rng)
}

/// Each row's and column's left-right mirror image in one design (`training.mirror`), read
/// once from [`crate::flight::policy::spec::Design::mirror_row`] and `mirror_column`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mirror {
    rows: Vec<u32>,
    cols: Vec<usize>,
}

impl Mirror {
    /// The mirror of `design`; `None` when a column has no mirror image (config validation
    /// refuses `training.mirror` then: [`crate::flight::policy::spec::Design::mirror_check`]).
    pub fn of(design: &crate::flight::policy::spec::Design) -> Option<Self> {
        let cols = (0..design.columns())
            .map(|i| design.mirror_column(i))
            .collect::<Option<Vec<_>>>()?;
        let rows = (0..design.rows())
            .map(|r| design.mirror_row(r) as u32)
            .collect();
        Some(Self { rows, cols })
    }

    /// The mirror image of row `r` (itself when out of range).
    pub fn row(&self, r: usize) -> usize {
        self.rows.get(r).map_or(r, |m| *m as usize)
    }

    /// The mirror image of the transition `(s, a) -> s_next`; `None` when it is the
    /// transition itself (a symmetric scene flown straight: learned once, not twice).
    pub fn of_transition(
        &self,
        s: usize,
        a: usize,
        s_next: usize,
    ) -> Option<(usize, usize, usize)> {
        let m = (
            *self.rows.get(s)? as usize,
            *self.cols.get(a)?,
            *self.rows.get(s_next)? as usize,
        );
        (m != (s, a, s_next)).then_some(m)
    }
}

/// The learner: ε, the training config and the Section V memory. The table it learns is the
/// episode source's (the policy being trained flies it), handed in at each call.
#[derive(Debug, Clone)]
pub struct QLearner {
    epsilon: f64,
    cfg: TrainingConfig,
    cols: usize,
    /// `forbidden[s * cols + a]`: `a` led to a collision from `s` (kept even when the option is
    /// off, so reports can count it).
    forbidden: Vec<bool>,
    /// With `training.mirror`: every update and collision is learned again mirrored.
    mirror: Option<Mirror>,
}

impl QLearner {
    /// A learner for tables of `rows` x `cols`, starting at ε0.
    pub fn new(cfg: &TrainingConfig, rows: usize, cols: usize) -> Self {
        Self {
            epsilon: cfg.epsilon0,
            cfg: cfg.clone(),
            cols,
            forbidden: vec![false; rows * cols],
            mirror: None,
        }
    }

    /// A learner for `table`'s shape (and, with `training.mirror`, its design's mirror).
    pub fn for_table(cfg: &TrainingConfig, table: &DesignTable) -> Self {
        let mut l = Self::new(cfg, table.states(), table.actions());
        if cfg.mirror {
            l.mirror = Mirror::of(table.design());
            if l.mirror.is_none() {
                tracing::warn!(
                    "training.mirror: a column of the design has no mirror image; learning \
                     from the flown transitions only"
                );
            }
        }
        l
    }

    /// ε for the current episode.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// Whether exploration may pick column `a` in row `s`: always, or (with
    /// `forbid_collided_actions`) if it never crashed from `s` unless every column there has.
    fn allowed(&self, s: usize) -> impl Fn(usize) -> bool + '_ {
        let f = &self.forbidden[s * self.cols..(s + 1) * self.cols];
        let restrict = self.cfg.forbid_collided_actions && !f.iter().all(|x| *x);
        move |a| !restrict || !f[a]
    }

    /// Eq. 2: with probability ε a random (allowed) column, otherwise a greedy one; ties among
    /// the best are broken at random (seeded), as SPEC asks for training.
    pub fn select(&self, table: &DesignTable, s: usize, rng: &mut ChaCha8Rng) -> usize {
        epsilon_greedy(table.row(s), self.epsilon, self.allowed(s), rng)
    }

    /// Eq. 1 for one transition of `table` (and its mirror image, with `training.mirror`);
    /// counts the visit.
    pub fn update(
        &self,
        table: &mut DesignTable,
        s: usize,
        a: usize,
        r: f64,
        s_next: usize,
        terminal: bool,
    ) {
        self.update_one(table, s, a, r, s_next, terminal);
        if let Some((ms, ma, mn)) = self
            .mirror
            .as_ref()
            .and_then(|m| m.of_transition(s, a, s_next))
        {
            self.update_one(table, ms, ma, r, mn, terminal);
        }
    }

    fn update_one(
        &self,
        table: &mut DesignTable,
        s: usize,
        a: usize,
        r: f64,
        s_next: usize,
        terminal: bool,
    ) {
        let max_next = table.max_q(s_next);
        let q = updated_q(
            table.q(s, a),
            r,
            max_next,
            terminal,
            self.cfg.alpha,
            self.cfg.gamma,
        );
        table.set(s, a, q);
        table.visit(s, a);
    }

    /// Marks `a` as having crashed from `s` (Section V).
    pub fn record_collision(&mut self, s: usize, a: usize) {
        self.forbidden[s * self.cols + a] = true;
        if let Some((ms, ma, _)) = self.mirror.as_ref().and_then(|m| m.of_transition(s, a, s)) {
            self.forbidden[ms * self.cols + ma] = true;
        }
    }

    /// Number of (state, action) pairs that crashed at least once.
    pub fn collided_pairs(&self) -> usize {
        self.forbidden.iter().filter(|x| **x).count()
    }

    /// Eq. 3, after each episode.
    pub fn end_episode(&mut self) {
        self.epsilon = next_epsilon(self.epsilon, &self.cfg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn table() -> DesignTable {
        crate::offline::fixtures::design_table(
            crate::offline::train::long_flight::LongFlightConfig::paper("w.toml"),
        )
    }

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
        let mut t = table();
        let l = QLearner::for_table(&cfg, &t);
        t.set(9, 2, 4.0);
        l.update(&mut t, 5, 1, 0.2, 9, false);
        // 0.5 * (0.2 + 0.95 * 4) = 2.0
        assert!((t.q(5, 1) - 2.0).abs() < 1e-12);
        assert_eq!(t.visits(5), &[0, 1, 0]);
        l.update(&mut t, 5, 0, -100.0, 9, true);
        assert_eq!(t.q(5, 0), -50.0);
    }

    #[test]
    fn a_mirror_learner_learns_the_mirror_image_once_and_its_collisions_too() {
        // GIVEN the paper design (its left and right digits and turns swap) and a mirror learner
        use crate::flight::sense::perception::State;
        let cfg = TrainingConfig {
            mirror: true,
            ..TrainingConfig::default()
        };
        let mut t = table();
        let mut l = QLearner::for_table(&cfg, &t);
        let s = State {
            x1: 0,
            x2: 2,
            x3: 3,
            x4: 1,
        };
        let m = State {
            x1: 2,
            x2: 0,
            x3: 1,
            x4: 3,
        };
        let (s, m) = (s.index(), m.index());
        // WHEN the left turn (column 1) is learned from s
        l.update(&mut t, s, 1, 0.2, s, false);
        // THEN the right turn (column 2) is learned from the mirror row, bootstrapping there
        assert!((t.q(s, 1) - 0.1).abs() < 1e-12);
        assert!((t.q(m, 2) - 0.1).abs() < 1e-12);
        assert_eq!((t.visits(s), t.visits(m)), (&[0, 1, 0][..], &[0, 0, 1][..]));
        // a symmetric row flown straight to itself is learned once, not twice
        let sym = State {
            x1: 1,
            x2: 1,
            x3: 2,
            x4: 2,
        }
        .index();
        l.update(&mut t, sym, 0, 0.2, sym, false);
        assert_eq!(t.visits(sym), &[1, 0, 0]);
        // and a crash is forbidden in the mirror image as well
        l.record_collision(s, 1);
        assert_eq!(l.collided_pairs(), 2);
        assert!(l.forbidden[m * 3 + 2]);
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
        let mut t = table();
        let l = QLearner::for_table(&cfg, &t);
        let picks = |t: &DesignTable, seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..60)
                .map(|_| l.select(t, 0, &mut rng))
                .collect::<Vec<_>>()
        };
        let a = picks(&t, 3);
        assert_eq!(a, picks(&t, 3), "same seed, same choices");
        for col in 0..3 {
            assert!(a.contains(&col), "ties reach every action");
        }
        // a strict best is always taken with ε = 0
        t.set(0, 2, 0.1);
        assert!(picks(&t, 3).iter().all(|&c| c == 2));
    }

    #[test]
    fn forbidden_actions_are_not_explored_unless_all_are() {
        let cfg = TrainingConfig {
            forbid_collided_actions: true,
            ..TrainingConfig::default()
        };
        let t = table();
        let mut l = QLearner::for_table(&cfg, &t);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        l.record_collision(7, 0);
        l.record_collision(7, 1);
        assert!((0..100).all(|_| l.select(&t, 7, &mut rng) == 2));
        l.record_collision(7, 2);
        let picks: Vec<_> = (0..100).map(|_| l.select(&t, 7, &mut rng)).collect();
        assert!((0..3).all(|a| picks.contains(&a)));
        assert_eq!(l.collided_pairs(), 3);
    }
}
