//! The outer faces of a hex mesh split into triangles (thesis A.4.1), the surface on
//! which the stretching energy is defined.
//!
//! A face is on the boundary when exactly one element uses it (the thesis's rule, "all
//! four nodes belong to fewer than 8 elements", also takes some faces inside concave
//! corners; counting face uses does not). Each quad `(n0, n1, n2, n3)`, counter-clockwise
//! seen from outside, becomes the triangles `(n0, n1, n2)` and `(n0, n2, n3)` as in
//! `getsrf.m`. The triangle vertices are the mesh nodes themselves, so `K_srf` is a
//! matrix on the mesh's own dofs (`3·node + axis`).

use super::TriSurface;
use crate::mesh::HexMesh;
use std::collections::HashMap;

/// Local faces of the hex8 vertex order of [`crate::mesh`], counter-clockwise seen
/// from outside: `x−, x+, y−, y+, z−, z+`.
pub const HEX_FACES: [[usize; 4]; 6] = [
    [0, 4, 7, 3],
    [1, 2, 6, 5],
    [0, 1, 5, 4],
    [3, 7, 6, 2],
    [0, 3, 2, 1],
    [4, 5, 6, 7],
];

/// Boundary quads of a hex mesh, outward orientation, ordered by (element, local face).
pub fn boundary_quads(mesh: &HexMesh) -> Vec<[usize; 4]> {
    let key = |q: [usize; 4]| {
        let mut k = q;
        k.sort_unstable();
        k
    };
    let mut count: HashMap<[usize; 4], u32> = HashMap::with_capacity(mesh.elements.len() * 3);
    for e in &mesh.elements {
        for f in &HEX_FACES {
            *count.entry(key(f.map(|a| e[a]))).or_insert(0) += 1;
        }
    }
    let mut out = Vec::new();
    for e in &mesh.elements {
        for f in &HEX_FACES {
            let q = f.map(|a| e[a]);
            if count[&key(q)] == 1 {
                out.push(q);
            }
        }
    }
    out
}

/// A triangulated boundary of a hex mesh whose vertices are mesh nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadSurface {
    /// The triangles, with `vertices[v]` = position of mesh node `nodes[v]`.
    pub surface: TriSurface,
    /// Mesh node of each surface vertex.
    pub nodes: Vec<usize>,
}

/// Boundary quads split into two triangles each; `keep(quad)` selects quads (e.g. those
/// above the antitragus cut). Vertices are renumbered; `nodes` maps them back.
pub fn boundary_triangles(mesh: &HexMesh, keep: impl Fn(&[usize; 4]) -> bool) -> QuadSurface {
    let mut map = vec![usize::MAX; mesh.nodes.len()];
    let mut nodes = Vec::new();
    let mut triangles = Vec::new();
    for q in boundary_quads(mesh) {
        if !keep(&q) {
            continue;
        }
        let v = q.map(|n| {
            if map[n] == usize::MAX {
                map[n] = nodes.len();
                nodes.push(n);
            }
            map[n]
        });
        triangles.push([v[0], v[1], v[2]]);
        triangles.push([v[0], v[2], v[3]]);
    }
    let vertices = nodes.iter().map(|&n| mesh.nodes[n]).collect();
    QuadSurface {
        surface: TriSurface {
            vertices,
            triangles,
        },
        nodes,
    }
}
