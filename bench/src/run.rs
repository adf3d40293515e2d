//! One bench run, end to end: scenario → node graph → buses → threads → record → summary.
//!
//! Orchestration (progress, Ctrl-C, joining) runs on tokio; the cycle and the
//! emulators run on their own OS threads and are never paced by tokio.

use crate::busload;
use crate::graph;
use crate::metrics;
use crate::recorder::{Attachment, RecorderBuilder, RecorderConfig};
use crate::runner::Emulator;
use crate::runner::{ControllerReport, ControllerSide, EmulatorSide, LiveCounters};
use crate::scenario;
use crate::summary::{junit_xml, BusLoad, FrameCounts, Summary};
use crate::BenchError;
use drivers::timing::BitTiming;
use drivers::transport::sim::{SimBus, SimBusConfig, SimClock};
use drivers::CanBus;
use std::collections::BTreeMap;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Longest run, s (the record grows ≈ 1 GB per hour; what the controller keeps
/// of its cycles is bounded, [`crate::cycle_log`]).
pub const MAX_DURATION_S: f64 = 4.0 * 3600.0;

/// Which backend carries the bus.
#[derive(Debug, Clone, PartialEq)]
pub enum BusChoice {
    /// The simulated bus (virtual time with `--sim-time`, else paced to the wall clock).
    Sim,
    /// The UDP multicast host bus (python-can `udp_multicast` compatible); group and port
    /// default to python-can's.
    Udp {
        group: Option<IpAddr>,
        port: Option<u16>,
        /// `:lan` given: TTL 1 and datagrams from other hosts accepted
        /// (python-can's default); otherwise host-only (TTL 0, local senders only).
        lan: bool,
    },
    /// Kernel SocketCAN on this interface (vcan0, can0, vxcan0…).
    Kernel(String),
}

impl std::str::FromStr for BusChoice {
    type Err = String;
    /// `sim`, `udp`, `udp:GROUP:PORT` (IPv4) / `udp:[GROUP]:PORT` (IPv6), each
    /// with an optional `:lan` suffix (`udp:lan`), or an interface name.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sim" => Ok(BusChoice::Sim),
            "udp" => Ok(BusChoice::Udp { group: None, port: None, lan: false }),
            "udp:lan" => Ok(BusChoice::Udp { group: None, port: None, lan: true }),
            _ if s.starts_with("udp:") => {
                let (rest, lan) = match s[4..].strip_suffix(":lan") {
                    Some(r) => (r, true),
                    None => (&s[4..], false),
                };
                let (g, p) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| format!("bus '{s}': expected udp:GROUP:PORT"))?;
                let g = g.trim_start_matches('[').trim_end_matches(']');
                let group = g.parse::<IpAddr>().map_err(|e| format!("bus '{s}': group '{g}': {e}"))?;
                let port = p.parse::<u16>().map_err(|e| format!("bus '{s}': port '{p}': {e}"))?;
                Ok(BusChoice::Udp { group: Some(group), port: Some(port), lan })
            }
            _ if !s.is_empty() && s.len() <= 15 && s.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)) => {
                Ok(BusChoice::Kernel(s.to_string()))
            }
            _ => Err(format!(
                "unknown bus '{s}': use sim, udp, udp:GROUP:PORT, or a SocketCAN interface name (vcan0, can0)"
            )),
        }
    }
}

/// Which side(s) of the bench this process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// Controller and emulators (as two threads, or inside the simulated bus).
    Both,
    /// The controller side only: the devices are expected on the bus.
    Controller,
    /// The emulator side only: answers a controller elsewhere on the bus.
    Emulators,
}

impl Side {
    fn as_str(self) -> &'static str {
        match self {
            Side::Both => "both",
            Side::Controller => "controller",
            Side::Emulators => "emulators",
        }
    }
}

/// Options of `bench run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Scenario name or path.
    pub scenario: String,
    /// Bus backend.
    pub bus: BusChoice,
    /// Run length, s (default: the scenario's).
    pub duration_s: Option<f64>,
    /// Output directory.
    pub out: PathBuf,
    /// Virtual time on the simulated bus.
    pub sim_time: bool,
    /// Which side(s).
    pub side: Side,
    /// Show a progress bar.
    pub progress: bool,
}

