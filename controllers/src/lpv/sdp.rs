//! Frequency-wise LMIs → one clarabel SDP.
//!
//! clarabel's standard form is `min qᵀx s.t. Ax + s = b, s ∈ K`. An LMI
//! F(x) = F₀ + Σⱼ xⱼ Fⱼ ⪰ 0 enters as `b = svec(F₀)`, column j of A =
//! −svec(Fⱼ), with svec the upper triangle column by column,
//! ((0,0),(0,1),(1,1),(0,2),…), off-diagonals × √2 (`PSDTriangleConeT`).
//! A complex Hermitian H = Hr + jHi is PSD iff the real [[Hr, −Hi], [Hi, Hr]] is.

use super::{CMat, LpvError};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

/// An SDP under construction.
#[derive(Debug, Default)]
pub struct Sdp {
    nvar: usize,
    ii: Vec<usize>,
    jj: Vec<usize>,
    vv: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// A solved SDP.
#[derive(Debug, Clone)]
pub struct SdpSolution {
    /// The primal solution.
    pub x: Vec<f64>,
    /// `Solved` or `AlmostSolved` (reduced accuracy, accepted).
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solver wall time, s (the last attempt).
    pub solve_s: f64,
    /// clarabel's scaled primal residual ‖Ax + s − b‖ / max(1, ‖b‖ + ‖x‖ + ‖s‖).
    pub res_primal: f64,
    /// clarabel's scaled dual residual.
    pub res_dual: f64,
    /// Absolute and relative duality gap |qᵀx − dual objective|.
    pub gap_abs: f64,
    /// Relative duality gap.
    pub gap_rel: f64,
    /// Attempts that failed before this one (numerical retries, [`Sdp::solve`]).
    pub retries: u32,
    /// The dual point z (one entry per constraint row), for [`Sdp::dual_check`].
    pub z: Vec<f64>,
}

/// Independent check of a primal point against the constraints as built
/// (not clarabel's scaled residuals): the slack F(x) = b − Ax of every cone.
#[derive(Debug, Clone, Copy)]
pub struct PrimalCheck {
    /// Smallest eigenvalue of F(x) over the PSD cones (≥ 0: feasible).
    pub min_psd_eig: f64,
    /// Largest |b − Ax| over the equality rows.
    pub max_eq_residual: f64,
}

/// Independent check of a dual point ([`Sdp::dual_check`]).
#[derive(Debug, Clone, Copy)]
pub struct DualCheck {
    /// Largest |Aᵀz + q| (0 at a dual-feasible z).
    pub max_abs_residual: f64,
    /// ‖Aᵀz + q‖₂.
    pub residual_norm: f64,
    /// The dual objective −bᵀz (a lower bound on qᵀx only when the residual is 0).
    pub dual_obj: f64,
    /// ‖z‖₂.
    pub norm_z: f64,
    /// Smallest eigenvalue of z over the PSD cones (and smallest entry of the
    /// nonnegative ones): ≥ 0 in the dual cone.
    pub min_cone_eig: f64,
}

/// Smallest eigenvalue of the n×n symmetric matrix with svec `v`.
fn min_svec_eig(n: usize, v: &[f64]) -> f64 {
    let mut m = DMatrix::<f64>::zeros(n, n);
    let mut k = 0;
    for col in 0..n {
        for row in 0..=col {
            let x = if row == col {
                v[k]
            } else {
                v[k] / std::f64::consts::SQRT_2
            };
            m[(row, col)] = x;
            m[(col, row)] = x;
            k += 1;
        }
    }
    m.symmetric_eigenvalues()
        .iter()
        .fold(f64::INFINITY, |a, &b| a.min(b))
}

/// Solver options.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// clarabel's chordal decomposition (its default: on).
    pub chordal: bool,
    /// Iteration cap.
    pub max_iter: u32,
    /// clarabel's threads (0 = its default).
    pub threads: u32,
    /// Algorithm 1's formulation: lifted (per-frequency local copies of
    /// X(e^{jω}), Y(e^{jω}) tied to the coefficients by sparse equalities,
    /// [`super::lmis::Param::Local`]) or direct (every cone on every
    /// coefficient). Same feasible set; the lifted KKT system factors locally.
    pub lifted: bool,
    /// clarabel's sparse LDLᵀ for the KKT system.
    pub kkt: KktSolver,
    /// clarabel's `tol_feas` (its default 1e-8): the primal and dual residuals
    /// are relative to ‖x‖, so an absolute LMI error of tol_feas·‖x‖ is accepted.
    pub tol_feas: f64,
    /// clarabel's `tol_gap_abs` and `tol_gap_rel` (default 1e-8).
    pub tol_gap: f64,
    /// η_ref, Hz: Algorithm 1's solver variable is τ = η_ref² t (t = η⁻²) and
    /// the δθ rows of the stability LMI are congruence-scaled by η_ref, so
    /// that the t block and the objective are O(1) at the optimum instead of
    /// ≈ 5e-3 beside the ζ⁻² block (same feasible set). 0: unscaled (τ = t).
    /// Algorithm 1 replaces it by the previous iterate's η from iteration 2.
    pub eta_ref_hz: f64,
    /// Algorithm 1's rate-bounded stability LMI in its exact compact form
    /// (cone 4m instead of 6m real rows, [`super::lmis::stability_lmi`]).
    pub compact_rate: bool,
    /// First attempt with the robust settings (100× clarabel's static KKT
    /// regularisation, 1e-6, and 50 equilibration passes), the retry with
    /// clarabel's defaults; false: the other way round. At order 40 every
    /// first attempt with the defaults failed (NumericalError) and solved on
    /// the robust retry (docs/mivida-design.md).
    pub robust_first: bool,
    /// clarabel's `tol_ktratio` (its default 1e-6): the κ/τ ratio below which
    /// a point with small residuals and gap counts as solved.
    pub tol_ktratio: f64,
    /// Trust region R of Algorithm 1's SDP, in the scaled units of its
    /// coefficients: |Xᵢ(a,b) − X_c,ᵢ(a,b)| ≤ R and |Yᵢ(a,b) − Y_c,ᵢ(a,b)| ≤ R
    /// (i ≥ 1) as 2(2n + 1)m² linear rows ([`super::alg1::build_sdp`]). It bounds
    /// the feasible set, so that the dual has an interior and clarabel's
    /// residuals (relative to ‖x‖, ‖z‖) certify the gap. Legitimate only where
    /// it is inactive at the optimum (docs/mivida-design.md: η unchanged when
    /// R is doubled). 0 (default): no trust region.
    pub trust_radius: f64,
    /// Variable scaling: every column outside the objective (q_j = 0) is
    /// solved for as x̃_j = x_j / var_scale. clarabel's residuals are relative
    /// to ‖x‖, and Algorithm 1's coefficients and local X(e^{jω}), Y(e^{jω})
    /// reach 10²–10³ (scaled units, order 8) beside t ≈ 5e-3: without it the
    /// dual residual hides a gap error rᵀx of the order of t itself
    /// (docs/mivida-design.md). 0 or 1 (default 0): unscaled.
    pub var_scale: f64,
}

