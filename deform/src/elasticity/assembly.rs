//! Global assembly of the stiffness matrix (thesis eq. 3.16).
//!
//! With the gather operator `Pₑ` that picks the 24 dofs of element `e` from `U`
//! (dof `3·node + axis`), the energy `½ UᵀKU = Σₑ ½ (PₑU)ᵀ kₑ (PₑU)` gives
//! `K = Σₑ Pₑᵀ kₑ Pₑ`.
//!
//! **Pattern once, values by column.** Column `3p + i` of `K` (node `p`, axis `i`) has a
//! row `3q + j` for every node `q` that shares an element with `p`. Each column is
//! filled by visiting the elements incident to `p` in increasing element index and,
//! inside each, the local nodes in vertex order; every entry therefore receives its
//! contributions in one fixed order, independent of how rayon splits the columns over
//! threads: the matrix is bit-identical for any thread count.
//!
//! The voxel fast path uses one 24×24 cube matrix for all elements; the general path
//! computes `kₑ` per element with the same routine ([`super::element::hex8_stiffness`]).
//!
//! Storage: [`SymCsc`] holds **both** triangles (a column is also a row), sorted row
//! indices, so `K x` is a parallel, deterministic loop over columns.

use super::element::{cube_stiffness, hex8_stiffness, ElementMatrix};
use super::Material;
use crate::error::{DeformError, Result};
use crate::mesh::HexMesh;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use rayon::prelude::*;

/// A symmetric sparse matrix stored in compressed sparse columns with both triangles
/// and sorted row indices in every column.
#[derive(Clone, Debug, PartialEq)]
pub struct SymCsc {
    /// Dimension (rows = columns).
    pub n: usize,
    /// Column pointers, length `n + 1`.
    pub col_ptr: Vec<usize>,
    /// Row indices, sorted within each column.
    pub row_idx: Vec<usize>,
    /// Values, aligned with `row_idx`.
    pub val: Vec<f64>,
}

impl SymCsc {
    /// Builds a matrix from CSC arrays, checking shape, sorting and symmetry of the
    /// pattern and values (to `1e-12` relative to the largest entry).
    pub fn from_parts(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        val: Vec<f64>,
    ) -> Result<Self> {
        use crate::error::check_len;
        check_len(
            "sparse matrix: column pointers (dimension + 1)",
            col_ptr.len(),
            n + 1,
        )?;
        if col_ptr[0] != 0 {
            return Err(DeformError::OutOfRange {
                what: "sparse matrix: first column pointer",
                value: col_ptr[0] as f64,
                expected: "0",
            });
        }
        check_len(
            "sparse matrix: row indices (the last column pointer)",
            row_idx.len(),
            col_ptr[n],
        )?;
        check_len(
            "sparse matrix: values (one per row index)",
            val.len(),
            row_idx.len(),
        )?;
        for c in 0..n {
            let in_column = |e| Err(DeformError::within(format!("sparse matrix: column {c}"), e));
            if col_ptr[c] > col_ptr[c + 1] {
                return in_column(DeformError::Degenerate {
                    what: "the column pointer decreases",
                    measured: vec![
                        ("pointer", col_ptr[c] as f64),
                        ("next pointer", col_ptr[c + 1] as f64),
                    ],
                });
            }
            let rows = &row_idx[col_ptr[c]..col_ptr[c + 1]];
            if let Some(&r) = rows.iter().find(|&&r| r >= n) {
                return in_column(DeformError::IndexOutOfBounds {
                    what: "row",
                    index: r,
                    len: n,
                });
            }
            if let Some(w) = rows.windows(2).find(|w| w[0] >= w[1]) {
                return in_column(DeformError::Degenerate {
                    what: "rows not sorted and unique",
                    measured: vec![("row", w[0] as f64), ("next row", w[1] as f64)],
                });
            }
        }
        let m = SymCsc {
            n,
            col_ptr,
            row_idx,
            val,
        };
        let scale = m.val.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for c in 0..n {
            for p in m.col_ptr[c]..m.col_ptr[c + 1] {
                let r = m.row_idx[p];
                match m.position(c, r) {
                    Some(q) if (m.val[q] - m.val[p]).abs() <= 1e-12 * scale => {}
                    q => {
                        return Err(DeformError::Degenerate {
                            what: "sparse matrix: an entry has no symmetric partner",
                            measured: vec![
                                ("row", r as f64),
                                ("column", c as f64),
                                ("value", m.val[p]),
                                ("partner value", q.map_or(f64::NAN, |q| m.val[q])),
                            ],
                        })
                    }
                }
            }
        }
        Ok(m)
    }

    /// Number of stored entries (both triangles).
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Index into `row_idx`/`val` of entry (row, col), if stored.
    pub fn position(&self, row: usize, col: usize) -> Option<usize> {
        let (s, e) = (self.col_ptr[col], self.col_ptr[col + 1]);
        self.row_idx[s..e].binary_search(&row).ok().map(|k| s + k)
    }

