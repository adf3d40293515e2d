//! Scenario files (TOML): the static graph of one experiment.
//!
//! A scenario names its devices and who provides each (`emulated` by the bench
//! or `external` on the bus), the bus, the cycle, the emulator and controller
//! parameters, the reference, and the metric bounds that become JUnit cases.
//! Emulator and controller parameters are kept as TOML tables here and parsed
//! into the owning crate's own types by [`crate::graph`], so that an error
//! names the table and field.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Scenarios built into the binary, so `bench run fin-servo` works anywhere.
pub const EMBEDDED: &[(&str, &str)] = &[
    ("fin-servo", include_str!("../../scenarios/fin-servo.toml")),
    (
        "fin-servo-faults",
        include_str!("../../scenarios/fin-servo-faults.toml"),
    ),
    ("mivida", include_str!("../../scenarios/mivida.toml")),
    (
        "mivida-fixed",
        include_str!("../../scenarios/mivida-fixed.toml"),
    ),
    (
        "mivida-sweep",
        include_str!("../../scenarios/mivida-sweep.toml"),
    ),
    (
        "mivida-fast",
        include_str!("../../scenarios/mivida-fast.toml"),
    ),
    (
        "robot-state-feedback",
        include_str!("../../scenarios/robot-state-feedback.toml"),
    ),
    (
        "robot-canopen",
        include_str!("../../scenarios/robot-canopen.toml"),
    ),
    (
        "fin-servo-canopen",
        include_str!("../../scenarios/fin-servo-canopen.toml"),
    ),
    (
        "robot-output-feedback",
        include_str!("../../scenarios/robot-output-feedback.toml"),
    ),
    (
        "robot-regulation",
        include_str!("../../scenarios/robot-regulation.toml"),
    ),
    (
        "autopilot-open-loop",
        include_str!("../../scenarios/autopilot-open-loop.toml"),
    ),
    (
        "autopilot-steps",
        include_str!("../../scenarios/autopilot-steps.toml"),
    ),
    (
        "autopilot-wind",
        include_str!("../../scenarios/autopilot-wind.toml"),
    ),
    (
        "autopilot-robust",
        include_str!("../../scenarios/autopilot-robust.toml"),
    ),
    (
        "autopilot-compare",
        include_str!("../../scenarios/autopilot-compare.toml"),
    ),
    (
        "autopilot-steps-long",
        include_str!("../../scenarios/autopilot-steps-long.toml"),
    ),
];

/// The scenario `bench run` uses when none is given.
pub const DEFAULT_SCENARIO: &str = "fin-servo";

/// Errors loading a scenario; each names the file and, where known, the line and field.
#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("unknown scenario '{name}': not a built-in ({builtins}) and no file of that name")]
    Unknown { name: String, builtins: String },
    #[error("{file}: cannot read: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Invalid {
        file: String,
        field: String,
        message: String,
    },
}

/// Who provides a device on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceSource {
    /// The bench starts the device's emulator (on the emulator side).
    Emulated,
    /// The real device, or an outside tool, answers on the named bus.
    External,
}

/// One device node of the scenario.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceDecl {
    /// Instance name, used in the record.
    pub name: String,
    /// Device type: `fin_servo` or `accelerometer`.
    pub kind: String,
    /// Emulated by the bench, or external.
    pub source: DeviceSource,
    /// A calibration file the device's driver applies (`hilbench.accel-cal/1`
    /// for accelerometers, as `bench identify --calibrate-accel` writes it);
    /// a relative path is taken from the working directory.
    #[serde(default)]
    pub calibration: Option<String>,
    /// Device profile: absent for the private DBC, `"cia402"` for a CANopen
    /// CiA 402 drive (robot_drive, robot_steer; docs/canopen.md).
    #[serde(default)]
    pub profile: Option<String>,
    /// CANopen node ID (1..=127) of a `profile = "cia402"` device.
    #[serde(default)]
    pub node_id: Option<u32>,
    /// CANopen heartbeat consumer time, ms (0: not watched), of a `cia402` device.
    #[serde(default)]
    pub heartbeat_timeout_ms: Option<u64>,
    /// How long the master waits for a `cia402` device's boot-up after NMT
    /// reset communication at start-up, ms (default 2000).
    #[serde(default)]
    pub boot_timeout_ms: Option<u64>,
    /// Encoder counts per revolution of a `cia402` fin servo (CSP positions
    /// in counts; the drive's 0x2000), > 0.
    #[serde(default)]
    pub counts_per_rev: Option<f64>,
}

