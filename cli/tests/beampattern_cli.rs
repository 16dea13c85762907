//! `pinna beampattern` (issue 5) as a user runs it: one grid per frequency, SOFA plus
//! OpenEXR gain maps, the JSON report; a source inside tissue is refused with no output.

mod common;
use common::{pinna, python_has};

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
    gain_maps_match_the_sofa_in_openexr(&out, &maps);
    // A source inside the block: an error naming the cause, exit ≠ 0, no file.
    let bad = dir.join("bad.sofa");
    let o = run("0.0015,0.0015,0.0015", &bad);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("inside tissue"), "{err}");
    assert!(!bad.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The peer check of the gain maps: python's `OpenEXR` (the reference implementation's
/// bindings) opens each map, and every pixel of `Y` equals |u∞|/max computed by h5py
/// from the SOFA file of the same run (`ReceiverPosition` rows in degrees, `Data.Real` /
/// `Data.Imag` [M × R × N]), with the image's top row at +90° elevation and its left
/// column at −180° azimuth; `gain_db` = 20 log10(Y). Both are f32 roundings of one f64
/// value, so they must agree to f32 precision (2⁻²⁴ ≈ 6e-8 relative; 1e-6 allowed).
fn gain_maps_match_the_sofa_in_openexr(sofa: &std::path::Path, maps: &[std::path::PathBuf]) {
    if !python_has(&["OpenEXR", "h5py", "numpy"]) {
        eprintln!(
            "SKIPPED: OpenEXR peer check: python3 with OpenEXR, h5py and numpy not available (scripts/setup.sh installs them)"
        );
        return;
    }
    let script = r#"
import sys, h5py, numpy as np, OpenEXR
sofa, maps = sys.argv[1], sys.argv[2:]
with h5py.File(sofa, "r") as f:
    rp = f["ReceiverPosition"][:]
    freqs = f["N"][:]
    u = f["Data.Real"][0] + 1j * f["Data.Imag"][0]          # [R, N]
assert len(maps) == len(freqs), (maps, freqs)
az = np.unique(np.round(rp[:, 0], 9))                        # increasing, degrees
el = np.unique(np.round(rp[:, 1], 9))[::-1]                  # +90 first: top row
assert len(az) * len(el) == rp.shape[0], "not a full lattice"
assert az[0] == -180.0 and el[0] == 90.0 and el[-1] == -90.0, (az, el)
col = np.searchsorted(az, np.round(rp[:, 0], 9))
row = np.searchsorted(-el, -np.round(rp[:, 1], 9))
worst_y = worst_db = 0.0
for fi, path in enumerate(maps):
    assert path.endswith("_%.0fHz.exr" % freqs[fi]), (path, freqs[fi])
    part = OpenEXR.File(path, separate_channels=True).parts[0]
    ch = part.channels
    assert sorted(ch.keys()) == ["Y", "gain_db"], list(ch.keys())
    assert (part.width(), part.height()) == (len(az), len(el)), (part.width(), part.height())
    y, db = ch["Y"].pixels, ch["gain_db"].pixels
    assert y.dtype == np.float32 and db.dtype == np.float32, (y.dtype, db.dtype)
    assert y.shape == (len(el), len(az)), y.shape
    mag = np.abs(u[:, fi])
    want = mag / mag.max()
    got = y[row, col].astype(np.float64)
    rel = np.abs(got - want) / want
    worst_y = max(worst_y, rel.max())
    assert rel.max() < 1e-6, ("Y", path, rel.max(), np.argmax(rel))
    want_db = 20 * np.log10(want)
    err_db = np.abs(db[row, col].astype(np.float64) - want_db) / np.maximum(np.abs(want_db), 1.0)
    worst_db = max(worst_db, err_db.max())
    assert err_db.max() < 1e-6, ("gain_db", path, err_db.max())
    # the peak pixel is exactly 1 and sits where the SOFA's loudest direction is
    i = np.argmax(mag)
    assert y[row[i], col[i]] == 1.0
print("OpenEXR vs SOFA: %d maps %dx%d, max relative Y error %.2e, max gain_db error %.2e" %
      (len(maps), len(az), len(el), worst_y, worst_db))
"#;
    let p = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(sofa)
        .args(maps)
        .output()
        .unwrap();
    assert!(
        p.status.success(),
        "OpenEXR peer check: {}{}",
        String::from_utf8_lossy(&p.stdout),
        String::from_utf8_lossy(&p.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&p.stdout).trim());
}
