//! One test per row of `docs/bad-input.md`: every bad input tried, the error it
//! gets. Each checks that the message names the file and line (or the frame ID
//! and field), that the exit status is non-zero (2 for a refused input), that
//! nothing already recorded is lost and that nothing half-written is left
//! looking complete. Rows that fail today are `#[ignore = "reason"]` and are
//! listed as open in `docs/bad-input.md`.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// `bench ARGS` is refused: exit 2, every needle in stderr, no panic.
fn refused(args: &[&str], needles: &[&str]) -> Output {
    let o = bench(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{}", text(&o));
    }
    assert!(!err.contains("panicked"), "{}", text(&o));
    o
}

fn dbc_text() -> String {
    std::fs::read_to_string(root().join("protocol/hilbench.dbc")).unwrap()
}
fn scenario_text() -> String {
    std::fs::read_to_string(root().join("scenarios/fin-servo.toml")).unwrap()
}
/// Write `text` to DIR/NAME and return the path as a string.
fn write(dir: &Path, name: &str, text: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}
/// The 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle in text")
        + 1
}
/// A DBC with `from` replaced by `to` (which must occur), checked by `bench check-dbc`.
fn dbc_refused(from: &str, to: &str, needles: &[&str]) {
    let d = tempfile::tempdir().unwrap();
    let text = dbc_text();
    assert!(text.contains(from), "the repo's DBC no longer has {from:?}");
    let line = line_of(&text, from);
    let p = write(d.path(), "bad.dbc", text.replacen(from, to, 1).as_bytes());
    let at = format!("bad.dbc:{line}");
    let mut all = vec![at.as_str()];
    all.extend_from_slice(needles);
    refused(&["check-dbc", &p], &all);
}
/// A scenario with `from` replaced by `to`, run on the simulated bus.
fn scenario_refused(from: &str, to: &str, needles: &[&str]) {
    let d = tempfile::tempdir().unwrap();
    let text = scenario_text();
    assert!(text.contains(from), "fin-servo.toml no longer has {from:?}");
    let p = write(d.path(), "bad.toml", text.replacen(from, to, 1).as_bytes());
    let out = d.path().join("out");
    let mut all = vec!["bad.toml"];
    all.extend_from_slice(needles);
    refused(
        &["run", &p, "--sim-time", "--out", out.to_str().unwrap()],
        &all,
    );
    assert!(
        !out.join("run.mcap").exists(),
        "a refused scenario left a record"
    );
}

// ---- DBC ---------------------------------------------------------------------------------------

#[test]
fn dbc_syntax_error_names_file_and_line() {
    dbc_refused(
        "BO_ 385 FIN_FB: 8 FinServo",
        "BO_ 385 FIN_FB 8 FinServo",
        &["syntax error"],
    );
}

#[test]
fn dbc_unterminated_string_names_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let text = dbc_text();
    let from = "\"rad/s\" Controller";
    let line = line_of(&text, from);
    let p = write(
        d.path(),
        "bad.dbc",
        text.replacen(from, "\"rad/s Controller", 1).as_bytes(),
    );
    // The string runs on to the next quote: the error is on this line or the next.
    let o = refused(&["check-dbc", &p], &["bad.dbc:", "syntax error"]);
    let err = stderr(&o);
    assert!(
        err.contains(&format!("bad.dbc:{line}:"))
            || err.contains(&format!("bad.dbc:{}:", line + 1)),
        "{err}"
    );
}

#[test]
fn dbc_signal_past_the_end_names_signal_and_message() {
    dbc_refused(
        "FinAngle_rad : 16|16@1-",
        "FinAngle_rad : 60|16@1-",
        &["FinAngle_rad", "FIN_FB", "0x181", "past the message"],
    );
}

#[test]
fn dbc_overlapping_signals_are_refused() {
    dbc_refused(
        "FinAngle_rad : 16|16@1-",
        "FinAngle_rad : 8|16@1-",
        &["FIN_FB", "overlap"],
    );
}

#[test]
fn dbc_duplicate_id_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let text = dbc_text();
    let p = write(
        d.path(),
        "bad.dbc",
        text.replacen("BO_ 386 ACCEL: 8 Accel", "BO_ 385 ACCEL: 8 Accel", 1)
            .as_bytes(),
    );
    refused(
        &["check-dbc", &p],
        &["bad.dbc:", "ACCEL", "reuses ID 0x181", "FIN_FB"],
    );
}

