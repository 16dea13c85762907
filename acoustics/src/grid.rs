//! The acoustic grid: a structured grid of cubic cells of side h, a physical region
//! (the object's box plus a margin), and perfectly matched layers (PML) on the open faces.
//!
//! # Time convention (stated once for the crate)
//! Fields are complex amplitudes of `Re{u(x) e^{−iωt}}`. The outgoing free-space Green's
//! function is `G(x, y) = e^{ik|x−y|} / (4π|x−y|)`, k = ω/c, and it solves
//! `−Δu − k²u = δ(x − y)`.
//!
//! # PML (complex coordinate stretching)
//! Outside the physical region, along each axis j whose face is open, the coordinate is
//! stretched: `x̃_j = x_j + (i/ω)∫σ_j`, i.e. `∂/∂x̃_j = (1/s_j) ∂/∂x_j` with
//!
//! ```text
//!   s_j(x_j) = 1 + i σ_j(x_j)/ω,     σ_j = σ₀ (ξ/d)^m,     σ₀ = (m+1) c ln(1/R) / d,
//! ```
//!
//! ξ the depth into the layer, d its thickness, R the nominal (continuous) normal-incidence
//! reflection coefficient `R = exp(−(2/c)∫₀ᵈσ)`. An outgoing wave `e^{ikx̃}` is multiplied
//! by `e^{−(k/ω)∫σ}` and decays. The stretched Helmholtz equation `−Δ̃u − k²u = f`,
//! multiplied by `s_x s_y s_z`, is `−∇·(Λ∇u) − k² s_x s_y s_z u = f` with
//! `Λ = diag(s_y s_z / s_x, s_x s_z / s_y, s_x s_y / s_z)`.
//! σ₀ does not depend on ω (only on c, d, R), so one grid serves a frequency sweep.
//! The outer boundary of the PML is Dirichlet (u = 0). Defaults: m = 2, R = 1e-2,
//! thickness max(8 cells, 0.5 λ at the lowest frequency), studied in BENCHMARKS.md.
//!
//! # Rigid faces
//! A face may instead be a rigid plane (natural boundary condition ∂u/∂n = 0, no PML):
//! an infinite baffle. The far field then uses the image term (see [`crate::farfield`]).
//!
//! Indexing: cells `(i, j, k)` with `0 ≤ i < n[0]`…; nodes `(i, j, k)` with `0 ≤ i ≤ n[0]`,
//! node `(i,j,k)` at `origin + h (i, j, k)`, linear index `i + (n0+1)(j + (n1+1)k)`.

use crate::error::{AcousticsError, Result};

/// What bounds the grid on one face.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Face {
    /// Open: a PML followed by u = 0.
    Pml,
    /// A rigid plane (∂u/∂n = 0): an infinite baffle.
    Rigid,
}

/// PML profile σ = σ₀ (ξ/d)^m with σ₀ = (m+1) c ln(1/R)/d.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PmlParams {
    /// Polynomial degree m (2–3).
    pub degree: f64,
    /// Nominal reflection coefficient R of the continuous layer.
    pub reflection: f64,
    /// Minimum thickness in cells.
    pub min_cells: usize,
    /// Minimum thickness in wavelengths (of the lowest frequency of the sweep).
    pub min_wavelengths: f64,
}

impl Default for PmlParams {
    fn default() -> Self {
        Self {
            degree: 2.0,
            reflection: 1e-2,
            min_cells: 8,
            min_wavelengths: 0.5,
        }
    }
}

/// A structured grid with PML layers and a cell occupancy (tissue / air).
#[derive(Clone, Debug)]
pub struct Grid {
    /// Cell side, metres.
    pub h: f64,
    /// Position of node (0, 0, 0), metres.
    pub origin: [f64; 3],
    /// Number of cells per axis.
    pub n: [usize; 3],
    /// PML thickness in cells per axis, `[low, high]` (0 on rigid faces).
    pub pml_cells: [[usize; 2]; 3],
    /// Boundary kind per axis, `[low, high]`.
    pub faces: [[Face; 2]; 3],
    /// PML profile.
    pub pml: PmlParams,
    /// Speed of sound, m/s.
    pub c: f64,
    /// `true` for cells removed from the air domain (tissue), cell-major index.
    pub tissue: Vec<bool>,
}

