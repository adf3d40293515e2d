//! The MIVIDA LPV controller at run time: the estimator of section IV-B feeds
//! θ(k) = −2cos(2π ρ̂(k) Ts) to K_N(z, θ(k)) = K(z) N(z, θ(k)) (eq. 10).
//!
//! # Per cycle
//!
//! 1. Validity: the sample is fresh when the accelerometer driver's sample
//!    counter (`accel_sample_seq`) advanced, every input is finite, the sensor
//!    does not report saturation and the actuators are not in their safe state.
//! 2. Estimator ([`super::sdft`]), on fresh samples only: strongest peak in the
//!    band (a jump of more than `jump_hz` is taken once it persisted `confirm_s`), ρ̂ clamped to the certified interval [ρ_min, ρ_max], θ(k) then moved
//!    towards θ(ρ̂) by at most c(ρ̄)·ζ per sample, c = dθ/dρ at ρ̄ (the rate
//!    bound the design certified, linearised at ρ̄ as the file says).
//! 3. The law ([`super::law`]) with its output clamp and anti-windup.
//!
//! # Safety: K may be unstable (it was on the stand-in design), never run it open loop
//!
//! - Start-up: the first `open_loop_s` seconds command zero force with the law
//!   at rest while the estimator converges; then the loop closes bumplessly
//!   from zero states. With a stable K, K_N's input is also ramped in over
//!   `ramp_s` (raised cosine). With an unstable K it is not: the loop g·K_N
//!   with g < 1 keeps K's unstable poles for small g (measured: the design's
//!   order-4 K, poles up to 1.77, ran away within the ramp every time), so the
//!   loop closes at full gain, from rest.
//! - A stale, non-finite or saturated sensor sample, or actuators in their safe
//!   state: zero force and the law's states held (not advanced: nothing it
//!   would compute could act). After more than `stale_hold_cycles` such cycles in
//!   a row the states are reset; the loop re-closes through the ramp once
//!   `resume_fresh_cycles` fresh samples came in.
//! - Saturation episode: a channel clamped for more than `max_saturated_cycles`
//!   cycles in a row (or a non-finite state) resets the law and commands zero
//!   for `saturation_backoff_s`, then re-closes through the ramp; after
//!   `max_saturation_episodes` episodes the law stays off for the rest of the run.
//!
//! The law's own task execution time (estimator + law, measured around
//! `process` with the monotonic clock) is kept in a fixed histogram and reported
//! by [`Controller::metrics`]. Nothing in `process` allocates.

use super::controller_file::LpvControllerFile;
use super::law::LpvLaw;
use super::sdft::DampedSdft;
use crate::Controller;
use serde::Deserialize;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// `[controller.params.estimator]`: the sliding DFT (section IV-B).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    /// DFT length N, samples (bin spacing 1/(N Ts)).
    pub window_samples: usize,
    /// Damping r of the sliding DFT, just below 1 (Jacobsen & Lyons 2004).
    pub damping_r: f64,
    /// Search band [lo, hi], Hz.
    pub band_hz: [f64; 2],
    /// Peak search every this many samples (the DFT itself runs every sample).
    #[serde(default = "one")]
    pub update_every: u32,
    /// Below this peak amplitude (m/s²) the estimate is held.
    pub min_amplitude_mps2: f64,
    /// Limit θ's per-sample change to the certified rate bound ζ.
    #[serde(default = "yes")]
    pub rate_limit: bool,
    /// A raw estimate further than this from the one in use (Hz) ...
    #[serde(default = "default_jump_hz")]
    pub jump_hz: f64,
    /// ... is taken only once it persisted this long, s (0: at once). In
    /// closed loop the attenuated tone competes with the loop's noise humps;
    /// a real frequency change persists, a noise peak does not.
    #[serde(default)]
    pub confirm_s: f64,
}

fn default_jump_hz() -> f64 {
    f64::INFINITY
}

/// `[controller.params.safety]`: what stops K from running open loop.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// State slot counting accepted sensor samples (the driver's validity handle).
    pub sample_seq_state: String,
    /// State slot flagging a saturated sensor (0/1), or "" for none.
    #[serde(default)]
    pub sensor_saturated_state: String,
    /// State slot flagging actuators in their safe state (0/1), or "" for none.
    #[serde(default)]
    pub actuator_safe_state: String,
    /// Stale cycles in a row with the states held; beyond, they are reset.
    pub stale_hold_cycles: u32,
    /// Fresh samples in a row before the loop re-closes after a reset.
    pub resume_fresh_cycles: u32,
    /// Cycles in a row with a clamped channel that make a saturation episode.
    pub max_saturated_cycles: u32,
    /// Zero force after an episode, s.
    pub saturation_backoff_s: f64,
    /// Episodes after which the law stays off.
    pub max_saturation_episodes: u32,
}

