//! Property tests of the CLI's own parsers (issue 17): `cycle.toml`/`batch.toml`, the
//! correspondence CSV, a KS sample (`pinna stats`/`ks`) and a cycle's `summary.json`
//! (`pinna report`). Any input gives a value or an error naming the file — never a
//! panic. Mutations of valid files plus hostile values; `PINNA_FUZZ_CASES` sets the
//! number of cases (default 64).

use super::config::{check_acoustics, check_fit, PipelineFile};
use proptest::prelude::*;
use std::path::Path;

#[path = "../../../tests/support/fuzz.rs"]
mod fuzz;
use fuzz::{config, edits, mutate, number_text};

const SEED: &str = r#"[input]
ct = "ph/ct.h5"
calibration = "ph/calibration.json"
observations = "ph/observations.csv"
correspondence = "ph/correspondence.csv"
ear_canal_mm = [0.0, 0.0, 2.0]

[fit]
theta = "auto"
reference_frame = 0
antitragus_top_mm = 5.0
theta_range = [1e-3, 1e6]

[acoustics]
frequencies_khz = [60, 80]
nodes_per_wavelength = 4
direction_step_deg = 30
margin_mm = 2.0

[output]
dir = "out"
"#;

proptest! {
    #![proptest_config(config())]

    #[test]
    fn cycle_toml_gives_a_value_or_an_error(
        edits in edits(),
        values in prop::collection::vec(number_text(), 6),
    ) {
        let text = SEED
            .replace("= 0\n", &format!("= {}\n", values[0]))
            .replace("5.0", &values[1])
            .replace("[60, 80]", &format!("[{}, {}]", values[2], values[3]))
            .replace("= 30", &format!("= {}", values[4]))
            .replace("2.0\n", &format!("{}\n", values[5]));
        let bytes = mutate(text.as_bytes(), &edits);
        let p = Path::new("cycle.toml");
        if let Ok(s) = deform::limits::decode_text(&bytes, p) {
            if let Ok(f) = toml::from_str::<PipelineFile>(&s) {
                let _ = check_fit(&f.fit, p);
                if let Ok(a) = check_acoustics(&f.acoustics, p) {
                    prop_assert!(a.direction_step_deg >= super::config::MIN_DIRECTION_STEP_DEG);
                    prop_assert!(a.frequencies_hz.iter().all(|f| f.is_finite() && *f > 0.0));
                }
            }
        }
    }

    #[test]
    fn correspondence_csv_gives_a_value_or_an_error(
        edits in edits(),
        ids in prop::collection::vec((number_text(), "[a-z0-9_]{0,4}"), 0..6),
        bom in any::<bool>(),
        landmarks in 0usize..8,
    ) {
        let mut text = String::from("ct_id,observed_id\n0,a\n1,b\n2,c\n");
        for (ct, obs) in &ids {
            text.push_str(&format!("{ct},{obs}\n"));
        }
        let mut bytes = if bom { vec![0xEF, 0xBB, 0xBF] } else { Vec::new() };
        bytes.extend(mutate(text.as_bytes(), &edits));
        let dir_tmp = tempfile::Builder::new().prefix("pinna-fuzz-corr-").tempdir().unwrap();
        let dir = dir_tmp.path().join("fuzz-corr");
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("correspondence.csv");
        std::fs::write(&p, &bytes).unwrap();
        if let Ok(map) = super::inputs::read_correspondence(&p, landmarks) {
            prop_assert!(!map.is_empty());
            prop_assert!(map.values().all(|&ct| ct < landmarks));
            let mut cts: Vec<usize> = map.values().copied().collect();
            cts.sort_unstable();
            let n = cts.len();
            cts.dedup();
            prop_assert_eq!(n, cts.len(), "one CT id mapped twice");
        }
    }

    #[test]
    fn ks_sample_gives_a_value_or_an_error(
        edits in edits(), bom in any::<bool>(), values in prop::collection::vec(number_text(), 0..6),
    ) {
        let mut text = String::from("overlap,shape\n0.25,a\n# comment\n0.5,b\n");
        for v in &values {
            text.push_str(&format!("{v}\n"));
        }
        let mut bytes = if bom { vec![0xEF, 0xBB, 0xBF] } else { Vec::new() };
        bytes.extend(mutate(text.as_bytes(), &edits));
        let d = tempfile::Builder::new().prefix("pinna-fuzz-ks-").tempdir().unwrap();
        let p = d.path().join("sample.csv");
        std::fs::write(&p, &bytes).unwrap();
        if let Ok(v) = crate::cmd::stats::read_sample(&p) {
            prop_assert!(!v.is_empty() && v.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn summary_json_gives_a_value_or_an_error(edits in edits(), value in number_text()) {
        let seed = include_str!("../../tests/data/demo_summary.json").replacen("0.", &value, 1);
        let d = tempfile::Builder::new().prefix("pinna-fuzz-summary-").tempdir().unwrap();
        let p = d.path().join("summary.json");
        std::fs::write(&p, mutate(seed.as_bytes(), &edits)).unwrap();
        let _ = crate::figures::report::read_page(&p);
    }
}

/// The case the correspondence property found in development (saved in
/// `proptest-regressions/`, kept here too so it survives a change of the strategies): a
/// table checked against a CT with no landmarks is an error, not an underflow.
#[test]
fn correspondence_against_no_landmarks_is_an_error() {
    let d = tempfile::Builder::new()
        .prefix("pinna-fuzz-corr0-")
        .tempdir()
        .unwrap();
    let p = d.path().join("correspondence.csv");
    std::fs::write(&p, "ct_id,observed_id\n0,a\n1,b\n2,c\n").unwrap();
    let e = super::inputs::read_correspondence(&p, 0).unwrap_err();
    assert!(format!("{e:#}").contains("correspondence.csv"), "{e:#}");
}
