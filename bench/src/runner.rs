//! The two sides of a bench run and the 1 kHz cycle.
//!
//! **Controller side** ([`ControllerSide::run`]), on its own thread, one cycle:
//! sleep to the absolute deadline `t_k = t_0 + k·T` → drain frames that came
//! late → SYNC out → sensor frames in until every driver has its frame or the
//! receive window closes → control law → actuator frames out. Per cycle it
//! measures wake-up lateness, sensor-to-actuator latency (last sensor frame in
//! to last actuator frame out), task execution time (wake-up to last frame
//! out), missed deadlines and late or lost frames, and hands a
//! [`RecordItem::Cycle`] to the recorder's ring. Everything the cycle touches
//! is allocated before the first cycle; what it keeps of its cycles is bounded
//! ([`crate::cycle_log`]).
//!
//! **Emulator side** ([`EmulatorSide::run`]): a [`BusNode`] hosted on a bus
//! port: frames are applied on receipt, physics advanced between them.
//!
//! In virtual time (`--sim-time`) the emulator is attached inside the
//! simulated bus and both sides run in one thread, deterministically.

use crate::recorder::{CycleRecord, Direction, EventKind, EventRecord, RecordItem, RecordProducer};
use controllers::reference::Profile;
use controllers::Controller;
use drivers::devices::DeviceDriver;
use drivers::protocol::Sync;
use drivers::{BusNode, CanBus, CanFrame, Outbox, RxFrame, TimestampSource};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// Reference slots recorded per cycle (fixed arrays, so a cycle record is `Copy`).
pub const MAX_REF: usize = crate::recorder::REFERENCE_SLOTS;
/// State slots recorded per cycle.
pub const MAX_STATE: usize = crate::recorder::STATE_SLOTS;
/// Command slots recorded per cycle.
pub const MAX_CMD: usize = crate::recorder::COMMAND_SLOTS;

/// What the controller side measured in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct CycleSample {
    /// Cycle start on the run's time axis, s.
    pub t_s: f64,
    /// Wake-up lateness past the absolute deadline, ns.
    pub wake_late_ns: i64,
    /// Last sensor frame in to last actuator frame out, ns (NaN-free: 0 when no sensor came).
    pub latency_ns: u64,
    /// SYNC out to last sensor frame in, ns (0 when no sensor came): the
    /// bench's round trip through the devices.
    pub round_trip_ns: u64,
    /// Wake-up to last actuator frame out, ns.
    pub tet_ns: u64,
    /// The cycle's work ended after the next cycle's deadline.
    pub missed: bool,
    /// Every driver had a fresh frame inside the window.
    pub fresh: bool,
    /// Frames received in the window.
    pub frames_rx: u16,
    /// Frames drained at cycle start (arrived after the previous window).
    pub frames_late: u16,
    /// Frames the E2E counters say were lost.
    pub frames_lost: u16,
    /// References, in the controller's reference order.
    pub reference: [f64; MAX_REF],
    /// The bench's state slots (all drivers, concatenated).
    pub state: [f64; MAX_STATE],
    /// Commands, in the controller's command order.
    pub command: [f64; MAX_CMD],
}

/// How frames go on the wire: classic CAN, or CAN FD (with or without bit-rate switch).
/// The DBC's messages are classic-sized; on an FD scenario each is sent as an FD frame
/// of the same length, as an FD controller would.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Framing {
    /// Send CAN FD frames.
    pub fd: bool,
    /// Switch to the data bit rate for the payload.
    pub brs: bool,
}

impl Framing {
    /// The frame as this bus carries it.
    pub fn apply(&self, f: &CanFrame) -> CanFrame {
        if !self.fd || f.is_fd() || f.is_remote() || f.is_error() {
            return *f;
        }
        CanFrame::new_fd(f.id(), f.is_extended(), f.data(), self.brs).unwrap_or(*f)
    }
}

/// Counters shared with the progress bar and the summary (atomics: no lock).
#[derive(Debug, Default)]
pub struct LiveCounters {
    /// Cycles completed.
    pub cycles: AtomicU64,
    /// Frames sent by this side.
    pub sent: AtomicU64,
    /// Frames received by this side.
    pub received: AtomicU64,
    /// Send errors (queue full, bus-off).
    pub send_errors: AtomicU64,
    /// Frames that failed to decode (wrong length, CRC, unknown ID).
    pub bad_frames: AtomicU64,
    /// Cycles whose receive loop stopped at its frame budget or deadline with
    /// frames still queued (a flood, e.g. a babbling node): the excess waits in
    /// the transport's queue for the next cycle instead of holding the cycle.
    pub rx_budget_exhausted: AtomicU64,
}

/// A bus port behind the fault layer: the cycle drains what the layer did
/// into the record (`/bench/faults`) and hears its restart requests.
/// A received frame as a record item (the kernel's or the port's stamps).
fn rx_item(bus_index: u8, rx: &RxFrame) -> RecordItem {
    RecordItem::Frame {
        bus: bus_index,
        dir: Direction::Rx,
        frame: rx.frame,
        mono_ns: rx.mono_ns,
        wall_ns: rx.wall_ns,
        source: rx.source,
    }
}

/// A frame just sent on `bus` as a record item (host stamps: now).
fn tx_item(bus_index: u8, frame: CanFrame, bus: &dyn CanBus) -> RecordItem {
    RecordItem::Frame {
        bus: bus_index,
        dir: Direction::Tx,
        frame,
        mono_ns: bus.now_ns(),
        wall_ns: bus.wall_ns(),
        source: TimestampSource::Host,
    }
}

/// The bus as the drivers' lifecycle hooks (start-up, stop) see it: every frame
/// they send or receive (CANopen NMT, SDO, boot-up) goes into the record like
/// the cycle's frames, and is counted. Off the hot path.
struct RecordingBus<'a> {
    bus: &'a mut dyn FaultTap,
    recorder: &'a mut RecordProducer,
    live: &'a LiveCounters,
    bus_index: u8,
}

