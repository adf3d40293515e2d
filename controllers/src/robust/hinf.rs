//! The H∞ norm of a stable continuous-time model by the Hamiltonian
//! imaginary-axis test with the quadratically convergent level-set iteration
//! of Boyd & Balakrishnan (1990) / Bruinsma & Steinbuch (1990):
//!
//! For γ > σ̄(D), with R = γ²I − DᵀD, the Hamiltonian
//!
//! ```text
//! H(γ) = [[A + B R⁻¹ Dᵀ C,            B R⁻¹ Bᵀ              ],
//!         [−Cᵀ(I + D R⁻¹ Dᵀ) C,       −(A + B R⁻¹ Dᵀ C)ᵀ    ]]
//! ```
//!
//! has an eigenvalue jω exactly when γ is a singular value of G(jω). Start
//! from a lower bound γ_lb (σ̄ at 0, ∞, the poles' frequencies and a coarse
//! log grid spanning them: a shallow peak just above a flat plateau gives a
//! nearly double imaginary eigenvalue the |Re λ| test can miss); repeat:
//! γ = (1 + 2 tol) γ_lb; collect the imaginary eigenvalues ω₁ < … < ω_k of
//! H(γ) (|Re λ| ≤ 1e-7 |λ|); if none, ‖G‖∞ ∈ [γ_lb, γ]; otherwise γ_lb =
//! max σ̄(G(j(ω_i + ω_{i+1})/2)). Tests compare it with a refined frequency
//! sweep in scipy.

use nalgebra::DMatrix;

use super::ss::StateSpace;

/// ‖G‖∞ and the frequency (rad/s) where it is attained; None if G is unstable
/// or the iteration fails. `tol` relative (1e-10 typical).
pub fn hinf_norm(g: &StateSpace, tol: f64) -> Option<(f64, f64)> {
    if !g.is_stable() {
        return None;
    }
    let n = g.n();
    let dmax = if g.d.is_empty() {
        0.0
    } else {
        g.d.singular_values().max()
    };
    let mut best = (dmax, f64::INFINITY);
    let consider = |w: f64, best: &mut (f64, f64)| {
        let s = g.sigma_max(w);
        if s.is_finite() && s > best.0 {
            *best = (s, w);
        }
    };
    consider(0.0, &mut best);
    let (mut w_lo, mut w_hi) = (f64::INFINITY, 0.0_f64);
    for l in g.a.complex_eigenvalues().iter() {
        consider(l.norm(), &mut best);
        consider(l.im.abs(), &mut best);
        if l.norm() > 0.0 {
            w_lo = w_lo.min(l.norm());
            w_hi = w_hi.max(l.norm());
        }
    }
    if w_hi > 0.0 {
        let (a, b) = ((w_lo * 1e-2).ln(), (w_hi * 1e2).ln());
        const GRID: usize = 400;
        for i in 0..=GRID {
            consider((a + (b - a) * i as f64 / GRID as f64).exp(), &mut best);
        }
    }
    let m = g.m();
    let p = g.p();
    for _ in 0..200 {
        let gamma = (1.0 + 2.0 * tol) * best.0.max(1e-300);
        let r = DMatrix::<f64>::identity(m, m) * (gamma * gamma) - g.d.transpose() * &g.d;
        let rinv = r.try_inverse()?;
        let a1 = &g.a + &g.b * &rinv * g.d.transpose() * &g.c;
        let qm = g.c.transpose()
            * (DMatrix::<f64>::identity(p, p) + &g.d * &rinv * g.d.transpose())
            * &g.c;
        let mut h = DMatrix::zeros(2 * n, 2 * n);
        h.view_mut((0, 0), (n, n)).copy_from(&a1);
        h.view_mut((0, n), (n, n))
            .copy_from(&(&g.b * &rinv * g.b.transpose()));
        h.view_mut((n, 0), (n, n)).copy_from(&(-qm));
        h.view_mut((n, n), (n, n)).copy_from(&(-a1.transpose()));
        let mut ws: Vec<f64> = h
            .complex_eigenvalues()
            .iter()
            .filter(|l| l.re.abs() <= 1e-7 * l.norm().max(1e-12) && l.im > 0.0)
            .map(|l| l.im)
            .collect();
        if ws.is_empty() {
            return Some(best);
        }
        ws.sort_by(f64::total_cmp);
        if ws.len() % 2 == 1 {
            // A level crossing pair straddles ω = 0 (the peak is at DC).
            ws.insert(0, 0.0);
        }
        let before = best.0;
        for pair in ws.windows(2) {
            consider(0.5 * (pair[0] + pair[1]), &mut best);
        }
        if best.0 <= before {
            // No progress: the level set is within tolerance of the peak.
            return Some(best);
        }
    }
    None
}
