//! python `canopen` (PyPI) as the CANopen master of our emulated CiA 402
//! drive over the UDP host bus (python-can `udp_multicast`).

mod common;

/// `bench canopen sdo read NODE INDEX SUB --bus BUS` prints `needle` (`why` names the check).
fn sdo_read_shows(bus: &str, node: &str, index: &str, sub: &str, needle: &str, why: &str) {
    let rd = common::bench(&["canopen", "sdo", "read", node, index, sub, "--bus", bus]);
    assert!(
        String::from_utf8_lossy(&rd.stdout).contains(needle),
        "{why}{}",
        common::text(&rd)
    );
}

use drivers::transport::udp::{UdpBus, UdpConfig};
use plant_emulators::canopen::{drive_node, host::host, DriveParams};
use plant_emulators::robot::motor::MotorParams;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

fn params() -> DriveParams {
    DriveParams {
        motor: MotorParams {
            tau_s: 0.02,
            rate_max_radps: 50.0,
            accel_max_radps2: 2000.0,
            counts_per_rev: 4096.0,
        },
        step_s: 0.001,
        position_gain_per_s: 60.0,
    }
}

#[test]
fn python_canopen_masters_the_emulated_drive_over_udp() {
    if !common::require_python(&["canopen", "can"]) {
        return;
    }
    let node_id = 5u32;
    let (bus, stop, server) = serve(80, node_id);
    let (group, port) = bus
        .strip_prefix("udp:")
        .and_then(|r| r.rsplit_once(':'))
        .map(|(g, p)| (g.to_string(), p.to_string()))
        .expect("udp:GROUP:PORT");
    let eds = common::root().join("eds/hilbench-drive.eds");
    let script = common::root().join("tests/python/canopen_master.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&eds)
        .arg(&group)
        .arg(&port)
        .arg(node_id.to_string())
        .output()
        .expect("python3 runs");
    stop.store(true, Ordering::Relaxed);
    let stats = server.join().expect("host thread");
    let text = common::text(&out);
    assert!(out.status.success(), "{text}");
    let line = String::from_utf8_lossy(&out.stdout);
    let r: serde_json::Value = serde_json::from_str(line.trim()).expect("JSON from the master");
    eprintln!("python canopen master: {r}\ndevice: {stats:?}");

    assert_eq!(r["eds_tpdo1_cob"], 0x185);
    assert_eq!(r["after_reset"], "PRE-OPERATIONAL");
    // 0x1000 little-endian: 0x00020192.
    assert_eq!(r["device_type"], "92010200");
    assert_eq!(r["identity"][1], 0x402);
    assert_eq!(r["device_name"], "hilbench drive");
    assert_eq!(r["abort_write_ro"], 0x0601_0002);
    assert_eq!(r["abort_too_long"], 0x0604_0042);
    assert_eq!(
        r["tpdo1_map"],
        serde_json::json!([2, 0x6041_0010u32, 0x606C_0020u32])
    );
    assert_eq!(r["tpdo1_lengths"], serde_json::json!([6]));
    assert_eq!(r["op_mode"], "CYCLIC SYNCHRONOUS VELOCITY");
    assert_eq!(r["state"], "OPERATION ENABLED");
    assert_eq!(r["final_state"], "SWITCH ON DISABLED");
    // The CSV target (5 rad/s) is followed: first-order motor, τ = 20 ms, 0.6 s later.
    let target = r["target"].as_f64().unwrap_or(0.0);
    for key in ["velocity_tpdo", "velocity_sdo"] {
        let v = r[key].as_f64().unwrap_or(f64::NAN);
        assert!(
            (v - target).abs() <= 0.01 * target,
            "{key} = {v}, target {target}"
        );
    }
    assert!(stats.syncs > 50 && stats.tpdos > 50, "{stats:?}");
}

/// Host one emulated drive on a UDP bus of its own until the returned flag is set.
fn serve(
    salt: u16,
    node_id: u32,
) -> (
    String,
    Arc<AtomicBool>,
    std::thread::JoinHandle<plant_emulators::canopen::DeviceStats>,
) {
    let (group, port) = common::unique_udp(salt);
    let ip: std::net::IpAddr = group.parse().expect("group address");
    let mut bus = UdpBus::open(
        UdpConfig::default_ipv4()
            .on_host_only()
            .with_group_port(ip, port),
    )
    .expect("UDP bus opens");
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let h = std::thread::spawn(move || {
        let mut drive = drive_node("drive", node_id, params()).expect("drive builds");
        host(&mut bus, &mut [&mut drive], &stop2, u64::MAX).expect("hosting runs");
        drive.stats()
    });
    (format!("udp:{group}:{port}"), stop, h)
}

#[test]
fn bench_canopen_cli_scans_reads_writes_and_commands_nmt() {
    let (bus, stop, h) = serve(81, 7);
    std::thread::sleep(std::time::Duration::from_millis(150));
    let scan = common::bench(&["canopen", "scan", "--bus", &bus]);
    let t = common::text(&scan);
    assert!(scan.status.success(), "{t}");
    let line = String::from_utf8_lossy(&scan.stdout)
        .lines()
        .find(|l| l.starts_with("7 "))
        .map(str::to_string)
        .unwrap_or_default();
    assert!(
        line.contains("0x00020192")
            && line.contains("0x00000402")
            && line.contains("pre-operational"),
        "{t}"
    );

    sdo_read_shows(&bus, "7", "0x6065", "0", "= 0x00001000 (4096)", "");
    let wr = common::bench(&[
        "canopen", "sdo", "write", "7", "0x6065", "0", "1234", "--bus", &bus,
    ]);
    assert!(wr.status.success(), "{}", common::text(&wr));
    sdo_read_shows(&bus, "7", "0x6065", "0", "(1234)", "");
    // Segmented upload of the device name.
    sdo_read_shows(&bus, "7", "0x1008", "0", "\"hilbench drive\"", "");

    // Aborts are named as CiA 301 names them; bad input is refused clearly.
    let bad = common::bench(&["canopen", "sdo", "read", "7", "0x1234", "0", "--bus", &bus]);
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(
        bad.status.code() == Some(2)
            && e.contains("0x06020000")
            && e.contains("Object does not exist in the object dictionary"),
        "{e}"
    );
    let bad = common::bench(&[
        "canopen", "sdo", "read", "128", "0x1000", "0", "--bus", &bus,
    ]);
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("out of range 1..=127"),
        "{}",
        common::text(&bad)
    );
    let bad = common::bench(&[
        "canopen",
        "sdo",
        "read",
        "9",
        "0x1000",
        "0",
        "--bus",
        &bus,
        "--timeout-ms",
        "100",
    ]);
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("node 9: no answer"),
        "{}",
        common::text(&bad)
    );
    let bad = common::bench(&["canopen", "nmt", "reset", "9", "--bus", &bus]);
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("no boot-up from node(s) [9]"),
        "{}",
        common::text(&bad)
    );

    let st = common::bench(&["canopen", "nmt", "start", "7", "--bus", &bus]);
    assert!(st.status.success(), "{}", common::text(&st));
    std::thread::sleep(std::time::Duration::from_millis(250));
    let scan = common::bench(&["canopen", "scan", "--bus", &bus]);
    assert!(
        String::from_utf8_lossy(&scan.stdout).contains(" operational"),
        "{}",
        common::text(&scan)
    );
    let rs = common::bench(&["canopen", "nmt", "reset", "7", "--bus", &bus]);
    assert!(
        String::from_utf8_lossy(&rs.stdout).contains("boot-up received"),
        "{}",
        common::text(&rs)
    );
    sdo_read_shows(
        &bus,
        "7",
        "0x6065",
        "0",
        "(4096)",
        "reset node restores defaults: ",
    );

    stop.store(true, Ordering::Relaxed);
    let stats = h.join().expect("host thread");
    assert!(stats.boots >= 2, "{stats:?}");
}

