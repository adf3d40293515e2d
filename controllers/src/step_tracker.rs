//! On-line step-response figures of a tracking loop, per reference step:
//! settling time (last exit from the ±`band` × |Δr| band around the new
//! reference, s after the step), overshoot (% of |Δr| past the new
//! reference), and steady-state error (mean |y − r| over the last
//! `tail_s` before the next step or the end, % of |Δr|). Steps smaller than
//! `min_step` are ignored. Fixed-size state: [`StepTracker::update`] never
//! allocates.

/// Samples of the steady-state window (at most).
const TAIL: usize = 1024;

/// Per-step figures, accumulated as maxima over the steps.
#[derive(Debug, Clone)]
pub struct StepTracker {
    band: f64,
    min_step: f64,
    tail_n: usize,
    // Current step.
    active: bool,
    t0: f64,
    r: f64,
    dr: f64,
    last_out: f64,
    over: f64,
    ring: [f64; TAIL],
    ring_len: usize,
    ring_head: usize,
    r_prev: f64,
    // Maxima.
    /// Steps completed.
    pub steps: u32,
    /// Largest settling time, s.
    pub settling_s_max: f64,
    /// Largest overshoot, %.
    pub overshoot_pct_max: f64,
    /// Largest steady-state error, %.
    pub steady_state_err_pct_max: f64,
    /// Largest |y| seen.
    pub y_abs_max: f64,
}

impl StepTracker {
    /// `band` (fraction, 0.05 = ±5 %), `min_step` (reference units), `tail_s`
    /// at cycle `cycle_s` (capped at 1024 samples).
    pub fn new(band: f64, min_step: f64, tail_s: f64, cycle_s: f64) -> Self {
        StepTracker {
            band,
            min_step,
            tail_n: ((tail_s / cycle_s).round() as usize).clamp(1, TAIL),
            active: false,
            t0: 0.0,
            r: 0.0,
            dr: 0.0,
            last_out: 0.0,
            over: 0.0,
            ring: [0.0; TAIL],
            ring_len: 0,
            ring_head: 0,
            r_prev: f64::NAN,
            steps: 0,
            settling_s_max: 0.0,
            overshoot_pct_max: 0.0,
            steady_state_err_pct_max: 0.0,
            y_abs_max: 0.0,
        }
    }

    fn close(&mut self) {
        if !self.active {
            return;
        }
        self.active = false;
        self.steps += 1;
        let settle = self.last_out - self.t0;
        self.settling_s_max = self.settling_s_max.max(settle);
        self.overshoot_pct_max = self
            .overshoot_pct_max
            .max(100.0 * self.over / self.dr.abs());
        let n = self.ring_len.max(1);
        let mean: f64 = self.ring[..self.ring_len].iter().sum::<f64>() / n as f64;
        self.steady_state_err_pct_max = self
            .steady_state_err_pct_max
            .max(100.0 * mean / self.dr.abs());
    }

    /// One sample: time, reference, output.
    pub fn update(&mut self, t_s: f64, r: f64, y: f64) {
        self.y_abs_max = self.y_abs_max.max(y.abs());
        if self.r_prev.is_finite() && (r - self.r_prev).abs() >= self.min_step {
            self.close();
            self.active = true;
            self.t0 = t_s;
            self.dr = r - self.r_prev;
            self.r = r;
            self.last_out = t_s;
            self.over = 0.0;
            self.ring_len = 0;
            self.ring_head = 0;
        }
        self.r_prev = r;
        if !self.active {
            return;
        }
        let e = y - self.r;
        if e.abs() > self.band * self.dr.abs() {
            self.last_out = t_s;
        }
        self.over = self.over.max(e * self.dr.signum());
        self.ring[self.ring_head] = e.abs();
        self.ring_head = (self.ring_head + 1) % self.tail_n;
        self.ring_len = (self.ring_len + 1).min(self.tail_n);
    }

    /// Close the running step (at the end of the run).
    pub fn finish(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_figures() {
        // y = r (1 − e^{−t/τ}) after a unit step: settling into ±5 % at 3τ,
        // no overshoot, steady-state error e^{−T/τ} averaged over the tail.
        let tau = 0.1;
        let dt = 1e-3;
        let mut s = StepTracker::new(0.05, 0.5, 0.1, dt);
        for i in 0..2000 {
            let t = i as f64 * dt;
            let (r, y) = if t < 0.5 {
                (0.0, 0.0)
            } else {
                (1.0, 1.0 - (-(t - 0.5) / tau).exp())
            };
            s.update(t, r, y);
        }
        s.finish();
        assert_eq!(s.steps, 1);
        assert!(
            (s.settling_s_max - 3.0 * tau).abs() < 2e-3,
            "{}",
            s.settling_s_max
        );
        assert_eq!(s.overshoot_pct_max, 0.0);
        assert!(s.steady_state_err_pct_max < 1e-4);
    }
}