impl CanBus for RecordingBus<'_> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), drivers::BusError> {
        self.bus.send(frame)?;
        self.live.sent.fetch_add(1, Ordering::Relaxed);
        self.recorder
            .push(tx_item(self.bus_index, *frame, &*self.bus));
        Ok(())
    }
    fn recv_until(&mut self, deadline_mono_ns: u64) -> Result<Option<RxFrame>, drivers::BusError> {
        let rx = self.bus.recv_until(deadline_mono_ns)?;
        if let Some(rx) = &rx {
            self.live.received.fetch_add(1, Ordering::Relaxed);
            self.recorder.push(rx_item(self.bus_index, rx));
        }
        Ok(rx)
    }
    fn now_ns(&self) -> u64 {
        self.bus.now_ns()
    }
    fn wall_ns(&self) -> u64 {
        self.bus.wall_ns()
    }
    fn sleep_until(&mut self, deadline_mono_ns: u64) {
        self.bus.sleep_until(deadline_mono_ns)
    }
    fn describe(&self) -> String {
        self.bus.describe()
    }
}

pub trait FaultTap: CanBus {
    /// Hand every logged injection to `f`; never allocates.
    fn drain_faults(&mut self, f: &mut dyn FnMut(drivers::fault::FaultRecord));
    /// A `restart` fault's down time is over: re-create the node.
    fn take_restart_request(&mut self) -> bool;
    /// The run's t = 0 moved later (a long start-up): move the fault windows
    /// with it ([`drivers::fault::FaultLayer::move_t0`]).
    fn move_t0(&mut self, _t0_ns: u64) {}
}

impl<B: CanBus> FaultTap for drivers::fault::FaultLayer<B> {
    fn drain_faults(&mut self, f: &mut dyn FnMut(drivers::fault::FaultRecord)) {
        self.drain_log(f)
    }
    fn take_restart_request(&mut self) -> bool {
        drivers::fault::FaultLayer::take_restart_request(self)
    }
    fn move_t0(&mut self, t0_ns: u64) {
        drivers::fault::FaultLayer::move_t0(self, t0_ns)
    }
}

/// One fault-layer record as a record item.
pub fn fault_item(
    r: &drivers::fault::FaultRecord,
    source: u8,
    wall_minus_mono_ns: i64,
) -> RecordItem {
    RecordItem::Fault(crate::recorder::FaultEventRecord {
        wall_ns: (r.t_ns as i64 + wall_minus_mono_ns).max(0) as u64,
        mono_ns: r.t_ns,
        source,
        fault_index: u32::try_from(r.fault_index).unwrap_or(u32::MAX),
        kind: r.kind.name(),
        action: r.action.name(),
        id: r.id,
        dir: match r.dir {
            drivers::fault::Direction::Tx => "tx",
            drivers::fault::Direction::Rx => "rx",
            drivers::fault::Direction::Both => "both",
        },
        value: r.action.value(),
    })
}

/// Frames the controller takes from the bus in one cycle at most (late drain
/// and window together). A flood can never hold the cycle past its window:
/// the receive loop also stops at the window's deadline.
pub const MAX_RX_FRAMES_PER_CYCLE: u32 = 512;

/// After the last cycle, a controller that finds frames still queued drains
/// its port into the record until the bus has been quiet this many periods.
pub const END_DRAIN_QUIET_PERIODS: u64 = 20;

/// ... and for at most this many periods after the last cycle's extra period
/// (a flooding node cannot hold the stop).
pub const END_DRAIN_MAX_PERIODS: u64 = 250;

/// What one [`ControllerSide::receive_until`] took off the bus.
#[derive(Debug, Default, Clone, Copy)]
struct Received {
    /// Frames received.
    frames: u16,
    /// Frames the drivers counted lost (E2E counter gaps).
    lost: u16,
    /// Bus time just after the last frame, ns (0: none).
    last_in_ns: u64,
    /// Stopped because the frame budget ran out.
    budget_out: bool,
}

/// The controller side, fully prepared before its first cycle.
pub struct ControllerSide {
    /// The bus port, behind the fault layer (no faults: a pass-through).
    pub bus: Box<dyn FaultTap>,
    /// Bus time of the first cycle's deadline (the run's t = 0, as the fault
    /// layer was told), or None for now + 2 periods.
    pub t0_ns: Option<u64>,
    /// Re-create the emulators hosted inside the simulated bus when a
    /// `restart` fault asks (virtual time; the layer mirrors their faults).
    pub on_restart: Option<Box<dyn FnMut() + Send>>,
    /// Host-side device drivers (frames ↔ state and command slots).
    pub drivers: Vec<Box<dyn DeviceDriver>>,
    /// The control law.
    pub controller: Box<dyn Controller>,
    /// The reference.
    pub reference: Profile,
    /// Cycle period, ns.
    pub period_ns: u64,
    /// Receive window after SYNC, ns. A period or more means lockstep (the
    /// SYNC-clocked plant clock): the window then runs from the SYNC sent,
    /// whatever the deadline.
    pub window_ns: u64,
    /// Cycles to run.
    pub cycles: u64,
    /// Cycles without fresh sensors before the alarm.
    pub sensor_timeout_cycles: u32,
    /// Command the safe state while the alarm stands.
    pub stop_on_alarm: bool,
    /// Index of the controller's reference slots in the record (bus index 0).
    pub recorder: RecordProducer,
    /// Bus index in the recorder's bus list.
    pub bus_index: u8,
    /// Source index of the controller in the recorder's source list.
    pub source_index: u8,
    /// Set to stop early (Ctrl-C).
    pub stop: Arc<AtomicBool>,
    /// Live counters.
    pub live: Arc<LiveCounters>,
    /// Real-time setup: SCHED_FIFO priority, or None to skip (virtual time).
    pub rt_priority: Option<i32>,
    /// Classic or FD frames on the wire.
    pub framing: Framing,
}

/// The controller's sensor-timeout state across cycles.
#[derive(Debug, Default)]
struct SensorWatch {
    /// Consecutive stale cycles.
    stale_cycles: u32,
    /// The alarm stands.
    alarm: bool,
    /// Alarms raised (transitions).
    alarms: u64,
}

