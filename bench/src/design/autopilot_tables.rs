//! The autopilot's run-time tables ([`controllers::autopilot::AutopilotTables`]:
//! plant table, local K_i, L_i, the Q_i of LMI (24), trim tables) as a JSON
//! file, for `bench run AUTOPILOT-SCENARIO --controller FILE`.
//!
//! A run normally designs them when it starts ([`super::autopilot::tables`]:
//! the four Glover–McFarlane syntheses with their margins, the covering sweep,
//! the plant table; ≈ 1 s of host CPU with the LMI cached). Under the CI
//! guest's emulated CPU that is minutes, so the kernel-vcan test designs them
//! on the host and hands the guest the file (tests/vcan-guest/scenarios/
//! autopilot-vcan.sh).
//!
//! `--controller FILE`: when FILE exists it is loaded, and refused unless its
//! `inputs` fingerprint matches what this scenario's design would use (the
//! design configuration, the text of its plant scenario, schedule, overlaps,
//! fin limit, plant grid, cycle, disturbance settings and the bench version;
//! not the design code: a file is for the binary that wrote it, as the
//! kernel-vcan test uses it); when it does not exist the
//! tables are designed and written there. Matrices are stored column-major.

use std::path::Path;

use controllers::autopilot::{
    AutopilotTables, LocalGains, MatS, MatSY, MatYS, PlantNode, QSource, RowS, Schedule, VecS, NS,
    NY,
};
use serde::{Deserialize, Serialize};

use crate::BenchError;

/// File format version.
const FORMAT: u32 = 1;

