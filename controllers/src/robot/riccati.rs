//! Periodic solution P2(t) of the differential Riccati equation (28),
//!
//! 0 = Ṗ2 + P2 A2(t) + A2ᵀ(t) P2 − P2 B2 r2⁻¹ B2ᵀ P2 + C2ᵀ q2 C2,
//! A2(t) = u1d(t) A2*, B2 = [0 0 1]ᵀ, C2 = [1 0 0],
//!
//! for a u1d of period T and constant q2, r2. Offline: (28) is integrated
//! backwards in time with RK4 from P2 = I, one period at a time, until
//! P2(0) and P2(T) agree to `tol`; the last period is then stored at step
//! T/`knots` together with Ṗ2 (from (28) itself) at every knot. Run time:
//! cubic Hermite interpolation in t mod T, so the stored table's error is
//! O(h⁴) and the lookup never allocates.

use nalgebra::Matrix3;
use thiserror::Error;

/// Why the offline solution failed.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum RiccatiError {
    /// A weight or a step is not positive and finite.
    #[error("{field} = {value}: must be positive and finite")]
    BadParameter {
        /// Field name.
        field: &'static str,
        /// Value given.
        value: f64,
    },
    /// The backward sweep did not become periodic.
    #[error("P2 did not become periodic within {periods} periods (last change {change:e})")]
    NotPeriodic {
        /// Periods integrated.
        periods: usize,
        /// Relative change over the last period.
        change: f64,
    },
    /// P2 lost positive definiteness or became non-finite.
    #[error("P2 is not positive definite at t = {t_s} s")]
    NotPositive {
        /// Where.
        t_s: f64,
    },
}

/// Settings of the offline solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiSpec {
    /// q2 of (23)/(24).
    pub q2: f64,
    /// r2 of (23)/(24).
    pub r2: f64,
    /// Period T of u1d (s).
    pub period_s: f64,
    /// Stored knots over one period (interpolation step T/knots).
    pub knots: usize,
    /// RK4 sub-steps per knot interval.
    pub substeps: usize,
    /// Relative change of P2 over one period that counts as periodic.
    pub tol: f64,
    /// Give up after this many periods.
    pub max_periods: usize,
}

/// Right-hand side Ṗ2 = −(P2 A2 + A2ᵀ P2 − P2 B2 B2ᵀ P2 / r2 + q2 C2ᵀ C2) of (28).
pub fn riccati_rhs(p: &Matrix3<f64>, u1d: f64, q2: f64, r2: f64) -> Matrix3<f64> {
    let mut a = Matrix3::zeros();
    a[(0, 1)] = u1d;
    a[(1, 2)] = u1d;
    let pb = p.column(2).into_owned();
    let mut c = Matrix3::zeros();
    c[(0, 0)] = q2;
    -(p * a + a.transpose() * p - pb * pb.transpose() / r2 + c)
}

/// The stored periodic P2(t).
#[derive(Debug, Clone)]
pub struct PeriodicRiccati {
    period_s: f64,
    step_s: f64,
    p: Vec<Matrix3<f64>>,
    dp: Vec<Matrix3<f64>>,
    periods: usize,
    change: f64,
}

