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
//! # Two rules from the noise model (alternatives to the thesis's rule)
//!
//! The 25 % rule reads only the smoothness curve, so it deforms every frame by the same
//! fraction of its saturation, however well the undeformed model already explains the
//! landmarks: scored against the phantom's ground truth it loses most on frames near the
//! rest shape (BENCHMARKS.md). The stereo error model says how closely the landmarks
//! *can* be matched. With `D = H U_true + e`, `e` of covariance `Σ = diag(Σᵢ)`, and the
//! fit's landmark displacements `y(θ) = A(θ) D` (A the influence matrix), the residual
//! `r = D − y` of the true shape is the noise, `E‖e‖² = tr Σ`.
//!
//! * **Discrepancy principle** (Morozov; [`discrepancy_theta`]): the *smallest* θ (the
//!   most regularised, least deformed fit) whose misfit is down to the noise,
//!   `‖r(θ)‖² ≤ τ·tr Σ` (τ = 1 by default; τ > 1 deforms less). The first θ of the
//!   sweep that meets the bound is refined by bisection in log θ against its
//!   predecessor, evaluating the misfit exactly. When even the sweep's lowest θ meets
//!   it, that θ is returned and flagged (the frame is consistent with the undeformed
//!   model); when no θ meets it the landmarks cannot be matched within their error
//!   model (model error, or σ set too small): an error. This is the classical form,
//!   and it leans towards less deformation: the fit spends degrees of freedom on the
//!   noise (at least the 6 rigid modes, which every θ fits in full), so the true
//!   shape's expected misfit is `tr Σ − 2 tr(AΣ) + tr(AΣAᵀ)`, below `tr Σ` (by about
//!   6/(3m) of it as θ → 0 for isotropic noise, ≈ 5 % at m = 40 landmarks). The
//!   effective-degrees-of-freedom bound was not measured.
//! * **Unbiased predictive risk** (Mallows' C_L; [`min_risk_theta`]): the θ minimising
//!   `‖r(θ)‖² + 2 tr(A(θ)Σ) − tr Σ`, an unbiased estimate of the landmark prediction
//!   error `E‖y(θ) − H U_true‖²`: the θ that would put the fitted landmarks closest to
//!   the true ones. `tr(AΣ)` is exact and cheap in landmark space
//!   (`fit::SweepWeights::influence_trace`).
//!
//! Both take the misfit in the Euclidean norm (metres), not as `χ² = Σ rᵢᵀΣᵢ⁻¹rᵢ`
//! against its expectation 3m. The weighted form gives the lateral directions, whose
//! stereo σ is ~10× below the viewing axis's, 100× the weight, and there the errors the
//! stereo model leaves out (the head's own motion, which the ear's landmarks cannot
//! separate, 0.07–0.18 mm on the phantom; CT centroid quantisation) are as large as σ
//! itself, so its expectation 3m is wrong and the rule over- or under-fits with the
//! weighting (measured on the 0.25 mm phantom, discrepancy rule: 7/9 frames within 1.5×
//! of the best θ with identity fit weights, 6/9 with covariance weights, against 9/9 and
//! 9/9 for the Euclidean form; BENCHMARKS.md). The Euclidean misfit is dominated by the
//! viewing-axis noise, beside which those errors are small.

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

/// Result of [`discrepancy_theta`] and [`min_risk_theta`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseRuleChoice {
    /// Chosen θ.
    pub theta: f64,
    /// The misfit (discrepancy) or the risk estimate (predictive risk) at θ.
    pub value: f64,
    /// True when θ is the sweep's lowest (the least deformed fit of the sweep).
    pub at_lower_end: bool,
    /// True when θ is the sweep's highest (the risk still fell there).
    pub at_upper_end: bool,
}

