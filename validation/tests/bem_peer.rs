//! The bempp-cl BEM peer (`validation/peers/bempp/`, issue 14) against the analytic series:
//! a unit monopole at r₀ = 1.5a outside a rigid sphere, ka = 2, on a geodesic icosphere of
//! frequency 4 (two midpoint subdivisions of the icosahedron: 320 flat triangles, 162 P1 unknowns, λ/h_max = 9.7), Burton–Miller, far field on
//! pinna's 5° az/el grid.
//!
//! Tolerances from the measured convergence (BENCHMARKS.md, "BEM peer: bempp-cl"): at this
//! mesh the peer is 0.056 dB RMS (cos-weighted, gain > −20 dB), |peak ratio − 1| = 0.0014,
//! complex relative L2 error 0.012; on the mesh with half the edge length (1 280
//! triangles) 0.014 dB, 0.0005, 0.003 — a factor 4.0 for h/2, so these are the O(h²)
//! discretisation error of this mesh, reproducible to rounding. The bounds are about 1.8×
//! the measured values (0.1 dB, 0.003, 0.02): room for rounding (BLAS, numba), none for a
//! change in the error's size — a lost 1/4π moves the peak ratio by 4π, a lost order or a
//! broken formulation multiplies the error.
//!
//! Skips with a message when python3 or bempp-cl is missing, except under CI=true, where it
//! fails (scripts/setup.sh runs `bash validation/peers/bempp/setup.sh`). NUMBA_OPT=1 halves
//! the numba JIT time, which is most of this test: 50 s CPU (93 s wall at load average 9).

use std::process::Command;

fn bempp_importable() -> bool {
    Command::new("python3")
        .args(["-c", "import bempp_cl.api, scipy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn bempp_peer_meets_the_sphere_series() {
    if !bempp_importable() {
        let msg = "python3 with bempp-cl not available (bash validation/peers/bempp/setup.sh installs it)";
        if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
            panic!("CI=true but {msg}");
        }
        eprintln!("SKIPPED: {msg}");
        return;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("peers")
        .join("bempp")
        .join("sphere_check.py");
    let o = Command::new("python3")
        .arg(&script)
        .args(["--ka", "2", "--nu", "4", "--dir-step", "5"])
        .env("NUMBA_NUM_THREADS", "2")
        .env("NUMBA_OPT", "1")
        .output()
        .expect("running python3");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "sphere_check.py failed\n{out}\n{err}");
    let line = out
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("no JSON line from sphere_check.py\n{out}\n{err}"));
    let v: serde_json::Value = serde_json::from_str(line).expect("JSON from sphere_check.py");
    let num = |k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("field {k} missing in {line}"))
    };
    assert_eq!(num("triangles"), 320.0, "{line}");
    assert_eq!(
        v["gmres_info"].as_i64(),
        Some(0),
        "GMRES did not converge: {line}"
    );
    assert!(num("gmres_residual") < 1e-7, "{line}");
    assert!(num("series_incident_check") < 1e-10, "{line}");
    let rms = num("rms_db_map");
    assert!(rms < 0.1, "RMS {rms} dB ≥ 0.1 dB (measured 0.056): {line}");
    let peak = num("peak_level_ratio");
    assert!(
        (peak - 1.0).abs() < 0.003,
        "peak level ratio {peak} (measured 0.9986): {line}"
    );
    let l2 = num("rel_l2_error_complex");
    assert!(
        l2 < 0.02,
        "complex relative L2 error {l2} (measured 0.012): {line}"
    );
}
