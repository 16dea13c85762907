//! `pinna figure` over JSON files: each kind writes PREFIX.png and PREFIX.svg; bad JSON is
//! refused naming the file; the report page loads in headless Chromium when it exists.

mod common;
use common::{ci, pinna};

use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn tmp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-figure-cli-{name}-"))
        .tempdir()
        .unwrap()
}

fn run_figure(kind: &str, data: &serde_json::Value, dir: &Path) -> (PathBuf, PathBuf) {
    let file = dir.join(format!("{kind}.json"));
    std::fs::write(&file, serde_json::to_string(data).unwrap()).unwrap();
    let prefix = dir.join(kind);
    let out = pinna()
        .args(["figure", kind, "--data"])
        .arg(&file)
        .arg("--out")
        .arg(&prefix)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{kind}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = dir.join(format!("{kind}.png"));
    let svg = dir.join(format!("{kind}.svg"));
    assert!(std::fs::metadata(&png).unwrap().len() > 1000, "{kind} png");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    (png, svg)
}

fn gain(n_az: usize, n_el: usize, az0: f64, el0: f64) -> Vec<f64> {
    let mut g = Vec::new();
    for r in 0..n_el {
        for c in 0..n_az {
            let az = -180.0 + (c as f64 + 0.5) * 360.0 / n_az as f64;
            let el = -90.0 + (r as f64 + 0.5) * 180.0 / n_el as f64;
            let d2 = (az - az0).powi(2) + (el - el0).powi(2);
            g.push(10.0 * ((-d2 / 900.0).exp() + 1e-3).log10());
        }
    }
    g
}

#[test]
fn figure_cli_every_kind() {
    let d_tmp = tmp("kinds");
    let d = d_tmp.path();
    let (na, ne) = (36, 18);
    let g = gain(na, ne, 20.0, 10.0);
    let gmax = g.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let main: Vec<bool> = g.iter().map(|v| *v >= gmax - 3.0).collect();
    let side: Vec<bool> = vec![false; na * ne];
    let (_, svg) = run_figure(
        "beampattern",
        &json!({"grid": {"n_az": na, "n_el": ne}, "gain_db": g, "mainlobe": main,
                "sidelobe": side, "frequency_hz": 60000.0}),
        d,
    );
    assert!(std::fs::read_to_string(svg)
        .unwrap()
        .contains("Beampattern 60.0 kHz"));
    run_figure(
        "theta",
        &json!({"theta": [0.01, 0.1, 1.0, 10.0, 100.0], "rms_m": [1e-3, 8e-4, 4e-4, 1e-4, 5e-5],
                "smoothness": [0.0, 0.05, 0.3, 0.9, 1.0], "fitted": [0.0, 0.06, 0.28, 0.92, 1.0],
                "threshold": 0.25, "chosen_theta": 0.8}),
        d,
    );
    run_figure(
        "contours",
        &json!({"grid": {"n_az": na, "n_el": ne}, "panels": [
            {"label": "instant 0", "maps": [{"frequency_hz": 60000.0, "gain_db": g},
                                            {"frequency_hz": 80000.0, "gain_db": gain(na, ne, 40.0, 20.0)}]},
            {"label": "instant 1", "maps": [{"frequency_hz": 60000.0, "gain_db": gain(na, ne, 0.0, 0.0)}]}]}),
        d,
    );
    run_figure(
        "sensitivity",
        &json!({"instants": [0, 1, 2], "series": [
            {"label": "mean", "mainlobe": [0.8, 0.9, 0.85], "sidelobe": [0.2, null, 0.25]}]}),
        d,
    );
    run_figure(
        "overlap",
        &json!({"mainlobe": [0.9, 0.8, 0.85, 0.95], "sidelobe": [0.3, 0.5, 0.2],
                "ks": {"statistic": 1.0, "pvalue": 0.028}}),
        d,
    );
    let verts = json!([
        [0.0, 0.0, 0.0],
        [0.01, 0.0, 0.0],
        [0.0, 0.01, 0.0],
        [0.0, 0.0, 0.01]
    ]);
    let tris = json!([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]);
    run_figure(
        "curvature",
        &json!({"surface": {"vertices": verts, "triangles": tris}, "curvature": [100.0, 200.0, 300.0, 400.0]}),
        d,
    );
    run_figure(
        "shapes",
        &json!({"triangles": tris, "instants": [{"label": "instant 0", "vertices": verts},
                                                {"label": "instant 1", "vertices": verts}]}),
        d,
    );
}

#[test]
fn figure_cli_bad_json_names_the_file_and_writes_nothing() {
    let d_tmp = tmp("bad");
    let d = d_tmp.path();
    let file = d.join("bad.json");
    std::fs::write(&file, r#"{"theta": [1, 2]}"#).unwrap();
    let out = pinna()
        .args(["figure", "theta", "--data"])
        .arg(&file)
        .arg("--out")
        .arg(d.join("bad"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("rms_m"), "{err}");
    assert!(!d.join("bad.png").exists());
}

#[test]
fn figure_cli_report_loads_in_chromium() {
    let d_tmp = tmp("report");
    let d = d_tmp.path();
    let (na, ne) = (36, 18);
    let g = gain(na, ne, 20.0, 10.0);
    let main: Vec<bool> = g.iter().map(|v| *v >= -3.0).collect();
    let (png, svg) = run_figure(
        "beampattern",
        &json!({"grid": {"n_az": na, "n_el": ne}, "gain_db": g, "mainlobe": main,
                "sidelobe": vec![false; na * ne], "frequency_hz": 70000.0}),
        d,
    );
    let instants: Vec<_> = (0..3)
        .map(|i| {
            json!({"instant": i, "theta": 1.5, "rms_landmarks_m": 1e-4,
                        "mainlobe_sensitivity": 0.8, "sidelobe_sensitivity": null,
                        "mainlobe_overlap": 0.9, "sidelobe_overlap": null})
        })
        .collect();
    let input = json!({"page": {"instants": instants, "ks": {"statistic": 0.5, "pvalue": 0.1}},
                       "figures": [{"path": png, "caption": "map PNG"}, {"path": svg, "caption": "map SVG"}]});
    let file = d.join("report-in.json");
    std::fs::write(&file, input.to_string()).unwrap();
    let out = pinna()
        .args(["figure", "report", "--data"])
        .arg(&file)
        .arg("--out")
        .arg(d.join("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html_path = d.join("report.html");
    let html = std::fs::read_to_string(&html_path).unwrap();
    for i in 0..3 {
        assert!(html.contains(&format!("id=\"instant-{i}\"")));
    }
    let page: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    assert_eq!(page["ks"]["pvalue"], 0.1);
    assert_eq!(page["instants"][2]["instant"], 2);

    let chromium = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let Some(chromium) = chromium else {
        let skip = std::env::var("PINNA_SKIP_CHROMIUM").is_ok_and(|v| v == "1");
        if ci() && !skip {
            panic!("CI=true but no /usr/bin/chromium (scripts/setup.sh installs it; PINNA_SKIP_CHROMIUM=1 skips)");
        }
        eprintln!(
            "SKIPPED the Chromium check: no /usr/bin/chromium (scripts/setup.sh installs it)"
        );
        return;
    };
    let out = Command::new(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--dump-dom"])
        .arg(format!("file://{}", html_path.display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(dom.contains("id=\"instant-2\""), "{dom}");
    assert!(dom.contains("<svg"));
    assert!(dom.contains("data:image/png;base64,"));
}
