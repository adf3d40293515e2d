//! Chained form (1) with n = 4 for the car-like robot of section V.
//!
//! Kinematics (83), guide point on the rear (driving) axle:
//! ẋ_c = ρ_c cos θ_c ω_c1, ẏ_c = ρ_c sin θ_c ω_c1,
//! θ̇_c = (ρ_c / l_c) tan φ_c ω_c1, φ̇_c = ω_c2.
//!
//! Coordinates: x1 = x_c, x2 = y_c, x3 = tan θ_c, x4 = tan φ_c / (l_c cos³θ_c);
//! controls: ω_c1 = u1 / (ρ_c cos θ_c),
//! ω_c2 = −3 sin θ_c sin²φ_c u1 / (l_c cos²θ_c) + l_c cos³θ_c cos²φ_c u2.
//! Both maps are one-to-one for θ_c, φ_c ∈ (−π/2, π/2).

use crate::params::ParamError;

/// Chained state x = [x1, x2, x3, x4] of (1).
pub type Chained = [f64; 4];

/// Geometry of the car (section V gives no values; the scenario does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarGeometry {
    /// Driving-wheel radius ρ_c (m).
    pub wheel_radius_m: f64,
    /// Distance between the two wheel-axle centres l_c (m).
    pub wheel_base_m: f64,
}

impl CarGeometry {
    /// Checks both lengths are positive and finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            self.wheel_radius_m.is_finite() && self.wheel_radius_m > 0.0,
            "wheel_radius_m",
            self.wheel_radius_m,
            "must be a positive length",
        )?;
        ParamError::check(
            self.wheel_base_m.is_finite() && self.wheel_base_m > 0.0,
            "wheel_base_m",
            self.wheel_base_m,
            "must be a positive length",
        )
    }

    /// Right-hand side of (83): d/dt [x_c, y_c, θ_c, φ_c] for wheel rate
    /// ω_c1 (rad/s) and steering rate ω_c2 (rad/s).
    pub fn kinematics(
        &self,
        pose: [f64; 4],
        wheel_rate_radps: f64,
        steer_rate_radps: f64,
    ) -> [f64; 4] {
        let [_, _, theta, phi] = pose;
        let v = self.wheel_radius_m * wheel_rate_radps;
        [
            v * theta.cos(),
            v * theta.sin(),
            v * phi.tan() / self.wheel_base_m,
            steer_rate_radps,
        ]
    }

    /// Pose (x_c, y_c, θ_c, φ_c) → chained coordinates.
    pub fn to_chained(&self, pose: [f64; 4]) -> Chained {
        let [xc, yc, theta, phi] = pose;
        let c = theta.cos();
        [
            xc,
            yc,
            theta.tan(),
            phi.tan() / (self.wheel_base_m * c * c * c),
        ]
    }

    /// Chained coordinates → pose, with θ_c, φ_c in (−π/2, π/2).
    pub fn from_chained(&self, x: Chained) -> [f64; 4] {
        let theta = x[2].atan();
        let c = theta.cos();
        let phi = (x[3] * self.wheel_base_m * c * c * c).atan();
        [x[0], x[1], theta, phi]
    }

    /// Chained inputs (u1, u2) → (ω_c1, ω_c2) at `pose`.
    pub fn to_wheel_rates(&self, pose: [f64; 4], u1: f64, u2: f64) -> (f64, f64) {
        let [_, _, theta, phi] = pose;
        let (s, c) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let l = self.wheel_base_m;
        let w1 = u1 / (self.wheel_radius_m * c);
        let w2 = -3.0 * s * sp * sp * u1 / (l * c * c) + l * c * c * c * cp * cp * u2;
        (w1, w2)
    }
}

/// Right-hand side of chained form (1), n = 4.
pub fn chained_rhs(x: Chained, u1: f64, u2: f64) -> Chained {
    [u1, x[2] * u1, x[3] * u1, u2]
}

/// Lie-group product ϑ ∗ ϱ of section II (n = 4).
pub fn group_product(a: Chained, b: Chained) -> Chained {
    let r = b[0];
    [
        a[0] + b[0],
        a[1] + b[1] + r * a[2] + 0.5 * r * r * a[3],
        a[2] + b[2] + r * a[3],
        a[3] + b[3],
    ]
}

/// Group inverse x_d⁻¹ of section II (n = 4).
pub fn group_inverse(xd: Chained) -> Chained {
    let i4 = -xd[3];
    let i3 = -xd[2] - xd[0] * i4;
    let i2 = -xd[1] - xd[0] * i3 - 0.5 * xd[0] * xd[0] * i4;
    [-xd[0], i2, i3, i4]
}

/// Tracking error x_e = x_d⁻¹ ∗ x, explicit for n = 4 as in section V:
/// x1e = x1 − x1d, x2e = x2 − x2d + x1e (x1d x4d − x3d) + ½(x1d² − x1²) x4d,
/// x3e = x3 − x3d − x4d x1e, x4e = x4 − x4d.
pub fn tracking_error(x: Chained, xd: Chained) -> Chained {
    let x1e = x[0] - xd[0];
    [
        x1e,
        x[1] - xd[1] + x1e * (xd[0] * xd[3] - xd[2]) + 0.5 * (xd[0] * xd[0] - x[0] * x[0]) * xd[3],
        x[2] - xd[2] - xd[3] * x1e,
        x[3] - xd[3],
    ]
}

