//! A sweep resolved against its scenario: every key checked, every axis
//! enumerated, and each point's parameters computed from the sweep seed and
//! the point's index alone.

use super::file::{LoadedSweep, ParamDecl, RandomDecl};
use super::SweepError;
use crate::run::BusChoice;
use crate::scenario::LoadedScenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;

/// Keys that are run options (`bench run`'s flags), not paths into the scenario file.
pub const RUN_OPTIONS: &[&str] = &["rho_hz", "controller", "fault", "bus"];
/// Keys of the sweep itself that `--set` may override.
pub const SWEEP_KEYS: &[&str] = &["draws", "draw_seed"];
/// Largest number of points a sweep may have.
pub const MAX_POINTS: usize = 1_000_000;

/// How a parameter's values are produced.
#[derive(Debug, Clone)]
pub enum Source {
    /// A grid or list: one value per position on its axis.
    Axis(Vec<toml::Value>),
    /// A seeded random draw per draw index.
    Random(Dist),
}

/// A random distribution, resolved (relative ones against the scenario's value).
#[derive(Debug, Clone, Copy)]
pub enum Dist {
    /// Uniform in [lo, hi), in the parameter's unit.
    Uniform { lo: f64, hi: f64 },
    /// Normal (mean, standard deviation), in the parameter's unit.
    Normal { mean: f64, sd: f64 },
}

/// One varied parameter.
#[derive(Debug, Clone)]
pub struct Param {
    /// The key (dotted scenario path or run option).
    pub key: String,
    /// Its values.
    pub source: Source,
}

impl Param {
    /// Random (drawn per point) rather than on a grid or list?
    pub fn is_random(&self) -> bool {
        matches!(self.source, Source::Random(_))
    }
}

/// Run options of one point (`bench run`'s flags).
#[derive(Debug, Clone, Default)]
pub struct RunOpts {
    /// `--rho-hz` (MIVIDA LPV scenarios), Hz.
    pub rho_hz: Option<f64>,
    /// `--controller` (MIVIDA LPV scenarios).
    pub controller: Option<String>,
    /// `--fault`, in order.
    pub faults: Vec<drivers::fault::FaultSpec>,
    /// `--bus` (default: the simulated bus, in virtual time).
    pub bus: Option<BusChoice>,
}

/// One point ready to run.
#[derive(Debug, Clone)]
pub struct PointSetup {
    /// Point index.
    pub index: usize,
    /// The varied parameters' values at this point, in declaration order.
    pub params: Vec<(String, toml::Value)>,
    /// The scenario text with every override applied.
    pub scenario_text: String,
    /// Run options.
    pub run: RunOpts,
}

/// A sweep resolved against its scenario.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sweep file.
    pub sweep: LoadedSweep,
    /// The scenario as loaded (before overrides).
    pub scenario: LoadedScenario,
    base: toml::Table,
    /// Values fixed for every point: the sweep's `[set]`, then `--set`.
    pub fixed: Vec<(String, toml::Value)>,
    /// The `--set KEY=VALUE` pairs as given (to rebuild a point's command).
    pub cli_sets: Vec<(String, String)>,
    /// The varied parameters, in declaration order.
    pub params: Vec<Param>,
    /// Random draws (0 when no parameter is random).
    pub draws: usize,
    /// Seed of the random draws.
    pub draw_seed: u64,
    /// Number of points.
    pub n_points: usize,
}

fn type_name(v: &toml::Value) -> &'static str {
    v.type_str()
}

/// Parse `--set` text: a TOML value (`2`, `1.5`, `true`, `"x"`, `[1, 2]`), else a bare string.
pub fn parse_value(raw: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()))
}

/// Split `KEY=VALUE`.
pub fn parse_set(s: &str) -> Result<(String, String), SweepError> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.to_string())),
        _ => Err(SweepError::Input(format!(
            "--set {s}: expected KEY=VALUE (e.g. --set draws=16)"
        ))),
    }
}

