//! KS test against scipy 1.17.1: `validation/reference/ks_2samp.json` (statistic exact,
//! p within 1e-12 relative for exact, 1e-9 for asymp, `auto` choosing as scipy), and
//! values of `scipy.stats.kstwo.sf` / `ks_2samp` computed with scipy 1.17.1 on this
//! project's machine for the branches the JSON does not reach (n > 140, x ≥ 0.5,
//! Ruben–Gambino ends, Pelz–Good; sizes over 10 000 where `auto` picks asymp).

use lobes::ks::{kolmogn_sf, ks_2samp, KsMethod};
use serde_json::Value;

/// `validation/reference/ks_2samp.json` (written by `validation/reference/ks_2samp.py`),
/// embedded at compile time: a missing file fails the build instead of skipping the test.
fn reference() -> Value {
    serde_json::from_str(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../validation/reference/ks_2samp.json"
    )))
    .expect("ks_2samp.json parses")
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }
}

fn vec(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn matches_scipy_reference_json() {
    let r = reference();
    let mut worst = [0.0f64; 3];
    for (ci, c) in r["cases"].as_array().unwrap().iter().enumerate() {
        let a = vec(&c["a"]);
        let b = vec(&c["b"]);
        for (k, (name, m, tol)) in [
            ("exact", KsMethod::Exact, 1e-12),
            ("asymp", KsMethod::Asymp, 1e-9),
            ("auto", KsMethod::Auto, 1e-12),
        ]
        .into_iter()
        .enumerate()
        {
            let got = ks_2samp(&a, &b, m).unwrap();
            let want_d = c[name]["statistic"].as_f64().unwrap();
            let want_p = c[name]["pvalue"].as_f64().unwrap();
            assert_eq!(got.statistic, want_d, "case {ci} {name}: statistic");
            let e = rel(got.pvalue, want_p);
            worst[k] = worst[k].max(e);
            assert!(
                e <= tol,
                "case {ci} {name}: p {} vs scipy {want_p}, rel {e:e}",
                got.pvalue
            );
            // scipy picks exact for max(n) <= 10000: all reference cases.
            let resolved = if m == KsMethod::Auto {
                KsMethod::Exact
            } else {
                m
            };
            assert_eq!(got.method, resolved, "case {ci} {name}: method");
        }
    }
    eprintln!(
        "worst relative p error: exact {:e}, asymp {:e}, auto {:e}",
        worst[0], worst[1], worst[2]
    );
}

/// scipy.stats.kstwo.sf(x, n), scipy 1.17.1.
const KSTWO_SF: [(u64, f64, f64); 18] = [
    (200, 0.05, 0.6802625495871704),
    (200, 0.12, 0.005745760601982814),
    (500, 0.03, 0.7473166700457021),
    (1000, 0.6, 0.0),
    (50, 0.6, 9.634070456142374e-18),
    (50, 0.35, 5.573523514803185e-06),
    (10, 0.08, 0.9999978058034054),
    (10, 0.95, 1.9531250000000172e-13),
    (300, 0.004, 1.0),
    (100, 0.2, 0.0005551927327988775),
    (2000, 0.02, 0.3953133626892045),
    (141, 0.1, 0.11128445516467944),
    (67, 0.2083333, 0.004986437260951937),
    (5000, 0.01, 0.6954557253913853),
    (300, 0.01, 0.9999999999999992),
    (141, 0.06, 0.6677160791348915),
    (150, 0.044, 0.9210729270405793),
    (400, 0.022, 0.9880358933665769),
];

#[test]
fn kstwo_sf_matches_scipy_on_all_branches() {
    for (n, x, want) in KSTWO_SF {
        let got = kolmogn_sf(n, x);
        let e = rel(got, want);
        assert!(
            e <= 1e-9,
            "kstwo.sf({x}, {n}) = {got}, scipy {want}, rel {e:e}"
        );
    }
}

fn seq(n: usize, c: f64, s: f64, o: f64) -> Vec<f64> {
    (1..=n).map(|i| ((i as f64 * c) % 1.0) * s + o).collect()
}

#[test]
fn large_samples_match_scipy() {
    // a_i = frac(i·0.618…), b_j = 0.9·frac(j·√2) + 0.05, as generated in Python.
    let cases: [(usize, usize, KsMethod, KsMethod, f64, f64, f64); 5] = [
        (
            12000,
            9000,
            KsMethod::Auto,
            KsMethod::Asymp,
            0.05011111111111111,
            1.1565235292857597e-11,
            1e-9,
        ),
        (
            300,
            200,
            KsMethod::Exact,
            KsMethod::Exact,
            0.056666666666666664,
            0.821203623563264,
            1e-12,
        ),
        (
            300,
            200,
            KsMethod::Asymp,
            KsMethod::Asymp,
            0.05666666666666664,
            0.8145870265335418,
            1e-9,
        ),
        (
            1000,
            1000,
            KsMethod::Exact,
            KsMethod::Exact,
            0.051,
            0.14836452078962484,
            1e-12,
        ),
        (
            2500,
            1700,
            KsMethod::Auto,
            KsMethod::Exact,
            0.050611764705882356,
            0.010747755377119889,
            1e-12,
        ),
    ];
    for (n1, n2, m, used, d, p, tol) in cases {
        let a = seq(n1, 0.6180339887498949, 1.0, 0.0);
        let b = seq(n2, std::f64::consts::SQRT_2, 0.9, 0.05);
        let r = ks_2samp(&a, &b, m).unwrap();
        assert_eq!(r.method, used, "{n1}x{n2} {m:?}");
        assert!(
            (r.statistic - d).abs() <= 1e-15,
            "{n1}x{n2}: D {} vs {d}",
            r.statistic
        );
        let e = rel(r.pvalue, p);
        assert!(
            e <= tol,
            "{n1}x{n2} {m:?}: p {} vs {p}, rel {e:e}",
            r.pvalue
        );
    }
}

#[test]
fn bad_samples_are_errors() {
    assert!(ks_2samp(&[], &[1.0], KsMethod::Auto).is_err());
    let e = ks_2samp(&[1.0, f64::NAN], &[1.0], KsMethod::Auto).unwrap_err();
    assert!(e.to_string().contains("value 1 is NaN"), "{e}");
    assert!("fast".parse::<KsMethod>().is_err());
}
