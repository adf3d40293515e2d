//! Theorem 1's conditions (24) of the autopilot paper as one semidefinite
//! program, solved with clarabel: a common P (P_1 = … = P_q) and one Q_i per
//! local controller C_i, such that LMI (8) ([`super::lmi::lmi8`]) holds for
//! C_i's loop at every frozen scheduling value given for region i, with
//! level g_i.
//!
//! Variables x = [P, Q_1, …, Q_q, g_1, …, g_q (, t)], each symmetric matrix by
//! its upper triangle. Clarabel's standard form is A x + s = b, s ∈ K; a
//! constraint M(x) = M₀ + Σ_k x_k M_k ⪰ 0 is the PSDTriangleConeT row block
//! s = svec(M(x)), i.e. A's column k = −svec(M_k), b = svec(M₀), where svec
//! stacks the upper triangle column by column with the off-diagonals × √2.
//!
//! [`Objective::SumOfLevels`] (the design): minimise Σ g_i subject to
//! −F_j − ε I ⪰ 0 for every loop j (F_j ≺ 0 made non-strict with the stated
//! ε) and P − ε I ⪰ 0, Q_i − ε I ⪰ 0.
//!
//! [`Objective::MaxEigenvalue`] (by how much, when the first is infeasible):
//! minimise t subject to t I − F_j ⪰ 0, ε I ⪯ P ⪯ bound I, ε I ⪯ Q_i ⪯ bound I
//! and g_i ≤ g_max: the smallest achievable largest eigenvalue of the
//! matrices (8) with the normalisation P, Q_i ⪯ bound I (t < 0: feasible).
//!
//! The returned P, Q_i, g_i are re-checked by the caller with
//! [`super::lmi::max_eig`], outside the solver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;
use thiserror::Error;

use super::lmi::{lmi8, ObserverLoop};

/// Why the SDP gave no solution.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum CommonPError {
    /// Loops of different sizes, a region index out of range, no loop.
    #[error("common-P LMI: {0}")]
    Input(&'static str),
    /// Clarabel reported the problem infeasible (or stopped without a solution).
    #[error("common-P LMI: clarabel status {0}")]
    NotSolved(String),
    /// Clarabel refused the problem data.
    #[error("common-P LMI: clarabel setup: {0}")]
    Setup(String),
}

/// What the SDP minimises (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// min Σ g_i, strict LMIs with margin ε.
    SumOfLevels,
    /// min t with F_j ⪯ t I, P and Q_i within [ε, bound]·I, g_i ≤ g_max.
    MaxEigenvalue {
        /// Upper bound of P and of each Q_i (normalisation), as a multiple of I.
        bound: f64,
        /// Upper bound of each g_i.
        g_max: f64,
    },
}

/// The SDP's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct CommonPSolution {
    /// The common P.
    pub p: DMatrix<f64>,
    /// Q_1 … Q_q.
    pub q: Vec<DMatrix<f64>>,
    /// Levels g_1 … g_q.
    pub g: Vec<f64>,
    /// t of [`Objective::MaxEigenvalue`] (NaN for `SumOfLevels`).
    pub t: f64,
    /// Clarabel's status, as text.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solver time, s.
    pub solve_time_s: f64,
}

/// svec: upper triangle column by column, off-diagonals × √2.
pub fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut v = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            v.push(if i == j {
                m[(i, j)]
            } else {
                std::f64::consts::SQRT_2 * 0.5 * (m[(i, j)] + m[(j, i)])
            });
        }
    }
    v
}

/// The symmetric basis matrix of variable k (upper-triangle order) of size n.
fn basis(n: usize, k: usize) -> DMatrix<f64> {
    let mut idx = 0;
    let mut e = DMatrix::zeros(n, n);
    for j in 0..n {
        for i in 0..=j {
            if idx == k {
                e[(i, j)] = 1.0;
                e[(j, i)] = 1.0;
                return e;
            }
            idx += 1;
        }
    }
    e
}

