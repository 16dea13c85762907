//! `pinna demo` at a tiny resolution runs end to end and writes every file the README
//! lists; the outputs open in h5py (shapes), sofar (beampatterns) and meshio (VTK); a
//! `pinna cycle` on the same inputs, killed after its first beampattern and rerun, ends
//! with the same `summary.json`.

mod common;
use common::require_python;

use std::path::Path;
use std::process::Command;

#[test]
fn tiny_demo_runs_end_to_end() {
    let out_tmp = tempfile::Builder::new()
        .prefix("pinna-demo-")
        .tempdir()
        .unwrap();
    let out = out_tmp.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_pinna"))
        .args(["demo", "--quiet", "--json", "--out"])
        .arg(&out)
        .args([
            "--voxel-mm",
            "0.4",
            "--ppw",
            "4",
            "--instants",
            "3",
            "--dir-step",
            "30",
            "--freqs",
            "60000,70000,80000",
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "demo failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("summary JSON on stdout");
    let on_disk: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary, on_disk);
    let rows = summary["instants"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        for key in [
            "instant",
            "theta",
            "rms_landmarks_m",
            "mainlobe_sensitivity",
            "sidelobe_sensitivity",
            "mainlobe_overlap",
            "sidelobe_overlap",
        ] {
            assert!(r.get(key).is_some(), "instants[].{key} missing");
        }
        assert!(r["theta"].as_f64().unwrap() > 0.0);
        let o_ml = r["mainlobe_overlap"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&o_ml));
    }
    // The KS test takes the instants with strong sidelobes only (thesis 6.1), both
    // samples from the same instants; below 2 of them there is no test, with the reason.
    let ks = &summary["ks"];
    let strong: Vec<serde_json::Value> = rows
        .iter()
        .filter(|r| r["strong_sidelobes"] == true && r["sidelobe_overlap"].is_number())
        .map(|r| r["instant"].clone())
        .collect();
    assert_eq!(ks["sample"], "strong_sidelobes");
    assert_eq!(
        ks["shapes"],
        serde_json::Value::from(strong.clone()),
        "{ks}"
    );
    assert_eq!(ks["mainlobe_n"], strong.len());
    assert_eq!(ks["sidelobe_n"], strong.len());
    assert_eq!(ks["candidates"], 3);
    if strong.len() >= 2 {
        assert!(
            ks["statistic"].is_number() && ks["pvalue"].is_number(),
            "{ks}"
        );
    } else {
        assert!(ks["statistic"].is_null() && ks["pvalue"].is_null(), "{ks}");
        assert!(
            ks["reason"].as_str().unwrap().contains("needs at least 2"),
            "{ks}"
        );
    }
    assert_eq!(summary["settings"]["lobes"]["directivity"], "amplitude");
    assert_eq!(summary["settings"]["lobes"]["strong_ratio"], 3.0);
    for f in [
        "phantom/ct.h5",
        "phantom/truth.h5",
        "phantom/calibration.json",
        "phantom/observations.csv",
        "theta_selection.json",
        "summary.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    for i in 0..3 {
        for f in [
            format!("shapes/frame_{i:02}.h5"),
            format!("shapes/frame_{i:02}.vtk"),
            format!("beampatterns/frame_{i:02}.sofa"),
        ] {
            assert!(out.join(&f).is_file(), "{f} missing");
        }
    }
    if require_python(&["h5py", "meshio", "sofar"], "the h5py/meshio/sofar checks") {
        let script = r#"
import sys, h5py, meshio, sofar, warnings
d = sys.argv[1]
with h5py.File(d + "/shapes/frame_01.h5") as f:
    assert f["/nodes"].shape[1] == 3 and f["/elements"].shape[1] == 8 and f["/displacement"].shape == f["/nodes"].shape
m = meshio.read(d + "/shapes/frame_01.vtk")
assert "displacement" in m.point_data
with warnings.catch_warnings():
    warnings.simplefilter("error")
    s = sofar.read_sofa(d + "/beampatterns/frame_01.sofa", verify=True)
print(s.GLOBAL_SOFAConventions, s.Data_Real.shape)
"#;
        let p = Command::new("python3")
            .args(["-c", script])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            p.status.success(),
            "python checks: {}",
            String::from_utf8_lossy(&p.stderr)
        );
    }
    resume_after_kill_gives_the_same_summary(&out);
    let _ = std::fs::remove_dir_all(Path::new(&out));
}

/// Issue 7, resume: `pinna cycle` on a copy of the demo's inputs, killed after its first
/// beampattern, then rerun, ends with the same `summary.json` bytes as the demo's
/// uninterrupted run, and the rerun repeats no finished fit.
fn resume_after_kill_gives_the_same_summary(demo: &Path) {
    use std::io::{BufRead, BufReader};
    let copy = demo.with_extension("resume");
    let _ = std::fs::remove_dir_all(&copy);
    std::fs::create_dir_all(copy.join("phantom")).unwrap();
    for entry in std::fs::read_dir(demo.join("phantom")).unwrap() {
        let p = entry.unwrap().path();
        std::fs::copy(&p, copy.join("phantom").join(p.file_name().unwrap())).unwrap();
    }
    std::fs::copy(demo.join("cycle.toml"), copy.join("cycle.toml")).unwrap();
    let config = copy.join("cycle.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pinna"))
        .args(["cycle", "--no-figures", "--config"])
        .arg(&config)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut seen = Vec::new();
    for line in stderr.lines() {
        let line = line.unwrap();
        let first_solve = line.contains("beampattern 1/");
        seen.push(line);
        if first_solve {
            child.kill().unwrap();
            break;
        }
    }
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run finished before it was killed: {seen:?}"
    );
    assert!(!copy.join("summary.json").exists());
    let o = Command::new(env!("CARGO_BIN_EXE_pinna"))
        .args(["cycle", "--no-figures", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "resume failed: {err}");
    assert!(err.contains("0 fits run, 3 reused"), "{err}");
    let reused: usize = err
        .split("solves run, ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("solve counts in the progress");
    assert!(reused >= 1, "no finished solve was reused: {err}");
    assert_eq!(
        std::fs::read(copy.join("summary.json")).unwrap(),
        std::fs::read(demo.join("summary.json")).unwrap(),
        "resumed summary.json differs from the uninterrupted run's"
    );
    let _ = std::fs::remove_dir_all(&copy);
}
