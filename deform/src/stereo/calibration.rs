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
    /// point is not in front of the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if !(p[2] > 0.0) {
            return None;
        }
        let [xd, yd] = self.distort(p[0] / p[2], p[1] / p[2]);
        let k = &self.k;
        Some([
            k[0][0] * xd + k[0][1] * yd + k[0][2],
            k[1][1] * yd + k[1][2],
        ])
    }
}

impl Calibration {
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
        let text = std::fs::read_to_string(path).map_err(|e| DeformError::io(path, e))?;
        let cal: Calibration = serde_json::from_str(&text).map_err(|e| {
            DeformError::bad_file(
                path,
                "calibration",
                format!("{e} (expected image_size, left{{K,dist}}, right{{K,dist}}, R, T)"),
            )
        })?;
        cal.check(path)?;
        Ok(cal)
    }

    /// Checks finiteness, positive focal lengths and a proper rotation.
    pub fn check(&self, path: &Path) -> Result<()> {
        for (name, cam) in [("left", &self.left), ("right", &self.right)] {
            let finite = cam.k.iter().flatten().chain(cam.dist.iter()).all(|v| v.is_finite());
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
            return Err(DeformError::bad_file(path, "T", "expected 3 finite numbers"));
        }
        Ok(())
    }

    /// Writes the calibration as pretty JSON (plain write; callers make it atomic).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("calibration serialises")
    }
}
