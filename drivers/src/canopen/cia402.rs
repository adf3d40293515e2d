//! The CiA 402 drive state machine (IEC 61800-7-201 §6.2, "PDS FSA"):
//! controlword 0x6040 in, statusword 0x6041 out.
//!
//! Pure logic, shared by the emulated drive (device side) and the master's
//! power-up sequence (bench side). Transition numbers are the standard's.

/// Controlword bit 7: fault reset (acts on its 0 → 1 edge).
pub const CW_FAULT_RESET: u16 = 1 << 7;
/// Controlword bit 8: halt.
pub const CW_HALT: u16 = 1 << 8;
/// Statusword bit 4: voltage enabled.
pub const SW_VOLTAGE_ENABLED: u16 = 1 << 4;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 1 << 7;
/// Statusword bit 9: remote (the controlword is obeyed).
pub const SW_REMOTE: u16 = 1 << 9;
/// Statusword bit 10: target reached.
pub const SW_TARGET_REACHED: u16 = 1 << 10;
/// Statusword bit 11: internal limit active.
pub const SW_INTERNAL_LIMIT: u16 = 1 << 11;
/// Statusword bit 12 in CSP/CSV: the drive follows the command value.
pub const SW_FOLLOWS_COMMAND: u16 = 1 << 12;
/// Statusword bit 13 in CSP: following error.
pub const SW_FOLLOWING_ERROR: u16 = 1 << 13;

/// The power drive system states (CiA 402 figure 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Low-level power on, self-test; drive function disabled.
    NotReadyToSwitchOn,
    /// Initialisation done; high voltage may not be applied.
    SwitchOnDisabled,
    /// High voltage may be applied; drive function disabled.
    ReadyToSwitchOn,
    /// High voltage applied; drive function disabled.
    SwitchedOn,
    /// Drive function enabled, power applied: the targets are followed.
    OperationEnabled,
    /// The quick stop function is being executed.
    QuickStopActive,
    /// A fault occurred; the fault reaction is being executed.
    FaultReactionActive,
    /// A fault occurred; drive function disabled.
    Fault,
}

impl State {
    /// The state bits of the statusword (bits 0–3, 5, 6).
    pub fn statusword_bits(self) -> u16 {
        match self {
            State::NotReadyToSwitchOn => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::ReadyToSwitchOn => 0x0021,
            State::SwitchedOn => 0x0023,
            State::OperationEnabled => 0x0027,
            State::QuickStopActive => 0x0007,
            State::FaultReactionActive => 0x000F,
            State::Fault => 0x0008,
        }
    }

    /// Decode the state from a statusword (CiA 402 table 30), `None` if the
    /// bits match no state.
    pub fn from_statusword(sw: u16) -> Option<State> {
        let s = match (sw & 0x4F, sw & 0x6F) {
            (0x00, _) => State::NotReadyToSwitchOn,
            (0x40, _) => State::SwitchOnDisabled,
            (0x0F, _) => State::FaultReactionActive,
            (0x08, _) => State::Fault,
            (_, 0x21) => State::ReadyToSwitchOn,
            (_, 0x23) => State::SwitchedOn,
            (_, 0x27) => State::OperationEnabled,
            (_, 0x07) => State::QuickStopActive,
            _ => return None,
        };
        Some(s)
    }

    /// Is power applied to the motor in this state?
    pub fn power_applied(self) -> bool {
        matches!(
            self,
            State::OperationEnabled | State::QuickStopActive | State::FaultReactionActive
        )
    }
}

/// A device control command encoded in the controlword (CiA 402 table 27).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// xxxx x110: transitions 2, 6, 8.
    Shutdown,
    /// xxxx 0111: transition 3 (and 5 from operation enabled).
    SwitchOn,
    /// xxxx 1111: transitions 3 + 4 from ready to switch on, 4, 16.
    SwitchOnEnable,
    /// xxxx xx0x: transitions 7, 9, 10, 12.
    DisableVoltage,
    /// xxxx x01x: transitions 7, 10, 11.
    QuickStop,
}

impl Command {
    /// Decode bits 0–3 of a controlword.
    pub fn from_controlword(cw: u16) -> Command {
        if cw & 0x02 == 0 {
            Command::DisableVoltage
        } else if cw & 0x04 == 0 {
            Command::QuickStop
        } else if cw & 0x01 == 0 {
            Command::Shutdown
        } else if cw & 0x08 == 0 {
            Command::SwitchOn
        } else {
            Command::SwitchOnEnable
        }
    }

    /// The controlword that gives this command (fault reset clear).
    pub fn controlword(self) -> u16 {
        match self {
            Command::Shutdown => 0x06,
            Command::SwitchOn => 0x07,
            Command::SwitchOnEnable => 0x0F,
            Command::DisableVoltage => 0x00,
            Command::QuickStop => 0x02,
        }
    }
}

