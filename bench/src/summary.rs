//! summary.json and junit.xml: what a run measured, and its metric bounds as test cases.
//!
//! The summary's schema is documented in `docs/summary-schema.md`; all times in µs
//! unless a name says otherwise.

use crate::stats::Percentiles;
use serde::Serialize;
use std::collections::BTreeMap;

/// Frame counts of one side.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FrameCounts {
    /// Frames this side transmitted.
    pub sent: u64,
    /// Frames this side received.
    pub received: u64,
    /// Frames written to run.mcap (raw channel, both directions).
    pub recorded: u64,
    /// Items the recorder ring dropped (0 in a healthy run).
    pub dropped: u64,
    /// Received frames that failed to decode (length, CRC, unknown).
    pub bad: u64,
    /// Frames that arrived after their receive window.
    pub late: u64,
    /// Frames the E2E counters report lost.
    pub lost: u64,
    /// Send errors.
    pub send_errors: u64,
}

/// Measured bus load over 1-cycle windows, % of the nominal bit rate (exact stuffing).
#[derive(Debug, Clone, Default, Serialize)]
pub struct BusLoad {
    /// Mean over the run.
    pub mean: f64,
    /// Largest cycle.
    pub max: f64,
    /// Worst case computed from the scenario (worst-case stuffing), before the run.
    pub worst_case_planned: f64,
}

/// What one host-side device driver saw over the run (controller side).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DriverCounts {
    /// CAN IDs the driver reads.
    pub rx_ids: Vec<String>,
    /// Frames missing by the E2E counter.
    pub lost_frames: u64,
    /// Frames whose counter repeated (stale data, rejected).
    pub repeated_frames: u64,
    /// Frames rejected for a CRC mismatch.
    pub crc_errors: u64,
    /// Frames rejected for a wrong length (or remote/error frames).
    pub length_errors: u64,
}

/// One metric and its bound.
#[derive(Debug, Clone, Serialize)]
pub struct MetricResult {
    /// Measured value (null when it could not be computed).
    pub value: Option<f64>,
    /// Lower bound.
    pub min: Option<f64>,
    /// Upper bound.
    pub max: Option<f64>,
    /// Within bounds.
    pub pass: bool,
    /// Why it failed, or how it was computed.
    pub note: String,
}

/// The whole summary.json.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Schema version of this file.
    pub schema: &'static str,
    /// Scenario name.
    pub scenario: String,
    /// Bus description (`sim(virtual)`, `udp:239.74.163.2:43113`, `vxcan0`…).
    pub bus: String,
    /// Which side(s) this process ran: `both`, `controller`, `emulators`.
    pub side: String,
    /// Run length, s (bus clock).
    pub duration_s: f64,
    /// Cycles completed by the controller side (0 on the emulator side).
    pub cycles: u64,
    /// Cycles whose work ended after the next deadline.
    pub missed_cycles: u64,
    /// Wake-up lateness past the absolute deadline, µs.
    pub jitter_us: Percentiles,
    /// Sensor-to-actuator latency, µs.
    pub latency_us: Percentiles,
    /// SYNC out to last sensor frame back, µs: the round trip through the devices.
    pub round_trip_us: Percentiles,
    /// Task execution time (wake-up to last actuator frame), µs.
    pub tet_us: Percentiles,
    /// Frame counts.
    pub frames: FrameCounts,
    /// Bus load.
    pub bus_load_pct: BusLoad,
    /// Scenario metrics.
    pub metrics: BTreeMap<String, MetricResult>,
    /// Messages per MCAP channel (what the `mcap` reader should count).
    pub record_channels: BTreeMap<String, u64>,
    /// Real-time setup outcome of the cycle thread (of the emulator thread on an
    /// emulator-only side).
    pub realtime: crate::rt::RtReport,
    /// Real-time setup outcome of the emulator thread, when this process ran one.
    pub realtime_emulators: Option<crate::rt::RtReport>,
    /// Sensor alarms raised by the controller side.
    pub alarms: u64,
    /// Cycles without fresh sensors in which the controller itself woke too late
    /// for a whole receive window and whose answers came in by the next cycle's
    /// drain (not counted toward the sensor timeout).
    pub controller_late_cycles: u64,
    /// The per-cycle series the signal metrics and reports use was thinned
    /// after this time (runs longer than 5 min at 1 kHz); null: every cycle kept.
    pub series_decimated: Option<crate::cycle_log::SeriesDecimation>,
    /// Per device driver: E2E and length checks on the frames it read.
    pub drivers: BTreeMap<String, DriverCounts>,
    /// Emulator-side counters (watchdog trips, E2E failures seen by devices).
    pub emulator: BTreeMap<String, u64>,
    /// Where the timing figures come from: "virtual time", "host", or "kernel CAN".
    pub timing_source: String,
    /// The emulators' plant clock (`timing.plant_clock`): `wall` (the bus
    /// clock) or `sync` (one cycle per SYNC: timing not under test).
    pub plant_clock: String,
    /// The run's output files.
    pub files: BTreeMap<String, String>,
    /// Why the run ended: `completed` (all cycles), `signal` (SIGINT/SIGTERM:
    /// the file was finished and the actuators commanded safe), `record_error`
    /// (the recorder could not write: stopped rather than run unrecorded).
    pub stopped: String,
    /// Device drivers whose lifecycle stop failed (a CiA 402 drive not at
    /// rest after its quick stop, a node that stopped answering); empty in a
    /// clean run.
    pub stop_errors: Vec<String>,
    /// Faults the fault layer injected, per `KIND` (from the scenario's
    /// `[[faults]]` and `--fault`); each one is also on `/bench/faults` in the record.
    pub faults_injected: BTreeMap<String, u64>,
    /// The simulated bus's own trace: frames that completed transmission, per
    /// ID (`0x181`), every node; empty on other buses. `bench faults` checks the
    /// record against it.
    pub bus_trace_per_id: BTreeMap<String, u64>,
    /// All metric bounds passed.
    pub pass: bool,
}

/// Write junit.xml: one test case per metric bound.
pub fn junit_xml(summary: &Summary) -> Result<String, quick_junit::SerializeError> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut report = Report::new("hilbench");
    let mut suite = TestSuite::new(format!("{} on {}", summary.scenario, summary.bus));
    for (name, m) in &summary.metrics {
        let status = if m.pass {
            TestCaseStatus::success()
        } else {
            let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
            s.set_message(format!(
                "{name} = {} outside [{}, {}]: {}",
                m.value
                    .map(|v| format!("{v:.6}"))
                    .unwrap_or_else(|| "n/a".into()),
                m.min
                    .map(|v| v.to_string())
                    .unwrap_or_else(|| "-inf".into()),
                m.max.map(|v| v.to_string()).unwrap_or_else(|| "inf".into()),
                m.note
            ));
            s
        };
        let mut case = TestCase::new(name.clone(), status);
        case.set_classname(format!("hilbench.{}", summary.scenario));
        case.set_system_out(format!(
            "value={:?} min={:?} max={:?}",
            m.value, m.min, m.max
        ));
        suite.add_test_case(case);
    }
    report.add_test_suite(suite);
    report.to_string()
}
