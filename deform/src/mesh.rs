//! Hexahedral meshes: one trilinear hex8 element per solid voxel (DESIGN.md,
//! "Elasticity"; thesis A.2).
//!
//! **Vertex order** (VTK_HEXAHEDRON, also the order of the element routine): on the
//! reference cell [−1, 1]³ the local nodes are
//! `0:(−,−,−) 1:(+,−,−) 2:(+,+,−) 3:(−,+,−) 4:(−,−,+) 5:(+,−,+) 6:(+,+,+) 7:(−,+,+)`.
//!
//! **Numbering of a voxel mesh** (deterministic): elements follow the voxel linear
//! index (`i` fastest) of the solid voxels; nodes are the voxel corners used by at
//! least one element, numbered in increasing order of their corner-grid linear index
//! `ci + (nx+1)·(cj + (ny+1)·ck)`. Shared corners are one node.

use crate::error::{DeformError, Result};
use crate::volume::Volume;

/// Corner offsets of the 8 local nodes, in the vertex order above, as 0/1 steps.
pub const HEX_CORNERS: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];

/// An unstructured mesh of 8-node hexahedra.
#[derive(Clone, Debug, PartialEq)]
pub struct HexMesh {
    /// Node coordinates, metres.
    pub nodes: Vec<[f64; 3]>,
    /// Element connectivity: 8 node indices per element, in the vertex order above.
    pub elements: Vec<[usize; 8]>,
    /// For a voxel mesh: the linear voxel index of each element (empty otherwise).
    pub element_voxel: Vec<usize>,
    /// For a voxel mesh: the corner-grid linear index of each node (empty otherwise).
    pub node_corner: Vec<usize>,
    /// For a voxel mesh: the voxel edge length (every element is this cube), metres.
    pub voxel_size_m: Option<f64>,
}

impl HexMesh {
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.elements.len()
    }

    /// The mesh of the solid (tissue and landmark) voxels of `volume`.
    pub fn from_volume(volume: &Volume) -> Result<Self> {
        let [nx, ny, nz] = volume.dims;
        let (cx, cy) = (nx + 1, ny + 1);
        let corner_count = cx * cy * (nz + 1);
        let solid: Vec<usize> = (0..volume.len())
            .filter(|&v| Volume::is_solid_label(volume.labels[v]))
            .collect();
        if solid.is_empty() {
            return Err(DeformError::Empty {
                what: "cannot mesh an empty volume: no tissue or landmark voxels",
            });
        }
        // Mark used corners, then number them in corner-index order.
        const UNUSED: usize = usize::MAX;
        let mut corner_node = vec![UNUSED; corner_count];
        let corner_of = |v: usize, c: &[usize; 3]| {
            let [i, j, k] = volume.ijk(v);
            (i + c[0]) + cx * ((j + c[1]) + cy * (k + c[2]))
        };
        for &v in &solid {
            for c in &HEX_CORNERS {
                corner_node[corner_of(v, c)] = 0;
            }
        }
        let mut node_corner = Vec::new();
        for (ci, slot) in corner_node.iter_mut().enumerate() {
            if *slot != UNUSED {
                *slot = node_corner.len();
                node_corner.push(ci);
            }
        }
        let h = volume.voxel_size_m;
        let o = volume.origin_m;
        let nodes = node_corner
            .iter()
            .map(|&ci| {
                let (i, j, k) = (ci % cx, (ci / cx) % cy, ci / (cx * cy));
                [
                    o[0] + i as f64 * h,
                    o[1] + j as f64 * h,
                    o[2] + k as f64 * h,
                ]
            })
            .collect();
        let elements = solid
            .iter()
            .map(|&v| {
                let mut e = [0usize; 8];
                for (slot, c) in e.iter_mut().zip(&HEX_CORNERS) {
                    *slot = corner_node[corner_of(v, c)];
                }
                e
            })
            .collect();
        Ok(HexMesh {
            nodes,
            elements,
            element_voxel: solid,
            node_corner,
            voxel_size_m: Some(h),
        })
    }

    /// Centre (mean of the 8 nodes) of element `e`.
    pub fn element_centre(&self, e: usize) -> [f64; 3] {
        let mut c = [0.0; 3];
        for &n in &self.elements[e] {
            for (cd, xd) in c.iter_mut().zip(self.nodes[n]) {
                *cd += xd / 8.0;
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::TISSUE;

    #[test]
    fn two_voxels_share_four_nodes() {
        let mut v = Volume::new([2, 1, 1], 0.5, [1.0, 0.0, 0.0]).unwrap();
        v.labels = vec![TISSUE, TISSUE];
        let m = HexMesh::from_volume(&v).unwrap();
        assert_eq!(m.element_count(), 2);
        assert_eq!(m.node_count(), 12);
        // Node 1 of element 0 is node 0 of element 1 (the shared face x = 1.5).
        assert_eq!(m.elements[0][1], m.elements[1][0]);
        assert_eq!(m.elements[0][2], m.elements[1][3]);
        assert_eq!(m.nodes[m.elements[1][6]], [2.0, 0.5, 0.5]);
        assert_eq!(m.element_centre(0), [1.25, 0.25, 0.25]);
    }

    #[test]
    fn empty_volume_is_an_error() {
        let v = Volume::new([2, 2, 2], 1.0, [0.0; 3]).unwrap();
        assert!(HexMesh::from_volume(&v).is_err());
    }
}
