//! `controller.json` of the MIVIDA LPV law (schema `hilbench.mivida_lpv.v1`,
//! `docs/mivida-controller-format.md`): written by `bench design mivida`,
//! read here. Every field is checked on reading; an error names the file and
//! the field (`controller.json: field `y[0]`: Y₀ must be the identity …`).
//!
//! The file is parsed field by field from a JSON tree rather than with a
//! derived deserialiser, so that a wrong type says which field it is.

use serde_json::Value;
use std::path::Path;

/// The schema tag this reader understands.
pub const SCHEMA: &str = "hilbench.mivida_lpv.v1";

/// Largest accepted order n of X and Y (the paper uses 40).
pub const MAX_ORDER: usize = 400;
/// Largest accepted number of input or output channels.
pub const MAX_CHANNELS: usize = 8;

/// Where the scalar time-varying filter N(z, θ) sits in the law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NPosition {
    /// a → N → K → −u: N filters each measured channel, K's input is N's output.
    Input,
    /// a → K → N → −u: N filters each of K's output channels.
    Output,
}

/// A controller file that could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: field `{field}`: {message}")]
pub struct ControllerFileError {
    /// The file (path as given).
    pub file: String,
    /// The field (`x[3][1][2]`, `beta`, or `(file)` for the file as a whole).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// The LPV law K_N(z, θ) = K(z) N(z, θ) with K = Y⁻¹X (eq. 10), as designed.
#[derive(Debug, Clone, PartialEq)]
pub struct LpvControllerFile {
    /// Where it was read from (for messages).
    pub origin: String,
    /// Sample time Ts, s.
    pub ts_s: f64,
    /// State names read, in order (m/s²): K_N's input channels.
    pub inputs: Vec<String>,
    /// Command names written, in order (N): the force channels.
    pub outputs: Vec<String>,
    /// Degree n of X and Y in z⁻¹.
    pub order: usize,
    /// X₀ … Xₙ, each `outputs × inputs`, row-major, N/(m/s²).
    pub x: Vec<Vec<Vec<f64>>>,
    /// Y₀ … Yₙ, each `outputs × outputs`, row-major; Y₀ = I.
    pub y: Vec<Vec<Vec<f64>>>,
    /// Damping factor β of N (eq. 10), 0 < β < 1.
    pub beta: f64,
    /// Centre frequency ρ̄ of the design, Hz.
    pub rho_bar_hz: f64,
    /// Where N sits.
    pub n_position: NPosition,
    /// Certified stability interval [ρ_min, ρ_max], Hz.
    pub rho_interval_hz: [f64; 2],
    /// ζ: the certified per-sample rate bound, Hz (linearised at ρ̄).
    pub rate_bound_hz: f64,
    /// Output saturation per channel, N.
    pub force_limit_n: f64,
    /// Free-form provenance (algorithm, η's, grid sizes, FRF file).
    pub design: Value,
}

struct Reader<'a> {
    file: &'a str,
    root: &'a serde_json::Map<String, Value>,
}

