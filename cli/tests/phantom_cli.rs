//! `pinna phantom` and `pinna inspect` as a user runs them: JSON interface, files that
//! open in meshio/h5py, and bad input refused with a clear message, exit ≠ 0 and
//! nothing written.

mod common;
use common::{pinna, require_python};

use std::path::Path;
use std::process::Command;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-cli-{name}-"))
        .tempdir()
        .unwrap()
}

#[test]
fn phantom_json_interface_and_files() {
    let out_tmp = scratch("phantom");
    let out = out_tmp.path();
    let o = pinna()
        .args(["phantom", "--out"])
        .arg(out)
        .args(["--voxel-mm", "0.4", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert!(j["landmarks"].as_u64().unwrap() >= 55);
    assert!(j["tissue_voxels"].as_u64().unwrap() > 1000);
    assert!((j["voxel_size_m"].as_f64().unwrap() - 4e-4).abs() < 1e-12);
    assert_eq!(j["instants"].as_u64(), Some(9));
    assert_eq!(j["deformation_scale"].as_f64(), Some(1.0));
    // `--deformation-scale` scales the bending (same seed, same everything else).
    let half_tmp = scratch("phantom-half");
    let half = half_tmp.path();
    let o = pinna()
        .args(["phantom", "--out"])
        .arg(half)
        .args(["--voxel-mm", "0.4", "--deformation-scale", "0.5", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let h: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(h["deformation_scale"].as_f64(), Some(0.5));
    let tip = |v: &serde_json::Value| v["max_tip_displacement_m"].as_f64().unwrap();
    let ratio = tip(&h) / tip(&j);
    assert!(
        (0.3..0.7).contains(&ratio),
        "tip displacement ratio {ratio}"
    );
    let _ = std::fs::remove_dir_all(half);
    for key in [
        "ct",
        "calibration",
        "observations",
        "correspondence",
        "truth",
        "mesh",
    ] {
        let p = j["files"][key]
            .as_str()
            .unwrap_or_else(|| panic!("files.{key}"));
        assert!(Path::new(p).is_file(), "{key}: {p}");
    }
    // `pinna inspect` describes the CT volume.
    let o = pinna()
        .arg("inspect")
        .arg(out.join("ct.h5"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "volume");
    assert_eq!(
        v["tissue_voxels"].as_u64().unwrap() + v["landmark_voxels"].as_u64().unwrap(),
        j["tissue_voxels"].as_u64().unwrap()
    );

    // The files open in the tools users have: meshio (VTK), h5py (HDF5).
    if !require_python(&["meshio", "h5py", "numpy"], "the meshio/h5py checks") {
        return;
    }
    let script = r#"
import sys, json, meshio, h5py, numpy as np
d = sys.argv[1]
m = meshio.read(d + "/mesh.vtk")
hexes = m.cells_dict["hexahedron"]
with h5py.File(d + "/ct.h5") as f:
    vol = f["/volume"]
    solid = int((vol[...] > 0).sum())
    h = float(vol.attrs["voxel_size_m"])
with h5py.File(d + "/truth.h5") as f:
    nodes = f["/nodes_m"].shape
    lm = f["/landmarks_m"].shape
# every hex is a cube of edge h
e = m.points[hexes[:, 1]] - m.points[hexes[:, 0]]
print(json.dumps({"hexes": len(hexes), "points": len(m.points), "solid": solid,
                  "edge_max_err": float(np.abs(np.linalg.norm(e, axis=1) - h).max()),
                  "truth_nodes": list(nodes), "truth_landmarks": list(lm)}))
"#;
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "python: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["hexes"], r["solid"]);
    assert_eq!(r["hexes"], j["elements"]);
    assert_eq!(r["points"], j["nodes"]);
    assert!(r["edge_max_err"].as_f64().unwrap() < 1e-12);
    assert_eq!(r["truth_nodes"][0], 9);
    assert_eq!(r["truth_nodes"][1], j["nodes"]);
    assert_eq!(r["truth_landmarks"][1], j["landmarks"]);
    let _ = std::fs::remove_dir_all(out);
}

fn assert_refused(args: &[&std::ffi::OsStr], needles: &[&str], out: Option<&Path>) {
    let o = pinna().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "must fail: {args:?}");
    for n in needles {
        assert!(err.contains(n), "stderr `{err}` should mention `{n}`");
    }
    if let Some(out) = out {
        assert!(
            !out.exists() || std::fs::read_dir(out).unwrap().next().is_none(),
            "nothing may be written to {}",
            out.display()
        );
    }
}

#[test]
fn bad_input_is_refused_with_the_file_and_the_problem() {
    let d_tmp = scratch("bad");
    let d = d_tmp.path();
    std::fs::create_dir_all(d).unwrap();
    // HDF5 file without /volume.
    let no_volume = d.join("novolume.h5");
    std::fs::write(&no_volume, b"not hdf5 at all").unwrap();
    assert_refused(
        &["inspect".as_ref(), no_volume.as_os_str()],
        &["novolume.h5"],
        None,
    );
    // Missing file.
    let missing = d.join("missing.nrrd");
    assert_refused(
        &["inspect".as_ref(), missing.as_os_str()],
        &["missing.nrrd", "no such file"],
        None,
    );
    // Truncated NRRD.
    let nrrd = d.join("cut.nrrd");
    std::fs::write(&nrrd, b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nspacings: 0.1 0.1 0.1\nencoding: raw\n\n\x01\x01").unwrap();
    assert_refused(
        &["inspect".as_ref(), nrrd.as_os_str()],
        &["cut.nrrd", "truncated"],
        None,
    );
    // Open STL.
    let stl = d.join("open.stl");
    std::fs::write(&stl, "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n").unwrap();
    assert_refused(
        &[
            "inspect".as_ref(),
            stl.as_os_str(),
            "--voxel-mm".as_ref(),
            "0.1".as_ref(),
        ],
        &["open.stl", "open"],
        None,
    );
    // Bad phantom parameter: nothing written.
    let out = d.join("phantom-out");
    assert_refused(
        &[
            "phantom".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
            "--voxel-mm".as_ref(),
            "0".as_ref(),
        ],
        &["--voxel-mm"],
        Some(&out),
    );
    for bad in ["-0.5", "1.4", "nan", "inf"] {
        assert_refused(
            &[
                "phantom".as_ref(),
                "--out".as_ref(),
                out.as_os_str(),
                "--voxel-mm".as_ref(),
                "0.4".as_ref(),
                "--deformation-scale".as_ref(),
                bad.as_ref(),
            ],
            &["--deformation-scale", "0 (rigid) to 1"],
            Some(&out),
        );
    }
    let _ = std::fs::remove_dir_all(d);
}
