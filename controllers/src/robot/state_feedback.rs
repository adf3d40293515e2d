//! State-feedback tracking laws of section III for n = 4.
//!
//! With p1 = √(q1 r1), z = [x2e, x3e, x4e] and P2(t) from (28):
//! - sub-optimal (39): v1 = −r1⁻¹ p1 x1e, v2 = −r2⁻¹ B2ᵀ P2 z;
//! - near-optimal (49): the same v1, v2 + v_na2 with v_na2 = −(P2 B2)⁺ Y_s (52),
//!   Y_s = −r1⁻¹ p1 x1e [(A2*)ᵀ P2 z + P2 G2(z)] + P2 F2 x1e (53).
//!
//! Residue ‖E‖² of (40) and (54): E1 = [∂(F2 x1e)ᵀ/∂x1e] P2 z and
//! E2 = Y_s + P2 B2 v_na2 (v_na2 = 0 for the sub-optimal law), so the
//! near-optimal residue is the sub-optimal one minus the squared projection
//! of Y_s on P2 B2: never larger at the same state.

use nalgebra::{Matrix3, Vector3};

use super::chained::Chained;
use crate::params::ParamError;

/// Weights of (23): Q = diag(q1, q2), R = diag(r1, r2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// q1.
    pub q1: f64,
    /// q2.
    pub q2: f64,
    /// r1.
    pub r1: f64,
    /// r2.
    pub r2: f64,
}

impl Weights {
    /// The paper's r1 = r2 = 20, q1 = q2 = 1.
    pub fn paper() -> Self {
        Weights {
            q1: 1.0,
            q2: 1.0,
            r1: 20.0,
            r2: 20.0,
        }
    }

    /// All four positive and finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (f, v) in [
            ("q1", self.q1),
            ("q2", self.q2),
            ("r1", self.r1),
            ("r2", self.r2),
        ] {
            ParamError::check(
                v.is_finite() && v > 0.0,
                f,
                v,
                "must be positive and finite",
            )?;
        }
        Ok(())
    }

    /// p1 = √(q1 r1) of (27).
    pub fn p1(&self) -> f64 {
        (self.q1 * self.r1).sqrt()
    }
}

/// Which law flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// (39).
    SubOptimal,
    /// (49) with (52)–(53).
    NearOptimal,
}

impl Variant {
    /// From the scenario's `variant` string.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "sub_optimal" => Some(Variant::SubOptimal),
            "near_optimal" => Some(Variant::NearOptimal),
            _ => None,
        }
    }
}

/// One evaluation of a law at a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    /// v1 = u1 − u1d.
    pub v1: f64,
    /// v2 = u2 − u2d.
    pub v2: f64,
    /// The additive term v_na2 (0 for the sub-optimal law).
    pub v_na2: f64,
    /// ‖E‖² of (40) (sub-optimal) or (54) (near-optimal) for this law.
    pub residue: f64,
}

/// (A2*)ᵀ w = [0, w1, w2].
fn a2_star_t(w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(0.0, w[0], w[1])
}

/// Evaluates a law at x_e with P2 = P2(t) and u2d = u2d(t). Hot-path safe.
/// `extra` is added to Y_s before the projection (the observer terms of (72);
/// zero for state feedback).
pub fn evaluate(
    variant: Variant,
    w: &Weights,
    p2: &Matrix3<f64>,
    xe: Chained,
    u2d: f64,
    extra: Vector3<f64>,
) -> Feedback {
    let x1e = xe[0];
    let z = Vector3::new(xe[1], xe[2], xe[3]);
    let pz = p2 * z;
    let b = p2.column(2).into_owned();
    let v1 = -w.p1() * x1e / w.r1;
    let v2_so = -pz[2] / w.r2;
    let g2 = Vector3::new(z[1], z[2], 0.0);
    let f2x = Vector3::new(-0.5 * u2d * x1e * x1e, -u2d * x1e, 0.0);
    let df2x = Vector3::new(-u2d * x1e, -u2d, 0.0);
    let e1 = df2x.dot(&pz);
    let y = (a2_star_t(&pz) + p2 * g2) * v1 + p2 * f2x + extra;
    let v_na2 = match variant {
        Variant::SubOptimal => 0.0,
        Variant::NearOptimal => {
            let bb = b.dot(&b);
            if bb > 0.0 {
                -b.dot(&y) / bb
            } else {
                0.0
            }
        }
    };
    let e2 = y + b * v_na2;
    Feedback {
        v1,
        v2: v2_so + v_na2,
        v_na2,
        residue: e1 * e1 + e2.norm_squared(),
    }
}