/// clarabel's direct KKT solver (`direct_solve_method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KktSolver {
    /// QDLDL (clarabel's default, always built).
    Qdldl,
    /// faer's supernodal LDLᵀ (needs the `faer` feature of `controllers`).
    Faer,
}

impl KktSolver {
    /// Whether this build has faer (the `faer` feature).
    pub const FAER_BUILT: bool = cfg!(feature = "faer");

    /// clarabel's name for it.
    pub fn name(self) -> &'static str {
        match self {
            KktSolver::Qdldl => "qdldl",
            KktSolver::Faer => "faer",
        }
    }
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            chordal: true,
            max_iter: 200,
            threads: 0,
            lifted: true,
            kkt: KktSolver::Qdldl,
            tol_feas: 1e-8,
            tol_gap: 1e-8,
            eta_ref_hz: 0.0,
            compact_rate: false,
            robust_first: false,
            tol_ktratio: 1e-6,
            trust_radius: 0.0,
            var_scale: 0.0,
        }
    }
}

/// svec of a real symmetric matrix (upper triangle by columns, off-diagonal × √2).
pub fn svec_real(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for c in 0..n {
        for r in 0..=c {
            let v = 0.5 * (m[(r, c)] + m[(c, r)]);
            out.push(if r == c {
                v
            } else {
                v * std::f64::consts::SQRT_2
            });
        }
    }
    out
}