impl PeriodicRiccati {
    /// Solves (28) offline for `u1d` (allocates; not for the hot path).
    pub fn solve(spec: RiccatiSpec, u1d: impl Fn(f64) -> f64) -> Result<Self, RiccatiError> {
        for (field, value) in [
            ("q2", spec.q2),
            ("r2", spec.r2),
            ("period_s", spec.period_s),
            ("tol", spec.tol),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(RiccatiError::BadParameter { field, value });
            }
        }
        for (field, value) in [
            ("knots", spec.knots),
            ("substeps", spec.substeps),
            ("max_periods", spec.max_periods),
        ] {
            if value == 0 {
                return Err(RiccatiError::BadParameter { field, value: 0.0 });
            }
        }
        let n = spec.knots;
        let h = spec.period_s / (n * spec.substeps) as f64;
        let f = |p: &Matrix3<f64>, t: f64| riccati_rhs(p, u1d(t), spec.q2, spec.r2);
        // One RK4 step backwards from t to t − h.
        let back = |p: &Matrix3<f64>, t: f64| {
            let k1 = f(p, t);
            let k2 = f(&(p - k1 * (h / 2.0)), t - h / 2.0);
            let k3 = f(&(p - k2 * (h / 2.0)), t - h / 2.0);
            let k4 = f(&(p - k3 * h), t - h);
            let q = p - (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            (q + q.transpose()) * 0.5
        };
        let mut p = Matrix3::identity();
        let mut table = vec![Matrix3::zeros(); n + 1];
        let mut change = f64::INFINITY;
        for period in 1..=spec.max_periods {
            let start = p;
            table[n] = p;
            for k in (0..n).rev() {
                for j in (0..spec.substeps).rev() {
                    let t = k as f64 * spec.period_s / n as f64 + (j + 1) as f64 * h;
                    p = back(&p, t);
                }
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(RiccatiError::NotPositive {
                        t_s: k as f64 * spec.period_s / n as f64,
                    });
                }
                table[k] = p;
            }
            change = (p - start).norm() / p.norm();
            if change < spec.tol {
                // The stored sweep is the last one; close the table exactly.
                table[n] = table[0];
                for (k, m) in table.iter().enumerate() {
                    if m.cholesky().is_none() {
                        return Err(RiccatiError::NotPositive {
                            t_s: k as f64 * spec.period_s / n as f64,
                        });
                    }
                }
                let dp = table
                    .iter()
                    .enumerate()
                    .map(|(k, m)| f(m, k as f64 * spec.period_s / n as f64))
                    .collect();
                return Ok(PeriodicRiccati {
                    period_s: spec.period_s,
                    step_s: spec.period_s / n as f64,
                    p: table,
                    dp,
                    periods: period,
                    change,
                });
            }
        }
        Err(RiccatiError::NotPeriodic {
            periods: spec.max_periods,
            change,
        })
    }

    /// P2(t) by cubic Hermite interpolation in t mod T. Hot-path safe.
    pub fn eval(&self, t_s: f64) -> Matrix3<f64> {
        let tau = t_s.rem_euclid(self.period_s);
        let n = self.p.len() - 1;
        let k = ((tau / self.step_s) as usize).min(n - 1);
        let s = (tau - k as f64 * self.step_s) / self.step_s;
        let h = self.step_s;
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        self.p[k] * h00 + self.dp[k] * (h10 * h) + self.p[k + 1] * h01 + self.dp[k + 1] * (h11 * h)
    }

    /// Period T (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Interpolation step (s).
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Periods integrated until periodic.
    pub fn periods(&self) -> usize {
        self.periods
    }

    /// Relative change of P2 over the last period integrated.
    pub fn periodicity_change(&self) -> f64 {
        self.change
    }

    /// The stored knots P2(k T / knots), k = 0..=knots.
    pub fn knots(&self) -> &[Matrix3<f64>] {
        &self.p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With u1d constant the periodic solution is the algebraic Riccati
    /// solution; check the residual of the ARE (independent of the sweep).
    #[test]
    fn constant_u1d_gives_the_algebraic_solution() {
        let spec = RiccatiSpec {
            q2: 1.0,
            r2: 20.0,
            period_s: 10.0,
            knots: 100,
            substeps: 20,
            tol: 1e-12,
            max_periods: 200,
        };
        let r = PeriodicRiccati::solve(spec, |_| 0.7).unwrap();
        let p = r.eval(3.3);
        let res = riccati_rhs(&p, 0.7, 1.0, 20.0);
        assert!(res.norm() < 1e-9 * p.norm(), "ARE residual {}", res.norm());
    }

    #[test]
    fn bad_weights_are_refused_by_name() {
        let spec = RiccatiSpec {
            q2: 1.0,
            r2: -1.0,
            period_s: 10.0,
            knots: 100,
            substeps: 20,
            tol: 1e-12,
            max_periods: 5,
        };
        match PeriodicRiccati::solve(spec, |_| 0.7) {
            Err(RiccatiError::BadParameter { field, .. }) => assert_eq!(field, "r2"),
            other => panic!("{other:?}"),
        }
    }
}
