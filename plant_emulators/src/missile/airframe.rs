//! The pitch-axis rigid body: angle of attack α, pitch rate q and Mach M,
//! integrated with RK4 at a fixed step, plus its trim and Jacobian
//! linearisation (the autopilot paper's eqs. (2)–(3)).
//!
//! # Equations (point mass in the pitch plane, gravity neglected as in the
//! benchmark; body x forward, z down)
//!
//! With V = a M, q̄ = 0.7 p M², X = q̄ S C_A, Z = q̄ S C_N:
//!
//! ```text
//! α̇ = q̄ S / (m V) · (C_N cos α − C_A sin α) + q
//! q̇ = q̄ S d / I_yy · C_M
//! Ṁ = q̄ S / (m a) · (C_N sin α + C_A cos α)      (0 with `hold_mach`;
//!                                                 a constant with `prescribed_mach_rate_per_s`)
//! ```
//!
//! (from u̇ = X/m − q w, ẇ = Z/m + q u with u = V cos α, w = V sin α; the
//! same as `nhcho91/FlightGNC.jl`'s rigid-body missile without gravity; with
//! C_A = 0 the α̇ equation is Reichert's α̇ = K_α M C_N cos α + q,
//! K_α = 0.7 p S/(m a)). The Mach equation is what makes Mach change in the
//! paper's Fig. 5: drag from C_A and from the normal force at incidence.
//!
//! Normal acceleration (specific force along body z, in g = 9.80665 m/s²,
//! the unit the paper uses) at a point x_a ahead of the c.g.:
//! η = (q̄ S C_N / m − x_a q̇) / g. Positive α gives negative η (lift is −z).

use nalgebra::DMatrix;

use super::aero::{AeroCoefficients, AirframeParams, DEG_PER_RAD};
use crate::params::ParamError;

/// Standard gravity, m/s²: the unit "g" of the normal acceleration.
pub const G0_MPS2: f64 = 9.80665;

/// Airframe state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AirframeState {
    /// Angle of attack α, rad.
    pub alpha_rad: f64,
    /// Pitch rate q, rad/s.
    pub q_radps: f64,
    /// Mach number M.
    pub mach: f64,
}

/// Time derivatives of [`AirframeState`], and the pitch acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AirframeRates {
    /// α̇, rad/s.
    pub alpha_dot: f64,
    /// q̇, rad/s².
    pub q_dot: f64,
    /// Ṁ, 1/s.
    pub mach_dot: f64,
}

/// The airframe model with its parameters (coefficients already scaled).
#[derive(Debug, Clone, PartialEq)]
pub struct AirframeModel {
    /// The parameters as given.
    pub params: AirframeParams,
    /// Nominal × scale.
    pub coeff: AeroCoefficients,
}

impl AirframeModel {
    /// Validate and build.
    pub fn new(params: &AirframeParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(AirframeModel {
            coeff: params.effective(),
            params: params.clone(),
        })
    }

    /// The state derivatives at state `x` with fin angle δ = `delta_rad`.
    pub fn rates(&self, x: &AirframeState, delta_rad: f64) -> AirframeRates {
        let p = &self.params;
        let c = &self.coeff;
        let m = x.mach.max(1e-3);
        let qbar = p.dyn_pressure_pa(m);
        let v = p.sound_speed_mps * m;
        let cn = c.c_n(x.alpha_rad, m, delta_rad);
        let cm = c.c_m(x.alpha_rad, m, delta_rad);
        let ca = c.a_a;
        let (s, co) = x.alpha_rad.sin_cos();
        let force = qbar * p.area_m2 / p.mass_kg;
        AirframeRates {
            alpha_dot: force / v * (cn * co - ca * s) + x.q_radps,
            q_dot: qbar * p.area_m2 * p.diameter_m / p.iyy_kgm2 * cm,
            mach_dot: match (p.hold_mach, p.prescribed_mach_rate_per_s) {
                (true, _) => 0.0,
                (false, Some(r)) => {
                    if x.mach <= p.prescribed_mach_floor && r < 0.0 {
                        0.0
                    } else {
                        r
                    }
                }
                (false, None) => force / p.sound_speed_mps * (cn * s + ca * co),
            },
        }
    }

    /// Normal acceleration η, g, at `x_a_m` ahead of the c.g.
    pub fn normal_accel_g(&self, x: &AirframeState, delta_rad: f64, x_a_m: f64) -> f64 {
        let p = &self.params;
        let qbar = p.dyn_pressure_pa(x.mach);
        let cn = self.coeff.c_n(x.alpha_rad, x.mach, delta_rad);
        let qd = self.rates(x, delta_rad).q_dot;
        (qbar * p.area_m2 * cn / p.mass_kg - x_a_m * qd) / G0_MPS2
    }

