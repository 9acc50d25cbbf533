//! One direction's decisions, pure and seeded: the same seed and the same sequence of
//! datagrams give the same fates (lost, or sent once or twice, each after its delay).

use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::config::{Impairment, JitterDist};

/// One copy of a datagram to send, `delay` after it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivery {
    pub delay: Duration,
    /// Held back so later datagrams overtake it.
    pub reordered: bool,
}

/// What happens to one datagram.
#[derive(Debug, Clone, PartialEq)]
pub enum Fate {
    Lost,
    /// One copy, or two when duplicated.
    Send(Vec<Delivery>),
}

/// One direction's decisions: pure and seeded. Every datagram draws the same number of random
/// numbers whatever its fate, so changing one probability does not reshuffle the others'
/// decisions for the same seed.
#[derive(Debug, Clone)]
pub struct LinkModel {
    imp: Impairment,
    rng: ChaCha8Rng,
}

impl LinkModel {
    pub fn new(imp: Impairment, seed: u64) -> Self {
        Self {
            imp,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The fate of the next datagram.
    pub fn decide(&mut self) -> Fate {
        let u_loss: f64 = self.rng.random();
        let u_dup: f64 = self.rng.random();
        let copies = [self.draw_copy(), self.draw_copy()];
        if u_loss < self.imp.loss {
            return Fate::Lost;
        }
        let n = if u_dup < self.imp.duplicate { 2 } else { 1 };
        Fate::Send(copies[..n].to_vec())
    }

    fn draw_copy(&mut self) -> Delivery {
        let u_jitter: f64 = self.rng.random();
        let z: f64 = StandardNormal.sample(&mut self.rng);
        let u_reorder: f64 = self.rng.random();
        let imp = &self.imp;
        let jitter_ms = match imp.jitter_dist {
            JitterDist::Uniform => (2.0 * u_jitter - 1.0) * imp.jitter_ms,
            JitterDist::Normal => z * imp.jitter_ms,
        };
        let reordered = u_reorder < imp.reorder;
        let hold_ms = if reordered { imp.reorder_hold_ms } else { 0.0 };
        let ms = (imp.delay_ms + jitter_ms).max(0.0) + hold_ms;
        Delivery {
            delay: Duration::from_secs_f64(ms / 1000.0),
            reordered,
        }
    }
}
