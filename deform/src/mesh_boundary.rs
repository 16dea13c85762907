//! Boundary faces of a hex mesh: the element faces that belong to exactly one element.
//!
//! Local faces of the VTK hexahedron ([`crate::mesh`] vertex order), each listed
//! counter-clockwise seen from outside (outward normal by the right-hand rule):
//! `x−: 0 4 7 3`, `x+: 1 2 6 5`, `y−: 0 1 5 4`, `y+: 3 7 6 2`, `z−: 0 3 2 1`, `z+: 4 5 6 7`.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use crate::mesh::HexMesh;
use std::collections::HashMap;

/// Local vertex indices of the 6 faces, outward orientation.
pub const HEX_FACES: [[usize; 4]; 6] = [
    [0, 4, 7, 3],
    [1, 2, 6, 5],
    [0, 1, 5, 4],
    [3, 7, 6, 2],
    [0, 3, 2, 1],
    [4, 5, 6, 7],
];

/// A boundary quad: its 4 nodes (outward orientation), element and local face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundaryFace {
    /// Node indices, counter-clockwise seen from outside.
    pub nodes: [usize; 4],
    /// Element owning the face.
    pub element: usize,
    /// Local face index into [`HEX_FACES`].
    pub local_face: usize,
}

impl HexMesh {
    /// Faces used by exactly one element, ordered by (element, local face).
    pub fn boundary_faces(&self) -> Vec<BoundaryFace> {
        let mut count: HashMap<[usize; 4], u32> = HashMap::with_capacity(self.elements.len() * 3);
        let key = |e: &[usize; 8], f: &[usize; 4]| {
            let mut k = [e[f[0]], e[f[1]], e[f[2]], e[f[3]]];
            k.sort_unstable();
            k
        };
        for e in &self.elements {
            for f in &HEX_FACES {
                *count.entry(key(e, f)).or_insert(0) += 1;
            }
        }
        let mut out = Vec::new();
        for (ei, e) in self.elements.iter().enumerate() {
            for (fi, f) in HEX_FACES.iter().enumerate() {
                if count[&key(e, f)] == 1 {
                    out.push(BoundaryFace {
                        nodes: [e[f[0]], e[f[1]], e[f[2]], e[f[3]]],
                        element: ei,
                        local_face: fi,
                    });
                }
            }
        }
        out
    }
}
