//! The bounded-real LMI (8) of the autopilot paper's Lemma 1, for the
//! observer-based closed loop (9), in the paper's separated P/Q form:
//!
//! ```text
//! ⎡ P(A+B_uK)ᵀ+(A+B_uK)P   −B_uK                 B_w          P(C_z+D_uzK)ᵀ ⎤
//! ⎢ −(B_uK)ᵀ               (A+LC_y)ᵀQ+Q(A+LC_y)  Q(B_w+LD_y)  −(D_uzK)ᵀ     ⎥ ≺ 0
//! ⎢ B_wᵀ                   (B_w+LD_y)ᵀQ          −g I          D_zᵀ          ⎥
//! ⎣ (C_z+D_uzK)P           −D_uzK                D_z           −g I          ⎦
//! ```
//!
//! (the paper's (8), whose OCR writes D_w for D_uz). It is the congruence
//! diag(P, I, I, I) of the bounded-real lemma (14) for the error form (10)
//! with W = diag(P⁻¹, Q) (eqs. (11)–(13)): if it holds, ‖G_K,L‖∞ < g.
//!
//! The matrix is affine in (P, Q, g) for fixed K, L: [`lmi8`] assembles it,
//! [`max_eig`] is the certificate check (nalgebra's symmetric eigen-solver,
//! independent of the SDP solver in [`super::common_p`]).

use nalgebra::DMatrix;

use super::ss::StateSpace;

/// One observer-based loop (9) at a frozen scheduling value: the plant (7)
/// ẋ = A x + B_w w + B_u u, z = C_z x + D_z w + D_uz u, y = C_y x + D_y w, and
/// the controller (6) x̂̇ = (A + B_u K + L C_y) x̂ − L y, u = K x̂.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverLoop {
    /// A, n×n.
    pub a: DMatrix<f64>,
    /// B_u, n×m.
    pub b_u: DMatrix<f64>,
    /// B_w, n×n_w.
    pub b_w: DMatrix<f64>,
    /// C_y, p×n.
    pub c_y: DMatrix<f64>,
    /// D_y, p×n_w.
    pub d_y: DMatrix<f64>,
    /// C_z, n_z×n.
    pub c_z: DMatrix<f64>,
    /// D_z, n_z×n_w.
    pub d_z: DMatrix<f64>,
    /// D_uz, n_z×m.
    pub d_uz: DMatrix<f64>,
    /// State feedback K, m×n.
    pub k: DMatrix<f64>,
    /// Observer gain L, n×p.
    pub l: DMatrix<f64>,
}

impl ObserverLoop {
    /// The Glover–McFarlane performance channel of a strictly proper shaped
    /// plant G_s = (A, B, C, 0) with gains K, L (the four-block loop of
    /// [`super::ncf::four_block`]): w = [v₁ (at y), v₂ (at u)],
    /// z = [y, u], so B_w = [0, B], D_y = [I, 0], C_z = [C; 0],
    /// D_z = [[I, 0], [0, 0]], D_uz = [0; I]; ‖G_K,L‖∞ = 1/b(G_s, K).
    pub fn glover_mcfarlane(gs: &StateSpace, k: &DMatrix<f64>, l: &DMatrix<f64>) -> Self {
        let (n, m, p) = (gs.n(), gs.m(), gs.p());
        let mut b_w = DMatrix::zeros(n, p + m);
        b_w.view_mut((0, p), (n, m)).copy_from(&gs.b);
        let mut d_y = DMatrix::zeros(p, p + m);
        d_y.view_mut((0, 0), (p, p))
            .copy_from(&DMatrix::identity(p, p));
        let mut c_z = DMatrix::zeros(p + m, n);
        c_z.view_mut((0, 0), (p, n)).copy_from(&gs.c);
        let mut d_z = DMatrix::zeros(p + m, p + m);
        d_z.view_mut((0, 0), (p, p))
            .copy_from(&DMatrix::identity(p, p));
        let mut d_uz = DMatrix::zeros(p + m, m);
        d_uz.view_mut((p, 0), (m, m))
            .copy_from(&DMatrix::identity(m, m));
        ObserverLoop {
            a: gs.a.clone(),
            b_u: gs.b.clone(),
            b_w,
            c_y: gs.c.clone(),
            d_y,
            c_z,
            d_z,
            d_uz,
            k: k.clone(),
            l: l.clone(),
        }
    }