/// The symmetric matrix whose upper-triangle entries are `x`.
fn unpack(n: usize, x: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    let mut idx = 0;
    for j in 0..n {
        for i in 0..=j {
            m[(i, j)] = x[idx];
            m[(j, i)] = x[idx];
            idx += 1;
        }
    }
    m
}

/// One PSD constraint M₀ + Σ_k x_k M_k ⪰ 0, the M_k sparse by variable.
struct Psd {
    m0: DMatrix<f64>,
    terms: Vec<(usize, DMatrix<f64>)>,
}

/// Solve (24) for `loops` = (region i, loop of C_i at one frozen value).
pub fn solve_common_p(
    loops: &[(usize, ObserverLoop)],
    regions: usize,
    eps: f64,
    objective: Objective,
) -> Result<CommonPSolution, CommonPError> {
    let first = &loops.first().ok_or(CommonPError::Input("no loop given"))?.1;
    let n = first.n();
    let size = first.lmi_size();
    if loops
        .iter()
        .any(|(i, l)| *i >= regions || l.n() != n || l.lmi_size() != size)
    {
        return Err(CommonPError::Input(
            "every loop needs the same sizes and a region index < regions",
        ));
    }
    if !(eps.is_finite() && eps > 0.0) {
        return Err(CommonPError::Input("eps must be finite and > 0"));
    }
    let nt = n * (n + 1) / 2;
    let p_var = |k: usize| k;
    let q_var = |i: usize, k: usize| nt + i * nt + k;
    let g_var = |i: usize| nt * (1 + regions) + i;
    let t_var = nt * (1 + regions) + regions;
    let relaxed = matches!(objective, Objective::MaxEigenvalue { .. });
    let nvar = t_var + usize::from(relaxed);
    let zero_n = DMatrix::zeros(n, n);
    let eye_n = DMatrix::<f64>::identity(n, n);
    let mut psd = Vec::new();
    for (i, lp) in loops {
        let f0 = lmi8(lp, &zero_n, &zero_n, 0.0);
        let mut terms = Vec::new();
        // −F: coefficients are −(F(E_k) − F₀).
        for k in 0..nt {
            let e = basis(n, k);
            terms.push((p_var(k), -(lmi8(lp, &e, &zero_n, 0.0) - &f0)));
            terms.push((q_var(*i, k), -(lmi8(lp, &zero_n, &e, 0.0) - &f0)));
        }
        terms.push((g_var(*i), -(lmi8(lp, &zero_n, &zero_n, 1.0) - &f0)));
        let m0 = if relaxed {
            terms.push((t_var, DMatrix::identity(size, size)));
            -f0
        } else {
            -f0 - DMatrix::<f64>::identity(size, size) * eps
        };
        psd.push(Psd { m0, terms });
    }
    // P − εI ⪰ 0, Q_i − εI ⪰ 0 (and bound·I − P ⪰ 0, bound·I − Q_i ⪰ 0).
    let mut lower_upper = |var: &dyn Fn(usize) -> usize| {
        psd.push(Psd {
            m0: &eye_n * -eps,
            terms: (0..nt).map(|k| (var(k), basis(n, k))).collect(),
        });
        if let Objective::MaxEigenvalue { bound, .. } = objective {
            psd.push(Psd {
                m0: &eye_n * bound,
                terms: (0..nt).map(|k| (var(k), -basis(n, k))).collect(),
            });
        }
    };
    lower_upper(&p_var);
    for i in 0..regions {
        lower_upper(&|k| q_var(i, k));
    }
    // Assemble A (triplets), b and the cones.
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    for c in &psd {
        let row0 = b.len();
        b.extend(svec(&c.m0));
        for (var, m) in &c.terms {
            for (r, v) in svec(m).into_iter().enumerate() {
                if v != 0.0 {
                    ri.push(row0 + r);
                    ci.push(*var);
                    vi.push(-v);
                }
            }
        }
        cones.push(SupportedConeT::PSDTriangleConeT(c.m0.nrows()));
    }
    // g_i ≥ 0 always; g_i ≤ g_max when relaxed: rows of a nonnegative cone.
    let mut nonneg = 0;
    for i in 0..regions {
        ri.push(b.len());
        ci.push(g_var(i));
        vi.push(-1.0);
        b.push(0.0);
        nonneg += 1;
        if let Objective::MaxEigenvalue { g_max, .. } = objective {
            ri.push(b.len());
            ci.push(g_var(i));
            vi.push(1.0);
            b.push(g_max);
            nonneg += 1;
        }
    }
    cones.push(NonnegativeConeT(nonneg));
    let a = CscMatrix::new_from_triplets(b.len(), nvar, ri, ci, vi);
    let mut c = vec![0.0; nvar];
    if relaxed {
        c[t_var] = 1.0;
    } else {
        for i in 0..regions {
            c[g_var(i)] = 1.0;
        }
    }
    let pmat = CscMatrix::zeros((nvar, nvar));
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pmat, &c, &a, &b, &cones, settings)
        .map_err(|e| CommonPError::Setup(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    let status = format!("{:?}", sol.status);
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(CommonPError::NotSolved(status));
    }
    let x = &sol.x;
    Ok(CommonPSolution {
        p: unpack(n, &x[0..nt]),
        q: (0..regions)
            .map(|i| unpack(n, &x[q_var(i, 0)..q_var(i, 0) + nt]))
            .collect(),
        g: (0..regions).map(|i| x[g_var(i)]).collect(),
        t: if relaxed { x[t_var] } else { f64::NAN },
        status,
        iterations: sol.iterations,
        solve_time_s: sol.solve_time,
    })
}