/// Fault injection and overrides of one run (`bench run --fault/--seed`, `bench faults`).
#[derive(Debug, Clone, Default)]
pub struct FaultOptions {
    /// Faults besides the scenario's `[[faults]]` (`--fault`, repeatable), after them in the list.
    pub faults: Vec<drivers::fault::FaultSpec>,
    /// Seed of every random process (`--seed`; default: the scenario's).
    pub seed: Option<u64>,
    /// Override the scenario's `timing.stop_on_alarm` (`bench faults` sets it).
    pub stop_on_alarm: Option<bool>,
    /// Override the scenario's `timing.plant_clock` (`--plant-clock`).
    pub plant_clock: Option<crate::scenario::PlantClockDecl>,
    /// Override the scenario's `timing.plant_sync_timeout_ms`
    /// (`--plant-sync-timeout-ms`), ms: at least two cycle periods.
    pub plant_sync_timeout_ms: Option<u64>,
}

/// The fault layer on one port: on the simulated bus it hands babble and bus-off
/// to the bus (arbitration, fault confinement).
fn fault_port(
    choice: &BusChoice,
    sim: Option<&SimBus>,
    name: &str,
    fd: bool,
    specs: &[drivers::fault::FaultSpec],
    cfg: drivers::fault::FaultLayerConfig,
) -> Result<Box<dyn crate::runner::FaultTap>, BenchError> {
    use drivers::fault::FaultLayer;
    let bad = |e: drivers::fault::FaultSpecError| {
        BenchError::Scenario(format!("[[faults]]/--fault: {e}"))
    };
    match (choice, sim) {
        (BusChoice::Sim, Some(bus)) => Ok(Box::new(
            FaultLayer::on_sim(bus.port(name), bus, specs, cfg).map_err(bad)?,
        )),
        _ => Ok(Box::new(
            FaultLayer::new(open_port(choice, sim, name, fd)?, specs, cfg).map_err(bad)?,
        )),
    }
}

/// Open one port of the chosen bus. For the simulated bus, `sim` is the shared bus.
pub(crate) fn open_port(
    choice: &BusChoice,
    sim: Option<&SimBus>,
    name: &str,
    fd: bool,
) -> Result<Box<dyn CanBus>, BenchError> {
    match choice {
        BusChoice::Sim => match sim {
            Some(s) => Ok(Box::new(s.port(name))),
            None => Err(BenchError::Config("simulated bus not created".into())),
        },
        BusChoice::Udp { group, port, lan } => {
            use drivers::transport::udp::{UdpBus, UdpConfig};
            let mut cfg = UdpConfig::default_ipv4();
            if !*lan {
                cfg = cfg.on_host_only();
            }
            if let Some(g) = group {
                cfg.group = *g;
            }
            if let Some(p) = port {
                cfg.port = *p;
            }
            Ok(Box::new(UdpBus::open(cfg)?))
        }
        BusChoice::Kernel(iface) => {
            use drivers::transport::socketcan::{KernelCan, KernelCanConfig};
            Ok(Box::new(KernelCan::open(
                iface,
                KernelCanConfig {
                    fd,
                    ..KernelCanConfig::default()
                },
            )?))
        }
    }
}

