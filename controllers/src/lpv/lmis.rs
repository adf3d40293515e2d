//! The frequency-wise LMIs of Algorithm 1, around the previous iterate K_c.
//!
//! With N after K (a → K → N → −u) and K = Y⁻¹X, the LFT of [`super::lft`]
//! closes to v = Φ⁻¹ [N̄ X P1 d − N̄ Y (z⁻¹ q₁ + q₂)], Φ = Y + N̄ X P2.
//!
//! - Stability (eqs. 2, 16, 17): T_pq = cβ [I; z⁻¹I] Φ⁻¹ (−N̄ Y) [z⁻¹I, I],
//!   so T_pq* T_pq = B* (ΦΦ*)⁻¹ B with B = √2 cβ N̄ Y [z⁻¹I, I], and the
//!   input-side form T*T ⪯ U = diag(t I, ζ⁻² I), t = η⁻² (a valid special
//!   case of eq. (3) with D = η⁻²I, D̄ = ζ⁻²I), is by a Schur complement
//!   [[U, B*], [B, ΦΦ*]] ⪰ 0. No-rate baseline (ref. [17], one channel
//!   p = cβ z⁻¹ v): [[t I, B₀*], [B₀, ΦΦ*]] ⪰ 0, B₀ = cβ N̄ Y.
//! - Performance (eqs. 15, 18): T_zd = W S P1, S = (I + P2 N̄ K)⁻¹ =
//!   P2 Φ⁻¹ Y P2⁻¹, so T_zd = Φ_p⁻¹ R with Φ_p = Y P2⁻¹ + N̄ X (the paper's
//!   Φ^p = (Y − X G₂₂)(G₁₂)^L) and R = W Y P2⁻¹ P1: [[I, R*], [R, Φ_pΦ_p*]] ⪰ 0.
//! - ΦΦ* is replaced by its convex lower bound ΦΦ_c* + Φ_cΦ* − Φ_cΦ_c* (eq. 7).
//! - Each frequency's LMI is congruence-scaled by diag(I, γI), γ = 1/‖Φ_c‖_F
//!   (same feasible set, better conditioned).

use super::poly::Layout;
use super::{CMat, Controller, FreqPoint, Notch, C64};

/// Which stability channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Channel {
    /// Rate-bounded: δθ and θ̊ pulled out, |θ̊| ≤ ζ (Hz, linearised).
    RateBounded {
        /// ζ, Hz per sample.
        zeta_hz: f64,
    },
    /// Arbitrarily fast θ (ref. [17]).
    NoRate,
}

/// A Hermitian LMI F₀ + Σ xⱼ Fⱼ ⪰ 0.
pub struct HermLmi {
    /// F₀.
    pub f0: CMat,
    /// (j, Fⱼ), only the variables that appear.
    pub fj: Vec<(usize, CMat)>,
}

fn zpow(omega: f64, i: i32) -> C64 {
    C64::from_polar(1.0, -omega * i as f64)
}

/// How X(e^{jω}) and Y(e^{jω}) enter one frequency's LMIs: which SDP
/// columns, with which complex factor (X(e^{jω})(a, b) = Σ (column value) × factor).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// Directly through every coefficient: column `l.x(i, a, b)` with factor
    /// z⁻ⁱ (and `l.y(i, a, b)`, i ≥ 1). Every cone row then depends on all
    /// 18n + 9 coefficients (a dense constraint matrix).
    Coefficients,
    /// Through this frequency's own local reals, starting at `base`
    /// ([`LocalLayout`]): Re and Im of X(e^{jω})(a, b) and of
    /// (Y(e^{jω}) − I)(a, b), factors 1 and j. The lifted SDP ties them to the
    /// coefficients by equality rows ([`LocalLayout::ties`]).
    Local {
        /// First column of the 4m² local reals.
        base: usize,
    },
}

/// The 4m² local reals of one frequency in the lifted SDP:
/// `[Re X(a,b), Im X(a,b)] (row-major a, b) …, [Re Ỹ(a,b), Im Ỹ(a,b)] …`,
/// Ỹ = Y(e^{jω}) − I = Σ_{i≥1} Yᵢ z⁻ⁱ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LocalLayout {
    /// First column.
    pub base: usize,
    /// Controller size m.
    pub m: usize,
}

