//! DLT triangulation (`deform::stereo::dlt`) and the track readers
//! (`deform::stereo::tracks`).
//!
//! * The DLT point equals an independent least-squares solve of the same equations
//!   (modified Gram–Schmidt QR written here, not the normal equations of the library);
//!   its Jacobian equals central finite differences, its covariance a Monte Carlo
//!   estimate.
//! * A rig described both ways — the OpenCV model and DLT coefficients converted from
//!   it here (`P = K [R | t]`, scaled to `P₃₄ = 1`) — gives the same 3-D points.
//! * DLTdv `xypts.csv` and DeepLabCut CSVs (one- and multi-animal headers) read into the
//!   same rows, with dropped points counted; bad files (a missing camera, a single DLC
//!   file, a wrong coefficient count) named.

// Index loops mirror the formulas.
#![allow(clippy::needless_range_loop)]

use deform::stereo::dlt::{parse_coefficients, DltRig};
use deform::stereo::tracks::{read_observations, TrackFormat};
use deform::stereo::{
    monte_carlo_covariance, read_observations_pair, Calibration, Camera, CameraPair,
    PixelCovariance, Rig, StereoRig,
};
use std::path::Path;

/// A fresh folder under the system temporary folder, removed when the returned guard
/// is dropped (also when the test fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pinna-dlt-{name}-"))
        .tempdir()
        .unwrap()
}

/// A converging stereo pair 0.3 m from the origin, no lens distortion (the DLT has none).
fn opencv_rig() -> Calibration {
    let a: f64 = 0.12; // half the convergence angle, rad
                       // Right camera rotated by 2a about y and shifted: x_right = R x_left + T.
    let r = [
        [(2.0 * a).cos(), 0.0, -(2.0 * a).sin()],
        [0.0, 1.0, 0.0],
        [(2.0 * a).sin(), 0.0, (2.0 * a).cos()],
    ];
    Calibration {
        image_size: [1280, 1024],
        left: Camera {
            k: [[6000.0, 0.0, 643.7], [0.0, 6006.0, 506.7], [0.0, 0.0, 1.0]],
            dist: [0.0; 5],
        },
        right: Camera {
            k: [[5994.0, 0.0, 644.7], [0.0, 6000.0, 514.8], [0.0, 0.0, 1.0]],
            dist: [0.0; 5],
        },
        r,
        t: [-0.072, 0.001, 0.009],
    }
}

/// World frame of the DLT = left camera frame shifted by `C` (the ear 0.3 m ahead):
/// `x_left = x_world + C`. `P_l = K_l [I | C]`, `P_r = K_r [R | R C + T]`.
const C: [f64; 3] = [0.002, -0.001, 0.3];

fn dlt_of(cal: &Calibration) -> DltRig {
    DltRig::from_pinhole(cal, C).unwrap()
}

/// Least squares by modified Gram–Schmidt QR of the 4 × 3 DLT system.
fn mgs_solve(rig: &DltRig, l: [f64; 2], r: [f64; 2]) -> [f64; 3] {
    let px = [l[0], l[1], r[0], r[1]];
    let mut a = [[0.0; 4]; 3]; // columns
    let mut b = [0.0; 4];
    for row in 0..4 {
        let c = &rig.cameras[row / 2].l;
        let o = 4 * (row % 2);
        for k in 0..3 {
            a[k][row] = c[o + k] - px[row] * c[8 + k];
        }
        b[row] = px[row] - c[o + 3];
    }
    let mut rr = [[0.0; 3]; 3];
    for k in 0..3 {
        for j in 0..k {
            let d: f64 = (0..4).map(|i| a[j][i] * a[k][i]).sum();
            rr[j][k] = d;
            for i in 0..4 {
                a[k][i] -= d * a[j][i];
            }
        }
        let n = (0..4).map(|i| a[k][i] * a[k][i]).sum::<f64>().sqrt();
        rr[k][k] = n;
        for i in 0..4 {
            a[k][i] /= n;
        }
    }
    let qtb: [f64; 3] = std::array::from_fn(|k| (0..4).map(|i| a[k][i] * b[i]).sum());
    let mut x = [0.0; 3];
    for k in (0..3).rev() {
        x[k] = (qtb[k] - (k + 1..3).map(|j| rr[k][j] * x[j]).sum::<f64>()) / rr[k][k];
    }
    x
}