    /// States n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Disturbance inputs n_w.
    pub fn nw(&self) -> usize {
        self.b_w.ncols()
    }
    /// Performance outputs n_z.
    pub fn nz(&self) -> usize {
        self.c_z.nrows()
    }
    /// Size of the matrix (8): 2n + n_w + n_z.
    pub fn lmi_size(&self) -> usize {
        2 * self.n() + self.nw() + self.nz()
    }

    /// The same loop in the coordinates x̃ = diag(t) x: Ã = T A T⁻¹,
    /// B̃ = T B, C̃ = C T⁻¹, K̃ = K T⁻¹, L̃ = T L. LMI (8) holds for it with
    /// (T P T, T⁻¹ Q T⁻¹, g) exactly when it holds for this loop with (P, Q, g).
    pub fn scaled(&self, t: &[f64]) -> ObserverLoop {
        let n = self.n();
        let left = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(t));
        let right = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 / t[i] } else { 0.0 });
        ObserverLoop {
            a: &left * &self.a * &right,
            b_u: &left * &self.b_u,
            b_w: &left * &self.b_w,
            c_y: &self.c_y * &right,
            d_y: self.d_y.clone(),
            c_z: &self.c_z * &right,
            d_z: self.d_z.clone(),
            d_uz: self.d_uz.clone(),
            k: &self.k * &right,
            l: &left * &self.l,
        }
    }

    /// The closed loop in the error coordinates (x, e = x − x̂) of eq. (10).
    pub fn error_form(&self) -> StateSpace {
        let n = self.n();
        let bk = &self.b_u * &self.k;
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, 0), (n, n)).copy_from(&(&self.a + &bk));
        a.view_mut((0, n), (n, n)).copy_from(&(-&bk));
        a.view_mut((n, n), (n, n))
            .copy_from(&(&self.a + &self.l * &self.c_y));
        let mut b = DMatrix::zeros(2 * n, self.nw());
        b.view_mut((0, 0), (n, self.nw())).copy_from(&self.b_w);
        b.view_mut((n, 0), (n, self.nw()))
            .copy_from(&(&self.b_w + &self.l * &self.d_y));
        let dk = &self.d_uz * &self.k;
        let mut c = DMatrix::zeros(self.nz(), 2 * n);
        c.view_mut((0, 0), (self.nz(), n))
            .copy_from(&(&self.c_z + &dk));
        c.view_mut((0, n), (self.nz(), n)).copy_from(&(-&dk));
        StateSpace {
            a,
            b,
            c,
            d: self.d_z.clone(),
        }
    }
}

/// The matrix (8) of `lp` at (P, Q, g), symmetric, (2n + n_w + n_z) square.
pub fn lmi8(lp: &ObserverLoop, p: &DMatrix<f64>, q: &DMatrix<f64>, g: f64) -> DMatrix<f64> {
    let (n, nw, nz) = (lp.n(), lp.nw(), lp.nz());
    let size = lp.lmi_size();
    let ak = &lp.a + &lp.b_u * &lp.k;
    let al = &lp.a + &lp.l * &lp.c_y;
    let bk = &lp.b_u * &lp.k;
    let dk = &lp.d_uz * &lp.k;
    let czk = &lp.c_z + &dk;
    let bl = &lp.b_w + &lp.l * &lp.d_y;
    let (o2, o3, o4) = (n, 2 * n, 2 * n + nw);
    let mut f = DMatrix::zeros(size, size);
    // Upper blocks; the lower triangle is their transpose.
    f.view_mut((0, 0), (n, n))
        .copy_from(&(p * ak.transpose() + &ak * p));
    f.view_mut((0, o2), (n, n)).copy_from(&(-&bk));
    f.view_mut((0, o3), (n, nw)).copy_from(&lp.b_w);
    f.view_mut((0, o4), (n, nz))
        .copy_from(&(p * czk.transpose()));
    f.view_mut((o2, o2), (n, n))
        .copy_from(&(al.transpose() * q + q * &al));
    f.view_mut((o2, o3), (n, nw)).copy_from(&(q * &bl));
    f.view_mut((o2, o4), (n, nz)).copy_from(&(-dk.transpose()));
    f.view_mut((o3, o3), (nw, nw))
        .copy_from(&(DMatrix::identity(nw, nw) * -g));
    f.view_mut((o3, o4), (nw, nz))
        .copy_from(&lp.d_z.transpose());
    f.view_mut((o4, o4), (nz, nz))
        .copy_from(&(DMatrix::identity(nz, nz) * -g));
    for j in 0..size {
        for i in (j + 1)..size {
            f[(i, j)] = f[(j, i)];
        }
    }
    // The diagonal blocks are symmetric up to rounding: make them exactly so.
    (&f + f.transpose()) * 0.5
}