/// The real 2n×2n embedding [[Re H, −Im H], [Im H, Re H]] of a Hermitian H.
pub fn embed(h: &CMat) -> DMatrix<f64> {
    let n = h.nrows();
    let mut r = DMatrix::zeros(2 * n, 2 * n);
    for i in 0..n {
        for j in 0..n {
            let v = h[(i, j)];
            r[(i, j)] = v.re;
            r[(i + n, j + n)] = v.re;
            r[(i, j + n)] = -v.im;
            r[(i + n, j)] = v.im;
        }
    }
    r
}

/// svec of the real embedding of a Hermitian matrix, directly.
pub fn svec_herm(h: &CMat) -> Vec<f64> {
    let n = h.nrows();
    let nn = 2 * n;
    let s2 = std::f64::consts::SQRT_2;
    let mut out = Vec::with_capacity(nn * (nn + 1) / 2);
    for c in 0..nn {
        for r in 0..=c {
            let (i, j) = (r % n, c % n);
            // Hermitian part, so that a slightly non-Hermitian input is symmetrised.
            let v = 0.5 * (h[(i, j)] + h[(j, i)].conj());
            let e = match (r < n, c < n) {
                (true, true) | (false, false) => v.re,
                (true, false) => -v.im,
                (false, true) => v.im,
            };
            out.push(if r == c { e } else { e * s2 });
        }
    }
    out
}

impl Sdp {
    /// An empty SDP in `nvar` variables.
    pub fn new(nvar: usize) -> Self {
        Sdp {
            nvar,
            ..Default::default()
        }
    }

    /// Number of variables.
    pub fn nvar(&self) -> usize {
        self.nvar
    }

    /// Number of constraint rows so far.
    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// Number of nonzeros of A so far.
    pub fn nnz(&self) -> usize {
        self.vv.len()
    }

    fn push_svec(&mut self, f0: Vec<f64>, fj: &[(usize, Vec<f64>)]) {
        let r0 = self.b.len();
        for (j, col) in fj {
            for (r, &v) in col.iter().enumerate() {
                if v != 0.0 {
                    self.ii.push(r0 + r);
                    self.jj.push(*j);
                    self.vv.push(-v);
                }
            }
        }
        self.b.extend(f0);
    }

    /// F₀ + Σ xⱼ Fⱼ ⪰ 0, Hermitian (complex) matrices.
    pub fn add_herm_lmi(&mut self, f0: &CMat, fj: &[(usize, CMat)]) {
        let n = f0.nrows();
        let cols: Vec<(usize, Vec<f64>)> = fj.iter().map(|(j, f)| (*j, svec_herm(f))).collect();
        self.push_svec(svec_herm(f0), &cols);
        self.cones.push(SupportedConeT::PSDTriangleConeT(2 * n));
    }

    /// F₀ + Σ xⱼ Fⱼ ⪰ 0, real symmetric matrices.
    pub fn add_real_lmi(&mut self, f0: &DMatrix<f64>, fj: &[(usize, DMatrix<f64>)]) {
        let n = f0.nrows();
        let cols: Vec<(usize, Vec<f64>)> = fj.iter().map(|(j, f)| (*j, svec_real(f))).collect();
        self.push_svec(svec_real(f0), &cols);
        self.cones.push(SupportedConeT::PSDTriangleConeT(n));
    }

    /// b₀ + Σ aⱼ xⱼ = 0.
    pub fn add_eq(&mut self, b0: f64, a: &[(usize, f64)]) {
        let cols: Vec<(usize, Vec<f64>)> = a.iter().map(|(j, v)| (*j, vec![*v])).collect();
        self.push_svec(vec![b0], &cols);
        self.cones.push(SupportedConeT::ZeroConeT(1));
    }