/// The bus the scenario runs on (the backend is chosen on the command line).
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct BusDecl {
    /// Nominal (arbitration) bit rate, bit/s.
    pub bitrate_bps: u32,
    /// Use CAN FD frames.
    #[serde(default)]
    pub fd: bool,
    /// CAN FD data-phase bit rate, bit/s.
    #[serde(default = "default_data_bitrate")]
    pub data_bitrate_bps: u32,
}

fn default_data_bitrate() -> u32 {
    5_000_000
}

/// Cycle timing and alarm policy of the controller side.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimingDecl {
    /// Receive window for sensor frames after SYNC, µs.
    pub sensor_deadline_us: u64,
    /// Cycles without fresh sensors before the controller raises an alarm.
    pub sensor_timeout_cycles: u32,
    /// Command the safe state while the alarm stands.
    #[serde(default)]
    pub stop_on_alarm: bool,
    /// SCHED_FIFO priority of the controller thread, where permitted.
    #[serde(default = "default_rt_priority")]
    pub rt_priority: i32,
    /// How the emulators' physics keeps time: `"wall"` (default: the bus
    /// clock) or `"sync"` (exactly one cycle per SYNC received, whatever its
    /// arrival time: timing is then not under test, the bus path and the
    /// frames are; `bench run/identify --plant-clock` overrides;
    /// docs/plant-clock.md).
    #[serde(default)]
    pub plant_clock: PlantClockDecl,
    /// `plant_clock = "sync"`: bus time without any SYNC, ms, after which the
    /// plant clock follows the bus clock again, so that the emulators' own
    /// time backstop trips their watchdogs (default 1000).
    #[serde(default = "default_plant_sync_timeout_ms")]
    pub plant_sync_timeout_ms: u64,
}

fn default_plant_sync_timeout_ms() -> u64 {
    1000
}

/// `[timing] plant_clock`: `"wall"` or `"sync"` (`plant_emulators::sync_clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantClockDecl {
    /// The bus clock.
    #[default]
    Wall,
    /// One controller period per SYNC.
    Sync,
}

impl PlantClockDecl {
    /// `"wall"` or `"sync"`.
    pub fn as_str(self) -> &'static str {
        match self {
            PlantClockDecl::Wall => "wall",
            PlantClockDecl::Sync => "sync",
        }
    }
}

impl std::str::FromStr for PlantClockDecl {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "wall" => Ok(PlantClockDecl::Wall),
            "sync" => Ok(PlantClockDecl::Sync),
            other => Err(format!("plant clock '{other}': use wall or sync")),
        }
    }
}

fn default_rt_priority() -> i32 {
    80
}

/// The controller: its kind and its parameter table.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerDecl {
    /// Control law: `fin_position`.
    pub kind: String,
    /// Parameters, parsed by the controller's own type.
    #[serde(default)]
    pub params: toml::Table,
}

/// A metric bound; each becomes one JUnit test case.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MetricDecl {
    /// Name in summary.json and junit.xml.
    pub name: String,
    /// `rise_time`, `overshoot`, `settling_time`, `tracking_rms`, `missed_cycles_pct`,
    /// `jitter_p99_us`, `latency_p99_us`, and the fault-detection counts `alarms`,
    /// `watchdog_trips`, `e2e_errors` (CRC and length failures seen by the controller),
    /// `frames_lost`, `controller` (a figure the controller computed on
    /// line, named by `signal`), and `experiment` (a figure of the experiment
    /// over its runs, named by `signal`: `crate::lpv_experiment::figure`).
    pub kind: String,
    /// State signal the metric is computed on (step and tracking metrics).
    #[serde(default)]
    pub signal: Option<String>,
    /// Window start, s.
    #[serde(default)]
    pub from_s: Option<f64>,
    /// Window end, s.
    #[serde(default)]
    pub to_s: Option<f64>,
    /// Lower bound (inclusive).
    #[serde(default)]
    pub min: Option<f64>,
    /// Upper bound (inclusive).
    #[serde(default)]
    pub max: Option<f64>,
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name.
    pub name: String,
    /// One line for `bench list`.
    #[serde(default)]
    pub description: String,
    /// Default run length, s (`--duration` overrides).
    pub duration_s: f64,
    /// Cycle rate, Hz (1000 for every published experiment here).
    pub cycle_hz: f64,
    /// Seed of every random process (noise, faults).
    #[serde(default)]
    pub seed: u64,
    /// Bus parameters.
    pub bus: BusDecl,
    /// Cycle timing.
    pub timing: TimingDecl,
    /// Device nodes.
    pub devices: Vec<DeviceDecl>,
    /// Emulator parameters (parsed by plant_emulators' own types).
    #[serde(default)]
    pub emulator: toml::Table,
    /// The controller.
    pub controller: ControllerDecl,
    /// The reference (parsed by `controllers::reference`).
    #[serde(default)]
    pub reference: toml::Table,
    /// Metric bounds.
    #[serde(default)]
    pub metrics: Vec<MetricDecl>,
    /// Faults the fault layer injects (`drivers::fault::FaultSpec` tables:
    /// `kind`, its parameters, `start_s`, `duration_s`; see docs/faults-campaign.md).
    #[serde(default)]
    pub faults: Vec<drivers::fault::FaultSpec>,
    /// How an experiment judges its runs beyond the per-run metrics (the MIVIDA
    /// LPV experiments: `crate::lpv_experiment::ExperimentConfig`).
    #[serde(default)]
    pub experiment: toml::Table,
}

