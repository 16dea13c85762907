//! Surface vertices embedded in the hex elements of a voxel mesh, so that a nodal
//! displacement field U moves them without re-meshing (DESIGN.md, "Surfaces").
//!
//! A vertex `p` in element `e` (a voxel cube `[b, b + h]³`) has local coordinates
//! `ξ = (p − b)/h` and trilinear weights `w_a = Π_d (ξ_d if corner a is at + along d,
//! else 1 − ξ_d)` over the 8 nodes in the vertex order of [`crate::mesh`]; then
//!
//! ```text
//! p(U) = p + Σ_a w_a U_{node(e, a)}
//! ```
//!
//! is the position of the material point under the elastic model's own (trilinear)
//! displacement interpolation (thesis eq. 3.5).
//!
//! **Which element.** The element of the voxel containing `p`. A marching-surface vertex
//! of a smoothed field can lie just outside the tissue, in an air voxel; it is then
//! attached to the nearest solid voxel among the 26 neighbours (nearest by distance from
//! `p` to the cube), and its weights extrapolate the trilinear field slightly (they
//! still sum to 1 and reproduce any affine, in particular rigid, displacement exactly).
//! With a search radius of 2 voxels as a fallback; beyond that it is an error.

use crate::error::{DeformError, Result};
use crate::mesh::{HexMesh, HEX_CORNERS};
use crate::smallmat::V3;
use crate::volume::Volume;

/// Element and trilinear weights of every embedded vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct Embedding {
    /// Rest positions, metres.
    pub rest: Vec<V3>,
    /// Element of each vertex.
    pub element: Vec<usize>,
    /// Trilinear weights over the element's 8 nodes (mesh vertex order); sum to 1.
    pub weights: Vec<[f64; 8]>,
}

impl Embedding {
    /// Embeds `points` in the voxel mesh `mesh` built from `volume`
    /// ([`HexMesh::from_volume`]).
    pub fn new(points: &[V3], volume: &Volume, mesh: &HexMesh) -> Result<Self> {
        if mesh.element_voxel.len() != mesh.elements.len() {
            return Err(DeformError::Invalid(
                "embedding: the mesh is not a voxel mesh (no element_voxel map)".into(),
            ));
        }
        let h = volume.voxel_size_m;
        if mesh.voxel_size_m.is_some_and(|m| (m - h).abs() > 1e-12 * h) {
            return Err(DeformError::Invalid(
                "embedding: mesh and volume voxel sizes differ".into(),
            ));
        }
        let mut voxel_element = vec![u32::MAX; volume.len()];
        for (e, &v) in mesh.element_voxel.iter().enumerate() {
            if v >= volume.len() {
                return Err(DeformError::Invalid(
                    "embedding: mesh element outside the volume (mesh from another volume?)".into(),
                ));
            }
            voxel_element[v] = e as u32;
        }
        let [nx, ny, nz] = volume.dims.map(|d| d as isize);
        let o = volume.origin_m;
        let mut element = Vec::with_capacity(points.len());
        let mut weights = Vec::with_capacity(points.len());
        for (pi, p) in points.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(DeformError::Invalid(format!(
                    "embedding: point {pi} is not finite"
                )));
            }
            let g: [f64; 3] = std::array::from_fn(|d| (p[d] - o[d]) / h);
            let c: [isize; 3] = g.map(|x| x.floor() as isize);
            let mut best: Option<(f64, usize, [isize; 3])> = None;
            'radius: for r in 0..=2isize {
                for dk in -r..=r {
                    for dj in -r..=r {
                        for di in -r..=r {
                            if di.abs().max(dj.abs()).max(dk.abs()) != r {
                                continue;
                            }
                            let v = [c[0] + di, c[1] + dj, c[2] + dk];
                            if v[0] < 0
                                || v[1] < 0
                                || v[2] < 0
                                || v[0] >= nx
                                || v[1] >= ny
                                || v[2] >= nz
                            {
                                continue;
                            }
                            let lin = volume.index(v[0] as usize, v[1] as usize, v[2] as usize);
                            let e = voxel_element[lin];
                            if e == u32::MAX {
                                continue;
                            }
                            // Squared distance from the point to the cube of voxel v.
                            let d2: f64 = (0..3)
                                .map(|d| {
                                    let lo = v[d] as f64;
                                    let x = g[d];
                                    let t = if x < lo {
                                        lo - x
                                    } else if x > lo + 1.0 {
                                        x - lo - 1.0
                                    } else {
                                        0.0
                                    };
                                    t * t
                                })
                                .sum();
                            if best.is_none_or(|b| d2 < b.0) {
                                best = Some((d2, e as usize, v));
                            }
                        }
                    }
                }
                if best.is_some() {
                    break 'radius;
                }
            }
            let (_, e, v) = best.ok_or_else(|| {
                DeformError::Invalid(format!(
                    "embedding: point {pi} at {p:?} m is more than 2 voxels from any tissue voxel"
                ))
            })?;
            let xi: [f64; 3] = std::array::from_fn(|d| g[d] - v[d] as f64);
            let w: [f64; 8] = std::array::from_fn(|a| {
                (0..3)
                    .map(|d| {
                        if HEX_CORNERS[a][d] == 1 {
                            xi[d]
                        } else {
                            1.0 - xi[d]
                        }
                    })
                    .product()
            });
            element.push(e);
            weights.push(w);
        }
        Ok(Embedding {
            rest: points.to_vec(),
            element,
            weights,
        })
    }

    /// Number of embedded vertices.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when nothing is embedded.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// Positions under the nodal displacement `u` (`3·node + axis`, metres).
    pub fn deformed(&self, mesh: &HexMesh, u: &[f64]) -> Result<Vec<V3>> {
        if u.len() != 3 * mesh.nodes.len() {
            return Err(DeformError::Invalid(format!(
                "embedding: displacement has {} entries, expected 3 × {} nodes",
                u.len(),
                mesh.nodes.len()
            )));
        }
        let mut out = self.rest.clone();
        self.deformed_into(mesh, u, &mut out);
        Ok(out)
    }

    /// As [`Embedding::deformed`], into a caller buffer (lengths are not rechecked).
    pub fn deformed_into(&self, mesh: &HexMesh, u: &[f64], out: &mut [V3]) {
        for (i, o) in out.iter_mut().enumerate() {
            let nodes = &mesh.elements[self.element[i]];
            let mut p = self.rest[i];
            for (a, &n) in nodes.iter().enumerate() {
                let w = self.weights[i][a];
                for d in 0..3 {
                    p[d] += w * u[3 * n + d];
                }
            }
            *o = p;
        }
    }
}
