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
//!
//! [`Excitation`] is the plain-data form that shapes and scenes carry: a monopole, or a
//! rigid piston (a ball of radius R around a centre, constant velocity V) that becomes a
//! [`Source::Patch`]; [`patch_flux`] reports the faces and the volume flux a patch
//! applies on a grid.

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

/// How a shape is excited, as plain data (carried by
/// [`crate::beampattern::HexShape`] and [`crate::beampattern::Scene`]). The reference
/// point — the monopole's position or the patch's centre — is kept beside it, as their
/// `source_m`, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Excitation {
    /// A unit point monopole at the reference point, which must lie in an air cell of the
    /// physical region ([`check_monopole`]).
    Monopole,
    /// A rigid piston: every air-boundary face whose quadrature points lie within
    /// `radius_m` of the reference point moves with the constant velocity vector
    /// `velocity` ([`Source::Patch`]: g = V·ν_f on a face of axis normal ν_f into the
    /// air). A constant V has zero divergence, so its flux through any two surfaces with
    /// the same rim is the same: the staircase's steps carry the volume flux of the true
    /// surface they replace, not more. What differs is the rim: the conservative
    /// voxelisation puts the staircase up to one cell h outside the mesh surface, and the
    /// ball's edge is resolved to 1/16 of a face ([`rhs`]); [`patch_flux`] gives the flux
    /// actually applied. The constant iωρ of ∂u/∂ν = iωρ v_ν is left out: the far field
    /// is linear in V, with ∂u/∂ν in units of u per metre.
    RigidPatch {
        /// Radius of the ball around the reference point, m.
        radius_m: f64,
        /// Velocity vector V (x, y, z) of the piston.
        velocity: [f64; 3],
    },
}

impl Excitation {
    /// `"monopole"` or `"patch"` (the name used in reports and file metadata).
    pub fn kind(&self) -> &'static str {
        match self {
            Excitation::Monopole => "monopole",
            Excitation::RigidPatch { .. } => "patch",
        }
    }

    /// Checks the numbers: a finite reference point, and for a patch a finite radius
    /// > 0 and a finite, non-zero velocity.
    pub fn validate(&self, reference_m: [f64; 3]) -> Result<()> {
        if reference_m.iter().any(|v| !v.is_finite()) {
            return Err(AcousticsError::InvalidParameter {
                name: "source_m",
                value: format!("{reference_m:?}"),
                expected: "a finite point (metres)",
            });
        }
        if let Excitation::RigidPatch { radius_m, velocity } = *self {
            if !(radius_m > 0.0 && radius_m.is_finite()) {
                return Err(AcousticsError::InvalidParameter {
                    name: "patch radius_m",
                    value: format!("{radius_m}"),
                    expected: "a finite radius > 0 (metres)",
                });
            }
            if velocity.iter().any(|v| !v.is_finite()) || velocity.iter().all(|&v| v == 0.0) {
                return Err(AcousticsError::InvalidParameter {
                    name: "patch velocity",
                    value: format!("{velocity:?}"),
                    expected: "a finite, non-zero velocity vector",
                });
            }
        }
        Ok(())
    }

    /// Calls `f` with the [`Source`] of this excitation at `reference_m`.
    pub fn with_source<T>(&self, reference_m: [f64; 3], f: impl FnOnce(&Source) -> T) -> T {
        match *self {
            Excitation::Monopole => f(&Source::Monopole(reference_m)),
            Excitation::RigidPatch { radius_m, velocity } => f(&Source::Patch(&rigid_piston(
                reference_m,
                radius_m,
                velocity,
            ))),
        }
    }

    /// Checks that the excitation is usable on `grid`: the numbers ([`Self::validate`]),
    /// a monopole in air ([`check_monopole`]), a patch that selects at least one
    /// air-boundary face with a non-zero normal velocity (else
    /// [`AcousticsError::EmptyPatch`], naming the centre and radius). Returns the patch's
    /// faces and flux (`None` for a monopole).
    pub fn check(&self, grid: &Grid, reference_m: [f64; 3]) -> Result<Option<PatchFlux>> {
        self.validate(reference_m)?;
        let Excitation::RigidPatch { radius_m, velocity } = *self else {
            check_monopole(grid, reference_m)?;
            return Ok(None);
        };
        let pf = patch_flux(grid, &rigid_piston(reference_m, radius_m, velocity));
        if pf.faces == 0 {
            let [x, y, z] = reference_m;
            return Err(AcousticsError::EmptyPatch {
                patch: format!(
                    "of radius {radius_m:.3e} m around ({x:.6e}, {y:.6e}, {z:.6e}) m with velocity \
                     {velocity:?} (the staircase surface lies up to one cell, h = {:.3e} m, outside \
                     the mesh surface; faces parallel to the velocity do not count)",
                    grid.h
                ),
            });
        }
        Ok(Some(pf))
    }
}