/// Running figures of one run: cost (24) split into its state and control
/// parts, and ∫‖E‖² over t ≥ `window_start_s`. Rectangle rule on the
/// controller's own samples (each sample weighted by the time since the last).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunFigures {
    /// ½∫(q1 x1e² + q2 x2e²) dt.
    pub cost_state: f64,
    /// ½∫(r1 v1² + r2 v2²) dt.
    pub cost_control: f64,
    /// ∫‖E‖² dt over t ≥ window start.
    pub residue_integral: f64,
    /// ∫‖E‖² dt over the whole run.
    pub residue_integral_all: f64,
}

impl RunFigures {
    /// Adds one sample held for `dt_s`.
    pub fn add(
        &mut self,
        t_s: f64,
        dt_s: f64,
        w: &Weights,
        xe: Chained,
        fb: &Feedback,
        window_start_s: f64,
    ) {
        self.cost_state += 0.5 * (w.q1 * xe[0] * xe[0] + w.q2 * xe[1] * xe[1]) * dt_s;
        self.cost_control += 0.5 * (w.r1 * fb.v1 * fb.v1 + w.r2 * fb.v2 * fb.v2) * dt_s;
        self.residue_integral_all += fb.residue * dt_s;
        if t_s >= window_start_s {
            self.residue_integral += fb.residue * dt_s;
        }
    }

    /// J = J1 + J2 of (24) over the run.
    pub fn cost(&self) -> f64 {
        self.cost_state + self.cost_control
    }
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

