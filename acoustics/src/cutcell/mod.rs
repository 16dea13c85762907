//! Cut-cell (finite-cell) Q1 boundary: the sound-hard surface is the true, smooth
//! surface of the shape, not a staircase of grid cells.
//!
//! The weak form of [`crate::stencil`] is integrated over the air domain Ω exactly as
//! cut by the surface: sound-hard walls are the natural boundary condition, so nothing is
//! imposed on them, and the error of the geometry is that of the level set's
//! piecewise-linear interpolation on the sub-lattice, O((h/s)²) — second order in h at
//! fixed s ([`levelset`], [`quadrature`]). Where a wall is thinner than the support of a
//! basis function, the node is doubled ([`geometry`]) so that the two sides never share an
//! unknown. The system keeps the lattice stencil (class-compressed) for the primaries
//! and a small sparse part for the copies; its preconditioner is the lattice multigrid
//! with the copies smoothed on the finest level ([`operator`]).
//!
//! Excitation: a point monopole (`b = φ_i(x₀)` on the copies of the piece that holds x₀).

pub mod geometry;
pub mod levelset;
pub mod operator;
pub mod quadrature;

use std::time::Instant;

use num_complex::Complex64;

pub use geometry::{CutGeometry, CutParams};

use crate::error::Result;
use crate::grid::Grid;
use crate::helmholtz::{Progress, Solution, SolveInfo, SolverParams};
use crate::krylov;
use operator::{assemble, CutPreconditioner, CutSystem};

/// Right-hand side of a unit monopole at x on the cut-cell unknowns (lattice nodes, then
/// extra copies).
pub fn monopole_rhs(grid: &Grid, geo: &CutGeometry, x: [f64; 3]) -> Result<Vec<Complex64>> {
    let nl = grid.node_count();
    let mut b = vec![Complex64::new(0.0, 0.0); nl + geo.extra()];
    let c = crate::source::check_monopole_cell(grid, x)?;
    let where_ = geo.locate_in_cell(grid, x, c)?;
    let p0 = grid.node_position(c[0], c[1], c[2]);
    let t: [f64; 3] = std::array::from_fn(|a| (x[a] - p0[a]) / grid.h);
    for d in 0..8 {
        let bits = [d & 1, (d >> 1) & 1, d >> 2];
        let w: f64 = (0..3)
            .map(|a| if bits[a] == 1 { t[a] } else { 1.0 - t[a] })
            .product();
        let dof = match where_ {
            None => grid.node_index(c[0] + bits[0], c[1] + bits[1], c[2] + bits[2]),
            Some((sp, piece)) => geo.specials[sp].pieces[piece].dofs[d],
        };
        for (d, c) in operator::expand(geo, nl, dof) {
            b[d] += w * c;
        }
    }
    if b.iter().all(|v| v.norm() == 0.0) {
        return Err(crate::error::AcousticsError::SourceOutsideAir {
            x: x[0],
            y: x[1],
            z: x[2],
            region: "in an air pocket sealed off from the outer air by the surface",
        });
    }
    Ok(b)
}

/// Solves the cut-cell Helmholtz problem with a unit monopole at `source_m`; the solution
/// holds the primaries on the node grid (what the far field reads) and the report.
pub fn solve(
    grid: &Grid,
    geo: &CutGeometry,
    k: f64,
    source_m: [f64; 3],
    params: &SolverParams,
    progress: Progress,
) -> Result<Solution> {
    solve_from(grid, geo, k, source_m, params, None, progress)
}

/// As [`solve`], the Krylov method started from `guess` (node values on this grid, e.g.
/// another shape's solution at the same k; each copy starts from its node's value)
/// instead of zero. The stopping rule is the same relative residual, so the result
/// differs from [`solve`]'s by the algebraic error only.
pub fn solve_from(
    grid: &Grid,
    geo: &CutGeometry,
    k: f64,
    source_m: [f64; 3],
    params: &SolverParams,
    guess: Option<&[Complex64]>,
    progress: Progress,
) -> Result<Solution> {
    crate::helmholtz::check_solve(grid, k, params)?;
    let nl = grid.node_count();
    let x0: Vec<Complex64> = match guess {
        Some(g) if g.len() == nl => (0..nl + geo.extra())
            .map(|d| {
                if d < nl {
                    g[d]
                } else {
                    g[geo.extra_node[d - nl]]
                }
            })
            .collect(),
        Some(g) => {
            return Err(crate::error::AcousticsError::InvalidParameter {
                name: "guess",
                value: format!("{} values", g.len()),
                expected: "one value per node of the grid",
            })
        }
        None => vec![Complex64::new(0.0, 0.0); nl + geo.extra()],
    };
    let t0 = Instant::now();
    let b = monopole_rhs(grid, geo, source_m)?;
    let one = Complex64::new(1.0, 0.0);
    let (lat, trip) = assemble(grid, geo, k, one, params.blend, false)?;
    let mut a = CutSystem::<f64>::new(&lat, trip, geo.extra());
    drop(lat);
    let (info, x) = if params.mg.single_precision {
        let pre = preconditioner::<f32>(grid, geo, k, params)?;
        iterate(&mut a, pre, &b, x0, params, t0, progress)?
    } else {
        let pre = preconditioner::<f64>(grid, geo, k, params)?;
        iterate(&mut a, pre, &b, x0, params, t0, progress)?
    };
    let mut u = x;
    // constrained primaries take their extrapolated values
    for (d, c) in &geo.constraints {
        if *d < grid.node_count() {
            u[*d] = c.iter().map(|&(r, w)| u[r] * w).sum();
        }
    }
    u.truncate(grid.node_count());
    Ok(Solution { k, u, info })
}

/// The two-level-and-more preconditioner of the shifted operator.
fn preconditioner<F: crate::stencil_classes::Real>(
    grid: &Grid,
    geo: &CutGeometry,
    k: f64,
    params: &SolverParams,
) -> Result<CutPreconditioner<F>> {
    let sh = Complex64::new(1.0, params.shift);
    CutPreconditioner::new(grid, geo, k, sh, params.blend, params.mg.clone())
}

fn iterate<F: crate::stencil_classes::Real>(
    a: &mut CutSystem<f64>,
    mut pre: CutPreconditioner<F>,
    b: &[Complex64],
    mut x: Vec<Complex64>,
    params: &SolverParams,
    t0: Instant,
    progress: Progress,
) -> Result<(SolveInfo, Vec<Complex64>)> {
    let setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let unknowns = a.unknowns();
    let res = krylov::solve(
        |x: &[Complex64], y: &mut [Complex64]| a.apply(x, y),
        |r: &[Complex64], z: &mut [Complex64]| pre.apply(r, z),
        b,
        &mut x,
        &params.krylov,
        progress,
    )?;
    let info = SolveInfo {
        unknowns,
        iterations: res.iterations,
        history: res.history,
        residual: res.residual,
        level_unknowns: pre.level_unknowns(),
        stencil_classes: Vec::new(),
        setup_seconds: setup,
        solve_seconds: t1.elapsed().as_secs_f64(),
        farfield_seconds: 0.0,
    };
    Ok((info, x))
}
