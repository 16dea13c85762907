//! Stereo triangulation with an error model (thesis 3.3.3, eq. 3.46–3.48, A.5.1).
//!
//! **Frontal-parallel rig** (eq. 3.46). Rectified pixels `(x_l, y_l)`, `(x_r, y_r)`
//! measured from the common principal point `(c_x, c_y)`, focal length `f` (pixels),
//! baseline `d` (metres), disparity `δ = x_l − x_r`:
//!
//! ```text
//! X = x_l d / δ,   Y = ȳ d / δ,   Z = f d / δ,   ȳ = (y_l + y_r) / 2
//! ```
//!
//! in the rectified left camera frame. The thesis writes `Y` with one image's `y`; with
//! noise on both rows the mean `ȳ` is the least-squares row (for equal pixel variances)
//! and it is what we use. The point is taken as normal with covariance (eq. 3.47)
//!
//! ```text
//! Σ_P = J diag(Σ_l, Σ_r) Jᵀ,   J = ∂(X, Y, Z)/∂(x_l, y_l, x_r, y_r)   (eq. 3.48)
//! ```
//!
//! with `Σ_l = Σ_r = 1 px²·I` by default (thesis 3.3.3).
//!
//! **General calibrated rig** ([`StereoRig`]). The pixel → 3-D map is the composition
//!
//! ```text
//! pixel ─K⁻¹→ distorted normalised ─distort⁻¹ (Newton)→ normalised
//!       ─R1 or R2, perspective division→ rectified normalised ─eq. 3.46 (f = 1)→ X_rect
//!       ─R1ᵀ→ X in the left camera frame (metres)
//! ```
//!
//! and `J` is the product of the Jacobians of the steps (the undistortion's by the
//! implicit function theorem), so `Σ_P` is propagated from the *original* image pixels
//! through the whole map. [`monte_carlo_covariance`] checks it by sampling.

use super::calibration::Calibration;
use super::rectify::{stereo_rectify, Rectification};
use crate::error::{DeformError, Result};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Pixel covariances of the two image points (pixels²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelCovariance {
    /// Left image, 2×2.
    pub left: [[f64; 2]; 2],
    /// Right image, 2×2.
    pub right: [[f64; 2]; 2],
}

impl Default for PixelCovariance {
    /// 1 px² isotropic in both images (thesis 3.3.3).
    fn default() -> Self {
        PixelCovariance::isotropic(1.0)
    }
}

impl PixelCovariance {
    /// `sigma² · I` in both images (`sigma` in pixels).
    pub fn isotropic(sigma: f64) -> Self {
        let s2 = sigma * sigma;
        let m = [[s2, 0.0], [0.0, s2]];
        PixelCovariance { left: m, right: m }
    }

    pub(super) fn check(&self) -> Result<()> {
        for (name, m) in [("left", &self.left), ("right", &self.right)] {
            let ok = m.iter().flatten().all(|v| v.is_finite())
                && m[0][0] >= 0.0
                && m[1][1] >= 0.0
                && (m[0][1] - m[1][0]).abs() <= 1e-12 * (m[0][0] + m[1][1])
                && m[0][0] * m[1][1] - m[0][1] * m[1][0] >= 0.0;
            if !ok {
                return Err(DeformError::Degenerate {
                    what: if name == "left" {
                        "left pixel covariance is not symmetric positive semi-definite"
                    } else {
                        "right pixel covariance is not symmetric positive semi-definite"
                    },
                    measured: vec![
                        ("c_uu (px²)", m[0][0]),
                        ("c_uv (px²)", m[0][1]),
                        ("c_vu (px²)", m[1][0]),
                        ("c_vv (px²)", m[1][1]),
                    ],
                });
            }
        }
        Ok(())
    }
}

/// A triangulated point with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangulatedPoint {
    /// Position, metres.
    pub xyz: [f64; 3],
    /// Covariance, m².
    pub cov: [[f64; 3]; 3],
    /// Jacobian `∂xyz/∂(x_l, y_l, x_r, y_r)`, metres per pixel.
    pub jacobian: [[f64; 4]; 3],
}

/// `J diag(Σ_l, Σ_r) Jᵀ` (eq. 3.47).
pub fn propagate(j: &[[f64; 4]; 3], pc: &PixelCovariance) -> [[f64; 3]; 3] {
    let mut s = [[0.0; 4]; 4];
    for a in 0..2 {
        for b in 0..2 {
            s[a][b] = pc.left[a][b];
            s[2 + a][2 + b] = pc.right[a][b];
        }
    }
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for k in 0..3 {
            let mut v = 0.0;
            for a in 0..4 {
                for b in 0..4 {
                    v += j[i][a] * s[a][b] * j[k][b];
                }
            }
            out[i][k] = v;
        }
    }
    out
}

