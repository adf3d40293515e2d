//! The scenario's static node graph: which drivers, controller, reference and
//! emulators a run builds, each from its table in the scenario file.

use crate::runner::Emulator;
use crate::scenario::LoadedScenario;
use crate::BenchError;
use controllers::fin_position::{FinPositionController, FinPositionParams};
use controllers::reference::Profile;
use controllers::Controller;
use drivers::devices::mivida::{
    MividaAccelDriver, MividaPmaConfig, MividaPmaDriver, MividaShakerDriver,
};
use drivers::devices::{
    AccelerometerDriver, DeviceDriver, FinServoDriver, MissileAirDataDriver, MissileImuDriver,
    RobotDriveDriver, RobotPoseDriver, RobotSteerDriver,
};
use plant_emulators::fin_rig::{FinRig, FinRigConfig, FinRigParams};
use plant_emulators::missile::{MissileConfig, MissileParams, MissileWorld};
use plant_emulators::mivida::{MividaConfig, MividaParams, MividaPlatform};
use plant_emulators::robot::{RobotConfig, RobotParams, RobotWorld};
use serde::de::DeserializeOwned;

/// Parse a scenario table into the owning crate's parameter type; errors name the table.
pub fn parse_table<T: DeserializeOwned>(
    sc: &LoadedScenario,
    table_name: &str,
    table: &toml::Table,
) -> Result<T, BenchError> {
    T::deserialize(toml::Value::Table(table.clone()))
        .map_err(|e| BenchError::Scenario(format!("{}: [{table_name}]: {e}", sc.origin)))
}

/// Host-side drivers for every device of the scenario (emulated or external: the
/// controller side cannot tell the difference).
pub fn drivers(sc: &LoadedScenario) -> Result<Vec<Box<dyn DeviceDriver>>, BenchError> {
    let mut v: Vec<Box<dyn DeviceDriver>> = Vec::new();
    for d in &sc.scenario.devices {
        if d.calibration.is_some() && d.kind != "mivida_accel" {
            return Err(BenchError::Scenario(format!(
                "{}: device '{}': `calibration` is for accelerometers (mivida_accel), not {}",
                sc.origin, d.name, d.kind
            )));
        }
        match d.kind.as_str() {
            "fin_servo" if d.profile.is_some() => v.push(cia402_fin_driver(sc, d)?),
            "fin_servo" => v.push(Box::new(FinServoDriver::new(&d.name))),
            "accelerometer" => v.push(Box::new(AccelerometerDriver::new(&d.name))),
            "mivida_accel" => {
                let drv = MividaAccelDriver::new(&d.name);
                let drv = match accel_calibration(sc, &d.name)? {
                    None => drv,
                    Some(c) => {
                        let arr = |v: &[f64]| [v[0], v[1], v[2]];
                        drv.with_calibration(arr(&c.bias_mps2), arr(&c.gain))
                            .ok_or_else(|| {
                                BenchError::Scenario(format!(
                                    "{}: device '{}': calibration: bias or gain out of range",
                                    sc.origin, d.name
                                ))
                            })?
                    }
                };
                v.push(Box::new(drv));
            }
            "mivida_shaker" => v.push(Box::new(MividaShakerDriver::new(&d.name))),
            "robot_drive" | "robot_steer" if d.profile.is_some() => v.push(cia402_driver(sc, d)?),
            "robot_drive" => v.push(Box::new(RobotDriveDriver::new(&d.name))),
            "robot_steer" => v.push(Box::new(RobotSteerDriver::new(&d.name))),
            "robot_pose" => v.push(Box::new(RobotPoseDriver::new(&d.name))),
            "missile_imu" => v.push(Box::new(MissileImuDriver::new(&d.name))),
            "missile_air_data" => v.push(Box::new(MissileAirDataDriver::new(&d.name))),
            // A bad geometry is reported by `controller` and `emulator` (mivida_pma_config).
            "mivida_pmas" => {
                if let Ok(d) = mivida_pma_config(sc).and_then(|cfg| {
                    MividaPmaDriver::new(&d.name, &cfg).map_err(|e| mivida_err(sc, e))
                }) {
                    v.push(Box::new(d));
                }
            }
            _ => {} // rejected when the scenario was parsed
        }
    }
    Ok(v)
}