impl LocalLayout {
    /// Number of local reals per frequency (4m²).
    pub fn len(&self) -> usize {
        4 * self.m * self.m
    }

    /// Never empty for m ≥ 1.
    pub fn is_empty(&self) -> bool {
        self.m == 0
    }

    /// Column of Re (im = false) or Im (im = true) of X(e^{jω})(a, b).
    pub fn x(&self, a: usize, b: usize, im: bool) -> usize {
        self.base + 2 * (a * self.m + b) + usize::from(im)
    }

    /// Column of Re / Im of (Y(e^{jω}) − I)(a, b).
    pub fn y(&self, a: usize, b: usize, im: bool) -> usize {
        self.base + 2 * self.m * self.m + 2 * (a * self.m + b) + usize::from(im)
    }

    /// The equality rows tying the locals to the coefficients at ω:
    /// local − Σᵢ Re/Im(z⁻ⁱ) coefficientᵢ = 0, as sparse (column, value) lists.
    pub fn ties(&self, l: &Layout, omega: f64) -> Vec<Vec<(usize, f64)>> {
        let m = self.m;
        let mut rows = Vec::with_capacity(self.len());
        for is_y in [false, true] {
            for a in 0..m {
                for b in 0..m {
                    for im in [false, true] {
                        let (loc, i0) = if is_y {
                            (self.y(a, b, im), 1)
                        } else {
                            (self.x(a, b, im), 0)
                        };
                        let mut r = Vec::with_capacity(l.n + 2);
                        r.push((loc, 1.0));
                        for i in i0..=l.n {
                            let z = zpow(omega, i as i32);
                            let v = if im { z.im } else { z.re };
                            if v != 0.0 {
                                let col = if is_y { l.y(i, a, b) } else { l.x(i, a, b) };
                                r.push((col, -v));
                            }
                        }
                        rows.push(r);
                    }
                }
            }
        }
        rows
    }
}

impl Param {
    /// (column, factor) of X(e^{jω})(a, b) (y = false) or Y(e^{jω})(a, b) − δ_ab (y = true).
    fn terms(&self, l: &Layout, omega: f64, a: usize, b: usize, y: bool) -> Vec<(usize, C64)> {
        match *self {
            Param::Coefficients => {
                let i0 = usize::from(y);
                (i0..=l.n)
                    .map(|i| {
                        let col = if y { l.y(i, a, b) } else { l.x(i, a, b) };
                        (col, zpow(omega, i as i32))
                    })
                    .collect()
            }
            Param::Local { base } => {
                let ll = LocalLayout { base, m: l.m };
                let col = |im| if y { ll.y(a, b, im) } else { ll.x(a, b, im) };
                vec![
                    (col(false), C64::new(1.0, 0.0)),
                    (col(true), C64::new(0.0, 1.0)),
                ]
            }
        }
    }
}

/// The affine pieces of Φ = Y + N̄ X P2 (constant and derivatives; `y`:
/// whether the column also enters Y itself, hence B or R).
struct PhiParts {
    c0: CMat,
    d: Vec<(usize, CMat)>,
    y: Vec<bool>,
}

fn phi_parts(l: &Layout, fp: &FreqPoint, nb: C64, right: Option<&CMat>, param: Param) -> PhiParts {
    // right = Some(P2⁻¹) gives Φ_p = Y P2⁻¹ + N̄ X, else Φ = Y + N̄ X P2.
    let m = l.m;
    let mut d = Vec::with_capacity((2 * l.n + 1) * m * m);
    let mut is_y = Vec::with_capacity((2 * l.n + 1) * m * m);
    let c0 = match right {
        Some(r) => r.clone(),
        None => CMat::identity(m, m),
    };
    for a in 0..m {
        for b in 0..m {
            for (j, zi) in param.terms(l, fp.omega, a, b, false) {
                // ∂/∂X(a,b)
                let mut fx = CMat::zeros(m, m);
                match right {
                    Some(_) => fx[(a, b)] = nb * zi,
                    None => {
                        for col in 0..m {
                            fx[(a, col)] = nb * zi * fp.p2[(b, col)];
                        }
                    }
                }
                d.push((j, fx));
                is_y.push(false);
            }
            for (j, zi) in param.terms(l, fp.omega, a, b, true) {
                let mut fy = CMat::zeros(m, m);
                match right {
                    Some(r) => {
                        for col in 0..m {
                            fy[(a, col)] = zi * r[(b, col)];
                        }
                    }
                    None => fy[(a, b)] = zi,
                }
                d.push((j, fy));
                is_y.push(true);
            }
        }
    }
    PhiParts { c0, d, y: is_y }
}

