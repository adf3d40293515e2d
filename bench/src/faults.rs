//! `bench faults`: the fault campaign. The scenario runs once fault-free and
//! once per fault of a fixed matrix (every kind of [`drivers::fault::FaultKind`]),
//! each short (3 s, the fault at 1 s for 0.5 s) with `stop_on_alarm` forced on;
//! each run's record is then checked against what the fault should cause:
//! detected (and how many cycles after the first injection), the safe state
//! reached, recovery after the window, missed cycles, and frames that crossed
//! the bus but are missing from run.mcap (against the simulated bus's own
//! trace, or a python-can listener on the UDP bus). Writes DIR/faults.json and
//! DIR/junit.xml. See docs/faults-campaign.md.

use crate::run::{BusChoice, FaultOptions, RunOptions, Side};
use crate::BenchError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `bench faults`.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// Scenario name or path.
    pub scenario: String,
    /// Bus backend.
    pub bus: BusChoice,
    /// Output directory.
    pub out: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// Only cases whose name contains this.
    pub only: Option<String>,
    /// Progress bar over the matrix.
    pub progress: bool,
}

/// One case of the matrix.
struct Case {
    name: &'static str,
    spec: Option<&'static str>,
    /// The fault makes a value unusable for > 3 cycles: alarm and safe state expected.
    safe: bool,
    /// Needs the simulated bus's arbitration or fault confinement to mean anything.
    needs_sim: Option<&'static str>,
}

/// Run length, s; faults at [`FAULT_START_S`] for [`FAULT_LEN_S`].
pub const CASE_DURATION_S: f64 = 3.0;
/// Fault start, s.
pub const FAULT_START_S: f64 = 1.0;
/// Fault window, s.
pub const FAULT_LEN_S: f64 = 0.5;

const MATRIX: &[Case] = &[
    Case { name: "baseline", spec: None, safe: false, needs_sim: None },
    Case { name: "drop-1pct", spec: Some("drop:p=0.01@1+0.5"), safe: false, needs_sim: None },
    Case { name: "drop-10pct", spec: Some("drop:p=0.1@1+0.5"), safe: false, needs_sim: None },
    Case { name: "drop-burst-20", spec: Some("drop:burst=20,id=0x181,dir=rx@1+0.5"), safe: true, needs_sim: None },
    // Frames one cycle late still carry fresh, intact values (one cycle old): the
    // controller detects the gap at the onset (deadline_miss) but keeps running.
    Case { name: "delay-1-cycle", spec: Some("delay:cycles=1,dir=rx@1+0.5"), safe: false, needs_sim: None },
    Case { name: "duplicate", spec: Some("duplicate:dir=rx@1+0.5"), safe: false, needs_sim: None },
    Case { name: "reorder", spec: Some("reorder:id=0x181,dir=rx@1+0.5"), safe: false, needs_sim: None },
    Case { name: "corrupt", spec: Some("corrupt:id=0x182,dir=rx@1+0.5"), safe: true, needs_sim: None },
    Case { name: "wrong-dlc", spec: Some("wrong-dlc:id=0x181,dir=rx@1+0.5"), safe: true, needs_sim: None },
    Case { name: "stale-counter", spec: Some("stale:id=0x181,dir=rx@1+0.5"), safe: true, needs_sim: None },
    Case {
        name: "babble-full-load",
        spec: Some("babble:id=0x000,load=1@1+0.5"),
        safe: true,
        needs_sim: Some("a babbling node starves lower IDs only under CAN arbitration (simulated bus); the UDP bus has none"),
    },
    Case { name: "emulator-silent", spec: Some("silent@1+0.5"), safe: true, needs_sim: None },
    Case { name: "emulator-restart", spec: Some("restart@1+0.5"), safe: true, needs_sim: None },
    // One bus-off of the controller recovers after 128 x 11 recessive bits (1.4 ms at
    // 1 Mbit/s): shorter than the servo's 5-cycle watchdog, so no value stays
    // unusable for more than a cycle or two; detected (refused sends, error frames), not a safe state.
    Case {
        name: "bus-off",
        spec: Some("bus-off@1+0.5"),
        safe: false,
        needs_sim: Some("ISO 11898-1 fault confinement (error counters, bus-off, recovery) exists on the simulated bus and real controllers, not on the UDP bus"),
    },
];