/// The planned bus load: the DBC frames of [`dbc_senders`] plus, per CiA 402
/// drive, TPDO1 (6 B), TPDO2 (7 B) and RPDO1 (6 B) every SYNC and its
/// heartbeat at the EDS's 0x1017.
pub fn bus_plan(
    sc: &LoadedScenario,
    timing: drivers::timing::BitTiming,
) -> crate::busload::BusLoadPlan {
    let s = &sc.scenario;
    let mut p = crate::busload::plan(&dbc_senders(sc), s.cycle_hz, timing, s.bus.fd);
    let heartbeat_ms = drivers::canopen::Eds::parse(
        plant_emulators::canopen::DRIVE_EDS,
        "eds/hilbench-drive.eds",
    )
    .ok()
    .and_then(|e| {
        e.var(0x1017, 0)
            .and_then(|v| drivers::canopen::eds::parse_int(&v.default))
    })
    .unwrap_or(0) as f64;
    let cia402 = s
        .devices
        .iter()
        .any(|d| d.profile.as_deref() == Some("cia402"));
    if cia402
        && !p
            .messages
            .iter()
            .any(|m| m.id == drivers::canopen::SYNC_COB_ID)
    {
        // The SYNC producer (the cycle's) drives every PDO, whether or not a DBC node listens.
        crate::busload::add_frame(
            &mut p,
            "SYNC",
            drivers::canopen::SYNC_COB_ID,
            0,
            1.0,
            timing,
            s.cycle_hz,
        );
    }
    for d in s
        .devices
        .iter()
        .filter(|d| d.profile.as_deref() == Some("cia402"))
    {
        let n = d.node_id.unwrap_or(0);
        // RPDO2 (target position + mode, 5 B) only for the CSP fin servo.
        let rpdo2 = if d.kind == "fin_servo" { 1.0 } else { 0.0 };
        for (name, id, len, per_cycle) in [
            ("CANopen TPDO1", 0x180 + n, 6, 1.0),
            ("CANopen TPDO2", 0x280 + n, 7, 1.0),
            ("CANopen RPDO1", 0x200 + n, 6, 1.0),
            ("CANopen RPDO2", 0x300 + n, 5, rpdo2),
            (
                "CANopen heartbeat",
                0x700 + n,
                1,
                1000.0 / (heartbeat_ms.max(1.0) * s.cycle_hz),
            ),
        ] {
            if per_cycle > 0.0 && (name != "CANopen heartbeat" || heartbeat_ms > 0.0) {
                crate::busload::add_frame(&mut p, name, id, len, per_cycle, timing, s.cycle_hz);
            }
        }
    }
    p
}

/// A CiA 402 device's scenario error, naming the file and the device.
fn cia402_error(sc: &LoadedScenario, d: &crate::scenario::DeviceDecl, m: String) -> BenchError {
    BenchError::Scenario(format!("{}: device '{}': {m}", sc.origin, d.name))
}

/// `profile` must be "cia402" (the only CANopen profile the bench has).
fn cia402_profile(sc: &LoadedScenario, d: &crate::scenario::DeviceDecl) -> Result<(), BenchError> {
    match d.profile.as_deref() {
        Some("cia402") => Ok(()),
        p => Err(cia402_error(
            sc,
            d,
            format!(
                "profile = {:?}: the only profile is \"cia402\"",
                p.unwrap_or("")
            ),
        )),
    }
}

/// A robot motor as a CiA 402 drive in CSV (issue 8), on the DBC driver's slots.
fn cia402_driver(
    sc: &LoadedScenario,
    d: &crate::scenario::DeviceDecl,
) -> Result<Box<dyn DeviceDriver>, BenchError> {
    use drivers::canopen::drive_driver::{Cia402VelocityDriver, MotorRole};
    let bad = |m: String| cia402_error(sc, d, m);
    cia402_profile(sc, d)?;
    let role = if d.kind == "robot_drive" {
        MotorRole::DriveWheel
    } else {
        MotorRole::Steering
    };
    let id = d
        .node_id
        .ok_or_else(|| bad("profile = \"cia402\" needs node_id".into()))?;
    let drv = Cia402VelocityDriver::new(&d.name, role, id, d.heartbeat_timeout_ms.unwrap_or(0))
        .map_err(bad)?
        .with_startup(drive_eds(sc)?, startup_config(d, 9));
    Ok(Box::new(drv))
}

