//! The data-only stabilisation check: the generalised Nyquist criterion on
//! FRF data for a frozen θ.
//!
//! The loop closes as a → K → N(θ) → −u ([`super::closed_loop`]), so the
//! return difference is I + L, L(z) = P(z)·K(z)·N(z, θ) (N scalar). For any
//! realisation of the loop (P strictly proper: the bus delay),
//!
//!   det(I + L(z)) = det(zI − A_cl) / det(zI − A_ol),
//!
//! and the argument principle on the unit circle (z = e^{jω}, ω from 0 to
//! 2π, counter-clockwise) gives the winding number of det(I + L) round 0
//!
//!   W = #zeros inside − #poles inside = P_ol − Z_cl,
//!
//! P_ol = open-loop poles on or outside the circle (P stable by assumption:
//! the premise for K_c = 0; N's poles have modulus β < 1 for
//! |θ| < 2; K's are the roots of det(zⁿY(z)), [`super::Controller::pole_moduli`]),
//! Z_cl = closed-loop poles on or outside it. Stable ⟺ Z_cl = P_ol − W = 0.
//! The data are real systems, so f(e^{−jω}) = conj f(e^{jω}) and W is twice
//! the phase change of f on [0, π] over 2π.
//!
//! The data cover [f_lo, f_hi] only. Outside it the count assumes the loop
//! is small, σ̄(L) ≤ `edge_gain_max` < 1/2 there (checked at the band edges,
//! refused otherwise): then every eigenvalue of I + L is within 1/2 of 1,
//! |arg det(I + L)| < 3·asin(1/2) = π/2, so f cannot wind outside the band,
//! f(1), f(−1) > 0, and the unobserved ends contribute the principal phase
//! to the positive real axis.
//!
//! Closing the ends with the data (`edge_hold_hz`): an identification grid
//! usually ends one line short of DC and of Nyquist (lines 1 … N/2 − 1), and a
//! high-order K can keep σ̄(L) > 1/2 up to Nyquist (the order-40 MIVIDA
//! design: 1.9 at 499.75 Hz), which the assumption above refuses. When the
//! unobserved end is no wider than `edge_hold_hz` (set it to the data's line
//! spacing: the trust already put in interpolating between lines), the walk
//! continues to ω = 0 / π with the edge line held (`p_at` clamps to the data
//! range), K and N exact; there f is real for a real system, so the held
//! value must lie within `edge_off_axis_max_rad` of the real axis (refused
//! otherwise) and its deviation is taken off: the phase change is then
//! measured between two points on the real axis, either side of 0.
//!
//! Grid resolution: a winding missed between two grid points is exactly the
//! failure the issue describes (a grid LMI met, the loop unstable). Between
//! neighbours whose phase of f differs by more than `max_phase_step_rad`
//! the interval is bisected (data interpolated between lines, K and N
//! exact) up to `max_depth` times; if the step is still too large, or |f|
//! is below `min_abs_det` (f near 0: marginal), the count is refused.

use super::{CMat, Controller, LpvError, Notch};

/// Parameters of the count.
#[derive(Debug, Clone, Copy)]
pub struct NyquistConfig {
    /// Largest accepted phase step of det(I + L) between neighbours, rad.
    pub max_phase_step_rad: f64,
    /// Bisections of one grid interval at most.
    pub max_depth: usize,
    /// Largest σ̄(L) accepted at the band edges (< 1/2, module doc).
    pub edge_gain_max: f64,
    /// Smallest |det(I + L)| accepted on the contour.
    pub min_abs_det: f64,
    /// Largest angle off the real axis accepted for det(I + L) at ω = 0 / π
    /// with the edge line held (`edge_hold_hz`), rad (< π/2: the nearest
    /// real direction is then unambiguous).
    pub edge_off_axis_max_rad: f64,
    /// An unobserved end band (0 … f_lo, f_hi … 1/(2Ts)) at most this wide,
    /// Hz, is closed with the edge line held instead of assumed small
    /// (module doc); 0: never (the σ̄(L) ≤ `edge_gain_max` assumption).
    pub edge_hold_hz: f64,
}