    /// A block of equalities, one per row: Σ aⱼ xⱼ = 0 (one zero cone).
    pub fn add_eqs(&mut self, rows: &[Vec<(usize, f64)>]) {
        if rows.is_empty() {
            return;
        }
        for row in rows {
            let r = self.b.len();
            for &(j, v) in row {
                if v != 0.0 {
                    self.ii.push(r);
                    self.jj.push(j);
                    self.vv.push(v);
                }
            }
            self.b.push(0.0);
        }
        self.cones.push(SupportedConeT::ZeroConeT(rows.len()));
    }

    /// b₀ + Σ aⱼ xⱼ ≥ 0.
    pub fn add_ge(&mut self, b0: f64, a: &[(usize, f64)]) {
        let cols: Vec<(usize, Vec<f64>)> = a.iter().map(|(j, v)| (*j, vec![*v])).collect();
        self.push_svec(vec![b0], &cols);
        self.cones.push(SupportedConeT::NonnegativeConeT(1));
    }

    /// A block of inequalities b₀ + Σ aⱼ xⱼ ≥ 0, one per row (one nonnegative cone).
    pub fn add_ges(&mut self, rows: &[(f64, Vec<(usize, f64)>)]) {
        if rows.is_empty() {
            return;
        }
        for (b0, row) in rows {
            let r = self.b.len();
            for &(j, v) in row {
                if v != 0.0 {
                    self.ii.push(r);
                    self.jj.push(j);
                    self.vv.push(-v);
                }
            }
            self.b.push(*b0);
        }
        self.cones
            .push(SupportedConeT::NonnegativeConeT(rows.len()));
    }

    /// Independent check of a dual point z against the problem as built: the
    /// dual of min qᵀx s.t. b − Ax ∈ K is max −bᵀz s.t. Aᵀz + q = 0, z ∈ K*
    /// (K self-dual here). clarabel's dual residual is relative to
    /// max(1, ‖q‖ + ‖x‖ + ‖z‖), so a large ‖z‖ hides an absolute residual
    /// r = Aᵀz + q whose term rᵀx makes the reported gap no certificate:
    /// qᵀx − (−bᵀz) = zᵀs − rᵀx.
    pub fn dual_check(&self, q: &[f64], z: &[f64]) -> DualCheck {
        let mut r = q.to_vec();
        for ((&i, &j), &v) in self.ii.iter().zip(&self.jj).zip(&self.vv) {
            if let (Some(rj), Some(zi)) = (r.get_mut(j), z.get(i)) {
                *rj += v * zi;
            }
        }
        let dual_obj = -self.b.iter().zip(z).map(|(b, z)| b * z).sum::<f64>();
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let mut min_eig = f64::INFINITY;
        let mut r0 = 0;
        for c in &self.cones {
            match c {
                SupportedConeT::PSDTriangleConeT(n) => {
                    let len = n * (n + 1) / 2;
                    if let Some(zc) = z.get(r0..r0 + len) {
                        min_eig = min_eig.min(min_svec_eig(*n, zc));
                    }
                    r0 += len;
                }
                SupportedConeT::ZeroConeT(n) => r0 += n,
                SupportedConeT::NonnegativeConeT(n) => {
                    for v in z.get(r0..r0 + n).unwrap_or(&[]) {
                        min_eig = min_eig.min(*v);
                    }
                    r0 += n;
                }
                _ => {}
            }
        }
        DualCheck {
            max_abs_residual: r.iter().fold(0.0, |a: f64, v| a.max(v.abs())),
            residual_norm: norm(&r),
            dual_obj,
            norm_z: norm(z),
            min_cone_eig: min_eig,
        }
    }

