//! Typed errors of the `acoustics` crate. Each variant carries the offending numbers.

use thiserror::Error;

/// Errors of grid construction, voxelisation, sources and the Helmholtz solve.
#[derive(Debug, Error)]
pub enum AcousticsError {
    /// A geometric or numerical parameter is out of its range.
    #[error("invalid parameter `{name}` = {value}: {expected}")]
    InvalidParameter {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    /// A point source lies in a tissue (removed) cell.
    #[error("source at ({x:.6e}, {y:.6e}, {z:.6e}) m lies inside tissue (cell {cell:?})")]
    SourceInTissue {
        x: f64,
        y: f64,
        z: f64,
        cell: [usize; 3],
    },
    /// A point source lies in the PML, outside the grid, or outside the region where the
    /// far-field cutoff is 1 (the Kirchhoff–Helmholtz formula needs it inside).
    #[error("source at ({x:.6e}, {y:.6e}, {z:.6e}) m is {region}")]
    SourceOutsideAir {
        x: f64,
        y: f64,
        z: f64,
        region: &'static str,
    },
    /// A velocity patch selected no scatterer or baffle face with a non-zero normal
    /// velocity; `patch` describes it (centre, radius).
    #[error("velocity patch {patch} selects no boundary face of the air domain with a non-zero normal velocity")]
    EmptyPatch { patch: String },
    /// The grid would need more memory than allowed.
    #[error(
        "grid of {cells:?} cells ({nodes} nodes) needs an estimated {estimate_bytes} bytes \
         ({:.2} GiB), more than the limit of {limit_bytes} bytes ({:.2} GiB)",
        *estimate_bytes as f64 / 1073741824.0,
        *limit_bytes as f64 / 1073741824.0
    )]
    TooLarge {
        cells: [usize; 3],
        nodes: usize,
        estimate_bytes: u64,
        limit_bytes: u64,
    },
    /// The Krylov solver did not reach the tolerance.
    #[error(
        "solver did not converge: relative residual {residual:.3e} after {iterations} \
         iterations (tolerance {tolerance:.1e}); with the cut-cell boundary a few grids \
         stagnate, and a resolution a few percent finer or coarser converged in every such \
         case measured (BENCHMARKS.md, \"The stencil kernels' short runs\")"
    )]
    NotConverged {
        iterations: usize,
        residual: f64,
        tolerance: f64,
        /// Relative residual after each iteration.
        history: Vec<f64>,
    },
    /// The mesh given for voxelisation is malformed.
    #[error("mesh: {0}")]
    Mesh(String),
    /// The sparse matrix of a direct solve (the reference path, the coarsest multigrid
    /// level) could not be built.
    #[error(
        "direct solve: assembling the {unknowns} × {unknowns} matrix from {entries} entries failed"
    )]
    DirectAssembly {
        unknowns: usize,
        entries: usize,
        #[source]
        source: faer::sparse::CreationError,
    },
    /// The sparse LU factorisation of a direct solve failed.
    #[error("direct solve: the LU factorisation of the {unknowns} × {unknowns} matrix failed")]
    DirectFactorisation {
        unknowns: usize,
        #[source]
        source: faer::sparse::linalg::LuError,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, AcousticsError>;
