//! The tests' own analytic series against the scipy reference values.
mod common;
use common::series::*;

/// `validation/reference/farfield_directivity.json` (written by
/// `validation/reference/farfield_directivity.py` with scipy.special), embedded at compile
/// time: a missing file fails the build instead of skipping the test.
fn reference() -> serde_json_lite::Cases {
    serde_json_lite::parse(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../validation/reference/farfield_directivity.json"
    )))
    .expect("farfield_directivity.json has a \"cases\" list")
}

mod serde_json_lite {
    //! Minimal reader of the reference file (no serde in this crate's dependencies).
    pub struct Case {
        pub case: String,
        pub ka: f64,
        pub param: Option<f64>,
        pub polar_deg: Vec<f64>,
        pub gain_db: Vec<f64>,
    }
    pub type Cases = Vec<Case>;

    fn field<'a>(s: &'a str, key: &str) -> &'a str {
        let i = s.find(&format!("\"{key}\"")).unwrap();
        let rest = &s[i + key.len() + 2..];
        let j = rest.find(':').unwrap();
        &rest[j + 1..]
    }
    fn num(s: &str) -> Option<f64> {
        let t: String = s
            .trim_start()
            .chars()
            .take_while(|c| !matches!(c, ',' | '}' | '\n'))
            .collect();
        t.trim().parse().ok()
    }
    fn arr(s: &str) -> Vec<f64> {
        let a = s.find('[').unwrap();
        let b = s.find(']').unwrap();
        s[a + 1..b]
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect()
    }

    pub fn parse(text: &str) -> Option<Cases> {
        let body = &text[text.find("\"cases\"")?..];
        let mut out = Vec::new();
        for chunk in body.split("\"case\":").skip(1) {
            let chunk = format!("\"case\":{chunk}");
            let c = field(&chunk, "case");
            let name = c.trim_start().trim_start_matches('"');
            let name = name[..name.find('"').unwrap()].to_string();
            out.push(Case {
                case: name,
                ka: num(field(&chunk, "ka")).unwrap(),
                param: num(field(&chunk, "param")),
                polar_deg: arr(field(&chunk, "polar_deg")),
                gain_db: arr(field(&chunk, "gain_db")),
            });
        }
        Some(out)
    }
}

#[test]
fn series_match_scipy_reference() {
    let cases = reference();
    assert!(cases.len() >= 4);
    for c in &cases {
        let mags: Vec<f64> = c
            .polar_deg
            .iter()
            .map(|&d| {
                let t = d.to_radians();
                match c.case.as_str() {
                    "sphere-monopole" => sphere_monopole(c.ka, c.param.unwrap(), t).norm(),
                    "sphere-cap" => sphere_cap(c.ka, c.param.unwrap().to_radians(), t).norm(),
                    "piston" => piston(c.ka, t),
                    other => panic!("unknown case {other}"),
                }
            })
            .collect();
        let g = gain_db(&mags);
        let err = g
            .iter()
            .zip(&c.gain_db)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // the reference is printed to 1e-6 dB
        assert!(err < 2e-6, "{} ka={} err {err} dB", c.case, c.ka);
    }
}
