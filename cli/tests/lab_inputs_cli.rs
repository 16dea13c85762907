//! Lab data through the CLI (issue 16): a DICOM series written by pydicom from the
//! phantom's CT is the same CT as the HDF5 volume for `pinna inspect` and `pinna fit`;
//! the phantom's observations as DLTdv tracks with DLT coefficients converted from its
//! OpenCV rig, and as a DeepLabCut folder, fit like the OpenCV observations; bad inputs
//! (no HU thresholds, a missing camera, a unit slip) stop with the file named and no
//! output.
//!
//! The DICOM part needs python3 with numpy, h5py and pydicom (scripts/setup.sh): it
//! skips with a message without them, except under CI=true, where it fails.

// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

mod common;
use common::{pinna, python_has, write_phantom};

use deform::stereo::{Calibration, DltRig};
use std::path::{Path, PathBuf};
use std::process::Output;

fn phantom(dir: &Path) -> PathBuf {
    let ph = dir.join("ph");
    write_phantom(&ph, "0.4", "2");
    ph
}

fn fit(ph: &Path, ct: &Path, obs: &Path, cal: &Path, out: &Path, extra: &[&str]) -> Output {
    pinna()
        .arg("fit")
        .arg("--ct")
        .arg(ct)
        .arg("--observations")
        .arg(obs)
        .arg("--calibration")
        .arg(cal)
        .arg("--correspondence")
        .arg(ph.join("correspondence.csv"))
        .arg("--truth")
        .arg(ph.join("truth.h5"))
        .arg("--out")
        .arg(out)
        .args(["--antitragus-top-mm", "5", "--theta", "10", "--json"])
        .args(extra)
        .output()
        .unwrap()
}

fn frames(o: &Output) -> Vec<serde_json::Value> {
    assert!(
        o.status.success(),
        "pinna fit failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["frames"].as_array().unwrap().clone()
}

fn num(f: &serde_json::Value, k: &str) -> f64 {
    f[k].as_f64()
        .unwrap_or_else(|| panic!("{k} missing in {f}"))
}

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-lab-{name}-"))
        .tempdir()
        .unwrap()
}

#[test]
fn dicom_series_is_the_same_ct_as_the_hdf5_volume() {
    if !python_has(&["numpy", "h5py", "pydicom"]) {
        let msg =
            "python3 with numpy, h5py and pydicom not available (scripts/setup.sh installs them)";
        if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
            panic!("CI=true but {msg}");
        }
        eprintln!("SKIPPED: {msg}");
        return;
    }
    let dir_tmp = scratch("dicom");
    let dir = dir_tmp.path();
    let ph = phantom(dir);
    let series = dir.join("dicom");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deform/tests/peers/dicom_peer.py");
    let o = std::process::Command::new("python3")
        .arg(&script)
        .arg("from-h5")
        .arg(ph.join("ct.h5"))
        .arg(&series)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let inspect = |p: &Path| -> serde_json::Value {
        let o = pinna()
            .arg("inspect")
            .arg(p)
            .arg("--json")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (h5, dcm) = (inspect(&ph.join("ct.h5")), inspect(&series));
    assert_eq!(dcm["kind"], "dicom series");
    assert_eq!(dcm["hu_min"].as_f64(), Some(-1000.0));
    assert_eq!(dcm["hu_max"].as_f64(), Some(2500.0));
    let v = &dcm["volume"];
    for k in ["dims", "air_voxels", "tissue_voxels", "landmark_voxels"] {
        assert_eq!(v[k], h5[k], "{k}");
    }
    for a in 0..3 {
        let (x, y) = (
            v["origin_m"][a].as_f64().unwrap(),
            h5["origin_m"][a].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-9, "origin {x} vs {y}");
    }

    let (obs, cal) = (ph.join("observations.csv"), ph.join("calibration.json"));
    let a = frames(&fit(
        &ph,
        &ph.join("ct.h5"),
        &obs,
        &cal,
        &dir.join("out-h5"),
        &[],
    ));
    let b = frames(&fit(&ph, &series, &obs, &cal, &dir.join("out-dicom"), &[]));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        for k in ["rms_landmarks_m", "truth_rms_m"] {
            let (p, q) = (num(x, k), num(y, k));
            assert!(
                (p - q).abs() <= 1e-6 * p.abs(),
                "{k}: HDF5 {p} vs DICOM {q}"
            );
        }
    }

    // Without thresholds: refused, the folder and the fix named, nothing written.
    std::fs::remove_file(series.join("volume.json")).unwrap();
    let out = dir.join("out-nothresholds");
    let o = fit(&ph, &series, &obs, &cal, &out, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        e.contains("dicom") && e.contains("tissue_threshold_hu"),
        "{e}"
    );
    assert!(!out.join("fit.json").exists());
}