#[test]
#[ignore = "open: a duplicate message ID is reported at the line of the first message (FIN_FB), not of the one that reuses it (ACCEL) (docs/bad-input.md); owner: drivers/protocol/dbc.rs"]
fn dbc_duplicate_id_names_the_reusing_line() {
    dbc_refused(
        "BO_ 386 ACCEL: 8 Accel",
        "BO_ 385 ACCEL: 8 Accel",
        &["ACCEL", "reuses ID 0x181"],
    );
}

#[test]
fn dbc_impossible_length_is_refused() {
    dbc_refused(
        "BO_ 385 FIN_FB: 8 FinServo",
        "BO_ 385 FIN_FB: 9 FinServo",
        &["FIN_FB", "length 9"],
    );
}

#[test]
fn dbc_zero_factor_is_refused() {
    dbc_refused(
        "FinAngle_rad : 16|16@1- (2E-005,0)",
        "FinAngle_rad : 16|16@1- (0,0)",
        &["FinAngle_rad", "factor 0"],
    );
}

#[test]
fn dbc_misplaced_e2e_crc_is_refused() {
    dbc_refused(
        "FIN_FB_CRC : 0|8@1+",
        "FIN_FB_CRC : 0|4@1+",
        &["FIN_FB_CRC", "CRC"],
    );
}

#[test]
fn dbc_not_utf8_names_the_file() {
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "binary.dbc", b"\xff\xfe\x00 garbage");
    refused(&["check-dbc", &p], &["binary.dbc", "UTF-8"]);
}

#[test]
fn dbc_missing_file_names_the_file() {
    refused(
        &["check-dbc", "/nonexistent/missing.dbc"],
        &["/nonexistent/missing.dbc"],
    );
}

// ---- scenarios ---------------------------------------------------------------------------------

#[test]
fn unknown_scenario_names_it_and_the_known_ones() {
    refused(
        &["run", "no-such-scenario", "--sim-time"],
        &["no-such-scenario", "fin-servo"],
    );
}

#[test]
fn bad_toml_names_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "broken.toml", b"name = \"x\"\nduration_s = = 2\n");
    refused(&["run", &p, "--sim-time"], &["broken.toml", "line 2"]);
}

#[test]
fn unknown_field_names_it() {
    scenario_refused(
        "zeta = 0.7",
        "zeta = 0.7\nzetta = 0.7",
        &["unknown field", "zetta"],
    );
}

#[test]
fn unknown_enum_value_names_file_and_line() {
    let line = line_of(&scenario_text(), "source = \"emulated\"");
    let at = format!("line {line}");
    scenario_refused(
        "source = \"emulated\"",
        "source = \"emulatd\"",
        &[&at, "emulatd"],
    );
}

#[test]
fn wrong_type_names_the_field() {
    scenario_refused(
        "omega_rad_s = 150.0",
        "omega_rad_s = \"fast\"",
        &["omega_rad_s"],
    );
}

#[test]
fn out_of_range_parameter_names_the_field() {
    scenario_refused("zeta = 0.7", "zeta = -3.0", &["zeta", "-3"]);
    scenario_refused("cycle_hz = 1000.0", "cycle_hz = 0.0", &["cycle_hz"]);
    scenario_refused(
        "sensor_deadline_us = 600",
        "sensor_deadline_us = 5000",
        &["sensor_deadline_us"],
    );
}

#[test]
fn unknown_device_kind_names_the_field() {
    scenario_refused(
        "kind = \"accelerometer\"",
        "kind = \"gyro\"",
        &["devices[1].kind", "gyro"],
    );
}

#[test]
fn overloaded_classic_bus_is_refused() {
    scenario_refused(
        "bitrate_bps = 1_000_000",
        "bitrate_bps = 500_000",
        &["bus load", "fd = true"],
    );
}

// ---- command line ------------------------------------------------------------------------------

#[test]
fn unknown_bus_names_it() {
    refused(
        &["run", "fin-servo", "--bus", "not a bus!"],
        &["not a bus!", "udp"],
    );
}

#[test]
fn udp_group_not_multicast_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    refused(
        &[
            "run",
            "fin-servo",
            "--bus",
            "udp:10.1.2.3:44999",
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &["udp:10.1.2.3:44999", "not a multicast address"],
    );
}

#[test]
fn udp_port_out_of_range_is_refused() {
    refused(
        &["run", "fin-servo", "--bus", "udp:239.74.163.2:99999"],
        &["99999"],
    );
}

