//! The smooth cutoff χ of the far-field integral: a product of one-dimensional steps.
//!
//! Cutoff: χ(y) = Π_a η_a(y_a), η_a = 1 inside the inner box, 0 outside the outer box,
//! with the C² quintic step `1 − (10t³ − 15t⁴ + 6t⁵)` across each side's layer, t ∈ [0, 1].

use crate::error::{AcousticsError, Result};
use crate::grid::{Face, Grid};

/// The box-product cutoff χ.
#[derive(Clone, Debug)]
pub struct Cutoff {
    /// χ = 1 inside `[inner_min, inner_max]`.
    pub inner_min: [f64; 3],
    /// See `inner_min`.
    pub inner_max: [f64; 3],
    /// χ = 0 outside `[outer_min, outer_max]`.
    pub outer_min: [f64; 3],
    /// See `outer_min`.
    pub outer_max: [f64; 3],
    /// Sides with no fall-off (rigid faces), `[axis][low, high]`.
    pub flat: [[bool; 2]; 3],
}

fn step(t: f64) -> (f64, f64) {
    // value and derivative of 1 − (10t³ − 15t⁴ + 6t⁵)
    if t <= 0.0 {
        (1.0, 0.0)
    } else if t >= 1.0 {
        (0.0, 0.0)
    } else {
        let v = 1.0 - t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
        let d = -30.0 * t * t * (1.0 - t) * (1.0 - t);
        (v, d)
    }
}

impl Cutoff {
    /// A cutoff for `grid` that is 1 on the object box grown by `gap` and 0 one cell
    /// before the PML. Fails if the transition layer is thinner than 2 cells.
    pub fn for_grid(
        grid: &Grid,
        object_min: [f64; 3],
        object_max: [f64; 3],
        gap: f64,
    ) -> Result<Self> {
        let (plo, phi) = grid.physical_box();
        let mut c = Cutoff {
            inner_min: [0.0; 3],
            inner_max: [0.0; 3],
            outer_min: [0.0; 3],
            outer_max: [0.0; 3],
            flat: [[false; 2]; 3],
        };
        for a in 0..3 {
            for s in 0..2 {
                c.flat[a][s] = grid.faces[a][s] == Face::Rigid;
            }
            c.inner_min[a] = object_min[a] - gap;
            c.inner_max[a] = object_max[a] + gap;
            c.outer_min[a] = plo[a] + grid.h;
            c.outer_max[a] = phi[a] - grid.h;
            let tol = 1e-9 * grid.h;
            let lo_ok = c.flat[a][0] || c.inner_min[a] - 2.0 * grid.h >= c.outer_min[a] - tol;
            let hi_ok = c.flat[a][1] || c.outer_max[a] - 2.0 * grid.h >= c.inner_max[a] - tol;
            if !lo_ok || !hi_ok {
                return Err(AcousticsError::InvalidParameter {
                    name: "margin",
                    value: format!("{:.3e} m (axis {a})", c.inner_min[a] - c.outer_min[a]),
                    expected:
                        "a far-field transition layer of at least 2 cells between object and PML",
                });
            }
        }
        Ok(c)
    }

    /// The factor η_a and its derivative at coordinate `y_a` of axis `a`.
    pub(super) fn axis(&self, a: usize, ya: f64) -> (f64, f64) {
        if ya > self.inner_max[a] && !self.flat[a][1] {
            let w = self.outer_max[a] - self.inner_max[a];
            let (s, ds) = step((ya - self.inner_max[a]) / w);
            (s, ds / w)
        } else if ya < self.inner_min[a] && !self.flat[a][0] {
            let w = self.inner_min[a] - self.outer_min[a];
            let (s, ds) = step((self.inner_min[a] - ya) / w);
            (s, -ds / w)
        } else {
            (1.0, 0.0)
        }
    }

    /// χ and ∇χ at y.
    pub fn eval(&self, y: [f64; 3]) -> (f64, [f64; 3]) {
        let [(v0, d0), (v1, d1), (v2, d2)] = [0, 1, 2].map(|a| self.axis(a, y[a]));
        (v0 * v1 * v2, [d0 * v1 * v2, v0 * d1 * v2, v0 * v1 * d2])
    }

    /// Whether y is where χ = 1 (strictly inside the inner box, or on a flat side).
    pub fn is_one(&self, y: [f64; 3]) -> bool {
        (0..3).all(|a| {
            (y[a] >= self.inner_min[a] || self.flat[a][0])
                && (y[a] <= self.inner_max[a] || self.flat[a][1])
        })
    }
}