/// python `canopen`'s LocalNode as an outside device: our master finds it
/// (scan, identity from our EDS), reads and writes it over SDO and starts it.
#[test]
fn bench_master_finds_and_drives_a_python_canopen_local_node() {
    if !common::require_python(&["canopen", "can"]) {
        return;
    }
    use std::io::{BufRead, BufReader};
    let (group, port) = common::unique_udp(82);
    let bus = format!("udp:{group}:{port}");
    let eds = common::root().join("eds/hilbench-drive.eds");
    let mut child = Command::new("python3")
        .arg(common::root().join("tests/python/canopen_local_node.py"))
        .arg(&eds)
        .arg(&group)
        .arg(port.to_string())
        .arg("9")
        .arg("4")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    assert_eq!(lines.next().and_then(|l| l.ok()).as_deref(), Some("ready"));

    let scan = common::bench(&["canopen", "scan", "--bus", &bus]);
    let line = String::from_utf8_lossy(&scan.stdout)
        .lines()
        .find(|l| l.starts_with("9 "))
        .map(str::to_string)
        .unwrap_or_default();
    assert!(
        line.contains("0x00020192")
            && line.contains("0x00000402")
            && line.contains("pre-operational"),
        "{}",
        common::text(&scan)
    );
    let wr = common::bench(&[
        "canopen", "sdo", "write", "9", "0x6065", "0", "777", "--bus", &bus,
    ]);
    assert!(wr.status.success(), "{}", common::text(&wr));
    sdo_read_shows(&bus, "9", "0x6065", "0", "(777)", "");
    sdo_read_shows(&bus, "9", "0x1008", "0", "\"hilbench drive\"", "");
    let st = common::bench(&["canopen", "nmt", "start", "9", "--bus", &bus]);
    assert!(st.status.success(), "{}", common::text(&st));

    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().expect("python exits");
    assert!(status.success(), "{rest:?}");
    let r: serde_json::Value =
        serde_json::from_str(rest.last().map(String::as_str).unwrap_or("")).expect("JSON");
    assert_eq!(r["state"], "OPERATIONAL", "{r}");
    assert_eq!(
        r["written"][0],
        serde_json::json!([0x6065, 0, "09030000"]),
        "{r}"
    );
}

