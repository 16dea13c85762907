//! Surface vertices embedded in the hex elements of a voxel mesh, so that a nodal
//! displacement field U moves them without re-meshing (DESIGN.md, "Surfaces").
//!
//! A vertex `p` in element `e` (a voxel cube `[b, b + h]³`) has local coordinates
//! `ξ = (p − b)/h` and trilinear weights `w_a = Π_d (ξ_d if corner a is at + along d,
//! else 1 − ξ_d)` over the 8 nodes in the vertex order of [`crate::mesh`]; then
//!
//! ```text
//! p(U) = p + Σ_a w_a U_{node(e, a)}
//! ```
//!
//! is the position of the material point under the elastic model's own (trilinear)
//! displacement interpolation (thesis eq. 3.5).
//!
//! **Which element.** The element of the voxel containing `p`. A marching-surface vertex
//! of a smoothed field can lie just outside the tissue, in an air voxel; it is then
//! attached to the nearest solid voxel among the 26 neighbours (nearest by distance from
//! `p` to the cube), and its weights extrapolate the trilinear field slightly (they
//! still sum to 1 and reproduce any affine, in particular rigid, displacement exactly).
//! With a search radius of 2 voxels as a fallback; beyond that it is an error.

use crate::error::{DeformError, Result};
use crate::mesh::{HexMesh, HEX_CORNERS};
use crate::volume::Volume;
use faer::MatRef;
use rayon::prelude::*;

/// Element and trilinear weights of every embedded vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct Embedding {
    /// Rest positions, metres.
    pub rest: Vec<[f64; 3]>,
    /// Element of each vertex.
    pub element: Vec<usize>,
    /// Trilinear weights over the element's 8 nodes (mesh vertex order); sum to 1.
    pub weights: Vec<[f64; 8]>,
}