/// Largest eigenvalue of a symmetric matrix (nalgebra `SymmetricEigen`).
pub fn max_eig(m: &DMatrix<f64>) -> f64 {
    m.clone()
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (8) is the congruence diag(P, I, I, I) of the bounded-real matrix (14)
    /// of the error form (10) with W = diag(P⁻¹, Q) (eqs. (11)–(13)).
    #[test]
    fn lmi8_is_the_congruence_of_the_bounded_real_matrix() {
        let gs = StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -0.5]),
            b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            c: DMatrix::from_row_slice(1, 2, &[1.0, 0.3]),
            d: DMatrix::zeros(1, 1),
        };
        let k = DMatrix::from_row_slice(1, 2, &[-0.7, -1.1]);
        let l = DMatrix::from_row_slice(2, 1, &[-1.3, -0.4]);
        let lp = ObserverLoop::glover_mcfarlane(&gs, &k, &l);
        let p = DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[1.5, -0.2, -0.2, 0.8]);
        let g = 3.0;
        let f8 = lmi8(&lp, &p, &q, g);
        let cl = lp.error_form();
        let n = 2;
        let pinv = p.clone().try_inverse().unwrap();
        let mut w = DMatrix::zeros(2 * n, 2 * n);
        w.view_mut((0, 0), (n, n)).copy_from(&pinv);
        w.view_mut((n, n), (n, n)).copy_from(&q);
        let (nw, nz) = (lp.nw(), lp.nz());
        let size = 2 * n + nw + nz;
        let mut brl = DMatrix::zeros(size, size);
        brl.view_mut((0, 0), (2 * n, 2 * n))
            .copy_from(&(cl.a.transpose() * &w + &w * &cl.a));
        brl.view_mut((0, 2 * n), (2 * n, nw))
            .copy_from(&(&w * &cl.b));
        brl.view_mut((0, 2 * n + nw), (2 * n, nz))
            .copy_from(&cl.c.transpose());
        brl.view_mut((2 * n, 2 * n), (nw, nw))
            .copy_from(&(DMatrix::identity(nw, nw) * -g));
        brl.view_mut((2 * n, 2 * n + nw), (nw, nz))
            .copy_from(&cl.d.transpose());
        brl.view_mut((2 * n + nw, 2 * n + nw), (nz, nz))
            .copy_from(&(DMatrix::identity(nz, nz) * -g));
        for j in 0..size {
            for i in (j + 1)..size {
                brl[(i, j)] = brl[(j, i)];
            }
        }
        let mut r = DMatrix::identity(size, size);
        r.view_mut((0, 0), (n, n)).copy_from(&p);
        let congruent = &r * brl * &r;
        assert!((congruent - &f8).abs().max() < 1e-12);
        // Scaled coordinates: (8) of the scaled loop at (T P T, T⁻¹ Q T⁻¹) is
        // the congruence diag(T, T⁻¹, I, I) of (8).
        let t = [3.0, 0.25];
        let tm = DMatrix::from_fn(2, 2, |i, j| if i == j { t[i] } else { 0.0 });
        let ti = DMatrix::from_fn(2, 2, |i, j| if i == j { 1.0 / t[i] } else { 0.0 });
        let fs = lmi8(&lp.scaled(&t), &(&tm * &p * &tm), &(&ti * &q * &ti), g);
        let mut c = DMatrix::identity(size, size);
        c.view_mut((0, 0), (n, n)).copy_from(&tm);
        c.view_mut((n, n), (n, n)).copy_from(&ti);
        assert!((&c * &f8 * &c - fs).abs().max() < 1e-12);
    }
}
