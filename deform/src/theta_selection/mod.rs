//! Choice of the weight θ from the smoothness curve (thesis chapter 4, Fig. 4.3, 4.5).
//!
//! Given a smoothness measure `s(θ)` on a log-spaced sweep ([`log_sweep`], default
//! 10⁻³ … 10⁶, 64 values) and its value `s₀` for the undeformed model (mean curvature of
//! the CT model, or 0 for the surface energy):
//!
//! 1. **Upper saturation.** Walking down from the largest θ, the plateau is the longest
//!    run of trailing values that stay within `saturation_rel_tol` (default 2 %) of the
//!    span `|s_last − s₀|` from the last value; it must hold at least
//!    `saturation_min_points` (default 3) values, otherwise the sweep did not reach
//!    saturation and the selection is an error (extend θ_max). `s_sat` is the plateau's
//!    mean.
//! 2. **Normalisation.** `n(θ) = (s(θ) − s₀)/(s_sat − s₀)` (0 undeformed, 1 saturated).
//! 3. **Polynomial.** A least-squares polynomial of degree 5 (default) in `x = log₁₀ θ`
//!    (fitted in the centred, scaled variable `(x − x̄)/x_half` for conditioning) through
//!    all `(x_i, n_i)`: it keeps noisy cusps from moving the choice (thesis 4.1).
//! 4. **Crossing.** θ is the smallest `x` at which the polynomial reaches the threshold
//!    (default 0.25), found on a 4096-point grid over the sweep and refined by bisection.
//!
//! The two rules from the stereo noise model ([`discrepancy_theta`], [`min_risk_theta`])
//! are in `noise_rules.rs`.

// `!(x > 0.0)` is deliberate: it rejects NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::error::{DeformError, Result};

/// `n` values log-spaced from `lo` to `hi` (inclusive).
pub fn log_sweep(lo: f64, hi: f64, n: usize) -> Result<Vec<f64>> {
    if !(lo > 0.0) {
        return Err(DeformError::OutOfRange {
            what: "θ sweep: lo",
            value: lo,
            expected: "> 0",
        });
    }
    if !(hi > lo && hi.is_finite()) {
        return Err(DeformError::OutOfRange {
            what: "θ sweep: hi",
            value: hi,
            expected: "finite and > lo",
        });
    }
    if n < 2 {
        return Err(DeformError::TooFew {
            what: "θ sweep: values",
            found: n,
            needed: 2,
        });
    }
    let (a, b) = (lo.log10(), hi.log10());
    Ok((0..n)
        .map(|i| 10f64.powf(a + (b - a) * i as f64 / (n - 1) as f64))
        .collect())
}

/// What the threshold is a fraction of: the span from the undeformed model's measure
/// `s₀` to `s_sat`, which the thesis words two ways.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Span {
    /// `s_sat` = the mean of the upper plateau (steps 1–2 of the module doc; thesis 4.1
    /// and 4.2, "the upper saturation values"). Default.
    #[default]
    Saturation,
    /// `s_sat` = the value farthest from `s₀` observed over the sweep (thesis Fig. 4.3
    /// caption, "the maximum curvature value observed"); no plateau is required.
    MaximumObserved,
}

/// Parameters of [`select_theta`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectParams {
    /// The span the threshold is a fraction of (default [`Span::Saturation`]).
    pub span: Span,
    /// Threshold on the normalised smoothness (default 0.25, thesis 4.1).
    pub threshold: f64,
    /// Degree of the least-squares polynomial in log₁₀ θ (default 5).
    pub degree: usize,
    /// Plateau tolerance, fraction of the span (default 0.02).
    pub saturation_rel_tol: f64,
    /// Fewest values in the plateau (default 3).
    pub saturation_min_points: usize,
}

impl Default for SelectParams {
    fn default() -> Self {
        SelectParams {
            span: Span::Saturation,
            threshold: 0.25,
            degree: 5,
            saturation_rel_tol: 0.02,
            saturation_min_points: 3,
        }
    }
}

/// Result of [`select_theta`].
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    /// Chosen θ.
    pub theta: f64,
    /// Upper saturation value `s_sat`.
    pub saturation: f64,
    /// Index of the first θ of the plateau.
    pub plateau_start: usize,
    /// Normalised smoothness per θ of the sweep.
    pub normalised: Vec<f64>,
    /// Polynomial evaluated at each θ of the sweep.
    pub fitted: Vec<f64>,
    /// Polynomial coefficients (ascending powers of `(log₁₀θ − centre)/half_width`).
    pub coefficients: Vec<f64>,
    /// Centre and half width of the scaled variable.
    pub scaling: (f64, f64),
}

fn poly(c: &[f64], t: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &a| acc * t + a)
}

