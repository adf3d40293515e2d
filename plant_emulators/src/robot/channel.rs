//! One command stream's E2E check and watchdog (the fin rig's policy, per
//! drive): a repeated counter rejects the frame, a jump is counted but the
//! fresh frame applied; the watchdog, armed by the first valid command, trips
//! (command forced to zero rate) after `watchdog_cycles` SYNC periods without
//! a valid command or `e2e_failure_limit` consecutive E2E failures, and
//! clears after `recovery_cycles` consecutive valid commands.

use drivers::protocol::e2e::{CounterCheck, CounterStatus};

use crate::fin_rig::{E2eFailure, RigEventKind, TripReason};

/// Limits shared by both drives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WatchdogLimits {
    /// SYNC periods without a valid command before the safe state.
    pub watchdog_cycles: u32,
    /// Consecutive E2E failures before the safe state.
    pub e2e_failure_limit: u32,
    /// Consecutive valid commands that end the safe state.
    pub recovery_cycles: u32,
}

/// The state of one command stream.
#[derive(Debug, Clone)]
pub struct Channel {
    lim: WatchdogLimits,
    counter: CounterCheck,
    armed: bool,
    tripped: bool,
    enabled: bool,
    value: f64,
    this_cycle: bool,
    missed: u32,
    e2e_streak: u32,
    recovery: u32,
}

impl Channel {
    /// Not armed, not enabled, command 0.
    pub fn new(lim: WatchdogLimits) -> Self {
        Channel {
            lim,
            counter: CounterCheck::new(),
            armed: false,
            tripped: false,
            enabled: false,
            value: 0.0,
            this_cycle: false,
            missed: 0,
            e2e_streak: 0,
            recovery: 0,
        }
    }

    /// The command to apply: the last valid value, or 0 in the safe state.
    pub fn command(&self) -> f64 {
        if self.safe_state() {
            0.0
        } else {
            self.value
        }
    }

    /// Not following the bus (tripped, never enabled, or enable off).
    pub fn safe_state(&self) -> bool {
        self.tripped || !self.enabled
    }

    /// At each SYNC: the event to record, if the watchdog trips now.
    pub fn on_sync(&mut self) -> Option<RigEventKind> {
        let mut ev = None;
        if self.armed {
            if self.this_cycle {
                self.missed = 0;
            } else {
                self.missed = self.missed.saturating_add(1);
                self.recovery = 0;
                if self.missed >= self.lim.watchdog_cycles && !self.tripped {
                    self.tripped = true;
                    ev = Some(RigEventKind::WatchdogTripped(TripReason::CommandTimeout));
                }
            }
        }
        self.this_cycle = false;
        ev
    }

    /// A frame that failed decoding: events to record (first failure, trip).
    pub fn on_failure(&mut self, what: E2eFailure) -> [Option<RigEventKind>; 2] {
        let first = (self.e2e_streak == 0).then_some(RigEventKind::E2eFailure(what));
        self.e2e_streak = self.e2e_streak.saturating_add(1);
        self.recovery = 0;
        let trip = if self.e2e_streak >= self.lim.e2e_failure_limit && !self.tripped {
            self.tripped = true;
            Some(RigEventKind::WatchdogTripped(TripReason::E2eFailures))
        } else {
            None
        };
        [first, trip]
    }

    /// A decoded frame with its counter: checks the counter, applies the
    /// command if fresh. Returns (applied, events).
    pub fn on_frame(
        &mut self,
        counter: u8,
        enable: bool,
        value: f64,
    ) -> (bool, [Option<RigEventKind>; 2]) {
        match self.counter.check(counter) {
            CounterStatus::Initial | CounterStatus::Ok => self.accept(enable, value, None),
            CounterStatus::Lost(n) => self.accept(
                enable,
                value,
                Some(RigEventKind::E2eFailure(E2eFailure::CounterLost(n))),
            ),
            CounterStatus::Repeated => (false, self.on_failure(E2eFailure::CounterRepeated)),
        }
    }

    fn accept(
        &mut self,
        enable: bool,
        value: f64,
        lost: Option<RigEventKind>,
    ) -> (bool, [Option<RigEventKind>; 2]) {
        self.e2e_streak = 0;
        self.armed = true;
        self.this_cycle = true;
        self.missed = 0;
        self.enabled = enable;
        self.value = if value.is_finite() { value } else { 0.0 };
        let mut cleared = None;
        if self.tripped {
            self.recovery += 1;
            if self.recovery >= self.lim.recovery_cycles {
                self.tripped = false;
                self.recovery = 0;
                cleared = Some(RigEventKind::WatchdogCleared);
            }
        }
        (true, [lost, cleared])
    }

    /// The time backstop: trips (returns true once) when armed and `overdue`.
    pub fn on_time_check(&mut self, overdue: bool) -> bool {
        if self.armed && !self.tripped && overdue {
            self.tripped = true;
            self.recovery = 0;
            return true;
        }
        false
    }

    /// Tripped?
    pub fn tripped(&self) -> bool {
        self.tripped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trips_on_silence_and_recovers_after_valid_commands() {
        let mut c = Channel::new(WatchdogLimits {
            watchdog_cycles: 3,
            e2e_failure_limit: 2,
            recovery_cycles: 2,
        });
        assert!(c.safe_state());
        assert!(c.on_frame(0, true, 5.0).0);
        assert_eq!(c.command(), 5.0);
        assert!(c.on_sync().is_none());
        assert!(c.on_sync().is_none());
        assert!(c.on_sync().is_none());
        assert!(matches!(
            c.on_sync(),
            Some(RigEventKind::WatchdogTripped(TripReason::CommandTimeout))
        ));
        assert_eq!(c.command(), 0.0);
        c.on_frame(1, true, 5.0);
        assert!(c.tripped());
        let (_, ev) = c.on_frame(2, true, 6.0);
        assert!(matches!(ev[1], Some(RigEventKind::WatchdogCleared)));
        assert_eq!(c.command(), 6.0);
        // A repeated counter is rejected and, twice in a row, trips.
        assert!(!c.on_frame(2, true, 7.0).0);
        let (_, ev) = c.on_frame(2, true, 7.0);
        assert!(matches!(
            ev[1],
            Some(RigEventKind::WatchdogTripped(TripReason::E2eFailures))
        ));
    }
}