/// Assemble [[top, off*], [off, low]] from blocks.
fn blocks(top: &CMat, off: &CMat, low: &CMat) -> CMat {
    let (p, q) = (top.nrows(), low.nrows());
    let mut f = CMat::zeros(p + q, p + q);
    f.view_mut((0, 0), (p, p)).copy_from(top);
    f.view_mut((p, p), (q, q)).copy_from(low);
    f.view_mut((p, 0), (q, p)).copy_from(off);
    f.view_mut((0, p), (p, q)).copy_from(&off.adjoint());
    f
}

/// Lower bound L(Φ) = ΦΦc* + ΦcΦ* − ΦcΦc* split into constant and derivatives,
/// scaled by γ².
fn linearised(parts: &PhiParts, phic: &CMat, g2: f64) -> (CMat, Vec<(usize, CMat)>) {
    let pc_h = phic.adjoint();
    let c = (&parts.c0 * &pc_h + phic * parts.c0.adjoint() - phic * &pc_h) * C64::new(g2, 0.0);
    let d = parts
        .d
        .iter()
        .map(|(j, fj)| (*j, (fj * &pc_h + phic * fj.adjoint()) * C64::new(g2, 0.0)))
        .collect();
    (c, d)
}

/// Φ_c = Y_c + N̄ X_c P2 of the previous iterate (scaled units).
pub fn phi_c(kc: &Controller, fp: &FreqPoint, nb: C64) -> CMat {
    kc.y_at(fp.omega) + kc.x_at(fp.omega) * &fp.p2 * nb
}