/// The fin servo as a CiA 402 drive in CSP (issue 8), on the DBC driver's slots.
fn cia402_fin_driver(
    sc: &LoadedScenario,
    d: &crate::scenario::DeviceDecl,
) -> Result<Box<dyn DeviceDriver>, BenchError> {
    use drivers::canopen::drive_driver::Cia402FinDriver;
    let bad = |m: String| cia402_error(sc, d, m);
    cia402_profile(sc, d)?;
    let id = d
        .node_id
        .ok_or_else(|| bad("profile = \"cia402\" needs node_id".into()))?;
    let counts = d
        .counts_per_rev
        .ok_or_else(|| bad("profile = \"cia402\" fin servo needs counts_per_rev".into()))?;
    let drv = Cia402FinDriver::new(&d.name, id, counts, d.heartbeat_timeout_ms.unwrap_or(0))
        .map_err(bad)?
        .with_startup(drive_eds(sc)?, startup_config(d, 8));
    Ok(Box::new(drv))
}

/// The EDS of the CiA 402 drives (`eds/hilbench-drive.eds`, built in).
fn drive_eds(sc: &LoadedScenario) -> Result<drivers::canopen::Eds, BenchError> {
    drivers::canopen::Eds::parse(
        plant_emulators::canopen::DRIVE_EDS,
        "eds/hilbench-drive.eds",
    )
    .map_err(|e| BenchError::Scenario(format!("{}: {e}", sc.origin)))
}

/// A `cia402` device's start-up: its boot-up timeout from the scenario, the
/// mode of operation of its kind (8 CSP, 9 CSV).
fn startup_config(
    d: &crate::scenario::DeviceDecl,
    mode: i8,
) -> drivers::canopen::startup::StartupConfig {
    let dflt = drivers::canopen::startup::StartupConfig::default();
    drivers::canopen::startup::StartupConfig {
        boot_timeout_ms: d.boot_timeout_ms.unwrap_or(dflt.boot_timeout_ms),
        mode,
        ..dflt
    }
}

/// The calibration file of device `name`, loaded and checked (three axes, a
/// finite bias, a positive gain); errors name the scenario and the file.
pub fn accel_calibration(
    sc: &LoadedScenario,
    name: &str,
) -> Result<Option<calibration::accel::AccelCalibration>, BenchError> {
    let Some(d) = sc.scenario.devices.iter().find(|d| d.name == name) else {
        return Ok(None);
    };
    let Some(path) = &d.calibration else {
        return Ok(None);
    };
    let c =
        calibration::accel::AccelCalibration::load(std::path::Path::new(path)).map_err(|e| {
            BenchError::Scenario(format!("{}: device '{name}': calibration: {e}", sc.origin))
        })?;
    if c.axes.len() != 3 || c.bias_mps2.len() != 3 || c.gain.len() != 3 {
        return Err(BenchError::Scenario(format!(
            "{}: device '{name}': calibration {path}: {} axes, the MIVIDA accelerometer has 3",
            sc.origin,
            c.axes.len()
        )));
    }
    Ok(Some(c))
}

/// The DBC nodes taking part (for the planned bus load).
pub fn dbc_senders(sc: &LoadedScenario) -> Vec<&'static str> {
    let mut s = vec!["Controller"];
    if sc.has_device("fin_servo") && sc.cia402("fin_servo").is_none() {
        s.push("FinServo");
    }
    if sc.has_device("accelerometer") {
        s.push("Accel");
    }
    if sc.has_device("mivida_accel") {
        s.push("MividaAccel");
    }
    if sc.has_device("mivida_shaker") {
        s.push("MividaShaker");
    }
    for (kind, node) in [
        ("robot_drive", "RobotDrive"),
        ("robot_steer", "RobotSteer"),
        ("robot_pose", "RobotPose"),
    ] {
        // A CiA 402 drive sends PDOs, not its DBC frames ([`bus_plan`]).
        if sc.has_device(kind) && sc.cia402(kind).is_none() {
            s.push(node);
        }
    }
    if sc.has_device("missile_imu") {
        s.push("MissileImu");
    }
    if sc.has_device("missile_air_data") {
        s.push("MissileAirData");
    }
    if sc.has_device("mivida_pmas") {
        s.extend([
            "MividaPma1",
            "MividaPma2",
            "MividaPma3",
            "MividaPma4",
            "MividaPma5",
            "MividaPma6",
        ]);
    }
    s
}