/// The drive's state machine: feed it controlwords and device events.
#[derive(Debug, Clone, Copy)]
pub struct StateMachine {
    state: State,
    last_cw: u16,
}

impl Default for StateMachine {
    fn default() -> Self {
        Self::new()
    }
}

impl StateMachine {
    /// A drive after transitions 0 and 1: switch on disabled.
    pub fn new() -> Self {
        StateMachine {
            state: State::SwitchOnDisabled,
            last_cw: 0,
        }
    }

    /// The present state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Apply a controlword; returns the CiA 402 transition number taken, if any.
    pub fn on_controlword(&mut self, cw: u16) -> Option<u8> {
        let reset_edge = cw & CW_FAULT_RESET != 0 && self.last_cw & CW_FAULT_RESET == 0;
        self.last_cw = cw;
        if self.state == State::Fault {
            if reset_edge {
                self.state = State::SwitchOnDisabled;
                return Some(15);
            }
            return None;
        }
        if cw & CW_FAULT_RESET != 0 {
            // Bit 7 set outside Fault: the command bits are not evaluated.
            return None;
        }
        let cmd = Command::from_controlword(cw);
        use Command as C;
        use State as S;
        let (next, transition) = match (self.state, cmd) {
            (S::SwitchOnDisabled, C::Shutdown) => (S::ReadyToSwitchOn, 2),
            (S::ReadyToSwitchOn, C::SwitchOn) => (S::SwitchedOn, 3),
            (S::ReadyToSwitchOn, C::SwitchOnEnable) => (S::OperationEnabled, 4),
            (S::SwitchedOn, C::SwitchOnEnable) => (S::OperationEnabled, 4),
            (S::OperationEnabled, C::SwitchOn) => (S::SwitchedOn, 5),
            (S::SwitchedOn, C::Shutdown) => (S::ReadyToSwitchOn, 6),
            (S::ReadyToSwitchOn, C::DisableVoltage | C::QuickStop) => (S::SwitchOnDisabled, 7),
            (S::OperationEnabled, C::Shutdown) => (S::ReadyToSwitchOn, 8),
            (S::OperationEnabled, C::DisableVoltage) => (S::SwitchOnDisabled, 9),
            (S::SwitchedOn, C::DisableVoltage | C::QuickStop) => (S::SwitchOnDisabled, 10),
            (S::OperationEnabled, C::QuickStop) => (S::QuickStopActive, 11),
            (S::QuickStopActive, C::DisableVoltage) => (S::SwitchOnDisabled, 12),
            (S::QuickStopActive, C::SwitchOnEnable) => (S::OperationEnabled, 16),
            _ => return None,
        };
        self.state = next;
        Some(transition)
    }

    /// The quick stop ramp has brought the motor to rest (transition 12).
    pub fn quick_stop_complete(&mut self) -> Option<u8> {
        if self.state == State::QuickStopActive {
            self.state = State::SwitchOnDisabled;
            Some(12)
        } else {
            None
        }
    }

    /// A device fault (transition 13), from any state but the fault states.
    pub fn fault(&mut self) -> Option<u8> {
        match self.state {
            State::Fault | State::FaultReactionActive => None,
            _ => {
                self.state = State::FaultReactionActive;
                Some(13)
            }
        }
    }

    /// The fault reaction is done (transition 14).
    pub fn fault_reaction_complete(&mut self) -> Option<u8> {
        if self.state == State::FaultReactionActive {
            self.state = State::Fault;
            Some(14)
        } else {
            None
        }
    }

    /// The statusword: state bits plus voltage-enabled and remote, or'ed with `extra`.
    pub fn statusword(&self, extra: u16) -> u16 {
        let mut sw = self.state.statusword_bits() | SW_REMOTE | extra;
        if self.state != State::NotReadyToSwitchOn && self.state != State::SwitchOnDisabled {
            sw |= SW_VOLTAGE_ENABLED;
        }
        sw
    }
}

