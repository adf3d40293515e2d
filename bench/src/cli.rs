//! The `bench` command line (the binary's `main` is [`main`]).
//!
//! Exit status: 0 when every metric bound held, 1 when a bound failed, 2 on an error.

use crate::run::{BusChoice, RunOptions, Side};
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "bench",
    version,
    about = "hilbench: hardware-in-the-loop CAN test bench"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in scenarios (and scenarios/*.toml and sweeps/*.toml beside the working directory).
    List,
    /// Run a scenario: writes DIR/run.mcap, DIR/summary.json, DIR/junit.xml.
    Run {
        /// Scenario name (built-in) or path to a scenario TOML file.
        #[arg(default_value = crate::scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Bus: `sim` (simulated), `udp` (UDP multicast host bus, python-can compatible),
        /// `udp:GROUP:PORT`, or a SocketCAN interface (vcan0, can0).
        #[arg(long, default_value = "sim")]
        bus: BusChoice,
        /// Run length, s (default: the scenario's).
        #[arg(long)]
        duration: Option<f64>,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Virtual time on the simulated bus: deterministic, as fast as the CPU allows.
        #[arg(long)]
        sim_time: bool,
        /// Run one side alone (controller, or emulators), or both.
        #[arg(long, value_enum, default_value = "both")]
        side: Side,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Inject a fault: `KIND[:K=V,…][@START_S[+DURATION_S]]`, repeatable
        /// (e.g. `drop:p=0.01`, `delay:cycles=1@1+0.5`, `silent@2+0.5`); see docs/faults-campaign.md.
        #[arg(long = "fault", value_name = "SPEC")]
        faults: Vec<drivers::fault::FaultSpec>,
        /// Seed of every random process (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// MIVIDA LPV scenarios (mivida-fixed, mivida-sweep, mivida-fast): the
        /// designed controller (`bench design mivida` writes DIR/controller.json).
        /// Autopilot scenarios: the run-time tables file, read when it exists
        /// (designed for the same inputs), else designed and written there.
        #[arg(long)]
        controller: Option<PathBuf>,
        /// MIVIDA LPV scenarios: hold the shaker at this frequency, Hz (e.g. 35,
        /// 40, 50, 60, 70, 80, 85 for Table I).
        #[arg(long)]
        rho_hz: Option<f64>,
        /// The emulators' plant clock, overriding the scenario's `timing.plant_clock`:
        /// `wall` (the bus clock) or `sync` (one cycle of physics per SYNC; docs/plant-clock.md).
        #[arg(long, value_name = "sync|wall")]
        plant_clock: Option<crate::scenario::PlantClockDecl>,
        /// With `--plant-clock sync`: SYNC silence after which the plant clock is
        /// released to the bus clock, ms (overrides `timing.plant_sync_timeout_ms`).
        #[arg(long, value_name = "MS")]
        plant_sync_timeout_ms: Option<u64>,
    },
    /// Run the scenario once per fault of the campaign matrix plus a fault-free
    /// baseline: writes DIR/faults.json and DIR/junit.xml (one case per fault).
    Faults {
        /// Scenario name (built-in) or path to a scenario TOML file.
        #[arg(default_value = crate::scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Bus: `sim`, `udp`, `udp:GROUP:PORT`, or a SocketCAN interface.
        #[arg(long, default_value = "sim")]
        bus: BusChoice,
        /// Output directory (one sub-folder per case).
        #[arg(long, default_value = "out/faults")]
        out: PathBuf,
        /// Seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Only the cases whose name contains this.
        #[arg(long)]
        only: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Identify the plant's FRF over the bus (one multisine experiment per actuator
    /// channel, eq. (9) of the MIVIDA paper): writes DIR/frf.json, frf.csv, Bode plots,
    /// run.mcap and summary.json.
    Identify {
        /// Scenario name (built-in) or path to a scenario TOML file.
        scenario: String,
        /// Bus: `sim`, `udp`, `udp:GROUP:PORT`, or a SocketCAN interface.
        #[arg(long, default_value = "sim")]
        bus: BusChoice,
        /// Output directory.
        #[arg(long, default_value = "out/identify")]
        out: PathBuf,
        /// Averaged periods per experiment (1 s each at 1 kHz).
        #[arg(long, default_value_t = 20)]
        periods: usize,
        /// Leading periods discarded as transient.
        #[arg(long, default_value_t = 5)]
        transient: usize,
        /// Samples per multisine period: the FRF's lines are 1 kHz / N apart
        /// (1000: 1 Hz; 4000: 0.25 Hz, which resolves MIVIDA's lightly damped
        /// suspension modes, half-power width ≈ 0.4 Hz at 6.4 Hz).
        #[arg(long, default_value_t = 1000)]
        period_samples: usize,
        /// Peak of the multisine on each actuator channel, in its unit (N).
        #[arg(long, default_value_t = 1.0)]
        amplitude: f64,
        /// Peak of the multisine on the shaker, in its unit (N).
        #[arg(long, default_value_t = 30.0)]
        shaker_amplitude: f64,
        /// Highest line of the shaker's multisine, Hz: P1 is estimated on the
        /// grid up to here (above it the mounts isolate the payload and the
        /// response is below the sensor's noise).
        #[arg(long, default_value_t = 100.0)]
        shaker_max_hz: f64,
        /// Phases: `random` (seeded) or `schroeder`.
        #[arg(long, default_value = "random")]
        phases: String,
        /// `LO:HI:GAIN`: the actuator multisines' lines in LO–HI Hz at GAIN times
        /// the others' amplitude (keeps a non-linear band, e.g. MIVIDA's PMA
        /// resonance `10:40:0.1`, small-signal; docs/identification.md).
        #[arg(long)]
        band_gain: Option<String>,
        /// `LO:HI:PEAK`: the lines in LO–HI Hz in experiments of their own at
        /// PEAK (N), left out of the main ones, so that the large lines cannot
        /// intermodulate through a non-linear band onto its small ones
        /// (MIVIDA: `10:40:0.3`; docs/identification.md).
        #[arg(long)]
        split_band: Option<String>,
        /// Input command slots, comma-separated (default: every `*_n` command but the shaker's).
        #[arg(long, value_delimiter = ',')]
        inputs: Option<Vec<String>>,
        /// Output state slots, comma-separated (default: every `*_mps2` state).
        #[arg(long, value_delimiter = ',')]
        outputs: Option<Vec<String>>,
        /// Write the emulator's exact FRF (same format) instead of running experiments.
        #[arg(long)]
        true_frf: bool,
        /// Also calibrate the accelerometer (bias from a rest run, gain from
        /// the P2 experiments): DIR/accel-cal.json, for the device's
        /// `calibration = "…"` in the scenario.
        #[arg(long)]
        calibrate_accel: bool,
        /// Virtual time on the simulated bus: deterministic, as fast as the CPU allows.
        #[arg(long)]
        sim_time: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// The emulators' plant clock, overriding the scenario's `timing.plant_clock`:
        /// `wall` or `sync` (one cycle of physics per SYNC; docs/plant-clock.md).
        #[arg(long, value_name = "sync|wall")]
        plant_clock: Option<crate::scenario::PlantClockDecl>,
        /// With `--plant-clock sync`: SYNC silence after which the plant clock is
        /// released to the bus clock, ms (overrides `timing.plant_sync_timeout_ms`).
        #[arg(long, value_name = "MS")]
        plant_sync_timeout_ms: Option<u64>,
    },
    /// Offline controller design: `autopilot` (the missile pitch autopilot's
    /// Glover–McFarlane designs in observer form) or `mivida` (the data-driven
    /// LPV controller, `--frf FRF.json`). Writes DIR/controller.json,
    /// DIR/summary.json and DIR/report.md.
    Design {
        /// What to design: `autopilot` or `mivida`.
        kind: String,
        /// Design configuration TOML (default: the built-in designs/autopilot.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/design")]
        out: PathBuf,
        /// FRF file to design from (`mivida`: `bench identify`'s frf.json; p1.json beside it is used too).
        #[arg(long)]
        frf: Option<PathBuf>,
    },
    /// Export a record's frames as candump -L lines (replayable with canplayer).
    Export {
        /// Write candump -L lines.
        #[arg(long, required = true)]
        candump: bool,
        /// The run directory or its run.mcap.
        run: PathBuf,
        /// Only frames of this bus (as recorded, e.g. vcan0).
        #[arg(long)]
        bus: Option<String>,
        /// Output file (default: standard output).
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
    /// Rewrite a record cut off mid-write (killed run) into a complete, readable file.
    Recover {
        /// The damaged run.mcap.
        input: PathBuf,
        /// Where to write the recovered file.
        output: PathBuf,
    },
    /// Run a sweep (grid, lists, seeded random draws over a scenario; docs/sweeps.md):
    /// one run per point in DIR/points/<I>/, merged into DIR/sweep.json,
    /// sweep.csv, junit.xml and report.html. Resumes: only points without a
    /// complete result run. `--point I` runs point I alone.
    Sweep {
        /// Sweep name (sweeps/NAME.toml) or path to a sweep TOML file.
        sweep: String,
        /// Where the points run: `local` (worker processes) or `slurm` (one job array).
        #[arg(long, value_enum, default_value = "local")]
        executor: crate::sweep::Executor,
        /// Local worker processes (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Override: `KEY=VALUE` (a scenario parameter as a dotted path, a run
        /// option rho_hz/controller/fault/bus, or the sweep's draws/draw_seed), repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Output directory.
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Run point I alone into DIR/points/I/ (what each worker and array task runs).
        #[arg(long)]
        point: Option<usize>,
        /// Slurm: print the batch script instead of submitting.
        #[arg(long)]
        dry_run: bool,
        /// Slurm: at most this many array tasks at once (`--array=…%MAX`).
        #[arg(long)]
        max_parallel: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Print the planned bus load of a scenario.
    Busload {
        /// Scenario name or path.
        #[arg(default_value = crate::scenario::DEFAULT_SCENARIO)]
        scenario: String,
    },
    /// Check a DBC file (syntax and the bench's own rules).
    CheckDbc {
        /// The DBC file.
        file: PathBuf,
    },
    /// CANopen tools: scan the bus, SDO read/write, NMT commands.
    Canopen {
        #[command(subcommand)]
        cmd: crate::canopen_cli::CanopenCmd,
    },
}

/// Parse the command line, run, and exit with the documented status.
pub fn main() {
    let code = match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            2
        }
    };
    std::process::exit(code);
}

fn record_path(run: PathBuf) -> PathBuf {
    if run.is_dir() {
        run.join("run.mcap")
    } else {
        run
    }
}

fn real_main() -> Result<i32> {
    let cli = Cli::parse();
    match cli.command {
        Command::List => {
            for (name, text) in crate::scenario::EMBEDDED {
                let d = crate::scenario::parse(text, name)
                    .map(|s| s.scenario.description)
                    .unwrap_or_default();
                println!("{name:<16} {d}  (built-in)");
            }
            if let Ok(rd) = std::fs::read_dir("scenarios") {
                let mut paths: Vec<_> = rd
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .collect();
                paths.sort();
                for p in paths {
                    match crate::scenario::load(&p.to_string_lossy()) {
                        Ok(s)
                            if crate::scenario::EMBEDDED
                                .iter()
                                .any(|(n, _)| *n == s.scenario.name) => {}
                        Ok(s) => println!(
                            "{:<16} {}  ({})",
                            s.scenario.name,
                            s.scenario.description,
                            p.display()
                        ),
                        Err(e) => println!("{:<16} INVALID: {e}", p.display()),
                    }
                }
            }
            for (p, f) in crate::sweep::file::list() {
                match f {
                    Ok(f) => println!(
                        "{:<16} sweep of {}: {}  ({})",
                        f.name,
                        f.scenario,
                        f.description,
                        p.display()
                    ),
                    Err(e) => println!("{:<16} INVALID sweep: {e}", p.display()),
                }
            }
            Ok(0)
        }
        Command::Run {
            scenario,
            bus,
            duration,
            out,
            sim_time,
            side,
            quiet,
            faults,
            seed,
            controller,
            rho_hz,
            plant_clock,
            plant_sync_timeout_ms,
        } => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .context("cannot start the orchestration runtime")?;
            let opts = RunOptions {
                scenario,
                bus,
                duration_s: duration,
                out: out.clone(),
                sim_time,
                side,
                progress: !quiet,
            };
            let fo = crate::run::FaultOptions {
                faults,
                seed,
                stop_on_alarm: None,
                plant_clock,
                plant_sync_timeout_ms,
            };
            let outcome = rt.block_on(crate::experiment::run(
                crate::experiment::ExperimentOptions {
                    run: opts,
                    faults: fo,
                    controller,
                    rho_hz,
                },
            ))?;
            if let Some(p) = &outcome.report {
                println!("report: {}", p.display());
            }
            let summary = outcome.summary;
            println!(
                "{} on {}: {} cycles, missed {}, jitter p99 {:.0} µs max {:.0} µs, latency p50 {:.0} µs p99 {:.0} µs, frames sent {} received {} recorded {} dropped {}",
                summary.scenario,
                summary.bus,
                summary.cycles,
                summary.missed_cycles,
                summary.jitter_us.p99,
                summary.jitter_us.max,
                summary.latency_us.p50,
                summary.latency_us.p99,
                summary.frames.sent,
                summary.frames.received,
                summary.frames.recorded,
                summary.frames.dropped
            );
            for (name, m) in &summary.metrics {
                println!(
                    "  {:<4} {name} = {}  [{}, {}]",
                    if m.pass { "ok" } else { "FAIL" },
                    m.value
                        .map(|v| format!("{v:.6}"))
                        .unwrap_or_else(|| "n/a".into()),
                    m.min.map(|v| v.to_string()).unwrap_or_else(|| "-".into()),
                    m.max.map(|v| v.to_string()).unwrap_or_else(|| "-".into()),
                );
            }
            println!("outputs in {}", out.display());
            Ok(if summary.pass { 0 } else { 1 })
        }
        Command::Design {
            kind,
            config,
            out,
            frf,
        } => {
            if kind == "mivida" {
                use crate::design::mivida::{run, MividaDesignConfig, DEFAULT_CONFIG};
                let Some(frf) = frf else {
                    anyhow::bail!(
                        "bench design mivida needs --frf FRF.json (from bench identify mivida)"
                    );
                };
                let (text, origin) = match &config {
                    Some(p) => (
                        std::fs::read_to_string(p)
                            .with_context(|| format!("cannot read {}", p.display()))?,
                        p.display().to_string(),
                    ),
                    None => (
                        DEFAULT_CONFIG.to_string(),
                        "builtin:designs/mivida.toml".into(),
                    ),
                };
                let cfg = MividaDesignConfig::parse(&text, &origin)?;
                let d = run(&cfg, &frf, &out, |m| eprintln!("{m}"))?;
                println!("{}", serde_json::to_string_pretty(&d.summary["metrics"])?);
                println!("outputs in {}", out.display());
                return Ok(
                    if d.summary["metrics"]["certificate_ok"].as_bool() == Some(true) {
                        0
                    } else {
                        1
                    },
                );
            }
            if kind != "autopilot" {
                anyhow::bail!("unknown design '{kind}' (known: autopilot, mivida)");
            }
            use crate::design::autopilot::{run, AutopilotDesignConfig, DEFAULT_CONFIG};
            let (text, origin) = match &config {
                Some(p) => (
                    std::fs::read_to_string(p)
                        .with_context(|| format!("cannot read {}", p.display()))?,
                    p.display().to_string(),
                ),
                None => (
                    DEFAULT_CONFIG.to_string(),
                    "builtin:designs/autopilot.toml".into(),
                ),
            };
            let cfg = AutopilotDesignConfig::parse(&text, &origin)?;
            let designs = run(&cfg, &out)?;
            for d in &designs {
                println!(
                    "{} M {:.2}: eps_max {:.3} b {:.3} GM {:.1} dB PM {:.1} deg settling {:.3} s overshoot {:.1} % undershoot {:.1} % steady-state {:.1e} %",
                    d.weights.name,
                    d.weights.mach,
                    d.ncf.eps_max(),
                    d.ncf.b_achieved,
                    d.margins.gm_db,
                    d.margins.pm_deg,
                    d.step.settling_s,
                    d.step.overshoot_pct,
                    d.step.undershoot_pct,
                    d.step.steady_state_err_pct
                );
            }
            println!("outputs in {}", out.display());
            Ok(0)
        }
        Command::Identify {
            scenario,
            bus,
            out,
            periods,
            transient,
            period_samples,
            amplitude,
            shaker_amplitude,
            shaker_max_hz,
            phases,
            band_gain,
            split_band,
            inputs,
            outputs,
            true_frf,
            calibrate_accel,
            sim_time,
            quiet,
            plant_clock,
            plant_sync_timeout_ms,
        } => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .context("cannot start the orchestration runtime")?;
            let mut opts = crate::identify::IdentifyOptions::new(&scenario, bus, out.clone());
            opts.periods = periods;
            opts.transient_periods = transient;
            opts.period_samples = period_samples;
            opts.amplitude = amplitude;
            opts.shaker_amplitude = shaker_amplitude;
            opts.shaker_max_hz = shaker_max_hz;
            opts.phases = match phases.as_str() {
                "random" => calibration::multisine::PhaseKind::Random { seed: 1 },
                "schroeder" => calibration::multisine::PhaseKind::Schroeder,
                other => anyhow::bail!("--phases {other}: use random or schroeder"),
            };
            opts.band_gain = match band_gain {
                None => None,
                Some(text) => {
                    let v: Vec<f64> = text
                        .split(':')
                        .map(|x| x.trim().parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|e| anyhow::anyhow!("--band-gain {text}: {e} (LO:HI:GAIN)"))?;
                    match v.as_slice() {
                        &[lo, hi, g] if lo <= hi && g.is_finite() && g >= 0.0 => Some((lo, hi, g)),
                        _ => anyhow::bail!(
                            "--band-gain {text}: LO:HI:GAIN with LO ≤ HI (Hz) and GAIN ≥ 0"
                        ),
                    }
                }
            };
            opts.split_band = match split_band {
                None => None,
                Some(text) => {
                    let v: Vec<f64> = text
                        .split(':')
                        .map(|x| x.trim().parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|e| anyhow::anyhow!("--split-band {text}: {e} (LO:HI:PEAK)"))?;
                    match v.as_slice() {
                        &[lo, hi, p] if lo <= hi && p.is_finite() && p > 0.0 => Some((lo, hi, p)),
                        _ => anyhow::bail!(
                            "--split-band {text}: LO:HI:PEAK with LO ≤ HI (Hz) and PEAK > 0"
                        ),
                    }
                }
            };
            opts.inputs = inputs;
            opts.outputs = outputs;
            opts.true_frf = true_frf;
            opts.calibrate_accel = calibrate_accel;
            opts.sim_time = sim_time;
            opts.progress = !quiet;
            opts.plant_clock = plant_clock;
            opts.plant_sync_timeout_ms = plant_sync_timeout_ms;
            let report = rt.block_on(crate::identify::identify(opts))?;
            let s = &report.summary;
            println!(
                "identify {} on {}: {} ({}×{}) on {} frequencies {:.0}–{:.0} Hz",
                s.scenario,
                s.bus,
                report.p2.name,
                report.p2.n_outputs(),
                report.p2.n_inputs(),
                s.frequencies.0,
                s.frequencies.1,
                s.frequencies.2
            );
            for (name, m) in &s.metrics {
                println!(
                    "  {:<4} {name} = {}  ({})",
                    if m.pass { "ok" } else { "FAIL" },
                    m.value
                        .map(|v| format!("{v:.6}"))
                        .unwrap_or_else(|| "n/a".into()),
                    m.note
                );
            }
            println!("outputs in {}", out.display());
            Ok(if s.pass { 0 } else { 1 })
        }
        Command::Faults {
            scenario,
            bus,
            out,
            seed,
            only,
            quiet,
        } => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .context("cannot start the orchestration runtime")?;
            let opts = crate::faults::CampaignOptions {
                scenario,
                bus,
                out,
                seed,
                only,
                progress: !quiet,
            };
            let report = rt.block_on(crate::faults::campaign(opts))?;
            Ok(if report.pass { 0 } else { 1 })
        }
        Command::Export {
            candump: _,
            run,
            bus,
            output,
        } => {
            let path = record_path(run);
            // A file output is written beside its name and renamed when complete:
            // a refused or failed export leaves nothing behind.
            let partial = output.as_ref().map(|p| {
                let mut s = p.as_os_str().to_owned();
                s.push(".partial");
                std::path::PathBuf::from(s)
            });
            let mut sink: Box<dyn std::io::Write> = match &partial {
                Some(p) => Box::new(std::io::BufWriter::new(
                    std::fs::File::create(p)
                        .with_context(|| format!("{}: cannot create", p.display()))?,
                )),
                None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            };
            let res = crate::export::export_candump(&path, &mut sink, bus.as_deref())
                .map_err(anyhow::Error::from)
                .and_then(|n| sink.flush().map(|_| n).map_err(anyhow::Error::from));
            drop(sink);
            let n = match res {
                Ok(n) => n,
                Err(e) => {
                    if let Some(p) = &partial {
                        let _ = std::fs::remove_file(p);
                    }
                    return Err(e);
                }
            };
            if let (Some(tmp), Some(dst)) = (&partial, &output) {
                std::fs::rename(tmp, dst).with_context(|| {
                    format!("{}: cannot rename to {}", tmp.display(), dst.display())
                })?;
            }
            eprintln!("{n} frames exported from {}", path.display());
            if !crate::recorder::ends_complete(&path) {
                eprintln!(
                    "warning: {} is truncated (no footer: the run was killed or is still writing): \
                     exported the frames up to its last complete record; `bench recover` makes it complete",
                    path.display()
                );
            }
            Ok(0)
        }
        Command::Recover { input, output } => {
            let r = crate::recorder::recover(&input, &output)?;
            eprintln!("{r:?}");
            Ok(0)
        }
        Command::Busload { scenario } => {
            let sc = crate::scenario::load(&scenario)?;
            let s = &sc.scenario;
            let t = drivers::timing::BitTiming {
                bitrate_bps: s.bus.bitrate_bps,
                data_bitrate_bps: s.bus.data_bitrate_bps,
            };
            let p = crate::graph::bus_plan(&sc, t);
            for m in &p.messages {
                println!(
                    "{:<10} 0x{:03X}  {:>5.1} bits x {:.2}/cycle",
                    m.name, m.id, m.bits, m.per_cycle
                );
            }
            println!(
                "{:.0} bits per {:.3} ms cycle = {:.1} % of {} bit/s ({}; classic limit {} %)",
                p.bits_per_cycle,
                1000.0 / s.cycle_hz,
                p.load_pct,
                s.bus.bitrate_bps,
                if p.fd {
                    "CAN FD"
                } else {
                    "classic CAN, worst-case stuffing"
                },
                crate::busload::MAX_CLASSIC_LOAD_PCT
            );
            Ok(0)
        }
        Command::Sweep {
            sweep,
            executor,
            jobs,
            sets,
            out,
            point,
            dry_run,
            max_parallel,
            quiet,
        } => {
            let sets = sets
                .iter()
                .map(|s| crate::sweep::plan::parse_set(s))
                .collect::<Result<Vec<_>, _>>()?;
            if let Some(i) = point {
                return Ok(crate::sweep::run_one(&sweep, &sets, &out, i)?);
            }
            let o = crate::sweep::SweepOptions {
                sweep,
                sets,
                out: out.clone(),
                executor,
                jobs,
                progress: !quiet,
                dry_run,
                max_parallel,
            };
            let Some(r) = crate::sweep::run_all(&o)? else {
                return Ok(0);
            };
            let c = &r.merged.counts;
            println!(
                "sweep {}: {} points (ran {} now): pass {} fail {} error {} missing {}; pass rate {}",
                r.merged.sweep,
                c.points,
                r.ran,
                c.pass,
                c.fail,
                c.error,
                c.missing,
                match (c.pass_rate, c.pass_rate_ci) {
                    (Some(p), Some([lo, hi])) => format!(
                        "{:.1} % (95 % Wilson interval {:.1}–{:.1} %)",
                        100.0 * p,
                        100.0 * lo,
                        100.0 * hi
                    ),
                    _ => "n/a".into(),
                }
            );
            println!(
                "outputs in {} (sweep.json, sweep.csv, junit.xml, report.html)",
                out.display()
            );
            Ok(r.exit_code())
        }
        Command::Canopen { cmd } => crate::canopen_cli::run(cmd),
        Command::CheckDbc { file } => {
            let spec = drivers::protocol::dbc::load_dbc(&file)?;
            println!("{}: ok, {} messages", file.display(), spec.messages.len());
            Ok(0)
        }
    }
}