/// What the controller side hands back after its last cycle.
pub struct ControllerReport {
    /// Per-cycle samples: every cycle of the first
    /// [`crate::cycle_log::SERIES_FULL_CYCLES`], then every n-th
    /// (`series_decimated`).
    pub samples: Vec<CycleSample>,
    /// How `samples` was thinned, or None when it holds every cycle.
    pub series_decimated: Option<crate::cycle_log::SeriesDecimation>,
    /// Counts and timing histograms over every cycle.
    pub stats: crate::cycle_log::CycleStats,
    /// Real-time setup outcome.
    pub rt: crate::rt::RtReport,
    /// Names of the state slots (as in [`CycleSample::state`]).
    pub state_names: Vec<&'static str>,
    /// Alarms raised (transitions into the alarm state).
    pub alarms: u64,
    /// Cycles without fresh sensors in which the controller itself woke too
    /// late for a whole receive window and whose answers came in within that
    /// window measured from its SYNC (awaited at the next cycle's drain): not
    /// counted toward the sensor timeout.
    pub controller_late_cycles: u64,
    /// Frames dropped by the recorder ring on this side.
    pub record_dropped: u64,
    /// Cumulative driver health at the end, with the IDs each driver reads.
    pub health: Vec<(String, Vec<u32>, drivers::devices::DriverHealth)>,
    /// Bus time at the first cycle's deadline, ns (the run's t = 0).
    pub t0_ns: u64,
    /// What the controller accumulated on line ([`Controller::metrics`]).
    pub controller_metrics: Vec<(&'static str, f64)>,
    /// Drivers whose lifecycle stop failed (e.g. a drive not at rest after its quick stop).
    pub stop_errors: Vec<String>,
}

impl ControllerSide {
    /// Names of all state slots, drivers concatenated.
    pub fn state_names(drivers: &[Box<dyn DeviceDriver>]) -> Vec<&'static str> {
        drivers
            .iter()
            .flat_map(|d| d.state_names().iter().copied())
            .collect()
    }

