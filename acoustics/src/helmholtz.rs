//! One Helmholtz solve: setup (assembly of the operator and the shifted preconditioner,
//! multigrid hierarchy), Krylov iteration, and the direct reference path.
//!
//! Iterative path: right-preconditioned IDR(4) (default), BiCGStab or FGMRES on `A u = b`
//! in f64, A from [`crate::stencil`] stored class-compressed ([`crate::stencil_classes`]),
//! preconditioner one f32 V-cycle ([`crate::multigrid`]) of the shifted operator with mass
//! term k²(1 + iβ)S, β = 0.5.
//! Direct path ([`solve_direct`]): faer 0.24 sparse LU (`crate::direct`) of the same matrix over the active
//! nodes — for small validation cases only (its fill grows fast in 3-D).

use std::time::Instant;

use num_complex::Complex64;

use crate::direct::SparseLu;
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;
use crate::krylov::{self, KrylovParams, Method};
use crate::multigrid::{MgParams, Multigrid};
use crate::source::{rhs, Source};
use crate::stencil::Stencil;
use crate::stencil_classes::ClassStencil;

/// Parameters of the iterative solve.
#[derive(Clone, Debug)]
pub struct SolverParams {
    /// Imaginary shift β of the preconditioner's mass term k²(1 + iβ).
    pub shift: f64,
    /// Multigrid parameters.
    pub mg: MgParams,
    /// Krylov parameters.
    pub krylov: KrylovParams,
    /// Mass blend α: (1−α) consistent + α lumped 1-D mass (½: fourth-order dispersion).
    pub blend: f64,
    /// Refuse grids whose estimated memory exceeds this, bytes.
    pub memory_limit_bytes: u64,
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            shift: 0.5,
            blend: 0.5,
            mg: MgParams::default(),
            krylov: KrylovParams::default(),
            memory_limit_bytes: 16 << 30,
        }
    }
}

/// What one solve reports.
#[derive(Clone, Debug, Default)]
pub struct SolveInfo {
    /// Unknowns (active nodes).
    pub unknowns: usize,
    /// Krylov iterations.
    pub iterations: usize,
    /// Relative residual per iteration.
    pub history: Vec<f64>,
    /// Final relative residual ‖b − Au‖/‖b‖.
    pub residual: f64,
    /// Active nodes per multigrid level.
    pub level_unknowns: Vec<usize>,
    /// Distinct stencil rows of the operator, then of each multigrid level
    /// ([`crate::stencil_classes`]).
    pub stencil_classes: Vec<usize>,
    /// Seconds for assembly and multigrid setup.
    pub setup_seconds: f64,
    /// Seconds in the Krylov iteration.
    pub solve_seconds: f64,
    /// Seconds evaluating the far field (set by [`crate::beampattern::Scene::beampattern`]).
    pub farfield_seconds: f64,
}

/// Nodal solution on the full grid (zero at inactive nodes).
#[derive(Clone, Debug)]
pub struct Solution {
    /// Wavenumber.
    pub k: f64,
    /// Nodal values.
    pub u: Vec<Complex64>,
    /// Solver report.
    pub info: SolveInfo,
}

/// Progress of a solve: (iteration, relative residual).
pub type Progress<'a> = &'a mut dyn FnMut(usize, f64);

/// Solves the Helmholtz problem on `grid` at wavenumber `k` iteratively.
pub fn solve(
    grid: &Grid,
    k: f64,
    source: &Source,
    params: &SolverParams,
    progress: Progress,
) -> Result<Solution> {
    check_solve(grid, k, params)?;
    let t0 = Instant::now();
    let active = grid.active_nodes();
    let b = rhs(grid, source, &active)?;
    // The operator is applied once per iteration: class-compressed, the dense copy dropped.
    let a = ClassStencil::from_stencil(&Stencil::assemble_with_active(
        grid,
        k,
        Complex64::new(1.0, 0.0),
        active.clone(),
        params.blend,
    ));
    let ashift = Stencil::assemble_with_active(
        grid,
        k,
        Complex64::new(1.0, params.shift),
        active,
        params.blend,
    );
    let (info, u) = if params.mg.single_precision {
        iterate::<f32>(&a, ashift, &b, params, t0, progress)?
    } else {
        iterate::<f64>(&a, ashift, &b, params, t0, progress)?
    };
    Ok(Solution { k, u, info })
}

