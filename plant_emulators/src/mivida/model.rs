//! MIVIDA platform physics (docs/mivida-model.md has the derivation).
//!
//! Generalised coordinates q ∈ ℝ¹⁵ (all m or rad, inertial axes = payload axes at rest):
//! `q = [u_b (3), u_p (3), θ_p (3), w (6)]`: base translation, payload
//! centre-of-mass translation, payload small rotation, and each proof mass's
//! absolute displacement along its PMA axis. Equations of motion:
//!
//! ```text
//! M q̈ = −K q − C q̇ + e_sh F_sh(t) − Σᵢ lᵢ (k₃ᵢ sᵢ³ + c₂ᵢ ṡᵢ|ṡᵢ| + f_stop,i(sᵢ, ṡᵢ) + k_f,i Iᵢ)
//! M = diag(m_b I₃, m_p I₃, J, m_pm,1..6)
//! K = k_b E_bᵀE_b + Σⱼ Lⱼᵀ Kⱼ Lⱼ + Σᵢ kᵢ lᵢ lᵢᵀ        (C likewise)
//! Lⱼ q = u_p + θ_p × rⱼ − u_b                          (mount j's deflection)
//! sᵢ = lᵢᵀ q = wᵢ − dᵢ·(u_p + θ_p × rᵢ)                 (PMA i's stroke)
//! ```
//!
//! The coil force k_f I pushes the payload along +dᵢ and the proof mass along
//! −dᵢ; the suspension force acts likewise with opposite signs, so at DC the
//! net force on the payload is zero (P2(1) = 0). The accelerometer at r_a
//! measures `a = ü_p + θ̈_p × r_a` (small angles: no centripetal or gravity
//! terms; an IEPE sensor is AC-coupled).
//!
//! Integrated with classic RK4 at the fixed step `step_s`; nothing allocates per step.

use nalgebra::{
    Cholesky, Complex, DMatrix, DVector, Matrix3, SMatrix, SVector, SymmetricEigen, Vector3,
};

use super::params::MividaParams;
use super::shaker::Shaker;
use crate::params::ParamError;
use drivers::devices::mivida::{allocation_matrix, PMA_COUNT};

/// Number of generalised coordinates.
pub const NQ: usize = 15;
type VecQ = SVector<f64, NQ>;
type MatQ = SMatrix<f64, NQ, NQ>;

/// Index of the base's x coordinate (the shaker's input).
const BASE_X: usize = 0;
const PAYLOAD_T: usize = 3;
const PAYLOAD_R: usize = 6;
const PMA_W: usize = 9;

fn skew(r: [f64; 3]) -> Matrix3<f64> {
    Matrix3::new(0.0, -r[2], r[1], r[2], 0.0, -r[0], -r[1], r[0], 0.0)
}

#[derive(Debug, Clone, Copy)]
struct PmaNl {
    k3: f64,
    c2: f64,
    kf: f64,
    i_max: f64,
    s_max: f64,
    k_e: f64,
    k_e3: f64,
    c_e: f64,
}

impl PmaNl {
    /// The nonlinear part of the suspension force on the proof mass, N, and whether the stop is engaged.
    #[inline]
    fn force(&self, s: f64, sd: f64) -> (f64, bool) {
        let mut f = self.k3 * s * s * s + self.c2 * sd * sd.abs();
        let e = s.abs() - self.s_max;
        let contact = e > 0.0;
        if contact {
            let sg = s.signum();
            let push = (self.k_e * e + self.k_e3 * e * e * e + self.c_e * sd * sg).max(0.0);
            f += sg * push;
        }
        (f, contact)
    }
}

