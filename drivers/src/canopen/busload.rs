//! Planned bus load of CANopen traffic (SYNC, PDOs, heartbeats), with the
//! same worst-case bit stuffing as the private protocol's `bench busload`.

use crate::frame::CanFrame;
use crate::timing::worst_case_bits;

/// One periodic CANopen frame: its payload length and rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicFrame {
    /// COB-ID.
    pub cob_id: u32,
    /// Payload, bytes (0..=8).
    pub len: usize,
    /// Frames per second.
    pub rate_hz: f64,
}

/// The frames of `drives` CiA 402 drives in CSV with the EDS's default PDOs
/// (TPDO1 6 B, TPDO2 7 B, RPDO1 6 B per SYNC), SYNC at `cycle_hz` and
/// heartbeats every `heartbeat_ms`.
pub fn cia402_csv_frames(node_ids: &[u8], cycle_hz: f64, heartbeat_ms: f64) -> Vec<PeriodicFrame> {
    let mut v = vec![PeriodicFrame {
        cob_id: 0x080,
        len: 0,
        rate_hz: cycle_hz,
    }];
    for &n in node_ids {
        let n = u32::from(n);
        for (cob, len) in [(0x180 + n, 6), (0x280 + n, 7), (0x200 + n, 6)] {
            v.push(PeriodicFrame {
                cob_id: cob,
                len,
                rate_hz: cycle_hz,
            });
        }
        if heartbeat_ms > 0.0 {
            v.push(PeriodicFrame {
                cob_id: 0x700 + n,
                len: 1,
                rate_hz: 1e3 / heartbeat_ms,
            });
        }
    }
    v
}

/// Load of `frames` on a classic CAN bus at `bitrate_bps`, percent (worst-case stuffing).
pub fn load_pct(frames: &[PeriodicFrame], bitrate_bps: f64) -> f64 {
    let bits_per_s: f64 = frames
        .iter()
        .map(|f| {
            let fr = CanFrame::new(f.cob_id, &[0u8; 8][..f.len.min(8)]);
            fr.map(|fr| f64::from(worst_case_bits(&fr))).unwrap_or(0.0) * f.rate_hz
        })
        .sum();
    100.0 * bits_per_s / bitrate_bps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_csv_drives_at_1_khz_on_1_mbit() {
        let f = cia402_csv_frames(&[1, 2], 1000.0, 100.0);
        assert_eq!(f.len(), 1 + 2 * 4);
        // Worst-case classic frame: 44 + 8n bits + ⌊(34 + 8n − 1)/4⌋ stuff bits + 3 IFS.
        let bits = |n: f64| 44.0 + 8.0 * n + ((34.0 + 8.0 * n - 1.0) / 4.0).floor() + 3.0;
        let want = (bits(0.0) + 2.0 * (bits(6.0) + bits(7.0) + bits(6.0))) * 1000.0
            + 2.0 * bits(1.0) * 10.0;
        let got = load_pct(&f, 1e6);
        assert!((got - want / 1e4).abs() < 1e-9, "{got} vs {}", want / 1e4);
        assert!(got < 80.0);
        // Eight drives do not fit under the 80 % limit at 1 kHz.
        let f8 = cia402_csv_frames(&[1, 2, 3, 4, 5, 6, 7, 8], 1000.0, 100.0);
        assert!(load_pct(&f8, 1e6) > 80.0);
    }
}
