//! Bouguet's rectification, as OpenCV's `stereoRectify` with `CALIB_ZERO_DISPARITY`
//! (thesis 3.1.2; Bradski & Kaehler ch. 12).
//!
//! With `x_r = R x_l + T`:
//! 1. split the rotation in halves, `r_r = rodrigues(−½ · rodrigues⁻¹(R))`, so both
//!    cameras turn by half of it towards each other; `t = r_r T`;
//! 2. turn `t` onto the x axis (horizontal rig, `|t_x| > |t_y|`): `e = (sign t_x, 0, 0)`,
//!    `w = (t × e)/|t × e| · acos(|t_x|/|t|)`, `W = rodrigues(w)`;
//! 3. `R1 = W r_rᵀ`, `R2 = W r_r`; then `R2 R R1ᵀ = I` and `R2 T = (t'_x, 0, 0)`.
//!
//! A point in the left camera frame becomes `R1 x_l` in the rectified left frame; the
//! rectified right camera sits at `(t'_x, 0, 0)` with the same orientation
//! (frontal-parallel, eq. 3.46 applies).
//!
//! The rectified intrinsics `P1`, `P2` (focal length and principal points) follow
//! OpenCV's choice with `alpha = 0` (only valid pixels visible): the focal length starts
//! from the mean vertical focal length, the principal points centre the undistorted
//! image corners (then averaged: zero disparity), and the scale is set from the
//! inscribed rectangle of a 9 × 9 grid of undistorted image points. As in OpenCV, those
//! undistortions use its 5-step fixed-point iteration. `P1`, `P2` do not change the
//! triangulated point (the triangulation works in rectified normalised coordinates),
//! only the rectified pixel units.

