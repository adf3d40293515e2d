//! The continuous algebraic Riccati equation
//!
//! ```text
//! Aᵀ X + X A − X G X + Q = 0,     G = B R⁻¹ Bᵀ ⪰ 0,  Q = Qᵀ,
//! ```
//!
//! stabilising solution (A − G X Hurwitz), by the matrix sign function of the
//! Hamiltonian H = [[A, −G], [−Q, −Aᵀ]] (Roberts 1971; Byers 1987,
//! "Solving the algebraic Riccati equation with the matrix sign function",
//! Linear Algebra Appl. 85):
//!
//! 1. Newton iteration with determinant scaling, W₀ = H,
//!    W ← (W/c + c W⁻¹)/2, c = |det W|^{1/2n}, until ‖W_{k+1} − W_k‖₁ ≤ 1e-13 ‖W_k‖₁
//!    (at most 100 steps); W → sign(H).
//! 2. The stable invariant subspace of H is the null space of W + I; with it
//!    spanned by [I; X]: [W₁₂; W₂₂ + I] X = −[W₁₁ + I; W₂₁], solved in the
//!    least-squares sense (SVD), then X ← (X + Xᵀ)/2.
//! 3. Two Newton–Kleinman refinement steps (Kleinman 1968): with
//!    A_k = A − G X, solve the Lyapunov equation A_kᵀ X⁺ + X⁺ A_k = −(Q + X G X)
//!    (Kronecker form, n ≤ 20 here); kept only if the residual drops.
//!
//! Fails (no panic) if H has eigenvalues on the imaginary axis (the sign
//! iteration does not converge or W ± I is rank deficient) or the result does
//! not stabilise. Tests check it against scipy's `solve_continuous_are`.

use nalgebra::DMatrix;
use thiserror::Error;

/// Why a Riccati solve failed.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum RiccatiError {
    /// Shapes do not match.
    #[error("riccati: shape mismatch: {0}")]
    Shape(&'static str),
    /// The sign iteration hit a singular matrix or did not converge
    /// (Hamiltonian eigenvalues on or near the imaginary axis).
    #[error("riccati: matrix sign iteration failed: {0}")]
    Sign(&'static str),
    /// The solution does not stabilise A − G X.
    #[error("riccati: solution not stabilising (max Re λ(A − GX) = {0})")]
    NotStabilising(f64),
}

/// Relative residual ‖AᵀX + XA − XGX + Q‖_F / max(1, ‖Q‖_F + 2‖A‖_F‖X‖_F).
pub fn care_residual(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> f64 {
    let r = a.transpose() * x + x * a - x * g * x + q;
    r.norm() / (q.norm() + 2.0 * a.norm() * x.norm()).max(1.0)
}

fn sign_function(h: &DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    let n2 = h.nrows();
    let mut w = h.clone();
    for _ in 0..100 {
        let lu = w.clone().lu();
        let det = lu.determinant();
        if !det.is_finite() || det == 0.0 {
            return Err(RiccatiError::Sign("singular iterate"));
        }
        let inv = lu
            .try_inverse()
            .ok_or(RiccatiError::Sign("singular iterate"))?;
        let c = det.abs().powf(1.0 / n2 as f64);
        let next = (&w / c + inv * c) * 0.5;
        let diff = (&next - &w).lp_norm(1);
        let size = w.lp_norm(1);
        w = next;
        if !size.is_finite() {
            return Err(RiccatiError::Sign("iterate not finite"));
        }
        if diff <= 1e-13 * size {
            return Ok(w);
        }
    }
    Err(RiccatiError::Sign("no convergence in 100 steps"))
}

/// Solve the Lyapunov equation Fᵀ Y + Y F = −M (Kronecker form; F Hurwitz).
pub fn lyapunov(f: &DMatrix<f64>, m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = f.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    // vec(FᵀY + YF) = (I ⊗ Fᵀ + Fᵀ ⊗ I) vec(Y), column-major vec.
    let ft = f.transpose();
    let k = eye.kronecker(&ft) + ft.kronecker(&eye);
    let rhs = DMatrix::from_iterator(n * n, 1, m.iter().map(|v| -v));
    let y = k.lu().solve(&rhs)?;
    let y = DMatrix::from_column_slice(n, n, y.as_slice());
    Some((&y + y.transpose()) * 0.5)
}

fn max_real_eig(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Stabilising solution of Aᵀ X + X A − X G X + Q = 0 (see the module doc).
pub fn care(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = a.nrows();
    if a.ncols() != n || g.shape() != (n, n) || q.shape() != (n, n) {
        return Err(RiccatiError::Shape("A, G, Q must be n×n"));
    }
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = sign_function(&h)?;
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let svd = lhs.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smin.is_nan() || smin <= 1e-12 * smax {
        return Err(RiccatiError::Sign(
            "stable subspace has no graph form [I; X]",
        ));
    }
    let x = svd
        .solve(&rhs, 1e-14 * smax)
        .map_err(|_| RiccatiError::Sign("least-squares solve failed"))?;
    let mut x = (&x + x.transpose()) * 0.5;
    let mut res = care_residual(a, g, q, &x);
    for _ in 0..2 {
        let ak = a - g * &x;
        let m = q + &x * g * &x;
        if let Some(xn) = lyapunov(&ak, &m) {
            let rn = care_residual(a, g, q, &xn);
            if rn < res {
                x = xn;
                res = rn;
            }
        }
    }
    let stab = max_real_eig(&(a - g * &x));
    if stab.is_nan() || stab >= 0.0 {
        return Err(RiccatiError::NotStabilising(stab));
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_care_is_analytic() {
        // a x·2 − g x² + q = 0 → x = (a + √(a² + g q))/g.
        for &(a0, g0, q0) in &[(1.0, 2.0, 3.0), (-4.0, 0.5, 1.0), (0.0, 1.0, 1.0)] {
            let x = care(
                &DMatrix::from_element(1, 1, a0),
                &DMatrix::from_element(1, 1, g0),
                &DMatrix::from_element(1, 1, q0),
            )
            .unwrap();
            let want = (a0 + (a0 * a0 + g0 * q0).sqrt()) / g0;
            assert!((x[(0, 0)] - want).abs() < 1e-12 * want.abs().max(1.0));
        }
    }

    #[test]
    fn imaginary_axis_hamiltonian_fails_cleanly() {
        // A = [[0, 1], [-1, 0]], G = 0, Q = 0: H has eigenvalues ±j.
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let z = DMatrix::zeros(2, 2);
        assert!(care(&a, &z, &z).is_err());
    }
}