    /// Value of entry (row, col) (zero when not stored).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.position(row, col).map_or(0.0, |p| self.val[p])
    }

    /// Sum of the diagonal.
    pub fn trace(&self) -> f64 {
        (0..self.n).map(|c| self.get(c, c)).sum()
    }

    /// `y = A x` (parallel over columns; each `y_c` = column `c` · `x`, fixed order).
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.n);
        assert_eq!(y.len(), self.n);
        y.par_iter_mut().enumerate().for_each(|(c, yc)| {
            let (s, e) = (self.col_ptr[c], self.col_ptr[c + 1]);
            let mut acc = 0.0;
            for p in s..e {
                acc += self.val[p] * x[self.row_idx[p]];
            }
            *yc = acc;
        });
    }

    /// `xᵀ A x`.
    pub fn quadratic_form(&self, x: &[f64]) -> f64 {
        let mut y = vec![0.0; self.n];
        self.mul_vec(x, &mut y);
        x.iter().zip(&y).map(|(a, b)| a * b).sum()
    }

    /// A faer view of the full matrix (both triangles).
    pub fn as_faer(&self) -> SparseColMatRef<'_, usize, f64> {
        SparseColMatRef::new(
            SymbolicSparseColMatRef::new_checked(
                self.n,
                self.n,
                &self.col_ptr,
                None,
                &self.row_idx,
            ),
            &self.val,
        )
    }

    /// The upper triangle (rows ≤ column) as plain CSC arrays `(col_ptr, row_idx, val)`.
    pub fn upper_triangle(&self) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut cp = Vec::with_capacity(self.n + 1);
        let mut ri = Vec::with_capacity(self.nnz() / 2 + self.n);
        let mut va = Vec::with_capacity(self.nnz() / 2 + self.n);
        cp.push(0);
        for c in 0..self.n {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                if self.row_idx[p] <= c {
                    ri.push(self.row_idx[p]);
                    va.push(self.val[p]);
                }
            }
            cp.push(ri.len());
        }
        (cp, ri, va)
    }

    /// The principal submatrix on the dofs with `keep[dof] == true`, renumbered in
    /// increasing order (used to impose homogeneous Dirichlet conditions).
    pub fn submatrix(&self, keep: &[bool]) -> SymCsc {
        assert_eq!(keep.len(), self.n);
        let mut new_index = vec![usize::MAX; self.n];
        let mut m = 0;
        for (d, &k) in keep.iter().enumerate() {
            if k {
                new_index[d] = m;
                m += 1;
            }
        }
        let mut cp = vec![0];
        let mut ri = Vec::new();
        let mut va = Vec::new();
        for c in (0..self.n).filter(|&c| keep[c]) {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[p];
                if keep[r] {
                    ri.push(new_index[r]);
                    va.push(self.val[p]);
                }
            }
            cp.push(ri.len());
        }
        SymCsc {
            n: m,
            col_ptr: cp,
            row_idx: ri,
            val: va,
        }
    }
}

/// Node → incident elements (increasing element index), CSR layout.
fn node_elements(mesh: &HexMesh) -> (Vec<usize>, Vec<usize>) {
    let n = mesh.node_count();
    let mut count = vec![0usize; n + 1];
    for e in &mesh.elements {
        for &p in e {
            count[p + 1] += 1;
        }
    }
    for p in 0..n {
        count[p + 1] += count[p];
    }
    let mut fill = count.clone();
    let mut elems = vec![0usize; count[n]];
    for (ei, e) in mesh.elements.iter().enumerate() {
        for &p in e {
            elems[fill[p]] = ei;
            fill[p] += 1;
        }
    }
    (count, elems)
}

fn check_mesh(mesh: &HexMesh) -> Result<()> {
    let n = mesh.node_count();
    if mesh.elements.is_empty() {
        return Err(DeformError::Empty {
            what: "stiffness: mesh has no elements",
        });
    }
    crate::error::check_element_nodes("stiffness", &mesh.elements, n)
}

/// Sorted, unique neighbour nodes of node `p` (nodes sharing an element), into `nbr`.
fn neighbours(mesh: &HexMesh, inc: &[usize], nbr: &mut Vec<usize>) {
    nbr.clear();
    for &e in inc {
        nbr.extend_from_slice(&mesh.elements[e]);
    }
    nbr.sort_unstable();
    nbr.dedup();
}