/// The stability LMI at one frequency (rate-bounded or no-rate), in the
/// variable τ = s² t (column [`Layout::T`]), s = `eta_ref_hz` (≤ 0: s = 1):
/// the δθ rows and columns congruence-scaled by s, so the top-left block is
/// τ I and B's δθ columns are s·B₁ (same feasible set; t = τ / s²).
///
/// `compact` (rate-bounded only): the exact 2m-size form. With
/// B = k Y [z⁻¹I, I] and U = diag(tI, ζ⁻²I), B U⁻¹ B* = |k|²(t⁻¹ + ζ²) Y Y*
/// (|z⁻¹| = 1), so by two Schur complements [[U, B*], [B, L]] ⪰ 0 ⟺
/// [[σI, (kY)*], [kY, L]] ⪰ 0 with σ = (t⁻¹ + ζ²)⁻¹, increasing in t: the
/// solver's variable is then τ = s²σ ([`t_from_solver`]), the cone 4m
/// instead of 6m real rows (78 instead of 171 svec rows at m = 3, the KKT
/// block ≈ 10× cheaper to factor), and the minimiser the same.
#[allow(clippy::too_many_arguments)]
pub fn stability_lmi(
    l: &Layout,
    notch: &Notch,
    fp: &FreqPoint,
    kc: &Controller,
    ch: Channel,
    param: Param,
    eta_ref_hz: f64,
    compact: bool,
) -> HermLmi {
    let sref = if eta_ref_hz > 0.0 { eta_ref_hz } else { 1.0 };
    // The compact rate-bounded LMI has the no-rate shape with the rate gain √2cβ.
    let (ch, gain) = match ch {
        Channel::RateBounded { .. } if compact => (Channel::NoRate, std::f64::consts::SQRT_2),
        Channel::NoRate => (ch, 1.0),
        Channel::RateBounded { .. } => (ch, 1.0),
    };
    let m = l.m;
    let nb = notch.n_bar_at(fp.omega);
    let phic = phi_c(kc, fp, nb);
    let g = 1.0 / phic.norm().max(1e-12);
    let parts = phi_parts(l, fp, nb, None, param);
    let (lc, ld) = linearised(&parts, &phic, g * g);
    let cb = notch.c_per_hz() * notch.beta;
    let zi1 = zpow(fp.omega, 1);
    // B(Y) = s·N̄·Y·[z⁻¹I, I] (rate) or s·N̄·Y (no rate), times γ.
    let (s, nq) = match ch {
        Channel::RateBounded { .. } => (std::f64::consts::SQRT_2 * cb, 2 * m),
        Channel::NoRate => (cb * gain, m),
    };
    let bmap = |y: &CMat| -> CMat {
        let mut b = CMat::zeros(m, nq);
        let k = nb * (s * g);
        match ch {
            Channel::RateBounded { .. } => {
                b.view_mut((0, 0), (m, m))
                    .copy_from(&(y * (k * zi1 * sref)));
                b.view_mut((0, m), (m, m)).copy_from(&(y * k));
            }
            Channel::NoRate => b.copy_from(&(y * (k * sref))),
        }
        b
    };
    let mut top0 = CMat::zeros(nq, nq);
    if let Channel::RateBounded { zeta_hz } = ch {
        for i in m..2 * m {
            top0[(i, i)] = C64::new(zeta_hz.powi(-2), 0.0);
        }
    }
    let zero_low = CMat::zeros(m, m);
    let zero_off = CMat::zeros(m, nq);
    let zero_top = CMat::zeros(nq, nq);
    let f0 = blocks(&top0, &bmap(&CMat::identity(m, m)), &lc);
    let mut fj = Vec::with_capacity(ld.len() + 1);
    let mut tt = CMat::zeros(nq, nq);
    for i in 0..m {
        tt[(i, i)] = C64::new(1.0, 0.0);
    }
    fj.push((Layout::T, blocks(&tt, &zero_off, &zero_low)));
    for (((j, dl), (_, dphi)), &is_y) in ld.into_iter().zip(parts.d.iter()).zip(&parts.y) {
        // Y-variables also enter B: ∂Y/∂Yᵢ(a,b) = ∂Φ/∂Yᵢ(a,b) = z⁻ⁱ E_ab.
        let off = if is_y { bmap(dphi) } else { zero_off.clone() };
        fj.push((j, blocks(&zero_top, &off, &dl)));
    }
    HermLmi { f0, fj }
}

/// t = η⁻² from the solver's variable τ at column [`Layout::T`] of
/// [`stability_lmi`] (scaling s = `eta_ref_hz`, ≤ 0: 1; `compact`: τ = s²σ,
/// t = σ / (1 − ζ²σ), infinite when σ ≥ ζ⁻², i.e. no η > 0 certified).
pub fn t_from_solver(tau: f64, ch: Channel, eta_ref_hz: f64, compact: bool) -> f64 {
    let sref = if eta_ref_hz > 0.0 { eta_ref_hz } else { 1.0 };
    let v = tau / (sref * sref);
    match ch {
        Channel::RateBounded { zeta_hz } if compact => {
            let d = 1.0 - zeta_hz * zeta_hz * v;
            if d > 0.0 {
                v / d
            } else {
                f64::INFINITY
            }
        }
        _ => v,
    }
}

/// The performance LMI at one frequency, weight W (linear, e.g. 10^(−10/20)).
pub fn performance_lmi(
    l: &Layout,
    notch: &Notch,
    fp: &FreqPoint,
    kc: &Controller,
    w: f64,
    param: Param,
) -> Option<HermLmi> {
    let m = l.m;
    let nd = fp.p1.ncols();
    let nb = notch.n_bar_at(fp.omega);
    let p2i = fp.p2.clone().try_inverse()?;
    let phic = phi_c(kc, fp, nb) * &p2i;
    let g = 1.0 / phic.norm().max(1e-12);
    let parts = phi_parts(l, fp, nb, Some(&p2i), param);
    let (lc, ld) = linearised(&parts, &phic, g * g);
    let r0 = &p2i * &fp.p1 * C64::new(w * g, 0.0);
    let top = CMat::identity(nd, nd);
    let f0 = blocks(&top, &r0, &lc);
    let zero_top = CMat::zeros(nd, nd);
    let zero_off = CMat::zeros(m, nd);
    let fj = ld
        .into_iter()
        .zip(parts.d.iter())
        .zip(&parts.y)
        .map(|(((j, dl), (_, dphi)), &is_y)| {
            // ∂R/∂Yᵢ(a,b) = zⁱ E_ab P2⁻¹ P1 W γ = (∂Φ_p/∂Yᵢ(a,b)) P1 W γ.
            let off = if is_y {
                dphi * &fp.p1 * C64::new(w * g, 0.0)
            } else {
                zero_off.clone()
            };
            (j, blocks(&zero_top, &off, &dl))
        })
        .collect();
    Some(HermLmi { f0, fj })
}

