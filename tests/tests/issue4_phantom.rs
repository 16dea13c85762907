//! Issue 4 on the phantom: rigid registration of the phantom's CT landmarks, stereo
//! triangulation of its observations, displacements per frame, and the surface pipeline
//! (marching surface, A.3.1 alignment, A.3.3 plane sweep, curvature, K_srf).

use deform::registration::{
    kabsch, landmark_displacements, pca_frame, register_from_frames, FrameObservation, IcpParams,
    RigidTransform,
};
use deform::stereo::{PixelCovariance, StereoRig};
use deform::surface::{
    align_principal, marching_surface, plane_sweep, AlignParams, MarchingParams, SweepParams,
    TriSurface,
};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::HashMap;

fn phantom() -> validation::phantom::Phantom {
    let p = validation::phantom::PhantomParams {
        voxel_size_m: 0.25e-3,
        ..Default::default()
    };
    validation::phantom::generate(&p).expect("phantom")
}

#[test]
fn issue4_on_phantom() {
    let ph = phantom();
    let ct: Vec<[f64; 3]> = ph.ct_landmarks.iter().map(|l| l.element_centre_m).collect();
    eprintln!(
        "phantom: {} CT landmarks, {} observations",
        ct.len(),
        ph.observations.len()
    );

    // Registration with correspondences: 1e-9.
    let t0 = RigidTransform {
        rotation: Rotation3::new(Vector3::new(0.9, -0.4, 1.7)).into_inner(),
        translation: Vector3::new(0.02, -0.01, 0.6),
        scale: 1.0,
    };
    let moved: Vec<[f64; 3]> = ct.iter().map(|x| t0.apply(*x)).collect();
    let t = kabsch(&ct, &moved).unwrap();
    let c = ct
        .iter()
        .fold([0.0; 3], |a, x| [a[0] + x[0], a[1] + x[1], a[2] + x[2]])
        .map(|v| v / ct.len() as f64);
    let (ang, dt) = (
        t.rotation_angle_to(&t0),
        (Vector3::from(t.apply(c)) - Vector3::from(t0.apply(c))).norm(),
    );
    eprintln!("kabsch on phantom landmarks: {ang:e} rad, {dt:e} m");
    assert!(ang < 1e-9 && dt < 1e-9);

    // Without correspondences: shuffled, 10 % dropped, random eigenvector sign flips.
    let n = ct.len();
    let keep: Vec<usize> = (0..n)
        .filter(|i| i % 10 != 3)
        .map(|i| (i * 17) % n)
        .collect();
    let mut seen = vec![false; n];
    let keep: Vec<usize> = keep
        .into_iter()
        .filter(|&i| !std::mem::replace(&mut seen[i], true))
        .collect();
    let target: Vec<[f64; 3]> = keep.iter().map(|&i| moved[i]).collect();
    let (_, _, es) = pca_frame(&ct).unwrap();
    let (_, _, et) = pca_frame(&target).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for code in 0..8u32 {
        let flip = |e: &Matrix3<f64>, c: u32| {
            let mut f = *e;
            for k in 0..3 {
                if c >> k & 1 == 1 {
                    f.column_mut(k).neg_mut();
                }
            }
            f
        };
        let reg = register_from_frames(
            &ct,
            &target,
            &flip(&es, code),
            &flip(&et, 7 - code),
            &IcpParams::default(),
        )
        .unwrap();
        worst.0 = worst
            .0
            .max(reg.transform.rotation_angle_to(&t0).to_degrees());
        worst.1 = worst
            .1
            .max((Vector3::from(reg.transform.apply(c)) - Vector3::from(t0.apply(c))).norm());
    }
    eprintln!(
        "PCA+ICP on phantom ({} of {n} landmarks): worst {:.2e}°, {:.2e} m",
        target.len(),
        worst.0,
        worst.1
    );
    assert!(worst.0 < 0.5 && worst.1 < 1e-4);

    // Stereo + displacements per frame.
    let rig = StereoRig::new(ph.rig.calibration.clone()).unwrap();
    let pc = PixelCovariance::default();
    let mut frames: Vec<FrameObservation> = Vec::new();
    for o in &ph.observations {
        if frames.last().is_none_or(|f| f.frame != o.frame) {
            frames.push(FrameObservation {
                frame: o.frame,
                points: Vec::new(),
            });
        }
        let p = rig.triangulate(o.left_px, o.right_px, &pc).unwrap();
        frames
            .last_mut()
            .unwrap()
            .points
            .push((o.observed_id.to_string(), p.xyz));
    }
    let corr: HashMap<String, usize> = ph
        .observed_id
        .iter()
        .enumerate()
        .map(|(ct_id, &obs)| (obs.to_string(), ct_id))
        .collect();
    let d = landmark_displacements(&ct, &frames, &corr, frames[0].frame).unwrap();
    eprintln!(
        "registration to frame {}: RMS residual {:.3e} m over {} landmarks",
        d.reference_frame,
        d.reference_rms_m,
        frames[0].points.len()
    );
    for f in &d.frames {
        let max =
            f.d.chunks(3)
                .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
                .fold(0.0f64, f64::max);
        eprintln!(
            "  frame {}: {} landmarks, max |D| = {:.2} mm{}",
            f.frame,
            f.landmarks.len(),
            1e3 * max,
            f.skipped
                .as_deref()
                .map(|s| format!(" (skipped: {s})"))
                .unwrap_or_default()
        );
    }
    assert!(d.reference_rms_m < 3e-3);

    // Surfaces: marching surface → aligned → sweep.
    let s = marching_surface(&ph.volume, &MarchingParams::default()).unwrap();
    let al = align_principal(&s.vertices, &AlignParams::default()).unwrap();
    let aligned = TriSurface {
        vertices: s.vertices.iter().map(|p| al.apply(*p)).collect(),
        triangles: s.triangles.clone(),
    };
    let sw = plane_sweep(&aligned, &SweepParams::default()).unwrap();
    eprintln!("phantom surface: {} vertices; sweep: top {:.2} mm, cut {:.2} mm below the top after {} steps",
        s.vertices.len(), 1e3 * sw.z_top_m, 1e3 * (sw.z_top_m - sw.z_cut_m), sw.steps);

    // The phantom is upright in its CT frame (z up): the sweep there must meet two
    // pieces just below the antitragus top (geometry.rs: the two-piece height).
    let sw_ct = plane_sweep(&s, &SweepParams::default()).unwrap();
    let top = ph.params.shape.antitragus_top_m;
    eprintln!(
        "CT-frame sweep: two pieces at z = {:.3} mm, cut {:.3} mm; antitragus top {:.3} mm",
        1e3 * sw_ct.z_two_pieces_m,
        1e3 * sw_ct.z_cut_m,
        1e3 * top
    );
    let h = ph.params.voxel_size_m;
    assert!(
        sw_ct.z_two_pieces_m < top + h && sw_ct.z_cut_m > top - 2.0 * h,
        "{sw_ct:?}"
    );
}
