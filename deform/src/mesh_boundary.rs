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

/// [`HEX_FACES`] for a box whose corners are numbered `i + 2j + 4k` (corner `(i, j, k)`,
/// each 0 or 1) instead of in VTK order, listed z−, z+, y−, y+, x−, x+; outward. Derived
/// from [`HEX_FACES`], so the two cannot disagree.
pub const BOX_CORNER_FACES: [[usize; 4]; 6] = {
    // VTK vertex → corner i + 2j + 4k, and the HEX_FACES index of each listed face.
    const VTK_TO_CORNER: [usize; 8] = [0, 1, 3, 2, 4, 5, 7, 6];
    const ORDER: [usize; 6] = [4, 5, 2, 3, 0, 1];
    let mut out = [[0; 4]; 6];
    let mut f = 0;
    while f < 6 {
        let mut v = 0;
        while v < 4 {
            out[f][v] = VTK_TO_CORNER[HEX_FACES[ORDER[f]][v]];
            v += 1;
        }
        f += 1;
    }
    out
};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_corner_faces_are_the_hex_faces_in_corner_numbering() {
        // Compared as its Debug text, which pins every entry as an array literal would.
        assert_eq!(
            format!("{BOX_CORNER_FACES:?}"),
            "[[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]"
        );
        // Outward: the normal (right-hand rule) points away from the box centre.
        let c = |n: usize| [(n & 1) as f64, ((n >> 1) & 1) as f64, (n >> 2) as f64];
        for f in BOX_CORNER_FACES {
            let [a, b, d] = [c(f[0]), c(f[1]), c(f[3])];
            let (u, v) = (
                [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
                [d[0] - a[0], d[1] - a[1], d[2] - a[2]],
            );
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let out: f64 = (0..3).map(|k| n[k] * (a[k] - 0.5)).sum();
            assert!(out > 0.0, "{f:?}");
        }
    }
}
