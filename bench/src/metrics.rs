//! Scenario metrics from what the controller side measured, and the measured bus load.

use crate::runner::ControllerReport;
use crate::scenario::{LoadedScenario, MetricDecl};
use crate::summary::{MetricResult, Summary};
use drivers::timing::{exact_bits, BitTiming};
use std::collections::BTreeMap;
use std::path::Path;

/// Evaluate every metric bound of the scenario.
pub fn evaluate(
    sc: &LoadedScenario,
    report: Option<&ControllerReport>,
    summary: &Summary,
) -> BTreeMap<String, MetricResult> {
    let mut out = BTreeMap::new();
    for m in &sc.scenario.metrics {
        // Judged by the experiment over all its runs (`crate::lpv_experiment`).
        if m.kind == "experiment" {
            continue;
        }
        let (value, note) = match report {
            Some(r) => compute(m, r, summary),
            None => (None, "no controller side in this process".to_string()),
        };
        // Without a controller side, control metrics are not this process's to judge.
        let pass = match value {
            Some(v) => m.min.is_none_or(|lo| v >= lo) && m.max.is_none_or(|hi| v <= hi),
            None => report.is_none(),
        };
        out.insert(
            m.name.clone(),
            MetricResult {
                value,
                min: m.min,
                max: m.max,
                pass,
                note,
            },
        );
    }
    out
}

fn compute(m: &MetricDecl, r: &ControllerReport, summary: &Summary) -> (Option<f64>, String) {
    match m.kind.as_str() {
        "missed_cycles_pct" => {
            let n = r.stats.cycles.max(1) as f64;
            (
                Some(100.0 * summary.missed_cycles as f64 / n),
                format!("{} of {} cycles", summary.missed_cycles, r.stats.cycles),
            )
        }
        "jitter_p99_us" => (Some(summary.jitter_us.p99), "wake-up lateness p99".into()),
        "latency_p99_us" => (
            Some(summary.latency_us.p99),
            "sensor-to-actuator p99".into(),
        ),
        "alarms" => (
            Some(summary.alarms as f64),
            "sensor-timeout alarms raised by the controller".into(),
        ),
        "watchdog_trips" => match summary.emulator.get("watchdog_trips") {
            Some(&n) => (
                Some(n as f64),
                "command watchdog trips of the emulated servo".into(),
            ),
            None => (None, "no emulator in this process".into()),
        },
        "e2e_errors" => {
            let n: u64 = summary
                .drivers
                .values()
                .map(|d| d.crc_errors + d.length_errors)
                .sum();
            (
                Some(n as f64),
                "CRC and length failures seen by the controller's drivers".into(),
            )
        }
        "controller" => {
            let Some(name) = m.signal.as_deref() else {
                return (
                    None,
                    "metric kind controller needs `signal` (the controller's figure)".into(),
                );
            };
            match r.controller_metrics.iter().find(|(n, _)| *n == name) {
                Some(&(_, v)) => (Some(v), format!("reported by the controller as '{name}'")),
                None => (
                    None,
                    format!(
                        "the controller reports no '{name}' (it reports: {})",
                        r.controller_metrics
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ),
            }
        }
        "frames_lost" => (
            Some(summary.frames.lost as f64),
            "frames lost by the E2E counters".into(),
        ),
        kind => {
            let Some(sig) = m.signal.as_deref() else {
                return (None, format!("metric kind {kind} needs `signal`"));
            };
            let Some(si) = r.state_names.iter().position(|n| *n == sig) else {
                return (
                    None,
                    format!(
                        "signal '{sig}' is not a state slot (have: {})",
                        r.state_names.join(", ")
                    ),
                );
            };
            let from = m.from_s.unwrap_or(0.0);
            let to = m.to_s.unwrap_or(f64::INFINITY);
            let w: Vec<_> = r
                .samples
                .iter()
                .filter(|c| c.t_s >= from && c.t_s < to && c.state[si].is_finite())
                .collect();
            if w.len() < 3 {
                return (
                    None,
                    format!("only {} samples of '{sig}' in [{from}, {to}) s", w.len()),
                );
            }
            let t: Vec<f64> = w.iter().map(|c| c.t_s).collect();
            let y: Vec<f64> = w.iter().map(|c| c.state[si]).collect();
            let rf: Vec<f64> = w.iter().map(|c| c.reference[0]).collect();
            let value = match kind {
                "rise_time" => controllers::metrics::rise_time_s(&t, &rf, &y),
                "overshoot" => controllers::metrics::overshoot_pct(&t, &rf, &y),
                "settling_time" => controllers::metrics::settling_time_s(&t, &rf, &y),
                _ => controllers::metrics::tracking_rms(&t, &rf, &y, from, to),
            };
            match value {
                Ok(v) => (
                    Some(v),
                    format!(
                        "{kind} of {sig} over [{from}, {to}) s, {} samples{}",
                        w.len(),
                        match r.series_decimated {
                            Some(d) if to > d.full_resolution_until_s => format!(
                                " (one cycle in {} after {} s: the run's series is bounded)",
                                d.every_nth_cycle, d.full_resolution_until_s
                            ),
                            _ => String::new(),
                        }
                    ),
                ),
                Err(e) => (None, format!("{kind} of {sig} over [{from}, {to}) s: {e}")),
            }
        }
    }
}

/// Measured bus load from the record: bits on the wire (exact stuffing) in each
/// cycle-long window, % of the nominal bit rate; (mean, max). Frames are
/// counted once (each side records its own transmissions and receptions: a
/// frame is counted from the side that sent it or, for frames from outside, the
/// side that received it). Returns (0, 0) when the record cannot be read.
pub fn measured_bus_load(
    mcap: &Path,
    period_ns: u64,
    bitrate_bps: u32,
    timing: BitTiming,
) -> (f64, f64) {
    if period_ns == 0 {
        return (0.0, 0.0);
    }
    // Streamed: bits per cycle-long window, indexed from the first frame.
    let mut t0: Option<u64> = None;
    let mut bits: Vec<f64> = Vec::new();
    let read = crate::recorder::for_each_frame(mcap, |f| {
        let b = if f.frame.is_fd() {
            drivers::timing::frame_duration_ns(&f.frame, &timing) as f64 * 1e-9 * bitrate_bps as f64
        } else {
            exact_bits(&f.frame) as f64
        };
        let start = *t0.get_or_insert(f.mono_ns);
        // Frames recorded slightly out of order (two rings) before t0 go to window 0.
        let i = (f.mono_ns.saturating_sub(start) / period_ns) as usize;
        if i >= bits.len() {
            bits.resize(i + 1, 0.0);
        }
        bits[i] += b;
    });
    if read.is_err() || bits.is_empty() {
        return (0.0, 0.0);
    }
    let n = bits.len() as f64;
    let cap = bitrate_bps as f64 * period_ns as f64 * 1e-9;
    let mean = bits.iter().sum::<f64>() / n / cap * 100.0;
    let max = bits.iter().cloned().fold(0.0, f64::max) / cap * 100.0;
    (mean, max)
}