/// The platform's constant matrices, built once from the parameters.
#[derive(Debug, Clone)]
pub struct PlatformModel {
    minv: MatQ,
    k: MatQ,
    c: MatQ,
    l: [VecQ; PMA_COUNT],
    nl: [PmaNl; PMA_COUNT],
    /// Accelerometer selection: a = S_a q̈.
    s_a: SMatrix<f64, 3, NQ>,
    mass: MatQ,
    alloc_a_per_n: [[f64; 3]; PMA_COUNT],
    accel_bandwidth_hz: f64,
    accel_scale: [f64; 3],
    /// Unit direction of the shaker's force on the base (base x, y, z).
    shaker_direction: [f64; 3],
}

/// What the linearised model's outputs are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorModel {
    /// The payload's acceleration at the sensor point (no sensor dynamics).
    Truth,
    /// Through the sensor's 2nd-order Butterworth bandwidth and scale error
    /// (what the controller reads, less bias, noise and quantisation).
    Measured,
}

/// A continuous LTI model ẋ = A x + B u, y = C x + D u.
/// Inputs: `[F_shaker (N), I_1..I_6 (A)]`; outputs: acceleration x, y, z (m/s²).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// A (n×n).
    pub a: DMatrix<f64>,
    /// B (n×7).
    pub b: DMatrix<f64>,
    /// C (3×n).
    pub c: DMatrix<f64>,
    /// D (3×7).
    pub d: DMatrix<f64>,
}

impl PlatformModel {
    /// Build from parameters (validated here).
    pub fn new(p: &MividaParams) -> Result<Self, ParamError> {
        p.validate()?;
        let mut mass = MatQ::zeros();
        for k in 0..3 {
            mass[(k, k)] = p.base.mass_kg;
            mass[(PAYLOAD_T + k, PAYLOAD_T + k)] = p.payload.mass_kg;
            for c in 0..3 {
                mass[(PAYLOAD_R + k, PAYLOAD_R + c)] = p.payload.inertia_kgm2[k][c];
            }
        }
        for (i, pm) in p.pmas.iter().enumerate() {
            mass[(PMA_W + i, PMA_W + i)] = pm.proof_mass_kg;
        }
        let minv = mass.try_inverse().ok_or(ParamError {
            field: "payload.inertia_kgm2",
            value: 0.0,
            reason: "mass matrix is singular",
        })?;
        let mut k = MatQ::zeros();
        let mut c = MatQ::zeros();
        let wb = 2.0 * std::f64::consts::PI * p.base.support_frequency_hz;
        let kb = p.base.mass_kg * wb * wb;
        let cb = 2.0 * p.base.support_damping_ratio * p.base.mass_kg * wb;
        for i in 0..3 {
            k[(i, i)] += kb;
            c[(i, i)] += cb;
        }
        for m in &p.mounts {
            let mut lj = SMatrix::<f64, 3, NQ>::zeros();
            let sk = skew(m.position_m);
            for r in 0..3 {
                lj[(r, r)] = -1.0;
                lj[(r, PAYLOAD_T + r)] = 1.0;
                for cc in 0..3 {
                    lj[(r, PAYLOAD_R + cc)] = -sk[(r, cc)];
                }
            }
            let km = Matrix3::from_diagonal(&Vector3::from(m.stiffness_n_per_m));
            let cm = Matrix3::from_diagonal(&Vector3::from(m.damping_ns_per_m));
            k += lj.transpose() * km * lj;
            c += lj.transpose() * cm * lj;
        }
        let mut l = [VecQ::zeros(); PMA_COUNT];
        let mut nl = [PmaNl {
            k3: 0.0,
            c2: 0.0,
            kf: 0.0,
            i_max: 0.0,
            s_max: 0.0,
            k_e: 0.0,
            k_e3: 0.0,
            c_e: 0.0,
        }; PMA_COUNT];
        for (i, pm) in p.pmas.iter().enumerate() {
            let dn = Vector3::from(pm.direction);
            let d = dn / dn.norm();
            let r = Vector3::from(pm.position_m);
            let rxd = r.cross(&d);
            let li = &mut l[i];
            for kk in 0..3 {
                li[PAYLOAD_T + kk] = -d[kk];
                li[PAYLOAD_R + kk] = -rxd[kk];
            }
            li[PMA_W + i] = 1.0;
            k += *li * li.transpose() * pm.stiffness_n_per_m();
            c += *li * li.transpose() * pm.damping_ns_per_m();
            nl[i] = PmaNl {
                k3: pm.cubic_stiffness_n_per_m3,
                c2: pm.quadratic_damping_ns2_per_m2,
                kf: pm.force_constant_n_per_a,
                i_max: pm.current_limit_a,
                s_max: pm.stroke_limit_m,
                k_e: pm.stop_stiffness_n_per_m,
                k_e3: pm.stop_cubic_stiffness_n_per_m3,
                c_e: pm.stop_damping_ns_per_m,
            };
        }
        let mut s_a = SMatrix::<f64, 3, NQ>::zeros();
        let ska = skew(p.accel.position_m);
        for r in 0..3 {
            s_a[(r, PAYLOAD_T + r)] = 1.0;
            for cc in 0..3 {
                s_a[(r, PAYLOAD_R + cc)] = -ska[(r, cc)];
            }
        }
        let alloc_a_per_n = allocation_matrix(&p.pma_geometry()).map_err(|_| ParamError {
            field: "pmas",
            value: 0.0,
            reason: "the PMAs do not span 6-DoF force and torque",
        })?;
        Ok(PlatformModel {
            minv,
            k,
            c,
            l,
            nl,
            s_a,
            mass,
            alloc_a_per_n,
            accel_bandwidth_hz: p.accel.bandwidth_hz,
            accel_scale: [
                1.0 + p.accel.scale_error[0],
                1.0 + p.accel.scale_error[1],
                1.0 + p.accel.scale_error[2],
            ],
            shaker_direction: p.shaker.unit_direction().unwrap_or([1.0, 0.0, 0.0]),
        })
    }

