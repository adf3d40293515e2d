//! The car-like robot's kinematics (83) (the paper's section V; guide point
//! on the driving axle): ẋ_c = ρ_c cos θ_c ω_c1, ẏ_c = ρ_c sin θ_c ω_c1,
//! θ̇_c = (ρ_c / l_c) tan φ_c ω_c1, φ̇_c = ω_c2, with the steering angle held
//! inside [−`steer_limit_rad`, `steer_limit_rad`] ⊂ (−π/2, π/2) by a
//! mechanical stop.

/// Pose (x_c m, y_c m, θ_c rad, φ_c rad) and geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Car {
    /// Driving-wheel radius ρ_c (m).
    pub wheel_radius_m: f64,
    /// Wheel-axle distance l_c (m).
    pub wheel_base_m: f64,
    /// Steering stop (rad, < π/2).
    pub steer_limit_rad: f64,
    /// [x_c, y_c, θ_c, φ_c].
    pub pose: [f64; 4],
}

impl Car {
    fn rhs(&self, p: [f64; 4], w1: f64, w2: f64) -> [f64; 4] {
        let v = self.wheel_radius_m * w1;
        [
            v * p[2].cos(),
            v * p[2].sin(),
            v * p[3].tan() / self.wheel_base_m,
            w2,
        ]
    }

    /// One RK4 step of (83) with the drive rates held; the stop clamps φ_c.
    /// Returns whether the stop is engaged.
    pub fn step(&mut self, w1: f64, w2: f64, h: f64) -> bool {
        let p = self.pose;
        let add = |x: [f64; 4], k: [f64; 4], c: f64| -> [f64; 4] {
            std::array::from_fn(|i| x[i] + c * k[i])
        };
        let k1 = self.rhs(p, w1, w2);
        let k2 = self.rhs(add(p, k1, h / 2.0), w1, w2);
        let k3 = self.rhs(add(p, k2, h / 2.0), w1, w2);
        let k4 = self.rhs(add(p, k3, h), w1, w2);
        self.pose =
            std::array::from_fn(|i| p[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        let lim = self.steer_limit_rad;
        let stop = self.pose[3].abs() >= lim;
        self.pose[3] = self.pose[3].clamp(-lim, lim);
        stop
    }
}
