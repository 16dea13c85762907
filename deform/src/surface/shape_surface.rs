//! The smooth surface of a fitted shape, for the acoustic boundary (issue 14): the
//! marching surface of the voxel model ([`super::marching`]) moved with the fitted
//! displacement through its embedding in the hex elements ([`super::embed`]), i.e. the
//! embedded surface DESIGN.md describes, rebuilt from what a shape file holds.
//!
//! A shape file holds the deformed nodes x = X + U and the elements of a voxel mesh;
//! with `/displacement` U the rest positions X are on the voxel lattice again, so the
//! voxel volume is recovered exactly: voxel size from the element edges, origin from the
//! lowest rest node, one solid voxel per element.

use std::collections::HashMap;

use super::{marching_surface, Embedding, MarchingParams, TriSurface};
use crate::error::{DeformError, Result};
use crate::mesh::HexMesh;
use crate::volume::{Volume, TISSUE};

/// The smooth closed surface (outward triangles) of the voxel hex mesh with rest nodes
/// `rest` and elements `elements` (any hex node order), moved by the nodal displacement
/// `displacement` (same length as `rest`; zeros for the rest shape).
pub fn shape_surface(
    rest: &[[f64; 3]],
    elements: &[[usize; 8]],
    displacement: &[[f64; 3]],
    params: &MarchingParams,
) -> Result<TriSurface> {
    let (volume, mesh, u) = voxel_model(rest, elements, displacement)?;
    let mut surf = marching_surface(&volume, params)?;
    let embedding = Embedding::new(&surf.vertices, &volume, &mesh)?;
    surf.vertices = embedding.deformed(&mesh, &u)?;
    Ok(surf)
}

/// Smoothing widths tried for the acoustic surface, widest first (voxels): the widest
/// whose surface keeps the voxel model's topology is taken ([`super::topology`]).
pub const ACOUSTIC_SIGMAS_VOXELS: [f64; 3] = [0.5, 0.35, 0.25];

/// The surface of a shape for the acoustic boundary, with what its topology check found.
#[derive(Clone, Debug)]
pub struct AcousticSurface {
    /// The surface, moved with the displacement.
    pub surface: TriSurface,
    /// Gaussian smoothing it was extracted with, voxels.
    pub sigma_voxels: f64,
    /// Its Euler characteristic V − E + F.
    pub euler: i64,
    /// Euler characteristic of the voxel model's boundary (what it should be).
    pub voxel_euler: i64,
}

impl AcousticSurface {
    /// Whether the surface has the voxel model's topology (no wall opened, no gap closed).
    pub fn topology_matches(&self) -> bool {
        self.euler == self.voxel_euler
    }
}

/// [`shape_surface`] for the acoustic boundary: the widest smoothing of
/// [`ACOUSTIC_SIGMAS_VOXELS`] whose rest surface has the Euler characteristic of the
/// voxel model, so that no thin wall opens into holes (σ = 1 opened 75 on the 0.3 mm
/// phantom). Where none matches (e.g. voxels touching only along an edge, which the
/// iso-surface may separate), the first is returned with `topology_matches() == false`
/// for the caller to report.
pub fn acoustic_shape_surface(
    rest: &[[f64; 3]],
    elements: &[[usize; 8]],
    displacement: &[[f64; 3]],
) -> Result<AcousticSurface> {
    let (volume, mesh, u) = voxel_model(rest, elements, displacement)?;
    let voxel_euler = super::topology::voxel_boundary_euler(&volume);
    let mut first = None;
    for &sigma in &ACOUSTIC_SIGMAS_VOXELS {
        let params = MarchingParams {
            smoothing_sigma_voxels: sigma,
            ..MarchingParams::default()
        };
        let surf = marching_surface(&volume, &params)?;
        let euler = super::topology::surface_euler(&surf);
        let found = (surf, sigma, euler);
        if euler == voxel_euler {
            first = Some(found);
            break;
        }
        first.get_or_insert(found);
    }
    let (mut surface, sigma_voxels, euler) = first.expect("at least one σ is tried");
    let embedding = Embedding::new(&surface.vertices, &volume, &mesh)?;
    surface.vertices = embedding.deformed(&mesh, &u)?;
    Ok(AcousticSurface {
        surface,
        sigma_voxels,
        euler,
        voxel_euler,
    })
}