impl<'a> Reader<'a> {
    fn err(&self, field: &str, message: impl Into<String>) -> ControllerFileError {
        ControllerFileError {
            file: self.file.to_string(),
            field: field.to_string(),
            message: message.into(),
        }
    }
    fn get(&self, field: &str) -> Result<&'a Value, ControllerFileError> {
        self.root
            .get(field)
            .ok_or_else(|| self.err(field, "missing"))
    }
    fn number(&self, field: &str) -> Result<f64, ControllerFileError> {
        let v = self.get(field)?;
        let x = v
            .as_f64()
            .ok_or_else(|| self.err(field, format!("expected a number, found {}", kind(v))))?;
        if !x.is_finite() {
            return Err(self.err(field, "must be finite"));
        }
        Ok(x)
    }
    fn string(&self, field: &str) -> Result<&'a str, ControllerFileError> {
        let v = self.get(field)?;
        v.as_str()
            .ok_or_else(|| self.err(field, format!("expected a string, found {}", kind(v))))
    }
    fn names(&self, field: &str) -> Result<Vec<String>, ControllerFileError> {
        let v = self.get(field)?;
        let a = v.as_array().ok_or_else(|| {
            self.err(
                field,
                format!("expected an array of names, found {}", kind(v)),
            )
        })?;
        if a.is_empty() || a.len() > MAX_CHANNELS {
            return Err(self.err(
                field,
                format!("{} names: expected 1 to {MAX_CHANNELS}", a.len()),
            ));
        }
        let mut out = Vec::with_capacity(a.len());
        for (i, n) in a.iter().enumerate() {
            let s = n.as_str().ok_or_else(|| {
                self.err(
                    &format!("{field}[{i}]"),
                    format!("expected a string, found {}", kind(n)),
                )
            })?;
            if s.is_empty() {
                return Err(self.err(&format!("{field}[{i}]"), "empty name"));
            }
            if out.iter().any(|o: &String| o == s) {
                return Err(self.err(&format!("{field}[{i}]"), format!("'{s}' is listed twice")));
            }
            out.push(s.to_string());
        }
        Ok(out)
    }
    /// n+1 matrices of `rows × cols`.
    fn matrices(
        &self,
        field: &str,
        count: usize,
        rows: usize,
        cols: usize,
    ) -> Result<Vec<Vec<Vec<f64>>>, ControllerFileError> {
        let v = self.get(field)?;
        let a = v.as_array().ok_or_else(|| {
            self.err(
                field,
                format!("expected an array of matrices, found {}", kind(v)),
            )
        })?;
        if a.len() != count {
            return Err(self.err(
                field,
                format!("{} matrices, expected order + 1 = {count}", a.len()),
            ));
        }
        let mut out = Vec::with_capacity(count);
        for (i, m) in a.iter().enumerate() {
            let f = format!("{field}[{i}]");
            let m = m.as_array().ok_or_else(|| {
                self.err(
                    &f,
                    format!(
                        "expected a {rows}×{cols} matrix (array of rows), found {}",
                        kind(m)
                    ),
                )
            })?;
            if m.len() != rows {
                return Err(self.err(&f, format!("{} rows, expected {rows}", m.len())));
            }
            let mut mat = Vec::with_capacity(rows);
            for (r, row) in m.iter().enumerate() {
                let fr = format!("{f}[{r}]");
                let row = row.as_array().ok_or_else(|| {
                    self.err(
                        &fr,
                        format!("expected a row of {cols} numbers, found {}", kind(row)),
                    )
                })?;
                if row.len() != cols {
                    return Err(self.err(&fr, format!("{} entries, expected {cols}", row.len())));
                }
                let mut vals = Vec::with_capacity(cols);
                for (c, x) in row.iter().enumerate() {
                    let x = x.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                        self.err(
                            &format!("{fr}[{c}]"),
                            format!("expected a finite number, found {}", kind(x)),
                        )
                    })?;
                    vals.push(x);
                }
                mat.push(vals);
            }
            out.push(mat);
        }
        Ok(out)
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

