//! [`FaultSpec`]: one fault as the command line (`KIND:PARAMS[@START_S[+DURATION_S]]`)
//! or a scenario's `[[faults]]` table states it.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// What a fault does. Names as on the command line (`wrong-dlc`, `bus-off`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// Lose frames: with probability `p`, or `burst` consecutive matching frames.
    Drop,
    /// Hold frames for `cycles` periods or `us` µs.
    Delay,
    /// Send (or deliver) a matching frame twice.
    Duplicate,
    /// Swap a matching frame with the next matching one.
    Reorder,
    /// Flip one payload bit (after the CAN CRC: only the E2E CRC can see it).
    Corrupt,
    /// Change the payload length to `len`.
    WrongDlc,
    /// Repeat the previous frame of that ID instead of the new one.
    Stale,
    /// Flood the bus with frames of `id` at `load` of the bus capacity.
    Babble,
    /// This side sends nothing during the window.
    Silent,
    /// This side is down (sends and receives nothing) for the window, then
    /// asks its host to re-create it ([`super::FaultLayer::take_restart_request`]).
    Restart,
    /// This side's controller goes bus-off.
    BusOff,
    /// The controller's host does not keep time: a cycle's sleep to its
    /// deadline returns `us` µs late (with probability `p` per cycle), as a
    /// descheduled real-time thread would. Acts on no frame.
    Stall,
}

impl FaultKind {
    /// Every kind, in the order of the docs.
    pub const ALL: [FaultKind; 12] = [
        FaultKind::Drop,
        FaultKind::Delay,
        FaultKind::Duplicate,
        FaultKind::Reorder,
        FaultKind::Corrupt,
        FaultKind::WrongDlc,
        FaultKind::Stale,
        FaultKind::Babble,
        FaultKind::Silent,
        FaultKind::Restart,
        FaultKind::BusOff,
        FaultKind::Stall,
    ];

    /// The name on the command line and in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Drop => "drop",
            FaultKind::Delay => "delay",
            FaultKind::Duplicate => "duplicate",
            FaultKind::Reorder => "reorder",
            FaultKind::Corrupt => "corrupt",
            FaultKind::WrongDlc => "wrong-dlc",
            FaultKind::Stale => "stale",
            FaultKind::Babble => "babble",
            FaultKind::Silent => "silent",
            FaultKind::Restart => "restart",
            FaultKind::BusOff => "bus-off",
            FaultKind::Stall => "stall",
        }
    }

    /// Parameters this kind takes besides the window.
    fn allowed(self) -> &'static [&'static str] {
        match self {
            FaultKind::Drop => &["p", "burst", "id", "dir", "side"],
            FaultKind::Delay => &["cycles", "us", "id", "dir", "side"],
            FaultKind::Duplicate | FaultKind::Reorder | FaultKind::Corrupt | FaultKind::Stale => {
                &["p", "id", "dir", "side"]
            }
            FaultKind::WrongDlc => &["p", "len", "id", "dir", "side"],
            FaultKind::Babble => &["id", "load", "len", "side"],
            FaultKind::Silent => &["id", "side"],
            FaultKind::Restart | FaultKind::BusOff => &["side"],
            FaultKind::Stall => &["us", "p"],
        }
    }

    /// Which side the fault sits on when `side=` is not given: the emulators
    /// for `silent`, `restart` and `babble`, the controller for all others.
    pub fn default_side(self) -> Side {
        match self {
            FaultKind::Silent | FaultKind::Restart | FaultKind::Babble => Side::Emulators,
            _ => Side::Controller,
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for FaultKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        FaultKind::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = FaultKind::ALL.iter().map(|k| k.name()).collect();
                format!("unknown fault kind '{s}' (kinds: {})", names.join(", "))
            })
    }
}

/// Which frames of a port a fault acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Frames this side sends.
    Tx,
    /// Frames this side receives.
    Rx,
    /// Both.
    #[default]
    Both,
}

impl Direction {
    /// Acts on sent frames?
    pub fn tx(self) -> bool {
        matches!(self, Direction::Tx | Direction::Both)
    }
    /// Acts on received frames?
    pub fn rx(self) -> bool {
        matches!(self, Direction::Rx | Direction::Both)
    }
    /// The direction as the peer sees it (tx ↔ rx).
    pub fn mirrored(self) -> Direction {
        match self {
            Direction::Tx => Direction::Rx,
            Direction::Rx => Direction::Tx,
            Direction::Both => Direction::Both,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Direction::Tx => "tx",
            Direction::Rx => "rx",
            Direction::Both => "both",
        }
    }
}

/// Which node's port a fault sits on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The controller's port.
    Controller,
    /// The emulators' port.
    Emulators,
}