#[derive(Serialize, Deserialize)]
struct NodeFile {
    mach: f64,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    n_x: Vec<f64>,
    eta0_g: f64,
    q0_radps: f64,
    delta0_rad: f64,
    k: f64,
    z_radps: f64,
    w_q: f64,
    q_washout_radps: f64,
    trim_delta_rad: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct PointFile {
    mach: f64,
    k: Vec<f64>,
    l: Vec<f64>,
    q: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct TablesFile {
    format: u32,
    /// Fingerprint of the design's inputs ([`fingerprint`]).
    inputs: String,
    plant: Vec<NodeFile>,
    points: Vec<PointFile>,
    overlaps: Vec<[f64; 2]>,
    schedule: Schedule,
    q_source: QSource,
    max_fin_rad: f64,
    cycle_s: f64,
    disturbance_t_s: Option<f64>,
    disturbance_band_g: f64,
    trim_eta_min_g: f64,
    trim_eta_step_g: f64,
    trim_ff_scale: f64,
    trim_ff_tau_s: f64,
    integrator_ff_scale: f64,
}

/// A stable fingerprint (FNV-1a, 64 bit, hex) of `text`: the Debug text of
/// every input of [`super::autopilot::tables`] and the bench version.
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes().chain(env!("CARGO_PKG_VERSION").bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Write `t` to `path` with the inputs' fingerprint.
pub fn write(path: &Path, t: &AutopilotTables, inputs: &str) -> Result<(), BenchError> {
    let f = TablesFile {
        format: FORMAT,
        inputs: inputs.to_string(),
        plant: t
            .plant
            .iter()
            .map(|n| NodeFile {
                mach: n.mach,
                a: n.a.as_slice().to_vec(),
                b: n.b.as_slice().to_vec(),
                c: n.c.as_slice().to_vec(),
                n_x: n.n_x.as_slice().to_vec(),
                eta0_g: n.eta0_g,
                q0_radps: n.q0_radps,
                delta0_rad: n.delta0_rad,
                k: n.k,
                z_radps: n.z_radps,
                w_q: n.w_q,
                q_washout_radps: n.q_washout_radps,
                trim_delta_rad: n.trim_delta_rad.clone(),
            })
            .collect(),
        points: t
            .points
            .iter()
            .map(|p| PointFile {
                mach: p.mach,
                k: p.k.as_slice().to_vec(),
                l: p.l.as_slice().to_vec(),
                q: p.q.as_slice().to_vec(),
            })
            .collect(),
        overlaps: t.overlaps.clone(),
        schedule: t.schedule,
        q_source: t.q_source,
        max_fin_rad: t.max_fin_rad,
        cycle_s: t.cycle_s,
        disturbance_t_s: t.disturbance_t_s,
        disturbance_band_g: t.disturbance_band_g,
        trim_eta_min_g: t.trim_eta_min_g,
        trim_eta_step_g: t.trim_eta_step_g,
        trim_ff_scale: t.trim_ff_scale,
        trim_ff_tau_s: t.trim_ff_tau_s,
        integrator_ff_scale: t.integrator_ff_scale,
    };
    let text = serde_json::to_string(&f)
        .map_err(|e| BenchError::Io(format!("{}: cannot encode: {e}", path.display())))?;
    std::fs::write(path, text).map_err(|e| BenchError::Io(format!("{}: {e}", path.display())))
}

fn mat<const R: usize, const C: usize>(
    path: &Path,
    field: &str,
    v: &[f64],
) -> Result<nalgebra::SMatrix<f64, R, C>, BenchError> {
    if v.len() != R * C {
        return Err(BenchError::Config(format!(
            "{}: {field}: {} values, expected {} ({R}×{C})",
            path.display(),
            v.len(),
            R * C
        )));
    }
    Ok(nalgebra::SMatrix::<f64, R, C>::from_column_slice(v))
}

/// Read the tables in `path`, refused unless they were written for `inputs`.
pub fn read(path: &Path, inputs: &str) -> Result<AutopilotTables, BenchError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| BenchError::Io(format!("{}: {e}", path.display())))?;
    let f: TablesFile = serde_json::from_str(&text).map_err(|e| {
        BenchError::Config(format!(
            "{}: not an autopilot tables file: {e}",
            path.display()
        ))
    })?;
    if f.format != FORMAT {
        return Err(BenchError::Config(format!(
            "{}: format {}, this bench reads {FORMAT}",
            path.display(),
            f.format
        )));
    }
    if f.inputs != inputs {
        return Err(BenchError::Config(format!(
            "{}: designed for other inputs (fingerprint {}, this scenario's {inputs}): delete it to design afresh",
            path.display(),
            f.inputs
        )));
    }
    let mut plant = Vec::with_capacity(f.plant.len());
    for (i, n) in f.plant.iter().enumerate() {
        let at = |s: &str| format!("plant[{i}].{s}");
        plant.push(PlantNode {
            mach: n.mach,
            a: mat::<NS, NS>(path, &at("a"), &n.a).map(|m: MatS| m)?,
            b: mat::<NS, 1>(path, &at("b"), &n.b).map(|m: VecS| m)?,
            c: mat::<NY, NS>(path, &at("c"), &n.c).map(|m: MatYS| m)?,
            n_x: mat::<NS, 1>(path, &at("n_x"), &n.n_x)?,
            eta0_g: n.eta0_g,
            q0_radps: n.q0_radps,
            delta0_rad: n.delta0_rad,
            k: n.k,
            z_radps: n.z_radps,
            w_q: n.w_q,
            q_washout_radps: n.q_washout_radps,
            trim_delta_rad: n.trim_delta_rad.clone(),
        });
    }
    let mut points = Vec::with_capacity(f.points.len());
    for (i, p) in f.points.iter().enumerate() {
        let at = |s: &str| format!("points[{i}].{s}");
        points.push(LocalGains {
            mach: p.mach,
            k: mat::<1, NS>(path, &at("k"), &p.k).map(|m: RowS| m)?,
            l: mat::<NS, NY>(path, &at("l"), &p.l).map(|m: MatSY| m)?,
            q: mat::<NS, NS>(path, &at("q"), &p.q)?,
        });
    }
    let t = AutopilotTables {
        plant,
        points,
        overlaps: f.overlaps,
        schedule: f.schedule,
        q_source: f.q_source,
        max_fin_rad: f.max_fin_rad,
        cycle_s: f.cycle_s,
        disturbance_t_s: f.disturbance_t_s,
        disturbance_band_g: f.disturbance_band_g,
        trim_eta_min_g: f.trim_eta_min_g,
        trim_eta_step_g: f.trim_eta_step_g,
        trim_ff_scale: f.trim_ff_scale,
        trim_ff_tau_s: f.trim_ff_tau_s,
        integrator_ff_scale: f.integrator_ff_scale,
    };
    t.validate()
        .map_err(|e| BenchError::Config(format!("{}: {e}", path.display())))?;
    Ok(t)
}