    /// The allocation T_I (A per N), as the PMA driver computes it.
    pub fn allocation_a_per_n(&self) -> &[[f64; 3]; PMA_COUNT] {
        &self.alloc_a_per_n
    }

    /// Undamped natural frequencies, Hz, ascending: √eig(M⁻¹K)/2π, computed
    /// on the symmetric form L⁻¹ K L⁻ᵀ (M = L Lᵀ).
    pub fn undamped_modes_hz(&self) -> Vec<f64> {
        let Some(ch) = Cholesky::new(self.mass) else {
            return Vec::new();
        };
        let linv = ch.l().try_inverse().unwrap_or_else(MatQ::zeros);
        let ks = linv * self.k * linv.transpose();
        let ks = (ks + ks.transpose()) * 0.5;
        let e = SymmetricEigen::new(ks);
        let mut f: Vec<f64> = e
            .eigenvalues
            .iter()
            .map(|&w2| w2.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect();
        f.sort_by(|a, b| a.total_cmp(b));
        f
    }

    /// Damped modes of the mechanical model: (frequency |λ|/2π in Hz, damping
    /// ratio −Re λ/|λ|), one per conjugate pair, ascending in frequency.
    pub fn damped_modes(&self) -> Vec<(f64, f64)> {
        let lm = self.linearised(SensorModel::Truth);
        let ev = lm.a.complex_eigenvalues();
        let mut v: Vec<(f64, f64)> = ev
            .iter()
            .filter(|l| l.im > 0.0)
            .map(|l| (l.norm() / (2.0 * std::f64::consts::PI), -l.re / l.norm()))
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    }

    /// The linearised model about rest (the cubic, quadratic and end-stop terms drop out).
    pub fn linearised(&self, sensor: SensorModel) -> LinearModel {
        let n_mech = 2 * NQ;
        let nu = 1 + PMA_COUNT;
        let mk = self.minv * self.k;
        let mc = self.minv * self.c;
        let mut bq = SMatrix::<f64, NQ, 7>::zeros();
        for (k, d) in self.shaker_direction.iter().enumerate() {
            bq[(BASE_X + k, 0)] = *d;
        }
        for i in 0..PMA_COUNT {
            let col = -self.l[i] * self.nl[i].kf;
            bq.set_column(1 + i, &col);
        }
        let mb = self.minv * bq;
        let mut a = DMatrix::zeros(n_mech, n_mech);
        let mut b = DMatrix::zeros(n_mech, nu);
        for r in 0..NQ {
            a[(r, NQ + r)] = 1.0;
            for cc in 0..NQ {
                a[(NQ + r, cc)] = -mk[(r, cc)];
                a[(NQ + r, NQ + cc)] = -mc[(r, cc)];
            }
            for cc in 0..nu {
                b[(NQ + r, cc)] = mb[(r, cc)];
            }
        }
        // Truth output: a = S_a q̈.
        let ct_q = -(self.s_a * mk);
        let ct_v = -(self.s_a * mc);
        let dt = self.s_a * mb;
        let mut ct = DMatrix::zeros(3, n_mech);
        let mut dtm = DMatrix::zeros(3, nu);
        for r in 0..3 {
            for cc in 0..NQ {
                ct[(r, cc)] = ct_q[(r, cc)];
                ct[(r, NQ + cc)] = ct_v[(r, cc)];
            }
            for cc in 0..nu {
                dtm[(r, cc)] = dt[(r, cc)];
            }
        }
        match sensor {
            SensorModel::Truth => LinearModel {
                a,
                b,
                c: ct,
                d: dtm,
            },
            SensorModel::Measured => {
                // Per axis: ż₁ = z₂, ż₂ = ω_c²(y − z₁) − √2 ω_c z₂, out = (1+e) z₁.
                let wc = 2.0 * std::f64::consts::PI * self.accel_bandwidth_hz;
                let n = n_mech + 6;
                let mut a2 = DMatrix::zeros(n, n);
                let mut b2 = DMatrix::zeros(n, nu);
                let mut c2 = DMatrix::zeros(3, n);
                a2.view_mut((0, 0), (n_mech, n_mech)).copy_from(&a);
                b2.view_mut((0, 0), (n_mech, nu)).copy_from(&b);
                for ax in 0..3 {
                    let z1 = n_mech + 2 * ax;
                    let z2 = z1 + 1;
                    a2[(z1, z2)] = 1.0;
                    a2[(z2, z1)] = -wc * wc;
                    a2[(z2, z2)] = -std::f64::consts::SQRT_2 * wc;
                    for cc in 0..n_mech {
                        a2[(z2, cc)] = wc * wc * ct[(ax, cc)];
                    }
                    for cc in 0..nu {
                        b2[(z2, cc)] = wc * wc * dtm[(ax, cc)];
                    }
                    c2[(ax, z1)] = self.accel_scale[ax];
                }
                LinearModel {
                    a: a2,
                    b: b2,
                    c: c2,
                    d: DMatrix::zeros(3, nu),
                }
            }
        }
    }
}

/// Γ(τ) = ∫₀^τ e^{As} ds B and Φ(τ) = e^{Aτ}, from the exponential of [[A, B], [0, 0]]·τ.
fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, tau_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * tau_s));
    big.view_mut((0, n), (n, m)).copy_from(&(b * tau_s));
    let e = big.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

