//! The moving-frame fit (J4) on a cycle that is a finite rotation: what the linearised
//! fit cannot follow without straining the landmarks.

use super::super::*;
use crate::registration::RigidTransform;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// The landmark stiffness of a complete spring network on `points` (energy
/// ½ Σ_{i<j} (e_ij·(u_i − u_j))², e_ij the unit vector from i to j): symmetric PSD
/// with exactly the 6 linearised rigid motions as null space (non-coplanar points).
fn spring_stiffness(points: &[[f64; 3]]) -> Vec<f64> {
    let l = points.len();
    let m = 3 * l;
    let mut g = vec![0.0; m * m];
    for i in 0..l {
        for j in i + 1..l {
            let d = <[f64; 3]>::from(Vector3::from(points[j]) - Vector3::from(points[i]));
            let n = Vector3::from(d).norm();
            let e = [d[0] / n, d[1] / n, d[2] / n];
            for a in 0..3 {
                for b in 0..3 {
                    let k = e[a] * e[b];
                    g[(3 * i + a) * m + 3 * i + b] += k;
                    g[(3 * j + a) * m + 3 * j + b] += k;
                    g[(3 * i + a) * m + 3 * j + b] -= k;
                    g[(3 * j + a) * m + 3 * i + b] -= k;
                }
            }
        }
    }
    g
}

/// A cycle that is a pure finite rotation (up to 30°) of 10 landmarks, every one seen,
/// with small isotropic noise. The linearised fit must strain the landmarks to follow
/// a finite rotation (its error grows as rψ²/2); the moving-frame fit (J4) recovers
/// each instant's rotation, fits the landmarks to the noise level, and its evidence
/// is the larger.
#[test]
fn moving_frames_follow_a_finite_rotation_that_the_linearised_fit_strains_for() {
    let mut state = 17u64;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let points: Vec<[f64; 3]> = (0..10).map(|_| [rnd(), rnd(), rnd()]).collect();
    let g = spring_stiffness(&points);
    let sigma = 1e-3;
    let t_n = 5;
    let truth: Vec<RigidTransform> = (0..t_n)
        .map(|t| {
            let psi = 30f64.to_radians() * (std::f64::consts::PI * t as f64 / 4.0).sin().powi(2);
            RigidTransform {
                rotation: Rotation3::new(Vector3::new(0.0, psi, 0.0)).into_inner(),
                translation: Vector3::new(0.1 * psi, 0.0, 0.0),
                scale: 1.0,
            }
        })
        .collect();
    let frames: Vec<JointFrame> = truth
        .iter()
        .map(|q| {
            let d = points
                .iter()
                .flat_map(|x| {
                    let p = q.apply(*x);
                    [0, 1, 2].map(|a| p[a] - x[a] + sigma * 3f64.sqrt() * 2.0 * rnd())
                })
                .collect();
            JointFrame {
                seen: (0..points.len()).collect(),
                d,
                covariances: vec![
                    [
                        [sigma * sigma, 0.0, 0.0],
                        [0.0, sigma * sigma, 0.0],
                        [0.0, 0.0, sigma * sigma]
                    ];
                    points.len()
                ],
            }
        })
        .collect();
    let rms_to_truth = |shape: &dyn Fn(usize, usize) -> [f64; 3]| -> f64 {
        let mut s = 0.0;
        for (t, q) in truth.iter().enumerate() {
            for (r, x) in points.iter().enumerate() {
                s += (Vector3::from(shape(t, r)) - Vector3::from(q.apply(*x)))
                    .norm()
                    .powi(2);
            }
        }
        (s / (t_n * points.len()) as f64).sqrt()
    };
    let lin = fit_cycle(&g, 1.0, &frames, &JointParams::default()).unwrap();
    let lin_err = rms_to_truth(&|t, r| {
        let y = &lin.y[t];
        <[f64; 3]>::from(
            Vector3::from(points[r]) + Vector3::from([y[3 * r], y[3 * r + 1], y[3 * r + 2]]),
        )
    });
    let mov = fit_cycle_moving(&g, 1.0, &points, &frames, &MovingParams::default()).unwrap();
    let mov_err = rms_to_truth(&|t, r| {
        let y = &mov.fit.y[t];
        mov.motions[t].apply(<[f64; 3]>::from(
            Vector3::from(points[r]) + Vector3::from([y[3 * r], y[3 * r + 1], y[3 * r + 2]]),
        ))
    });
    assert!(mov.kept_pass > 0 && mov.converged, "{mov:?}");
    assert!(
        mov.fit.log_evidence > mov.log_evidence_linearised + 10.0,
        "log Z moving {} against linearised {}",
        mov.fit.log_evidence,
        mov.log_evidence_linearised
    );
    // Noise level: σ per coordinate, so √3 σ per point before any averaging.
    assert!(
        mov_err < sigma * 3f64.sqrt(),
        "moving-frame error {mov_err:e}"
    );
    assert!(
        lin_err > mov_err,
        "linearised {lin_err:e}, moving {mov_err:e}"
    );
    // The linearised fit follows the finite rotation by straining; the moving-frame
    // fit's instants are (nearly) unstrained.
    let strain = |y: &[Vec<f64>]| -> f64 {
        let m = 3 * points.len();
        y.iter()
            .map(|y| {
                (0..m)
                    .map(|i| y[i] * (0..m).map(|j| g[i * m + j] * y[j]).sum::<f64>())
                    .sum::<f64>()
            })
            .sum()
    };
    let (s_lin, s_mov) = (strain(&lin.y), strain(&mov.fit.y));
    assert!(
        s_mov < 0.1 * s_lin,
        "strain energy: moving {s_mov:e}, linearised {s_lin:e}"
    );
    for (q, t) in mov.motions.iter().zip(&truth) {
        let w = <[f64; 3]>::from(
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                t.rotation.transpose() * q.rotation,
            ))
            .scaled_axis(),
        );
        assert!(Vector3::from(w).norm() < 3e-3, "rotation error {w:?}");
    }
}
