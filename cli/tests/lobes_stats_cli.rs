//! End-to-end checks of `pinna lobes` and `pinna stats` over the built binary.

mod common;
use common::pinna;

use acoustics::sofa::{write_hdf5, write_sofa, SofaMetadata};
use acoustics::Beampattern;
use num_complex::Complex64;
use std::path::Path;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn tmp(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-cli-{tag}-"))
        .tempdir()
        .unwrap()
}

/// Two von Mises–Fisher lobes on a 2° grid: a mainlobe at (0°, 0°) with its −3 dB
/// contour at 15°, a sidelobe at (120°, 30°) 6 dB down with its own −3 dB contour at 10°.
fn pattern(nf: usize) -> Beampattern {
    let step = 2.0f64;
    let (na, ne) = (180usize, 90usize);
    let mut dirs = Vec::new();
    for r in 0..ne {
        for c in 0..na {
            dirs.push([
                (-180.0 + step * (c as f64 + 0.5)).to_radians(),
                (-90.0 + step * (r as f64 + 0.5)).to_radians(),
            ]);
        }
    }
    let unit = |az: f64, el: f64| [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let t3 = 10f64.powf(-0.15);
    let kappa = |alpha_deg: f64| -t3.ln() / (1.0 - alpha_deg.to_radians().cos());
    let a = unit(0.0, 0.0);
    let b = unit(120f64.to_radians(), 30f64.to_radians());
    let (ka, kb, lb) = (kappa(15.0), kappa(10.0), 10f64.powf(-6.0 / 20.0));
    let mut values = Vec::new();
    for f in 0..nf {
        for d in &dirs {
            let u = unit(d[0], d[1]);
            let da = a[0] * u[0] + a[1] * u[1] + a[2] * u[2];
            let db = b[0] * u[0] + b[1] * u[1] + b[2] * u[2];
            let g = (ka * (da - 1.0)).exp().max(lb * (kb * (db - 1.0)).exp());
            values.push(Complex64::from_polar(g, 0.3 * f as f64 + d[0]));
        }
    }
    Beampattern {
        frequencies_hz: (0..nf).map(|f| 60e3 + 5e3 * f as f64).collect(),
        directions_rad: dirs,
        values,
        source_m: [0.0, 0.0, 0.0],
    }
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = pinna().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "pinna {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn lobes_of_a_synthetic_sofa_pattern() {
    let d_tmp = tmp("lobes");
    let d = d_tmp.path();
    let f = d.join("bp.sofa");
    write_sofa(&f, &pattern(5), &SofaMetadata::default()).unwrap();
    let out = d.join("out");
    let j = run_json(&[
        "lobes",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(j["grid"], "azel 180x90");
    let fr = j["frequencies"].as_array().unwrap();
    assert_eq!(fr.len(), 5);
    let cap = |deg: f64| 2.0 * std::f64::consts::PI * (1.0 - deg.to_radians().cos());
    for x in fr {
        assert!(x["mainlobe_azimuth_deg"].as_f64().unwrap().abs() <= 1.0);
        let ml = x["mainlobe_solid_angle_sr"].as_f64().unwrap();
        assert!((ml / cap(15.0) - 1.0).abs() < 0.03, "{ml}");
        let dom = &x["dominant_sidelobe"];
        assert!((dom["azimuth_deg"].as_f64().unwrap() - 120.0).abs() <= 1.0);
        assert!((dom["gain_db"].as_f64().unwrap() + 6.0).abs() < 0.05);
        assert!((dom["solid_angle_sr"].as_f64().unwrap() / cap(10.0) - 1.0).abs() < 0.05);
    }
    // Same pattern at every frequency: overlaps are 1.
    assert_eq!(j["mainlobe_overlaps"].as_array().unwrap().len(), 4);
    assert_eq!(j["mainlobe_mean_overlap"].as_f64().unwrap(), 1.0);
    assert_eq!(j["sidelobe_mean_overlap"].as_f64().unwrap(), 1.0);
    assert!(out.join("lobes.json").exists() && out.join("regions.csv").exists());
    // The plain HDF5 file gives the same answer.
    let h = d.join("bp.h5");
    write_hdf5(&h, &pattern(5)).unwrap();
    let j2 = run_json(&[
        "lobes",
        h.to_str().unwrap(),
        "--out",
        d.join("out2").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(j2["frequencies"], j["frequencies"]);
}

#[test]
fn lobes_of_a_healpix_pattern() {
    use lobes::grid::SphericalGrid;
    let g = lobes::HealpixGrid::new(32).unwrap();
    let mu = lobes::Direction::from_degrees(-60.0, 40.0).to_unit();
    let t3 = 10f64.powf(-0.15);
    let kappa = -t3.ln() / (1.0 - 20f64.to_radians().cos());
    let dirs: Vec<[f64; 2]> = (0..g.len())
        .map(|i| [g.centre(i).az, g.centre(i).el])
        .collect();
    let mut values = Vec::new();
    for _ in 0..2 {
        for i in 0..g.len() {
            let u = g.centre(i).to_unit();
            let c = mu[0] * u[0] + mu[1] * u[1] + mu[2] * u[2];
            values.push(Complex64::new((kappa * (c - 1.0)).exp(), 0.0));
        }
    }
    let bp = Beampattern {
        frequencies_hz: vec![60e3, 65e3],
        directions_rad: dirs,
        values,
        source_m: [0.0; 3],
    };
    let d_tmp = tmp("healpix");
    let d = d_tmp.path();
    let f = d.join("hp.sofa");
    write_sofa(&f, &bp, &SofaMetadata::default()).unwrap();
    let j = run_json(&[
        "lobes",
        f.to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(j["grid"], "healpix nside 32");
    let x = &j["frequencies"][0];
    let cap = 2.0 * std::f64::consts::PI * (1.0 - 20f64.to_radians().cos());
    let r = x["mainlobe_solid_angle_refined_sr"].as_f64().unwrap();
    assert!((r / cap - 1.0).abs() < 0.01, "{r} vs {cap}");
    assert!(x["dominant_sidelobe"].is_null());
    assert_eq!(j["mainlobe_mean_overlap"].as_f64().unwrap(), 1.0);
    assert!(j["sidelobe_mean_overlap"].is_null());
}

/// `--directivity power` integrates D = |p|² (thesis eq. 6.1 with the power): for the
/// vMF lobes of [`pattern`] (amplitude l·exp(κ(u − 1)), power l²·exp(2κ(u − 1))) the
/// parts above c × a lobe's peak integrate to 2π·l·(1 − c)/κ in amplitude and
/// 2π·l²·(1 − c²)/(2κ) in power. T_ML: the mainlobe above t = −3 dB; T_SL: its ring
/// from −3 to −15 dB plus the sidelobe above −15 dB of the global maximum (−9 dB of its
/// own peak). `--strong-ratio` moves the strong-sidelobe verdict; bad values are named.
#[test]
fn lobes_directivity_power_and_strong_ratio() {
    let d_tmp = tmp("lobes-power");
    let d = d_tmp.path();
    let f = d.join("bp.sofa");
    write_sofa(&f, &pattern(2), &SofaMetadata::default()).unwrap();
    let run = |extra: &[&str], out: &str| {
        let o = d.join(out);
        let mut args = vec![
            "lobes",
            f.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
            "--json",
        ];
        args.extend_from_slice(extra);
        run_json(&args)
    };
    let amp = run(&[], "amp");
    let pow = run(&["--directivity", "power"], "pow");
    assert_eq!(amp["params"]["directivity"], "amplitude");
    assert_eq!(pow["params"]["directivity"], "power");
    let pi2 = 2.0 * std::f64::consts::PI;
    let t3 = 10f64.powf(-3.0 / 20.0);
    let t15 = 10f64.powf(-15.0 / 20.0);
    let t9 = 10f64.powf(-9.0 / 20.0);
    let kappa = |alpha_deg: f64| -t3.ln() / (1.0 - alpha_deg.to_radians().cos());
    let (ka, kb, lb) = (kappa(15.0), kappa(10.0), 10f64.powf(-6.0 / 20.0));
    let ml_amp = pi2 * (1.0 - t3) / ka;
    let ml_pow = pi2 * (1.0 - t3 * t3) / (2.0 * ka);
    let sl_amp = pi2 * (t3 - t15) / ka + pi2 * lb * (1.0 - t9) / kb;
    let sl_pow =
        pi2 * (t3 * t3 - t15 * t15) / (2.0 * ka) + pi2 * lb * lb * (1.0 - t9 * t9) / (2.0 * kb);
    for (j, ml, sl) in [(&amp, ml_amp, sl_amp), (&pow, ml_pow, sl_pow)] {
        let got_ml = j["mean_mainlobe_sensitivity_sr"].as_f64().unwrap();
        let got_sl = j["mean_sidelobe_sensitivity_sr"].as_f64().unwrap();
        assert!(
            (got_ml / ml - 1.0).abs() < 0.03,
            "{}: T_ML {got_ml} vs {ml}",
            j["params"]["directivity"]
        );
        assert!(
            (got_sl / sl - 1.0).abs() < 0.03,
            "{}: T_SL {got_sl} vs {sl}",
            j["params"]["directivity"]
        );
    }
    // Same regions in both.
    for (a, p) in amp["frequencies"]
        .as_array()
        .unwrap()
        .iter()
        .zip(pow["frequencies"].as_array().unwrap())
    {
        assert_eq!(a["mainlobe_solid_angle_sr"], p["mainlobe_solid_angle_sr"]);
        assert_eq!(a["sidelobe_solid_angle_sr"], p["sidelobe_solid_angle_sr"]);
    }
    // T_SL / T_ML ≈ 2.3 in amplitude: strong at ratio 1.5, not at the thesis's 3.
    assert_eq!(amp["strong_sidelobes"], false);
    assert_eq!(amp["params"]["strong_ratio"], 3.0);
    let loose = run(&["--strong-ratio", "1.5"], "loose");
    assert_eq!(loose["strong_sidelobes"], true, "{}", sl_amp / ml_amp);
    // In power the same 1.5 is not met (T_SL / T_ML ≈ 1.14).
    let loose_pow = run(
        &["--strong-ratio", "1.5", "--directivity", "power"],
        "loose-pow",
    );
    assert_eq!(loose_pow["strong_sidelobes"], false, "{}", sl_pow / ml_pow);
    for (args, want) in [
        (vec!["--directivity", "intensity"], "--directivity"),
        (vec!["--strong-ratio", "0"], "--strong-ratio 0"),
        (vec!["--strong-ratio", "nan"], "--strong-ratio NaN"),
    ] {
        let o = pinna()
            .args([
                "lobes",
                f.to_str().unwrap(),
                "--out",
                d.join("bad").to_str().unwrap(),
            ])
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(!d.join("bad").join("lobes.json").exists());
    }
}

#[test]
fn lobes_bad_input_fails_without_output() {
    let d_tmp = tmp("lobes-bad");
    let d = d_tmp.path();
    let f = d.join("one.sofa");
    write_sofa(&f, &pattern(1), &SofaMetadata::default()).unwrap();
    let out = d.join("out");
    let o = pinna()
        .args(["lobes", f.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("at least 2 adjacent frequencies"), "{e}");
    assert!(!out.exists());
    // With --no-overlaps a single frequency works.
    let j = run_json(&[
        "lobes",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        "--no-overlaps",
    ]);
    assert!(j["mainlobe_overlaps"].is_null());
    // A NaN gain is named.
    let mut bp = pattern(2);
    bp.values[123] = Complex64::new(f64::NAN, 0.0);
    let f = d.join("nan.sofa");
    write_sofa(&f, &bp, &SofaMetadata::default()).unwrap();
    let o = pinna()
        .args([
            "lobes",
            f.to_str().unwrap(),
            "--out",
            d.join("o3").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("direction index") && e.contains("NaN"), "{e}");
    assert!(!d.join("o3").join("lobes.json").exists());
    // Directions that are not a full grid.
    let mut bp = pattern(2);
    let nd = bp.directions_rad.len();
    bp.directions_rad.truncate(nd - 180);
    bp.values = bp.values[..2 * (nd - 180)].to_vec();
    let f = d.join("partial.sofa");
    write_sofa(&f, &bp, &SofaMetadata::default()).unwrap();
    let o = pinna()
        .args([
            "lobes",
            f.to_str().unwrap(),
            "--out",
            d.join("o4").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not the cell centres"));
}

fn write_csv(p: &Path, header: bool, v: &[f64]) {
    let mut s = String::new();
    if header {
        s.push_str("overlap,shape\n");
    }
    for x in v {
        s.push_str(&format!("{x:?},s\n"));
    }
    std::fs::write(p, s).unwrap();
}

#[test]
fn stats_ks_matches_scipy() {
    // Case 0 of validation/reference/ks_2samp.json (scipy 1.17.1), embedded at compile time.
    let r: serde_json::Value = serde_json::from_str(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../validation/reference/ks_2samp.json"
    )))
    .unwrap();
    let case = &r["cases"][0];
    let sample = |k: &str| -> Vec<f64> {
        case[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (a, b) = (sample("a"), sample("b"));
    let d_tmp = tmp("ks");
    let d = d_tmp.path();
    let (pa, pb) = (d.join("a.csv"), d.join("b.csv"));
    write_csv(&pa, true, &a);
    write_csv(&pb, false, &b);
    for m in ["exact", "asymp", "auto"] {
        let (d_want, p) = (
            case[m]["statistic"].as_f64().unwrap(),
            case[m]["pvalue"].as_f64().unwrap(),
        );
        let j = run_json(&[
            "stats",
            "ks",
            pa.to_str().unwrap(),
            pb.to_str().unwrap(),
            "--method",
            m,
            "--json",
        ]);
        assert_eq!(j["statistic"].as_f64().unwrap(), d_want);
        assert!((j["pvalue"].as_f64().unwrap() / p - 1.0).abs() < 1e-12);
        assert_eq!(j["method"], if m == "asymp" { "asymp" } else { "exact" });
    }
    let j = run_json(&["stats", "summary", pa.to_str().unwrap(), "--json"]);
    assert_eq!(j["n"], 8);
    // A bad value names file and line.
    std::fs::write(d.join("bad.csv"), "1.0\n2.0\nabc\n").unwrap();
    let o = pinna()
        .args([
            "stats",
            "ks",
            pa.to_str().unwrap(),
            d.join("bad.csv").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.csv: line 3") && e.contains("'abc'"), "{e}");
}