fn mivida_err(sc: &LoadedScenario, e: impl std::fmt::Display) -> BenchError {
    BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin))
}

/// What the MIVIDA PMA driver needs from the scenario: the PMAs' geometry and
/// force constants (`[[emulator.pmas]]`, the one place they are written) and
/// the status period (the DBC's PMA status cycle time at the scenario's rate).
pub fn mivida_pma_config(sc: &LoadedScenario) -> Result<MividaPmaConfig, BenchError> {
    let p: MividaParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    p.validate().map_err(|e| mivida_err(sc, e))?;
    let status_ms = drivers::protocol::Pma1Status::SPEC.cycle_time_ms.max(1) as f64;
    let cfg = MividaPmaConfig {
        pmas: p.pma_geometry(),
        status_period_cycles: ((status_ms * 1e-3 * sc.scenario.cycle_hz).round() as u32).max(1),
    };
    // Fails here, with the scenario named, if the PMAs do not span 6 DoF.
    MividaPmaDriver::new("check", &cfg).map_err(|e| mivida_err(sc, e))?;
    Ok(cfg)
}

/// The robot tracking law of a `robot_tracking` scenario (also rebuilt by
/// its report, which replays the recorded run through it).
pub fn robot_tracking(
    sc: &LoadedScenario,
) -> Result<controllers::robot::controller::RobotTrackingController, BenchError> {
    let mut p: controllers::robot::controller::RobotTrackingParams =
        parse_table(sc, "controller.params", &sc.scenario.controller.params)?;
    p.cycle_s = 1.0 / sc.scenario.cycle_hz;
    controllers::robot::controller::RobotTrackingController::new(&p)
        .map_err(|e| BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin)))
}

/// The scenario's controller.
pub fn controller(sc: &LoadedScenario) -> Result<Box<dyn Controller>, BenchError> {
    match sc.scenario.controller.kind.as_str() {
        "fin_position" => {
            let mut p: FinPositionParams =
                parse_table(sc, "controller.params", &sc.scenario.controller.params)?;
            p.cycle_s = 1.0 / sc.scenario.cycle_hz;
            p.validate().map_err(|e| {
                BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin))
            })?;
            let c = FinPositionController::new(p).map_err(|e| {
                BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin))
            })?;
            Ok(Box::new(c))
        }
        "robot_tracking" => robot_tracking(sc).map(|c| Box::new(c) as Box<dyn Controller>),
        "robot_regulation" => {
            let p: controllers::robot::regulation_controller::RobotRegulationParams =
                parse_table(sc, "controller.params", &sc.scenario.controller.params)?;
            let c = controllers::robot::regulation_controller::RobotRegulationController::new(&p)
                .map_err(|e| {
                    BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin))
                })?;
            Ok(Box::new(c))
        }
        "autopilot" => autopilot(sc, None).map(|c| Box::new(c) as Box<dyn Controller>),
        // The MIVIDA LPV law from `[controller.params] controller_file`
        // (`bench run … --controller FILE` goes through `crate::lpv_experiment`).
        "mivida_lpv" => crate::lpv_experiment::build_controller(sc, None)
            .map(|(c, _, _)| Box::new(c) as Box<dyn Controller>),
        "zero" => {
            if sc.has_device("mivida_pmas") {
                mivida_pma_config(sc)?;
            }
            // Every command slot of the scenario's drivers, except the
            // runner-managed `*_enable` activations.
            let names: Vec<&'static str> = drivers(sc)?
                .iter()
                .flat_map(|d| d.command_names().iter().copied())
                .filter(|n| !n.ends_with("_enable"))
                .collect();
            Ok(Box::new(controllers::zero::ZeroController::new(names)))
        }
        other => Err(BenchError::Scenario(format!(
            "{}: controller.kind: unknown controller '{other}' (known: fin_position, autopilot, robot_tracking, robot_regulation, mivida_lpv, zero)",
            sc.origin
        ))),
    }
}

