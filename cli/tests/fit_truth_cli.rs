//! End-to-end check of `pinna fit-truth` (issue 3) over the built binary, on a coarse
//! (0.25 mm; 0.5 mm merges landmark dots) phantom.

mod common;
use common::pinna;

#[test]
fn fit_truth_json_frames_and_monotone_landmark_rms() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-cli-fit-truth-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("cli-fit-truth");
    let st = pinna()
        .args(["phantom", "--out"])
        .arg(&dir)
        .args(["--voxel-mm", "0.25", "--json"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let out = pinna()
        .args(["fit-truth", "--phantom"])
        .arg(&dir)
        .args([
            "--theta", "0.1", "--theta", "10", "--theta", "1000", "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = v["frames"].as_array().unwrap();
    let instants = frames
        .iter()
        .map(|f| f["frame"].as_u64().unwrap())
        .max()
        .unwrap()
        + 1;
    assert_eq!(frames.len() as u64, 3 * instants);
    for f in frames {
        for key in ["theta", "rms_landmarks_m", "truth_rms_m", "truth_max_m"] {
            assert!(f[key].as_f64().unwrap().is_finite(), "{key} in {f}");
        }
    }
    // For each deformed instant, the landmark RMS falls as θ grows (thesis Fig. 4.3).
    for t in 1..instants - 1 {
        let rms: Vec<f64> = frames
            .iter()
            .filter(|f| f["frame"].as_u64() == Some(t))
            .map(|f| f["rms_landmarks_m"].as_f64().unwrap())
            .collect();
        assert!(rms[0] > rms[1] && rms[1] > rms[2], "instant {t}: {rms:?}");
    }
    // Bad θ is a usage error with a message, before any computation.
    let bad = pinna()
        .args(["fit-truth", "--phantom"])
        .arg(&dir)
        .args(["--theta", "-1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("theta"));
    std::fs::remove_dir_all(&dir).ok();
}