    /// The slack F(x) = b − Ax checked cone by cone: smallest eigenvalue of
    /// every PSD cone and the largest equality residual.
    pub fn check(&self, x: &[f64]) -> PrimalCheck {
        let mut r = self.b.clone();
        for ((&i, &j), &v) in self.ii.iter().zip(&self.jj).zip(&self.vv) {
            if let Some(xj) = x.get(j) {
                r[i] -= v * xj;
            }
        }
        let mut out = PrimalCheck {
            min_psd_eig: f64::INFINITY,
            max_eq_residual: 0.0,
        };
        let mut r0 = 0;
        for c in &self.cones {
            match c {
                SupportedConeT::PSDTriangleConeT(n) => {
                    let n = *n;
                    let len = n * (n + 1) / 2;
                    let e = min_svec_eig(n, &r[r0..r0 + len]);
                    out.min_psd_eig = out.min_psd_eig.min(e);
                    r0 += len;
                }
                SupportedConeT::ZeroConeT(n) => {
                    for v in &r[r0..r0 + n] {
                        out.max_eq_residual = out.max_eq_residual.max(v.abs());
                    }
                    r0 += n;
                }
                SupportedConeT::NonnegativeConeT(n) => {
                    for v in &r[r0..r0 + n] {
                        out.min_psd_eig = out.min_psd_eig.min(*v);
                    }
                    r0 += n;
                }
                _ => {}
            }
        }
        out
    }

    /// min qᵀx. Accepts `Solved` and `AlmostSolved`; every other status
    /// (infeasible, NumericalError, InsufficientProgress, MaxIterations) is an
    /// error: clarabel often reports an infeasible SDP as NumericalError.
    /// A NumericalError or InsufficientProgress is retried once with the
    /// other settings: 100× clarabel's static KKT regularisation and 50
    /// equilibration passes when the first attempt used the defaults (the
    /// order-40 no-rate design around K_c ≠ 0 failed at its first
    /// interior-point step with them), the defaults when the first attempt
    /// was the robust one (`SolveOptions::robust_first`).
    pub fn solve(&self, q: &[f64], opt: SolveOptions) -> Result<SdpSolution, LpvError> {
        let mut retries = 0;
        loop {
            match self.solve_once(q, opt, opt.robust_first == (retries == 0)) {
                Ok(mut s) => {
                    s.retries = retries;
                    return Ok(s);
                }
                Err((e, retry)) => {
                    if !retry || retries > 0 {
                        return Err(e);
                    }
                    retries += 1;
                }
            }
        }
    }