impl Side {
    /// The other side.
    pub fn other(self) -> Side {
        match self {
            Side::Controller => Side::Emulators,
            Side::Emulators => Side::Controller,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Side::Controller => "controller",
            Side::Emulators => "emulators",
        }
    }
}

/// A fault specification that cannot be used, naming the offending part.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("fault '{input}': '{part}': {reason}")]
pub struct FaultSpecError {
    /// The whole specification (or `kind = …` for a table).
    pub input: String,
    /// The offending token.
    pub part: String,
    /// What is wrong with it.
    pub reason: String,
}

/// One fault: kind, parameters and window.
///
/// Parsed from `KIND[:K=V,…][@START_S[+DURATION_S]]` ([`FromStr`]) or
/// deserialised from a table with the same names (`kind = "drop"`, `p = 0.01`,
/// `start_s = 2.0`, `duration_s = 1.0`; `probability` and `delay_us` are
/// accepted as aliases of `p` and `us`). Both check the same rules
/// ([`FaultSpec::validate`]). Times are on the run's axis (t = 0 at the first
/// cycle); [`super::FaultLayerConfig::t0_ns`] places that on the bus clock.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FaultTable", into = "FaultTable")]
pub struct FaultSpec {
    /// What it does.
    pub kind: FaultKind,
    /// Probability per matching frame, 0..=1 (default 1; with `burst`: the
    /// chance that a frame starts a burst, default: one burst at the start).
    pub p: Option<f64>,
    /// `drop`: lose this many consecutive matching frames per burst.
    pub burst: Option<u32>,
    /// `delay`: hold for this many cycle periods.
    pub cycles: Option<u32>,
    /// `delay`: hold for this many µs.
    pub us: Option<u64>,
    /// Only frames with this CAN ID; for `babble`, the ID it floods (default 0x000).
    pub id: Option<u32>,
    /// `wrong-dlc`: the new payload length (default: one byte shorter, or 1
    /// for an empty frame); `babble`: the payload length (default 8).
    pub len: Option<u8>,
    /// `babble`: share of the bus capacity, 0 < load ≤ 1 (default 1).
    pub load: Option<f64>,
    /// Which frames (default both directions).
    pub dir: Option<Direction>,
    /// Which side's port ([`FaultKind::default_side`] when absent).
    pub side: Option<Side>,
    /// Start, s on the run's axis (default 0).
    pub start_s: f64,
    /// Length of the window, s (default: forever; `restart`: 0.1 s).
    pub duration_s: Option<f64>,
}

/// `restart`'s down time when no duration is given, s.
pub const DEFAULT_RESTART_S: f64 = 0.1;

/// The table form of a [`FaultSpec`] (scenario files).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultTable {
    kind: FaultKind,
    #[serde(
        default,
        alias = "probability",
        skip_serializing_if = "Option::is_none"
    )]
    p: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    burst: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cycles: Option<u32>,
    #[serde(default, alias = "delay_us", skip_serializing_if = "Option::is_none")]
    us: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    id: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    len: Option<u8>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    load: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    dir: Option<Direction>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    side: Option<Side>,
    #[serde(default)]
    start_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    duration_s: Option<f64>,
}

impl TryFrom<FaultTable> for FaultSpec {
    type Error = FaultSpecError;
    fn try_from(t: FaultTable) -> Result<Self, FaultSpecError> {
        let spec = FaultSpec {
            kind: t.kind,
            p: t.p,
            burst: t.burst,
            cycles: t.cycles,
            us: t.us,
            id: t.id,
            len: t.len,
            load: t.load,
            dir: t.dir,
            side: t.side,
            start_s: t.start_s,
            duration_s: t.duration_s,
        };
        spec.validate()?;
        Ok(spec)
    }
}

impl From<FaultSpec> for FaultTable {
    fn from(s: FaultSpec) -> Self {
        FaultTable {
            kind: s.kind,
            p: s.p,
            burst: s.burst,
            cycles: s.cycles,
            us: s.us,
            id: s.id,
            len: s.len,
            load: s.load,
            dir: s.dir,
            side: s.side,
            start_s: s.start_s,
            duration_s: s.duration_s,
        }
    }
}

impl FaultSpec {
    /// A fault of `kind` with no parameters, from t = 0, forever.
    pub fn new(kind: FaultKind) -> Self {
        FaultSpec {
            kind,
            p: None,
            burst: None,
            cycles: None,
            us: None,
            id: None,
            len: None,
            load: None,
            dir: None,
            side: None,
            start_s: 0.0,
            duration_s: None,
        }
    }

    /// The side it sits on (given or [`FaultKind::default_side`]).
    pub fn side(&self) -> Side {
        self.side.unwrap_or(self.kind.default_side())
    }

