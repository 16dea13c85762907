//! Stereo tests against OpenCV 5.1 (`validation/reference/stereo_opencv.json`), finite
//! differences and Monte Carlo sampling.

use super::*;
use nalgebra::Vector3;
use serde_json::Value;
use std::path::Path;

/// `validation/reference/stereo_opencv.json` (written by
/// `validation/reference/stereo_opencv.py` with OpenCV), embedded at compile time: a
/// missing file fails the build, and a binary built elsewhere still has its values.
const REFERENCE: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../validation/reference/stereo_opencv.json"
));
const REFERENCE_PATH: &str = "validation/reference/stereo_opencv.json";

fn m3(v: &Value) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| v[i][j].as_f64().unwrap()))
}
fn vecn<const N: usize>(v: &Value) -> [f64; N] {
    std::array::from_fn(|i| v[i].as_f64().unwrap())
}

fn reference() -> (Calibration, Value) {
    let v: Value = serde_json::from_str(REFERENCE).unwrap();
    let cal = Calibration {
        image_size: [
            v["image_size"][0].as_u64().unwrap() as u32,
            v["image_size"][1].as_u64().unwrap() as u32,
        ],
        left: Camera {
            k: m3(&v["K_left"]),
            dist: vecn(&v["dist_left"]),
        },
        right: Camera {
            k: m3(&v["K_right"]),
            dist: vecn(&v["dist_right"]),
        },
        r: m3(&v["R"]),
        t: vecn(&v["T"]),
    };
    cal.check(Path::new(REFERENCE_PATH)).unwrap();
    (cal, v)
}

#[test]
fn rectification_matches_opencv() {
    let (cal, v) = reference();
    let rect = stereo_rectify(&cal).unwrap();
    let (r1, r2) = (m3(&v["rectify"]["R1"]), m3(&v["rectify"]["R2"]));
    let mut e = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            e = e.max((rect.r1[(i, j)] - r1[i][j]).abs());
            e = e.max((rect.r2[(i, j)] - r2[i][j]).abs());
        }
    }
    eprintln!("R1/R2 max deviation from OpenCV: {e:e}");
    assert!(e < 1e-9, "R1/R2 max deviation {e:e}");
    // P1, P2: OpenCV computes them partly in single precision, so compare in pixels.
    let p1 = &v["rectify"]["P1"];
    let p2 = &v["rectify"]["P2"];
    let f_ref = p1[0][0].as_f64().unwrap();
    let rel_f = (rect.p1[0][0] - f_ref).abs() / f_ref;
    let dcx = (rect.p1[0][2] - p1[0][2].as_f64().unwrap()).abs();
    let dcy = (rect.p1[1][2] - p1[1][2].as_f64().unwrap()).abs();
    let dtx = (rect.p2[0][3] - p2[0][3].as_f64().unwrap()).abs();
    eprintln!("P: rel f {rel_f:e}, cx {dcx:e} px, cy {dcy:e} px, P2[0][3] {dtx:e} px");
    assert!(
        rel_f < 1e-8 && dcx < 1e-4 && dcy < 1e-4 && dtx < 1e-4,
        "P: rel f {rel_f:e}, cx {dcx:e}, cy {dcy:e}, P2[0][3] {dtx:e}"
    );
    let q32 = v["rectify"]["Q"][3][2].as_f64().unwrap();
    assert!((rect.q[3][2] - q32).abs() < 1e-9 * q32.abs());
}

#[test]
fn triangulation_matches_opencv_points() {
    let (cal, v) = reference();
    let rig = StereoRig::new(cal).unwrap();
    let pc = PixelCovariance::default();
    let n = v["pixels_left"].as_array().unwrap().len();
    assert_eq!(n, 25);
    let mut worst = 0.0f64;
    for i in 0..n {
        let l = vecn::<2>(&v["pixels_left"][i]);
        let r = vecn::<2>(&v["pixels_right"][i]);
        let p = rig.triangulate(l, r, &pc).unwrap();
        let q = vecn::<3>(&v["points_opencv"][i]);
        for d in 0..3 {
            worst = worst.max((p.xyz[d] - q[d]).abs());
        }
    }
    eprintln!("points: max deviation from OpenCV {worst:e} m");
    assert!(worst < 1e-6, "max deviation from OpenCV {worst:e} m");
}