fn git_rev() -> String {
    option_env!("HILBENCH_GIT_REV")
        .unwrap_or("unknown")
        .to_string()
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Run a scenario. Writes DIR/run.mcap, DIR/summary.json and DIR/junit.xml and
/// returns the summary (whose `pass` says whether every metric bound held).
pub async fn run(opts: RunOptions) -> Result<Summary, BenchError> {
    run_with_samples(opts, None)
        .await
        .map(|(summary, _, _)| summary)
}

/// The controller side's per-cycle samples, its state slot names and what the
/// controller reported ([`controllers::Controller::metrics`]).
pub type RunOutcome = (
    Summary,
    Vec<crate::runner::CycleSample>,
    Vec<&'static str>,
    Vec<(&'static str, f64)>,
);

/// [`run_with_samples`] with faults injected and overrides, also returning the
/// controller's own figures (the MIVIDA LPV experiments).
pub async fn run_with_samples_faulted(
    opts: RunOptions,
    controller: Option<Box<dyn controllers::Controller>>,
    fo: FaultOptions,
) -> Result<RunOutcome, BenchError> {
    run_inner(opts, controller, fo).await
}

/// [`run`], with the scenario's controller replaced by `controller` when one
/// is given (`bench identify`'s excitation), also returning the controller
/// side's per-cycle samples and the names of their state slots (both empty
/// when this process ran no controller side).
pub async fn run_with_samples(
    opts: RunOptions,
    controller: Option<Box<dyn controllers::Controller>>,
) -> Result<(Summary, Vec<crate::runner::CycleSample>, Vec<&'static str>), BenchError> {
    run_inner(opts, controller, FaultOptions::default())
        .await
        .map(|(summary, samples, names, _)| (summary, samples, names))
}

/// [`run`] with faults injected and overrides ([`FaultOptions`]).
pub async fn run_faulted(opts: RunOptions, fo: FaultOptions) -> Result<Summary, BenchError> {
    run_inner(opts, None, fo)
        .await
        .map(|(summary, _, _, _)| summary)
}

async fn run_inner(
    opts: RunOptions,
    controller: Option<Box<dyn controllers::Controller>>,
    fo: FaultOptions,
) -> Result<RunOutcome, BenchError> {
    let mut sc = scenario::load(&opts.scenario).map_err(|e| BenchError::Scenario(e.to_string()))?;
    if let Some(seed) = fo.seed {
        sc.scenario.seed = seed;
    }
    if let Some(stop) = fo.stop_on_alarm {
        sc.scenario.timing.stop_on_alarm = stop;
    }
    if let Some(clock) = fo.plant_clock {
        sc.scenario.timing.plant_clock = clock;
    }
    if let Some(ms) = fo.plant_sync_timeout_ms {
        let period_us = 1e6 / sc.scenario.cycle_hz;
        if (ms as f64) * 1e3 < 2.0 * period_us {
            return Err(BenchError::Config(format!(
                "--plant-sync-timeout-ms {ms}: at least two cycle periods ({:.3} ms)",
                2.0 * period_us / 1e3
            )));
        }
        sc.scenario.timing.plant_sync_timeout_ms = ms;
    }
    let fault_specs: Vec<drivers::fault::FaultSpec> = sc
        .scenario
        .faults
        .iter()
        .cloned()
        .chain(fo.faults.iter().cloned())
        .collect();
    let s = &sc.scenario;
    let duration_s = opts.duration_s.unwrap_or(s.duration_s);
    if !(duration_s > 0.0 && duration_s <= MAX_DURATION_S) {
        return Err(BenchError::Config(format!(
            "--duration {duration_s}: must be a positive number of seconds, at most {MAX_DURATION_S} \
             (every cycle's sample is kept in memory, allocated before the first cycle)"
        )));
    }
    let timing = BitTiming {
        bitrate_bps: s.bus.bitrate_bps,
        data_bitrate_bps: s.bus.data_bitrate_bps,
    };
    let plan = graph::bus_plan(&sc, timing);
    if !s.bus.fd && plan.load_pct > busload::MAX_CLASSIC_LOAD_PCT {
        return Err(BenchError::Scenario(format!(
            "{}: planned bus load {:.1} % of {} bit/s exceeds {} % for classic CAN ({:.0} bits per cycle): \
             lower the traffic or set bus.fd = true",
            sc.origin,
            plan.load_pct,
            s.bus.bitrate_bps,
            busload::MAX_CLASSIC_LOAD_PCT,
            plan.bits_per_cycle
        )));
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| {
        BenchError::Io(format!(
            "{}: cannot create output directory: {e}",
            opts.out.display()
        ))
    })?;
    probe_output_dir(&opts.out)?;

    let virtual_time = opts.sim_time && opts.bus == BusChoice::Sim;
    if opts.sim_time && opts.bus != BusChoice::Sim {
        return Err(BenchError::Config(
            "--sim-time needs --bus sim (virtual time exists only on the simulated bus)".into(),
        ));
    }
    if virtual_time && opts.side != Side::Both {
        return Err(BenchError::Config(
            "--sim-time runs both sides in one process: drop --side".into(),
        ));
    }
    let sim = if opts.bus == BusChoice::Sim {
        if opts.side != Side::Both {
            return Err(BenchError::Config(
                "the simulated bus lives inside one process: --side controller/emulators needs --bus udp or a CAN interface".into(),
            ));
        }
        // Faults come from the fault layer on each port, not from the bus.
        let faults = Vec::new();
        let cfg = SimBusConfig {
            timing,
            clock: if virtual_time {
                SimClock::Virtual
            } else {
                SimClock::WallClock
            },
            seed: s.seed,
            faults,
            tx_queue_len: 64,
        };
        Some(
            SimBus::try_new(cfg).map_err(|e| {
                BenchError::Scenario(format!("{}: [bus]/[[faults]]: {e}", sc.origin))
            })?,
        )
    } else {
        None
    };
    // The run's t = 0 (first cycle deadline) on the bus clock, shared by the
    // controller and the fault layers; a margin for the threads to start.
    let period_ns = (1e9 / s.cycle_hz).round() as u64;
    if !virtual_time {
        // Before t = 0 is fixed: faulting the process in takes long on a busy host.
        crate::rt::lock_process_memory();
    }
    let t0_ns = if virtual_time {
        2 * period_ns
    } else {
        drivers::clock::mono_ns() + 2 * period_ns + 200_000_000
    };
    let layer_cfg = |side: drivers::fault::Side| drivers::fault::FaultLayerConfig {
        timing,
        mirror_peer: virtual_time,
        ..drivers::fault::FaultLayerConfig::new(side, s.seed, t0_ns, period_ns)
    };
    let bus_desc = match &opts.bus {
        BusChoice::Sim => format!(
            "sim({})",
            if virtual_time {
                "virtual"
            } else {
                "wall-clock"
            }
        ),
        BusChoice::Udp { .. } => "udp".to_string(),
        BusChoice::Kernel(i) => i.clone(),
    };

    let framing = crate::runner::Framing {
        fd: s.bus.fd,
        brs: s.bus.fd,
    };
    // Graph.
    let run_ctrl = opts.side != Side::Emulators;
    let run_emu = opts.side != Side::Controller;
    let drivers = graph::drivers(&sc)?;
    let controller = match controller {
        Some(c) => c,
        // The emulator side alone never runs the law: do not build (or design) it.
        None if !run_ctrl => Box::new(controllers::zero::ZeroController::new(Vec::new())),
        None => graph::controller(&sc)?,
    };
    let reference = graph::reference(&sc)?;
    let rig = if run_emu { graph::emulator(&sc)? } else { None };
    let state_names = ControllerSide::state_names(&drivers);

    // Ports (opening one fails early and clearly, e.g. no kernel CAN).
    let ctrl_port = if run_ctrl {
        Some(fault_port(
            &opts.bus,
            sim.as_ref(),
            "controller",
            s.bus.fd,
            &fault_specs,
            layer_cfg(drivers::fault::Side::Controller),
        )?)
    } else {
        None
    };
    let emu_port = match (&rig, virtual_time) {
        (Some(_), false) => Some(fault_port(
            &opts.bus,
            sim.as_ref(),
            "emulators",
            s.bus.fd,
            &fault_specs,
            layer_cfg(drivers::fault::Side::Emulators),
        )?),
        _ => None,
    };
    let bus_desc_full = ctrl_port
        .as_ref()
        .or(emu_port.as_ref())
        .map(|p| p.describe())
        .unwrap_or(bus_desc.clone());

    // Recorder.
    let started = chrono_like_now();
    let mut run_meta = BTreeMap::new();
    run_meta.insert("scenario".to_string(), s.name.clone());
    run_meta.insert("scenario_origin".to_string(), sc.origin.clone());
    run_meta.insert("bus".to_string(), bus_desc_full.clone());
    run_meta.insert("side".to_string(), opts.side.as_str().to_string());
    run_meta.insert(
        "plant_clock".to_string(),
        s.timing.plant_clock.as_str().to_string(),
    );
    run_meta.insert("duration_s".to_string(), duration_s.to_string());
    run_meta.insert("cycle_hz".to_string(), s.cycle_hz.to_string());
    run_meta.insert("git_rev".to_string(), git_rev());
    run_meta.insert("host".to_string(), host_name());
    run_meta.insert("started_at".to_string(), started);
    run_meta.insert(
        "bench_version".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    let mut cfg_meta = BTreeMap::new();
    cfg_meta.insert("seed".to_string(), s.seed.to_string());
    cfg_meta.insert(
        "plant_clock".to_string(),
        s.timing.plant_clock.as_str().to_string(),
    );
    cfg_meta.insert("bitrate_bps".to_string(), s.bus.bitrate_bps.to_string());
    cfg_meta.insert("fd".to_string(), s.bus.fd.to_string());
    cfg_meta.insert(
        "planned_bus_load_pct".to_string(),
        format!("{:.2}", plan.load_pct),
    );
    for d in &s.devices {
        cfg_meta.insert(
            format!("device.{}", d.name),
            format!("{}:{:?}", d.kind, d.source).to_lowercase(),
        );
    }
    let mcap_path = opts.out.join("run.mcap");
    let mut builder = RecorderBuilder::new(RecorderConfig {
        // Short names: they are MCAP topic parts and candump interface names.
        buses: vec![match &opts.bus {
            BusChoice::Sim => "sim0".to_string(),
            BusChoice::Udp { .. } => "udp0".to_string(),
            BusChoice::Kernel(i) => i.clone(),
        }],
        sources: vec!["controller".into(), "emulators".into(), "bus".into()],
        reference_names: controller
            .reference_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        state_names: state_names.iter().map(|s| s.to_string()).collect(),
        command_names: controller
            .command_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        metadata: vec![("run".into(), run_meta), ("config".into(), cfg_meta)],
        attachments: vec![
            Attachment {
                name: drivers::protocol::DBC_FILE.to_string(),
                media_type: "text/x-dbc".into(),
                data: drivers::protocol::DBC_TEXT.as_bytes().to_vec(),
            },
            Attachment {
                name: format!("{}.toml", s.name),
                media_type: "application/toml".into(),
                data: sc.text.as_bytes().to_vec(),
            },
        ],
        ..RecorderConfig::new(mcap_path.clone())
    })?;
    let mut ctrl_rec = builder.producer();
    let mut emu_rec = builder.producer();
    // Virtual time: the record is complete, the writer sets the pace.
    ctrl_rec.set_lossless(virtual_time);
    emu_rec.set_lossless(virtual_time);
    let recorder = builder.start()?;

    let stop = Arc::new(AtomicBool::new(false));
    let ctrl_live = Arc::new(LiveCounters::default());
    let emu_live = Arc::new(LiveCounters::default());
    let cycles = (duration_s * s.cycle_hz).round() as u64;

    // Emulator side: its own thread (SCHED_OTHER), or inside the simulated bus.
    let shared_rig: Option<Arc<parking_lot::Mutex<Box<dyn Emulator>>>>;
    let mut on_restart: Option<Box<dyn FnMut() + Send>> = None;
    // In virtual time the emulator's events are recorded after the run.
    let mut emu_rec_after = None;
    let emu_thread = match (rig, emu_port) {
        (Some(rig), Some(port)) => {
            shared_rig = None;
            // Alone, the emulator side runs for the duration. Beside the controller
            // it runs until the controller is done (the stop flag below): a
            // controller behind real time (lockstep on a starved host, or late
            // cycles at the end) must not lose its plant before its last cycle.
            let until_ns = if run_ctrl {
                u64::MAX
            } else {
                port.now_ns() + (duration_s * 1e9) as u64
            };
            let sc_restart = sc.clone();
            let side = EmulatorSide {
                bus: port,
                restart: Some(Box::new(move || {
                    graph::emulator(&sc_restart).ok().flatten()
                })),
                node: rig,
                recorder: emu_rec,
                bus_index: 0,
                until_ns,
                stop: stop.clone(),
                live: emu_live.clone(),
                record_frames: !run_ctrl,
                rt_priority: Some((s.timing.rt_priority - 10).max(1)),
                framing,
                late_report_ns: period_ns,
            };
            Some(
                std::thread::Builder::new()
                    .name("emulators".into())
                    .spawn(move || side.run())
                    .map_err(|e| {
                        BenchError::Io(format!("cannot start the emulator thread: {e}"))
                    })?,
            )
        }
        (Some(rig), None) => {
            // Virtual time: the simulated bus hosts the rig.
            let shared = Arc::new(parking_lot::Mutex::new(rig));
            if let Some(sim) = &sim {
                sim.attach(Box::new(crate::hosted::SharedNode::new(
                    shared.clone(),
                    framing,
                )));
            }
            let sc_restart = sc.clone();
            let target = shared.clone();
            on_restart = Some(Box::new(move || {
                if let Ok(Some(fresh)) = graph::emulator(&sc_restart) {
                    *target.lock() = fresh;
                }
            }));
            shared_rig = Some(shared);
            emu_rec_after = Some(emu_rec);
            None
        }
        _ => {
            shared_rig = None;
            drop(emu_rec);
            None
        }
    };

    // Controller side: its own thread, real-time set up inside it.
    let ctrl_thread = match ctrl_port {
        Some(bus) => {
            let side = ControllerSide {
                bus,
                t0_ns: Some(t0_ns),
                on_restart: on_restart.take(),
                drivers,
                controller,
                reference,
                period_ns,
                // Lockstep (`plant_clock = "sync"`): the cycle waits for the
                // plant's answer to its SYNC, up to the clock's release time;
                // a cycle that overruns is counted missed, its data stay exact.
                window_ns: match s.timing.plant_clock {
                    crate::scenario::PlantClockDecl::Wall => s.timing.sensor_deadline_us * 1000,
                    crate::scenario::PlantClockDecl::Sync => {
                        s.timing.plant_sync_timeout_ms.saturating_mul(1_000_000)
                    }
                },
                cycles,
                sensor_timeout_cycles: s.timing.sensor_timeout_cycles,
                stop_on_alarm: s.timing.stop_on_alarm,
                recorder: ctrl_rec,
                bus_index: 0,
                source_index: 0,
                stop: stop.clone(),
                live: ctrl_live.clone(),
                framing,
                rt_priority: if virtual_time {
                    None
                } else {
                    Some(s.timing.rt_priority)
                },
            };
            Some(
                std::thread::Builder::new()
                    .name("cycle".into())
                    .stack_size(1 << 20)
                    .spawn(move || side.run())
                    .map_err(|e| BenchError::Io(format!("cannot start the cycle thread: {e}")))?,
            )
        }
        None => {
            drop(ctrl_rec);
            None
        }
    };

    // Orchestration: progress bar, Ctrl-C, joining.
    let show = opts.progress && (duration_s > 2.0 || !virtual_time);
    let bar = if show {
        let b = indicatif::ProgressBar::new(if run_ctrl {
            cycles
        } else {
            (duration_s * 10.0) as u64
        });
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(format!("{} on {}", s.name, bus_desc_full));
        Some(b)
    } else {
        None
    };
    let ctrl_join = tokio::task::spawn_blocking(move || ctrl_thread.map(|t| t.join()));
    tokio::pin!(ctrl_join);
    let t_start = std::time::Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    // SIGINT and SIGTERM: stop the cycle (it sends the safe commands on its way
    // out), finish the record, write the summary with `"stopped": "signal"`.
    let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(|e| BenchError::Io(format!("cannot watch SIGTERM: {e}")))?;
    let mut sigint = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())
        .map_err(|e| BenchError::Io(format!("cannot watch SIGINT: {e}")))?;
    let mut stopped = "completed";
    let ctrl_result = loop {
        tokio::select! {
            r = &mut ctrl_join, if run_ctrl => break r,
            _ = sigterm.recv() => {
                stop.store(true, Ordering::Relaxed);
                stopped = "signal";
                eprintln!("SIGTERM: stopping, commanding the safe state and closing the record");
            }
            _ = sigint.recv() => {
                stop.store(true, Ordering::Relaxed);
                stopped = "signal";
                eprintln!("interrupted: stopping, commanding the safe state and closing the record");
            }
            _ = tick.tick() => {
                if recorder.failed() && stopped != "record_error" {
                    // Never go on unrecorded: stop now (actuators safe), report below.
                    stop.store(true, Ordering::Relaxed);
                    stopped = "record_error";
                    eprintln!("error: the recorder stopped writing {}: stopping the run safely", mcap_path.display());
                }
                if !run_ctrl && emu_thread.as_ref().is_none_or(|t| t.is_finished()) {
                    break Ok(None);
                }
                if let Some(b) = &bar {
                    if run_ctrl {
                        b.set_position(ctrl_live.cycles.load(Ordering::Relaxed));
                    } else {
                        b.set_position((t_start.elapsed().as_secs_f64() * 10.0) as u64);
                    }
                }
            }
        }
    };
    // Controller done (or absent): stop the emulators once the controller is done.
    if run_ctrl {
        stop.store(true, Ordering::Relaxed);
    }
    let mut emu_rt = None;
    let rig_back: Option<Box<dyn Emulator>> = match emu_thread {
        Some(t) => {
            let j = tokio::task::spawn_blocking(move || t.join()).await;
            match j {
                Ok(Ok((rig, rt))) => {
                    emu_rt = Some(rt);
                    Some(rig)
                }
                _ => return Err(BenchError::Io("the emulator thread panicked".into())),
            }
        }
        None => None,
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let report: Option<ControllerReport> = match ctrl_result {
        Ok(None) => None,
        Ok(Some(Ok(r))) => Some(r?),
        _ => return Err(BenchError::Io("the cycle thread panicked".into())),
    };

    // Emulator counters into the record and summary.
    let mut emulator = BTreeMap::new();
    let mut bus_trace = BTreeMap::new();
    let rig_counters = match (&rig_back, &shared_rig) {
        (Some(r), _) => r.counters(),
        (None, Some(sh)) => sh.lock().counters(),
        _ => Vec::new(),
    };
    for (name, value) in rig_counters {
        emulator.insert(name.to_string(), value);
    }
    if let (Some(sh), Some(mut rec)) = (&shared_rig, emu_rec_after.take()) {
        let offset = drivers::transport::sim::VIRTUAL_EPOCH_WALL_NS as i64;
        crate::runner::record_events(&mut *sh.lock(), &mut rec, offset);
    }
    if let Some(sim) = &sim {
        let st = sim.stats();
        emulator.insert("sim_frames_transmitted".into(), st.frames_transmitted);
        emulator.insert("sim_error_frames".into(), st.error_frames);
        emulator.insert("sim_bus_off_events".into(), st.bus_off_events);
        emulator.insert("sim_babble_frames".into(), st.babble_frames);
        for c in &st.per_id {
            bus_trace.insert(format!("0x{:03X}", c.id), c.frames);
        }
    }
    let rec = match recorder.finish() {
        Ok(r) => r,
        Err(e) => {
            return Err(BenchError::Io(format!(
                "recording failed, the run was stopped and the actuators commanded safe: {e}"
            )))
        }
    };

    // Summary.
    let mut summary = Summary {
        schema: "hilbench.summary/1",
        scenario: s.name.clone(),
        bus: bus_desc_full.clone(),
        side: opts.side.as_str().to_string(),
        plant_clock: s.timing.plant_clock.as_str().to_string(),
        timing_source: match &opts.bus {
            BusChoice::Sim if virtual_time => {
                "virtual time (simulated bus): timing figures are not physical".into()
            }
            BusChoice::Sim => "host wall clock, simulated bus".into(),
            BusChoice::Udp { .. } => "host wall clock, UDP multicast host bus".into(),
            BusChoice::Kernel(i) => format!("kernel SocketCAN on {i}"),
        },
        emulator,
        record_channels: rec.messages_per_channel.clone(),
        stopped: stopped.to_string(),
        bus_trace_per_id: bus_trace,
        faults_injected: crate::faults::injected_per_kind(&mcap_path),
        ..Default::default()
    };
    summary.frames = FrameCounts {
        sent: ctrl_live.sent.load(Ordering::Relaxed) + emu_live.sent.load(Ordering::Relaxed),
        received: ctrl_live.received.load(Ordering::Relaxed)
            + emu_live.received.load(Ordering::Relaxed),
        recorded: rec.frames_recorded,
        dropped: rec.dropped,
        bad: ctrl_live.bad_frames.load(Ordering::Relaxed)
            + emu_live.bad_frames.load(Ordering::Relaxed),
        send_errors: ctrl_live.send_errors.load(Ordering::Relaxed)
            + emu_live.send_errors.load(Ordering::Relaxed),
        ..Default::default()
    };
    summary.bus_load_pct = BusLoad {
        worst_case_planned: plan.load_pct,
        ..Default::default()
    };
    if let Some(r) = &report {
        let st = &r.stats;
        let n = st.cycles;
        summary.cycles = n;
        summary.duration_s = n as f64 / s.cycle_hz;
        summary.missed_cycles = st.missed;
        summary.jitter_us = st.jitter_us();
        summary.latency_us = st.latency.percentiles_us();
        summary.round_trip_us = st.round_trip.percentiles_us();
        summary.tet_us = st.tet.percentiles_us();
        summary.frames.late = st.frames_late;
        summary.frames.lost = st.frames_lost;
        summary.series_decimated = r.series_decimated;
        summary.alarms = r.alarms;
        summary.controller_late_cycles = r.controller_late_cycles;
        for (name, ids, h) in &r.health {
            let ids: Vec<String> = ids.iter().map(|id| format!("0x{id:03X}")).collect();
            if h.crc_errors + h.length_errors + h.lost_frames + h.repeated_frames > 0 {
                eprintln!(
                    "warning: device '{name}' (frames {}): {} CRC failures, {} wrong-length frames, {} lost and {} repeated by the E2E counter",
                    ids.join(", "),
                    h.crc_errors,
                    h.length_errors,
                    h.lost_frames,
                    h.repeated_frames
                );
            }
            summary.drivers.insert(
                name.clone(),
                crate::summary::DriverCounts {
                    rx_ids: ids,
                    lost_frames: h.lost_frames,
                    repeated_frames: h.repeated_frames,
                    crc_errors: h.crc_errors,
                    length_errors: h.length_errors,
                },
            );
        }
        summary.realtime = r.rt.clone();
        for e in &r.stop_errors {
            eprintln!("warning: shutdown: {e}");
        }
        summary.stop_errors = r.stop_errors.clone();
        for w in &r.rt.warnings {
            eprintln!("warning: {w}");
        }
    } else {
        summary.duration_s = duration_s;
        if let Some(rt) = &emu_rt {
            summary.realtime = rt.clone();
        }
    }
    if let Some(rt) = emu_rt {
        for w in &rt.warnings {
            eprintln!("warning (emulators): {w}");
        }
        summary.realtime_emulators = Some(rt);
    }
    let load = metrics::measured_bus_load(&mcap_path, period_ns, s.bus.bitrate_bps, timing);
    summary.bus_load_pct.mean = load.0;
    summary.bus_load_pct.max = load.1;
    summary.metrics = metrics::evaluate(&sc, report.as_ref(), &summary);
    summary.pass = summary.metrics.values().all(|m| m.pass);
    summary
        .files
        .insert("record".into(), mcap_path.display().to_string());

    let summary_path = opts.out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| BenchError::Io(e.to_string()))?;
    std::fs::write(&summary_path, json)
        .map_err(|e| BenchError::Io(format!("{}: {e}", summary_path.display())))?;
    let junit_path = opts.out.join("junit.xml");
    let xml = junit_xml(&summary).map_err(|e| BenchError::Io(e.to_string()))?;
    std::fs::write(&junit_path, xml)
        .map_err(|e| BenchError::Io(format!("{}: {e}", junit_path.display())))?;
    let (samples, state_names, figures) = match report {
        Some(r) => (r.samples, r.state_names, r.controller_metrics),
        None => (Vec::new(), Vec::new(), Vec::new()),
    };
    Ok((summary, samples, state_names, figures))
}

/// Fail at start, clearly, when the output folder cannot take the run's files
/// (read-only, no permission, disk full): write, sync and remove a probe file.
fn probe_output_dir(dir: &std::path::Path) -> Result<(), BenchError> {
    use std::io::Write;
    let probe = dir.join(".hilbench-write-probe");
    let r = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&probe)?;
        f.write_all(&[0u8; 64 * 1024])?;
        f.sync_all()
    })();
    let _ = std::fs::remove_file(&probe);
    r.map_err(|e| {
        BenchError::Io(format!(
            "{}: output folder is not writable ({e}): nothing would be recorded, not starting",
            dir.display()
        ))
    })
}

/// Wall-clock start time, RFC 3339 UTC.
fn chrono_like_now() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}
