//! Registration tests: exact recovery of known transforms, ICP from the principal-axis
//! start, the assignment against brute force, the displacements' rigid part.

use super::*;
use nalgebra::Vector3 as V;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// ~60 landmark-like points on the front of an obliquely cut horn (metres):
/// height 0–22 mm, radius 7 → 2 mm, azimuth ±110°, the dots of issue 2's phantom.
fn horn_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let z: f64 = rng.random_range(0.0..0.022);
            let phi: f64 = rng.random_range(-1.9..1.9);
            let r = 0.007 - 0.005 * z / 0.022;
            [r * phi.cos() + 0.002 * z / 0.022, 0.8 * r * phi.sin(), z]
        })
        .collect()
}

/// A finite rigid motion plus a small non-rigid field: the motion is recovered, the
/// residual is the non-rigid field seen in the moving frame, and Q(x + residual)
/// gives back the moved points exactly.
#[test]
fn separate_rigid_motion_recovers_a_finite_rotation() {
    let x = horn_points(40, 3);
    let q = RigidTransform {
        rotation: Rotation3::new(V::new(0.1, 0.4, -0.2)).into_inner(), // 0.46 rad = 26°
        translation: V::new(1e-3, -2e-3, 0.5e-3),
        scale: 1.0,
    };
    let wobble = |p: [f64; 3]| {
        [
            2e-6 * (900.0 * p[2]).sin(),
            0.0,
            1e-6 * (700.0 * p[0]).cos(),
        ]
    };
    let moved: Vec<[f64; 3]> = x
        .iter()
        .map(|p| q.apply((V::from(*p) + V::from(wobble(*p))).into()))
        .collect();
    let mut d: Vec<f64> = x
        .iter()
        .zip(&moved)
        .flat_map(|(a, b)| <[f64; 3]>::from(V::from(*b) - V::from(*a)))
        .collect();
    let got = separate_rigid_motion(&x, &mut d).unwrap();
    let angle_error = got.rotation_angle_to(&q);
    // The wobble (≤ 2 µm on a 20 mm horn) tilts the best fit by at most ~1e-4 rad.
    assert!(angle_error < 2e-4, "{angle_error}");
    for ((p, u), m) in x.iter().zip(d.chunks_exact(3)).zip(&moved) {
        let back = got.apply((V::from(*p) + V::new(u[0], u[1], u[2])).into());
        assert!(
            (V::from(back) - V::from(*m)).norm() < 1e-15,
            "{back:?} vs {m:?}"
        );
        // the residual is the small field, not the 26° rotation (up to 10 mm)
        assert!(V::new(u[0], u[1], u[2]).norm() < 2e-5, "{u:?}");
    }
    // A pure rigid motion leaves no residual.
    let mut d: Vec<f64> = x
        .iter()
        .flat_map(|p| <[f64; 3]>::from(V::from(q.apply(*p)) - V::from(*p)))
        .collect();
    separate_rigid_motion(&x, &mut d).unwrap();
    assert!(d.iter().all(|v| v.abs() < 1e-15), "{d:?}");
    assert!(separate_rigid_motion(&x, &mut d[..5].to_vec()).is_err());
}

fn known() -> RigidTransform {
    RigidTransform {
        rotation: Rotation3::new(V::new(0.7, -1.1, 0.4)).into_inner(),
        translation: V::new(0.012, -0.03, 0.61),
        scale: 1.0,
    }
}

#[test]
fn kabsch_recovers_known_transform() {
    let src = horn_points(60, 1);
    let t0 = known();
    let tgt: Vec<[f64; 3]> = src.iter().map(|x| t0.apply(*x)).collect();
    let t = kabsch(&src, &tgt).unwrap();
    let ang = t.rotation_angle_to(&t0);
    let dt = (t.translation - t0.translation).norm();
    eprintln!("kabsch: rotation error {ang:e} rad, translation error {dt:e} m");
    assert!(ang < 1e-9 && dt < 1e-9);
    assert!((t.rotation.determinant() - 1.0).abs() < 1e-12);
    // Umeyama with scale recovers a scale too.
    let tgt2: Vec<[f64; 3]> = src
        .iter()
        .map(|x| (t0.rotation * V::from(*x) * 1.3 + t0.translation).into())
        .collect();
    let t2 = umeyama(&src, &tgt2, true).unwrap();
    let ang2 = t2.rotation_angle_to(&t0);
    assert!(
        (t2.scale - 1.3).abs() < 1e-12 && ang2 < 1e-9,
        "scale {} angle {ang2:e}",
        t2.scale
    );
}