fn as_f64(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The scenario value at a dotted path, or an error naming the valid keys at
/// the level where the path left the file.
fn lookup<'a>(
    base: &'a toml::Table,
    key: &str,
    sc: &LoadedScenario,
    lpv: bool,
) -> Result<&'a toml::Value, SweepError> {
    let segs: Vec<&str> = key.split('.').collect();
    let mut cur: Option<&toml::Value> = None;
    for (i, seg) in segs.iter().enumerate() {
        let at = segs[..i].join(".");
        let level = if at.is_empty() {
            "the scenario's top level".to_string()
        } else {
            format!("`{at}`")
        };
        let next = match cur {
            None => {
                let v = base.get(*seg);
                if v.is_none() {
                    let mut valid: Vec<String> = base.keys().cloned().collect();
                    valid.extend(
                        RUN_OPTIONS
                            .iter()
                            .filter(|k| lpv || !matches!(**k, "rho_hz" | "controller"))
                            .map(|k| format!("{k} (run option)")),
                    );
                    return Err(unknown(key, seg, &level, sc, &valid));
                }
                v
            }
            Some(toml::Value::Table(t)) => {
                let v = t.get(*seg);
                if v.is_none() {
                    let valid: Vec<String> = t.keys().cloned().collect();
                    return Err(unknown(key, seg, &level, sc, &valid));
                }
                v
            }
            Some(toml::Value::Array(a)) => {
                let v = seg.parse::<usize>().ok().and_then(|j| a.get(j));
                if v.is_none() {
                    return Err(SweepError::Input(format!(
                        "unknown parameter `{key}`: {level} of scenario {} is an array of {} entries: \
                         name one by its index 0..{} (e.g. `{at}.0`)",
                        sc.origin,
                        a.len(),
                        a.len().saturating_sub(1)
                    )));
                }
                v
            }
            Some(other) => {
                return Err(SweepError::Input(format!(
                    "unknown parameter `{key}`: {level} of scenario {} is a {} ({other}), it has no keys",
                    sc.origin,
                    type_name(other)
                )))
            }
        };
        cur = next;
    }
    match cur {
        Some(toml::Value::Table(t)) => Err(SweepError::Input(format!(
            "parameter `{key}` of scenario {} is a table: name one of its keys ({})",
            sc.origin,
            t.keys().cloned().collect::<Vec<_>>().join(", ")
        ))),
        Some(v) => Ok(v),
        None => Err(SweepError::Input(format!("empty parameter name `{key}`"))),
    }
}

fn unknown(key: &str, seg: &str, level: &str, sc: &LoadedScenario, valid: &[String]) -> SweepError {
    SweepError::Input(format!(
        "unknown parameter `{key}`: scenario {} has no `{seg}` at {level}; valid keys there: {}",
        sc.origin,
        valid.join(", ")
    ))
}

fn set_path(t: &mut toml::Table, key: &str, v: toml::Value) {
    let segs: Vec<&str> = key.split('.').collect();
    let mut cur: &mut toml::Value = match t.get_mut(segs[0]) {
        Some(c) => c,
        None => return,
    };
    for seg in &segs[1..] {
        let next = match cur {
            toml::Value::Table(tt) => tt.get_mut(*seg),
            toml::Value::Array(a) => seg.parse::<usize>().ok().and_then(|j| a.get_mut(j)),
            _ => None,
        };
        cur = match next {
            Some(n) => n,
            None => return,
        };
    }
    *cur = v;
}

/// `v` as the type of the scenario's `base` value (an integer given for a
/// float is taken; a float for an integer only when integral).
fn coerce(key: &str, base: &toml::Value, v: toml::Value) -> Result<toml::Value, SweepError> {
    use toml::Value as V;
    let bad = |v: &V| {
        SweepError::Input(format!(
            "parameter `{key}`: the scenario's value is a {} ({base}), got a {} ({v})",
            type_name(base),
            type_name(v)
        ))
    };
    match (base, v) {
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Integer(_), V::Float(f)) if f.fract() == 0.0 && f.abs() < 9e15 => {
            Ok(V::Integer(f as i64))
        }
        (b, v) if std::mem::discriminant(b) == std::mem::discriminant(&v) => Ok(v),
        (_, v) => Err(bad(&v)),
    }
}