use super::calibration::{Calibration, Camera};
use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The output of [`stereo_rectify`] (same meaning as OpenCV's).
#[derive(Clone, Debug, PartialEq)]
pub struct Rectification {
    /// Rotation from the left camera frame to the rectified left frame.
    pub r1: Matrix3<f64>,
    /// Rotation from the right camera frame to the rectified right frame.
    pub r2: Matrix3<f64>,
    /// Rectified left projection matrix `[[f,0,cx,0],[0,f,cy,0],[0,0,1,0]]`, pixels.
    pub p1: [[f64; 4]; 3],
    /// Rectified right projection matrix; `p2[0][3] = f · t'_x`.
    pub p2: [[f64; 4]; 3],
    /// Disparity-to-depth matrix (OpenCV's `Q`).
    pub q: [[f64; 4]; 4],
    /// Signed x offset of the rectified right camera, `t'_x = (R2 T)_x`, metres
    /// (negative when the right camera is at +x of the left one).
    pub tx: f64,
}

impl Rectification {
    /// Baseline `|t'_x|`, metres.
    pub fn baseline_m(&self) -> f64 {
        self.tx.abs()
    }
}

/// Rectified pixel (through `rot` and the rectified intrinsics `p`) of an image pixel,
/// using OpenCV's 5-step undistortion (see the module doc).
fn rectified_pixel_opencv(
    cam: &Camera,
    rot: &Matrix3<f64>,
    p: &[[f64; 4]; 3],
    px: [f64; 2],
) -> [f64; 2] {
    let [x, y] = cam.undistort_fixed_point(px, 5);
    let q = rot * Vector3::new(x, y, 1.0);
    let (xn, yn) = (q[0] / q[2], q[1] / q[2]);
    [p[0][0] * xn + p[0][2], p[1][1] * yn + p[1][2]]
}

/// Inner and outer rectangles `[x0, y0, x1, y1]` of a 9 × 9 grid of rectified image
/// points (OpenCV's `getRectangles`).
fn rectangles(
    cam: &Camera,
    rot: &Matrix3<f64>,
    p: &[[f64; 4]; 3],
    size: [u32; 2],
) -> ([f64; 4], [f64; 4]) {
    const N: usize = 9;
    let (mut i0, mut i1) = ([f64::MIN, f64::MIN], [f64::MAX, f64::MAX]);
    let (mut o0, mut o1) = ([f64::MAX, f64::MAX], [f64::MIN, f64::MIN]);
    for yi in 0..N {
        for xi in 0..N {
            let px = [
                xi as f64 * (size[0] as f64 - 1.0) / (N - 1) as f64,
                yi as f64 * (size[1] as f64 - 1.0) / (N - 1) as f64,
            ];
            let q = rectified_pixel_opencv(cam, rot, p, px);
            o0 = [o0[0].min(q[0]), o0[1].min(q[1])];
            o1 = [o1[0].max(q[0]), o1[1].max(q[1])];
            if xi == 0 {
                i0[0] = i0[0].max(q[0]);
            }
            if xi == N - 1 {
                i1[0] = i1[0].min(q[0]);
            }
            if yi == 0 {
                i0[1] = i0[1].max(q[1]);
            }
            if yi == N - 1 {
                i1[1] = i1[1].min(q[1]);
            }
        }
    }
    ([i0[0], i0[1], i1[0], i1[1]], [o0[0], o0[1], o1[0], o1[1]])
}

/// Bouguet rectification of a horizontal rig (see the module doc). Errors for a
/// vertical rig (`|t_y| ≥ |t_x|` after the half rotation) or a zero baseline.
pub fn stereo_rectify(cal: &Calibration) -> Result<Rectification> {
    // The rotation vector through the unit quaternion (atan2 of its angle: exact also
    // near 0 and π, where `Rotation3::scaled_axis` uses acos of the trace).
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(cal.r.as_flattened()));
    let om = UnitQuaternion::from_rotation_matrix(&r).scaled_axis() * (-0.5);
    let r_r = Rotation3::from_scaled_axis(om).into_inner();
    let t = r_r * Vector3::from(cal.t);
    let nt = t.norm();
    if !(nt > 0.0) {
        return Err(DeformError::Degenerate {
            what: "stereo rectification: the baseline T is zero",
            measured: vec![("|T|", nt)],
        });
    }
    if t[0].abs() <= t[1].abs() {
        return Err(DeformError::Degenerate {
            what: "stereo rectification: only horizontal rigs are supported (|t_x| > |t_y| of \
                   the half-rotated T)",
            measured: vec![("t_x", t[0]), ("t_y", t[1]), ("t_z", t[2])],
        });
    }
    let c = t[0];
    let uu = Vector3::new(c.signum(), 0.0, 0.0);
    let mut ww = t.cross(&uu);
    let nw = ww.norm();
    if nw > 0.0 {
        ww *= (c.abs() / nt).min(1.0).acos() / nw;
    }
    let w_r = Rotation3::from_scaled_axis(ww).into_inner();
    let r1 = w_r * r_r.transpose();
    let r2 = w_r * r_r;
    let tr = r2 * Vector3::from(cal.t);
    let tx = tr[0];

    // Rectified intrinsics (OpenCV, alpha = 0, new size = image size).
    let [nx, ny] = cal.image_size;
    let (nxf, nyf) = (nx as f64, ny as f64);
    let mut fc = 0.5 * (cal.left.k[1][1] + cal.right.k[1][1]);
    let mut cc = [[0.0; 2]; 2];
    for (kk, (cam, rot)) in [(&cal.left, &r1), (&cal.right, &r2)]
        .into_iter()
        .enumerate()
    {
        let mut avg = [0.0; 2];
        for i in 0..4 {
            let px = [(i % 2) as f64 * (nxf - 1.0), (i / 2) as f64 * (nyf - 1.0)];
            let [x, y] = cam.undistort_fixed_point(px, 5);
            let q = rot * Vector3::new(x, y, 1.0);
            avg[0] += 0.25 * fc * q[0] / q[2];
            avg[1] += 0.25 * fc * q[1] / q[2];
        }
        cc[kk] = [(nxf - 1.0) / 2.0 - avg[0], (nyf - 1.0) / 2.0 - avg[1]];
    }
    // CALIB_ZERO_DISPARITY: one principal point for both.
    let c0 = [0.5 * (cc[0][0] + cc[1][0]), 0.5 * (cc[0][1] + cc[1][1])];
    let proj = |f: f64, c: [f64; 2], t: f64| {
        [[f, 0.0, c[0], t], [0.0, f, c[1], 0.0], [0.0, 0.0, 1.0, 0.0]]
    };
    let p1 = proj(fc, c0, 0.0);
    let p2 = proj(fc, c0, tx * fc);
    let (in1, _out1) = rectangles(&cal.left, &r1, &p1, cal.image_size);
    let (in2, _out2) = rectangles(&cal.right, &r2, &p2, cal.image_size);
    // alpha = 0: s = s0, the scale that makes the inscribed rectangles fill the image.
    let s_of = |inner: [f64; 4]| {
        let (cx, cy) = (c0[0], c0[1]);
        (cx / (cx - inner[0]))
            .max(cy / (cy - inner[1]))
            .max((nxf - 1.0 - cx) / (inner[2] - cx))
            .max((nyf - 1.0 - cy) / (inner[3] - cy))
    };
    let s = s_of(in1).max(s_of(in2));
    fc *= s;
    let p1 = proj(fc, c0, 0.0);
    let p2 = proj(fc, c0, tx * fc);
    let q = [
        [1.0, 0.0, 0.0, -c0[0]],
        [0.0, 1.0, 0.0, -c0[1]],
        [0.0, 0.0, 0.0, fc],
        [0.0, 0.0, -1.0 / tx, 0.0],
    ];
    Ok(Rectification {
        r1,
        r2,
        p1,
        p2,
        q,
        tx,
    })
}