impl Embedding {
    /// Embeds `points` in the voxel mesh `mesh` built from `volume`
    /// ([`HexMesh::from_volume`]).
    pub fn new(points: &[[f64; 3]], volume: &Volume, mesh: &HexMesh) -> Result<Self> {
        crate::error::check_len(
            "embedding: the mesh is not a voxel mesh: element_voxel entries (one per element)",
            mesh.element_voxel.len(),
            mesh.elements.len(),
        )?;
        let h = volume.voxel_size_m;
        if mesh.voxel_size_m.is_some_and(|m| (m - h).abs() > 1e-12 * h) {
            return Err(DeformError::Degenerate {
                what: "embedding: mesh and volume voxel sizes differ",
                measured: vec![
                    ("mesh voxel size (m)", mesh.voxel_size_m.unwrap_or(f64::NAN)),
                    ("volume voxel size (m)", h),
                ],
            });
        }
        let mut voxel_element = vec![u32::MAX; volume.len()];
        for (e, &v) in mesh.element_voxel.iter().enumerate() {
            if v >= volume.len() {
                return Err(DeformError::within(
                    format!("embedding: mesh element {e} (mesh from another volume?)"),
                    DeformError::IndexOutOfBounds {
                        what: "voxel",
                        index: v,
                        len: volume.len(),
                    },
                ));
            }
            voxel_element[v] = e as u32;
        }
        let [nx, ny, nz] = volume.dims.map(|d| d as isize);
        let o = volume.origin_m;
        let mut element = Vec::with_capacity(points.len());
        let mut weights = Vec::with_capacity(points.len());
        for (pi, p) in points.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(DeformError::NotFinite {
                    what: "embedding: point",
                    index: Some(pi),
                    value: p.to_vec(),
                });
            }
            let g: [f64; 3] = std::array::from_fn(|d| (p[d] - o[d]) / h);
            let c: [isize; 3] = g.map(|x| x.floor() as isize);
            let mut best: Option<(f64, usize, [isize; 3])> = None;
            'radius: for r in 0..=2isize {
                for dk in -r..=r {
                    for dj in -r..=r {
                        for di in -r..=r {
                            if di.abs().max(dj.abs()).max(dk.abs()) != r {
                                continue;
                            }
                            let v = [c[0] + di, c[1] + dj, c[2] + dk];
                            if v[0] < 0
                                || v[1] < 0
                                || v[2] < 0
                                || v[0] >= nx
                                || v[1] >= ny
                                || v[2] >= nz
                            {
                                continue;
                            }
                            let lin = volume.index(v[0] as usize, v[1] as usize, v[2] as usize);
                            let e = voxel_element[lin];
                            if e == u32::MAX {
                                continue;
                            }
                            // Squared distance from the point to the cube of voxel v.
                            let d2: f64 = (0..3)
                                .map(|d| {
                                    let lo = v[d] as f64;
                                    let x = g[d];
                                    let t = if x < lo {
                                        lo - x
                                    } else if x > lo + 1.0 {
                                        x - lo - 1.0
                                    } else {
                                        0.0
                                    };
                                    t * t
                                })
                                .sum();
                            if best.is_none_or(|b| d2 < b.0) {
                                best = Some((d2, e as usize, v));
                            }
                        }
                    }
                }
                if best.is_some() {
                    break 'radius;
                }
            }
            let (_, e, v) = best.ok_or_else(|| {
                DeformError::within(
                    format!("embedding: point {pi}"),
                    DeformError::NoSolution {
                        what: "no tissue voxel within 2 voxels of the point",
                        searched: vec![("x (m)", p[0]), ("y (m)", p[1]), ("z (m)", p[2])],
                    },
                )
            })?;
            let xi: [f64; 3] = std::array::from_fn(|d| g[d] - v[d] as f64);
            let w: [f64; 8] = std::array::from_fn(|a| {
                (0..3)
                    .map(|d| {
                        if HEX_CORNERS[a][d] == 1 {
                            xi[d]
                        } else {
                            1.0 - xi[d]
                        }
                    })
                    .product()
            });
            element.push(e);
            weights.push(w);
        }
        Ok(Embedding {
            rest: points.to_vec(),
            element,
            weights,
        })
    }

    /// Number of embedded vertices.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when nothing is embedded.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// Positions under the nodal displacement `u` (`3·node + axis`, metres).
    pub fn deformed(&self, mesh: &HexMesh, u: &[f64]) -> Result<Vec<[f64; 3]>> {
        crate::error::check_len(
            "embedding: displacement entries (3 per node)",
            u.len(),
            3 * mesh.nodes.len(),
        )?;
        let mut out = self.rest.clone();
        self.deformed_into(mesh, u, &mut out);
        Ok(out)
    }

    /// As [`Embedding::deformed`], into a caller buffer (lengths are not rechecked).
    pub fn deformed_into(&self, mesh: &HexMesh, u: &[f64], out: &mut [[f64; 3]]) {
        for (i, o) in out.iter_mut().enumerate() {
            let nodes = &mesh.elements[self.element[i]];
            let mut p = self.rest[i];
            for (a, &n) in nodes.iter().enumerate() {
                let w = self.weights[i][a];
                for d in 0..3 {
                    p[d] += w * u[3 * n + d];
                }
            }
            *o = p;
        }
    }
}

/// Embedded positions as an affine function of the coefficients `g` of a displacement
/// basis `U = Φg` (Φ: 3n × m, e.g. the landmark-space Φ):
///
/// ```text
/// p_i(g) = p_i + B_i g,    B_i = Σ_a w_a Φ[node(e_i, a), :]   (3 × m per vertex)
/// ```
///
/// `B` (3·vertices × m) is formed once; each `g` then costs one mat-vec whose size does
/// not depend on the mesh, instead of forming U on every node and interpolating it.
#[derive(Clone, Debug)]
pub struct EmbeddedBasis {
    rest: Vec<[f64; 3]>,
    m: usize,
    /// B column-major: column k is `b[k·3v .. (k+1)·3v]`, row `3i + d`.
    b: Vec<f64>,
}

impl Embedding {
    /// `B = WΦ` for the basis `phi` (rows: mesh dofs `3·node + d`).
    pub fn basis(&self, mesh: &HexMesh, phi: MatRef<'_, f64>) -> Result<EmbeddedBasis> {
        crate::error::check_len(
            "embedded basis: rows of Φ (one per mesh dof)",
            phi.nrows(),
            3 * mesh.nodes.len(),
        )?;
        let (rows, m) = (3 * self.rest.len(), phi.ncols());
        let mut b = vec![0.0; rows * m];
        b.par_chunks_mut(rows.max(1))
            .enumerate()
            .for_each(|(k, col)| {
                let phik = phi.col(k);
                for (i, &e) in self.element.iter().enumerate() {
                    let nodes = &mesh.elements[e];
                    for d in 0..3 {
                        col[3 * i + d] = nodes
                            .iter()
                            .zip(&self.weights[i])
                            .map(|(&n, w)| w * phik[3 * n + d])
                            .sum();
                    }
                }
            });
        Ok(EmbeddedBasis {
            rest: self.rest.clone(),
            m,
            b,
        })
    }
}

