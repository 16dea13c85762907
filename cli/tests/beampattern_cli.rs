//! `pinna beampattern` (issue 5) as a user runs it: one grid per frequency, SOFA plus
//! OpenEXR gain maps, the JSON report; a source inside tissue is refused with no output.

mod common;
use common::pinna;

/// A 3 × 3 × 3 block of 1 mm hex elements (VTK order) written as a shape file.
fn block_shape(path: &std::path::Path) {
    let n = 4;
    let id = |i: usize, j: usize, k: usize| i + n * (j + n * k);
    let mut nodes = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                nodes.push([i as f64 * 1e-3, j as f64 * 1e-3, k as f64 * 1e-3]);
            }
        }
    }
    let mut elements = Vec::new();
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                elements.push([
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    deform::mesh_io::write_mesh_hdf5(path, &nodes, &elements, None).unwrap();
}

#[test]
fn beampattern_writes_sofa_and_gain_maps_on_one_grid_per_frequency() {
    let dir = std::env::temp_dir().join(format!("pinna-bp-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let shape = dir.join("block.h5");
    block_shape(&shape);
    let out = dir.join("bp.sofa");
    let run = |source: &str, out: &std::path::Path| {
        pinna()
            .args(["beampattern", "--shape"])
            .arg(&shape)
            .args(["--source", source, "--freqs", "40e3,80e3", "--ppw", "6"])
            .args(["--dir-step", "30", "--quiet", "--json", "--out"])
            .arg(out)
            .arg("--exr-dir")
            .arg(dir.join("maps"))
            .output()
            .unwrap()
    };
    let o = run("0.0015,0.0015,0.006", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let solves = v["solves"].as_array().unwrap();
    assert_eq!(solves.len(), 2);
    // h = λ_f / ppw for each frequency: the 40 kHz grid is twice as coarse.
    let h: Vec<f64> = solves.iter().map(|s| s["h_m"].as_f64().unwrap()).collect();
    assert!((h[0] - 343.0 / 40e3 / 6.0).abs() < 1e-12 && (h[1] - 343.0 / 80e3 / 6.0).abs() < 1e-12);
    assert!(out.exists());
    let maps: Vec<std::path::PathBuf> = v["gain_maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().into())
        .collect();
    assert_eq!(maps.len(), 2);
    assert!(maps[0].ends_with("bp_40000Hz.exr") && maps[1].ends_with("bp_80000Hz.exr"));
    for m in &maps {
        assert_eq!(&std::fs::read(m).unwrap()[..4], &[0x76, 0x2f, 0x31, 0x01]);
    }
    // A source inside the block: an error naming the cause, exit ≠ 0, no file.
    let bad = dir.join("bad.sofa");
    let o = run("0.0015,0.0015,0.0015", &bad);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("inside tissue"), "{err}");
    assert!(!bad.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
