//! Host-side drivers of the MIVIDA platform (issue 3): the payload
//! accelerometer (MIVIDA_ACCEL in) and the six proof-mass actuators
//! (PMA_CMD_A / PMA_CMD_B out, PMA1..6_STATUS in).
//!
//! # Force allocation
//!
//! The controller sees three actuator channels, the force on the payload
//! along x, y, z (N, payload axes), never the six coil currents. PMA i sits
//! at `r_i` (m, from the payload's centre of mass) and pushes the payload
//! along the unit vector `d_i` with the coil force `k_f,i · I_i` (N; k_f the
//! force constant, N/A). Its wrench on the payload per newton is the column
//! `g_i = [d_i; r_i × d_i]` of the 6×6 matrix G. The allocation is the
//! minimum-norm solution of `G f = [F; 0]` (force F, zero torque about the
//! centre of mass):
//!
//! ```text
//! T_f = G⁺ [I₃; 0₃] = Gᵀ (G Gᵀ)⁻¹ [I₃; 0₃]      (6×3, N per N)
//! T_I = diag(1 / k_f,i) · T_f                    (6×3, A per N)
//! I   = T_I · [force_x_n, force_y_n, force_z_n]ᵀ
//! ```
//!
//! so `G · T_f = [I₃; 0₃]`: the directions times the allocation are the
//! identity on the translational channels and the torques are zero. It is
//! computed once, at construction, from the geometry the scenario gives
//! ([`allocation_matrix`]); the per-cycle path is a 6×3 product. This is the
//! coil (high-frequency) force: below the PMAs' ≈ 25 Hz suspension resonance
//! the force transmitted to the payload is smaller, which is the plant P2's
//! business, not the allocation's.

use super::{flag, put, DeviceDriver, DriverHealth, RxOutcome, RxTracker};
use crate::frame::RxFrame;
use crate::node::Outbox;
use crate::protocol::e2e::COUNTER_MODULUS;
use crate::protocol::{
    MividaAccel, Pma1Status, Pma2Status, Pma3Status, Pma4Status, Pma5Status, Pma6Status, PmaCmdA,
    PmaCmdB, ProtocolError, ShakerCmd,
};

/// Number of proof-mass actuators on the platform (fixed by the DBC: two
/// command frames of three currents).
pub const PMA_COUNT: usize = 6;

/// Where one PMA is and which way it pushes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PmaGeometry {
    /// Position of the actuator's line of action, m, payload axes, from the
    /// payload's centre of mass.
    pub position_m: [f64; 3],
    /// Direction of the coil force on the payload for a positive current
    /// (normalised here; must not be zero).
    pub direction: [f64; 3],
    /// Force constant k_f, N/A (> 0).
    pub force_constant_n_per_a: f64,
}

/// Why a geometry gives no allocation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AllocationError {
    /// A direction is zero or not finite.
    #[error("PMA {index}: direction must be a finite non-zero vector")]
    BadDirection {
        /// PMA index from 0.
        index: usize,
    },
    /// A force constant is not finite and positive.
    #[error("PMA {index}: force constant must be finite and > 0")]
    BadForceConstant {
        /// PMA index from 0.
        index: usize,
    },
    /// A position is not finite.
    #[error("PMA {index}: position must be finite")]
    BadPosition {
        /// PMA index from 0.
        index: usize,
    },
    /// G Gᵀ is singular: the PMAs do not span force and torque in 6 DoF.
    #[error("the PMAs do not span 6-DoF force and torque (G·Gᵀ is singular, pivot {pivot:e})")]
    NotSpanning {
        /// Smallest pivot met, relative to the largest diagonal entry.
        pivot: f64,
    },
}

