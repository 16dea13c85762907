//! The part of the ear above the antitragus: a horizontal plane swept down from the tip
//! (thesis A.3.3, `clipear`).
//!
//! On the aligned surface (z up, [`super::align`]) of the largest connected piece, a
//! plane `z = z_top − start − k·step`, `k = 0, 1, …` (defaults: start 8 mm, step
//! 0.2 mm, the thesis's values) is lowered until the surface above it falls into two or
//! more connected pieces: the plane has reached the antitragus, which rises beside the
//! main pinna behind a notch. The cut is the previous plane, `z_cut = z_k + step`.
//! "Above the plane" means triangles with all three vertices above it (VTK's clip
//! would cut the straddling triangles; whole triangles keep the connectivity of the
//! original mesh, and at a 0.2 mm step the difference is below one step). The sweep
//! stops with an error when the plane passes below the lowest vertex (`z_bottom`)
//! without finding two pieces, or when two pieces exist already at the start height.

use super::TriSurface;
use crate::error::{DeformError, Result};

/// Parameters of [`plane_sweep`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepParams {
    /// First plane below the top, metres (default 8 mm).
    pub start_below_top_m: f64,
    /// Step, metres (default 0.2 mm).
    pub step_m: f64,
}

impl Default for SweepParams {
    fn default() -> Self {
        SweepParams {
            start_below_top_m: 8e-3,
            step_m: 2e-4,
        }
    }
}

/// Result of [`plane_sweep`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepResult {
    /// Height of the cut (aligned z), metres: keep what lies above it.
    pub z_cut_m: f64,
    /// Height of the first plane that met two pieces, metres.
    pub z_two_pieces_m: f64,
    /// Steps taken (index k of the plane that met two pieces).
    pub steps: usize,
    /// Top of the surface, metres.
    pub z_top_m: f64,
}

fn pieces_above(surf: &TriSurface, z: f64) -> usize {
    let (sub, _) = surf.subset(|t| surf.triangles[t].iter().all(|&v| surf.vertices[v][2] > z));
    if sub.triangles.is_empty() {
        0
    } else {
        sub.triangle_components().1
    }
}

/// Sweeps the plane down over an aligned surface (see the module doc). The surface is
/// reduced to its largest connected piece first.
pub fn plane_sweep(aligned: &TriSurface, params: &SweepParams) -> Result<SweepResult> {
    if !(params.step_m > 0.0 && params.step_m.is_finite()) {
        return Err(DeformError::OutOfRange {
            what: "plane sweep: step (m)",
            value: params.step_m,
            expected: "positive and finite",
        });
    }
    if !(params.start_below_top_m >= 0.0) {
        return Err(DeformError::OutOfRange {
            what: "plane sweep: start below the top (m)",
            value: params.start_below_top_m,
            expected: "≥ 0",
        });
    }
    let (surf, _) = aligned.largest_component();
    let (zb, zt) = surf
        .vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[2]), b.max(p[2]))
        });
    if !zt.is_finite() {
        return Err(DeformError::Empty {
            what: "plane sweep: empty surface",
        });
    }
    for k in 0.. {
        let z = zt - params.start_below_top_m - k as f64 * params.step_m;
        if z < zb {
            return Err(DeformError::NoSolution {
                what: "plane sweep: the bottom of the ear was reached without the surface above \
                       the plane falling into two pieces (no antitragus found)",
                searched: vec![
                    ("bottom z (m)", zb),
                    ("steps", k as f64),
                    ("step (m)", params.step_m),
                    ("start z (m)", zt - params.start_below_top_m),
                ],
            });
        }
        let n = pieces_above(&surf, z);
        if n >= 2 {
            if k == 0 {
                return Err(DeformError::Degenerate {
                    what: "plane sweep: already two or more pieces above the start plane; start \
                           closer to the tip",
                    measured: vec![("pieces", n as f64), ("start plane z (m)", z)],
                });
            }
            return Ok(SweepResult {
                z_cut_m: z + params.step_m,
                z_two_pieces_m: z,
                steps: k,
                z_top_m: zt,
            });
        }
    }
    unreachable!()
}
