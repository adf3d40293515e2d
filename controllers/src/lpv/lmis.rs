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

/// The affine pieces of Φ = Y + N̄ X P2 (constant and derivatives).
struct PhiParts {
    c0: CMat,
    d: Vec<(usize, CMat)>,
}

fn phi_parts(l: &Layout, fp: &FreqPoint, nb: C64, right: Option<&CMat>) -> PhiParts {
    // right = Some(P2⁻¹) gives Φ_p = Y P2⁻¹ + N̄ X, else Φ = Y + N̄ X P2.
    let m = l.m;
    let mut d = Vec::with_capacity((2 * l.n + 1) * m * m);
    let c0 = match right {
        Some(r) => r.clone(),
        None => CMat::identity(m, m),
    };
    for i in 0..=l.n {
        let zi = zpow(fp.omega, i as i32);
        for a in 0..m {
            for b in 0..m {
                // ∂/∂Xᵢ(a,b)
                let mut fx = CMat::zeros(m, m);
                match right {
                    Some(_) => fx[(a, b)] = nb * zi,
                    None => {
                        for col in 0..m {
                            fx[(a, col)] = nb * zi * fp.p2[(b, col)];
                        }
                    }
                }
                d.push((l.x(i, a, b), fx));
                if i >= 1 {
                    let mut fy = CMat::zeros(m, m);
                    match right {
                        Some(r) => {
                            for col in 0..m {
                                fy[(a, col)] = zi * r[(b, col)];
                            }
                        }
                        None => fy[(a, b)] = zi,
                    }
                    d.push((l.y(i, a, b), fy));
                }
            }
        }
    }
    PhiParts { c0, d }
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

/// The stability LMI at one frequency (rate-bounded or no-rate).
pub fn stability_lmi(
    l: &Layout,
    notch: &Notch,
    fp: &FreqPoint,
    kc: &Controller,
    ch: Channel,
) -> HermLmi {
    let m = l.m;
    let nb = notch.n_bar_at(fp.omega);
    let phic = phi_c(kc, fp, nb);
    let g = 1.0 / phic.norm().max(1e-12);
    let parts = phi_parts(l, fp, nb, None);
    let (lc, ld) = linearised(&parts, &phic, g * g);
    let cb = notch.c_per_hz() * notch.beta;
    let zi1 = zpow(fp.omega, 1);
    // B(Y) = s·N̄·Y·[z⁻¹I, I] (rate) or s·N̄·Y (no rate), times γ.
    let (s, nq) = match ch {
        Channel::RateBounded { .. } => (std::f64::consts::SQRT_2 * cb, 2 * m),
        Channel::NoRate => (cb, m),
    };
    let bmap = |y: &CMat| -> CMat {
        let mut b = CMat::zeros(m, nq);
        let k = nb * (s * g);
        match ch {
            Channel::RateBounded { .. } => {
                b.view_mut((0, 0), (m, m)).copy_from(&(y * (k * zi1)));
                b.view_mut((0, m), (m, m)).copy_from(&(y * k));
            }
            Channel::NoRate => b.copy_from(&(y * k)),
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
    let ystart = if l.n >= 1 { l.y(1, 0, 0) } else { l.len() };
    for ((j, dl), (_, dphi)) in ld.into_iter().zip(parts.d.iter()) {
        // Y-variables also enter B: ∂Y/∂Yᵢ(a,b) = ∂Φ/∂Yᵢ(a,b) = z⁻ⁱ E_ab.
        let off = if j >= ystart {
            bmap(dphi)
        } else {
            zero_off.clone()
        };
        fj.push((j, blocks(&zero_top, &off, &dl)));
    }
    HermLmi { f0, fj }
}

/// The performance LMI at one frequency, weight W (linear, e.g. 10^(−10/20)).
pub fn performance_lmi(
    l: &Layout,
    notch: &Notch,
    fp: &FreqPoint,
    kc: &Controller,
    w: f64,
) -> Option<HermLmi> {
    let m = l.m;
    let nd = fp.p1.ncols();
    let nb = notch.n_bar_at(fp.omega);
    let p2i = fp.p2.clone().try_inverse()?;
    let phic = phi_c(kc, fp, nb) * &p2i;
    let g = 1.0 / phic.norm().max(1e-12);
    let parts = phi_parts(l, fp, nb, Some(&p2i));
    let (lc, ld) = linearised(&parts, &phic, g * g);
    let r0 = &p2i * &fp.p1 * C64::new(w * g, 0.0);
    let top = CMat::identity(nd, nd);
    let f0 = blocks(&top, &r0, &lc);
    let zero_top = CMat::zeros(nd, nd);
    let zero_off = CMat::zeros(m, nd);
    let ystart = if l.n >= 1 { l.y(1, 0, 0) } else { l.len() };
    let fj = ld
        .into_iter()
        .zip(parts.d.iter())
        .map(|((j, dl), (_, dphi))| {
            // ∂R/∂Yᵢ(a,b) = zⁱ E_ab P2⁻¹ P1 W γ = (∂Φ_p/∂Yᵢ(a,b)) P1 W γ.
            let off = if j >= ystart {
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