#[test]
fn kernel_bus_without_kernel_can_names_the_alternatives() {
    let has_can = Command::new("python3")
        .args([
            "-c",
            "import socket; socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)",
        ])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    if has_can {
        refused(
            &[
                "run",
                "fin-servo",
                "--bus",
                "nosuchcan0",
                "--duration",
                "1",
                "--out",
                out.to_str().unwrap(),
            ],
            &["nosuchcan0"],
        );
    } else {
        refused(
            &[
                "run",
                "fin-servo",
                "--bus",
                "vcan0",
                "--duration",
                "1",
                "--out",
                out.to_str().unwrap(),
            ],
            &["vcan0", "no CAN support", "--bus sim", "--bus udp"],
        );
    }
}

#[test]
fn bad_duration_is_refused() {
    for d in ["-1", "0", "abc", "nan", "inf"] {
        let arg = format!("--duration={d}");
        refused(&["run", "fin-servo", "--sim-time", &arg], &["--duration"]);
    }
}

#[test]
fn absurd_duration_is_refused() {
    for dur in ["1e7", "1e30"] {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        let arg = format!("--duration={dur}");
        let mut child = Command::new(bench_bin())
            .args(["run", "fin-servo", "--sim-time", "--quiet", &arg, "--out"])
            .arg(&out)
            .current_dir(root())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break Some(s);
            }
            if t0.elapsed() > Duration::from_secs(15) {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        let status =
            status.unwrap_or_else(|| panic!("bench run {arg} was still running after 15 s"));
        let mut err = String::new();
        use std::io::Read;
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert_eq!(status.code(), Some(2), "{arg}: {status:?}\n{err}");
        assert!(
            err.contains("--duration") && !err.contains("panicked"),
            "{arg}: {err}"
        );
    }
}

// ---- outputs -----------------------------------------------------------------------------------

