//! The pitch-axis aerodynamics and atmosphere of Reichert's benchmark missile
//! (R. T. Reichert, "Dynamic scheduling of modern-robust-control autopilot
//! designs for missiles", IEEE Control Systems 12(5), 1992 — the autopilot
//! paper's reference [9]), at 20,000 ft.
//!
//! # Coefficients (eq. numbers of the autopilot paper's section 4 do not
//! exist; the forms are the benchmark's)
//!
//! With α and δ in **degrees** (as the benchmark writes them):
//!
//! ```text
//! C_N = a_n α³ + b_n α|α| + c_n (2 − M/3) α + d_n δ      normal force (body z, down)
//! C_M = a_m α³ + b_m α|α| + c_m (−7 + 8M/3) α + d_m δ    pitching moment (nose up)
//! C_A = a_a                                              axial force (body x, forward)
//! ```
//!
//! | coeff. | per degree | per radian (FlightGNC.jl) | source |
//! |---|---|---|---|
//! | a_n | 0.000103 | 19.373 | Reichert 1992; MathWorks `aeromissile_dat.m` |
//! | b_n | −0.00945 | −31.023 | same |
//! | c_n | −0.1696 | −9.717 | same |
//! | d_n | −0.034 | −1.948 | same |
//! | a_m | 0.000215 | 40.44 | same |
//! | b_m | −0.0195 | −64.015 | same |
//! | c_m | 0.051 | 2.922 | same |
//! | d_m | −0.206 | −11.803 | same |
//! | a_a | −0.3 (no unit) | −0.3 | Mracek & Cloutier 1997, via `nhcho91/FlightGNC.jl` |
//!
//! The per-radian column (second public source, `nhcho91/FlightGNC.jl`
//! `src/environments/missiles.jl`, after Mracek & Cloutier, AIAA 97-3767) is
//! the per-degree value times (180/π)^k for the power k of α; the test
//! `coefficients_match_the_per_radian_source` checks all eight.
//!
//! Airframe (same sources): S = 0.0409 m², d = 0.2286 m, m = 204.02 kg
//! (burned out), I_yy = 247.44 kg·m².
//!
//! # Atmosphere
//!
//! Fixed altitude 20,000 ft (6096 m). The benchmark's static pressure
//! 973.3 lbf/ft² = 46.60 kPa and speed of sound 1036.4 ft/s = 315.9 m/s
//! (Reichert 1992; MathWorks' data). The International Standard Atmosphere
//! (ISO 2533, troposphere: T = 288.15 − 0.0065 h K, p = 101325 (T/288.15)^5.25588)
//! gives 46.56 kPa and 316.0 m/s at 6096 m; the test `atmosphere_matches_isa`
//! checks both within 0.2 %. Dynamic pressure q̄ = ½ ρ V² = ½ γ p M² = 0.7 p M²
//! (γ = 1.4).
//!
//! # Uncertainty hooks
//!
//! Each of the nine coefficients is multiplied by its own scale factor
//! (`[emulator.airframe.scale]`, default 1): the paper's ±25 % on the moment
//! coefficients is `scale.a_m = 1.25` etc.

use serde::Deserialize;

use crate::params::{finite, positive, ParamError};

/// Degrees per radian.
pub const DEG_PER_RAD: f64 = 180.0 / std::f64::consts::PI;

/// The nine aerodynamic coefficients, per degree (a_a has no unit).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AeroCoefficients {
    /// a_n, per degree³.
    pub a_n: f64,
    /// b_n, per degree².
    pub b_n: f64,
    /// c_n, per degree.
    pub c_n: f64,
    /// d_n, per degree of fin.
    pub d_n: f64,
    /// a_m, per degree³.
    pub a_m: f64,
    /// b_m, per degree².
    pub b_m: f64,
    /// c_m, per degree.
    pub c_m: f64,
    /// d_m, per degree of fin.
    pub d_m: f64,
    /// a_a, the axial-force coefficient C_A (dimensionless, negative = drag).
    pub a_a: f64,
}

