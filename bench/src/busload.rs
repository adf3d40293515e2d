//! Planned bus load of a scenario: bits per cycle with worst-case stuffing.
//!
//! Every DBC message whose sender takes part in the scenario is counted at its
//! `GenMsgCycleTime`; the load is bits per cycle over the bits the nominal
//! bit rate carries in one cycle. A classic-CAN scenario above
//! [`MAX_CLASSIC_LOAD_PCT`] of its bit rate is refused: it must choose CAN FD.

use drivers::protocol::MESSAGES;
use drivers::timing::{frame_duration_ns, worst_case_bits, BitTiming};
use drivers::CanFrame;

/// Largest planned load of a classic-CAN scenario, % of the bit rate.
pub const MAX_CLASSIC_LOAD_PCT: f64 = 80.0;

/// One message's share of the load.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MessageLoad {
    /// DBC name.
    pub name: &'static str,
    /// CAN ID.
    pub id: u32,
    /// Frames per cycle.
    pub per_cycle: f64,
    /// Bits per frame, worst-case stuffing (classic) or equivalent nominal bits (FD).
    pub bits: f64,
}

/// The planned load.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BusLoadPlan {
    /// Messages counted.
    pub messages: Vec<MessageLoad>,
    /// Bits per cycle (nominal-rate equivalent).
    pub bits_per_cycle: f64,
    /// Load, % of the nominal bit rate.
    pub load_pct: f64,
    /// CAN FD frames.
    pub fd: bool,
}

/// Compute the planned load for the DBC nodes in `senders` (the scenario's nodes,
/// `Controller` included) at `cycle_hz`.
pub fn plan(senders: &[&str], cycle_hz: f64, timing: BitTiming, fd: bool) -> BusLoadPlan {
    let period_ms = 1000.0 / cycle_hz;
    let mut messages = Vec::new();
    let mut bits_per_cycle = 0.0;
    // A message is on this scenario's bus when its sender and one of its receivers take part.
    let on_bus = |m: &&drivers::protocol::MessageSpec| {
        senders.contains(&m.sender)
            && m.signals.iter().any(|sig| {
                sig.receivers
                    .iter()
                    .any(|r| *r != m.sender && senders.contains(r))
            })
    };
    for m in MESSAGES.iter().filter(on_bus) {
        let cycle_ms = if m.cycle_time_ms == 0 {
            period_ms
        } else {
            m.cycle_time_ms as f64
        };
        let per_cycle = period_ms / cycle_ms;
        let payload = [0u8; 64];
        let bits = if fd {
            let len = drivers::frame::FD_LENGTHS
                .iter()
                .copied()
                .find(|&l| l >= m.len)
                .unwrap_or(64);
            match CanFrame::new_fd(m.id, m.extended, &payload[..len], true) {
                // Express FD time as nominal-rate bits so the percentages add up.
                Ok(f) => frame_duration_ns(&f, &timing) as f64 * 1e-9 * timing.bitrate_bps as f64,
                Err(_) => continue,
            }
        } else {
            let f = if m.extended {
                CanFrame::new_extended(m.id, &payload[..m.len.min(8)])
            } else {
                CanFrame::new(m.id, &payload[..m.len.min(8)])
            };
            match f {
                Ok(f) => worst_case_bits(&f) as f64,
                Err(_) => continue,
            }
        };
        bits_per_cycle += bits * per_cycle;
        messages.push(MessageLoad {
            name: m.name,
            id: m.id,
            per_cycle,
            bits,
        });
    }
    let capacity = timing.bitrate_bps as f64 / cycle_hz;
    BusLoadPlan {
        messages,
        bits_per_cycle,
        load_pct: 100.0 * bits_per_cycle / capacity,
        fd,
    }
}

/// Add `per_cycle` frames of `len` bytes on `id` (non-DBC traffic: CANopen
/// PDOs and heartbeats) to `plan`, with the same bit counting.
pub fn add_frame(
    plan: &mut BusLoadPlan,
    name: &'static str,
    id: u32,
    len: usize,
    per_cycle: f64,
    timing: BitTiming,
    cycle_hz: f64,
) {
    let payload = [0u8; 8];
    let len = len.min(8);
    let bits = if plan.fd {
        match CanFrame::new_fd(id, false, &payload[..len], true) {
            Ok(f) => frame_duration_ns(&f, &timing) as f64 * 1e-9 * timing.bitrate_bps as f64,
            Err(_) => return,
        }
    } else {
        match CanFrame::new(id, &payload[..len]) {
            Ok(f) => worst_case_bits(&f) as f64,
            Err(_) => return,
        }
    };
    plan.bits_per_cycle += bits * per_cycle;
    plan.messages.push(MessageLoad {
        name,
        id,
        per_cycle,
        bits,
    });
    let capacity = timing.bitrate_bps as f64 / cycle_hz;
    plan.load_pct = 100.0 * plan.bits_per_cycle / capacity;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fin_servo_load_is_four_frames_of_worst_case_bits() {
        let t = BitTiming {
            bitrate_bps: 1_000_000,
            data_bitrate_bps: 5_000_000,
        };
        let p = plan(&["Controller", "FinServo", "Accel"], 1000.0, t, false);
        // SYNC (1 byte): 34 + 8 + 13 + floor(41/4) = 65; three 8-byte frames: 135 each.
        assert_eq!(p.messages.len(), 4);
        assert!(
            (p.bits_per_cycle - (65.0 + 3.0 * 135.0)).abs() < 1e-9,
            "{}",
            p.bits_per_cycle
        );
        assert!((p.load_pct - 47.0).abs() < 1e-9);
        // At 500 kbit/s the same traffic is 94 %: refused for classic CAN.
        let slow = plan(
            &["Controller", "FinServo", "Accel"],
            1000.0,
            BitTiming {
                bitrate_bps: 500_000,
                ..t
            },
            false,
        );
        assert!(slow.load_pct > MAX_CLASSIC_LOAD_PCT);
    }
}
