//! Analytic far fields of the baffle/sphere validation cases (issue 5), as series.
//!
//! Time convention e^{−iωt}; outgoing waves are hₙ = hₙ⁽¹⁾ = jₙ + i yₙ, and the far field
//! u∞ is defined by u(r x̂) ≈ u∞(x̂) e^{ikr}/r (the convention of `acoustics::Beampattern`).
//! The polar angle θ is measured from +z (the piston's normal; the axis through the
//! monopole and through the cap's centre).
//!
//! **Baffled piston** (radius a, rigid infinite baffle), directivity
//!   D(θ) = 2 J₁(x)/x,  x = ka sin θ,  D(0) = 1.
//!
//! **Monopole outside a rigid sphere** (radius a, unit point source e^{ikR}/(4πR) on the
//! +z axis at r₀ ≥ a):
//!   u∞(θ) = (1/4π) Σₙ (2n+1)(−i)ⁿ [jₙ(kr₀) − jₙ′(ka) hₙ(kr₀)/hₙ′(ka)] Pₙ(cos θ).
//! In free space (no sphere) only the jₙ(kr₀) part remains and sums to
//! (1/4π) e^{−ikr₀ cos θ}, the far field of e^{ik|x−y|}/(4π|x−y|). At r₀ = a the bracket is
//! i/((ka)² hₙ′(ka)) by the Wronskian jₙyₙ′ − jₙ′yₙ = 1/x².
//!
//! **Vibrating polar cap on a rigid sphere** (cap θ ≤ θ₀ centred on +z, unit normal
//! velocity on the cap, zero elsewhere; lengths in units of a, i.e. a = 1, and ρc = 1):
//! with v(θ) = Σ Vₙ Pₙ(cos θ), Vₙ = (2n+1)/2 ∫_{cos θ₀}^1 Pₙ dμ, i.e.
//! V₀ = (1 − cos θ₀)/2, Vₙ = (Pₙ₋₁(cos θ₀) − Pₙ₊₁(cos θ₀))/2, and the radiation condition,
//!   p∞(θ) = (1/k) Σₙ (−i)ⁿ Vₙ Pₙ(cos θ) / hₙ′(ka)   (k = ka for a = 1).
//! For another radius multiply by a; for other ρc and velocity by ρc·v.
//! As θ₀ → 0 this tends to −ik·Q times the r₀ = a monopole field, Q = 2πa²(1 − cos θ₀)
//! the volume velocity (p = −ikρc Q · e^{ikR}/(4πR) for a small source).
//!
//! Terms: n = 0..N with N = ⌈x + 4.05 x^{1/3} + 10⌉, x = max(ka, kr₀).
//! Spherical Bessel functions: jₙ by Miller's downward recurrence normalised to
//! j₀ = sin x/x (or j₁ where |j₀| is small), yₙ by upward recurrence from
//! y₀ = −cos x/x, y₁ = −cos x/x² − sin x/x (stable upwards), derivatives
//! fₙ′ = fₙ₋₁ − (n+1)/x · fₙ, f₀′ = −f₁. J₁ by Miller's recurrence for Jₙ with the
//! normalisation J₀ + 2 Σ J₂ₖ = 1.

use num_complex::Complex64;

/// Number of series terms for argument x: ⌈x + 4.05 x^{1/3} + 10⌉.
pub fn series_terms(x: f64) -> usize {
    (x + 4.05 * x.cbrt() + 10.0).ceil() as usize
}

/// jₙ(x) for n = 0..=n_max (Miller's downward recurrence).
pub fn spherical_jn(n_max: usize, x: f64) -> Vec<f64> {
    let mut out = vec![0.0; n_max + 1];
    if x.abs() < 1e-300 {
        out[0] = 1.0;
        return out;
    }
    let start = n_max.max(x.abs().ceil() as usize) + 30 + (x.abs().sqrt() * 4.0) as usize;
    let mut f_next = 0.0f64; // f_{k+1}
    let mut f = 1e-300f64; // f_k
    let mut vals = vec![0.0f64; n_max + 2];
    for k in (1..=start).rev() {
        // f_{k−1} = (2k+1)/x f_k − f_{k+1}
        let f_prev = (2 * k + 1) as f64 / x * f - f_next;
        f_next = f;
        f = f_prev;
        if k - 1 <= n_max + 1 {
            vals[k - 1] = f;
        }
        if k <= n_max + 1 {
            vals[k] = f_next;
        }
        if f.abs() > 1e250 {
            f *= 1e-250;
            f_next *= 1e-250;
            for v in vals.iter_mut() {
                *v *= 1e-250;
            }
        }
    }
    let (s, c) = x.sin_cos();
    let j0 = s / x;
    let j1 = s / (x * x) - c / x;
    let scale = if j0.abs() >= j1.abs() {
        j0 / vals[0]
    } else {
        j1 / vals[1]
    };
    for n in 0..=n_max {
        out[n] = vals[n] * scale;
    }
    out
}