impl Default for NyquistConfig {
    fn default() -> Self {
        NyquistConfig {
            // π/4 missed a whole turn between two samples on the emulator's
            // model (tests/tests/mivida_nyquist.rs: K = 0.01/(1 − 1.02z⁻¹)·I,
            // ρ = 80 Hz, on the exact FRF as on 0.25 Hz lines): a step's
            // principal value cannot tell s from s ± 2π.
            max_phase_step_rad: 0.1,
            max_depth: 24,
            edge_gain_max: 0.45,
            min_abs_det: 1e-9,
            edge_off_axis_max_rad: std::f64::consts::FRAC_PI_4,
            edge_hold_hz: 0.0,
        }
    }
}

/// The count for one frozen θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NyquistCount {
    /// ρ of the frozen θ, Hz.
    pub rho_hz: f64,
    /// Winding number W of det(I + L) round 0, whole circle, counter-clockwise.
    pub winding: i64,
    /// Open-loop poles on or outside the unit circle (K's; P and N stable).
    pub open_loop_unstable: usize,
    /// Z = P_ol − W: closed-loop poles on or outside the circle.
    pub closed_loop_unstable: i64,
    /// Frequencies evaluated (grid plus refinement).
    pub n_evaluated: usize,
    /// σ̄(L) at the two band edges.
    pub edge_gain: [f64; 2],
    /// Whether each end (DC, Nyquist) was closed with the edge line held
    /// (`edge_hold_hz`) rather than by the small-loop assumption.
    pub edge_held: [bool; 2],
}

impl NyquistCount {
    /// Z = 0.
    pub fn stable(&self) -> bool {
        self.closed_loop_unstable == 0
    }
}

/// σ̄ of a complex matrix.
fn sigma_max(m: &CMat) -> f64 {
    m.singular_values().iter().fold(0.0f64, |a, &b| a.max(b))
}

