//! The surface stretching energy (thesis 3.3, A.4.2; derivation in the doc of
//! [`super`]): each boundary triangle's membrane stiffness, assembled on the hex
//! mesh's dofs as a symmetric sparse matrix (the elastic model's [`SymCsc`]), and the
//! energy `½ uᵀK_srf u`.

use crate::elasticity::assembly::SymCsc;
use crate::error::Result;
use crate::surface::QuadSurface;
use nalgebra::Vector3;

/// Element stretching stiffness (9 × 9, row major, dofs `3·local + axis`) of the
/// triangle `x` (eq. 3.40–3.44, α = I), and its area.
pub fn triangle_stretch_stiffness(x: [[f64; 3]; 3]) -> Option<([f64; 81], f64)> {
    let [x0, x1, x2] = x.map(Vector3::from);
    let e12 = x1 - x0;
    let l12 = e12.norm();
    let nrm = e12.cross(&(x2 - x0));
    let ln = nrm.norm();
    if !(l12 > 0.0 && ln > 0.0) {
        return None;
    }
    let u = e12 * (1.0 / l12);
    let w = nrm * (1.0 / ln);
    let v = w.cross(&u);
    let c: [[f64; 2]; 3] = [x0, x1, x2].map(|p| [u.dot(&(p - x0)), v.dot(&(p - x0))]);
    let a2 = (c[1][0] - c[0][0]) * (c[2][1] - c[0][1]) - (c[2][0] - c[0][0]) * (c[1][1] - c[0][1]);
    let area = 0.5 * a2;
    let dndu = [
        (c[1][1] - c[2][1]) / a2,
        (c[2][1] - c[0][1]) / a2,
        (c[0][1] - c[1][1]) / a2,
    ];
    let dndv = [
        (c[2][0] - c[1][0]) / a2,
        (c[0][0] - c[2][0]) / a2,
        (c[1][0] - c[0][0]) / a2,
    ];
    let mut b = [[0.0; 9]; 2];
    for a in 0..3 {
        for d in 0..3 {
            b[0][3 * a + d] = dndu[a] * u[d];
            b[1][3 * a + d] = dndv[a] * v[d];
        }
    }
    let mut k = [0.0; 81];
    for i in 0..9 {
        for j in 0..9 {
            k[i * 9 + j] = area * (b[0][i] * b[0][j] + b[1][i] * b[1][j]);
        }
    }
    Some((k, area))
}

/// `K_srf` on `node_count` mesh nodes from triangles over mesh nodes: `positions[v]` and
/// `nodes[v]` are the position and mesh node of triangle vertex `v`. Degenerate
/// (zero-area) triangles are skipped.
pub fn surface_stiffness(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
    nodes: &[usize],
    node_count: usize,
) -> Result<SymCsc> {
    crate::error::check_len(
        "surface stiffness: positions (one per node id)",
        positions.len(),
        nodes.len(),
    )?;
    crate::error::check_indices("surface stiffness: node", nodes, node_count)?;
    // Node adjacency (sorted, with self) from the triangles.
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); node_count];
    for t in triangles {
        for &a in t {
            for &b in t {
                nbr[nodes[a]].push(nodes[b]);
            }
        }
    }
    for l in nbr.iter_mut() {
        l.sort_unstable();
        l.dedup();
    }
    let mut start = vec![0usize; node_count + 1];
    for a in 0..node_count {
        start[a + 1] = start[a] + nbr[a].len();
    }
    let mut blocks = vec![[[0.0f64; 3]; 3]; start[node_count]];
    for t in triangles {
        let Some((k, _)) = triangle_stretch_stiffness(t.map(|v| positions[v])) else {
            continue;
        };
        for (la, &va) in t.iter().enumerate() {
            let a = nodes[va];
            for (lb, &vb) in t.iter().enumerate() {
                let b = nodes[vb];
                let pos = start[a] + nbr[a].binary_search(&b).expect("adjacency");
                for i in 0..3 {
                    for j in 0..3 {
                        blocks[pos][i][j] += k[(3 * la + i) * 9 + 3 * lb + j];
                    }
                }
            }
        }
    }
    // Column 3a+i holds rows 3b+j with value K[3b+j][3a+i] = block(a,b)[i][j] (symmetry).
    let n = 3 * node_count;
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(9 * start[node_count]);
    let mut val = Vec::with_capacity(9 * start[node_count]);
    col_ptr.push(0);
    for a in 0..node_count {
        for i in 0..3 {
            for (q, &b) in nbr[a].iter().enumerate() {
                for j in 0..3 {
                    row_idx.push(3 * b + j);
                    val.push(blocks[start[a] + q][i][j]);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    SymCsc::from_parts(n, col_ptr, row_idx, val)
}

/// `K_srf` of a boundary-triangle surface of a hex mesh with `node_count` nodes.
pub fn surface_stiffness_of(quads: &QuadSurface, node_count: usize) -> Result<SymCsc> {
    surface_stiffness(
        &quads.surface.vertices,
        &quads.surface.triangles,
        &quads.nodes,
        node_count,
    )
}

/// Stretching energy `½ UᵀK_srfU` (eq. 3.45).
pub fn surface_energy(k_srf: &SymCsc, u: &[f64]) -> Result<f64> {
    crate::error::check_len(
        "surface energy: displacement entries (the order of K_srf)",
        u.len(),
        k_srf.n,
    )?;
    Ok(0.5 * k_srf.quadratic_form(u))
}

#[cfg(test)]
#[path = "stretching_tests.rs"]
mod tests;