    /// (54) and (76): at any state the near-optimal residue is ≤ the sub-optimal one,
    /// with random positive definite P2 and random states, and strictly lower
    /// where the projection of Y_s on P2 B2 is non-zero.
    #[test]
    fn near_optimal_residue_never_above_sub_optimal() {
        let mut s = 3;
        let w = Weights::paper();
        let mut strictly = 0;
        for _ in 0..10_000 {
            let m = Matrix3::from_fn(|_, _| lcg(&mut s));
            let p2 = m * m.transpose() + Matrix3::identity() * 0.01;
            let xe = [
                3.0 * lcg(&mut s),
                3.0 * lcg(&mut s),
                3.0 * lcg(&mut s),
                3.0 * lcg(&mut s),
            ];
            let u2d = lcg(&mut s);
            let so = evaluate(Variant::SubOptimal, &w, &p2, xe, u2d, Vector3::zeros());
            let no = evaluate(Variant::NearOptimal, &w, &p2, xe, u2d, Vector3::zeros());
            assert!(
                no.residue <= so.residue * (1.0 + 1e-12) + 1e-300,
                "{} > {}",
                no.residue,
                so.residue
            );
            // (76): the same with the observer terms of (72) in Y_o.
            let extra = Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s));
            let so_o = evaluate(Variant::SubOptimal, &w, &p2, xe, u2d, extra);
            let no_o = evaluate(Variant::NearOptimal, &w, &p2, xe, u2d, extra);
            assert!(no_o.residue <= so_o.residue * (1.0 + 1e-12) + 1e-300);
            if no.residue < so.residue * (1.0 - 1e-6) {
                strictly += 1;
            }
            // The additive term is a least-squares minimiser: any other v2 offset does worse.
            for d in [-1e-3, 1e-3] {
                let b = p2.column(2).into_owned();
                let mut e = evaluate(Variant::SubOptimal, &w, &p2, xe, u2d, Vector3::zeros());
                let x1e = xe[0];
                let z = Vector3::new(xe[1], xe[2], xe[3]);
                let pz = p2 * z;
                let y = (Vector3::new(0.0, pz[0], pz[1]) + p2 * Vector3::new(z[1], z[2], 0.0))
                    * e.v1
                    + p2 * Vector3::new(-0.5 * u2d * x1e * x1e, -u2d * x1e, 0.0);
                let e1 = Vector3::new(-u2d * x1e, -u2d, 0.0).dot(&pz);
                e.residue = e1 * e1 + (y + b * (no.v_na2 + d)).norm_squared();
                assert!(e.residue >= no.residue);
            }
        }
        assert!(
            strictly > 9_000,
            "strictly lower at only {strictly} of 10000 states"
        );
    }

    /// (40) against the general form (41): E = Ṗx + P G v + P F x1e +
    /// [Riccati]x − vec[xᵀPBR⁻¹ ∂Gᵀ/∂x_i P x] + vec[∂(F x1e)ᵀ/∂x_i P x],
    /// built here with finite differences in x_e of G and F x1e and with a P2
    /// that satisfies (28) exactly at the instant (Ṗ2 taken from (28)).
    #[test]
    fn residue_matches_the_general_optimality_condition() {
        let mut s = 9;
        let w = Weights::paper();
        for _ in 0..200 {
            let m = Matrix3::from_fn(|_, _| lcg(&mut s));
            let p2 = m * m.transpose() + Matrix3::identity() * 0.1;
            let xe = [lcg(&mut s), lcg(&mut s), lcg(&mut s), lcg(&mut s)];
            let u2d = lcg(&mut s);
            // Full P = diag(p1, P2); B, G(x_e), F x1e in R^4.
            let mut p = nalgebra::Matrix4::zeros();
            p[(0, 0)] = w.p1();
            for i in 0..3 {
                for j in 0..3 {
                    p[(i + 1, j + 1)] = p2[(i, j)];
                }
            }
            let x = nalgebra::Vector4::from(xe);
            let px = p * x;
            let rinv_bt_px = nalgebra::Vector2::new(px[0] / w.r1, px[3] / w.r2);
            let v = -rinv_bt_px;
            let g = |x: &nalgebra::Vector4<f64>| {
                let mut g = nalgebra::Matrix4x2::zeros();
                g[(1, 0)] = x[2];
                g[(2, 0)] = x[3];
                g
            };
            let fx = |x: &nalgebra::Vector4<f64>| {
                nalgebra::Vector4::new(0.0, -0.5 * u2d * x[0] * x[0], -u2d * x[0], 0.0)
            };
            // The Riccati bracket vanishes by (26); the remaining terms:
            let mut e = p * g(&x) * v + p * fx(&x);
            let h = 1e-6;
            for i in 0..4 {
                let mut xp = x;
                let mut xm = x;
                xp[i] += h;
                xm[i] -= h;
                let dg = (g(&xp) - g(&xm)) / (2.0 * h);
                let dfx = (fx(&xp) - fx(&xm)) / (2.0 * h);
                // −xᵀ P B R⁻¹ ∂Gᵀ/∂x_i P x = v ᵀ (∂G/∂x_i)ᵀ P x
                e[i] += (dg.transpose() * px).dot(&v) + dfx.dot(&px);
            }
            let fb = evaluate(Variant::SubOptimal, &w, &p2, xe, u2d, Vector3::zeros());
            assert!(
                (e.norm_squared() - fb.residue).abs() < 1e-6 * (1.0 + fb.residue),
                "{} vs {}",
                e.norm_squared(),
                fb.residue
            );
        }
    }
}