/// `[controller.params]` of `kind = "mivida_lpv"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MividaLpvParams {
    /// The designed controller (`bench run … --controller FILE` overrides).
    #[serde(default)]
    pub controller_file: Option<String>,
    /// Open loop at the start, s: the estimator converges, the law rests.
    pub open_loop_s: f64,
    /// Bumpless ramp of K_N's input when the loop closes, s (a stable K only:
    /// an unstable K closes at full gain, see the module doc).
    pub ramp_s: f64,
    /// Output clamp, N per channel (default: the file's `force_limit_n`; never above it).
    #[serde(default)]
    pub force_limit_n: Option<f64>,
    /// The estimator.
    pub estimator: EstimatorParams,
    /// The safety logic.
    pub safety: SafetyParams,
}

fn one() -> u32 {
    1
}
fn yes() -> bool {
    true
}

/// Why the controller could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MividaLpvError {
    /// A parameter is out of range (field named).
    #[error("{field}: {message}")]
    Param {
        /// The parameter.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// What the law is doing this cycle (also recorded in the trace).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Mode {
    /// Start-up: zero force, estimator converging.
    OpenLoop = 0,
    /// Closing: K_N's input ramping in.
    Ramping = 1,
    /// Closed loop.
    Closed = 2,
    /// A stale or invalid sample: zero force, states held.
    Hold = 3,
    /// After a reset: zero force until enough fresh samples.
    Recovering = 4,
    /// After a saturation episode: zero force for the back-off time.
    Backoff = 5,
    /// Too many episodes: zero force for good.
    Off = 6,
}

impl Mode {
    /// From the trace's byte.
    pub fn from_u8(v: u8) -> Mode {
        match v {
            1 => Mode::Ramping,
            2 => Mode::Closed,
            3 => Mode::Hold,
            4 => Mode::Recovering,
            5 => Mode::Backoff,
            6 => Mode::Off,
            _ => Mode::OpenLoop,
        }
    }
}

/// Per-cycle trace of the scheduling parameter, lock-free, allocated before the
/// run: the cycle writes, the bench reads after the run (plots, tracking error).
#[derive(Debug)]
pub struct LpvTrace {
    t_s: Vec<AtomicU64>,
    rho_hat_hz: Vec<AtomicU64>,
    rho_raw_hz: Vec<AtomicU64>,
    mode: Vec<AtomicU8>,
    len: AtomicUsize,
}

impl LpvTrace {
    /// Room for `capacity` cycles (later cycles are not traced).
    pub fn new(capacity: usize) -> Self {
        LpvTrace {
            t_s: (0..capacity).map(|_| AtomicU64::new(0)).collect(),
            rho_hat_hz: (0..capacity).map(|_| AtomicU64::new(0)).collect(),
            rho_raw_hz: (0..capacity).map(|_| AtomicU64::new(0)).collect(),
            mode: (0..capacity).map(|_| AtomicU8::new(0)).collect(),
            len: AtomicUsize::new(0),
        }
    }
    fn push(&self, t_s: f64, rho_hat: f64, rho_raw: f64, mode: Mode) {
        let i = self.len.load(Ordering::Relaxed);
        if i >= self.t_s.len() {
            return;
        }
        self.t_s[i].store(t_s.to_bits(), Ordering::Relaxed);
        self.rho_hat_hz[i].store(rho_hat.to_bits(), Ordering::Relaxed);
        self.rho_raw_hz[i].store(rho_raw.to_bits(), Ordering::Relaxed);
        self.mode[i].store(mode as u8, Ordering::Relaxed);
        self.len.store(i + 1, Ordering::Release);
    }
    /// Cycles traced.
    pub fn len(&self) -> usize {
        self.len.load(Ordering::Acquire)
    }
    /// Nothing traced.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Cycle i: (t s, scheduled ρ̂ Hz, raw estimate Hz (NaN before the first), mode).
    pub fn get(&self, i: usize) -> Option<(f64, f64, f64, Mode)> {
        if i >= self.len() {
            return None;
        }
        Some((
            f64::from_bits(self.t_s[i].load(Ordering::Relaxed)),
            f64::from_bits(self.rho_hat_hz[i].load(Ordering::Relaxed)),
            f64::from_bits(self.rho_raw_hz[i].load(Ordering::Relaxed)),
            Mode::from_u8(self.mode[i].load(Ordering::Relaxed)),
        ))
    }
}

