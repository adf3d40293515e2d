//! What the fault layer did, for the record: [`FaultRecord`], [`FaultStats`],
//! and kernel error frames summarised ([`ErrorFrameSummary`]).

use super::spec::{Direction, FaultKind};
use crate::frame::CanFrame;
use crate::transport::socketcan::decode_error_frame;

/// `fault_index` of records that no configured fault caused: error frames the
/// kernel reported ([`FaultAction::KernelError`]).
pub const EXTERNAL_FAULT_INDEX: usize = usize::MAX;

/// What one injection did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultAction {
    /// The frame was lost.
    Dropped,
    /// The frame is held for `delay_ns`.
    Delayed {
        /// Hold time, ns.
        delay_ns: u64,
    },
    /// A held frame (delay, reorder) went out or was delivered, `held_ns` late.
    Released {
        /// How long it was held, ns.
        held_ns: u64,
    },
    /// A second copy follows the frame.
    Duplicated,
    /// The frame is held to be swapped with the next matching one.
    ReorderHeld,
    /// The frame was swapped with a later one (`swapped`), or released after
    /// two cycle periods without one (`!swapped`).
    Reordered {
        /// A later frame went first.
        swapped: bool,
    },
    /// Payload bit `bit` (0 = LSB) of byte `byte` was flipped.
    Corrupted {
        /// Byte index.
        byte: u8,
        /// Bit index in that byte.
        bit: u8,
    },
    /// The payload length changed from `from` to `to` bytes.
    DlcChanged {
        /// Original length.
        from: u8,
        /// New length.
        to: u8,
    },
    /// The previous frame of this ID went instead of the new one.
    StaleRepeated,
    /// The frame was suppressed by a `silent`, `restart` or `bus-off` window.
    Suppressed,
    /// `babble` injected `frames` frames in this call (`refused` were not taken
    /// by the transport).
    Babbled {
        /// Frames sent.
        frames: u32,
        /// Frames the transport refused (queue full): the burst stopped there.
        refused: u32,
    },
    /// A window fault (silent, restart, bus-off, babble) became active.
    WindowBegin,
    /// A window fault ended.
    WindowEnd,
    /// `restart`: the down time is over; the host should re-create the node
    /// ([`super::FaultLayer::take_restart_request`]).
    RestartRequested,
    /// A send was refused with `BusError::BusOff` (emulated bus-off, or the
    /// transport's own: simulated fault confinement, kernel).
    BusOffRefused,
    /// The transport accepted a send again after bus-off.
    BusOffRecovered,
    /// A held-frame queue was full: the frame passed unchanged.
    Overflow,
    /// `stall`: this cycle's sleep returns `late_ns` past its deadline.
    Stalled {
        /// How late the sleep returns, ns.
        late_ns: u64,
    },
    /// The kernel reported an error frame (class mask, TEC, REC; bus-off and
    /// error-passive flags). `fault_index` is [`EXTERNAL_FAULT_INDEX`].
    KernelError {
        /// The CAN_ERR_* class mask.
        class: u32,
        /// Transmit error counter, when reported.
        tec: Option<u8>,
        /// Receive error counter, when reported.
        rec: Option<u8>,
        /// CAN_ERR_BUSOFF.
        bus_off: bool,
        /// Error-passive (controller status bits).
        passive: bool,
    },
}

