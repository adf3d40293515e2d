//! Percentiles of per-cycle figures: exact ones of a sample after the run
//! ([`percentiles`]), and streaming ones in bounded memory ([`LogHistogram`],
//! filled on the hot path without allocating), so a run's length is not
//! bounded by keeping every cycle's figures.

use serde::Serialize;

/// Percentiles of a sample, in the unit of the sample (µs in summary.json).
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
    /// Number of samples.
    pub n: usize,
}

/// Nearest-rank percentiles of `values` (sorted in place). Empty → all zero.
pub fn percentiles(values: &mut [f64]) -> Percentiles {
    values.retain_nan_last();
    let n = values.iter().take_while(|v| !v.is_nan()).count();
    if n == 0 {
        return Percentiles::default();
    }
    let v = &values[..n];
    let rank = |q: f64| -> f64 {
        // Nearest rank: the smallest value with at least q of the sample at or below it.
        let k = ((q * n as f64).ceil() as usize).clamp(1, n);
        v[k - 1]
    };
    Percentiles {
        p50: rank(0.50),
        p99: rank(0.99),
        p999: rank(0.999),
        max: v[n - 1],
        mean: v.iter().sum::<f64>() / n as f64,
        n,
    }
}

/// Values below this are counted exactly (1 ns buckets).
const EXACT_BELOW: u64 = 1 << 12;
/// Sub-buckets per octave above [`EXACT_BELOW`]: relative resolution 1/2048.
const SUB_BITS: u32 = 11;
/// Octaves above [`EXACT_BELOW`] (values up to 2⁴¹ ns ≈ 37 min; larger ones
/// land in the top bucket, the exact maximum is kept apart).
const OCTAVES: u32 = 41 - 12;

/// A streaming histogram of non-negative integer figures in ns (HDR-style,
/// log-linear buckets): exact below 4.096 µs, within 1/2048 (0.05 %) of the
/// true value above, up to 2⁴¹ ns; the mean, the count and the maximum are
/// exact. Fixed memory (≈ 250 KB), allocated once by [`LogHistogram::new`];
/// [`LogHistogram::record`] neither allocates nor locks (the 1 kHz cycle
/// calls it). Percentiles by nearest rank, as [`percentiles`].
#[derive(Debug, Clone)]
pub struct LogHistogram {
    counts: Vec<u32>,
    n: u64,
    sum_ns: u128,
    max_ns: u64,
}

impl Default for LogHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LogHistogram {
    /// An empty histogram (allocates its buckets now).
    pub fn new() -> Self {
        let len = EXACT_BELOW as usize + (OCTAVES as usize) * (1usize << SUB_BITS);
        LogHistogram {
            counts: vec![0; len],
            n: 0,
            sum_ns: 0,
            max_ns: 0,
        }
    }

    fn index(v: u64) -> usize {
        if v < EXACT_BELOW {
            return v as usize;
        }
        // Octave k: [2^k, 2^(k+1)), k ≥ 12, split in 2^SUB_BITS buckets.
        let k = 63 - v.leading_zeros();
        let octave = (k - 12).min(OCTAVES - 1);
        let k = octave + 12;
        let sub = ((v.min((1u64 << (k + 1)) - 1) - (1u64 << k)) >> (k - SUB_BITS)) as usize;
        EXACT_BELOW as usize + ((octave as usize) << SUB_BITS) + sub
    }

    /// The smallest value of bucket `i`.
    fn floor(i: usize) -> u64 {
        if i < EXACT_BELOW as usize {
            return i as u64;
        }
        let j = i - EXACT_BELOW as usize;
        let k = (j >> SUB_BITS) as u32 + 12;
        let sub = (j & ((1 << SUB_BITS) - 1)) as u64;
        (1u64 << k) + (sub << (k - SUB_BITS))
    }