/// Issue 15: the weighted registration. Isotropic equal weights give Kabsch; with
/// strongly anisotropic weights (σ 10× larger along one axis, as the stereo depth)
/// and noise drawn from those covariances, it is optimal (no nearby rotation or
/// translation has a lower weighted cost, checked by perturbation) and recovers the
/// known transform better than Kabsch does.
#[test]
fn weighted_registration_is_optimal_and_beats_kabsch_on_anisotropic_noise() {
    let src = horn_points(60, 4);
    let t0 = known();
    let tgt: Vec<[f64; 3]> = src.iter().map(|x| t0.apply(*x)).collect();
    let iso = vec![[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]; src.len()];
    let a = kabsch_weighted(&src, &tgt, &iso).unwrap();
    assert!(a.rotation_angle_to(&t0) < 1e-9 && (a.translation - t0.translation).norm() < 1e-9);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (lateral, depth) = (0.1e-3, 1.0e-3);
    let weights = vec![
        [
            [1.0 / (lateral * lateral), 0.0, 0.0],
            [0.0, 1.0 / (lateral * lateral), 0.0],
            [0.0, 0.0, 1.0 / (depth * depth)]
        ];
        src.len()
    ];
    let (mut err_w, mut err_k) = (0.0, 0.0);
    for trial in 0..10 {
        let noisy: Vec<[f64; 3]> = tgt
            .iter()
            .map(|p| {
                let g = |s: f64, rng: &mut ChaCha8Rng| {
                    // sum of 12 uniforms: near-normal, unit variance
                    s * ((0..12).map(|_| rng.random_range(0.0..1.0)).sum::<f64>() - 6.0)
                };
                [
                    p[0] + g(lateral, &mut rng),
                    p[1] + g(lateral, &mut rng),
                    p[2] + g(depth, &mut rng),
                ]
            })
            .collect();
        let w = kabsch_weighted(&src, &noisy, &weights).unwrap();
        let k = kabsch(&src, &noisy).unwrap();
        let rms = |t: &RigidTransform| {
            (src.iter()
                .map(|x| (V::from(t.apply(*x)) - V::from(t0.apply(*x))).norm_squared())
                .sum::<f64>()
                / src.len() as f64)
                .sqrt()
        };
        err_w += rms(&w);
        err_k += rms(&k);
        if trial == 0 {
            let cost = |t: &RigidTransform| -> f64 {
                src.iter()
                    .zip(&noisy)
                    .zip(&weights)
                    .map(|((a, b), wm)| {
                        let r = V::from(t.apply(*a)) - V::from(*b);
                        r.dot(&(Matrix3::from_row_slice(wm.as_flattened()) * r))
                    })
                    .sum()
            };
            let c0 = cost(&w);
            for k in 0..6 {
                for sgn in [-1.0, 1.0] {
                    let mut v = V::zeros();
                    let mut p = w;
                    if k < 3 {
                        v[k] = sgn * 1e-5;
                        p.rotation = Rotation3::new(v) * w.rotation;
                    } else {
                        p.translation[k - 3] += sgn * 1e-7;
                    }
                    assert!(cost(&p) >= c0, "perturbation {k} {sgn} lowers the cost");
                }
            }
        }
    }
    eprintln!(
        "mean point error: weighted {:.4e} m, Kabsch {:.4e} m",
        err_w / 10.0,
        err_k / 10.0
    );
    assert!(err_w < err_k, "weighted {err_w:e} vs Kabsch {err_k:e}");
    assert!(kabsch_weighted(&src, &tgt, &iso[1..]).is_err());
}

#[test]
fn kabsch_never_reflects() {
    // Mirror image target: the best proper rotation, not the reflection.
    let src = horn_points(30, 2);
    let tgt: Vec<[f64; 3]> = src.iter().map(|x| [-x[0], x[1], x[2]]).collect();
    let t = kabsch(&src, &tgt).unwrap();
    assert!((t.rotation.determinant() - 1.0).abs() < 1e-12);
}

#[test]
fn too_few_or_collinear_points_are_errors() {
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
    assert!(kabsch(&p, &p).is_err());
    let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 0.0]).collect();
    assert!(kabsch(&line, &line).is_err());
}

/// PCA + ICP without correspondences: target is a shuffled subset (50 of 60) with
/// 20 µm noise; random sign flips of both eigenvector frames.
#[test]
fn pca_icp_recovers_transform_under_sign_flips() {
    let src = horn_points(60, 3);
    let t0 = known();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut idx: Vec<usize> = (0..60).collect();
    for i in (1..idx.len()).rev() {
        idx.swap(i, rng.random_range(0..=i));
    }
    let noise = 20e-6;
    let tgt: Vec<[f64; 3]> = idx[..50]
        .iter()
        .map(|&i| {
            let n: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * noise);
            (V::from(t0.apply(src[i])) + V::from(n)).into()
        })
        .collect();
    let (_, _, es) = pca_frame(&src).unwrap();
    let (_, _, et) = pca_frame(&tgt).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for trial in 0..8 {
        let flip = |e: &Matrix3<f64>, code: u32| {
            let mut f = *e;
            for k in 0..3 {
                if code >> k & 1 == 1 {
                    f.column_mut(k).neg_mut();
                }
            }
            f
        };
        let (fs, ft) = (flip(&es, rng.random_range(0..8)), flip(&et, trial));
        let reg = register_from_frames(&src, &tgt, &fs, &ft, &IcpParams::default()).unwrap();
        let ang = reg.transform.rotation_angle_to(&t0).to_degrees();
        // Translation error measured at the landmarks' centroid (the origin of the
        // CT frame is arbitrary, so its lever arm is not meaningful).
        let c = centroid(&src).into();
        let dt = (V::from(reg.transform.apply(c)) - V::from(t0.apply(c))).norm();
        worst = (worst.0.max(ang), worst.1.max(dt));
    }
    eprintln!(
        "PCA+ICP worst over 8 flips: {:.4}°, {:.2e} m at the centroid",
        worst.0, worst.1
    );
    assert!(worst.0 < 0.5 && worst.1 < 1e-4);
}