    /// Run every cycle. Returns when done, stopped, or when the bus fails for good.
    pub fn run(mut self) -> Result<ControllerReport, crate::BenchError> {
        // The start-up below t = 0 waits for begins here: mlockall (which faults
        // in every mapped page: seconds under QEMU TCG) counts as start-up too.
        let t_before_start = self.bus.now_ns();
        let rt = match self.rt_priority {
            Some(p) => {
                let r = crate::rt::setup_current_thread(p);
                crate::rt::prefault_stack();
                r
            }
            // Virtual time: nothing to set up, nothing to warn about.
            None => crate::rt::RtReport::default(),
        };

        // --- everything the hot path needs, prepared here ---
        let state_names = Self::state_names(&self.drivers);
        let n_state = state_names.len();
        if n_state > MAX_STATE {
            return Err(crate::BenchError::Config(format!(
                "{n_state} state slots exceed the record's {MAX_STATE}"
            )));
        }
        let mut state = vec![f64::NAN; n_state];
        let mut state_offset = Vec::with_capacity(self.drivers.len());
        let mut off = 0;
        for d in &self.drivers {
            state_offset.push(off);
            off += d.state_names().len();
        }
        // Controller state slots: index into the bench state.
        let ctrl_state_idx: Vec<usize> = self
            .controller
            .state_names()
            .iter()
            .map(|n| {
                state_names.iter().position(|s| s == n).ok_or_else(|| {
                    crate::BenchError::Config(format!(
                        "controller '{}' reads state '{n}', which no device driver provides (have: {})",
                        self.controller.name(),
                        state_names.join(", ")
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let mut ctrl_state = vec![0.0; ctrl_state_idx.len()];
        // Controller commands → (driver, slot).
        let cmd_names: Vec<&'static str> = self.controller.command_names().to_vec();
        if cmd_names.len() > MAX_CMD {
            return Err(crate::BenchError::Config(format!(
                "{} commands exceed the record's {MAX_CMD}",
                cmd_names.len()
            )));
        }
        let mut cmd_route = Vec::with_capacity(cmd_names.len());
        for n in &cmd_names {
            let found = self.drivers.iter().enumerate().find_map(|(di, d)| {
                d.command_names()
                    .iter()
                    .position(|c| c == n)
                    .map(|ci| (di, ci))
            });
            match found {
                Some(r) => cmd_route.push(r),
                None => {
                    return Err(crate::BenchError::Config(format!(
                        "controller '{}' writes command '{n}', which no device driver accepts",
                        self.controller.name()
                    )))
                }
            }
        }
        let mut commands = vec![0.0; cmd_names.len()];
        let mut driver_cmds: Vec<Vec<f64>> = self
            .drivers
            .iter()
            .map(|d| vec![0.0; d.command_names().len()])
            .collect();
        let mut safe_cmds = driver_cmds.clone();
        // Activation (the manager's job, as in ros2_control): a device's `*_enable`
        // command that the controller does not write is on for the run; the safe
        // commands at the end (and under a stopping alarm) turn it off.
        for (di, d) in self.drivers.iter().enumerate() {
            for (ci, name) in d.command_names().iter().enumerate() {
                if name.ends_with("_enable") && !cmd_route.contains(&(di, ci)) {
                    driver_cmds[di][ci] = 1.0;
                }
            }
        }
        let n_ref = self.controller.reference_names().len().min(MAX_REF);
        let mut reference = vec![0.0; self.controller.reference_names().len()];
        // Frame ID → driver.
        let mut route: Vec<(u32, usize)> = Vec::new();
        for (i, d) in self.drivers.iter().enumerate() {
            for id in d.rx_ids() {
                route.push((*id, i));
            }
        }
        // Per route entry: inside a run of E2E failures (one event per run, as the
        // emulators log their commands' failures).
        let mut e2e_bad = vec![false; route.len()];
        // Bounded whatever the run's length (crate::cycle_log).
        let mut series = crate::cycle_log::SeriesKeeper::new(self.cycles);
        let mut stats = crate::cycle_log::CycleStats::new();
        let mut outbox = Outbox::new();
        let mut sensors = SensorWatch::default();
        // End of the full receive window (its SYNC + `window_ns`) of a cycle
        // whose window the controller's own lateness cut short; 0: none pending.
        let mut pending_window_end = 0u64;
        let mut controller_late_cycles = 0u64;
        // Latest close of the receive window after the deadline: half of the
        // nominal slack after the window stays for the law and the commands.
        let window_latest_ns = self.window_ns + self.period_ns.saturating_sub(self.window_ns) / 2;
        let lockstep = self.window_ns >= self.period_ns;
        let mut sync_counter: u8 = 0;
        // Driver lifecycle start (off the hot path: NMT start-up, SDO, power-up).
        // A failure names the device; the drivers started before it are stopped
        // again (quick stop), so no device is left running.
        {
            let mut bus = RecordingBus {
                bus: &mut *self.bus,
                recorder: &mut self.recorder,
                live: &self.live,
                bus_index: self.bus_index,
            };
            drivers::devices::start_all(&mut self.drivers, &mut bus)
                .map_err(|e| crate::BenchError::Config(format!("start-up: {e}")))?;
        }
        self.controller.start();

        // A start-up (longer than a period) that outlasted the margin before
        // t = 0 moves t = 0 later, so the cycle does not start behind its own
        // deadlines; without one, t = 0 is the one the fault layers were given.
        let now = self.bus.now_ns();
        let t0_given = self.t0_ns.unwrap_or(now + 2 * self.period_ns);
        let t0 = if now.saturating_sub(t_before_start) > self.period_ns
            && t0_given < now + 2 * self.period_ns
        {
            now + 2 * self.period_ns
        } else {
            t0_given
        };
        // The controller's fault windows stay on the run's axis (this port's
        // layer only: emulators in other processes keep their own t = 0).
        self.bus.move_t0(t0);
        let wall_off = self.bus.wall_ns() as i64 - self.bus.now_ns() as i64;
        for k in 0..self.cycles {
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            let deadline = t0 + k * self.period_ns;
            self.bus.sleep_until(deadline);
            let wake = self.bus.now_ns();
            let wake_late_ns = wake as i64 - deadline as i64;

            // Frames that arrived after the last window: late; apply them now.
            let mut frames_late: u16 = 0;
            let mut frames_lost: u16 = 0;
            // Bounded: at most half the frame budget, and never past the window.
            let mut budget = MAX_RX_FRAMES_PER_CYCLE;
            let mut budget_hit = false;
            let drain_end = wake.max(deadline) + self.window_ns / 2;
            while let Ok(Some(rx)) = self.bus.recv_until(0) {
                budget -= 1;
                frames_late = frames_late.saturating_add(1);
                frames_lost = frames_lost.saturating_add(self.dispatch(
                    &rx,
                    &route,
                    &mut e2e_bad,
                    &state_offset,
                    &mut state,
                ));
                if budget <= MAX_RX_FRAMES_PER_CYCLE / 2 || self.bus.now_ns() >= drain_end {
                    budget_hit = true;
                    break;
                }
            }

            // The previous cycle's judgement, deferred (its window was cut short
            // by the controller's own lateness): did its answers come in within
            // its full window, measured from its SYNC in real time? A controller
            // catching up runs cycles back to back, microseconds apart, so the
            // answers to the last SYNC cannot be in yet at this drain: wait for
            // them up to that window's end (bounded by `window_ns`, by the frame
            // budget, and only while the previous cycle's set is incomplete).
            // The devices then get the time a device on a real bus has, however
            // late the controller is (a paused VM, a starved guest), and a real
            // sensor fault still counts one stale cycle per cycle.
            if pending_window_end > 0 {
                let got = self.receive_until(
                    pending_window_end,
                    false,
                    &mut budget,
                    &route,
                    &mut e2e_bad,
                    &state_offset,
                    &mut state,
                );
                frames_late = frames_late.saturating_add(got.frames);
                frames_lost = frames_lost.saturating_add(got.lost);
                pending_window_end = 0;
                let arrived = self.drivers.iter().all(|d| d.cycle_complete());
                if arrived {
                    controller_late_cycles += 1;
                }
                self.judge_sensors(arrived, &mut sensors);
            }

            // SYNC opens the cycle (CANopen: counter 1..=240).
            sync_counter = if sync_counter >= 240 {
                1
            } else {
                sync_counter + 1
            };
            let sync = Sync {
                sync_counter: sync_counter as f64,
            }
            .encode();
            self.send(&sync);
            let sync_out = self.bus.now_ns();
            for d in self.drivers.iter_mut() {
                d.begin_cycle();
            }

            // Sensor frames until complete or the window closes. The window is
            // measured from the SYNC that actually went out (the controller's own
            // late wake-up must not eat it), and closes at the latest
            // `window_latest_ns` after the deadline, so the control law and the
            // commands still go out before the next deadline. Lockstep (a window
            // of a period or more: the SYNC-clocked plant clock; a wall-clock
            // window is refused at load unless shorter than the period): the
            // window runs from the SYNC whatever the deadline, so a controller
            // that has fallen behind its deadlines (a starved guest) still waits
            // for the plant's answer instead of closing the window at once.
            let window_end = if lockstep {
                sync_out.saturating_add(self.window_ns)
            } else {
                sync_out
                    .saturating_add(self.window_ns)
                    .min(deadline + window_latest_ns)
                    .max(deadline + self.window_ns)
            };
            // The controller itself woke too late for a whole window.
            let short_window = window_end < sync_out.saturating_add(self.window_ns);
            let got = self.receive_until(
                window_end,
                true,
                &mut budget,
                &route,
                &mut e2e_bad,
                &state_offset,
                &mut state,
            );
            // A flood: stopped there; what is queued waits for the next cycle.
            budget_hit |= got.budget_out;
            let frames_rx = got.frames;
            let last_in = got.last_in_ns;
            frames_lost = frames_lost.saturating_add(got.lost);
            if budget_hit {
                self.live
                    .rx_budget_exhausted
                    .fetch_add(1, Ordering::Relaxed);
            }
            let mut fresh = true;
            for d in self.drivers.iter_mut() {
                let h = d.end_rx();
                fresh &= h.fresh;
            }
            // A cycle without fresh sensors whose window the controller's own
            // lateness cut short says nothing yet about the sensors: it is judged
            // at the next cycle's drain. If the answers to its SYNC came in by
            // then, the sensors were alive (counted in `controller_late_cycles`,
            // the cycle is already a late or missed one); if not, it counts as a
            // stale cycle, one cycle later (the next drain waits for the rest of
            // its full window when it is not over yet). So a real sensor fault still alarms
            // after `sensor_timeout_cycles` cycles, a controller that is late in
            // every cycle included (at most one cycle later).
            if !fresh && short_window {
                pending_window_end = sync_out.saturating_add(self.window_ns);
            } else {
                self.judge_sensors(fresh, &mut sensors);
            }

            // Control law on SI signals.
            let t_s = deadline.saturating_sub(t0) as f64 * 1e-9;
            for (i, r) in reference.iter_mut().enumerate() {
                *r = if i == 0 {
                    self.reference.value(t_s)
                } else {
                    0.0
                };
            }
            for (dst, &src) in ctrl_state.iter_mut().zip(&ctrl_state_idx) {
                *dst = state[src];
            }
            self.controller
                .process(t_s, &reference, &ctrl_state, &mut commands);
            for (c, &(di, ci)) in commands.iter().zip(&cmd_route) {
                driver_cmds[di][ci] = *c;
            }
            let sending = if sensors.alarm && self.stop_on_alarm {
                for (d, cmds) in self.drivers.iter().zip(safe_cmds.iter_mut()) {
                    d.safe_commands(cmds);
                }
                &safe_cmds
            } else {
                &driver_cmds
            };
            for (d, cmds) in self.drivers.iter_mut().zip(sending) {
                d.encode_commands(cmds, &mut outbox);
            }
            for i in 0..outbox.frames().len() {
                let f = outbox.frames()[i];
                self.send(&f);
            }
            outbox.clear();
            let out = self.bus.now_ns();
            let tet_ns = out.saturating_sub(wake);
            let latency_ns = if last_in > 0 {
                out.saturating_sub(last_in)
            } else {
                0
            };
            let round_trip_ns = if last_in > 0 {
                last_in.saturating_sub(sync_out)
            } else {
                0
            };
            let missed = out > deadline + self.period_ns;

            let mut s = CycleSample {
                t_s,
                wake_late_ns,
                latency_ns,
                round_trip_ns,
                tet_ns,
                missed,
                fresh,
                frames_rx,
                frames_late,
                frames_lost,
                reference: [f64::NAN; MAX_REF],
                state: [f64::NAN; MAX_STATE],
                command: [f64::NAN; MAX_CMD],
            };
            s.reference[..n_ref].copy_from_slice(&reference[..n_ref]);
            s.state[..n_state].copy_from_slice(&state);
            s.command[..commands.len()].copy_from_slice(&commands);
            series.push(&s);
            stats.record(&s);
            self.recorder.push(RecordItem::Cycle(CycleRecord {
                cycle: k,
                wall_ns: self.bus.wall_ns(),
                mono_ns: wake,
                wake_late_ns,
                latency_ns,
                tet_ns,
                missed,
                frames_rx,
                frames_late,
                frames_lost,
                reference: s.reference,
                state: s.state,
                command: s.command,
            }));
            self.drain_faults(wall_off);
            self.live.cycles.store(k + 1, Ordering::Relaxed);
        }

        // Leave the actuators safe: one last frame set with the safe commands.
        for (d, cmds) in self.drivers.iter_mut().zip(driver_cmds.iter_mut()) {
            d.safe_commands(cmds);
            d.encode_commands(cmds, &mut outbox);
        }
        for i in 0..outbox.frames().len() {
            let f = outbox.frames()[i];
            self.send(&f);
        }
        outbox.clear();
        // One more period on the bus so the safe commands are delivered (in virtual
        // time nothing moves unless a port advances the clock).
        // The devices' answers to the last SYNC arrive in it: recorded, as every
        // frame that crosses the bus is (on a wall-clock bus they would
        // otherwise be missing from the record beside an outside capture).
        // Then whatever is still queued for the controller (a controller that
        // fell behind, as a starved guest does, leaves answers in its socket):
        // drained into the record until the bus has been quiet for
        // `END_DRAIN_QUIET_PERIODS` periods, at most `END_DRAIN_MAX_PERIODS`.
        let t_end = self.bus.now_ns() + self.period_ns;
        {
            let mut bus = RecordingBus {
                bus: &mut *self.bus,
                recorder: &mut self.recorder,
                live: &self.live,
                bus_index: self.bus_index,
            };
            while let Ok(Some(_)) = bus.recv_until(t_end) {}
            // Only a backlog (frames still queued now) opens the longer drain:
            // in virtual time nothing is ever queued, and waiting would move
            // the simulated devices on without commands (their watchdogs).
            let hard_end = t_end + END_DRAIN_MAX_PERIODS * self.period_ns;
            let mut backlog = false;
            let mut errors = 0u32;
            loop {
                let now = bus.now_ns();
                if now >= hard_end || errors > 64 {
                    break;
                }
                let until = if backlog {
                    (now + END_DRAIN_QUIET_PERIODS * self.period_ns).min(hard_end)
                } else {
                    now
                };
                match bus.recv_until(until) {
                    Ok(Some(_)) => backlog = true,
                    Ok(None) => break,
                    Err(_) => errors += 1,
                }
            }
        }
        self.bus.sleep_until(t_end);
        // Driver lifecycle stop (e.g. CiA 402 quick stop confirmed at rest).
        let mut stop_errors = Vec::new();
        for d in self.drivers.iter_mut() {
            let mut bus = RecordingBus {
                bus: &mut *self.bus,
                recorder: &mut self.recorder,
                live: &self.live,
                bus_index: self.bus_index,
            };
            if let Err(e) = d.stop(&mut bus) {
                stop_errors.push(e.to_string());
            }
        }
        self.drain_faults(wall_off);
        self.controller.stop();
        let health = self
            .drivers
            .iter_mut()
            .map(|d| {
                let h = d.end_rx();
                (d.name().to_string(), d.rx_ids().to_vec(), h)
            })
            .collect();
        Ok(ControllerReport {
            series_decimated: series.decimation(),
            samples: series.into_samples(),
            stats,
            rt,
            state_names,
            alarms: sensors.alarms,
            controller_late_cycles,
            record_dropped: self.recorder.dropped(),
            health,
            t0_ns: t0,
            controller_metrics: self.controller.metrics(),
            stop_errors,
        })
    }

    /// One cycle's verdict on the sensors: count a stale cycle (a
    /// `deadline_miss` event at the start of a gap), raise the alarm after
    /// `sensor_timeout_cycles` of them, clear it on fresh data.
    fn judge_sensors(&mut self, fresh: bool, w: &mut SensorWatch) {
        w.stale_cycles = if fresh {
            0
        } else {
            w.stale_cycles.saturating_add(1)
        };
        if w.stale_cycles == 1 {
            // One event at the start of a gap, whatever its length.
            self.event(EventKind::DeadlineMiss, 1, 0.0);
        }
        if !w.alarm && w.stale_cycles >= self.sensor_timeout_cycles {
            w.alarm = true;
            w.alarms += 1;
            self.event(EventKind::SensorTimeout, w.stale_cycles, 0.0);
        } else if w.alarm && fresh {
            w.alarm = false;
            self.event(EventKind::SensorRecovered, 0, 0.0);
        }
    }

    /// Record and route one received frame; returns frames reported lost by E2E.
    /// A failed E2E check (CRC, length, repeated counter) is counted per frame
    /// and logged once per run of failures on its ID (`e2e_bad`, per `route` entry).
    /// Receive and dispatch frames until every driver's set for this cycle is
    /// complete, the bus has nothing more by `end_ns`, or the frame `budget`
    /// runs out. `strict_end`: also stop once `end_ns` has passed, even with
    /// frames still queued (the cycle's own window); without it, frames already
    /// queued are taken after `end_ns` too (a deferred window's answers).
    /// Hot path: no allocation.
    #[allow(clippy::too_many_arguments)]
    fn receive_until(
        &mut self,
        end_ns: u64,
        strict_end: bool,
        budget: &mut u32,
        route: &[(u32, usize)],
        e2e_bad: &mut [bool],
        offsets: &[usize],
        state: &mut [f64],
    ) -> Received {
        let mut got = Received::default();
        loop {
            if self.drivers.iter().all(|d| d.cycle_complete()) {
                break;
            }
            if *budget == 0 {
                got.budget_out = true;
                break;
            }
            if strict_end && self.bus.now_ns() >= end_ns {
                break;
            }
            match self.bus.recv_until(end_ns) {
                Ok(Some(rx)) => {
                    *budget -= 1;
                    got.frames = got.frames.saturating_add(1);
                    got.last_in_ns = self.bus.now_ns();
                    got.lost = got
                        .lost
                        .saturating_add(self.dispatch(&rx, route, e2e_bad, offsets, state));
                }
                Ok(None) => break,
                Err(_) => {
                    self.live.bad_frames.fetch_add(1, Ordering::Relaxed);
                    if self.bus.now_ns() >= end_ns {
                        break;
                    }
                }
            }
        }
        got
    }

    fn dispatch(
        &mut self,
        rx: &RxFrame,
        route: &[(u32, usize)],
        e2e_bad: &mut [bool],
        offsets: &[usize],
        state: &mut [f64],
    ) -> u16 {
        self.live.received.fetch_add(1, Ordering::Relaxed);
        self.recorder.push(rx_item(self.bus_index, rx));
        if rx.frame.is_error() {
            self.event(EventKind::Fault, rx.frame.id(), 0.0);
            return 0;
        }
        let Some(ri) = route.iter().position(|(id, _)| *id == rx.frame.id()) else {
            return 0; // another node's traffic (commands of other controllers, SYNC echo)
        };
        let di = route[ri].1;
        let n = self.drivers[di].state_names().len();
        let slots = &mut state[offsets[di]..offsets[di] + n];
        let (lost, bad) = match self.drivers[di].on_frame(rx, slots) {
            Ok(drivers::devices::RxOutcome::Lost(n)) => (n as u16, None),
            // Stale data (counter did not advance): rejected.
            Ok(drivers::devices::RxOutcome::Repeated) => (0, Some(2.0)),
            Ok(_) => (0, None),
            Err(_) => {
                self.live.bad_frames.fetch_add(1, Ordering::Relaxed);
                (0, Some(0.0))
            }
        };
        if let Some(slot) = e2e_bad.get_mut(ri) {
            if let (Some(code), false) = (bad, *slot) {
                self.event(EventKind::E2eError, rx.frame.id(), code);
            }
            *slot = bad.is_some();
        }
        lost
    }

    /// What the fault layer did since the last call, into the record; a
    /// `restart` request re-creates the hosted emulators.
    fn drain_faults(&mut self, wall_off: i64) {
        let rec = &mut self.recorder;
        let src = self.source_index;
        self.bus.drain_faults(&mut |r| {
            rec.push(fault_item(&r, src, wall_off));
        });
        if self.bus.take_restart_request() {
            if let Some(f) = self.on_restart.as_mut() {
                f();
            }
        }
    }

    fn send(&mut self, f: &CanFrame) {
        let f = &self.framing.apply(f);
        match self.bus.send(f) {
            Ok(()) => {
                self.live.sent.fetch_add(1, Ordering::Relaxed);
                self.recorder.push(tx_item(self.bus_index, *f, &*self.bus));
            }
            Err(_) => {
                self.live.send_errors.fetch_add(1, Ordering::Relaxed);
                self.event(EventKind::Fault, f.id(), 1.0);
            }
        }
    }

    fn event(&mut self, kind: EventKind, code: u32, value: f64) {
        self.recorder.push(RecordItem::Event(EventRecord {
            wall_ns: self.bus.wall_ns(),
            mono_ns: self.bus.now_ns(),
            source: self.source_index,
            kind,
            code,
            value,
        }));
    }
}

/// Emulator nodes that report events (watchdog trips, E2E failures) for the record.
pub trait EmulatorEvents {
    /// Hand every queued event to `push(t_ns, kind, code, value)`; never allocates.
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64));
}

/// Map the rig event queue shared by the emulators (fin rig, MIVIDA platform) to record events.
fn drain_rig_events(
    mut pop: impl FnMut() -> Option<plant_emulators::fin_rig::RigEvent>,
    push: &mut dyn FnMut(u64, EventKind, u32, f64),
) {
    use plant_emulators::fin_rig::{E2eFailure, RigEventKind, TripReason};
    while let Some(e) = pop() {
        let (kind, code, value) = match e.kind {
            RigEventKind::WatchdogTripped(TripReason::CommandTimeout) => {
                (EventKind::WatchdogTrip, 1, 0.0)
            }
            RigEventKind::WatchdogTripped(TripReason::E2eFailures) => {
                (EventKind::WatchdogTrip, 2, 0.0)
            }
            RigEventKind::WatchdogCleared => (EventKind::WatchdogClear, 0, 0.0),
            RigEventKind::E2eFailure(E2eFailure::Crc) => (EventKind::E2eError, 1, 0.0),
            RigEventKind::E2eFailure(E2eFailure::CounterRepeated) => (EventKind::E2eError, 2, 0.0),
            RigEventKind::E2eFailure(E2eFailure::CounterLost(n)) => {
                (EventKind::E2eError, 3, n as f64)
            }
            RigEventKind::E2eFailure(E2eFailure::Malformed) => (EventKind::E2eError, 4, 0.0),
        };
        push(e.t_ns, kind, code, value);
    }
}

impl EmulatorEvents for plant_emulators::fin_rig::FinRig {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        drain_rig_events(|| self.events().pop(), push)
    }
}

/// The emulator side of a scenario: one bus node hosting every emulated device
/// of the experiment, with its events and counters for the record and summary.
pub trait Emulator: BusNode + EmulatorEvents {
    /// Counters for summary.json's `emulator` object (name, value).
    fn counters(&self) -> Vec<(&'static str, u64)>;
}

/// The fin servo as a CiA 402 CSP drive (issue 8): no rig events (its faults are EMCY frames).
pub type FinDriveNode =
    plant_emulators::canopen::CanopenDevice<plant_emulators::canopen::Cia402FinServo>;

impl EmulatorEvents for FinDriveNode {
    fn drain_events(&mut self, _push: &mut dyn FnMut(u64, EventKind, u32, f64)) {}
}

impl Emulator for FinDriveNode {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let st = self.stats();
        vec![
            ("syncs", st.syncs),
            ("cia402_tpdos", st.tpdos),
            ("cia402_rpdos", st.rpdos),
            ("cia402_boots", st.boots),
            (
                "cia402_fin_state_bits",
                u64::from(self.app().state().statusword_bits()),
            ),
            (
                "cia402_fin_rate_abs_mradps",
                (self.app().servo().rate_radps().abs() * 1e3).round() as u64,
            ),
        ]
    }
}

impl Emulator for plant_emulators::fin_rig::FinRig {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        rig_counters(&self.stats())
    }
}

/// The command-side counters every rig-based emulator keeps (`RigStats`).
fn rig_counters(st: &plant_emulators::fin_rig::RigStats) -> Vec<(&'static str, u64)> {
    vec![
        ("commands_ok", st.commands_ok),
        ("crc_errors", st.crc_errors),
        ("counter_errors", st.counter_errors),
        ("malformed_frames", st.malformed_frames),
        ("watchdog_trips", st.watchdog_trips),
        ("syncs", st.syncs),
    ]
}

impl EmulatorEvents for plant_emulators::robot::RobotWorld {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        drain_rig_events(|| self.events().pop(), push)
    }
}

impl Emulator for plant_emulators::robot::RobotWorld {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let st = self.stats();
        let mut v = vec![
            ("commands_ok", st.commands_ok),
            ("crc_errors", st.crc_errors),
            ("counter_errors", st.counter_errors),
            ("malformed_frames", st.malformed_frames),
            ("watchdog_trips", st.watchdog_trips),
            ("syncs", st.syncs),
            ("steer_stop_steps", st.steer_stop_steps),
        ];
        // CiA 402 drives: where each ended (statusword bits of its state, |rate| in mrad/s).
        if let Some(c) = self.canopen_drives() {
            for (dev, state, rate) in [
                (
                    "drive",
                    "cia402_drive_state_bits",
                    "cia402_drive_rate_abs_mradps",
                ),
                (
                    "steer",
                    "cia402_steer_state_bits",
                    "cia402_steer_rate_abs_mradps",
                ),
            ] {
                let d = if dev == "drive" { &c.drive } else { &c.steer };
                v.push((state, u64::from(d.app().state().statusword_bits())));
                v.push((rate, (d.app().rate_radps().abs() * 1e3).round() as u64));
            }
        }
        v
    }
}

