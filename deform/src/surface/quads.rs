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

/// Boundary quads of a hex mesh, outward orientation, ordered by (element, local face):
/// the node quadruples of [`HexMesh::boundary_faces`].
pub fn boundary_quads(mesh: &HexMesh) -> Vec<[usize; 4]> {
    mesh.boundary_faces().into_iter().map(|f| f.nodes).collect()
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