/// Eq. 3.46 in normalised rectified coordinates (`f = 1`, principal point 0) with the
/// signed right-camera offset `tx` (`d = −tx`): the point and `∂P/∂(x_l, y_l, x_r, y_r)`.
fn frontal_parallel_normalised(
    l: [f64; 2],
    r: [f64; 2],
    tx: f64,
) -> Result<([f64; 3], [[f64; 4]; 3])> {
    let d = -tx;
    let delta = l[0] - r[0];
    if !(delta * d > 0.0) {
        return Err(DeformError::Degenerate {
            what: "triangulation: the disparity has the wrong sign or is zero for the baseline: \
                   the point is not in front of both cameras or the left/right pixels are \
                   swapped",
            measured: vec![("disparity (normalised)", delta), ("baseline (m)", d)],
        });
    }
    let yb = 0.5 * (l[1] + r[1]);
    let z = d / delta;
    let p = [l[0] * z, yb * z, z];
    let dz = d / (delta * delta); // ∂Z/∂x_r = −∂Z/∂x_l
    let j = [
        [z - l[0] * dz, 0.0, l[0] * dz, 0.0],
        [-yb * dz, 0.5 * z, yb * dz, 0.5 * z],
        [-dz, 0.0, dz, 0.0],
    ];
    Ok((p, j))
}

/// A frontal-parallel (rectified) rig: common focal length and principal point,
/// baseline (thesis eq. 3.46).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontalParallel {
    /// Focal length, pixels.
    pub f: f64,
    /// Principal point, pixels (common to both images: zero disparity).
    pub c: [f64; 2],
    /// Baseline `d`, metres (the right camera sits at `(+d, 0, 0)` in the left frame).
    pub baseline_m: f64,
}

impl FrontalParallel {
    /// Triangulates rectified pixels (eq. 3.46) with covariance (eq. 3.47–3.48);
    /// the point is in the (rectified) left camera frame.
    pub fn triangulate(&self, l: Pixel, r: Pixel, pc: &PixelCovariance) -> Result<Triangulated> {
        triangulate_with(l, r, pc, |l, r| {
            let n = |p: Pixel| [(p[0] - self.c[0]) / self.f, (p[1] - self.c[1]) / self.f];
            let (xyz, mut jacobian) = frontal_parallel_normalised(n(l), n(r), -self.baseline_m)?;
            for row in jacobian.iter_mut() {
                for v in row.iter_mut() {
                    *v /= self.f;
                }
            }
            Ok((xyz, jacobian))
        })
    }
}

/// A pixel position `[u, v]`, pixels.
pub type Pixel = [f64; 2];

/// Short name of a [`TriangulatedPoint`] result, for the rigs' `triangulate` methods.
pub type Triangulated = TriangulatedPoint;

/// A triangulated point (metres) and `∂X/∂(u_l, v_l, u_r, v_r)`.
pub(super) type PointAndJacobian = ([f64; 3], [[f64; 4]; 3]);

/// The one body of the rigs' `triangulate`: checks the pixel pair and `pc`, solves the
/// pair with `solve` and propagates `pc` through its Jacobian (eq. 3.47).
pub(super) fn triangulate_with(
    l: Pixel,
    r: Pixel,
    pc: &PixelCovariance,
    solve: impl FnOnce(Pixel, Pixel) -> Result<PointAndJacobian>,
) -> Result<TriangulatedPoint> {
    check_pixels(l, r)?;
    pc.check()?;
    let (xyz, jacobian) = solve(l, r)?;
    Ok(TriangulatedPoint {
        xyz,
        cov: propagate(&jacobian, pc),
        jacobian,
    })
}

pub(super) fn check_pixels(l: [f64; 2], r: [f64; 2]) -> Result<()> {
    if l.iter().chain(r.iter()).any(|v| !v.is_finite()) {
        return Err(DeformError::NotFinite {
            what: "pixel coordinates (left u, v, right u, v; px)",
            index: None,
            value: vec![l[0], l[1], r[0], r[1]],
        });
    }
    Ok(())
}

/// A left/right pixel pair as the measured quantities of an error (px).
pub(super) fn pixel_pair(l: [f64; 2], r: [f64; 2]) -> Vec<(&'static str, f64)> {
    vec![
        ("left u (px)", l[0]),
        ("left v (px)", l[1]),
        ("right u (px)", r[0]),
        ("right v (px)", r[1]),
    ]
}

/// A calibrated stereo rig with its rectification (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct StereoRig {
    /// The calibration (OpenCV model).
    pub calibration: Calibration,
    /// Its Bouguet rectification.
    pub rectification: Rectification,
}

impl StereoRig {
    /// Rectifies the calibration once.
    pub fn new(calibration: Calibration) -> Result<Self> {
        let rectification = stereo_rectify(&calibration)?;
        Ok(StereoRig {
            calibration,
            rectification,
        })
    }