    /// The frames it acts on: `silent` and `babble` act on sending, `restart`
    /// and `bus-off` on both, the others as `dir=` says (default both).
    pub fn dir(&self) -> Direction {
        match self.kind {
            FaultKind::Silent | FaultKind::Babble => Direction::Tx,
            FaultKind::Restart | FaultKind::BusOff => Direction::Both,
            _ => self.dir.unwrap_or_default(),
        }
    }

    /// Probability per matching frame (default 1).
    pub fn probability(&self) -> f64 {
        self.p.unwrap_or(1.0)
    }

    /// The window's length, s (`restart` defaults to [`DEFAULT_RESTART_S`]).
    pub fn window_s(&self) -> Option<f64> {
        match (self.kind, self.duration_s) {
            (FaultKind::Restart, None) => Some(DEFAULT_RESTART_S),
            (_, d) => d,
        }
    }

    /// Check every rule the parser checks (for specs built in code or read
    /// from a table).
    pub fn validate(&self) -> Result<(), FaultSpecError> {
        let err = |part: String, reason: &str| FaultSpecError {
            input: self.to_string(),
            part,
            reason: reason.to_string(),
        };
        let allowed = self.kind.allowed();
        let given: [(&str, bool); 9] = [
            ("p", self.p.is_some()),
            ("burst", self.burst.is_some()),
            ("cycles", self.cycles.is_some()),
            ("us", self.us.is_some()),
            ("id", self.id.is_some()),
            ("len", self.len.is_some()),
            ("load", self.load.is_some()),
            ("dir", self.dir.is_some()),
            ("side", self.side.is_some()),
        ];
        for (name, set) in given {
            if set && !allowed.contains(&name) {
                return Err(err(
                    name.to_string(),
                    &format!(
                        "'{}' takes no '{name}' (it takes: {})",
                        self.kind,
                        allowed.join(", ")
                    ),
                ));
            }
        }
        if let Some(p) = self.p {
            if !(0.0..=1.0).contains(&p) {
                return Err(err(format!("p={p}"), "probability must be in 0..=1"));
            }
        }
        if self.burst == Some(0) {
            return Err(err("burst=0".into(), "a burst is at least 1 frame"));
        }
        if self.kind == FaultKind::Delay {
            match (self.cycles, self.us) {
                (None, None) => {
                    return Err(err("delay".into(), "needs cycles=N or us=N"));
                }
                (Some(_), Some(_)) => {
                    return Err(err("us".into(), "give cycles=N or us=N, not both"));
                }
                (Some(0), _) | (_, Some(0)) => {
                    return Err(err("delay".into(), "a delay of 0 does nothing"));
                }
                _ => {}
            }
        }
        if self.kind == FaultKind::Stall && self.us.is_none_or(|us| us == 0) {
            return Err(err(
                "stall".into(),
                "needs us=N (N > 0): how late the cycle wakes",
            ));
        }
        if let Some(id) = self.id {
            if id > crate::frame::MAX_EXTENDED_ID {
                return Err(err(format!("id=0x{id:X}"), "does not fit in 29 bits"));
            }
        }
        if let Some(len) = self.len {
            if usize::from(len) > crate::frame::MAX_DATA_LEN {
                return Err(err(format!("len={len}"), "longer than 64 bytes"));
            }
        }
        if let Some(load) = self.load {
            if !(load > 0.0 && load <= 1.0) {
                return Err(err(format!("load={load}"), "must be in (0, 1]"));
            }
        }
        if !(self.start_s >= 0.0 && self.start_s.is_finite()) {
            return Err(err(
                format!("@{}", self.start_s),
                "start must be a finite number of seconds ≥ 0",
            ));
        }
        if let Some(d) = self.duration_s {
            if !(d > 0.0 && d.is_finite()) {
                return Err(err(
                    format!("+{d}"),
                    "duration must be a finite number of seconds > 0",
                ));
            }
        }
        Ok(())
    }
}

fn parse_num<T: FromStr>(v: &str) -> Option<T> {
    v.parse().ok()
}

fn parse_id(v: &str) -> Option<u32> {
    match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16).ok(),
        None => v.parse().ok(),
    }
}

impl FromStr for FaultSpec {
    type Err = FaultSpecError;