    /// One RK4 step of `h_s` with the fin held at `delta_rad`.
    pub fn rk4(&self, x: &AirframeState, delta_rad: f64, h_s: f64) -> AirframeState {
        let add = |x: &AirframeState, k: &AirframeRates, s: f64| AirframeState {
            alpha_rad: x.alpha_rad + s * k.alpha_dot,
            q_radps: x.q_radps + s * k.q_dot,
            mach: x.mach + s * k.mach_dot,
        };
        let k1 = self.rates(x, delta_rad);
        let k2 = self.rates(&add(x, &k1, 0.5 * h_s), delta_rad);
        let k3 = self.rates(&add(x, &k2, 0.5 * h_s), delta_rad);
        let k4 = self.rates(&add(x, &k3, h_s), delta_rad);
        AirframeState {
            alpha_rad: x.alpha_rad
                + h_s / 6.0
                    * (k1.alpha_dot + 2.0 * k2.alpha_dot + 2.0 * k3.alpha_dot + k4.alpha_dot),
            q_radps: x.q_radps
                + h_s / 6.0 * (k1.q_dot + 2.0 * k2.q_dot + 2.0 * k3.q_dot + k4.q_dot),
            mach: x.mach
                + h_s / 6.0 * (k1.mach_dot + 2.0 * k2.mach_dot + 2.0 * k3.mach_dot + k4.mach_dot),
        }
    }

    /// Trim at (α₀, M) with Mach frozen (eq. (2): α̇ = q̇ = 0): the fin angle
    /// δ₀ (rad) with C_M = 0 and the pitch rate q₀ (rad/s) with α̇ = 0.
    pub fn trim(&self, alpha_rad: f64, mach: f64) -> (f64, f64) {
        let c = &self.coeff;
        let a = alpha_rad * DEG_PER_RAD;
        let cm_alpha =
            c.a_m * a * a * a + c.b_m * a * a.abs() + c.c_m * (-7.0 + 8.0 * mach / 3.0) * a;
        let delta_rad = -cm_alpha / c.d_m / DEG_PER_RAD;
        let x = AirframeState {
            alpha_rad,
            q_radps: 0.0,
            mach,
        };
        let q = -self.rates(&x, delta_rad).alpha_dot;
        (delta_rad, q)
    }

    /// The Jacobian linearisation (eq. (3)) at trim (α₀, M), Mach frozen (the
    /// scheduling parameter), with the fin servo (ω, ζ) in the model:
    /// states [α, q, δ, δ̇], input δ_c (rad), outputs [η (g) at `x_a_m`, q].
    pub fn linearise(
        &self,
        alpha_rad: f64,
        mach: f64,
        omega_rad_s: f64,
        zeta: f64,
        x_a_m: f64,
    ) -> LinearAirframe {
        let p = &self.params;
        let c = &self.coeff;
        let (delta0, q0) = self.trim(alpha_rad, mach);
        let qbar = p.dyn_pressure_pa(mach);
        let v = p.sound_speed_mps * mach;
        let kf = qbar * p.area_m2 / p.mass_kg;
        let ka = kf / v;
        let kq = qbar * p.area_m2 * p.diameter_m / p.iyy_kgm2;
        let cn = c.c_n(alpha_rad, mach, delta0);
        let (s, co) = alpha_rad.sin_cos();
        let cn_a = c.dcn_dalpha(alpha_rad, mach);
        let cm_a = c.dcm_dalpha(alpha_rad, mach);
        let cn_d = c.d_n * DEG_PER_RAD;
        let cm_d = c.d_m * DEG_PER_RAD;
        let mut a = DMatrix::zeros(4, 4);
        a[(0, 0)] = ka * (cn_a * co - cn * s - c.a_a * co);
        a[(0, 1)] = 1.0;
        a[(0, 2)] = ka * cn_d * co;
        a[(1, 0)] = kq * cm_a;
        a[(1, 2)] = kq * cm_d;
        a[(2, 3)] = 1.0;
        a[(3, 2)] = -omega_rad_s * omega_rad_s;
        a[(3, 3)] = -2.0 * zeta * omega_rad_s;
        let mut b = DMatrix::zeros(4, 1);
        b[(3, 0)] = omega_rad_s * omega_rad_s;
        let mut cm = DMatrix::zeros(2, 4);
        cm[(0, 0)] = (kf * cn_a - x_a_m * kq * cm_a) / G0_MPS2;
        cm[(0, 2)] = (kf * cn_d - x_a_m * kq * cm_d) / G0_MPS2;
        cm[(1, 1)] = 1.0;
        let x0 = AirframeState {
            alpha_rad,
            q_radps: q0,
            mach,
        };
        LinearAirframe {
            a,
            b,
            c: cm,
            alpha0_rad: alpha_rad,
            q0_radps: q0,
            delta0_rad: delta0,
            eta0_g: self.normal_accel_g(&x0, delta0, x_a_m),
            mach,
        }
    }
}

