//! Merge the points' markers into DIR/sweep.json, DIR/sweep.csv and
//! DIR/junit.xml. Every point of the sweep has a row: one without a complete
//! marker is an explicit `error` or `missing` row with its log's path.

use super::interval::wilson;
use super::plan::{describe, Plan};
use super::point::{point_command, point_dir, read_record, PointOutcome};
use super::SweepError;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Schema of sweep.json.
pub const SWEEP_SCHEMA: &str = "hilbench.sweep/1";
/// Confidence level of the pass rate's interval.
pub const CONFIDENCE: f64 = 0.95;

/// One row: one point.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The point's outcome (from its point.json; `missing` without one).
    #[serde(flatten)]
    pub outcome: PointOutcome,
    /// The point's folder.
    pub dir: String,
    /// Its log.
    pub log: String,
}

/// Counts and the pass rate.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Counts {
    /// Points in the sweep.
    pub points: usize,
    /// Passed every bound.
    pub pass: usize,
    /// Failed a bound.
    pub fail: usize,
    /// Erred.
    pub error: usize,
    /// No marker.
    pub missing: usize,
    /// pass / (pass + fail): over the points that ran to the end.
    pub pass_rate: Option<f64>,
    /// Wilson score interval of the pass rate at [`CONFIDENCE`] (docs/sweeps.md).
    pub pass_rate_ci: Option<[f64; 2]>,
    /// The interval's confidence level.
    pub confidence: f64,
}

/// The merged sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Merged {
    /// [`SWEEP_SCHEMA`].
    pub schema: &'static str,
    /// Sweep name.
    pub sweep: String,
    /// The sweep file.
    pub sweep_file: String,
    /// Scenario name.
    pub scenario: String,
    /// Scenario origin.
    pub scenario_origin: String,
    /// Seed of the random draws.
    pub draw_seed: u64,
    /// Number of draws (0: no random parameters).
    pub draws: usize,
    /// Fixed values (`[set]`, `--set`).
    pub fixed: BTreeMap<String, serde_json::Value>,
    /// Varied parameters: key → `axis` or `random`, in declaration order.
    pub params: Vec<(String, String)>,
    /// Names of the bounded metrics (union over the rows).
    pub metric_names: Vec<String>,
    /// Names of the extra figures.
    pub figure_names: Vec<String>,
    /// Counts and pass rate.
    pub counts: Counts,
    /// One row per point, by index.
    pub rows: Vec<Row>,
}

impl Merged {
    /// 0: every point passed; 1: one failed a bound; 2: one erred or is missing.
    pub fn exit_code(&self) -> i32 {
        if self.counts.error + self.counts.missing > 0 {
            2
        } else if self.counts.fail > 0 {
            1
        } else {
            0
        }
    }
}

fn json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or_default()
}

/// Read every point's marker and write sweep.json, sweep.csv, junit.xml.
pub fn merge(plan: &Plan, out: &Path) -> Result<Merged, SweepError> {
    let mut rows = Vec::with_capacity(plan.n_points);
    let mut c = Counts {
        points: plan.n_points,
        confidence: CONFIDENCE,
        ..Default::default()
    };
    for i in 0..plan.n_points {
        let dir = point_dir(out, i);
        let log = dir.join("log.txt").display().to_string();
        let row = match read_record(out, i) {
            Some(r) => Row {
                outcome: r.outcome,
                dir: dir.display().to_string(),
                log,
            },
            None => Row {
                outcome: PointOutcome {
                    index: i,
                    status: "missing".into(),
                    params: plan
                        .point_params(i)?
                        .iter()
                        .map(|(k, v)| (k.clone(), json(v)))
                        .collect(),
                    draw: plan.draw_of(i),
                    metrics: BTreeMap::new(),
                    figures: BTreeMap::new(),
                    error: Some("no point.json: the point crashed, was killed or never ran".into()),
                    command: point_command(plan, out, i),
                },
                dir: dir.display().to_string(),
                log,
            },
        };
        match row.outcome.status.as_str() {
            "pass" => c.pass += 1,
            "fail" => c.fail += 1,
            "missing" => c.missing += 1,
            _ => c.error += 1,
        }
        rows.push(row);
    }
    let ran = c.pass + c.fail;
    if ran > 0 {
        c.pass_rate = Some(c.pass as f64 / ran as f64);
        let (lo, hi) = wilson(c.pass, ran, CONFIDENCE);
        c.pass_rate_ci = Some([lo, hi]);
    }
    let mut metric_names: Vec<String> = rows
        .iter()
        .flat_map(|r| r.outcome.metrics.keys().cloned())
        .collect();
    metric_names.sort();
    metric_names.dedup();
    let m = Merged {
        schema: SWEEP_SCHEMA,
        sweep: plan.sweep.file.name.clone(),
        sweep_file: plan.sweep.path.display().to_string(),
        scenario: plan.scenario.scenario.name.clone(),
        scenario_origin: plan.scenario.origin.clone(),
        draw_seed: plan.draw_seed,
        draws: plan.draws,
        fixed: plan
            .fixed
            .iter()
            .map(|(k, v)| (k.clone(), json(v)))
            .collect(),
        params: plan
            .params
            .iter()
            .map(|p| {
                (
                    p.key.clone(),
                    if p.is_random() { "random" } else { "axis" }.to_string(),
                )
            })
            .collect(),
        metric_names,
        figure_names: plan.sweep.file.report.figures.keys().cloned().collect(),
        counts: c,
        rows,
    };
    let write = |name: &str, text: String| {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(|e| SweepError::Io(format!("{}: {e}", p.display())))
    };
    write(
        "sweep.json",
        serde_json::to_string_pretty(&m).map_err(|e| SweepError::Io(e.to_string()))?,
    )?;
    write("sweep.csv", csv(&m))?;
    write("junit.xml", junit(&m)?)?;
    Ok(m)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Null => String::new(),
        other => other.to_string(),
    }
}