impl Plan {
    /// Resolve `sweep` with `--set` pairs against its scenario.
    pub fn new(sweep: LoadedSweep, sets: &[(String, String)]) -> Result<Plan, SweepError> {
        let f = &sweep.file;
        let origin = sweep.path.display().to_string();
        let scenario = crate::scenario::load(&f.scenario)
            .map_err(|e| SweepError::Input(format!("{origin}: field `scenario`: {e}")))?;
        let base: toml::Table = toml::from_str(&scenario.text)
            .map_err(|e| SweepError::Input(format!("{}: {e}", scenario.origin)))?;
        let mut plan = Plan {
            draws: f.draws.unwrap_or(0),
            draw_seed: f.seed,
            sweep: sweep.clone(),
            scenario,
            base,
            fixed: Vec::new(),
            cli_sets: sets.to_vec(),
            params: Vec::new(),
            n_points: 0,
        };
        let varied: Vec<&str> = f.params.iter().map(|p| p.key.as_str()).collect();
        // Fixed values: the file's [set], then --set (later wins).
        let mut fixed: Vec<(String, toml::Value, String)> = f
            .set
            .iter()
            .map(|(k, v)| (k.clone(), v.clone(), format!("{origin}: [set] {k}")))
            .collect();
        for (k, raw) in sets {
            fixed.push((k.clone(), parse_value(raw), format!("--set {k}={raw}")));
        }
        let mut draws_given = f.draws.is_some();
        for (k, v, what) in fixed {
            let v = match k.as_str() {
                "draws" => {
                    plan.draws = v.as_integer().filter(|n| *n >= 1).ok_or_else(|| {
                        SweepError::Input(format!("{what}: draws must be an integer ≥ 1"))
                    })? as usize;
                    draws_given = true;
                    continue;
                }
                "draw_seed" => {
                    plan.draw_seed = v.as_integer().filter(|n| *n >= 0).ok_or_else(|| {
                        SweepError::Input(format!("{what}: draw_seed must be an integer ≥ 0"))
                    })? as u64;
                    continue;
                }
                _ if varied.contains(&k.as_str()) => {
                    return Err(SweepError::Input(format!(
                        "{what}: `{k}` is varied by the sweep ({origin}); it cannot also be fixed"
                    )))
                }
                _ => plan.check_value(&k, v).map_err(|e| e.context(&what))?,
            };
            plan.fixed.retain(|(kk, _)| *kk != k);
            plan.fixed.push((k, v));
        }
        // Varied parameters.
        for (i, p) in f.params.iter().enumerate() {
            let what = format!("{origin}: param[{i}] `{}`", p.key);
            if SWEEP_KEYS.contains(&p.key.as_str()) {
                return Err(SweepError::Input(format!(
                    "{what}: `{}` is a setting of the sweep itself, not a scenario parameter",
                    p.key
                )));
            }
            if f.params[..i].iter().any(|q| q.key == p.key) {
                return Err(SweepError::Input(format!("{what}: varied twice")));
            }
            let param = plan.resolve_param(p).map_err(|e| e.context(&what))?;
            plan.params.push(param);
        }
        let any_random = plan.params.iter().any(Param::is_random);
        if any_random && !draws_given {
            return Err(SweepError::Input(format!(
                "{origin}: random parameters need `draws = N` (or --set draws=N)"
            )));
        }
        if !any_random {
            plan.draws = 0;
        }
        let mut n: usize = plan.draws.max(1);
        for p in &plan.params {
            if let Source::Axis(v) = &p.source {
                n = n
                    .checked_mul(v.len())
                    .filter(|n| *n <= MAX_POINTS)
                    .ok_or_else(|| {
                        SweepError::Input(format!("{origin}: more than {MAX_POINTS} points"))
                    })?;
            }
        }
        plan.n_points = n;
        for (k, hint) in &f.required {
            if !plan.fixed.iter().any(|(kk, _)| kk == k) && !varied.contains(&k.as_str()) {
                return Err(SweepError::Input(format!(
                    "sweep {} ({origin}) needs parameter `{k}`, which is not given: {hint} \
                     (pass it as --set {k}=VALUE)",
                    f.name
                )));
            }
        }
        Ok(plan)
    }

    fn lpv(&self) -> bool {
        self.scenario.scenario.controller.kind == "mivida_lpv"
    }