/// Pinhole pixel of a distorted one (the DLT model has no distortion).
fn undistorted(cam: &deform::stereo::Camera, px: [f64; 2]) -> [f64; 2] {
    let ([x, y], _) = cam.undistort_pixel(px).unwrap();
    [cam.k[0][0] * x + cam.k[0][2], cam.k[1][1] * y + cam.k[1][2]]
}

#[test]
fn dltdv_and_deeplabcut_tracks_fit_like_the_opencv_observations() {
    let dir_tmp = scratch("tracks");
    let dir = dir_tmp.path();
    let ph = phantom(dir);
    let cal = Calibration::read(&ph.join("calibration.json")).unwrap();
    let rows = deform::stereo::read_frame_pixel_pairs(&ph.join("observations.csv")).unwrap();

    // DLT coefficients of the same rig, world frame = left camera frame − C, with C the
    // centroid of the landmarks (in front of both cameras), as easyWand's file.
    let rig = deform::stereo::StereoRig::new(cal.clone()).unwrap();
    let mut c = [0.0; 3];
    for r in &rows {
        let p = rig.triangulate_point(r.pair.left, r.pair.right).unwrap();
        for a in 0..3 {
            c[a] += p[a] / rows.len() as f64;
        }
    }
    // the pinhole part of the rig; the pixels are undistorted below
    let mut pinhole = cal.clone();
    pinhole.left.dist = [0.0; 5];
    pinhole.right.dist = [0.0; 5];
    let cams = DltRig::from_pinhole(&pinhole, c).unwrap().cameras;
    let coef: String = (0..11)
        .map(|k| format!("{:.17e},{:.17e}\n", cams[0].l[k], cams[1].l[k]))
        .collect();
    let dlt = dir.join("rig_dltCoefs.csv");
    std::fs::write(&dlt, coef).unwrap();

    // The observations as a DLTdv xypts.csv (row = frame) and as two DLC CSVs.
    let ids: Vec<String> = {
        let mut v: Vec<String> = rows.iter().map(|r| r.pair.id.clone()).collect();
        v.sort();
        v.dedup();
        v
    };
    let nframes = rows.iter().map(|r| r.frame).max().unwrap() + 1;
    let unsure = rows.iter().find(|r| r.frame == 1).unwrap().pair.id.clone();
    let mut xy: String = ids
        .iter()
        .map(|n| format!("{n}_cam1_X,{n}_cam1_Y,{n}_cam2_X,{n}_cam2_Y"))
        .collect::<Vec<_>>()
        .join(",");
    xy.push('\n');
    let dlc = dir.join("dlc");
    std::fs::create_dir_all(&dlc).unwrap();
    let mut dlc_text = [String::new(), String::new()];
    for t in &mut dlc_text {
        t.push_str("scorer");
        t.push_str(&",DLC_resnet50".repeat(3 * ids.len()));
        t.push_str("\nbodyparts");
        for n in &ids {
            t.push_str(&format!(",{n},{n},{n}"));
        }
        t.push_str("\ncoords");
        t.push_str(&",x,y,likelihood".repeat(ids.len()));
        t.push('\n');
    }
    for f in 0..nframes {
        let mut cells = Vec::new();
        let mut dl = [format!("{f}"), format!("{f}")];
        for n in &ids {
            match rows.iter().find(|r| r.frame == f && &r.pair.id == n) {
                Some(r) => {
                    let l = undistorted(&cal.left, r.pair.left);
                    let rr = undistorted(&cal.right, r.pair.right);
                    cells.push(format!("{},{},{},{}", l[0], l[1], rr[0], rr[1]));
                    // One point of frame 1 unsure in camera 2.
                    let like = if f == 1 && *n == unsure { 0.2 } else { 0.98 };
                    dl[0].push_str(&format!(",{},{},0.99", l[0], l[1]));
                    dl[1].push_str(&format!(",{},{},{like}", rr[0], rr[1]));
                }
                None => {
                    cells.push("NaN,NaN,NaN,NaN".into());
                    dl[0].push_str(",,,");
                    dl[1].push_str(",,,");
                }
            }
        }
        xy.push_str(&cells.join(","));
        xy.push('\n');
        for c in 0..2 {
            dlc_text[c].push_str(&dl[c]);
            dlc_text[c].push('\n');
        }
    }
    let xypts = dir.join("trial-xypts.csv");
    std::fs::write(&xypts, xy).unwrap();
    std::fs::write(dlc.join("cam1DLC.csv"), &dlc_text[0]).unwrap();
    std::fs::write(dlc.join("cam2DLC.csv"), &dlc_text[1]).unwrap();

    let ct = ph.join("ct.h5");
    let a = frames(&fit(
        &ph,
        &ct,
        &ph.join("observations.csv"),
        &ph.join("calibration.json"),
        &dir.join("out-cv"),
        &[],
    ));
    let o = fit(&ph, &ct, &xypts, &dlt, &dir.join("out-dltdv"), &[]);
    let b = frames(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("Dltdv tracks"));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x["landmarks_seen"], y["landmarks_seen"]);
        for k in ["rms_landmarks_m", "truth_rms_m"] {
            let (p, q) = (num(x, k), num(y, k));
            assert!(
                (p - q).abs() <= 0.02 * p.abs(),
                "{k}: OpenCV {p} vs DLT {q}"
            );
        }
    }
    // DeepLabCut: the unsure point is dropped and counted; the rest fits as before.
    let o = fit(&ph, &ct, &dlc, &dlt, &dir.join("out-dlc"), &[]);
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    let c = frames(&o);
    assert!(
        e.contains("DeepLabCut tracks")
            && e.contains("dropped 1")
            && e.contains("likelihood < 0.6 in camera 2"),
        "{e}"
    );
    assert_eq!(num(&c[0], "landmarks_seen"), num(&a[0], "landmarks_seen"));
    assert_eq!(
        num(&c[1], "landmarks_seen"),
        num(&a[1], "landmarks_seen") - 1.0
    );

    // A rig of three cameras: the pair is cameras 1 and 3 (`--cameras 1,3`); camera 2
    // is a decoy (another column of coefficients, pixels shifted by 30 px). The fit is
    // the two-camera DLTdv fit, to the last bit.
    let coef3: String = (0..11)
        .map(|k| {
            let decoy = cams[0].l[k] * 1.01;
            format!(
                "{:.17e},{:.17e},{:.17e}\n",
                cams[0].l[k], decoy, cams[1].l[k]
            )
        })
        .collect();
    let dlt3 = dir.join("rig3_dltCoefs.csv");
    std::fs::write(&dlt3, coef3).unwrap();
    let xy2 = std::fs::read_to_string(&xypts).unwrap();
    let mut xy3 = String::new();
    for (i, line) in xy2.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let out: Vec<String> = cells
            .chunks(4)
            .zip(&ids)
            .flat_map(|(c, n)| {
                if i == 0 {
                    ["1_X", "1_Y", "2_X", "2_Y", "3_X", "3_Y"]
                        .map(|s| format!("{n}_cam{s}"))
                        .to_vec()
                } else {
                    let shift = |v: &str| match v.parse::<f64>() {
                        Ok(x) if x.is_finite() => (x + 30.0).to_string(),
                        _ => v.to_string(),
                    };
                    vec![
                        c[0].into(),
                        c[1].into(),
                        shift(c[0]),
                        shift(c[1]),
                        c[2].into(),
                        c[3].into(),
                    ]
                }
            })
            .collect();
        xy3.push_str(&(out.join(",") + "\n"));
    }
    let xypts3 = dir.join("trial3-xypts.csv");
    std::fs::write(&xypts3, xy3).unwrap();
    let o = fit(
        &ph,
        &ct,
        &xypts3,
        &dlt3,
        &dir.join("out-3cam"),
        &["--cameras", "1,3"],
    );
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("not used: pinna triangulates cameras 1 and 3"),
        "{e}"
    );
    let b3 = frames(&o);
    for (x, y) in b.iter().zip(&b3) {
        for k in ["rms_landmarks_m", "truth_rms_m"] {
            assert_eq!(num(x, k), num(y, k), "{k}");
        }
    }
    let o = fit(
        &ph,
        &ct,
        &xypts3,
        &dlt3,
        &dir.join("out-3cam-bad"),
        &["--cameras", "1,1"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("two different camera numbers"));

    // A unit slip: metre coefficients declared millimetres.
    let out = dir.join("out-mm");
    let o = fit(&ph, &ct, &xypts, &dlt, &out, &["--calibration-units", "mm"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        e.contains("trial-xypts.csv")
            && e.contains("look like m")
            && e.contains("--calibration-units m"),
        "{e}"
    );
    assert!(!out.join("fit.json").exists());

    // A missing camera.
    let bad = dir.join("bad-xypts.csv");
    std::fs::write(&bad, "a_cam1_X,a_cam1_Y\n1,2\n").unwrap();
    let o = fit(&ph, &ct, &bad, &dlt, &dir.join("out-bad"), &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        e.contains("bad-xypts.csv") && e.contains("camera 2 missing"),
        "{e}"
    );
}

/// `--surface` takes OBJ (and ASCII STL, PLY) as it took binary STL: the same box as OBJ
/// quads and as binary STL gives the same beampattern values; the box with its top face
/// removed is refused with the hole's place, and no SOFA file is written.
#[test]
fn beampattern_surface_formats_and_open_surfaces() {
    let dir_tmp = scratch("surface");
    let dir = dir_tmp.path();
    // 4 × 3 × 2 mm box at (1, 2, 3) mm, outward quads.
    let v: Vec<[f64; 3]> = (0..8)
        .map(|c| {
            [
                1.0 + 4.0 * (c & 1) as f64,
                2.0 + 3.0 * ((c >> 1) & 1) as f64,
                3.0 + 2.0 * (c >> 2) as f64,
            ]
        })
        .collect();
    // The top, z = 5 mm (face 1 of the table), last: left out of the open box.
    let f = deform::mesh_boundary::BOX_CORNER_FACES;
    let quads = [f[0], f[2], f[3], f[4], f[5], f[1]];
    let obj = |faces: &[[usize; 4]]| {
        let mut s: String = v
            .iter()
            .map(|p| format!("v {} {} {}\n", p[0], p[1], p[2]))
            .collect();
        for q in faces {
            s.push_str(&format!(
                "f {} {} {} {}\n",
                q[0] + 1,
                q[1] + 1,
                q[2] + 1,
                q[3] + 1
            ));
        }
        s
    };
    let (closed, open) = (dir.join("box.obj"), dir.join("open.obj"));
    std::fs::write(&closed, obj(&quads)).unwrap();
    std::fs::write(&open, obj(&quads[..5])).unwrap();
    let stl = dir.join("box.stl");
    let mesh = deform::volume_io::triangles::read_mesh(&closed, 1e-3).unwrap();
    deform::volume_io::triangles::write_stl(&stl, &mesh, 1e-3).unwrap();
    // `flag` is `--surface` or `--shape`.
    let beampattern = |flag: &str, geometry: &Path, out: &Path, extra: &[&str]| {
        pinna()
            .args(["beampattern", flag])
            .arg(geometry)
            .args(extra)
            .args([
                "--source",
                "0.003,0.0035,0.0055",
                "--freqs",
                "60e3",
                "--ppw",
                "8",
            ])
            .args(["--dir-step", "30", "--quiet", "--json", "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let run = |surface: &Path, out: &Path| beampattern("--surface", surface, out, &[]);
    let values = |p: &Path| -> Vec<f64> {
        let f = hdf5::File::open(p).unwrap();
        let mut v: Vec<f64> = f.dataset("Data.Real").unwrap().read_raw().unwrap();
        v.extend(f.dataset("Data.Imag").unwrap().read_raw::<f64>().unwrap());
        v
    };
    let (a, b) = (dir.join("obj.sofa"), dir.join("stl.sofa"));
    for (s, o) in [(&closed, &a), (&stl, &b)] {
        let r = run(s, o);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert_eq!(values(&a), values(&b));

    // `--shape` recognises the same surface (unit from `--units`), a labelled volume of
    // the same box (NRRD) and that volume's hex mesh (HDF5): the surface gives the
    // `--surface` values, the volume those of its own hex mesh, bit for bit.
    let run_shape =
        |shape: &Path, out: &Path, extra: &[&str]| beampattern("--shape", shape, out, extra);
    let ok = |r: std::process::Output| {
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr))
    };
    let d = dir.join("shape-stl.sofa");
    ok(run_shape(&stl, &d, &["--units", "mm"]));
    assert_eq!(values(&d), values(&b));
    let volume = deform::volume_io::voxelize::voxelize(&mesh, 0.25e-3).unwrap();
    let nrrd = dir.join("box.nrrd");
    deform::volume_io::nrrd::write(&nrrd, &volume, false).unwrap();
    let hex = deform::mesh::HexMesh::from_volume(&volume).unwrap();
    let hex_path = dir.join("box-mesh.h5");
    deform::mesh_io::MeshView::new(&hex.nodes, &hex.elements, None)
        .and_then(|m| m.write_hdf5(&hex_path))
        .unwrap();
    let (e, g) = (dir.join("shape-nrrd.sofa"), dir.join("shape-mesh.sofa"));
    ok(run_shape(&nrrd, &e, &[]));
    ok(run_shape(&hex_path, &g, &[]));
    assert_eq!(values(&e), values(&g));
    // The voxel box (0.25 mm voxels of the 4 × 3 × 2 mm box) is the box to within its
    // voxels: the far fields agree to a few per cent, not to the last bit.
    let (ve, vb) = (values(&e), values(&b));
    let n = ve.len() / 2;
    let amp = |v: &[f64], i: usize| v[i].hypot(v[i + n]);
    let max = (0..n).map(|i| amp(&vb, i)).fold(0.0, f64::max);
    let worst = (0..n)
        .map(|i| (amp(&ve, i) - amp(&vb, i)).abs())
        .fold(0.0, f64::max)
        / max;
    assert!(worst < 0.05, "voxel box vs surface box: {worst}");
    // An HDF5 file that is neither a mesh nor a volume, and a staircase on a surface.
    let neither = dir.join("neither.h5");
    hdf5::File::create(&neither)
        .unwrap()
        .new_dataset::<f64>()
        .shape(3)
        .create("x")
        .unwrap();
    let r = run_shape(&neither, &dir.join("n.sofa"), &[]);
    let msg = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && msg.contains("neither.h5") && msg.contains("/volume"),
        "{msg}"
    );
    let r = run_shape(&stl, &dir.join("s.sofa"), &["--boundary", "staircase"]);
    let msg = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && msg.contains("only --boundary cut"),
        "{msg}"
    );

    // Two overlapping boxes: solved as their union, with a warning naming where the
    // surfaces cross.
    let overlap = dir.join("overlap.obj");
    let shifted: String = obj(&quads)
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(|l| {
            let c: Vec<f64> = l[2..].split(' ').map(|x| x.parse().unwrap()).collect();
            format!("v {} {} {}\n", c[0] + 2.0, c[1] + 1.5, c[2] - 1.0)
        })
        .collect();
    let faces: String = quads
        .iter()
        .map(|q| format!("f {} {} {} {}\n", q[0] + 9, q[1] + 9, q[2] + 9, q[3] + 9))
        .collect();
    std::fs::write(&overlap, obj(&quads) + &shifted + &faces).unwrap();
    let r = run(&overlap, &dir.join("overlap.sofa"));
    let msg = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{msg}");
    assert!(
        msg.contains("overlap.obj") && msg.contains("crosses itself") && msg.contains(") mm"),
        "{msg}"
    );

    let c = dir.join("open.sofa");
    let r = run(&open, &c);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        e.contains("open.obj") && e.contains("1 hole") && e.contains("(3.000, 3.500, 5.000) mm"),
        "{e}"
    );
    assert!(!c.exists());
}
