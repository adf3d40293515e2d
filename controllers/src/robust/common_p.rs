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
//! Conditioning: the SDP is solved in the coordinates x̃ = T x, T diagonal
//! from Osborne's balancing of Σ_j |A_j| over the loops (the fin servo's
//! states are two orders of magnitude apart); P = T⁻¹ P̃ T⁻¹ and
//! Q_i = T Q̃_i T are returned in the original coordinates (the congruence
//! of [`ObserverLoop::scaled`]).
//!
//! [`Objective::RateMargin`]: a second stage searching, at levels capped
//! near the first stage's, for P, Q_i with room for a scheduling rate.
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
#[derive(Debug, Clone, PartialEq)]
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
    /// Two stages: first `SumOfLevels` (g*_i, and δ = max_i ‖Q*_{i+1} − Q*_i‖₂
    /// in the solver's coordinates); then max r ≥ 0 with
    /// F_j + r w_j E ⪯ −ε I (E: the (2,2) block's selector, w_j: the loop's
    /// `rate_weight`), −δ I ⪯ Q_{i+1} − Q_i ⪯ δ I and g_i ≤ (1 + level_slack)
    /// g*_i: a search for P, Q_i with room for a scheduling rate (the first
    /// stage is feasible for it with r = 0; the bound itself is computed from
    /// the result by the caller). If the second stage fails, the first's answer.
    RateMargin {
        /// Relative slack of the levels in the second stage.
        level_slack: f64,
        /// Per loop (same order): 1/(c_i − b_i) inside an overlap, else 0.
        rate_weight: Vec<f64>,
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
    /// The first stage's levels (min Σ g_i) of [`Objective::RateMargin`]
    /// (= `g` for the other objectives).
    pub g_first_stage: Vec<f64>,
    /// t of [`Objective::MaxEigenvalue`], r of [`Objective::RateMargin`]
    /// (NaN for `SumOfLevels`).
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

/// Diagonal t (x̃ = diag(t) x) balancing the summed magnitudes of the loops' A
/// (Osborne: row and column norms equal off the diagonal).
pub fn balancing(loops: &[(usize, ObserverLoop)]) -> Vec<f64> {
    let n = loops.first().map_or(0, |l| l.1.n());
    let mut m = DMatrix::<f64>::zeros(n, n);
    for (_, l) in loops {
        m += l.a.abs();
    }
    let mut t = vec![1.0; n];
    for _ in 0..50 {
        for i in 0..n {
            let (mut r, mut c) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    r += (m[(i, j)] * t[i] / t[j]).powi(2);
                    c += (m[(j, i)] * t[j] / t[i]).powi(2);
                }
            }
            if r > 0.0 && c > 0.0 {
                t[i] *= (c / r).sqrt().sqrt();
            }
        }
    }
    t
}

/// Solve (24) for `loops` = (region i, loop of C_i at one frozen value).
pub fn solve_common_p(
    loops: &[(usize, ObserverLoop)],
    regions: usize,
    eps: f64,
    objective: Objective,
) -> Result<CommonPSolution, CommonPError> {
    let t = balancing(loops);
    let scaled: Vec<(usize, ObserverLoop)> =
        loops.iter().map(|(i, l)| (*i, l.scaled(&t))).collect();
    let mut s = match &objective {
        Objective::RateMargin {
            level_slack,
            rate_weight,
        } => {
            let first = solve_scaled(&scaled, regions, eps, &Objective::SumOfLevels, None)?;
            let dq = (1..regions)
                .map(|i| (&first.q[i] - &first.q[i - 1]).singular_values().max())
                .fold(0.0, f64::max);
            let g_cap: Vec<f64> = first.g.iter().map(|g| g * (1.0 + level_slack)).collect();
            match solve_scaled(
                &scaled,
                regions,
                eps,
                &objective,
                Some((&g_cap, rate_weight, dq)),
            ) {
                Ok(mut second) => {
                    second.g_first_stage = first.g.clone();
                    second.status = format!("{} / rate stage {}", first.status, second.status);
                    second.iterations += first.iterations;
                    second.solve_time_s += first.solve_time_s;
                    second
                }
                Err(e) => CommonPSolution {
                    status: format!("{} / rate stage failed ({e})", first.status),
                    ..first
                },
            }
        }
        _ => solve_scaled(&scaled, regions, eps, &objective, None)?,
    };
    let n = t.len();
    let tinv = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 / t[i] } else { 0.0 });
    let tm = DMatrix::from_fn(n, n, |i, j| if i == j { t[i] } else { 0.0 });
    s.p = &tinv * &s.p * &tinv;
    s.q = s.q.iter().map(|q| &tm * q * &tm).collect();
    Ok(s)
}