    /// Check `key` names a parameter and `v` fits it; returns the value as stored.
    fn check_value(&self, key: &str, v: toml::Value) -> Result<toml::Value, SweepError> {
        match key {
            "rho_hz" | "controller" if !self.lpv() => Err(SweepError::Input(format!(
                "`{key}` is a run option of the MIVIDA LPV scenarios (controller.kind = \"mivida_lpv\"); scenario {} has controller.kind = \"{}\"",
                self.scenario.origin, self.scenario.scenario.controller.kind
            ))),
            "rho_hz" => match as_f64(&v) {
                Some(f) if f > 0.0 && f < 0.5 * self.scenario.scenario.cycle_hz => {
                    Ok(toml::Value::Float(f))
                }
                _ => Err(SweepError::Input(format!(
                    "rho_hz = {v}: must be a frequency in (0, {}) Hz",
                    0.5 * self.scenario.scenario.cycle_hz
                ))),
            },
            "controller" => match v {
                toml::Value::String(_) => Ok(v),
                _ => Err(SweepError::Input(format!(
                    "controller = {v}: must be the path of a controller file (string)"
                ))),
            },
            "fault" => {
                let list: Vec<toml::Value> = match &v {
                    toml::Value::Array(a) => a.clone(),
                    other => vec![other.clone()],
                };
                for s in &list {
                    let Some(text) = s.as_str() else {
                        return Err(SweepError::Input(format!(
                            "fault = {v}: a fault spec string (KIND[:K=V,…][@START_S[+DURATION_S]]) or a list of them"
                        )));
                    };
                    if !text.is_empty() && text != "none" {
                        text.parse::<drivers::fault::FaultSpec>()
                            .map_err(|e| SweepError::Input(format!("fault = \"{text}\": {e}")))?;
                    }
                }
                Ok(v)
            }
            "bus" => match v.as_str().map(|s| s.parse::<BusChoice>()) {
                Some(Ok(_)) => Ok(v),
                Some(Err(e)) => Err(SweepError::Input(format!("bus: {e}"))),
                None => Err(SweepError::Input(format!("bus = {v}: must be a string"))),
            },
            _ => {
                let base = lookup(&self.base, key, &self.scenario, self.lpv())?;
                coerce(key, base, v)
            }
        }
    }

    fn resolve_param(&self, p: &ParamDecl) -> Result<Param, SweepError> {
        let n_sources =
            p.grid.is_some() as u8 + p.values.is_some() as u8 + p.random.is_some() as u8;
        if n_sources != 1 {
            return Err(SweepError::Input(
                "give exactly one of `grid`, `values`, `random`".into(),
            ));
        }
        // The key exists (and fits its first value) before anything else.
        if let Some(g) = &p.grid {
            if !(g.start.is_finite() && g.stop.is_finite() && g.step.is_finite()) {
                return Err(SweepError::Input(
                    "grid: start, stop, step must be finite".into(),
                ));
            }
            if g.step <= 0.0 || g.stop < g.start {
                return Err(SweepError::Input(format!(
                    "empty grid: start = {}, stop = {}, step = {} (need step > 0 and stop ≥ start)",
                    g.start, g.stop, g.step
                )));
            }
            let n = ((g.stop - g.start) / g.step + 1e-9).floor() as usize + 1;
            if n > MAX_POINTS {
                return Err(SweepError::Input(format!("grid of {n} values: too many")));
            }
            let vals = (0..n)
                .map(|k| {
                    let x = g.start + k as f64 * g.step;
                    // Print 35 + 2·0.1 as 35.2, not 35.200000000000003.
                    let x = (x * 1e9).round() / 1e9;
                    self.check_value(&p.key, toml::Value::Float(x))
                })
                .collect::<Result<Vec<_>, _>>()?;
            return Ok(Param {
                key: p.key.clone(),
                source: Source::Axis(vals),
            });
        }
        if let Some(vs) = &p.values {
            if vs.is_empty() {
                return Err(SweepError::Input("empty list: `values = []`".into()));
            }
            let vals = vs
                .iter()
                .map(|v| self.check_value(&p.key, v.clone()))
                .collect::<Result<Vec<_>, _>>()?;
            return Ok(Param {
                key: p.key.clone(),
                source: Source::Axis(vals),
            });
        }
        let r = p
            .random
            .as_ref()
            .ok_or_else(|| SweepError::Input("no source".into()))?;
        let dist = self.resolve_dist(&p.key, r)?;
        // The key must take a float.
        let probe = match dist {
            Dist::Uniform { lo, .. } => lo,
            Dist::Normal { mean, .. } => mean,
        };
        let stored = self.check_value(&p.key, toml::Value::Float(probe))?;
        if !matches!(stored, toml::Value::Float(_)) {
            return Err(SweepError::Input(format!(
                "random draws need a float parameter; `{}` is a {}",
                p.key,
                type_name(&stored)
            )));
        }
        Ok(Param {
            key: p.key.clone(),
            source: Source::Random(dist),
        })
    }