/// Specification of a grid around an object.
#[derive(Clone, Debug)]
pub struct GridSpec {
    /// Lower corner of the region that must be air-resolved (object box incl. sources), m.
    pub object_min: [f64; 3],
    /// Upper corner, m.
    pub object_max: [f64; 3],
    /// Cell side, m.
    pub h: f64,
    /// Air margin between object box and PML, m (rounded up to cells).
    pub margin: f64,
    /// Face kinds, `[axis][low, high]`. A rigid low face lies exactly at `object_min`.
    pub faces: [[Face; 2]; 3],
    /// PML profile and thickness.
    pub pml: PmlParams,
    /// Lowest frequency the grid serves (sets the PML thickness in wavelengths), Hz.
    pub min_frequency_hz: f64,
    /// Speed of sound, m/s.
    pub c: f64,
    /// Cell counts are rounded up to a multiple of this (multigrid coarsening); 0 = auto.
    pub multiple: usize,
    /// If non-zero, [`Grid::new`] refuses, before allocating, a grid whose
    /// [`Grid::memory_estimate`] exceeds this many bytes.
    pub memory_limit_bytes: u64,
}

/// Most nodes of the coarse grid `n/m` that [`auto_multiple`] accepts. The multigrid
/// solves its coarsest level by sparse LU, which costs milliseconds at this size, so a
/// coarse level this large is cheaper than the padding a larger multiple adds.
pub const AUTO_COARSE_NODES: usize = 8000;

/// The multiple the cell counts `n` are rounded up to when the spec leaves it at 0: the
/// smallest power of two `m` whose coarse grid (`⌈n_a/m⌉` cells per axis) has at most
/// [`AUTO_COARSE_NODES`] nodes, so that halving reaches a level the coarse LU takes.
/// Every cell a larger `m` adds is padding (air beyond the margin): up to `m − 1` per
/// axis, so the smallest sufficient `m` keeps the grid closest to what the accuracy
/// needs.
pub fn auto_multiple(n: [usize; 3]) -> usize {
    let mut m = 1;
    while n.iter().map(|&k| k.div_ceil(m) + 1).product::<usize>() > AUTO_COARSE_NODES {
        m *= 2;
    }
    m
}

/// Speed of sound in air used by default, m/s.
pub const SPEED_OF_SOUND: f64 = 343.0;

/// Nodes per wavelength of the grid at `frequency_hz` for a resolution of `ppw` nodes per
/// wavelength whose spacing may not exceed `max_spacing_m`: the finer of λ_f/ppw and
/// `max_spacing_m`. A cap bounds the geometric error of thin walls and narrow gaps, which
/// depends on the spacing, not on the wavelength (the default resolution of the pipeline,
/// BENCHMARKS.md "A validated rule").
pub fn nodes_per_wavelength_at(frequency_hz: f64, ppw: f64, max_spacing_m: Option<f64>) -> f64 {
    let lambda = SPEED_OF_SOUND / frequency_hz;
    max_spacing_m.map_or(ppw, |h| ppw.max(lambda / h))
}

/// The default air margin between the object's box and the PML, in wavelengths of the
/// highest frequency the grid is sized for: the margin of every grid the cut-cell
/// default was validated with on ear geometry (BENCHMARKS.md). The far field's
/// transition layer lies in it; a wider margin only adds unknowns.
pub const DEFAULT_MARGIN_WAVELENGTHS: f64 = 0.3;

impl GridSpec {
    /// A spec with PML on all faces and default PML parameters.
    pub fn new(
        object_min: [f64; 3],
        object_max: [f64; 3],
        h: f64,
        margin: f64,
        f_min: f64,
    ) -> Self {
        Self {
            object_min,
            object_max,
            h,
            margin,
            faces: [[Face::Pml; 2]; 3],
            pml: PmlParams::default(),
            min_frequency_hz: f_min,
            c: SPEED_OF_SOUND,
            multiple: 0,
            memory_limit_bytes: 0,
        }
    }
}

/// Bytes per grid node at the solver's peak, used by [`Grid::memory_estimate`]: 614 B.
/// The peak is the setup, when one dense 27-point stencil (432 B) and the next coarser
/// level's (54 B) exist before their rows are class-compressed
/// ([`crate::stencil_classes`]), plus eight vectors' worth (solution, right-hand side,
/// masks, allocator slack).
/// The default iteration needs less (IDR(4): 21 f64 vectors + f32 multigrid vectors +
/// 5 B of class index per node and level); longer-memory methods add their vectors
/// (see [`crate::helmholtz::solve`]). Measured peaks of whole processes: 518 B per node
/// (bat head, 1.65 M nodes) to 586 B (free-space box, 0.53 M nodes) (BENCHMARKS.md).
pub const BYTES_PER_NODE: u64 = 27 * 16 * 9 / 8 + 8 * 16;

