//! Geometric nested-dissection ordering of a voxel mesh (George 1973).
//!
//! On a voxel mesh an element couples only nodes on neighbouring corner planes, so the
//! nodes of one corner plane `x_a = m` separate the nodes with `x_a < m` from those with
//! `x_a > m`. The ordering recursively splits the node set along the axis of largest
//! extent at the median plane, numbers the two halves first (recursively) and the
//! separator last; leaves of ≤ 64 nodes keep the mesh order. The 3 dofs of a node stay
//! together (`3p, 3p+1, 3p+2`).
//!
//! The ordering is a pure function of the mesh (deterministic). It is passed to faer's
//! symbolic Cholesky as `SymmetricOrdering::Custom`.

use crate::mesh::HexMesh;

const LEAF: usize = 64;

/// Nested-dissection order of the nodes: `order[k]` is the node eliminated k-th.
/// Uses the integer corner coordinates `round((x − x_min)/h)`; for a mesh without a
/// voxel size the smallest edge of element 0 is used as `h` (any permutation is valid;
/// only fill depends on it).
pub fn nested_dissection_nodes(mesh: &HexMesh) -> Vec<usize> {
    let n = mesh.node_count();
    if n == 0 {
        return Vec::new();
    }
    let h = mesh.voxel_size_m.unwrap_or_else(|| {
        let e = &mesh.elements[0];
        let a = mesh.nodes[e[0]];
        (1..8)
            .map(|k| {
                let b = mesh.nodes[e[k]];
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .fold(f64::INFINITY, f64::min)
    });
    let mut min = [f64::INFINITY; 3];
    for p in &mesh.nodes {
        for d in 0..3 {
            min[d] = min[d].min(p[d]);
        }
    }
    let coords: Vec<[i64; 3]> = mesh
        .nodes
        .iter()
        .map(|p| std::array::from_fn(|d| ((p[d] - min[d]) / h).round() as i64))
        .collect();
    let mut nodes: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n);
    dissect(&mut nodes, &coords, &mut out);
    out
}

fn dissect(nodes: &mut [usize], c: &[[i64; 3]], out: &mut Vec<usize>) {
    if nodes.len() <= LEAF {
        nodes.sort_unstable();
        out.extend_from_slice(nodes);
        return;
    }
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for &p in nodes.iter() {
        for d in 0..3 {
            lo[d] = lo[d].min(c[p][d]);
            hi[d] = hi[d].max(c[p][d]);
        }
    }
    let axis = (0..3).max_by_key(|&d| (hi[d] - lo[d], d)).expect("3 axes");
    if hi[axis] - lo[axis] < 2 {
        nodes.sort_unstable();
        out.extend_from_slice(nodes);
        return;
    }
    // Median plane, kept strictly inside so both halves are non-empty.
    let mut vals: Vec<i64> = nodes.iter().map(|&p| c[p][axis]).collect();
    let mid = vals.len() / 2;
    let (_, m, _) = vals.select_nth_unstable(mid);
    let m = (*m).clamp(lo[axis] + 1, hi[axis] - 1);
    let mut left = Vec::new();
    let mut right = Vec::new();
    let mut sep = Vec::new();
    for &p in nodes.iter() {
        match c[p][axis].cmp(&m) {
            std::cmp::Ordering::Less => left.push(p),
            std::cmp::Ordering::Greater => right.push(p),
            std::cmp::Ordering::Equal => sep.push(p),
        }
    }
    dissect(&mut left, c, out);
    dissect(&mut right, c, out);
    sep.sort_unstable();
    out.extend_from_slice(&sep);
}

/// The node order expanded to dofs (`3p, 3p+1, 3p+2` per node).
pub fn nested_dissection_dofs(mesh: &HexMesh) -> Vec<usize> {
    nested_dissection_nodes(mesh)
        .into_iter()
        .flat_map(|p| [3 * p, 3 * p + 1, 3 * p + 2])
        .collect()
}