fn points() -> Vec<[f64; 3]> {
    // World frame (DLT), metres: an ear-sized cloud around the origin.
    (0..12)
        .map(|i| {
            let t = i as f64;
            [
                0.008 * (0.7 * t).sin(),
                0.006 * (1.3 * t).cos(),
                0.01 * (0.4 * t).sin(),
            ]
        })
        .collect()
}

#[test]
fn dlt_point_is_the_least_squares_solution_and_its_covariance_the_jacobians() {
    let rig = dlt_of(&opencv_rig());
    let pc = PixelCovariance::isotropic(0.7);
    for (n, x) in points().iter().enumerate() {
        // Pixels with a deterministic disagreement (the rays do not meet).
        let e = |k: usize| 0.8 * ((n * 4 + k) as f64 * 2.1).sin();
        let l = rig.cameras[0].project(*x).unwrap();
        let r = rig.cameras[1].project(*x).unwrap();
        let (l, r) = ([l[0] + e(0), l[1] + e(1)], [r[0] + e(2), r[1] + e(3)]);
        let p = rig.triangulate(l, r, &pc).unwrap();
        let q = mgs_solve(&rig, l, r);
        for a in 0..3 {
            assert!((p.xyz[a] - q[a]).abs() < 1e-12, "{:?} vs QR {q:?}", p.xyz);
        }
        // Jacobian against central differences (0.01 px).
        let h = 1e-2;
        for c in 0..4 {
            let mut px = [l[0], l[1], r[0], r[1]];
            px[c] += h;
            let up = rig
                .triangulate_point([px[0], px[1]], [px[2], px[3]])
                .unwrap();
            px[c] -= 2.0 * h;
            let dn = rig
                .triangulate_point([px[0], px[1]], [px[2], px[3]])
                .unwrap();
            for a in 0..3 {
                let fd = (up[a] - dn[a]) / (2.0 * h);
                let scale = p.jacobian[a].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(
                    (fd - p.jacobian[a][c]).abs() < 1e-6 * scale,
                    "∂X{a}/∂p{c}: {} vs FD {fd}",
                    p.jacobian[a][c]
                );
            }
        }
    }
    // Covariance against Monte Carlo (20 000 draws: ≈ 1 % sampling error on σ²).
    let x = points()[3];
    let (l, r) = (
        rig.cameras[0].project(x).unwrap(),
        rig.cameras[1].project(x).unwrap(),
    );
    let p = rig.triangulate(l, r, &pc).unwrap();
    let (_, mc) =
        monte_carlo_covariance(|a, b| rig.triangulate_point(a, b), l, r, &pc, 20_000, 3).unwrap();
    for a in 0..3 {
        let rel = (mc[a][a] - p.cov[a][a]).abs() / p.cov[a][a];
        assert!(rel < 0.05, "σ²[{a}]: {} vs MC {}", p.cov[a][a], mc[a][a]);
    }
}

#[test]
fn a_rig_described_both_ways_gives_the_same_points() {
    let cal = opencv_rig();
    let dlt = dlt_of(&cal);
    // the DLT has no lens distortion: a distorted rig has no DLT description
    let mut distorted = cal.clone();
    distorted.right.dist[0] = -0.1;
    assert!(DltRig::from_pinhole(&distorted, C).is_none());
    let cv = StereoRig::new(cal.clone()).unwrap();
    let pc = PixelCovariance::isotropic(0.5);
    for x in points() {
        let xl = [x[0] + C[0], x[1] + C[1], x[2] + C[2]];
        let (l, r) = cal.project_pair(xl).unwrap();
        // The two descriptions project alike …
        let (dl, dr) = (
            dlt.cameras[0].project(x).unwrap(),
            dlt.cameras[1].project(x).unwrap(),
        );
        for k in 0..2 {
            assert!((dl[k] - l[k]).abs() < 1e-8 && (dr[k] - r[k]).abs() < 1e-8);
        }
        // … and triangulate to one point (left camera frame = DLT frame + C).
        let a = cv.triangulate(l, r, &pc).unwrap();
        let b = dlt.triangulate(l, r, &pc).unwrap();
        for k in 0..3 {
            assert!(
                (a.xyz[k] - (b.xyz[k] + C[k])).abs() < 1e-10,
                "OpenCV {:?} vs DLT {:?} + C",
                a.xyz,
                b.xyz
            );
        }
        // Their first-order covariances agree in the depth direction, which dominates
        // (the estimators weigh the rows' disagreement differently, so not exactly).
        let rel = (a.cov[2][2] - b.cov[2][2]).abs() / a.cov[2][2];
        assert!(
            rel < 0.05,
            "σ_z²: OpenCV {} vs DLT {}",
            a.cov[2][2],
            b.cov[2][2]
        );
    }
}