/// Fixed-bin histogram of the task execution time (0.1 µs bins to 2 ms).
#[derive(Debug, Clone)]
struct TetStats {
    bins: Vec<u32>,
    n: u64,
    sum_ns: u64,
    max_ns: u64,
}

const TET_BIN_NS: u64 = 100;
const TET_BINS: usize = 20_000;

impl TetStats {
    fn new() -> Self {
        TetStats {
            bins: vec![0; TET_BINS],
            n: 0,
            sum_ns: 0,
            max_ns: 0,
        }
    }
    fn add(&mut self, ns: u64) {
        let b = ((ns / TET_BIN_NS) as usize).min(TET_BINS - 1);
        self.bins[b] = self.bins[b].saturating_add(1);
        self.n += 1;
        self.sum_ns += ns;
        self.max_ns = self.max_ns.max(ns);
    }
    /// Upper edge of the bin holding quantile q, µs.
    fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let target = (q * self.n as f64).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for (b, &c) in self.bins.iter().enumerate() {
            acc += u64::from(c);
            if acc >= target {
                return ((b as u64 + 1) * TET_BIN_NS) as f64 * 1e-3;
            }
        }
        self.max_ns as f64 * 1e-3
    }
}

/// Counters of the safety logic.
#[derive(Debug, Clone, Copy, Default)]
struct Counters {
    closed_cycles: u64,
    hold_cycles: u64,
    stale_resets: u64,
    clamped_cycles: u64,
    episodes: u32,
    invalid_samples: u64,
}

/// The MIVIDA LPV disturbance-rejection controller ([`Controller`]).
pub struct MividaLpvController {
    state_names: Vec<&'static str>,
    command_names: Vec<&'static str>,
    n_in: usize,
    idx_seq: usize,
    idx_sensor_sat: Option<usize>,
    idx_act_safe: Option<usize>,
    ts_s: f64,
    theta_lo: f64,
    theta_hi: f64,
    rho_lo: f64,
    rho_hi: f64,
    dtheta_max: f64,
    open_loop_s: f64,
    ramp_cycles: u32,
    k_radius: f64,
    est: EstimatorParams,
    safety: SafetyParams,
    backoff_cycles: u64,
    sdft: DampedSdft,
    law: LpvLaw,
    // run-time state
    mode: Mode,
    k: u64,
    theta: f64,
    rho_raw: f64,
    /// The estimate in use (the last accepted raw one), Hz.
    rho_used: f64,
    last_seq: f64,
    stale_run: u32,
    fresh_run: u32,
    clamp_run: u32,
    ramp_k: u32,
    backoff_until: u64,
    since_update: u32,
    jump_run: u32,
    confirm_cycles: u32,
    a: Vec<f64>,
    force: Vec<f64>,
    counters: Counters,
    tet: TetStats,
    trace: Option<Arc<LpvTrace>>,
}

/// A slot name from the controller file or the scenario, for as long as the
/// program runs (the [`Controller`] trait hands out `&'static str` names):
/// interned, so each distinct name is stored once however many controllers
/// a sweep or a test builds.
fn intern(s: &str) -> &'static str {
    ustr::ustr(s).as_str()
}