/// The generalised Nyquist count at frozen θ = θ(ρ). `p_at(f_hz)`: the
/// plant's FRF at f (the identified data, interpolated; same units as `k`),
/// `grid_hz`: increasing frequencies on the data band, `ts_s` the sample time.
pub fn nyquist_count(
    notch: &Notch,
    rho_hz: f64,
    k: &Controller,
    p_at: &dyn Fn(f64) -> CMat,
    grid_hz: &[f64],
    cfg: &NyquistConfig,
) -> Result<NyquistCount, LpvError> {
    if grid_hz.len() < 2 || grid_hz.windows(2).any(|w| w[1] <= w[0]) {
        return Err(LpvError::Input(
            "Nyquist count: the grid needs ≥ 2 increasing frequencies".into(),
        ));
    }
    let theta = notch.theta(rho_hz);
    let m = k.size();
    let om = |f: f64| 2.0 * std::f64::consts::PI * f * notch.ts_s;
    let loop_at = |f: f64| -> Result<CMat, LpvError> {
        let w = om(f);
        let kk = k
            .k_at(w)
            .ok_or_else(|| LpvError::Design(format!("Nyquist count: Y singular at {f} Hz")))?;
        Ok(p_at(f) * kk * notch.n_at(w, theta))
    };
    let det_at = |f: f64| -> Result<super::C64, LpvError> {
        let l = loop_at(f)?;
        let d = (CMat::identity(m, m) + l).determinant();
        if d.norm().is_nan() || d.norm() < cfg.min_abs_det {
            return Err(LpvError::Design(format!(
                "Nyquist count refused: |det(I + L)| = {:.2e} at {f} Hz (ρ = {rho_hz} Hz): the loop is marginal there",
                d.norm()
            )));
        }
        Ok(d)
    };
    let (f_lo, f_hi) = (grid_hz[0], grid_hz[grid_hz.len() - 1]);
    let f_nyq = 0.5 / notch.ts_s;
    let edge_held = [
        f_lo > 0.0 && f_lo <= cfg.edge_hold_hz,
        f_hi < f_nyq && f_nyq - f_hi <= cfg.edge_hold_hz,
    ];
    let edge_gain = [sigma_max(&loop_at(f_lo)?), sigma_max(&loop_at(f_hi)?)];
    if edge_gain
        .iter()
        .zip(edge_held)
        .any(|(&g, held)| !held && (g.is_nan() || g > cfg.edge_gain_max))
    {
        return Err(LpvError::Design(format!(
            "Nyquist count refused: σ̄(L) = {:.3} / {:.3} at the band edges {f_lo} / {f_hi} Hz exceeds {} (the data do not close the contour)",
            edge_gain[0], edge_gain[1], cfg.edge_gain_max
        )));
    }
    // A held end: f there must be (nearly) real; its angle off the real axis.
    let off_axis = |d: super::C64, f: f64| -> Result<f64, LpvError> {
        let dev = if d.re >= 0.0 { d.arg() } else { (-d).arg() };
        if dev.abs() > cfg.edge_off_axis_max_rad {
            return Err(LpvError::Design(format!(
                "Nyquist count refused: det(I + L) with the edge line held is {dev:.3} rad off the real axis at {f} Hz (ρ = {rho_hz} Hz): the gap to the data is too wide"
            )));
        }
        Ok(dev)
    };
    let mut walk: Vec<f64> = Vec::with_capacity(grid_hz.len() + 2);
    if edge_held[0] {
        walk.push(0.0);
    }
    walk.extend_from_slice(grid_hz);
    if edge_held[1] {
        walk.push(f_nyq);
    }
    let mut n_eval = 0usize;
    // Phase: from ω = 0 (f(1) > 0, phase 0) to f_lo: the principal phase;
    // or from the held f(1) on the real axis.
    let mut d_prev = det_at(walk[0])?;
    n_eval += 1;
    let mut phase = if edge_held[0] {
        off_axis(d_prev, 0.0)?
    } else {
        d_prev.arg()
    };
    for w in walk.windows(2) {
        // Walk [w0, w1], bisecting where the phase step is too large.
        let mut stack = vec![(w[1], 0usize)];
        let mut f_prev = w[0];
        while let Some(&(f_next, depth)) = stack.last() {
            let d_next = det_at(f_next)?;
            n_eval += 1;
            let step = (d_next / d_prev).arg();
            if step.abs() > cfg.max_phase_step_rad {
                if depth >= cfg.max_depth {
                    return Err(LpvError::Design(format!(
                        "Nyquist count refused: the phase of det(I + L) steps {step:.3} rad between {f_prev} and {f_next} Hz after {depth} bisections (ρ = {rho_hz} Hz)"
                    )));
                }
                // Both halves of [f_prev, f_next] are one level deeper.
                if let Some(top) = stack.last_mut() {
                    top.1 = depth + 1;
                }
                stack.push((0.5 * (f_prev + f_next), depth + 1));
                continue;
            }
            phase += step;
            d_prev = d_next;
            f_prev = f_next;
            stack.pop();
        }
    }
    // From f_hi to ω = π (f(−1) > 0): back to the positive real axis; or
    // the held f(−1)'s small angle off the real axis taken off.
    phase -= if edge_held[1] {
        off_axis(d_prev, f_nyq)?
    } else {
        d_prev.arg()
    };
    let half_turns = phase / std::f64::consts::PI;
    let winding = half_turns.round() as i64;
    if (half_turns - winding as f64).abs() > 1e-6 {
        return Err(LpvError::Design(format!(
            "Nyquist count: phase change {phase} rad is not a multiple of π"
        )));
    }
    let poles = k.pole_moduli();
    if poles.iter().any(|r| !r.is_finite()) {
        return Err(LpvError::Design(
            "Nyquist count refused: K's poles could not be computed".into(),
        ));
    }
    let open_loop_unstable = poles.iter().filter(|&&r| r >= 1.0).count();
    Ok(NyquistCount {
        rho_hz,
        winding,
        open_loop_unstable,
        closed_loop_unstable: open_loop_unstable as i64 - winding,
        n_evaluated: n_eval,
        edge_gain,
        edge_held,
    })
}