#[cfg(test)]
mod tests {
    use super::super::hinf::hinf_norm;
    use super::super::lmi::max_eig;
    use super::super::ncf::{four_block, ncfsyn};
    use super::super::ss::StateSpace;
    use super::*;

    fn plant(k2: f64) -> StateSpace {
        StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k2, -0.4]),
            b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            d: DMatrix::zeros(1, 1),
        }
    }

    #[test]
    fn svec_matches_the_trace_inner_product() {
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 2.0, 3.0, 2.0, 5.0, 6.0, 3.0, 6.0, 9.0]);
        let b = DMatrix::from_row_slice(3, 3, &[2.0, -1.0, 0.5, -1.0, 1.0, 4.0, 0.5, 4.0, -3.0]);
        let dot: f64 = svec(&a).iter().zip(svec(&b)).map(|(x, y)| x * y).sum();
        assert!((dot - (&a * &b).trace()).abs() < 1e-12);
    }

    /// One point: the LMI's level is an upper bound of the loop's H∞ norm
    /// (the bounded-real lemma), close to it (within the conservatism of the
    /// block-diagonal W), and the returned matrices pass the eigenvalue check.
    #[test]
    fn level_bounds_the_hinf_norm_of_one_loop() {
        let gs = plant(2.0);
        let d = ncfsyn(&gs, 1.2).unwrap();
        let lp = ObserverLoop::glover_mcfarlane(&gs, &d.k, &d.l);
        let s = solve_common_p(&[(0, lp.clone())], 1, 1e-6, Objective::SumOfLevels).unwrap();
        let norm = hinf_norm(&four_block(&gs, &d.controller(&gs)), 1e-10)
            .unwrap()
            .0;
        assert!(s.g[0] >= norm * (1.0 - 1e-6), "g {} norm {norm}", s.g[0]);
        assert!(s.g[0] < 3.0 * norm, "g {} norm {norm}", s.g[0]);
        assert!(max_eig(&lmi8(&lp, &s.p, &s.q[0], s.g[0])) < 0.0);
    }
}