fn unit(d: [f64; 3]) -> Option<[f64; 3]> {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    Some([d[0] / n, d[1] / n, d[2] / n])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The wrench matrix G (6 rows: Fx, Fy, Fz, Mx, My, Mz about the centre of
/// mass; column i: PMA i's wrench per newton of coil force, `[d_i; r_i × d_i]`,
/// d_i normalised).
pub fn wrench_matrix(
    pmas: &[PmaGeometry; PMA_COUNT],
) -> Result<[[f64; PMA_COUNT]; 6], AllocationError> {
    let mut g = [[0.0; PMA_COUNT]; 6];
    for (i, p) in pmas.iter().enumerate() {
        if !p.position_m.iter().all(|x| x.is_finite()) {
            return Err(AllocationError::BadPosition { index: i });
        }
        let d = unit(p.direction).ok_or(AllocationError::BadDirection { index: i })?;
        let m = cross(p.position_m, d);
        for k in 0..3 {
            g[k][i] = d[k];
            g[3 + k][i] = m[k];
        }
    }
    Ok(g)
}

/// The force allocation T_f = Gᵀ (G Gᵀ)⁻¹ [I₃; 0₃] (row i = PMA i, column c =
/// force channel x, y, z; N of coil force per N commanded). See the module doc.
#[allow(clippy::needless_range_loop)] // index form mirrors the matrix algebra
pub fn force_allocation(
    pmas: &[PmaGeometry; PMA_COUNT],
) -> Result<[[f64; 3]; PMA_COUNT], AllocationError> {
    let g = wrench_matrix(pmas)?;
    // N = G Gᵀ (6×6), solve N Y = [I₃; 0] by Gauss–Jordan with partial pivoting.
    let mut n = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            n[r][c] = (0..PMA_COUNT).map(|i| g[r][i] * g[c][i]).sum();
        }
    }
    let mut y = [[0.0; 3]; 6];
    for (k, row) in y.iter_mut().enumerate().take(3) {
        row[k] = 1.0;
    }
    let scale = (0..6).map(|k| n[k][k]).fold(0.0_f64, f64::max);
    let mut min_pivot = f64::INFINITY;
    for col in 0..6 {
        let p = (col..6)
            .max_by(|&a, &b| n[a][col].abs().total_cmp(&n[b][col].abs()))
            .unwrap_or(col);
        n.swap(col, p);
        y.swap(col, p);
        let piv = n[col][col];
        min_pivot = min_pivot.min(piv.abs() / scale.max(f64::MIN_POSITIVE));
        if piv.is_nan() || piv.abs() <= 1e-12 * scale {
            return Err(AllocationError::NotSpanning { pivot: min_pivot });
        }
        for r in 0..6 {
            if r == col {
                continue;
            }
            let f = n[r][col] / piv;
            if f == 0.0 {
                continue;
            }
            for c in 0..6 {
                n[r][c] -= f * n[col][c];
            }
            for c in 0..3 {
                y[r][c] -= f * y[col][c];
            }
        }
    }
    for r in 0..6 {
        let piv = n[r][r];
        for c in 0..3 {
            y[r][c] /= piv;
        }
    }
    let mut t = [[0.0; 3]; PMA_COUNT];
    for (i, ti) in t.iter_mut().enumerate() {
        for (c, tic) in ti.iter_mut().enumerate() {
            *tic = (0..6).map(|r| g[r][i] * y[r][c]).sum();
        }
    }
    Ok(t)
}

/// The current allocation T_I = diag(1/k_f,i) · T_f (row i = PMA i, A per N
/// of commanded force along x, y, z). See the module doc.
pub fn allocation_matrix(
    pmas: &[PmaGeometry; PMA_COUNT],
) -> Result<[[f64; 3]; PMA_COUNT], AllocationError> {
    for (i, p) in pmas.iter().enumerate() {
        if !(p.force_constant_n_per_a.is_finite() && p.force_constant_n_per_a > 0.0) {
            return Err(AllocationError::BadForceConstant { index: i });
        }
    }
    let mut t = force_allocation(pmas)?;
    for (row, p) in t.iter_mut().zip(pmas) {
        for v in row.iter_mut() {
            *v /= p.force_constant_n_per_a;
        }
    }
    Ok(t)
}

// ---------------------------------------------------------------------------
// Accelerometer

const ACCEL_STATE: &[&str] = &[
    "accel_x_mps2",
    "accel_y_mps2",
    "accel_z_mps2",
    "accel_saturated",
    "accel_sample_seq",
];
const ACCEL_RX: &[u32] = &[MividaAccel::ID];

/// Drives the payload accelerometer: decodes MIVIDA_ACCEL (E2E checked) into
/// `accel_x_mps2`, `accel_y_mps2`, `accel_z_mps2` (m/s², payload axes) and
/// `accel_saturated` (0.0/1.0) and `accel_sample_seq`, the number of samples
/// accepted so far: the state slots keep their last value when a frame is
/// lost, late or rejected, so a controller that must not act on stale data
/// (the MIVIDA LPV law) knows a sample is new when this count advanced. It
/// takes no commands.
#[derive(Debug, Clone)]
pub struct MividaAccelDriver {
    name: String,
    rx: RxTracker,
    last: Option<MividaAccel>,
    bias_mps2: [f64; 3],
    gain: [f64; 3],
    accepted: u64,
}

