//! θ from the stereo noise model: two alternatives to the thesis's 25 % rule (module
//! doc of [`super`] for that rule).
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

use super::check_increasing_and_finite;
use crate::error::{DeformError, Result};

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