impl AeroCoefficients {
    /// The benchmark's values (see the module table).
    pub const BENCHMARK: AeroCoefficients = AeroCoefficients {
        a_n: 0.000103,
        b_n: -0.00945,
        c_n: -0.1696,
        d_n: -0.034,
        a_m: 0.000215,
        b_m: -0.0195,
        c_m: 0.051,
        d_m: -0.206,
        a_a: -0.3,
    };

    /// Each coefficient times its scale factor.
    pub fn scaled(&self, s: &AeroScale) -> AeroCoefficients {
        AeroCoefficients {
            a_n: self.a_n * s.a_n,
            b_n: self.b_n * s.b_n,
            c_n: self.c_n * s.c_n,
            d_n: self.d_n * s.d_n,
            a_m: self.a_m * s.a_m,
            b_m: self.b_m * s.b_m,
            c_m: self.c_m * s.c_m,
            d_m: self.d_m * s.d_m,
            a_a: self.a_a * s.a_a,
        }
    }

    /// C_N(α, M, δ), α and δ in rad (converted to the benchmark's degrees).
    pub fn c_n(&self, alpha_rad: f64, mach: f64, delta_rad: f64) -> f64 {
        let a = alpha_rad * DEG_PER_RAD;
        let d = delta_rad * DEG_PER_RAD;
        self.a_n * a * a * a
            + self.b_n * a * a.abs()
            + self.c_n * (2.0 - mach / 3.0) * a
            + self.d_n * d
    }

    /// C_M(α, M, δ), α and δ in rad.
    pub fn c_m(&self, alpha_rad: f64, mach: f64, delta_rad: f64) -> f64 {
        let a = alpha_rad * DEG_PER_RAD;
        let d = delta_rad * DEG_PER_RAD;
        self.a_m * a * a * a
            + self.b_m * a * a.abs()
            + self.c_m * (-7.0 + 8.0 * mach / 3.0) * a
            + self.d_m * d
    }

    /// ∂C_N/∂α, per rad.
    pub fn dcn_dalpha(&self, alpha_rad: f64, mach: f64) -> f64 {
        let a = alpha_rad * DEG_PER_RAD;
        (3.0 * self.a_n * a * a + 2.0 * self.b_n * a.abs() + self.c_n * (2.0 - mach / 3.0))
            * DEG_PER_RAD
    }

    /// ∂C_M/∂α, per rad.
    pub fn dcm_dalpha(&self, alpha_rad: f64, mach: f64) -> f64 {
        let a = alpha_rad * DEG_PER_RAD;
        (3.0 * self.a_m * a * a + 2.0 * self.b_m * a.abs() + self.c_m * (-7.0 + 8.0 * mach / 3.0))
            * DEG_PER_RAD
    }
}

impl Default for AeroCoefficients {
    fn default() -> Self {
        Self::BENCHMARK
    }
}

/// Scale factors on the coefficients (the uncertainty hooks), default 1.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeroScale {
    /// Scale of a_n.
    pub a_n: f64,
    /// Scale of b_n.
    pub b_n: f64,
    /// Scale of c_n.
    pub c_n: f64,
    /// Scale of d_n.
    pub d_n: f64,
    /// Scale of a_m.
    pub a_m: f64,
    /// Scale of b_m.
    pub b_m: f64,
    /// Scale of c_m.
    pub c_m: f64,
    /// Scale of d_m.
    pub d_m: f64,
    /// Scale of a_a.
    pub a_a: f64,
}

impl Default for AeroScale {
    fn default() -> Self {
        AeroScale {
            a_n: 1.0,
            b_n: 1.0,
            c_n: 1.0,
            d_n: 1.0,
            a_m: 1.0,
            b_m: 1.0,
            c_m: 1.0,
            d_m: 1.0,
            a_a: 1.0,
        }
    }
}

