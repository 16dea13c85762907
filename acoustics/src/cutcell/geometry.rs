//! Cut cells and node copies of a closed surface on the acoustic grid.
//!
//! Each cell of the grid is air (no sub-node inside), solid (every sub-node inside) or
//! cut. A cut cell's air part {φ_h > 0} (φ_h the piecewise-linear level set on the Kuhn
//! tetrahedra of its s³ sub-cubes) falls into *pieces*: the connected components of its
//! positive sub-nodes joined by tetrahedron edges (on each tetrahedron {φ_h > 0} is
//! convex and holds its positive vertices, so these are exactly the components of the air
//! part). Each piece keeps its 27 moments ([`super::quadrature`]).
//!
//! # Node copies (no leak through thin walls)
//! The Q1 basis function of a node is restricted to the air of its support (the 8 cells
//! around it). Where that air has several components — the two sides of a wall thinner
//! than two cells — the node gets one copy per component, each a separate unknown whose
//! basis function lives on its own component only (the doubling of cut finite elements,
//! e.g. Hansbo & Hansbo 2004). Pieces of neighbouring cells belong to the same component
//! when they share a positive sub-node on the faces between them. The copy with the
//! largest air volume is the node's *primary* unknown, stored on the lattice; the others
//! are extra unknowns after the lattice.
//!
//! Cells whose matrices are not the standard template — the cut cells, and air cells
//! next to a node with more than one copy — are *special*: each of their pieces carries
//! its moments and the unknown of each of its 8 corners.
//!
//! # Small pieces
//! A piece may hold almost no air; its unknowns then have almost no stiffness. Each
//! piece is extended into the solid of its cell with the weight α (finite cell method,
//! Parvizian, Düster & Rank 2007): its moments are those of the air plus α times those of
//! the cell's solid part. The fictitious medium has the same wavenumber and 1/α times
//! the impedance, a nearly rigid wall; α = 10⁻³ by default.

use rayon::prelude::*;

use super::levelset::{point_triangle_dist2, XCrossings};
use super::quadrature::{add_box_moments, add_clipped_tet_moments, Moments, KUHN, MOMENTS};
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;

/// Parameters of the cut-cell geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutParams {
    /// Sub-cells per cell and axis, s (even, 2–8): the level set's resolution h/s.
    pub subdivisions: usize,
    /// Weight α of the fictitious solid extension of each piece (0 ≤ α < 1).
    pub fictitious: f64,
    /// Air fraction η below which a piece is *small*: an unknown whose pieces are all
    /// small is constrained to the linear extrapolation of a neighbouring cell's well
    /// cut piece (aggregation; 0 turns it off).
    pub small_piece: f64,
    /// Double the nodes whose support holds several air components (the default).
    /// `false` gives every node one unknown, so thin walls leak: for comparisons only.
    pub double_nodes: bool,
}

impl Default for CutParams {
    fn default() -> Self {
        Self {
            subdivisions: 4,
            fictitious: 1e-3,
            small_piece: 0.5,
            double_nodes: true,
        }
    }
}

/// One piece of a special cell.
#[derive(Clone, Debug)]
pub struct Piece {
    /// Moments of the piece's air (plus α × the cell's solid), reference coordinates.
    pub moments: Moments,
    /// Air volume fraction of the cell in this piece.
    pub air_fraction: f64,
    /// A point of the piece's air (the positive sub-node nearest its centroid), metres.
    pub point: [f64; 3],
    /// Unknown of each of the cell's 8 corners (local `dx + 2dy + 4dz`): a lattice node
    /// index (the primary copy) or `node_count + e` for extra copy e.
    pub dofs: [usize; 8],
}

/// A cell assembled from its pieces.
#[derive(Clone, Debug)]
pub struct SpecialCell {
    /// Cell index.
    pub cell: usize,
    /// Its pieces (one for an air cell next to a doubled node).
    pub pieces: Vec<Piece>,
}

/// The cut-cell description of a surface on one grid.
#[derive(Clone, Debug)]
pub struct CutGeometry {
    /// Parameters it was built with.
    pub params: CutParams,
    /// Cells with no air at all (solid).
    pub solid: Vec<bool>,
    /// Special cell index per cell (`u32::MAX`: assembled from the template, if not solid).
    pub special_of: Vec<u32>,
    /// The special cells.
    pub specials: Vec<SpecialCell>,
    /// Lattice node of each extra copy.
    pub extra_node: Vec<usize>,
    /// Lattice nodes that carry a primary unknown (some air in their support; Dirichlet
    /// faces excluded).
    pub active: Vec<bool>,
    /// Cut cells (at least one sub-node on each side).
    pub cut_cells: usize,
    /// Whether each extra copy is an unknown (false: in a closed air pocket).
    pub extra_active: Vec<bool>,
    /// Unknowns with small support, each the linear extrapolation `2u(r₀) − u(r₁)` of two
    /// unknowns of a neighbouring cell on the same side, sorted by unknown.
    pub constraints: Vec<(usize, [(usize, f64); 2])>,
    /// Unknowns removed because their air is closed off from the outer air (a sealed
    /// rigid pocket with no source holds no sound; kept, it would only add undamped
    /// resonances to the system).
    pub closed_air_unknowns: usize,
    /// Sub-node labels of every cut cell: 255 inside, else the piece index.
    labels: Vec<(usize, Vec<u8>)>,
    /// Level set at the sub-nodes of every cut cell (same order as `labels`).
    phi: Vec<Vec<f64>>,
    /// The surface (the coarse levels of the preconditioner cut their grids by it too).
    pub surface: std::sync::Arc<Vec<[[f64; 3]; 3]>>,
}