impl BusNode for Box<dyn Emulator> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn advance_to(&mut self, t_ns: u64, out: &mut Outbox) {
        (**self).advance_to(t_ns, out)
    }
    fn on_frame(&mut self, rx: &RxFrame, out: &mut Outbox) {
        (**self).on_frame(rx, out)
    }
    fn max_step_ns(&self) -> u64 {
        (**self).max_step_ns()
    }
}

/// An emulator on the SYNC-clocked plant clock (`[timing] plant_clock = "sync"`):
/// its events are put back on the bus clock, its counters gain
/// `plant_clock_syncs` and `plant_clock_releases`.
pub type SyncClockedEmulator = plant_emulators::sync_clock::SyncClocked<Box<dyn Emulator>>;

impl EmulatorEvents for SyncClockedEmulator {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        let shift = self.bus_minus_plant_ns();
        self.inner_mut()
            .drain_events(&mut |t_ns, kind, code, value| {
                push((t_ns as i128 + shift).max(0) as u64, kind, code, value)
            });
    }
}

impl Emulator for SyncClockedEmulator {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut v = self.inner().counters();
        v.push(("plant_clock_syncs", self.syncs()));
        v.push(("plant_clock_releases", self.releases()));
        v
    }
}

impl EmulatorEvents for Box<dyn Emulator> {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        (**self).drain_events(push)
    }
}