    fn resolve_dist(&self, key: &str, r: &RandomDecl) -> Result<Dist, SweepError> {
        let need = |name: &str, v: Option<f64>| {
            v.filter(|x| x.is_finite()).ok_or_else(|| {
                SweepError::Input(format!(
                    "random dist \"{}\" needs a finite `{name}`",
                    r.dist
                ))
            })
        };
        let base = || -> Result<f64, SweepError> {
            if RUN_OPTIONS.contains(&key) {
                return Err(SweepError::Input(format!(
                    "random dist \"{}\" is relative to the scenario's value, and `{key}` is a run option: use \"uniform\" or \"normal\"",
                    r.dist
                )));
            }
            let b = lookup(&self.base, key, &self.scenario, self.lpv())?;
            as_f64(b).ok_or_else(|| SweepError::Input(format!("`{key}` = {b} is not a number")))
        };
        match r.dist.as_str() {
            "uniform_rel" => {
                let pct = need("pct", r.pct)?;
                let b = base()?;
                let (a, c) = (b * (1.0 - pct / 100.0), b * (1.0 + pct / 100.0));
                Ok(Dist::Uniform {
                    lo: a.min(c),
                    hi: a.max(c),
                })
            }
            "normal_rel" => {
                let pct = need("pct", r.pct)?;
                let b = base()?;
                Ok(Dist::Normal {
                    mean: b,
                    sd: (b * pct / 100.0).abs(),
                })
            }
            "uniform" => {
                let (lo, hi) = (need("min", r.min)?, need("max", r.max)?);
                if hi < lo {
                    return Err(SweepError::Input(format!("uniform: max {hi} < min {lo}")));
                }
                Ok(Dist::Uniform { lo, hi })
            }
            "normal" => {
                let (mean, sd) = (need("mean", r.mean)?, need("sd", r.sd)?);
                if sd < 0.0 {
                    return Err(SweepError::Input(format!("normal: sd {sd} < 0")));
                }
                Ok(Dist::Normal { mean, sd })
            }
            other => Err(SweepError::Input(format!(
                "unknown random dist \"{other}\" (known: uniform_rel, uniform, normal, normal_rel)"
            ))),
        }
    }

    /// Are the runs on the simulated bus (virtual time, any number at once)?
    pub fn simulated(&self) -> bool {
        let bus_of = |v: &toml::Value| v.as_str().map(|s| s != "sim").unwrap_or(false);
        !self.fixed.iter().any(|(k, v)| k == "bus" && bus_of(v))
            && !self.params.iter().any(|p| {
                p.key == "bus" && matches!(&p.source, Source::Axis(vs) if vs.iter().any(bus_of))
            })
    }

    /// The varied parameters' values at point `index`: axes in declaration
    /// order (the first slowest), the draw index fastest.
    pub fn point_params(&self, index: usize) -> Result<Vec<(String, toml::Value)>, SweepError> {
        if index >= self.n_points {
            return Err(SweepError::Input(format!(
                "--point {index}: sweep {} has {} points (0..{})",
                self.sweep.file.name,
                self.n_points,
                self.n_points.saturating_sub(1)
            )));
        }
        let draw = if self.draws > 0 {
            index % self.draws
        } else {
            0
        };
        let mut rest = index.checked_div(self.draws).unwrap_or(index);
        let mut pos = vec![0usize; self.params.len()];
        for (j, p) in self.params.iter().enumerate().rev() {
            if let Source::Axis(v) = &p.source {
                pos[j] = rest % v.len();
                rest /= v.len();
            }
        }
        Ok(self
            .params
            .iter()
            .zip(pos)
            .map(|(p, k)| {
                let v = match &p.source {
                    Source::Axis(v) => v[k].clone(),
                    Source::Random(d) => {
                        toml::Value::Float(draw_value(self.draw_seed, draw, &p.key, *d))
                    }
                };
                (p.key.clone(), v)
            })
            .collect())
    }