impl EmbeddedBasis {
    /// Number of embedded vertices.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when no vertex is embedded.
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// `out[i] = p_i + B_i g` (`g`: m coefficients; `out`: one per vertex). Parallel
    /// over vertex blocks, each summed in a fixed order (thread-count independent).
    pub fn positions_into(&self, g: &[f64], out: &mut [[f64; 3]]) {
        assert_eq!(g.len(), self.m);
        assert_eq!(out.len(), self.rest.len());
        let rows = 3 * self.rest.len();
        const BLOCK: usize = 1024;
        out.par_chunks_mut(BLOCK)
            .enumerate()
            .for_each(|(blk, chunk)| {
                let first = blk * BLOCK;
                for (j, o) in chunk.iter_mut().enumerate() {
                    *o = self.rest[first + j];
                }
                for (k, &gk) in g.iter().enumerate() {
                    if gk == 0.0 {
                        continue;
                    }
                    let col = &self.b[k * rows + 3 * first..k * rows + 3 * (first + chunk.len())];
                    for (o, c) in chunk.iter_mut().zip(col.chunks_exact(3)) {
                        o[0] += gk * c[0];
                        o[1] += gk * c[1];
                        o[2] += gk * c[2];
                    }
                }
            });
    }

    /// The positions `p_i + B_i g_t` for every column `g_t` of `g` (m × T, column-major:
    /// column t is `g[t·m .. (t + 1)·m]`), e.g. the coefficients of all θ of a sweep.
    ///
    /// Why not T calls of [`EmbeddedBasis::positions_into`]: B is 3v × m (at 0.1 mm,
    /// 197 k vertices × 180 columns = 850 MB), so one call is bound by reading B from
    /// memory; here B is read once for all T columns, as a matrix product B·G per block
    /// of vertices. Each block is one sequential product (faer, `Par::Seq`) with blocks
    /// shared out among threads, so the result does not depend on the thread count.
    pub fn positions_many(&self, g: &[f64], count: usize) -> Result<PositionSweep> {
        crate::error::check_len(
            "embedded basis: coefficients (basis size × columns)",
            g.len(),
            self.m * count,
        )?;
        let (v, m) = (self.rest.len(), self.m);
        let rows = 3 * v;
        let g_mat = MatRef::from_column_major_slice(g, m, count);
        let mut per_vertex = vec![[0.0; 3]; v * count];
        const BLOCK: usize = 512;
        per_vertex
            .par_chunks_mut(BLOCK * count.max(1))
            .enumerate()
            .for_each(|(blk, out)| {
                let first = blk * BLOCK;
                let len = out.len() / count.max(1);
                let mut product = faer::Mat::<f64>::zeros(3 * len, count);
                if m > 0 {
                    let b_blk = MatRef::from_column_major_slice_with_stride(
                        &self.b[3 * first..(m - 1) * rows + 3 * (first + len)],
                        3 * len,
                        m,
                        rows,
                    );
                    faer::linalg::matmul::matmul(
                        product.as_mut(),
                        faer::Accum::Replace,
                        b_blk,
                        g_mat,
                        1.0,
                        faer::Par::Seq,
                    );
                }
                for j in 0..len {
                    let p = self.rest[first + j];
                    for t in 0..count {
                        out[j * count + t] = [
                            p[0] + product[(3 * j, t)],
                            p[1] + product[(3 * j + 1, t)],
                            p[2] + product[(3 * j + 2, t)],
                        ];
                    }
                }
            });
        Ok(PositionSweep { count, per_vertex })
    }
}

/// Embedded-vertex positions for T coefficient vectors ([`EmbeddedBasis::positions_many`]),
/// stored vertex-major so that each block of vertices was written contiguously.
#[derive(Clone, Debug)]
pub struct PositionSweep {
    count: usize,
    per_vertex: Vec<[f64; 3]>,
}

impl PositionSweep {
    /// Number of coefficient vectors T.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The positions for coefficient vector `t` (one per vertex) into `out`.
    pub fn positions_into(&self, t: usize, out: &mut Vec<[f64; 3]>) {
        assert!(t < self.count);
        out.clear();
        out.extend(self.per_vertex.iter().skip(t).step_by(self.count).copied());
    }
}