/// The velocity field of [`Excitation::RigidPatch`]: `velocity` within `radius_m` of
/// `centre` (metres), none elsewhere.
fn rigid_piston(
    centre: [f64; 3],
    radius_m: f64,
    velocity: [f64; 3],
) -> impl Fn([f64; 3]) -> Option<[f64; 3]> + Sync {
    move |y| {
        let d2 = (0..3).map(|a| (y[a] - centre[a]).powi(2)).sum::<f64>();
        (d2 <= radius_m * radius_m).then_some(velocity)
    }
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

/// Calls `visit(face, u, w, g, weight)` for every quadrature point of the velocity patch
/// `v` on an air-boundary face in the physical region where g = V·ν ≠ 0: (u, w) ∈ (0,1)²
/// the point's local coordinates along the face's two other axes (in increasing axis
/// order after the normal), g the normal derivative into the air, `weight` its share of
/// the face area, m² (4 × 4 midpoint points per face).
fn for_each_patch_point(
    grid: &Grid,
    v: &(dyn Fn([f64; 3]) -> Option<[f64; 3]> + Sync),
    mut visit: impl FnMut(&BoundaryFace, f64, f64, f64, f64),
) {
    let h = grid.h;
    let nq = 4;
    let wq = h * h / (nq * nq) as f64;
    for f in &boundary_faces(grid) {
        if !grid.in_physical(f.centre) {
            continue;
        }
        let (a1, a2) = ((f.axis + 1) % 3, (f.axis + 2) % 3);
        for qa in 0..nq {
            for qb in 0..nq {
                let u = (qa as f64 + 0.5) / nq as f64;
                let w = (qb as f64 + 0.5) / nq as f64;
                let mut y = f.centre;
                y[a1] += (u - 0.5) * h;
                y[a2] += (w - 0.5) * h;
                let Some(vel) = v(y) else { continue };
                let g = vel[f.axis] * f.sign;
                if g != 0.0 {
                    visit(f, u, w, g, wq);
                }
            }
        }
    }
}

/// What a velocity patch applies on a grid's staircase surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatchFlux {
    /// Air-boundary faces with at least one quadrature point of non-zero normal velocity.
    pub faces: usize,
    /// Discrete volume flux ∮ V·ν ds over the staircase patch (ν into the air): m² times
    /// the unit of V (m³/s for V in m/s). The right-hand side is −(this) times a unit
    /// monopole's when the patch is small compared with the wavelength.
    pub flux: f64,
}

/// The faces and the volume flux that the velocity patch `v` selects on `grid` (the
/// same quadrature as [`rhs`]).
pub fn patch_flux(grid: &Grid, v: &(dyn Fn([f64; 3]) -> Option<[f64; 3]> + Sync)) -> PatchFlux {
    let mut faces = std::collections::BTreeSet::new();
    let mut flux = 0.0;
    for_each_patch_point(grid, v, |f, _, _, g, wq| {
        faces.insert((f.cell, f.axis, f.sign > 0.0));
        flux += g * wq;
    });
    PatchFlux {
        faces: faces.len(),
        flux,
    }
}

/// Checks that a monopole position is usable: inside the physical region, in an air cell.
pub fn check_monopole(grid: &Grid, x: [f64; 3]) -> Result<[usize; 3]> {
    let c = check_monopole_cell(grid, x)?;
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

/// The cell of a monopole position inside the physical region (not outside the grid,
/// not in the PML), whatever the cell holds.
pub fn check_monopole_cell(grid: &Grid, x: [f64; 3]) -> Result<[usize; 3]> {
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
            let mut any = false;
            for_each_patch_point(grid, *v, |f, u, w, g, wq| {
                any = true;
                let (a1, a2) = ((f.axis + 1) % 3, (f.axis + 2) % 3);
                // local node coordinates of the face within its cell
                let fixed = if f.sign > 0.0 { 0 } else { 1 };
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
            });
            if !any {
                return Err(AcousticsError::EmptyPatch {
                    patch: "given as a velocity field".into(),
                });
            }
        }
    }
    Ok(b)
}