impl MividaLpvController {
    /// Build from the scenario's parameters and a checked controller file.
    pub fn new(p: &MividaLpvParams, f: &LpvControllerFile) -> Result<Self, MividaLpvError> {
        let bad = |field: &str, message: String| MividaLpvError::Param {
            field: field.to_string(),
            message,
        };
        if !(p.open_loop_s >= 0.0 && p.open_loop_s.is_finite()) {
            return Err(bad(
                "open_loop_s",
                format!("{}: must be ≥ 0", p.open_loop_s),
            ));
        }
        if !(p.ramp_s >= 0.0 && p.ramp_s.is_finite()) {
            return Err(bad("ramp_s", format!("{}: must be ≥ 0", p.ramp_s)));
        }
        if p.estimator.min_amplitude_mps2.is_nan() || p.estimator.min_amplitude_mps2 < 0.0 {
            return Err(bad("estimator.min_amplitude_mps2", "must be ≥ 0".into()));
        }
        let jump_ok = p.estimator.jump_hz > 0.0;
        let confirm_ok = p.estimator.confirm_s >= 0.0 && p.estimator.confirm_s.is_finite();
        if !jump_ok || !confirm_ok {
            return Err(bad(
                "estimator.jump_hz/confirm_s",
                "jump_hz must be > 0 and confirm_s ≥ 0".into(),
            ));
        }
        if p.estimator.update_every == 0 {
            return Err(bad("estimator.update_every", "must be ≥ 1".into()));
        }
        if p.safety.sample_seq_state.is_empty() {
            return Err(bad(
                "safety.sample_seq_state",
                "a validity handle is required: the driver's sample counter".into(),
            ));
        }
        if !(p.safety.saturation_backoff_s >= 0.0 && p.safety.saturation_backoff_s.is_finite()) {
            return Err(bad("safety.saturation_backoff_s", "must be ≥ 0".into()));
        }
        let sdft = DampedSdft::new(
            p.estimator.window_samples,
            p.estimator.damping_r,
            f.inputs.len(),
            f.ts_s,
            p.estimator.band_hz,
        )
        .map_err(|e| bad("estimator", e.to_string()))?;
        let mut law = LpvLaw::new(f);
        if let Some(l) = p.force_limit_n {
            if !(l > 0.0 && l <= f.force_limit_n) {
                return Err(bad(
                    "force_limit_n",
                    format!(
                        "{l} N: must be > 0 and at most the file's {} N",
                        f.force_limit_n
                    ),
                ));
            }
            law.set_limit(l);
        }
        let mut state_names: Vec<&'static str> = f.inputs.iter().map(|s| intern(s)).collect();
        let slot = |name: &str, names: &mut Vec<&'static str>| -> usize {
            if let Some(i) = names.iter().position(|n| *n == name) {
                return i;
            }
            names.push(intern(name));
            names.len() - 1
        };
        let idx_seq = slot(&p.safety.sample_seq_state, &mut state_names);
        let idx_sensor_sat = (!p.safety.sensor_saturated_state.is_empty())
            .then(|| slot(&p.safety.sensor_saturated_state, &mut state_names));
        let idx_act_safe = (!p.safety.actuator_safe_state.is_empty())
            .then(|| slot(&p.safety.actuator_safe_state, &mut state_names));
        let theta_of = |rho: f64| -2.0 * (2.0 * PI * rho * f.ts_s).cos();
        let [rho_lo, rho_hi] = f.rho_interval_hz;
        // dθ/dρ at ρ̄, per Hz.
        let c = 4.0 * PI * f.ts_s * (2.0 * PI * f.rho_bar_hz * f.ts_s).sin();
        let k_radius = f.k_spectral_radius();
        // An unstable K is never passed through a loop gain below 1 (module doc).
        let ramp_cycles = if k_radius < 1.0 {
            (p.ramp_s / f.ts_s).round() as u32
        } else {
            0
        };
        Ok(MividaLpvController {
            command_names: f.outputs.iter().map(|s| intern(s)).collect(),
            state_names,
            n_in: f.inputs.len(),
            idx_seq,
            idx_sensor_sat,
            idx_act_safe,
            ts_s: f.ts_s,
            theta_lo: theta_of(rho_lo),
            theta_hi: theta_of(rho_hi),
            rho_lo,
            rho_hi,
            dtheta_max: if p.estimator.rate_limit {
                c * f.rate_bound_hz
            } else {
                f64::INFINITY
            },
            open_loop_s: p.open_loop_s,
            ramp_cycles,
            k_radius,
            est: p.estimator.clone(),
            safety: p.safety.clone(),
            backoff_cycles: (p.safety.saturation_backoff_s / f.ts_s).round() as u64,
            sdft,
            law,
            mode: Mode::OpenLoop,
            k: 0,
            theta: theta_of(f.rho_bar_hz),
            rho_raw: f64::NAN,
            rho_used: f64::NAN,
            last_seq: f64::NAN,
            stale_run: 0,
            fresh_run: 0,
            clamp_run: 0,
            ramp_k: 0,
            backoff_until: 0,
            since_update: 0,
            jump_run: 0,
            confirm_cycles: (p.estimator.confirm_s / f.ts_s).round() as u32,
            a: vec![0.0; f.inputs.len()],
            force: vec![0.0; f.outputs.len()],
            counters: Counters::default(),
            tet: TetStats::new(),
            trace: None,
        })
    }

    /// Trace ρ̂ per cycle into `trace` (allocated by the caller, before the run).
    pub fn with_trace(mut self, trace: Arc<LpvTrace>) -> Self {
        self.trace = Some(trace);
        self
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// θ(k) in use.
    pub fn theta(&self) -> f64 {
        self.theta
    }

    /// The scheduled frequency ρ̂ = acos(−θ/2)/(2π Ts), Hz.
    pub fn rho_hat_hz(&self) -> f64 {
        (-0.5 * self.theta).clamp(-1.0, 1.0).acos() / (2.0 * PI * self.ts_s)
    }

    /// The estimator on one fresh sample.
    fn estimate(&mut self) {
        self.sdft.push(&self.a);
        self.since_update += 1;
        if self.since_update < self.est.update_every {
            return;
        }
        self.since_update = 0;
        let mut accept = false;
        if let Some(p) = self.sdft.peak() {
            if p.amplitude >= self.est.min_amplitude_mps2 && p.frequency_hz.is_finite() {
                self.rho_raw = p.frequency_hz;
                // A jump must persist for confirm_s before it is scheduled.
                if (p.frequency_hz - self.rho_used).abs() > self.est.jump_hz {
                    self.jump_run = self.jump_run.saturating_add(self.est.update_every);
                    accept = self.jump_run >= self.confirm_cycles;
                } else {
                    self.jump_run = 0;
                    accept = true;
                }
            }
        }
        if accept {
            self.rho_used = self.rho_raw;
            self.jump_run = 0;
        }
        if self.rho_used.is_finite() {
            let rho = self.rho_used.clamp(self.rho_lo, self.rho_hi);
            let target = -2.0 * (2.0 * PI * rho * self.ts_s).cos();
            let step = (target - self.theta).clamp(-self.dtheta_max, self.dtheta_max);
            let (lo, hi) = if self.theta_lo <= self.theta_hi {
                (self.theta_lo, self.theta_hi)
            } else {
                (self.theta_hi, self.theta_lo)
            };
            self.theta = (self.theta + step).clamp(lo, hi);
        }
    }

    fn zero_force(&mut self) {
        self.force.iter_mut().for_each(|f| *f = 0.0);
    }

    /// Start (or restart) closing the loop from rest.
    fn begin_ramp(&mut self) {
        self.law.reset();
        self.ramp_k = 0;
        self.clamp_run = 0;
        self.mode = if self.ramp_cycles == 0 {
            Mode::Closed
        } else {
            Mode::Ramping
        };
    }

    fn cycle(&mut self, t_s: f64, state: &[f64]) {
        let mut valid = true;
        for c in 0..self.n_in {
            let v = state.get(c).copied().unwrap_or(f64::NAN);
            valid &= v.is_finite();
            self.a[c] = v;
        }
        let seq = state.get(self.idx_seq).copied().unwrap_or(f64::NAN);
        let fresh_frame = seq.is_finite() && seq != self.last_seq;
        if seq.is_finite() {
            self.last_seq = seq;
        }
        let flag = |i: Option<usize>| i.and_then(|i| state.get(i)).is_some_and(|v| *v >= 0.5);
        valid &= !flag(self.idx_sensor_sat) && !flag(self.idx_act_safe);
        let fresh = fresh_frame && valid;
        if fresh_frame && !valid {
            self.counters.invalid_samples += 1;
        }
        if fresh {
            self.estimate();
            self.stale_run = 0;
            self.fresh_run = self.fresh_run.saturating_add(1);
        } else {
            self.stale_run = self.stale_run.saturating_add(1);
            self.fresh_run = 0;
        }

        // Mode transitions that do not depend on the law's output.
        match self.mode {
            Mode::OpenLoop => {
                if t_s >= self.open_loop_s && fresh {
                    self.begin_ramp();
                }
            }
            Mode::Ramping | Mode::Closed | Mode::Hold => {
                if !fresh {
                    if self.stale_run > self.safety.stale_hold_cycles {
                        self.law.reset();
                        self.counters.stale_resets += 1;
                        self.mode = Mode::Recovering;
                    } else if self.mode != Mode::Hold {
                        self.mode = Mode::Hold;
                    }
                } else if self.mode == Mode::Hold {
                    // Resume where the held states left off.
                    self.mode = if self.ramp_k < self.ramp_cycles {
                        Mode::Ramping
                    } else {
                        Mode::Closed
                    };
                }
            }
            Mode::Recovering => {
                if self.fresh_run >= self.safety.resume_fresh_cycles.max(1) {
                    self.begin_ramp();
                }
            }
            Mode::Backoff => {
                if self.k >= self.backoff_until && fresh {
                    self.begin_ramp();
                }
            }
            Mode::Off => {}
        }

        match self.mode {
            Mode::Ramping | Mode::Closed => {
                let gain = if self.mode == Mode::Ramping {
                    let g = 0.5 * (1.0 - (PI * self.ramp_k as f64 / self.ramp_cycles as f64).cos());
                    self.ramp_k += 1;
                    if self.ramp_k >= self.ramp_cycles {
                        self.mode = Mode::Closed;
                    }
                    g
                } else {
                    1.0
                };
                let clamped = self.law.step(self.theta, &self.a, gain, &mut self.force);
                self.counters.closed_cycles += 1;
                if clamped {
                    self.counters.clamped_cycles += 1;
                    self.clamp_run += 1;
                } else {
                    self.clamp_run = 0;
                }
                let runaway = !self.law.is_finite() || self.force.iter().any(|f| !f.is_finite());
                if runaway || self.clamp_run > self.safety.max_saturated_cycles {
                    self.counters.episodes += 1;
                    self.law.reset();
                    self.zero_force();
                    self.clamp_run = 0;
                    if self.counters.episodes >= self.safety.max_saturation_episodes.max(1) {
                        self.mode = Mode::Off;
                    } else {
                        self.mode = Mode::Backoff;
                        self.backoff_until = self.k + self.backoff_cycles;
                    }
                }
            }
            Mode::Hold => {
                self.counters.hold_cycles += 1;
                self.zero_force();
            }
            Mode::OpenLoop | Mode::Recovering | Mode::Backoff | Mode::Off => self.zero_force(),
        }
        self.k += 1;
        if let Some(tr) = &self.trace {
            tr.push(t_s, self.rho_hat_hz(), self.rho_raw, self.mode);
        }
    }
}

