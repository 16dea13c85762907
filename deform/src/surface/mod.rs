//! Triangulated surfaces of the undeformed ear model (thesis 3.3.2, A.3, A.4.1).
//!
//! Two surfaces serve the two smoothness measures:
//!
//! * **Marching surface** ([`marching`]): an iso-surface of the labelled volume, used for
//!   **curvature** (thesis 3.3.2 used VTK's marching cubes for it). Its vertices lie on
//!   (a smoothed version of) the true tissue boundary, so a cubic fit to a vertex
//!   neighbourhood sees the ear's shape, not the voxel staircase. Each vertex is
//!   embedded in a hex element ([`embed`]) and moves with the displacement field U of
//!   the elastic model: one connectivity for all θ and frames.
//! * **Boundary quads split into triangles** ([`quads`]): the outer faces of the hex
//!   mesh, each split along a diagonal (thesis A.4.1), used for the **surface energy**.
//!   Its vertices *are* mesh nodes, so the stretching energy is exactly a quadratic form
//!   `½ UᵀK_srfU` in the elastic model's own degrees of freedom (no interpolation), and
//!   the staircase does not matter for a stretching measure (a flat face stretched by U
//!   is measured correctly; curvature of a staircase would be meaningless).
//!
//! [`align`] puts the ear in its principal frame (A.3.1) and [`sweep`] finds the part
//! above the antitragus (A.3.3).

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod align;
pub mod embed;
pub mod marching;
pub mod quads;
pub mod shape_surface;
pub mod sweep;
pub mod topology;

#[cfg(test)]
pub(crate) mod tests;

pub use align::{align_principal, AlignParams, Alignment};
pub use embed::{EmbeddedBasis, Embedding, PositionSweep};
pub use marching::{marching_surface, MarchingParams};
pub use quads::{boundary_quads, boundary_triangles, QuadSurface};
pub use shape_surface::{acoustic_shape_surface, shape_surface, AcousticSurface};
pub use sweep::{plane_sweep, SweepParams, SweepResult};

use nalgebra::Vector3;

/// A triangle mesh: vertex positions (metres) and counter-clockwise triangles (normal
/// `(v1 − v0) × (v2 − v0)` pointing out of the tissue).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct TriSurface {
    /// Vertex positions, metres.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles (vertex indices), outward orientation.
    pub triangles: Vec<[usize; 3]>,
}

impl TriSurface {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }

    /// Total area, m².
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| 0.5 * Vector3::from(self.face_normal_raw(t)).norm())
            .sum()
    }

    /// `(v1 − v0) × (v2 − v0)` (twice the area times the unit normal).
    pub fn face_normal_raw(&self, t: &[usize; 3]) -> [f64; 3] {
        let [a, b, c] = t.map(|i| self.vertices[i]);
        let [a, b, c] = [a, b, c].map(Vector3::from);
        (b - a).cross(&(c - a)).into()
    }

    /// Sorted, deduplicated neighbour lists of every vertex (edges of the triangles).
    pub fn vertex_neighbours(&self) -> Vec<Vec<usize>> {
        let mut nb: Vec<Vec<usize>> = vec![Vec::new(); self.vertices.len()];
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                nb[a].push(b);
                nb[b].push(a);
            }
        }
        for l in nb.iter_mut() {
            l.sort_unstable();
            l.dedup();
        }
        nb
    }

    /// Connected components of the triangles (through shared vertices): a component
    /// label per triangle and the number of components.
    pub fn triangle_components(&self) -> (Vec<usize>, usize) {
        let mut parent: Vec<usize> = (0..self.vertices.len()).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for t in &self.triangles {
            let r0 = find(&mut parent, t[0]);
            for &v in &t[1..] {
                let r = find(&mut parent, v);
                if r != r0 {
                    parent[r] = r0;
                }
            }
        }
        let mut label = vec![usize::MAX; self.vertices.len()];
        let mut count = 0;
        let out = self
            .triangles
            .iter()
            .map(|t| {
                let r = find(&mut parent, t[0]);
                if label[r] == usize::MAX {
                    label[r] = count;
                    count += 1;
                }
                label[r]
            })
            .collect();
        (out, count)
    }

    /// The sub-surface of the triangles for which `keep` is true, with vertices
    /// renumbered; also returns, for each new vertex, its index in `self`.
    pub fn subset(&self, keep: impl Fn(usize) -> bool) -> (TriSurface, Vec<usize>) {
        let mut map = vec![usize::MAX; self.vertices.len()];
        let mut old = Vec::new();
        let mut tris = Vec::new();
        for (i, t) in self.triangles.iter().enumerate() {
            if !keep(i) {
                continue;
            }
            tris.push(t.map(|v| {
                if map[v] == usize::MAX {
                    map[v] = old.len();
                    old.push(v);
                }
                map[v]
            }));
        }
        let vertices = old.iter().map(|&v| self.vertices[v]).collect();
        (
            TriSurface {
                vertices,
                triangles: tris,
            },
            old,
        )
    }

    /// The largest connected component (by triangle count; ties: the first).
    pub fn largest_component(&self) -> (TriSurface, Vec<usize>) {
        let (label, n) = self.triangle_components();
        let mut size = vec![0usize; n];
        for &l in &label {
            size[l] += 1;
        }
        let best = (0..n)
            .max_by_key(|&c| (size[c], std::cmp::Reverse(c)))
            .unwrap_or(0);
        self.subset(|t| label[t] == best)
    }
}