impl LinearModel {
    /// The same model with the 6 PMA currents replaced by the 3 force channels
    /// through the allocation T_I: inputs `[F_shaker, F_x, F_y, F_z]`.
    pub fn with_allocation(&self, alloc_a_per_n: &[[f64; 3]; PMA_COUNT]) -> LinearModel {
        let mut t = DMatrix::zeros(1 + PMA_COUNT, 4);
        t[(0, 0)] = 1.0;
        for i in 0..PMA_COUNT {
            for c in 0..3 {
                t[(1 + i, 1 + c)] = alloc_a_per_n[i][c];
            }
        }
        LinearModel {
            a: self.a.clone(),
            b: &self.b * &t,
            c: self.c.clone(),
            d: &self.d * &t,
        }
    }

    /// Continuous FRF C (jωI − A)⁻¹ B + D at each frequency (Hz), all inputs.
    pub fn frf_continuous(&self, freqs_hz: &[f64]) -> Vec<DMatrix<Complex<f64>>> {
        let n = self.a.nrows();
        let ac = self.a.map(|x| Complex::new(x, 0.0));
        let bc = self.b.map(|x| Complex::new(x, 0.0));
        let cc = self.c.map(|x| Complex::new(x, 0.0));
        let dc = self.d.map(|x| Complex::new(x, 0.0));
        freqs_hz
            .iter()
            .map(|&f| {
                let jw = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
                let m = DMatrix::from_diagonal_element(n, n, jw) - &ac;
                let x = m
                    .lu()
                    .solve(&bc)
                    .unwrap_or_else(|| DMatrix::zeros(n, bc.ncols()));
                &cc * x + &dc
            })
            .collect()
    }

