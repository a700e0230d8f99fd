//! The last second of one metric, for live monitors: a fixed log-linear histogram per slot of
//! a short ring, so recording is one increment and summarising is a sweep of a few hundred
//! counters. The whole-run HDR histograms ([`crate::LatencyStats`]) stay the record; this is
//! only what `uam top` shows.

/// Slots of the ring; the window is the last `SLOTS` rotations (e.g. 5 x 200 ms).
pub const SLOTS: usize = 5;
/// Sub-buckets per octave, as a power of two: 8, so a quantile is within 12.5 % (above).
const SUB_BITS: u32 = 3;
const SUB: usize = 1 << SUB_BITS;
/// Octaves 2^3 .. 2^40 ns (about 18 minutes); larger values land in the top bucket.
const BUCKETS: usize = SUB + (40 - SUB_BITS as usize) * SUB;

fn bucket(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let e = 63 - v.leading_zeros();
    let sub = ((v >> (e - SUB_BITS)) as usize) & (SUB - 1);
    (SUB + (e - SUB_BITS) as usize * SUB + sub).min(BUCKETS - 1)
}

/// The largest value that lands in bucket `i` (quantiles err high, never low).
fn bucket_top(i: usize) -> u64 {
    if i < SUB {
        return i as u64;
    }
    let e = ((i - SUB) / SUB) as u32 + SUB_BITS;
    let sub = ((i - SUB) % SUB) as u64;
    ((SUB as u64 + sub) << (e - SUB_BITS)) + (1u64 << (e - SUB_BITS)) - 1
}

/// p50, p99 and max over the window, ns; all 0 when `n` is 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WindowSummary {
    pub n: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub max_ns: u64,
}

/// A ring of [`SLOTS`] histograms; [`Window::rotate`] starts a new slot and forgets the oldest.
#[derive(Debug, Clone)]
pub struct Window {
    counts: Box<[[u32; BUCKETS]; SLOTS]>,
    n: [u64; SLOTS],
    max: [u64; SLOTS],
    cur: usize,
}

impl Default for Window {
    fn default() -> Self {
        Window::new()
    }
}

impl Window {
    pub fn new() -> Window {
        Window {
            counts: Box::new([[0; BUCKETS]; SLOTS]),
            n: [0; SLOTS],
            max: [0; SLOTS],
            cur: 0,
        }
    }

    #[inline]
    pub fn record(&mut self, v: u64) {
        let c = &mut self.counts[self.cur][bucket(v)];
        *c = c.saturating_add(1);
        self.n[self.cur] += 1;
        self.max[self.cur] = self.max[self.cur].max(v);
    }

    /// Starts a new slot: the window then covers the `SLOTS - 1` previous ones and this one.
    pub fn rotate(&mut self) {
        self.cur = (self.cur + 1) % SLOTS;
        self.counts[self.cur] = [0; BUCKETS];
        self.n[self.cur] = 0;
        self.max[self.cur] = 0;
    }

    /// The figures of every slot together; no allocation.
    pub fn summary(&self) -> WindowSummary {
        let n: u64 = self.n.iter().sum();
        if n == 0 {
            return WindowSummary::default();
        }
        let max = self.max.iter().copied().max().unwrap_or(0);
        // Rank of the quantile (1-based, rounded up), as hdrhistogram counts it.
        let rank = |q: f64| ((q * n as f64).ceil() as u64).clamp(1, n);
        let (r50, r99) = (rank(0.50), rank(0.99));
        let (mut p50, mut p99) = (None, None);
        let mut seen = 0u64;
        for i in 0..BUCKETS {
            seen += self.counts.iter().map(|s| u64::from(s[i])).sum::<u64>();
            if p50.is_none() && seen >= r50 {
                p50 = Some(bucket_top(i).min(max));
            }
            if seen >= r99 {
                p99 = Some(bucket_top(i).min(max));
                break;
            }
        }
        let p99 = p99.unwrap_or(max);
        WindowSummary {
            n,
            p50_ns: p50.unwrap_or(p99),
            p99_ns: p99,
            max_ns: max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_ordered_and_contain_their_values() {
        let mut last = 0;
        for v in [
            0u64,
            1,
            7,
            8,
            9,
            15,
            16,
            100,
            1_000,
            54_321,
            1 << 30,
            1 << 39,
        ] {
            let i = bucket(v);
            assert!(i >= last, "{v}");
            last = i;
            assert!(bucket_top(i) >= v, "{v} above the top of its bucket {i}");
            // Within 12.5 % of the value above it.
            assert!(bucket_top(i) as f64 <= v as f64 * 1.125 + 1.0, "{v}");
        }
    }

    #[test]
    fn quantiles_of_a_known_sample_and_forgetting_old_slots() {
        let mut w = Window::new();
        // 1..=1000 us: p50 = 500 us, p99 = 990 us, max 1000 us.
        for k in 1..=1000u64 {
            w.record(k * 1000);
        }
        let s = w.summary();
        assert_eq!((s.n, s.max_ns), (1000, 1_000_000));
        assert!((500_000..=562_500).contains(&s.p50_ns), "{s:?}");
        assert!((990_000..=1_000_000).contains(&s.p99_ns), "{s:?}");
        // A stall in the oldest slot leaves the window after SLOTS rotations.
        for _ in 0..SLOTS - 1 {
            w.rotate();
            w.record(10);
        }
        assert_eq!(w.summary().max_ns, 1_000_000);
        w.rotate();
        w.record(10);
        let s = w.summary();
        assert_eq!((s.n, s.max_ns), (SLOTS as u64, 10));
        assert!(s.p50_ns <= 10 && s.p99_ns <= 10);
    }
}
