//! Running summaries whose memory does not grow with the flight: a thinned series (the path
//! for the picture and the monitor, the monitor's history) and a latency histogram. An hour of
//! flight takes the same memory as a minute: the series keeps at most its capacity, spread over
//! the whole flight, and the histogram is a fixed array of counts.
//!
//! Pure: no I/O, no clock.

/// A series thinned to at most `capacity` items spread evenly over everything pushed: every
/// `stride`-th push is kept, and when the buffer fills, every second kept item is dropped and
/// the stride doubles. The first item pushed and the newest one are always there, so a path
/// drawn from it starts and ends where the flight did.
#[derive(Debug, Clone)]
pub struct Thinned<T> {
    kept: Vec<T>,
    /// The newest push when it was not kept (so the series ends at the present).
    newest: Option<T>,
    capacity: usize,
    stride: u64,
    pushed: u64,
}

impl<T: Clone> Thinned<T> {
    /// A series of at most `capacity` items (at least 4, rounded up to an even number).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(4).next_multiple_of(2);
        Self {
            kept: Vec::with_capacity(capacity),
            newest: None,
            capacity,
            stride: 1,
            pushed: 0,
        }
    }

    pub fn push(&mut self, item: T) {
        if self.pushed.is_multiple_of(self.stride) {
            if self.kept.len() == self.capacity {
                // Keep items 0, 2, 4, ...: they are exactly the pushes at the doubled stride.
                let mut i = 0;
                self.kept.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
            if self.pushed.is_multiple_of(self.stride) {
                self.kept.push(item);
                self.newest = None;
            } else {
                self.newest = Some(item);
            }
        } else {
            self.newest = Some(item);
        }
        self.pushed += 1;
    }

    /// The kept items and then the newest, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &T> + Clone {
        self.kept.iter().chain(self.newest.iter())
    }

    /// Items held (at most the capacity + 1).
    pub fn len(&self) -> usize {
        self.kept.len() + usize::from(self.newest.is_some())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Everything ever pushed, kept or not.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// One item kept for every `stride` pushed.
    pub fn stride(&self) -> u64 {
        self.stride
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

/// Serialized as the list of items held, oldest first.
impl<T: Clone + serde::Serialize> serde::Serialize for Thinned<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// Bins per decade of the latency histogram: a bin spans a factor 10^(1/20) = 1.12 (12 %).
const BINS_PER_DECADE: usize = 20;
/// The histogram's first bin starts at 1 µs; its last ends at 10^6 µs (one second).
const DECADES: usize = 6;
const BINS: usize = BINS_PER_DECADE * DECADES;

/// A histogram of times in microseconds on a log scale (1 µs .. 1 s, 12 % wide bins; under
/// 1 µs counts in the first bin, over 1 s in the last), with the exact count, minimum, maximum
/// and mean. Quantiles are good to one bin (12 %), bounded by the exact minimum and maximum.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LatencyHistogram {
    #[serde(skip)]
    counts: Box<[u64; BINS]>,
    pub count: u64,
    pub min_us: Option<f64>,
    pub max_us: Option<f64>,
    sum_us: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: Box::new([0; BINS]),
            count: 0,
            min_us: None,
            max_us: None,
            sum_us: 0.0,
        }
    }
}

impl LatencyHistogram {
    fn bin_of(us: f64) -> usize {
        // Under 1 µs (and NaN, which `record` never passes) in the first bin.
        if us.is_nan() || us <= 1.0 {
            return 0;
        }
        ((us.log10() * BINS_PER_DECADE as f64) as usize).min(BINS - 1)
    }

    /// The upper edge of bin `i`, microseconds.
    fn upper_us(i: usize) -> f64 {
        10f64.powf((i + 1) as f64 / BINS_PER_DECADE as f64)
    }

    /// Adds one time, microseconds (a non-finite or negative time counts as 0).
    pub fn record(&mut self, us: f64) {
        let us = if us.is_finite() { us.max(0.0) } else { 0.0 };
        self.counts[Self::bin_of(us)] += 1;
        self.count += 1;
        self.sum_us += us;
        self.min_us = Some(self.min_us.map_or(us, |m| m.min(us)));
        self.max_us = Some(self.max_us.map_or(us, |m| m.max(us)));
    }