impl FaultAction {
    /// A short name for the record (`dropped`, `delayed`, …).
    pub fn name(&self) -> &'static str {
        match self {
            FaultAction::Dropped => "dropped",
            FaultAction::Delayed { .. } => "delayed",
            FaultAction::Released { .. } => "released",
            FaultAction::Duplicated => "duplicated",
            FaultAction::ReorderHeld => "reorder-held",
            FaultAction::Reordered { .. } => "reordered",
            FaultAction::Corrupted { .. } => "corrupted",
            FaultAction::DlcChanged { .. } => "dlc-changed",
            FaultAction::StaleRepeated => "stale-repeated",
            FaultAction::Suppressed => "suppressed",
            FaultAction::Babbled { .. } => "babbled",
            FaultAction::WindowBegin => "window-begin",
            FaultAction::WindowEnd => "window-end",
            FaultAction::RestartRequested => "restart-requested",
            FaultAction::BusOffRefused => "bus-off-refused",
            FaultAction::BusOffRecovered => "bus-off-recovered",
            FaultAction::Overflow => "overflow",
            FaultAction::Stalled { .. } => "stalled",
            FaultAction::KernelError { .. } => "kernel-error",
        }
    }

    /// One number for a plot beside the effect: delays and hold times in s,
    /// the flipped bit's index (byte × 8 + bit), the new length, the frames
    /// babbled, the class mask of a kernel error; 0 otherwise.
    pub fn value(&self) -> f64 {
        match *self {
            FaultAction::Delayed { delay_ns } => delay_ns as f64 * 1e-9,
            FaultAction::Released { held_ns } => held_ns as f64 * 1e-9,
            FaultAction::Stalled { late_ns } => late_ns as f64 * 1e-9,
            FaultAction::Corrupted { byte, bit } => f64::from(byte) * 8.0 + f64::from(bit),
            FaultAction::DlcChanged { to, .. } => f64::from(to),
            FaultAction::Babbled { frames, .. } => f64::from(frames),
            FaultAction::KernelError { class, .. } => f64::from(class),
            _ => 0.0,
        }
    }
}

/// One injection, for the record (`FaultLayer::drain_log`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultRecord {
    /// Bus clock ([`crate::CanBus::now_ns`]) when it happened, ns.
    pub t_ns: u64,
    /// Position of the fault in the list the layer was built with
    /// ([`EXTERNAL_FAULT_INDEX`] for kernel error frames).
    pub fault_index: usize,
    /// The fault's kind (`BusOff` for kernel error frames).
    pub kind: FaultKind,
    /// What it did.
    pub action: FaultAction,
    /// CAN ID of the frame hit (the babbled ID; 0 for window edges and
    /// restart requests; the class mask for kernel errors).
    pub id: u32,
    /// Sent or received frame (`Both` for window edges).
    pub dir: Direction,
}

/// Counters of one configured fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultStats {
    /// The fault's kind.
    pub kind: FaultKind,
    /// Frames inside its window and filter that it considered.
    pub matched: u64,
    /// Frames it changed, held, dropped or injected.
    pub injected: u64,
    /// Frames it could not hold (held-frame queue full) and let pass.
    pub overflow: u64,
}

/// A kernel error frame in a few fields worth recording (from
/// [`decode_error_frame`]). `Display` gives one line, e.g.
/// `CAN error 0x40: bus-off (TEC 255, REC 0)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorFrameSummary {
    /// The CAN_ERR_* class mask.
    pub class: u32,
    /// The controller went bus-off.
    pub bus_off: bool,
    /// The controller is error-passive.
    pub error_passive: bool,
    /// The controller restarted after bus-off.
    pub restarted: bool,
    /// TEC and REC, when the frame carries them.
    pub counters: Option<(u8, u8)>,
}

impl ErrorFrameSummary {
    /// The summary of an error frame; `None` for any other frame.
    pub fn of(frame: &CanFrame) -> Option<Self> {
        if !frame.is_error() {
            return None;
        }
        let r = decode_error_frame(frame);
        Some(ErrorFrameSummary {
            class: r.class,
            bus_off: r.bus_off,
            error_passive: r.is_error_passive(),
            restarted: r.restarted,
            counters: r.counters,
        })
    }

    /// As a [`FaultAction::KernelError`].
    pub fn action(&self) -> FaultAction {
        FaultAction::KernelError {
            class: self.class,
            tec: self.counters.map(|c| c.0),
            rec: self.counters.map(|c| c.1),
            bus_off: self.bus_off,
            passive: self.error_passive,
        }
    }
}

impl std::fmt::Display for ErrorFrameSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CAN error 0x{:X}:", self.class)?;
        let mut any = false;
        for (on, name) in [
            (self.bus_off, "bus-off"),
            (self.error_passive, "error-passive"),
            (self.restarted, "restarted"),
        ] {
            if on {
                write!(f, " {name}")?;
                any = true;
            }
        }
        if !any {
            write!(f, " error")?;
        }
        if let Some((tec, rec)) = self.counters {
            write!(f, " (TEC {tec}, REC {rec})")?;
        }
        Ok(())
    }
}