/// Scatter into a [`SymCsc`]; `ke(e)` returns element `e`'s matrix.
///
/// Two passes over node chunks: the first counts each node's neighbours (column
/// lengths, prefix-summed into `col_ptr`), the second fills every chunk's disjoint
/// slice of `row_idx`/`val` in place, in parallel.
fn assemble_with<'a, F>(mesh: &HexMesh, ke: F) -> SymCsc
where
    F: Fn(usize) -> &'a ElementMatrix + Sync,
{
    let n_nodes = mesh.node_count();
    let (ne_ptr, ne) = node_elements(mesh);
    const CHUNK: usize = 1024;
    let n_chunks = n_nodes.div_ceil(CHUNK);
    let chunk_nodes = |ci: usize| ci * CHUNK..((ci + 1) * CHUNK).min(n_nodes);
    // Pass 1: neighbour counts.
    let counts: Vec<usize> = (0..n_chunks)
        .into_par_iter()
        .flat_map_iter(|ci| {
            let mut nbr = Vec::with_capacity(64);
            chunk_nodes(ci)
                .map(|p| {
                    neighbours(mesh, &ne[ne_ptr[p]..ne_ptr[p + 1]], &mut nbr);
                    nbr.len()
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut col_ptr = Vec::with_capacity(3 * n_nodes + 1);
    col_ptr.push(0usize);
    for &m in &counts {
        for _ in 0..3 {
            let last = *col_ptr.last().expect("non-empty");
            col_ptr.push(last + 3 * m);
        }
    }
    let nnz = col_ptr[3 * n_nodes];
    let mut row_idx = vec![0usize; nnz];
    let mut val = vec![0.0f64; nnz];
    // Disjoint output slices per chunk.
    let mut parts = Vec::with_capacity(n_chunks);
    {
        let (mut rest_r, mut rest_v) = (&mut row_idx[..], &mut val[..]);
        for ci in 0..n_chunks {
            let r = chunk_nodes(ci);
            let len = col_ptr[3 * r.end] - col_ptr[3 * r.start];
            let (a, b) = rest_r.split_at_mut(len);
            let (c, d) = rest_v.split_at_mut(len);
            parts.push((ci, a, c));
            rest_r = b;
            rest_v = d;
        }
    }
    // Pass 2: fill.
    parts.into_par_iter().for_each(|(ci, rows, vals)| {
        let mut nbr = Vec::with_capacity(64);
        let mut col: Vec<f64> = Vec::with_capacity(3 * 27 * 3);
        let base = col_ptr[3 * chunk_nodes(ci).start];
        for p in chunk_nodes(ci) {
            let inc = &ne[ne_ptr[p]..ne_ptr[p + 1]];
            neighbours(mesh, inc, &mut nbr);
            let m = nbr.len();
            col.clear();
            col.resize(9 * m, 0.0); // [axis i][neighbour k][axis j]
            for &e in inc {
                let k = ke(e);
                let conn = &mesh.elements[e];
                for (a, _) in conn.iter().enumerate().filter(|&(_, &q)| q == p) {
                    for (b, &q) in conn.iter().enumerate() {
                        let kq = nbr.binary_search(&q).expect("neighbour");
                        for i in 0..3 {
                            for j in 0..3 {
                                // K[3q+j, 3p+i] += kₑ[3b+j, 3a+i]
                                col[(i * m + kq) * 3 + j] += k[3 * b + j][3 * a + i];
                            }
                        }
                    }
                }
            }
            let off = col_ptr[3 * p] - base;
            for i in 0..3 {
                for (kq, &q) in nbr.iter().enumerate() {
                    for j in 0..3 {
                        let at = off + (i * m + kq) * 3 + j;
                        rows[at] = 3 * q + j;
                        vals[at] = col[(i * m + kq) * 3 + j];
                    }
                }
            }
        }
    });
    SymCsc {
        n: 3 * n_nodes,
        col_ptr,
        row_idx,
        val,
    }
}

/// Stiffness matrix of `mesh`. For a voxel mesh (`voxel_size_m` set) the cube matrix
/// is computed once and reused for every element (fast path); otherwise every element
/// goes through the general routine.
pub fn assemble_stiffness(mesh: &HexMesh, material: Material) -> Result<SymCsc> {
    check_mesh(mesh)?;
    let lame = material.lame()?;
    match mesh.voxel_size_m {
        Some(h) => {
            let k = cube_stiffness(h, lame)?;
            Ok(assemble_with(mesh, |_| &k))
        }
        None => assemble_stiffness_general(mesh, material),
    }
}

/// Stiffness matrix with the general path for every element (whatever the mesh kind).
pub fn assemble_stiffness_general(mesh: &HexMesh, material: Material) -> Result<SymCsc> {
    check_mesh(mesh)?;
    let lame = material.lame()?;
    let kes: Vec<ElementMatrix> = mesh
        .elements
        .par_iter()
        .enumerate()
        .map(|(ei, e)| {
            let x: [[f64; 3]; 8] = std::array::from_fn(|a| mesh.nodes[e[a]]);
            hex8_stiffness(&x, lame)
                .map_err(|err| DeformError::within(format!("element {ei}"), err))
        })
        .collect::<Result<_>>()?;
    Ok(assemble_with(mesh, |e| &kes[e]))
}
