//! Direct linear transformation (DLT) cameras, as easyWand and DLTdv write them, and
//! triangulation by DLT with the Jacobian covariance of thesis eq. 3.47–3.48.
//!
//! **Camera.** Eleven coefficients `L₁ … L₁₁` map a point `X = (X, Y, Z)` of the
//! calibration's world frame to the pixel `(u, v)`:
//!
//! ```text
//! u = (L₁X + L₂Y + L₃Z + L₄) / w,   v = (L₅X + L₆Y + L₇Z + L₈) / w,
//! w = L₉X + L₁₀Y + L₁₁Z + 1
//! ```
//!
//! (a 3 × 4 projection matrix scaled so that its last entry is 1; lens distortion is
//! not part of the model). The file is the one easyWand (`*_dltCoefs.csv`) and DLTdv
//! read and write: 11 rows, one comma-separated column per camera, no header.
//! Pixel coordinates are those the coefficients were computed with (DLTdv 1–7 and
//! Argus put the origin at the lower left, DLTdv 8 and DeepLabCut at the upper left).
//!
//! **Triangulation** (as DLTdv's `dlt_reconstruct`). Each camera c seeing `(u_c, v_c)`
//! gives two rows of a linear system `A X = b`:
//!
//! ```text
//! (L₁ − uL₉) X + (L₂ − uL₁₀) Y + (L₃ − uL₁₁) Z = u − L₄
//! (L₅ − vL₉) X + (L₆ − vL₁₀) Y + (L₇ − vL₁₁) Z = v − L₈
//! ```
//!
//! solved in the least-squares sense, `X = (AᵀA)⁻¹Aᵀb` (4 rows for a stereo pair).
//!
//! **Covariance** (eq. 3.47–3.48, as the OpenCV path: [`super::triangulate::propagate`]).
//! Differentiating the normal equations `AᵀA X = Aᵀb` with respect to the pixel `p`
//! of row ρ (`∂A_ρ/∂p = −g_c`, `g_c = (L₉, L₁₀, L₁₁)` of its camera, `∂b_ρ/∂p = 1`):
//!
//! ```text
//! ∂X/∂p = (AᵀA)⁻¹ (A_ρᵀ w_c − g_c r_ρ),   r = b − A X,  w_c = g_c·X + 1
//! ```
//!
//! so `J = ∂X/∂(u_l, v_l, u_r, v_r)` (3 × 4) and `Σ_P = J diag(Σ_l, Σ_r) Jᵀ`.

use super::triangulate::{
    check_pixels, pixel_pair, triangulate_with, Pixel, PixelCovariance, PointAndJacobian,
    Triangulated,
};
use crate::error::{DeformError, Result};
use std::path::Path;

/// One DLT camera: `L₁ … L₁₁` (see the module doc); world units of the calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DltCamera {
    /// `L₁ … L₁₁`.
    pub l: [f64; 11],
}

impl DltCamera {
    /// The camera of a 3 × 4 projection matrix `P` (pixels per world unit), scaled so
    /// that `P₃₄ = 1`; `None` when `P₃₄ = 0` (the world origin lies in the camera's
    /// focal plane, which the DLT cannot express).
    pub fn from_projection(p: &[[f64; 4]; 3]) -> Option<Self> {
        let s = p[2][3];
        if !(s.abs() > 0.0 && s.is_finite()) {
            return None;
        }
        let mut l = [0.0; 11];
        for k in 0..4 {
            l[k] = p[0][k] / s;
            l[4 + k] = p[1][k] / s;
        }
        for k in 0..3 {
            l[8 + k] = p[2][k] / s;
        }
        Some(DltCamera { l })
    }

    /// Pixel of a world point, or `None` where `w = 0`.
    pub fn project(&self, x: [f64; 3]) -> Option<[f64; 2]> {
        let l = &self.l;
        let w = l[8] * x[0] + l[9] * x[1] + l[10] * x[2] + 1.0;
        if w == 0.0 || !w.is_finite() {
            return None;
        }
        Some([
            (l[0] * x[0] + l[1] * x[1] + l[2] * x[2] + l[3]) / w,
            (l[4] * x[0] + l[5] * x[1] + l[6] * x[2] + l[7]) / w,
        ])
    }
}