/// yₙ(x) for n = 0..=n_max (upward recurrence), x > 0.
pub fn spherical_yn(n_max: usize, x: f64) -> Vec<f64> {
    let (s, c) = x.sin_cos();
    let mut out = vec![0.0; n_max + 1];
    out[0] = -c / x;
    if n_max >= 1 {
        out[1] = -c / (x * x) - s / x;
    }
    for n in 1..n_max {
        out[n + 1] = (2 * n + 1) as f64 / x * out[n] - out[n - 1];
    }
    out
}

/// Derivatives fₙ′ from values fₙ (n = 0..len−1; the last needs fₙ₊₁, so pass one extra).
fn derivatives<T>(f: &[T], x: f64) -> Vec<T>
where
    T: Copy
        + std::ops::Sub<Output = T>
        + std::ops::Mul<f64, Output = T>
        + std::ops::Neg<Output = T>,
{
    let n = f.len() - 1;
    (0..n)
        .map(|k| {
            if k == 0 {
                -f[1]
            } else {
                f[k - 1] - f[k] * ((k + 1) as f64 / x)
            }
        })
        .collect()
}

/// hₙ(x) = jₙ(x) + i yₙ(x) for n = 0..=n_max.
pub fn spherical_hn(n_max: usize, x: f64) -> Vec<Complex64> {
    let j = spherical_jn(n_max, x);
    let y = spherical_yn(n_max, x);
    j.iter()
        .zip(&y)
        .map(|(&a, &b)| Complex64::new(a, b))
        .collect()
}

/// Legendre polynomials P₀..P_{n_max} at μ.
pub fn legendre(n_max: usize, mu: f64) -> Vec<f64> {
    let mut p = vec![0.0; n_max + 1];
    p[0] = 1.0;
    if n_max >= 1 {
        p[1] = mu;
    }
    for n in 1..n_max {
        p[n + 1] = ((2 * n + 1) as f64 * mu * p[n] - n as f64 * p[n - 1]) / (n + 1) as f64;
    }
    p
}

/// Bessel function J₁(x) (Miller's recurrence, normalised by J₀ + 2 Σ J₂ₖ = 1).
pub fn bessel_j1(x: f64) -> f64 {
    if x < 0.0 {
        return -bessel_j1(-x);
    }
    if x < 1e-8 {
        return 0.5 * x;
    }
    let start = 2 * ((x.ceil() as usize + 30 + (x.sqrt() * 6.0) as usize) / 2);
    let (mut f_next, mut f) = (0.0f64, 1e-300f64); // J_{k+1}, J_k, k = start
    let mut norm = 0.0; // J₀ + 2 Σ J₂ₖ
    let mut j1 = 0.0;
    if start.is_multiple_of(2) {
        norm += 2.0 * f;
    }
    for k in (1..=start).rev() {
        let f_prev = 2.0 * k as f64 / x * f - f_next; // J_{k−1}
        f_next = f;
        f = f_prev;
        let m = k - 1;
        if m == 1 {
            j1 = f;
        }
        if m == 0 {
            norm += f;
        } else if m.is_multiple_of(2) {
            norm += 2.0 * f;
        }
        if f.abs() > 1e250 {
            f *= 1e-250;
            f_next *= 1e-250;
            norm *= 1e-250;
            j1 *= 1e-250;
        }
    }
    j1 / norm
}

/// Baffled piston directivity 2J₁(x)/x, x = ka sin θ (1 on axis; signed).
pub fn piston_far_field(ka: f64, polar_rad: f64) -> f64 {
    let x = ka * polar_rad.sin();
    if x.abs() < 1e-8 {
        return 1.0 - x * x / 8.0;
    }
    2.0 * bessel_j1(x) / x
}

