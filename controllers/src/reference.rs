//! Reference profiles from the scenario's `[reference]` table.
//!
//! A profile is a list of segments, each starting at its `t_s` (strictly
//! increasing) and lasting until the next one starts:
//!
//! ```toml
//! [[reference.segments]]
//! kind = "step"            # r(t) = value_rad
//! t_s = 0.5
//! value_rad = 0.1
//!
//! [[reference.segments]]
//! kind = "chirp"           # linear chirp, then offset_rad after duration_s
//! t_s = 3.0
//! duration_s = 4.5
//! f0_hz = 0.5
//! f1_hz = 10.0
//! amplitude_rad = 0.08
//! offset_rad = 0.0         # optional, default 0
//!
//! [[reference.segments]]
//! kind = "hold"            # keeps the value the profile had just before t_s
//! t_s = 6.0
//! ```
//!
//! Before the first segment the reference is 0. The chirp, with τ = t − t_s
//! and T = `duration_s`, is
//!
//! ```text
//! r(τ) = offset + A sin φ(τ),   φ(τ) = 2π (f0 τ + (f1 − f0) τ² / (2T)),   0 ≤ τ ≤ T
//! ```
//!
//! so its instantaneous frequency φ'(τ)/2π = f0 + (f1 − f0) τ/T sweeps
//! linearly from f0 to f1; after τ = T it is `offset`.
//!
//! The segments are checked and prepared when the profile is built (a
//! deserialised [`Profile`] is already validated); [`Profile::value`] is a
//! binary search and a formula, and never allocates.

use std::f64::consts::PI;

use serde::Deserialize;
use thiserror::Error;

/// One segment as written in the scenario.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// Jump to `value_rad` at `t_s`.
    Step {
        /// Start, s.
        t_s: f64,
        /// Reference from then on, rad (or the reference's own unit, e.g.
        /// g for the autopilot's normal acceleration: `value_g` is an alias).
        #[serde(alias = "value_g")]
        value_rad: f64,
    },
    /// A linear chirp from `t_s` for `duration_s`, then `offset_rad`.
    Chirp {
        /// Start, s.
        t_s: f64,
        /// Sweep length T, s.
        duration_s: f64,
        /// Start frequency f0, Hz.
        f0_hz: f64,
        /// End frequency f1, Hz.
        f1_hz: f64,
        /// Amplitude A, rad.
        amplitude_rad: f64,
        /// Centre value, rad. Default 0.
        #[serde(default)]
        offset_rad: f64,
    },
    /// Keep the value the profile had just before `t_s`.
    Hold {
        /// Start, s.
        t_s: f64,
    },
}

impl Segment {
    /// Start time, s.
    pub fn t_s(&self) -> f64 {
        match *self {
            Segment::Step { t_s, .. } | Segment::Chirp { t_s, .. } | Segment::Hold { t_s } => t_s,
        }
    }
    /// The `kind` string.
    pub fn kind(&self) -> &'static str {
        match self {
            Segment::Step { .. } => "step",
            Segment::Chirp { .. } => "chirp",
            Segment::Hold { .. } => "hold",
        }
    }
}

/// Why a profile was rejected: the segment (0-based, in file order), its kind and the field.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("reference segment {index} ({kind}): {field} = {value}: {reason}")]
pub struct ProfileError {
    /// Index in `segments`, from 0.
    pub index: usize,
    /// The segment's kind.
    pub kind: &'static str,
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub reason: &'static str,
}

/// The serialised form: `{ segments = [...] }`.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// The segments, in time order.
    #[serde(default)]
    pub segments: Vec<Segment>,
}

/// A prepared segment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Constant(f64),
    Chirp {
        duration_s: f64,
        f0_hz: f64,
        k_hz_per_s: f64,
        amplitude_rad: f64,
        offset_rad: f64,
    },
}

/// A validated reference profile; see the module doc.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "ProfileSpec")]
pub struct Profile {
    segments: Vec<Segment>,
    starts: Vec<f64>,
    shapes: Vec<Shape>,
}

impl Default for Profile {
    /// The empty profile: r(t) = 0.
    fn default() -> Self {
        Profile {
            segments: Vec::new(),
            starts: Vec::new(),
            shapes: Vec::new(),
        }
    }
}