/// Frozen θ at `count` values of ρ evenly spaced on `rho_hz` (as
/// [`super::DiscreteStateSpace::frozen_sweep`]).
pub fn nyquist_sweep(
    notch: &Notch,
    rho_hz: [f64; 2],
    count: usize,
    k: &Controller,
    p_at: &dyn Fn(f64) -> CMat,
    grid_hz: &[f64],
    cfg: &NyquistConfig,
) -> Result<Vec<NyquistCount>, LpvError> {
    let count = count.max(2);
    (0..count)
        .map(|i| {
            let rho = rho_hz[0] + (rho_hz[1] - rho_hz[0]) * i as f64 / (count - 1) as f64;
            nyquist_count(notch, rho, k, p_at, grid_hz, cfg)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lpv::closed_loop::DiscreteStateSpace;
    use crate::lpv::C64;
    use nalgebra::DMatrix;

    /// A stable 2×2 stand-in: two lightly damped modes, mixed, one sample of
    /// delay (strictly proper).
    fn plant() -> DiscreteStateSpace {
        let ts = 1e-3;
        let mut a = DMatrix::zeros(6, 6);
        let mut b = DMatrix::zeros(6, 2);
        let mut c = DMatrix::zeros(2, 6);
        for (i, (f, r)) in [(25.0, 0.99), (61.0, 0.995)].iter().enumerate() {
            let th = 2.0 * std::f64::consts::PI * f * ts;
            let o = 2 * i;
            a[(o, o)] = r * th.cos();
            a[(o, o + 1)] = -r * th.sin();
            a[(o + 1, o)] = r * th.sin();
            a[(o + 1, o + 1)] = r * th.cos();
            // delay states 4, 5 feed the modes
            b[(4 + i, i)] = 1.0;
            a[(o, 4 + i)] = 0.02;
            c[(i, o + 1)] = 1.0;
        }
        c[(0, 3)] = 0.3;
        c[(1, 1)] = -0.2;
        DiscreteStateSpace { a, b, c }
    }

    fn frf(ss: &DiscreteStateSpace, f: f64, ts: f64) -> CMat {
        let z = C64::from_polar(1.0, 2.0 * std::f64::consts::PI * f * ts);
        let n = ss.a.nrows();
        let a = ss.a.map(|v| C64::new(v, 0.0));
        let zi = CMat::identity(n, n) * z - a;
        let x = zi.lu().solve(&ss.b.map(|v| C64::new(v, 0.0))).unwrap();
        ss.c.map(|v| C64::new(v, 0.0)) * x
    }

    fn eig_unstable(ss: &DiscreteStateSpace, k: &Controller, notch: &Notch, rho: f64) -> i64 {
        crate::lpv::eig::eigenvalues(&ss.closed_loop(k, notch, notch.theta(rho)).unwrap())
            .unwrap()
            .iter()
            .filter(|l| l.norm() >= 1.0)
            .count() as i64
    }

    /// N at ρ̄ = 60 Hz, β = 0.997, 1 kHz.
    fn notch60() -> Notch {
        Notch {
            beta: 0.997,
            rho_bar_hz: 60.0,
            ts_s: 1e-3,
        }
    }

    /// (g, pole, ρ, K) for K = g·I (stable) and K = g/(1 − 1.05z⁻¹)·I (one
    /// unstable pole per channel), each gain, at ρ = 45, 60, 75 Hz.
    fn gain_cases(gains: &[f64]) -> Vec<(f64, f64, f64, Controller)> {
        let mut out = Vec::new();
        for pole in [0.0, 1.05] {
            for &g in gains {
                let mut k = Controller::zero(2, 1);
                k.x[0] = DMatrix::identity(2, 2) * g;
                k.y[1] = DMatrix::identity(2, 2) * (-pole);
                for rho in [45.0, 60.0, 75.0] {
                    out.push((g, pole, rho, k.clone()));
                }
            }
        }
        out
    }

    #[test]
    fn nyquist_count_agrees_with_closed_loop_eigenvalues() {
        let ts = 1e-3;
        let ss = plant();
        let notch = notch60();
        let grid: Vec<f64> = (1..500).map(|f| f as f64).collect();
        let p_at = |f: f64| frf(&ss, f, ts);
        let cfg = NyquistConfig::default();
        let mut seen_unstable = false;
        let mut seen_stable = false;
        for (g, pole, rho, k) in gain_cases(&[1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2]) {
            let z_eig = eig_unstable(&ss, &k, &notch, rho);
            match nyquist_count(&notch, rho, &k, &p_at, &grid, &cfg) {
                Ok(n) => {
                    assert_eq!(
                        n.closed_loop_unstable, z_eig,
                        "g {g}, pole {pole}, ρ {rho}: Nyquist {n:?}, eigenvalues {z_eig}"
                    );
                    seen_unstable |= z_eig > 0;
                    seen_stable |= z_eig == 0;
                }
                // Refusing is allowed only for a loop too large at
                // the band edges; it must never happen for small g.
                Err(e) => assert!(g > 1e-3, "g {g}: {e}"),
            }
        }
        assert!(seen_unstable && seen_stable, "both verdicts exercised");
    }

    #[test]
    fn held_edges_count_the_loops_the_small_loop_assumption_refuses() {
        let ts = 1e-3;
        let ss = plant();
        let notch = notch60();
        // The data's lines 1 … 499 Hz; p_at holds the edge lines outside
        // them, as DesignData::at does.
        let grid: Vec<f64> = (1..500).map(|f| f as f64).collect();
        let p_at = |f: f64| frf(&ss, f.clamp(1.0, 499.0), ts);
        let held = NyquistConfig {
            edge_hold_hz: 1.0,
            ..NyquistConfig::default()
        };
        let (mut counted_only_held, mut checked) = (0, 0);
        for (g, pole, rho, k) in gain_cases(&[1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3]) {
            let z_eig = eig_unstable(&ss, &k, &notch, rho);
            let assumed = nyquist_count(&notch, rho, &k, &p_at, &grid, &NyquistConfig::default());
            if let Ok(n) = nyquist_count(&notch, rho, &k, &p_at, &grid, &held) {
                assert_eq!(
                    n.closed_loop_unstable, z_eig,
                    "g {g}, pole {pole}, ρ {rho}: held-edge Nyquist {n:?}, eigenvalues {z_eig}"
                );
                assert_eq!(n.edge_held, [true, true]);
                checked += 1;
                counted_only_held += usize::from(assumed.is_err());
            }
        }
        assert!(
            counted_only_held >= 3 && checked >= 24,
            "held edges counted {checked} loops, {counted_only_held} of them refused by the assumption"
        );
    }

    #[test]
    fn refuses_a_grid_that_cannot_resolve_the_phase() {
        let ts = 1e-3;
        let ss = plant();
        let notch = notch60();
        let p_at = |f: f64| frf(&ss, f, ts);
        let mut k = Controller::zero(2, 1);
        k.x[0] = DMatrix::identity(2, 2) * 1e-2;
        let grid: Vec<f64> = (1..500).map(|f| f as f64).collect();
        let cfg = NyquistConfig {
            max_depth: 0,
            ..NyquistConfig::default()
        };
        // Without refinement, the 1 Hz grid cannot follow N's 0.5 Hz-wide
        // resonance at ρ = 60.3 Hz: refused, not miscounted.
        assert!(nyquist_count(&notch, 60.3, &k, &p_at, &grid, &cfg).is_err());
    }
}