    fn solve_once(
        &self,
        q: &[f64],
        opt: SolveOptions,
        robust: bool,
    ) -> Result<SdpSolution, (LpvError, bool)> {
        let n = self.nvar;
        let m = self.b.len();
        // x = d ⊙ x̃: the columns outside the objective scaled by var_scale.
        let d: Vec<f64> = (0..n)
            .map(|j| {
                if opt.var_scale > 0.0 && q.get(j).is_some_and(|v| *v == 0.0) {
                    opt.var_scale
                } else {
                    1.0
                }
            })
            .collect();
        let vv: Vec<f64> = self
            .vv
            .iter()
            .zip(&self.jj)
            .map(|(v, &j)| v * d[j])
            .collect();
        let qs: Vec<f64> = q.iter().zip(&d).map(|(a, b)| a * b).collect();
        let a = CscMatrix::new_from_triplets(m, n, self.ii.clone(), self.jj.clone(), vv);
        let p = CscMatrix::<f64>::zeros((n, n));
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(opt.max_iter)
            .chordal_decomposition_enable(opt.chordal)
            .max_threads(opt.threads)
            .direct_solve_method(opt.kkt.name().to_string())
            .tol_feas(opt.tol_feas)
            .tol_gap_abs(opt.tol_gap)
            .tol_gap_rel(opt.tol_gap)
            .tol_ktratio(opt.tol_ktratio)
            .static_regularization_constant(if robust { 1e-6 } else { 1e-8 })
            .equilibrate_max_iter(if robust { 50 } else { 10 })
            .build()
            .map_err(|e| (LpvError::Solver(format!("settings: {e}")), false))?;
        let mut s = DefaultSolver::new(&p, &qs, &a, &self.b, &self.cones, settings)
            .map_err(|e| (LpvError::Solver(format!("setup: {e}")), false))?;
        s.solve();
        let st = s.solution.status;
        let info = &s.info;
        match st {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(SdpSolution {
                x: s.solution.x.iter().zip(&d).map(|(x, d)| x * d).collect(),
                status: format!("{st:?}"),
                iterations: s.solution.iterations,
                solve_s: s.solution.solve_time,
                res_primal: info.res_primal,
                res_dual: info.res_dual,
                gap_abs: info.gap_abs,
                gap_rel: info.gap_rel,
                retries: 0,
                z: s.solution.z.clone(),
            }),
            other => Err((
                LpvError::Solver(format!(
                    "clarabel status {other:?} after {} iterations ({} rows, {} variables{}): infeasible or failed",
                    s.solution.iterations,
                    m,
                    n,
                    if robust { ", 100× static regularisation" } else { ", clarabel's default regularisation" }
                )),
                matches!(
                    other,
                    SolverStatus::NumericalError | SolverStatus::InsufficientProgress
                ),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lpv::C64;

    #[test]
    fn svec_herm_equals_svec_of_embedding() {
        let mut h = CMat::zeros(3, 3);
        let vals = [
            (0, 0, 2.0, 0.0),
            (0, 1, 0.3, -0.7),
            (1, 1, 1.5, 0.0),
            (0, 2, -0.2, 0.4),
            (1, 2, 0.9, 0.1),
            (2, 2, 3.0, 0.0),
        ];
        for (i, j, re, im) in vals {
            h[(i, j)] = C64::new(re, im);
            h[(j, i)] = C64::new(re, -im);
        }
        assert_eq!(svec_herm(&h), svec_real(&embed(&h)));
    }

    #[test]
    fn tiny_lmi_max_eigenvalue() {
        // min t s.t. tI − A ⪰ 0 → t = λmax(A) of a Hermitian A.
        let mut a = CMat::zeros(2, 2);
        a[(0, 0)] = C64::new(1.0, 0.0);
        a[(1, 1)] = C64::new(2.0, 0.0);
        a[(0, 1)] = C64::new(0.0, 1.0);
        a[(1, 0)] = C64::new(0.0, -1.0);
        let mut sdp = Sdp::new(1);
        sdp.add_herm_lmi(&(-a.clone()), &[(0, CMat::identity(2, 2))]);
        let sol = sdp.solve(&[1.0], SolveOptions::default()).unwrap();
        let want = 1.5 + (0.25f64 + 1.0).sqrt();
        assert!((sol.x[0] - want).abs() < 1e-6, "{} vs {want}", sol.x[0]);
        // The independent check: the LMI is active at the optimum (λmin ≈ 0)
        // and violated by exactly 0.1 at t = λmax − 0.1.
        assert!(sdp.check(&sol.x).min_psd_eig.abs() < 1e-6);
        let low = sdp.check(&[want - 0.1]).min_psd_eig;
        assert!((low + 0.1).abs() < 1e-9, "{low}");
    }

    #[test]
    fn dual_check_and_var_scale() {
        // min t s.t. [[t, x], [x, 1]] ⪰ 0 (t ≥ x²), x − 3 ≥ 0 → t = 9 at x = 3;
        // the dual of the inequality row is the multiplier 2x = 6.
        let e = |r: usize, c: usize| {
            let mut m = DMatrix::<f64>::zeros(2, 2);
            m[(r, c)] = 1.0;
            m[(c, r)] = 1.0;
            m * if r == c { 1.0 } else { 0.5 }
        };
        let mut sdp = Sdp::new(2);
        sdp.add_real_lmi(&e(1, 1), &[(0, e(0, 0)), (1, e(0, 1) * 2.0)]);
        sdp.add_ge(-3.0, &[(1, 1.0)]);
        let q = [1.0, 0.0];
        for var_scale in [0.0, 1000.0] {
            let opt = SolveOptions {
                var_scale,
                ..SolveOptions::default()
            };
            let sol = sdp.solve(&q, opt).unwrap();
            assert!((sol.x[0] - 9.0).abs() < 1e-6, "{var_scale}: {:?}", sol.x);
            assert!((sol.x[1] - 3.0).abs() < 1e-6, "{var_scale}: {:?}", sol.x);
            let d = sdp.dual_check(&q, &sol.z);
            assert!((d.dual_obj - 9.0).abs() < 1e-6, "{var_scale}: {d:?}");
            assert!(d.max_abs_residual < 1e-6, "{var_scale}: {d:?}");
            assert!(d.min_cone_eig > -1e-9, "{var_scale}: {d:?}");
            assert!((sol.z[3] - 6.0).abs() < 1e-3, "{var_scale}: {:?}", sol.z);
        }
    }
}