/// One case's result in faults.json.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case name.
    pub name: String,
    /// Fault kind (`none` for the baseline).
    pub kind: String,
    /// The fault spec as `--fault` takes it.
    pub params: String,
    /// `pass`, `fail` or `skipped`.
    pub status: String,
    /// Why it failed or was skipped.
    pub message: String,
    /// A detection (E2E error, sensor timeout, watchdog, lost or late frame, send refused).
    pub detected: bool,
    /// Cycles from the first injection to the first detection.
    pub detected_after_cycles: Option<u64>,
    /// Alarm raised and safe commands sent, or the device's watchdog tripped; null
    /// where the fault never makes a value unusable long enough.
    pub safe_state_reached: Option<bool>,
    /// Alarm and watchdog cleared after the window; null where none was raised.
    pub recovered: Option<bool>,
    /// Sensor alarms raised (transitions) from the first injection to
    /// [`ALARM_SLACK_NS`] after the last fault record: the fault's own.
    pub alarm_events: u64,
    /// Alarms raised outside that span (before the fault, or well after it
    /// ended): not this fault's doing — on the wall-clock buses a host stall;
    /// the fault-free baseline fails on any alarm, so they fail the campaign there.
    pub alarms_outside_fault: u64,
    /// Alarms (of either kind above) raised while the emulators' own host held
    /// them off the bus (their `info` event [`crate::runner::INFO_EMULATOR_STALLED`]
    /// spans the alarm): the emulated devices fell silent although nothing
    /// failed. Reported, and not held against the fault-free baseline.
    pub alarms_in_emulator_stalls: u64,
    /// Device watchdog trips while the controller's own host held it off (a
    /// cycle that woke two or more periods late spans the trip): the commands
    /// really stopped, so the device going safe is right, but no bus or node
    /// failed. Reported, and not held against the fault-free baseline (the
    /// mirror of `alarms_in_emulator_stalls`).
    pub watchdog_trips_in_controller_stalls: u64,
    /// Cycles that overran their deadline.
    pub missed_cycles: u64,
    /// Frames the independent capture saw on the bus that are not in run.mcap
    /// (neither on the frame channel nor as a frame a fault hid from the node).
    pub frames_missing_from_record: Option<u64>,
    /// What the independent capture was.
    pub capture: String,
    /// Faults injected per kind.
    pub faults_injected: BTreeMap<String, u64>,
    /// The scenario's metrics.
    pub metrics: BTreeMap<String, crate::summary::MetricResult>,
    /// The run's folder.
    pub run_dir: String,
}

/// faults.json.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignReport {
    /// `hilbench.faults/1`.
    pub schema: &'static str,
    /// Scenario.
    pub scenario: String,
    /// Bus.
    pub bus: String,
    /// Seed used.
    pub seed: Option<u64>,
    /// Cases.
    pub cases: Vec<CaseResult>,
    /// Every case passed or was skipped.
    pub pass: bool,
}