impl TryFrom<ProfileSpec> for Profile {
    type Error = ProfileError;
    fn try_from(spec: ProfileSpec) -> Result<Self, ProfileError> {
        Profile::new(spec.segments)
    }
}

fn eval(shape: &Shape, tau_s: f64) -> f64 {
    match *shape {
        Shape::Constant(v) => v,
        Shape::Chirp {
            duration_s,
            f0_hz,
            k_hz_per_s,
            amplitude_rad,
            offset_rad,
        } => {
            if tau_s > duration_s {
                offset_rad
            } else {
                let phase = 2.0 * PI * (f0_hz * tau_s + 0.5 * k_hz_per_s * tau_s * tau_s);
                offset_rad + amplitude_rad * phase.sin()
            }
        }
    }
}

impl Profile {
    /// Check and prepare `segments`; the error names the segment and field.
    pub fn new(segments: Vec<Segment>) -> Result<Self, ProfileError> {
        let mut starts = Vec::with_capacity(segments.len());
        let mut shapes: Vec<Shape> = Vec::with_capacity(segments.len());
        for (index, seg) in segments.iter().enumerate() {
            let kind = seg.kind();
            let err = |field, value, reason| ProfileError {
                index,
                kind,
                field,
                value,
                reason,
            };
            let check = |ok: bool, field, value, reason| {
                if ok {
                    Ok(())
                } else {
                    Err(err(field, value, reason))
                }
            };
            let t = seg.t_s();
            check(
                t.is_finite() && t >= 0.0,
                "t_s",
                t,
                "must be finite and >= 0",
            )?;
            if let Some(&prev) = starts.last() {
                check(
                    t > prev,
                    "t_s",
                    t,
                    "must be later than the previous segment's t_s",
                )?;
            }
            let shape = match *seg {
                Segment::Step { value_rad, .. } => {
                    check(
                        value_rad.is_finite(),
                        "value_rad",
                        value_rad,
                        "must be finite",
                    )?;
                    Shape::Constant(value_rad)
                }
                Segment::Hold { .. } => {
                    let before = match (shapes.last(), starts.last()) {
                        (Some(s), Some(&t0)) => eval(s, t - t0),
                        _ => 0.0,
                    };
                    Shape::Constant(before)
                }
                Segment::Chirp {
                    duration_s,
                    f0_hz,
                    f1_hz,
                    amplitude_rad,
                    offset_rad,
                    ..
                } => {
                    check(
                        duration_s.is_finite() && duration_s > 0.0,
                        "duration_s",
                        duration_s,
                        "must be finite and > 0",
                    )?;
                    check(
                        f0_hz.is_finite() && f0_hz >= 0.0,
                        "f0_hz",
                        f0_hz,
                        "must be finite and >= 0",
                    )?;
                    check(
                        f1_hz.is_finite() && f1_hz >= 0.0,
                        "f1_hz",
                        f1_hz,
                        "must be finite and >= 0",
                    )?;
                    check(
                        amplitude_rad.is_finite(),
                        "amplitude_rad",
                        amplitude_rad,
                        "must be finite",
                    )?;
                    check(
                        offset_rad.is_finite(),
                        "offset_rad",
                        offset_rad,
                        "must be finite",
                    )?;
                    Shape::Chirp {
                        duration_s,
                        f0_hz,
                        k_hz_per_s: (f1_hz - f0_hz) / duration_s,
                        amplitude_rad,
                        offset_rad,
                    }
                }
            };
            starts.push(t);
            shapes.push(shape);
        }
        Ok(Profile {
            segments,
            starts,
            shapes,
        })
    }

    /// The segments as given.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The reference at `t_s`, rad. Never allocates.
    pub fn value(&self, t_s: f64) -> f64 {
        let i = self.starts.partition_point(|&s| s <= t_s);
        if i == 0 {
            return 0.0;
        }
        eval(&self.shapes[i - 1], t_s - self.starts[i - 1])
    }

    /// When the last segment's own change ends, s: the last start, or the
    /// end of a final chirp (0 for an empty profile).
    pub fn end_s(&self) -> f64 {
        match (self.shapes.last(), self.starts.last()) {
            (Some(Shape::Chirp { duration_s, .. }), Some(&t)) => t + duration_s,
            (_, Some(&t)) => t,
            _ => 0.0,
        }
    }
}
