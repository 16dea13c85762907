//! `pinna lobes` over several beampatterns (issue 16 item 5): per-file results and the
//! thesis's KS test of mainlobe vs sidelobe mean overlaps in `ks.json`, on synthetic
//! beampatterns whose strong sidelobes are known by construction; D and p checked against
//! an independent computation from the per-file `lobes.json`.

mod common;
use common::pinna;

use acoustics::sofa::{write_hdf5, write_sofa, SofaMetadata};
use acoustics::Beampattern;
use num_complex::Complex64;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A von Mises–Fisher lobe at (`az_deg` + f · `step_deg`, `el_deg`) at frequency f,
/// `level_db` below the mainlobe's peak, with its own −3 dB contour `cap_deg` from it.
#[derive(Clone, Copy)]
struct Lobe {
    az_deg: f64,
    el_deg: f64,
    level_db: f64,
    cap_deg: f64,
    step_deg: f64,
}

const FREQS: usize = 3;

/// A mainlobe at (0°, 0°) with its −3 dB contour at 15°, moving `ml_step` degrees of
/// azimuth per frequency, and optionally a sidelobe, on a 2° azimuth/elevation grid, for
/// [`FREQS`] frequencies. Moving lobes give mean overlaps below 1 that differ by file.
fn beampattern(ml_step: f64, sidelobe: Option<Lobe>) -> Beampattern {
    let main = Lobe {
        az_deg: 0.0,
        el_deg: 0.0,
        level_db: 0.0,
        cap_deg: 15.0,
        step_deg: ml_step,
    };
    let lobes: Vec<Lobe> = std::iter::once(main).chain(sidelobe).collect();
    let unit = |az: f64, el: f64| [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let dirs: Vec<[f64; 2]> = (0..90 * 180)
        .map(|k| {
            let (r, c) = (k / 180, k % 180);
            [
                (-179.0 + 2.0 * c as f64).to_radians(),
                (-89.0 + 2.0 * r as f64).to_radians(),
            ]
        })
        .collect();
    let t3 = 10f64.powf(-0.15);
    let mut values = Vec::with_capacity(FREQS * dirs.len());
    for f in 0..FREQS {
        let centres: Vec<([f64; 3], f64, f64)> = lobes
            .iter()
            .map(|l| {
                let az = (l.az_deg + f as f64 * l.step_deg).to_radians();
                let kappa = -t3.ln() / (1.0 - l.cap_deg.to_radians().cos());
                let level = 10f64.powf(-l.level_db / 20.0);
                (unit(az, l.el_deg.to_radians()), kappa, level)
            })
            .collect();
        for d in &dirs {
            let u = unit(d[0], d[1]);
            let g = centres
                .iter()
                .map(|(c, kappa, level)| {
                    level * (kappa * (c[0] * u[0] + c[1] * u[1] + c[2] * u[2] - 1.0)).exp()
                })
                .fold(0.0, f64::max);
            values.push(Complex64::from_polar(g, 0.2 * f as f64));
        }
    }
    Beampattern {
        frequencies_hz: (0..FREQS).map(|f| 60e3 + 10e3 * f as f64).collect(),
        directions_rad: dirs,
        values,
        source_m: [0.0; 3],
    }
}

/// A sidelobe at (120°, 30°) that is strong at the thesis's ratio 3 (−3 dB, 20° wide:
/// T_SL ≈ 5 T_ML), moving `step` degrees per frequency.
fn strong(step: f64) -> Option<Lobe> {
    Some(Lobe {
        az_deg: 120.0,
        el_deg: 30.0,
        level_db: 3.0,
        cap_deg: 20.0,
        step_deg: step,
    })
}

/// A weak sidelobe (−12 dB, 10° wide: T_SL ≈ 1.9 T_ML, mostly the mainlobe's own
/// −3…−15 dB ring): a dominant sidelobe, but not strong at ratio 3.
fn weak(step: f64) -> Option<Lobe> {
    Some(Lobe {
        level_db: 12.0,
        cap_deg: 10.0,
        ..strong(step).unwrap()
    })
}

/// Writes the files: (name, mainlobe step, sidelobe); `.h5` names as plain HDF5.
fn write_all(dir: &Path, files: &[(&str, f64, Option<Lobe>)]) -> Vec<PathBuf> {
    files
        .iter()
        .map(|(name, ml, sl)| {
            let p = dir.join(name);
            let bp = beampattern(*ml, *sl);
            if name.ends_with(".h5") {
                write_hdf5(&p, &bp).unwrap();
            } else {
                write_sofa(&p, &bp, &SofaMetadata::default()).unwrap();
            }
            p
        })
        .collect()
}

/// Four strong-sidelobe files whose mainlobe and sidelobe overlaps interleave, one with a
/// weak sidelobe and one with none.
fn six(dir: &Path) -> Vec<PathBuf> {
    write_all(
        dir,
        &[
            ("s1.sofa", 2.0, strong(12.0)),
            ("s2.sofa", 6.0, strong(4.0)),
            ("s3.h5", 10.0, strong(16.0)),
            ("s4.sofa", 4.0, strong(8.0)),
            ("weak.sofa", 2.0, weak(2.0)),
            ("none.sofa", 4.0, None),
        ],
    )
}

/// Runs `pinna lobes FILES --out OUT EXTRA`, asserting success; (stdout, stderr).
fn lobes(files: &[PathBuf], out: &Path, extra: &[&str]) -> (String, String) {
    let o = pinna()
        .arg("lobes")
        .args(files)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let (so, se) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(o.status.success(), "pinna lobes {files:?} {extra:?}: {se}");
    (so, se)
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The number `key` of each file's `lobes.json`.
fn sample(files: &[Value], key: &str) -> Vec<f64> {
    files.iter().map(|j| j[key].as_f64().unwrap()).collect()
}

/// D = sup_x |F_a(x) − F_b(x)| of the two empirical CDFs, evaluated at every sample value
/// (the supremum of two step functions is reached at one of their steps).
fn ks_statistic(a: &[f64], b: &[f64]) -> f64 {
    let cdf = |s: &[f64], x: f64| s.iter().filter(|&&v| v <= x).count() as f64 / s.len() as f64;
    a.iter()
        .chain(b)
        .map(|&x| (cdf(a, x) - cdf(b, x)).abs())
        .fold(0.0, f64::max)
}

/// Exact two-sided p-value P(D ≥ d) of samples of sizes n and m without ties: 1 − (the
/// lattice paths from (0, 0) to (n, m) that keep |i/n − j/m| < d) / C(n + m, n).
fn ks_exact_pvalue(d: f64, n: usize, m: usize) -> f64 {
    let inside = |i: usize, j: usize| (i as f64 / n as f64 - j as f64 / m as f64).abs() < d - 1e-9;
    let mut paths = vec![vec![0f64; m + 1]; n + 1];
    for i in 0..=n {
        for j in 0..=m {
            paths[i][j] = if !inside(i, j) {
                0.0
            } else if i == 0 && j == 0 {
                1.0
            } else {
                (if i > 0 { paths[i - 1][j] } else { 0.0 })
                    + (if j > 0 { paths[i][j - 1] } else { 0.0 })
            };
        }
    }
    let total: f64 = (1..=m).map(|k| (n + k) as f64 / k as f64).product();
    1.0 - paths[n][m] / total
}

#[test]
fn ks_over_files_takes_the_strong_sidelobe_files_and_matches_a_hand_computation() {
    let d_tmp = tempfile::tempdir().unwrap();
    let d = d_tmp.path();
    let files = six(d);
    let out = d.join("out");
    let (stdout, stderr) = lobes(&files, &out, &["--json"]);
    assert!(!stderr.contains("no KS test"), "{stderr}");
    let ks = read_json(&out.join("ks.json"));
    let printed: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(printed["ks"], ks);
    assert_eq!(printed["files"].as_array().unwrap().len(), 6);
    assert_eq!(ks["sample"], "strong_sidelobes");
    assert_eq!(
        ks["shapes"],
        serde_json::json!(["s1.sofa", "s2.sofa", "s3.h5", "s4.sofa"])
    );
    assert_eq!(
        ks["left_out"],
        serde_json::json!([
            {"file": "weak.sofa", "reason": "not_strong", "why": "no strong sidelobes"},
            {"file": "none.sofa", "reason": "not_strong", "why": "no strong sidelobes"},
        ])
    );
    assert_eq!(
        (ks["candidates"].as_u64(), ks["shapes_in_sample"].as_u64()),
        (Some(6), Some(4))
    );
    assert_eq!(
        (ks["mainlobe_n"].as_u64(), ks["sidelobe_n"].as_u64()),
        (Some(4), Some(4))
    );
    assert!(ks["reason"].is_null());
    assert!(ks["description"]
        .as_str()
        .unwrap()
        .starts_with("KS test on the 4 shapes with strong sidelobes (mean T_SL ≥ 3 × mean T_ML"));
    // Each file's analysis is in its own folder; the strong flags are as constructed.
    let per_file: Vec<Value> = ["s1", "s2", "s3", "s4", "weak", "none"]
        .iter()
        .map(|s| {
            assert!(out.join(s).join("regions.csv").exists());
            read_json(&out.join(s).join("lobes.json"))
        })
        .collect();
    let strong_flags: Vec<bool> = per_file
        .iter()
        .map(|j| j["strong_sidelobes"].as_bool().unwrap())
        .collect();
    assert_eq!(strong_flags, [true, true, true, true, false, false]);
    assert!(per_file[4]["sidelobe_mean_overlap"].is_number());
    assert!(per_file[5]["sidelobe_mean_overlap"].is_null());
    // D and p from the per-file overlaps, computed here.
    let (ml, sl) = (
        sample(&per_file[..4], "mainlobe_mean_overlap"),
        sample(&per_file[..4], "sidelobe_mean_overlap"),
    );
    let want_d = ks_statistic(&ml, &sl);
    assert!(
        want_d > 0.0 && want_d < 1.0,
        "the samples should interleave: {ml:?} {sl:?}"
    );
    assert_eq!(ks["statistic"].as_f64().unwrap(), want_d);
    assert_eq!(ks["method"], "exact");
    let p = ks["pvalue"].as_f64().unwrap();
    let want_p = ks_exact_pvalue(want_d, 4, 4);
    assert!((p - want_p).abs() < 1e-12, "p {p} vs {want_p}");
    // ... and the library's KS (tested against scipy) on the same numbers.
    let lib = lobes::ks::ks_2samp(&ml, &sl, lobes::KsMethod::Exact).unwrap();
    assert_eq!((lib.statistic, lib.pvalue), (want_d, p));

    // Every file with a sidelobe: the weak one enters; the one without is named.
    let out2 = d.join("out2");
    lobes(&files, &out2, &["--ks-sample", "with_sidelobe"]);
    let ks2 = read_json(&out2.join("ks.json"));
    assert_eq!(ks2["sample"], "with_sidelobe");
    assert_eq!(
        ks2["shapes"],
        serde_json::json!(["s1.sofa", "s2.sofa", "s3.h5", "s4.sofa", "weak.sofa"])
    );
    assert_eq!(ks2["left_out"][0]["file"], "none.sofa");
    assert_eq!(ks2["left_out"][0]["reason"], "no_sidelobe");
    assert_eq!(ks2["left_out"].as_array().unwrap().len(), 1);
    let d5 = ks_statistic(
        &sample(&per_file[..5], "mainlobe_mean_overlap"),
        &sample(&per_file[..5], "sidelobe_mean_overlap"),
    );
    assert_eq!(ks2["statistic"].as_f64().unwrap(), d5);
    assert!((ks2["pvalue"].as_f64().unwrap() - ks_exact_pvalue(d5, 5, 5)).abs() < 1e-12);
}

#[test]
fn too_few_strong_files_is_no_test_with_a_reason_not_an_error() {
    let d_tmp = tempfile::tempdir().unwrap();
    let d = d_tmp.path();
    let files = write_all(d, &[("a.sofa", 2.0, strong(12.0)), ("b.sofa", 4.0, None)]);
    let out = d.join("out");
    let (stdout, stderr) = lobes(&files, &out, &[]);
    let ks = read_json(&out.join("ks.json"));
    assert!(ks["statistic"].is_null() && ks["pvalue"].is_null() && ks["method"].is_null());
    let reason = ks["reason"].as_str().unwrap();
    assert_eq!(
        reason,
        "1 of 2 shapes has strong sidelobes and a defined sidelobe overlap; the KS test needs at least 2"
    );
    assert!(
        stderr.contains("no KS test") && stderr.contains(reason),
        "{stderr}"
    );
    assert!(
        stdout.contains("No KS test") && stdout.contains("left out: b.sofa"),
        "{stdout}"
    );
    assert_eq!(ks["shapes"], serde_json::json!(["a.sofa"]));
}

#[test]
fn one_file_writes_what_it_always_did() {
    let d_tmp = tempfile::tempdir().unwrap();
    let d = d_tmp.path();
    let files = write_all(
        d,
        &[("a.sofa", 2.0, strong(12.0)), ("b.sofa", 6.0, strong(4.0))],
    );
    let single = d.join("single");
    let (stdout, _) = lobes(&files[..1], &single, &["--json"]);
    let mut listing: Vec<String> = std::fs::read_dir(&single)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    listing.sort();
    assert_eq!(listing, ["lobes.json", "regions.csv"]);
    let bytes = std::fs::read(single.join("lobes.json")).unwrap();
    assert_eq!(stdout.trim_end().as_bytes(), bytes.as_slice());
    let several = d.join("several");
    lobes(&files, &several, &[]);
    for f in ["lobes.json", "regions.csv"] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(several.join("a").join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn duplicate_stems_and_no_overlaps_with_several_files_are_refused_without_output() {
    let d_tmp = tempfile::tempdir().unwrap();
    let d = d_tmp.path();
    std::fs::create_dir(d.join("sub")).unwrap();
    let files = write_all(
        d,
        &[
            ("a.sofa", 2.0, strong(12.0)),
            ("sub/a.h5", 4.0, None),
            ("b.sofa", 4.0, None),
        ],
    );
    for (args, want) in [
        (
            files.clone(),
            vec!["a.sofa", "sub/a.h5", "same file stem 'a'"],
        ),
        (
            vec![files[0].clone(), files[2].clone(), "--no-overlaps".into()],
            vec!["--no-overlaps", "KS"],
        ),
        (
            vec![
                files[0].clone(),
                files[2].clone(),
                "--ks-sample".into(),
                "all".into(),
            ],
            vec!["--ks-sample", "with_sidelobe"],
        ),
    ] {
        let out = d.join("out");
        let o = pinna()
            .arg("lobes")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        for w in want {
            assert!(e.contains(w), "{args:?}: {e}");
        }
        assert!(!out.exists(), "{args:?}");
    }
}