/// The master's next controlword on the way to operation enabled from a
/// drive in `state` (the power-up sequence: fault reset, shutdown, switch on,
/// enable operation). `None` once operation is enabled or while the drive
/// is busy in a transient state.
pub fn power_up_step(state: State, last_cw: u16) -> Option<u16> {
    match state {
        State::Fault => Some(if last_cw & CW_FAULT_RESET != 0 {
            0x0000
        } else {
            CW_FAULT_RESET
        }),
        State::SwitchOnDisabled => Some(Command::Shutdown.controlword()),
        State::ReadyToSwitchOn => Some(Command::SwitchOn.controlword()),
        State::SwitchedOn => Some(Command::SwitchOnEnable.controlword()),
        State::QuickStopActive => Some(Command::DisableVoltage.controlword()),
        State::OperationEnabled | State::NotReadyToSwitchOn | State::FaultReactionActive => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use State as S;

    fn at(state: State) -> StateMachine {
        StateMachine { state, last_cw: 0 }
    }

    /// CiA 402 table of transitions (figure 7): (from, controlword, to, number).
    #[test]
    fn transition_table_of_cia_402() {
        let table: &[(State, u16, State, u8)] = &[
            (S::SwitchOnDisabled, 0x06, S::ReadyToSwitchOn, 2),
            (S::ReadyToSwitchOn, 0x07, S::SwitchedOn, 3),
            (S::SwitchedOn, 0x0F, S::OperationEnabled, 4),
            (S::ReadyToSwitchOn, 0x0F, S::OperationEnabled, 4),
            (S::OperationEnabled, 0x07, S::SwitchedOn, 5),
            (S::SwitchedOn, 0x06, S::ReadyToSwitchOn, 6),
            (S::ReadyToSwitchOn, 0x00, S::SwitchOnDisabled, 7),
            (S::ReadyToSwitchOn, 0x02, S::SwitchOnDisabled, 7),
            (S::OperationEnabled, 0x06, S::ReadyToSwitchOn, 8),
            (S::OperationEnabled, 0x00, S::SwitchOnDisabled, 9),
            (S::SwitchedOn, 0x00, S::SwitchOnDisabled, 10),
            (S::SwitchedOn, 0x02, S::SwitchOnDisabled, 10),
            (S::OperationEnabled, 0x02, S::QuickStopActive, 11),
            (S::OperationEnabled, 0x0B, S::QuickStopActive, 11),
            (S::QuickStopActive, 0x00, S::SwitchOnDisabled, 12),
            (S::QuickStopActive, 0x0F, S::OperationEnabled, 16),
            (S::Fault, 0x80, S::SwitchOnDisabled, 15),
        ];
        for &(from, cw, to, n) in table {
            let mut m = at(from);
            assert_eq!(m.on_controlword(cw), Some(n), "{from:?} cw {cw:#06x}");
            assert_eq!(m.state(), to, "{from:?} cw {cw:#06x}");
            // The statusword names the new state.
            assert_eq!(State::from_statusword(m.statusword(0)), Some(to));
        }
    }

    #[test]
    fn commands_that_do_not_apply_leave_the_state() {
        for (from, cw) in [
            (S::SwitchOnDisabled, 0x07),
            (S::SwitchOnDisabled, 0x0F),
            (S::Fault, 0x06),
            (S::Fault, 0x0F),
            (S::OperationEnabled, 0x0F),
        ] {
            let mut m = at(from);
            assert_eq!(m.on_controlword(cw), None);
            assert_eq!(m.state(), from);
        }
    }

    #[test]
    fn fault_reset_acts_on_the_rising_edge_only() {
        let mut m = at(S::OperationEnabled);
        assert_eq!(m.fault(), Some(13));
        assert_eq!(m.state(), S::FaultReactionActive);
        assert_eq!(m.fault(), None);
        assert_eq!(m.fault_reaction_complete(), Some(14));
        assert_eq!(m.state(), S::Fault);
        m.last_cw = CW_FAULT_RESET; // bit 7 held high since before the fault
        assert_eq!(m.on_controlword(0x80), None);
        assert_eq!(m.on_controlword(0x00), None);
        assert_eq!(m.on_controlword(0x80), Some(15));
        assert_eq!(m.state(), S::SwitchOnDisabled);
    }

    #[test]
    fn quick_stop_ends_in_switch_on_disabled() {
        let mut m = at(S::OperationEnabled);
        m.on_controlword(0x02);
        assert!(m.state().power_applied());
        assert_eq!(m.quick_stop_complete(), Some(12));
        assert_eq!(m.state(), S::SwitchOnDisabled);
    }

    #[test]
    fn statusword_decoding_matches_table_30() {
        assert_eq!(State::from_statusword(0x0250), Some(S::SwitchOnDisabled));
        assert_eq!(State::from_statusword(0x0231), Some(S::ReadyToSwitchOn));
        assert_eq!(State::from_statusword(0x0233), Some(S::SwitchedOn));
        assert_eq!(State::from_statusword(0x1637), Some(S::OperationEnabled));
        assert_eq!(State::from_statusword(0x0217), Some(S::QuickStopActive));
        assert_eq!(State::from_statusword(0x021F), Some(S::FaultReactionActive));
        assert_eq!(State::from_statusword(0x0218), Some(S::Fault));
        assert_eq!(State::from_statusword(0x0201), None);
    }

    #[test]
    fn power_up_sequence_reaches_operation_enabled_from_fault() {
        let mut m = at(S::Fault);
        let mut cw = 0u16;
        for _ in 0..10 {
            match power_up_step(m.state(), cw) {
                Some(next) => {
                    cw = next;
                    m.on_controlword(cw);
                }
                None => break,
            }
        }
        assert_eq!(m.state(), S::OperationEnabled);
    }
}