    /// `KIND[:K=V,…][@START_S[+DURATION_S]]`, e.g. `drop:p=0.01`,
    /// `delay:cycles=1@1+2`, `corrupt:p=0.01,id=0x182`, `bus-off@3`.
    fn from_str(input: &str) -> Result<Self, FaultSpecError> {
        let err = |part: &str, reason: String| FaultSpecError {
            input: input.to_string(),
            part: part.to_string(),
            reason,
        };
        let input_t = input.trim();
        let (head, window) = match input_t.split_once('@') {
            Some((h, w)) => (h, Some(w)),
            None => (input_t, None),
        };
        let (kind_s, params) = match head.split_once(':') {
            Some((k, p)) => (k, Some(p)),
            None => (head, None),
        };
        let kind: FaultKind = kind_s.trim().parse().map_err(|e| err(kind_s, e))?;
        let mut spec = FaultSpec::new(kind);
        if let Some(params) = params {
            for tok in params.split(',') {
                let tok = tok.trim();
                if tok.is_empty() {
                    return Err(err(params, "empty parameter".into()));
                }
                let Some((k, v)) = tok.split_once('=') else {
                    return Err(err(tok, "expected NAME=VALUE".into()));
                };
                let (k, v) = (k.trim(), v.trim());
                let bad = |what: &str| err(tok, format!("'{v}' is not {what}"));
                let dup = match k {
                    "p" => spec
                        .p
                        .replace(parse_num(v).ok_or_else(|| bad("a number"))?)
                        .is_some(),
                    "burst" => spec
                        .burst
                        .replace(parse_num(v).ok_or_else(|| bad("a frame count"))?)
                        .is_some(),
                    "cycles" => spec
                        .cycles
                        .replace(parse_num(v).ok_or_else(|| bad("a cycle count"))?)
                        .is_some(),
                    "us" => spec
                        .us
                        .replace(parse_num(v).ok_or_else(|| bad("a whole number of µs"))?)
                        .is_some(),
                    "id" => spec
                        .id
                        .replace(parse_id(v).ok_or_else(|| bad("a CAN ID (decimal or 0x hex)"))?)
                        .is_some(),
                    "len" => spec
                        .len
                        .replace(parse_num(v).ok_or_else(|| bad("a length in bytes"))?)
                        .is_some(),
                    "load" => spec
                        .load
                        .replace(parse_num(v).ok_or_else(|| bad("a number"))?)
                        .is_some(),
                    "dir" => {
                        let d = match v {
                            "tx" => Direction::Tx,
                            "rx" => Direction::Rx,
                            "both" => Direction::Both,
                            _ => return Err(bad("tx, rx or both")),
                        };
                        spec.dir.replace(d).is_some()
                    }
                    "side" => {
                        let s = match v {
                            "controller" => Side::Controller,
                            "emulators" | "emulator" => Side::Emulators,
                            _ => return Err(bad("controller or emulators")),
                        };
                        spec.side.replace(s).is_some()
                    }
                    _ => {
                        return Err(err(
                            tok,
                            format!(
                                "unknown parameter '{k}' ('{kind}' takes: {})",
                                kind.allowed().join(", ")
                            ),
                        ))
                    }
                };
                if dup {
                    return Err(err(tok, format!("'{k}' given twice")));
                }
            }
        }
        if let Some(w) = window {
            let (start, dur) = match w.split_once('+') {
                Some((s, d)) => (s, Some(d)),
                None => (w, None),
            };
            spec.start_s = start.trim().parse().map_err(|_| {
                err(
                    &format!("@{start}"),
                    "start is not a number of seconds".into(),
                )
            })?;
            if let Some(d) = dur {
                spec.duration_s = Some(d.trim().parse().map_err(|_| {
                    err(
                        &format!("+{d}"),
                        "duration is not a number of seconds".into(),
                    )
                })?);
            }
        }
        spec.validate().map_err(|e| FaultSpecError {
            input: input.to_string(),
            ..e
        })?;
        Ok(spec)
    }
}

impl fmt::Display for FaultSpec {
    /// The canonical command-line form (parses back to the same spec).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.kind.name())?;
        let mut sep = ':';
        let mut put = |f: &mut fmt::Formatter<'_>, s: fmt::Arguments<'_>| -> fmt::Result {
            write!(f, "{sep}{s}")?;
            sep = ',';
            Ok(())
        };
        if let Some(v) = self.p {
            put(f, format_args!("p={v}"))?;
        }
        if let Some(v) = self.burst {
            put(f, format_args!("burst={v}"))?;
        }
        if let Some(v) = self.cycles {
            put(f, format_args!("cycles={v}"))?;
        }
        if let Some(v) = self.us {
            put(f, format_args!("us={v}"))?;
        }
        if let Some(v) = self.id {
            put(f, format_args!("id=0x{v:03X}"))?;
        }
        if let Some(v) = self.len {
            put(f, format_args!("len={v}"))?;
        }
        if let Some(v) = self.load {
            put(f, format_args!("load={v}"))?;
        }
        if let Some(v) = self.dir {
            put(f, format_args!("dir={}", v.name()))?;
        }
        if let Some(v) = self.side {
            put(f, format_args!("side={}", v.name()))?;
        }
        if self.start_s != 0.0 || self.duration_s.is_some() {
            write!(f, "@{}", self.start_s)?;
            if let Some(d) = self.duration_s {
                write!(f, "+{d}")?;
            }
        }
        Ok(())
    }
}