fn write(p: &Path, text: &str) {
    std::fs::write(p, text).unwrap();
}

#[test]
fn dltdv_and_deeplabcut_tracks_read_with_drops_counted() {
    let d_tmp = scratch("tracks");
    let d = d_tmp.path();
    let cal = opencv_rig();
    let dlt = dlt_of(&cal);
    // DLT coefficients as easyWand writes them: 11 rows, one column per camera.
    let coef: String = (0..11)
        .map(|k| {
            format!(
                "{:.17e},{:.17e}\n",
                dlt.cameras[0].l[k], dlt.cameras[1].l[k]
            )
        })
        .collect();
    let coef_path = d.join("rig_dltCoefs.csv");
    write(&coef_path, &coef);
    let Rig::Dlt(read) = Rig::read(&coef_path).unwrap() else {
        panic!("a .csv calibration is a DLT rig")
    };
    for c in 0..2 {
        for k in 0..11 {
            assert!(
                (read.cameras[c].l[k] - dlt.cameras[c].l[k]).abs()
                    <= 1e-15 * dlt.cameras[c].l[k].abs()
            );
        }
    }
    let pts = points();
    let px = |i: usize| {
        (
            dlt.cameras[0].project(pts[i]).unwrap(),
            dlt.cameras[1].project(pts[i]).unwrap(),
        )
    };

    // DLTdv: 3 frames × points tip, base; base missing in camera 2 of frame 1,
    // tip not digitised at all in frame 2.
    let mut xy = String::from("tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y,base_cam1_X,base_cam1_Y,base_cam2_X,base_cam2_Y\n");
    for f in 0..3 {
        let (tl, tr) = px(f);
        let (bl, br) = px(f + 5);
        let tip = if f == 2 {
            "NaN,NaN,NaN,NaN".to_string()
        } else {
            format!("{},{},{},{}", tl[0], tl[1], tr[0], tr[1])
        };
        let base = if f == 1 {
            format!("{},{},NaN,NaN", bl[0], bl[1])
        } else {
            format!("{},{},{},{}", bl[0], bl[1], br[0], br[1])
        };
        xy.push_str(&format!("{tip},{base}\n"));
    }
    let xy_path = d.join("trial01xypts.csv");
    write(&xy_path, &xy);
    let t = read_observations(&xy_path).unwrap();
    assert_eq!(t.format, TrackFormat::Dltdv);
    let got: Vec<(usize, &str)> = t
        .rows
        .iter()
        .map(|r| (r.frame, r.pair.id.as_str()))
        .collect();
    assert_eq!(got, vec![(0, "tip"), (0, "base"), (1, "tip"), (2, "base")]);
    assert_eq!(t.dropped_total(), 1);
    assert_eq!(t.dropped[0].name, "base");
    // The rows triangulate back to the points.
    let p = read
        .triangulate(
            t.rows[1].pair.left,
            t.rows[1].pair.right,
            &PixelCovariance::default(),
        )
        .unwrap();
    for k in 0..3 {
        assert!((p.xyz[k] - pts[5][k]).abs() < 1e-9);
    }

    // A missing camera: only camera-1 columns for base.
    write(
        &d.join("bad_xypts.csv"),
        "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y,base_cam1_X,base_cam1_Y\n1,2,3,4,5,6\n",
    );
    let e = read_observations(&d.join("bad_xypts.csv"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad_xypts.csv") && e.contains("base_cam2_X") && e.contains("camera 2 missing"),
        "{e}"
    );

    // DeepLabCut: one CSV per camera, likelihoods; folder with tracks.json.
    let dlc = d.join("dlc");
    std::fs::create_dir_all(&dlc).unwrap();
    let header = "scorer,DLC_resnet50_earOct1shuffle1_100000,DLC_resnet50_earOct1shuffle1_100000,DLC_resnet50_earOct1shuffle1_100000,DLC_resnet50_earOct1shuffle1_100000,DLC_resnet50_earOct1shuffle1_100000,DLC_resnet50_earOct1shuffle1_100000\nbodyparts,tip,tip,tip,base,base,base\ncoords,x,y,likelihood,x,y,likelihood\n";
    for (cam, name) in [
        (0usize, "cam1DLC_resnet50.csv"),
        (1, "cam2DLC_resnet50.csv"),
    ] {
        let mut s = header.to_string();
        for f in 0..4 {
            let (a, b) = (px(f), px(f + 5));
            let (ta, ba) = if cam == 0 { (a.0, b.0) } else { (a.1, b.1) };
            // Frame 1: tip unsure in camera 2 (0.3); frame 3: base 0.7 in camera 1.
            let lt = if cam == 1 && f == 1 { 0.3 } else { 0.99 };
            let lb = if cam == 0 && f == 3 { 0.7 } else { 0.95 };
            s.push_str(&format!(
                "{f},{},{},{lt},{},{},{lb}\n",
                ta[0], ta[1], ba[0], ba[1]
            ));
        }
        write(&dlc.join(name), &s);
    }
    let t = read_observations(&dlc).unwrap();
    assert_eq!(t.format, TrackFormat::DeepLabCut);
    assert_eq!(
        t.rows.len(),
        7,
        "8 points, tip of frame 1 dropped (0.3 < 0.6)"
    );
    assert_eq!(t.dropped_total(), 1);
    assert!(t.dropped[0].reason.contains("likelihood < 0.6 in camera 2"));
    let r = t
        .rows
        .iter()
        .find(|r| r.frame == 2 && r.pair.id == "base")
        .unwrap();
    let p = read
        .triangulate(r.pair.left, r.pair.right, &PixelCovariance::default())
        .unwrap();
    for k in 0..3 {
        assert!((p.xyz[k] - pts[7][k]).abs() < 1e-9);
    }
    write(&dlc.join("tracks.json"), r#"{"likelihood_min": 0.9}"#);
    let t = read_observations(&dlc).unwrap();
    assert_eq!((t.rows.len(), t.dropped_total()), (6, 2));
    write(&dlc.join("tracks.json"), r#"{"likelihood_min": 90}"#);
    let e = read_observations(&dlc).unwrap_err().to_string();
    assert!(
        e.contains("likelihood_min") && e.contains("not a percentage"),
        "{e}"
    );
    std::fs::remove_file(dlc.join("tracks.json")).unwrap();

    // Multi-animal header: names individual/bodypart.
    let ma = d.join("ma");
    std::fs::create_dir_all(&ma).unwrap();
    for name in ["a.csv", "b.csv"] {
        write(
            &ma.join(name),
            "scorer,s,s,s\nindividuals,bat1,bat1,bat1\nbodyparts,tip,tip,tip\ncoords,x,y,likelihood\n0,1,2,0.9\n",
        );
    }
    let t = read_observations(&ma).unwrap();
    assert_eq!(t.rows[0].pair.id, "bat1/tip");

    // Bad: a single DLC file; a folder with three; a coefficient file with 10 rows.
    let e = read_observations(&dlc.join("cam1DLC_resnet50.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("one camera") && e.contains("folder"), "{e}");
    // A third CSV is a third camera: it must be a DeepLabCut file too.
    write(&dlc.join("extra.csv"), "x");
    let e = read_observations(&dlc).unwrap_err().to_string();
    assert!(e.contains("extra.csv"), "{e}");
    // DeepLabCut's HDF5 output alone: refused with the way to its CSVs.
    let h5 = d.join("dlc_h5");
    std::fs::create_dir_all(&h5).unwrap();
    for name in ["cam1DLC_resnet50.h5", "cam2DLC_resnet50.h5"] {
        write(&h5.join(name), "not read");
    }
    let e = read_observations(&h5).unwrap_err().to_string();
    assert!(
        e.contains("0 CSV files") && e.contains("2 .h5 file(s)") && e.contains("save_as_csv=True"),
        "{e}"
    );
    let ten: String = coef.lines().take(10).map(|l| format!("{l}\n")).collect();
    let e = parse_coefficients(&ten, Path::new("c.csv"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("10 non-empty rows") && e.contains("expected 11"),
        "{e}"
    );
}

/// A rig of three cameras: `CameraPair` picks the DLT columns and the tracks' cameras.
/// Camera 2 of the files is a decoy (another pinhole camera whose pixels are not the
/// points'); cameras 1 and 3 are the stereo pair, so the points come back only with
/// cameras 1 and 3, from the DLT file, a DLTdv xypts.csv and a DeepLabCut folder alike.
#[test]
fn a_third_camera_is_chosen_by_its_number() {
    let d_tmp = scratch("three");
    let d = d_tmp.path();
    let pair = opencv_rig();
    let dlt = dlt_of(&pair);
    let mut decoy_cal = opencv_rig();
    decoy_cal.t = [0.05, 0.02, 0.0];
    let decoy = dlt_of(&decoy_cal).cameras[1];
    let cams = [dlt.cameras[0], decoy, dlt.cameras[1]];
    let coef: String = (0..11)
        .map(|k| {
            format!(
                "{:.17e},{:.17e},{:.17e}\n",
                cams[0].l[k], cams[1].l[k], cams[2].l[k]
            )
        })
        .collect();
    let coef_path = d.join("three_dltCoefs.csv");
    write(&coef_path, &coef);
    let one_three = CameraPair::new(1, 3).unwrap();
    let rig = Rig::read_pair(&coef_path, one_three).unwrap();
    let pts = points();
    // Pixels of the three cameras; camera 2's are shifted, so they fit no point.
    let px = |i: usize, c: usize| {
        let p = cams[c].project(pts[i]).unwrap();
        if c == 1 {
            [p[0] + 40.0, p[1] - 25.0]
        } else {
            p
        }
    };
    let mut xy =
        String::from("tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y,tip_cam3_X,tip_cam3_Y\n");
    for f in 0..3 {
        let row: Vec<String> = (0..3)
            .flat_map(|c| px(f, c).map(|v| v.to_string()))
            .collect();
        xy.push_str(&(row.join(",") + "\n"));
    }
    let xy_path = d.join("trial01xypts.csv");
    write(&xy_path, &xy);
    let dlc = d.join("dlc3");
    std::fs::create_dir_all(&dlc).unwrap();
    for c in 0..3 {
        let mut s = String::from("scorer,s,s,s\nbodyparts,tip,tip,tip\ncoords,x,y,likelihood\n");
        for f in 0..3 {
            let p = px(f, c);
            s.push_str(&format!("{f},{},{},0.99\n", p[0], p[1]));
        }
        write(&dlc.join(format!("cam{}DLC.csv", c + 1)), &s);
    }
    let pc = PixelCovariance::default();
    for tracks_path in [&xy_path, &dlc] {
        let t = read_observations_pair(tracks_path, one_three).unwrap();
        assert_eq!(t.rows.len(), 3, "{}", tracks_path.display());
        assert!(
            t.dropped.iter().any(|d| d.name.contains("camera")
                && d.name.contains('2')
                && d.reason.contains("cameras 1 and 3")),
            "{:?}",
            t.dropped
        );
        for r in &t.rows {
            let p = rig.triangulate(r.pair.left, r.pair.right, &pc).unwrap();
            let want = mgs_solve(
                &DltRig {
                    cameras: [cams[0], cams[2]],
                },
                r.pair.left,
                r.pair.right,
            );
            for k in 0..3 {
                assert!(
                    (p.xyz[k] - pts[r.frame][k]).abs() < 1e-9,
                    "{:?} vs {:?}",
                    p.xyz,
                    pts[r.frame]
                );
                assert!((p.xyz[k] - want[k]).abs() < 1e-12);
            }
        }
        // The default pair (1, 2) reads the decoy as the right camera: other points.
        let t12 = read_observations_pair(tracks_path, CameraPair::default()).unwrap();
        let rig12 = Rig::read(&coef_path).unwrap();
        let p = rig12
            .triangulate(t12.rows[0].pair.left, t12.rows[0].pair.right, &pc)
            .unwrap();
        assert!(
            (0..3)
                .map(|k| (p.xyz[k] - pts[0][k]).abs())
                .fold(0.0, f64::max)
                > 1e-4
        );
    }
    // Refusals naming what is missing: a fourth camera the files lack; a pair of one
    // camera; a pair other than 1, 2 for an OpenCV calibration.
    let four = CameraPair::new(1, 4).unwrap();
    let e = Rig::read_pair(&coef_path, four).unwrap_err().to_string();
    assert!(e.contains("camera 4") && e.contains("3 column(s)"), "{e}");
    let e = read_observations_pair(&xy_path, four)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cameras 1 and 4") && e.contains("3 camera(s)"),
        "{e}"
    );
    let e = read_observations_pair(&dlc, four).unwrap_err().to_string();
    assert!(e.contains("3 CSV files") && e.contains("at least 4"), "{e}");
    assert!(CameraPair::new(2, 2).unwrap_err().contains("two different"));
    assert!("1;3".parse::<CameraPair>().is_err());
    assert_eq!("1, 3".parse::<CameraPair>().unwrap(), one_three);
    let json = d.join("cal.json");
    write(&json, &serde_json::to_string(&pair).unwrap());
    let e = Rig::read_pair(&json, one_three).unwrap_err().to_string();
    assert!(
        e.contains("cal.json") && e.contains("one stereo pair"),
        "{e}"
    );
}