#[test]
fn unwritable_output_dir_is_refused_at_start() {
    let d = tempfile::tempdir().unwrap();
    let file = d.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    // Under a regular file: no directory can be created there, even as root.
    let out = file.join("out");
    refused(
        &[
            "run",
            "fin-servo",
            "--sim-time",
            "--duration",
            "0.1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[out.to_str().unwrap(), "output directory"],
    );
    let out2 = file.clone();
    refused(
        &[
            "run",
            "fin-servo",
            "--sim-time",
            "--duration",
            "0.1",
            "--out",
            out2.to_str().unwrap(),
        ],
        &[out2.to_str().unwrap(), "output directory"],
    );
    assert_eq!(
        std::fs::read(&file).unwrap(),
        b"x",
        "the file in the way was changed"
    );
}

#[test]
fn refused_run_keeps_the_previous_record() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let o = bench(&[
        "run",
        "fin-servo",
        "--sim-time",
        "--quiet",
        "--duration",
        "0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.code().unwrap_or(9) <= 1, "{}", text(&o));
    let before_mcap = std::fs::read(out.join("run.mcap")).unwrap();
    let before_summary = std::fs::read(out.join("summary.json")).unwrap();
    let bad = write(d.path(), "bad.toml", b"name = = 1\n");
    refused(
        &["run", &bad, "--sim-time", "--out", out.to_str().unwrap()],
        &["bad.toml"],
    );
    refused(
        &[
            "run",
            "fin-servo",
            "--bus",
            "udp:10.1.2.3:44999",
            "--out",
            out.to_str().unwrap(),
        ],
        &["multicast"],
    );
    refused(
        &[
            "run",
            "fin-servo",
            "--duration=-1",
            "--out",
            out.to_str().unwrap(),
        ],
        &["--duration"],
    );
    assert_eq!(
        std::fs::read(out.join("run.mcap")).unwrap(),
        before_mcap,
        "run.mcap changed"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        before_summary,
        "summary.json changed"
    );
}

/// A complete record and the same file cut at 2/3 of its length (a killed run).
fn full_and_truncated(dir: &Path) -> (PathBuf, PathBuf) {
    let out = dir.join("run");
    let o = bench(&[
        "run",
        "fin-servo",
        "--sim-time",
        "--quiet",
        "--duration",
        "0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.code().unwrap_or(9) <= 1, "{}", text(&o));
    let full = out.join("run.mcap");
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    (full, cut)
}

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p).unwrap().lines().count()
}

#[test]
fn export_of_a_truncated_record_reads_what_is_there() {
    let d = tempfile::tempdir().unwrap();
    let (full, cut) = full_and_truncated(d.path());
    let all = d.path().join("all.log");
    let part = d.path().join("part.log");
    let o = bench(&[
        "export",
        "--candump",
        full.to_str().unwrap(),
        "-o",
        all.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = bench(&[
        "export",
        "--candump",
        cut.to_str().unwrap(),
        "-o",
        part.to_str().unwrap(),
    ]);
    assert!(!stderr(&o).contains("panicked"), "{}", text(&o));
    let (n_all, n_part) = (lines(&all), lines(&part));
    assert!(n_part > 0 && n_part < n_all, "{n_part} of {n_all} frames");
    // What is there is exactly the start of the full record.
    let a = std::fs::read_to_string(&all).unwrap();
    let p = std::fs::read_to_string(&part).unwrap();
    assert!(
        a.starts_with(&p),
        "the truncated export is not a prefix of the full one"
    );
}

#[test]
fn export_of_a_truncated_record_says_so() {
    let d = tempfile::tempdir().unwrap();
    let (_full, cut) = full_and_truncated(d.path());
    let part = d.path().join("part.log");
    let o = bench(&[
        "export",
        "--candump",
        cut.to_str().unwrap(),
        "-o",
        part.to_str().unwrap(),
    ]);
    let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o)).to_lowercase();
    assert!(
        all.contains("truncated") || all.contains("incomplete") || all.contains("recover"),
        "export of a cut record does not say so:\n{}",
        text(&o)
    );
}

#[test]
fn recover_of_a_truncated_record_makes_it_complete() {
    let d = tempfile::tempdir().unwrap();
    let (full, cut) = full_and_truncated(d.path());
    let fixed = d.path().join("fixed.mcap");
    let o = bench(&["recover", cut.to_str().unwrap(), fixed.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string() + &stderr(&o);
    assert!(
        out.contains("input_complete: false")
            || out.contains("truncated")
            || out.contains("incomplete"),
        "{out}"
    );
    // The recovered file is complete: footer and end magic.
    let b = std::fs::read(&fixed).unwrap();
    assert!(b.ends_with(mcap::MAGIC), "recovered file has no end magic");
    // It holds what the cut file held, nothing more, nothing less.
    let from_cut = bench::recorder::read_frames(&cut).unwrap();
    let from_fixed = bench::recorder::read_frames(&fixed).unwrap();
    let from_full = bench::recorder::read_frames(&full).unwrap();
    assert_eq!(from_cut, from_fixed);
    assert!(!from_fixed.is_empty() && from_fixed.len() < from_full.len());
    assert_eq!(&from_full[..from_fixed.len()], &from_fixed[..]);
}

#[test]
fn not_an_mcap_is_refused_and_leaves_no_output() {
    let d = tempfile::tempdir().unwrap();
    let junk = write(d.path(), "junk.mcap", b"hello, not a record\n");
    let fixed = d.path().join("fixed.mcap");
    refused(
        &["recover", &junk, fixed.to_str().unwrap()],
        &["junk.mcap", "MCAP"],
    );
    assert!(
        !fixed.exists(),
        "recover left an output file after refusing its input"
    );
    refused(&["export", "--candump", &junk], &["junk.mcap", "MCAP"]);
}

#[test]
fn refused_export_leaves_no_output_file() {
    let d = tempfile::tempdir().unwrap();
    let junk = write(d.path(), "junk.mcap", b"hello, not a record\n");
    let log = d.path().join("x.log");
    refused(
        &["export", "--candump", &junk, "-o", log.to_str().unwrap()],
        &["junk.mcap"],
    );
    assert!(
        !log.exists(),
        "export left {} after refusing its input",
        log.display()
    );
}

#[test]
fn missing_record_or_output_folder_is_named() {
    refused(
        &["export", "--candump", "/nonexistent/run.mcap"],
        &["/nonexistent/run.mcap"],
    );
    let d = tempfile::tempdir().unwrap();
    let (_full, cut) = full_and_truncated(d.path());
    refused(
        &[
            "recover",
            cut.to_str().unwrap(),
            "/nonexistent/dir/fixed.mcap",
        ],
        &["/nonexistent/dir/fixed.mcap"],
    );
}

// ---- candump import (library: no CLI command imports candump yet) ------------------------------

#[test]
fn bad_candump_lines_are_rejected() {
    let good = "(1704067200.002183) vcan0 181#0F10000000000000";
    assert!(bench::export::parse_line(good).is_some());
    for bad in [
        "",
        "garbage",
        "(1704067200.002183 vcan0 181#00", // no closing parenthesis
        "(1704067200.0021) vcan0 181#00",  // 4-digit fraction
        "(x.002183) vcan0 181#00",         // non-numeric time
        "(1704067200.002183) vcan0",       // no frame
        "(1704067200.002183) vcan0 181",   // no '#'
        "(1704067200.002183) vcan0 18#00", // 2-digit ID
        "(1704067200.002183) vcan0 800#00", // 11-bit ID out of range
        "(1704067200.002183) vcan0 181#0", // odd hex digits
        "(1704067200.002183) vcan0 181#GG", // not hex
        "(1704067200.002183) vcan0 181#000000000000000000", // 9 bytes classic
        "(99999999999999999999.000000) vcan0 181#00", // seconds overflow u64
        // µs overflow u64 (fuzz/regressions/candump/time-overflow-mul.txt): was a panic,
        // "attempt to multiply with overflow" at bench/src/export.rs:133, with overflow
        // checks on, and a wrapped time without them
        "(70400170067200.011298) vcan0 181#00",
        "(18446744073709.551616) vcan0 181#00",
    ] {
        assert!(bench::export::parse_line(bad).is_none(), "accepted {bad:?}");
    }
}

// ---- hostile traffic on the UDP host bus -------------------------------------------------------

/// Run fin-servo on a private UDP group for 3 s (both sides in this process)
/// and inject `datagrams` from outside, 50 ms apart, starting after 1 s.
fn udp_run_with(datagrams: Vec<Vec<u8>>, salt: u16) -> (Output, PathBuf, tempfile::TempDir) {
    use std::net::{Ipv4Addr, UdpSocket};
    let (group, port) = unique_udp(salt);
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let bus = format!("udp:{group}:{port}");
    let child = Command::new(bench_bin())
        .args([
            "run",
            "fin-servo",
            "--quiet",
            "--duration",
            "3",
            "--bus",
            &bus,
            "--out",
        ])
        .arg(&out)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let s = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).unwrap();
    s.set_multicast_ttl_v4(0).unwrap();
    let to = (group.parse::<Ipv4Addr>().unwrap(), port);
    for dg in &datagrams {
        s.send_to(dg, to).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    (o, out, d)
}

fn frame_datagram(frame: &drivers::CanFrame) -> Vec<u8> {
    use drivers::transport::udp::wire;
    let mut buf = [0u8; wire::MAX_ENCODED_LEN];
    let n = wire::encode(frame, 0.0, &mut buf);
    buf[..n].to_vec()
}

/// `(kind, code)` of every `/bench/events` message in the record.
fn ran(o: &Output) {
    // 0 or 1 (a metric bound may fail on a loaded host); never 2 (error) or a signal.
    assert!(matches!(o.status.code(), Some(0) | Some(1)), "{}", text(o));
    assert!(!stderr(o).contains("panicked"), "{}", text(o));
}

#[test]
fn malformed_udp_datagrams_are_counted_and_survived() {
    let mut bad: Vec<Vec<u8>> = vec![
        vec![],
        vec![0x00],
        vec![0xff; 10],
        b"garbage datagram".to_vec(),
        vec![0x8b, 0xa9, b't'], // a map whose first key is cut short
        vec![0u8; 5000],        // longer than the receive buffer
    ];
    // A valid datagram with its data field's length lying.
    let mut lie = frame_datagram(&drivers::CanFrame::new(0x181, &[0; 8]).unwrap());
    if let Some(i) = lie.windows(2).position(|w| w == [0xc4, 8]) {
        lie[i + 1] = 200;
    }
    bad.push(lie);
    let n = bad.len() as u64;
    let (o, out, _d) = udp_run_with(bad, 1);
    ran(&o);
    let s = summary(&out);
    assert!(
        s["frames"]["bad"].as_u64().unwrap() >= n,
        "frames.bad {} < {n}",
        s["frames"]["bad"]
    );
    assert_eq!(s["frames"]["dropped"], 0);
}

#[test]
#[ignore = "open: a malformed datagram is only counted in frames.bad; no event or message names the field the parser rejected (docs/bad-input.md); owner: runner/udp transport"]
fn malformed_udp_datagram_is_named() {
    let (o, out, _d) = udp_run_with(vec![b"garbage datagram".to_vec()], 2);
    ran(&o);
    let ev = events(&out.join("run.mcap"));
    assert!(
        ev.iter().any(|(k, _)| k == "e2e_error" || k == "info"),
        "no event for the malformed datagram: {ev:?}"
    );
}

/// A FIN_FB (0x181) payload whose CRC is wrong.
fn fin_fb_bad_crc() -> drivers::CanFrame {
    for b0 in 0u8..=255 {
        let f = drivers::CanFrame::new(0x181, &[b0, 0x10, 0, 0, 0, 0, 0, 0]).unwrap();
        if matches!(drivers::protocol::verify_frame(&f), Err(e) if e.to_string().to_lowercase().contains("crc"))
        {
            return f;
        }
    }
    unreachable!("every CRC value passes")
}

#[test]
fn wrong_length_frame_is_counted_per_driver_and_recorded_as_e2e_error() {
    let f = drivers::CanFrame::new(0x181, &[0; 4]).unwrap();
    let (o, out, _d) = udp_run_with(vec![frame_datagram(&f)], 3);
    ran(&o);
    let s = summary(&out);
    assert!(
        s["drivers"]["fin_servo"]["length_errors"].as_u64().unwrap() >= 1,
        "{}",
        s["drivers"]
    );
    assert!(stderr(&o).contains("0x181"), "{}", text(&o));
    assert!(events(&out.join("run.mcap")).contains(&("e2e_error".into(), 0x181)));
    // The bad frame itself is in the raw record.
    let frames = bench::recorder::read_frames(&out.join("run.mcap")).unwrap();
    assert!(frames
        .iter()
        .any(|r| r.frame.id() == 0x181 && r.frame.len() == 4));
}

#[test]
fn failed_crc_frame_is_counted_per_driver_and_recorded_as_e2e_error() {
    let (o, out, _d) = udp_run_with(vec![frame_datagram(&fin_fb_bad_crc())], 4);
    ran(&o);
    let s = summary(&out);
    assert!(
        s["drivers"]["fin_servo"]["crc_errors"].as_u64().unwrap() >= 1,
        "{}",
        s["drivers"]
    );
    assert!(stderr(&o).contains("0x181"), "{}", text(&o));
    assert!(events(&out.join("run.mcap")).contains(&("e2e_error".into(), 0x181)));
}

#[test]
fn unknown_id_frame_is_recorded_and_changes_nothing() {
    let f = drivers::CanFrame::new(0x555, &[0; 8]).unwrap();
    let (o, out, _d) = udp_run_with(vec![frame_datagram(&f)], 5);
    ran(&o);
    // Foreign traffic is legal on a shared bus: it is recorded, and changes nothing else.
    let s = summary(&out);
    assert_eq!(s["frames"]["dropped"], 0);
    for drv in ["fin_servo", "accel"] {
        for k in ["crc_errors", "length_errors"] {
            assert_eq!(s["drivers"][drv][k], 0, "{drv}.{k}: {}", s["drivers"]);
        }
    }
    let frames = bench::recorder::read_frames(&out.join("run.mcap")).unwrap();
    assert!(
        frames.iter().any(|r| r.frame.id() == 0x555),
        "the unknown frame is not in the record"
    );
}

#[test]
#[ignore = "open (design question): a frame whose ID is in no driver and no DBC message is recorded but neither counted (frames.bad stays 0) nor given a /bench/events e2e_error with its ID (docs/bad-input.md); owner: runner"]
fn unknown_id_frame_gets_an_event_with_its_id() {
    let f = drivers::CanFrame::new(0x555, &[0; 8]).unwrap();
    let (o, out, _d) = udp_run_with(vec![frame_datagram(&f)], 6);
    ran(&o);
    assert!(events(&out.join("run.mcap")).contains(&("e2e_error".into(), 0x555)));
}

// ---- found by fuzzing (fuzz/regressions/) ------------------------------------------------------

#[test]
fn mcap_record_length_overflow_is_refused_not_a_panic() {
    let p = root().join("fuzz/regressions/mcap_read/record-len-u64max.mcap");
    let d = tempfile::tempdir().unwrap();
    let fixed = d.path().join("fixed.mcap");
    refused(
        &["export", "--candump", p.to_str().unwrap()],
        &["record-len-u64max.mcap"],
    );
    refused(
        &["recover", p.to_str().unwrap(), fixed.to_str().unwrap()],
        &["record-len-u64max.mcap"],
    );
}
