//! Eigenvalues of a real square matrix that always return.
//!
//! nalgebra 0.33's `complex_eigenvalues` runs its double-shift QR without an
//! iteration cap, and deflates a subdiagonal entry only when it is below
//! ε·(|t_nn| + |t_mm|), a purely relative test (no absolute threshold like
//! LAPACK's SMLNUM; nalgebra 0.35 added one). A cluster of eigenvalues at
//! exactly z = 0 (the delay states, a static K's unused states, N's shift
//! register) then never deflates: the frozen-θ closed loop of the emulator's
//! model with K = g·I looped for ever (found by `tests/tests/mivida_nyquist.rs`),
//! as a zero matrix does (NaN after scaling by its largest entry 0).
//!
//! The fix: exactly zero rows and columns are deflated first (each is an
//! exact eigenvalue 0: permuted last, the matrix is block triangular), then
//! the QR iteration runs with a cap (30 sweeps per eigenvalue, LAPACK's); if
//! it does not converge it is tried once more on the similar matrix with the
//! state order reversed (another Hessenberg form, other shifts); still not
//! converged is an error. (Shifting to A + sI to make the relative test an
//! absolute one does not work: the double shift's first column, computed from
//! entries ≈ s, cancels to the eigenvalue spread and the QR stalls.)

use super::{LpvError, C64};
use nalgebra::linalg::Schur;
use nalgebra::DMatrix;

/// QR sweeps per eigenvalue at most (LAPACK's `ITMAX` factor).
const SWEEPS_PER_EIGENVALUE: usize = 30;

/// The eigenvalues of `a` (square, finite), in no particular order.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<C64>, LpvError> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(LpvError::Input(format!(
            "eigenvalues of a {}×{} matrix: not square",
            n,
            a.ncols()
        )));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LpvError::Input(
            "eigenvalues: the matrix has non-finite entries".into(),
        ));
    }
    if a.iter().all(|&v| v == 0.0) {
        return Ok(vec![C64::new(0.0, 0.0); n]);
    }
    // Deflate exact zero rows / columns: eigenvalue 0 each.
    let mut keep: Vec<usize> = (0..n).collect();
    loop {
        let before = keep.len();
        let sub = a.select_rows(&keep).select_columns(&keep);
        let k = keep.len();
        keep = (0..k)
            .filter(|&i| (0..k).any(|j| sub[(i, j)] != 0.0) && (0..k).any(|j| sub[(j, i)] != 0.0))
            .map(|i| keep[i])
            .collect();
        if keep.len() == before || keep.is_empty() {
            break;
        }
    }
    let mut out = vec![C64::new(0.0, 0.0); n - keep.len()];
    let k = keep.len();
    if k == 0 {
        return Ok(out);
    }
    let sub = a.select_rows(&keep).select_columns(&keep);
    let cap = SWEEPS_PER_EIGENVALUE * k;
    let schur = Schur::try_new(sub.clone(), f64::EPSILON, cap).or_else(|| {
        let rev: Vec<usize> = (0..k).rev().collect();
        Schur::try_new(
            sub.select_rows(&rev).select_columns(&rev),
            f64::EPSILON,
            cap,
        )
    });
    let schur = schur.ok_or_else(|| {
        LpvError::Design(format!(
            "eigenvalues of a {n}×{n} matrix ({k}×{k} after deflating zero rows and columns): the QR iteration did not converge in {cap} sweeps"
        ))
    })?;
    out.extend(schur.complex_eigenvalues().iter().copied());
    Ok(out)
}

/// The largest eigenvalue modulus of `a` (spectral radius).
pub fn spectral_radius(a: &DMatrix<f64>) -> Result<f64, LpvError> {
    Ok(eigenvalues(a)?.iter().fold(0.0f64, |r, l| r.max(l.norm())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_moduli(a: &DMatrix<f64>) -> Vec<f64> {
        let mut v: Vec<f64> = eigenvalues(a).unwrap().iter().map(|l| l.norm()).collect();
        v.sort_by(|x, y| x.total_cmp(y));
        v
    }

    #[test]
    fn zero_and_nilpotent_matrices_return() {
        // The zero matrix (nalgebra 0.33 scales it by 1/0), and a 6-sample
        // shift register (a nilpotent Jordan block: zero shifts, zero diagonal).
        assert_eq!(sorted_moduli(&DMatrix::zeros(5, 5)), vec![0.0; 5]);
        let mut j = DMatrix::zeros(6, 6);
        for i in 1..6 {
            j[(i, i - 1)] = 1.0;
        }
        // A defective eigenvalue of multiplicity 6 is found to ≈ ε^{1/6}.
        assert!(sorted_moduli(&j).iter().all(|&r| r < 1e-2));
    }

    #[test]
    fn block_triangular_with_zero_rows_matches_its_blocks() {
        // [[R(θ)·r, c], [0, 0]]: a rotation scaled by r = 0.9 and two
        // zero rows (delay states): moduli 0, 0, 0.9, 0.9, and the roots of
        // a companion block of z² − 1.5z + 0.56 (0.7, 0.8).
        let mut a = DMatrix::zeros(6, 6);
        let (r, th) = (0.9f64, 0.3f64);
        a[(0, 0)] = r * th.cos();
        a[(0, 1)] = -r * th.sin();
        a[(1, 0)] = r * th.sin();
        a[(1, 1)] = r * th.cos();
        a[(2, 2)] = 1.5;
        a[(2, 3)] = -0.56;
        a[(3, 2)] = 1.0;
        a[(0, 4)] = 0.3;
        a[(2, 5)] = -2.0;
        a[(1, 3)] = 0.7;
        let got = sorted_moduli(&a);
        let want = [0.0, 0.0, 0.7, 0.8, 0.9, 0.9];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-10, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn rejects_non_square_and_non_finite() {
        assert!(eigenvalues(&DMatrix::zeros(2, 3)).is_err());
        let mut a = DMatrix::zeros(3, 3);
        a[(1, 2)] = f64::NAN;
        assert!(eigenvalues(&a).is_err());
    }
}