/// The voxel volume, hex mesh and nodal displacement (the mesh's node order) of a shape.
fn voxel_model(
    rest: &[[f64; 3]],
    elements: &[[usize; 8]],
    displacement: &[[f64; 3]],
) -> Result<(Volume, HexMesh, Vec<f64>)> {
    if elements.is_empty() {
        return Err(DeformError::Empty {
            what: "shape surface: the mesh has no elements",
        });
    }
    crate::error::check_len(
        "shape surface: displacements (one per node)",
        displacement.len(),
        rest.len(),
    )?;
    crate::error::check_element_nodes("shape surface", elements, rest.len())?;
    let corner = |e: &[usize; 8]| -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &n in e {
            for a in 0..3 {
                lo[a] = lo[a].min(rest[n][a]);
                hi[a] = hi[a].max(rest[n][a]);
            }
        }
        (lo, hi)
    };
    let (lo0, hi0) = corner(&elements[0]);
    let h = hi0[0] - lo0[0];
    if !(h > 0.0) {
        return Err(DeformError::Degenerate {
            what: "shape surface: the first element has no extent along x",
            measured: vec![("extent (m)", h)],
        });
    }
    let mut origin = [f64::INFINITY; 3];
    let mut top = [f64::NEG_INFINITY; 3];
    for p in rest {
        for a in 0..3 {
            origin[a] = origin[a].min(p[a]);
            top[a] = top[a].max(p[a]);
        }
    }
    let tol = 1e-6 * h;
    let dims: [usize; 3] = std::array::from_fn(|a| ((top[a] - origin[a]) / h).round() as usize);
    let mut volume = Volume::new(dims, h, origin)?;
    for (ei, e) in elements.iter().enumerate() {
        let (lo, hi) = corner(e);
        let ijk: [usize; 3] = std::array::from_fn(|a| ((lo[a] - origin[a]) / h).round() as usize);
        let on_lattice = (0..3).all(|a| {
            (hi[a] - lo[a] - h).abs() < tol
                && (lo[a] - origin[a] - ijk[a] as f64 * h).abs() < tol
                && ijk[a] < dims[a]
        });
        if !on_lattice {
            return Err(DeformError::within(
                format!("shape surface: element {ei}"),
                DeformError::Degenerate {
                    what: "not a voxel cube on the lattice of the first element (rest nodes = \
                           /nodes − /displacement)",
                    measured: vec![("cube side (m)", h)],
                },
            ));
        }
        let v = volume.index(ijk[0], ijk[1], ijk[2]);
        volume.labels[v] = TISSUE;
    }
    let mesh = HexMesh::from_volume(&volume)?;
    // the rebuilt mesh's nodes carry the input nodes' displacements (same lattice points)
    let key = |p: &[f64; 3]| -> [i64; 3] {
        std::array::from_fn(|a| ((p[a] - origin[a]) / h).round() as i64)
    };
    let by_point: HashMap<[i64; 3], usize> =
        rest.iter().enumerate().map(|(i, p)| (key(p), i)).collect();
    let mut u = vec![0.0; 3 * mesh.nodes.len()];
    for (i, p) in mesh.nodes.iter().enumerate() {
        let Some(&j) = by_point.get(&key(p)) else {
            return Err(DeformError::within(
                format!("shape surface: rebuilt node {i}"),
                DeformError::NoSolution {
                    what: "no input node at its position",
                    searched: vec![("x (m)", p[0]), ("y (m)", p[1]), ("z (m)", p[2])],
                },
            ));
        };
        for a in 0..3 {
            u[3 * i + a] = displacement[j][a];
        }
    }
    Ok((volume, mesh, u))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ball of voxels; the surface of the rest shape encloses the ball's volume, and a
    /// rigid translation moves every vertex by exactly that translation.
    #[test]
    fn ball_surface_volume_and_rigid_motion() {
        let (n, h) = (16usize, 1e-4);
        let mut vol = Volume::new([n; 3], h, [0.0; 3]).unwrap();
        let c = n as f64 * h / 2.0;
        let r = 5.5 * h;
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = vol.voxel_centre([i, j, k]);
                    if (p[0] - c).powi(2) + (p[1] - c).powi(2) + (p[2] - c).powi(2) < r * r {
                        let v = vol.index(i, j, k);
                        vol.labels[v] = TISSUE;
                    }
                }
            }
        }
        let mesh = HexMesh::from_volume(&vol).unwrap();
        let zero = vec![[0.0; 3]; mesh.nodes.len()];
        let params = MarchingParams {
            blur_correction: true,
            ..MarchingParams::default()
        };
        let s0 = shape_surface(&mesh.nodes, &mesh.elements, &zero, &params).unwrap();
        // enclosed volume by the divergence theorem, against the voxel count
        let vol_of = |s: &TriSurface| -> f64 {
            s.triangles
                .iter()
                .map(|t| {
                    let (a, b, cc) = (s.vertices[t[0]], s.vertices[t[1]], s.vertices[t[2]]);
                    (a[0] * (b[1] * cc[2] - b[2] * cc[1]) - a[1] * (b[0] * cc[2] - b[2] * cc[0])
                        + a[2] * (b[0] * cc[1] - b[1] * cc[0]))
                        / 6.0
                })
                .sum()
        };
        let voxels = vol.labels.iter().filter(|&&l| l == TISSUE).count() as f64 * h * h * h;
        let v0 = vol_of(&s0);
        assert!(
            (v0 / voxels - 1.0).abs() < 0.05,
            "surface volume {v0:e} vs voxels {voxels:e}"
        );
        let t = [3e-5, -2e-5, 1e-5];
        let moved = vec![t; mesh.nodes.len()];
        let s1 = shape_surface(&mesh.nodes, &mesh.elements, &moved, &params).unwrap();
        for (p, q) in s0.vertices.iter().zip(&s1.vertices) {
            for a in 0..3 {
                assert!((q[a] - p[a] - t[a]).abs() < 1e-15);
            }
        }
        // a mesh that is not on a voxel lattice is refused
        let mut skew = mesh.nodes.clone();
        skew[mesh.elements[0][1]][0] += 0.3 * h;
        assert!(shape_surface(&skew, &mesh.elements, &zero, &params).is_err());
    }

    /// The acoustic surface of a shape with one-voxel walls keeps them: the widest σ
    /// tried (½) already has the voxel model's topology, and a rigid translation of the
    /// shape moves the surface with it.
    #[test]
    fn acoustic_surface_keeps_thin_walls() {
        let vol = crate::surface::topology::tests::panel_cube(1e-4);
        let mesh = HexMesh::from_volume(&vol).unwrap();
        let shift = [1e-5, -2e-5, 3e-5];
        let u = vec![shift; mesh.nodes.len()];
        let rest =
            acoustic_shape_surface(&mesh.nodes, &mesh.elements, &vec![[0.0; 3]; u.len()]).unwrap();
        let moved = acoustic_shape_surface(&mesh.nodes, &mesh.elements, &u).unwrap();
        assert!(moved.topology_matches());
        assert_eq!(
            (moved.sigma_voxels, moved.euler, moved.voxel_euler),
            (0.5, 4, 4)
        );
        for (p, q) in rest.surface.vertices.iter().zip(&moved.surface.vertices) {
            for a in 0..3 {
                assert!((q[a] - p[a] - shift[a]).abs() < 1e-12);
            }
        }
    }
}
