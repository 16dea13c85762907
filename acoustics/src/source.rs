//! Sources: right-hand sides of the weak form of [`crate::stencil`].
//!
//! * Point monopole of unit strength at x₀: `−Δu − k²u = δ(x − x₀)`, in free space
//!   `u = e^{ik|x−x₀|}/(4π|x−x₀|)`. Right-hand side `b_i = φ_i(x₀)` (trilinear basis).
//!   It must lie in an air cell of the physical region (not tissue, not PML).
//! * Normal-velocity patch: on boundary faces of the air domain (faces between an air cell
//!   and a tissue cell or a rigid grid face) a prescribed normal derivative
//!   `∂u/∂ν = g`, ν the unit normal pointing *into the air*. (With pressure u and normal
//!   velocity v_ν into the air, g = iωρ v_ν by the linearised Euler equation; the constant
//!   iωρ is left out.) The weak form gives `b_i = −∮ g φ_i ds` (n = −ν out of the air
//!   domain). On a staircase face with axis normal ν_f a velocity *vector field* V(y)
//!   enters as g = V·ν_f, so the volume flux through the staircase equals that through the
//!   true surface. Faces are integrated with 4×4 midpoint points, so a patch edge that
//!   cuts a face counts the covered fraction.

use num_complex::Complex64;

use crate::error::{AcousticsError, Result};
use crate::grid::{Face, Grid};

/// A source of the Helmholtz problem.
pub enum Source<'a> {
    /// Unit monopole at a point, metres.
    Monopole([f64; 3]),
    /// Normal-velocity patch: a vector field V(y) (None = no velocity at y) whose normal
    /// component on air-boundary faces is the normal derivative into the air.
    Patch(&'a (dyn Fn([f64; 3]) -> Option<[f64; 3]> + Sync)),
}

/// One boundary face of the air domain: the air cell, the unit normal into the air
/// (axis a, sign), and the face centre.
#[derive(Clone, Copy, Debug)]
pub struct BoundaryFace {
    /// The air cell.
    pub cell: [usize; 3],
    /// Axis of the face normal.
    pub axis: usize,
    /// +1 if the normal into the air points along +axis.
    pub sign: f64,
    /// Face centre, m.
    pub centre: [f64; 3],
}

/// All faces between an air cell and a tissue cell or a rigid grid face.
pub fn boundary_faces(grid: &Grid) -> Vec<BoundaryFace> {
    let n = grid.n;
    let mut out = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                if grid.tissue[grid.cell_index(i, j, k)] {
                    continue;
                }
                let c = [i, j, k];
                for a in 0..3 {
                    for s in 0..2 {
                        let neighbour_solid = if s == 0 {
                            if c[a] == 0 {
                                grid.faces[a][0] == Face::Rigid
                            } else {
                                let mut d = c;
                                d[a] -= 1;
                                grid.tissue[grid.cell_index(d[0], d[1], d[2])]
                            }
                        } else if c[a] + 1 == n[a] {
                            grid.faces[a][1] == Face::Rigid
                        } else {
                            let mut d = c;
                            d[a] += 1;
                            grid.tissue[grid.cell_index(d[0], d[1], d[2])]
                        };
                        if !neighbour_solid {
                            continue;
                        }
                        let mut centre = grid.cell_centre(i, j, k);
                        centre[a] += if s == 0 { -0.5 * grid.h } else { 0.5 * grid.h };
                        out.push(BoundaryFace {
                            cell: c,
                            axis: a,
                            // neighbour on the low side → normal into air is +axis
                            sign: if s == 0 { 1.0 } else { -1.0 },
                            centre,
                        });
                    }
                }
            }
        }
    }
    out
}

/// Checks that a monopole position is usable: inside the physical region, in an air cell.
pub fn check_monopole(grid: &Grid, x: [f64; 3]) -> Result<[usize; 3]> {
    let Some(c) = grid.cell_of(x) else {
        return Err(AcousticsError::SourceOutsideAir {
            x: x[0],
            y: x[1],
            z: x[2],
            region: "outside the grid",
        });
    };
    if !grid.in_physical(x) {
        return Err(AcousticsError::SourceOutsideAir {
            x: x[0],
            y: x[1],
            z: x[2],
            region: "in the PML",
        });
    }
    if grid.tissue[grid.cell_index(c[0], c[1], c[2])] {
        return Err(AcousticsError::SourceInTissue {
            x: x[0],
            y: x[1],
            z: x[2],
            cell: c,
        });
    }
    Ok(c)
}

/// Right-hand side of a source on the full node grid.
pub fn rhs(grid: &Grid, source: &Source, active: &[bool]) -> Result<Vec<Complex64>> {
    let mut b = vec![Complex64::new(0.0, 0.0); grid.node_count()];
    let h = grid.h;
    match source {
        Source::Monopole(x) => {
            let c = check_monopole(grid, *x)?;
            let p0 = grid.node_position(c[0], c[1], c[2]);
            let t = [(x[0] - p0[0]) / h, (x[1] - p0[1]) / h, (x[2] - p0[2]) / h];
            for d in 0..8 {
                let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                let w = [dx, dy, dz]
                    .iter()
                    .zip(t.iter())
                    .map(|(&q, &t)| if q == 1 { t } else { 1.0 - t })
                    .product::<f64>();
                let n = grid.node_index(c[0] + dx, c[1] + dy, c[2] + dz);
                if active[n] {
                    b[n] += w;
                }
            }
        }
        Source::Patch(v) => {
            let faces = boundary_faces(grid);
            let nq = 4;
            let mut any = false;
            for f in &faces {
                if !grid.in_physical(f.centre) {
                    continue;
                }
                let (a1, a2) = ((f.axis + 1) % 3, (f.axis + 2) % 3);
                // local node coordinates of the face within its cell
                let fixed = if f.sign > 0.0 { 0 } else { 1 };
                for qa in 0..nq {
                    for qb in 0..nq {
                        let u = (qa as f64 + 0.5) / nq as f64;
                        let w = (qb as f64 + 0.5) / nq as f64;
                        let mut y = f.centre;
                        y[a1] += (u - 0.5) * h;
                        y[a2] += (w - 0.5) * h;
                        let Some(vel) = v(y) else { continue };
                        let g = vel[f.axis] * f.sign;
                        if g == 0.0 {
                            continue;
                        }
                        any = true;
                        let wq = h * h / (nq * nq) as f64;
                        for d1 in 0..2 {
                            for d2 in 0..2 {
                                let mut idx = f.cell;
                                idx[f.axis] += fixed;
                                idx[a1] += d1;
                                idx[a2] += d2;
                                let phi = (if d1 == 1 { u } else { 1.0 - u })
                                    * (if d2 == 1 { w } else { 1.0 - w });
                                let n = grid.node_index(idx[0], idx[1], idx[2]);
                                if active[n] {
                                    b[n] -= g * phi * wq;
                                }
                            }
                        }
                    }
                }
            }
            if !any {
                return Err(AcousticsError::EmptyPatch);
            }
        }
    }
    Ok(b)
}