/// Two DLT cameras (the "left" is the first column of the coefficient file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DltRig {
    /// Left, right.
    pub cameras: [DltCamera; 2],
}

/// `m⁻¹` by cofactors, or `None` when `m` is singular relative to its largest entry.
fn inv3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    use crate::landmark_selection::{det3, inverse3};
    let scale = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    (det3(m).abs() > 1e-12 * scale.powi(3)).then(|| inverse3(m))
}

impl DltRig {
    /// The DLT rig of two distortion-free pinhole cameras, `P_l = K_l [I | C]` and
    /// `P_r = K_r [R | R C + T]`: the DLT's world frame is the left camera frame shifted
    /// by `c` (`x_left = x_world + c`, in the calibration's units; `c` must not lie in
    /// the left image plane's `z = 0`). `None` when a camera has lens distortion (the DLT
    /// has none) or a projection cannot be scaled to `P₃₄ = 1`.
    pub fn from_pinhole(cal: &super::Calibration, c: [f64; 3]) -> Option<DltRig> {
        if cal
            .left
            .dist
            .iter()
            .chain(&cal.right.dist)
            .any(|&d| d != 0.0)
        {
            return None;
        }
        let proj = |k: &[[f64; 3]; 3], r: &[[f64; 3]; 3], t: [f64; 3]| {
            let mut p = [[0.0; 4]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    p[i][j] = (0..3).map(|m| k[i][m] * r[m][j]).sum();
                }
                p[i][3] = (0..3).map(|m| k[i][m] * t[m]).sum();
            }
            DltCamera::from_projection(&p)
        };
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let rc_t: [f64; 3] =
            std::array::from_fn(|i| (0..3).map(|j| cal.r[i][j] * c[j]).sum::<f64>() + cal.t[i]);
        Some(DltRig {
            cameras: [
                proj(&cal.left.k, &id, c)?,
                proj(&cal.right.k, &cal.r, rc_t)?,
            ],
        })
    }

    /// Reads an easyWand/DLTdv coefficient file: 11 rows of comma- (or white-space-)
    /// separated numbers, one column per camera; `cameras` picks the two columns
    /// (0-based) used as left and right.
    pub fn read(path: &Path, cameras: [usize; 2]) -> Result<Self> {
        let text = crate::limits::read_text(path)?;
        let all = parse_coefficients(&text, path)?;
        for &c in &cameras {
            if c >= all.len() {
                return Err(DeformError::bad_file(
                    path,
                    "columns",
                    format!(
                        "camera {} asked for, but the file has {} column(s) of DLT coefficients",
                        c + 1,
                        all.len()
                    ),
                ));
            }
        }
        Ok(DltRig {
            cameras: [all[cameras[0]], all[cameras[1]]],
        })
    }

    /// The least-squares point of a pixel pair and `∂X/∂(u_l, v_l, u_r, v_r)`.
    fn solve(&self, l: Pixel, r: Pixel) -> Result<PointAndJacobian> {
        check_pixels(l, r)?;
        // Rows: (camera, pixel value, numerator coefficients offset).
        let px = [l[0], l[1], r[0], r[1]];
        let mut a = [[0.0; 3]; 4];
        let mut b = [0.0; 4];
        for row in 0..4 {
            let cam = &self.cameras[row / 2].l;
            let o = 4 * (row % 2);
            let p = px[row];
            for k in 0..3 {
                a[row][k] = cam[o + k] - p * cam[8 + k];
            }
            b[row] = p - cam[o + 3];
        }
        let mut ata = [[0.0; 3]; 3];
        let mut atb = [0.0; 3];
        for row in 0..4 {
            for i in 0..3 {
                atb[i] += a[row][i] * b[row];
                for k in 0..3 {
                    ata[i][k] += a[row][i] * a[row][k];
                }
            }
        }
        let inv = inv3(&ata).ok_or_else(|| DeformError::Degenerate {
            what: "DLT triangulation: the two rays are parallel or a camera's coefficients \
                       are degenerate",
            measured: pixel_pair(l, r),
        })?;
        let x: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| inv[i][k] * atb[k]).sum());
        let mut j = [[0.0; 4]; 3];
        for row in 0..4 {
            let cam = &self.cameras[row / 2].l;
            let g = [cam[8], cam[9], cam[10]];
            let w = g[0] * x[0] + g[1] * x[1] + g[2] * x[2] + 1.0;
            let res = b[row] - (0..3).map(|k| a[row][k] * x[k]).sum::<f64>();
            let rhs: [f64; 3] = std::array::from_fn(|k| a[row][k] * w - g[k] * res);
            for i in 0..3 {
                j[i][row] = (0..3).map(|k| inv[i][k] * rhs[k]).sum();
            }
        }
        // Finite coefficients can still overflow the normal equations (|L| near 1e308).
        if !x.iter().chain(j.iter().flatten()).all(|v| v.is_finite()) {
            let largest = self
                .cameras
                .iter()
                .flat_map(|c| c.l)
                .fold(0.0, |m: f64, v| m.max(v.abs()));
            let mut measured = pixel_pair(l, r);
            measured.extend([
                ("x", x[0]),
                ("y", x[1]),
                ("z", x[2]),
                ("largest coefficient", largest),
            ]);
            return Err(DeformError::Degenerate {
                what: "DLT triangulation overflowed: expected DLT coefficients of a calibrated \
                       camera",
                measured,
            });
        }
        Ok((x, j))
    }

    /// Triangulates a pixel pair: the point in the calibration's world frame (its
    /// units) with its covariance propagated from `pc` (eq. 3.47).
    pub fn triangulate(&self, l: Pixel, r: Pixel, pc: &PixelCovariance) -> Result<Triangulated> {
        triangulate_with(l, r, pc, |l, r| self.solve(l, r))
    }

    /// The point only, for sampling ([`super::monte_carlo_covariance`]).
    pub fn triangulate_point(&self, l: [f64; 2], r: [f64; 2]) -> Result<[f64; 3]> {
        Ok(self.solve(l, r)?.0)
    }
}