impl Grid {
    /// Builds the grid of a spec (all cells air). Fails on non-positive sizes.
    pub fn new(spec: &GridSpec) -> Result<Self> {
        let h = spec.h;
        if !(h > 0.0 && h.is_finite()) {
            return Err(AcousticsError::InvalidParameter {
                name: "h",
                value: format!("{h}"),
                expected: "a positive finite cell size",
            });
        }
        if !(spec.margin >= 0.0) || !(spec.min_frequency_hz > 0.0) || !(spec.c > 0.0) {
            return Err(AcousticsError::InvalidParameter {
                name: "margin/min_frequency_hz/c",
                value: format!("{}/{}/{}", spec.margin, spec.min_frequency_hz, spec.c),
                expected: "margin ≥ 0, frequency > 0, c > 0",
            });
        }
        let lambda = spec.c / spec.min_frequency_hz;
        let pml_n = spec
            .pml
            .min_cells
            .max((spec.pml.min_wavelengths * lambda / h).ceil() as usize);
        let margin_n = (spec.margin / h).ceil() as usize;
        let mut n = [0usize; 3];
        let mut origin = [0.0; 3];
        let mut pml_cells = [[0usize; 2]; 3];
        let mut phys = [0usize; 3];
        for a in 0..3 {
            let ext = (spec.object_max[a] - spec.object_min[a]).max(0.0);
            let obj_n = (ext / h).ceil() as usize;
            let lo_m = if spec.faces[a][0] == Face::Rigid {
                0
            } else {
                margin_n
            };
            let hi_m = if spec.faces[a][1] == Face::Rigid {
                0
            } else {
                margin_n
            };
            phys[a] = obj_n + lo_m + hi_m;
            for s in 0..2 {
                pml_cells[a][s] = if spec.faces[a][s] == Face::Pml {
                    pml_n
                } else {
                    0
                };
            }
            n[a] = phys[a] + pml_cells[a][0] + pml_cells[a][1];
        }
        let multiple = if spec.multiple > 0 {
            spec.multiple
        } else {
            auto_multiple(n)
        };
        for a in 0..3 {
            let target = n[a].div_ceil(multiple) * multiple;
            let extra = target - n[a];
            // Extra cells go into the physical region, split between the open sides.
            let lo_extra = if spec.faces[a][0] == Face::Rigid {
                0
            } else if spec.faces[a][1] == Face::Rigid {
                extra
            } else {
                extra / 2
            };
            let ext = (spec.object_max[a] - spec.object_min[a]).max(0.0);
            let obj_n = (ext / h).ceil() as usize;
            let lo_m = if spec.faces[a][0] == Face::Rigid {
                0
            } else {
                margin_n
            };
            // Centre the object in its cells.
            let centre = 0.5 * (spec.object_min[a] + spec.object_max[a]);
            let lo_cells = pml_cells[a][0] + lo_m + lo_extra;
            if spec.faces[a][0] == Face::Rigid {
                origin[a] = spec.object_min[a];
            } else {
                origin[a] = centre - h * (lo_cells as f64 + 0.5 * obj_n as f64);
            }
            n[a] = target;
        }
        let ncell = n[0] * n[1] * n[2];
        let nodes = (n[0] + 1) * (n[1] + 1) * (n[2] + 1);
        let est = nodes as u64 * BYTES_PER_NODE + ncell as u64;
        if spec.memory_limit_bytes > 0 && est > spec.memory_limit_bytes {
            return Err(AcousticsError::TooLarge {
                cells: n,
                nodes,
                estimate_bytes: est,
                limit_bytes: spec.memory_limit_bytes,
            });
        }
        Ok(Self {
            h,
            origin,
            n,
            pml_cells,
            faces: spec.faces,
            pml: spec.pml,
            c: spec.c,
            tissue: vec![false; ncell],
        })
    }