impl LpvControllerFile {
    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<Self, ControllerFileError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ControllerFileError {
            file: file.clone(),
            field: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &file)
    }

    /// Parse and check JSON text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ControllerFileError> {
        let root: Value = serde_json::from_str(text).map_err(|e| ControllerFileError {
            file: file.to_string(),
            field: "(file)".into(),
            message: format!("not valid JSON: {e}"),
        })?;
        let obj = root.as_object().ok_or_else(|| ControllerFileError {
            file: file.to_string(),
            field: "(file)".into(),
            message: format!("expected a JSON object, found {}", kind(&root)),
        })?;
        let r = Reader { file, root: obj };
        let schema = r.string("schema")?;
        if schema != SCHEMA {
            return Err(r.err(
                "schema",
                format!("'{schema}', this reader understands '{SCHEMA}'"),
            ));
        }
        let ts_s = r.number("ts_s")?;
        if ts_s <= 0.0 {
            return Err(r.err("ts_s", format!("{ts_s}: must be > 0")));
        }
        let inputs = r.names("inputs")?;
        let outputs = r.names("outputs")?;
        let ov = r.get("order")?;
        let order = ov.as_u64().ok_or_else(|| {
            r.err(
                "order",
                format!("expected a non-negative integer, found {}", kind(ov)),
            )
        })? as usize;
        if order > MAX_ORDER {
            return Err(r.err("order", format!("{order}: at most {MAX_ORDER}")));
        }
        let (nu, ne) = (outputs.len(), inputs.len());
        let x = r.matrices("x", order + 1, nu, ne)?;
        let y = r.matrices("y", order + 1, nu, nu)?;
        for (i, row) in y[0].iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                if (v - want).abs() > 1e-9 {
                    return Err(r.err(
                        &format!("y[0][{i}][{j}]"),
                        format!("{v}: Y is monic, Y₀ must be the identity"),
                    ));
                }
            }
        }
        let beta = r.number("beta")?;
        if !(beta > 0.0 && beta < 1.0) {
            return Err(r.err(
                "beta",
                format!("{beta}: must be in (0, 1) (N must be stable, eq. 10)"),
            ));
        }
        let nyquist = 0.5 / ts_s;
        let rho_bar_hz = r.number("rho_bar_hz")?;
        if !(rho_bar_hz > 0.0 && rho_bar_hz < nyquist) {
            return Err(r.err(
                "rho_bar_hz",
                format!("{rho_bar_hz} Hz: must be in (0, {nyquist}) Hz"),
            ));
        }
        let n_position = match r.string("n_position")? {
            "input" => NPosition::Input,
            "output" => NPosition::Output,
            other => {
                return Err(r.err(
                    "n_position",
                    format!("'{other}': expected \"input\" or \"output\""),
                ))
            }
        };
        let iv = r.get("rho_interval_hz")?;
        let interval: Vec<f64> = iv
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        if interval.len() != 2 || iv.as_array().map(Vec::len) != Some(2) {
            return Err(r.err("rho_interval_hz", "expected [lo, hi] in Hz"));
        }
        let rho_interval_hz = [interval[0], interval[1]];
        if !(rho_interval_hz[0] > 0.0
            && rho_interval_hz[0] < rho_interval_hz[1]
            && rho_interval_hz[1] < nyquist)
        {
            return Err(r.err(
                "rho_interval_hz",
                format!("{rho_interval_hz:?}: need 0 < lo < hi < {nyquist} Hz"),
            ));
        }
        let rate_bound_hz = r.number("rate_bound_hz")?;
        if rate_bound_hz <= 0.0 {
            return Err(r.err("rate_bound_hz", format!("{rate_bound_hz}: must be > 0")));
        }
        let force_limit_n = r.number("force_limit_n")?;
        if force_limit_n <= 0.0 {
            return Err(r.err("force_limit_n", format!("{force_limit_n}: must be > 0")));
        }
        let design = obj.get("design").cloned().unwrap_or(Value::Null);
        Ok(LpvControllerFile {
            origin: file.to_string(),
            ts_s,
            inputs,
            outputs,
            order,
            x,
            y,
            beta,
            rho_bar_hz,
            n_position,
            rho_interval_hz,
            rate_bound_hz,
            force_limit_n,
            design,
        })
    }

    /// θ = −2 cos(2π ρ Ts) for a frequency ρ in Hz (eq. 10's scheduling parameter).
    pub fn theta_of_hz(&self, rho_hz: f64) -> f64 {
        -2.0 * (2.0 * std::f64::consts::PI * rho_hz * self.ts_s).cos()
    }

    /// Spectral radius of K = Y⁻¹X on its own: the largest |pole|, the roots of
    /// det(Σ Yᵢ z^{n−i}) (block companion matrix of Y). Above 1, K is unstable
    /// and must never run open loop (nor through a loop gain below 1).
    pub fn k_spectral_radius(&self) -> f64 {
        let (n, m) = (self.order, self.outputs.len());
        if n == 0 {
            return 0.0;
        }
        let mut c = nalgebra::DMatrix::<f64>::zeros(n * m, n * m);
        for i in 0..n {
            for r in 0..m {
                for k in 0..m {
                    c[(r, i * m + k)] = -self.y[i + 1][r][k];
                }
            }
        }
        for i in m..n * m {
            c[(i, i - m)] = 1.0;
        }
        if self.y[1..].iter().flatten().flatten().all(|v| *v == 0.0) {
            return 0.0; // Y = I: K is a pure FIR, every pole at z = 0
        }
        // An iteration cap: nalgebra's `complex_eigenvalues` iterates without one and
        // never returned on a companion matrix of zeros (found by the fuzz target).
        // Not converged → +∞: treated as unstable, the safe reading.
        match nalgebra::linalg::Schur::try_new(c, f64::EPSILON, 1000 * n * m) {
            Some(schur) => schur
                .complex_eigenvalues()
                .iter()
                .map(|l| l.norm())
                .fold(0.0, f64::max),
            None => f64::INFINITY,
        }
    }

    /// The file as JSON text (schema `hilbench.mivida_lpv.v1`), e.g. for tests
    /// that build a law and hand it to the bench.
    pub fn to_json(&self) -> String {
        let v = serde_json::json!({
            "schema": SCHEMA,
            "ts_s": self.ts_s,
            "inputs": self.inputs,
            "outputs": self.outputs,
            "order": self.order,
            "x": self.x,
            "y": self.y,
            "beta": self.beta,
            "rho_bar_hz": self.rho_bar_hz,
            "n_position": match self.n_position { NPosition::Input => "input", NPosition::Output => "output" },
            "rho_interval_hz": self.rho_interval_hz,
            "rate_bound_hz": self.rate_bound_hz,
            "force_limit_n": self.force_limit_n,
            "design": self.design,
        });
        serde_json::to_string_pretty(&v).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {

    /// Poles of K from Y alone: Y = I (FIR) has them all at 0 (this once hung the
    /// eigenvalue iteration), Y(z) = I − 0.5 z⁻¹ I at 0.5; no input hangs.
    #[test]
    fn k_spectral_radius_of_known_denominators() {
        let eye = |v: f64| vec![vec![v, 0.0, 0.0], vec![0.0, v, 0.0], vec![0.0, 0.0, v]];
        let mut f = LpvControllerFile::parse(
            &LpvControllerFile::parse(
                &serde_json::json!({
                    "schema": "hilbench.mivida_lpv.v1", "ts_s": 0.001,
                    "inputs": ["accel_x_mps2", "accel_y_mps2", "accel_z_mps2"],
                    "outputs": ["force_x_n", "force_y_n", "force_z_n"],
                    "order": 1, "x": [eye(0.1), eye(0.0)], "y": [eye(1.0), eye(0.0)],
                    "beta": 0.997, "rho_bar_hz": 60.0, "n_position": "output",
                    "rho_interval_hz": [50.0, 70.0], "rate_bound_hz": 1.0,
                    "force_limit_n": 2.0, "design": {}
                })
                .to_string(),
                "t.json",
            )
            .unwrap()
            .to_json(),
            "t.json",
        )
        .unwrap();
        assert_eq!(f.k_spectral_radius(), 0.0);
        f.y[1] = [[-0.5, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, -0.5]]
            .iter()
            .map(|r| r.to_vec())
            .collect();
        assert!(
            (f.k_spectral_radius() - 0.5).abs() < 1e-12,
            "{}",
            f.k_spectral_radius()
        );
    }

    use super::*;

    fn good() -> serde_json::Value {
        serde_json::json!({
            "schema": SCHEMA,
            "ts_s": 0.001,
            "inputs": ["accel_x_mps2", "accel_y_mps2"],
            "outputs": ["force_x_n", "force_y_n"],
            "order": 1,
            "x": [[[1.0, 0.0], [0.0, 1.0]], [[0.5, 0.0], [0.0, 0.5]]],
            "y": [[[1.0, 0.0], [0.0, 1.0]], [[-0.5, 0.0], [0.0, -0.5]]],
            "beta": 0.997,
            "rho_bar_hz": 60.0,
            "n_position": "input",
            "rho_interval_hz": [50.0, 70.0],
            "rate_bound_hz": 1.0,
            "force_limit_n": 2.0,
            "design": {"algorithm": "test"}
        })
    }

    #[test]
    fn good_file_reads_and_round_trips() {
        let f = LpvControllerFile::parse(&good().to_string(), "c.json").unwrap();
        assert_eq!(f.order, 1);
        assert_eq!(f.n_position, NPosition::Input);
        let again = LpvControllerFile::parse(&f.to_json(), "c.json").unwrap();
        assert_eq!(f, again);
        // Y = I − 0.5 I z⁻¹: poles at 0.5.
        assert!((f.k_spectral_radius() - 0.5).abs() < 1e-12);
    }

    fn err_of(v: serde_json::Value) -> String {
        LpvControllerFile::parse(&v.to_string(), "dir/controller.json")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_fields_are_named_with_the_file() {
        let mut v = good();
        v["y"][0][1][0] = serde_json::json!(0.2);
        let e = err_of(v);
        assert!(
            e.starts_with("dir/controller.json: field `y[0][1][0]`"),
            "{e}"
        );
        let mut v = good();
        v["beta"] = serde_json::json!("high");
        let e = err_of(v);
        assert!(
            e.contains("`beta`") && e.contains("expected a number"),
            "{e}"
        );
        let mut v = good();
        v.as_object_mut().unwrap().remove("force_limit_n");
        assert!(err_of(v).contains("`force_limit_n`: missing"));
        let mut v = good();
        v["x"][1][0] = serde_json::json!([1.0]);
        assert!(err_of(v).contains("`x[1][0]`: 1 entries, expected 2"));
        let mut v = good();
        v["order"] = serde_json::json!(2);
        assert!(err_of(v).contains("`x`: 2 matrices, expected order + 1 = 3"));
        let mut v = good();
        v["n_position"] = serde_json::json!("middle");
        assert!(err_of(v).contains("`n_position`"));
        let mut v = good();
        v["rho_interval_hz"] = serde_json::json!([70.0, 50.0]);
        assert!(err_of(v).contains("`rho_interval_hz`"));
        let mut v = good();
        v["schema"] = serde_json::json!("other/2");
        assert!(err_of(v).contains("`schema`"));
        let e = LpvControllerFile::parse("{ not json", "c.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.json: field `(file)`: not valid JSON"), "{e}");
    }
}