impl Controller for MividaLpvController {
    fn name(&self) -> &str {
        "mivida_lpv"
    }
    fn state_names(&self) -> &[&'static str] {
        &self.state_names
    }
    fn command_names(&self) -> &[&'static str] {
        &self.command_names
    }
    fn reference_names(&self) -> &[&'static str] {
        &[]
    }
    fn start(&mut self) {
        self.mode = Mode::OpenLoop;
        self.law.reset();
        self.sdft.reset();
        self.k = 0;
    }
    fn process(&mut self, t_s: f64, _reference: &[f64], state: &[f64], commands: &mut [f64]) {
        let t0 = Instant::now();
        self.cycle(t_s, state);
        for (c, f) in commands.iter_mut().zip(&self.force) {
            *c = *f;
        }
        self.tet.add(t0.elapsed().as_nanos() as u64);
    }
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        let c = &self.counters;
        vec![
            (
                "lpv_tet_mean_us",
                if self.tet.n > 0 {
                    self.tet.sum_ns as f64 / self.tet.n as f64 * 1e-3
                } else {
                    0.0
                },
            ),
            ("lpv_tet_p99_us", self.tet.quantile_us(0.99)),
            ("lpv_tet_max_us", self.tet.max_ns as f64 * 1e-3),
            ("lpv_closed_cycles", c.closed_cycles as f64),
            ("lpv_hold_cycles", c.hold_cycles as f64),
            ("lpv_stale_resets", c.stale_resets as f64),
            ("lpv_clamped_cycles", c.clamped_cycles as f64),
            ("lpv_saturation_episodes", f64::from(c.episodes)),
            ("lpv_invalid_samples", c.invalid_samples as f64),
            ("lpv_off", if self.mode == Mode::Off { 1.0 } else { 0.0 }),
            ("lpv_rho_hat_final_hz", self.rho_hat_hz()),
            ("lpv_k_spectral_radius", self.k_radius),
            ("lpv_ramp_cycles", f64::from(self.ramp_cycles)),
        ]
    }
}
