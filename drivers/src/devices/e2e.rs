//! One driver for every device of the private DBC whose frames are E2E
//! protected (CRC-8 + 4-bit counter): [`E2eDriver`], configured by an
//! [`E2eProfile`] that names the device's state and command slots and says
//! how its DBC messages map onto them. The freshness, counter and CRC
//! bookkeeping ([`RxTracker`], one per feedback message) and the command
//! counter live here once; a profile is only the mapping.

use super::{DeviceDriver, DriverHealth, RxOutcome, RxTracker};
use crate::frame::{CanFrame, RxFrame};
use crate::node::Outbox;
use crate::protocol::ProtocolError;

/// Feedback messages one device may send per cycle, at most.
pub const MAX_FEEDBACK: usize = 2;

/// What a device's E2E frames mean in state and command slots.
pub trait E2eProfile: Send + 'static {
    /// State slots the driver fills (names and units as the DBC signals').
    const STATE: &'static [&'static str];
    /// Command slots the driver reads (default: none, a sensor).
    const COMMANDS: &'static [&'static str] = &[];
    /// Feedback frame IDs, each tracked on its own (counter, freshness); the
    /// cycle is complete when every one has arrived. At most [`MAX_FEEDBACK`].
    const RX: &'static [u32];
    /// A decoded feedback message.
    type Feedback: Copy + std::fmt::Debug + Send;
    /// Decodes the frame of feedback `RX[index]`: the message and its counter
    /// (ID, length and CRC checked).
    fn decode(index: usize, frame: &CanFrame) -> Result<(Self::Feedback, u8), ProtocolError>;
    /// Writes an accepted message into the state slots (indices as in `STATE`).
    fn put(fb: &Self::Feedback, state: &mut [f64]);
    /// This cycle's command frame from the command slots, carrying `counter`;
    /// a non-finite or missing command gives the safe command. `None`: the
    /// device takes no commands (the default).
    fn encode(commands: &[f64], counter: u8) -> Option<CanFrame> {
        let _ = (commands, counter);
        None
    }
    /// The command slots that put the device in its safe state (default: none).
    fn safe(commands: &mut [f64]) {
        let _ = commands;
    }
}

/// Drives one device through its [`E2eProfile`]: decodes the feedback frames
/// (E2E checked; a repeated counter leaves the slots as they were) and sends
/// one command frame per cycle with its own rolling counter.
#[derive(Debug, Clone)]
pub struct E2eDriver<P: E2eProfile> {
    name: String,
    rx: [RxTracker; MAX_FEEDBACK],
    tx_counter: u8,
    last: Option<P::Feedback>,
}

impl<P: E2eProfile> E2eDriver<P> {
    /// A driver named `name` (for the record), no feedback seen yet, tx counter 0.
    pub fn new(name: impl Into<String>) -> Self {
        const { assert!(!P::RX.is_empty() && P::RX.len() <= MAX_FEEDBACK) };
        E2eDriver {
            name: name.into(),
            rx: [RxTracker::default(); MAX_FEEDBACK],
            tx_counter: 0,
            last: None,
        }
    }

    /// The last accepted feedback message, decoded.
    pub fn last(&self) -> Option<P::Feedback> {
        self.last
    }

    /// The counter the next command frame will carry (0..=15).
    pub fn next_tx_counter(&self) -> u8 {
        self.tx_counter
    }

    fn trackers(&self) -> &[RxTracker] {
        &self.rx[..P::RX.len()]
    }
}

impl<P: E2eProfile> DeviceDriver for E2eDriver<P> {
    fn name(&self) -> &str {
        &self.name
    }
    fn state_names(&self) -> &'static [&'static str] {
        P::STATE
    }
    fn command_names(&self) -> &'static [&'static str] {
        P::COMMANDS
    }
    fn rx_ids(&self) -> &'static [u32] {
        P::RX
    }
    fn begin_cycle(&mut self) {
        for t in self.rx.iter_mut() {
            t.begin_cycle();
        }
    }
    fn on_frame(&mut self, rx: &RxFrame, state: &mut [f64]) -> Result<RxOutcome, ProtocolError> {
        let id = rx.frame.id();
        // The runner routes only `RX` IDs here; anything else decodes as the
        // first message and is refused by its ID check.
        let index = P::RX.iter().position(|&r| r == id).unwrap_or(0);
        let tracker = &mut self.rx[index];
        let (fb, counter) = P::decode(index, &rx.frame).inspect_err(|e| tracker.error(e))?;
        let outcome = tracker.accept(counter);
        if outcome != RxOutcome::Repeated {
            P::put(&fb, state);
            self.last = Some(fb);
        }
        Ok(outcome)
    }
    fn cycle_complete(&self) -> bool {
        self.trackers().iter().all(|t| t.complete())
    }
    fn end_rx(&mut self) -> DriverHealth {
        let n = P::RX.len();
        let mut h = self.rx[0].end_rx();
        for t in self.rx[1..n].iter_mut() {
            let b = t.end_rx();
            h.fresh &= b.fresh;
            h.stale_cycles = h.stale_cycles.max(b.stale_cycles);
            h.lost_frames += b.lost_frames;
            h.repeated_frames += b.repeated_frames;
            h.crc_errors += b.crc_errors;
            h.length_errors += b.length_errors;
        }
        h
    }
    fn encode_commands(&mut self, commands: &[f64], out: &mut Outbox) {
        if let Some(f) = P::encode(commands, self.tx_counter) {
            out.push(f);
            self.tx_counter = (self.tx_counter + 1) % crate::protocol::e2e::COUNTER_MODULUS;
        }
    }
    fn safe_commands(&self, commands: &mut [f64]) {
        P::safe(commands);
    }
}

/// The (enable, set-point) pair of a device commanded by `[set_point, enable]`
/// slots: enable when slot 1 is `>= 0.5`; a non-finite or missing set-point,
/// or a missing enable, gives the safe pair (off, 0).
pub(crate) fn enable_and_set_point(commands: &[f64]) -> (bool, f64) {
    match commands.first().copied() {
        Some(v) if v.is_finite() => (commands.get(1).is_some_and(|e| *e >= 0.5), v),
        _ => (false, 0.0),
    }
}

/// The safe command of a `[set_point, enable]` device: 0, off.
pub(crate) fn safe_set_point(commands: &mut [f64]) {
    super::put(commands, 0, 0.0);
    super::put(commands, 1, 0.0);
}