    /// Discrete FRF of the sampled loop at each frequency (Hz): inputs held
    /// (ZOH) over the cycle `cycle_s` and applied `delay_s` ∈ (0, cycle_s]
    /// after the sample instant at which they were computed; outputs sampled
    /// at the sample instants. With `delay_s = cycle_s` (commands at the next
    /// SYNC) this is exactly `z⁻¹ · [C (zI − Φ)⁻¹ Γ(T) + D]`; in general
    /// `C (zI − Φ)⁻¹ (Φ(T−δ) Γ(δ) z⁻¹ + Γ(T−δ)) + D z⁻¹`, z = e^{jωT}.
    pub fn frf_sampled(
        &self,
        freqs_hz: &[f64],
        cycle_s: f64,
        delay_s: f64,
    ) -> Vec<DMatrix<Complex<f64>>> {
        let n = self.a.nrows();
        let delay = delay_s.clamp(0.0, cycle_s);
        let (phi, gamma_t) = zoh(&self.a, &self.b, cycle_s);
        let (phi_rest, gamma_rest) = zoh(&self.a, &self.b, cycle_s - delay);
        let (_, gamma_d) = zoh(&self.a, &self.b, delay);
        let g1 = &phi_rest * &gamma_d; // × z⁻¹
        let g0 = if delay >= cycle_s {
            DMatrix::zeros(n, self.b.ncols())
        } else {
            gamma_rest
        };
        let _ = gamma_t;
        let cplx = |m: &DMatrix<f64>| m.map(|x| Complex::new(x, 0.0));
        let (phic, g1c, g0c, cc, dc) = (
            cplx(&phi),
            cplx(&g1),
            cplx(&g0),
            cplx(&self.c),
            cplx(&self.d),
        );
        freqs_hz
            .iter()
            .map(|&f| {
                let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f * cycle_s);
                let zinv = Complex::new(1.0, 0.0) / z;
                let m = DMatrix::from_diagonal_element(n, n, z) - &phic;
                let rhs = &g1c * zinv + &g0c;
                let x = m
                    .lu()
                    .solve(&rhs)
                    .unwrap_or_else(|| DMatrix::zeros(n, rhs.ncols()));
                &cc * x + &dc * zinv
            })
            .collect()
    }
}

/// The platform's state and its RK4 integrator.
#[derive(Debug, Clone)]
pub struct PlatformPhysics {
    model: PlatformModel,
    shaker: Shaker,
    /// Force commanded to the shaker's amplifier over the bus, N (added to its profile).
    shaker_cmd_n: f64,
    step_s: f64,
    steps: u64,
    q: VecQ,
    v: VecQ,
    qdd: VecQ,
    /// Sensor filter states per axis: z₁ (filtered acceleration, m/s²), z₂ = ż₁.
    z: [[f64; 2]; 3],
    wc_radps: f64,
    currents_a: [f64; PMA_COUNT],
    current_limited: [bool; PMA_COUNT],
    at_stop: [bool; PMA_COUNT],
}