    /// The draw index of point `index` (None without random parameters).
    pub fn draw_of(&self, index: usize) -> Option<usize> {
        (self.draws > 0).then(|| index % self.draws)
    }

    /// Everything point `index` needs to run.
    pub fn setup(&self, index: usize) -> Result<PointSetup, SweepError> {
        let params = self.point_params(index)?;
        let mut table = self.base.clone();
        let mut run = RunOpts::default();
        for (k, v) in self.fixed.iter().chain(params.iter()) {
            match k.as_str() {
                "rho_hz" => run.rho_hz = as_f64(v),
                "controller" => run.controller = v.as_str().map(str::to_string),
                "fault" => {
                    let list: Vec<toml::Value> = match v {
                        toml::Value::Array(a) => a.clone(),
                        other => vec![other.clone()],
                    };
                    for s in list.iter().filter_map(|s| s.as_str()) {
                        if s.is_empty() || s == "none" {
                            continue;
                        }
                        run.faults.push(
                            s.parse()
                                .map_err(|e| SweepError::Input(format!("fault = \"{s}\": {e}")))?,
                        );
                    }
                }
                "bus" => {
                    run.bus = v
                        .as_str()
                        .map(|s| s.parse::<BusChoice>().map_err(SweepError::Input))
                        .transpose()?
                }
                _ => set_path(&mut table, k, v.clone()),
            }
        }
        let scenario_text = toml::to_string(&table).map_err(|e| {
            SweepError::Input(format!("point {index}: cannot write its scenario: {e}"))
        })?;
        crate::scenario::parse(
            &scenario_text,
            &format!("{} point {index}", self.scenario.origin),
        )
        .map_err(|e| SweepError::Input(format!("point {index} ({}): {e}", describe(&params))))?;
        Ok(PointSetup {
            index,
            params,
            scenario_text,
            run,
        })
    }
}