impl MividaAccelDriver {
    /// A driver named `name` (for the record), no sample seen yet, no calibration.
    pub fn new(name: impl Into<String>) -> Self {
        MividaAccelDriver {
            name: name.into(),
            rx: RxTracker::default(),
            last: None,
            bias_mps2: [0.0; 3],
            gain: [1.0; 3],
            accepted: 0,
        }
    }
    /// Apply a calibration: each axis reads (m − bias)/gain, m/s²
    /// (`calibration::accel`'s model m = gain·a + bias). `None` when a gain is
    /// not a finite positive number or a bias is not finite.
    pub fn with_calibration(mut self, bias_mps2: [f64; 3], gain: [f64; 3]) -> Option<Self> {
        if bias_mps2.iter().any(|b| !b.is_finite())
            || gain.iter().any(|g| !(g.is_finite() && *g > 0.0))
        {
            return None;
        }
        self.bias_mps2 = bias_mps2;
        self.gain = gain;
        Some(self)
    }
    /// The calibration applied: (bias m/s², gain).
    pub fn calibration(&self) -> ([f64; 3], [f64; 3]) {
        (self.bias_mps2, self.gain)
    }
    /// The last accepted sample.
    pub fn last_sample(&self) -> Option<MividaAccel> {
        self.last
    }
}

impl DeviceDriver for MividaAccelDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        ACCEL_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn rx_ids(&self) -> &'static [u32] {
        ACCEL_RX
    }
    fn begin_cycle(&mut self) {
        self.rx.begin_cycle();
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let (a, counter) = MividaAccel::decode(&rx.frame).inspect_err(|e| self.rx.error(e))?;
        let outcome = self.rx.accept(counter);
        if outcome != RxOutcome::Repeated {
            let m = [
                a.mivida_accel_x_mps2,
                a.mivida_accel_y_mps2,
                a.mivida_accel_z_mps2,
            ];
            for (k, mk) in m.iter().enumerate() {
                put(state, k, (mk - self.bias_mps2[k]) / self.gain[k]);
            }
            put(state, 3, flag(a.mivida_accel_saturated));
            self.accepted += 1;
            put(state, 4, self.accepted as f64);
            self.last = Some(a);
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.rx.complete()
    }
    fn end_rx(&mut self) -> DriverHealth {
        self.rx.end_rx()
    }
    fn encode_commands(&mut self, _commands: &[f64], _out: &mut Outbox) {}
    fn safe_commands(&self, _commands: &mut [f64]) {}
}

// ---------------------------------------------------------------------------
// Proof-mass actuators

/// Command slots: force on the payload along x, y, z (N), and the enable
/// (>= 0.5: drive the currents; the runner sets it for the run).
const PMA_COMMANDS: &[&str] = &["force_x_n", "force_y_n", "force_z_n", "pma_enable"];
/// State slots (from the 10 ms status frames, 0.0/1.0): any PMA in its
/// watchdog safe state, any at an end-stop, any current-limited, since the
/// previous status.
const PMA_STATE: &[&str] = &["pma_safe_state", "pma_at_stop", "pma_current_limited"];
const PMA_RX: &[u32] = &[
    Pma1Status::ID,
    Pma2Status::ID,
    Pma3Status::ID,
    Pma4Status::ID,
    Pma5Status::ID,
    Pma6Status::ID,
];

/// What the PMA driver needs from the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MividaPmaConfig {
    /// The six PMAs' geometry and force constants.
    pub pmas: [PmaGeometry; PMA_COUNT],
    /// Cycles between two status frames of one PMA (the DBC's 10 ms at 1 kHz):
    /// the status is stale after twice this many cycles without one.
    pub status_period_cycles: u32,
}

/// One PMA's last status.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PmaStatus {
    /// Safe state (zero current by the watchdog).
    pub safe_state: bool,
    /// Touched an end-stop since the previous status.
    pub at_stop: bool,
    /// Current clipped at its limit since the previous status.
    pub current_limited: bool,
    /// Proof-mass stroke, m.
    pub stroke_m: f64,
    /// Coil current, A.
    pub current_a: f64,
}