const SOLID: u8 = 255;

/// Most sub-cells per cell and axis (the coarse levels of the preconditioner; a user
/// gives 2–8).
const MAX_SUBDIVISIONS: usize = 8;

/// What one cell is, before node copies are known.
enum CellKind {
    Air,
    Solid,
    Cut {
        labels: Vec<u8>,
        phi: Vec<f64>,
        pieces: Vec<(Moments, f64, [f64; 3])>,
    },
}

struct UnionFind(Vec<usize>);

impl UnionFind {
    fn new(n: usize) -> Self {
        Self((0..n).collect())
    }
    fn find(&mut self, mut a: usize) -> usize {
        while self.0[a] != a {
            self.0[a] = self.0[self.0[a]];
            a = self.0[a];
        }
        a
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // the smaller root wins: labels do not depend on the order of unions
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi] = lo;
        }
    }
}

impl CutGeometry {
    /// Cuts `grid` by the closed surface `triangles` (metres; solid inside).
    /// The surface must lie in the physical region, one cell away from the PML.
    pub fn new(grid: &Grid, triangles: &[[[f64; 3]; 3]], params: CutParams) -> Result<Self> {
        Self::build(grid, std::sync::Arc::new(triangles.to_vec()), params)
    }

    fn build(
        grid: &Grid,
        surface: std::sync::Arc<Vec<[[f64; 3]; 3]>>,
        params: CutParams,
    ) -> Result<Self> {
        let triangles: &[[[f64; 3]; 3]] = &surface;
        let s = params.subdivisions;
        if !(2..=MAX_SUBDIVISIONS).contains(&s) || !s.is_multiple_of(2) {
            return Err(AcousticsError::InvalidParameter {
                name: "subdivisions",
                value: s.to_string(),
                expected: "an even number of sub-cells per cell between 2 and 16",
            });
        }
        if !(params.fictitious >= 0.0 && params.fictitious < 1.0) {
            return Err(AcousticsError::InvalidParameter {
                name: "fictitious",
                value: params.fictitious.to_string(),
                expected: "a fictitious-domain weight α with 0 ≤ α < 1",
            });
        }
        if triangles.is_empty() {
            return Err(AcousticsError::Mesh("the surface has no triangles".into()));
        }
        let (plo, phi) = grid.physical_box();
        for t in triangles {
            for p in t {
                if (0..3).any(|a| !(p[a] >= plo[a] + grid.h && p[a] <= phi[a] - grid.h)) {
                    return Err(AcousticsError::Mesh(format!(
                        "surface vertex ({:.4e}, {:.4e}, {:.4e}) m is not inside the grid's physical region less one cell",
                        p[0], p[1], p[2]
                    )));
                }
            }
        }
        let n = grid.n;
        let h = grid.h;
        let delta = h / s as f64;
        let dims = [s * n[0] + 1, s * n[1] + 1, s * n[2] + 1];
        let crossings = XCrossings::new(triangles, grid.origin, delta, dims);
        if crossings.odd_lines() > 0 {
            return Err(AcousticsError::Mesh(format!(
                "the surface is not closed: {} lines of the sub-lattice cross it an odd number of times",
                crossings.odd_lines()
            )));
        }
        let band = 2.0 * delta;
        let near = near_cells(grid, triangles, band);
        let ncell = n[0] * n[1] * n[2];
        // candidate cells: level set on their sub-nodes
        let classified: Vec<(usize, CellKind)> = near
            .par_iter()
            .map(|(c, tris)| {
                let idx = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
                let kind = classify(
                    grid,
                    &crossings,
                    triangles,
                    tris,
                    idx,
                    s,
                    band,
                    params.fictitious,
                );
                (*c, kind)
            })
            .collect();
        let mut solid = vec![false; ncell];
        // cells far from the surface: the parity of their centre sub-node
        let is_near = {
            let mut v = vec![false; ncell];
            for (c, _) in &near {
                v[*c] = true;
            }
            v
        };
        solid
            .par_chunks_mut(n[0] * n[1])
            .enumerate()
            .for_each(|(k, plane)| {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let c = i + n[0] * (j + n[1] * k);
                        if !is_near[c] {
                            plane[i + n[0] * j] =
                                crossings.inside(s * i + s / 2, s * j + s / 2, s * k + s / 2);
                        }
                    }
                }
            });
        let mut cut_index = vec![u32::MAX; ncell];
        let mut labels = Vec::new();
        let mut phis = Vec::new();
        let mut cut_pieces = Vec::new();
        for (c, kind) in classified {
            match kind {
                CellKind::Air => {}
                CellKind::Solid => solid[c] = true,
                CellKind::Cut {
                    labels: l,
                    phi,
                    pieces,
                } => {
                    cut_index[c] = labels.len() as u32;
                    labels.push((c, l));
                    phis.push(phi);
                    cut_pieces.push(pieces);
                }
            }
        }
        let cut_cells = labels.len();
        let mut geo = Self {
            params,
            solid,
            special_of: vec![u32::MAX; ncell],
            specials: Vec::new(),
            extra_node: Vec::new(),
            active: Vec::new(),
            cut_cells,
            extra_active: Vec::new(),
            constraints: Vec::new(),
            closed_air_unknowns: 0,
            labels,
            phi: phis,
            surface: surface.clone(),
        };
        geo.number_copies(grid, &cut_index, cut_pieces);
        geo.remove_closed_air(grid);
        geo.constrain_small(grid);
        Ok(geo)
    }

    /// The same surface cut on another grid (a coarse level of the preconditioner),
    /// with the same parameters.
    /// On a grid of twice the spacing the sub-cells double too (up to 16 per cell), so
    /// that both levels share one sub-lattice and so one discrete surface.
    pub fn recut(&self, grid: &Grid) -> Result<Self> {
        let mut params = self.params;
        params.subdivisions = (2 * params.subdivisions).min(MAX_SUBDIVISIONS);
        Self::build(grid, self.surface.clone(), params)
    }

    /// Whether unknown d (a lattice node, or `node_count + e` for extra copy e) is active.
    pub fn dof_active(&self, nl: usize, d: usize) -> bool {
        if d < nl {
            self.active[d]
        } else {
            self.extra_active[d - nl]
        }
    }

    /// Deactivates every unknown whose air is not connected to the outer air (the
    /// component of the lowest active node, next to the grid's boundary).
    fn remove_closed_air(&mut self, grid: &Grid) {
        let nl = grid.node_count();
        let ne = self.extra_node.len();
        self.extra_active = vec![true; ne];
        let n = grid.n;
        let m = grid.nodes();
        let mut uf = UnionFind::new(nl + ne);
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = i + n[0] * (j + n[1] * k);
                    if self.solid[c] || self.special_of[c] != u32::MAX {
                        continue;
                    }
                    let first = i + m[0] * (j + m[1] * k);
                    for d in 1..8 {
                        let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                        uf.union(first, (i + dx) + m[0] * ((j + dy) + m[1] * (k + dz)));
                    }
                }
            }
        }
        for sc in &self.specials {
            for p in &sc.pieces {
                for d in 1..8 {
                    uf.union(p.dofs[0], p.dofs[d]);
                }
            }
        }
        let Some(outer) = self.active.iter().position(|&a| a) else {
            return;
        };
        let outer = uf.find(outer);
        let mut removed = 0;
        for d in 0..nl + ne {
            if self.dof_active(nl, d) && uf.find(d) != outer {
                removed += 1;
                if d < nl {
                    self.active[d] = false;
                } else {
                    self.extra_active[d - nl] = false;
                }
            }
        }
        self.closed_air_unknowns = removed;
    }

    /// The constraint of unknown d, if it has small support.
    pub fn constraint(&self, d: usize) -> Option<&[(usize, f64); 2]> {
        self.constraints
            .binary_search_by(|(c, _)| c.cmp(&d))
            .ok()
            .map(|i| &self.constraints[i].1)
    }

    /// Finds the unknowns whose pieces are all small (air fraction < η) and that touch no
    /// template air cell, constrains each to the linear extrapolation along a grid line
    /// from the best-filled piece of a face neighbour (outside its support) that shares an
    /// unknown with one of its pieces, and deactivates it. Q1's linear functions stay in
    /// the space (the aggregated unfitted FEM of Badia, Verdugo & Martín 2018, reduced to
    /// one extrapolation line).
    fn constrain_small(&mut self, grid: &Grid) {
        let eta = self.params.small_piece;
        if eta <= 0.0 {
            return;
        }
        let nl = grid.node_count();
        let n = grid.n;
        let m = grid.nodes();
        let mut best: std::collections::HashMap<usize, (f64, usize, usize)> =
            std::collections::HashMap::new();
        for (si, sc) in self.specials.iter().enumerate() {
            for (pi, p) in sc.pieces.iter().enumerate() {
                for &d in &p.dofs {
                    let e = best.entry(d).or_insert((-1.0, si, pi));
                    if p.air_fraction > e.0 {
                        *e = (p.air_fraction, si, pi);
                    }
                }
            }
        }
        let mut bad: Vec<(usize, usize, usize)> = best
            .iter()
            .filter(|(&d, &(f, _, _))| f < eta && self.dof_active(nl, d))
            .map(|(&d, &(_, si, pi))| (d, si, pi))
            .collect();
        bad.sort_unstable();
        let cell_ijk = |c: usize| [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
        let node_idx = |i: [usize; 3]| i[0] + m[0] * (i[1] + m[1] * i[2]);
        // the 8 unknowns of a non-solid cell's pieces: (air fraction, dofs)
        let pieces_of = |c: usize| -> Vec<(f64, [usize; 8])> {
            if self.solid[c] {
                return Vec::new();
            }
            match self.special_of[c] {
                u32::MAX => {
                    let ci = cell_ijk(c);
                    vec![(
                        1.0,
                        std::array::from_fn(|d| {
                            node_idx([ci[0] + (d & 1), ci[1] + ((d >> 1) & 1), ci[2] + (d >> 2)])
                        }),
                    )]
                }
                sp => self.specials[sp as usize]
                    .pieces
                    .iter()
                    .map(|p| (p.air_fraction, p.dofs))
                    .collect(),
            }
        };
        let mut out = Vec::new();
        for (d, si, pi) in bad {
            // touches a template air cell? then it is not small
            let node = if d < nl { d } else { self.extra_node[d - nl] };
            if d < nl {
                let ni = [node % m[0], (node / m[0]) % m[1], node / (m[0] * m[1])];
                let mut template = false;
                for c in 0..8 {
                    let ci: [i64; 3] =
                        std::array::from_fn(|a| ni[a] as i64 - 1 + ((c >> a) & 1) as i64);
                    if (0..3).any(|a| ci[a] < 0 || ci[a] >= n[a] as i64) {
                        continue;
                    }
                    let cc = ci[0] as usize + n[0] * (ci[1] as usize + n[1] * ci[2] as usize);
                    if !self.solid[cc] && self.special_of[cc] == u32::MAX {
                        template = true;
                    }
                }
                if template {
                    continue;
                }
            }
            let cell = self.specials[si].cell;
            let piece = &self.specials[si].pieces[pi];
            let Some(corner) = piece.dofs.iter().position(|&x| x == d) else {
                continue;
            };
            let ci = cell_ijk(cell);
            let mut choice: Option<(f64, [(usize, f64); 2])> = None;
            for a in 0..3 {
                let b = (corner >> a) & 1;
                // the neighbour across the face of `cell` away from the node
                let nb = ci[a] as i64 + if b == 0 { 1 } else { -1 };
                if nb < 0 || nb >= n[a] as i64 {
                    continue;
                }
                let mut cj = ci;
                cj[a] = nb as usize;
                let c2 = cj[0] + n[0] * (cj[1] + n[1] * cj[2]);
                for (f2, dofs2) in pieces_of(c2) {
                    if f2 < eta {
                        continue;
                    }
                    // shared face corners: in `cell` bit a = 1 − b, in the neighbour bit a = b
                    let shares = (0..8).filter(|q| (q >> a) & 1 == 1 - b).any(|q| {
                        let q2 = (q & !(1 << a)) | (b << a);
                        piece.dofs[q] == dofs2[q2]
                    });
                    if !shares {
                        continue;
                    }
                    // r₀: the node next to d along a (on the shared face), r₁ the one after
                    let q0 = (corner & !(1 << a)) | (b << a);
                    let q1 = (corner & !(1 << a)) | ((1 - b) << a);
                    let (r0, r1) = (dofs2[q0], dofs2[q1]);
                    if !self.dof_active(nl, r0) || !self.dof_active(nl, r1) {
                        continue;
                    }
                    if choice.as_ref().is_none_or(|c| f2 > c.0) {
                        choice = Some((f2, [(r0, 2.0), (r1, -1.0)]));
                    }
                }
            }
            if let Some((_, w)) = choice {
                out.push((d, w));
            }
        }
        for &(d, _) in &out {
            if d < nl {
                self.active[d] = false;
            } else {
                self.extra_active[d - nl] = false;
            }
        }
        self.constraints = out;
    }

    /// Number of extra (doubled) unknowns.
    pub fn extra(&self) -> usize {
        self.extra_node.len()
    }

    /// Number of pieces of the cell's air the monopole at x lies in, and its trilinear
    /// coordinates: `(special index, piece)` or `None` for a template cell; errors if x
    /// lies in the solid.
    pub fn locate(&self, grid: &Grid, x: [f64; 3]) -> Result<Option<(usize, usize)>> {
        let c = crate::source::check_monopole_cell(grid, x)?;
        self.locate_in_cell(grid, x, c)
    }

    /// As [`CutGeometry::locate`] with the cell given (x in or on it).
    pub fn locate_in_cell(
        &self,
        grid: &Grid,
        x: [f64; 3],
        c: [usize; 3],
    ) -> Result<Option<(usize, usize)>> {
        let ci = grid.cell_index(c[0], c[1], c[2]);
        let in_solid = || AcousticsError::SourceInTissue {
            x: x[0],
            y: x[1],
            z: x[2],
            cell: c,
        };
        if self.solid[ci] {
            return Err(in_solid());
        }
        let sp = self.special_of[ci];
        if sp == u32::MAX {
            return Ok(None);
        }
        let Ok(li) = self.labels.binary_search_by(|(cc, _)| cc.cmp(&ci)) else {
            return Ok(Some((sp as usize, 0)));
        };
        // the sub-cube and Kuhn tetrahedron that hold x
        let s = self.params.subdivisions;
        let p0 = grid.node_position(c[0], c[1], c[2]);
        let xi: [f64; 3] = std::array::from_fn(|a| ((x[a] - p0[a]) / grid.h).clamp(0.0, 1.0));
        let sc: [usize; 3] = std::array::from_fn(|a| ((xi[a] * s as f64) as usize).min(s - 1));
        let t: [f64; 3] = std::array::from_fn(|a| xi[a] * s as f64 - sc[a] as f64);
        let sub = |d: usize| {
            let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
            (sc[0] + dx) + (s + 1) * ((sc[1] + dy) + (s + 1) * (sc[2] + dz))
        };
        // Kuhn tetrahedron of axis order (a, b, c): t_a ≥ t_b ≥ t_c
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| t[b].total_cmp(&t[a]));
        let bit = [1usize, 2, 4];
        let verts = [0, bit[order[0]], bit[order[0]] + bit[order[1]], 7];
        let bary = [
            1.0 - t[order[0]],
            t[order[0]] - t[order[1]],
            t[order[1]] - t[order[2]],
            t[order[2]],
        ];
        let (labels, phi) = (&self.labels[li].1, &self.phi[li]);
        let value: f64 = (0..4).map(|v| bary[v] * phi[sub(verts[v])]).sum();
        if value <= 0.0 {
            return Err(in_solid());
        }
        let piece = verts
            .iter()
            .map(|&v| labels[sub(v)])
            .find(|&l| l != SOLID)
            .ok_or_else(in_solid)?;
        Ok(Some((sp as usize, piece as usize)))
    }

    /// Gives every node its copies, marks the special cells and numbers the extra copies.
    fn number_copies(
        &mut self,
        grid: &Grid,
        cut_index: &[u32],
        cut_pieces: Vec<Vec<(Moments, f64, [f64; 3])>>,
    ) {
        let s = self.params.subdivisions;
        let double = self.params.double_nodes;
        let n = grid.n;
        let m = grid.nodes();
        let nn = grid.node_count();
        // nodes of cut cells
        let mut touched: Vec<usize> = Vec::new();
        for (c, _) in &self.labels {
            let idx = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
            for d in 0..8 {
                let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                touched.push((idx[0] + dx) + m[0] * ((idx[1] + dy) + m[1] * (idx[2] + dz)));
            }
        }
        touched.sort_unstable();
        touched.dedup();
        // copies of each touched node: (cell, piece) → copy, copy 0 the primary
        let piece_count = |cell: usize| -> usize {
            if self.solid[cell] {
                0
            } else if cut_index[cell] != u32::MAX {
                cut_pieces[cut_index[cell] as usize].len()
            } else {
                1
            }
        };
        let volume = |cell: usize, piece: usize| -> f64 {
            if cut_index[cell] != u32::MAX {
                cut_pieces[cut_index[cell] as usize][piece].1
            } else {
                1.0
            }
        };
        let label_at = |cell: usize, sub: [usize; 3]| -> u8 {
            if self.solid[cell] {
                SOLID
            } else if cut_index[cell] != u32::MAX {
                let l = &self.labels[cut_index[cell] as usize].1;
                l[sub[0] + (s + 1) * (sub[1] + (s + 1) * sub[2])]
            } else {
                0
            }
        };
        let copies: Vec<Vec<(usize, u8, u8)>> = touched
            .par_iter()
            .map(|&node| {
                let ni = [node % m[0], (node / m[0]) % m[1], node / (m[0] * m[1])];
                // the 8 cells around the node (None outside the grid)
                let cells: [Option<usize>; 8] = std::array::from_fn(|d| {
                    let (dx, dy, dz) = (d & 1, (d >> 1) & 1, d >> 2);
                    let ci = [ni[0] + dx, ni[1] + dy, ni[2] + dz];
                    if (0..3).any(|a| ci[a] == 0 || ci[a] > n[a]) {
                        None
                    } else {
                        Some((ci[0] - 1) + n[0] * ((ci[1] - 1) + n[1] * (ci[2] - 1)))
                    }
                });
                let mut base = [0usize; 9];
                for d in 0..8 {
                    base[d + 1] = base[d] + cells[d].map_or(0, piece_count);
                }
                let mut uf = UnionFind::new(base[8]);
                // block sub-nodes on the three planes through the node
                for c in 0..=2 * s {
                    for b in 0..=2 * s {
                        for a in 0..=2 * s {
                            if a != s && b != s && c != s {
                                continue;
                            }
                            let mut first: Option<usize> = None;
                            let opts = |v: usize| -> &'static [usize] {
                                if v < s {
                                    &[0]
                                } else if v > s {
                                    &[1]
                                } else {
                                    &[0, 1]
                                }
                            };
                            for &dz in opts(c) {
                                for &dy in opts(b) {
                                    for &dx in opts(a) {
                                        let d = dx + 2 * dy + 4 * dz;
                                        let Some(cell) = cells[d] else { continue };
                                        let sub = [a - dx * s, b - dy * s, c - dz * s];
                                        let l = label_at(cell, sub);
                                        if l == SOLID {
                                            continue;
                                        }
                                        let id = base[d] + l as usize;
                                        match first {
                                            None => first = Some(id),
                                            Some(f) => uf.union(f, id),
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                // components, ordered by decreasing air volume (ties: lowest member)
                let mut comps: Vec<(usize, f64)> = Vec::new();
                let mut root_of = vec![0usize; base[8]];
                for d in 0..8 {
                    for p in 0..(base[d + 1] - base[d]) {
                        let id = base[d] + p;
                        let r = uf.find(id);
                        root_of[id] = r;
                        let v = volume(cells[d].unwrap(), p);
                        match comps.iter_mut().find(|(rr, _)| *rr == r) {
                            Some(e) => e.1 += v,
                            None => comps.push((r, v)),
                        }
                    }
                }
                comps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                let mut out = Vec::new();
                for d in 0..8 {
                    for p in 0..(base[d + 1] - base[d]) {
                        let r = root_of[base[d] + p];
                        let copy = if double {
                            comps.iter().position(|(rr, _)| *rr == r).unwrap()
                        } else {
                            0
                        };
                        out.push((cells[d].unwrap(), p as u8, copy as u8));
                    }
                }
                out
            })
            .collect();
        // extra unknowns, numbered by node then copy
        let mut extra_base = vec![usize::MAX; touched.len()];
        for (t, list) in copies.iter().enumerate() {
            let nc = list.iter().map(|e| e.2 as usize + 1).max().unwrap_or(0);
            if nc > 1 {
                extra_base[t] = self.extra_node.len();
                for _ in 1..nc {
                    self.extra_node.push(touched[t]);
                }
            }
        }
        // special cells: cut cells, and air cells next to a doubled node
        let mut special_cells: Vec<usize> = self.labels.iter().map(|(c, _)| *c).collect();
        for (t, list) in copies.iter().enumerate() {
            if extra_base[t] != usize::MAX {
                special_cells.extend(list.iter().map(|e| e.0));
            }
        }
        special_cells.sort_unstable();
        special_cells.dedup();
        let dof = |cell: usize, piece: usize, corner: usize| -> usize {
            let idx = [cell % n[0], (cell / n[0]) % n[1], cell / (n[0] * n[1])];
            let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, corner >> 2);
            let node = (idx[0] + dx) + m[0] * ((idx[1] + dy) + m[1] * (idx[2] + dz));
            let Ok(t) = touched.binary_search(&node) else {
                return node;
            };
            if extra_base[t] == usize::MAX {
                return node;
            }
            let copy = copies[t]
                .iter()
                .find(|e| e.0 == cell && e.1 as usize == piece)
                .map_or(0, |e| e.2 as usize);
            if copy == 0 {
                node
            } else {
                nn + extra_base[t] + copy - 1
            }
        };
        let mut full = [0.0; MOMENTS];
        add_box_moments(&mut full, [0.0; 3], 1.0);
        self.specials = special_cells
            .iter()
            .map(|&cell| {
                let idx = [cell % n[0], (cell / n[0]) % n[1], cell / (n[0] * n[1])];
                let p0 = grid.node_position(idx[0], idx[1], idx[2]);
                let pieces: Vec<(Moments, f64, [f64; 3])> = if cut_index[cell] != u32::MAX {
                    cut_pieces[cut_index[cell] as usize].clone()
                } else {
                    vec![(full, 1.0, [0.5; 3])]
                };
                SpecialCell {
                    cell,
                    pieces: pieces
                        .into_iter()
                        .enumerate()
                        .map(|(p, (moments, air_fraction, r))| Piece {
                            moments,
                            air_fraction,
                            point: std::array::from_fn(|a| p0[a] + grid.h * r[a]),
                            dofs: std::array::from_fn(|d| dof(cell, p, d)),
                        })
                        .collect(),
                }
            })
            .collect();
        for (i, sc) in self.specials.iter().enumerate() {
            self.special_of[sc.cell] = i as u32;
        }
        // primaries: nodes with air in their support, not on a Dirichlet face
        let mut probe = grid.clone();
        probe.tissue.copy_from_slice(&self.solid);
        self.active = probe.active_nodes();
    }
}

/// Cells within `band` of some triangle (distance from the cell box), with those triangles.
fn near_cells(grid: &Grid, triangles: &[[[f64; 3]; 3]], band: f64) -> Vec<(usize, Vec<u32>)> {
    let n = grid.n;
    let h = grid.h;
    let reach = band + 0.5 * 3f64.sqrt() * h;
    let mut pairs: Vec<(usize, u32)> = triangles
        .par_iter()
        .enumerate()
        .fold(Vec::new, |mut acc, (ti, t)| {
            let r: [(usize, usize); 3] = std::array::from_fn(|a| {
                let lo = t.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - band;
                let hi = t.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + band;
                let i0 = ((lo - grid.origin[a]) / h).floor().max(0.0) as usize;
                let i1 = (((hi - grid.origin[a]) / h).floor() as usize).min(n[a] - 1);
                (i0, i1)
            });
            for k in r[2].0..=r[2].1 {
                for j in r[1].0..=r[1].1 {
                    for i in r[0].0..=r[0].1 {
                        let cc = grid.cell_centre(i, j, k);
                        if point_triangle_dist2(cc, t) <= reach * reach {
                            acc.push((i + n[0] * (j + n[1] * k), ti as u32));
                        }
                    }
                }
            }
            acc
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    pairs.par_sort_unstable();
    let mut out: Vec<(usize, Vec<u32>)> = Vec::new();
    for (c, t) in pairs {
        match out.last_mut() {
            Some((lc, v)) if *lc == c => v.push(t),
            _ => out.push((c, vec![t])),
        }
    }
    out
}

/// Squared distance, clamped to `band²`, from each sub-node of cell `idx` to the nearest
/// of the candidate triangles `tris` (sub-node (a, b, c) at index a + (s+1)(b + (s+1)c)).
/// Triangle by triangle over the sub-nodes of its bounding box grown by the band: a
/// triangle outside that box is farther than the band and cannot lower the clamped
/// minimum, so the result is that of the full search over all pairs, bit for bit (min
/// is exact and order-free), at the cost of the pairs within reach.
fn band_distances(
    grid: &Grid,
    triangles: &[[[f64; 3]; 3]],
    tris: &[u32],
    idx: [usize; 3],
    s: usize,
    band: f64,
) -> Vec<f64> {
    let s1 = s + 1;
    let delta = grid.h / s as f64;
    let mut d2 = vec![band * band; s1 * s1 * s1];
    // sub-node coordinates along each axis, as the full search computes them
    let coord: [Vec<f64>; 3] = std::array::from_fn(|a| {
        (0..s1)
            .map(|l| grid.origin[a] + delta * (s * idx[a] + l) as f64)
            .collect()
    });
    for &t in tris {
        let tri = &triangles[t as usize];
        // the sub-node range of each axis within [lo − band, hi + band]
        let range: [(usize, usize); 3] = std::array::from_fn(|a| {
            let lo = tri.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - band;
            let hi = tri.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + band;
            let c = &coord[a];
            (
                c.partition_point(|&x| x < lo),
                c.partition_point(|&x| x <= hi),
            )
        });
        for c in range[2].0..range[2].1 {
            for b in range[1].0..range[1].1 {
                for a in range[0].0..range[0].1 {
                    let p = [coord[0][a], coord[1][b], coord[2][c]];
                    let v = a + s1 * (b + s1 * c);
                    d2[v] = d2[v].min(point_triangle_dist2(p, tri));
                }
            }
        }
    }
    d2
}

/// Level set on a candidate cell's sub-nodes, its pieces and their moments.
#[allow(clippy::too_many_arguments)]
fn classify(
    grid: &Grid,
    crossings: &XCrossings,
    triangles: &[[[f64; 3]; 3]],
    tris: &[u32],
    idx: [usize; 3],
    s: usize,
    band: f64,
    alpha: f64,
) -> CellKind {
    let s1 = s + 1;
    let delta = grid.h / s as f64;
    // signs first (parity, cheap): a cell on one side needs no distances
    let mut inside = vec![false; s1 * s1 * s1];
    for c in 0..s1 {
        for b in 0..s1 {
            for a in 0..s1 {
                inside[a + s1 * (b + s1 * c)] =
                    crossings.inside(s * idx[0] + a, s * idx[1] + b, s * idx[2] + c);
            }
        }
    }
    let n_in = inside.iter().filter(|&&v| v).count();
    if n_in == 0 {
        return CellKind::Air;
    }
    if n_in == inside.len() {
        return CellKind::Solid;
    }
    let phi = band_distances(grid, triangles, tris, idx, s, band)
        .into_iter()
        .zip(&inside)
        .map(|(d2, &inside)| {
            let d = d2.sqrt().max(1e-12 * delta);
            if inside {
                -d
            } else {
                d
            }
        })
        .collect::<Vec<f64>>();
    // components of the positive sub-nodes along Kuhn tetrahedron edges
    let sub = |a: usize, b: usize, c: usize| a + s1 * (b + s1 * c);
    let mut uf = UnionFind::new(phi.len());
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v: [usize; 8] =
                    std::array::from_fn(|d| sub(a + (d & 1), b + ((d >> 1) & 1), c + (d >> 2)));
                for tet in KUHN {
                    for e0 in 0..4 {
                        for e1 in e0 + 1..4 {
                            let (p, q) = (v[tet[e0]], v[tet[e1]]);
                            if phi[p] > 0.0 && phi[q] > 0.0 {
                                uf.union(p, q);
                            }
                        }
                    }
                }
            }
        }
    }
    let mut labels = vec![SOLID; phi.len()];
    let mut roots: Vec<usize> = Vec::new();
    for v in 0..phi.len() {
        if phi[v] > 0.0 {
            let r = uf.find(v);
            let l = match roots.iter().position(|&x| x == r) {
                Some(l) => l,
                None => {
                    roots.push(r);
                    roots.len() - 1
                }
            };
            labels[v] = l.min(254) as u8;
        }
    }
    let mut moments = vec![[0.0; MOMENTS]; roots.len()];
    let inv = 1.0 / s as f64;
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v: [usize; 8] =
                    std::array::from_fn(|d| sub(a + (d & 1), b + ((d >> 1) & 1), c + (d >> 2)));
                let f: [f64; 8] = v.map(|q| phi[q]);
                let lo = [a as f64 * inv, b as f64 * inv, c as f64 * inv];
                if f.iter().all(|&x| x > 0.0) {
                    add_box_moments(&mut moments[labels[v[0]] as usize], lo, inv);
                    continue;
                }
                if f.iter().all(|&x| x <= 0.0) {
                    continue;
                }
                let corner = |d: usize| {
                    [
                        lo[0] + inv * (d & 1) as f64,
                        lo[1] + inv * ((d >> 1) & 1) as f64,
                        lo[2] + inv * (d >> 2) as f64,
                    ]
                };
                for tet in KUHN {
                    let Some(&pv) = tet.iter().find(|&&d| f[d] > 0.0) else {
                        continue;
                    };
                    let piece = labels[v[pv]] as usize;
                    add_clipped_tet_moments(
                        &mut moments[piece],
                        tet.map(corner),
                        tet.map(|d| f[d]),
                    );
                }
            }
        }
    }
    // fictitious extension: + α × the cell's solid moments
    let mut solid = [0.0; MOMENTS];
    add_box_moments(&mut solid, [0.0; 3], 1.0);
    for m in &moments {
        for i in 0..MOMENTS {
            solid[i] -= m[i];
        }
    }
    // a representative air point of each piece: its positive sub-node nearest the centroid
    let reps: Vec<[f64; 3]> = moments
        .iter()
        .enumerate()
        .map(|(piece, m)| {
            let cen = [m[1] / m[0], m[3] / m[0], m[9] / m[0]];
            let mut best = (f64::INFINITY, [0.5; 3]);
            for v in 0..phi.len() {
                if labels[v] as usize != piece {
                    continue;
                }
                let q = [
                    (v % s1) as f64 * inv,
                    ((v / s1) % s1) as f64 * inv,
                    (v / (s1 * s1)) as f64 * inv,
                ];
                let d = (0..3).map(|a| (q[a] - cen[a]).powi(2)).sum::<f64>();
                if d < best.0 {
                    best = (d, q);
                }
            }
            best.1
        })
        .collect();
    let pieces = moments
        .into_iter()
        .zip(reps)
        .map(|(mut m, r)| {
            let vol = m[0];
            for i in 0..MOMENTS {
                m[i] += alpha * solid[i];
            }
            (m, vol, r)
        })
        .collect();
    CellKind::Cut {
        labels,
        phi,
        pieces,
    }
}