impl AeroScale {
    /// Every factor finite and within [0, 10]; names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = [
            ("airframe.scale.a_n", self.a_n),
            ("airframe.scale.b_n", self.b_n),
            ("airframe.scale.c_n", self.c_n),
            ("airframe.scale.d_n", self.d_n),
            ("airframe.scale.a_m", self.a_m),
            ("airframe.scale.b_m", self.b_m),
            ("airframe.scale.c_m", self.c_m),
            ("airframe.scale.d_m", self.d_m),
            ("airframe.scale.a_a", self.a_a),
        ];
        for (name, v) in f {
            ParamError::check(
                v.is_finite() && (0.0..=10.0).contains(&v),
                name,
                v,
                "must be within 0..10",
            )?;
        }
        Ok(())
    }
}

/// Static pressure p at 20,000 ft, Pa (973.3 lbf/ft², Reichert 1992).
pub const P_20KFT_PA: f64 = 973.3 * 47.880_258_98;
/// Speed of sound at 20,000 ft, m/s (1036.4 ft/s, Reichert 1992).
pub const A_20KFT_MPS: f64 = 1036.4 * 0.3048;

/// ISA troposphere at `h_m` (m): (static pressure Pa, speed of sound m/s).
/// ISO 2533: T = 288.15 − 0.0065 h, p = 101325 (T/288.15)^(g0/(R L)), R = 287.05287.
pub fn isa_troposphere(h_m: f64) -> (f64, f64) {
    let t = 288.15 - 0.0065 * h_m;
    let exponent = 9.80665 / (287.052_87 * 0.0065);
    let p = 101_325.0 * (t / 288.15).powf(exponent);
    (p, (1.4 * 287.052_87 * t).sqrt())
}

/// The airframe: geometry, mass, atmosphere, coefficients
/// (`[emulator.airframe]`). Defaults are the benchmark's.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct AirframeParams {
    /// Reference area S, m².
    pub area_m2: f64,
    /// Reference length (diameter) d, m.
    pub diameter_m: f64,
    /// Mass m, kg.
    pub mass_kg: f64,
    /// Pitch inertia I_yy, kg·m².
    pub iyy_kgm2: f64,
    /// Static pressure p, Pa.
    pub pressure_pa: f64,
    /// Speed of sound a, m/s.
    pub sound_speed_mps: f64,
    /// Nominal coefficients (per degree).
    pub coefficients: AeroCoefficients,
    /// Scale factors on the coefficients (uncertainty).
    pub scale: AeroScale,
    /// Hold Mach constant (true: the axial equation is not integrated, Mach
    /// stays at its initial value; false: Ṁ from the axial equation).
    pub hold_mach: bool,
    /// A prescribed Mach profile instead of the axial equation: Ṁ = this
    /// constant (1/s), until Mach reaches `prescribed_mach_floor`. None: the
    /// axial equation. Ignored with `hold_mach`.
    pub prescribed_mach_rate_per_s: Option<f64>,
    /// Lowest Mach of the prescribed profile.
    pub prescribed_mach_floor: f64,
}

impl Default for AirframeParams {
    fn default() -> Self {
        AirframeParams {
            area_m2: 0.0409,
            diameter_m: 0.2286,
            mass_kg: 204.02,
            iyy_kgm2: 247.44,
            pressure_pa: P_20KFT_PA,
            sound_speed_mps: A_20KFT_MPS,
            coefficients: AeroCoefficients::BENCHMARK,
            scale: AeroScale::default(),
            hold_mach: false,
            prescribed_mach_rate_per_s: None,
            prescribed_mach_floor: 1.5,
        }
    }
}