/// Equal lengths, at least 3 values, then [`check_increasing_and_finite`]; `what` names
/// the values per θ, `not_finite` the (θ, value) pairs.
fn check_sweep(
    thetas: &[f64],
    values: &[f64],
    what: &'static str,
    not_finite: &'static str,
) -> Result<()> {
    let n = thetas.len();
    crate::error::check_len(what, values.len(), n)?;
    if n < 3 {
        return Err(DeformError::TooFew {
            what: "θ values of the sweep",
            found: n,
            needed: 3,
        });
    }
    check_increasing_and_finite(thetas, values, not_finite)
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

/// Morozov's discrepancy principle (module doc): the smallest θ with
/// `misfit(θ) ≤ bound`. `thetas` increasing and positive, `misfit` its value at each
/// (`‖r‖²`, m²), `misfit_at` evaluates it at any θ of the sweep's range (bisection).
pub fn discrepancy_theta(
    thetas: &[f64],
    misfit: &[f64],
    bound: f64,
    mut misfit_at: impl FnMut(f64) -> Result<f64>,
) -> Result<NoiseRuleChoice> {
    check_sweep(
        thetas,
        misfit,
        "discrepancy rule: misfit values (one per θ)",
        "discrepancy rule: (θ, misfit) at sweep index",
    )?;
    let n = thetas.len();
    if !(bound > 0.0 && bound.is_finite()) {
        return Err(DeformError::OutOfRange {
            what: "discrepancy rule: the bound (m²)",
            value: bound,
            expected: "positive and finite",
        });
    }
    if misfit[0] <= bound {
        return Ok(NoiseRuleChoice {
            theta: thetas[0],
            value: misfit[0],
            at_lower_end: true,
            at_upper_end: false,
        });
    }
    let Some(i) = misfit.iter().position(|&c| c <= bound) else {
        let least = misfit.iter().copied().fold(f64::INFINITY, f64::min);
        return Err(DeformError::NoSolution {
            what: "discrepancy rule: no θ of the sweep brings the landmark misfit down to its \
                   noise bound; the landmarks cannot be matched within their error model: \
                   check the pixel noise σ, or use another rule",
            searched: vec![
                ("largest θ", thetas[n - 1]),
                ("bound (m²)", bound),
                ("least misfit of the sweep (m²)", least),
            ],
        });
    };
    // Bisection in log θ: χ²(lo) > bound ≥ χ²(hi).
    let (mut lo, mut hi, mut misfit_hi) = (thetas[i - 1].ln(), thetas[i].ln(), misfit[i]);
    while hi - lo > 1e-9 {
        let mid = 0.5 * (lo + hi);
        let c = misfit_at(mid.exp())?;
        if !c.is_finite() {
            return Err(DeformError::NotFinite {
                what: "discrepancy rule: (θ, misfit) in the bisection",
                index: None,
                value: vec![mid.exp(), c],
            });
        }
        if c <= bound {
            (hi, misfit_hi) = (mid, c);
        } else {
            lo = mid;
        }
    }
    Ok(NoiseRuleChoice {
        theta: hi.exp(),
        value: misfit_hi,
        at_lower_end: false,
        at_upper_end: false,
    })
}

/// The θ minimising the predictive risk estimate (module doc): the least value of the
/// sweep, refined by golden-section search in log θ between its two neighbours
/// (`risk_at` evaluates the estimate at any θ of the sweep's range). At an end of the
/// sweep that end is returned and flagged.
pub fn min_risk_theta(
    thetas: &[f64],
    risk: &[f64],
    mut risk_at: impl FnMut(f64) -> Result<f64>,
) -> Result<NoiseRuleChoice> {
    check_sweep(
        thetas,
        risk,
        "predictive-risk rule: risk estimates (one per θ)",
        "predictive-risk rule: (θ, risk estimate) at sweep index",
    )?;
    let n = thetas.len();
    let i = (0..n)
        .min_by(|&a, &b| risk[a].total_cmp(&risk[b]))
        .expect("n ≥ 3");
    if i == 0 || i == n - 1 {
        return Ok(NoiseRuleChoice {
            theta: thetas[i],
            value: risk[i],
            at_lower_end: i == 0,
            at_upper_end: i == n - 1,
        });
    }
    // Golden section on [ln θ_{i−1}, ln θ_{i+1}], which brackets a minimum.
    let golden = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (thetas[i - 1].ln(), thetas[i + 1].ln());
    let mut eval = |x: f64| -> Result<f64> {
        let v = risk_at(x.exp())?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DeformError::NotFinite {
                what: "predictive-risk rule: (θ, risk estimate) in the search",
                index: None,
                value: vec![x.exp(), v],
            })
        }
    };
    let (mut c, mut d) = (b - golden * (b - a), a + golden * (b - a));
    let (mut fc, mut fd) = (eval(c)?, eval(d)?);
    while b - a > 1e-6 {
        if fc <= fd {
            (b, d, fd) = (d, c, fc);
            c = b - golden * (b - a);
            fc = eval(c)?;
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + golden * (b - a);
            fd = eval(d)?;
        }
    }
    // The sweep's own least value stays the answer if the search found nothing lower.
    let (x, v) = if fc <= fd { (c, fc) } else { (d, fd) };
    let (theta, value) = if v <= risk[i] {
        (x.exp(), v)
    } else {
        (thetas[i], risk[i])
    };
    Ok(NoiseRuleChoice {
        theta,
        value,
        at_lower_end: false,
        at_upper_end: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Logistic curves n(θ) = 1/(1 + (θc/θ)^k) on the default sweep against an
    /// independent implementation of the same rule (numpy 1.x: plateau as in the module
    /// doc, `np.polyfit(log10 θ, n, 5)`, smallest real root of p − 0.25 in the range).
    /// The deviation of the rule itself from the logistic's exact 0.25 crossing
    /// θc·3^(−1/k) is printed (it is the degree-5 fit's error over 9 decades).
    #[test]
    fn logistic_curve_crossing_matches_numpy() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        assert!((thetas[0] - 1e-3).abs() < 1e-15 && (thetas[63] / 1e6 - 1.0).abs() < 1e-12);
        for (tc, k, start, numpy) in [
            (10.0, 1.0, 40, 1.9989654043217353),
            (0.3, 0.8, 33, 0.0544389722212415),
            (100.0, 1.5, 43, 20.1418934461953),
        ] {
            let s0 = 2.0;
            let s: Vec<f64> = thetas
                .iter()
                .map(|&t| s0 + 5.0 / (1.0 + (tc / t).powf(k)))
                .collect();
            let sel = select_theta(&thetas, &s, s0, &SelectParams::default()).unwrap();
            assert_eq!(sel.plateau_start, start);
            assert!(
                (sel.theta / numpy - 1.0).abs() < 1e-6,
                "{} vs numpy {numpy}",
                sel.theta
            );
            let exact = tc * 3f64.powf(-1.0 / k);
            eprintln!(
                "logistic θc {tc} k {k}: chosen {:.4e}, exact crossing {exact:.4e} ({:.3} decades)",
                sel.theta,
                (sel.theta / exact).log10().abs()
            );
        }
    }

    /// The risk (ln θ − ln θc)² + 3 has its minimum at θc exactly; monotone risks end
    /// at the sweep's ends, flagged.
    #[test]
    fn predictive_risk_minimum_is_found_between_sweep_points() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        for tc in [0.0173, 2.5, 4.4e4] {
            let risk = |t: f64| (t.ln() - f64::ln(tc)).powi(2) + 3.0;
            let sampled: Vec<f64> = thetas.iter().map(|&t| risk(t)).collect();
            let c = min_risk_theta(&thetas, &sampled, |t| Ok(risk(t))).unwrap();
            assert!((c.theta / tc - 1.0).abs() < 1e-5, "{} vs {tc}", c.theta);
            assert!(!c.at_lower_end && !c.at_upper_end && (c.value - 3.0).abs() < 1e-9);
        }
        let rising: Vec<f64> = thetas.iter().map(|t| t.ln()).collect();
        let c = min_risk_theta(&thetas, &rising, |_| unreachable!()).unwrap();
        assert!(c.at_lower_end && c.theta == thetas[0]);
        let falling: Vec<f64> = rising.iter().map(|v| -v).collect();
        let c = min_risk_theta(&thetas, &falling, |_| unreachable!()).unwrap();
        assert!(c.at_upper_end && c.theta == thetas[63]);
        let mut bad = rising.clone();
        bad[3] = f64::INFINITY;
        assert!(min_risk_theta(&thetas, &bad, Ok).is_err());
    }

    /// A misfit a/(1 + θ/θc) + b crosses the bound T at θc·(a/(T − b) − 1) exactly.
    #[test]
    fn discrepancy_finds_the_analytic_crossing() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        let (a, b, tc) = (120.0, 20.0, 3.0);
        let chi2 = |t: f64| a / (1.0 + t / tc) + b;
        let sampled: Vec<f64> = thetas.iter().map(|&t| chi2(t)).collect();
        for target in [30.0, 60.0, 130.0] {
            let d = discrepancy_theta(&thetas, &sampled, target, |t| Ok(chi2(t))).unwrap();
            let exact = tc * (a / (target - b) - 1.0);
            assert!(!d.at_lower_end);
            assert!(
                (d.theta / exact - 1.0).abs() < 1e-8,
                "{} vs {exact}",
                d.theta
            );
            assert!(d.value <= target && (d.value - target).abs() < 1e-6 * target);
        }
        // Already consistent at the lowest θ: returned as is, flagged.
        let d = discrepancy_theta(&thetas, &sampled, 150.0, |_| unreachable!()).unwrap();
        assert!(d.at_lower_end && d.theta == thetas[0]);
        // Never consistent: an error that says why.
        let e = discrepancy_theta(&thetas, &sampled, 19.0, |t| Ok(chi2(t)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot be matched") && e.contains("σ"), "{e}");
        // Bad input.
        assert!(discrepancy_theta(&thetas, &sampled[1..], 30.0, |t| Ok(chi2(t))).is_err());
        assert!(discrepancy_theta(&thetas, &sampled, f64::NAN, |t| Ok(chi2(t))).is_err());
        let mut bad = sampled.clone();
        bad[5] = f64::NAN;
        assert!(discrepancy_theta(&thetas, &bad, 30.0, |t| Ok(chi2(t))).is_err());
    }

    #[test]
    fn no_saturation_is_an_error() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        let s: Vec<f64> = thetas.iter().map(|t| t.log10()).collect();
        let e = select_theta(&thetas, &s, -3.0, &SelectParams::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("saturation"), "{e}");
    }
    /// The thesis's caption form (span to the maximum observed): on a curve that
    /// overshoots its plateau the threshold sits higher, so θ is larger than with the
    /// plateau's span; the normalisation is exactly (s − s₀)/(max − s₀) and the fitted
    /// polynomial meets the threshold at the chosen θ; a curve still rising at the end
    /// (no plateau) is refused by the saturation form and accepted by this one.
    #[test]
    fn span_to_the_maximum_observed_is_the_caption_form() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        let overshoot: Vec<f64> = thetas
            .iter()
            .map(|&t| {
                let x = t.log10();
                1.0 / (1.0 + (10.0 / t)) + 0.5 * (-(x - 2.0) * (x - 2.0)).exp()
            })
            .collect();
        let sat = select_theta(&thetas, &overshoot, 0.0, &SelectParams::default()).unwrap();
        let params = SelectParams {
            span: Span::MaximumObserved,
            ..SelectParams::default()
        };
        let max = select_theta(&thetas, &overshoot, 0.0, &params).unwrap();
        let peak = overshoot.iter().copied().fold(f64::MIN, f64::max);
        assert_eq!(max.saturation, peak);
        for (n, s) in max.normalised.iter().zip(&overshoot) {
            assert!((n - s / peak).abs() < 1e-15);
        }
        let x = (max.theta.log10() - max.scaling.0) / max.scaling.1;
        assert!((poly(&max.coefficients, x) - 0.25).abs() < 1e-9);
        assert!(max.theta > sat.theta, "{} vs {}", max.theta, sat.theta);
        // Still rising at 10⁶: no plateau.
        let rising: Vec<f64> = thetas.iter().map(|&t| 1.0 / (1.0 + 1e5 / t)).collect();
        assert!(select_theta(&thetas, &rising, 0.0, &SelectParams::default()).is_err());
        assert!(select_theta(&thetas, &rising, 0.0, &params).is_ok());
    }
}
