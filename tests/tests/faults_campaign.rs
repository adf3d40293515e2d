//! `bench faults`: the whole matrix on the simulated bus passes every case; a
//! short matrix on the UDP host bus passes, and the cases that need the
//! simulated bus's arbitration say so (skipped) instead of failing.

mod common;
use common::*;

fn report(dir: &std::path::Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("faults.json")).expect("faults.json");
    serde_json::from_str(&t).unwrap()
}

#[test]
fn campaign_on_the_simulated_bus_passes_every_case() {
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

#[test]
#[ignore = "wall-clock UDP campaign: on a shared 2-core host, stalls of several ms raise extra alarms \
            (27 for one burst seen under load); run with `cargo test -- --ignored` on a quiet host"]
fn short_campaign_on_the_udp_bus() {
    let d = tempfile::tempdir().unwrap();
    let (g, p) = unique_udp(91);
    let bus = format!("udp:{g}:{p}");
    for only in ["drop-burst", "babble"] {
        let out = d.path().join(only);
        let o = bench(&[
            "faults",
            "fin-servo",
            "--bus",
            &bus,
            "--only",
            only,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let r = report(&out);
        let c = &r["cases"][0];
        match only {
            "babble" => {
                assert_eq!(c["status"], "skipped", "{c:#}");
                assert!(c["message"].as_str().unwrap().contains("simulated bus"));
            }
            _ => {
                assert_eq!(c["status"], "pass", "{c:#}\n{}", text(&o));
                assert_eq!(c["detected"], true);
                assert!(c["detected_after_cycles"].as_u64().unwrap() <= 3);
            }
        }
    }
}