/// Selects θ from a sweep (see the module doc). `thetas` must be increasing and
/// positive, `smoothness` finite, both of the same length (> degree + 1).
pub fn select_theta(
    thetas: &[f64],
    smoothness: &[f64],
    undeformed: f64,
    params: &SelectParams,
) -> Result<Selection> {
    let n = thetas.len();
    crate::error::check_len(
        "θ selection: smoothness values (one per θ value)",
        smoothness.len(),
        n,
    )?;
    if n < params.degree + 2 {
        return Err(DeformError::TooFew {
            what: "θ selection: θ values (more than the polynomial degree + 1)",
            found: n,
            needed: params.degree + 2,
        });
    }
    check_increasing_and_finite(
        thetas,
        smoothness,
        "θ selection: (θ, smoothness) at sweep index",
    )?;
    if !(0.0..1.0).contains(&params.threshold) || params.threshold == 0.0 {
        return Err(DeformError::OutOfRange {
            what: "θ selection: threshold",
            value: params.threshold,
            expected: "in (0, 1)",
        });
    }
    let last = smoothness[n - 1];
    let span = (last - undeformed).abs();
    if !(span > 0.0) {
        return Err(DeformError::Degenerate {
            what: "θ selection: the smoothness never leaves its undeformed value",
            measured: vec![
                ("undeformed smoothness", undeformed),
                ("last smoothness", last),
            ],
        });
    }
    let mut start = n - 1;
    while start > 0 && (smoothness[start - 1] - last).abs() <= params.saturation_rel_tol * span {
        start -= 1;
    }
    let plateau = n - start;
    if params.span == Span::MaximumObserved {
        let extreme = smoothness
            .iter()
            .copied()
            .max_by(|a, b| (a - undeformed).abs().total_cmp(&(b - undeformed).abs()))
            .expect("n ≥ degree + 2");
        return fit_and_cross(thetas, smoothness, undeformed, extreme, start, params);
    }
    if plateau < params.saturation_min_points {
        return Err(DeformError::NoSolution {
            what: "θ selection: no upper saturation within the sweep (too few trailing values \
                   within the tolerance of the span); extend θ_max beyond the sweep's largest θ",
            searched: vec![
                ("trailing values", plateau as f64),
                ("needed", params.saturation_min_points as f64),
                (
                    "tolerance (% of the span)",
                    100.0 * params.saturation_rel_tol,
                ),
                ("largest θ", thetas[n - 1]),
            ],
        });
    }
    let saturation = smoothness[start..].iter().sum::<f64>() / plateau as f64;
    fit_and_cross(thetas, smoothness, undeformed, saturation, start, params)
}

/// Steps 2–4 of the module doc with the span's end `saturation` (and the plateau's
/// first index `start`, for the report).
fn fit_and_cross(
    thetas: &[f64],
    smoothness: &[f64],
    undeformed: f64,
    saturation: f64,
    start: usize,
    params: &SelectParams,
) -> Result<Selection> {
    let n = thetas.len();
    let normalised: Vec<f64> = smoothness
        .iter()
        .map(|s| (s - undeformed) / (saturation - undeformed))
        .collect();
    // Least squares in t = (x − centre)/half.
    let xs: Vec<f64> = thetas.iter().map(|t| t.log10()).collect();
    let centre = 0.5 * (xs[0] + xs[n - 1]);
    let half = 0.5 * (xs[n - 1] - xs[0]);
    let m = params.degree + 1;
    let mut ata = vec![0.0; m * m];
    let mut atb = vec![0.0; m];
    for (x, y) in xs.iter().zip(&normalised) {
        let t = (x - centre) / half;
        let pw: Vec<f64> = (0..m).map(|k| t.powi(k as i32)).collect();
        for r in 0..m {
            atb[r] += pw[r] * y;
            for c in 0..m {
                ata[r * m + c] += pw[r] * pw[c];
            }
        }
    }
    let Some(chol) = nalgebra::DMatrix::from_row_slice(m, m, &ata).cholesky() else {
        return Err(DeformError::Degenerate {
            what: "θ selection: polynomial least squares is singular",
            measured: vec![("θ values", n as f64), ("coefficients", m as f64)],
        });
    };
    let coefficients: Vec<f64> = chol.solve(&nalgebra::DVector::from_vec(atb)).data.into();
    let f = |t: f64| poly(&coefficients, t) - params.threshold;
    const GRID: usize = 4096;
    let mut cross = None;
    let mut prev = f(-1.0);
    for i in 1..=GRID {
        let t = -1.0 + 2.0 * i as f64 / GRID as f64;
        let cur = f(t);
        if prev < 0.0 && cur >= 0.0 {
            let (mut a, mut b) = (t - 2.0 / GRID as f64, t);
            for _ in 0..60 {
                let mid = 0.5 * (a + b);
                if f(mid) < 0.0 {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            cross = Some(0.5 * (a + b));
            break;
        }
        prev = cur;
    }
    let t = cross.ok_or_else(|| DeformError::NoSolution {
        what: "θ selection: the fitted curve never rises through the threshold within the \
                   sweep",
        searched: vec![("threshold", params.threshold)],
    })?;
    let fitted = xs
        .iter()
        .map(|x| poly(&coefficients, (x - centre) / half))
        .collect();
    Ok(Selection {
        theta: 10f64.powf(centre + half * t),
        saturation,
        plateau_start: start,
        normalised,
        fitted,
        coefficients,
        scaling: (centre, half),
    })
}

/// θ positive and increasing, every value finite (`not_finite` names the (θ, value)
/// pairs in the error).
fn check_increasing_and_finite(
    thetas: &[f64],
    values: &[f64],
    not_finite: &'static str,
) -> Result<()> {
    if !(thetas[0] > 0.0) {
        return Err(DeformError::OutOfRange {
            what: "first θ of the sweep",
            value: thetas[0],
            expected: "> 0 (θ values must be positive and increasing)",
        });
    }
    if let Some(i) = thetas.windows(2).position(|w| !(w[1] > w[0])) {
        return Err(DeformError::OutOfRange {
            what: "θ of the sweep after a larger or equal one",
            value: thetas[i + 1],
            expected: "> the previous θ (θ values must be positive and increasing)",
        });
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(DeformError::NotFinite {
            what: not_finite,
            index: Some(i),
            value: vec![thetas[i], values[i]],
        });
    }
    Ok(())
}

mod noise_rules;
pub use noise_rules::{discrepancy_theta, min_risk_theta, NoiseRuleChoice};

#[cfg(test)]
mod tests;
