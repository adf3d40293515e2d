//! design-report.html of `bench design mivida`: tables beside the paper's
//! numbers and SVG plots (plotters, embedded): σ̄(S(e^{jω}, θ)) for several θ
//! with σ̄(P1), σ̄(P2) (the paper's Fig. 7), the η iterations, the
//! certificate's IQC values over frequency and the frozen-θ spectral radii.

use super::mivida::{sens_sigma, ExactPlant, MividaDesign, MividaDesignConfig};
use crate::BenchError;
use controllers::lpv::{lmis, DesignData, Notch};

use crate::svg_plot::Series;

fn plot(title: &str, xlabel: &str, ylabel: &str, logx: bool, series: &[Series]) -> String {
    let axes = crate::svg_plot::Axes { logx, logy: false };
    crate::svg_plot::lines(title, xlabel, ylabel, axes, series)
}

fn db(x: f64) -> f64 {
    20.0 * x.max(1e-300).log10()
}

fn fmt_iv(v: Option<[f64; 2]>) -> String {
    v.map(|x| format!("[{:.2}, {:.2}]", x[0], x[1]))
        .unwrap_or_else(|| "n/a".into())
}

/// The HTML report.
pub fn html(
    cfg: &MividaDesignConfig,
    notch: &Notch,
    plant: &ExactPlant,
    data: &DesignData,
    d: &MividaDesign,
) -> Result<String, BenchError> {
    let k = &d.alg1.k;
    let fgrid: Vec<f64> = (0..1200)
        .map(|i| 1.0 + 0.4 * i as f64)
        .filter(|f| *f < 499.5)
        .collect();
    let (p2, p1) = plant.frf(&fgrid)?;
    let om = |f: f64| 2.0 * std::f64::consts::PI * f * notch.ts_s;
    let cert_iv = d
        .certs
        .iter()
        .rev()
        .find(|c| c.name != "norate")
        .map(|c| c.cert.rho_interval_hz)
        .unwrap_or([cfg.rho_bar_hz; 2]);
    let rhos = [
        cert_iv[0],
        0.5 * (cert_iv[0] + cfg.rho_bar_hz),
        cfg.rho_bar_hz,
        0.5 * (cert_iv[1] + cfg.rho_bar_hz),
        cert_iv[1],
    ];
    let mut fig7: Vec<Series> = rhos
        .iter()
        .map(|&r| {
            (
                format!("σ̄(S), ρ = {r:.1} Hz"),
                fgrid
                    .iter()
                    .zip(&p2)
                    .map(|(&f, p)| (f, db(sens_sigma(notch, om(f), p, k, notch.theta(r)))))
                    .collect(),
            )
        })
        .collect();
    let smax = |m: &lpv_c::CMat| m.singular_values().iter().fold(0.0f64, |a, &b| a.max(b));
    fig7.push((
        "σ̄(P2)/σ_p".into(),
        fgrid
            .iter()
            .zip(&p2)
            .map(|(&f, p)| (f, db(smax(p) / data.p2_scale)))
            .collect(),
    ));
    fig7.push((
        "σ̄(P1)/peak".into(),
        fgrid
            .iter()
            .zip(&p1)
            .map(|(&f, p)| (f, db(smax(p) / data.p1_scale)))
            .collect(),
    ));
    let it = |r: &controllers::lpv::Alg1Result| -> Vec<(f64, f64)> {
        r.iterations
            .iter()
            .enumerate()
            .map(|(i, x)| ((i + 1) as f64, x.eta_hz))
            .collect()
    };
    let etas = vec![
        ("no-rate (ref. [17])".to_string(), it(&d.norate)),
        ("Algorithm 1 (ζ bound)".to_string(), it(&d.alg1)),
    ];
    let mut iqc: Vec<Series> = Vec::new();
    let mut frozen: Vec<Series> = Vec::new();
    for c in &d.certs {
        // The multiplier that certified the interval (certify::Certificate::multiplier).
        let mult = c.cert.multiplier.clone();
        let (kk, ch) = match c.name {
            "norate" => (&d.norate.k, lmis::Channel::NoRate),
            "alg1" => (
                k,
                lmis::Channel::RateBounded {
                    zeta_hz: cfg.zeta_hz,
                },
            ),
            _ => {
                if d.alg2.is_none() {
                    continue;
                }
                (
                    k,
                    lmis::Channel::RateBounded {
                        zeta_hz: cfg.zeta_hz,
                    },
                )
            }
        };
        let (cp2, _) = plant.frf(&c.grid_hz)?;
        let v: Vec<(f64, f64)> = c
            .grid_hz
            .iter()
            .zip(&cp2)
            .filter_map(|(&f, p)| {
                lmis::t_pq(notch, om(f), p, kk, ch).map(|t| (f, mult.iqc_value(&t)))
            })
            .map(|(f, v)| (f, -(-v).max(1e-12).log10()))
            .collect();
        iqc.push((format!("{}: −log10(−λmax) (lower is safer)", c.name), v));
        if let Some(fz) = &c.cert.frozen {
            frozen.push((c.name.to_string(), fz.radius.clone()));
        }
    }
    let m = &d.summary["metrics"];
    let mut h = String::new();
    h.push_str(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>MIVIDA LPV design</title>",
    );
    h.push_str("<style>body{font-family:sans-serif;max-width:1000px;margin:auto}td,th{border:1px solid #aaa;padding:3px 8px}table{border-collapse:collapse}</style></head><body>");
    h.push_str("<h1>MIVIDA data-driven LPV design (Klauser &amp; Karimi; issue 4)</h1>");
    h.push_str(&format!(
        "<p>FRF: <code>{}</code>; order n = {}; β = {}; ρ̄ = {} Hz; ζ = {} Hz; W = {} dB; g_min = {} (scaled); σ_p = {:.4e}. N after K (<code>n_position = \"output\"</code>), u = −K N a.</p>",
        d.summary["frf"].as_str().unwrap_or(""), cfg.order, cfg.beta, cfg.rho_bar_hz, cfg.zeta_hz, cfg.w_db, cfg.g_min, data.p2_scale
    ));
    h.push_str("<h2>Stability intervals</h2><table><tr><th>design</th><th>η (Hz)</th><th>certified interval (Hz)</th><th>paper (hardware)</th></tr>");
    let row = |name: &str, eta: &serde_json::Value, iv: &serde_json::Value, paper: &str| {
        let iv: Option<[f64; 2]> = serde_json::from_value(iv.clone()).ok();
        format!(
            "<tr><td>{name}</td><td>{}</td><td>{}</td><td>{paper}</td></tr>",
            eta.as_f64()
                .map(|x| format!("{x:.3}"))
                .unwrap_or("n/a".into()),
            fmt_iv(iv)
        )
    };
    h.push_str(&row(
        "no-rate (ref. [17])",
        &m["eta_norate"],
        &m["rho_interval_norate_hz"],
        "[44, 76]",
    ));
    h.push_str(&row(
        "Algorithm 1",
        &m["eta_alg1"],
        &m["rho_interval_alg1_hz"],
        "[54, 66]",
    ));
    h.push_str(&row(
        "Algorithm 2",
        &m["eta_alg2"],
        &m["rho_interval_alg2_hz"],
        "[16, 104]",
    ));
    h.push_str("</table>");
    h.push_str("<h2>Certificate</h2><table><tr><th>design</th><th>freqs</th><th>η claimed</th><th>η certified</th><th>multiplier family</th><th>IQC margin at claim</th><th>IQC margin</th><th>worst at (Hz)</th><th>perf margin</th><th>worst at (Hz)</th><th>frozen worst radius</th><th>ok</th></tr>");
    for c in &d.certs {
        let x = &c.cert;
        h.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.2}</td><td>{:.4}</td><td>{:.2}</td><td>{:.6}</td><td>{}</td></tr>",
            c.name, x.n_freqs, x.eta_claimed_hz, x.eta_certified_hz, x.family, x.iqc_margin_claimed, x.iqc_margin, x.iqc_worst_f_hz, x.perf_margin, x.perf_worst_f_hz,
            x.frozen.as_ref().map(|f| f.worst_radius).unwrap_or(f64::NAN), x.ok
        ));
    }
    h.push_str("</table>");
    h.push_str("<h3>Stability of every frozen θ: eigenvalues (emulator model) beside the Nyquist count (identified FRF only)</h3><ul>");
    for c in &d.certs {
        h.push_str(&format!(
            "<li>{}: eigenvalues: worst spectral radius {:.6} ({}); {}</li>",
            c.name,
            c.cert
                .frozen
                .as_ref()
                .map(|f| f.worst_radius)
                .unwrap_or(f64::NAN),
            if c.cert.frozen.as_ref().is_some_and(|f| f.stable) {
                "stable"
            } else {
                "NOT stable"
            },
            super::mivida::nyquist_text(c)
        ));
    }
    h.push_str("</ul>");
    for c in &d.certs {
        let x = &c.cert;
        if x.family != "claimed" {
            h.push_str(&format!(
                "<p>{}: the claimed η = {:.4} Hz fails (2) on the exact plant (IQC margin {:.3e}); backed off to the certified η = {:.4} Hz (multiplier family \"{}\", certify.rs), interval [{:.2}, {:.2}] Hz.</p>",
                c.name, x.eta_claimed_hz, x.iqc_margin_claimed, x.eta_certified_hz, x.family, x.rho_interval_hz[0], x.rho_interval_hz[1]
            ));
        }
    }
    h.push_str(&format!(
        "<p>Wall time {:.1} s, peak memory {:.0} MB (getrusage). K's largest pole modulus {:.3} (K may be unstable alone: never run it open loop).</p>",
        d.wall_s,
        d.peak_rss_mb,
        k.pole_moduli().into_iter().fold(0.0f64, f64::max)
    ));
    h.push_str("<h2>Sensitivity (cf. the paper's Fig. 7), exact plant</h2>");
    h.push_str(&plot(
        "σ̄(S(e^{jω}, θ)) and the plant",
        "frequency (Hz)",
        "dB",
        true,
        &fig7,
    ));
    h.push_str("<h2>Algorithm 1 iterations</h2>");
    h.push_str(&plot(
        "η per iteration",
        "iteration",
        "η (Hz, linearised)",
        false,
        &etas,
    ));
    h.push_str("<h2>Certificate: IQC inequality (2) over frequency</h2>");
    h.push_str(&plot(
        "IQC value on the certificate grid",
        "frequency (Hz)",
        "−log10(−λmax)",
        true,
        &iqc,
    ));
    h.push_str("<h2>Frozen-θ closed-loop spectral radius (emulator's linear model)</h2>");
    h.push_str(&plot(
        "spectral radius vs frozen ρ",
        "ρ (Hz)",
        "max |λ|",
        false,
        &frozen,
    ));
    h.push_str("<h2>Algorithm 1 log</h2><pre>");
    h.push_str(&serde_json::to_string_pretty(&d.summary["iterations"]).unwrap_or_default());
    h.push_str("</pre></body></html>");
    Ok(h)
}

mod lpv_c {
    pub use controllers::lpv::CMat;
}