impl AirframeParams {
    /// Check every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("airframe.area_m2", self.area_m2)?;
        positive("airframe.diameter_m", self.diameter_m)?;
        positive("airframe.mass_kg", self.mass_kg)?;
        positive("airframe.iyy_kgm2", self.iyy_kgm2)?;
        positive("airframe.pressure_pa", self.pressure_pa)?;
        positive("airframe.sound_speed_mps", self.sound_speed_mps)?;
        let c = &self.coefficients;
        for (name, v) in [
            ("airframe.coefficients.a_n", c.a_n),
            ("airframe.coefficients.b_n", c.b_n),
            ("airframe.coefficients.c_n", c.c_n),
            ("airframe.coefficients.d_n", c.d_n),
            ("airframe.coefficients.a_m", c.a_m),
            ("airframe.coefficients.b_m", c.b_m),
            ("airframe.coefficients.c_m", c.c_m),
            ("airframe.coefficients.d_m", c.d_m),
            ("airframe.coefficients.a_a", c.a_a),
        ] {
            finite(name, v)?;
        }
        if let Some(r) = self.prescribed_mach_rate_per_s {
            finite("airframe.prescribed_mach_rate_per_s", r)?;
        }
        positive("airframe.prescribed_mach_floor", self.prescribed_mach_floor)?;
        self.scale.validate()
    }

    /// The coefficients in effect (nominal × scale).
    pub fn effective(&self) -> AeroCoefficients {
        self.coefficients.scaled(&self.scale)
    }

    /// Dynamic pressure q̄ = 0.7 p M², Pa.
    pub fn dyn_pressure_pa(&self, mach: f64) -> f64 {
        0.7 * self.pressure_pa * mach * mach
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_match_the_per_radian_source() {
        // nhcho91/FlightGNC.jl, src/environments/missiles.jl (per radian).
        let per_rad = [
            (AeroCoefficients::BENCHMARK.a_n, 3, 19.373),
            (AeroCoefficients::BENCHMARK.b_n, 2, -31.023),
            (AeroCoefficients::BENCHMARK.c_n, 1, -9.717),
            (AeroCoefficients::BENCHMARK.d_n, 1, -1.948),
            (AeroCoefficients::BENCHMARK.a_m, 3, 40.44),
            (AeroCoefficients::BENCHMARK.b_m, 2, -64.015),
            (AeroCoefficients::BENCHMARK.c_m, 1, 2.922),
            (AeroCoefficients::BENCHMARK.d_m, 1, -11.803),
        ];
        for (deg, k, rad) in per_rad {
            let conv = deg * DEG_PER_RAD.powi(k);
            // The source rounds to 3 decimals (5 significant digits).
            assert!(
                (conv - rad).abs() <= 6e-4 * rad.abs(),
                "{deg} per deg^{k} = {conv} per rad^{k}, source {rad}"
            );
        }
    }

    #[test]
    fn atmosphere_matches_isa() {
        let (p, a) = isa_troposphere(20_000.0 * 0.3048);
        assert!((P_20KFT_PA - p).abs() / p < 2e-3, "{P_20KFT_PA} vs ISA {p}");
        assert!(
            (A_20KFT_MPS - a).abs() / a < 2e-3,
            "{A_20KFT_MPS} vs ISA {a}"
        );
        assert!((P_20KFT_PA - 46_600.0).abs() < 50.0);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let c = AeroCoefficients::BENCHMARK;
        for &al in &[-0.3, -0.05, 0.0873, 0.2, 0.34] {
            for &m in &[1.5, 2.2, 3.0] {
                let h = 1e-6;
                let fd_n = (c.c_n(al + h, m, 0.01) - c.c_n(al - h, m, 0.01)) / (2.0 * h);
                let fd_m = (c.c_m(al + h, m, 0.01) - c.c_m(al - h, m, 0.01)) / (2.0 * h);
                assert!((fd_n - c.dcn_dalpha(al, m)).abs() < 1e-5 * fd_n.abs().max(1.0));
                assert!((fd_m - c.dcm_dalpha(al, m)).abs() < 1e-5 * fd_m.abs().max(1.0));
            }
        }
    }
}