/// Push a node's queued events into a recorder ring (source 1: the emulators).
pub fn record_events<N: EmulatorEvents + ?Sized>(
    node: &mut N,
    rec: &mut RecordProducer,
    wall_minus_mono_ns: i64,
) {
    node.drain_events(&mut |t_ns, kind, code, value| {
        rec.push(RecordItem::Event(EventRecord {
            wall_ns: (t_ns as i64 + wall_minus_mono_ns).max(0) as u64,
            mono_ns: t_ns,
            source: 1,
            kind,
            code,
            value,
        }));
    });
}

/// The emulator side: one node on a bus port, hosted in real time.
pub struct EmulatorSide<N: BusNode + EmulatorEvents> {
    /// The bus port, behind the fault layer.
    pub bus: Box<dyn FaultTap>,
    /// A fresh node for a `restart` fault (the killed device comes back from
    /// power-on); None: restart requests are ignored.
    pub restart: Option<Box<dyn FnMut() -> Option<N> + Send>>,
    /// The device node (all emulated devices of the scenario).
    pub node: N,
    /// Recorder ring of this side.
    pub recorder: RecordProducer,
    /// Bus index in the recorder.
    pub bus_index: u8,
    /// Run until this bus time, ns (or until `stop`).
    pub until_ns: u64,
    /// Set to stop.
    pub stop: Arc<AtomicBool>,
    /// Live counters.
    pub live: Arc<LiveCounters>,
    /// Record the frames this side sends and receives. Off when the controller
    /// side runs in the same process: it already records every frame once.
    pub record_frames: bool,
    /// SCHED_FIFO priority of the emulator thread (below the controller's), or None.
    pub rt_priority: Option<i32>,
    /// Classic or FD frames on the wire.
    pub framing: Framing,
    /// Report a frame that waited longer than this in the port's queue before
    /// the emulator took it (its own host stalled it), ns; 0: never.
    pub late_report_ns: u64,
}

