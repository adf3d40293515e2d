//! Design-grid placement. A linear base grid (≥ 2n + 1 points: a log grid
//! made the matrix of z⁻ⁱ terms singular to 1e-15, `reference-notes.md`),
//! points packed round the notch of N̄ (≈ 1 Hz wide at β = 0.997) and round
//! the plant's lightly damped modes; the worst violators of a fine-grid
//! check are added later ([`super::alg1`]).

/// Grid parameters (Hz).
#[derive(Debug, Clone, PartialEq)]
pub struct GridConfig {
    /// Points of the linear base grid over the data range.
    pub n_base: usize,
    /// Half-width of the packed band round ρ̄, Hz.
    pub notch_span_hz: f64,
    /// Spacing in that band, Hz.
    pub notch_step_hz: f64,
    /// At most this many modes (σ̄(P2) peaks) get packed points.
    pub max_modes: usize,
    /// Half-width round each mode, Hz.
    pub mode_span_hz: f64,
    /// Spacing round each mode, Hz.
    pub mode_step_hz: f64,
}

fn band(c: f64, span: f64, step: f64) -> Vec<f64> {
    if step <= 0.0 || span <= 0.0 {
        return vec![c];
    }
    let k = (span / step).round() as i64;
    (-k..=k).map(|i| c + i as f64 * step).collect()
}

/// Sort, clip to [lo, hi] and drop near-duplicates.
pub fn tidy(mut f: Vec<f64>, lo: f64, hi: f64) -> Vec<f64> {
    f.retain(|x| x.is_finite() && *x >= lo && *x <= hi);
    f.sort_by(|a, b| a.total_cmp(b));
    f.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    f
}

/// The design grid on the data range [lo, hi] Hz.
pub fn design_grid(
    cfg: &GridConfig,
    lo: f64,
    hi: f64,
    rho_bar_hz: f64,
    modes_hz: &[f64],
) -> Vec<f64> {
    let nb = cfg.n_base.max(2);
    let mut f: Vec<f64> = (0..nb)
        .map(|i| lo + (hi - lo) * i as f64 / (nb - 1) as f64)
        .collect();
    f.extend(band(rho_bar_hz, cfg.notch_span_hz, cfg.notch_step_hz));
    for &m in modes_hz.iter().take(cfg.max_modes) {
        f.extend(band(m, cfg.mode_span_hz, cfg.mode_step_hz));
    }
    tidy(f, lo, hi)
}

/// Every interval of `grid` cut into `factor` pieces (a grid `factor` times
/// finer), optionally extended by `factor` points to [lo, hi].
pub fn refine(grid: &[f64], factor: usize, lo: f64, hi: f64) -> Vec<f64> {
    let factor = factor.max(1);
    let mut g: Vec<f64> = grid.to_vec();
    if let (Some(&a), Some(&b)) = (grid.first(), grid.last()) {
        if lo < a {
            g.insert(0, lo);
        }
        if hi > b {
            g.push(hi);
        }
    }
    let mut out = Vec::with_capacity(g.len() * factor);
    for w in g.windows(2) {
        for i in 0..factor {
            out.push(w[0] + (w[1] - w[0]) * i as f64 / factor as f64);
        }
    }
    if let Some(&l) = g.last() {
        out.push(l);
    }
    tidy(out, lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_are_sorted_and_refined_tenfold() {
        let cfg = GridConfig {
            n_base: 81,
            notch_span_hz: 3.0,
            notch_step_hz: 0.1,
            max_modes: 2,
            mode_span_hz: 1.0,
            mode_step_hz: 0.25,
        };
        let g = design_grid(&cfg, 1.0, 499.0, 60.0, &[25.3, 60.0]);
        assert!(g.windows(2).all(|w| w[1] > w[0]));
        assert!(
            g.iter()
                .filter(|f| (**f - 60.0).abs() <= 3.0 + 1e-9)
                .count()
                >= 61
        );
        let fine = refine(&g, 10, 1.0, 499.0);
        assert_eq!(fine.len(), (g.len() - 1) * 10 + 1);
    }
}