#[test]
fn hungarian_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (rows, cols) in [(4, 4), (4, 6), (5, 5), (1, 3)] {
        let cost: Vec<f64> = (0..rows * cols)
            .map(|_| rng.random_range(0.0..10.0))
            .collect();
        let a = hungarian(&cost, rows, cols).unwrap();
        let total: f64 = a.iter().enumerate().map(|(r, &c)| cost[r * cols + c]).sum();
        // Brute force over injective maps rows → cols.
        fn rec(
            r: usize,
            rows: usize,
            cols: usize,
            used: &mut Vec<bool>,
            acc: f64,
            cost: &[f64],
            best: &mut f64,
        ) {
            if r == rows {
                *best = best.min(acc);
                return;
            }
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    rec(
                        r + 1,
                        rows,
                        cols,
                        used,
                        acc + cost[r * cols + c],
                        cost,
                        best,
                    );
                    used[c] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        rec(0, rows, cols, &mut vec![false; cols], 0.0, &cost, &mut best);
        assert!(
            (total - best).abs() < 1e-12,
            "{rows}x{cols}: {total} vs {best}"
        );
    }
}

#[test]
fn suggested_correspondence_recovers_permutation() {
    let src = horn_points(40, 7);
    let t0 = known();
    let perm: Vec<usize> = (0..40).map(|i| (i * 7 + 3) % 40).collect();
    let tgt: Vec<[f64; 3]> = perm.iter().map(|&i| t0.apply(src[i])).collect();
    let reg = register_without_correspondences(&src, &tgt, &IcpParams::default()).unwrap();
    let s = suggest_correspondence(&src, &tgt, &reg.transform).unwrap();
    assert!(s.is_suggestion);
    for m in &s.matches {
        assert_eq!(perm[m.target], m.source);
    }
}

#[test]
fn displacements_per_frame_in_ct_frame() {
    let ct = horn_points(20, 11);
    let t0 = known();
    let ids: Vec<String> = (0..20).map(|i| format!("obs{i}")).collect();
    let corr: std::collections::HashMap<String, usize> = ids
        .iter()
        .cloned()
        .enumerate()
        .map(|(i, s)| (s, i))
        .collect();
    // Frame 0: rigidly moved CT; frame 1: CT displaced by a known field, then moved.
    let disp = |x: [f64; 3]| [1e-4 * x[2] / 0.022, 0.0, -5e-5];
    let f0 = FrameObservation {
        frame: 0,
        points: (0..20).map(|i| (ids[i].clone(), t0.apply(ct[i]))).collect(),
    };
    let f1 = FrameObservation {
        frame: 1,
        points: (0..15)
            .map(|i| {
                (
                    ids[i].clone(),
                    t0.apply((V::from(ct[i]) + V::from(disp(ct[i]))).into()),
                )
            })
            .collect(),
    };
    let f2 = FrameObservation {
        frame: 2,
        points: vec![(ids[0].clone(), t0.apply(ct[0]))],
    };
    let out = landmark_displacements(&ct, &[f0, f1, f2.clone()], &corr, 0).unwrap();
    assert!(out.reference_rms_m < 1e-12);
    let fr = &out.frames[1];
    assert_eq!(fr.landmarks.len(), 15);
    for (j, &k) in fr.landmarks.iter().enumerate() {
        let want = disp(ct[k]);
        for a in 0..3 {
            assert!((fr.d[3 * j + a] - want[a]).abs() < 1e-12);
        }
    }
    assert!(out.frames[2]
        .skipped
        .as_ref()
        .unwrap()
        .contains("at least 3"));
    // Unknown id: an error naming it.
    let bad = FrameObservation {
        frame: 3,
        points: vec![("nope".into(), [0.0; 3])],
    };
    let e = landmark_displacements(&ct, &[bad], &corr, 3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope") && e.contains("correspondence"), "{e}");
    // Reference frame with < 3 landmarks: an error.
    assert!(landmark_displacements(&ct, &[f2], &corr, 2).is_err());
}