/// The table as CSV: index, status, draw, parameters, metric values, each
/// metric's pass, figures, error, log, command.
pub fn csv(m: &Merged) -> String {
    let mut head: Vec<String> = vec!["index".into(), "status".into(), "draw".into()];
    head.extend(m.params.iter().map(|(k, _)| k.clone()));
    head.extend(m.metric_names.iter().cloned());
    head.extend(m.metric_names.iter().map(|n| format!("{n}.pass")));
    head.extend(m.figure_names.iter().cloned());
    head.extend(["error".into(), "log".into(), "command".into()]);
    let mut s = head
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in &m.rows {
        let mut f: Vec<String> = vec![
            r.outcome.index.to_string(),
            r.outcome.status.clone(),
            r.outcome.draw.map(|d| d.to_string()).unwrap_or_default(),
        ];
        f.extend(
            m.params
                .iter()
                .map(|(k, _)| r.outcome.params.get(k).map(cell).unwrap_or_default()),
        );
        f.extend(m.metric_names.iter().map(|n| {
            r.outcome
                .metrics
                .get(n)
                .and_then(|c| c.value)
                .map(|v| v.to_string())
                .unwrap_or_default()
        }));
        f.extend(m.metric_names.iter().map(|n| {
            r.outcome
                .metrics
                .get(n)
                .map(|c| c.pass.to_string())
                .unwrap_or_default()
        }));
        f.extend(m.figure_names.iter().map(|n| {
            r.outcome
                .figures
                .get(n)
                .copied()
                .flatten()
                .map(|v| v.to_string())
                .unwrap_or_default()
        }));
        f.push(r.outcome.error.clone().unwrap_or_default());
        f.push(r.log.clone());
        f.push(r.outcome.command.clone());
        s.push_str(&f.iter().map(|x| csv_field(x)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

fn params_text(r: &Row) -> String {
    let v: Vec<(String, toml::Value)> = r
        .outcome
        .params
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                toml::Value::try_from(v).unwrap_or(toml::Value::String(v.to_string())),
            )
        })
        .collect();
    describe(&v)
}

/// junit.xml: one test case per point.
pub fn junit(m: &Merged) -> Result<String, SweepError> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut report = Report::new("hilbench-sweep");
    let mut suite = TestSuite::new(format!("sweep {} over {}", m.sweep, m.scenario));
    for r in &m.rows {
        let status = match r.outcome.status.as_str() {
            "pass" => TestCaseStatus::success(),
            "fail" => {
                let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
                let bad: Vec<String> = r
                    .outcome
                    .metrics
                    .iter()
                    .filter(|(_, c)| !c.pass)
                    .map(|(n, c)| {
                        format!(
                            "{n} = {} outside [{}, {}]",
                            c.value
                                .map(|v| format!("{v:.6}"))
                                .unwrap_or_else(|| "n/a".into()),
                            c.min
                                .map(|v| v.to_string())
                                .unwrap_or_else(|| "-inf".into()),
                            c.max.map(|v| v.to_string()).unwrap_or_else(|| "inf".into())
                        )
                    })
                    .collect();
                s.set_message(bad.join("; "));
                s
            }
            _ => {
                let mut s = TestCaseStatus::non_success(NonSuccessKind::Error);
                s.set_message(format!(
                    "{}: {} (log {})",
                    r.outcome.status,
                    r.outcome.error.clone().unwrap_or_default(),
                    r.log
                ));
                s
            }
        };
        let mut case = TestCase::new(
            format!("point {} ({})", r.outcome.index, params_text(r)),
            status,
        );
        case.set_classname(format!("hilbench.sweep.{}", m.sweep));
        case.set_system_out(format!("rerun: {}", r.outcome.command));
        suite.add_test_case(case);
    }
    report.add_test_suite(suite);
    report
        .to_string()
        .map_err(|e| SweepError::Io(e.to_string()))
}
