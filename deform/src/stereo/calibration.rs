//! Stereo calibration (JSON) and the OpenCV pinhole + distortion camera model.
//!
//! File format (metres, pixels):
//! ```json
//! { "image_size": [1280, 1024],
//!   "left":  { "K": [[fx,s,cx],[0,fy,cy],[0,0,1]], "dist": [k1,k2,p1,p2,k3] },
//!   "right": { "K": ..., "dist": ... },
//!   "R": [[...],[...],[...]], "T": [tx,ty,tz] }
//! ```
//! with `x_right = R · x_left + T`; points are expressed in the left camera frame
//! (camera looks along +z, x right, y down: OpenCV's convention).

use crate::error::{DeformError, Result};
use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One camera: intrinsic matrix and OpenCV distortion coefficients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Intrinsic matrix `[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`, pixels.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// Distortion `[k1, k2, p1, p2, k3]` (OpenCV's five-coefficient model).
    pub dist: [f64; 5],
}

/// A calibrated stereo pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Image width and height, pixels.
    pub image_size: [u32; 2],
    /// Left camera (its frame is the reference frame).
    pub left: Camera,
    /// Right camera.
    pub right: Camera,
    /// Rotation from the left to the right camera frame.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation, metres: `x_right = R x_left + T`.
    #[serde(rename = "T")]
    pub t: [f64; 3],
}

impl Camera {
    /// Applies OpenCV's distortion to normalised image coordinates `(x, y) = (X/Z, Y/Z)`.
    pub fn distort(&self, x: f64, y: f64) -> [f64; 2] {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        [
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        ]
    }

    /// Pixel of a point given in this camera's frame (metres), or `None` when the
    /// point is not in front of the camera: `u = fx·x_d + cx`, `v = fy·y_d + cy`.
    ///
    /// **Skew is ignored, as in OpenCV** (`projectPoints`, `undistortPoints` and
    /// `stereoRectify` read only fx, fy, cx, cy; OpenCV's calibration never estimates
    /// skew). `validation/reference/stereo_opencv.json` has `K_left[0][1] = 0.3`, and its
    /// pixels agree with this model to 1e-13 px but differ by 5.5e-3 px if the skew is
    /// applied; the inverse map ([`Camera::undistort_pixel`]) follows the same rule.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if !(p[2] > 0.0) {
            return None;
        }
        let [xd, yd] = self.distort(p[0] / p[2], p[1] / p[2]);
        let k = &self.k;
        Some([k[0][0] * xd + k[0][2], k[1][1] * yd + k[1][2]])
    }

    /// Jacobian `∂(x_d, y_d)/∂(x, y)` of [`Camera::distort`].
    pub fn distort_jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2); // d radial / d r²
        [
            [
                radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x,
                2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
            ],
            [
                2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
                radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x,
            ],
        ]
    }

    /// Undistorted normalised coordinates `(x, y) = (X/Z, Y/Z)` of a pixel, and the
    /// Jacobian `∂(x, y)/∂(u, v)`.
    ///
    /// Solves `distort(x, y) = ((u − cx)/fx, (v − cy)/fy)` by Newton's method from the
    /// distorted point (iterative undistortion; converges to |residual| < 1e-15 in a
    /// few steps for lens distortions of real cameras). The Jacobian follows from the
    /// implicit function theorem: `(∂distort/∂x)⁻¹ · diag(1/fx, 1/fy)`.
    pub fn undistort_pixel(&self, px: [f64; 2]) -> Result<([f64; 2], [[f64; 2]; 2])> {
        if !(px[0].is_finite() && px[1].is_finite()) {
            return Err(DeformError::NotFinite {
                what: "pixel (px)",
                index: None,
                value: px.to_vec(),
            });
        }
        let k = &self.k;
        let xd = (px[0] - k[0][2]) / k[0][0];
        let yd = (px[1] - k[1][2]) / k[1][1];
        let inverse_jacobian = |x: f64, y: f64| {
            Matrix2::from_row_slice(self.distort_jacobian(x, y).as_flattened())
                .try_inverse()
                .ok_or_else(|| DeformError::Degenerate {
                    what: "undistortion: singular distortion Jacobian",
                    measured: vec![("pixel u (px)", px[0]), ("pixel v (px)", px[1])],
                })
        };
        let (mut x, mut y) = (xd, yd);
        let mut converged = false;
        for _ in 0..50 {
            let [fx, fy] = self.distort(x, y);
            let (rx, ry) = (fx - xd, fy - yd);
            if rx.abs().max(ry.abs()) <= 1e-15 * (1.0 + xd.abs().max(yd.abs())) {
                converged = true;
                break;
            }
            let jinv = inverse_jacobian(x, y)?;
            x -= jinv[(0, 0)] * rx + jinv[(0, 1)] * ry;
            y -= jinv[(1, 0)] * rx + jinv[(1, 1)] * ry;
        }
        if !converged {
            // Accept a last step that is at the limit of double precision.
            let [fx, fy] = self.distort(x, y);
            if !((fx - xd).abs().max((fy - yd).abs()) < 1e-13) {
                return Err(DeformError::NoSolution {
                    what: "undistortion did not converge (distortion too strong or pixel far \
                           outside the calibrated field)",
                    searched: vec![("pixel u (px)", px[0]), ("pixel v (px)", px[1])],
                });
            }
        }
        let ji = inverse_jacobian(x, y)?;
        let (ifx, ify) = (1.0 / k[0][0], 1.0 / k[1][1]);
        Ok((
            [x, y],
            [
                [ji[(0, 0)] * ifx, ji[(0, 1)] * ify],
                [ji[(1, 0)] * ifx, ji[(1, 1)] * ify],
            ],
        ))
    }

    /// OpenCV's own undistortion, reproduced for [`super::stereo_rectify`]: the
    /// fixed-point iteration `x ← (x_d − Δ_tangential(x)) / radial(x)` run exactly
    /// `iterations` times (OpenCV's `undistortPoints` default is 5). Used only where
    /// OpenCV itself uses it (choosing the rectified focal length and principal points),
    /// so that those match OpenCV; triangulation uses [`Camera::undistort_pixel`].
    pub fn undistort_fixed_point(&self, px: [f64; 2], iterations: usize) -> [f64; 2] {
        let k = &self.k;
        let [k1, k2, p1, p2, k3] = self.dist;
        let x0 = (px[0] - k[0][2]) / k[0][0];
        let y0 = (px[1] - k[1][2]) / k[1][1];
        let (mut x, mut y) = (x0, y0);
        for _ in 0..iterations {
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2);
            if icdist < 0.0 {
                return [x0, y0];
            }
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (x0 - dx) * icdist;
            y = (y0 - dy) * icdist;
        }
        [x, y]
    }
}