/// Drives the six PMAs: maps the three force channels onto six coil currents
/// through [`allocation_matrix`] (see the module doc) and sends them in
/// PMA_CMD_A (PMAs 1–3) and PMA_CMD_B (PMAs 4–6) every cycle, each with its own
/// rolling counter; decodes the PMAs' 10 ms status frames.
///
/// A non-finite force, or a missing slot, sends zero currents with the enable
/// off. Currents beyond the DBC range (±3.2768 A) are clamped by the encoder;
/// the PMA clips at its own current limit.
#[derive(Debug, Clone)]
pub struct MividaPmaDriver {
    name: String,
    alloc_a_per_n: [[f64; 3]; PMA_COUNT],
    status_period: u32,
    rx: [RxTracker; PMA_COUNT],
    status: [PmaStatus; PMA_COUNT],
    cycles_since_status: [u32; PMA_COUNT],
    health: DriverHealth,
    tx_counter: [u8; 2],
}

impl MividaPmaDriver {
    /// A driver named `name`; fails if the geometry does not span 6 DoF.
    pub fn new(name: impl Into<String>, cfg: &MividaPmaConfig) -> Result<Self, AllocationError> {
        Ok(MividaPmaDriver {
            name: name.into(),
            alloc_a_per_n: allocation_matrix(&cfg.pmas)?,
            status_period: cfg.status_period_cycles.max(1),
            rx: [RxTracker::default(); PMA_COUNT],
            status: [PmaStatus::default(); PMA_COUNT],
            cycles_since_status: [0; PMA_COUNT],
            health: DriverHealth::default(),
            tx_counter: [0; 2],
        })
    }

    /// The allocation T_I, A per N (row i = PMA i).
    pub fn allocation_a_per_n(&self) -> &[[f64; 3]; PMA_COUNT] {
        &self.alloc_a_per_n
    }

    /// The currents the driver sends for forces `f_n` (A).
    pub fn currents_a(&self, f_n: [f64; 3]) -> [f64; PMA_COUNT] {
        let mut i = [0.0; PMA_COUNT];
        for (ii, row) in i.iter_mut().zip(&self.alloc_a_per_n) {
            *ii = row[0] * f_n[0] + row[1] * f_n[1] + row[2] * f_n[2];
        }
        i
    }

    /// Last status of each PMA.
    pub fn status(&self) -> &[PmaStatus; PMA_COUNT] {
        &self.status
    }

    fn decode(&mut self, rx: &RxFrame) -> Result<(usize, PmaStatus, u8), ProtocolError> {
        let f = &rx.frame;
        macro_rules! dec {
            ($t:ty, $i:expr, $ss:ident, $st:ident, $cl:ident, $sk:ident, $cu:ident) => {{
                let (m, c) = <$t>::decode(f)?;
                let s = PmaStatus {
                    safe_state: m.$ss,
                    at_stop: m.$st,
                    current_limited: m.$cl,
                    stroke_m: m.$sk,
                    current_a: m.$cu,
                };
                Ok(($i, s, c))
            }};
        }
        match f.id() {
            Pma1Status::ID => dec!(
                Pma1Status,
                0,
                pma1_safe_state,
                pma1_at_stop,
                pma1_current_limited,
                pma1_stroke_m,
                pma1_current_a
            ),
            Pma2Status::ID => dec!(
                Pma2Status,
                1,
                pma2_safe_state,
                pma2_at_stop,
                pma2_current_limited,
                pma2_stroke_m,
                pma2_current_a
            ),
            Pma3Status::ID => dec!(
                Pma3Status,
                2,
                pma3_safe_state,
                pma3_at_stop,
                pma3_current_limited,
                pma3_stroke_m,
                pma3_current_a
            ),
            Pma4Status::ID => dec!(
                Pma4Status,
                3,
                pma4_safe_state,
                pma4_at_stop,
                pma4_current_limited,
                pma4_stroke_m,
                pma4_current_a
            ),
            Pma5Status::ID => dec!(
                Pma5Status,
                4,
                pma5_safe_state,
                pma5_at_stop,
                pma5_current_limited,
                pma5_stroke_m,
                pma5_current_a
            ),
            Pma6Status::ID => dec!(
                Pma6Status,
                5,
                pma6_safe_state,
                pma6_at_stop,
                pma6_current_limited,
                pma6_stroke_m,
                pma6_current_a
            ),
            id => Err(ProtocolError::UnknownId { id }),
        }
    }
}