/// `[controller.params]` of the autopilot.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AutopilotScenarioParams {
    /// Design configuration TOML (default: the built-in designs/autopilot.toml).
    #[serde(default)]
    design: Option<String>,
    /// Gain law: interpolate (26), hard_switch, linear.
    schedule: controllers::autopilot::Schedule,
    /// Overlaps [b_i, c_i] of neighbouring design points' neighbourhoods,
    /// Mach, or "computed" (the design's covering sweep).
    overlaps_mach: AutopilotOverlaps,
    /// Fin command limit, rad.
    max_fin_rad: f64,
    /// Mach step of the run-time plant table.
    plant_grid_step: f64,
    /// Time of the expected disturbance (the emulator's wind step), s: the
    /// controller reports the recovery time after it.
    #[serde(default)]
    disturbance_t_s: Option<f64>,
    /// Recovery band of |η − r|, g. Default 0.5.
    #[serde(default = "default_disturbance_band")]
    disturbance_band_g: f64,
}

/// `overlaps_mach`: a list of [b_i, c_i], or the word "computed".
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(untagged)]
enum AutopilotOverlaps {
    Given(Vec<[f64; 2]>),
    Computed(String),
}

fn default_disturbance_band() -> f64 {
    0.5
}

/// The gain-scheduled autopilot, designed now from its design configuration
/// (≈ 1 s), so that the controller always matches the design code; with
/// `tables_file` (`bench run … --controller FILE`) its run-time tables come
/// from FILE when it exists (refused unless designed for the same inputs)
/// and are designed and written there when it does not
/// ([`crate::design::autopilot_tables`]).
pub fn autopilot(
    sc: &LoadedScenario,
    tables_file: Option<&std::path::Path>,
) -> Result<controllers::autopilot::AutopilotController, BenchError> {
    use crate::design::autopilot::{tables, AutopilotDesignConfig, DEFAULT_CONFIG};
    let err = |e: String| BenchError::Scenario(format!("{}: [controller.params]: {e}", sc.origin));
    let p: AutopilotScenarioParams =
        parse_table(sc, "controller.params", &sc.scenario.controller.params)?;
    let (text, origin) = match &p.design {
        Some(path) => (
            std::fs::read_to_string(path).map_err(|e| err(format!("design = {path}: {e}")))?,
            path.clone(),
        ),
        None => (
            DEFAULT_CONFIG.to_string(),
            "builtin:designs/autopilot.toml".to_string(),
        ),
    };
    let cfg = AutopilotDesignConfig::parse(&text, &origin)?;
    let overlaps = match &p.overlaps_mach {
        AutopilotOverlaps::Given(v) => Some(v.as_slice()),
        AutopilotOverlaps::Computed(w) if w == "computed" => None,
        AutopilotOverlaps::Computed(w) => {
            return Err(err(format!(
                "overlaps_mach = \"{w}\": expected [[b, c], ...] or \"computed\""
            )))
        }
    };
    let cycle_s = 1.0 / sc.scenario.cycle_hz;
    let disturbance = (p.disturbance_t_s, p.disturbance_band_g);
    let design = || {
        tables(
            &cfg,
            p.schedule,
            overlaps,
            p.max_fin_rad,
            p.plant_grid_step,
            cycle_s,
            disturbance,
        )
    };
    let t = match tables_file {
        None => design()?,
        Some(path) => {
            use crate::design::autopilot_tables as file;
            // The plant's scenario text too: the design reads its [emulator].
            let plant = crate::scenario::load(&cfg.scenario)
                .map(|s| s.text)
                .unwrap_or_default();
            let inputs = file::fingerprint(&format!(
                "{cfg:?}|{:?}|{overlaps:?}|{}|{}|{cycle_s}|{disturbance:?}|{plant}",
                p.schedule, p.max_fin_rad, p.plant_grid_step
            ));
            if path.exists() {
                file::read(path, &inputs)?
            } else {
                let t = design()?;
                file::write(path, &t, &inputs)?;
                t
            }
        }
    };
    controllers::autopilot::AutopilotController::new(t).map_err(|e| err(e.to_string()))
}

/// The scenario's reference profile.
pub fn reference(sc: &LoadedScenario) -> Result<Profile, BenchError> {
    // `Profile` validates itself while it deserialises; errors name the segment.
    parse_table(sc, "reference", &sc.scenario.reference)
}