/// Far field u∞(θ) of a unit monopole e^{ikR}/(4πR) on the +z axis at r₀ = `r0_over_a`·a
/// outside a rigid sphere of radius a (see the module doc; free space gives
/// e^{−ikr₀ cos θ}/(4π)). `r0_over_a` ≥ 1; at exactly 1 the Wronskian form is used.
pub fn sphere_monopole_far_field(ka: f64, r0_over_a: f64, polar_rad: f64) -> Complex64 {
    let kr0 = ka * r0_over_a;
    let n_max = series_terms(ka.max(kr0));
    let mu = polar_rad.cos();
    let p = legendre(n_max, mu);
    let ha = spherical_hn(n_max + 1, ka);
    let dha = derivatives(&ha, ka);
    let ja = spherical_jn(n_max + 1, ka);
    let dja = derivatives(&ja, ka);
    let on_surface = (r0_over_a - 1.0).abs() < 1e-15;
    let (j0, h0) = if on_surface {
        (Vec::new(), Vec::new())
    } else {
        (spherical_jn(n_max, kr0), spherical_hn(n_max, kr0))
    };
    let mut sum = Complex64::new(0.0, 0.0);
    let mut mi_n = Complex64::new(1.0, 0.0); // (−i)ⁿ
    for n in 0..=n_max {
        let bracket = if on_surface {
            Complex64::new(0.0, 1.0) / (dha[n] * (ka * ka))
        } else {
            j0[n] - h0[n] * (dja[n] / dha[n])
        };
        sum += mi_n * bracket * ((2 * n + 1) as f64 * p[n]);
        mi_n *= Complex64::new(0.0, -1.0);
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// The general (jₙ(kr₀) − jₙ′hₙ/hₙ′) form evaluated even at r₀ = a, for cross-checking the
/// Wronskian form.
pub fn sphere_monopole_far_field_general(ka: f64, r0_over_a: f64, polar_rad: f64) -> Complex64 {
    let kr0 = ka * r0_over_a;
    let n_max = series_terms(ka.max(kr0));
    let p = legendre(n_max, polar_rad.cos());
    let ha = spherical_hn(n_max + 1, ka);
    let dha = derivatives(&ha, ka);
    let ja = spherical_jn(n_max + 1, ka);
    let dja = derivatives(&ja, ka);
    let j0 = spherical_jn(n_max, kr0);
    let h0 = spherical_hn(n_max, kr0);
    let mut sum = Complex64::new(0.0, 0.0);
    let mut mi_n = Complex64::new(1.0, 0.0);
    for n in 0..=n_max {
        sum += mi_n * (j0[n] - h0[n] * (dja[n] / dha[n])) * ((2 * n + 1) as f64 * p[n]);
        mi_n *= Complex64::new(0.0, -1.0);
    }
    sum / (4.0 * std::f64::consts::PI)
}

/// Far-field pressure p∞(θ) of a polar cap (half-angle θ₀, centred on +z) vibrating with
/// unit normal velocity on a rigid sphere, for a = 1 and ρc = 1 (see the module doc).
pub fn sphere_cap_far_field(ka: f64, cap_half_angle_rad: f64, polar_rad: f64) -> Complex64 {
    let n_max = series_terms(ka);
    let c = cap_half_angle_rad.cos();
    let pc = legendre(n_max + 1, c);
    let p = legendre(n_max, polar_rad.cos());
    let ha = spherical_hn(n_max + 1, ka);
    let dha = derivatives(&ha, ka);
    let mut sum = Complex64::new(0.0, 0.0);
    let mut mi_n = Complex64::new(1.0, 0.0);
    for n in 0..=n_max {
        let vn = if n == 0 {
            (1.0 - c) / 2.0
        } else {
            (pc[n - 1] - pc[n + 1]) / 2.0
        };
        sum += mi_n * (vn * p[n]) / dha[n];
        mi_n *= Complex64::new(0.0, -1.0);
    }
    sum / ka
}

/// Gain in dB normalised to the largest magnitude: 20 log₁₀(|vᵢ| / max |v|).
/// All-zero (or empty) input gives −∞ for every entry.
pub fn gain_db_normalised(values: &[f64]) -> Vec<f64> {
    let m = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    values
        .iter()
        .map(|v| {
            if m > 0.0 {
                20.0 * (v.abs() / m).log10()
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect()
}