/// Plausible stereo baselines, metres: 1 mm to 2 m (a rig filming an ear).
pub const BASELINE_M: std::ops::RangeInclusive<f64> = 1e-3..=2.0;

impl Calibration {
    /// Pixels outside the image by more than this many pixels are refused
    /// ([`Calibration::check_pixel`]): a little slack for sub-pixel detectors at the edge.
    pub const PIXEL_SLACK: f64 = 0.5;

    /// Checks that `px` (of the `left` or `right` view) lies in the image
    /// `[0, width] × [0, height]` (± [`Self::PIXEL_SLACK`]); the message says where it is.
    pub fn check_pixel(&self, view: &str, px: [f64; 2]) -> std::result::Result<(), String> {
        let [w, h] = self.image_size.map(f64::from);
        let s = Self::PIXEL_SLACK;
        if px[0] < -s || px[0] > w + s || px[1] < -s || px[1] > h + s {
            return Err(format!(
                "{view} pixel ({}, {}) lies outside the {w} × {h} px image of the calibration",
                px[0], px[1]
            ));
        }
        Ok(())
    }

    /// The point `x_left` expressed in the right camera frame.
    pub fn to_right(&self, x: [f64; 3]) -> [f64; 3] {
        let mut y = self.t;
        for (i, yi) in y.iter_mut().enumerate() {
            for (j, xj) in x.iter().enumerate() {
                *yi += self.r[i][j] * xj;
            }
        }
        y
    }

    /// Pixels of a left-frame point in both cameras (`None` if behind either).
    pub fn project_pair(&self, x: [f64; 3]) -> Option<([f64; 2], [f64; 2])> {
        Some((self.left.project(x)?, self.right.project(self.to_right(x))?))
    }

    /// Reads and checks a calibration file; errors name the file and the field.
    pub fn read(path: &Path) -> Result<Self> {
        let text = crate::limits::read_text(path)?;
        let cal: Calibration = serde_json::from_str(&text).map_err(|e| {
            DeformError::library(
                path,
                "calibration",
                "expected image_size, left{K,dist}, right{K,dist}, R, T",
                e,
            )
        })?;
        cal.check(path)?;
        Ok(cal)
    }

    /// Checks finiteness, positive focal lengths and a proper rotation.
    pub fn check(&self, path: &Path) -> Result<()> {
        for (name, cam) in [("left", &self.left), ("right", &self.right)] {
            let finite = cam
                .k
                .iter()
                .flatten()
                .chain(cam.dist.iter())
                .all(|v| v.is_finite());
            if !finite || cam.k[0][0] <= 0.0 || cam.k[1][1] <= 0.0 {
                return Err(DeformError::bad_file(
                    path,
                    format!("{name}.K"),
                    "expected finite values with positive focal lengths fx, fy",
                ));
            }
        }
        let r = &self.r;
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if !det.is_finite() || (det - 1.0).abs() > 1e-6 {
            return Err(DeformError::bad_file(
                path,
                "R",
                format!("expected a proper rotation (det = 1), det = {det}"),
            ));
        }
        if self.t.iter().any(|v| !v.is_finite()) {
            return Err(DeformError::bad_file(
                path,
                "T",
                "expected 3 finite numbers",
            ));
        }
        let baseline = self.t.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !BASELINE_M.contains(&baseline) {
            let hint = crate::limits::unit_slip(baseline, BASELINE_M, "m")
                .map(|s| {
                    let unit = if baseline > *BASELINE_M.end() {
                        "millimetres"
                    } else {
                        "kilometres"
                    };
                    format!("; that looks like {unit} ({s})")
                })
                .unwrap_or_default();
            return Err(DeformError::bad_file(
                path,
                "T",
                format!(
                    "stereo baseline |T| = {baseline} m is outside the plausible {} – {} m \
                     (T is in metres){hint}",
                    BASELINE_M.start(),
                    BASELINE_M.end()
                ),
            ));
        }
        if self.image_size.contains(&0) {
            return Err(DeformError::bad_file(
                path,
                "image_size",
                format!(
                    "expected [width, height] in pixels, both positive, got {:?}",
                    self.image_size
                ),
            ));
        }
        Ok(())
    }

    /// Writes the calibration as pretty JSON (plain write; callers make it atomic).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("calibration serialises")
    }
}
