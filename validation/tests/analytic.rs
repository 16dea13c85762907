//! Analytic series against `validation/reference/farfield_directivity.json` (scipy) to
//! 1e-6 dB, and independent checks: the Wronskian form at r₀ = a against the general form,
//! free space (jₙ part alone) against e^{−ikr₀cosθ}/(4π), the piston's small-ka limit
//! 1 − x²/8, the small-cap limit against −ik·Q × the r₀ = a monopole, Bessel values
//! against tabulated ones, and radiated power against the surface integral.

use num_complex::Complex64;
use serde_json::Value;
use std::f64::consts::PI;
use validation::analytic::*;

/// `validation/reference/farfield_directivity.json` (written by
/// `validation/reference/farfield_directivity.py` with scipy.special), embedded at compile
/// time: a missing file fails the build instead of skipping the test.
fn reference() -> Value {
    serde_json::from_str(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/reference/farfield_directivity.json"
    )))
    .expect("farfield_directivity.json parses")
}

#[test]
fn matches_reference_json_to_1e_6_db() {
    let r = reference();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for c in cases {
        let case = c["case"].as_str().unwrap();
        let ka = c["ka"].as_f64().unwrap();
        let polar: Vec<f64> = c["polar_deg"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want: Vec<f64> = c["gain_db"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let mags: Vec<f64> = polar
            .iter()
            .map(|&d| {
                let t = d.to_radians();
                match case {
                    "piston" => piston_far_field(ka, t),
                    "sphere-monopole" => {
                        sphere_monopole_far_field(ka, c["param"].as_f64().unwrap(), t).norm()
                    }
                    "sphere-cap" => {
                        sphere_cap_far_field(ka, c["param"].as_f64().unwrap().to_radians(), t)
                            .norm()
                    }
                    other => panic!("unknown case {other}"),
                }
            })
            .collect();
        let got = gain_db_normalised(&mags);
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{case} ka={ka} param={}: max |ΔdB| = {worst:.2e} over {} angles",
            c["param"],
            polar.len()
        );
        assert!(worst <= 1e-6, "{case} ka={ka}: {worst}");
    }
}

#[test]
fn spherical_bessel_values() {
    // Closed forms (A&S 10.1.11-12) for j₂(1), y₂(1); scipy.special 1.17.1 for j₁₀(1), j₅(10),
    // J₁(1), J₁(25) and the first zero of J₁.
    let j = spherical_jn(10, 1.0);
    let (s, c) = 1f64.sin_cos();
    assert!((j[2] - ((3.0 - 1.0) * s - 3.0 * c)).abs() < 1e-15);
    assert!(
        (j[10] / 7.116552640047341e-11 - 1.0).abs() < 1e-12,
        "{}",
        j[10]
    );
    let y = spherical_yn(2, 1.0);
    assert!((y[2] - (-(3.0 - 1.0) * c - 3.0 * s)).abs() < 1e-14);
    let j = spherical_jn(5, 10.0);
    assert!((j[5] - (-0.05553451162145218)).abs() < 1e-15, "{}", j[5]);
    // Wronskian jₙyₙ₋₁ − jₙ₋₁yₙ = 1/x² for many n and x.
    for x in [0.3, 2.0, 7.5, 40.0] {
        let j = spherical_jn(60, x);
        let y = spherical_yn(60, x);
        for n in 1..=60usize.min((x as usize) * 3 + 5) {
            let w = (j[n] * y[n - 1] - j[n - 1] * y[n]) * x * x;
            assert!((w - 1.0).abs() < 1e-10, "x {x} n {n}: {w}");
        }
    }
    assert!((bessel_j1(1.0) - 0.44005058574493355).abs() < 1e-15);
    assert!((bessel_j1(3.8317059702075125)).abs() < 1e-15);
    assert!((bessel_j1(25.0) - (-0.1253502495802898)).abs() < 1e-14);
}

#[test]
fn wronskian_form_equals_general_form_at_r0_a() {
    for ka in [0.5, 2.0, 6.0, 10.0] {
        for deg in [0.0, 30.0, 90.0, 150.0, 180.0] {
            let t = f64::to_radians(deg);
            let a = sphere_monopole_far_field(ka, 1.0, t);
            let b = sphere_monopole_far_field_general(ka, 1.0, t);
            assert!(
                (a - b).norm() <= 1e-12 * a.norm(),
                "ka {ka} θ {deg}: {a} vs {b}"
            );
        }
    }
}

#[test]
fn free_space_part_is_a_plane_phase() {
    // Σ (2n+1)(−i)ⁿ jₙ(kr₀) Pₙ(cos θ) = e^{−ikr₀ cos θ}.
    for kr0 in [1.0, 6.6, 11.0] {
        let n = series_terms(kr0);
        let j = spherical_jn(n, kr0);
        for deg in [0.0, 45.0, 120.0, 180.0] {
            let mu = f64::to_radians(deg).cos();
            let p = legendre(n, mu);
            let mut s = Complex64::new(0.0, 0.0);
            let mut m = Complex64::new(1.0, 0.0);
            for k in 0..=n {
                s += m * ((2 * k + 1) as f64 * j[k] * p[k]);
                m *= Complex64::new(0.0, -1.0);
            }
            let want = Complex64::from_polar(1.0, -kr0 * mu);
            // The N = x + 4.05 x^{1/3} + 10 rule truncates this sum at 7.4e-12 for x = 11
            // (the same N with scipy.special.spherical_jn gives 7.415e-12).
            assert!(
                (s - want).norm() < 1e-11,
                "kr0 {kr0} θ {deg}: {s} vs {want}"
            );
        }
    }
    // A small sphere barely disturbs a distant monopole's field: ka = 0.01, r₀ = 100 a.
    let u = sphere_monopole_far_field(0.01, 100.0, 0.7);
    let want = Complex64::from_polar(1.0 / (4.0 * PI), -(0.7f64.cos()));
    assert!((u - want).norm() < 1e-4 * want.norm(), "{u} vs {want}");
}

#[test]
fn piston_small_ka_and_first_null() {
    for ka in [1e-3, 1e-2] {
        let d = piston_far_field(ka, 1.0);
        let x = ka * 1f64.sin();
        // 2J₁(x)/x = 1 − x²/8 + x⁴/192 − …
        assert!(
            (d - (1.0 - x * x / 8.0)).abs() <= x.powi(4) / 150.0,
            "ka {ka}: {d}"
        );
    }
    // First null at ka sin θ = 3.8317…
    let ka = 8.0;
    let t = (3.8317059702075125f64 / ka).asin();
    assert!(piston_far_field(ka, t).abs() < 1e-14);
    assert_eq!(piston_far_field(ka, 0.0), 1.0);
}

#[test]
fn small_cap_tends_to_surface_monopole() {
    // p∞_cap / (−ik Q) → u∞_monopole(r₀ = a), Q = 2π(1 − cos θ₀) (a = 1).
    for ka in [1.0, 4.0] {
        let mut errs = Vec::new();
        for cap_deg in [4.0, 2.0, 1.0] {
            let c = f64::to_radians(cap_deg);
            let q = 2.0 * PI * (1.0 - c.cos());
            let mut e = 0.0f64;
            for deg in [0.0, 60.0, 120.0, 180.0] {
                let t = f64::to_radians(deg);
                let cap = sphere_cap_far_field(ka, c, t) / (Complex64::new(0.0, -ka) * q);
                let mono = sphere_monopole_far_field(ka, 1.0, t);
                e = e.max((cap - mono).norm() / mono.norm());
            }
            errs.push(e);
        }
        eprintln!("ka {ka}: small-cap relative difference at 4°, 2°, 1°: {errs:?}");
        // Second order in the cap angle: halving it quarters the difference.
        assert!(
            errs[2] < errs[1] / 3.5 && errs[1] < errs[0] / 3.5 && errs[2] < 1e-3,
            "{errs:?}"
        );
    }
}

#[test]
fn cap_radiated_power_balances_surface_power() {
    // Power through the far sphere, ½ ∮ |p∞|² dΩ / ρc, equals the power delivered by the
    // cap, ½ Re ∫_cap p v* dS, with p on the surface from the same series
    // (p(a,θ) = Σ Aₙ hₙ(ka) Pₙ, Aₙ = i Vₙ / hₙ′(ka), a = 1, ρc = 1).
    let (ka, cap) = (3.0, f64::to_radians(25.0));
    let nq = 2000;
    let far: f64 = (0..nq)
        .map(|i| {
            let t = PI * (i as f64 + 0.5) / nq as f64;
            sphere_cap_far_field(ka, cap, t).norm_sqr() * t.sin() * PI / nq as f64
        })
        .sum::<f64>()
        * 2.0
        * PI
        / 2.0;
    let n_max = series_terms(ka);
    let c = cap.cos();
    let pc = legendre(n_max + 1, c);
    let h = spherical_hn(n_max + 1, ka);
    let surface: f64 = (0..nq)
        .map(|i| {
            let t = cap * (i as f64 + 0.5) / nq as f64;
            let p = legendre(n_max, t.cos());
            let mut s = Complex64::new(0.0, 0.0);
            for n in 0..=n_max {
                let vn = if n == 0 {
                    (1.0 - c) / 2.0
                } else {
                    (pc[n - 1] - pc[n + 1]) / 2.0
                };
                let dh = if n == 0 {
                    -h[1]
                } else {
                    h[n - 1] - h[n] * ((n + 1) as f64 / ka)
                };
                s += Complex64::new(0.0, vn) / dh * h[n] * p[n];
            }
            s.re * t.sin() * cap / nq as f64
        })
        .sum::<f64>()
        * 2.0
        * PI
        / 2.0;
    let e = (far - surface).abs() / surface;
    eprintln!("cap power: far {far:.9}, surface {surface:.9}, relative {e:.2e}");
    assert!(e < 1e-5, "{far} vs {surface}");
}

#[test]
fn gain_db_normalisation() {
    let g = gain_db_normalised(&[0.5, -1.0, 0.1]);
    assert_eq!(g[1], 0.0);
    assert!((g[0] + 6.020599913279624).abs() < 1e-12);
    assert!(gain_db_normalised(&[0.0, 0.0])
        .iter()
        .all(|v| *v == f64::NEG_INFINITY));
}
