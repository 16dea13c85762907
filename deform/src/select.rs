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

// `!(x > 0.0)` is deliberate: it rejects NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::error::{DeformError, Result};

/// `n` values log-spaced from `lo` to `hi` (inclusive).
pub fn log_sweep(lo: f64, hi: f64, n: usize) -> Result<Vec<f64>> {
    if !(lo > 0.0 && hi > lo && hi.is_finite() && n >= 2) {
        return Err(DeformError::Invalid(format!(
            "θ sweep: need 0 < lo < hi and n ≥ 2, got lo {lo}, hi {hi}, n {n}"
        )));
    }
    let (a, b) = (lo.log10(), hi.log10());
    Ok((0..n)
        .map(|i| 10f64.powf(a + (b - a) * i as f64 / (n - 1) as f64))
        .collect())
}

/// Parameters of [`select_theta`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectParams {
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
    if smoothness.len() != n || n < params.degree + 2 {
        return Err(DeformError::Invalid(format!(
            "θ selection: {n} θ values and {} smoothness values (need equal, > degree + 1 = {})",
            smoothness.len(),
            params.degree + 1
        )));
    }
    if thetas.windows(2).any(|w| !(w[1] > w[0])) || !(thetas[0] > 0.0) {
        return Err(DeformError::Invalid(
            "θ selection: θ values must be positive and increasing".into(),
        ));
    }
    if let Some(i) = smoothness.iter().position(|v| !v.is_finite()) {
        return Err(DeformError::Invalid(format!(
            "θ selection: smoothness at θ = {:e} is not finite",
            thetas[i]
        )));
    }
    if !(0.0..1.0).contains(&params.threshold) || params.threshold == 0.0 {
        return Err(DeformError::Invalid(format!(
            "θ selection: threshold {} must be in (0, 1)",
            params.threshold
        )));
    }
    let last = smoothness[n - 1];
    let span = (last - undeformed).abs();
    if !(span > 0.0) {
        return Err(DeformError::Invalid(
            "θ selection: the smoothness never leaves its undeformed value".into(),
        ));
    }
    let mut start = n - 1;
    while start > 0 && (smoothness[start - 1] - last).abs() <= params.saturation_rel_tol * span {
        start -= 1;
    }
    let plateau = n - start;
    if plateau < params.saturation_min_points {
        return Err(DeformError::Invalid(format!(
            "θ selection: no upper saturation within the sweep (only {plateau} trailing values \
             within {} % of the span); extend θ_max beyond {:e}",
            100.0 * params.saturation_rel_tol,
            thetas[n - 1]
        )));
    }
    let saturation = smoothness[start..].iter().sum::<f64>() / plateau as f64;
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
    if !crate::smallmat::cholesky_solve(&mut ata, &mut atb, m) {
        return Err(DeformError::Invalid(
            "θ selection: polynomial least squares is singular".into(),
        ));
    }
    let coefficients = atb;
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
    let t = cross.ok_or_else(|| {
        DeformError::Invalid(format!(
            "θ selection: the fitted curve never rises through {} within the sweep",
            params.threshold
        ))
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

    #[test]
    fn no_saturation_is_an_error() {
        let thetas = log_sweep(1e-3, 1e6, 64).unwrap();
        let s: Vec<f64> = thetas.iter().map(|t| t.log10()).collect();
        let e = select_theta(&thetas, &s, -3.0, &SelectParams::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("saturation"), "{e}");
    }
}