impl DeviceDriver for MividaPmaDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        PMA_STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        PMA_COMMANDS
    }
    fn rx_ids(&self) -> &'static [u32] {
        PMA_RX
    }
    fn begin_cycle(&mut self) {
        for (r, c) in self.rx.iter_mut().zip(&mut self.cycles_since_status) {
            r.begin_cycle();
            *c = c.saturating_add(1);
        }
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let idx = PMA_RX.iter().position(|&id| id == rx.frame.id());
        let (i, s, counter) = match self.decode(rx) {
            Ok(v) => v,
            Err(e) => {
                if let Some(i) = idx {
                    self.rx[i].error(&e);
                }
                return Err(e);
            }
        };
        let outcome = self.rx[i].accept(counter);
        if outcome != RxOutcome::Repeated {
            self.status[i] = s;
            self.cycles_since_status[i] = 0;
            put(state, 0, flag(self.status.iter().any(|s| s.safe_state)));
            put(state, 1, flag(self.status.iter().any(|s| s.at_stop)));
            put(
                state,
                2,
                flag(self.status.iter().any(|s| s.current_limited)),
            );
        }
        Ok(outcome)
    }
    /// Status frames come every `status_period_cycles`: the cycle never waits for them.
    fn cycle_complete(&self) -> bool {
        true
    }
    /// Fresh while every PMA's status is at most two status periods old.
    fn end_rx(&mut self) -> DriverHealth {
        let mut h = DriverHealth::default();
        for r in self.rx.iter_mut() {
            let hi = r.end_rx();
            h.lost_frames += hi.lost_frames;
            h.repeated_frames += hi.repeated_frames;
            h.crc_errors += hi.crc_errors;
            h.length_errors += hi.length_errors;
        }
        let limit = self.status_period.saturating_mul(2);
        h.fresh = self.cycles_since_status.iter().all(|&c| c <= limit);
        h.stale_cycles = if h.fresh {
            0
        } else {
            self.health.stale_cycles.saturating_add(1)
        };
        self.health = h;
        h
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        let f = [
            commands.first().copied().unwrap_or(f64::NAN),
            commands.get(1).copied().unwrap_or(f64::NAN),
            commands.get(2).copied().unwrap_or(f64::NAN),
        ];
        let enable = commands.get(3).copied().unwrap_or(0.0) >= 0.5;
        let ok = f.iter().all(|x| x.is_finite());
        let i = if ok {
            self.currents_a(f)
        } else {
            [0.0; PMA_COUNT]
        };
        let a = PmaCmdA {
            pma_enable_a: enable && ok,
            pma1_current_cmd_a: i[0],
            pma2_current_cmd_a: i[1],
            pma3_current_cmd_a: i[2],
        };
        let b = PmaCmdB {
            pma_enable_b: enable && ok,
            pma4_current_cmd_a: i[3],
            pma5_current_cmd_a: i[4],
            pma6_current_cmd_a: i[5],
        };
        out.push(a.encode(self.tx_counter[0]));
        out.push(b.encode(self.tx_counter[1]));
        for c in &mut self.tx_counter {
            *c = (*c + 1) % COUNTER_MODULUS;
        }
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        for k in 0..4 {
            put(commands, k, 0.0);
        }
    }
}

// ---------------------------------------------------------------------------
// Shaker amplifier

/// Command slots: the force the shaker adds on the base along x (N, beside
/// its programmed disturbance), and the enable (the runner sets it for the run).
const SHAKER_COMMANDS: &[&str] = &["shaker_force_n", "shaker_enable"];

/// The inertial shaker's amplifier: one synchronous force command per cycle
/// (SHAKER_CMD). It reports nothing: the cycle never waits for it. This is the
/// input of the P1 identification experiment (shaker force to accelerations).
#[derive(Debug, Clone)]
pub struct MividaShakerDriver {
    name: String,
    tx_counter: u8,
}

impl MividaShakerDriver {
    /// A driver named `name`.
    pub fn new(name: impl Into<String>) -> Self {
        MividaShakerDriver {
            name: name.into(),
            tx_counter: 0,
        }
    }
}