    /// Rectified normalised coordinates of a pixel of camera `right?` and their
    /// Jacobian with respect to the original pixel.
    fn rectified(&self, px: [f64; 2], right: bool) -> Result<([f64; 2], [[f64; 2]; 2])> {
        let (cam, rot) = if right {
            (&self.calibration.right, &self.rectification.r2)
        } else {
            (&self.calibration.left, &self.rectification.r1)
        };
        let ([x, y], ju) = cam.undistort_pixel(px)?;
        let q = rot * Vector3::new(x, y, 1.0);
        if !(q[2] > 0.0) {
            return Err(DeformError::Degenerate {
                what: "the pixel maps behind the rectified camera",
                measured: vec![("u (px)", px[0]), ("v (px)", px[1])],
            });
        }
        let (xn, yn) = (q[0] / q[2], q[1] / q[2]);
        // ∂(xn, yn)/∂(x, y) of the rotation + perspective division.
        let iz = 1.0 / q[2];
        let jr = [
            [
                (rot[(0, 0)] - xn * rot[(2, 0)]) * iz,
                (rot[(0, 1)] - xn * rot[(2, 1)]) * iz,
            ],
            [
                (rot[(1, 0)] - yn * rot[(2, 0)]) * iz,
                (rot[(1, 1)] - yn * rot[(2, 1)]) * iz,
            ],
        ];
        let mut j = [[0.0; 2]; 2];
        for a in 0..2 {
            for b in 0..2 {
                j[a][b] = jr[a][0] * ju[0][b] + jr[a][1] * ju[1][b];
            }
        }
        Ok(([xn, yn], j))
    }

    /// Triangulates one pair of original image pixels: the point in the left camera
    /// frame (metres) with its covariance propagated from `pc` through the whole map.
    pub fn triangulate(&self, l: Pixel, r: Pixel, pc: &PixelCovariance) -> Result<Triangulated> {
        triangulate_with(l, r, pc, |l, r| {
            let (ln, jl) = self.rectified(l, false)?;
            let (rn, jr) = self.rectified(r, true)?;
            let (pr, jt) = frontal_parallel_normalised(ln, rn, self.rectification.tx)?;
            let r1 = &self.rectification.r1;
            let xyz = r1.tr_mul(&Vector3::from(pr)).into();
            // J = R1ᵀ · J_tri · blockdiag(J_l, J_r).
            let mut jp = [[0.0; 4]; 3];
            for i in 0..3 {
                for b in 0..2 {
                    jp[i][b] = jt[i][0] * jl[0][b] + jt[i][1] * jl[1][b];
                    jp[i][2 + b] = jt[i][2] * jr[0][b] + jt[i][3] * jr[1][b];
                }
            }
            let mut jacobian = [[0.0; 4]; 3];
            for i in 0..3 {
                for a in 0..4 {
                    jacobian[i][a] = (0..3).map(|k| r1[(k, i)] * jp[k][a]).sum();
                }
            }
            Ok((xyz, jacobian))
        })
    }

    /// The point only (no covariance), for sampling.
    pub fn triangulate_point(&self, l: [f64; 2], r: [f64; 2]) -> Result<[f64; 3]> {
        check_pixels(l, r)?;
        let (ln, _) = self.rectified(l, false)?;
        let (rn, _) = self.rectified(r, true)?;
        let (pr, _) = frontal_parallel_normalised(ln, rn, self.rectification.tx)?;
        Ok(self.rectification.r1.tr_mul(&Vector3::from(pr)).into())
    }
}

/// Monte Carlo estimate of the mean and covariance of the triangulated point: `draws`
/// pixel pairs from `N(l, Σ_l) × N(r, Σ_r)` through `map` (any triangulation, e.g.
/// `|l, r| rig.triangulate_point(l, r)`), deterministic for a given `seed`.
pub fn monte_carlo_covariance<F>(
    map: F,
    l: [f64; 2],
    r: [f64; 2],
    pc: &PixelCovariance,
    draws: usize,
    seed: u64,
) -> Result<([f64; 3], [[f64; 3]; 3])>
where
    F: Fn([f64; 2], [f64; 2]) -> Result<[f64; 3]>,
{
    pc.check()?;
    if draws < 2 {
        return Err(DeformError::TooFew {
            what: "Monte Carlo covariance: draws",
            found: draws,
            needed: 2,
        });
    }
    // Cholesky factors of the 2×2 covariances (semi-definite allowed).
    let chol = |m: [[f64; 2]; 2]| {
        let a = m[0][0].max(0.0).sqrt();
        let b = if a > 0.0 { m[1][0] / a } else { 0.0 };
        let c = (m[1][1] - b * b).max(0.0).sqrt();
        [[a, 0.0], [b, c]]
    };
    let (cl, cr) = (chol(pc.left), chol(pc.right));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut mean = [0.0; 3];
    let mut m2 = [[0.0; 3]; 3];
    for n in 0..draws {
        let z: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
        let ls = [
            l[0] + cl[0][0] * z[0],
            l[1] + cl[1][0] * z[0] + cl[1][1] * z[1],
        ];
        let rs = [
            r[0] + cr[0][0] * z[2],
            r[1] + cr[1][0] * z[2] + cr[1][1] * z[3],
        ];
        let p = map(ls, rs)?;
        // Welford's update.
        let k = (n + 1) as f64;
        let delta = [p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]];
        for i in 0..3 {
            mean[i] += delta[i] / k;
        }
        for i in 0..3 {
            for j in 0..3 {
                m2[i][j] += delta[i] * (p[j] - mean[j]);
            }
        }
    }
    let mut cov = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            cov[i][j] = 0.5 * (m2[i][j] + m2[j][i]) / (draws - 1) as f64;
        }
    }
    Ok((mean, cov))
}
