//! `bench faults`: the whole matrix on the simulated bus passes every case; the
//! same matrix on the UDP host bus passes, and the cases that need the
//! simulated bus's arbitration say so (skipped) instead of failing.

mod common;
use common::*;

fn report(dir: &std::path::Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("faults.json")).expect("faults.json");
    serde_json::from_str(&t).unwrap()
}

#[test]
fn campaign_on_the_simulated_bus_passes_every_case() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let o = bench(&[
        "faults",
        "fin-servo",
        "--bus",
        "sim",
        "--quiet",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    let r = report(d.path());
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 14, "{r:#}");
    let failed: Vec<String> = cases
        .iter()
        .filter(|c| c["status"] != "pass")
        .map(|c| format!("{}: {}", c["name"], c["message"]))
        .collect();
    assert!(failed.is_empty(), "{failed:#?}\n{}", text(&o));
    assert!(o.status.success());
    for c in cases {
        assert_eq!(c["frames_missing_from_record"], 0, "{c:#}");
    }
    // 0.5 s of corrupted ACCEL frames (0x182): every one counted, one event logged.
    let corrupt = cases.iter().find(|c| c["name"] == "corrupt").unwrap();
    assert!(
        corrupt["faults_injected"]["corrupt"].as_u64().unwrap() >= 400,
        "{corrupt:#}"
    );
    let ev = events(&d.path().join("corrupt").join("run.mcap"));
    let n = ev
        .iter()
        .filter(|(k, id)| k == "e2e_error" && *id == 0x182)
        .count();
    assert_eq!(n, 1, "one e2e_error event per run of failures: {ev:?}");
    let junit = std::fs::read_to_string(d.path().join("junit.xml")).unwrap();
    assert_eq!(junit.matches("<testcase").count(), 14);
}

/// The two campaigns take turns: the simulated one keeps a core busy, the UDP
/// one keeps time on the wall clock.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The whole matrix on the UDP host bus (wall clock, python-can listener as the
/// independent capture): every case passes but the two that need the simulated
/// bus's arbitration or fault confinement, which are skipped and say why. The
/// baseline fails on any alarm the bench itself causes; the controller's own
/// late wake-ups are not sensor timeouts (the window runs from the SYNC that
/// went out, and a catch-up cycle waits for its answers up to the end of that
/// window: a pause of the whole VM raises no alarm), and alarms raised while
/// the emulators' own host held them off the bus (measured by the emulators,
/// `alarms_in_emulator_stalls`: on this VM a kernel with `Dynamic Preempt:
/// none`, docs/faults-campaign.md) are named, not failed. Passed 3 of 3 runs
/// on the loaded 2-core VM (load average 14–17, 2026-12-14).
#[test]
fn campaign_on_the_udp_bus_passes_every_case_it_can_run() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (g, p) = unique_udp(91);
    let bus = format!("udp:{g}:{p}");
    let o = bench(&[
        "faults",
        "fin-servo",
        "--bus",
        &bus,
        "--quiet",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    let r = report(d.path());
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 14, "{r:#}");
    let mut failed = Vec::new();
    for c in cases {
        match c["name"].as_str().unwrap() {
            "babble-full-load" | "bus-off" => {
                assert_eq!(c["status"], "skipped", "{c:#}");
                assert!(
                    c["message"].as_str().unwrap().contains("simulated bus"),
                    "{c:#}"
                );
            }
            name => {
                if c["status"] != "pass" {
                    failed.push(format!("{name}: {}", c["message"]));
                }
                if name != "baseline" {
                    assert_eq!(c["detected"], true, "{c:#}");
                    assert!(c["detected_after_cycles"].as_u64().unwrap() <= 3, "{c:#}");
                }
                assert_eq!(c["frames_missing_from_record"], 0, "{c:#}");
            }
        }
    }
    assert!(failed.is_empty(), "{failed:#?}\n{}", text(&o));
}