/// The emulator side's node: every emulated device of the scenario, on one physics world,
/// on the plant clock of `[timing] plant_clock` (`"sync"`: wrapped in
/// [`plant_emulators::sync_clock::SyncClocked`]). `None` when every device is external.
pub fn emulator(sc: &LoadedScenario) -> Result<Option<Box<dyn Emulator>>, BenchError> {
    let node = emulator_on_bus_clock(sc)?;
    match sc.scenario.timing.plant_clock {
        crate::scenario::PlantClockDecl::Wall => Ok(node),
        crate::scenario::PlantClockDecl::Sync => {
            // CiA 402 drives boot (NMT, SDO, heartbeats) before the first SYNC,
            // on timers the lockstep clock would hold still.
            if let Some(d) = sc.scenario.devices.iter().find(|d| {
                d.source == crate::scenario::DeviceSource::Emulated
                    && d.profile.as_deref() == Some("cia402")
            }) {
                return Err(BenchError::Scenario(format!(
                    "{}: timing.plant_clock = \"sync\" is not available with an emulated cia402 device ('{}': its boot-up runs before the first SYNC): use plant_clock = \"wall\"",
                    sc.origin, d.name
                )));
            }
            let period_ns = (1e9 / sc.scenario.cycle_hz).round() as u64;
            let timeout_ns = sc
                .scenario
                .timing
                .plant_sync_timeout_ms
                .saturating_mul(1_000_000);
            Ok(node.map(|n| {
                Box::new(crate::runner::SyncClockedEmulator::new(
                    n, period_ns, timeout_ns,
                )) as Box<dyn Emulator>
            }))
        }
    }
}

fn emulator_on_bus_clock(sc: &LoadedScenario) -> Result<Option<Box<dyn Emulator>>, BenchError> {
    if sc.has_device("mivida_pmas")
        || sc.has_device("mivida_accel")
        || sc.has_device("mivida_shaker")
    {
        return mivida_platform(sc).map(|r| r.map(|r| Box::new(r) as Box<dyn Emulator>));
    }
    if sc.has_device("robot_drive") || sc.has_device("robot_steer") || sc.has_device("robot_pose") {
        return robot_world(sc).map(|r| r.map(|r| Box::new(r) as Box<dyn Emulator>));
    }
    if sc.has_device("missile_imu") || sc.has_device("missile_air_data") {
        return missile_world(sc).map(|r| r.map(|r| Box::new(r) as Box<dyn Emulator>));
    }
    if let Some(d) = sc.cia402("fin_servo") {
        return fin_drive(sc, d).map(|r| r.map(|r| Box::new(r) as Box<dyn Emulator>));
    }
    fin_rig(sc).map(|r| r.map(|r| Box::new(r) as Box<dyn Emulator>))
}

/// The fin servo as an emulated CiA 402 CSP drive: the servo model of
/// `[emulator.servo]`, the encoder of the device's `counts_per_rev`. The
/// accelerometer of the fin rig is not on this variant.
fn fin_drive(
    sc: &LoadedScenario,
    d: &crate::scenario::DeviceDecl,
) -> Result<Option<crate::runner::FinDriveNode>, BenchError> {
    if !sc.is_emulated("fin_servo") {
        return Ok(None);
    }
    if sc.has_device("accelerometer") {
        return Err(BenchError::Scenario(format!(
            "{}: a cia402 fin servo runs without the fin rig's accelerometer: remove the accelerometer device",
            sc.origin
        )));
    }
    let params: FinRigParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    let p = plant_emulators::canopen::FinDriveParams {
        servo: params.servo,
        counts_per_rev: d.counts_per_rev.unwrap_or(0.0),
    };
    plant_emulators::canopen::fin_drive_node(&d.name, d.node_id.unwrap_or(0), p)
        .map(Some)
        .map_err(|e| BenchError::Scenario(format!("{}: device '{}': {e}", sc.origin, d.name)))
}