/// `info` event code of the emulators: their host held them off the bus
/// (a received frame waited `value` s in the queue before they took it). The
/// controller then sees its devices fall silent although nothing failed:
/// `bench faults` names the alarms that fall in such a stall.
pub const INFO_EMULATOR_STALLED: u32 = 1;

impl<N: BusNode + EmulatorEvents> EmulatorSide<N> {
    /// Host the node until the end time or the stop flag. Returns the node.
    pub fn run(mut self) -> (N, crate::rt::RtReport) {
        // A real device answers in real time: the emulator thread gets SCHED_FIFO too,
        // below the controller. It never busy-waits (ppoll or condvar with a deadline).
        let rt = match self.rt_priority {
            Some(p) => crate::rt::setup_current_thread(p),
            None => crate::rt::RtReport::default(),
        };
        let mut out = Outbox::new();
        let mut t_last = self.bus.now_ns();
        let mut stalled = false;
        while !self.stop.load(Ordering::Relaxed) && t_last < self.until_ns {
            let wake = t_last + self.node.max_step_ns();
            match self.bus.recv_until(wake) {
                Ok(Some(rx)) => {
                    self.live.received.fetch_add(1, Ordering::Relaxed);
                    if self.record_frames {
                        self.recorder.push(rx_item(self.bus_index, &rx));
                    }
                    // Kernel stamps may precede the last physics step by a few µs.
                    let now = self.bus.now_ns();
                    let waited = now.saturating_sub(rx.mono_ns);
                    let late = self.late_report_ns > 0 && waited > self.late_report_ns;
                    if late && !stalled {
                        // One event per stall: when it ended, and how long it held the frame.
                        self.recorder.push(RecordItem::Event(EventRecord {
                            wall_ns: self.bus.wall_ns(),
                            mono_ns: now,
                            source: 1,
                            kind: EventKind::Info,
                            code: INFO_EMULATOR_STALLED,
                            value: waited as f64 * 1e-9,
                        }));
                    }
                    stalled = late;
                    t_last = t_last.max(rx.mono_ns.min(now));
                    self.node.advance_to(t_last, &mut out);
                    self.node.on_frame(
                        &RxFrame {
                            mono_ns: t_last,
                            ..rx
                        },
                        &mut out,
                    );
                }
                Ok(None) => {
                    t_last = t_last.max(self.bus.now_ns());
                    self.node.advance_to(t_last, &mut out);
                }
                Err(_) => {
                    self.live.bad_frames.fetch_add(1, Ordering::Relaxed);
                }
            }
            for i in 0..out.frames().len() {
                let f = self.framing.apply(&out.frames()[i]);
                match self.bus.send(&f) {
                    Ok(()) => {
                        self.live.sent.fetch_add(1, Ordering::Relaxed);
                        if self.record_frames {
                            self.recorder.push(tx_item(self.bus_index, f, &*self.bus));
                        }
                    }
                    Err(_) => {
                        self.live.send_errors.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            out.clear();
            let offset = self.bus.wall_ns() as i64 - self.bus.now_ns() as i64;
            record_events(&mut self.node, &mut self.recorder, offset);
            let rec = &mut self.recorder;
            self.bus.drain_faults(&mut |r| {
                rec.push(fault_item(&r, 1, offset));
            });
            if self.bus.take_restart_request() {
                if let Some(n) = self.restart.as_mut().and_then(|f| f()) {
                    // Power-on: the new device starts from its initial state.
                    self.node = n;
                    t_last = self.bus.now_ns();
                }
            }
        }
        (self.node, rt)
    }
}

impl EmulatorEvents for plant_emulators::mivida::MividaPlatform {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        drain_rig_events(|| self.events().pop(), push)
    }
}

impl Emulator for plant_emulators::mivida::MividaPlatform {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let st = self.stats();
        let mut v = rig_counters(&st.rig);
        v.extend([
            ("accel_sent", st.rig.accel_sent),
            ("pma_status_sent", st.status_sent),
            ("pma_stop_contact_steps", st.stop_contacts),
        ]);
        v
    }
}

impl EmulatorEvents for plant_emulators::missile::MissileWorld {
    fn drain_events(&mut self, push: &mut dyn FnMut(u64, EventKind, u32, f64)) {
        drain_rig_events(|| self.events().pop(), push)
    }
}

impl Emulator for plant_emulators::missile::MissileWorld {
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let st = self.stats();
        let mut v = rig_counters(&st.rig);
        v.extend([
            ("imu_sent", st.imu_sent),
            ("air_data_sent", st.air_data_sent),
            ("imu_saturated", st.imu_saturated),
            ("airframe_departed", st.departed),
        ]);
        v
    }
}
