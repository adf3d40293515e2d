//! What the controller side keeps of its cycles, in bounded memory, so that a
//! multi-hour run is not limited by it (`docs/soak.md`).
//!
//! - [`CycleStats`]: counts and streaming histograms of every cycle's timing
//!   (wake-up lateness, sensor → actuator latency, SYNC → last sensor round
//!   trip, task execution time): `summary.json`'s percentiles, missed cycles,
//!   late and lost frames. ≈ 1 MB whatever the run's length.
//! - [`SeriesKeeper`]: the per-cycle samples the signal metrics (rise time,
//!   overshoot, settling, tracking RMS), the identification and the reports
//!   need as a time series: every cycle of the first [`SERIES_FULL_CYCLES`]
//!   (5 min at 1 kHz, ≈ 72 MB: every scenario and identification run of the
//!   repository fits, so their values are unchanged), then every n-th cycle
//!   into at most [`SERIES_TAIL_SAMPLES`] more, n fixed before the first cycle
//!   from the planned number of cycles. `summary.json` → `series_decimated`
//!   says when and how a run's series was thinned.
//!
//! Both are allocated before the first cycle; recording neither allocates nor
//! locks.

use crate::runner::CycleSample;
use crate::stats::{LogHistogram, Percentiles};
use serde::Serialize;

/// Cycles kept at full resolution from the start of a run.
pub const SERIES_FULL_CYCLES: usize = 300_000;
/// Samples kept at most after those, every n-th cycle.
pub const SERIES_TAIL_SAMPLES: usize = 65_536;

/// Counts and timing histograms over every cycle of a run.
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose work ended after the next deadline.
    pub missed: u64,
    /// Frames drained at cycle start (arrived after their window).
    pub frames_late: u64,
    /// Frames the E2E counters say were lost.
    pub frames_lost: u64,
    /// Wake-up lateness, ns (negative values counted as 0).
    pub wake_late: LogHistogram,
    /// Sensor → actuator latency, ns, cycles that received a frame.
    pub latency: LogHistogram,
    /// SYNC → last sensor frame, ns, cycles that received a frame.
    pub round_trip: LogHistogram,
    /// Wake-up → last frame out, ns.
    pub tet: LogHistogram,
}

impl CycleStats {
    /// Empty (allocates the histograms).
    pub fn new() -> Self {
        Self::default()
    }

    /// Count one cycle (hot path: no allocation).
    #[inline]
    pub fn record(&mut self, s: &CycleSample) {
        self.cycles += 1;
        self.missed += u64::from(s.missed);
        self.frames_late += u64::from(s.frames_late);
        self.frames_lost += u64::from(s.frames_lost);
        self.wake_late.record(s.wake_late_ns.max(0) as u64);
        if s.frames_rx > 0 {
            self.latency.record(s.latency_ns);
            self.round_trip.record(s.round_trip_ns);
        }
        self.tet.record(s.tet_ns);
    }

    /// Wake-up lateness percentiles, µs (`summary.json` → `jitter_us`).
    pub fn jitter_us(&self) -> Percentiles {
        self.wake_late.percentiles_us()
    }
}

/// How a run's series was thinned (`summary.json` → `series_decimated`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeriesDecimation {
    /// Every cycle is kept before this time on the run's axis, s.
    pub full_resolution_until_s: f64,
    /// After it, one cycle in this many.
    pub every_nth_cycle: u64,
}

/// The per-cycle samples kept as a time series, bounded (module docs).
#[derive(Debug, Clone)]
pub struct SeriesKeeper {
    samples: Vec<CycleSample>,
    head: u64,
    stride: u64,
    seen: u64,
    first_thinned_t_s: Option<f64>,
}

impl SeriesKeeper {
    /// For a run of `cycles` cycles (allocates now what it will keep).
    pub fn new(cycles: u64) -> Self {
        let planned = cycles.saturating_add(1);
        let head = planned.min(SERIES_FULL_CYCLES as u64);
        let rest = planned - head;
        let stride = rest.div_ceil(SERIES_TAIL_SAMPLES as u64).max(1);
        let tail = rest.div_ceil(stride);
        SeriesKeeper {
            samples: Vec::with_capacity((head + tail) as usize),
            head,
            stride,
            seen: 0,
            first_thinned_t_s: None,
        }
    }