fn run_sim(dir: &std::path::Path, scenario: &str) -> serde_json::Value {
    let out = dir.join(scenario);
    let o = common::bench(&[
        "run",
        scenario,
        "--bus",
        "sim",
        "--sim-time",
        "--quiet",
        "--out",
        out.to_str().unwrap_or_default(),
    ]);
    assert!(o.status.success(), "{}", common::text(&o));
    common::summary(&out)
}

/// (CAN ID, "tx"/"rx") of every frame on the record's `/can/*/frames` channels.
fn recorded_ids(mcap_path: &std::path::Path) -> Vec<(u64, String)> {
    let bytes = std::fs::read(mcap_path).expect("run.mcap");
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("mcap message");
        let t = &m.channel.topic;
        if t.starts_with("/can/") && t.ends_with("/frames") {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("frame json");
            out.push((
                v["id"].as_u64().unwrap_or(u64::MAX),
                v["dir"].as_str().unwrap_or("").to_string(),
            ));
        }
    }
    out
}

fn metric(s: &serde_json::Value, name: &str) -> f64 {
    s["metrics"][name]["value"].as_f64().unwrap_or(f64::NAN)
}

/// robot-canopen (CiA 402 drives) gives the tracking metrics of
/// robot-state-feedback (private DBC): cost within 2 %, residue within 5 %,
/// final tracking error within 1 mm, every bound of the scenario met.
#[test]
fn robot_canopen_tracks_as_the_private_protocol_does() {
    let d = tempfile::tempdir().expect("tempdir");
    let dbc = run_sim(d.path(), "robot-state-feedback");
    let co = run_sim(d.path(), "robot-canopen");
    assert_eq!(co["pass"], true, "{}", co["metrics"]);
    for (name, rel, abs) in [
        ("cost_near_optimal", 0.02, 0.0),
        ("residue_near_optimal", 0.05, 0.0),
        ("final_tracking_error", 0.0, 1e-3),
    ] {
        let (a, b) = (metric(&dbc, name), metric(&co, name));
        eprintln!("{name}: private DBC {a:.6e}, CiA 402 {b:.6e}");
        assert!((a - b).abs() <= rel * a.abs() + abs, "{name}: {a} vs {b}");
    }
    // Quick stop at the end of the run (the drivers' lifecycle stop): the
    // emulated drives themselves ended in switch on disabled (0x40), at rest.
    assert_eq!(co["stop_errors"], serde_json::json!([]), "{co}");
    for m in ["drive", "steer"] {
        let e = &co["emulator"];
        assert_eq!(e[format!("cia402_{m}_state_bits")], 0x40, "{e}");
        assert!(
            e[format!("cia402_{m}_rate_abs_mradps")]
                .as_u64()
                .unwrap_or(99)
                <= 1,
            "{e}"
        );
    }
    // The start-up and stop traffic (NMT, SDO) is in the record like the cycle's:
    // SDO is used only there (the cycle runs on PDOs).
    let ids = recorded_ids(&d.path().join("robot-canopen").join("run.mcap"));
    let count = |lo: u64, hi: u64, dir: &str| {
        ids.iter()
            .filter(|(id, d)| (lo..=hi).contains(id) && d == dir)
            .count()
    };
    assert!(count(0x000, 0x000, "tx") >= 1, "no NMT command recorded");
    assert!(count(0x601, 0x67F, "tx") >= 10, "SDO requests not recorded");
    assert!(
        count(0x581, 0x5FF, "rx") >= 10,
        "SDO responses not recorded"
    );
    assert!(
        count(0x701, 0x77F, "rx") >= 2,
        "boot-up/heartbeats not recorded"
    );
    // The planned load counts the PDOs and heartbeats instead of the DBC motor frames.
    let bl = common::bench(&["busload", "robot-canopen"]);
    let t = String::from_utf8_lossy(&bl.stdout).to_string();
    assert!(
        t.contains("CANopen TPDO2") && !t.contains("ROBOT_DRIVE_FB"),
        "{t}"
    );
}

