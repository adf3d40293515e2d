//! The robot world as a bus node, driven frame by frame: SYNC brings the four
//! feedback frames; drive commands move the car as (83) says; a corrupted
//! command is counted and not applied; silence trips the watchdog and stops
//! the drives.

use drivers::frame::{CanFrame, RxFrame, TimestampSource};
use drivers::protocol::{
    RobotDriveCmd, RobotDriveFb, RobotPoseAng, RobotPoseXy, RobotSteerCmd, RobotSteerFb, Sync,
};
use drivers::{BusNode, Outbox};
use plant_emulators::robot::motor::MotorParams;
use plant_emulators::robot::{PoseSensorParams, RobotConfig, RobotParams, RobotWorld};

const CYCLE_NS: u64 = 1_000_000;
const T0: u64 = 3_000_000_000;

fn params() -> RobotParams {
    let m = MotorParams {
        tau_s: 0.01,
        rate_max_radps: 60.0,
        accel_max_radps2: 600.0,
        counts_per_rev: 4096.0,
    };
    RobotParams {
        wheel_radius_m: 0.1,
        wheel_base_m: 0.5,
        steer_limit_rad: 1.4,
        initial_pose: [0.0, 0.0, 0.0, 0.0],
        step_s: 1e-4,
        drive: m.clone(),
        steer: MotorParams {
            rate_max_radps: 8.0,
            ..m
        },
        pose: PoseSensorParams {
            noise_xy_m: 0.0,
            noise_theta_rad: 0.0,
            noise_steer_rad: 0.0,
        },
        watchdog_cycles: 5,
        e2e_failure_limit: 3,
        recovery_cycles: 10,
    }
}

fn rx(frame: CanFrame, t_ns: u64) -> RxFrame {
    RxFrame {
        frame,
        mono_ns: t_ns,
        wall_ns: t_ns,
        source: TimestampSource::Virtual,
    }
}

struct H {
    w: RobotWorld,
    out: Outbox,
    cycle: u64,
    ctr: u8,
    drive_fb: Option<RobotDriveFb>,
    steer_fb: Option<RobotSteerFb>,
    xy: Option<RobotPoseXy>,
    ang: Option<RobotPoseAng>,
}

impl H {
    fn new() -> Self {
        let cfg = RobotConfig {
            params: params(),
            emulate: [true; 3],
            cycle_s: 1e-3,
            seed: 1,
        };
        let mut w = RobotWorld::new(cfg).unwrap();
        let mut out = Outbox::new();
        w.advance_to(T0, &mut out);
        H {
            w,
            out,
            cycle: 0,
            ctr: 0,
            drive_fb: None,
            steer_fb: None,
            xy: None,
            ang: None,
        }
    }
    fn deliver(&mut self, f: CanFrame, t: u64) {
        self.w.advance_to(t, &mut self.out);
        self.w.on_frame(&rx(f, t), &mut self.out);
        for f in self.out.frames() {
            match f.id() {
                id if id == RobotDriveFb::ID => {
                    self.drive_fb = Some(RobotDriveFb::decode(f).unwrap().0)
                }
                id if id == RobotSteerFb::ID => {
                    self.steer_fb = Some(RobotSteerFb::decode(f).unwrap().0)
                }
                id if id == RobotPoseXy::ID => self.xy = Some(RobotPoseXy::decode(f).unwrap().0),
                id if id == RobotPoseAng::ID => self.ang = Some(RobotPoseAng::decode(f).unwrap().0),
                _ => panic!("unexpected frame {f:?}"),
            }
        }
        self.out.clear();
    }
    /// SYNC, then (optionally) both commands with fresh counters.
    fn cycle(&mut self, cmd: Option<(f64, f64)>, corrupt: bool) {
        let t = T0 + self.cycle * CYCLE_NS;
        self.deliver(
            Sync {
                sync_counter: (self.cycle % 240 + 1) as f64,
            }
            .encode(),
            t,
        );
        if let Some((w1, w2)) = cmd {
            let mut d = RobotDriveCmd {
                drive_enable: true,
                wheel_rate_cmd_radps: w1,
            }
            .encode(self.ctr);
            if corrupt {
                d.data_mut()[3] ^= 0x10;
            }
            let s = RobotSteerCmd {
                steer_enable: true,
                steer_rate_cmd_radps: w2,
            }
            .encode(self.ctr);
            self.ctr = (self.ctr + 1) % 16;
            self.deliver(d, t + 200_000);
            self.deliver(s, t + 210_000);
        }
        self.cycle += 1;
    }
}

#[test]
fn drives_move_the_car_as_83_says_and_the_watchdog_stops_them() {
    let mut h = H::new();
    // 2 s at ω_c1 = 10 rad/s (v = 1 m/s), no steering: x_c ≈ v (t − τ).
    for _ in 0..2000 {
        h.cycle(Some((10.0, 0.0)), false);
    }
    let p = h.w.pose();
    let t = 2.0 - 1e-3; // the first command lands in the first cycle
    let want = 1.0 * (t - 0.01 * (1.0 - (-t / 0.01f64).exp())) - 1.0 * 0.2e-3;
    assert!((p[0] - want).abs() < 2e-3, "x_c = {} vs {want}", p[0]);
    assert!(p[1].abs() < 1e-12 && p[2].abs() < 1e-12);
    let fb = h.drive_fb.unwrap();
    assert!((fb.wheel_rate_radps - 10.0).abs() < 0.01);
    // Encoder: counts of the wheel angle ≈ x_c / ρ_c.
    let counts_want = p[0] / 0.1 * 4096.0 / std::f64::consts::TAU;
    assert!(
        (fb.wheel_counts - counts_want).abs() < 10.0,
        "{} vs {counts_want}",
        fb.wheel_counts
    );
    assert!((h.xy.unwrap().pose_x_m - p[0]).abs() < 2e-3);
    assert!(!fb.drive_safe_state);
    // Steering: ω_c2 = 0.5 rad/s for 1 s → φ_c ≈ 0.5 rad, heading turns.
    for _ in 0..1000 {
        h.cycle(Some((10.0, 0.5)), false);
    }
    let phi = h.w.pose()[3];
    assert!((phi - 0.5 * (1.0 - 0.01)).abs() < 5e-3, "φ_c = {phi}");
    assert!(h.w.pose()[2] > 0.1);
    assert!((h.ang.unwrap().pose_steer_rad - phi).abs() < 1e-3);
    // A corrupted drive command: counted, not applied.
    let crc0 = h.w.stats().crc_errors;
    h.cycle(Some((0.0, 0.0)), true);
    assert_eq!(h.w.stats().crc_errors, crc0 + 1);
    // Silence: the watchdog trips after 5 SYNC periods and the drives stop.
    for _ in 0..300 {
        h.cycle(None, false);
    }
    assert!(h.w.stats().watchdog_trips >= 2, "{:?}", h.w.stats());
    assert!(h.drive_fb.unwrap().drive_safe_state && h.steer_fb.unwrap().steer_safe_state);
    assert!(h.drive_fb.unwrap().wheel_rate_radps.abs() < 1e-3);
}
