//! Storing a far field: the parts of a [`FarField`] as a solution file holds them.
//!
//! Storing. What the sum needs — k, the lattice indices, the per-axis tables
//! (`lattice_coords` for the plane waves, `point_coords` for the points), weights·∇χ, u
//! and ∇u·∇χ — is [`FarFieldParts`]; [`FarField::to_parts`] / [`FarField::from_parts`]
//! move it to and from a solution file ([`crate::solution`]) bit for bit, so a stored
//! far field evaluates exactly as the one the solve produced. The staircase and the
//! cut-cell paths both end in [`FarField::new`] on the grid's nodal solution (the
//! transition layer lies in air away from every cut cell), so one format serves both.

use num_complex::Complex64;

use super::FarField;
use crate::error::{AcousticsError, Result};

/// Everything a [`FarField`] is made of, as stored in a solution file
/// ([`crate::solution`]); [`FarField::from_parts`] checks it and rebuilds the points.
#[derive(Clone, Debug, PartialEq)]
pub struct FarFieldParts {
    /// Wavenumber, 1/m.
    pub k: f64,
    /// Mirror plane (axis 0–2, coordinate in m) of a rigid baffle, if any.
    pub mirror: Option<(usize, f64)>,
    /// Lattice index per point and axis (2·cell + Gauss point).
    pub lattice: Vec<[u32; 3]>,
    /// Plane-wave table coordinate per axis and lattice index, m.
    pub lattice_coords: [Vec<f64>; 3],
    /// Point coordinate per axis and lattice index, m.
    pub point_coords: [Vec<f64>; 3],
    /// Quadrature weight × ∇χ per point, m² (m³ × 1/m).
    pub wgrad_chi: Vec<[f64; 3]>,
    /// u per point (the solution's unit).
    pub u: Vec<Complex64>,
    /// Weight × ∇u·∇χ per point, m × the solution's unit (m³ × u/m × 1/m).
    pub wgrad_u_chi: Vec<Complex64>,
}

impl FarField {
    /// A copy of everything this far field is made of (for storing it).
    pub fn to_parts(&self) -> FarFieldParts {
        FarFieldParts {
            k: self.k,
            mirror: self.mirror,
            lattice: self.lattice.clone(),
            lattice_coords: self.lattice_coords.clone(),
            point_coords: self.point_coords.clone(),
            wgrad_chi: self.wgrad_chi.clone(),
            u: self.u.clone(),
            wgrad_u_chi: self.wgrad_u_chi.clone(),
        }
    }

    /// The far field of stored parts: checks that k is positive, the per-point arrays
    /// have one length, every lattice index lies in its axis' tables and all numbers are
    /// finite, then rebuilds `points` from the point tables, so the result evaluates
    /// (all of `eval`, `eval_many`, `eval_direct`) bitwise as the far field that
    /// [`FarField::to_parts`] came from. The error names the offending part.
    pub fn from_parts(parts: FarFieldParts) -> Result<Self> {
        let bad = |name: &'static str, value: String, expected: &'static str| {
            Err(AcousticsError::InvalidParameter {
                name,
                value,
                expected,
            })
        };
        let FarFieldParts {
            k,
            mirror,
            lattice,
            lattice_coords,
            point_coords,
            wgrad_chi,
            u,
            wgrad_u_chi,
        } = parts;
        if !(k.is_finite() && k > 0.0) {
            return bad("k", format!("{k}"), "a positive wavenumber, 1/m");
        }
        let n = lattice.len();
        if wgrad_chi.len() != n || u.len() != n || wgrad_u_chi.len() != n {
            return bad(
                "far-field points",
                format!(
                    "lattice {n}, wgrad_chi {}, u {}, wgrad_u_chi {}",
                    wgrad_chi.len(),
                    u.len(),
                    wgrad_u_chi.len()
                ),
                "one length for all per-point arrays",
            );
        }
        for a in 0..3 {
            if lattice_coords[a].len() != point_coords[a].len() {
                return bad(
                    "far-field tables",
                    format!(
                        "axis {a}: lattice table {}, point table {}",
                        lattice_coords[a].len(),
                        point_coords[a].len()
                    ),
                    "the lattice and point tables of an axis of one length",
                );
            }
            if lattice_coords[a]
                .iter()
                .chain(&point_coords[a])
                .any(|v| !v.is_finite())
            {
                return bad(
                    "far-field tables",
                    format!("axis {a}"),
                    "finite coordinates",
                );
            }
        }
        if let Some(q) = lattice
            .iter()
            .position(|l| (0..3).any(|a| l[a] as usize >= lattice_coords[a].len()))
        {
            return bad(
                "lattice",
                format!(
                    "point {q} has index {:?}, tables of {:?}",
                    lattice[q],
                    [0, 1, 2].map(|a| lattice_coords[a].len())
                ),
                "every lattice index inside its axis' table",
            );
        }
        let finite = |c: &Complex64| c.re.is_finite() && c.im.is_finite();
        if !wgrad_chi.iter().flatten().all(|v| v.is_finite())
            || !u.iter().all(finite)
            || !wgrad_u_chi.iter().all(finite)
        {
            return bad(
                "far-field points",
                "a non-finite value".into(),
                "finite wgrad_chi, u and wgrad_u_chi",
            );
        }
        if let Some((a, p)) = mirror {
            if a > 2 || !p.is_finite() {
                return bad(
                    "mirror",
                    format!("axis {a}, coordinate {p}"),
                    "a baffle plane on axis 0, 1 or 2 at a finite coordinate",
                );
            }
        }
        let points = lattice
            .iter()
            .map(|l| [0, 1, 2].map(|a| point_coords[a][l[a] as usize]))
            .collect();
        Ok(FarField {
            k,
            points,
            wgrad_chi,
            u,
            wgrad_u_chi,
            mirror,
            lattice,
            lattice_coords,
            point_coords,
        })
    }
}