/// `bench run robot-canopen --side emulators --bus udp` serves the robot's
/// devices alone; python `canopen` is the whole master (NMT reset and start,
/// SDO of 0x1000 / 0x1018, PDOs read over SDO, SYNC and RPDOs every 5 ms,
/// `BaseNode402` to operation enabled, a CSV target on the drive wheel). The
/// emulator side needs no bench controller: nothing trips while the outside
/// master drives it, and the record's end state is the one it left.
#[test]
fn python_canopen_masters_bench_side_emulators_over_udp() {
    if !common::require_python(&["canopen", "can"]) {
        return;
    }
    let (group, port) = common::unique_udp(84);
    let bus = format!("udp:{group}:{port}");
    let d = tempfile::tempdir().expect("tempdir");
    let out_dir = d.path().join("emu");
    let child = Command::new(common::bench_bin())
        .args([
            "run",
            "robot-canopen",
            "--side",
            "emulators",
            "--bus",
            &bus,
            "--duration",
            "7",
            "--quiet",
            "--out",
            out_dir.to_str().unwrap_or_default(),
        ])
        .current_dir(common::root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("bench runs");
    let eds = common::root().join("eds/hilbench-drive.eds");
    let py = Command::new("python3")
        .arg(common::root().join("tests/python/canopen_outside_master.py"))
        .arg(&eds)
        .arg(&group)
        .arg(port.to_string())
        .output()
        .expect("python3 runs");
    let bench_out = child.wait_with_output().expect("bench exits");
    let text = common::text(&py);
    assert!(
        py.status.success(),
        "{text}\nbench: {}",
        common::text(&bench_out)
    );
    assert!(bench_out.status.success(), "{}", common::text(&bench_out));
    let line = String::from_utf8_lossy(&py.stdout);
    let r: serde_json::Value = serde_json::from_str(line.trim()).expect("JSON from the master");
    eprintln!("python canopen as outside master: {r}");
    for n in ["1", "2"] {
        assert_eq!(r["after_reset"][n], "PRE-OPERATIONAL", "{r}");
        assert_eq!(r["nmt"][n], "OPERATIONAL", "{r}");
        assert_eq!(r[format!("device_type_{n}")], "92010200", "{r}");
        assert_eq!(r[format!("identity_{n}")][1], 0x402, "{r}");
        assert_eq!(r[format!("op_mode_{n}")], "CYCLIC SYNCHRONOUS VELOCITY");
        assert_eq!(r[format!("state_{n}")], "OPERATION ENABLED");
        assert_eq!(r["state_after"][n], "OPERATION ENABLED", "{r}");
        assert_eq!(r["final_state"][n], "SWITCH ON DISABLED", "{r}");
    }
    // 3 rad/s on the drive wheel (τ = 10 ms), 0.8 s later: within 1 %.
    let target = r["target"].as_f64().unwrap_or(0.0);
    for key in ["velocity_tpdo", "velocity_sdo"] {
        let v = r[key].as_f64().unwrap_or(f64::NAN);
        assert!(
            (v - target).abs() <= 0.01 * target,
            "{key} = {v}, target {target}"
        );
    }
    assert_eq!(r["steer_velocity_sdo"], 0, "{r}");
    let s = common::summary(&out_dir);
    assert_eq!(s["side"], "emulators");
    assert_eq!(s["emulator"]["watchdog_trips"], 0, "{}", s["emulator"]);
    // The drives ended where the outside master left them (switch on disabled).
    assert_eq!(
        s["emulator"]["cia402_drive_state_bits"], 0x40,
        "{}",
        s["emulator"]
    );
    assert_eq!(
        s["emulator"]["cia402_steer_state_bits"], 0x40,
        "{}",
        s["emulator"]
    );
}

/// fin-servo-canopen (the fin servo as a CiA 402 drive in cyclic synchronous
/// position) gives the fin tracking of fin-servo (private DBC, same servo
/// model): rise time within 1 ms (one cycle: a CSP target is applied on the
/// next SYNC), overshoot within 1 percentage point, chirp tracking RMS within
/// 10 % (the same one-cycle delay on a 10 Hz chirp); every bound met; the
/// planned bus load (SYNC, 2 RPDOs, 2 TPDOs, heartbeat) under the 80 % limit;
/// the drive quick-stopped at the end, at rest.
#[test]
fn fin_servo_canopen_tracks_as_the_private_protocol_does() {
    let d = tempfile::tempdir().expect("tempdir");
    let dbc = run_sim(d.path(), "fin-servo");
    let co = run_sim(d.path(), "fin-servo-canopen");
    assert_eq!(co["pass"], true, "{}", co["metrics"]);
    for (name, rel, abs) in [
        ("rise_time_s", 0.0, 1e-3),
        ("overshoot_pct", 0.0, 1.0),
        ("tracking_rms_rad", 0.10, 0.0),
    ] {
        let (a, b) = (metric(&dbc, name), metric(&co, name));
        eprintln!("{name}: private DBC {a:.6e}, CiA 402 {b:.6e}");
        assert!((a - b).abs() <= rel * a.abs() + abs, "{name}: {a} vs {b}");
    }
    let planned = co["bus_load_pct"]["worst_case_planned"]
        .as_f64()
        .unwrap_or(f64::NAN);
    eprintln!("fin-servo-canopen planned bus load {planned:.1} %");
    assert!(planned > 40.0 && planned < 80.0, "{planned}");
    let bl = common::bench(&["busload", "fin-servo-canopen"]);
    let t = String::from_utf8_lossy(&bl.stdout).to_string();
    for m in ["SYNC", "CANopen RPDO2", "CANopen TPDO2"] {
        assert!(t.contains(m), "{t}");
    }
    assert!(!t.contains("FIN_CMD"), "{t}");
    let e = &co["emulator"];
    assert_eq!(
        e["cia402_boots"], 2,
        "power-on and reset communication: {e}"
    );
    assert_eq!(e["cia402_fin_state_bits"], 0x40, "{e}");
    assert_eq!(e["cia402_fin_rate_abs_mradps"], 0, "{e}");
    assert_eq!(co["stop_errors"], serde_json::json!([]), "{co}");
}

/// Bad input in a scenario, end to end: a node ID out of 1..=127, and CiA 402
/// drives that never boot (declared external, nobody on the bus): `bench run`
/// fails with an error naming the device and the node, without a panic.
#[test]
fn bad_canopen_scenarios_fail_clearly() {
    let d = tempfile::tempdir().expect("tempdir");
    let base = std::fs::read_to_string(common::root().join("scenarios/robot-canopen.toml"))
        .expect("robot-canopen.toml");
    let run = |name: &str, text: String| {
        let path = d.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).expect("write scenario");
        let out = d.path().join(name);
        common::bench(&[
            "run",
            path.to_str().unwrap_or_default(),
            "--sim-time",
            "--quiet",
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap_or_default(),
        ])
    };
    let bad_id = run(
        "bad-id",
        base.replacen("node_id = 1\n", "node_id = 128\n", 1),
    );
    let t = common::text(&bad_id);
    assert!(
        !bad_id.status.success() && bad_id.status.code() != Some(101),
        "{t}"
    );
    assert!(
        t.contains("device 'drive'") && t.contains("CANopen node ID 128 is out of range 1..=127"),
        "{t}"
    );

    let silent = base
        .replace(
            "source = \"emulated\"\nprofile",
            "source = \"external\"\nprofile",
        )
        .replace(
            "heartbeat_timeout_ms = 300\n",
            "heartbeat_timeout_ms = 300\nboot_timeout_ms = 300\n",
        );
    let never = run("never-boots", silent);
    let t = common::text(&never);
    assert!(
        !never.status.success() && never.status.code() != Some(101),
        "{t}"
    );
    assert!(
        t.contains("device 'drive': no boot-up from node(s) [1] within 300 ms"),
        "{t}"
    );
}