/// Refuses a solve whose estimated memory exceeds the limit, or a bad wavenumber. The
/// estimate is the larger of the setup peak ([`Grid::memory_estimate`]) and the
/// iteration's f64 vectors (u, b and the true-residual check included) plus the f32
/// multigrid vectors and class indices.
pub fn check_solve(grid: &Grid, k: f64, params: &SolverParams) -> Result<()> {
    let vectors = match params.krylov.method {
        Method::BiCgStab => 10,
        Method::Fgmres(m) => 2 * m as u64 + 4,
        Method::Idrs(s) => 3 * s as u64 + 9,
    };
    let iteration = grid.node_count() as u64 * (16 * vectors + 40) + grid.tissue.len() as u64;
    let est = grid.memory_estimate().max(iteration);
    if est > params.memory_limit_bytes {
        return Err(AcousticsError::TooLarge {
            cells: grid.n,
            nodes: grid.node_count(),
            estimate_bytes: est,
            limit_bytes: params.memory_limit_bytes,
        });
    }
    if !(k > 0.0 && k.is_finite()) {
        return Err(AcousticsError::InvalidParameter {
            name: "k",
            value: format!("{k}"),
            expected: "a positive finite wavenumber",
        });
    }
    Ok(())
}

/// Builds the multigrid hierarchy of `ashift` in precision F, then runs the Krylov
/// iteration on A u = b with its V-cycle as right preconditioner; `t0` marks the start
/// of the setup. Returns the report and u.
fn iterate<F: crate::stencil_classes::Real>(
    a: &ClassStencil,
    ashift: Stencil,
    b: &[Complex64],
    params: &SolverParams,
    t0: Instant,
    progress: Progress,
) -> Result<(SolveInfo, Vec<Complex64>)> {
    let mut mg = Multigrid::<F>::new(ashift, params.mg.clone())?;
    let setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut u = vec![Complex64::new(0.0, 0.0); b.len()];
    let res = krylov::solve(
        |x: &[Complex64], y: &mut [Complex64]| a.apply(x, y),
        |r: &[Complex64], z: &mut [Complex64]| mg.apply(r, z),
        b,
        &mut u,
        &params.krylov,
        progress,
    )?;
    let info = SolveInfo {
        unknowns: a.unknowns(),
        iterations: res.iterations,
        history: res.history,
        residual: res.residual,
        level_unknowns: mg.level_unknowns(),
        stencil_classes: std::iter::once(a.classes())
            .chain(mg.level_classes())
            .collect(),
        setup_seconds: setup,
        solve_seconds: t1.elapsed().as_secs_f64(),
        farfield_seconds: 0.0,
    };
    Ok((info, u))
}

/// Default Krylov method name, for reports.
pub fn method_name(m: Method) -> String {
    match m {
        Method::BiCgStab => "BiCGStab".into(),
        Method::Fgmres(r) => format!("FGMRES({r})"),
        Method::Idrs(s) => format!("IDR({s})"),
    }
}

/// Solves the same discrete problem by sparse LU (faer). Small grids only.
pub fn solve_direct(grid: &Grid, k: f64, source: &Source, blend: f64) -> Result<Solution> {
    let t0 = Instant::now();
    let active = grid.active_nodes();
    let b = rhs(grid, source, &active)?;
    let a = Stencil::assemble_with_active(grid, k, Complex64::new(1.0, 0.0), active, blend);
    let lu = SparseLu::new(&a)?;
    let n = lu.unknowns();
    let mut u = vec![Complex64::new(0.0, 0.0); b.len()];
    lu.solve(&b, &mut u);
    let mut r = vec![Complex64::new(0.0, 0.0); b.len()];
    a.residual(&u, &b, &mut r);
    let residual = krylov::norm(&r) / krylov::norm(&b).max(f64::MIN_POSITIVE);
    Ok(Solution {
        k,
        u,
        info: SolveInfo {
            unknowns: n,
            residual,
            solve_seconds: t0.elapsed().as_secs_f64(),
            ..Default::default()
        },
    })
}