/// The car-like robot's drives and pose sensor on one physics world.
pub fn robot_world(sc: &LoadedScenario) -> Result<Option<RobotWorld>, BenchError> {
    let emulate = [
        sc.is_emulated("robot_drive"),
        sc.is_emulated("robot_steer"),
        sc.is_emulated("robot_pose"),
    ];
    if !emulate.iter().any(|e| *e) {
        return Ok(None);
    }
    let params: RobotParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    let cfg = RobotConfig {
        params,
        emulate,
        cycle_s: 1.0 / sc.scenario.cycle_hz,
        seed: sc.scenario.seed,
    };
    let world = RobotWorld::new(cfg)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))?;
    // CiA 402 drives (issue 8): both motors or neither.
    match (sc.cia402("robot_drive"), sc.cia402("robot_steer")) {
        (None, None) => Ok(Some(world)),
        // External CiA 402 drives: the real ones answer the master, the world emulates the rest.
        (Some(_), Some(_)) if !emulate[0] && !emulate[1] => Ok(Some(world)),
        (Some(_), Some(_)) if emulate[0] != emulate[1] => Err(BenchError::Scenario(format!(
            "{}: cia402 drives: robot_drive and robot_steer are both emulated or both external",
            sc.origin
        ))),
        (Some(dr), Some(st)) => {
            let id = |d: &crate::scenario::DeviceDecl| d.node_id.unwrap_or(0);
            // CSV only: the position gain (CSP) is unused.
            world
                .with_canopen_drives(id(dr), id(st), 1.0)
                .map(Some)
                .map_err(|e| BenchError::Scenario(format!("{}: cia402 drives: {e}", sc.origin)))
        }
        _ => Err(BenchError::Scenario(format!(
            "{}: profile = \"cia402\" on one robot motor only: give it to robot_drive and robot_steer",
            sc.origin
        ))),
    }
}

/// The MIVIDA experiment's platform (six PMAs and the payload accelerometer
/// on one physics world).
pub fn mivida_platform(sc: &LoadedScenario) -> Result<Option<MividaPlatform>, BenchError> {
    let emulate_pmas = sc.is_emulated("mivida_pmas");
    let emulate_accel = sc.is_emulated("mivida_accel");
    let emulate_shaker = sc.is_emulated("mivida_shaker");
    if !emulate_pmas && !emulate_accel && !emulate_shaker {
        return Ok(None);
    }
    let params: MividaParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    let cfg = MividaConfig {
        params,
        emulate_pmas,
        emulate_accel,
        emulate_shaker,
        cycle_s: 1.0 / sc.scenario.cycle_hz,
        seed: sc.scenario.seed,
    };
    MividaPlatform::new(cfg)
        .map(Some)
        .map_err(|e| mivida_err(sc, e))
}

/// The autopilot experiments' world (fin servo, airframe, inertial unit, air data).
pub fn missile_world(sc: &LoadedScenario) -> Result<Option<MissileWorld>, BenchError> {
    let emulate_servo = sc.is_emulated("fin_servo");
    let emulate_imu = sc.is_emulated("missile_imu");
    let emulate_air_data = sc.is_emulated("missile_air_data");
    if !emulate_servo && !emulate_imu && !emulate_air_data {
        return Ok(None);
    }
    let params: MissileParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    let cfg = MissileConfig {
        params,
        emulate_servo,
        emulate_imu,
        emulate_air_data,
        cycle_s: 1.0 / sc.scenario.cycle_hz,
        seed: sc.scenario.seed,
    };
    MissileWorld::new(cfg)
        .map(Some)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))
}

/// The fin-servo experiment's rig (fin servo and accelerometer on one fin).
fn fin_rig(sc: &LoadedScenario) -> Result<Option<FinRig>, BenchError> {
    let emulate_servo = sc.is_emulated("fin_servo");
    let emulate_accel = sc.is_emulated("accelerometer");
    if !emulate_servo && !emulate_accel {
        return Ok(None);
    }
    let params: FinRigParams = parse_table(sc, "emulator", &sc.scenario.emulator)?;
    let cfg = FinRigConfig {
        params,
        emulate_servo,
        emulate_accel,
        cycle_s: 1.0 / sc.scenario.cycle_hz,
        seed: sc.scenario.seed,
    };
    let rig = FinRig::new(cfg)
        .map_err(|e| BenchError::Scenario(format!("{}: [emulator]: {e}", sc.origin)))?;
    Ok(Some(rig))
}