#[test]
fn projection_round_trip_through_distortion() {
    let (cal, _) = reference();
    let rig = StereoRig::new(cal.clone()).unwrap();
    for p in [[0.01, -0.02, 0.55], [-0.03, 0.025, 0.7], [0.0, 0.0, 0.6]] {
        let (l, r) = cal.project_pair(p).unwrap();
        let q = rig.triangulate_point(l, r).unwrap();
        let e = (Vector3::from(p) - Vector3::from(q)).norm();
        assert!(e < 1e-12, "{e:e}");
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let (cal, v) = reference();
    let rig = StereoRig::new(cal).unwrap();
    let l = vecn::<2>(&v["pixels_left"][3]);
    let r = vecn::<2>(&v["pixels_right"][3]);
    let tp = rig.triangulate(l, r, &PixelCovariance::default()).unwrap();
    let h = 1e-3;
    for a in 0..4 {
        let mut lp = l;
        let mut rp = r;
        let mut lm = l;
        let mut rm = r;
        if a < 2 {
            lp[a] += h;
            lm[a] -= h;
        } else {
            rp[a - 2] += h;
            rm[a - 2] -= h;
        }
        let pp = rig.triangulate_point(lp, rp).unwrap();
        let pm = rig.triangulate_point(lm, rm).unwrap();
        for i in 0..3 {
            let fd = (pp[i] - pm[i]) / (2.0 * h);
            let an = tp.jacobian[i][a];
            assert!(
                (fd - an).abs() <= 1e-6 * an.abs().max(1e-7),
                "J[{i}][{a}]: {an:e} vs {fd:e}"
            );
        }
    }
}

/// Eq. 3.47 against 1e5 Monte Carlo draws through the full nonlinear map (3 % per axis),
/// and the Z (viewing axis) spread ≫ X, Y (thesis Fig. 4.9).
#[test]
fn covariance_matches_monte_carlo_and_z_dominates() {
    let (cal, v) = reference();
    let rig = StereoRig::new(cal).unwrap();
    let pc = PixelCovariance::default();
    for (k, i) in [0usize, 12, 24].into_iter().enumerate() {
        let l = vecn::<2>(&v["pixels_left"][i]);
        let r = vecn::<2>(&v["pixels_right"][i]);
        let tp = rig.triangulate(l, r, &pc).unwrap();
        let (_, mc) = monte_carlo_covariance(
            |a, b| rig.triangulate_point(a, b),
            l,
            r,
            &pc,
            100_000,
            7 + k as u64,
        )
        .unwrap();
        for d in 0..3 {
            let rel = (tp.cov[d][d].sqrt() - mc[d][d].sqrt()).abs() / mc[d][d].sqrt();
            eprintln!(
                "point {i} axis {d}: std J {:.4e} m, MC {:.4e} m, rel {rel:.4}",
                tp.cov[d][d].sqrt(),
                mc[d][d].sqrt()
            );
            assert!(
                rel < 0.03,
                "point {i} axis {d}: std {:e} vs MC {:e} ({rel:.4})",
                tp.cov[d][d].sqrt(),
                mc[d][d].sqrt()
            );
        }
        let (sx, sy, sz) = (
            tp.cov[0][0].sqrt(),
            tp.cov[1][1].sqrt(),
            tp.cov[2][2].sqrt(),
        );
        assert!(
            sz > 4.0 * sx && sz > 4.0 * sy,
            "std x {sx:e} y {sy:e} z {sz:e}"
        );
    }
}

#[test]
fn frontal_parallel_eq_3_46_and_monte_carlo() {
    // f = 6000 px, d = 0.1 m, point at Z = 0.6 m: disparity 1000 px.
    let fp = FrontalParallel {
        f: 6000.0,
        c: [640.0, 512.0],
        baseline_m: 0.1,
    };
    let truth = [0.01, -0.02, 0.6];
    let l = [
        640.0 + 6000.0 * truth[0] / 0.6,
        512.0 + 6000.0 * truth[1] / 0.6,
    ];
    let r = [640.0 + 6000.0 * (truth[0] - 0.1) / 0.6, l[1]];
    let pc = PixelCovariance::default();
    let tp = fp.triangulate(l, r, &pc).unwrap();
    assert!((Vector3::from(tp.xyz) - Vector3::from(truth)).norm() < 1e-14);
    // Analytic std of Z: Z²/(f d) · sqrt(2) px.
    let sz = 0.6f64 * 0.6 / (6000.0 * 0.1) * 2f64.sqrt();
    assert!((tp.cov[2][2].sqrt() - sz).abs() < 1e-12 * sz);
    let (_, mc) = monte_carlo_covariance(
        |a, b| fp.triangulate(a, b, &pc).map(|t| t.xyz),
        l,
        r,
        &pc,
        100_000,
        11,
    )
    .unwrap();
    for d in 0..3 {
        let rel = (tp.cov[d][d].sqrt() - mc[d][d].sqrt()).abs() / mc[d][d].sqrt();
        assert!(rel < 0.03, "axis {d}: {rel}");
    }
}

#[test]
fn bad_pixels_are_errors() {
    let (cal, _) = reference();
    let rig = StereoRig::new(cal).unwrap();
    let pc = PixelCovariance::default();
    assert!(rig.triangulate([f64::NAN, 1.0], [0.0, 0.0], &pc).is_err());
    // Swapped images: negative disparity.
    let (l, r) = rig.calibration.project_pair([0.0, 0.0, 0.6]).unwrap();
    assert!(rig.triangulate(r, l, &pc).is_err());
    let text = "id,xl,yl,xr,yr\n1,1,2,3,4\n2,1,nan,3,4\n";
    let e = parse_pixel_pairs(text, Path::new("p.csv"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("p.csv") && e.contains("yl") && e.contains("line 3"),
        "{e}"
    );
    let e = parse_pixel_pairs("id,xl,yl,xr\n", Path::new("p.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("yr"), "{e}");
}

#[test]
fn missing_calibration_field_is_named() {
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-stereo-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("stereo");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("cal.json");
    let (cal, _) = reference();
    let mut v: Value = serde_json::from_str(&cal.to_json()).unwrap();
    v["right"].as_object_mut().unwrap().remove("dist");
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Calibration::read(&p).unwrap_err().to_string();
    assert!(e.contains("cal.json") && e.contains("dist"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn observations_file_allows_an_id_once_per_frame() {
    let text = "frame,id,xl,yl,xr,yr\n0,a,1,2,3,4\n1,a,1,2,3,4\n1,b,5,6,7,8\n";
    let rows = parse_frame_pixel_pairs(text, Path::new("obs.csv")).unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!((rows[2].frame, rows[2].pair.id.as_str()), (1, "b"));
    assert_eq!(rows[2].pair.right, [7.0, 8.0]);
    let e = parse_frame_pixel_pairs(
        "frame,id,xl,yl,xr,yr\n1,a,1,2,3,4\n1,a,1,2,3,4\n",
        Path::new("obs.csv"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("appears twice in frame 1") && e.contains("line 3"),
        "{e}"
    );
    let e = parse_frame_pixel_pairs("id,xl,yl,xr,yr\n", Path::new("obs.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame"), "{e}");
    let e = parse_frame_pixel_pairs("frame,id,xl,yl,xr,yr\n-1,a,1,2,3,4\n", Path::new("obs.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame number"), "{e}");
}
