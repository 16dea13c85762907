//! The two-level preconditioner of the cut-cell system: V-cycle levels with node copies
//! on top of the lattice multigrid.
//!
//! One V-cycle of the shifted operator M_β (as [`crate::multigrid`]) whose finest level is
//! the full system with copies: damped Jacobi on all unknowns; the residual is *folded*
//! onto the lattice (each extra copy's residual added to its node: restriction Pᵀ with
//! P = [I; C] P_l, C the copy → node map) and restricted; the coarse levels are the
//! Galerkin hierarchy of the folded operator Cᵀ-summed (a lattice operator that ignores
//! the doubling, which coarse grids cannot resolve anyway); the correction is prolonged to
//! the nodes and copied to their copies.

use num_complex::{Complex, Complex64};
use rayon::prelude::*;

use super::super::geometry::CutGeometry;
use super::assembly::{assemble, node_of};
use super::system::CutSystem;
use crate::error::Result;
use crate::grid::Grid;
use crate::multigrid::{coarse_of, galerkin, prolong_add, restrict, Multigrid};
use crate::stencil::NodeMask;
use crate::stencil_classes::{convert_into, Real};

/// A node grid's mask of active primaries (what restriction and prolongation see).
struct Mask {
    m: [usize; 3],
    active: Vec<bool>,
}

impl NodeMask for Mask {
    fn nodes(&self) -> [usize; 3] {
        self.m
    }
    fn active(&self) -> &[bool] {
        &self.active
    }
}

/// One level of the preconditioner with node copies: the shifted system and its vectors.
struct CutLevel<F: Real> {
    sys: CutSystem<F>,
    mask: Mask,
    extra_node: Vec<usize>,
    x: Vec<Complex<F>>,
    b: Vec<Complex<F>>,
    r: Vec<Complex<F>>,
}

/// Transfer between a level with copies and the next coarser one: the trilinear
/// prolongation between primaries (structured), corrected where a copy is involved:
/// `P = P_l + Σ (f, c, w)`. A fine unknown f takes from coarse node N (trilinear weight
/// w) the copy of N whose air holds f's representative point (`CutGeometry::locate_in_cell`
/// on the coarse grid): the fine copies of each side of a wall interpolate from coarse
/// copies of the same side, so the coarse levels can correct a jump across the wall.
struct Transfer {
    corrections: Vec<(usize, usize, f64)>,
}

