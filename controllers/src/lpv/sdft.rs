//! The scheduling-parameter estimator of section IV-B: a sliding DFT on the
//! measured output y, its strongest peak, refined between bins.
//!
//! # Form
//!
//! The paper's recursion 𝒴ₙ(k) = e^{j2πn/N}(𝒴ₙ(k−1) + y(k) − y(k−N)) has its
//! poles on the unit circle, so rounding errors accumulate without bound in
//! floating point. This is the damped form of Jacobsen & Lyons ("An update to
//! the sliding DFT", IEEE SPM 21(1), 2004):
//!
//! ```text
//! Sₙ(k) = e^{j2πn/N} · ( r·Sₙ(k−1) − r^N·y(k−N) + y(k) )        0 < r < 1
//!       = Σ_{m=0}^{N−1} r^m y(k−m) e^{j2πn(m+1)/N}
//! ```
//!
//! i.e. the DFT of the last N samples (the oldest at index 0) under the
//! one-sided window r^m: its poles are at radius r, errors decay as r^k.
//! Only the bins of the search band (plus one guard bin each side) are kept.
//!
//! # Peak and refinement
//!
//! Per sample the bins' power is summed over the channels, P(n) = Σ_c |S_{c,n}|²,
//! and its largest interior bin n* (a true local maximum: at the band's edge
//! it must also beat the guard bin outside) is refined with Jacobsen's three-bin
//! estimator per channel, δ_c = −Re[(S_{n+1} − S_{n−1}) / (2S_n − S_{n−1} − S_{n+1})],
//! averaged with weights |S_{c,n*}|², with Candan's factor tan(π/N)/(π/N):
//! ρ̂ = (n* + δ)/(N Ts). Everything is allocated at construction; [`DampedSdft::push`]
//! and [`DampedSdft::peak`] never allocate.

use std::f64::consts::PI;

/// Why an estimator could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SdftError {
    /// A parameter is out of range (field named).
    #[error("estimator.{field}: {message}")]
    Bad {
        /// The parameter.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// The estimator's interpolated strongest peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Refined frequency ρ̂, Hz.
    pub frequency_hz: f64,
    /// Amplitude of the sinusoid behind it, estimated from the strongest
    /// channel's bin (unit of the input, e.g. m/s²; exact for a sinusoid on a
    /// bin centre).
    pub amplitude: f64,
}

/// A damped sliding DFT over `channels` signals, bins of one frequency band.
#[derive(Debug, Clone)]
pub struct DampedSdft {
    n: usize,
    channels: usize,
    ts_s: f64,
    /// First kept bin (a guard bin below the band).
    k0: usize,
    /// Number of kept bins.
    nb: usize,
    r: f64,
    r_n: f64,
    /// Σ_{m<N} r^m: the window's gain at a bin centre.
    window_gain: f64,
    tw_re: Vec<f64>,
    tw_im: Vec<f64>,
    /// S per channel and kept bin: index c·nb + b.
    s_re: Vec<f64>,
    s_im: Vec<f64>,
    /// The last N samples per channel: ring, index c·n + pos.
    buf: Vec<f64>,
    pos: usize,
    /// Samples pushed (saturates at N: the window is full).
    filled: usize,
    candan: f64,
}

impl DampedSdft {
    /// An N-point damped SDFT with damping `r` over `channels` signals sampled
    /// every `ts_s` s, keeping the bins of `band_hz` = [lo, hi] (Hz, inside
    /// (0, Nyquist), at least three bins wide).
    pub fn new(
        window: usize,
        r: f64,
        channels: usize,
        ts_s: f64,
        band_hz: [f64; 2],
    ) -> Result<Self, SdftError> {
        let bad = |field: &'static str, message: String| SdftError::Bad { field, message };
        if !(8..=1 << 16).contains(&window) {
            return Err(bad(
                "window_samples",
                format!("{window}: must be within 8..65536"),
            ));
        }
        if !(r > 0.0 && r < 1.0) {
            return Err(bad("damping_r", format!("{r}: must be in (0, 1)")));
        }
        if channels == 0 {
            return Err(bad("channels", "no input channel".into()));
        }
        if !(ts_s > 0.0 && ts_s.is_finite()) {
            return Err(bad("ts_s", format!("{ts_s}: must be > 0")));
        }
        let df = 1.0 / (window as f64 * ts_s);
        let nyq = 0.5 / ts_s;
        if !(band_hz[0] > 0.0 && band_hz[0] < band_hz[1] && band_hz[1] < nyq) {
            return Err(bad(
                "band_hz",
                format!("{band_hz:?}: need 0 < lo < hi < {nyq} Hz"),
            ));
        }
        let lo = (band_hz[0] / df).floor().max(1.0) as usize;
        let hi = ((band_hz[1] / df).ceil() as usize).min(window / 2 - 1);
        if hi < lo + 2 {
            return Err(bad(
                "band_hz",
                format!("{band_hz:?} holds fewer than three bins of {df} Hz"),
            ));
        }
        let k0 = lo - 1;
        let nb = hi + 1 - k0 + 1;
        let (tw_re, tw_im): (Vec<f64>, Vec<f64>) = (0..nb)
            .map(|b| {
                let w = 2.0 * PI * (k0 + b) as f64 / window as f64;
                (w.cos(), w.sin())
            })
            .unzip();
        let window_gain = (1.0 - r.powi(window as i32)) / (1.0 - r);
        let x = PI / window as f64;
        Ok(DampedSdft {
            n: window,
            channels,
            ts_s,
            k0,
            nb,
            r,
            r_n: r.powi(window as i32),
            window_gain,
            tw_re,
            tw_im,
            s_re: vec![0.0; channels * nb],
            s_im: vec![0.0; channels * nb],
            buf: vec![0.0; channels * window],
            pos: 0,
            filled: 0,
            candan: x.tan() / x,
        })
    }

