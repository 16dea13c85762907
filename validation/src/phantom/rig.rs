//! The phantom's stereo rig (thesis 3.1.2): two cameras ≈ 10 cm apart, ≈ 60 cm from
//! the ear, 1280 × 1024 px, focal length ≈ 6000 px so that one pixel is ≈ 0.1 mm on the
//! ear, OpenCV distortion (k1 k2 p1 p2 k3). Both cameras look from +x (the side the ear
//! opens to) at a target point on the ear axis, toed in towards it.
//!
//! World frame = CT frame of the phantom, metres. A camera maps a world point to its
//! own frame by x_c = R_c (x_w − C) (OpenCV: z forward, x right, y down).

use deform::stereo::{Calibration, Camera};
use nalgebra::{Matrix3, Vector3};

/// The unit vector along `a`.
pub(super) fn unit(a: [f64; 3]) -> [f64; 3] {
    let a = Vector3::from(a);
    (a * (1.0 / a.norm())).into()
}

/// A camera's pose in the world: rotation world → camera and centre.
#[derive(Clone, Debug)]
pub struct Pose {
    /// Rotation world → camera.
    pub rotation: Matrix3<f64>,
    /// Camera centre in the world, metres.
    pub centre: [f64; 3],
}

impl Pose {
    /// A camera at `centre` looking at `target`, with image "up" (−y_c) along world +z.
    pub fn look_at(centre: [f64; 3], target: [f64; 3]) -> Pose {
        let z_c = Vector3::from(unit(std::array::from_fn(|d| target[d] - centre[d])));
        let down = Vector3::new(0.0, 0.0, -1.0);
        let x_c = Vector3::from(unit(down.cross(&z_c).into()));
        let y_c = z_c.cross(&x_c);
        Pose {
            rotation: Matrix3::from_rows(&[x_c.transpose(), y_c.transpose(), z_c.transpose()]),
            centre,
        }
    }

    /// World point in this camera's frame.
    pub fn to_camera(&self, p: [f64; 3]) -> [f64; 3] {
        (self.rotation * (Vector3::from(p) - Vector3::from(self.centre))).into()
    }
}

/// The rig: calibration (relative pose, intrinsics) plus where the left camera is.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The calibration a user would have (left-camera frame as reference).
    pub calibration: Calibration,
    /// Left camera pose in the world.
    pub left: Pose,
    /// Right camera pose in the world.
    pub right: Pose,
}

impl Rig {
    /// The default rig, looking at `target` (world) from distance `distance_m` along
    /// +x with baseline `baseline_m` along y.
    pub fn new(target: [f64; 3], distance_m: f64, baseline_m: f64) -> Rig {
        let left = Pose::look_at(
            [
                target[0] + distance_m,
                target[1] - 0.5 * baseline_m,
                target[2],
            ],
            target,
        );
        let right = Pose::look_at(
            [
                target[0] + distance_m,
                target[1] + 0.5 * baseline_m,
                target[2],
            ],
            target,
        );
        // x_right = R_r (x_w − C_r) = R_r R_lᵀ x_left + R_r (C_l − C_r)
        let r = right.rotation * left.rotation.transpose();
        // The calibration file's row-major arrays.
        let r = std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)]));
        let t =
            (right.rotation * (Vector3::from(left.centre) - Vector3::from(right.centre))).into();
        let calibration = Calibration {
            image_size: [1280, 1024],
            left: Camera {
                k: [[6000.0, 0.0, 643.7], [0.0, 6006.0, 506.7], [0.0, 0.0, 1.0]],
                dist: [-0.059, 0.0237, 5.9e-4, -3.6e-4, 0.0],
            },
            right: Camera {
                k: [[5994.0, 0.0, 644.7], [0.0, 6000.0, 514.8], [0.0, 0.0, 1.0]],
                dist: [-0.033, 0.0083, -3.3e-4, 1.7e-4, 0.0],
            },
            r,
            t,
        };
        Rig {
            calibration,
            left,
            right,
        }
    }

    /// Pixels of a world point in both cameras, if it is in front of both and inside
    /// both images.
    pub fn project(&self, p: [f64; 3]) -> Option<([f64; 2], [f64; 2])> {
        let (l, r) = self.calibration.project_pair(self.left.to_camera(p))?;
        let [w, h] = self.calibration.image_size;
        let inside =
            |q: [f64; 2]| q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= w as f64 && q[1] <= h as f64;
        (inside(l) && inside(r)).then_some((l, r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_geometry_matches_the_spec() {
        let target = [0.0, 0.0, 0.011];
        let rig = Rig::new(target, 0.6, 0.1);
        // Baseline ≈ 10 cm, the relative rotation is proper.
        let t = rig.calibration.t;
        let b = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        assert!((b - 0.1).abs() < 1e-12);
        rig.calibration.check(std::path::Path::new("rig")).unwrap();
        // The target projects near the image centre; 0.1 mm on the ear ≈ 1 px.
        let (l0, _) = rig.project(target).unwrap();
        let (l1, _) = rig.project([0.0, 0.0, 0.011 + 1e-4]).unwrap();
        assert!((l0[0] - 640.0).abs() < 10.0 && (l0[1] - 512.0).abs() < 10.0);
        let px = ((l1[0] - l0[0]).powi(2) + (l1[1] - l0[1]).powi(2)).sqrt();
        assert!((0.9..1.1).contains(&px), "{px} px per 0.1 mm");
        // World +z is image up (smaller y pixel).
        assert!(l1[1] < l0[1]);
    }
}