impl PlatformPhysics {
    /// At rest, zero currents, t = 0.
    pub fn new(p: &MividaParams) -> Result<Self, ParamError> {
        Ok(PlatformPhysics {
            model: PlatformModel::new(p)?,
            shaker: Shaker::new(&p.shaker)?,
            shaker_cmd_n: 0.0,
            step_s: p.step_s,
            steps: 0,
            q: VecQ::zeros(),
            v: VecQ::zeros(),
            qdd: VecQ::zeros(),
            z: [[0.0; 2]; 3],
            wc_radps: 2.0 * std::f64::consts::PI * p.accel.bandwidth_hz,
            currents_a: [0.0; PMA_COUNT],
            current_limited: [false; PMA_COUNT],
            at_stop: [false; PMA_COUNT],
        })
    }

    /// The model's constant matrices.
    pub fn model(&self) -> &PlatformModel {
        &self.model
    }
    /// The shaker.
    pub fn shaker(&self) -> &Shaker {
        &self.shaker
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Time, s (steps × step_s).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.step_s
    }
    /// The RK4 step, s.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Set the coil currents, A; each is clipped to its PMA's limit (a
    /// non-finite value reads as 0). Returns which were clipped.
    pub fn set_currents(&mut self, currents_a: &[f64; PMA_COUNT]) -> [bool; PMA_COUNT] {
        let mut lim = [false; PMA_COUNT];
        for i in 0..PMA_COUNT {
            let m = self.model.nl[i].i_max;
            let c = if currents_a[i].is_finite() {
                currents_a[i]
            } else {
                0.0
            };
            lim[i] = c.abs() > m;
            self.currents_a[i] = c.clamp(-m, m);
        }
        self.current_limited = lim;
        lim
    }

    /// Set the shaker's commanded force, N, added to its programmed profile
    /// (a non-finite value reads as 0).
    pub fn set_shaker_command_n(&mut self, force_n: f64) {
        self.shaker_cmd_n = if force_n.is_finite() { force_n } else { 0.0 };
    }
    /// The shaker's commanded force, N.
    pub fn shaker_command_n(&self) -> f64 {
        self.shaker_cmd_n
    }

    /// The currents applied, A.
    pub fn currents_a(&self) -> [f64; PMA_COUNT] {
        self.currents_a
    }
    /// Did each current clip at its limit when last set?
    pub fn current_limited(&self) -> [bool; PMA_COUNT] {
        self.current_limited
    }

    /// q̈ at (t, q, v), and which PMAs touch their end-stops.
    #[inline]
    fn accel(&self, t_s: f64, q: &VecQ, v: &VecQ) -> (VecQ, [bool; PMA_COUNT]) {
        let m = &self.model;
        let mut f = -(m.k * q) - (m.c * v);
        let fs = self.shaker.force_n(t_s) + self.shaker_cmd_n;
        for (k, d) in m.shaker_direction.iter().enumerate() {
            f[BASE_X + k] += d * fs;
        }
        let mut stop = [false; PMA_COUNT];
        for i in 0..PMA_COUNT {
            let li = &m.l[i];
            let s = li.dot(q);
            let sd = li.dot(v);
            let (fnl, contact) = m.nl[i].force(s, sd);
            stop[i] = contact;
            f.axpy(-(fnl + m.nl[i].kf * self.currents_a[i]), li, 1.0);
        }
        (m.minv * f, stop)
    }

