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
use crate::smallmat::V3;
use crate::volume::{Volume, TISSUE};

/// The smooth closed surface (outward triangles) of the voxel hex mesh with rest nodes
/// `rest` and elements `elements` (any hex node order), moved by the nodal displacement
/// `displacement` (same length as `rest`; zeros for the rest shape).
pub fn shape_surface(
    rest: &[V3],
    elements: &[[usize; 8]],
    displacement: &[V3],
    params: &MarchingParams,
) -> Result<TriSurface> {
    let bad = |what: String| DeformError::Invalid(format!("shape surface: {what}"));
    if elements.is_empty() {
        return Err(bad("the mesh has no elements".into()));
    }
    if displacement.len() != rest.len() {
        return Err(bad(format!(
            "{} displacements for {} nodes",
            displacement.len(),
            rest.len()
        )));
    }
    if let Some(e) = elements
        .iter()
        .position(|e| e.iter().any(|&n| n >= rest.len()))
    {
        return Err(bad(format!(
            "element {e} refers to a node ≥ {}",
            rest.len()
        )));
    }
    let corner = |e: &[usize; 8]| -> (V3, V3) {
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
        return Err(bad("the first element has no extent along x".into()));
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
            return Err(bad(format!(
                "element {ei} is not a voxel cube of side {h:.4e} m on the lattice of the first \
                 element (rest nodes = /nodes − /displacement)"
            )));
        }
        let v = volume.index(ijk[0], ijk[1], ijk[2]);
        volume.labels[v] = TISSUE;
    }
    let mesh = HexMesh::from_volume(&volume)?;
    // the rebuilt mesh's nodes carry the input nodes' displacements (same lattice points)
    let key =
        |p: &V3| -> [i64; 3] { std::array::from_fn(|a| ((p[a] - origin[a]) / h).round() as i64) };
    let by_point: HashMap<[i64; 3], usize> =
        rest.iter().enumerate().map(|(i, p)| (key(p), i)).collect();
    let mut u = vec![0.0; 3 * mesh.nodes.len()];
    for (i, p) in mesh.nodes.iter().enumerate() {
        let Some(&j) = by_point.get(&key(p)) else {
            return Err(bad(format!(
                "rebuilt node {i} at {p:?} m has no input node"
            )));
        };
        for a in 0..3 {
            u[3 * i + a] = displacement[j][a];
        }
    }
    let mut surf = marching_surface(&volume, params)?;
    let embedding = Embedding::new(&surf.vertices, &volume, &mesh)?;
    surf.vertices = embedding.deformed(&mesh, &u)?;
    Ok(surf)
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
}
