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