/// Run the campaign.
pub async fn campaign(opts: CampaignOptions) -> Result<CampaignReport, BenchError> {
    std::fs::create_dir_all(&opts.out).map_err(|e| {
        BenchError::Io(format!(
            "{}: cannot create output directory: {e}",
            opts.out.display()
        ))
    })?;
    let on_sim = opts.bus == BusChoice::Sim;
    let cases: Vec<&Case> = MATRIX
        .iter()
        .filter(|c| {
            opts.only
                .as_ref()
                .is_none_or(|o| c.name.contains(o.as_str()))
        })
        .collect();
    let bar = opts.progress.then(|| {
        let b = indicatif::ProgressBar::new(cases.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} faults [{bar:30}] {pos}/{len} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let mut results = Vec::new();
    for c in cases {
        if let Some(b) = &bar {
            b.set_message(c.name);
        }
        let r = run_case(&opts, c, on_sim).await?;
        if let Some(b) = &bar {
            b.inc(1);
            if r.status == "fail" {
                b.println(format!("FAIL {}: {}", r.name, r.message));
            }
        } else {
            eprintln!("{:<7} {:<18} {}", r.status, r.name, r.message);
        }
        results.push(r);
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let report = CampaignReport {
        schema: "hilbench.faults/1",
        scenario: opts.scenario.clone(),
        bus: format!("{:?}", opts.bus),
        seed: opts.seed,
        pass: results.iter().all(|r| r.status != "fail"),
        cases: results,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| BenchError::Io(e.to_string()))?;
    let p = opts.out.join("faults.json");
    std::fs::write(&p, json).map_err(|e| BenchError::Io(format!("{}: {e}", p.display())))?;
    let p = opts.out.join("junit.xml");
    std::fs::write(&p, junit(&report)?)
        .map_err(|e| BenchError::Io(format!("{}: {e}", p.display())))?;
    for r in &report.cases {
        println!(
            "{:<7} {:<18} detected {:<5} after {:>4} cycles, safe {:<5} recovered {:<5} alarms {} (+{} outside the fault, {} in emulator stalls) missed {} missing {}",
            r.status,
            r.name,
            r.detected,
            r.detected_after_cycles.map(|v| v.to_string()).unwrap_or("-".into()),
            r.safe_state_reached.map(|v| v.to_string()).unwrap_or("null".into()),
            r.recovered.map(|v| v.to_string()).unwrap_or("null".into()),
            r.alarm_events,
            r.alarms_outside_fault,
            r.alarms_in_emulator_stalls,
            r.missed_cycles,
            r.frames_missing_from_record.map(|v| v.to_string()).unwrap_or("n/a".into()),
        );
    }
    println!("faults.json and junit.xml in {}", opts.out.display());
    Ok(report)
}

fn junit(r: &CampaignReport) -> Result<String, BenchError> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut report = Report::new("hilbench-faults");
    let mut suite = TestSuite::new(format!("{} faults on {}", r.scenario, r.bus));
    for c in &r.cases {
        let status = match c.status.as_str() {
            "pass" => TestCaseStatus::success(),
            "skipped" => {
                let mut s = TestCaseStatus::skipped();
                s.set_message(c.message.clone());
                s
            }
            _ => {
                let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
                s.set_message(c.message.clone());
                s
            }
        };
        let mut case = TestCase::new(c.name.clone(), status);
        case.set_classname(format!("hilbench.faults.{}", r.scenario));
        case.set_system_out(serde_json::to_string(c).unwrap_or_default());
        suite.add_test_case(case);
    }
    report.add_test_suite(suite);
    report
        .to_string()
        .map_err(|e| BenchError::Io(e.to_string()))
}

async fn run_case(
    opts: &CampaignOptions,
    c: &Case,
    on_sim: bool,
) -> Result<CaseResult, BenchError> {
    let dir = opts.out.join(c.name);
    let spec: Option<drivers::fault::FaultSpec> = match c.spec {
        Some(s) => Some(
            s.parse()
                .map_err(|e| BenchError::Config(format!("campaign case {}: {e}", c.name)))?,
        ),
        None => None,
    };
    let mut res = CaseResult {
        name: c.name.to_string(),
        kind: spec
            .as_ref()
            .map(|s| s.kind.name().to_string())
            .unwrap_or("none".into()),
        params: c.spec.unwrap_or("").to_string(),
        status: "pass".into(),
        message: String::new(),
        detected: false,
        detected_after_cycles: None,
        safe_state_reached: None,
        recovered: None,
        alarm_events: 0,
        alarms_outside_fault: 0,
        alarms_in_emulator_stalls: 0,
        watchdog_trips_in_controller_stalls: 0,
        missed_cycles: 0,
        frames_missing_from_record: None,
        capture: String::new(),
        faults_injected: BTreeMap::new(),
        metrics: BTreeMap::new(),
        run_dir: dir.display().to_string(),
    };
    if let (false, Some(why)) = (on_sim, c.needs_sim) {
        res.status = "skipped".into();
        res.message = format!("needs the simulated bus: {why}");
        return Ok(res);
    }
    // Independent capture on the UDP bus: a python-can listener.
    let listener = match &opts.bus {
        BusChoice::Udp { group, port, .. } => start_listener(&dir, group, port),
        _ => None,
    };
    let run_opts = RunOptions {
        scenario: opts.scenario.clone(),
        bus: opts.bus.clone(),
        duration_s: Some(CASE_DURATION_S),
        out: dir.clone(),
        sim_time: on_sim,
        side: Side::Both,
        progress: false,
    };
    let fo = FaultOptions {
        faults: spec.iter().cloned().collect(),
        seed: opts.seed,
        stop_on_alarm: Some(true),
        plant_clock: None,
        plant_sync_timeout_ms: None,
    };
    let summary = crate::run::run_faulted(run_opts, fo).await?;
    res.missed_cycles = summary.missed_cycles;
    res.faults_injected = summary.faults_injected.clone();
    res.metrics = summary.metrics.clone();
    let rec = read_record(&dir.join("run.mcap"));
    // Independent trace per ID.
    let trace: Option<BTreeMap<u32, u64>> = if on_sim {
        res.capture = "simulated bus trace (completed transmissions per ID)".into();
        Some(
            summary
                .bus_trace_per_id
                .iter()
                .filter_map(|(k, v)| {
                    u32::from_str_radix(k.trim_start_matches("0x"), 16)
                        .ok()
                        .map(|id| (id, *v))
                })
                .collect(),
        )
    } else if let Some(l) = listener {
        res.capture = "python-can udp_multicast listener (tests/python/listen_decode.py)".into();
        finish_listener(l)
    } else {
        res.capture = "none (python-can missing)".into();
        None
    };
    if let Some(t) = trace {
        let mut missing = 0u64;
        for (id, n) in t {
            let have = rec.frames_per_id.get(&id).copied().unwrap_or(0)
                + rec.hidden_rx_per_id.get(&id).copied().unwrap_or(0);
            missing += n.saturating_sub(have);
        }
        res.frames_missing_from_record = Some(missing);
    }
    let period_ns = CYCLE_PERIOD_NS;
    let t_first = rec.first_fault_ns;
    let (own, outside): (Vec<u64>, Vec<u64>) = match (rec.first_fault_ns, rec.last_fault_ns) {
        (Some(a), Some(b)) => rec
            .alarms
            .iter()
            .partition(|&&t| t + period_ns >= a && t <= b + ALARM_SLACK_NS),
        _ => (rec.alarms.clone(), Vec::new()),
    };
    // Alarms inside a stall of the emulators' host (span: the held frame's
    // arrival to the emulators taking it, plus one period).
    let in_stall = |a: u64| {
        rec.emulator_stalls
            .iter()
            .any(|&(start, end)| start <= a && a <= end + period_ns)
    };
    res.alarms_in_emulator_stalls = rec.alarms.iter().filter(|&&a| in_stall(a)).count() as u64;
    let own_not_stalled = own.iter().filter(|&&a| !in_stall(a)).count() as u64;
    let in_ctrl_stall = |t: u64| {
        rec.controller_stalls
            .iter()
            .any(|&(start, end)| start <= t && t <= end)
    };
    res.watchdog_trips_in_controller_stalls =
        rec.trip_times.iter().filter(|&&t| in_ctrl_stall(t)).count() as u64;
    let trips_not_stalled = rec.watchdog_trips - res.watchdog_trips_in_controller_stalls;
    res.alarm_events = own.len() as u64;
    res.alarms_outside_fault = outside.len() as u64;
    let detect_t = match t_first {
        Some(t) => rec
            .detections
            .iter()
            .copied()
            .filter(|&d| d + period_ns >= t)
            .min(),
        None => rec.detections.iter().copied().min(),
    };
    res.detected = detect_t.is_some();
    if let (Some(d), Some(t)) = (detect_t, t_first) {
        res.detected_after_cycles = Some(d.saturating_sub(t).div_ceil(period_ns));
    }
    let mut why = Vec::new();
    if spec.is_none() {
        // Fault-free: no alarm, no watchdog trip, no E2E error. A sensor frame
        // past its receive window is counted (detected = true) but is not a
        // false alarm: on the wall-clock buses the host's own latency.
        if own_not_stalled > 0 || trips_not_stalled > 0 || rec.e2e_errors > 0 {
            why.push(format!(
                "false detection in the fault-free run ({} alarms, {} watchdog trips, {} E2E errors{})",
                own_not_stalled,
                trips_not_stalled,
                rec.e2e_errors,
                if res.missed_cycles > 0 {
                    format!(
                        ", {} missed cycles: the host did not keep time",
                        res.missed_cycles
                    )
                } else {
                    String::new()
                }
            ));
        }
    } else {
        if !res.detected {
            why.push("fault not detected".to_string());
        }
        if c.safe {
            let safe = !rec.alarms.is_empty() && rec.safe_cmd_after_alarm || rec.watchdog_trips > 0;
            res.safe_state_reached = Some(safe);
            if !safe {
                why.push("safe state not reached".into());
            }
            if res.detected_after_cycles.is_some_and(|n| n > 3) {
                why.push(format!(
                    "detected only after {} cycles (> 3)",
                    res.detected_after_cycles.unwrap_or(0)
                ));
            }
            if own_not_stalled > 1 {
                why.push(format!(
                    "{own_not_stalled} alarm events for one fault (expected one)"
                ));
            }
        }
        if !own.is_empty() || rec.watchdog_trips > 0 {
            // The fault's own alarms cleared (an alarm outside its span is a
            // host stall, reported in alarms_outside_fault).
            let own_cleared = own
                .iter()
                .max()
                .is_none_or(|&a| rec.recoveries.iter().any(|&r| r > a));
            let ok = own_cleared && rec.watchdog_cleared;
            res.recovered = Some(ok);
            if !ok {
                why.push("did not recover after the fault window".into());
            }
        }
    }
    if let Some(m) = res.frames_missing_from_record.filter(|&m| m > 0) {
        why.push(format!(
            "{m} frames crossed the bus but are missing from run.mcap"
        ));
    }
    if !why.is_empty() {
        res.status = "fail".into();
        res.message = why.join("; ");
    }
    Ok(res)
}

struct Listener {
    child: std::process::Child,
    out: PathBuf,
}

fn start_listener(
    dir: &Path,
    group: &Option<std::net::IpAddr>,
    port: &Option<u16>,
) -> Option<Listener> {
    use std::io::BufRead;
    std::fs::create_dir_all(dir).ok()?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()?
        .to_path_buf();
    let dbc = root.join(drivers::protocol::DBC_FILE);
    let out = dir.join("capture.json");
    let cfg = drivers::transport::udp::UdpConfig::default_ipv4();
    let g = group.unwrap_or(cfg.group).to_string();
    let p = port.unwrap_or(cfg.port).to_string();
    let mut child = std::process::Command::new("python3")
        .arg(root.join("tests/python/listen_decode.py"))
        .args([
            dbc.to_str()?,
            &g,
            &p,
            &format!("{}", CASE_DURATION_S + 2.5),
            out.to_str()?,
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    let mut line = String::new();
    let stdout = child.stdout.take()?;
    std::io::BufReader::new(stdout).read_line(&mut line).ok()?;
    if !line.contains("listening") {
        let _ = child.kill();
        return None;
    }
    Some(Listener { child, out })
}

fn finish_listener(mut l: Listener) -> Option<BTreeMap<u32, u64>> {
    l.child.wait().ok()?;
    let text = std::fs::read_to_string(&l.out).ok()?;
    let v: Vec<serde_json::Value> = serde_json::from_str(&text).ok()?;
    let mut m = BTreeMap::new();
    for f in v {
        if let Some(id) = f["id"].as_u64() {
            *m.entry(id as u32).or_insert(0) += 1;
        }
    }
    Some(m)
}

/// How long after a fault's last record (window end, last injection) an alarm
/// still counts as that fault's: the alarm's own detection (3 cycles) and the
/// recovery of a node re-created after a `restart`, with margin, ns.
pub const ALARM_SLACK_NS: u64 = 100_000_000;

/// The campaign scenarios' cycle period, ns (1 kHz).
const CYCLE_PERIOD_NS: u64 = 1_000_000;

/// What the campaign reads back from one run's record.
#[derive(Default, Debug)]
struct RecordFacts {
    frames_per_id: BTreeMap<u32, u64>,
    hidden_rx_per_id: BTreeMap<u32, u64>,
    first_fault_ns: Option<u64>,
    last_fault_ns: Option<u64>,
    detections: Vec<u64>,
    alarms: Vec<u64>,
    recoveries: Vec<u64>,
    e2e_errors: u64,
    watchdog_trips: u64,
    watchdog_cleared: bool,
    safe_cmd_after_alarm: bool,
    /// Stalls of the emulators' host: (held frame's arrival, taken), ns.
    emulator_stalls: Vec<(u64, u64)>,
    /// Times of the counted watchdog trips, ns.
    trip_times: Vec<u64>,
    /// Stalls of the controller's host: a cycle that woke ≥ 2 periods late,
    /// (its start − lateness, its start + lateness + 2 periods), ns.
    controller_stalls: Vec<(u64, u64)>,
}

fn read_record(path: &Path) -> RecordFacts {
    let mut f = RecordFacts::default();
    let Ok(data) = std::fs::read(path) else {
        return f;
    };
    let Ok(stream) = mcap::MessageStream::new(&data) else {
        return f;
    };
    let mut cmds: Vec<(u64, f64)> = Vec::new();
    let mut last_cycle_ns = 0u64;
    let mut recov: Vec<u64> = Vec::new();
    let mut clears: Vec<u64> = Vec::new();
    let mut trips: Vec<u64> = Vec::new();
    for m in stream.flatten() {
        let topic = m.channel.topic.as_str();
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(&m.data) else {
            continue;
        };
        let t = m.publish_time;
        if topic.ends_with("/frames") && topic.starts_with("/can/") {
            if let Some(id) = v["id"].as_u64() {
                *f.frames_per_id.entry(id as u32).or_insert(0) += 1;
            }
        } else if topic.ends_with("/decoded/FIN_CMD") {
            if v["dir"] == "tx" {
                cmds.push((t, v["FinEnable"].as_f64().unwrap_or(1.0)));
            }
        } else if topic == "/bench/faults" {
            let action = v["action"].as_str().unwrap_or("");
            if f.first_fault_ns.is_none_or(|x| t < x) && action != "window-end" {
                f.first_fault_ns = Some(t);
            }
            f.last_fault_ns = Some(f.last_fault_ns.map_or(t, |x| x.max(t)));
            if action == "restart-requested" {
                // The node is re-created here: a watchdog the old instance
                // tripped is gone with it (a later trip would count again).
                clears.push(t);
            }
            if v["dir"] == "rx" && matches!(action, "dropped" | "suppressed") {
                if let Some(id) = v["id"].as_u64() {
                    *f.hidden_rx_per_id.entry(id as u32).or_insert(0) += 1;
                }
            }
        } else if topic == "/bench/events" {
            match v["kind"].as_str().unwrap_or("") {
                "sensor_timeout" => {
                    f.alarms.push(t);
                    f.detections.push(t);
                }
                "sensor_recovered" => recov.push(t),
                "watchdog_trip" => {
                    trips.push(t);
                    f.detections.push(t);
                }
                "watchdog_clear" => clears.push(t),
                "e2e_error" => {
                    f.e2e_errors += 1;
                    f.detections.push(t);
                }
                "fault" | "deadline_miss" => f.detections.push(t),
                "info"
                    if v["source"] == "emulators"
                        && v["code"].as_u64()
                            == Some(u64::from(crate::runner::INFO_EMULATOR_STALLED)) =>
                {
                    let held_ns = (v["value"].as_f64().unwrap_or(0.0) * 1e9) as u64;
                    f.emulator_stalls.push((t.saturating_sub(held_ns), t));
                }
                _ => {}
            }
        } else if topic == "/bench/cycle" {
            last_cycle_ns = last_cycle_ns.max(t);
            let late_ns = v["wake_late_ns"].as_i64().unwrap_or(0).max(0) as u64;
            if late_ns >= 2 * CYCLE_PERIOD_NS {
                f.controller_stalls
                    .push((t.saturating_sub(late_ns), t + late_ns + 2 * CYCLE_PERIOD_NS));
            }
            if v["frames_lost"].as_u64().unwrap_or(0) > 0
                || v["frames_late"].as_u64().unwrap_or(0) > 0
            {
                f.detections.push(t);
            }
        }
    }
    // A device's watchdog tripping after the controller's last cycle is the end
    // of the run (commands stop; the device going safe is what it should do).
    trips.retain(|&t| last_cycle_ns == 0 || t <= last_cycle_ns);
    f.watchdog_trips = trips.len() as u64;
    f.trip_times = trips.clone();
    f.recoveries = recov;
    f.watchdog_cleared = trips
        .iter()
        .max()
        .is_none_or(|&a| clears.iter().any(|&r| r > a));
    f.safe_cmd_after_alarm = f.alarms.iter().any(|&a| {
        cmds.iter()
            .any(|&(t, en)| t >= a && t <= last_cycle_ns && t <= a + 2_000_000 && en == 0.0)
    });
    f
}

/// Faults injected per kind, counted from the record's `/bench/faults` channel
/// (frame-level actions only: window edges, releases and restart requests are not injections).
pub fn injected_per_kind(mcap_path: &Path) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    let Ok(data) = std::fs::read(mcap_path) else {
        return out;
    };
    let Ok(stream) = mcap::MessageStream::new(&data) else {
        return out;
    };
    for m in stream
        .flatten()
        .filter(|m| m.channel.topic == "/bench/faults")
    {
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(&m.data) else {
            continue;
        };
        let action = v["action"].as_str().unwrap_or("");
        if matches!(
            action,
            "window-begin" | "window-end" | "restart-requested" | "released" | "reorder-held"
        ) {
            continue;
        }
        if let Some(k) = v["kind"].as_str() {
            *out.entry(k.to_string()).or_insert(0) += 1;
        }
    }
    out
}