    /// As [`Grid::new`], but refuses (before allocating) a grid whose estimated solver
    /// memory exceeds `limit_bytes`.
    pub fn new_checked(spec: &GridSpec, limit_bytes: u64) -> Result<Self> {
        let mut s = spec.clone();
        s.memory_limit_bytes = limit_bytes;
        Self::new(&s)
    }

    /// The grid of spacing 2h over the same box (cells per axis halved, PML cells
    /// rounded up), all cells air; `None` if a cell count is odd or below 4.
    pub fn coarsened(&self) -> Option<Self> {
        if self.n.iter().any(|&n| n % 2 != 0 || n < 8) {
            return None;
        }
        let n = [self.n[0] / 2, self.n[1] / 2, self.n[2] / 2];
        let mut pml_cells = self.pml_cells;
        for p in pml_cells.iter_mut().flatten() {
            *p = p.div_ceil(2);
        }
        Some(Self {
            h: 2.0 * self.h,
            origin: self.origin,
            n,
            pml_cells,
            faces: self.faces,
            pml: self.pml,
            c: self.c,
            tissue: vec![false; n[0] * n[1] * n[2]],
        })
    }

    /// Nodes per axis.
    pub fn nodes(&self) -> [usize; 3] {
        [self.n[0] + 1, self.n[1] + 1, self.n[2] + 1]
    }

    /// Total number of nodes.
    pub fn node_count(&self) -> usize {
        let m = self.nodes();
        m[0] * m[1] * m[2]
    }