/// `/bench/events` and `/bench/faults` messages of a run, in record order.
fn record_events(mcap_path: &std::path::Path) -> Vec<serde_json::Value> {
    let data = std::fs::read(mcap_path).unwrap();
    mcap::MessageStream::new(&data)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/bench/events" || m.channel.topic == "/bench/faults")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

fn sim_run(d: &std::path::Path, name: &str, faults: &[&str]) -> serde_json::Value {
    let out = d.join(name);
    let mut args = vec![
        "run",
        "fin-servo",
        "--sim-time",
        "--duration",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    for f in faults {
        args.extend(["--fault", f]);
    }
    let o = bench(&args);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", text(&o));
    summary(&out)
}

/// The controller's own late wake-ups (a `stall` of its sleep, as a loaded host
/// gives) are not sensor timeouts: the receive window is measured from the SYNC
/// that went out, and a cycle whose window the controller itself cut short is
/// counted apart instead of toward the timeout. A real sensor fault under the
/// same stalls still alarms within 3 cycles that kept time.
#[test]
fn a_late_controller_is_no_sensor_timeout_and_real_faults_still_alarm() {
    let d = tempfile::tempdir().unwrap();
    // Every cycle 350 µs late: the devices' answers (≈ 294 µs after SYNC on the
    // simulated bus) come after deadline + 600 µs, the old window's end.
    let s = sim_run(d.path(), "late-350", &["stall:us=350"]);
    assert_eq!(
        s["faults_injected"]["stall"].as_u64().unwrap(),
        2001,
        "{s:#}"
    );
    assert_eq!(s["alarms"], 0, "{s:#}");
    assert_eq!(s["controller_late_cycles"], 0, "{s:#}");
    assert_eq!(s["frames"]["late"], 0, "{s:#}");
    assert_eq!(
        s["round_trip_us"]["n"], 2000,
        "every cycle got its sensors: {s:#}"
    );
    // 5 % of the cycles wake 1.3 ms late (past the next deadline), as on this VM.
    let s = sim_run(d.path(), "late-1300", &["stall:us=1300,p=0.05"]);
    let stalls = s["faults_injected"]["stall"].as_u64().unwrap();
    assert!(stalls > 50, "{s:#}");
    assert_eq!(s["alarms"], 0, "{s:#}");
    let late = s["controller_late_cycles"].as_u64().unwrap();
    assert!(late > 0 && late <= 2 * stalls, "{s:#}");
    // A 20-frame burst of lost FIN_FB under 30 % stalled cycles: one alarm, within
    // 3 cycles that kept time of the first lost frame, and the safe state.
    let s = sim_run(
        d.path(),
        "burst-under-stalls",
        &["stall:us=1300,p=0.3", "drop:burst=20,id=0x181,dir=rx@1"],
    );
    assert_eq!(s["alarms"], 1, "{s:#}");
    let ev = record_events(&d.path().join("burst-under-stalls").join("run.mcap"));
    let t = |pred: &dyn Fn(&serde_json::Value) -> bool| {
        ev.iter()
            .filter(|e| pred(e))
            .map(|e| e["mono_ns"].as_u64().unwrap())
            .min()
            .unwrap()
    };
    let first_drop = t(&|e| e["kind"] == "drop" && e["action"] == "dropped");
    let alarm = t(&|e| e["kind"] == "sensor_timeout");
    let stalled = ev
        .iter()
        .filter(|e| e["action"] == "stalled")
        .map(|e| e["mono_ns"].as_u64().unwrap())
        .filter(|&x| x + 1_000_000 >= first_drop && x <= alarm)
        .count() as u64;
    let dt_ns = alarm.saturating_sub(first_drop);
    assert!(
        dt_ns <= (3 + 2 * stalled) * 1_000_000 + 500_000,
        "alarm {dt_ns} ns after the first lost frame, {stalled} stalled cycles between"
    );
    // Silence of the emulators under the same stalls: detected, one alarm, recovered.
    let s = sim_run(
        d.path(),
        "silent-under-stalls",
        &["stall:us=1300,p=0.3", "silent@1+0.3"],
    );
    assert_eq!(s["alarms"], 1, "{s:#}");
    let ev = record_events(&d.path().join("silent-under-stalls").join("run.mcap"));
    assert!(ev.iter().any(|e| e["kind"] == "sensor_recovered"), "{ev:?}");
}