fn solve_scaled(
    loops: &[(usize, ObserverLoop)],
    regions: usize,
    eps: f64,
    objective: &Objective,
    stage2: Option<(&[f64], &[f64], f64)>,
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
    let rate = match stage2 {
        Some((g_cap, rate_weight, dq)) => {
            if g_cap.len() != regions || rate_weight.len() != loops.len() {
                return Err(CommonPError::Input(
                    "RateMargin needs one rate_weight per loop",
                ));
            }
            Some((g_cap, rate_weight, dq))
        }
        None => None,
    };
    let nvar = t_var + usize::from(relaxed || rate.is_some());
    let zero_n = DMatrix::zeros(n, n);
    let eye_n = DMatrix::<f64>::identity(n, n);
    let mut psd = Vec::new();
    for (jl, (i, lp)) in loops.iter().enumerate() {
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
        } else if let Some((_, w, _)) = rate {
            if w[jl] != 0.0 {
                // −F − r w E − εI ⪰ 0.
                let mut e = DMatrix::zeros(size, size);
                for k in n..2 * n {
                    e[(k, k)] = -w[jl];
                }
                terms.push((t_var, e));
            }
            -f0 - DMatrix::<f64>::identity(size, size) * eps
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
                m0: &eye_n * *bound,
                terms: (0..nt).map(|k| (var(k), -basis(n, k))).collect(),
            });
        }
    };
    lower_upper(&p_var);
    for i in 0..regions {
        lower_upper(&|k| q_var(i, k));
    }
    if let Some((_, _, dq)) = rate {
        // δ I ∓ (Q_{i+1} − Q_i) ⪰ 0.
        for i in 0..regions.saturating_sub(1) {
            for sign in [1.0, -1.0] {
                let mut terms = Vec::new();
                for k in 0..nt {
                    terms.push((q_var(i + 1, k), basis(n, k) * -sign));
                    terms.push((q_var(i, k), basis(n, k) * sign));
                }
                psd.push(Psd {
                    m0: &eye_n * dq,
                    terms,
                });
            }
        }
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
        let cap = match objective {
            Objective::MaxEigenvalue { g_max, .. } => Some(*g_max),
            _ => rate.map(|(g_cap, _, _)| g_cap[i]),
        };
        if let Some(cap) = cap {
            ri.push(b.len());
            ci.push(g_var(i));
            vi.push(1.0);
            b.push(cap);
            nonneg += 1;
        }
    }
    if rate.is_some() {
        // r ≥ 0.
        ri.push(b.len());
        ci.push(t_var);
        vi.push(-1.0);
        b.push(0.0);
        nonneg += 1;
    }
    cones.push(NonnegativeConeT(nonneg));
    let a = CscMatrix::new_from_triplets(b.len(), nvar, ri, ci, vi);
    let mut c = vec![0.0; nvar];
    if relaxed {
        c[t_var] = 1.0;
    } else if rate.is_some() {
        c[t_var] = -1.0;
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
        g_first_stage: (0..regions).map(|i| x[g_var(i)]).collect(),
        t: if relaxed || rate.is_some() {
            x[t_var]
        } else {
            f64::NAN
        },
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