/// The cameras of a coefficient file's text (`path` names it in errors).
pub fn parse_coefficients(text: &str, path: &Path) -> Result<Vec<DltCamera>> {
    let rows: Vec<(usize, Vec<&str>)> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            (
                i,
                l.split(|c: char| c == ',' || c.is_whitespace())
                    .filter(|s| !s.is_empty())
                    .collect(),
            )
        })
        .collect();
    if rows.len() != 11 {
        return Err(DeformError::bad_file(
            path,
            "rows",
            format!(
                "{} non-empty rows; expected 11 (the DLT coefficients L1–L11, one column per camera, as easyWand's *_dltCoefs.csv)",
                rows.len()
            ),
        ));
    }
    let n = rows[0].1.len();
    let mut cams = vec![DltCamera { l: [0.0; 11] }; n];
    for (k, (line, fields)) in rows.iter().enumerate() {
        if fields.len() != n {
            return Err(DeformError::bad_file(
                path,
                format!("line {}", line + 1),
                format!(
                    "{} values, but line {} has {n}: expected one column per camera",
                    fields.len(),
                    rows[0].0 + 1
                ),
            ));
        }
        for (c, s) in fields.iter().enumerate() {
            let v: f64 = s
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    DeformError::bad_file(
                        path,
                        format!("line {}, column {}", line + 1, c + 1),
                        format!("`{s}` is not a finite number (DLT coefficient L{})", k + 1),
                    )
                })?;
            cams[c].l[k] = v;
        }
    }
    if n < 2 {
        return Err(DeformError::bad_file(
            path,
            "columns",
            format!("{n} camera column(s); expected at least 2 for triangulation"),
        ));
    }
    Ok(cams)
}