/// A loaded scenario with where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The parsed scenario.
    pub scenario: Scenario,
    /// The file's text (attached to the record).
    pub text: String,
    /// `builtin:<name>` or the path.
    pub origin: String,
}

impl LoadedScenario {
    /// Which device is emulated?
    pub fn is_emulated(&self, kind: &str) -> bool {
        self.scenario
            .devices
            .iter()
            .any(|d| d.kind == kind && d.source == DeviceSource::Emulated)
    }
    /// The `profile = "cia402"` device of `kind`, if any.
    pub fn cia402(&self, kind: &str) -> Option<&DeviceDecl> {
        self.scenario
            .devices
            .iter()
            .find(|d| d.kind == kind && d.profile.as_deref() == Some("cia402"))
    }
    /// Is the device in the scenario at all?
    pub fn has_device(&self, kind: &str) -> bool {
        self.scenario.devices.iter().any(|d| d.kind == kind)
    }
}

/// Load a scenario by built-in name or path.
pub fn load(name_or_path: &str) -> Result<LoadedScenario, ScenarioError> {
    let path = Path::new(name_or_path);
    if path.exists() {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            file: name_or_path.to_string(),
            source,
        })?;
        return parse(&text, name_or_path);
    }
    if let Some((n, text)) = EMBEDDED.iter().find(|(n, _)| *n == name_or_path) {
        return parse(text, &format!("builtin:{n}"));
    }
    // `scenarios/NAME.toml` beside the working directory.
    let local = PathBuf::from("scenarios").join(format!("{name_or_path}.toml"));
    if local.exists() {
        return load(&local.to_string_lossy());
    }
    Err(ScenarioError::Unknown {
        name: name_or_path.to_string(),
        builtins: EMBEDDED
            .iter()
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// Parse scenario text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<LoadedScenario, ScenarioError> {
    let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        file: file.to_string(),
        message: e.to_string(),
    })?;
    let invalid = |field: &str, message: String| ScenarioError::Invalid {
        file: file.to_string(),
        field: field.to_string(),
        message,
    };
    if !(scenario.duration_s > 0.0 && scenario.duration_s.is_finite()) {
        return Err(invalid(
            "duration_s",
            format!("must be positive, got {}", scenario.duration_s),
        ));
    }
    if !(scenario.cycle_hz >= 1.0 && scenario.cycle_hz <= 10_000.0) {
        return Err(invalid(
            "cycle_hz",
            format!("must be within 1..10000 Hz, got {}", scenario.cycle_hz),
        ));
    }
    let period_us = 1e6 / scenario.cycle_hz;
    if scenario.timing.sensor_deadline_us as f64 >= period_us {
        return Err(invalid(
            "timing.sensor_deadline_us",
            format!(
                "{} µs does not fit inside the {period_us:.0} µs cycle",
                scenario.timing.sensor_deadline_us
            ),
        ));
    }
    if (scenario.timing.plant_sync_timeout_ms as f64) * 1e3 < 2.0 * period_us {
        return Err(invalid(
            "timing.plant_sync_timeout_ms",
            format!(
                "{} ms is shorter than two {period_us:.0} µs cycles",
                scenario.timing.plant_sync_timeout_ms
            ),
        ));
    }
    if scenario.bus.bitrate_bps < 10_000 || scenario.bus.bitrate_bps > 1_000_000 {
        return Err(invalid(
            "bus.bitrate_bps",
            format!(
                "{} is outside 10 kbit/s..1 Mbit/s",
                scenario.bus.bitrate_bps
            ),
        ));
    }
    if !(1..=99).contains(&scenario.timing.rt_priority) {
        return Err(invalid(
            "timing.rt_priority",
            format!("{} is outside 1..99", scenario.timing.rt_priority),
        ));
    }
    for (i, d) in scenario.devices.iter().enumerate() {
        // mivida_accel: the MIVIDA payload accelerometer node; mivida_pmas: the
        // platform's six PMA nodes as one device (their currents share frames).
        // robot_drive, robot_steer, robot_pose: the car-like robot's drive-wheel
        // motor, steering motor and pose sensor.
        // missile_imu / missile_air_data: the autopilot's inertial unit and air-data nodes.
        const KINDS: &[&str] = &[
            "fin_servo",
            "accelerometer",
            "mivida_accel",
            "mivida_pmas",
            "mivida_shaker",
            "robot_drive",
            "robot_steer",
            "robot_pose",
            "missile_imu",
            "missile_air_data",
        ];
        if !KINDS.contains(&d.kind.as_str()) {
            return Err(invalid(
                &format!("devices[{i}].kind"),
                format!(
                    "unknown device kind '{}' (known: {})",
                    d.kind,
                    KINDS.join(", ")
                ),
            ));
        }
    }
    for (i, m) in scenario.metrics.iter().enumerate() {
        const KINDS: &[&str] = &[
            "rise_time",
            "overshoot",
            "settling_time",
            "tracking_rms",
            "missed_cycles_pct",
            "jitter_p99_us",
            "latency_p99_us",
            "alarms",
            "watchdog_trips",
            "e2e_errors",
            "frames_lost",
            "controller",
            "experiment",
        ];
        if !KINDS.contains(&m.kind.as_str()) {
            return Err(invalid(
                &format!("metrics[{i}].kind"),
                format!(
                    "unknown metric kind '{}' (known: {})",
                    m.kind,
                    KINDS.join(", ")
                ),
            ));
        }
        if m.min.is_none() && m.max.is_none() {
            return Err(invalid(
                &format!("metrics[{i}]"),
                "a metric bound needs `min`, `max` or both".into(),
            ));
        }
    }
    Ok(LoadedScenario {
        scenario,
        text: text.to_string(),
        origin: file.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_fin_servo_parses() {
        let s = load("fin-servo").unwrap();
        assert_eq!(s.scenario.name, "fin-servo");
        assert!(s.is_emulated("fin_servo"));
        assert!(!s.scenario.metrics.is_empty());
    }

    #[test]
    fn unknown_scenario_names_builtins() {
        let e = load("no-such-scenario").unwrap_err().to_string();
        assert!(
            e.contains("no-such-scenario") && e.contains("fin-servo"),
            "{e}"
        );
    }

    #[test]
    fn bad_toml_names_file_and_line() {
        let e = parse("name = \"x\"\nduration_s = = 3\n", "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("bad.toml:") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn unknown_field_is_named() {
        let text = EMBEDDED[0]
            .1
            .replace("cycle_hz = 1000.0", "cycle_hz = 1000.0\ncycle_hzz = 3");
        let e = parse(&text, "x.toml").unwrap_err().to_string();
        assert!(e.contains("cycle_hzz"), "{e}");
    }

    #[test]
    fn plant_clock_defaults_to_wall_parses_sync_and_refuses_a_short_timeout() {
        let sc = parse(EMBEDDED[0].1, "x.toml").unwrap();
        assert_eq!(sc.scenario.timing.plant_clock, PlantClockDecl::Wall);
        let sync = EMBEDDED[0].1.replace(
            "sensor_deadline_us = 600",
            "sensor_deadline_us = 600\nplant_clock = \"sync\"",
        );
        let sc = parse(&sync, "x.toml").unwrap();
        assert_eq!(sc.scenario.timing.plant_clock, PlantClockDecl::Sync);
        assert_eq!(sc.scenario.timing.plant_sync_timeout_ms, 1000);
        let short = sync.replace(
            "plant_clock = \"sync\"",
            "plant_clock = \"sync\"\nplant_sync_timeout_ms = 1",
        );
        let e = parse(&short, "x.toml").unwrap_err().to_string();
        assert!(e.contains("timing.plant_sync_timeout_ms"), "{e}");
        let bad = sync.replace("\"sync\"", "\"lockstep\"");
        let e = parse(&bad, "x.toml").unwrap_err().to_string();
        assert!(e.contains("lockstep"), "{e}");
    }

    #[test]
    fn deadline_outside_cycle_rejected() {
        let text = EMBEDDED[0]
            .1
            .replace("sensor_deadline_us = 600", "sensor_deadline_us = 1500");
        let e = parse(&text, "x.toml").unwrap_err().to_string();
        assert!(e.contains("timing.sensor_deadline_us"), "{e}");
    }
}