/// T_pq of the frozen LTI loop at one frequency (scaled or physical units,
/// consistently): rate-bounded 2m×2m, no-rate m×m. None where Φ is singular.
pub fn t_pq(notch: &Notch, omega: f64, p2: &CMat, k: &Controller, ch: Channel) -> Option<CMat> {
    let m = p2.nrows();
    let nb = notch.n_bar_at(omega);
    let y = k.y_at(omega);
    let phi = &y + k.x_at(omega) * p2 * nb;
    let cb = notch.c_per_hz() * notch.beta;
    let core = phi.lu().solve(&(y * (-nb)))?; // Φ⁻¹(−N̄Y)
    let zi = zpow(omega, 1);
    Some(match ch {
        Channel::NoRate => core * (zi * cb),
        Channel::RateBounded { .. } => {
            let mut t = CMat::zeros(2 * m, 2 * m);
            let c = core * C64::new(cb, 0.0);
            t.view_mut((0, 0), (m, m)).copy_from(&(&c * zi));
            t.view_mut((0, m), (m, m)).copy_from(&c);
            t.view_mut((m, 0), (m, m)).copy_from(&(&c * (zi * zi)));
            t.view_mut((m, m), (m, m)).copy_from(&(&c * zi));
            t
        }
    })
}

/// T_zd = W S P1 at one frequency, S = (I + P2 N̄ K)⁻¹.
pub fn t_zd(
    notch: &Notch,
    omega: f64,
    p2: &CMat,
    p1: &CMat,
    k: &Controller,
    w: f64,
) -> Option<CMat> {
    let m = p2.nrows();
    let nb = notch.n_bar_at(omega);
    let kk = k.k_at(omega)?;
    let s = (CMat::identity(m, m) + p2 * kk * nb).try_inverse()?;
    Some(s * p1 * C64::new(w, 0.0))
}

/// Largest eigenvalue of a Hermitian matrix.
pub fn lambda_max(h: &CMat) -> f64 {
    let hh = (h + h.adjoint()) * C64::new(0.5, 0.0);
    hh.symmetric_eigenvalues()
        .iter()
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b))
}

/// Exact (not linearised) stability margin at one frequency for Algorithm 1's
/// multiplier: λmax(T*T − U(t)) (≤ 0: met).
pub fn stability_violation(
    notch: &Notch,
    fp: &FreqPoint,
    k: &Controller,
    ch: Channel,
    t: f64,
) -> f64 {
    let Some(tp) = t_pq(notch, fp.omega, &fp.p2, k, ch) else {
        return f64::INFINITY;
    };
    let mut h = tp.adjoint() * &tp;
    let m = fp.p2.nrows();
    for i in 0..m {
        h[(i, i)] -= C64::new(t, 0.0);
    }
    if let Channel::RateBounded { zeta_hz } = ch {
        for i in m..2 * m {
            h[(i, i)] -= C64::new(zeta_hz.powi(-2), 0.0);
        }
    }
    lambda_max(&h)
}

/// Exact performance margin: σ̄(T_zd)² − 1 (≤ 0: met).
pub fn performance_violation(notch: &Notch, fp: &FreqPoint, k: &Controller, w: f64) -> f64 {
    match t_zd(notch, fp.omega, &fp.p2, &fp.p1, k, w) {
        Some(t) => lambda_max(&(t.adjoint() * &t)) - 1.0,
        None => f64::INFINITY,
    }
}