/// Error dynamics (3)/(8)–(10), n = 4, z = [x2e, x3e, x4e], v = u − u_d:
/// ẋ1e = v1; ż = u1d A2* z + B2 v2 + G2(z) v1 + F2 x1e with
/// F2 = [−u2d x1e / 2, −u2d, 0]ᵀ (first entry −u2d x1e^{n−3}/(n−2)!: the
/// print's (n−2)! is inverted).
pub fn error_rhs(xe: Chained, u1d: f64, u2d: f64, v1: f64, v2: f64) -> Chained {
    let [x1e, z1, z2, z3] = xe;
    let _ = z1;
    [
        v1,
        (u1d + v1) * z2 - 0.5 * u2d * x1e * x1e,
        (u1d + v1) * z3 - u2d * x1e,
        v2,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    #[test]
    fn inverse_and_error_agree_with_the_group_product() {
        let mut s = 7;
        for _ in 0..100 {
            let xd = [3.0 * lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s)];
            let x = [3.0 * lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s)];
            let id = group_product(group_inverse(xd), xd);
            let id2 = group_product(xd, group_inverse(xd));
            let e = group_product(group_inverse(xd), x);
            let e2 = tracking_error(x, xd);
            for i in 0..4 {
                assert!(id[i].abs() < 1e-12 && id2[i].abs() < 1e-12);
                assert!((e[i] - e2[i]).abs() < 1e-12, "{e:?} vs {e2:?}");
            }
        }
    }

    /// (3) against the plant: the derivative of x_e(t) = x_d(t)⁻¹ ∗ x(t) by
    /// central differences along (1) and (2) equals `error_rhs`.
    #[test]
    fn error_dynamics_match_finite_differences_of_the_plant() {
        let mut s = 11;
        for _ in 0..200 {
            let x = [2.0 * lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s)];
            let xd = [2.0 * lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s)];
            let (u1d, u2d, v1, v2) = (lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s));
            let (u1, u2) = (u1d + v1, u2d + v2);
            let h = 1e-5;
            let step = |x: Chained, u1: f64, u2: f64, h: f64| {
                // RK4 so the difference quotient is exact to O(h²).
                let k1 = chained_rhs(x, u1, u2);
                let a = |x: Chained, k: Chained, c: f64| {
                    [
                        x[0] + c * k[0],
                        x[1] + c * k[1],
                        x[2] + c * k[2],
                        x[3] + c * k[3],
                    ]
                };
                let k2 = chained_rhs(a(x, k1, h / 2.0), u1, u2);
                let k3 = chained_rhs(a(x, k2, h / 2.0), u1, u2);
                let k4 = chained_rhs(a(x, k3, h), u1, u2);
                let mut y = x;
                for i in 0..4 {
                    y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
                y
            };
            let ep = tracking_error(step(x, u1, u2, h), step(xd, u1d, u2d, h));
            let em = tracking_error(step(x, u1, u2, -h), step(xd, u1d, u2d, -h));
            let fd: Vec<f64> = (0..4).map(|i| (ep[i] - em[i]) / (2.0 * h)).collect();
            let an = error_rhs(tracking_error(x, xd), u1d, u2d, v1, v2);
            for i in 0..4 {
                assert!(
                    (fd[i] - an[i]).abs() < 1e-6,
                    "component {i}: fd {} vs (3) {}",
                    fd[i],
                    an[i]
                );
            }
        }
    }

    #[test]
    fn car_maps_round_trip_and_take_83_into_1() {
        let g = CarGeometry {
            wheel_radius_m: 0.1,
            wheel_base_m: 0.5,
        };
        let mut s = 5;
        for _ in 0..100 {
            let pose = [
                lcg(&mut s),
                lcg(&mut s),
                1.2 * lcg(&mut s),
                1.2 * lcg(&mut s),
            ];
            let back = g.from_chained(g.to_chained(pose));
            for i in 0..4 {
                assert!((back[i] - pose[i]).abs() < 1e-12);
            }
            let (u1, u2) = (lcg(&mut s), lcg(&mut s));
            let (w1, w2) = g.to_wheel_rates(pose, u1, u2);
            let h = 1e-7;
            let d = g.kinematics(pose, w1, w2);
            let plus: [f64; 4] = std::array::from_fn(|i| pose[i] + h * d[i]);
            let minus: [f64; 4] = std::array::from_fn(|i| pose[i] - h * d[i]);
            let (xp, xm) = (g.to_chained(plus), g.to_chained(minus));
            let x = g.to_chained(pose);
            let want = chained_rhs(x, u1, u2);
            for i in 0..4 {
                let fd = (xp[i] - xm[i]) / (2.0 * h);
                assert!(
                    (fd - want[i]).abs() < 1e-4 * (1.0 + want[i].abs()),
                    "{i}: {fd} vs {} at {pose:?} u {u1} {u2}",
                    want[i]
                );
            }
        }
    }
}
