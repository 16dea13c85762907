//! Geometric nested-dissection ordering of a voxel mesh (George 1973).
//!
//! On a voxel mesh an element couples only nodes on neighbouring corner planes, so the
//! nodes of one corner plane `x_a = m` separate the nodes with `x_a < m` from those with
//! `x_a > m`. The ordering recursively splits the node set at a median plane, numbers
//! the two halves first (recursively) and the separator last; leaves of ≤ 64 nodes keep
//! the mesh order. Of the three axes it cuts the one whose median plane holds the fewest
//! nodes (on a box: the longest axis, George's choice; on a curved shell this avoids
//! cutting along the shell). The 3 dofs of a node stay together (`3p, 3p+1, 3p+2`).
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
    // sides[p][a]: bit 0 if node p has an element below it along axis a (spanning
    // [x_a − 1, x_a]), bit 1 if it has one above.
    let mut sides = vec![[0u8; 3]; n];
    for e in &mesh.elements {
        let lo: [i64; 3] =
            std::array::from_fn(|a| e.iter().map(|&p| coords[p][a]).min().unwrap_or(0));
        for &p in e {
            for a in 0..3 {
                sides[p][a] |= if coords[p][a] == lo[a] { 2 } else { 1 };
            }
        }
    }
    let mut nodes: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n);
    dissect(
        &mut nodes,
        &Lattice {
            c: &coords,
            sides: &sides,
        },
        &mut out,
    );
    out
}

/// Integer corner coordinates of the nodes and which sides they have elements on.
struct Lattice<'a> {
    c: &'a [[i64; 3]],
    sides: &'a [[u8; 3]],
}

impl Lattice<'_> {
    /// Where node p goes when the set is cut at plane `x_axis = m`: −1 left, +1 right,
    /// 0 separator. A node on the plane belongs to the separator only if it has elements
    /// on both sides; one that touches elements on one side only joins that side (no
    /// element couples it to the other), which keeps separators small at the rims of
    /// thin walls.
    fn side(&self, p: usize, axis: usize, m: i64) -> i8 {
        match self.c[p][axis].cmp(&m) {
            std::cmp::Ordering::Less => -1,
            std::cmp::Ordering::Greater => 1,
            std::cmp::Ordering::Equal => match self.sides[p][axis] {
                1 => -1,
                2 => 1,
                _ => 0,
            },
        }
    }
}

fn dissect(nodes: &mut [usize], lat: &Lattice<'_>, out: &mut Vec<usize>) {
    let c = lat.c;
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
    // Of the axes long enough to split, the one whose median plane holds the fewest
    // nodes (the smallest separator; ties: the longer axis). On a box this is the
    // longest axis, as in George's ordering; on a curved shell it avoids cutting along
    // the shell.
    let mut best: Option<(usize, i64, usize)> = None; // (separator size, plane, axis)
    for axis in 0..3 {
        if hi[axis] - lo[axis] < 2 {
            continue;
        }
        let mut vals: Vec<i64> = nodes.iter().map(|&p| c[p][axis]).collect();
        vals.sort_unstable();
        // Candidate planes at the 40, 45, 50, 55 and 60 % quantiles (a wider range, to
        // 30–70 %, gave more fill on the phantom; a finer one the same), kept strictly
        // inside so both halves are non-empty; the median wins ties.
        for q in [50usize, 45, 55, 40, 60] {
            let m = vals[vals.len() * q / 100].clamp(lo[axis] + 1, hi[axis] - 1);
            let sep = nodes.iter().filter(|&&p| lat.side(p, axis, m) == 0).count();
            let better = match best {
                None => true,
                Some((s, _, a)) => sep < s || (sep == s && hi[axis] - lo[axis] > hi[a] - lo[a]),
            };
            if better {
                best = Some((sep, m, axis));
            }
        }
    }
    let Some((_, m, axis)) = best else {
        nodes.sort_unstable();
        out.extend_from_slice(nodes);
        return;
    };
    let mut left = Vec::new();
    let mut right = Vec::new();
    let mut sep = Vec::new();
    for &p in nodes.iter() {
        match lat.side(p, axis, m) {
            -1 => left.push(p),
            1 => right.push(p),
            _ => sep.push(p),
        }
    }
    dissect(&mut left, lat, out);
    dissect(&mut right, lat, out);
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