    /// Sensor filter derivative for input acceleration `a` (m/s²):
    /// ż₁ = z₂, ż₂ = ω_c² (a − z₁) − √2 ω_c z₂ (2nd-order Butterworth, per axis).
    #[inline]
    fn filter_deriv(&self, z: &[[f64; 2]; 3], a: &VecQ) -> [[f64; 2]; 3] {
        let w = self.wc_radps;
        let sa = self.model.s_a * a;
        let mut d = [[0.0; 2]; 3];
        for ax in 0..3 {
            d[ax][0] = z[ax][1];
            d[ax][1] = w * w * (sa[ax] - z[ax][0]) - std::f64::consts::SQRT_2 * w * z[ax][1];
        }
        d
    }

    /// One RK4 step of the mechanics and the sensor filter together (the
    /// filter is a continuous ODE in the same integration, so that a current
    /// step at a step boundary reaches the sensor exactly as in the linear model).
    pub fn step(&mut self) {
        let h = self.step_s;
        let t = self.time_s();
        let (q, v, z) = (self.q, self.v, self.z);
        let zadd = |z: &[[f64; 2]; 3], d: &[[f64; 2]; 3], k: f64| {
            let mut o = *z;
            for ax in 0..3 {
                o[ax][0] += k * d[ax][0];
                o[ax][1] += k * d[ax][1];
            }
            o
        };
        let (a1, s1) = self.accel(t, &q, &v);
        let d1 = self.filter_deriv(&z, &a1);
        let (q2, v2, z2) = (
            q + v * (0.5 * h),
            v + a1 * (0.5 * h),
            zadd(&z, &d1, 0.5 * h),
        );
        let (a2, s2) = self.accel(t + 0.5 * h, &q2, &v2);
        let d2 = self.filter_deriv(&z2, &a2);
        let (q3, v3, z3) = (
            q + v2 * (0.5 * h),
            v + a2 * (0.5 * h),
            zadd(&z, &d2, 0.5 * h),
        );
        let (a3, s3) = self.accel(t + 0.5 * h, &q3, &v3);
        let d3 = self.filter_deriv(&z3, &a3);
        let (q4, v4, z4) = (q + v3 * h, v + a3 * h, zadd(&z, &d3, h));
        let (a4, s4) = self.accel(t + h, &q4, &v4);
        let d4 = self.filter_deriv(&z4, &a4);
        self.q = q + (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        self.v = v + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        for ax in 0..3 {
            for k in 0..2 {
                self.z[ax][k] = z[ax][k]
                    + (d1[ax][k] + 2.0 * d2[ax][k] + 2.0 * d3[ax][k] + d4[ax][k]) * (h / 6.0);
            }
        }
        self.steps += 1;
        let (qn, vn) = (self.q, self.v);
        let (qdd, s5) = self.accel(self.time_s(), &qn, &vn);
        self.qdd = qdd;
        for i in 0..PMA_COUNT {
            self.at_stop[i] = s1[i] || s2[i] || s3[i] || s4[i] || s5[i];
        }
    }

    /// The sensor's band-limited acceleration z₁ per axis, m/s² (before scale,
    /// bias, noise and quantisation).
    pub fn filtered_accel_mps2(&self) -> [f64; 3] {
        [self.z[0][0], self.z[1][0], self.z[2][0]]
    }

    /// Acceleration at the sensor point, m/s² (payload axes), at the current state.
    pub fn sensor_accel_mps2(&self) -> [f64; 3] {
        let a = self.model.s_a * self.qdd;
        [a[0], a[1], a[2]]
    }

    /// PMA i's stroke s, m.
    pub fn stroke_m(&self, i: usize) -> f64 {
        self.model.l.get(i).map_or(0.0, |l| l.dot(&self.q))
    }

    /// Was PMA i on an end-stop during the last step?
    pub fn at_stop(&self, i: usize) -> bool {
        self.at_stop.get(i).copied().unwrap_or(false)
    }

    /// Base x displacement, m.
    pub fn base_x_m(&self) -> f64 {
        self.q[BASE_X]
    }

    /// All coordinates q (see the module doc), m or rad.
    pub fn coordinates(&self) -> DVector<f64> {
        DVector::from_iterator(NQ, self.q.iter().copied())
    }
}