/// `k=v, k=v` of a point's parameters.
pub fn describe(params: &[(String, toml::Value)]) -> String {
    params
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// FNV-1a 64 of a key: a stable per-parameter stream id.
fn fnv1a(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// splitmix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The value of a random parameter at draw `draw`: its own ChaCha8 stream,
/// seeded by the sweep seed, the draw index and the key (so that adding a
/// parameter leaves the others' draws unchanged).
pub fn draw_value(seed: u64, draw: usize, key: &str, d: Dist) -> f64 {
    let s = mix(mix(seed ^ 0x5eed_5eed_5eed_5eed) ^ mix(draw as u64).wrapping_add(fnv1a(key)));
    let mut rng = ChaCha8Rng::seed_from_u64(s);
    match d {
        Dist::Uniform { lo, hi } => lo + (hi - lo) * rng.gen::<f64>(),
        Dist::Normal { mean, sd } => match rand_distr::Normal::new(mean, sd) {
            Ok(n) => n.sample(&mut rng),
            Err(_) => mean,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::file::{LoadedSweep, SweepFile};

    fn plan(text: &str, sets: &[(&str, &str)]) -> Result<Plan, SweepError> {
        let file: SweepFile = toml::from_str(text).map_err(|e| SweepError::Input(e.to_string()))?;
        let sets: Vec<(String, String)> = sets
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Plan::new(
            LoadedSweep {
                file,
                path: "test.toml".into(),
            },
            &sets,
        )
    }

    const GRID: &str = r#"
name = "t"
scenario = "fin-servo"
seed = 3
draws = 3
[[param]]
key = "controller.params.kp"
grid = { start = 0.1, stop = 0.3, step = 0.1 }
[[param]]
key = "fault"
values = ["none", "drop:p=0.01"]
[[param]]
key = "emulator.servo.zeta"
random = { dist = "normal_rel", pct = 10.0 }
"#;

    #[test]
    fn points_are_the_product_first_axis_slowest_draw_fastest() {
        let p = plan(GRID, &[]).unwrap();
        assert_eq!(p.n_points, 3 * 2 * 3);
        let kp = |i| p.point_params(i).unwrap()[0].1.as_float().unwrap();
        let fault = |i| {
            p.point_params(i).unwrap()[1]
                .1
                .as_str()
                .unwrap()
                .to_string()
        };
        let zeta = |i| p.point_params(i).unwrap()[2].1.as_float().unwrap();
        assert_eq!((kp(0), kp(6), kp(17)), (0.1, 0.2, 0.3));
        assert_eq!(
            (fault(0).as_str(), fault(3).as_str()),
            ("none", "drop:p=0.01")
        );
        // Common random numbers: same draw index, same value across the grid.
        assert_eq!(zeta(1), zeta(1 + 3 * 5));
        assert_ne!(zeta(0), zeta(1));
        assert_eq!(p.draw_of(16), Some(1));
        // The fault reached the run options; the scale reached the scenario text.
        let s = p.setup(4).unwrap();
        assert_eq!(s.run.faults.len(), 1);
        let t: toml::Table = toml::from_str(&s.scenario_text).unwrap();
        assert_eq!(t["emulator"]["servo"]["zeta"].as_float(), Some(zeta(4)));
        // --set draws changes the count; a varied key cannot be fixed.
        assert_eq!(plan(GRID, &[("draws", "5")]).unwrap().n_points, 30);
        assert!(plan(GRID, &[("fault", "none")]).is_err());
    }

    #[test]
    fn draws_follow_their_distribution() {
        let n = 4000;
        let u: Vec<f64> = (0..n)
            .map(|d| draw_value(1, d, "k", Dist::Uniform { lo: 0.75, hi: 1.25 }))
            .collect();
        assert!(u.iter().all(|x| (0.75..1.25).contains(x)));
        let mean = u.iter().sum::<f64>() / n as f64;
        // σ of the mean of U(0.75, 1.25): 0.5/√12/√4000 = 0.0023; 4σ.
        assert!((mean - 1.0).abs() < 0.0092, "{mean}");
        let g: Vec<f64> = (0..n)
            .map(|d| draw_value(1, d, "k", Dist::Normal { mean: 2.0, sd: 0.5 }))
            .collect();
        let m = g.iter().sum::<f64>() / n as f64;
        let sd = (g.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!((m - 2.0).abs() < 4.0 * 0.5 / (n as f64).sqrt(), "{m}");
        // σ of the sample sd ≈ sd/√(2n) = 0.0056; 4σ.
        assert!((sd - 0.5).abs() < 0.023, "{sd}");
        // Another key, another stream.
        assert_ne!(
            draw_value(1, 0, "a", Dist::Uniform { lo: 0.0, hi: 1.0 }),
            draw_value(1, 0, "b", Dist::Uniform { lo: 0.0, hi: 1.0 })
        );
    }

    #[test]
    fn array_entries_and_types_are_checked() {
        let one = |key: &str, v: &str| {
            plan(
                &format!("name = \"t\"\nscenario = \"mivida\"\n[[param]]\nkey = \"{key}\"\nvalues = [{v}]\n"),
                &[],
            )
        };
        assert!(one("emulator.pmas.0.resonance_hz", "26.0").is_ok());
        let e = one("emulator.pmas.9.resonance_hz", "26.0")
            .unwrap_err()
            .to_string();
        assert!(e.contains("array of 6 entries"), "{e}");
        let e = one("emulator.pmas.0.resonanse_hz", "26.0")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("resonance_hz") && e.contains("`emulator.pmas.0`"),
            "{e}"
        );
        let e = one("emulator.shaker", "1.0").unwrap_err().to_string();
        assert!(e.contains("is a table") && e.contains("amplitude_n"), "{e}");
        // An integer for a float is taken.
        assert!(one("emulator.shaker.amplitude_n", "20").is_ok());
        let e = one("emulator.shaker.amplitude_n", "true")
            .unwrap_err()
            .to_string();
        assert!(e.contains("float") && e.contains("boolean"), "{e}");
    }
}