    /// Linear cell index.
    #[inline]
    pub fn cell_index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }

    /// Linear node index.
    #[inline]
    pub fn node_index(&self, i: usize, j: usize, k: usize) -> usize {
        i + (self.n[0] + 1) * (j + (self.n[1] + 1) * k)
    }

    /// Position of node (i, j, k).
    pub fn node_position(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        [
            self.origin[0] + self.h * i as f64,
            self.origin[1] + self.h * j as f64,
            self.origin[2] + self.h * k as f64,
        ]
    }

    /// Centre of cell (i, j, k).
    pub fn cell_centre(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        [
            self.origin[0] + self.h * (i as f64 + 0.5),
            self.origin[1] + self.h * (j as f64 + 0.5),
            self.origin[2] + self.h * (k as f64 + 0.5),
        ]
    }

    /// Cell containing point x, or `None` outside the grid.
    pub fn cell_of(&self, x: [f64; 3]) -> Option<[usize; 3]> {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let t = (x[a] - self.origin[a]) / self.h;
            if !(t >= 0.0 && t <= self.n[a] as f64) {
                return None;
            }
            c[a] = (t.floor() as usize).min(self.n[a] - 1);
        }
        Some(c)
    }

    /// Physical (non-PML) region `[min, max]` per axis, metres.
    pub fn physical_box(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for a in 0..3 {
            lo[a] = self.origin[a] + self.h * self.pml_cells[a][0] as f64;
            hi[a] = self.origin[a] + self.h * (self.n[a] - self.pml_cells[a][1]) as f64;
        }
        (lo, hi)
    }

    /// PML strength σ₀ = (m+1) c ln(1/R) / d on axis a, side s (0 where no PML).
    pub fn sigma0(&self, a: usize, s: usize) -> f64 {
        let nc = self.pml_cells[a][s];
        if nc == 0 {
            return 0.0;
        }
        let d = nc as f64 * self.h;
        (self.pml.degree + 1.0) * self.c * (1.0 / self.pml.reflection).ln() / d
    }

    /// Cell average of σ along axis a for cell index `i` (exact average of the polynomial).
    pub fn sigma_cell_mean(&self, a: usize, i: usize) -> f64 {
        let m = self.pml.degree;
        let lo = self.pml_cells[a][0];
        let hi_start = self.n[a] - self.pml_cells[a][1];
        // depth interval [ξ0, ξ1] in cells
        let (xi0, xi1, s) = if i < lo {
            ((lo - i - 1) as f64, (lo - i) as f64, 0)
        } else if i >= hi_start {
            ((i - hi_start) as f64, (i - hi_start + 1) as f64, 1)
        } else {
            return 0.0;
        };
        let d = self.pml_cells[a][s] as f64;
        let mean =
            ((xi1 / d).powf(m + 1.0) - (xi0 / d).powf(m + 1.0)) / ((m + 1.0) * (xi1 - xi0) / d);
        self.sigma0(a, s) * mean
    }

    /// Whether node (i, j, k) lies on a Dirichlet (outer PML) face.
    #[inline]
    pub fn node_on_dirichlet(&self, idx: [usize; 3]) -> bool {
        (0..3).any(|a| {
            (idx[a] == 0 && self.faces[a][0] == Face::Pml)
                || (idx[a] == self.n[a] && self.faces[a][1] == Face::Pml)
        })
    }

    /// Active nodes: nodes of at least one air cell, not on a Dirichlet face.
    pub fn active_nodes(&self) -> Vec<bool> {
        let m = self.nodes();
        let mut act = vec![false; self.node_count()];
        for k in 0..self.n[2] {
            for j in 0..self.n[1] {
                for i in 0..self.n[0] {
                    if self.tissue[self.cell_index(i, j, k)] {
                        continue;
                    }
                    for d in 0..8 {
                        let (di, dj, dk) = (d & 1, (d >> 1) & 1, d >> 2);
                        act[(i + di) + m[0] * ((j + dj) + m[1] * (k + dk))] = true;
                    }
                }
            }
        }
        for k in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    if self.node_on_dirichlet([i, j, k]) {
                        act[i + m[0] * (j + m[1] * k)] = false;
                    }
                }
            }
        }
        act
    }

    /// Estimated solver memory in bytes (see [`BYTES_PER_NODE`]).
    pub fn memory_estimate(&self) -> u64 {
        self.node_count() as u64 * BYTES_PER_NODE + self.tissue.len() as u64
    }

    /// Refuses a grid whose estimated memory exceeds `limit_bytes`.
    pub fn check_memory(&self, limit_bytes: u64) -> Result<()> {
        let est = self.memory_estimate();
        if est > limit_bytes {
            return Err(AcousticsError::TooLarge {
                cells: self.n,
                nodes: self.node_count(),
                estimate_bytes: est,
                limit_bytes,
            });
        }
        Ok(())
    }

    /// Whether point x lies in the physical region (not in a PML, inside the grid).
    pub fn in_physical(&self, x: [f64; 3]) -> bool {
        let (lo, hi) = self.physical_box();
        (0..3).all(|a| x[a] >= lo[a] && x[a] <= hi[a])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The automatic multiple is the smallest power of two whose coarse grid the LU
    /// takes: checked against the node counts written out by hand.
    #[test]
    fn auto_multiple_is_the_smallest_sufficient_power_of_two() {
        // 99 × 101 × 173 cells (the 0.3 mm phantom at 80 kHz, 21 nodes/λ):
        // m = 4 leaves 26·27·45 = 31 590 coarse nodes, m = 8 leaves 14·14·23 = 4 508.
        assert_eq!(auto_multiple([99, 101, 173]), 8);
        // 30³ cells: m = 1 → 31³ = 29 791 nodes, m = 2 → 16³ = 4 096.
        assert_eq!(auto_multiple([30, 30, 30]), 2);
        // 10³ cells: 11³ = 1 331 nodes already.
        assert_eq!(auto_multiple([10, 10, 10]), 1);
        // 200³: m = 8 → 26³ = 17 576, m = 16 → 14³ = 2 744.
        assert_eq!(auto_multiple([200, 200, 200]), 16);
    }

    /// A grid from a spec with the automatic multiple pads each axis by less than the
    /// multiple, and keeps the margin and the PML it was asked for.
    #[test]
    fn automatic_padding_is_below_the_multiple() {
        let spec = GridSpec::new([0.0; 3], [11.4e-3, 12.0e-3, 26.7e-3], 0.204e-3, 2e-3, 80e3);
        let g = Grid::new(&spec).unwrap();
        let h = spec.h;
        let pml = (0.5 * SPEED_OF_SOUND / 80e3 / h).ceil() as usize;
        let margin = (2e-3 / h).ceil() as usize;
        let needed: Vec<usize> = (0..3)
            .map(|a| (spec.object_max[a] / h).ceil() as usize + 2 * margin + 2 * pml)
            .collect();
        let m = auto_multiple([needed[0], needed[1], needed[2]]);
        for a in 0..3 {
            assert_eq!(g.n[a] % m, 0, "axis {a}: {} cells", g.n[a]);
            assert!(g.n[a] >= needed[a] && g.n[a] < needed[a] + m, "axis {a}");
            assert_eq!(g.pml_cells[a], [pml, pml]);
        }
    }
}