    pub fn mean_us(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum_us / self.count as f64)
    }

    /// The `q` quantile (0..=1), microseconds: the upper edge of the bin holding it, within
    /// the exact minimum and maximum (so `q = 0` and `q = 1` are exact). `None`: empty.
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        let (min, max) = (self.min_us?, self.max_us?);
        let q = if q.is_nan() { 1.0 } else { q.clamp(0.0, 1.0) };
        if q >= 1.0 {
            return Some(max);
        }
        if q <= 0.0 {
            return Some(min);
        }
        // The rank of the quantile, as a sorted list's index would be.
        let rank = ((self.count - 1) as f64 * q).round() as u64;
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Some(Self::upper_us(i).clamp(min, max));
            }
        }
        Some(max)
    }

    /// The non-empty bins as `(lower_us, upper_us, count)`, for a picture of the spread.
    pub fn bins(&self) -> Vec<(f64, f64, u64)> {
        self.counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(i, c)| {
                let lower = if i == 0 { 0.0 } else { Self::upper_us(i - 1) };
                (lower, Self::upper_us(i), *c)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thinned_series_stays_bounded_and_spans_everything_pushed() {
        // GIVEN a series of capacity 8
        let mut s = Thinned::new(8);
        // WHEN 1000 items are pushed
        for i in 0..1000u32 {
            s.push(i);
            assert!(s.len() <= 9, "{} items held after {i}", s.len());
        }
        // THEN it holds the first and the newest, evenly spaced in between
        let v: Vec<u32> = s.iter().copied().collect();
        assert_eq!(v.first(), Some(&0));
        assert_eq!(v.last(), Some(&999));
        assert!(v.len() >= 5, "{v:?}");
        let gaps: Vec<u32> = v.windows(2).map(|w| w[1] - w[0]).collect();
        let stride = s.stride() as u32;
        assert!(gaps[..gaps.len() - 1].iter().all(|&g| g == stride), "{v:?}");
        assert_eq!(s.pushed(), 1000);
    }

    #[test]
    fn a_short_series_is_kept_whole() {
        let mut s = Thinned::new(100);
        for i in 0..50 {
            s.push(i);
        }
        assert_eq!(
            s.iter().copied().collect::<Vec<_>>(),
            (0..50).collect::<Vec<_>>()
        );
        assert_eq!(s.stride(), 1);
    }

    #[test]
    fn latency_quantiles_are_good_to_a_bin_and_exact_at_the_ends() {
        // GIVEN 1..=1000 µs
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.5), None);
        for us in 1..=1000 {
            h.record(us as f64);
        }
        // THEN the median is within a bin (12 %) of 500 and the ends are exact
        let p50 = h.quantile_us(0.5).unwrap();
        assert!((500.0..=500.0 * 1.13).contains(&p50), "{p50}");
        let p99 = h.quantile_us(0.99).unwrap();
        assert!((990.0..=1000.0).contains(&p99), "{p99}");
        assert_eq!(h.quantile_us(0.0), Some(1.0));
        assert_eq!(h.quantile_us(1.0), Some(1000.0));
        assert_eq!(h.count, 1000);
        assert!((h.mean_us().unwrap() - 500.5).abs() < 1e-9);
        assert_eq!(h.bins().iter().map(|b| b.2).sum::<u64>(), 1000);
    }

    #[test]
    fn odd_latencies_land_in_the_end_bins() {
        let mut h = LatencyHistogram::default();
        for us in [f64::NAN, -5.0, 0.2, 5e9, f64::INFINITY] {
            h.record(us);
        }
        assert_eq!(h.count, 5);
        assert_eq!(h.max_us, Some(5e9));
        assert_eq!(h.min_us, Some(0.0));
        let b = h.bins();
        assert_eq!(b.first().map(|b| b.2), Some(4));
        assert_eq!(b.last().map(|b| b.2), Some(1));
    }
}