    /// Bin spacing 1/(N Ts), Hz.
    pub fn bin_hz(&self) -> f64 {
        1.0 / (self.n as f64 * self.ts_s)
    }

    /// The window holds N samples.
    pub fn is_full(&self) -> bool {
        self.filled >= self.n
    }

    /// Forget everything (zero bins and window).
    pub fn reset(&mut self) {
        self.s_re.iter_mut().for_each(|v| *v = 0.0);
        self.s_im.iter_mut().for_each(|v| *v = 0.0);
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
        self.filled = 0;
    }

    /// One sample per channel (`y.len()` ≥ channels; extra entries ignored).
    pub fn push(&mut self, y: &[f64]) {
        let (n, nb) = (self.n, self.nb);
        for c in 0..self.channels {
            let x = y.get(c).copied().unwrap_or(0.0);
            let slot = c * n + self.pos;
            let old = self.buf[slot];
            self.buf[slot] = x;
            let d = x - self.r_n * old;
            let sr = &mut self.s_re[c * nb..(c + 1) * nb];
            let si = &mut self.s_im[c * nb..(c + 1) * nb];
            for b in 0..nb {
                let a = self.r * sr[b] + d;
                let bi = self.r * si[b];
                sr[b] = self.tw_re[b] * a - self.tw_im[b] * bi;
                si[b] = self.tw_re[b] * bi + self.tw_im[b] * a;
            }
        }
        self.pos = (self.pos + 1) % n;
        if self.filled < n {
            self.filled += 1;
        }
    }

    /// The strongest peak of the band, refined between bins; `None` before the
    /// window is full or when every bin is zero.
    pub fn peak(&self) -> Option<Peak> {
        if !self.is_full() {
            return None;
        }
        let nb = self.nb;
        let mut best = 0usize;
        let mut best_p = 0.0;
        for b in 1..nb - 1 {
            let mut p = 0.0;
            for c in 0..self.channels {
                let i = c * nb + b;
                p += self.s_re[i] * self.s_re[i] + self.s_im[i] * self.s_im[i];
            }
            if p > best_p {
                best_p = p;
                best = b;
            }
        }
        if best == 0 || best_p <= 0.0 || !best_p.is_finite() {
            return None;
        }
        // A peak at the band's edge must be a true local maximum: a hump
        // outside the band (rising into the guard bin) is no estimate.
        let power = |b: usize| -> f64 {
            (0..self.channels)
                .map(|c| {
                    let i = c * nb + b;
                    self.s_re[i] * self.s_re[i] + self.s_im[i] * self.s_im[i]
                })
                .sum()
        };
        if (best == 1 && power(0) >= best_p) || (best == nb - 2 && power(nb - 1) >= best_p) {
            return None;
        }
        let (mut num, mut den, mut amp2) = (0.0, 0.0, 0.0_f64);
        for c in 0..self.channels {
            let i = c * nb + best;
            let (lr, li) = (self.s_re[i - 1], self.s_im[i - 1]);
            let (mr, mi) = (self.s_re[i], self.s_im[i]);
            let (hr, hi) = (self.s_re[i + 1], self.s_im[i + 1]);
            let w = mr * mr + mi * mi;
            amp2 = amp2.max(w);
            // δ = −Re[(H − L) / (2M − L − H)]
            let (ar, ai) = (hr - lr, hi - li);
            let (br, bi) = (2.0 * mr - lr - hr, 2.0 * mi - li - hi);
            let bb = br * br + bi * bi;
            if bb > 0.0 && w > 0.0 {
                let delta = -(ar * br + ai * bi) / bb;
                num += w * delta.clamp(-0.5, 0.5);
                den += w;
            }
        }
        let delta = if den > 0.0 {
            (self.candan * num / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let k = (self.k0 + best) as f64 + delta;
        Some(Peak {
            frequency_hz: k * self.bin_hz(),
            amplitude: 2.0 * amp2.sqrt() / self.window_gain,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_equal_the_direct_dft_of_the_window() {
        let (n, ts) = (64, 1e-3);
        let r = 0.999;
        let mut s = DampedSdft::new(n, r, 1, ts, [100.0, 300.0]).unwrap();
        let y: Vec<f64> = (0..500)
            .map(|k| ((k * 37 % 101) as f64 - 50.0) / 7.0)
            .collect();
        for v in &y {
            s.push(&[*v]);
        }
        let last = y.len() - 1;
        for b in 0..s.nb {
            let kb = (s.k0 + b) as f64;
            let (mut re, mut im) = (0.0, 0.0);
            for m in 0..n {
                let w = 2.0 * PI * kb * (m + 1) as f64 / n as f64;
                let a = r.powi(m as i32) * y[last - m];
                re += a * w.cos();
                im += a * w.sin();
            }
            assert!((s.s_re[b] - re).abs() < 1e-9 && (s.s_im[b] - im).abs() < 1e-9);
        }
    }
}