    /// Keep this cycle's sample if its turn (hot path: never grows the buffer).
    #[inline]
    pub fn push(&mut self, s: &CycleSample) {
        let keep = self.seen < self.head || (self.seen - self.head).is_multiple_of(self.stride);
        if self.seen >= self.head && self.stride > 1 && self.first_thinned_t_s.is_none() {
            self.first_thinned_t_s = Some(s.t_s);
        }
        if keep && self.samples.len() < self.samples.capacity() {
            self.samples.push(*s);
        }
        self.seen += 1;
    }

    /// How the series was thinned, or None when every cycle is in it.
    pub fn decimation(&self) -> Option<SeriesDecimation> {
        self.first_thinned_t_s.map(|t| SeriesDecimation {
            full_resolution_until_s: t,
            every_nth_cycle: self.stride,
        })
    }

    /// The kept samples, in cycle order.
    pub fn into_samples(self) -> Vec<CycleSample> {
        self.samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(k: u64) -> CycleSample {
        CycleSample {
            t_s: k as f64 * 1e-3,
            wake_late_ns: (k % 50) as i64 * 1000 - 1000,
            latency_ns: 20_000 + k % 7,
            round_trip_ns: 100_000 + k % 13,
            tet_ns: 30_000,
            missed: k.is_multiple_of(1000),
            fresh: true,
            frames_rx: u16::from(!k.is_multiple_of(10)) * 2,
            frames_late: u16::from(k.is_multiple_of(100)),
            frames_lost: 0,
            reference: [0.0; crate::runner::MAX_REF],
            state: [k as f64; crate::runner::MAX_STATE],
            command: [0.0; crate::runner::MAX_CMD],
        }
    }

    /// Short runs keep every cycle; the statistics equal the exact ones.
    #[test]
    fn a_short_run_keeps_every_cycle_and_exact_statistics() {
        let n = 10_000u64;
        let mut keep = SeriesKeeper::new(n);
        let mut st = CycleStats::new();
        for k in 0..n {
            let s = sample(k);
            keep.push(&s);
            st.record(&s);
        }
        assert!(keep.decimation().is_none());
        let v = keep.into_samples();
        assert_eq!(v.len(), n as usize);
        assert_eq!(st.cycles, n);
        assert_eq!(st.missed, 10);
        assert_eq!(st.frames_late, 100);
        let mut lat: Vec<f64> = v
            .iter()
            .filter(|c| c.frames_rx > 0)
            .map(|c| c.latency_ns as f64 * 1e-3)
            .collect();
        let e = crate::stats::percentiles(&mut lat);
        let h = st.latency.percentiles_us();
        assert_eq!((h.n, h.max), (e.n, e.max));
        assert!((h.p50 - e.p50).abs() <= e.p50 / 2048.0 && (h.p99 - e.p99).abs() <= e.p99 / 2048.0);
        let mut j: Vec<f64> = v
            .iter()
            .map(|c| c.wake_late_ns.max(0) as f64 * 1e-3)
            .collect();
        let e = crate::stats::percentiles(&mut j);
        let h = st.jitter_us();
        assert_eq!((h.n, h.max), (e.n, e.max));
        assert!((h.p50 - e.p50).abs() <= e.p50 / 2048.0 && (h.p99 - e.p99).abs() <= e.p99 / 2048.0);
    }

    /// A 10-hour run at 1 kHz keeps a bounded series: the first 5 min whole,
    /// then every n-th cycle; memory fixed before the first cycle.
    #[test]
    fn a_long_run_is_bounded_and_says_how_it_was_thinned() {
        let n = 36_000_000u64;
        let mut keep = SeriesKeeper::new(n);
        let cap = keep.samples.capacity();
        assert!(cap <= SERIES_FULL_CYCLES + SERIES_TAIL_SAMPLES, "{cap}");
        for k in 0..n {
            keep.push(&sample(k));
        }
        assert_eq!(keep.samples.capacity(), cap, "never grew");
        let d = keep.decimation().unwrap();
        assert_eq!(d.full_resolution_until_s, SERIES_FULL_CYCLES as f64 * 1e-3);
        let v = keep.into_samples();
        assert!(v.len() <= cap);
        assert_eq!(
            v[SERIES_FULL_CYCLES - 1].t_s,
            (SERIES_FULL_CYCLES - 1) as f64 * 1e-3
        );
        let dt = v[SERIES_FULL_CYCLES + 1].t_s - v[SERIES_FULL_CYCLES].t_s;
        assert!((dt - d.every_nth_cycle as f64 * 1e-3).abs() < 1e-9);
        assert!(v.last().unwrap().t_s > 35_990.0, "the tail reaches the end");
    }
}
