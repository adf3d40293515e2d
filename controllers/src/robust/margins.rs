//! Classical gain and phase margins of a SISO loop L(s) (negative-feedback
//! convention: the closed loop is L/(1 + L)), with python-control's
//! `stability_margins` definitions: among the crossings of the negative real
//! axis, the gain margin GM = 1/|L(jω)| closest to 1 in log scale; among the
//! gain crossovers |L(jω)| = 1, the phase margin PM = (∠L mod 360°) − 180°
//! smallest in magnitude. Crossings are found on a logarithmic grid
//! (`points` from `w_min` to `w_max`, rad/s) and refined by bisection to
//! 1e-12 relative in ω.

use super::ss::StateSpace;
use nalgebra::Complex;

/// Margins of a loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Gain margin, dB (∞ without a crossing of the negative real axis).
    pub gm_db: f64,
    /// Its frequency, rad/s (NaN if none).
    pub w_gm: f64,
    /// Phase margin, degrees (∞ without a gain crossover).
    pub pm_deg: f64,
    /// Its frequency, rad/s (NaN if none).
    pub w_pm: f64,
}

fn l_at(l: &StateSpace, w: f64) -> Complex<f64> {
    l.freq(w)
        .map(|m| m[(0, 0)])
        .unwrap_or(Complex::new(f64::INFINITY, 0.0))
}

fn bisect(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let flo = f(lo);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if (hi - lo) <= 1e-13 * hi {
            break;
        }
        if (f(mid) > 0.0) == (flo > 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

/// Margins of the 1×1 loop `l` on the grid [`w_min`, `w_max`] (rad/s).
pub fn margins(l: &StateSpace, w_min: f64, w_max: f64, points: usize) -> Margins {
    let mut out = Margins {
        gm_db: f64::INFINITY,
        w_gm: f64::NAN,
        pm_deg: f64::INFINITY,
        w_pm: f64::NAN,
    };
    let ws: Vec<f64> = (0..points)
        .map(|i| w_min * (w_max / w_min).powf(i as f64 / (points - 1) as f64))
        .collect();
    let vals: Vec<Complex<f64>> = ws.iter().map(|&w| l_at(l, w)).collect();
    let mut best_gm = f64::INFINITY;
    let mut best_pm = f64::INFINITY;
    for i in 0..points - 1 {
        let (a, b) = (vals[i], vals[i + 1]);
        if (a.im > 0.0) != (b.im > 0.0) && (a.re < 0.0 || b.re < 0.0) {
            let w = bisect(ws[i], ws[i + 1], |w| l_at(l, w).im);
            let v = l_at(l, w);
            if v.re <= 0.0 {
                let gm = 1.0 / v.norm();
                if gm.ln().abs() < best_gm {
                    best_gm = gm.ln().abs();
                    out.gm_db = 20.0 * gm.log10();
                    out.w_gm = w;
                }
            }
        }
        if (a.norm() > 1.0) != (b.norm() > 1.0) {
            let w = bisect(ws[i], ws[i + 1], |w| l_at(l, w).norm() - 1.0);
            let v = l_at(l, w);
            let pm = v.arg().to_degrees().rem_euclid(360.0) - 180.0;
            if pm.abs() < best_pm {
                best_pm = pm.abs();
                out.pm_deg = pm;
                out.w_pm = w;
            }
        }
    }
    out
}