/// The linearised airframe with actuator at one operating point.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearAirframe {
    /// A (4×4), states [α rad, q rad/s, δ rad, δ̇ rad/s].
    pub a: DMatrix<f64>,
    /// B (4×1), input δ_c rad.
    pub b: DMatrix<f64>,
    /// C (2×4), outputs [η g, q rad/s]; D = 0.
    pub c: DMatrix<f64>,
    /// Trim α₀, rad.
    pub alpha0_rad: f64,
    /// Trim q₀, rad/s.
    pub q0_radps: f64,
    /// Trim δ₀, rad.
    pub delta0_rad: f64,
    /// η at trim, g.
    pub eta0_g: f64,
    /// Mach (frozen).
    pub mach: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> AirframeModel {
        AirframeModel::new(&AirframeParams {
            hold_mach: true,
            ..AirframeParams::default()
        })
        .unwrap()
    }

    /// The nonlinear right-hand side on [α, q, δ, δ̇] with the linear servo.
    fn f(m: &AirframeModel, x: &[f64; 4], u: f64, mach: f64) -> [f64; 6] {
        let s = AirframeState {
            alpha_rad: x[0],
            q_radps: x[1],
            mach,
        };
        let r = m.rates(&s, x[2]);
        let (w, z) = (150.0, 0.7);
        [
            r.alpha_dot,
            r.q_dot,
            x[3],
            -w * w * x[2] - 2.0 * z * w * x[3] + w * w * u,
            m.normal_accel_g(&s, x[2], 0.5),
            x[1],
        ]
    }

    #[test]
    fn trim_zeroes_the_rates() {
        let m = model();
        for &mach in &[1.5, 1.95, 2.55, 3.0] {
            let (d0, q0) = m.trim(5f64.to_radians(), mach);
            let r = m.rates(
                &AirframeState {
                    alpha_rad: 5f64.to_radians(),
                    q_radps: q0,
                    mach,
                },
                d0,
            );
            assert!(r.alpha_dot.abs() < 1e-12 && r.q_dot.abs() < 1e-9, "{r:?}");
            assert!(d0.abs() < 30f64.to_radians());
        }
    }

    #[test]
    fn linearisation_matches_finite_differences() {
        let m = model();
        for &mach in &[1.5, 1.95, 2.55, 3.0] {
            let lin = m.linearise(5f64.to_radians(), mach, 150.0, 0.7, 0.5);
            let x0 = [lin.alpha0_rad, lin.q0_radps, lin.delta0_rad, 0.0];
            for j in 0..5 {
                let h = 1e-6;
                let (mut xp, mut xm) = (x0, x0);
                let (mut up, mut um) = (lin.delta0_rad, lin.delta0_rad);
                if j < 4 {
                    xp[j] += h;
                    xm[j] -= h;
                } else {
                    up += h;
                    um -= h;
                }
                let fp = f(&m, &xp, up, mach);
                let fm = f(&m, &xm, um, mach);
                for i in 0..6 {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    let an = match (i, j) {
                        (0..=3, 0..=3) => lin.a[(i, j)],
                        (0..=3, 4) => lin.b[(i, 0)],
                        (4..=5, 0..=3) => lin.c[(i - 4, j)],
                        _ => 0.0,
                    };
                    let scale = fd.abs().max(an.abs()).max(1.0);
                    assert!(
                        (fd - an).abs() < 1e-5 * scale,
                        "M {mach}: d f{i} / d x{j}: fd {fd} analytic {an}"
                    );
                }
            }
        }
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        let m = AirframeModel::new(&AirframeParams::default()).unwrap();
        let x0 = AirframeState {
            alpha_rad: 0.1,
            q_radps: 0.0,
            mach: 3.0,
        };
        let run = |h: f64| {
            let mut x = x0;
            for _ in 0..((0.2 / h).round() as usize) {
                x = m.rk4(&x, 0.02, h);
            }
            x
        };
        let (a, b, c) = (run(1e-3), run(5e-4), run(2.5e-4));
        let e1 = (a.alpha_rad - b.alpha_rad).abs();
        let e2 = (b.alpha_rad - c.alpha_rad).abs();
        assert!(e1 / e2 > 12.0 && e1 / e2 < 20.0, "ratio {}", e1 / e2);
        assert!(c.mach < 3.0, "drag decelerates: {}", c.mach);
    }
}