impl Transfer {
    fn new(fine_grid: &Grid, fine: &CutGeometry, coarse_grid: &Grid, coarse: &CutGeometry) -> Self {
        let (nlf, nlc) = (fine_grid.node_count(), coarse_grid.node_count());
        let (mf, mc) = (fine_grid.nodes(), coarse_grid.nodes());
        // a representative air point of every unknown of a special piece
        let mut point: std::collections::HashMap<usize, [f64; 3]> =
            std::collections::HashMap::new();
        for sc in &fine.specials {
            for piece in &sc.pieces {
                for &d in &piece.dofs {
                    point.entry(d).or_insert(piece.point);
                }
            }
        }
        // candidates: every fine copy, and the primaries around doubled coarse nodes
        let mut cand: Vec<usize> = (nlf..nlf + fine.extra()).collect();
        for &nc in &coarse.extra_node {
            let c = [nc % mc[0], (nc / mc[0]) % mc[1], nc / (mc[0] * mc[1])];
            for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let f = [
                            2 * c[0] as i64 + dx,
                            2 * c[1] as i64 + dy,
                            2 * c[2] as i64 + dz,
                        ];
                        if (0..3).all(|a| f[a] >= 0 && f[a] < mf[a] as i64) {
                            cand.push(
                                f[0] as usize + mf[0] * (f[1] as usize + mf[1] * f[2] as usize),
                            );
                        }
                    }
                }
            }
        }
        cand.sort_unstable();
        cand.dedup();
        let corrections: Vec<(usize, usize, f64)> = cand
            .par_iter()
            .flat_map_iter(|&f| {
                let node = node_of(fine, nlf, f);
                let mut out = Vec::new();
                if !fine.dof_active(nlf, f) || !fine.active[node] {
                    return out;
                }
                let ni = [node % mf[0], (node / mf[0]) % mf[1], node / (mf[0] * mf[1])];
                let x = point
                    .get(&f)
                    .copied()
                    .unwrap_or_else(|| fine_grid.node_position(ni[0], ni[1], ni[2]));
                let (kx, wx, nx) = coarse_of(ni[0]);
                let (ky, wy, ny) = coarse_of(ni[1]);
                let (kz, wz, nz) = coarse_of(ni[2]);
                for az in 0..nz {
                    for ay in 0..ny {
                        for ax in 0..nx {
                            let cn = [kx[ax], ky[ay], kz[az]];
                            let nc = cn[0] + mc[0] * (cn[1] + mc[1] * cn[2]);
                            if !coarse.active[nc] {
                                continue;
                            }
                            let w = wx[ax] * wy[ay] * wz[az];
                            // the coarse cell with corner N that holds x
                            let cell: [usize; 3] = std::array::from_fn(|a| {
                                let t =
                                    ((x[a] - coarse_grid.origin[a]) / coarse_grid.h).floor() as i64;
                                t.clamp(cn[a] as i64 - 1, cn[a] as i64)
                                    .clamp(0, coarse_grid.n[a] as i64 - 1)
                                    as usize
                            });
                            let corner = (0..3).map(|a| (cn[a] - cell[a]) << a).sum::<usize>();
                            let matched = match coarse.locate_in_cell(coarse_grid, x, cell) {
                                Ok(Some((sp, piece)))
                                    if (0..3).all(|a| cn[a] >= cell[a] && cn[a] <= cell[a] + 1) =>
                                {
                                    coarse.specials[sp].pieces[piece].dofs[corner]
                                }
                                _ => nc,
                            };
                            let matched = if coarse.dof_active(nlc, matched) {
                                matched
                            } else {
                                nc
                            };
                            let default = (f < nlf).then_some(nc);
                            if Some(matched) != default {
                                if let Some(d) = default {
                                    out.push((f, d, -w));
                                }
                                out.push((f, matched, w));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        Self { corrections }
    }

    fn restrict<F: Real>(&self, fine: &CutLevel<F>, coarse: &mut CutLevel<F>) {
        let (nlf, nlc) = (fine.mask.active.len(), coarse.mask.active.len());
        restrict(
            &fine.mask,
            &coarse.mask,
            &fine.r[..nlf],
            &mut coarse.b[..nlc],
        );
        let zero = Complex::new(F::zero(), F::zero());
        coarse.b[nlc..].iter_mut().for_each(|v| *v = zero);
        for &(f, c, w) in &self.corrections {
            coarse.b[c] = coarse.b[c] + fine.r[f] * F::of(w);
        }
    }

    fn prolong_add<F: Real>(&self, coarse: &CutLevel<F>, fine: &mut CutLevel<F>) {
        let (nlf, nlc) = (fine.mask.active.len(), coarse.mask.active.len());
        prolong_add(
            &fine.mask,
            &coarse.mask,
            &coarse.x[..nlc],
            &mut fine.x[..nlf],
        );
        for &(f, c, w) in &self.corrections {
            fine.x[f] = fine.x[f] + coarse.x[c] * F::of(w);
        }
    }
}

/// The preconditioner of the module doc: V-cycle levels with node copies (the surface
/// cut again on grids of spacing 2h, 4h, … while the grid coarsens and the surface stays
/// inside the physical region), then the lattice multigrid of the last such level's
/// folded operator.
pub struct CutPreconditioner<F: Real> {
    levels: Vec<CutLevel<F>>,
    transfers: Vec<Transfer>,
    coarse: Multigrid<F>,
    omega: f64,
    pre: usize,
    post: usize,
    rl: Vec<Complex<F>>,
    rc: Vec<Complex<F>>,
    ec: Vec<Complex<F>>,
}

/// Levels with copies at most (the fine one included).
const MAX_CUT_LEVELS: usize = 4;

impl<F: Real> CutPreconditioner<F> {
    /// Builds the hierarchy of the shifted operator (mass × `shift`) at wavenumber k.
    pub fn new(
        grid: &Grid,
        geo: &CutGeometry,
        k: f64,
        shift: Complex64,
        blend: f64,
        mg: crate::multigrid::MgParams,
    ) -> Result<Self> {
        // the grids and geometries of the levels with copies
        let mut coarse_levels: Vec<(Grid, CutGeometry)> = Vec::new();
        while coarse_levels.len() + 1 < MAX_CUT_LEVELS {
            let (last, last_geo) = coarse_levels.last().map_or((grid, geo), |l| (&l.0, &l.1));
            let Some(mut g) = last.coarsened() else { break };
            // the last level must still coarsen once for the lattice multigrid
            if g.coarsened().is_none() {
                break;
            }
            let Ok(gc) = last_geo.recut(&g) else { break };
            g.tissue.copy_from_slice(&gc.solid);
            coarse_levels.push((g, gc));
        }
        let all: Vec<(&Grid, &CutGeometry)> = std::iter::once((grid, geo))
            .chain(coarse_levels.iter().map(|(g, c)| (g, c)))
            .collect();
        let mut levels = Vec::new();
        let zero = Complex::new(F::zero(), F::zero());
        for &(g, c) in &all {
            let (lat, trip) = assemble(g, c, k, shift, blend, false)?;
            let sys = CutSystem::<F>::new(&lat, trip, c.extra());
            drop(lat);
            let n = sys.len();
            levels.push(CutLevel {
                sys,
                mask: Mask {
                    m: g.nodes(),
                    active: c.active.clone(),
                },
                extra_node: c.extra_node.clone(),
                x: vec![zero; n],
                b: vec![zero; n],
                r: vec![zero; n],
            });
        }
        let transfers = all
            .windows(2)
            .map(|w| Transfer::new(w[0].0, w[0].1, w[1].0, w[1].1))
            .collect();
        let (g, c) = *all.last().unwrap();
        let (folded, _) = assemble(g, c, k, shift, blend, true)?;
        let coarse_op = galerkin(&folded);
        drop(folded);
        let (omega, pre, post) = (mg.omega, mg.pre, mg.post);
        let coarse = Multigrid::<F>::new(coarse_op, mg)?;
        let nc = coarse.finest().nodes().iter().product();
        Ok(Self {
            rl: vec![zero; g.node_count()],
            rc: vec![zero; nc],
            ec: vec![zero; nc],
            levels,
            transfers,
            coarse,
            omega,
            pre,
            post,
        })
    }

    /// Unknowns per level (the levels with copies count them).
    pub fn level_unknowns(&self) -> Vec<usize> {
        self.levels
            .iter()
            .map(|l| l.sys.unknowns())
            .chain(self.coarse.level_unknowns())
            .collect()
    }

    /// z ≈ M_β⁻¹ r.
    pub fn apply(&mut self, r: &[Complex64], z: &mut [Complex64]) {
        convert_into(r, &mut self.levels[0].b);
        self.vcycle(0);
        convert_into(&self.levels[0].x, z);
    }

    fn smooth(level: &mut CutLevel<F>, steps: usize, omega: f64) {
        for _ in 0..steps {
            level
                .sys
                .jacobi_step(&level.x, &level.b, omega, &mut level.r);
            std::mem::swap(&mut level.x, &mut level.r);
        }
    }

    fn vcycle(&mut self, l: usize) {
        let zero = Complex::new(F::zero(), F::zero());
        let (omega, pre, post) = (self.omega, self.pre, self.post);
        {
            let lev = &mut self.levels[l];
            if pre > 0 {
                lev.sys.jacobi_from_zero(&lev.b, omega, &mut lev.x);
                Self::smooth(lev, pre - 1, omega);
            } else {
                lev.x.iter_mut().for_each(|v| *v = zero);
            }
            lev.sys.residual(&lev.x, &lev.b, &mut lev.r);
        }
        if l + 1 < self.levels.len() {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            self.transfers[l].restrict(&fine[l], &mut coarse[0]);
            self.vcycle(l + 1);
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            self.transfers[l].prolong_add(&coarse[0], &mut fine[l]);
        } else {
            // fold the copies onto their nodes, the lattice multigrid, unfold
            let lev = &mut self.levels[l];
            let nl = self.rl.len();
            self.rl.copy_from_slice(&lev.r[..nl]);
            for (e, &node) in lev.extra_node.iter().enumerate() {
                self.rl[node] = self.rl[node] + lev.r[nl + e];
            }
            restrict(&lev.mask, self.coarse.finest(), &self.rl, &mut self.rc);
            self.coarse.apply_native(&self.rc, &mut self.ec);
            self.rl.iter_mut().for_each(|v| *v = zero);
            prolong_add(&lev.mask, self.coarse.finest(), &self.ec, &mut self.rl);
            for i in 0..nl {
                lev.x[i] = lev.x[i] + self.rl[i];
            }
            for (e, &node) in lev.extra_node.iter().enumerate() {
                lev.x[nl + e] = lev.x[nl + e] + self.rl[node];
            }
        }
        Self::smooth(&mut self.levels[l], post, omega);
    }
}
