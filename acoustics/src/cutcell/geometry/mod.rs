//! Cut cells and node copies of a closed surface on the acoustic grid.
//!
//! Each cell of the grid is air (no sub-node inside), solid (every sub-node inside) or
//! cut. A cut cell's air part {φ_h > 0} (φ_h the piecewise-linear level set on the Kuhn
//! tetrahedra of its s³ sub-cubes) falls into *pieces*: the connected components of its
//! positive sub-nodes joined by tetrahedron edges (on each tetrahedron {φ_h > 0} is
//! convex and holds its positive vertices, so these are exactly the components of the air
//! part). Each piece keeps its 27 moments ([`super::quadrature`]).
//!
//! The concepts, one module each: the level set and pieces of one cell (`classify`),
//! the node copies (`copies`), the air sealed off from the outer air (`closed_air`),
//! the constraints of small unknowns (`aggregation`) and the cell and piece that hold
//! a point (`locate`).

mod aggregation;
mod classify;
mod closed_air;
mod copies;
mod locate;
mod union_find;

use rayon::prelude::*;

use super::levelset::XCrossings;
use super::quadrature::Moments;
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;
use classify::{classify, near_cells, CellKind, CutCell, Cutter};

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
    /// Air moments of every cut cell's pieces, before the fictitious extension (same
    /// order as `labels`; a coarser level's pieces are made of them).
    air: Vec<Vec<Moments>>,
    /// The surface (the coarse levels of the preconditioner cut their grids by it too).
    pub surface: std::sync::Arc<Vec<[[f64; 3]; 3]>>,
    /// Cells per axis, origin and spacing of the grid it cuts (a coarser level may take
    /// its level set from this one where the two share a sub-lattice).
    lattice: ([usize; 3], [f64; 3], f64),
}

const SOLID: u8 = 255;

/// Most sub-cells per cell and axis a user gives.
const MAX_SUBDIVISIONS: usize = 8;

/// Most sub-cells per cell and axis on the coarse levels of the preconditioner: up to it
/// they share the finest level's sub-lattice, beyond it the sub-cells grow with the cells.
const MAX_COARSE_SUBDIVISIONS: usize = 16;

impl CutGeometry {
    /// Cuts `grid` by the closed surface `triangles` (metres; solid inside).
    /// The surface must lie in the physical region, one cell away from the PML.
    pub fn new(grid: &Grid, triangles: &[[[f64; 3]; 3]], params: CutParams) -> Result<Self> {
        let s = params.subdivisions;
        if !(2..=MAX_SUBDIVISIONS).contains(&s) || !s.is_multiple_of(2) {
            return Err(AcousticsError::InvalidParameter {
                name: "subdivisions",
                value: s.to_string(),
                expected: "an even number of sub-cells per cell between 2 and 8",
            });
        }
        Self::build(grid, std::sync::Arc::new(triangles.to_vec()), params, None)
    }

    /// Cuts `grid`; with `finer` (the level of half the spacing on the same sub-lattice)
    /// the cut cells are made of its cut cells.
    fn build(
        grid: &Grid,
        surface: std::sync::Arc<Vec<[[f64; 3]; 3]>>,
        params: CutParams,
        finer: Option<&CutGeometry>,
    ) -> Result<Self> {
        let triangles: &[[[f64; 3]; 3]] = &surface;
        let s = params.subdivisions;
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
        // candidate cells: those near the surface or, made of a finer level, the parents
        // of its cut cells (a cell with a sign change has a child with one; the triangle
        // lists are then not needed)
        let near = match finer {
            None => near_cells(grid, triangles, band),
            Some(f) => {
                let nf = f.lattice.0;
                let mut parents: Vec<usize> = f
                    .labels
                    .iter()
                    .map(|&(c, _)| {
                        let i = [c % nf[0], (c / nf[0]) % nf[1], c / (nf[0] * nf[1])];
                        i[0] / 2 + n[0] * (i[1] / 2 + n[1] * (i[2] / 2))
                    })
                    .collect();
                parents.sort_unstable();
                parents.dedup();
                parents.into_iter().map(|c| (c, Vec::new())).collect()
            }
        };
        let ncell = n[0] * n[1] * n[2];
        // candidate cells: level set on their sub-nodes
        let cutter = Cutter {
            grid,
            crossings: &crossings,
            triangles,
            s,
            band,
            alpha: params.fictitious,
            finer,
        };
        let classified: Vec<(usize, CellKind)> = near
            .par_iter()
            .map(|(c, tris)| {
                let idx = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
                (*c, classify(&cutter, tris, idx))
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
        let mut airs = Vec::new();
        let mut cut_pieces = Vec::new();
        for (c, kind) in classified {
            match kind {
                CellKind::Air => {}
                CellKind::Solid => solid[c] = true,
                CellKind::Cut(CutCell {
                    labels: l,
                    phi,
                    air,
                    pieces,
                }) => {
                    cut_index[c] = labels.len() as u32;
                    labels.push((c, l));
                    phis.push(phi);
                    airs.push(air);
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
            air: airs,
            surface: surface.clone(),
            lattice: (n, grid.origin, grid.h),
        };
        geo.number_copies(grid, &cut_index, cut_pieces);
        geo.remove_closed_air(grid);
        geo.constrain_small(grid);
        Ok(geo)
    }

    /// The same surface cut on another grid (a coarse level of the preconditioner),
    /// with the same parameters.
    /// On a grid of twice the spacing the sub-cells double too (up to 16 per cell), so
    /// that both levels share one sub-lattice and so one discrete surface; the coarse cut
    /// cells are then made of this level's (their level set and moments, not computed
    /// again).
    pub fn recut(&self, grid: &Grid) -> Result<Self> {
        let mut params = self.params;
        params.subdivisions = (2 * params.subdivisions).min(MAX_COARSE_SUBDIVISIONS);
        let (n, origin, h) = self.lattice;
        let shares_sub_lattice = params.subdivisions == 2 * self.params.subdivisions
            && grid.h == 2.0 * h
            && grid.origin == origin
            && (0..3).all(|a| 2 * grid.n[a] == n[a]);
        Self::build(
            grid,
            self.surface.clone(),
            params,
            shares_sub_lattice.then_some(self),
        )
    }

    /// Index (in `labels`, `phi`, `air`) of the cut cell `idx`, if it is one.
    fn cut_cell(&self, idx: [usize; 3]) -> Option<usize> {
        let (n, _, _) = self.lattice;
        if (0..3).any(|a| idx[a] >= n[a]) {
            return None;
        }
        let ci = idx[0] + n[0] * (idx[1] + n[1] * idx[2]);
        self.labels.binary_search_by(|(c, _)| c.cmp(&ci)).ok()
    }

    /// Whether unknown d (a lattice node, or `node_count + e` for extra copy e) is active.
    pub fn dof_active(&self, nl: usize, d: usize) -> bool {
        if d < nl {
            self.active[d]
        } else {
            self.extra_active[d - nl]
        }
    }

    /// Number of extra (doubled) unknowns.
    pub fn extra(&self) -> usize {
        self.extra_node.len()
    }
}