    /// Count one value, ns.
    #[inline]
    pub fn record(&mut self, v_ns: u64) {
        let i = Self::index(v_ns);
        if let Some(c) = self.counts.get_mut(i) {
            *c = c.saturating_add(1);
        }
        self.n += 1;
        self.sum_ns += u128::from(v_ns);
        self.max_ns = self.max_ns.max(v_ns);
    }

    /// Values counted.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Nothing counted yet.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Nearest-rank percentiles in µs (a bucket's smallest value, never above
    /// the exact maximum). Empty → all zero.
    pub fn percentiles_us(&self) -> Percentiles {
        if self.n == 0 {
            return Percentiles::default();
        }
        let n = self.n;
        let rank = |q: f64| -> f64 {
            let k = ((q * n as f64).ceil() as u64).clamp(1, n);
            let mut seen = 0u64;
            for (i, &c) in self.counts.iter().enumerate() {
                seen += u64::from(c);
                if seen >= k {
                    return Self::floor(i).min(self.max_ns) as f64 * 1e-3;
                }
            }
            self.max_ns as f64 * 1e-3
        };
        Percentiles {
            p50: rank(0.50),
            p99: rank(0.99),
            p999: rank(0.999),
            max: self.max_ns as f64 * 1e-3,
            mean: (self.sum_ns as f64 / n as f64) * 1e-3,
            n: n as usize,
        }
    }
}

trait SortNanLast {
    fn retain_nan_last(&mut self);
}

impl SortNanLast for [f64] {
    fn retain_nan_last(&mut self) {
        self.sort_by(|a, b| match (a.is_nan(), b.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            _ => a.total_cmp(b),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_on_1_to_1000() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = percentiles(&mut v);
        assert_eq!((p.p50, p.p99, p.p999, p.max), (500.0, 990.0, 999.0, 1000.0));
        assert!((p.mean - 500.5).abs() < 1e-12);
    }

    /// The streaming histogram against the exact nearest rank of the same
    /// values: equal below 4.096 µs, within 1/2048 above.
    #[test]
    fn histogram_percentiles_match_the_exact_ones() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut h = LogHistogram::new();
        let mut exact = Vec::new();
        for i in 0..200_000u64 {
            // Mostly tens of µs, a tail to tens of ms, some exact small values.
            let v = match i % 100 {
                0 => rng.gen_range(1_000_000..80_000_000),
                1..=3 => rng.gen_range(0..4096),
                _ => rng.gen_range(20_000..400_000),
            };
            h.record(v);
            exact.push(v as f64 * 1e-3);
        }
        let e = percentiles(&mut exact);
        let p = h.percentiles_us();
        assert_eq!(p.n, e.n);
        assert_eq!(p.max, e.max);
        assert!((p.mean - e.mean).abs() < 1e-9 * e.mean, "{p:?} {e:?}");
        for (a, b) in [(p.p50, e.p50), (p.p99, e.p99), (p.p999, e.p999)] {
            assert!(a <= b && b - a <= b / 2048.0, "{a} vs exact {b}");
        }
        let mut small = LogHistogram::new();
        let mut v: Vec<f64> = Vec::new();
        for x in (0..4096u64).rev() {
            small.record(x);
            v.push(x as f64 * 1e-3);
        }
        let (a, b) = (small.percentiles_us(), percentiles(&mut v));
        assert_eq!((a.p50, a.p99, a.p999, a.max), (b.p50, b.p99, b.p999, b.max));
        assert_eq!(LogHistogram::new().percentiles_us().n, 0);
        // Every bucket's floor maps back to that bucket (no gaps, no overlaps).
        for i in 0..h.counts.len() {
            assert_eq!(LogHistogram::index(LogHistogram::floor(i)), i);
        }
    }

    #[test]
    fn nan_is_ignored_and_empty_is_zero() {
        let mut v = vec![f64::NAN, 3.0, 1.0, f64::NAN, 2.0];
        let p = percentiles(&mut v);
        assert_eq!((p.n, p.p50, p.max), (3, 2.0, 3.0));
        assert_eq!(percentiles(&mut []).n, 0);
    }
}