impl DeviceDriver for MividaShakerDriver {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        &[]
    }
    fn command_names(&self) -> &'static [&'static str] {
        SHAKER_COMMANDS
    }
    fn rx_ids(&self) -> &'static [u32] {
        &[]
    }
    fn begin_cycle(&mut self) {}
    fn on_frame(&mut self, rx: &RxFrame, _state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        Err(ProtocolError::UnknownId { id: rx.frame.id() })
    }
    fn cycle_complete(&self) -> bool {
        true
    }
    /// Nothing to receive: always fresh.
    fn end_rx(&mut self) -> DriverHealth {
        DriverHealth {
            fresh: true,
            ..DriverHealth::default()
        }
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        let f = commands.first().copied().unwrap_or(f64::NAN);
        let enable = commands.get(1).copied().unwrap_or(0.0) >= 0.5;
        let m = ShakerCmd {
            shaker_enable: enable && f.is_finite(),
            shaker_force_cmd_n: if f.is_finite() { f } else { 0.0 },
        };
        out.push(m.encode(self.tx_counter));
        self.tx_counter = (self.tx_counter + 1) % COUNTER_MODULUS;
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        put(commands, 0, 0.0);
        put(commands, 1, 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six PMAs: two along x, one along y, three along z on a triangle.
    pub(crate) fn geometry() -> [PmaGeometry; PMA_COUNT] {
        let p = |position_m, direction| PmaGeometry {
            position_m,
            direction,
            force_constant_n_per_a: 10.0,
        };
        [
            p([0.0, 0.1, 0.02], [1.0, 0.0, 0.0]),
            p([0.0, -0.1, 0.02], [1.0, 0.0, 0.0]),
            p([0.1, 0.0, 0.02], [0.0, 1.0, 0.0]),
            p([0.1, 0.0, 0.02], [0.0, 0.0, 1.0]),
            p([-0.05, 0.0866, 0.02], [0.0, 0.0, 1.0]),
            p([-0.05, -0.0866, 0.02], [0.0, 0.0, 1.0]),
        ]
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn allocation_times_directions_is_identity_and_no_torque() {
        let g = geometry();
        let w = wrench_matrix(&g).unwrap();
        let t = force_allocation(&g).unwrap();
        for r in 0..6 {
            for c in 0..3 {
                let v: f64 = (0..PMA_COUNT).map(|i| w[r][i] * t[i][c]).sum();
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12, "G·T[{r}][{c}] = {v}");
            }
        }
        // Analytic: Fx splits equally over PMAs 1 and 2 (their torques about z cancel).
        assert!((t[0][0] - 0.5).abs() < 1e-12 && (t[1][0] - 0.5).abs() < 1e-12);
        let ti = allocation_matrix(&g).unwrap();
        assert!((ti[0][0] - 0.05).abs() < 1e-12);
    }

    #[test]
    fn non_spanning_geometry_is_refused() {
        let mut g = geometry();
        g[2].direction = [1.0, 0.0, 0.0]; // nothing pushes along y any more
        assert!(matches!(
            allocation_matrix(&g),
            Err(AllocationError::NotSpanning { .. })
        ));
        g[2].direction = [0.0; 3];
        assert_eq!(
            allocation_matrix(&g),
            Err(AllocationError::BadDirection { index: 2 })
        );
    }

    #[test]
    fn commands_round_trip_through_the_frames() {
        let cfg = MividaPmaConfig {
            pmas: geometry(),
            status_period_cycles: 10,
        };
        let mut d = MividaPmaDriver::new("pmas", &cfg).unwrap();
        let mut out = Outbox::new();
        d.encode_commands(&[1.0, -2.0, 3.0, 1.0], &mut out);
        let frames = out.frames().to_vec();
        out.clear();
        assert_eq!(frames.len(), 2);
        let (a, ca) = PmaCmdA::decode(&frames[0]).unwrap();
        let (b, cb) = PmaCmdB::decode(&frames[1]).unwrap();
        assert_eq!((ca, cb), (0, 0));
        assert!(a.pma_enable_a && b.pma_enable_b);
        let want = d.currents_a([1.0, -2.0, 3.0]);
        let got = [
            a.pma1_current_cmd_a,
            a.pma2_current_cmd_a,
            a.pma3_current_cmd_a,
            b.pma4_current_cmd_a,
            b.pma5_current_cmd_a,
            b.pma6_current_cmd_a,
        ];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= 0.5e-4 + 1e-12, "{g} vs {w}");
        }
        // NaN force: zero currents, enable off.
        d.encode_commands(&[f64::NAN, 0.0, 0.0, 1.0], &mut out);
        let frames = out.frames().to_vec();
        let (a, ca) = PmaCmdA::decode(&frames[0]).unwrap();
        assert_eq!(ca, 1);
        assert!(!a.pma_enable_a && a.pma1_current_cmd_a == 0.0);
    }
}
